"""The Position module (paper §2.2): where to put an object, relative to a reference anchor.

"It merely calculates the position available in the direction of the preposition from the target
anchor, where the source anchor can fit." Pure geometry in the table frame (+x behind, −x in
front, +y left, −y right, +z up), following the preposition's ``kind`` and ``direction`` in the
vocabulary and the grid meaning of :mod:`.semantics`:

* ``direction``: along the direction's unit vector from the reference, at increasing distance
  (10 cm, 15 cm, …), trying small lateral offsets too — the first spot that is free;
* ``adjacent`` / ``proximity``: the free spot on a ring around the reference nearest the direction
  of the workspace centre — rings of 8 cm and every 2 cm out to a cell less than the relation's
  reach (:data:`~.semantics.ADJACENT` cells: 8–14 cm; :data:`~.semantics.NEAR`: 12–20 cm), the
  nearest ring first;
* ``distance``: the free spot of a 5 cm lattice that is farthest from the reference;
* ``support`` and ``vertical`` upward: on top of the reference (its top taken as twice its centre
  height above the table); ``vertical`` downward: at the reference's footprint on the table;
* ``containment``: at the reference's centre; in a container with an extent (``reach ≥ 1`` cells,
  :func:`~.semantics.container_reach`: "put the soup in the basket"), the free spot nearest its
  centre within ``ρ · 2.5 cm`` of it (well inside its walls) whose cell lies in its footprint
  (:func:`~.semantics.contains`) — the centre first, then rings every 1.25 cm;
* in / on a part of a whole (:func:`place_in_part`): the whole's centre moved by the part's offset
  on the grid ("the back compartment": toward +x).

A spot is *free* when no other anchor's centre lies within ``clearance`` (horizontally) and it is
inside the workspace; the moved object itself never blocks, nor does the reference for the
support / vertical / containment kinds. The object keeps its resting height (its centre height
above the table) when put on the table. Where nothing is free, the least crowded candidate is
returned with ``fits=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..anchoring.scene import Anchor, Scene
from ..errors import ProgramError
from ..frame import GridSpec
from ..vocabulary import Vocabulary, vocabulary
from .semantics import ADJACENT, contains, holds

__all__ = ["Placement", "place_position", "place_in_region", "place_in_part", "CLEARANCE"]

CLEARANCE = 0.06  # metres between centres, horizontally
_DEFAULT_HEIGHT = 0.04  # resting centre height of an unknown object


@dataclass(frozen=True)
class Placement:
    """Where a place step puts its object (table frame, metres) and whether a free spot satisfying the
    relation was found."""
    position: tuple[float, float, float]
    fits: bool  # a free spot satisfying the relation was found


def _resting_height(obj: Anchor | None, scene: Scene) -> float:
    if obj is None:
        return _DEFAULT_HEIGHT
    h = obj.position[2] - scene.workspace.z[0]
    return min(max(h, 0.01), 0.15)


def place_position(scene: Scene, obj: str | None, relation: str, reference: str,
                   spec: GridSpec | None = None, vocab: Vocabulary | None = None,
                   clearance: float = CLEARANCE, reach: int = 0) -> Placement:
    """Where to put anchor ``obj`` (``None``: an unknown object) ``relation`` the anchor ``reference``;
    ``reach``: for a containment, the reach in cells of the container's inside (0: its centre)."""
    vocab = vocab or vocabulary()
    try:
        prep = vocab.preposition(relation)
    except Exception:  # noqa: BLE001 - VocabularyError names it; report as a program fault
        raise ProgramError(f"program: unknown preposition {relation!r}") from None
    ws = scene.workspace
    spec = GridSpec((spec or GridSpec()).shape, ws)
    ref = scene.anchor(reference)
    moved = scene.anchor(obj) if obj is not None else None
    h = _resting_height(moved, scene)
    z_table = ws.z[0] + h
    rx, ry, rz = ref.position
    stack = prep.kind in ("support", "vertical", "containment")
    blockers = [a.position for a in scene.anchors
                if a.id != obj and not (stack and a.id == reference)]

    def inside(p) -> bool:
        return ws.contains(p)

    def free(p) -> bool:
        return all(math.hypot(p[0] - q[0], p[1] - q[1]) >= clearance for q in blockers)

    def related(p) -> bool:
        # the grid meaning of the relation (for a stack: the reference's column)
        t, r = spec.cell_of(p), spec.cell_of(ref.position)
        if stack and reach > 0 and prep.kind == "containment":
            return contains((t[0] - r[0], t[1] - r[1], t[2] - r[2]), reach)
        if stack:
            return t[:2] == r[:2]
        return holds(prep, (t[0] - r[0], t[1] - r[1], t[2] - r[2]))

    def crowd(p) -> float:
        return min((math.hypot(p[0] - q[0], p[1] - q[1]) for q in blockers), default=math.inf)

    def clamp(p):
        return tuple(min(max(v, lo), hi) for v, lo, hi in zip(p, ws.lo, ws.hi))

    def choose(cands) -> Placement:
        cands = [_round(clamp(c)) for c in cands if inside(c)]  # checked as reported (rounded)
        for c in cands:
            if free(c) and related(c):
                return Placement(c, True)
        if not cands:
            return Placement(_round(clamp((rx, ry, z_table))), False)
        rel = [c for c in cands if related(c)] or cands
        return Placement(max(rel, key=crowd), False)

    if prep.kind == "direction":
        ux, uy, _ = prep.direction
        n = math.hypot(ux, uy)
        ux, uy = ux / n, uy / n
        cands = []
        s = 0.10
        while s < 1.2:
            for lat in (0.0, 0.04, -0.04, 0.08, -0.08):
                cands.append((rx + s * ux - lat * uy, ry + s * uy + lat * ux, z_table))
            s += 0.05
        return choose(cands)
    if prep.kind in ("adjacent", "proximity"):
        if prep.kind == "adjacent":  # a centre closer than ADJACENT cells along each axis is next to it
            reach = ADJACENT * min(spec.cell_size[:2])
            radii = tuple(round(0.08 + 0.02 * k, 2) for k in range(8) if 0.08 + 0.02 * k <= reach - 0.01 + 1e-9)
        else:
            radii = (0.12, 0.16, 0.20)
        cx, cy = (ws.x[0] + ws.x[1]) / 2, (ws.y[0] + ws.y[1]) / 2
        toward = math.atan2(cy - ry, cx - rx)
        cands = []
        for r in radii:
            for k in range(24):
                # alternate around the direction of the workspace centre
                step = (k + 1) // 2 * (1 if k % 2 else -1)
                a = toward + step * (2 * math.pi / 24)
                cands.append((rx + r * math.cos(a), ry + r * math.sin(a), z_table))
        return choose(cands)
    if prep.kind == "distance":
        cands = []
        x = ws.x[0] + 0.025
        while x < ws.x[1]:
            y = ws.y[0] + 0.025
            while y < ws.y[1]:
                cands.append((x, y, z_table))
                y += 0.05
            x += 0.05
        cands.sort(key=lambda c: -math.hypot(c[0] - rx, c[1] - ry))
        return choose(cands)
    top = 2 * rz - ws.z[0]  # the reference's top: twice its centre height above the table
    if prep.kind == "support" or (prep.kind == "vertical" and prep.direction[2] > 0):
        return choose([(rx, ry, min(top + h, ws.z[1]))])
    if prep.kind == "vertical":
        return choose([(rx, ry, z_table)])
    if reach <= 0:
        return choose([(rx, ry, rz)])  # containment in a container without an extent
    cands = [(rx, ry, rz)]  # in a container with an extent: its centre, then rings well inside it
    step, limit = 0.0125, reach * min(spec.cell_size[:2]) / 2
    r = step
    while r <= limit + 1e-9:
        n = max(8, int(round(2 * math.pi * r / step)))
        cands += [(rx + r * math.cos(2 * math.pi * k / n), ry + r * math.sin(2 * math.pi * k / n), rz) for k in range(n)]
        r += step
    return choose(cands)


