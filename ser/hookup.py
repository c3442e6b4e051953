"""Where speech recognition meets the planner: utterances become arousal observations.

This is the one module of ``ser/`` that imports ``planner/``. Each child's
microphone is replayed as a stream through its own
:class:`ser.recognize.StreamRecognizer` (its own normalisation state); every
utterance result becomes an :class:`planner.loop.Observation` of that child's
``arousal`` fluent, and the loop does the rest.

The mapping, documented because the planner's thresholds depend on it:

* value: ``a = 2 * p_high - 1``, so p_high 0.5 maps to 0, the domain's border
  between low and high arousal, and the range is the domain's [-1, 1];
* confidence: the gain of a scalar Kalman filter over the child's arousal.
  The hookup keeps the filter's variance ``P`` (prior ``prior_var``; it grows
  by ``process_var`` per second between utterances, because children change)
  and gives each utterance a measurement variance ``measurement_var / w``,
  where ``w = min(1, duration / full_weight_seconds)`` trusts longer utterances
  more. The gain ``K = P / (P + R)`` is sent as the confidence and the loop
  moves its belief by ``K * (a - belief)``: the loop holds the filter's mean,
  because the domain model also moves arousal (a social action raises it),
  and the hookup its variance. With the defaults one utterance moves the
  belief by about a quarter of the way (a third at most), so one noisy
  utterance does not flip the plan, while three or four in a row do; the
  filter never settles below a gain of about 0.2, so a child who changes is
  followed within a few utterances.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import planner
from planner.loop import (
    EventLog,
    FailureSpec,
    Loop,
    LoopConfig,
    Observation,
    ObservationFile,
    StreamLost,
    make_clock,
)
from ser.errors import InputError

CHUNK_SECONDS = 0.1
DOMAIN_DIR = Path(planner.__file__).resolve().parent / "domains" / "squirrel_emotion"
#: The paper's social strategies: what the robot may do alone when no plan is found.
SAFE_ACTIONS = ("maintain-happiness", "improve-boredom", "improve-sadness",
                "accommodate-sadness", "improve-distress", "accommodate-distress")


def arousal_value(p_high: float) -> float:
    """Probability of high arousal -> the domain's arousal scale [-1, 1] (0.5 -> 0)."""
    return float(min(1.0, max(-1.0, 2.0 * float(p_high) - 1.0)))


@dataclass
class FilterConfig:
    """The Kalman filter's variances (arousal units squared) and the duration weighting."""

    prior_var: float = 0.25
    process_var: float = 0.005        # per second: +0.3 per minute of silence
    measurement_var: float = 0.8      # one 2 s utterance of an 82 %-accurate classifier
    full_weight_seconds: float = 2.0


class ArousalFilter:
    """Variance half of a scalar Kalman filter for one child's arousal; see the module docstring."""

    def __init__(self, config: FilterConfig | None = None):
        self.config = config or FilterConfig()
        self.var = self.config.prior_var
        self.t = 0.0

    def gain(self, t: float, duration: float) -> float:
        """The confidence of an utterance of ``duration`` seconds heard at ``t``; updates P."""
        c = self.config
        self.var += c.process_var * max(0.0, t - self.t)
        self.t = max(self.t, t)
        weight = min(1.0, max(1e-3, duration / c.full_weight_seconds))
        measurement = c.measurement_var / weight
        k = self.var / (self.var + measurement)
        self.var *= 1.0 - k
        return float(k)


@dataclass
class ChildStats:
    """What one child said: utterances and their arousal labels (the paper's table)."""

    utterances: int = 0
    labels: Counter = field(default_factory=Counter)
    p_high_sum: float = 0.0

    def as_dict(self) -> dict:
        n = self.utterances
        return {
            "utterances": n,
            "high_pct": 100.0 * self.labels["high"] / n if n else 0.0,
            "low_pct": 100.0 * self.labels["low"] / n if n else 0.0,
            "mean_p_high": self.p_high_sum / n if n else None,
        }


class SpeechSensor:
    """One child's microphone as a loop sensor: audio chunks in, arousal observations out.

    ``chunks`` yields float32 mono chunks at 16 kHz (a FileSource); ``stream``
    is that child's StreamRecognizer. When the chunks stop (the file ended) or
    fail (the file is corrupt from some point), the recogniser is flushed, so
    nothing already heard is lost, and the stream is reported lost.
    """

    def __init__(self, child: str, chunks: Iterable[np.ndarray], stream, sr: int = 16000,
                 filter_config: FilterConfig | None = None, fluent: str = "arousal"):
        self.child = child
        self.fluent = fluent
        self._chunks: Iterator[np.ndarray] = iter(chunks)
        self._stream = stream
        self._sr = sr
        self._filter = ArousalFilter(filter_config)
        self.audio_t = 0.0
        self.stats = ChildStats()
        self._done = False

    @property
    def done(self) -> bool:
        return self._done

    def summary(self) -> dict:
        """Utterances and high/low shares, merged into the loop's per-child summary."""
        return self.stats.as_dict()

    def poll(self, t: float) -> list:
        out: list = []
        while not self._done and self.audio_t < t - 1e-9:
            try:
                chunk = next(self._chunks)
            except StopIteration:
                self._finish(t, out, f"recording ended at {self.audio_t:.1f} s")
                break
            except (InputError, OSError, RuntimeError, ValueError) as exc:
                self._finish(t, out, f"unreadable after {self.audio_t:.1f} s: {exc}")
                break
            self.audio_t += len(chunk) / self._sr
            for result in self._stream.push(chunk):
                out.append(self._observation(t, result))
        return out

    def close(self, t: float) -> list:
        """The loop stops early: the utterance still open is classified, nothing is lost."""
        if self._done:
            return []
        self._done = True
        return [self._observation(t, result) for result in self._stream.flush()]

    def _finish(self, t: float, out: list, reason: str) -> None:
        for result in self._stream.flush():
            out.append(self._observation(t, result))
        out.append(StreamLost(t, self.child, reason))
        self._done = True

    def _observation(self, t: float, result) -> Observation:
        p = float(result.p_high)
        self.stats.utterances += 1
        self.stats.labels[result.arousal] += 1
        self.stats.p_high_sum += p
        duration = float(result.end) - float(result.start)
        confidence = self._filter.gain(t, duration)
        detail = {"start": float(result.start), "end": float(result.end), "p_high": p,
                  "label": result.arousal}
        return Observation(t, self.child, self.fluent, arousal_value(p), confidence, detail)


