"""The whole chain as one object: audio -> listener (GMM VAD + wearer gate) -> segmenter
-> features -> LSTM.

:class:`StreamRecognizer` is the primary form: it takes 16 kHz chunks (a
microphone, or a file replayed as one) and returns each utterance's result as
soon as the segmenter closes it.  :meth:`Recognizer.recognize_file` feeds a
file through the same object block by block, so file and stream results are
the same by construction and memory stays flat in the file's length: only the
audio of the utterance still open is kept.

:class:`MultiStreamRecognizer` runs several microphones recorded together
(one per child) and attributes each utterance to the microphone that hears
it loudest (``ser.listen.crosstalk``) *before* it is classified, so a
child's running statistics and arousal never take in another child's speech.

Per-stream normalisation: each stream owns running feature statistics primed
by the model's global ones (``ArousalModel.normalizer``), the deployment form
of per-speaker normalisation (one child, one lapel microphone).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ser import audio, features
from ser.listen import Listener, bandwidth
from ser.listen.crosstalk import Attribution, CrossTalk
from ser.pitch_rank import PitchRank, mean_f0
from ser.runtime import ArousalModel
from ser.segment import FRAME_SECONDS, StreamSegmenter, Utterance
from ser.vad import GMMVad

FRAME_SAMPLES = int(round(FRAME_SECONDS * audio.SR))


@dataclass(frozen=True)
class UtteranceResult:
    """One classified utterance; times in seconds on the stream's clock."""

    start: float
    end: float
    arousal: str  # "high" | "low"
    p_high: float

    def to_dict(self) -> dict:
        return {"start": round(self.start, 3), "end": round(self.end, 3),
                "arousal": self.arousal, "p_high": round(self.p_high, 4)}


@dataclass
class FileResult:
    """All utterances of one file, with the summary of the paper's arousal table."""

    file: str
    duration: float
    utterances: list[UtteranceResult] = field(default_factory=list)

    def summary(self) -> dict:
        n = len(self.utterances)
        high = sum(u.arousal == "high" for u in self.utterances)
        return {
            "utterances": n,
            "high_pct": round(100.0 * high / n, 1) if n else 0.0,
            "low_pct": round(100.0 * (n - high) / n, 1) if n else 0.0,
        }

    def to_dict(self) -> dict:
        return {
            "file": self.file,
            "duration": round(self.duration, 3),
            "utterances": [u.to_dict() for u in self.utterances],
            "summary": self.summary(),
        }


class Recognizer:
    """A loaded model and listener; cheap to make streams from (one per microphone).

    ``wearer=True`` (default) hears only the microphone's wearer (a lapel
    microphone among other children); ``wearer=False`` anyone who speaks.
    """

    def __init__(self, model_path: str | Path | None = None, *, vad: GMMVad | None = None,
                 threshold: float = 0.5, min_silence: float = 0.5, min_utterance: float = 1.0,
                 max_utterance: float = 30.0, wearer: bool = True):
        self.model = ArousalModel.load(model_path)
        self.vad = vad or GMMVad.default()
        self.wearer = bool(wearer)
        self.listener = Listener(self.vad, wearer=wearer)
        self._narrow: Listener | None = None
        self.threshold = float(threshold)
        self.min_silence = float(min_silence)
        self.min_utterance = float(min_utterance)
        self.max_utterance = float(max_utterance)

    @classmethod
    def from_pretrained(cls, **kwargs) -> Recognizer:
        """The shipped default model (trained by ``recipes/aggregate``)."""
        return cls(None, **kwargs)

    def listener_for(self, narrow: bool) -> Listener:
        """The listener for full-band input, or (loaded once, when first needed) the
        narrow-band one for 8 kHz and telephone-band input."""
        if not narrow:
            return self.listener
        if self._narrow is None:
            self._narrow = Listener(GMMVad.default(narrow=True), self.listener.gate,
                                    wearer=self.wearer)
        return self._narrow

    def stream(self, normalizer=None, accept: Callable[[float, float], bool] | None = None,
               narrow: bool = False) -> StreamRecognizer:
        """A fresh stream with its own listener state and segmenter. Its normalisation
        statistics are its own too, unless ``normalizer`` (from another stream of the
        same speaker, e.g. the previous file) carries them over.  ``accept(start, end)``,
        when given, is asked before each utterance (or window) is classified; what it
        refuses is neither classified nor added to the statistics.  ``narrow`` takes
        the narrow-band VAD (8 kHz or telephone-band input)."""
        return StreamRecognizer(self, normalizer, accept, narrow)

    def streams(self, mics: Sequence[str], normalizers: Mapping[str, object] | None = None
                ) -> MultiStreamRecognizer:
        """Streams for microphones recorded together, with cross-talk attributed."""
        return MultiStreamRecognizer(self, mics, normalizers)

    def recognize_file(self, path: str | Path, segment: str = "vad",
                       normalizer=None) -> FileResult:
        """Utterance results of one file; ``segment="none"`` classifies it whole.
        ``normalizer`` (:meth:`ArousalModel.normalizer`) carries a speaker's running
        statistics across files; by default each file starts from the model's prior."""
        path = str(path)
        if segment == "none":
            y = audio.load(path)
            result = FileResult(path, len(y) / audio.SR)
            if len(y):
                result.utterances.append(self.stream(normalizer).classify(y, 0.0))
            return result
        if segment != "vad":
            raise ValueError(f"segment must be 'vad' or 'none', not {segment!r}")
        band = bandwidth.scan_file(path)
        if band.narrow:
            warnings.warn(bandwidth.BandLimitedWarning(bandwidth.notice(path, band)),
                          stacklevel=2)
        stream = self.stream(normalizer, narrow=band.narrow)
        result = FileResult(path, 0.0)
        for block in audio.iter_blocks(path, block_seconds=10.0):
            result.utterances += stream.push(block)
        result.utterances += stream.flush()
        result.duration = stream.samples_seen / audio.SR
        return result

    def recognize_array(self, y: np.ndarray, sr: int = audio.SR) -> FileResult:
        """The same as :meth:`recognize_file` for samples already in memory."""
        stream = self.stream()
        result = FileResult("<array>", 0.0)
        for chunk in audio.ArraySource(y, sr, chunk_seconds=10.0):
            result.utterances += stream.push(chunk)
        result.utterances += stream.flush()
        result.duration = stream.samples_seen / audio.SR
        return result


