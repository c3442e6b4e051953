"""Write the ASED v1 (Amharic) manifest from <NN><Emotion>/<e><N>-SS-RR-GG-PP.wav.

Five emotion folders (01Neutral, 02Fearful, 03Happy, 04Sad, 05Angry); a file
name holds the emotion letter and folder number, the sentence, the repetition,
the gender (01 female, 02 male) and the speaker (01-65). The folder is the
label: where a file name's emotion disagrees with its folder, the folder wins
and the file is noted. A handful of speakers carry the other gender code on one
file; a speaker's gender is the code most of their files carry (25 female,
40 male, as the corpus's README says), and the odd files are noted.
"""

from __future__ import annotations

import collections
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run, skip_others  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "ased"
NAME = re.compile(r"^([a-z])(\d)-(\d\d)-(\d\d)-(0[12])-(\d\d)$")
FOLDER = re.compile(r"^0([1-5])([a-z]+)$")
GENDERS = {"01": "female", "02": "male"}
DOCUMENTS = ("README.md", ".gitattributes")


def folder_code(folder: str) -> str | None:
    """The emotion letter a folder such as ``03Happy`` stands for (None if not one)."""
    match = FOLDER.match(folder.lower())
    if not match or match.group(2)[0] not in CORPUS_EMOTIONS[CORPUS]:
        return None
    return match.group(2)[0]


def scan(corpus_dir: Path, out: Collector) -> None:
    files = files_under(corpus_dir)
    skip_others(out, files, DOCUMENTS)
    usable = []
    for path in filter(is_audio, files):
        match = NAME.match(path.stem.lower())
        if not match:
            out.problem(path, "name is not <e><N>-SS-RR-GG-PP, e.g. a5-03-01-02-50")
            continue
        letter, number, _sentence, _repetition, gender, speaker = match.groups()
        code = folder_code(path.parent.name)
        if code is None:
            out.problem(path, f"folder {path.parent.name} is not one of the five emotion folders")
            continue
        if not 1 <= int(speaker) <= 65:
            out.problem(path, f"unknown speaker {speaker}")
            continue
        if letter != code or number != path.parent.name[1]:
            out.note(path, f"name says {letter}{number}, folder {path.parent.name}: the folder's label kept")
        usable.append((path, code, gender, speaker))
    votes = collections.defaultdict(collections.Counter)
    for _path, _code, gender, speaker in usable:
        votes[speaker][gender] += 1
    majority = {s: sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))[0][0] for s, c in votes.items()}
    for path, code, gender, speaker in usable:
        if gender != majority[speaker]:
            out.note(path, f"gender code {gender}, but speaker {speaker}'s other files say "
                           f"{majority[speaker]}: {GENDERS[majority[speaker]]} kept")
        out.add(
            path,
            utt_id=path.stem.lower(),
            speaker=speaker,
            gender=GENDERS[majority[speaker]],
            language="am",
            emotion=CORPUS_EMOTIONS[CORPUS][code],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
