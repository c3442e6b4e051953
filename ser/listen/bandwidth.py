"""Band-limited input: 8 kHz recorders and telephone-band (300-3400 Hz) audio.

The shipped GMM VAD learned speech from full-band frames, whose fricatives
and upper harmonics reach 8 kHz; a signal with nothing above 4 kHz looks
like no speech to it (0 utterances on EmoDB at 8 kHz).  So the listener
switches to the narrow-band VAD (the same recipe fitted on band-limited
sessions) when the input is band-limited, and says so in one line.

Band-limited means: the file was recorded at 8 kHz or less, or, over the
loudest fifth of its first ``SCAN_SECONDS``, the energy above 4.2 kHz is
under ``NARROW_DB`` (-40 dB) of the whole.  Full-band speech keeps -15 to
-30 dB there, and noise only adds to it, so the test errs towards full band.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

from ser import audio
from ser.errors import InputError

SCAN_SECONDS = 30.0
NARROW_DB = -40.0
EDGE_HZ = 4200.0
_N_FFT = 512


class BandLimitedWarning(UserWarning):
    """The input is band-limited; the narrow-band VAD hears it."""


@dataclass(frozen=True)
class Band:
    """What the scan found: ``narrow`` and the one-line reason."""

    narrow: bool
    why: str


def high_band_db(y: np.ndarray, sr: int = audio.SR) -> float:
    """Energy above 4.2 kHz relative to all, in dB, over the loudest fifth of the frames."""
    n = len(y) // _N_FFT
    if n == 0:
        return 0.0
    frames = y[:n * _N_FFT].reshape(n, _N_FFT).astype(np.float64) * np.hanning(_N_FFT)
    power = np.abs(np.fft.rfft(frames, axis=1)) ** 2
    total = power.sum(axis=1)
    loud = total >= np.quantile(total, 0.8)
    if total[loud].sum() <= 0:
        return 0.0  # digital silence: nothing to say
    hi = power[:, np.fft.rfftfreq(_N_FFT, 1 / sr) >= EDGE_HZ][loud].sum()
    return float(10.0 * np.log10(hi / total[loud].sum() + 1e-30))


def detect(y: np.ndarray, sr: int = audio.SR) -> Band:
    """Is this 16 kHz signal band-limited?"""
    db = high_band_db(y, sr)
    if db < NARROW_DB:
        return Band(True, f"nothing above {EDGE_HZ / 1000:.1f} kHz ({db:.0f} dB)")
    return Band(False, "full band")


def scan_file(path: str | os.PathLike) -> Band:
    """The file's band, from its sample rate or its first ``SCAN_SECONDS``.

    A look ahead, not the reading: its warnings are left to the pass that reads the
    file, and a file that turns bad part-way is judged on what came before (the
    reading pass reports the fault, after what it could use)."""
    info = audio.info(path)
    if info.samplerate <= 8000:
        return Band(True, f"recorded at {info.samplerate} Hz")
    blocks, got = [], 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            for block in audio.iter_blocks(path, block_seconds=10.0):
                blocks.append(block)
                got += len(block)
                if got >= SCAN_SECONDS * audio.SR:
                    break
        except InputError:
            pass
    return detect(np.concatenate(blocks) if blocks else np.zeros(0, np.float32))


def notice(path: str, band: Band) -> str:
    """The one line the user reads when a file is band-limited."""
    return (f"{path}: band-limited input ({band.why}): segmented with the narrow-band VAD; "
            "arousal comes from a model trained on full-band speech and may be less accurate")
