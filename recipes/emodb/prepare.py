"""Write the EmoDB manifest from wav/<speaker><text><emotion><version>.wav and erkennung.txt.

Names like ``03a01Fa``: speaker 03-16, text a01-a05 / b01-b10, emotion letter
(W anger, L boredom, E disgust, A fear, F happiness, T sadness, N neutral),
version letter. ``erkennung.txt`` (Latin-1, tab-separated, decimal commas,
padded with no-break spaces) has per file the share of 20 (a few: 21)
listeners who recognised the emotion (``erkannt``) and who judged the
rendition natural (``natuerlich``), in percent; naturalness is the latter / 100.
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

CORPUS = "emodb"
NAME = re.compile(r"^(\d\d)([ab]\d\d)([A-Z])([a-z])$")
GENDER = {
    "03": "male", "08": "female", "09": "female", "10": "male", "11": "male",
    "12": "male", "13": "female", "14": "female", "15": "male", "16": "female",
}
RATINGS = "erkennung.txt"
HEADER = ("Nr.", "Satz", "erkannt", "natuerlich")


def _percent(text: str) -> float:
    value = float(text.strip().replace(",", "."))
    if not 0.0 <= value <= 100.0:
        raise ValueError(text)
    return value


def read_ratings(path: Path, out: Collector) -> dict[str, tuple[float, float]]:
    """file name -> (recognition %, naturalness %); bad lines become problems."""
    ratings: dict[str, tuple[float, float]] = {}
    lines = path.read_text(encoding="latin-1").splitlines()
    if not lines or tuple(cell.strip() for cell in lines[0].split("\t")) != HEADER:
        out.problem(f"{path}:1", f"header is not {' / '.join(HEADER)}")
        return ratings
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = [cell.strip() for cell in line.split("\t")]
        try:
            if len(cells) != 4:
                raise ValueError
            name = cells[1]
            recognised, natural = _percent(cells[2]), _percent(cells[3])
        except ValueError:
            out.problem(f"{path}:{number}", "expected Nr, file name, two percentages")
            continue
        if name in ratings:
            out.problem(f"{path}:{number}", f"{name} rated twice")
            continue
        ratings[name] = (recognised, natural)
    return ratings


def scan(corpus_dir: Path, out: Collector) -> None:
    wav_dir = require_dir(corpus_dir / "wav")
    ratings_path = corpus_dir / RATINGS
    if ratings_path.is_file():
        ratings = read_ratings(ratings_path, out)
    else:
        out.note(ratings_path, "missing: naturalness left empty")
        ratings = {}
    files = files_under(wav_dir)
    skip_others(out, files)
    for path in filter(is_audio, files):
        match = NAME.match(path.stem)
        if not match:
            out.problem(path, "name is not <speaker><text><emotion><version>, e.g. 03a01Fa")
            continue
        speaker, _text, emotion, _version = match.groups()
        if speaker not in GENDER or emotion not in CORPUS_EMOTIONS[CORPUS]:
            out.problem(path, f"unknown speaker {speaker} or emotion letter {emotion}")
            continue
        rating = ratings.get(path.stem + ".wav")
        if ratings and rating is None:
            out.note(path, f"not in {RATINGS}: naturalness left empty")
        out.add(
            path,
            utt_id=path.stem,
            speaker=speaker,
            gender=GENDER[speaker],
            language="de",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
            naturalness=None if rating is None else round(rating[1] / 100.0, 4),
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
