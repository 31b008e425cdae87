"""The learning curve of the curriculum (the paper's Figure 3): test error per scenario."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["plot_learning_curve"]


def plot_learning_curve(record: dict, path: str | os.PathLike) -> None:
    """One panel per scenario: test error on fresh unconstrained worlds against training samples
    (log scale), written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = record["scenarios"]
    keys = list(scen)
    fig, axes = plt.subplots(1, max(len(keys), 1), figsize=(3.0 * max(len(keys), 1), 2.6), squeeze=False)
    colours = ["tab:blue", "tab:red", "gold", "tab:green", "tab:orange", "tab:cyan"]
    for ax, k in zip(axes[0], keys):
        curve = scen[k]["curve"]
        if curve:
            x, y = zip(*curve)
            ax.plot(x, [max(v, 1e-4) for v in y], color=colours[(int(k) - 1) % 6], lw=1.2)
        ax.set_yscale("log")
        ax.set_ylim(1e-4, 1.0)
        ax.set_title(f"scenario {k}", fontsize=9)
        ax.set_xlabel("training samples", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel("test error (unconstrained)", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