def _round(p) -> tuple[float, float, float]:
    return tuple(round(float(v), 4) for v in p)  # type: ignore[return-value]


def place_in_region(scene: Scene, obj: str | None, columns, spec: GridSpec | None = None,
                    clearance: float = CLEARANCE) -> Placement:
    """Where to put anchor ``obj`` on a place of the table given as grid ``columns`` ``(i, j)`` (the
    trained region map's, :meth:`~.forms.Forms.place`): the free column centre nearest the region's
    centroid, on the table at the object's resting height; ``fits=False`` (and the least crowded
    column) when none is free, or the table's centre when the region is empty."""
    ws = scene.workspace
    spec = GridSpec((spec or GridSpec()).shape, ws)
    moved = scene.anchor(obj) if obj is not None else None
    z = ws.z[0] + _resting_height(moved, scene)
    blockers = [a.position for a in scene.anchors if a.id != obj]
    pts = [(ws.x[0] + (i + 0.5) * spec.cell_size[0], ws.y[0] + (j + 0.5) * spec.cell_size[1], z) for i, j in columns]
    if not pts:
        return Placement(_round(((ws.x[0] + ws.x[1]) / 2, (ws.y[0] + ws.y[1]) / 2, z)), False)
    cx = sum(p[0] for p in pts) / len(pts)
    cy = sum(p[1] for p in pts) / len(pts)

    def crowd(p) -> float:
        return min((math.hypot(p[0] - q[0], p[1] - q[1]) for q in blockers), default=math.inf)

    free = [p for p in pts if crowd(p) >= clearance]
    if free:
        return Placement(_round(min(free, key=lambda p: math.hypot(p[0] - cx, p[1] - cy))), True)
    return Placement(_round(max(pts, key=crowd)), False)


_VERTICAL_PARTS = ("topmost", "bottommost", "middle")


def place_in_part(scene: Scene, obj: str | None, whole: str, part_cell, word: str | None,
                  spec: GridSpec | None = None, clearance: float = CLEARANCE) -> Placement:
    """Where to put anchor ``obj`` in (or on) a part of the anchor ``whole``: ``part_cell`` is the
    part's expected grid cell (the trained part map's Locate, :meth:`~.forms.Forms.part`), ``word``
    its selector. The spot is the whole's centre moved by the part's offset from the whole's cell,
    in cells times the cell size — horizontally always, vertically only for the top / bottom /
    middle parts (a drawer's height; a compartment keeps the whole's centre height). ``fits`` is
    false when another anchor's centre (not the whole's) lies within ``clearance`` of it."""
    ws = scene.workspace
    spec = GridSpec((spec or GridSpec()).shape, ws)
    w = scene.anchor(whole)
    wc = spec.cell_of(w.position)
    size = spec.cell_size
    off = [(float(part_cell[a]) - wc[a]) * size[a] for a in range(3)]
    if word not in _VERTICAL_PARTS:
        off[2] = 0.0
    p = tuple(min(max(w.position[a] + off[a], ws.lo[a]), ws.hi[a]) for a in range(3))
    blockers = [a.position for a in scene.anchors if a.id not in (obj, whole)]
    free = all(math.hypot(p[0] - q[0], p[1] - q[1]) >= clearance for q in blockers)
    return Placement(_round(p), free)
