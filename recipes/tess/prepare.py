"""Write the TESS manifest from <OAF|YAF>_<emotion>/<OAF|YAF>_<word>_<emotion>.wav.

Two female speakers, OAF (aged 64) and YAF (aged 26), each saying 200 words
in the carrier phrase "Say the word _" in seven emotions: angry, disgust,
fear, happy, neutral, ps (pleasant surprise; folders say
``Pleasant_surprise(d)``), sad. Letter case varies between copies.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run, skip_others  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "tess"
NAME = re.compile(r"^(oaf|yaf)_([a-z]+)_([a-z_]+)$")
FOLDER = re.compile(r"^(oaf|yaf)_([a-z_]+)$")
ALIASES = {"pleasant_surprise": "ps", "pleasant_surprised": "ps", "surprise": "ps", "surprised": "ps"}


def _code(text: str) -> str:
    return ALIASES.get(text, text)


def scan(corpus_dir: Path, out: Collector) -> None:
    files = files_under(corpus_dir)
    skip_others(out, files)
    table = CORPUS_EMOTIONS[CORPUS]
    for path in filter(is_audio, files):
        match = NAME.match(path.stem.lower())
        if not match or _code(match.group(3)) not in table:
            out.problem(path, "name is not <OAF|YAF>_<word>_<emotion>, e.g. OAF_back_angry")
            continue
        speaker, word, emotion = match.group(1), match.group(2), _code(match.group(3))
        folder = FOLDER.match(path.parent.name.lower())
        if folder and (folder.group(1), _code(folder.group(2))) != (speaker, emotion):
            out.problem(path, f"file says {speaker} {emotion}, folder {path.parent.name}")
            continue
        out.add(
            path,
            utt_id=f"{speaker.upper()}_{word}_{emotion}",
            speaker=speaker.upper(),
            gender="female",
            language="en",
            emotion=table[emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
