"""The torch multi-task LSTM: shapes, padding invariance, masked losses."""

from __future__ import annotations

import math

import pytest
from conftest import need_extra

torch = need_extra("torch", "train")

from ser.model import MultiTaskLSTM, multitask_loss  # noqa: E402


@pytest.mark.parametrize("pooling", ["mean", "attention"])
def test_heads_and_padding_invariance(pooling):
    torch.manual_seed(0)
    m = MultiTaskLSTM(10, pooling=pooling).eval()
    assert m.lstm.hidden_size == 128 and m.lstm.num_layers == 2
    x = torch.randn(1, 7, 10)
    padded = torch.cat([x, torch.randn(1, 5, 10) * 100], dim=1)
    a = m(x, torch.tensor([7]))
    b = m(padded, torch.tensor([7]))
    assert set(a) == {"arousal", "gender", "valence", "naturalness"}
    assert a["arousal"].shape == (1, 2) and a["naturalness"].shape == (1, 1)
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-6)


def test_missing_labels_are_masked():
    torch.manual_seed(1)
    m = MultiTaskLSTM(4, hidden=8, tasks=("arousal", "gender", "naturalness"))
    logits = m(torch.randn(3, 5, 4), torch.tensor([5, 3, 2]))
    targets = {"arousal": torch.tensor([0, -1, 1]), "gender": torch.tensor([-1, -1, -1]),
               "naturalness": torch.tensor([math.nan, 0.7, math.nan])}
    total, parts = multitask_loss(logits, targets, {"arousal": 1.0, "gender": 1.0, "naturalness": 0.5})
    assert "gender" not in parts and set(parts) == {"arousal", "naturalness"}
    assert torch.isfinite(total)
    total.backward()
    assert float(m.heads["gender"].weight.grad.abs().sum()) == 0
    assert float(m.heads["naturalness"].weight.grad.abs().sum()) > 0


def test_single_task_and_bad_config():
    m = MultiTaskLSTM(4, tasks=("arousal",))
    assert list(m.heads) == ["arousal"]
    with pytest.raises(ValueError):
        MultiTaskLSTM(4, pooling="max")
    with pytest.raises(ValueError):
        MultiTaskLSTM(4, tasks=("gender",))


def test_learns_a_separable_toy_task():
    torch.manual_seed(2)
    m = MultiTaskLSTM(3, hidden=16, dropout=0.0, tasks=("arousal",))
    y = torch.randint(0, 2, (64,))
    x = torch.randn(64, 6, 3) + (2 * y - 1).float()[:, None, None]
    opt = torch.optim.Adam(m.parameters(), lr=0.02)
    for _ in range(60):
        opt.zero_grad()
        loss, _ = multitask_loss(m(x, torch.full((64,), 6)), {"arousal": y}, {"arousal": 1.0})
        loss.backward()
        opt.step()
    acc = (m(x, torch.full((64,), 6))["arousal"].argmax(1) == y).float().mean()
    assert acc > 0.95
