"""Wearer-detection benchmark: hearing the child who wears the microphone.

    python bench/bench_wearer.py [--quick] [--wearers N] [--skip-baselines] [--skip-memory]
                                 [--robust] [--cache NPZ]

Test set (``bench/playroom.py``): REPORT speakers only (none of them in the
wearer gate's training data), each about 200 s of utterances with 0.2-3 s
pauses, in a quiet room, pink noise at 20 and 10 dB, background talkers of
the other corpora without pause 20, 15 and 10 dB below the wearer (plus
pink noise 25 dB down), and intermittent talkers 15 dB down; 8 kHz and
telephone-band copies of three of them; three-microphone cross-talk scenes.
Side by side: the listener (GMM VAD + wearer gate, as ``ser-segment``
runs it), the GMM VAD alone, a two-Gaussian log-energy VAD fitted per
recording, webrtcvad (its best mode on the table) and Silero VAD (those two
with the bench extras).  Frame F1 at 20 ms and utterance F1 (one-to-one,
IoU >= 0.5 after the 0.5 s / 1 s segmenter rules, truth and predictions
alike).  Exits 1 when a goal is missed:

* talkers 15 dB: utterance F1 >= 0.85, frame F1 >= 0.90; talkers 10 dB:
  utterance F1 >= 0.75;
* quiet, pink 20 dB, pink 10 dB: frame F1 >= 0.95, utterance F1 >= 0.88;
* 8 kHz / telephone copies: utterance F1 within 0.05 of the 16 kHz original;
* the same decisions at -30 and +30 dB of gain;
* cross-talk: >= 95 % of utterances attributed to the right child (the
  wearer's where they speak in a third of it or more, else the child who speaks
  most of it), and >= 95 % of every child's kept utterances the child's own;
* VAD + wearer gate + segmenter RTF <= 0.0005 CPU time on one core; peak RSS
  of ``ser-segment`` flat in file length (2 h within 20 MB of 10 min).

``--robust`` adds a table without goals, for rooms the scenes above leave out:
background talkers heard through a reverberant room (RT60 0.5 s; the lapel
microphone hears its wearer dry) and child-like wearers (pitch and formants
raised 5 semitones), for up to 4 of the wearers.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"  # "on one core": set before numpy loads BLAS

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import playroom as pr  # noqa: E402
from bench import vad_testset as vt  # noqa: E402
from bench.bench_vad import (  # noqa: E402
    frame_f1,
    rss_short_and_long,
    silero_frames,
    utterance_f1,
    webrtc_frames,
)
from ser import segment, vad  # noqa: E402
from ser.listen import Listener, bandwidth  # noqa: E402
from ser.listen.crosstalk import CrossTalk  # noqa: E402

FRAME = vad.FRAME
GOAL_RTF = 0.0005
GOAL_MEM_MB = 20.0
BAND_COPIES = (("quiet", "8k"), ("pink 10 dB", "8k"), ("talkers 15 dB", "8k"),
               ("quiet", "telephone"))


def two_gaussian(y: np.ndarray, iters: int = 30) -> np.ndarray:
    """The classic baseline: a two-component 1-D GMM of frame log-energy per recording
    (EM, whole file), speech where the louder component is the more probable."""
    n = vad.n_frames(len(y))
    pad = np.zeros(n * FRAME, np.float64)
    pad[:len(y)] = y
    x = 10 * np.log10((pad.reshape(n, FRAME) ** 2).mean(axis=1) + 1e-12)
    mu = np.percentile(x, [20, 80]).astype(float)
    sd = np.array([x.std(), x.std()]) / 2 + 1e-3
    w = np.array([0.5, 0.5])
    for _ in range(iters):
        ll = -0.5 * ((x[:, None] - mu) / sd) ** 2 - np.log(sd) + np.log(w)
        r = np.exp(ll - ll.max(axis=1, keepdims=True))
        r /= r.sum(axis=1, keepdims=True)
        nk = r.sum(axis=0) + 1e-9
        w = nk / n
        mu = (r * x[:, None]).sum(axis=0) / nk
        sd = np.sqrt((r * (x[:, None] - mu) ** 2).sum(axis=0) / nk) + 1e-3
    ll = -0.5 * ((x[:, None] - mu) / sd) ** 2 - np.log(sd) + np.log(w)
    return ll[:, int(np.argmax(mu))] > ll[:, int(np.argmin(mu))]


def rtf(listener: Listener, y: np.ndarray, repeats: int = 3) -> float:
    """CPU-time real-time factor of streaming listener + segmenter, best of repeats."""
    best = np.inf
    for _ in range(repeats):
        c0 = time.process_time()
        s = listener.stream()
        seg = segment.StreamSegmenter()
        for i in range(0, len(y), 16000 * 10):
            seg.push(s.push(y[i:i + 16000 * 10]))
        seg.push(s.flush())
        seg.flush()
        best = min(best, time.process_time() - c0)
    return best / (len(y) / 16000)


def owner_of(u: segment.Utterance, mic: int, labels: list[np.ndarray]) -> int | None:
    """Whose utterance is it: the wearer's where they speak in a third of it or more
    (the others' talk at the same moment is overlap), else the child whose speech
    covers most of it (None: nobody's)."""
    a, b = int(round(u.start / 0.02)), int(round(u.end / 0.02))
    cover = [float(lab[a:b].mean()) if b > a else 0.0 for lab in labels]
    if cover[mic] >= 1 / 3:
        return mic
    return int(np.argmax(cover)) if max(cover) > 0 else None


def crosstalk_scores(scenes, listener: Listener) -> tuple[float, float, int]:
    """(share attributed right, share of kept utterances that are the mic's own, count)."""
    right = total = kept = own = 0
    for sc in scenes:
        ct = CrossTalk()
        for i, y in enumerate(sc.mics):
            ct.add(str(i))
            ct.push(str(i), y)
        for i, y in enumerate(sc.mics):
            for u in segment.segment(listener.decide(y)):
                truth = owner_of(u, i, sc.labels)
                if truth is None:
                    continue
                a = ct.attribute(str(i), u.start, u.end)
                total += 1
                right += int(a.owner == str(truth))
                if not a.crosstalk:
                    kept += 1
                    own += int(truth == i)
    return right / max(1, total), own / max(1, kept), total


def decisions(method: str, y: np.ndarray, listener: Listener, anyone: Listener) -> np.ndarray:
    """One method's frame decisions: listener, gmm-vad, 2-gauss, silero or webrtcN."""
    if method == "listener":
        return listener.decide(y)
    if method == "gmm-vad":
        return anyone.decide(y)
    if method == "2-gauss":
        return two_gaussian(y)
    if method == "silero":
        return silero_frames(y)
    return webrtc_frames(y, int(method[-1]))


def robustness_scenes(n_wearers: int, seconds: float) -> list[pr.Scene]:
    """Rooms the goals do not cover, for the first ``n_wearers`` REPORT wearers: the
    background talkers heard through a reverberant room (RT60 0.5 s, the wearer's
    lapel microphone hears the wearer dry), and the wearer's voice made child-like."""
    rev = [pr.Condition("talkers 15 dB, RT60 0.5 s", "continuous", 15.0, noise_db=25.0,
                        reverb=0.5),
           pr.Condition("intermittent 15, RT60 0.5", "intermittent", 15.0, noise_db=25.0,
                        reverb=0.5)]
    child = [c for c in pr.report_conditions() if c.name in ("quiet", "pink 10 dB",
                                                              "talkers 15 dB")]
    out = pr.build_scenes(vt.data_root(), pr.REPORT, n_wearers, seconds=seconds, conditions=rev)
    for sc in pr.build_scenes(vt.data_root(), pr.REPORT, n_wearers, seconds=seconds,
                              conditions=child, pitch_steps=5.0):
        out.append(pr.Scene(f"child-like, {sc.name}", sc.wearer, sc.y, sc.labels))
    return out


def robust_table(listener: Listener, anyone: Listener, methods: list[str], n_wearers: int,
                 seconds: float, webrtc_mode: int = 3) -> None:
    scenes = robustness_scenes(n_wearers, seconds)
    scores = defaultdict(list)
    for sc in scenes:
        for m in methods:
            d = decisions(m if m != "webrtc" else f"webrtc{webrtc_mode}", sc.y, listener, anyone)
            scores[sc.name, m].append((frame_f1(d, sc.labels), utterance_f1(d, sc.labels)))
    print(f"\nrobustness (no goals; {n_wearers} REPORT wearers): frame F1 / utterance F1")
    head = f"{'condition':27s} | " + " | ".join(f"{m:>11s}" for m in methods)
    print(head)
    print("-" * len(head))
    for name in dict.fromkeys(sc.name for sc in scenes):
        means = [np.mean(scores[name, m], axis=0) for m in methods]
        cells = [f"{f:.3f}/{u:.3f}" for f, u in means]
        print(f"{name:27s} | " + " | ".join(cells))


def load_or_build(cache: str | None, n_wearers: int, seconds: float) -> list[pr.Scene]:
    if cache and Path(cache).is_file():
        with np.load(cache, allow_pickle=False) as z:
            if int(z["n_wearers"]) == n_wearers and float(z["seconds"]) == seconds:
                return [pr.Scene(str(n), str(w), z[f"y{i}"], z[f"l{i}"])
                        for i, (n, w) in enumerate(zip(z["names"], z["wearers"]))]
    scenes = pr.build_scenes(vt.data_root(), pr.REPORT, n_wearers, seconds=seconds)
    if cache:
        arrays = {f"y{i}": s.y for i, s in enumerate(scenes)}
        arrays.update({f"l{i}": s.labels for i, s in enumerate(scenes)})
        np.savez(cache, names=np.array([s.name for s in scenes]),
                 wearers=np.array([s.wearer for s in scenes]), n_wearers=n_wearers,
                 seconds=seconds, **arrays)
    return scenes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 wearers, 120 s each, 2 scenes")
    ap.add_argument("--wearers", type=int, default=8)
    ap.add_argument("--skip-baselines", action="store_true", help="no webrtcvad / Silero")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--robust", action="store_true",
                    help="also rooms the goals do not cover: reverberant background talkers "
                    "(RT60 0.5 s) and child-like wearers (+5 semitones), reported without goals")
    ap.add_argument("--cache", metavar="NPZ", help="keep the built scenes in this file and "
                    "reuse them when it exists (the scenes are deterministic)")
    args = ap.parse_args(argv)
    have_extras = all(importlib.util.find_spec(m) for m in ("webrtcvad", "silero_vad"))
    if not args.skip_baselines and not have_extras:
        print("bench_wearer: webrtcvad and Silero need the bench extras "
              "(pip install -e '.[bench]'); run with --skip-baselines to leave them out",
              file=sys.stderr)
        return 2
    n_wearers, seconds = (3, 120.0) if args.quick else (args.wearers, 200.0)
    t0 = time.time()
    scenes = load_or_build(args.cache, n_wearers, seconds)
    listener, anyone = Listener(), Listener(wearer=False)
    narrow = Listener(vad.GMMVad.default(narrow=True))
    print(f"{len(scenes)} scenes of {n_wearers} REPORT wearers "
          f"({', '.join(sorted({s.wearer for s in scenes}))}), built in {time.time() - t0:.0f} s; "
          f"listener look-ahead {listener.lookahead_seconds * 1000:.0f} ms", flush=True)

    methods = ["listener", "gmm-vad", "2-gauss"]
    if not args.skip_baselines:
        methods += [f"webrtc{m}" for m in range(4)] + ["silero"]
    scores = defaultdict(list)  # (condition, method) -> [(frame, utt)]
    gain_changed = gain_frames = 0
    band = defaultdict(list)  # (condition, kind) -> [(utt 16k, utt copy)]
    for sc in scenes:
        for m in methods:
            d = decisions(m, sc.y, listener, anyone)
            scores[sc.name, m].append((frame_f1(d, sc.labels), utterance_f1(d, sc.labels)))
            if m == "listener":
                base = d
        if sc.name in ("quiet", "talkers 15 dB"):
            for g in (-30.0, 30.0):
                dg = listener.decide(sc.y * np.float32(10 ** (g / 20)))
                gain_changed += int(np.sum(dg != base))
                gain_frames += len(base)
        for name, kind in BAND_COPIES:
            if sc.name == name:
                yb = vt.band_limit(sc.y, kind)
                lb = narrow if bandwidth.detect(yb).narrow else listener
                band[name, kind].append((scores[sc.name, "listener"][-1][1],
                                         utterance_f1(lb.decide(yb), sc.labels)))
    # webrtcvad: its best mode over the whole table
    if not args.skip_baselines:
        best = max(range(4), key=lambda k: np.mean([v[1] for (c, m), vs in scores.items()
                                                     if m == f"webrtc{k}" for v in vs]))
        for c in {c for c, _ in scores}:
            scores[c, "webrtc"] = scores[c, f"webrtc{best}"]
        methods = ["listener", "gmm-vad", "2-gauss", "webrtc", "silero"]
        print(f"webrtcvad: mode {best} (best mean utterance F1)")

    failures = []
    goals = {"talkers 15 dB": (0.90, 0.85), "talkers 10 dB": (None, 0.75),
             "quiet": (0.95, 0.88), "pink 20 dB": (0.95, 0.88), "pink 10 dB": (0.95, 0.88)}
    print("\nframe F1 / utterance F1, mean over wearers")
    head = f"{'condition':19s} | " + " | ".join(f"{m:>11s}" for m in methods) + " | goal"
    print(head)
    print("-" * len(head))
    for name in (room.name for room in pr.report_conditions()):
        cells = []
        for m in methods:
            f, u = np.mean(scores[name, m], axis=0)
            cells.append(f"{f:.3f}/{u:.3f}")
        notes = []
        f, u = np.mean(scores[name, "listener"], axis=0)
        gf, gu = goals.get(name, (None, None))
        for what, val, need in (("frame", f, gf), ("utt", u, gu)):
            if need is not None:
                ok = val >= need
                notes.append(f"{what}>={need:.2f} {'ok' if ok else 'MISSED'}")
                if not ok:
                    failures.append(f"{name}: {what} F1 {val:.3f} < {need:.2f}")
        print(f"{name:19s} | " + " | ".join(cells) + " | " + ", ".join(notes))

    print("\nband-limited copies (listener; utterance F1 16 kHz -> copy)")
    for (name, kind), vals in band.items():
        a, b = np.mean(vals, axis=0)
        ok = b >= a - 0.05
        print(f"  {name:15s} {kind:9s} {a:.3f} -> {b:.3f} {'ok' if ok else 'MISSED'}")
        if not ok:
            failures.append(f"{kind} copy of {name}: {b:.3f} vs {a:.3f}")
    ok = gain_changed == 0
    print(f"\ngain -30 / +30 dB: {gain_changed} of {gain_frames} decisions changed "
          f"{'ok' if ok else 'MISSED'}")
    if not ok:
        failures.append(f"gain changes {gain_changed} decisions")

    xt = pr.build_crosstalk(vt.data_root(), pr.REPORT, 2 if args.quick else 4,
                            seconds=90.0 if args.quick else 120.0)
    right, purity, n_utt = crosstalk_scores(xt, listener)
    ok = right >= 0.95 and purity >= 0.95
    print(f"cross-talk: {n_utt} utterances on {3 * len(xt)} microphones, {100 * right:.1f} % "
          f"attributed to the right child, kept utterances {100 * purity:.1f} % the wearer's "
          f"{'ok' if ok else 'MISSED'}")
    if not ok:
        failures.append(f"cross-talk: {100 * right:.1f} % right, {100 * purity:.1f} % own")

    clean = scenes[0].y
    long = np.tile(clean, int(np.ceil(600 * 16000 / len(clean))))[:600 * 16000]
    r, r_vad = rtf(listener, long), rtf(anyone, long)
    ok = r <= GOAL_RTF
    print(f"RTF listener + segmenter, one thread, 10 min: {r:.6f} CPU time (VAD alone "
          f"{r_vad:.6f}; load average {os.getloadavg()[0]:.1f}) (goal <= {GOAL_RTF}) "
          f"{'ok' if ok else 'MISSED'}")
    if not ok:
        failures.append(f"RTF {r:.6f} > {GOAL_RTF}")
    if args.robust:
        robust_table(listener, anyone, methods, min(4, n_wearers), seconds,
                     best if not args.skip_baselines else 3)
    if not args.skip_memory:
        base = next(s.y for s in scenes if s.name == "talkers 15 dB")
        (m_short, _), (m_long, _) = rss_short_and_long(base, 2.0)
        ok = m_long <= m_short + GOAL_MEM_MB
        print(f"ser-segment peak RSS: 10 min {m_short:.1f} MB, 2 h {m_long:.1f} MB "
              f"{'ok' if ok else 'MISSED'}")
        if not ok:
            failures.append(f"memory grows {m_long - m_short:.1f} MB")
    if failures:
        print("\nGOALS MISSED:\n  " + "\n  ".join(failures))
        return 1
    print("\nall goals met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
