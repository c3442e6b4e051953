"""Write the MSP-IMPROV manifest from Evaluation.txt and session*/S..../<type>/*.wav.

Audio names like ``MSP-IMPROV-S01A-F01-P-FM01``: sentence 01-15 and its
target emotion (A, H, S, N), speaker (gender F/M and session 01-06),
recording type (R read, S improvised target sentence, P natural interaction,
T other improvisation), speaker pair and turn. The folder is
``session1/S01A/P/``. ``Evaluation.txt`` (some copies: ``Evalution.txt``)
holds per clip a consensus line
``UTD-IMPROV-S01A-F01-P-FM01.avi; A; A:3.0; V:2.0; D:2.5 ; N:3.0;`` (label
A, H, S, N, O other or X no agreement; mean activation, valence, dominance
and naturalness ratings, 1-5) followed by evaluator lines (ignored).
The emotion is the perceived consensus, not the target; naturalness is
``(N - 1) / 4``.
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
    run,
    skip_others,
)

from ser.labels import CORPUS_EMOTIONS  # noqa: E402

CORPUS = "msp_improv"
NAME = re.compile(r"^MSP-IMPROV-S(\d\d)([AHSN])-([FM])(0[1-6])-([RSPT])-([FM]{2})(\d\d)$")
NUMBER = r"(\d+(?:\.\d+)?|NaN)"
CONSENSUS = re.compile(
    rf"^UTD-IMPROV-([A-Z0-9-]+)\.avi\s*;\s*([A-Z])\s*;\s*A:{NUMBER}\s*;\s*V:{NUMBER}\s*;"
    rf"\s*D:{NUMBER}\s*;\s*N:{NUMBER}\s*;?$"
)
EVALUATIONS = ("Evaluation.txt", "Evalution.txt")
DOCUMENTS = EVALUATIONS + ("readme.txt",)


def read_evaluation(path: Path, out: Collector) -> dict[str, tuple[str, float | None, str]]:
    """clip -> (label, naturalness in [0, 1] or None, where)."""
    clips: dict[str, tuple[str, float | None, str]] = {}
    text = path.read_text(encoding="utf-8", errors="replace")
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line.startswith("UTD-IMPROV-"):
            continue  # evaluator lines and blanks
        where = f"{path}:{number}"
        match = CONSENSUS.match(line)
        if not match:
            out.problem(where, "consensus line is not UTD-IMPROV-<clip>.avi; L; A:a; V:v; D:d ; N:n;")
            continue
        clip, label, natural = "MSP-IMPROV-" + match.group(1), match.group(2), match.group(6)
        if label not in CORPUS_EMOTIONS[CORPUS]:
            out.problem(where, f"unknown label {label!r}")
            continue
        score = None if natural == "NaN" else float(natural)
        if score is not None and not 1.0 <= score <= 5.0:
            out.problem(where, f"naturalness {natural} outside 1-5")
            continue
        if clip in clips:
            out.problem(where, f"{clip} already labelled at {clips[clip][2]}")
            continue
        naturalness = None if score is None else round((score - 1) / 4, 4)
        clips[clip] = (label, naturalness, where)
    return clips


def scan(corpus_dir: Path, out: Collector) -> None:
    evaluation = first_existing(corpus_dir, EVALUATIONS)
    clips = read_evaluation(evaluation, out)
    sessions = sorted(
        p for pattern in ("session[1-6]", "Audio/session[1-6]")
        for p in corpus_dir.glob(pattern) if p.is_dir()
    )
    if not sessions:
        out.problem(corpus_dir, "no session1..session6 folders (or Audio/session*)")
        return
    files = [f for s in sessions for f in files_under(s)]
    skip_others(out, (f for f in files if f.suffix.lower() != ".avi"), DOCUMENTS)
    found = set()
    for path in filter(is_audio, files):
        match = NAME.match(path.stem)
        if not match:
            out.problem(path, "name is not MSP-IMPROV-S<nn><A|H|S|N>-<F|M><0n>-<R|S|P|T>-<pair><nn>")
            continue
        if path.stem not in clips:
            out.problem(path, f"no consensus line in {evaluation.name}")
            continue
        found.add(path.stem)
        _sentence, _target, gender, session, _kind, _pair, _turn = match.groups()
        label, naturalness, _where = clips[path.stem]
        out.add(
            path,
            utt_id=path.stem.removeprefix("MSP-IMPROV-"),
            speaker=f"{gender}{session}",
            gender="female" if gender == "F" else "male",
            language="en",
            emotion=CORPUS_EMOTIONS[CORPUS][label],
            naturalness=naturalness,
        )
    for clip, (_label, _nat, where) in sorted(clips.items()):
        if clip not in found:
            out.problem(where, f"no audio {clip}.wav under session*/")


def main(argv: list[str] | None = None) -> int:
    return run(CORPUS, scan, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
