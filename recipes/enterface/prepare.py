"""Write the eNTERFACE'05 manifest from subject N/<emotion>/sentence K/sN_<em>_K.wav.

The corpus ships audio-visual ``.avi`` clips (44 subjects, 14 nationalities,
English sentences; emotions anger, disgust, fear, happiness, sadness,
surprise; five sentences each; subject 6 has no sentence folders). Extract the
audio beside each clip first, e.g.
``ffmpeg -i s1_an_1.avi -vn -ac 1 -ar 16000 s1_an_1.wav``; a clip without its
``.wav`` is reported. The distribution gives no gender per subject: empty.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "enterface"
NAME = re.compile(r"^s_?(\d+)_(an|di|fe|ha|sa|su)_(\d)$")
SUBJECT = re.compile(r"^subject\s*(\d+)$")
FOLDERS = {
    "anger": "an", "disgust": "di", "fear": "fe",
    "happiness": "ha", "sadness": "sa", "surprise": "su",
}
VIDEO = (".avi",)


def scan(corpus_dir: Path, out: Collector) -> None:
    files = files_under(corpus_dir)
    audio_stems = {p.with_suffix("") for p in files if is_audio(p)}
    for path in files:
        if path.suffix.lower() in VIDEO:
            if path.with_suffix("") not in audio_stems:
                out.problem(path, "video only: extract its audio to a .wav beside it first")
        elif not is_audio(path):
            out.note(path, "not audio of this corpus, skipped")
    for path in filter(is_audio, files):
        match = NAME.match(path.stem.lower().replace(" ", ""))
        if not match:
            out.problem(path, "name is not s<subject>_<an|di|fe|ha|sa|su>_<sentence>, e.g. s1_an_1")
            continue
        subject, emotion, sentence = match.groups()
        subject = str(int(subject))
        parts = [p.lower() for p in path.relative_to(corpus_dir).parts[:-1]]
        folder_subject = next((m.group(1) for m in map(SUBJECT.match, parts) if m), None)
        folder_emotion = next((FOLDERS[p] for p in parts if p in FOLDERS), None)
        if folder_subject is not None and str(int(folder_subject)) != subject:
            out.problem(path, f"subject {subject} in folder of subject {folder_subject}")
            continue
        if folder_emotion is not None and folder_emotion != emotion:
            out.problem(path, f"emotion {emotion} in a folder of {folder_emotion}")
            continue
        out.add(
            path,
            utt_id=f"s{subject}_{emotion}_{sentence}",
            speaker=f"s{subject}",
            gender=None,
            language="en",
            emotion=CORPUS_EMOTIONS[CORPUS][emotion],
        )


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
