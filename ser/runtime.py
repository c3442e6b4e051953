"""Numpy inference of the exported multi-task LSTM: no torch at run time.

:class:`ArousalModel` loads the ``.npz`` written by :mod:`ser.export` (format
documented there; ``allow_pickle=False``) and runs the same computation as
:class:`ser.model.MultiTaskLSTM` in float32: normalise frames, clip, average
groups of ``decimate`` frames into one LSTM step, two LSTM layers, masked
pooling, heads, temperature-scaled softmax for arousal.

A model may hold an ensemble of K such networks (same shapes, same input
statistics; every weight array has a leading member axis). They run side by
side in one set of batched matrix products, so K members cost about as many
numpy calls as one, and their probabilities are averaged.

Members are of two kinds (config ``member_context``). ``speaker`` members learnt
from inputs normalised with their speaker's statistics; ``file`` members from
every file normalised alone. Which kind answers depends on what the statistics
of an utterance know of its speaker: with fewer than ``file_switch_frames``
frames heard besides the utterance itself (a lone file, a young stream, the
global or a corpus's statistics) the file members answer, otherwise the speaker
members, or with ``speaker_answer: both`` all members averaged. Why:
speaker-normalised networks are the best when the speaker is known and poor on
lone files, whose own statistics erase their level; the file members are the
reverse, and also hold up better for a speaker who shows one arousal class only,
whose own statistics erase it. (Averaging both kinds kept held-out corpora's
score and gained much on such speakers, but lost within a corpus: the shipped
model does not; model card.)

Where the speaker members answer and the statistics carry the speaker's functional
statistics (``Stats.functionals``: :meth:`ArousalModel.group_stats`, a stream's
:meth:`ArousalModel.normalizer`), a model with a linear anchor (``anchor`` in its
config, :mod:`ser.anchor`) averages its P(high) with the networks', by the share
``anchor.weight`` (late fusion; model card).

Utterances are sorted by length and run in padded batches, so a 10-minute
file of a few hundred utterances costs a few dozen matrix products per step.
Padding sits after the last real step: a forward LSTM's real outputs do not
depend on it, and pooling masks it out.

:func:`prepare` (normalise, clip, decimate) is the single definition of the
model's input that training also uses.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ser import features
from ser.anchor import LinearAnchor
from ser.errors import InputError, npz_problem
from ser.normalize import (
    Session,
    Stats,
    StreamNormalizer,
    active_mask,
    fit_functional_groups,
    fit_groups,
    fit_session_groups,
)

FORMAT = "ser-arousal-lstm/2"
FORMATS = ("ser-arousal-lstm/1", FORMAT)  # /1: one network, arrays without the member axis
MEMBER_CONTEXTS = ("speaker", "file")
DEFAULT_MODEL = Path(__file__).resolve().parent / "assets" / "arousal_default.npz"


def decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Average consecutive groups of ``factor`` frames (the last group may be shorter)."""
    if factor <= 1:
        return np.ascontiguousarray(x, dtype=np.float32)
    n, d = x.shape
    steps = -(-n // factor)
    padded = np.zeros((steps * factor, d), dtype=np.float32)
    padded[:n] = x
    sums = padded.reshape(steps, factor, d).sum(axis=1)
    counts = np.full(steps, factor, dtype=np.float32)
    counts[-1] = n - (steps - 1) * factor
    return sums / counts[:, None]


def trim_silence(features: np.ndarray, margin: int) -> np.ndarray:
    """The frames from ``margin`` before the first active frame to ``margin`` after the
    last (:func:`ser.normalize.active_mask`). Corpus files carry up to a second of
    silence at each end, which the VAD segmenter cuts off in deployment; trimming
    both alike keeps training and deployment inputs the same kind of thing."""
    active = np.flatnonzero(active_mask(features))
    if len(active) == 0:  # no frame at all, or none loud enough
        return features
    return features[max(active[0] - margin, 0) : active[-1] + margin + 1]


def prepare(features: np.ndarray, stats: Stats, decimate_by: int, clip: float,
            trim_margin: int | None = None) -> np.ndarray:
    """Model input of one utterance: silence at the ends trimmed (with ``trim_margin``
    frames kept; None: no trimming), z-normalised, clipped to +-clip, decimated in time."""
    if features.ndim != 2 or features.shape[1] != len(stats.mean):
        raise ValueError(f"features of shape {features.shape}, model expects (n, {len(stats.mean)})")
    if trim_margin is not None:
        features = trim_silence(features, int(trim_margin))
    if len(features) == 0:
        features = np.zeros((1, features.shape[1]), dtype=np.float32)
        z = features
    else:
        z = stats.apply(features)
    np.clip(z, -clip, clip, out=z)
    return decimate(z, decimate_by)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _anchor(config: dict, weights: dict, dim: int) -> tuple[LinearAnchor | None, float]:
    """The linear anchor of a model file (``anchor.*`` arrays, ``anchor`` config), or None."""
    spec = config.get("anchor")
    if not spec:
        return None, 0.0
    w = np.asarray(weights["anchor.w"], np.float64).reshape(-1)
    mean = np.asarray(weights["anchor.mean"], np.float64).reshape(-1)
    std = np.asarray(weights["anchor.std"], np.float64).reshape(-1)
    if not w.size == mean.size == std.size == 5 * dim:
        raise ValueError(f"anchor arrays must hold {5 * dim} functionals")
    weight = float(spec.get("weight", 0.5))
    if not 0.0 <= weight <= 1.0:
        raise ValueError("anchor.weight must be in [0, 1]")
    prior = Stats(mean, std, float(spec.get("count", 0.0)))
    return LinearAnchor(w, float(np.asarray(weights["anchor.b"]).reshape(-1)[0]), prior,
                        float(spec.get("prior_utterances", 1.0)),
                        float(spec.get("scale", 2.0))), weight


class Networks:
    """The K networks' forward, side by side: prepared inputs in, head outputs out.

    ``weights`` are the network arrays of the model file (leading member axis).
    Knows nothing of statistics, members' kinds or the anchor."""

    def __init__(self, config: dict, weights: dict[str, np.ndarray]):
        self.config = config
        self.w = weights
        self.members = next(iter(weights.values())).shape[0]
        self.hidden = int(config["hidden"])
        self.layers = int(config["layers"])
        self.pooling = config["pooling"]
        self.batch = int(config.get("batch", 64))
        self.input_stats = bool(config.get("input_stats"))
        t = np.asarray(config.get("temperature", 1.0), np.float32).reshape(-1)
        if t.size == 1:
            t = np.repeat(t, self.members)
        if t.size != self.members:
            raise ValueError(f"{t.size} temperatures for {self.members} members")
        self.temperatures = t
        self.heads = dict(config["heads"])
        # weights laid out once for the batched products of forward(): (K, in, out)
        self._t = {k: np.ascontiguousarray(np.swapaxes(v, 1, 2))
                   for k, v in weights.items() if v.ndim == 3 and not k.startswith("lstm.")}
        self._gates = [self._gate_layout(layer) for layer in range(self.layers)]

    def select(self, keep: Sequence[int]) -> Networks:
        """The networks of members ``keep`` alone (their own temperatures)."""
        config = dict(self.config, temperature=[float(self.temperatures[k]) for k in keep])
        return Networks(config, {k: v[keep] for k, v in self.w.items()})

    def _gate_layout(self, layer: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One layer's (w_ih, w_hh, b), gates reordered from torch's i, f, g, o to
        i, f, o, g and the sigmoid gates' columns halved, so that each step takes one
        tanh for the three sigmoids (sigmoid(z) = (1 + tanh(z / 2)) / 2, as before;
        halving is exact, and P(high) moves by rounding only, under 2e-7)."""
        h = self.hidden
        order = np.r_[0 : 2 * h, 3 * h : 4 * h, 2 * h : 3 * h]
        scale = np.ones(4 * h, np.float32)
        scale[: 3 * h] = 0.5
        w_ih = np.swapaxes(self.w[f"lstm.{layer}.w_ih"], 1, 2)[..., order] * scale  # (K, D, 4H)
        w_hh = np.swapaxes(self.w[f"lstm.{layer}.w_hh"], 1, 2)[..., order] * scale  # (K, H, 4H)
        b = self.w[f"lstm.{layer}.b"][..., order] * scale  # (K, 4H)
        return np.ascontiguousarray(w_ih), np.ascontiguousarray(w_hh), b

    def _lstm(self, x: np.ndarray) -> np.ndarray:
        """x (B, T, D) -> top-layer outputs (K, B, T, H), one row block per member."""
        b, t, _ = x.shape
        h_dim = self.hidden
        out = x[None]
        for w_ih, w_hh, bias in self._gates:
            pre = out @ w_ih[:, None] + bias[:, None, None]  # (K,B,T,4H): i f o halved, g
            h = np.zeros((self.members, b, h_dim), np.float32)
            c = np.zeros((self.members, b, h_dim), np.float32)
            seq = np.empty((self.members, b, t, h_dim), np.float32)
            for step in range(t):
                g = pre[:, :, step] + h @ w_hh
                s = np.tanh(g[..., : 3 * h_dim])
                s *= 0.5
                s += 0.5  # sigmoid of the input, forget and output gates
                c = s[..., h_dim : 2 * h_dim] * c + s[..., :h_dim] * np.tanh(g[..., 3 * h_dim :])
                h = s[..., 2 * h_dim :] * np.tanh(c)
                seq[:, :, step] = h
            out = seq
        return out

    def _pool(self, h: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """h (K, B, T, H), mask (B, T) -> (K, B, H)."""
        if self.pooling == "mean":
            m = mask[None, ..., None].astype(np.float32)
            return (h * m).sum(axis=2) / np.maximum(m.sum(axis=2), 1.0)
        if self.pooling == "attention":
            proj = h @ self._t["att.w"][:, None] + self.w["att.b"][:, None, None]
            e = np.einsum("kbta,ka->kbt", np.tanh(proj), self.w["att.v"])
            e = np.where(mask[None], e, -np.inf)
            a = _softmax(e)
            return np.einsum("kbt,kbth->kbh", a, h)
        raise ValueError(f"unknown pooling {self.pooling!r}")

    def forward(self, inputs: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        """Head outputs for prepared inputs, in input order: arousal probabilities
        (temperature-scaled), other classifier heads' probabilities, naturalness score;
        each the members' average."""
        n = len(inputs)
        out = {name: np.zeros((n, k if isinstance(k, int) else len(k)), np.float32)
               for name, k in self.heads.items()}
        if n == 0:
            return out
        order = np.argsort([len(x) for x in inputs], kind="stable")
        for start in range(0, n, self.batch):
            idx = order[start : start + self.batch]
            lengths = np.array([len(inputs[i]) for i in idx])
            x = np.zeros((len(idx), lengths.max(), inputs[idx[0]].shape[1]), np.float32)
            for row, i in enumerate(idx):
                x[row, : lengths[row]] = inputs[i]
            mask = np.arange(lengths.max())[None, :] < lengths[:, None]
            pooled = self._pool(self._lstm(x), mask)  # (K, B, H)
            if self.input_stats:
                m = mask[..., None].astype(np.float32)
                steps = np.maximum(m.sum(axis=1), 1.0)
                mean = (x * m).sum(axis=1) / steps
                var = (((x - mean[:, None]) * m) ** 2).sum(axis=1) / steps
                moments = np.concatenate([mean, np.sqrt(var + 1e-6)], axis=1)
                pooled = np.concatenate(
                    [pooled, np.broadcast_to(moments, (self.members, *moments.shape))], axis=2)
            for name, k in self.heads.items():
                logits = pooled @ self._t[f"head.{name}.w"] + self.w[f"head.{name}.b"][:, None]
                if name == "arousal":
                    probs = _softmax(logits / self.temperatures[:, None, None])
                elif isinstance(k, int):  # scalar score head (naturalness)
                    probs = _sigmoid(logits)
                else:
                    probs = _softmax(logits)
                out[name][idx] = probs.mean(axis=0)  # the ensemble's average
        return out


class MemberSwitch:
    """Which members answer an utterance, from what its statistics know of its speaker,
    and their arousal probabilities: the file members under ``file_switch_frames``
    frames heard besides the utterance, else the speaker members (or all: ``both``)."""

    def __init__(self, networks: Networks, contexts: Sequence[str], file_switch_frames: float,
                 speaker_answer: str):
        if len(contexts) != networks.members or not set(contexts) <= set(MEMBER_CONTEXTS):
            raise ValueError(f"member_context must give speaker or file for each of the "
                             f"{networks.members} members")
        if speaker_answer not in ("speaker", "both"):
            raise ValueError("normalization.speaker_answer must be speaker or both")
        self.networks = networks
        self.contexts = tuple(contexts)
        self.file_switch_frames = float(file_switch_frames)
        self.speaker_answer = speaker_answer
        self.kinds: dict[str, Networks] = {}
        if len(set(contexts)) > 1:  # one set of networks per kind, and "both": all of them
            for kind in MEMBER_CONTEXTS:
                self.kinds[kind] = networks.select([k for k, c in enumerate(contexts) if c == kind])
            self.kinds["both"] = networks

    def answering(self, heard: Sequence[float]) -> list[str]:
        """``file``, ``speaker`` or ``both`` for each utterance, from the frames heard of
        its speaker besides it."""
        if not self.kinds:
            return [self.contexts[0]] * len(heard)
        known = self.speaker_answer
        return ["file" if h < self.file_switch_frames else known for h in heard]

    def p_class(self, inputs: Sequence[np.ndarray], kinds: Sequence[str]) -> np.ndarray:
        """Arousal probabilities (n, 2) of prepared inputs, each from the members its
        kind names (a model of one kind: all members, whatever the kind)."""
        if not self.kinds:
            return self.networks.forward(inputs)["arousal"]
        out = np.zeros((len(inputs), len(self.networks.heads["arousal"])), np.float32)
        for kind, part in self.kinds.items():
            idx = [n for n, k in enumerate(kinds) if k == kind]
            if idx:
                out[idx] = part.forward([inputs[n] for n in idx])["arousal"]
        return out


class AnchorFusion:
    """Late fusion with the linear anchor: its P(high) averaged in by ``weight`` where
    the speaker members answer and the speaker's functional statistics are known."""

    def __init__(self, anchor: LinearAnchor | None, weight: float, classes: Sequence[str]):
        self.anchor = anchor
        self.weight = weight
        self.high = list(classes).index("high")

    def fuse(self, out: np.ndarray, features_list, per, kinds) -> np.ndarray:
        if self.anchor is None or self.weight <= 0:
            return out
        idx = [n for n, (s, k) in enumerate(zip(per, kinds, strict=True))
               if k != "file" and s is not None and s.functionals is not None]
        if not idx:
            return out
        p = self.anchor.p_high([features_list[n] for n in idx], [per[n].functionals for n in idx])
        hi = self.high
        fused = (1.0 - self.weight) * out[idx, hi] + self.weight * p
        out = out.copy()
        out[idx, hi] = fused
        out[idx, 1 - hi] = 1.0 - fused
        return out


class Normalisation:
    """The networks' input and the statistics behind it: the global (training) ones,
    per-stream and per-speaker statistics shrunk towards them, the session option."""

    def __init__(self, config: dict, stats: Stats, anchor: LinearAnchor | None = None):
        self.stats = stats
        self.anchor = anchor  # its functional statistics travel with the frame statistics
        self.decimate = int(config["decimate"])
        self.clip = float(config["clip"])
        margin = config.get("trim_margin")
        self.trim_margin = None if margin is None else int(margin)
        norm = config.get("normalization", {})
        self.prior_frames = float(norm.get("prior_frames", 3000.0))
        self.mean_weight = float(norm.get("mean_weight", 1.0))
        self.keep_offset = float(norm.get("keep_offset", 0.0))
        if not 0.0 <= self.keep_offset < 1.0:  # load() names the file
            raise ValueError("normalization.keep_offset must be in [0, 1)")
        if norm.get("stream_answer", "auto") not in ("auto", "speaker", "file", "both"):
            raise ValueError("normalization.stream_answer must be auto, speaker, file or both")
        if not 0.0 <= float(norm.get("f0_rank_weight", 0.0)) <= 1.0:
            raise ValueError("normalization.f0_rank_weight must be in [0, 1]")
        self.adapt_default = norm.get("adapt", "speaker")

    def prepare(self, features: np.ndarray, stats: Stats | None = None) -> np.ndarray:
        return prepare(features, stats or self.stats, self.decimate, self.clip, self.trim_margin)

    def session(self) -> Session | None:
        return Session(self.stats, self.prior_frames) if self.keep_offset > 0 else None

    def stream_normalizer(self, prior_frames: float,
                          session: Session | None = None) -> StreamNormalizer:
        fun = {} if self.anchor is None else {
            "functional_prior": self.anchor.prior,
            "functional_prior_count": self.anchor.prior_utterances}
        if session is None:
            return StreamNormalizer(self.stats, prior_frames, self.mean_weight, **fun)
        return StreamNormalizer(self.stats, prior_frames, 1.0 - self.keep_offset, session, **fun)

    def group_stats(self, features_list: Sequence[np.ndarray], groups: Sequence,
                    sessions: Sequence | None = None) -> list[Stats]:
        if self.keep_offset > 0 and sessions is not None:
            table = fit_session_groups(features_list, groups, sessions, self.stats,
                                       self.prior_frames, 1.0 - self.keep_offset)
        else:
            table = fit_groups(features_list, groups, prior=self.stats,
                               prior_frames=self.prior_frames, mean_weight=self.mean_weight)
        if self.anchor is not None:  # the speaker's own functionals, whatever the session
            fun = fit_functional_groups(features_list, groups, self.anchor.prior,
                                        self.anchor.prior_utterances)
            table = {g: replace(s, functionals=fun[g]) for g, s in table.items()}
        return [table[g] for g in groups]

    def heard_frames(self, features_list: Sequence[np.ndarray],
                     stats: Sequence[Stats | None]) -> np.ndarray:
        """Active frames of each utterance's speaker behind its statistics, besides the
        utterance's own (0 for the global statistics: they know nothing of the speaker)."""
        out = np.zeros(len(features_list))
        for n, (x, s) in enumerate(zip(features_list, stats, strict=True)):
            if s is not None and s is not self.stats:
                out[n] = max(s.count - float(active_mask(x).sum()), 0.0)
        return out


def _delegate(part: str, name: str) -> property:
    """A setting of one of the model's parts, read and set as the model's own."""
    return property(lambda self: getattr(getattr(self, part), name),
                    lambda self, value: setattr(getattr(self, part), name, value))


class ArousalModel:
    """The exported model: ``predict(features_list)`` gives P(low), P(high) per utterance.

    It joins four parts, each with one job: :class:`Normalisation` (the input and
    its statistics), :class:`MemberSwitch` (which members answer), :class:`Networks`
    (their forward) and :class:`AnchorFusion` (the anchor's share)."""

    def __init__(self, config: dict, weights: dict[str, np.ndarray], source: str = "<memory>"):
        self.config = config
        self.source = source
        trained_on = config.get("feature_version")
        if trained_on is not None and int(trained_on) != features.VERSION:
            # the same number of inputs would not fail later: it would mean other descriptors
            raise ValueError(f"trained on feature version {trained_on}, this ser extracts "
                             f"version {features.VERSION}: retrain it, or use the ser it came from")
        members = int(config.get("members", 0))
        stacked = members > 0  # format /2; /1 holds one network without the member axis
        self.members = max(members, 1)
        self.w = {k: np.ascontiguousarray(v if stacked else v[None], dtype=np.float32)
                  for k, v in weights.items() if not k.startswith(("norm.", "anchor."))}
        for k, v in self.w.items():
            if v.shape[0] != self.members:
                raise ValueError(f"{k} holds {v.shape[0]} members, config says {self.members}")
        stats = Stats(np.asarray(weights["norm.mean"], np.float64),
                      np.asarray(weights["norm.std"], np.float64),
                      float(config.get("norm_count", 0.0)))
        self.networks = Networks(config, self.w)
        self.classes = tuple(self.networks.heads["arousal"])
        self.normalisation = Normalisation(config, stats)
        norm = config.get("normalization", {})
        self.switch = MemberSwitch(self.networks,
                                   config.get("member_context") or ["speaker"] * self.members,
                                   norm.get("file_switch_frames", 0.0),
                                   norm.get("speaker_answer", "speaker"))
        anchor, weight = _anchor(config, weights, len(stats.mean))
        self.fusion = AnchorFusion(anchor, weight, self.classes)
        self.normalisation.anchor = anchor

    @classmethod
    def load(cls, path: str | Path | None = None) -> ArousalModel:
        """Read an exported ``.npz``; the default is the shipped model."""
        path = Path(path) if path is not None else DEFAULT_MODEL
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise InputError(path, "model file not found") from None
        except (ValueError, OSError, zipfile.BadZipFile) as exc:
            raise InputError(path, f"not a model file: {npz_problem(exc)}") from None
        if "format" not in arrays or str(arrays["format"]) not in FORMATS:
            raise InputError(path, f"not a {FORMAT} model")
        try:
            config = json.loads(str(arrays.pop("config")))
            arrays.pop("format")
            return cls(config, arrays, str(path))
        except (KeyError, ValueError, TypeError) as exc:
            raise InputError(path, f"model file is incomplete or inconsistent ({exc})") from None

    # -- the parts' settings, as the model's (commands and tests read them) --

    stats = _delegate("normalisation", "stats")
    prior_frames = _delegate("normalisation", "prior_frames")
    mean_weight = _delegate("normalisation", "mean_weight")
    keep_offset = _delegate("normalisation", "keep_offset")
    adapt_default = _delegate("normalisation", "adapt_default")
    decimate = _delegate("normalisation", "decimate")
    clip = _delegate("normalisation", "clip")
    trim_margin = _delegate("normalisation", "trim_margin")
    hidden = _delegate("networks", "hidden")
    layers = _delegate("networks", "layers")
    pooling = _delegate("networks", "pooling")
    heads = _delegate("networks", "heads")
    temperatures = _delegate("networks", "temperatures")
    member_context = _delegate("switch", "contexts")
    file_switch_frames = _delegate("switch", "file_switch_frames")
    speaker_answer = _delegate("switch", "speaker_answer")
    anchor = _delegate("fusion", "anchor")
    anchor_weight = _delegate("fusion", "weight")

    @property
    def temperature(self) -> float:
        """The calibration temperature (of the first member, for an ensemble)."""
        return float(self.temperatures[0])

    @property
    def feature_names(self) -> list[str]:
        return list(self.config["feature_names"])

    def set_keep_offset(self, value: float, where: str = "keep_offset") -> None:
        """Override ``normalization.keep_offset`` (a command's option); a value outside
        [0, 1) is an InputError naming ``where``."""
        if not 0.0 <= value < 1.0:
            raise InputError(where, f"must be at least 0 and below 1, not {value:g}")
        self.keep_offset = float(value)  # the Normalisation part's, through the property

    # -- statistics ----------------------------------------------------------

    def session(self) -> Session | None:
        """Pooled statistics for the streams recorded together (the children of one
        game), or None where the model keeps no offset from its peers (``keep_offset`` 0)."""
        return self.normalisation.session()

    def normalizer(self, session: Session | None = None) -> StreamNormalizer:
        """Fresh per-stream statistics (one per microphone), primed with the global ones;
        with a ``session`` (:meth:`session`), primed with the session's and keeping
        ``keep_offset`` of the stream's mean offset from them."""
        return self.normalisation.stream_normalizer(self.prior_frames, session)

    def stream_normalizer(self, prior_frames: float,
                          session: Session | None = None) -> StreamNormalizer:
        """:meth:`normalizer` with another per-stream prior (the stream protocol's)."""
        return self.normalisation.stream_normalizer(prior_frames, session)

    def group_stats(self, features_list: Sequence[np.ndarray], groups: Sequence,
                    sessions: Sequence | None = None) -> list[Stats]:
        """Statistics per utterance from its group's (speaker's) utterances, unsupervised;
        with ``keep_offset`` and ``sessions`` (one per utterance, e.g. its corpus), each
        group keeps that share of its mean offset from its session's pooled statistics."""
        return self.normalisation.group_stats(features_list, groups, sessions)

    def prepare(self, features: np.ndarray, stats: Stats | None = None) -> np.ndarray:
        return self.normalisation.prepare(features, stats)

    def heard_frames(self, features_list: Sequence[np.ndarray],
                     stats: Sequence[Stats | None]) -> np.ndarray:
        """Active frames of each utterance's speaker behind its statistics, besides the
        utterance's own (0 for the global statistics: they know nothing of the speaker)."""
        return self.normalisation.heard_frames(features_list, stats)

    # -- prediction ----------------------------------------------------------

    def forward(self, inputs: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        """Every member's head outputs for prepared inputs, averaged (:meth:`Networks.forward`)."""
        return self.networks.forward(inputs)

    def answering(self, heard: Sequence[float]) -> list[str]:
        """The members that answer each utterance (:meth:`MemberSwitch.answering`)."""
        return self.switch.answering(heard)

    def predict(self, features_list: Sequence[np.ndarray],
                stats: Stats | Sequence[Stats] | None = None,
                heard: Sequence[float] | None = None, answer: str | None = None) -> np.ndarray:
        """P(class) per utterance, shape (n, 2), columns in ``self.classes`` order
        (low, high). ``stats``: None uses the model's global statistics; one
        Stats for all utterances, or one per utterance (speaker / stream).
        ``heard``: frames of each speaker's speech behind its statistics besides the
        utterance (:meth:`heard_frames` when None); it picks the answering members,
        unless ``answer`` (``speaker``, ``file`` or ``both``) names them for all."""
        if stats is None or isinstance(stats, Stats):
            per = [stats] * len(features_list)
        else:
            per = list(stats)
        inputs = [self.prepare(f, s) for f, s in zip(features_list, per, strict=True)]
        if answer is not None and answer not in ("speaker", "file", "both"):
            raise ValueError(f"answer must be speaker, file or both, not {answer!r}")
        if answer is not None:
            kinds = [answer] * len(inputs)
        elif not self.switch.kinds:
            kinds = self.answering([0.0] * len(inputs))
        else:
            kinds = self.answering(self.heard_frames(features_list, per) if heard is None
                                   else heard)
        out = self.switch.p_class(inputs, kinds)
        return self.fusion.fuse(out, features_list, per, kinds)

    def p_high(self, features_list: Sequence[np.ndarray], stats=None,
               heard: Sequence[float] | None = None, answer: str | None = None) -> np.ndarray:
        return self.predict(features_list, stats, heard, answer)[:, self.classes.index("high")]
