"""Draw a run from its event log: pleasure, arousal, dominance per child, and the actions.

The figure the paper shows (its Fig. "evolution of the emotions"), made from
what actually happened: the believed PAD values over time (model effects and
fused observations), the observations themselves (shaded by confidence), the
replans (dashed lines) and the robot's action timeline. Works on a saved log
(:func:`planner.loop.events.read_events`). matplotlib is imported here only.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

PAD = ("pleasure", "arousal", "dominance")
#: one colour per replan reason, explained once in a legend: replans come in bursts
#: (seven in the demo's first 45 s), where a text label on each line piles up unreadably
REPLAN_COLOURS = {"arousal_deviation": "magenta", "conditions": "black",
                  "action_failed": "red", "retry": "0.55", "goal_changed": "tab:cyan"}


def series(events: list[dict]) -> dict[str, dict[str, list[tuple[float, float]]]]:
    """``{child: {fluent: [(t, value), ...]}}`` rebuilt from start values and changes."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))

    def put(t: float, name: str, value: float) -> None:
        fluent, _, child = name.partition(" ")
        if fluent in PAD and child:
            out[child][fluent].append((t, value))

    end = 0.0
    for e in events:
        end = max(end, e["t"])
        if e["type"] == "start":
            for name, v in e.get("fluents", {}).items():
                put(0.0, name, v)
        elif e.get("changed"):
            for name, v in e["changed"].items():
                put(e["t"], name, v)
        elif e["type"] == "observation" and e.get("fluent") in PAD:
            put(e["t"], f"{e['fluent']} {e['child']}", e["belief"])
    for child in out.values():
        for points in child.values():
            points.append((end, points[-1][1]))
    return out


def actions(events: list[dict]) -> list[tuple[str, float, float, str]]:
    """``(label, start, end, outcome)`` for every dispatched action."""
    open_: dict[str, float] = {}
    done = []
    for e in events:
        label = e.get("action")
        if e["type"] == "dispatch":
            open_[label] = e["t"]
        elif e["type"] in ("action_end", "action_failed", "action_aborted") and label in open_:
            outcome = {"action_end": "done", "action_failed": "failed"}.get(e["type"], "aborted")
            done.append((label, open_.pop(label), e["t"], outcome))
    end = max((e["t"] for e in events), default=0.0)
    done += [(label, t, end, "running") for label, t in open_.items()]
    return done


def plot_timeline(events: list[dict], path: str | Path, title: str = "") -> Path:
    """Write the figure to ``path`` (any format matplotlib knows by its suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pad = series(events)
    children = sorted(pad)
    acts = actions(events)
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True,
                             gridspec_kw={"height_ratios": [1, 1, 1, 1.2]})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    replans = [e for e in events if e["type"] == "replan" and e.get("reason") != "initial"]
    for ax, fluent in zip(axes[:3], PAD):
        for i, child in enumerate(children):
            pts = pad[child].get(fluent)
            if pts:
                ax.step([p[0] for p in pts], [p[1] for p in pts], where="post",
                        color=colours[i % len(colours)], label=child)
        ax.axhline(0.0, color="grey", lw=0.6)
        ax.set_ylim(-1.05, 1.05)
        ax.set_ylabel(fluent)
        for r in replans:
            ax.axvline(r["t"], color=REPLAN_COLOURS.get(r["reason"], "k"), ls="--", lw=0.9,
                       alpha=0.8)
    for i, child in enumerate(children):
        obs = [e for e in events if e["type"] == "observation" and e.get("child") == child
               and e.get("fluent") == "arousal"]
        if obs:
            axes[1].scatter([o["t"] for o in obs], [o["value"] for o in obs], s=18,
                            color=colours[i % len(colours)],
                            alpha=[0.25 + 0.75 * min(1.0, o["confidence"] * 2) for o in obs],
                            marker="o", edgecolors="none")
    axes[0].legend(loc="upper right", ncol=max(1, len(children)), fontsize=8)
    rows: dict[str, int] = {}
    style = {"done": "tab:blue", "failed": "tab:red", "aborted": "tab:orange",
             "running": "tab:grey"}
    for label, start, end, outcome in acts:
        name = label.strip("()").split()[0]
        row = rows.setdefault(name, len(rows))
        axes[3].barh(row, max(end - start, 0.5), left=start, height=0.6, color=style[outcome],
                     alpha=0.85)
    axes[3].set_yticks(range(len(rows)), list(rows), fontsize=8)
    axes[3].invert_yaxis()
    axes[3].set_xlabel("time (s, loop clock)")
    counts: dict[str, int] = {}
    for r in replans:
        axes[3].axvline(r["t"], color=REPLAN_COLOURS.get(r["reason"], "k"), ls="--", lw=0.9,
                        alpha=0.8)
        counts[r["reason"]] = counts.get(r["reason"], 0) + 1
    if counts:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=REPLAN_COLOURS.get(reason, "k"), ls="--", lw=1.2)
                   for reason in counts]
        labels = [f"replan: {reason.replace('_', ' ')} ({n})" for reason, n in counts.items()]
        axes[2].legend(handles, labels, loc="lower right", fontsize=8, framealpha=0.9)
    lost = [e for e in events if e["type"] == "stream_lost"]
    if lost:
        for ax in axes[:3]:
            ax.axvspan(0.0, max(e["t"] for e in lost), color="0.93", zorder=-1)
        axes[1].annotate("audio", (0.5, -0.95), fontsize=7, color="0.4")
    fig.suptitle(title or "Pleasure, arousal, dominance per child; actions; replans (dashed, "
                 "coloured by reason)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
