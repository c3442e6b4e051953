"""VAD benchmark: the GMM VAD against webrtcvad (modes 0-3) and Silero VAD.

    python bench/bench_vad.py [--quick] [--skip-memory]

Test set (``bench/vad_testset.py``): all utterances of RAVDESS Actor_01
(held out of VAD training) concatenated with 0.2-3 s silences, clean and
mixed with white, pink and babble (RAVDESS actors 2-6, also held out) noise
at 20/10/5/0 dB, and synthetic motor and fan noise at 10/5 dB (reported, no
goal); ground truth from the clean signal's energy.  Reports frame
F1 at 20 ms and utterance F1 (one-to-one match at IoU >= 0.5 after the
0.5 s / 1 s segmenter rules, applied to truth and predictions alike), the
real-time factor of VAD + segmenter on one core, and the peak RSS of
``ser-segment`` on a 10-minute and a 2-hour file.  Exits 1 when a goal is
missed:

* frame F1 >= max(best webrtcvad mode, Silero) from clean to 5 dB white/pink,
  and >= 0.97 clean;
* utterance F1 >= 0.97 clean, >= 0.90 at 10 dB (white, pink);
* RTF <= 0.0005; 2-hour peak RSS <= 10-minute peak RSS + 20 MB.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"  # "on one core": set before numpy loads BLAS

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import soundfile as sf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import vad_testset as vt  # noqa: E402
from ser import segment, vad  # noqa: E402

FRAME = vad.FRAME
GOAL_RTF = 0.0005
GOAL_MEM_MB = 20.0


# ------------------------------------------------------------------ detectors


def webrtc_frames(y: np.ndarray, mode: int) -> np.ndarray:
    import webrtcvad

    v = webrtcvad.Vad(mode)
    n = vad.n_frames(len(y))
    pcm = np.zeros(n * FRAME, np.int16)
    pcm[:len(y)] = np.clip(np.round(y * 32767), -32768, 32767).astype(np.int16)
    raw = pcm.tobytes()
    step = FRAME * 2
    return np.array([v.is_speech(raw[i * step:(i + 1) * step], 16000) for i in range(n)])


_SILERO = None


def silero_frames(y: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """Silero's per-32 ms-window probability, mapped to the 20 ms frames by frame centre."""
    global _SILERO
    import torch

    torch.set_num_threads(1)
    if _SILERO is None:
        from silero_vad import load_silero_vad

        _SILERO = load_silero_vad()
    model = _SILERO
    model.reset_states()
    win = 512
    n_win = -(-len(y) // win)
    x = np.zeros(n_win * win, np.float32)
    x[:len(y)] = y
    xt = torch.from_numpy(x)
    probs = np.empty(n_win, np.float32)
    with torch.no_grad():
        for i in range(n_win):
            probs[i] = float(model(xt[i * win:(i + 1) * win], 16000))
    centres = np.arange(vad.n_frames(len(y))) * FRAME + FRAME // 2
    return probs[np.minimum(centres // win, n_win - 1)] > threshold


# ------------------------------------------------------------------ scores


def frame_f1(pred: np.ndarray, truth: np.ndarray) -> float:
    n = min(len(pred), len(truth))
    p, t = pred[:n], truth[:n]
    tp = np.sum(p & t)
    return float(2 * tp / max(1, 2 * tp + np.sum(p & ~t) + np.sum(~p & t)))


def utterance_f1(pred: np.ndarray, truth: np.ndarray) -> float:
    a, b = segment.segment(pred), segment.segment(truth)
    if not a and not b:
        return 1.0
    pairs = []
    for i, u in enumerate(a):
        for j, v in enumerate(b):
            inter = min(u.end, v.end) - max(u.start, v.start)
            if inter > 0:
                iou = inter / (max(u.end, v.end) - min(u.start, v.start))
                if iou >= 0.5:
                    pairs.append((iou, i, j))
    used_a, used_b, matched = set(), set(), 0
    for _, i, j in sorted(pairs, reverse=True):
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            matched += 1
    return 2 * matched / (len(a) + len(b))


# ------------------------------------------------------------------ speed and memory


def rtf(model: vad.GMMVad, y: np.ndarray, repeats: int = 3) -> tuple[float, float]:
    """(CPU-time, wall-time) real-time factors of streaming VAD + segmenter, best of repeats.

    CPU time of this single-threaded process is the goal's measure: on a shared
    machine wall time also counts the waits for a core.
    """
    best_cpu = best_wall = np.inf
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        s = model.stream()
        seg = segment.StreamSegmenter()
        for i in range(0, len(y), 16000 * 10):
            seg.push(s.push(y[i:i + 16000 * 10]))
        seg.push(s.flush())
        seg.flush()
        best_cpu = min(best_cpu, time.process_time() - c0)
        best_wall = min(best_wall, time.perf_counter() - t0)
    seconds = len(y) / 16000
    return best_cpu / seconds, best_wall / seconds


def write_long(path: Path, seconds: float, base: np.ndarray) -> None:
    """A long 16 kHz file made of the (noisy) test signal repeated, written block-wise."""
    n_total = int(seconds * 16000)
    with sf.SoundFile(path, "w", 16000, 1, subtype="PCM_16") as f:
        done = 0
        while done < n_total:
            k = min(len(base), n_total - done)
            f.write(base[:k])
            done += k


_WRAP = """
import resource, subprocess, sys, time
t0 = time.perf_counter()
subprocess.run([sys.executable, "-m", "ser.cli.segment", "--json", sys.argv[1]],
               stdout=subprocess.DEVNULL, check=True)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, time.perf_counter() - t0)
"""


def rss_short_and_long(base: np.ndarray, long_hours: float) -> tuple[tuple, tuple]:
    """(MB, s) of ``ser-segment`` on 10 minutes and on ``long_hours`` of ``base`` repeated."""
    with tempfile.TemporaryDirectory() as tmp:
        short, long = Path(tmp) / "10min.wav", Path(tmp) / "long.wav"
        write_long(short, 600, base)
        write_long(long, long_hours * 3600, base)
        return peak_rss_mb(short), peak_rss_mb(long)


def peak_rss_mb(path: Path) -> tuple[float, float]:
    """Peak RSS (MB) and wall time of ``ser-segment --json path`` in a fresh process.

    A small wrapper process starts it: Linux counts the memory of the process
    that forked a child in the child's peak RSS, and this benchmark is big.
    """
    out = subprocess.run([sys.executable, "-c", _WRAP, str(path)], capture_output=True,
                         text=True, cwd=ROOT)
    if out.returncode != 0:
        raise RuntimeError(f"ser-segment failed on {path}: {out.stderr.strip()[-300:]}")
    kb, seconds = out.stdout.split()
    return int(kb) / 1024.0, float(seconds)


# ------------------------------------------------------------------ main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 utterances, fewer conditions")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--long-hours", type=float, default=2.0)
    ap.add_argument("--vad-model", default=str(vad.DEFAULT_MODEL))
    args = ap.parse_args(argv)
    missing = [pkg for mod, pkg in (("webrtcvad", "webrtcvad-wheels"), ("silero_vad", "silero-vad"))
               if importlib.util.find_spec(mod) is None]
    if missing:
        print(f"bench_vad: the baselines need {', '.join(missing)}: pip install -e '.[bench]'",
              file=sys.stderr)
        return 2

    model = vad.GMMVad.load(args.vad_model)
    t0 = time.time()
    sets = vt.build_testset(vt.data_root(), quick=args.quick)
    total = sum(len(y) for _, y, _ in sets) / 16000
    print(f"test set: RAVDESS Actor_{vt.TEST_SPEAKER:02d}, {len(sets)} conditions, "
          f"{len(sets[0][1]) / 16000:.0f} s each, speech {sets[0][2].mean():.2f} "
          f"(built in {time.time() - t0:.0f} s); GMM VAD look-ahead "
          f"{model.lookahead_seconds * 1000:.0f} ms", flush=True)

    methods = ["gmm"] + [f"webrtc{m}" for m in range(4)] + ["silero"]
    frame, utt = {}, {}
    times = dict.fromkeys(methods, 0.0)
    for name, y, truth in sets:
        for m in methods:
            t1 = time.perf_counter()
            if m == "gmm":
                d = model.decide(y)
            elif m == "silero":
                d = silero_frames(y)
            else:
                d = webrtc_frames(y, int(m[-1]))
            times[m] += time.perf_counter() - t1
            frame[name, m] = frame_f1(d, truth)
            utt[name, m] = utterance_f1(d, truth)
        print(f"  {name:14s} " + " ".join(f"{m} {frame[name, m]:.3f}" for m in methods),
              flush=True)

    failures = []
    goal_conds = {"clean", "white 20 dB", "white 10 dB", "white 5 dB",
                  "pink 20 dB", "pink 10 dB", "pink 5 dB"}
    print()
    print("frame F1 (20 ms) / utterance F1 (IoU >= 0.5)")
    head = f"{'condition':14s} | " + " | ".join(f"{m:>11s}" for m in methods) + " | goal"
    print(head)
    print("-" * len(head))
    for name, _, _ in sets:
        best_other = max(frame[name, m] for m in methods[1:])
        notes = []
        if name in goal_conds:
            need = max(best_other, 0.97 if name == "clean" else 0.0)
            ok = frame[name, "gmm"] >= need
            notes.append(f"frame>={need:.3f} {'ok' if ok else 'MISSED'}")
            if not ok:
                failures.append(f"frame F1 {name}: {frame[name, 'gmm']:.3f} < {need:.3f}")
        if name in ("clean", "white 10 dB", "pink 10 dB"):
            need = 0.97 if name == "clean" else 0.90
            ok = utt[name, "gmm"] >= need
            notes.append(f"utt>={need:.2f} {'ok' if ok else 'MISSED'}")
            if not ok:
                failures.append(f"utterance F1 {name}: {utt[name, 'gmm']:.3f} < {need:.2f}")
        cells = " | ".join(f"{frame[name, m]:.3f}/{utt[name, m]:.3f}" for m in methods)
        print(f"{name:14s} | {cells} | {', '.join(notes)}")
    print()
    print("time per audio second (all conditions, this machine): "
          + ", ".join(f"{m} {times[m] / total:.5f}" for m in methods))

    clean = sets[0][1]
    r, r_wall = rtf(model, np.tile(clean, int(np.ceil(600 * 16000 / len(clean))))[:600 * 16000])
    ok = r <= GOAL_RTF
    print(f"RTF of VAD + segmenter, one thread, 10 min of audio: {r:.6f} CPU time "
          f"({r_wall:.6f} wall; load average {os.getloadavg()[0]:.1f}) "
          f"(goal <= {GOAL_RTF}) {'ok' if ok else 'MISSED'}")
    if not ok:
        failures.append(f"RTF {r:.6f} > {GOAL_RTF}")

    if not args.skip_memory:
        base = sets[min(5, len(sets) - 1)][1]  # a noisy condition: utterances all along
        (m_short, t_short), (m_long, t_long) = rss_short_and_long(base, args.long_hours)
        ok = m_long <= m_short + GOAL_MEM_MB
        print(f"ser-segment peak RSS: 10 min {m_short:.1f} MB ({t_short:.1f} s), "
              f"{args.long_hours:g} h {m_long:.1f} MB ({t_long:.1f} s, end-to-end RTF "
              f"{t_long / (args.long_hours * 3600):.5f}); growth {m_long - m_short:+.1f} MB "
              f"(goal <= {GOAL_MEM_MB:.0f}) {'ok' if ok else 'MISSED'}")
        if not ok:
            failures.append(f"memory grows {m_long - m_short:.1f} MB")

    if failures:
        print("\nGOALS MISSED:\n  " + "\n  ".join(failures))
        return 1
    print("\nall goals met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
