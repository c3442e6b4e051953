"""Write the emotiontts_open_db (Korean) manifest from the public sample's Emotional folder.

Layout: ``plain-to-emotional/<spk>/wav/<spk>NNNNN.wav`` (ema, emb female;
emf, emg, emh male: plain scripts read with an emotion) and
``emotional-to-emotional/<spk>/wav/<spk>NNNNN.wav`` (nea-nee female, nek-neo
male: emotional scripts). The file number's block of 100 is the emotion,
held in ``ser.labels`` as codes "0"-"3": 00001-00100 neutral, 00101-00200
joy, 00201-00300 sad, 00301-00400 anger. The corpus README swaps the last
two (anger, then sad), but in this sample the 002xx scripts are sad ("I got
my draft notice, so depressed") and the 003xx ones angry ("how many more
times must I tell you to quit drinking?"), and the 002xx renditions are the
lowest-pitched of every emotional-script speaker (mean F0 of the female
speakers about 200 Hz against 235-295 Hz for 003xx); the plain-script
speakers read one sentence in every block and show the same order in pitch. The scripts and
transcripts beside the audio and the README are skipped quietly.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "emotiontts"
NAME = re.compile(r"^([a-z]{3})(\d{5})$")
SPEAKERS = {  # speaker -> gender (the corpus README)
    "ema": "female", "emb": "female", "emf": "male", "emg": "male", "emh": "male",
    "nea": "female", "neb": "female", "nec": "female", "ned": "female", "nee": "female",
    "nek": "male", "nel": "male", "nem": "male", "nen": "male", "neo": "male",
}
TEXT_FOLDERS = ("script", "transcript")


def emotion_code(number: int) -> str | None:
    """The emotion block ("0"-"3") of a file number 1-400, None outside."""
    return str((number - 1) // 100) if 1 <= number <= 400 else None


def scan(corpus_dir: Path, out: Collector) -> None:
    for path in files_under(corpus_dir):
        if not is_audio(path):
            if path.parent.name not in TEXT_FOLDERS and path.name != "README.md":
                out.note(path, "not audio of this corpus, skipped")
            continue
        match = NAME.match(path.stem.lower())
        if not match:
            out.problem(path, "name is not <speaker><5-digit number>, e.g. nea00101")
            continue
        speaker, number = match.group(1), int(match.group(2))
        if speaker not in SPEAKERS:
            out.problem(path, f"unknown speaker {speaker}")
            continue
        if speaker not in {p.lower() for p in path.parts[-4:-1]}:
            out.problem(path, f"speaker {speaker} outside its folder {speaker}/")
            continue
        code = emotion_code(number)
        if code is None:
            out.problem(path, f"file number {number} is outside the emotion blocks 1-400")
            continue
        out.add(
            path,
            utt_id=path.stem.lower(),
            speaker=speaker,
            gender=SPEAKERS[speaker],
            language="ko",
            emotion=CORPUS_EMOTIONS[CORPUS][code],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
