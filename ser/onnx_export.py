"""The exported model's networks as one ONNX graph, for robots that run ONNX from C++.

Why a graph built from the ``.npz`` and not ``torch.onnx.export``: the ``.npz`` is
the deployment format (:mod:`ser.export`), so a robot's ONNX file comes from the
very file the numpy runtime runs, without torch; the ``onnx`` package is the only
dependency (the ``[onnx]`` extra).

The graph is the network part of :meth:`ser.runtime.ArousalModel.forward`, per member:

* input ``x``: float32 ``(batch, steps, D)``, the network input of
  :func:`ser.runtime.prepare` (silence at the ends trimmed, z-normalised with the
  stream's or speaker's statistics, clipped to +-clip, ``decimate`` frames averaged
  into one step). The rows of a batch must have the same number of steps (there is
  no padding mask); one utterance per run is the usual case.
* output ``arousal``: float32 ``(K, batch, 2)``, each member's temperature-scaled
  P(low), P(high). Members are in the model's order; ``metadata_props`` name each
  member's kind (``ser.member_context``: ``speaker`` or ``file``), so the caller
  averages the kind that answers (:meth:`ser.runtime.ArousalModel.answering`).

Not in the graph: the feature extraction, the normalisation statistics (in the
metadata, ``ser.norm_mean`` / ``ser.norm_std``, with ``ser.config``) and the linear
anchor's late fusion, which needs the speaker's functional statistics.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ser.errors import InputError, need_extra

OPSET = 17
#: ONNX's LSTM gate order is i, o, f, c; the exported arrays hold torch's i, f, g, o.
_TORCH_TO_ONNX_GATES = (0, 3, 1, 2)


def _gates(w: np.ndarray, hidden: int) -> np.ndarray:
    """Rows of a (4H, ...) torch-order gate array in ONNX's order."""
    blocks = [w[g * hidden:(g + 1) * hidden] for g in _TORCH_TO_ONNX_GATES]
    return np.ascontiguousarray(np.concatenate(blocks, axis=0), dtype=np.float32)


