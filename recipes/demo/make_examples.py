"""Assemble the bundled demo sessions (ser/assets/examples/) from RAVDESS clips.

Three children's "lapel microphones" for the paper's problem (c1, c2, c3),
each one RAVDESS actor's voice: clips separated by quiet gaps, as a child
talks now and then during play. The story the demo tells:

* c1 ("bordering boredom" in the paper) starts lively (happy, surprised) and
  drifts to low arousal (sad, calm, neutral): the planner should notice and
  choose improve-boredom before the task goes on;
* c2 ("very happy") stays high (happy, angry, surprised, strong intensity);
* c3 ("satisfied but not very active") is mixed.

Run from the repository root:

    python recipes/demo/make_examples.py [--data-root ../shared/corpora] [--agree]

``--agree`` runs the shipped recogniser on the candidate clips and, for each
slot, takes the first variant (statement, repetition, intensity) that it
classifies as the slot's arousal, so the demo shows the loop rather than the
classifier's errors; without it the first variant is taken. Writes 16 kHz mono
FLAC (c1.flac ...), sessions.json (which clip lies where, with its labels) and
ATTRIBUTION.md. RAVDESS is CC BY-NC-SA 4.0: the clips keep that licence.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import soundfile as sf

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "ser" / "assets" / "examples"
SR = 16000
EMOTIONS = {"01": "neutral", "02": "calm", "03": "happy", "04": "sad", "05": "angry",
            "06": "fearful", "07": "disgust", "08": "surprised"}
HIGH = {"happy", "angry", "fearful", "surprised"}
CODES = {v: k for k, v in EMOTIONS.items()}

#: child -> (RAVDESS actor, [(emotion, gap before the clip in seconds), ...])
SESSIONS = {
    "c1": (2, [("happy", 1.0), ("surprised", 2.0), ("sad", 3.0), ("calm", 2.5),
               ("sad", 2.0), ("neutral", 3.0), ("sad", 2.5), ("calm", 3.0), ("sad", 2.5)]),
    "c2": (4, [("happy", 1.5), ("angry", 3.0), ("surprised", 2.5), ("happy", 3.5),
               ("neutral", 3.0), ("angry", 3.0), ("happy", 4.0)]),
    "c3": (6, [("calm", 2.0), ("happy", 3.0), ("neutral", 3.5), ("surprised", 3.0),
               ("fearful", 3.5), ("calm", 3.0), ("happy", 3.0)]),
}
TAIL_SECONDS = 2.0
NOISE_RMS = 3e-5  # a faint noise floor in the gaps (a real microphone is never digitally silent)


def variants(actor: int, emotion: str, used: set[str]):
    """Candidate files for one slot, strong intensity first for high arousal."""
    intensities = ["02", "01"] if emotion in HIGH else ["01", "02"]
    if emotion == "neutral":
        intensities = ["01"]
    for intensity in intensities:
        for statement in ("01", "02"):
            for rep in ("01", "02"):
                name = f"03-01-{CODES[emotion]}-{intensity}-{statement}-{rep}-{actor:02d}.flac"
                if name not in used:
                    yield f"Actor_{actor:02d}/{name}"


def pick(root: Path, actor: int, emotion: str, used: set[str], recognizer) -> str:
    want = "high" if emotion in HIGH else "low"
    first = None
    for rel in variants(actor, emotion, used):
        if not (root / rel).exists():
            continue
        first = first or rel
        if recognizer is None:
            return rel
        result = recognizer.recognize_file(root / rel, segment="none")
        if result.utterances and result.utterances[0].arousal == want:
            return rel
    if first is None:
        raise SystemExit(f"no RAVDESS clip for actor {actor}, {emotion} under {root}")
    return first


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-root", type=Path, default=Path(os.environ.get(
        "SER_DATA_ROOT", REPO.parent / "shared" / "corpora")))
    parser.add_argument("--agree", action="store_true",
                        help="prefer clips the shipped recogniser labels as intended")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    root = args.data_root / "ravdess"
    recognizer = None
    if args.agree:
        from ser.recognize import Recognizer

        recognizer = Recognizer.from_pretrained()
    rng = np.random.default_rng(20170101)
    args.out.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for child, (actor, slots) in SESSIONS.items():
        used: set[str] = set()
        pieces, clips, t = [], [], 0.0
        for emotion, gap in slots:
            pieces.append((NOISE_RMS * rng.standard_normal(int(gap * SR))).astype(np.float32))
            t += gap
            rel = pick(root, actor, emotion, used, recognizer)
            used.add(Path(rel).name)
            y, sr = sf.read(root / rel, dtype="float32")
            if sr != SR or y.ndim != 1:
                raise SystemExit(f"{rel}: expected 16 kHz mono, got {sr} Hz, {y.ndim} dims")
            pieces.append(y)
            clips.append({"file": f"ravdess/{rel}", "emotion": emotion,
                          "arousal": "high" if emotion in HIGH else "low",
                          "start": round(t, 3), "end": round(t + len(y) / SR, 3)})
            t += len(y) / SR
        pieces.append((NOISE_RMS * rng.standard_normal(int(TAIL_SECONDS * SR))).astype(np.float32))
        audio = np.clip(np.concatenate(pieces), -1.0, 1.0)
        path = args.out / f"{child}.flac"
        sf.write(path, audio, SR, format="FLAC", subtype="PCM_16")
        manifest[child] = {"actor": actor, "duration": round(len(audio) / SR, 3), "clips": clips}
        print(f"{path.relative_to(REPO) if path.is_relative_to(REPO) else path}: "
              f"{len(audio) / SR:.1f} s, {len(clips)} clips, {path.stat().st_size / 1024:.0f} KiB")
    (args.out / "sessions.json").write_text(json.dumps(manifest, indent=1) + "\n")
    lines = [
        "# Demo audio: attribution and licence",
        "",
        "The files `c1.flac`, `c2.flac` and `c3.flac` are assembled by",
        "`recipes/demo/make_examples.py` from clips of the Ryerson Audio-Visual Database of",
        "Emotional Speech and Song (RAVDESS), separated by a faint synthetic noise floor.",
        "`sessions.json` lists every clip, where it lies in each file and its acted emotion.",
        "",
        "Livingstone SR, Russo FA (2018) The Ryerson Audio-Visual Database of Emotional Speech",
        "and Song (RAVDESS): A dynamic, multimodal set of facial and vocal expressions in North",
        "American English. PLoS ONE 13(5): e0196391. https://doi.org/10.1371/journal.pone.0196391",
        "",
        "Licence: Creative Commons Attribution-NonCommercial-ShareAlike 4.0 International",
        "(CC BY-NC-SA 4.0), https://creativecommons.org/licenses/by-nc-sa/4.0/. These derived",
        "files are distributed under the same licence. Changes: clips concatenated with gaps;",
        "already converted to 16 kHz mono by the project's corpus copy.",
        "",
        "| child | RAVDESS actor | clips (acted emotion) |",
        "|---|---|---|",
    ]
    for child, info in manifest.items():
        emotions = ", ".join(c["emotion"] for c in info["clips"])
        lines.append(f"| {child} | Actor_{info['actor']:02d} | {emotions} |")
    (args.out / "ATTRIBUTION.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
