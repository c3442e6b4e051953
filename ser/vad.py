"""GMM voice-activity detector: one speech / non-speech decision per 20 ms frame.

Design (the recipe, data and measurements are in ``recipes/vad/README.md``):

* **Frames.** Frame ``t`` is samples ``[320 t, 320 t + 320)`` at 16 kHz; a
  signal of ``n`` samples has ``ceil(n / 320)`` frames (the last one
  zero-padded).  Its spectrum is a 512-point FFT of a Hann window centred on
  the frame (6 ms either side of it).
* **Per-recording adaptation.** Band log-energies (``N_BANDS`` mel-spaced
  rectangular bands, 100 Hz - 8 kHz, plus the 150-4000 Hz speech band) are
  smoothed over 3 past frames; a running minimum over the last
  ``FLOOR_SECONDS`` tracks each band's noise floor (minimum statistics), a
  running maximum and a running mean over ``LONG_SECONDS`` track the
  recording's recent peak and mean level.  Features are relative to these,
  so the detector adapts to each recording's noise level and colour (white,
  pink, fans, motors) within about two seconds, and absolute level does not
  matter: even the silence floor added before the logs is relative, -140 dB
  per bin below the loudest frame so far, so a gain change moves no decision.
* **Features** (``FEATURE_NAMES``, 34): per-band a-posteriori SNR (log
  energy minus floor) and the same for the speech band; the frame's level
  below the recent peak and above the recent mean (clean speech is judged
  against its loudest frames; a talker in front of babble rises above its
  mean); the recent peak-over-floor range (tells clean from noisy
  recordings); spectral flatness; voicing, the normalised autocorrelation
  peak of the noise-whitened 0-2 kHz spectrum at 2-12.5 ms lags (speech is
  periodic, hiss, fans and breath are not); six cepstral shape coefficients;
  spectral flux and the spread of the speech-band level over 200 ms (speech
  moves from sound to sound, a motor whining or a fan holds still).
* **Models.** Two full-covariance GMMs, speech and non-speech, fitted with
  scikit-learn by ``recipes/vad/train_vad.py`` on labelled frames of the
  corpora mixed with synthetic noises; the parameters live in
  ``ser/assets/vad_gmm.npz`` (arrays only) and are scored here with numpy.
* **Decision.** The per-frame log-likelihood ratio is averaged over a window
  of past and future frames and compared with a threshold.  Both adapt per
  recording: as the recent peak-over-floor range goes through ``dyn_range``
  (noisy -> clean), the window shrinks from ``(context_past,
  context_future)`` to ``context_clean`` (clean speech has sharp edges, noisy
  speech needs more evidence) and the threshold moves from ``threshold`` to
  ``threshold_clean``.  Where the model has an edge rule (``edge_snr``), a
  frame is speech only if a frame within ``edge_context`` of it has a
  speech-band SNR of at least ``edge_snr``, in recordings whose recent
  peak-over-floor range is at least ``edge_dyn``: the smoothing carries
  speech's LLR a few frames into the noise around it, which this trims where
  speech stands clear of the noise.
  **Look-ahead: ``context_future`` frames + 6 ms** (``lookahead_seconds``;
  106 ms for the shipped model), after which a frame's decision is final.
* **Batch == stream.** :meth:`GMMVad.decide` runs the stream on the whole
  signal.  Every step is row-wise (FFT, reduceat, elementwise), exact
  (running min/max) or a sequential float64 running sum, and the matrix
  products run on zero-padded 256-row blocks so BLAS treats every row alike:
  chunking does not change a decision.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ser.audio import SR
from ser.errors import InputError, npz_problem

FRAME_SECONDS = 0.02
FRAME = int(SR * FRAME_SECONDS)  # 320 samples
WINDOW = 512  # analysis window: the frame plus 6 ms either side
PAST = (WINDOW - FRAME) // 2  # 96 samples before the frame, 96 after it
N_FFT = 512
N_BANDS = 20
F_MIN, F_MAX = 100.0, 8000.0
SMOOTH_FRAMES = 3
MOD_FRAMES = 10  # 200 ms: about one syllable
FLOOR_SECONDS = 2.0
N_CEPS = 6
LONG_SECONDS = 5.0  # context of the level-relative features
SNR_CLIP = 25.0  # natural-log units
BLOCK_FRAMES = 2000  # frames per internal block (keeps FFT work in cache)

DEFAULT_MODEL = Path(__file__).resolve().parent / "assets" / "vad_gmm.npz"
# the same recipe on band-limited sessions (8 kHz recorders, 300-3400 Hz telephone band)
NARROW_MODEL = Path(__file__).resolve().parent / "assets" / "vad_gmm_narrow.npz"

FEATURE_NAMES = (
    [f"snr_band{b:02d}" for b in range(N_BANDS)]
    + ["snr_speechband", "below_peak", "above_mean", "peak_over_floor", "flatness", "voicing"]
    + ["flux", "modulation"]
    + [f"ceps{c}" for c in range(1, N_CEPS + 1)]
)
_DYN = FEATURE_NAMES.index("peak_over_floor")
_SNR_SPEECH = FEATURE_NAMES.index("snr_speechband")


def _band_edges() -> np.ndarray:
    """FFT-bin edges of the rectangular mel-spaced bands."""

    def mel(f):
        return 2595.0 * np.log10(1.0 + f / 700.0)

    def hz(m):
        return 700.0 * (10.0 ** (m / 2595.0) - 1.0)

    edges_hz = hz(np.linspace(mel(F_MIN), mel(F_MAX), N_BANDS + 1))
    bins = np.round(edges_hz * N_FFT / SR).astype(int)
    for i in range(1, len(bins)):  # every band at least one bin wide
        bins[i] = max(bins[i], bins[i - 1] + 1)
    return np.minimum(bins, N_FFT // 2 + 1)


_EDGES = _band_edges()
_BAND_BINS = np.diff(_EDGES)
_INV_WIDTH = (1.0 / _BAND_BINS).astype(np.float32)
_LOG_WIDTH = np.log(_BAND_BINS).astype(np.float32)
_EDGE_HZ = _EDGES * SR / N_FFT


def _band_index(hz: float) -> int:
    return int(np.argmin(np.abs(_EDGE_HZ - hz)))


_SPEECH_BANDS = (_band_index(150.0), _band_index(4000.0))
_FLAT_BANDS = (_band_index(300.0), _band_index(4000.0))
_VOICE_BANDS = _band_index(2000.0)  # bands below 2 kHz carry the harmonics
_VOICE_FFT = 128  # autocorrelation of the 0-2 kHz spectrum: lags at 4 kHz resolution
_LAGS = (8, 50)  # 2 ms .. 12.5 ms at 0.25 ms: 80-500 Hz, children included
_WIN = np.hanning(WINDOW + 1)[:WINDOW].astype(np.float32)
# The silence floor added to every bin's power before the log: relative to the loudest
# frame heard so far (its power summed over the bands), so that a gain change moves it
# with the signal and no decision changes; 1e-30 only guards log(0) before any sound.
_EPS_REL = np.float32(1e-14)  # -140 dB per bin below the loudest frame: digital silence
_EPS_MIN = np.float32(1e-30)
_BAND_BINS32 = _BAND_BINS.astype(np.float32)
_DCT = (np.cos(np.pi / N_BANDS * (np.arange(N_BANDS)[None, :] + 0.5)
               * np.arange(1, N_CEPS + 1)[:, None]).T * np.sqrt(2.0 / N_BANDS)).astype(np.float32)
_ROW_BLOCK = 256


def _rowwise_matmul(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``x @ w`` in zero-padded blocks of 256 rows.

    BLAS picks different kernels for different row counts, which can change
    the last bit of a row's result; a fixed block shape keeps each row's
    result independent of how a stream was chunked.
    """
    n = len(x)
    m = -(-n // _ROW_BLOCK) * _ROW_BLOCK
    if m != n:
        x = np.concatenate([x, np.zeros((m - n, x.shape[1]), dtype=x.dtype)])
    return (x @ w)[:n]


def _lag_weight() -> np.ndarray:
    """1 / normalised autocorrelation of the window at the voicing lags (undoes its taper)."""
    global _LAG_WEIGHT
    if _LAG_WEIGHT is None:
        w = _WIN.astype(np.float64)
        ac = np.correlate(w, w, mode="full")[WINDOW - 1:]
        step = N_FFT // _VOICE_FFT
        lags = ac[::step][:_LAGS[1] + 1]
        _LAG_WEIGHT = np.minimum(lags[0] / np.maximum(lags, 1e-9), 4.0).astype(np.float32)
    return _LAG_WEIGHT


_LAG_WEIGHT: np.ndarray | None = None


def _sliding_min(history: np.ndarray, new: np.ndarray, width: int) -> np.ndarray:
    """Minimum over the last ``width`` rows for each row of ``new`` (exact, O(n)).

    ``history`` holds the ``width - 1`` rows before ``new`` (``+inf`` where the
    stream had not started).  Van Herk / Gil-Werman: block prefix and suffix minima.
    """
    a = np.concatenate([history, new], axis=0)
    n_out = len(new)
    if n_out == 0:
        return new.copy()
    w = width
    n = len(a)
    n_blocks = -(-n // w)
    pad = n_blocks * w - n
    ap = np.concatenate([a, np.full((pad, a.shape[1]), np.inf, dtype=a.dtype)], axis=0)
    blocks = ap.reshape(n_blocks, w, -1)
    prefix = np.minimum.accumulate(blocks, axis=1).reshape(n_blocks * w, -1)
    suffix = np.minimum.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].reshape(n_blocks * w, -1)
    i = np.arange(n_out)  # window [i, i + w - 1] in ``a``
    return np.minimum(suffix[i], prefix[i + w - 1])


class FeatureStream:
    """Frame features of a 16 kHz stream; ``push`` returns rows of completed frames."""

    def __init__(self):
        # samples from absolute index frames_done * FRAME - PAST on (zeros before the start)
        self._buf = np.zeros(PAST, dtype=np.float32)
        self._smooth_hist = None  # last SMOOTH_FRAMES-1 band log energies
        self._mod_hist = None  # last MOD_FRAMES-1 speech-band log energies
        self.floor_frames = int(round(FLOOR_SECONDS / FRAME_SECONDS))
        self._min_hist = np.full((self.floor_frames - 1, N_BANDS + 1), np.inf, dtype=np.float32)
        self.long_frames = int(round(LONG_SECONDS / FRAME_SECONDS))
        self._peak_hist = np.full((self.long_frames - 1, 1), np.inf, dtype=np.float32)
        self._csum = np.zeros(0, dtype=np.float64)  # running sums of the last long_frames frames
        self._csum_last = 0.0
        self._loudest = np.float32(0.0)  # the loudest frame's power so far (the floor's scale)
        self.frames_done = 0
        self.samples_seen = 0

    def _run(self, n: int) -> np.ndarray:
        outs = []
        for b0 in range(0, n, BLOCK_FRAMES):
            b1 = min(n, b0 + BLOCK_FRAMES)
            outs.append(self._frames(self._buf[b0 * FRAME:(b1 - 1) * FRAME + WINDOW], b1 - b0))
        self._buf = self._buf[n * FRAME:].copy()
        return np.concatenate(outs, axis=0)

    def push(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=np.float32).reshape(-1)
        self.samples_seen += len(y)
        self._buf = np.concatenate([self._buf, y])
        n = (len(self._buf) - WINDOW) // FRAME + 1 if len(self._buf) >= WINDOW else 0
        if n == 0:
            return np.zeros((0, len(FEATURE_NAMES)), dtype=np.float32)
        return self._run(n)

    def flush(self) -> np.ndarray:
        """Features of the remaining frames, the audio after the end taken as zeros."""
        n = -(-self.samples_seen // FRAME) - self.frames_done
        if n <= 0:
            return np.zeros((0, len(FEATURE_NAMES)), dtype=np.float32)
        need = (n - 1) * FRAME + WINDOW
        if len(self._buf) < need:
            self._buf = np.concatenate([self._buf, np.zeros(need - len(self._buf), np.float32)])
        return self._run(n)

    def _frames(self, ext: np.ndarray, n: int) -> np.ndarray:
        # frame t's window: ext[t*FRAME : t*FRAME + WINDOW], centred on the frame
        frames = np.lib.stride_tricks.sliding_window_view(ext, WINDOW)[::FRAME][:n]
        # windowing and FFT row-block by row-block: about 3x faster than all rows at once
        sq = np.empty((n, N_FFT // 2 + 1), np.complex64)
        for i in range(0, n, _ROW_BLOCK):
            sq[i:i + _ROW_BLOCK] = np.fft.rfft(frames[i:i + _ROW_BLOCK] * _WIN, n=N_FFT, axis=1)
        sq = sq.view(np.float32)  # re, im interleaved
        sq *= sq
        # band power: sum of re^2 + im^2 over the band's bins, plus the silence floor
        bands = np.add.reduceat(sq, 2 * _EDGES[:-1], axis=1)[:, :N_BANDS]
        loudest = np.maximum.accumulate(np.maximum(bands.sum(axis=1), self._loudest))
        self._loudest = loudest[-1]
        eps_bin = np.maximum(loudest * _EPS_REL, _EPS_MIN)[:, None]  # (n, 1)
        bands += eps_bin * _BAND_BINS32
        logb = np.log(bands)
        speech = np.log(bands[:, _SPEECH_BANDS[0]:_SPEECH_BANDS[1]].sum(axis=1, keepdims=True))
        logb = np.concatenate([logb, speech], axis=1)  # (n, bands + 1)

        # causal smoothing over SMOOTH_FRAMES, then the running-minimum noise floor
        if self._smooth_hist is None:
            self._smooth_hist = np.repeat(logb[:1], SMOOTH_FRAMES - 1, axis=0)
        ext_log = np.concatenate([self._smooth_hist, logb], axis=0)
        smooth = ext_log[SMOOTH_FRAMES - 1:].copy()
        for k in range(1, SMOOTH_FRAMES):
            smooth += ext_log[SMOOTH_FRAMES - 1 - k: len(ext_log) - k]
        smooth *= np.float32(1.0 / SMOOTH_FRAMES)
        self._smooth_hist = ext_log[len(ext_log) - (SMOOTH_FRAMES - 1):]

        # change over time: speech moves from sound to sound, motors and fans hold still.
        # flux: mean absolute change of the band log energies since the last frame;
        # modulation: spread of the speech-band level over the last MOD_FRAMES frames
        prev = ext_log[SMOOTH_FRAMES - 2:len(ext_log) - 1, :N_BANDS]
        flux = np.abs(logb[:, :N_BANDS] - prev).mean(axis=1)
        if self._mod_hist is None:
            self._mod_hist = np.repeat(logb[:1, N_BANDS], MOD_FRAMES - 1)
        lev = np.concatenate([self._mod_hist, logb[:, N_BANDS]])
        win = np.lib.stride_tricks.sliding_window_view(lev, MOD_FRAMES)
        modulation = win.std(axis=1)
        self._mod_hist = lev[len(lev) - (MOD_FRAMES - 1):]
        floor = _sliding_min(self._min_hist, smooth, self.floor_frames)
        self._min_hist = np.concatenate([self._min_hist, smooth], axis=0)[-(self.floor_frames - 1):]
        snr = np.clip(logb - floor, -SNR_CLIP, SNR_CLIP)

        # level against the recent past: below the running peak (clean speech is judged
        # against its loudest frames, not the floor), above the running mean (babble
        # raises the mean; a talker in front rises above it)
        sp = smooth[:, N_BANDS:]
        peak = -_sliding_min(self._peak_hist, -sp, self.long_frames)
        self._peak_hist = np.concatenate([self._peak_hist, -sp], axis=0)[-(self.long_frames - 1):]
        below_peak = np.maximum(logb[:, N_BANDS] - peak[:, 0], -SNR_CLIP)
        csum = np.cumsum(np.concatenate([[self._csum_last], sp[:, 0].astype(np.float64)]))[1:]
        hist = np.concatenate([self._csum, csum])
        t = self.frames_done + np.arange(n)  # absolute frame index
        w = self.long_frames
        back = np.arange(n) + len(self._csum) - w  # index of C[t - w] in hist
        prev = np.where(back >= 0, hist[np.maximum(back, 0)], 0.0)
        count = np.minimum(t + 1, w)
        mean = ((csum - prev) / count).astype(np.float32)
        above_mean = np.clip(logb[:, N_BANDS] - mean, -SNR_CLIP, SNR_CLIP)
        # the recording's recent dynamic range: tells clean from noisy conditions,
        # whose speech / non-speech boundaries differ
        dyn = np.clip(peak[:, 0] - floor[:, N_BANDS], 0.0, SNR_CLIP)
        self._csum = hist[-w:]
        self._csum_last = float(csum[-1])

        # spectral flatness of the band power densities in 300-4000 Hz
        dens = logb[:, _FLAT_BANDS[0]:_FLAT_BANDS[1]] - _LOG_WIDTH[_FLAT_BANDS[0]:_FLAT_BANDS[1]]
        flat = np.log(np.exp(dens).mean(axis=1)) - dens.mean(axis=1)

        # voicing: autocorrelation of the noise-whitened spectrum below 2 kHz
        lo, hi = _EDGES[0], _EDGES[_VOICE_BANDS]
        floor_bins = np.repeat(np.exp(floor[:, :_VOICE_BANDS]) * _INV_WIDTH[:_VOICE_BANDS],
                               _BAND_BINS[:_VOICE_BANDS], axis=1)
        white = np.zeros((n, _VOICE_FFT // 2 + 1), dtype=np.float32)
        power = sq[:, 2 * lo:2 * hi:2] + sq[:, 2 * lo + 1:2 * hi:2]
        power += eps_bin
        white[:, lo:hi] = np.maximum(power / floor_bins - 1.0, 0.0)
        ac = np.concatenate([np.fft.irfft(white[i:i + _ROW_BLOCK], n=_VOICE_FFT, axis=1)
                             [:, :_LAGS[1] + 1] for i in range(0, n, _ROW_BLOCK)]) * _lag_weight()
        voicing = ac[:, _LAGS[0]:].max(axis=1) / np.maximum(ac[:, 0], 1e-6)
        voicing = np.clip(voicing, -1.0, 1.5)

        # spectral shape: cepstra of the band log energies
        ceps = _rowwise_matmul(logb[:, :N_BANDS], _DCT)

        feats = np.concatenate(
            [snr, below_peak[:, None], above_mean[:, None], dyn[:, None], flat[:, None],
             voicing[:, None].astype(np.float32), ceps, flux[:, None],
             modulation[:, None].astype(np.float32)], axis=1)
        self.frames_done += n
        return feats.astype(np.float32)


def features(y: np.ndarray) -> np.ndarray:
    """Feature rows (``FEATURE_NAMES``) of a whole 16 kHz signal, one per 20 ms frame."""
    fs = FeatureStream()
    return np.concatenate([fs.push(y), fs.flush()], axis=0)


@dataclass
class _GMM:
    weights: np.ndarray  # (K,)
    means: np.ndarray  # (K, D)
    prec_chol: np.ndarray  # (K, D, D): precision = L L^T

    def __post_init__(self):
        logdet = np.log(np.abs(np.diagonal(self.prec_chol, axis1=1, axis2=2))).sum(axis=1)
        d = self.means.shape[1]
        self._const = (np.log(self.weights) + logdet - 0.5 * d * np.log(2 * np.pi)).astype(
            np.float32)
        # (x - mu) L = x L - mu L: one matrix product for all components
        self._lin = np.concatenate(list(self.prec_chol), axis=1).astype(np.float32)  # (D, K*D)
        self._shift = np.einsum("kd,kde->ke", self.means, self.prec_chol).reshape(-1).astype(
            np.float32)

    def loglik(self, x: np.ndarray) -> np.ndarray:
        """log p(x) per row of standardised features (float32), block by block of rows
        (each block's products stay in cache)."""
        return np.concatenate([self._loglik(x[i:i + _ROW_BLOCK])
                               for i in range(0, len(x), _ROW_BLOCK)] or [np.zeros(0, np.float32)])

    def _loglik(self, x: np.ndarray) -> np.ndarray:
        k, d = self.means.shape
        z = _rowwise_matmul(x, self._lin)
        z -= self._shift
        z = z.reshape(len(x), k, d)
        a = self._const - np.float32(0.5) * np.einsum("nkd,nkd->nk", z, z)  # squares summed
        m = a.max(axis=1, keepdims=True)
        a -= m
        return m[:, 0] + np.log(np.exp(a).sum(axis=1))


class VadStream:
    """Online decisions: ``push(chunk)`` -> decisions of frames now final."""

    def __init__(self, vad: GMMVad):
        self.vad = vad
        self._feats = FeatureStream()
        self._hist: np.ndarray | None = None  # context_past decided llrs + the undecided ones
        self._ehist: np.ndarray | None = None  # the same frames' "energetic" flags
        self._thr = np.zeros(0, dtype=np.float32)  # thresholds of the undecided frames
        self._r = np.zeros(0, dtype=np.float32)  # and their cleanliness
        self._pending = 0

    def _decide(self, llr: np.ndarray, thr: np.ndarray, r: np.ndarray, en: np.ndarray,
                final: bool) -> np.ndarray:
        """Decide every frame whose ``context_future`` successors are known."""
        a, b = self.vad.context_past, self.vad.context_future
        if self._hist is None:
            if len(llr) == 0:
                return np.zeros(0, dtype=bool)
            self._hist = np.repeat(llr[:1], a)  # edge padding before the start
            self._ehist = np.repeat(en[:1], a)
        hist = np.concatenate([self._hist, llr])
        ehist = np.concatenate([self._ehist, en])
        self._thr = np.concatenate([self._thr, thr])
        self._r = np.concatenate([self._r, r])
        self._pending += len(llr)
        if final:
            ext = np.concatenate([hist, np.repeat(hist[-1:], b)])  # edge padding at the end
            eext = np.concatenate([ehist, np.repeat(ehist[-1:], b)])
            n_dec = self._pending
        else:
            ext, eext = hist, ehist
            n_dec = max(0, self._pending - b)
        u = len(hist) - self._pending  # first undecided frame; u >= a
        ac, bc = self.vad.context_clean  # nested inside (-a, b)
        acc = np.zeros(n_dec, dtype=np.float32)
        acc_clean = np.zeros(n_dec, dtype=np.float32)
        for j in range(-a, b + 1):  # fixed summation order: chunking cannot change it
            acc += ext[u + j:u + j + n_dec]
            if -ac <= j <= bc:
                acc_clean += ext[u + j:u + j + n_dec]
        mean = acc * np.float32(1.0 / (a + b + 1))
        mean_clean = acc_clean * np.float32(1.0 / (ac + bc + 1))
        # clean recordings are smoothed over the shorter window (sharper edges)
        smoothed = mean + self._r[:n_dec] * (mean_clean - mean)
        decisions = smoothed > self._thr[:n_dec]
        if self.vad.edge_snr is not None:
            # edges: speech only within edge_context frames of a frame with sound in it
            # (the smoothing carries the LLR of speech a few frames into the noise)
            ep, ef = self.vad.edge_context
            near = np.zeros(n_dec, dtype=bool)
            for j in range(-ep, ef + 1):
                near |= eext[u + j:u + j + n_dec]
            decisions &= near
        self._thr = self._thr[n_dec:]
        self._r = self._r[n_dec:]
        self._pending -= n_dec
        self._hist = hist[len(hist) - (a + self._pending):]
        self._ehist = ehist[len(ehist) - (a + self._pending):]
        return decisions

    def push(self, chunk: np.ndarray) -> np.ndarray:
        chunk = np.asarray(chunk, dtype=np.float32).reshape(-1)
        if not np.isfinite(chunk).all():
            raise InputError("<stream>", "NaN or infinite sample in audio chunk")
        return self._decide(*self.vad.scores(self._feats.push(chunk)), final=False)

    def flush(self) -> np.ndarray:
        return self._decide(*self.vad.scores(self._feats.flush()), final=True)


class GMMVad:
    """Speech / non-speech GMM pair over ``FEATURE_NAMES``; see the module docstring."""

    def __init__(self, speech: _GMM, noise: _GMM, mean: np.ndarray, scale: np.ndarray,
                 threshold: float = 0.0, context_past: int = 3, context_future: int = 3,
                 threshold_clean: float | None = None,
                 dyn_range: tuple[float, float] = (8.0, 12.0),
                 context_clean: tuple[int, int] | None = None,
                 edge_snr: float | None = None, edge_context: tuple[int, int] = (0, 0),
                 edge_dyn: float = 0.0, source: str = "<memory>"):
        self.speech, self.noise = speech, noise
        self.mean, self.scale = mean.astype(np.float64), scale.astype(np.float64)
        self._mean32 = self.mean.astype(np.float32)
        self._inv_scale32 = (1.0 / self.scale).astype(np.float32)
        self.threshold = float(threshold)
        self.threshold_clean = float(threshold if threshold_clean is None else threshold_clean)
        self.dyn_range = (float(dyn_range[0]), float(dyn_range[1]))
        self.context_past, self.context_future = int(context_past), int(context_future)
        ac, bc = context_clean if context_clean is not None else (context_past, context_future)
        # the clean smoothing window nests inside the main one
        self.context_clean = (min(int(ac), self.context_past), min(int(bc), self.context_future))
        # a speech frame needs a frame whose speech-band SNR reaches edge_snr (natural log)
        # within edge_context (past, future) frames, where the recording's recent
        # peak-over-floor range is at least edge_dyn (in heavy noise speech's own frames
        # have a low SNR); None: no such rule
        self.edge_snr = None if edge_snr is None else float(edge_snr)
        self.edge_dyn = float(edge_dyn)
        self.edge_context = (min(int(edge_context[0]), self.context_past),
                             min(int(edge_context[1]), self.context_future))
        self.source = source

    @property
    def lookahead_seconds(self) -> float:
        """How far past a frame's end the audio must reach before it is decided."""
        return self.context_future * FRAME_SECONDS + PAST / SR

    # ------------------------------------------------------------------ io
    @classmethod
    def load(cls, path: str | os.PathLike) -> GMMVad:
        p = os.fspath(path)
        try:
            z = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(p, f"not a VAD model file: {npz_problem(exc)}") from None
        with z:
            try:
                names = [str(s) for s in z["feature_names"]]
                if names != FEATURE_NAMES:
                    raise InputError(p, "VAD model was trained on other features "
                                        f"({len(names)} vs {len(FEATURE_NAMES)})")

                def gmm(prefix: str) -> _GMM:
                    return _GMM(z[f"{prefix}_weights"].astype(np.float64),
                                z[f"{prefix}_means"].astype(np.float64),
                                z[f"{prefix}_prec_chol"].astype(np.float64))

                ctx_clean = None
                if "context_clean" in z.files:
                    ctx_clean = tuple(int(v) for v in z["context_clean"])
                edge_snr, edge_ctx, edge_dyn = None, (0, 0), 0.0
                if "edge_snr" in z.files:
                    edge_snr = float(z["edge_snr"])
                    edge_ctx = tuple(int(v) for v in z["edge_context"])
                    edge_dyn = float(z["edge_dyn"])
                return cls(gmm("speech"), gmm("noise"), z["mean"], z["scale"],
                           float(z["threshold"]), int(z["context_past"]),
                           int(z["context_future"]), float(z["threshold_clean"]),
                           tuple(float(v) for v in z["dyn_range"]), ctx_clean,
                           edge_snr, edge_ctx, edge_dyn, source=p)
            except KeyError as exc:
                raise InputError(p, f"VAD model lacks {exc}") from None

    @classmethod
    def default(cls, narrow: bool = False) -> GMMVad:
        """The shipped model; ``narrow`` for band-limited input (``ser.listen.bandwidth``)."""
        return cls.load(NARROW_MODEL if narrow else DEFAULT_MODEL)

    def save(self, path: str | os.PathLike, **extra) -> None:
        arrays = {"feature_names": np.array(FEATURE_NAMES), "mean": self.mean,
                  "scale": self.scale, "threshold": np.float64(self.threshold),
                  "threshold_clean": np.float64(self.threshold_clean),
                  "dyn_range": np.array(self.dyn_range, dtype=np.float64),
                  "context_past": np.int64(self.context_past),
                  "context_future": np.int64(self.context_future),
                  "context_clean": np.array(self.context_clean, dtype=np.int64)}
        if self.edge_snr is not None:
            arrays["edge_snr"] = np.float64(self.edge_snr)
            arrays["edge_context"] = np.array(self.edge_context, dtype=np.int64)
            arrays["edge_dyn"] = np.float64(self.edge_dyn)
        for prefix, g in (("speech", self.speech), ("noise", self.noise)):
            arrays[f"{prefix}_weights"] = g.weights
            arrays[f"{prefix}_means"] = g.means
            arrays[f"{prefix}_prec_chol"] = g.prec_chol
        arrays.update(extra)
        np.savez_compressed(path, **arrays)

    # ------------------------------------------------------------------ scoring
    def llr_features(self, feats: np.ndarray) -> np.ndarray:
        """Per-frame log p(x | speech) - log p(x | non-speech), as float32."""
        if len(feats) == 0:
            return np.zeros(0, dtype=np.float32)
        x = (feats - self._mean32) * self._inv_scale32
        return self.speech.loglik(x) - self.noise.loglik(x)

    def cleanliness(self, feats: np.ndarray) -> np.ndarray:
        """0 (noisy) .. 1 (clean) per frame, from the recent peak-over-floor range."""
        lo, hi = self.dyn_range
        r = (feats[:, _DYN] - np.float32(lo)) * np.float32(1.0 / (hi - lo))
        return np.clip(r, 0.0, 1.0).astype(np.float32)

    def thresholds(self, feats: np.ndarray) -> np.ndarray:
        """Per-frame threshold: ``threshold`` in noise, ``threshold_clean`` where the
        recording's recent peak-over-floor range says it is clean (linear between)."""
        r = self.cleanliness(feats)
        t0, t1 = np.float32(self.threshold), np.float32(self.threshold_clean)
        return (t0 + (t1 - t0) * r).astype(np.float32)

    def energetic(self, feats: np.ndarray) -> np.ndarray:
        """Per frame: its speech-band SNR reaches ``edge_snr``, or the recording is too
        noisy for the edge rule (peak-over-floor under ``edge_dyn``); all True without it."""
        if self.edge_snr is None:
            return np.ones(len(feats), dtype=bool)
        return ((feats[:, _SNR_SPEECH] >= np.float32(self.edge_snr))
                | (feats[:, _DYN] < np.float32(self.edge_dyn)))

    def scores(self, feats: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per-frame LLR, threshold, cleanliness and energy flag: what the decision needs."""
        return (self.llr_features(feats), self.thresholds(feats), self.cleanliness(feats),
                self.energetic(feats))

    def llr(self, y: np.ndarray) -> np.ndarray:
        return self.llr_features(features(y))

    def stream(self) -> VadStream:
        return VadStream(self)

    def decide_scores(self, llr: np.ndarray, thr: np.ndarray, r: np.ndarray,
                      energetic: np.ndarray | None = None) -> np.ndarray:
        """Decisions from whole sequences of per-frame LLRs, thresholds, cleanliness and
        energy flags (:meth:`scores`; flags default to all True)."""
        s = self.stream()
        en = np.ones(len(llr), bool) if energetic is None else np.asarray(energetic, bool)
        return s._decide(np.asarray(llr, np.float32), np.asarray(thr, np.float32),
                         np.asarray(r, np.float32), en, final=True)

    def decide(self, y: np.ndarray) -> np.ndarray:
        """One bool per 20 ms frame of a whole 16 kHz signal (``ceil(len / 320)``)."""
        s = self.stream()
        return np.concatenate([s.push(y), s.flush()])


def n_frames(n_samples: int) -> int:
    """Decisions a signal of ``n_samples`` gets: every sample belongs to a frame."""
    return -(-int(n_samples) // FRAME)
