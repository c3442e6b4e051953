"""The two pictures a user asks for: each explains itself, and no label covers another."""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.text import Text  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "ser" / "assets" / "examples"


@pytest.fixture
def kept(monkeypatch):
    """The figures the plot functions close, kept open for inspection."""
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    yield figures
    for fig in figures:
        matplotlib.pyplot.figure(fig.number)
        matplotlib.pyplot.clf()


def _hidden_ticks(fig) -> set:
    """Tick labels matplotlib keeps but does not draw (ticks outside the view)."""
    hidden = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                inside = lo - 1e-9 <= tick.get_loc() <= hi + 1e-9
                hidden.update(label for label in (tick.label1, tick.label2)
                              if not inside or not label.get_visible())
    return hidden


def _overlapping_texts(fig) -> list[tuple[str, str]]:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    hidden = _hidden_ticks(fig)
    texts = [t for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and t not in hidden]
    boxes = [(t.get_text(), t.get_window_extent(renderer).shrunk(0.9, 0.9)) for t in texts]
    return [(a, b) for (a, ba), (b, bb) in combinations(boxes, 2) if ba.overlaps(bb)]


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_the_arousal_plot_has_a_legend_and_no_label_over_another(kept, tmp_path):
    from ser.plot import plot_arousal
    from ser.recognize import Recognizer

    result = Recognizer.from_pretrained().recognize_file(EXAMPLES / "c1.flac")
    plot_arousal(result, str(tmp_path / "a.png"))
    (fig,) = kept
    legend = " ".join(_legend_texts(fig))
    assert "judged high" in legend and "judged low" in legend and "threshold" in legend
    assert _overlapping_texts(fig) == []


def test_the_timeline_explains_replans_once_and_no_label_over_another(kept, tmp_path):
    from planner.loop.timeline import plot_timeline
    from ser.cli.loop import main

    log = tmp_path / "demo.jsonl"
    assert main(["--demo", "--quiet", "--log", str(log)]) == 0
    from planner.loop.events import read_events

    events = read_events(log)
    replans = [e for e in events if e["type"] == "replan" and e["reason"] != "initial"]
    early = [e for e in replans if e["t"] < 45.0]
    assert len(early) >= 5, "the demo replans in a burst at the start: the case to draw"
    plot_timeline(events, tmp_path / "t.png")
    (fig,) = kept
    legend = _legend_texts(fig)
    reasons = {e["reason"] for e in replans}
    for reason in reasons:
        (entry,) = [t for t in legend if reason.replace("_", " ") in t]
        assert entry.endswith(f"({sum(e['reason'] == reason for e in replans)})")
    assert _overlapping_texts(fig) == []
