"""Export a trained :class:`ser.model.MultiTaskLSTM` to the documented ``.npz`` format.

This is the deployment format (the "equivalent documented format" to ONNX):
an uncompressed numpy ``.npz`` readable with ``np.load(path, allow_pickle=False)``,
holding only numeric arrays and two string scalars, run by
:class:`ser.runtime.ArousalModel` without torch. Its probabilities equal the
torch model's within 1e-5 (``tests/test_runtime.py``).

Arrays (float32 unless said; K = ensemble members, H = hidden size, D = input
features, A = attention size). Every network array has the member axis K
first (shapes below are per member); version ``/1`` files hold one network
without that axis and a scalar temperature, and still load.

==========================  ==============  =============================================
key                         shape           meaning
==========================  ==============  =============================================
``format``                  () str          ``"ser-arousal-lstm/2"``
``config``                  () str          JSON object, below
``norm.mean``               (D,) float64    global feature mean (the ``--adapt none`` statistics
                                            and the prior of per-stream/speaker statistics)
``norm.std``                (D,) float64    global feature standard deviation
``lstm.{l}.w_ih``           (4H, D or H)    layer ``l`` input weights, gates in torch order i, f, g, o
``lstm.{l}.w_hh``           (4H, H)         layer ``l`` recurrent weights
``lstm.{l}.b``              (4H,)           ``b_ih + b_hh``
``att.w``, ``att.b``        (A, H), (A,)    attention projection (pooling ``attention`` only)
``att.v``                   (A,)            attention scoring vector: score_t = v . tanh(W h_t + b)
``head.{name}.w``           (C, H or H+2D)  head ``name``; C classes, or 1 for a score head
``head.{name}.b``           (C,)
``anchor.w``, ``anchor.b``  (5D,), ()       optional linear anchor (:mod:`ser.anchor`), float64:
                                            weights over z-normalised functionals
``anchor.mean``             (5D,) float64   training utterances' functional mean (stream prior)
``anchor.std``              (5D,) float64   their standard deviation
==========================  ==============  =============================================

``config`` keys: ``members`` (K), ``input_dim``, ``hidden``, ``layers``, ``pooling`` (``mean`` |
``attention``), ``input_stats`` (bool), ``decimate`` (frames of 10 ms averaged into one LSTM step),
``clip`` (normalised features are clipped to +-clip), ``trim_margin`` (null, or
frames of 10 ms kept beyond the first and last active frame when the silence at
an utterance's ends is trimmed, before normalisation: ``ser.runtime.trim_silence``), ``temperature`` (list of K:
each member's arousal logits are divided by its own before the softmax,
calibration on that member's validation speakers), ``heads`` (name -> list of class names, or 1 for a sigmoid score
head; ``arousal`` is ``["low", "high"]``), ``feature_names`` and
``feature_version`` (must match :mod:`ser.features`), ``normalization``
(``mode`` used in training, ``adapt`` default at inference, ``prior_frames``,
``mean_weight``, see :mod:`ser.normalize`; ``file_switch_frames``, below; the stream
options ``stream_answer``, ``auto`` or the members that answer every utterance of a stream,
and ``f0_rank_weight`` / ``f0_rank_prior``, the share of the utterance's pitch rank among
its stream's in a stream's P(high), :mod:`ser.pitch_rank`; absent: ``auto`` and 0),
``member_context`` (optional list of K, ``"speaker"`` or ``"file"``: how each
member's training inputs were normalised; absent means all ``speaker``),
``norm_count``, and free-form
``training`` / ``metrics`` (validation of the speaker members) / ``metrics_file`` (of
the file members, on held-out files) / ``license`` entries for the record.

Forward pass: x = decimate(clip((trim(features) - mean) / std)), two LSTM layers
(zero initial state), pooling over the utterance's steps (mean, or attention
softmax-weighted sum); with ``input_stats`` (config) the pooled vector is
followed by the mean and sqrt(variance + 1e-6) of x over the utterance's
steps (so head width is H + 2D); ``logits = W h + b`` per head; arousal probabilities are
``softmax(logits / temperature)``. The model's probabilities are the mean over
its K members (all members share ``norm.*`` and the input pipeline). When
``member_context`` holds both kinds, only one kind's members are averaged for an
utterance: the ``file`` members where its statistics hold fewer than
``normalization.file_switch_frames`` active frames of its speaker besides its
own, the ``speaker`` members otherwise, or all K when
``normalization.speaker_answer`` is ``"both"`` (:meth:`ser.runtime.ArousalModel.predict`).
``normalization.keep_offset`` (optional, default 0; inference only) is the share of a
speaker's mean offset from its session's pooled statistics that normalisation keeps
(:meth:`ser.runtime.ArousalModel.session`).

``anchor`` (optional config object, with the ``anchor.*`` arrays): ``weight`` (the
anchor's share of the fused P(high)), ``prior_utterances`` (pseudo-utterances of the
training functional statistics in a speaker's or stream's), ``scale`` (P(high) =
sigmoid(scale * (w . z + b))), ``count`` (training utterances). Functionals are the mean, std and
20th / 50th / 80th percentiles of each descriptor over the active frames, in that
order (``ser.normalize.functionals``); z = clip((f - speaker mean) / speaker std, +-10).
Where the speaker members answer and the speaker's functional statistics are known,
P(high) = (1 - weight) * networks + weight * anchor.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ser import features
from ser.anchor import LinearAnchor
from ser.normalize import Stats
from ser.runtime import FORMAT, ArousalModel


def model_arrays(model) -> dict[str, np.ndarray]:
    """The weights of one MultiTaskLSTM as the export's float32 arrays (no member axis)."""
    sd = {k: v.detach().cpu().numpy() for k, v in model.state_dict().items()}
    arrays: dict[str, np.ndarray] = {}
    for layer in range(model.layers):
        arrays[f"lstm.{layer}.w_ih"] = sd[f"lstm.weight_ih_l{layer}"]
        arrays[f"lstm.{layer}.w_hh"] = sd[f"lstm.weight_hh_l{layer}"]
        arrays[f"lstm.{layer}.b"] = sd[f"lstm.bias_ih_l{layer}"] + sd[f"lstm.bias_hh_l{layer}"]
    if model.pooling == "attention":
        arrays["att.w"] = sd["att.weight"]
        arrays["att.b"] = sd["att.bias"]
        arrays["att.v"] = sd["att_v"]
    for name in model.tasks:
        arrays[f"head.{name}.w"] = sd[f"heads.{name}.weight"]
        arrays[f"head.{name}.b"] = sd[f"heads.{name}.bias"]
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in arrays.items()}


