"""Session streams of held-out speakers: a model end to end against the median-F0 split.

A child's session is one microphone, one speaker, a few minutes: utterances of
both arousal classes with pauses between them. This bench builds such
recordings from speakers the model never heard (corpora it was not trained on,
or speakers its training excluded), 150-250 s each, with 1-5 s pauses over a
faint noise floor, quiet and under pink noise at 15 dB SNR, and runs each file
through the chain ``ser-infer`` runs (GMM VAD -> segmenter -> features ->
runtime, one file = one stream, causal).

The untrained baseline splits each recording's detected utterances at the
median of their mean F0 (voiced active frames of ``ser.features``): the upper
half is high. It looks at the whole recording, so it is not causal, and it
assumes the classes are balanced; it needs no training data at all, which is
why a model should beat it. Both are scored on the same detected utterances:
each true utterance takes the answer of the detection that overlaps it most
(a missed one counts as wrong for both), UA per recording.

Speakers are split in two halves, alternately per corpus: ``tune`` for choosing
the runtime's stream settings, ``report`` for the figures (``--speakers``).
Goals (issue 21), on the speakers measured: mean UA at least the split's + 0.05,
and no recording more than 0.05 below its split's; exit 1 when missed.

    python bench/bench_sessions.py [--model M] [--data-root ROOT] [--speakers report]
        [--set normalization.KEY=VALUE] [--max-per-corpus 8] [--conditions quiet,pink]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ser import audio, features, manifest  # noqa: E402
from ser.errors import cli_guard  # noqa: E402
from ser.pitch_rank import mean_f0  # noqa: E402

SR = audio.SR
BENCH_CORPORA = ("ased", "emotiontts")
MIN_SECONDS, MAX_SECONDS = 150.0, 250.0
PAUSE = (1.0, 5.0)
NOISE_FLOOR = 1e-4
PINK_SNR_DB = 15.0
MARGIN = 0.05  # the issue's: + 0.05 on average, no speaker 0.05 below
HEARD_SECONDS = 60.0  # "once about 60 s of a speaker's speech has been heard"


def _seed(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


def trained_on(model) -> tuple[set[str], set[str]]:
    """Corpora and excluded speakers of the model's training config (what it heard)."""
    cfg = model.config.get("training", {})
    cfg = json.loads(cfg) if isinstance(cfg, str) else cfg
    data = cfg.get("config", {}).get("data", {})
    corpora = {Path(p).stem for p in data.get("train", [])}
    return corpora, set(data.get("exclude_speakers") or [])


def bench_speakers(root: Path | None) -> dict[str, list[tuple[dict, Path]]]:
    """speaker -> labelled (row, audio path) of every bench-corpus speaker."""
    out: dict[str, list] = {}
    for corpus in BENCH_CORPORA:
        path = REPO / "data_manifests" / f"{corpus}.jsonl"
        rows = [r for r in manifest.read(path) if r["arousal"] in ("high", "low")]
        for row, p in zip(rows, manifest.resolve_all(rows, path, root), strict=True):
            out.setdefault(row["speaker"], []).append((row, p))
    return out


def heard(model, speaker: str) -> bool:
    """Whether the model's training heard this bench speaker (its corpus, not excluded)."""
    corpora, excluded = trained_on(model)
    return speaker.split("_")[0] in corpora and speaker not in excluded


def halves(speakers: dict[str, list]) -> dict[str, list[str]]:
    """Every bench speaker with a usable recording, alternately per corpus into the
    ``tune`` and ``report`` halves. The halves do not depend on the model, so a model
    trained on these corpora holds out the report half (``data.exclude_speakers``)
    and is scored on the very speakers the three-corpus model was."""
    out: dict[str, list[str]] = {"tune": [], "report": [], "all": []}
    for corpus in BENCH_CORPORA:
        eligible = [s for s in sorted(speakers) if s.startswith(corpus + "_")
                    and plan(speakers[s], s) is not None]
        out["tune"] += eligible[0::2]
        out["report"] += eligible[1::2]
        out["all"] += eligible
    return out


def plan(clips: list[tuple[dict, Path]], speaker: str) -> list[tuple[dict, Path, float]] | None:
    """The speaker's clips in a fixed shuffled order, each with the pause before it,
    up to MAX_SECONDS; None where the speaker has too little speech or one class only."""
    rng = np.random.default_rng(_seed(speaker))
    order = [clips[i] for i in rng.permutation(len(clips))]
    out, total = [], 1.0
    for row, path in order:
        pause = float(rng.uniform(*PAUSE))
        if total + pause + row["duration"] > MAX_SECONDS:
            break
        out.append((row, path, pause))
        total += pause + row["duration"]
    if total < MIN_SECONDS or len({r["arousal"] for r, _, _ in out}) < 2:
        return None
    return out