class StreamRecognizer:
    """Chunks in, closed utterances' results out; keeps only the open utterance's audio."""

    def __init__(self, recognizer: Recognizer, normalizer=None,
                 accept: Callable[[float, float], bool] | None = None, narrow: bool = False):
        self.recognizer = recognizer
        self.model = recognizer.model
        self.listener = recognizer.listener_for(narrow).stream()
        self.accept = accept
        self.segmenter = StreamSegmenter(FRAME_SECONDS, recognizer.min_silence,
                                         recognizer.min_utterance)
        self.normalizer = normalizer if normalizer is not None else self.model.normalizer()
        # stream options of the model (ser/export.py): which members answer a stream's
        # utterances, and the share of the utterance's pitch rank in the stream
        norm = self.model.config.get("normalization", {})
        answer = norm.get("stream_answer", "auto")
        self.answer = None if answer == "auto" else answer
        self.f0_rank_weight = float(norm.get("f0_rank_weight", 0.0))
        self.pitch_rank = (PitchRank(float(norm.get("f0_rank_prior", 2.0)))
                           if self.f0_rank_weight > 0 else None)
        self._buffer = np.zeros(0, np.float32)
        self._buffer_start = 0  # stream sample index of _buffer[0]
        self._partial_frame: int | None = None  # open utterance already classified in part
        self._done_until = 0  # stream sample up to which that utterance is classified
        self.samples_seen = 0
        self.utterances = 0

    def push(self, chunk: np.ndarray) -> list[UtteranceResult]:
        """Add 16 kHz mono samples; returns the utterances that closed."""
        chunk = np.asarray(chunk, dtype=np.float32).reshape(-1)
        self.samples_seen += len(chunk)
        self._buffer = np.concatenate([self._buffer, chunk]) if len(self._buffer) else chunk.copy()
        closed = self.segmenter.push(self.listener.push(chunk))
        return self._finish(closed)

    def flush(self) -> list[UtteranceResult]:
        """End of stream: decide the last frames and close any open utterance."""
        closed = self.segmenter.push(self.listener.flush()) + self.segmenter.flush()
        return self._finish(closed, final=True)

    def classify(self, y: np.ndarray, start: float) -> UtteranceResult:
        """Classify one utterance's samples with this stream's running statistics."""
        x = features.extract(y)
        self.normalizer.update(x)
        p_high = float(self.model.p_high([x], self.normalizer.stats(), answer=self.answer)[0])
        if self.pitch_rank is not None:
            rank = self.pitch_rank.update(mean_f0(x))
            p_high = (1.0 - self.f0_rank_weight) * p_high + self.f0_rank_weight * rank
        self.utterances += 1
        label = "high" if p_high >= self.recognizer.threshold else "low"
        return UtteranceResult(start, start + len(y) / audio.SR, label, p_high)

    # -- internals -----------------------------------------------------------

    def _finish(self, closed: list[Utterance], final: bool = False) -> list[UtteranceResult]:
        results = [r for u in closed for r in self._classify_utterance(u)]
        if not final:
            results += self._classify_long_open()
        self._trim(final)
        return results

    def _windows(self, a: int, b: int, partial: bool) -> list[UtteranceResult]:
        """Classify samples [a, b) in windows of ``max_utterance``; a short tail after
        at least one window carries little evidence and is dropped."""
        window = int(self.recognizer.max_utterance * audio.SR)
        min_tail = self.recognizer.min_utterance * audio.SR
        out = []
        for i in range(a, b, window):
            piece = self._buffer[i - self._buffer_start: min(b, i + window) - self._buffer_start]
            if len(piece) < window and (partial or i > a) and len(piece) < min_tail:
                break
            if self.accept is None or self.accept(i / audio.SR, (i + len(piece)) / audio.SR):
                out.append(self.classify(piece, i / audio.SR))
        return out

    def _classify_utterance(self, u: Utterance) -> list[UtteranceResult]:
        """A closed utterance; what an early window already classified is skipped."""
        a = int(round(u.start * audio.SR))
        b = int(round(u.end * audio.SR))
        partial = self._partial_frame is not None and a == self._partial_frame * FRAME_SAMPLES
        if partial:
            a = self._done_until
        self._partial_frame = None
        return self._windows(max(a, self._buffer_start), b, partial)

    def _classify_long_open(self) -> list[UtteranceResult]:
        """An utterance that stays open (continuous speech or noise) is classified in
        ``max_utterance`` windows as they fill, so memory does not grow with it; the
        window boundaries are those :meth:`_classify_utterance` would use at its close."""
        open_frame = self.segmenter.open_start_frame
        if open_frame is None:
            return []
        start = self._done_until if self._partial_frame == open_frame else open_frame * FRAME_SAMPLES
        window = int(self.recognizer.max_utterance * audio.SR)
        # only windows the utterance surely covers: it ends at its last speech frame or later
        speech_until = self.segmenter.open_end_frame * FRAME_SAMPLES
        out = []
        while speech_until - start >= window:
            piece = self._buffer[start - self._buffer_start: start + window - self._buffer_start]
            if self.accept is None or self.accept(start / audio.SR, (start + window) / audio.SR):
                out.append(self.classify(piece, start / audio.SR))
            start += window
        if out:
            self._partial_frame, self._done_until = open_frame, start
        return out

    def _trim(self, final: bool) -> None:
        """Drop audio that no open or future utterance can still need."""
        if final:
            keep_from = self.samples_seen
        elif self._partial_frame is not None:
            keep_from = self._done_until
        else:
            open_frame = self.segmenter.open_start_frame
            first_needed = open_frame if open_frame is not None else self.segmenter.frames_seen
            keep_from = first_needed * FRAME_SAMPLES
        drop = keep_from - self._buffer_start
        if drop > 0:
            self._buffer = self._buffer[drop:]
            self._buffer_start += drop

    @property
    def state(self) -> dict:
        """A small view of the stream for logs and tests."""
        return {"samples_seen": self.samples_seen, "utterances": self.utterances,
                "buffered_seconds": len(self._buffer) / audio.SR}