def _as_list(models) -> list:
    """One model, or a list of ensemble members, as a list."""
    return list(models) if isinstance(models, (list, tuple)) else [models]


def _members(models, temperature) -> tuple[list, list[float]]:
    models = _as_list(models)
    temps = np.asarray(temperature, float).reshape(-1)
    if temps.size == 1:
        temps = np.repeat(temps, len(models))
    if temps.size != len(models):
        raise ValueError(f"{temps.size} temperatures for {len(models)} members")
    first = models[0]
    for m in models[1:]:
        if (m.input_dim, m.hidden, m.layers, m.pooling, m.tasks, m.input_stats) != \
                (first.input_dim, first.hidden, first.layers, first.pooling, first.tasks,
                 first.input_stats):
            raise ValueError("ensemble members must share their architecture and heads")
    return models, [float(t) for t in temps]


def build_config(models, stats: Stats, decimate: int, clip: float, temperature=1.0,
                 normalization: dict | None = None, trim_margin: int | None = None,
                 **extra) -> dict:
    models, temps = _members(models, temperature)
    model = models[0]
    config = {
        "members": len(models),
        "input_dim": model.input_dim,
        "hidden": model.hidden,
        "layers": model.layers,
        "pooling": model.pooling,
        "attention_dim": model.attention_dim,
        "input_stats": model.input_stats,
        "decimate": int(decimate),
        "clip": float(clip),
        "trim_margin": None if trim_margin is None else int(trim_margin),
        "temperature": temps,
        "heads": model.head_spec(),
        "feature_names": list(features.FEATURE_NAMES),
        "feature_version": features.VERSION,
        "normalization": normalization or {"mode": "global", "adapt": "none"},
        "norm_count": float(stats.count),
    }
    config.update(extra)
    return config


def _arrays(models, stats: Stats, anchor: LinearAnchor | None = None) -> dict[str, np.ndarray]:
    per = [model_arrays(m) for m in _as_list(models)]
    arrays = {k: np.stack([a[k] for a in per]) for k in per[0]}
    arrays["norm.mean"] = np.asarray(stats.mean, np.float64)
    arrays["norm.std"] = np.asarray(stats.std, np.float64)
    if anchor is not None:
        arrays["anchor.w"] = np.asarray(anchor.w, np.float64)
        arrays["anchor.b"] = np.asarray(anchor.b, np.float64)
        arrays["anchor.mean"] = np.asarray(anchor.prior.mean, np.float64)
        arrays["anchor.std"] = np.asarray(anchor.prior.std, np.float64)
    return arrays


def anchor_config(anchor: LinearAnchor, weight: float) -> dict:
    """The config entry of an exported anchor fused at ``weight``."""
    return {"weight": float(weight), "prior_utterances": anchor.prior_utterances,
            "scale": anchor.scale, "count": float(anchor.prior.count)}


def export(models, path: str | Path, stats: Stats, decimate: int, clip: float,
           temperature=1.0, normalization: dict | None = None, trim_margin: int | None = None,
           anchor: LinearAnchor | None = None, anchor_weight: float = 0.5, **extra) -> Path:
    """Write ``models`` (one MultiTaskLSTM or a list: an ensemble, one temperature
    each) with their shared normalisation statistics to ``path`` (.npz); with a linear
    ``anchor``, fused at ``anchor_weight`` where the speaker is known."""
    path = Path(path)
    if anchor is not None:
        extra["anchor"] = anchor_config(anchor, anchor_weight)
    config = build_config(models, stats, decimate, clip, temperature, normalization,
                          trim_margin, **extra)
    arrays = _arrays(models, stats, anchor)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez(fh, format=np.array(FORMAT), config=np.array(json.dumps(config)), **arrays)
    return path


def to_runtime(models, stats: Stats, decimate: int, clip: float, temperature=1.0,
               normalization: dict | None = None, trim_margin: int | None = None,
               anchor: LinearAnchor | None = None, anchor_weight: float = 0.5,
               **extra) -> ArousalModel:
    """The numpy runtime of ``models`` without a file (for validation inside training)."""
    if anchor is not None:
        extra["anchor"] = anchor_config(anchor, anchor_weight)
    config = build_config(models, stats, decimate, clip, temperature, normalization, trim_margin,
                          **extra)
    return ArousalModel(config, _arrays(models, stats, anchor))