def read_npz(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Config and arrays of an exported model, with the member axis on every network
    array (version /1 files hold one network without it). Loading it through
    :class:`ser.runtime.ArousalModel` first checks it the way the runtime does."""
    from ser.runtime import ArousalModel

    ArousalModel.load(path)  # InputError naming the file when it is not a usable model
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    arrays.pop("format")
    if int(config.get("members", 0)) == 0:
        config = dict(config, members=1)
        arrays = {k: (v if k.startswith(("norm.", "anchor.")) else v[None])
                  for k, v in arrays.items()}
    return config, arrays


def build_graph(config: dict, arrays: dict[str, np.ndarray]):
    """The ``onnx.ModelProto`` of all members, from an exported model's config and arrays."""
    onnx = need_extra("onnx", "onnx", "ser-export --onnx")
    from onnx import TensorProto, helper, numpy_helper

    k_members = int(config["members"])
    hidden, layers = int(config["hidden"]), int(config["layers"])
    dim = int(config.get("input_dim", len(arrays["norm.mean"])))
    temps = np.asarray(config.get("temperature", 1.0), np.float32).reshape(-1)
    temps = np.repeat(temps, k_members) if temps.size == 1 else temps
    nodes, inits = [], []

    def const(name: str, value) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    def node(op: str, inputs: list[str], output: str, **attrs) -> str:
        nodes.append(helper.make_node(op, inputs, [output], **attrs))
        return output

    axes0, axes1 = const("axes0", np.array([0], np.int64)), const("axes1", np.array([1], np.int64))
    x_t = node("Transpose", ["x"], "x_t", perm=[1, 0, 2])  # (T, B, D): ONNX LSTM's layout
    moments = None
    if config.get("input_stats"):
        mean = node("ReduceMean", [x_t], "x_mean", axes=[0], keepdims=0)  # (B, D)
        centred = node("Sub", [x_t, mean], "x_centred")
        var = node("ReduceMean", [node("Mul", [centred, centred], "x_sq")], "x_var",
                   axes=[0], keepdims=0)
        std = node("Sqrt", [node("Add", [var, const("eps", np.float32(1e-6))], "x_var_eps")],
                   "x_std")
        moments = node("Concat", [mean, std], "x_moments", axis=1)  # (B, 2D)
    members = []
    for k in range(k_members):
        h = x_t
        for layer in range(layers):
            w = arrays[f"lstm.{layer}.w_ih"][k]
            r = arrays[f"lstm.{layer}.w_hh"][k]
            b = arrays[f"lstm.{layer}.b"][k]
            bias = np.concatenate([_gates(b, hidden), np.zeros(4 * hidden, np.float32)])
            y = node("LSTM", [h, const(f"m{k}.l{layer}.W", _gates(w, hidden)[None]),
                              const(f"m{k}.l{layer}.R", _gates(r, hidden)[None]),
                              const(f"m{k}.l{layer}.B", bias[None])],
                     f"m{k}.l{layer}.Y", hidden_size=hidden)  # (T, 1, B, H)
            h = node("Squeeze", [y, axes1], f"m{k}.l{layer}.h")  # (T, B, H)
        if config["pooling"] == "mean":
            pooled = node("ReduceMean", [h], f"m{k}.pooled", axes=[0], keepdims=0)
        elif config["pooling"] == "attention":
            proj = node("Add", [node("MatMul", [h, const(f"m{k}.att.wT", arrays["att.w"][k].T)],
                                     f"m{k}.att.hw"),
                                const(f"m{k}.att.b", arrays["att.b"][k])], f"m{k}.att.pre")
            score = node("MatMul", [node("Tanh", [proj], f"m{k}.att.tanh"),
                                    const(f"m{k}.att.v", arrays["att.v"][k][:, None])],
                         f"m{k}.att.score")  # (T, B, 1)
            weight = node("Softmax", [score], f"m{k}.att.weight", axis=0)
            pooled = node("ReduceSum", [node("Mul", [weight, h], f"m{k}.att.weighted"), axes0],
                          f"m{k}.pooled", keepdims=0)  # (B, H)
        else:
            raise InputError("model", f"unknown pooling {config['pooling']!r}")
        if moments is not None:
            pooled = node("Concat", [pooled, moments], f"m{k}.head_in", axis=1)
        logits = node("Add", [node("MatMul", [pooled, const(f"m{k}.head.wT",
                                                            arrays["head.arousal.w"][k].T)],
                                   f"m{k}.head.xw"),
                              const(f"m{k}.head.b", arrays["head.arousal.b"][k])], f"m{k}.logits")
        scaled = node("Div", [logits, const(f"m{k}.temperature", np.float32(temps[k]))],
                      f"m{k}.scaled")
        probs = node("Softmax", [scaled], f"m{k}.probs", axis=-1)
        members.append(node("Unsqueeze", [probs, axes0], f"m{k}.out"))  # (1, B, 2)
    node("Concat", members, "arousal", axis=0)
    graph = helper.make_graph(
        nodes, "ser_arousal_lstm",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", "steps", dim])],
        [helper.make_tensor_value_info("arousal", TensorProto.FLOAT, [k_members, "batch", 2])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="squirrel-ser")
    model.ir_version = min(model.ir_version, 8)  # readable by onnxruntime builds of 2022 on
    contexts = config.get("member_context") or ["speaker"] * k_members
    meta = {
        "ser.member_context": json.dumps(contexts),
        "ser.classes": json.dumps(config["heads"]["arousal"]),
        "ser.norm_mean": json.dumps(np.asarray(arrays["norm.mean"], float).tolist()),
        "ser.norm_std": json.dumps(np.asarray(arrays["norm.std"], float).tolist()),
        "ser.config": json.dumps({k: v for k, v in config.items()
                                  if k not in ("training", "metrics", "metrics_file")}),
    }
    helper.set_model_props(model, meta)
    onnx.checker.check_model(model)
    return model


def export_onnx(model_path: str | Path, out_path: str | Path) -> Path:
    """Write the networks of the ``.npz`` at ``model_path`` as ONNX to ``out_path``."""
    config, arrays = read_npz(model_path)  # a bad model is named before a missing extra
    onnx = need_extra("onnx", "onnx", "ser-export --onnx")
    graph = build_graph(config, arrays)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(graph, str(out))
    return out
