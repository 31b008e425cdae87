r"""The table seen from above, with its anchors named, and the grounder's Locate attention maps.

Orientation: the person stands at the table's low-:math:`x` edge looking along :math:`+x`
(CONTRACT.md), so the top view puts :math:`x` (metres, away from the person) upwards and
:math:`y` (metres, :math:`+y` = the person's left) to the left — the picture is what the person sees.

A Locate map (paper §2.2, Eq. 9–10) is the softmax of the module network's attention over the
:math:`16 × 16 × 4` cells plus a learned *no referent* class:
:math:`p(\text{cell}) = \operatorname{softmax}(\alpha a, \beta)`; :func:`locate_maps` returns it for
every referring expression of a program (nested ones included) under one labelling of the scene,
summed over the height levels for drawing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..anchoring.scene import Scene
from ..errors import Errors, PlotError
from ..frame import GridSpec
from ..language.program import Pick, Program, Ref
from .common import anchor_colour, new_axes

__all__ = ["draw_scene", "LocateMap", "locate_maps", "draw_locate", "describe_ref", "TABLE_XLABEL",
           "TABLE_YLABEL"]

TABLE_XLABEL = "table y (m; +y = the person's left)"
TABLE_YLABEL = "table x (m; away from the person)"
_ROLE_STYLE = {"target": ("tab:red", "o"), "reference": ("tab:blue", "s"), "held": ("tab:green", "D"),
               "wrong": ("tab:red", "X"),
               "placed": ("tab:purple", "*")}


def _frame(ax, spec: GridSpec, show_grid: bool) -> None:
    ws = spec.workspace
    ax.set_xlim(ws.y[1], ws.y[0])  # +y on the left: the person's view
    ax.set_ylim(ws.x[0], ws.x[1])
    ax.set_aspect("equal")
    ax.set_xlabel(TABLE_XLABEL)
    ax.set_ylabel(TABLE_YLABEL)
    if show_grid:
        W, H, _ = spec.shape
        dx, dy, _ = spec.cell_size
        ax.set_xticks([ws.y[0] + j * dy for j in range(0, H + 1, 4)])
        ax.set_yticks([ws.x[0] + i * dx for i in range(0, W + 1, 4)])
        for j in range(H + 1):
            ax.axvline(ws.y[0] + j * dy, color="0.85", lw=0.4, zorder=0)
        for i in range(W + 1):
            ax.axhline(ws.x[0] + i * dx, color="0.85", lw=0.4, zorder=0)


def _caption(scene: Scene, anchor_id: str, labels: Mapping[str, str] | None,
             probs: Mapping[str, Mapping[str, float]] | None) -> str:
    a = scene.anchor(anchor_id)
    dist = probs.get(anchor_id, a.labels) if probs is not None else a.labels
    label = labels.get(anchor_id) if labels is not None and anchor_id in labels else max(dist, key=dist.get)
    p = dist.get(label)
    return f"{anchor_id}\n{label}" + (f" {p:.2f}" if p is not None else "")


def draw_scene(scene: Scene, ax=None, *, title: str | None = None, labels: Mapping[str, str] | None = None,
               probs: Mapping[str, Mapping[str, float]] | None = None, roles: Mapping[str, str] | None = None,
               spec: GridSpec | None = None, show_grid: bool = True, annotate: bool = True):
    """Top view of ``scene``: every anchor a disc in its colour, named ``id`` and its label.

    :param labels: the label to show per anchor (default: the most probable one of ``probs``).
    :param probs: per-anchor label distributions to show (default: the scene's own, the prior).
    :param roles: ``{anchor id: "target" | "reference" | "held" | "wrong" | "placed"}`` drawn as rings, with a legend.
    :returns: the figure."""
    fig, ax = new_axes(ax, (5.0, 5.0))
    spec = spec or GridSpec(GridSpec().shape, scene.workspace)
    _frame(ax, spec, show_grid)
    for a in scene.anchors:
        x, y, _ = a.position
        ax.scatter([y], [x], s=160, color=anchor_colour(a), edgecolors="black", linewidths=0.8, zorder=3)
        if annotate:
            ax.annotate(_caption(scene, a.id, labels, probs), (y, x), textcoords="offset points", xytext=(0, 9),
                        ha="center", va="bottom", fontsize=7, zorder=5,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75})
    for role in dict.fromkeys((roles or {}).values()):
        if role not in _ROLE_STYLE:
            raise PlotError(Errors.P014.format(role=role, choices=', '.join(_ROLE_STYLE)))
        colour, marker = _ROLE_STYLE[role]
        ids = [i for i, r in roles.items() if r == role]
        pts = [scene.anchor(i).position for i in ids]
        ax.scatter([p[1] for p in pts], [p[0] for p in pts], s=420, marker=marker, facecolors="none",
                   edgecolors=colour, linewidths=2.0, zorder=4, label=role)
    if roles:
        ax.legend(loc="lower left", fontsize=7, framealpha=0.8, markerscale=0.5)
    ax.set_title(title or f"table from above: {len(scene)} anchors")
    return fig


# --- Locate attention ------------------------------------------------------------------------------


def describe_ref(ref: Ref) -> str:
    """A referring expression in words: ``the black mug left of the plate``."""
    words = " ".join([*ref.adjectives, ref.noun]).replace("_", " ")
    text = f"the {words}"
    for r in ref.relations:
        text += f" {r.preposition} {describe_ref(r.object)}"
    return text


@dataclass(frozen=True)
class LocateMap:
    """One expression's Locate output under one labelling.

    ``cells``: ``(W, H, L)`` probability per cell; ``null``: the probability of *no referent*
    (``cells.sum() + null == 1``); ``anchor``: the anchor in the best cell when that cell beats
    the null class, else ``None``; ``role``: where the expression sits in the program."""

    expression: str
    role: str
    cells: np.ndarray
    null: float
    anchor: str | None
    labels: tuple[str, ...]

    @property
    def table(self) -> np.ndarray:
        """``(W, H)``: the probability summed over the height levels."""
        return self.cells.sum(axis=2)

    @property
    def best(self) -> float:
        """The largest cell probability of the map."""
        return float(self.cells.max())


def locate_maps(grounder, scene: Scene, program: Program, labels: Sequence[str] | Mapping[str, str] | None = None
                ) -> list[LocateMap]:
    """The Locate map of every referring expression of ``program`` (outermost first, nested ones
    after their parent), on ``scene`` labelled by ``labels`` (default: every anchor's top label)."""
    import torch

    from ..grounding.executor import program_refs
    from ..grounding.grid import encode_scene, grids, label_indices

    if isinstance(labels, Mapping):
        unknown = set(labels) - set(scene.ids)
        if unknown:
            raise PlotError(Errors.P015.format(name=sorted(unknown)[0]))
        names = [labels.get(a.id, a.top_label) for a in scene.anchors]
    else:
        names = list(labels) if labels is not None else [a.top_label for a in scene.anchors]
        if len(names) != len(scene):
            raise PlotError(Errors.P016.format(n=len(scene), got=len(names)))
    program.validate(grounder.vocab)
    enc = encode_scene(scene, grounder.spec, grounder.vocab)
    cfg = label_indices(scene, names, grounder.vocab)
    with torch.no_grad():
        trees = grounder.execute(program, grids(enc, cfg.unsqueeze(0)), enc.alone())
    roles = []
    for s, step in enumerate(program.steps, 1):
        kinds = ["object"] if isinstance(step, Pick) else (["reference"] if len(step.refs()) == 1 else ["object", "reference"])
        roles.extend(f"step {s} {k}" for k in kinds)
    cells = [int(c) for c in enc.cells]
    shape = grounder.spec.shape
    out = []
    for tree, ref, role in zip(trees, program_refs(program), roles):
        for depth, (logits, node) in enumerate(zip(tree, ref.walk())):
            p = torch.softmax(logits[0].to(torch.float64), 0).numpy()
            best = int(p[:-1].argmax())
            ids = [a.id for a, c in zip(scene.anchors, cells) if c == best]
            anchor = ids[0] if ids and p[best] > p[-1] else None
            out.append(LocateMap(describe_ref(node), role if depth == 0 else f"{role} (nested {depth})",
                                 p[:-1].reshape(shape), float(p[-1]), anchor, tuple(names)))
    return out


def draw_locate(scene: Scene, locate: LocateMap, ax=None, *, title: str | None = None,
                spec: GridSpec | None = None, vmax: float | None = None):
    """A Locate map as a heat map over the table grid (summed over height), the anchors marked and
    named with the label they had in that labelling; a colour bar gives the probability."""
    import matplotlib.pyplot as plt

    fig, ax = new_axes(ax, (5.0, 5.0))
    spec = spec or GridSpec(GridSpec().shape, scene.workspace)
    if locate.cells.shape != tuple(spec.shape):
        raise PlotError(Errors.P017.format(cells=locate.cells.shape, grid=spec.shape))
    ws = spec.workspace
    im = ax.imshow(locate.table, origin="lower", extent=(ws.y[0], ws.y[1], ws.x[0], ws.x[1]), cmap="viridis",
                   vmin=0.0, vmax=vmax if vmax is not None else max(locate.best, 1e-9), interpolation="nearest",
                   aspect="equal", zorder=1)
    _frame(ax, spec, False)
    labels = dict(zip(scene.ids, locate.labels))
    for a in scene.anchors:
        x, y, _ = a.position
        mine = a.id == locate.anchor
        ax.scatter([y], [x], s=60, color=anchor_colour(a), edgecolors="red" if mine else "white",
                   linewidths=2.0 if mine else 0.8, zorder=3)
        ax.annotate(f"{a.id}\n({labels[a.id]})", (y, x), textcoords="offset points", xytext=(0, 6), ha="center",
                    va="bottom", fontsize=6.5, color="white", zorder=4, fontweight="bold" if mine else None)
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    cb.set_label("p(cell) (summed over height)")
    ax.set_title(title or f"Locate({locate.expression}): {locate.anchor or 'no referent'}, "
                          f"p(null) = {locate.null:.2f}", fontsize=8)
    plt.setp(ax.get_xticklabels(), fontsize=7)
    return fig
