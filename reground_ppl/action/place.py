"""Where to put the held object down: the nearest free spot to the commanded position that still
satisfies the instruction's relation.

Candidates lie on rings of 1 cm steps around the commanded point ``p`` (nearest first). A spot
``s`` is **free** when the held object's footprint disc (radius ``r``) keeps a gap ``g`` from every
other anchor's disc, ``‖s − o_j‖ ≥ r + r_j + g``, and stays inside the placement area. With a
directional relation (unit direction ``u`` of the vocabulary) to a reference at ``o_ref``, the spot
must stay on the relation's side and within its 45° cone: ``(s − o_ref)·u > 0`` and
``|(s − o_ref) × u| ≤ (s − o_ref)·u``; with a proximity relation ("next to", "near") within
``max(1.5 ‖p − o_ref‖, r + r_ref + 10 cm)`` of the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frame import DEFAULT_WORKSPACE, Workspace
from ..vocabulary import vocabulary

__all__ = ["Disc", "free_spot", "free_spots", "satisfies"]


@dataclass(frozen=True)
class Disc:
    x: float
    y: float
    r: float


def satisfies(spot, relation: str | None, reference: Disc | None, commanded) -> bool:
    """Whether ``spot`` still stands in ``relation`` to ``reference`` (see the module's rule)."""
    if relation is None or reference is None:
        return True
    prep = vocabulary().preposition(relation)
    d = np.array([spot[0] - reference.x, spot[1] - reference.y])
    if prep.kind == "direction" and any(prep.direction[:2]):
        u = np.array(prep.direction[:2], dtype=float)
        u /= np.linalg.norm(u)
        along = float(d @ u)
        across = abs(float(d[0] * u[1] - d[1] * u[0]))
        return along > 0 and across <= along
    if prep.kind in ("proximity", "adjacent"):
        c = np.array([commanded[0] - reference.x, commanded[1] - reference.y])
        return float(np.linalg.norm(d)) <= max(1.5 * float(np.linalg.norm(c)), reference.r + 0.10)
    return True  # support / containment: the commanded point is on or in the reference itself


def free_spot(position, radius: float, others: list[Disc], workspace: Workspace = DEFAULT_WORKSPACE,
              relation: str | None = None, reference: Disc | None = None, gap: float = 0.01,
              max_shift: float = 0.20, step: float = 0.01, margin: float = 0.02,
              support: Disc | None = None) -> tuple[float, float] | None:
    """The nearest free spot to ``position`` (x, y) within ``max_shift``, or ``None``.

    ``support`` (the reference of "on"/"in") is not an obstacle: the object goes onto it."""
    return next(free_spots(position, radius, others, workspace, relation, reference, gap, max_shift, step, margin,
                           support), None)


def free_spots(position, radius: float, others: list[Disc], workspace: Workspace = DEFAULT_WORKSPACE,
               relation: str | None = None, reference: Disc | None = None, gap: float = 0.01,
               max_shift: float = 0.20, step: float = 0.01, margin: float = 0.02, support: Disc | None = None):
    """Every free spot within ``max_shift`` of ``position``, nearest first (see :func:`free_spot`)."""
    px, py = float(position[0]), float(position[1])
    lo_x, hi_x = workspace.x[0] + radius + margin, workspace.x[1] - radius - margin
    lo_y, hi_y = workspace.y[0] + radius + margin, workspace.y[1] - radius - margin
    obstacles = [o for o in others if support is None or (o.x, o.y) != (support.x, support.y)]
    for ring in range(int(max_shift / step) + 1):
        rad = ring * step
        n = 1 if ring == 0 else max(8, int(2 * math.pi * rad / step))
        for k in range(n):
            a = 2 * math.pi * k / n
            x, y = px + rad * math.cos(a), py + rad * math.sin(a)
            if not (lo_x <= x <= hi_x and lo_y <= y <= hi_y):
                continue
            if any(math.hypot(x - o.x, y - o.y) < radius + o.r + gap for o in obstacles):
                continue
            if not satisfies((x, y), relation, reference, (px, py)):
                continue
            yield (x, y)
