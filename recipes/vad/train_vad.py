"""Fit the shipped VAD GMMs: corpora + synthetic noise -> ser/assets/vad_gmm.npz.

    python recipes/vad/train_vad.py [--config recipes/vad/config.yaml] [--out PATH]

Steps: build noisy single-speaker sessions from the training speakers
(``config.yaml``; the benchmark's and the dev speakers are left out), label
frames from the clean signal (``bench/vad_testset.py``), extract
``ser.vad`` features, fit one full-covariance GMM on speech frames and one
on non-speech frames (scikit-learn), then choose the LLR smoothing context
and threshold that maximise mean frame F1 on the dev speaker's noisy
sessions.  The .npz holds only arrays (no pickle).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench import vad_testset as vt  # noqa: E402
from ser import vad  # noqa: E402
from ser.errors import InputError, need_extra, report  # noqa: E402


def make_noise(kind: str, n: int, rng: np.random.Generator, babble_files: list[Path]):
    if kind == "babble":
        return vt.babble(n, rng, babble_files, talkers=int(rng.integers(3, 8)))
    if kind == "motor":
        return vt.motor(n, rng) + 0.3 * vt.fan(n, rng) * (rng.random() < 0.5)
    return {"white": vt.white, "pink": vt.pink, "brown": vt.brown, "fan": vt.fan}[kind](n, rng)


def speaker_pool(cfg: dict, root: Path) -> list[list[Path]]:
    pool = [vt.ravdess_files(root, a) for a in cfg["ravdess_actors"]]
    pool += [vt.emodb_files(root, [s]) for s in cfg["emodb_speakers"]]
    pool += [vt.emovo_files(root, s) for s in cfg["emovo_speakers"]]
    return [p for p in pool if p]


def training_frames(cfg: dict, root: Path, rng: np.random.Generator):
    pool = speaker_pool(cfg, root)
    kinds = list(cfg["noises"])
    weights = np.array([cfg["noises"][k] for k in kinds], float)
    feats, labels = [], []
    for i in range(cfg["sessions"]):
        s = int(rng.integers(len(pool)))
        files = [pool[s][j] for j in rng.choice(len(pool[s]), min(cfg["files_per_session"],
                                                                   len(pool[s])), replace=False)]
        sess = vt.build_session(files, rng, tuple(cfg["gap_seconds"]), lead=rng.uniform(0.5, 2))
        kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
        if kind == "none":
            y = sess.y
        else:
            others = [f for j, p in enumerate(pool) if j != s for f in p]
            z = make_noise(kind, len(sess.y), rng, others)
            y = vt.mix(sess, z, rng.uniform(*cfg["snr_db"]))
        y = (y * 10 ** (rng.uniform(*cfg["gain_db"]) / 20)).astype(np.float32)
        if cfg.get("band"):  # the narrow-band model: every session band-limited
            y = vt.band_limit(y, ("8k", "telephone", "lowpass")[i % 3], rng)
        f = vad.features(y)
        feats.append(f)
        labels.append(sess.labels[:len(f)])
        print(f"  session {i + 1}/{cfg['sessions']}: {kind:7s} {len(y) / 16000:5.1f} s, "
              f"speech {sess.labels.mean():.2f}", flush=True)
    return np.concatenate(feats), np.concatenate(labels)


def fit_gmm(x: np.ndarray, k: int, seed: int):
    from sklearn.mixture import GaussianMixture

    g = GaussianMixture(k, covariance_type="full", reg_covar=1e-3, max_iter=200,
                        n_init=1, random_state=seed, init_params="k-means++")
    g.fit(x)
    return vad._GMM(g.weights_, g.means_, g.precisions_cholesky_), g.converged_


def f1(pred: np.ndarray, truth: np.ndarray) -> float:
    tp = np.sum(pred & truth)
    fp, fn = np.sum(pred & ~truth), np.sum(~pred & truth)
    return 2 * tp / max(1, 2 * tp + fp + fn)


def dev_sets(cfg: dict, root: Path, rng: np.random.Generator):
    files = vt.ravdess_files(root, vt.DEV_SPEAKER)
    sess = vt.build_session(files, rng)
    bab = [f for a in cfg["ravdess_actors"][:5] for f in vt.ravdess_files(root, a)]
    out = []
    for j, (kind, snr) in enumerate(cfg["dev_conditions"]):
        y = sess.y if kind == "none" else vt.mix(sess, make_noise(kind, len(sess.y), rng, bab), snr)
        if cfg.get("band"):
            y = vt.band_limit(y, ("8k", "telephone", "lowpass")[j % 3], rng)
        out.append((f"{kind} {snr}", y, sess.labels))
    return out


def tune(model: vad.GMMVad, featured, cfg: dict):
    """Smoothing contexts and thresholds with the best dev frame F1.

    The noisy pair (context, threshold) maximises the mean F1 over the noisy dev
    sessions (the mean over noise kinds of the mean over their SNRs, so that
    white and pink at three SNRs do not outvote the fan), the clean pair the F1
    of the clean one: the cleanliness weight is
    about 0 and 1 there, so the two choices are separable.
    """
    scored = []
    for name, feats, lab in featured:  # (condition, features, labels) per dev session
        llr, _, r, _ = model.scores(feats)
        scored.append((name, llr, r, feats, lab))

    def evaluate(ctx, t0, ctx_clean, t1):
        m = vad.GMMVad(model.speech, model.noise, model.mean, model.scale, t0, *ctx, t1,
                       model.dyn_range, ctx_clean)
        return [f1(m.decide_scores(llr, m.thresholds(feats), r), lab)
                for _, llr, r, feats, lab in scored]

    noisy = [i for i, (name, *_) in enumerate(scored) if not name.startswith("none")]
    clean = [i for i, (name, *_) in enumerate(scored) if name.startswith("none")]
    kinds = sorted({scored[i][0].split()[0] for i in noisy})

    def noisy_score(scores: list[float]) -> float:  # every noise kind counts equally
        return float(np.mean([np.mean([scores[i] for i in noisy if scored[i][0].split()[0] == k])
                              for k in kinds]))

    best_noisy = max((noisy_score(evaluate(c, t, c, 0.0)), tuple(c), t)
                     for c in cfg["contexts"] for t in cfg["thresholds"])
    ctx = best_noisy[1]
    nested = [c for c in cfg["clean_contexts"] if c[0] <= ctx[0] and c[1] <= ctx[1]]
    best_clean = max((float(np.mean([evaluate(ctx, best_noisy[2], tuple(c), t)[i]
                                     for i in clean])), tuple(c), t)
                     for c in nested for t in cfg["thresholds"])
    scores = evaluate(ctx, best_noisy[2], best_clean[1], best_clean[2])
    for (name, *_), sc in zip(scored, scores):
        print(f"    dev {name:12s} frame F1 {sc:.3f}")
    print(f"  noisy: context {ctx} threshold {best_noisy[2]} (mean F1 {best_noisy[0]:.4f}); "
          f"clean: context {best_clean[1]} threshold {best_clean[2]} (F1 {best_clean[0]:.4f})")
    return ctx, best_noisy[2], best_clean[1], best_clean[2], float(np.mean(scores))


def _kind_mean(model: vad.GMMVad, featured) -> float:
    """Mean dev frame F1 of ``model``, every condition kind (clean included) weighted alike."""
    by_kind: dict[str, list[float]] = {}
    for name, feats, lab in featured:
        d = model.decide_scores(*model.scores(feats))
        by_kind.setdefault(name.split()[0], []).append(f1(d, lab))
    return float(np.mean([np.mean(v) for v in by_kind.values()]))


def _with(model: vad.GMMVad, **changes) -> vad.GMMVad:
    kw = dict(threshold=model.threshold, context_past=model.context_past,
              context_future=model.context_future, threshold_clean=model.threshold_clean,
              dyn_range=model.dyn_range, context_clean=model.context_clean,
              edge_snr=model.edge_snr, edge_context=model.edge_context,
              edge_dyn=model.edge_dyn)
    kw.update(changes)
    return vad.GMMVad(model.speech, model.noise, model.mean, model.scale, **kw)


def tune_ranges(speech, noise, mean, scale, devs, cfg: dict):
    """:func:`tune` for each candidate ``dyn_ranges`` (the peak-over-floor span over
    which noisy settings blend into clean ones), then the edge rule (``edge_contexts``
    x ``edge_snrs`` x ``edge_dyns``, or none): at each step the choice with the best
    mean dev F1, every condition kind (clean included) weighted alike."""
    featured = []
    for name, y, lab in devs:  # the features once: every candidate reuses them
        feats = vad.features(y)
        featured.append((name, feats, lab[:len(feats)]))
    best = None
    for lo, hi in cfg.get("dyn_ranges", [[8.0, 12.0]]):
        model = vad.GMMVad(speech, noise, mean, scale, dyn_range=(lo, hi))
        print(f"  dyn_range ({lo}, {hi}):", flush=True)
        ctx, thr, ctx_clean, thr_clean, _ = tune(model, featured, cfg)
        model = vad.GMMVad(speech, noise, mean, scale, thr, *ctx, thr_clean, (lo, hi), ctx_clean)
        score = _kind_mean(model, featured)
        print(f"  dyn_range ({lo}, {hi}): mean dev F1 over kinds {score:.4f}", flush=True)
        if best is None or score > best[1]:
            best = (model, score)
    base = best[0]
    for ctx in cfg.get("edge_contexts", []):
        for snr in cfg.get("edge_snrs", []):
            for dyn in cfg.get("edge_dyns", [0.0]):
                model = _with(base, edge_snr=snr, edge_context=tuple(ctx), edge_dyn=dyn)
                score = _kind_mean(model, featured)
                print(f"  edge rule {tuple(ctx)} snr >= {snr} where dyn >= {dyn}: "
                      f"mean dev F1 over kinds {score:.4f}", flush=True)
                if score > best[1]:
                    best = (model, score)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(Path(__file__).with_name("config.yaml")))
    ap.add_argument("--out", default=str(vad.DEFAULT_MODEL))
    ap.add_argument("--sessions", type=int, help="override the number of sessions")
    ap.add_argument("--band", choices=["narrow"],
                    help="fit the narrow-band model: every session through an 8 kHz recorder, "
                         "a 300-3400 Hz telephone band or a 3.3-4 kHz low-pass "
                         "(ser/assets/vad_gmm_narrow.npz)")
    ap.add_argument("--reuse-main", metavar="NPZ",
                    help="take the GMM pair from an earlier run with this config (the data "
                         "are regenerated identically) and only re-tune the decision")
    args = ap.parse_args(argv)
    try:  # fitting the GMMs needs scikit-learn, the config PyYAML: the [train] extra
        yaml = need_extra("yaml", "train", "recipes/vad/train_vad.py")
        need_extra("sklearn", "train", "recipes/vad/train_vad.py")
    except InputError as exc:
        report("train_vad", exc)
        return 2
    with open(args.config) as fh:
        cfg = yaml.safe_load(fh)
    if args.sessions:
        cfg["sessions"] = args.sessions
    if args.band:
        cfg["band"] = args.band
        if args.out == str(vad.DEFAULT_MODEL):
            args.out = str(vad.NARROW_MODEL)
    root = vt.data_root()
    rng = np.random.default_rng(cfg["seed"])
    t0 = time.time()
    x, lab = training_frames(cfg, root, rng)
    print(f"frames: {len(x)} ({lab.mean():.2f} speech) "
          f"in {time.time() - t0:.0f} s", flush=True)
    cap = cfg["max_frames_per_class"]
    if args.reuse_main:
        main_model = vad.GMMVad.load(args.reuse_main)
        mean, scale = main_model.mean, main_model.scale
        fitted = {"speech": main_model.speech, "noise": main_model.noise}
    else:
        mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    z = (x - mean) / scale
    if not args.reuse_main:
        fitted = {}
        for name, mask in (("speech", lab), ("noise", ~lab)):
            idx = np.flatnonzero(mask)
            if len(idx) > cap:
                idx = rng.choice(idx, cap, replace=False)
            t1 = time.time()
            fitted[name], ok = fit_gmm(z[idx], cfg["components"], cfg["seed"])
            print(f"{name} GMM: {len(idx)} frames, converged={ok}, {time.time() - t1:.0f} s",
                  flush=True)
    devs = dev_sets(cfg, root, np.random.default_rng(cfg["seed"] + 1))
    model, score = tune_ranges(fitted["speech"], fitted["noise"], mean, scale, devs, cfg)
    model.save(args.out, dev_mean_f1=np.float64(score),
               held_out_ravdess_actors=np.array(vt.HELD_OUT, dtype=np.int64))
    m = model
    edge = ("none" if m.edge_snr is None else
            f"{m.edge_context} snr >= {m.edge_snr} where dyn >= {m.edge_dyn}")
    print(f"wrote {args.out}: context ({m.context_past},{m.context_future}) / "
          f"{m.context_clean}, thresholds {m.threshold} / {m.threshold_clean}, blend "
          f"{m.dyn_range}, edge rule {edge}, dev mean frame F1 {score:.4f}, "
          f"{time.time() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
