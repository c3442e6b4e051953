"""Write the MSP-Podcast manifest from Labels/labels_consensus.csv and Audios/*.wav.

One row per labelled segment: ``FileName`` (e.g. MSP-PODCAST_0001_0008.wav),
``EmoClass`` (A angry, S sad, H happy, U surprise, F fear, D disgust,
C contempt, N neutral, O other, X no agreement), ``SpkrID`` and ``Gender``
(``Unknown`` where not identified). Early releases spell the file
``labels_concensus.csv``. Segments of unidentified speakers get the pseudo
speaker ``unknown-<podcast>`` (the first number of the name), so that
per-speaker statistics stay within one podcast. The speech is spontaneous:
``--naturalness 1`` marks it so for a naturalness head.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import (  # noqa: E402
    Collector,
    files_under,
    first_existing,
    is_audio,
    read_table,
    require_dir,
    run,
    skip_others,
)

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "msp_podcast"
NAME = re.compile(r"^MSP-PODCAST_(\d{4})_(\d{4})(_\d+)?$")
LABELS = ("labels_consensus.csv", "labels_concensus.csv")
UNKNOWN = {"", "unknown", "-1"}


def scan(corpus_dir: Path, out: Collector) -> None:
    labels_file = first_existing(require_dir(corpus_dir / "Labels"), LABELS)
    audio_dir = require_dir(corpus_dir / "Audios")
    files = files_under(audio_dir)
    skip_others(out, files)
    audio = {p.name: p for p in files if is_audio(p)}
    used, listed = set(), set()
    table = CORPUS_EMOTIONS[CORPUS]
    for line, row in read_table(labels_file, ("FileName", "EmoClass")):
        where = f"{labels_file}:{line}"
        name = row["FileName"]
        listed.add(name)
        match = NAME.match(Path(name).stem)
        if not match:
            out.problem(where, f"FileName {name!r} is not MSP-PODCAST_<podcast>_<segment>.wav")
            continue
        if row["EmoClass"] not in table:
            out.problem(where, f"EmoClass {row['EmoClass']!r} is not one of {''.join(table)}")
            continue
        path = audio.get(name)
        if path is None:
            out.problem(where, f"no audio {audio_dir / name}")
            continue
        if name in used:
            out.problem(where, f"{name} labelled twice")
            continue
        used.add(name)
        speaker = row.get("SpkrID", "")
        if speaker.lower() in UNKNOWN:
            speaker = f"unknown-{match.group(1)}"
        gender = row.get("Gender", "").lower()
        out.add(
            path,
            utt_id=Path(name).stem,
            speaker=speaker,
            gender=gender if gender in ("female", "male") else None,
            language="en",
            emotion=table[row["EmoClass"]],
        )
    for name, path in sorted(audio.items()):
        if name not in listed:  # e.g. a test set whose labels are withheld
            out.note(path, f"no label in {labels_file.name}, skipped")


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
