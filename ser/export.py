"""Export a trained :class:`ser.model.MultiTaskLSTM` to the documented ``.npz`` format.

This is the deployment format (the "equivalent documented format" to ONNX):
an uncompressed numpy ``.npz`` readable with ``np.load(path, allow_pickle=False)``,
holding only numeric arrays and two string scalars, run by
:class:`ser.runtime.ArousalModel` without torch. Its probabilities equal the
torch model's within 1e-5 (``tests/test_runtime.py``).

Arrays (float32 unless said; H = hidden size, D = input features, A = attention size):

==========================  ==============  =============================================
key                         shape           meaning
==========================  ==============  =============================================
``format``                  () str          ``"ser-arousal-lstm/1"``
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
==========================  ==============  =============================================

``config`` keys: ``input_dim``, ``hidden``, ``layers``, ``pooling`` (``mean`` |
``attention``), ``input_stats`` (bool), ``decimate`` (frames of 10 ms averaged into one LSTM step),
``clip`` (normalised features are clipped to +-clip), ``temperature`` (arousal
logits are divided by it before the softmax: calibration on the validation
split), ``heads`` (name -> list of class names, or 1 for a sigmoid score
head; ``arousal`` is ``["low", "high"]``), ``feature_names`` and
``feature_version`` (must match :mod:`ser.features`), ``normalization``
(``mode`` used in training, ``adapt`` default at inference, ``prior_frames``,
``mean_weight``, see :mod:`ser.normalize`), ``norm_count``, and free-form
``training`` / ``metrics`` / ``license`` entries for the record.

Forward pass: x = decimate(clip((features - mean) / std)), two LSTM layers
(zero initial state), pooling over the utterance's steps (mean, or attention
softmax-weighted sum); with ``input_stats`` (config) the pooled vector is
followed by the mean and sqrt(variance + 1e-6) of x over the utterance's
steps (so head width is H + 2D); ``logits = W h + b`` per head; arousal probabilities are
``softmax(logits / temperature)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ser import features
from ser.normalize import Stats
from ser.runtime import FORMAT, ArousalModel


def model_arrays(model) -> dict[str, np.ndarray]:
    """The weights of a MultiTaskLSTM as the export's float32 arrays."""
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


def build_config(model, stats: Stats, decimate: int, clip: float, temperature: float = 1.0,
                 normalization: dict | None = None, **extra) -> dict:
    config = {
        "input_dim": model.input_dim,
        "hidden": model.hidden,
        "layers": model.layers,
        "pooling": model.pooling,
        "attention_dim": model.attention_dim,
        "input_stats": model.input_stats,
        "decimate": int(decimate),
        "clip": float(clip),
        "temperature": float(temperature),
        "heads": model.head_spec(),
        "feature_names": list(features.FEATURE_NAMES),
        "feature_version": features.VERSION,
        "normalization": normalization or {"mode": "global", "adapt": "none"},
        "norm_count": float(stats.count),
    }
    config.update(extra)
    return config


def export(model, path: str | Path, stats: Stats, decimate: int, clip: float,
           temperature: float = 1.0, normalization: dict | None = None, **extra) -> Path:
    """Write ``model`` with its normalisation statistics to ``path`` (.npz)."""
    path = Path(path)
    config = build_config(model, stats, decimate, clip, temperature, normalization, **extra)
    arrays = model_arrays(model)
    arrays["norm.mean"] = np.asarray(stats.mean, np.float64)
    arrays["norm.std"] = np.asarray(stats.std, np.float64)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez(fh, format=np.array(FORMAT), config=np.array(json.dumps(config)), **arrays)
    return path


def to_runtime(model, stats: Stats, decimate: int, clip: float, temperature: float = 1.0,
               normalization: dict | None = None) -> ArousalModel:
    """The numpy runtime of ``model`` without a file (for validation inside training)."""
    config = build_config(model, stats, decimate, clip, temperature, normalization)
    arrays = model_arrays(model)
    arrays["norm.mean"] = np.asarray(stats.mean, np.float64)
    arrays["norm.std"] = np.asarray(stats.std, np.float64)
    return ArousalModel(config, arrays)
