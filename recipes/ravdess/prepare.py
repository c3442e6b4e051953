"""Write the RAVDESS speech manifest from Actor_NN/03-01-EE-II-SS-RR-AA.(wav|flac).

The seven name fields are modality (03 audio-only), vocal channel (01 speech,
02 song), emotion, intensity, statement, repetition and actor (odd male, even
female). Song files are not speech and are skipped with a note.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run, skip_others  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "ravdess"
NAME = re.compile(r"^(\d\d)-(\d\d)-(\d\d)-(\d\d)-(\d\d)-(\d\d)-(\d\d)$")
FOLDER = re.compile(r"^Actor_(\d\d)$")


def scan(corpus_dir: Path, out: Collector) -> None:
    files = files_under(corpus_dir)
    skip_others(out, files)
    for path in filter(is_audio, files):
        match = NAME.match(path.stem)
        if not match:
            out.problem(path, "name is not MM-VV-EE-II-SS-RR-AA (seven two-digit fields)")
            continue
        modality, channel, emotion, intensity, statement, repetition, actor = match.groups()
        if modality != "03":
            out.problem(path, f"modality {modality} is not 03 (audio-only)")
            continue
        if channel == "02":
            out.note(path, "song (vocal channel 02), not speech, skipped")
            continue
        bad = [
            f"{field} {value}"
            for field, value, allowed in (
                ("vocal channel", channel, {"01"}),
                ("emotion", emotion, set(CORPUS_EMOTIONS[CORPUS])),
                ("intensity", intensity, {"01", "02"}),
                ("statement", statement, {"01", "02"}),
                ("repetition", repetition, {"01", "02"}),
            )
            if value not in allowed
        ]
        if not 1 <= int(actor) <= 24:
            bad.append(f"actor {actor}")
        folder = FOLDER.match(path.parent.name)
        if folder and folder.group(1) != actor:
            bad.append(f"actor {actor} in folder {path.parent.name}")
        if bad:
            out.problem(path, "unknown " + ", ".join(bad))
            continue
        out.add(
            path,
            utt_id=path.stem,
            speaker=actor,
            gender="male" if int(actor) % 2 else "female",
            language="en",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