def default_files() -> tuple[Path, Path]:
    """The paper's domain and problem shipped with the package."""
    return DOMAIN_DIR / "domain.pddl", DOMAIN_DIR / "problem.pddl"


def parse_mics(specs: Sequence[str], option: str = "--mic") -> dict[str, str]:
    """``["c1=a.flac", "c2=b.flac"]`` -> ``{"c1": "a.flac", ...}``; names are lower-cased."""
    mics: dict[str, str] = {}
    for spec in specs:
        child, sep, path = spec.partition("=")
        if not sep or not child.strip() or not path.strip():
            raise InputError(spec, f"expected CHILD=FILE for {option}")
        child = child.strip().lower()
        if child in mics:
            raise InputError(spec, f"child {child} is given twice to {option}")
        mics[child] = path.strip()
    return mics


@dataclass
class SessionResult:
    summary: dict
    children: dict[str, dict]  # per child: utterances, high_pct, low_pct, final PAD
    loop: Loop
    log: EventLog


def build_model(domain: str | Path, problem: str | Path, time_limit: float = 1.0):
    """The planning model of a domain/problem pair (PDDL errors name file:line:col)."""
    from planner.loop.pddl_model import PddlModel

    return PddlModel.from_files(domain, problem, safe_actions=SAFE_ACTIONS,
                                time_limit=time_limit)


def _check_failures(model, specs: Sequence[FailureSpec]) -> None:
    """Each ``--fail`` must name an action of the domain, or one ground action's label:
    one that matches nothing would be silently ignored."""
    index = getattr(getattr(model, "task", None), "action_index", None)
    if not index or not specs:
        return
    names = {name.lower() for name, _ in index}
    labels = {"(" + " ".join((name, *args)).lower() + ")" for name, args in index}
    for spec in specs:
        if spec.pattern not in names and spec.pattern not in labels:
            raise InputError("--fail", f"{spec.pattern!r} is not an action of the domain "
                                       f"(actions: {', '.join(sorted(names))})")


def run_session(model, mics: Mapping[str, str], *, speed: float = 1.0,
                log: EventLog | None = None, failures: Sequence[str] = (),
                config: LoopConfig | None = None, recognizer=None,
                source_factory: Callable | None = None,
                filter_config: FilterConfig | None = None,
                meta: Mapping[str, object] | None = None,
                observation_files: Mapping[str, str] | None = None,
                should_stop: Callable[[], bool] | None = None,
                keep_offset: float | None = None) -> SessionResult:
    """Replay each child's microphone file through the recogniser into the planning loop.

    ``observation_files`` (child -> JSON Lines of observations) adds recorded
    sensors of any other kind (faces, pose) beside or instead of microphones.
    ``should_stop`` is polled by the loop between happenings (a signal flag).
    ``keep_offset`` (default: the model's, 0) keeps that share of each child's mean
    offset from the children's pooled statistics (:meth:`ArousalModel.session`), so a
    child who is bored all game is not normalised into an average one.
    """
    state = model.initial_state()
    observation_files = dict(observation_files or {})
    for child in [*mics, *observation_files]:
        if ("arousal", child) not in state.fluents:
            known = sorted(k[1] for k in state.fluents if k[0] == "arousal")
            raise InputError(child, f"not a child of the problem (children: {', '.join(known)})")
    specs = []
    for text in failures:
        try:
            specs.append(FailureSpec.parse(text))
        except ValueError as exc:
            raise InputError("--fail", str(exc)) from None
    _check_failures(model, specs)
    others = []
    for child, path in sorted(observation_files.items()):
        try:
            others.append(ObservationFile(child, path))
        except ValueError as exc:
            where, _, what = str(exc).partition(": ")
            raise InputError(where, what) from None
    if recognizer is None and mics:
        from ser.recognize import Recognizer

        recognizer = Recognizer.from_pretrained()
    config = config or LoopConfig(tick=CHUNK_SECONDS)
    if source_factory is None:
        from ser.audio import FileSource

        def source_factory(path):
            # one chunk per tick of the loop; the loop's clock does the pacing
            return FileSource(path, chunk_seconds=config.tick, speed=0.0)

    arousal_model = getattr(recognizer, "model", None)
    if keep_offset is not None and arousal_model is not None:
        arousal_model.set_keep_offset(keep_offset, "--keep-offset")
    session = arousal_model.session() if arousal_model is not None else None

    def stream():  # with a session, the children's streams pool their statistics
        return recognizer.stream() if session is None else \
            recognizer.stream(arousal_model.normalizer(session))

    sensors = [SpeechSensor(child, source_factory(path), stream(), filter_config=filter_config)
               for child, path in sorted(mics.items())] + others
    log = log or EventLog()
    loop = Loop(model, make_clock(speed), log, sensors, config, specs, meta=meta,
                should_stop=should_stop)
    summary = loop.run()
    return SessionResult(summary, summary["children"], loop, log)
