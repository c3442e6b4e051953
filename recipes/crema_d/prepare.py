"""Write the CREMA-D manifest from AudioWAV/<actor>_<sentence>_<emotion>_<level>.wav.

Actors 1001-1091; sentences DFA, IEO, IOM, ITH, ITS, IWL, IWW, MTI, TAI, TIE,
TSI, WSI; emotions ANG, DIS, FEA, HAP, NEU, SAD; levels LO, MD, HI, XX
(unspecified). Gender comes from VideoDemographics.csv (``ActorID``, ``Sex``)
at the top of the corpus; without it gender is left empty.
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
    read_table,
    require_dir,
    run,
    skip_others,
)

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "crema_d"
NAME = re.compile(r"^(1\d{3})_([A-Z]{3})_([A-Z]{3})_(LO|MD|HI|XX)$")
SENTENCES = {"DFA", "IEO", "IOM", "ITH", "ITS", "IWL", "IWW", "MTI", "TAI", "TIE", "TSI", "WSI"}
DEMOGRAPHICS = "VideoDemographics.csv"


def read_genders(path: Path, out: Collector) -> dict[str, str]:
    genders = {}
    for line, row in read_table(path, ("ActorID", "Sex")):
        sex = row["Sex"].lower()
        if sex not in ("female", "male"):
            out.problem(f"{path}:{line}", f"Sex {row['Sex']!r} is not Female or Male")
            continue
        genders[row["ActorID"]] = sex
    return genders


def scan(corpus_dir: Path, out: Collector) -> None:
    audio_dir = require_dir(corpus_dir / "AudioWAV")
    demographics = corpus_dir / DEMOGRAPHICS
    if demographics.is_file():
        genders = read_genders(demographics, out)
    else:
        out.note(demographics, "missing: gender left empty")
        genders = {}
    files = files_under(audio_dir)
    skip_others(out, files)
    for path in filter(is_audio, files):
        match = NAME.match(path.stem)
        if not match:
            out.problem(path, "name is not <actor>_<sentence>_<emotion>_<level>, e.g. 1001_DFA_ANG_XX")
            continue
        actor, sentence, emotion, _level = match.groups()
        if sentence not in SENTENCES or emotion not in CORPUS_EMOTIONS[CORPUS]:
            out.problem(path, f"unknown sentence {sentence} or emotion {emotion}")
            continue
        if genders and actor not in genders:
            out.problem(path, f"actor {actor} not in {DEMOGRAPHICS}")
            continue
        out.add(
            path,
            utt_id=path.stem,
            speaker=actor,
            gender=genders.get(actor),
            language="en",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
