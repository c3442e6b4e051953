"""Write the SAVEE manifest from AudioData/<speaker>/<emotion><nn>.wav.

Four male speakers of British English (DC, JE, JK, KL); emotion codes a
anger, d disgust, f fear, h happiness, n neutral, sa sadness, su surprise,
numbered 01-15 (neutral 01-30).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import (  # noqa: E402
    Collector,
    files_under,
    is_audio,
    require_dir,
    run,
    skip_others,
)

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "savee"
NAME = re.compile(r"^(sa|su|a|d|f|h|n)(\d\d)$")
SPEAKERS = ("DC", "JE", "JK", "KL")
DOCUMENTS = ("Info.txt",)


def scan(corpus_dir: Path, out: Collector) -> None:
    audio_dir = require_dir(corpus_dir / "AudioData")
    files = files_under(audio_dir)
    skip_others(out, files, DOCUMENTS)
    for path in filter(is_audio, files):
        speaker = path.parent.name
        match = NAME.match(path.stem)
        if speaker not in SPEAKERS:
            out.problem(path, f"folder {speaker} is not a SAVEE speaker ({', '.join(SPEAKERS)})")
            continue
        if not match:
            out.problem(path, "name is not <emotion><nn>, e.g. a01 or sa12")
            continue
        emotion, _number = match.groups()
        out.add(
            path,
            utt_id=f"{speaker}_{path.stem}",
            speaker=speaker,
            gender="male",
            language="en",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
