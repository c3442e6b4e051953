"""Write the EMOVO manifest from <speaker>/<emotion>-<speaker>-<sentence>.(wav|flac).

Speakers f1-f3 are female, m1-m3 male; emotions dis, gio, neu, pau, rab, sor,
tri; 14 sentences b1-b3, d1-d2, l1-l4, n1-n5. The corpus PDF is skipped.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run, skip_others  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "emovo"
NAME = re.compile(r"^([a-z]{3})-([fm][1-3])-([a-z]\d)$")
DOCUMENTS = ("EMOVO_Corpus.pdf",)


def scan(corpus_dir: Path, out: Collector) -> None:
    files = files_under(corpus_dir)
    skip_others(out, files, DOCUMENTS)
    for path in filter(is_audio, files):
        match = NAME.match(path.stem.lower())
        if not match:
            out.problem(path, "name is not <emotion>-<speaker>-<sentence>, e.g. dis-f1-b1")
            continue
        emotion, speaker, _sentence = match.groups()
        if emotion not in CORPUS_EMOTIONS[CORPUS]:
            out.problem(path, f"unknown emotion code {emotion!r}")
            continue
        if path.parent.name.lower() not in (speaker, corpus_dir.name.lower()):
            out.problem(path, f"speaker {speaker} in folder {path.parent.name}")
            continue
        out.add(
            path,
            utt_id=path.stem.lower(),
            speaker=speaker,
            gender="female" if speaker[0] == "f" else "male",
            language="it",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
