"""Per-frame level descriptors, relative to the recording's own running statistics.

Why these: on a lapel microphone the wearer is near and loud, the other
children are far and quieter (10-20 dB), and both are speech, so spectral
cues barely tell them apart while level does.  Level alone is not enough
either: a child's calm speech is 15-20 dB softer than their excited speech,
and a noisy room lifts the floor.  So each frame's level is described against
several running references, and the wearer gate (``ser.listen.wearer``)
learns how to weigh them:

* ``s3``: the frame's level, energy-averaged over +-3 frames (140 ms); ``s10``
  the same over +-10 frames (420 ms);
* floors: the minimum of ``s3`` over the last 3 s and 10 s (the background:
  noise, or the valleys of continuous background talk);
* the 90th percentile of ``s3`` over the speech frames of the last 30 s (the
  wearer's loud level), the median over all frames and the 20th percentile
  over the speech frames of the last 10 s (the background talkers' level
  where they fill the wearer's pauses); updated once per second, from the
  seconds before;
* the peak of ``s3`` from 0.5 s before to 0.1 s after the frame (is it a
  valley inside louder speech?);
* the share of VAD speech frames over the last 4 s (continuous babble keeps
  the VAD on), and the VAD's decision itself.

Every descriptor is a difference of levels in dB or a share, so a gain
change shifts nothing (up to float rounding), and a level is the frame's
power about its own mean, so a DC offset shifts nothing either.  **Look-ahead: 10 frames
(200 ms) of audio** past the frame.  :class:`LevelStream` computes them
online with exact running minima and fixed once-per-second updates, so a
stream gives the same rows however it is chunked; :func:`descriptors` is
that stream fed all at once.
"""

from __future__ import annotations

import numpy as np

from ser.vad import FRAME, _sliding_min

NAMES = ("s3_over_floor10", "s3_over_floor3", "s3_under_loud", "s3_over_median",
         "s3_over_low", "s10_over_floor10", "peak_over_s3", "speech_share", "vad",
         "loud_over_floor10")
LOOKAHEAD_FRAMES = 10
_SHORT, _LONG = 3, 10  # half-widths of the level windows, frames
_FLOOR_SHORT, _FLOOR_LONG = 150, 500  # 3 s, 10 s
_PEAK_BACK, _PEAK_AHEAD = 25, 5
_PEAK_WIDTH = _PEAK_BACK + _PEAK_AHEAD + 1
_SHARE = 200  # 4 s
_BLOCK = 50  # the percentiles move once per second
_LOUD_BLOCKS, _MID_BLOCKS = 30, 10
_MIN_FOR_PCT = 25
_HIST = _LOUD_BLOCKS * _BLOCK  # frames of history the percentiles need
_EPS = 1e-30  # guards log(0) only: any real level stays relative (gain-free)
_CLIP = 60.0


def frame_energy(y: np.ndarray) -> np.ndarray:
    """Power per 20 ms frame about the frame's own mean (the VAD's framing; the last
    frame zero-padded): a DC offset, which cheap recorders add and no voice makes,
    moves no level."""
    y = np.asarray(y, np.float32)
    n = len(y) // FRAME
    x = y[:n * FRAME].reshape(n, FRAME)
    x = x - x.mean(axis=1, dtype=np.float64, keepdims=True).astype(np.float32)
    e = np.einsum("ij,ij->i", x, x).astype(np.float64)  # no float64 copy of the signal
    if len(y) > n * FRAME:
        rest = np.zeros(FRAME)
        rest[:len(y) - n * FRAME] = y[n * FRAME:]
        rest -= rest.mean()
        e = np.append(e, rest @ rest)
    return e / FRAME


