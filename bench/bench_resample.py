"""The runtime resampler (ser.audio.Resampler, libsoxr) against the hand-written numpy
one it replaced: speed, alias rejection and features.

    python bench/bench_resample.py [--files 40] [--seconds 60]

Speed: CPU seconds to bring ``--seconds`` of noise at 48, 44.1, 22.05 and 8 kHz to
16 kHz, whole and in 0.1 s chunks (a microphone's), per resampler; RTF is CPU
seconds / audio seconds (one BLAS thread). Quality: the level, in dB, of tones at
48 kHz after resampling: 3 and 7 kHz must pass (0 dB), 9 and 12 kHz (above the new
Nyquist) must vanish. Features: EmoDB clips (22.05 kHz, the one corpus here not at
16 kHz) through each resampler, then ``ser.features.extract`` and the shipped model:
the features' largest difference in training standard deviations, P(high)'s largest
and mean difference, and the clips whose arousal decision flips. Exits 1 when the
runtime resampler takes over 0.02 RTF at any rate (2 % of a core) or lets an alias
through above -60 dB.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import soundfile as sf  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ser import audio, features, manifest  # noqa: E402
from ser.runtime import ArousalModel  # noqa: E402

RATES = (48000, 44100, 22050, 8000)
GOAL_RTF = 0.02
GOAL_ALIAS_DB = -60.0


class KaiserResampler:
    """The hand-written resampler ser.audio had before libsoxr, kept here as the baseline:
    a stateful rational-ratio resampler (Kaiser-windowed sinc, polyphase, numpy).

    ``push(x)`` returns every output sample whose filter support is complete;
    ``flush()`` pads the end with zeros and returns the rest.  Feeding the
    same signal in any chunking gives the same output bit for bit, because each
    output sample is one row-wise dot product over the same inputs.
    The output has ``ceil(n_in * up / down)`` samples in all.
    """

    def __init__(self, sr_in: int, sr_out: int = 16000, zero_crossings: int = 12,
                 rolloff: float = 0.94, beta: float = 8.0):
        if sr_in <= 0 or sr_out <= 0:
            raise ValueError("sample rates must be positive")
        g = math.gcd(int(sr_in), int(sr_out))
        self.up, self.down = int(sr_out) // g, int(sr_in) // g
        self.identity = self.up == self.down
        self._n_in = 0  # input samples received
        self._n_out = 0  # output samples emitted
        self._buf = np.zeros(0, dtype=np.float64)
        self._buf_start = 0  # absolute input index of _buf[0]
        self._flushed = False
        if self.identity:
            return
        # cutoff as a fraction of the input Nyquist
        cutoff = rolloff * min(1.0, self.up / self.down)
        self.half = int(math.ceil(zero_crossings / cutoff))  # taps each side (input samples)
        taps = np.arange(-self.half + 1, self.half + 1)  # k - floor(t) for k in support
        phases = np.arange(self.up) / self.up  # frac(t) for each phase
        dist = taps[None, :] - phases[:, None]  # k - t
        window = np.kaiser(2 * self.half + 1, beta)
        # evaluate the continuous Kaiser window at dist by interpolation
        wgrid = np.arange(-self.half, self.half + 1)
        win = np.interp(dist, wgrid, window, left=0.0, right=0.0)
        self.table = cutoff * np.sinc(cutoff * dist) * win  # (up, 2*half)
        self.table /= self.table.sum(axis=1, keepdims=True)  # unity DC gain per phase

    def _emit(self, last_input: int, total: int | None = None) -> np.ndarray:
        """Outputs whose support ends at or before input index ``last_input``."""
        # output n needs inputs floor(t_n) - half + 1 .. floor(t_n) + half, with
        # floor(t_n) = (n * down) // up; so floor(t_n) <= limit = last_input - half
        limit = last_input - self.half
        if limit < 0:
            return np.zeros(0, dtype=np.float32)
        n_end = -(-(limit + 1) * self.up // self.down)
        if total is not None:
            n_end = min(n_end, total)
        out = []
        src = np.concatenate([[0.0], self._buf])  # src[0]: zero before the signal start
        offsets = np.arange(-self.half + 1, self.half + 1)
        n0 = self._n_out
        while n0 < n_end:
            n1 = min(n_end, n0 + 8192)
            n = np.arange(n0, n1, dtype=np.int64)
            base = (n * self.down) // self.up
            idx = np.maximum(base[:, None] + offsets[None, :] - self._buf_start, -1) + 1
            rows = src[idx] * self.table[(n * self.down) % self.up]
            out.append(rows.sum(axis=1).astype(np.float32))
            n0 = n1
        self._n_out = max(self._n_out, n_end)
        # drop inputs no future output needs
        keep_from = (self._n_out * self.down) // self.up - self.half + 1
        drop = min(max(0, keep_from - self._buf_start), len(self._buf))
        if drop:
            self._buf = self._buf[drop:]
            self._buf_start += drop
        return np.concatenate(out) if out else np.zeros(0, dtype=np.float32)

    def push(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32).reshape(-1)
        if self.identity:
            self._n_in += len(x)
            return x.copy()
        self._buf = np.concatenate([self._buf, x.astype(np.float64)])
        self._n_in += len(x)
        return self._emit(self._n_in - 1)

    def flush(self) -> np.ndarray:
        if self.identity or self._flushed:
            self._flushed = True
            return np.zeros(0, dtype=np.float32)
        self._flushed = True
        self._buf = np.concatenate([self._buf, np.zeros(self.half + 1)])
        total = -(-self._n_in * self.up // self.down)
        return self._emit(self._n_in + self.half, total)


def _run(make, y: np.ndarray, sr: int, chunk: float | None) -> np.ndarray:
    r = make(sr, audio.SR)
    step = len(y) if chunk is None else int(sr * chunk)
    parts = [r.push(y[i:i + step]) for i in range(0, len(y), step)]
    return np.concatenate([*parts, r.flush()])


METHODS = {
    "hand-written, whole": lambda y, sr: _run(KaiserResampler, y, sr, None),
    "hand-written, 0.1 s": lambda y, sr: _run(KaiserResampler, y, sr, 0.1),
    "runtime (soxr), whole": lambda y, sr: _run(audio.Resampler, y, sr, None),
    "runtime (soxr), 0.1 s": lambda y, sr: _run(audio.Resampler, y, sr, 0.1),
}


def _cpu(fn, *args) -> tuple[float, np.ndarray]:
    t0 = time.process_time()
    out = fn(*args)
    return time.process_time() - t0, out


def speed(seconds: float) -> tuple[list[str], bool]:
    rng = np.random.default_rng(0)
    lines = [f"{'rate':>6}  " + "  ".join(f"{m:>22}" for m in METHODS)]
    ok = True
    for sr in RATES:
        y = (0.1 * rng.standard_normal(int(seconds * sr))).astype(np.float32)
        cells = []
        for name, fn in METHODS.items():
            cpu, out = _cpu(fn, y, sr)
            rtf = cpu / seconds
            if name.startswith("runtime") and rtf > GOAL_RTF:
                ok = False
            cells.append(f"{rtf:>12.5f} RTF {len(out) / seconds / 1000:4.1f}k")
        lines.append(f"{sr:>6}  " + "  ".join(f"{c:>22}" for c in cells))
    return lines, ok


def quality() -> tuple[list[str], bool]:
    sr, t = 48000, np.arange(48000 * 2) / 48000
    lines = [f"{'tone (Hz) at 48 kHz':>20}  " + "  ".join(f"{m:>22}" for m in METHODS
                                                         if m.endswith("whole"))]
    ok = True
    for f in (3000, 7000, 9000, 12000):
        y = (0.5 * np.sin(2 * np.pi * f * t)).astype(np.float32)
        cells = []
        for name, fn in METHODS.items():
            if not name.endswith("whole"):
                continue
            out = fn(y, sr)[2000:-2000]
            db = 20 * math.log10(max(float(np.sqrt(np.mean(out ** 2))), 1e-12) / (0.5 / math.sqrt(2)))
            if name.startswith("runtime") and f > 8000 and db > GOAL_ALIAS_DB:
                ok = False
            cells.append(f"{db:8.1f} dB")
        lines.append(f"{f:>20}  " + "  ".join(f"{c:>22}" for c in cells))
    return lines, ok


def _clips(n: int) -> list[Path]:
    out = []
    for corpus in ("emodb",):
        rows = manifest.read(REPO / "data_manifests" / f"{corpus}.jsonl", strict=False)
        paths = manifest.resolve_all(rows, REPO / "data_manifests" / f"{corpus}.jsonl")
        out += [p for p in paths[:: max(1, len(paths) // n)] if p.exists()][:n]
    return out


def agreement(n: int) -> list[str]:
    model = ArousalModel.load()
    std = np.asarray(model.stats.std, np.float32)
    worst_feature = 0.0
    p_ours, p_soxr = [], []
    feats_ours, feats_soxr = [], []
    rates = set()
    for path in _clips(n):
        y, sr = sf.read(str(path), dtype="float32", always_2d=True)
        rates.add(sr)
        y = y.mean(axis=1)
        a = features.extract(METHODS["hand-written, whole"](y, sr))
        b = features.extract(METHODS["runtime (soxr), whole"](y, sr))
        m = min(len(a), len(b))
        worst_feature = max(worst_feature, float((np.abs(a[:m] - b[:m]) / std).max()))
        feats_ours.append(a)
        feats_soxr.append(b)
    p_ours = model.p_high(feats_ours, answer="file")
    p_soxr = model.p_high(feats_soxr, answer="file")
    flips = int(((p_ours >= 0.5) != (p_soxr >= 0.5)).sum())
    return [f"clips: {len(feats_ours)} (EmoDB at {', '.join(map(str, sorted(rates)))} Hz)",
            f"features: largest |hand-written - soxr| {worst_feature:.3f} training std",
            f"P(high), file members: largest difference {np.abs(p_ours - p_soxr).max():.4f}, "
            f"mean {np.abs(p_ours - p_soxr).mean():.4f}; decisions that flip: {flips}"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--files", type=int, default=40, help="clips for the feature comparison")
    p.add_argument("--seconds", type=float, default=60.0, help="noise per rate for the timing")
    args = p.parse_args()
    lines, fast = speed(args.seconds)
    print("\n".join(lines))
    lines, clean = quality()
    print("\n".join(lines))
    print("\n".join(agreement(args.files)))
    print(f"goal: the runtime resampler under {GOAL_RTF} RTF at every rate: "
          f"{'met' if fast else 'MISSED'}; aliases under {GOAL_ALIAS_DB:g} dB: "
          f"{'met' if clean else 'MISSED'}")
    return 0 if fast and clean else 1


if __name__ == "__main__":
    sys.exit(main())
