"""Audio input: any file soundfile reads, as 16 kHz mono float32, whole or in blocks.

Why it looks like this:

* Long recordings must not fill memory, so everything is built on
  :func:`iter_blocks`, which reads the file with ``soundfile`` block by block,
  mixes channels to mono and resamples with a stateful resampler
  (:class:`Resampler`).  :func:`load` is the concatenation of those blocks, so
  batch and streaming see the same samples, bit for bit.
* The resampler is libsoxr's (python-soxr: numpy only, a 0.3 MB wheel). It
  replaced a hand-written numpy Kaiser-windowed sinc, which it beats 18-60x on
  CPU at the same or better rejection of aliases (``bench/bench_resample.py``;
  ARCHITECTURE.md).
* Bad files raise :class:`ser.errors.InputError` naming the file and the
  problem in one line.  A file that turns bad part-way (NaN samples, a
  corrupt frame) raises at that point, after the good blocks were yielded,
  so a streaming consumer keeps what it already had.
* Clipped audio is processed; :class:`ClippingWarning` says how much.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import soundfile as sf

from ser.errors import InputError

SR = 16000
MIN_SECONDS = 0.02  # one VAD frame; anything shorter is not usable audio
CLIP_LEVEL = 0.999
CLIP_WARN_FRACTION = 0.001

_MAGIC = {b"RIFF": "WAV", b"RIFX": "WAV", b"RF64": "WAV", b"fLaC": "FLAC",
          b"OggS": "OGG", b"FORM": "AIFF", b".snd": "AU"}


class ClippingWarning(UserWarning):
    """The file has samples at full scale; it is processed anyway."""


@dataclass(frozen=True)
class AudioInfo:
    """What a file holds, before any conversion."""

    path: str
    samplerate: int
    channels: int
    frames: int
    duration: float
    format: str
    subtype: str


# --------------------------------------------------------------------------- resampling


class Resampler:
    """Stateful resampler to ``sr_out`` (libsoxr, "HQ" quality, through python-soxr).

    ``push(x)`` returns the output samples ready so far; ``flush()`` returns the rest.
    Feeding the same signal in any chunking gives the same output bit for bit, and
    the output has ``n_in * sr_out / sr_in`` samples in all, rounded to the nearest
    (the filter's delay is compensated). At the rate already wanted it passes samples through.
    """

    def __init__(self, sr_in: int, sr_out: int = SR):
        if sr_in <= 0 or sr_out <= 0:
            raise ValueError("sample rates must be positive")
        self.sr_in, self.sr_out = int(sr_in), int(sr_out)
        self.identity = self.sr_in == self.sr_out
        self._flushed = False
        if not self.identity:
            import soxr  # lazy: 16 kHz input, the usual case, never needs it

            self._stream = soxr.ResampleStream(self.sr_in, self.sr_out, 1, dtype="float32",
                                               quality="HQ")

    def push(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float32).reshape(-1)
        if self.identity:
            return x.copy()
        return self._stream.resample_chunk(x)

    def flush(self) -> np.ndarray:
        if self.identity or self._flushed:
            self._flushed = True
            return np.zeros(0, dtype=np.float32)
        self._flushed = True
        return self._stream.resample_chunk(np.zeros(0, np.float32), last=True)


def resample(y: np.ndarray, sr_in: int, sr_out: int = SR) -> np.ndarray:
    """Resample a whole array (same filter as the streaming path)."""
    r = Resampler(sr_in, sr_out)
    return np.concatenate([r.push(y), r.flush()])


# --------------------------------------------------------------------------- files


def _check_path(path: str | os.PathLike) -> str:
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(p, "no such file")
    if os.path.isdir(p):
        raise InputError(p, "is a directory, not an audio file")
    if os.path.getsize(p) == 0:
        raise InputError(p, "empty file (0 bytes)")
    return p


def _open_error(p: str, exc: Exception) -> InputError:
    with open(p, "rb") as fh:
        head = fh.read(12)
    msg = str(exc).split(":")[-1].strip() or type(exc).__name__
    fmt = _MAGIC.get(head[:4])
    if fmt is not None:
        return InputError(p, f"truncated or corrupt {fmt} header ({msg})")
    if "not recognised" in msg.lower() or "unknown format" in msg.lower():
        return InputError(p, "not an audio file (format not recognised)")
    return InputError(p, f"not an audio file ({msg})")


def _open(p: str) -> sf.SoundFile:
    try:
        return sf.SoundFile(p)
    except (sf.LibsndfileError, RuntimeError, TypeError, ValueError) as exc:
        raise _open_error(p, exc) from None


def info(path: str | os.PathLike) -> AudioInfo:
    """Header facts of an audio file (rate, channels, length) without reading samples."""
    p = _check_path(path)
    with _open(p) as f:
        frames = int(f.frames)
        return AudioInfo(p, int(f.samplerate), int(f.channels), frames,
                         frames / float(f.samplerate), f.format, f.subtype)


def _check_block(source: str, x: np.ndarray, t0: float) -> None:
    if not np.isfinite(x).all():
        bad = int(np.flatnonzero(~np.isfinite(x).reshape(len(x), -1).all(axis=1))[0])
        raise InputError(source, f"NaN or infinite sample at {t0 + bad / SR:.3f} s")


def _mono(block: np.ndarray) -> np.ndarray:
    if block.ndim == 2:
        block = block.mean(axis=1, dtype=np.float32) if block.shape[1] > 1 else block[:, 0]
    return np.ascontiguousarray(block, dtype=np.float32)


def _rechunk(blocks: Iterable[np.ndarray], size: int) -> Iterator[np.ndarray]:
    """Re-cut a stream of arrays into pieces of exactly ``size`` (last one shorter)."""
    pending: list[np.ndarray] = []
    have = 0
    for b in blocks:
        if len(b) == 0:
            continue
        pending.append(b)
        have += len(b)
        if have >= size:
            buf = np.concatenate(pending)
            n_full = len(buf) // size
            for i in range(n_full):
                yield buf[i * size:(i + 1) * size]
            rest = buf[n_full * size:]
            pending, have = ([rest], len(rest)) if len(rest) else ([], 0)
    if have:
        yield np.concatenate(pending)


def _iter_native(p: str, block_frames: int, stats: dict) -> Iterator[tuple[np.ndarray, int]]:
    """Mono float32 blocks at the file's own rate, checked as they are read."""
    with _open(p) as f:
        sr_in = int(f.samplerate)
        if f.frames == 0:
            raise InputError(p, "no audio samples (0 frames)")
        if f.frames / sr_in < MIN_SECONDS:
            raise InputError(p, f"too short: {f.frames} sample(s) "
                                f"({1000 * f.frames / sr_in:.2f} ms); need at least "
                                f"{1000 * MIN_SECONDS:.0f} ms")
        pos = 0
        while True:
            try:
                block = f.read(block_frames, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                raise InputError(p, f"unreadable at {pos / sr_in:.3f} s "
                                    f"({str(exc).split(':')[-1].strip()})") from None
            if len(block) == 0:
                break
            if not np.isfinite(block).all():
                rows = ~np.isfinite(block).all(axis=1)
                bad = pos + int(np.flatnonzero(rows)[0])
                raise InputError(p, f"NaN or infinite sample at {bad / sr_in:.3f} s")
            clipped = int((np.abs(block) >= CLIP_LEVEL).any(axis=1).sum())
            stats["clipped"] += clipped
            stats["frames"] += len(block)
            pos += len(block)
            yield _mono(np.clip(block, -1.0, 1.0)), sr_in
        if pos == 0:
            raise InputError(p, "no audio samples could be read")


def iter_blocks(path: str | os.PathLike, block_seconds: float = 10.0,
                sr: int = SR) -> Iterator[np.ndarray]:
    """Float32 mono blocks of ``block_seconds`` at ``sr`` (last one shorter).

    Memory stays flat in file length.  Errors found part-way raise
    :class:`InputError` after the good blocks were yielded.
    """
    p = _check_path(path)
    stats = {"clipped": 0, "frames": 0}
    size = max(1, int(round(block_seconds * sr)))

    def converted() -> Iterator[np.ndarray]:
        res: Resampler | None = None
        for block, sr_in in _iter_native(p, max(1024, int(block_seconds * 48000)), stats):
            if res is None:
                res = Resampler(sr_in, sr)
            yield res.push(block)
        if res is not None:
            yield res.flush()

    yield from _rechunk(converted(), size)
    if stats["frames"] and stats["clipped"] / stats["frames"] > CLIP_WARN_FRACTION:
        warnings.warn(ClippingWarning(
            f"{p}: {100 * stats['clipped'] / stats['frames']:.2f}% of samples clipped "
            "(processed anyway)"), stacklevel=2)


def load(path: str | os.PathLike, sr: int = SR) -> np.ndarray:
    """The whole file as float32 mono in [-1, 1] at ``sr``."""
    blocks = list(iter_blocks(path, block_seconds=30.0, sr=sr))
    return np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.float32)


# --------------------------------------------------------------------------- chunk sources


class _Paced:
    """Sleeps so that chunks leave no faster than ``speed`` x real time."""

    def __init__(self, speed: float):
        self.speed = float(speed)
        self._t0: float | None = None
        self._sent = 0

    def wait(self, n: int) -> None:
        if self.speed <= 0:
            return
        if self._t0 is None:
            self._t0 = time.monotonic()
        self._sent += n
        due = self._t0 + self._sent / SR / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class FileSource:
    """A file replayed like a microphone: 16 kHz float32 chunks of ``chunk_seconds``.

    ``speed=1`` paces chunks at real time (each chunk is released once its
    audio would have been recorded), ``speed=0`` delivers as fast as possible.
    Iterating twice replays the file from the start.
    """

    def __init__(self, path: str | os.PathLike, chunk_seconds: float = 0.1, speed: float = 0.0):
        self.path = _check_path(path)
        self.info = info(self.path)
        self.chunk_seconds = float(chunk_seconds)
        self.speed = float(speed)
        self.sr = SR
        if self.chunk_seconds <= 0:
            raise ValueError("chunk_seconds must be positive")

    @property
    def duration(self) -> float:
        return self.info.duration

    def __iter__(self) -> Iterator[np.ndarray]:
        pace = _Paced(self.speed)
        size = max(1, int(round(self.chunk_seconds * SR)))
        for chunk in _rechunk(iter_blocks(self.path, block_seconds=max(1.0, self.chunk_seconds)),
                              size):
            # a chunk is available when its last sample has been "recorded"
            pace.wait(len(chunk))
            yield chunk


class ArraySource:
    """The same chunk interface over an in-memory signal (resampled to 16 kHz)."""

    def __init__(self, y: np.ndarray, sr: int = SR, chunk_seconds: float = 0.1,
                 speed: float = 0.0, name: str = "<array>"):
        y = np.asarray(y, dtype=np.float32)
        if y.ndim == 2:
            y = _mono(y)
        if y.ndim != 1:
            raise InputError(name, f"expected a 1-D or (n, channels) signal, got shape {y.shape}")
        if not np.isfinite(y).all():
            bad = int(np.flatnonzero(~np.isfinite(y))[0])
            raise InputError(name, f"NaN or infinite sample at {bad / sr:.3f} s")
        self.y, self.sr_in, self.name = y, int(sr), name
        self.chunk_seconds = float(chunk_seconds)
        self.speed = float(speed)
        self.sr = SR

    @property
    def duration(self) -> float:
        return len(self.y) / self.sr_in

    def __iter__(self) -> Iterator[np.ndarray]:
        pace = _Paced(self.speed)
        size = max(1, int(round(self.chunk_seconds * SR)))
        res = Resampler(self.sr_in, SR)
        step = max(1, int(round(self.chunk_seconds * self.sr_in)))

        def converted() -> Iterator[np.ndarray]:
            for i in range(0, len(self.y), step):
                yield res.push(self.y[i:i + step])
            yield res.flush()

        for chunk in _rechunk(converted(), size):
            pace.wait(len(chunk))
            yield chunk