class FrameEnergies:
    """A stream's frame energies: ``push(chunk)`` -> those of the frames it completed,
    ``flush()`` -> the last, zero-padded frame's (if any)."""

    def __init__(self):
        self._tail = np.zeros(0, np.float32)  # samples of the frame not yet complete

    def push(self, chunk: np.ndarray) -> np.ndarray:
        buf = np.concatenate([self._tail, np.asarray(chunk, np.float32).reshape(-1)])
        whole = len(buf) // FRAME * FRAME
        self._tail = buf[whole:]
        return frame_energy(buf[:whole])

    def flush(self) -> np.ndarray:
        e = frame_energy(self._tail)
        self._tail = np.zeros(0, np.float32)
        return e


def _window_db(e: np.ndarray, half: int, n: int) -> np.ndarray:
    """10 log10 of the mean of ``e`` over +-half around rows half .. half+n-1.

    Each window is summed on its own (not by a running sum), so a row's value
    does not depend on where a stream's chunks began.
    """
    win = np.lib.stride_tricks.sliding_window_view(e[:n + 2 * half], 2 * half + 1)
    return 10.0 * np.log10(win.sum(axis=1) / (2 * half + 1) + _EPS)


class LevelStream:
    """Descriptor rows (``NAMES``) of frames whose look-ahead has arrived.

    ``push(energies, decisions)`` takes the next frames' energies
    (:func:`frame_energy`) and the VAD's decisions, each as far as known;
    a frame's row is produced once its decision and 10 more frames of
    energy are in.  ``flush()`` ends the stream (energy zero after the end).
    """

    def __init__(self):
        self._e = np.zeros(_LONG)  # energies from absolute frame self._done - _LONG on
        self._d = np.zeros(0, bool)  # decisions of frames self._done on
        self._done = 0  # frames described
        self._s3_hist = np.zeros(0)  # s3 of the last _HIST frames before self._done
        self._d_hist = np.zeros(0, bool)
        self._min_short = np.full((_FLOOR_SHORT - 1, 1), np.inf, np.float32)
        self._min_long = np.full((_FLOOR_LONG - 1, 1), np.inf, np.float32)
        self._peak_hist = np.full((_PEAK_WIDTH - 1, 1), np.inf, np.float32)  # -s3 before
        self._share_hist = np.zeros(_SHARE - 1, np.int64)
        self._pct = (np.nan, np.nan, np.nan)  # loud, median, low of the current second

    def push(self, energies: np.ndarray, decisions: np.ndarray) -> np.ndarray:
        self._e = np.concatenate([self._e, np.asarray(energies, np.float64)])
        self._d = np.concatenate([self._d, np.asarray(decisions, bool)])
        n = min(len(self._d), len(self._e) - 2 * _LONG)
        return self._run(max(0, n))

    def flush(self, decisions: np.ndarray | None = None) -> np.ndarray:
        if decisions is not None:
            self._d = np.concatenate([self._d, np.asarray(decisions, bool)])
        n = len(self._d)
        need = n + 2 * _LONG
        if len(self._e) < need:
            self._e = np.concatenate([self._e, np.zeros(need - len(self._e))])
        return self._run(n)

    def _run(self, n: int) -> np.ndarray:
        if n <= 0:
            return np.zeros((0, len(NAMES)), np.float32)
        e = self._e  # frame done + k sits at e[_LONG + k]; e reaches frame done + n + 9
        s10 = _window_db(e, _LONG, n)
        # s3 of the frames and of the _PEAK_AHEAD frames after them (their energy is in)
        s3x = _window_db(e[_LONG - _SHORT:], _SHORT, n + _PEAK_AHEAD)
        s3 = s3x[:n]
        d = self._d[:n]
        s3c = s3[:, None].astype(np.float32)
        f_short = _sliding_min(self._min_short, s3c, _FLOOR_SHORT)[:, 0].astype(np.float64)
        f_long = _sliding_min(self._min_long, s3c, _FLOOR_LONG)[:, 0].astype(np.float64)
        self._min_short = np.concatenate([self._min_short, s3c])[-(_FLOOR_SHORT - 1):]
        self._min_long = np.concatenate([self._min_long, s3c])[-(_FLOOR_LONG - 1):]
        # peak over [t - 25, t + 5]: a running max over 31 frames, read 5 frames late
        neg = -s3x[:, None].astype(np.float32)
        peak = -_sliding_min(self._peak_hist, neg, _PEAK_WIDTH)[_PEAK_AHEAD:, 0]
        self._peak_hist = np.concatenate([self._peak_hist, neg[:n]])[-(_PEAK_WIDTH - 1):]
        # share of speech frames over the last 4 s
        dd = np.concatenate([self._share_hist, d.astype(np.int64)])
        c = np.cumsum(np.concatenate([[0], dd]))  # integer counts: exact in any chunking
        t = self._done + np.arange(n)
        i = np.arange(n) + len(self._share_hist) + 1
        width = np.minimum(t + 1, _SHARE)
        share = (c[i] - c[i - width]) / width
        self._share_hist = dd[-(_SHARE - 1):]
        # once-per-second percentiles, from the seconds before
        hist_s = np.concatenate([self._s3_hist, s3])
        hist_d = np.concatenate([self._d_hist, d])
        off = len(self._s3_hist) - self._done  # index in hist of absolute frame 0
        pct = np.empty((n, 3))
        first = -(-max(self._done, 1) // _BLOCK) * _BLOCK  # first update at or after done
        edges = sorted({0, n, *(b - self._done for b in range(first, self._done + n, _BLOCK))})
        for a, b in zip(edges[:-1], edges[1:]):
            if a > 0 or (self._done > 0 and self._done % _BLOCK == 0):
                self._pct = _percentiles(hist_s, hist_d, off + self._done + a)
            pct[a:b] = self._pct
        self._s3_hist = hist_s[-_HIST:]
        self._d_hist = hist_d[-_HIST:]
        loud = np.where(np.isnan(pct[:, 0]), s3, pct[:, 0])
        mid = np.where(np.isnan(pct[:, 1]), f_short, pct[:, 1])
        low = np.where(np.isnan(pct[:, 2]), f_short, pct[:, 2])
        rows = np.stack([s3 - f_long, s3 - f_short, s3 - loud, s3 - mid, s3 - low,
                         s10 - f_long, peak - s3, share, d.astype(np.float64),
                         loud - f_long], axis=1)
        self._e = self._e[n:]
        self._d = self._d[n:]
        self._done += n
        return np.clip(rows, -_CLIP, _CLIP).astype(np.float32)


def _percentiles(hist_s: np.ndarray, hist_d: np.ndarray, end: int) -> tuple:
    """Loud, median and low levels from the frames before index ``end`` of the history."""
    s, d = hist_s[max(0, end - _LOUD_BLOCKS * _BLOCK):end], hist_d[
        max(0, end - _LOUD_BLOCKS * _BLOCK):end]
    def pct(a: np.ndarray, q: float) -> float:
        return _quantile(a, q) if len(a) >= _MIN_FOR_PCT else np.nan

    s10, d10 = s[-_MID_BLOCKS * _BLOCK:], d[-_MID_BLOCKS * _BLOCK:]
    return pct(s[d], 0.9), pct(s10, 0.5), pct(s10[d10], 0.2)


def _quantile(a: np.ndarray, q: float) -> float:
    """``np.percentile(a, 100 * q)`` (linear rule) from a partial sort of the two
    order statistics it needs: the same value, a few times cheaper than a sort."""
    pos = q * (len(a) - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, len(a) - 1)
    part = np.partition(a, (lo, hi))
    return float(part[lo] + (pos - lo) * (part[hi] - part[lo]))


def descriptors(y: np.ndarray, decisions: np.ndarray) -> np.ndarray:
    """Rows of :data:`NAMES` for a whole signal and its VAD decisions (one stream)."""
    ls = LevelStream()
    d = np.asarray(decisions, bool)
    return np.concatenate([ls.push(frame_energy(y), d), ls.flush()])
