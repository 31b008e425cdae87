"""The learning curve of the curriculum (the paper's Figure 3): test error per scenario."""

from __future__ import annotations

import os

from ..files import atomic_path

__all__ = ["plot_learning_curve"]


def plot_learning_curve(record: dict, path: str | os.PathLike) -> None:
    """One panel per scenario: test error on fresh unconstrained worlds (faint: each evaluation;
    bold: the moving average the curriculum moves on by) against training samples, written
    atomically as PNG. Zero errors are drawn at the floor of the log axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = record["scenarios"]
    keys = list(scen)
    window = int(record.get("config", {}).get("window", 10))
    cols = min(3, max(len(keys), 1))
    rows = (max(len(keys), 1) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), squeeze=False)
    colours = ["tab:blue", "tab:red", "goldenrod", "tab:green", "tab:orange", "tab:cyan"]
    floor = 1e-4
    for n, ax in enumerate(axes.flat):
        if n >= len(keys):
            ax.axis("off")
            continue
        k = keys[n]
        curve = scen[k]["curve"]
        colour = colours[(int(k) - 1) % 6]
        if curve:
            x, y = zip(*curve)
            x = [v / 1000 for v in x]
            avg = [sum(y[max(0, i - window + 1):i + 1]) / len(y[max(0, i - window + 1):i + 1]) for i in range(len(y))]
            ax.plot(x, [max(v, floor) for v in y], color=colour, lw=0.6, alpha=0.35)
            ax.plot(x, [max(v, floor) for v in avg], color=colour, lw=1.6)
        ax.set_yscale("log")
        ax.set_ylim(floor * 0.8, 1.0)
        ax.set_title(f"scenario {k} ({scen[k]['steps']} steps, {scen[k]['seconds']:.0f} s)", fontsize=9)
        ax.set_xlabel("training samples (thousands)", fontsize=8)
        ax.tick_params(labelsize=7)
        if n % cols == 0:
            ax.set_ylabel("test error", fontsize=8)
    fig.suptitle("Curriculum learning curve: error on fresh unconstrained worlds", fontsize=10)
    fig.tight_layout()
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=120)
    finally:
        plt.close(fig)
