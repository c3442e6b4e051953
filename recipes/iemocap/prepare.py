"""Write the IEMOCAP manifest from Session*/dialog/EmoEvaluation/*.txt and sentences/wav.

Each EmoEvaluation file has one summary line per turn,
``[6.2901 - 8.2357]<TAB>Ses01F_impro01_F000<TAB>neu<TAB>[2.5000, 2.5000, 2.5000]``,
followed by the individual evaluators' lines (ignored). The consensus label is
one of neu, hap, exc, sad, ang, fru, fea, sur, dis, oth, xxx (no agreement).
Audio: ``Session1/sentences/wav/Ses01F_impro01/Ses01F_impro01_F000.wav``.
The speaker is the session's actor of the utterance's gender: the letter
before the turn number (``F000`` female), not the dialog prefix, which only
says who wore the markers.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _prepare_common import Collector, files_under, is_audio, run, skip_others  # noqa: E402

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "iemocap"
SESSION = re.compile(r"^Session([1-5])$")
TURN = re.compile(r"^Ses0([1-5])[FM]_\w+_([FM])\d{3}$")
SUMMARY = re.compile(
    r"^\[\s*(\d+(?:\.\d+)?)\s*-\s*(\d+(?:\.\d+)?)\s*\]\s+(\S+)\s+(\S+)\s+\[([^\]]*)\]\s*$"
)


def read_evaluation(path: Path, out: Collector, labels: dict[str, tuple[str, str]]) -> None:
    """Add ``turn -> (code, where)`` for every summary line of one EmoEvaluation file."""
    text = path.read_text(encoding="utf-8", errors="replace")
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.startswith("["):
            continue  # header, blank, evaluator lines
        where = f"{path}:{number}"
        match = SUMMARY.match(line)
        if not match:
            out.problem(where, "summary line is not [start - end] turn label [V, A, D]")
            continue
        turn, code = match.group(3), match.group(4)
        if code not in CORPUS_EMOTIONS[CORPUS]:
            out.problem(where, f"unknown label {code!r}")
        elif turn in labels:
            out.problem(where, f"{turn} already labelled at {labels[turn][1]}")
        else:
            labels[turn] = (code, where)


def scan(corpus_dir: Path, out: Collector) -> None:
    sessions = sorted(p for p in corpus_dir.iterdir() if p.is_dir() and SESSION.match(p.name))
    if not sessions:
        out.problem(corpus_dir, "no Session1..Session5 folders")
        return
    for session in sessions:
        labels: dict[str, tuple[str, str]] = {}
        evaluation_dir = session / "dialog" / "EmoEvaluation"
        wav_dir = session / "sentences" / "wav"
        for folder in (evaluation_dir, wav_dir):
            if not folder.is_dir():
                out.problem(folder, "no such folder")
        if not evaluation_dir.is_dir() or not wav_dir.is_dir():
            continue
        for path in sorted(evaluation_dir.glob("*.txt")):  # subfolders hold per-rater files
            if not path.name.startswith("."):
                read_evaluation(path, out, labels)
        files = files_under(wav_dir)
        skip_others(out, files)
        audio = {p.stem: p for p in files if is_audio(p)}
        for turn, path in sorted(audio.items()):
            match = TURN.match(turn)
            if not match:
                out.problem(path, "name is not Ses0<n><F|M>_<dialog>_<F|M><nnn>")
                continue
            if turn not in labels:
                out.problem(path, f"no summary line in {evaluation_dir}")
                continue
            number, gender = match.groups()
            out.add(
                path,
                utt_id=turn,
                speaker=f"Ses0{number}{gender}",
                gender="female" if gender == "F" else "male",
                language="en",
                emotion=CORPUS_EMOTIONS[CORPUS][labels[turn][0]],
            )
        for turn, (_code, where) in sorted(labels.items()):
            if turn not in audio:
                out.problem(where, f"no audio for {turn} under {wav_dir}")


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
