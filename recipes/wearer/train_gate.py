"""Fit the shipped wearer gate: playroom scenes -> ser/assets/wearer_gate.npz.

    python recipes/wearer/train_gate.py [--out PATH] [--seconds 200] [--seed 3]

Steps: build playroom scenes (``bench/playroom.py``) for every TUNE speaker
as the wearer, in 14 rooms drawn at random (no talkers, or continuous or
intermittent background talkers 6-25 dB down, of any corpus but never the
wearer; pink or white noise 8-50 dB down), each at a random overall gain; run the shipped GMM VAD; describe
every frame (``ser.listen.levels``); fit a one-hidden-layer network
(scikit-learn) on the VAD's speech frames to tell the wearer's frames from
the rest.  The REPORT speakers, on which ``bench/bench_wearer.py`` reports,
are never used.  The .npz holds only arrays (no pickle).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench import playroom as pr  # noqa: E402
from bench import vad_testset as vt  # noqa: E402
from ser import vad  # noqa: E402
from ser.listen import levels  # noqa: E402
from ser.listen.wearer import DEFAULT_MODEL, WearerGate, with_lags  # noqa: E402

HIDDEN = 32
ROOMS = 14  # random rooms per wearer (bench/playroom.training_conditions)
LAGS = (5, 10, 20, 40)  # frames: 0.1-0.8 s of the past
MAX_FRAMES = 400_000


def training_frames(seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    scenes = pr.build_scenes(vt.data_root(), pr.TUNE, n_wearers=len(pr.TUNE), seed=seed,
                             seconds=seconds, per_wearer=ROOMS, other_corpora=False)
    model = vad.GMMVad.default()
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for sc in scenes:
        y = sc.y * np.float32(10 ** (rng.uniform(-30, 0) / 20))
        d = model.decide(y)
        n = min(len(d), len(sc.labels))
        rows = with_lags(levels.descriptors(y, d), LAGS)[:n]
        keep = d[:n]
        xs.append(rows[keep])
        ys.append(sc.labels[:n][keep])
    return np.concatenate(xs), np.concatenate(ys)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_MODEL))
    ap.add_argument("--seconds", type=float, default=150.0, help="per scene")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    from sklearn.neural_network import MLPClassifier

    t0 = time.time()
    x, y = training_frames(args.seconds, args.seed)
    print(f"{len(x)} speech frames ({y.mean():.2f} the wearer's) in {time.time() - t0:.0f} s",
          flush=True)
    rng = np.random.default_rng(args.seed)
    if len(x) > MAX_FRAMES:
        pick = rng.choice(len(x), MAX_FRAMES, replace=False)
        x, y = x[pick], y[pick]
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    clf = MLPClassifier(hidden_layer_sizes=(HIDDEN,), alpha=1e-4, max_iter=300,
                        early_stopping=True, random_state=args.seed)
    clf.fit((x - mean) / scale, y)
    acc = clf.score((x - mean) / scale, y)
    gate = WearerGate(mean.astype(np.float64), scale.astype(np.float64),
                      clf.coefs_[0].astype(np.float64), clf.intercepts_[0].astype(np.float64),
                      clf.coefs_[1][:, 0].astype(np.float64), float(clf.intercepts_[1][0]), LAGS)
    gate.save(args.out, trained_on=np.array([f"{c}/{s}" for c, s in pr.TUNE]))
    print(f"frame accuracy on the training frames {acc:.3f}; wrote {args.out} "
          f"({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