class MultiStreamRecognizer:
    """Microphones recorded together (one per child), each with its own stream.

    ``push({mic: chunk})`` takes the same stretch of time from every
    microphone and returns ``(mic, result)`` for each utterance that closed
    and belongs to that microphone's wearer.  An utterance another microphone
    hears louder is not classified; its :class:`Attribution` (``crosstalk``
    true) is in :attr:`attributions`, as are those kept.
    """

    def __init__(self, recognizer: Recognizer, mics: Sequence[str],
                 normalizers: Mapping[str, object] | None = None):
        self.crosstalk = CrossTalk()
        self.attributions: list[Attribution] = []
        normalizers = normalizers or {}
        self.streams = {}
        for mic in mics:
            self.crosstalk.add(mic)
            self.streams[mic] = recognizer.stream(normalizers.get(mic), self._acceptor(mic))

    def _acceptor(self, mic: str) -> Callable[[float, float], bool]:
        def accept(start: float, end: float) -> bool:
            a = self.crosstalk.attribute(mic, start, end)
            self.attributions.append(a)
            return not a.crosstalk
        return accept

    def push(self, chunks: Mapping[str, np.ndarray]) -> list[tuple[str, UtteranceResult]]:
        for mic, chunk in chunks.items():
            self.crosstalk.push(mic, chunk)
        return [(mic, r) for mic, chunk in chunks.items() for r in self.streams[mic].push(chunk)]

    def flush(self) -> list[tuple[str, UtteranceResult]]:
        return [(mic, r) for mic, s in self.streams.items() for r in s.flush()]


__all__ = ["FileResult", "MultiStreamRecognizer", "Recognizer", "StreamRecognizer",
           "UtteranceResult"]