def pink(n: int, rng) -> np.ndarray:
    """Pink (1/f power) noise of unit RMS."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    y = np.fft.irfft(spectrum / np.sqrt(f), n)
    return (y / np.sqrt(np.mean(y**2))).astype(np.float32)


def build(speaker: str, clips, condition: str, out: Path) -> list[tuple[float, float, str]]:
    """Write one recording; returns its true utterances (start, end, arousal)."""
    rng = np.random.default_rng(_seed(speaker + condition))
    parts, truth, t = [np.zeros(SR, np.float32)], [], 1.0
    for row, path, pause in clips:
        y = audio.load(path)
        parts += [np.zeros(int(pause * SR), np.float32), y]
        t += int(pause * SR) / SR
        truth.append((t, t + len(y) / SR, row["arousal"]))
        t += len(y) / SR
    parts.append(np.zeros(SR, np.float32))
    y = np.concatenate(parts)
    y += rng.normal(0, NOISE_FLOOR, len(y)).astype(np.float32)
    if condition == "pink":
        speech = np.concatenate([y[int(a * SR):int(b * SR)] for a, b, _ in truth])
        level = np.sqrt(np.mean(speech**2)) / 10 ** (PINK_SNR_DB / 20)
        y += level * pink(len(y), rng)
    sf.write(out, np.clip(y, -1, 1), SR, subtype="PCM_16")
    return truth


def f0_split(segments: list[np.ndarray]) -> np.ndarray:
    """1 (high) where a detected utterance's mean F0 is above the recording's median."""
    f0 = np.array([mean_f0(features.extract(y)) for y in segments])
    median = np.nanmedian(f0) if np.isfinite(f0).any() else 0.0
    return (np.nan_to_num(f0, nan=median) > median).astype(float)


def score(truth, detected, answers, heard_from: float = 0.0) -> tuple[float, int]:
    """UA over the true utterances that start after ``heard_from`` s of speech was heard,
    each taking the answer of its most-overlapping detection; and the missed count."""
    heard, correct = 0.0, {"high": [], "low": []}
    missed = 0
    for a, b, label in truth:
        if heard >= heard_from:
            overlap = [max(0.0, min(b, e) - max(a, s)) for s, e in detected]
            best = int(np.argmax(overlap)) if overlap else -1
            if best < 0 or overlap[best] <= 0:
                missed += 1
                correct[label].append(False)
            else:
                correct[label].append((answers[best] >= 0.5) == (label == "high"))
        heard += b - a
    recalls = [np.mean(v) for v in correct.values() if v]
    return float(np.mean(recalls)), missed


def classify(recognizer, segments) -> np.ndarray:
    """P(high) of each detected utterance in order, with one fresh stream: the same
    per-utterance step (features, running statistics, model, the stream's pitch rank)
    as the end-to-end run."""
    stream = recognizer.stream()
    return np.array([stream.classify(y, 0.0).p_high for y in segments])


def load_model(path, sets):
    """The model, with ``section.key=value`` overrides of its config (exploration)."""
    from ser.runtime import DEFAULT_MODEL, ArousalModel

    if not sets:
        return ArousalModel.load(path)
    with np.load(path or DEFAULT_MODEL, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    arrays.pop("format")
    for assignment in sets:
        key, value = assignment.split("=", 1)
        section, name = key.split(".", 1)
        try:
            parsed = json.loads(value)
        except ValueError:  # a bare word: a string setting such as stream_answer=file
            parsed = value
        config.setdefault(section, {})[name] = parsed
    return ArousalModel(config, arrays, str(path))


@cli_guard("bench_sessions")
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="exported .npz (default: the shipped model)")
    p.add_argument("--data-root", type=Path, default=None,
                   help="the folder holding ased/ and emotiontts/ (default: $SER_DATA_ROOT)")
    p.add_argument("--speakers", choices=("tune", "report", "all"), default="report")
    p.add_argument("--max-per-corpus", type=int, default=8, help="speakers per corpus and half")
    p.add_argument("--conditions", default="quiet,pink")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override the model's config, e.g. normalization.prior_frames=1000")
    p.add_argument("--json", type=Path, help="write every recording's figures here")
    p.add_argument("--cache", type=Path, help="keep the recordings and their detected utterances "
                   "here and reuse them: variants of the model then rerun only the per-utterance "
                   "step (features, statistics, model) on the same segments")
    args = p.parse_args(argv)

    from ser.recognize import Recognizer

    model = load_model(args.model, args.set)
    recognizer = Recognizer(args.model)
    recognizer.model = model
    speakers = bench_speakers(args.data_root)
    chosen = []
    for corpus in BENCH_CORPORA:
        unheard = [s for s in halves(speakers)[args.speakers]
                   if s.startswith(corpus + "_") and not heard(model, s)]
        chosen += unheard[: args.max_per_corpus]
    if not chosen:
        print("bench_sessions: no held-out speaker with 150 s of both classes in the "
              f"{args.speakers} half (are the ased/emotiontts corpora under the data root, "
              "and did the model's training leave them out?)", file=sys.stderr)
        return 2
    conditions = [c for c in args.conditions.split(",") if c]
    rows = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.cache or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for speaker in chosen:
            clips = plan(speakers[speaker], speaker)
            for condition in conditions:
                wav = folder / f"{speaker}-{condition}.wav"
                kept = folder / f"{speaker}-{condition}.json"
                if args.cache and kept.exists():
                    record = json.loads(kept.read_text())
                    truth, detected = record["truth"], record["detected"]
                    y = audio.load(wav)
                    segments = [y[round(s * SR):round(e * SR)] for s, e in detected]
                    p_model = classify(recognizer, segments)
                else:
                    truth = build(speaker, clips, condition, wav)
                    result = recognizer.recognize_file(wav)  # end to end, one file = one stream
                    y = audio.load(wav)
                    detected = [(u.start, u.end) for u in result.utterances]
                    segments = [y[round(s * SR):round(e * SR)] for s, e in detected]
                    p_model = np.array([u.p_high for u in result.utterances])
                    kept.write_text(json.dumps({"truth": truth, "detected": detected}))
                p_f0 = f0_split(segments)
                ua, missed = score(truth, detected, p_model)
                ua_f0, _ = score(truth, detected, p_f0)
                late, _ = score(truth, detected, p_model, HEARD_SECONDS)
                late_f0, _ = score(truth, detected, p_f0, HEARD_SECONDS)
                rows.append({"speaker": speaker, "condition": condition,
                             "seconds": round(len(y) / SR, 1), "utterances": len(truth),
                             "detected": len(detected), "missed": missed,
                             "high": sum(t[2] == "high" for t in truth),
                             "ua": ua, "ua_f0": ua_f0, "ua_after_60s": late,
                             "ua_f0_after_60s": late_f0})
    seconds = time.perf_counter() - started

    print(f"{'speaker':<16} {'cond':<5} {'s':>5} {'utt':>4} {'high':>4} {'miss':>4} "
          f"{'UA':>6} {'F0':>6} {'diff':>6} {'UA>60s':>7} {'F0>60s':>7}")
    for r in rows:
        print(f"{r['speaker']:<16} {r['condition']:<5} {r['seconds']:>5.0f} {r['utterances']:>4} "
              f"{r['high']:>4} {r['missed']:>4} {r['ua']:>6.3f} {r['ua_f0']:>6.3f} "
              f"{r['ua'] - r['ua_f0']:>+6.3f} {r['ua_after_60s']:>7.3f} {r['ua_f0_after_60s']:>7.3f}")
    ua = np.mean([r["ua"] for r in rows])
    ua_f0 = np.mean([r["ua_f0"] for r in rows])
    worst = min(r["ua"] - r["ua_f0"] for r in rows)
    late = np.mean([r["ua_after_60s"] for r in rows])
    late_f0 = np.mean([r["ua_f0_after_60s"] for r in rows])
    mean_ok = ua >= ua_f0 + MARGIN
    worst_ok = worst >= -MARGIN
    print(f"\n{len(chosen)} held-out speakers ({args.speakers}), {len(rows)} recordings, "
          f"{seconds:.0f} s; model {args.model or 'shipped'} {' '.join(args.set)}")
    print(f"mean UA {ua:.3f} against the median-F0 split {ua_f0:.3f} "
          f"({ua - ua_f0:+.3f}; goal >= +{MARGIN}): {'met' if mean_ok else 'MISSED'}")
    print(f"worst recording {worst:+.3f} against its split (goal >= -{MARGIN}): "
          f"{'met' if worst_ok else 'MISSED'}")
    print(f"after {HEARD_SECONDS:.0f} s heard: UA {late:.3f} against {late_f0:.3f} ({late - late_f0:+.3f})")
    for condition in conditions:
        part = [r for r in rows if r["condition"] == condition]
        print(f"  {condition}: UA {np.mean([r['ua'] for r in part]):.3f} "
              f"F0 split {np.mean([r['ua_f0'] for r in part]):.3f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "sets": args.set, "model": args.model},
                                        indent=1) + "\n")
    return 0 if mean_ok and worst_ok else 1


if __name__ == "__main__":
    sys.exit(main())
