"""A picture of one file's arousal estimate over time, with its speech segments.

matplotlib is imported here only, so the recogniser does not pay for it.
"""

from __future__ import annotations


def plot_arousal(result, out_path: str, threshold: float = 0.5) -> None:
    """Draw p(high arousal) per utterance as steps over time and shade the utterances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 3.2), constrained_layout=True)
    for u in result.utterances:
        color = "tab:red" if u.arousal == "high" else "tab:blue"
        ax.axvspan(u.start, u.end, color=color, alpha=0.12, linewidth=0)
        ax.hlines(u.p_high, u.start, u.end, colors=color, linewidth=2.5)
    ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    legend = [Line2D([], [], color="tab:red", linewidth=2.5),
              Line2D([], [], color="tab:blue", linewidth=2.5),
              Patch(color="0.5", alpha=0.25, linewidth=0),
              Line2D([], [], color="grey", linestyle="--", linewidth=0.8)]
    ax.legend(legend, ["p(high), utterance judged high", "p(high), utterance judged low",
                       "utterance heard", f"decision threshold {threshold:g}"],
              loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4, fontsize=8, frameon=False)
    ax.set_xlim(0, max(result.duration, 1e-3))
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("p(high arousal)")
    s = result.summary()
    fig.suptitle(
        f"{result.file}: {s['utterances']} utterances, "
        f"high {s['high_pct']:.0f}%, low {s['low_pct']:.0f}%",
        fontsize=9,
    )
    fig.savefig(out_path, dpi=120)
    plt.close(fig)
