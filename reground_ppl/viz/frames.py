"""Rendered frames and what perception made of them: the RGB image, the segmentation, the
anchors overlaid with their labels (drawn by :mod:`reground_ppl.perception.draw`), and the
anchors' label distributions as bars.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..anchoring.scene import Scene
from ..errors import Errors, PlotError
from ..perception.draw import overlay, segmentation_image
from .common import new_axes

__all__ = ["show_image", "anchor_overlay", "segmentation", "plot_label_distributions", "captions_of",
           "plot_frame_strip"]


def show_image(image: np.ndarray, ax=None, *, title: str):
    """An image with pixel axes (column, row) and a title."""
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
        raise PlotError(Errors.P008.format(got=getattr(image, 'shape', type(image))))
    fig, ax = new_axes(ax, (5.0, 3.9))
    ax.imshow(image)
    ax.set_xlabel("image column (px)")
    ax.set_ylabel("image row (px)")
    ax.set_title(title)
    return fig


def captions_of(ids: Sequence[str], labels: Mapping[str, Mapping[str, float]], k: int = 2) -> list[str]:
    """``"mug-2\\nmug 0.71 pot 0.29"`` per anchor id: its top-``k`` labels."""
    out = []
    for i in ids:
        dist = labels.get(i, {})
        top = sorted(dist.items(), key=lambda kv: -kv[1])[:k]
        out.append(i + "\n" + " ".join(f"{c} {p:.2f}" for c, p in top))
    return out


def anchor_overlay(rgb: np.ndarray, masks: Sequence[np.ndarray], ids: Sequence[str],
                   labels: Mapping[str, Mapping[str, float]]) -> np.ndarray:
    """The frame with each percept's mask tinted and captioned with its anchor id and labels."""
    if len(masks) != len(ids):
        raise PlotError(Errors.P009.format(masks=len(masks), ids=len(ids)))
    return overlay(rgb, list(masks), captions_of(ids, labels))


def segmentation(shape: tuple[int, int], masks: Sequence[np.ndarray]) -> np.ndarray:
    """Each percept's mask in its own colour on black."""
    return segmentation_image(shape, list(masks))


def plot_label_distributions(scene: Scene, ax=None, *, title: str = "", labels: Mapping | None = None, k: int = 3):
    """Stacked horizontal bars: every anchor's top-``k`` labels and their probabilities (from the
    scene, or ``labels`` = ``{id: {label: p}}``), each segment captioned with its label."""
    import matplotlib.pyplot as plt

    dists = labels if labels is not None else {a.id: a.labels for a in scene.anchors}
    ids = [a.id for a in scene.anchors if a.id in dists]
    if not ids:
        raise PlotError(Errors.P010.format(what="label distributions", items="anchors"))
    fig, ax = new_axes(ax, (6.0, 0.45 * len(ids) + 1.0))
    cmap = plt.get_cmap("tab20")
    rank_colour = {0: cmap(0), 1: cmap(2), 2: cmap(4)}
    shown: set[int] = set()
    for row, i in enumerate(ids):
        left = 0.0
        for rank, (name, p) in enumerate(sorted(dists[i].items(), key=lambda kv: -kv[1])[:k]):
            ax.barh(row, p, left=left, color=rank_colour.get(rank, "0.7"), edgecolor="white",
                    label=f"label ranked {rank + 1}" if rank not in shown else None)
            shown.add(rank)
            if p >= 0.08:
                ax.text(left + p / 2, row, f"{name} {p:.2f}", ha="center", va="center", fontsize=6.5)
            left += p
    ax.set_yticks(range(len(ids)))
    ax.set_yticklabels(ids, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("probability")
    ax.set_ylabel("anchor")
    ax.legend(fontsize=6.5, loc="lower right", ncol=3)
    ax.set_title(title or "the anchors' label distributions")
    return fig


def plot_frame_strip(frames: Sequence[np.ndarray], *, title: str, n: int = 6, seconds_per_frame: float | None = None):
    """``n`` frames evenly spaced through ``frames`` (e.g. the arm moving), side by side; each panel
    titled with its frame number (and time when ``seconds_per_frame`` is given)."""
    import matplotlib.pyplot as plt

    if not frames:
        raise PlotError(Errors.P010.format(what="frame strip", items="frames"))
    if n < 1:
        raise PlotError(Errors.P011.format(n=n))
    m = min(n, len(frames))
    picks = sorted({round(k * (len(frames) - 1) / max(m - 1, 1)) for k in range(m)})
    fig, axes = plt.subplots(1, len(picks), figsize=(2.4 * len(picks), 2.3), squeeze=False)
    for ax, k in zip(axes[0], picks):
        ax.imshow(frames[k])
        when = f", t = {k * seconds_per_frame:.1f} s" if seconds_per_frame else ""
        ax.set_title(f"frame {k + 1}/{len(frames)}{when}", fontsize=8)
        ax.set_xlabel("column (px)", fontsize=7)
        ax.set_ylabel("row (px)", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
