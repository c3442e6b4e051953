"""The torch multi-task LSTM: two layers of 128 cells, utterance pooling, task heads.

Arousal (low/high) is the main task; gender, valence (two-class heads) and
naturalness (one logit, trained against EmoDB's listener score in [0, 1])
are auxiliary, as in Kim et al. (Interspeech 2017). Every label can be
missing (``-1`` for classes, NaN for the score): missing labels are masked out
of the loss, never invented. :mod:`ser.runtime` mirrors :meth:`forward` in
numpy; :mod:`ser.export` moves the weights across.

With ``input_stats`` the heads also see the mean and standard deviation of
the (normalised, decimated) input over the utterance, a skip path of
utterance functionals beside the LSTM.

Inputs are the prepared sequences of :func:`ser.runtime.prepare` (normalised
and decimated frames), right-padded, with their lengths.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

CLASS_HEADS = {"arousal": ("low", "high"), "gender": ("female", "male"),
               "valence": ("negative", "positive")}
SCORE_HEADS = ("naturalness",)


class MultiTaskLSTM(nn.Module):
    def __init__(self, input_dim: int, hidden: int = 128, layers: int = 2, dropout: float = 0.3,
                 pooling: str = "mean", attention_dim: int = 64,
                 tasks: tuple[str, ...] = ("arousal", "gender", "valence", "naturalness"),
                 input_stats: bool = False):
        super().__init__()
        if pooling not in ("mean", "attention"):
            raise ValueError(f"pooling must be mean or attention, not {pooling!r}")
        if "arousal" not in tasks:
            raise ValueError("arousal is the main task and must be among the tasks")
        self.input_dim, self.hidden, self.layers = input_dim, hidden, layers
        self.pooling, self.attention_dim, self.tasks = pooling, attention_dim, tuple(tasks)
        self.input_stats = bool(input_stats)
        self.lstm = nn.LSTM(input_dim, hidden, num_layers=layers, batch_first=True,
                            dropout=dropout if layers > 1 else 0.0)
        if pooling == "attention":
            self.att = nn.Linear(hidden, attention_dim)
            self.att_v = nn.Parameter(torch.randn(attention_dim) / attention_dim**0.5)
        self.drop = nn.Dropout(dropout)
        self.heads = nn.ModuleDict()
        pooled = hidden + (2 * input_dim if self.input_stats else 0)
        for name in self.tasks:
            width = len(CLASS_HEADS[name]) if name in CLASS_HEADS else 1
            self.heads[name] = nn.Linear(pooled, width)

    def head_spec(self) -> dict[str, list[str] | int]:
        """Head name -> class names, or 1 for a score head (the export's config)."""
        return {n: list(CLASS_HEADS[n]) if n in CLASS_HEADS else 1 for n in self.tasks}

    def pool(self, h: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        mask = torch.arange(h.shape[1], device=h.device)[None, :] < lengths[:, None]
        if self.pooling == "mean":
            m = mask.unsqueeze(-1).to(h.dtype)
            return (h * m).sum(1) / m.sum(1).clamp_min(1.0)
        e = torch.tanh(self.att(h)) @ self.att_v
        e = e.masked_fill(~mask, float("-inf"))
        return torch.einsum("bt,bth->bh", torch.softmax(e, dim=1), h)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> dict[str, torch.Tensor]:
        """Logits per head; x (B, T, D) right-padded, lengths (B,)."""
        h, _ = self.lstm(x)
        pooled = self.pool(h, lengths)
        if self.input_stats:
            pooled = torch.cat([pooled, *input_moments(x, lengths)], dim=1)
        pooled = self.drop(pooled)
        return {name: head(pooled) for name, head in self.heads.items()}


def input_moments(x: torch.Tensor, lengths: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation of the input over each utterance's real steps."""
    mask = (torch.arange(x.shape[1], device=x.device)[None, :] < lengths[:, None])
    m = mask.unsqueeze(-1).to(x.dtype)
    n = m.sum(1).clamp_min(1.0)
    mean = (x * m).sum(1) / n
    var = (((x - mean[:, None]) * m) ** 2).sum(1) / n
    return mean, torch.sqrt(var + 1e-6)


def multitask_loss(logits: dict[str, torch.Tensor], targets: dict[str, torch.Tensor],
                   weights: dict[str, float],
                   class_weights: dict[str, torch.Tensor] | None = None,
                   sample_weights: torch.Tensor | None = None
                   ) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted sum of per-task losses over the labelled examples of each task.

    ``sample_weights`` (one per example) weight the arousal loss, e.g. so that each
    corpus counts alike (``train.balance: corpus``); the loss is their weighted mean.

    Class targets use -1 for missing, score targets NaN. A task with no label
    in the batch contributes zero (its head gets a zero gradient, so that
    DistributedDataParallel sees every parameter used on every rank).
    """
    total = logits["arousal"].new_zeros(())
    parts: dict[str, float] = {}
    for name, out in logits.items():
        w = float(weights.get(name, 0.0))
        if w == 0.0 or name not in targets:
            total = total + 0.0 * out.sum()
            continue
        t = targets[name]
        if name in CLASS_HEADS:
            keep = t >= 0
            if not keep.any():
                total = total + 0.0 * out.sum()
                continue
            cw = class_weights.get(name) if class_weights else None
            if name == "arousal" and sample_weights is not None:
                sw = sample_weights[keep]
                each = F.cross_entropy(out[keep], t[keep], weight=cw, reduction="none")
                loss = (sw * each).sum() / sw.sum()
            else:
                loss = F.cross_entropy(out[keep], t[keep], weight=cw)
        else:
            keep = ~torch.isnan(t)
            if not keep.any():
                total = total + 0.0 * out.sum()
                continue
            loss = F.binary_cross_entropy_with_logits(out[keep, 0], t[keep])
        total = total + w * loss
        parts[name] = float(loss.detach())
    return total, parts
