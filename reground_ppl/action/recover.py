r"""What the robot does when an action does not go as planned: pure planners returning
frozen plans; the closed loop executes them (:mod:`reground_ppl.loop.recovery`).

**Another spot** (:func:`place_alternatives`). A place the planner refuses (``blocked``,
``unreachable``) was searched for near the commanded point only (the nearest free spots, a dozen
tried). The relation admits a region: for a direction with unit axis ``u`` the wedge ``A_0 + m ≤
a ≤ A_1 − m``, ``(a − c)/√2 ≥ m`` (:func:`~.place.in_direction`, ``a = d·u``, ``c = |d × u|``,
``m`` = :data:`~.place.RELATION_MARGIN`). The alternatives are commanded points spread over it —
farther out along the axis to the relation's limit, to either side within the wedge (past a tall
neighbour that blocks the near spots) — each searched as the first was, nearest to the first
commanded point first. For "next to" / "near" the points lie on rings round the reference. The
hand's other yaws: every retry lets the hand turn a quarter turn either way too (``Robot.place(any_yaw=True)``).

**Putting down** (:func:`put_down_points`). When a place cannot be done, the held object is not
kept in the air: it goes back where it was picked up, else to the free spots nearest it (points
on a coarse grid over the workspace, nearest first, each searched by the place as above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..frame import DEFAULT_WORKSPACE, Workspace
from .place import DIRECTION_BAND, RELATION_MARGIN, Disc, satisfies

__all__ = ["PlacePlan", "place_alternatives", "put_down_points", "MAX_PICK_ATTEMPTS", "MAX_ALTERNATIVES",
           "MAX_PUT_DOWN", "PLACE_BUDGET", "TRY_BUDGET", "RECOVERY_BUDGET", "PUT_DOWN_BUDGET", "RECOVERY_EDGE"]

MAX_PICK_ATTEMPTS = 3  # a missed grasp is looked at again and retried, at most this many tries in all
MAX_ALTERNATIVES = 8  # other commanded points tried for a refused place
MAX_PUT_DOWN = 6  # points tried to put a held object down
# Planning budgets, in IK iterations (deterministic, unlike seconds; one iteration ≈ 0.1 ms on an
# idle core, ≈ 0.4 ms on the shared loaded one). An unreachable IK target costs ~300 (13 restarts),
# a found spot's plan a few hundred in all: the commanded place may search ~300 unreachable targets,
# each other spot ~70, all of them together ~270, the put-down as many again — a refused place's
# recoveries end within ~1–2 min on a loaded core instead of the half hour a table once took.
PLACE_BUDGET = 100_000  # the commanded place
TRY_BUDGET = 20_000  # one other spot (or one put-down point)
RECOVERY_BUDGET = 80_000  # all the other spots of one place together
PUT_DOWN_BUDGET = 80_000  # all the put-down points together
# the other spots may put the object's footprint this far (m) past the workspace's edge: the table
# top goes on 5 cm in front of it and 10 cm each side (a reference at the front edge leaves no
# spot in front of it 2 cm inside, as a place keeps first)
RECOVERY_EDGE = -0.015
EDGE = 0.06  # m: alternative points keep this far inside the workspace (the place keeps the object's radius)


@dataclass(frozen=True)
class PlacePlan:
    """Commanded points to try in turn, why each (``commanded``, ``farther``, ``side``, ``round``,
    ``picked from``, ``free spot``) and the relation they keep (``None``: any free spot)."""

    points: tuple[tuple[float, float, float], ...]
    why: tuple[str, ...]
    relation: str | None = None

    def __len__(self) -> int:
        return len(self.points)


def _inside(x: float, y: float, ws: Workspace, edge: float = EDGE) -> bool:
    return ws.x[0] + edge <= x <= ws.x[1] - edge and ws.y[0] + edge <= y <= ws.y[1] - edge


def place_alternatives(commanded, relation: str | None, reference: Disc | None,
                       workspace: Workspace = DEFAULT_WORKSPACE, limit: int = MAX_ALTERNATIVES) -> PlacePlan:
    """Other commanded points keeping ``relation`` to ``reference`` (see the module), nearest to
    ``commanded`` first, at least 4 cm from it and from each other; none without a relation."""
    from ..vocabulary import vocabulary

    cx, cy, cz = (float(v) for v in commanded)
    if relation is None or reference is None:
        return PlacePlan((), (), relation)
    prep = vocabulary().preposition(relation)
    cands: list[tuple[float, float, str]] = []
    if prep.kind == "direction" and any(prep.direction[:2]):
        ux, uy = prep.direction[0], prep.direction[1]
        n = math.hypot(ux, uy)
        ux, uy = ux / n, uy / n
        lo, hi = DIRECTION_BAND[0] + RELATION_MARGIN, DIRECTION_BAND[1] - RELATION_MARGIN
        for a in [lo + 0.02 * k for k in range(int((hi - lo) / 0.02) + 1)]:
            for share in (0.0, 0.35, -0.35, 0.7, -0.7):
                c = share * a
                x, y = reference.x + a * ux - c * uy, reference.y + a * uy + c * ux
                cands.append((x, y, "farther" if share == 0.0 else "side"))
    elif prep.kind in ("proximity", "adjacent"):
        d0 = math.hypot(cx - reference.x, cy - reference.y)
        for rad in sorted({max(d0, reference.r + 0.06), reference.r + 0.09}):
            for k in range(12):
                t = 2 * math.pi * k / 12
                cands.append((reference.x + rad * math.cos(t), reference.y + rad * math.sin(t), "round"))
    else:
        return PlacePlan((), (), relation)
    cands = [c for c in cands if _inside(c[0], c[1], workspace)
             and satisfies((c[0], c[1]), relation, reference, (cx, cy))]
    cands.sort(key=lambda c: math.hypot(c[0] - cx, c[1] - cy))
    chosen: list[tuple[float, float, str]] = []
    for c in cands:
        if all(math.hypot(c[0] - q[0], c[1] - q[1]) >= 0.04 for q in chosen + [(cx, cy, "")]):
            chosen.append(c)
        if len(chosen) >= limit:
            break
    return PlacePlan(tuple((x, y, cz) for x, y, _ in chosen), tuple(w for _, _, w in chosen), relation)


def put_down_points(picked_from, here=None, workspace: Workspace = DEFAULT_WORKSPACE,
                    limit: int = MAX_PUT_DOWN) -> PlacePlan:
    """Where to put a held object down: where it was picked up, then points of a 10 cm grid over
    the workspace nearest that (``here``, the hand's position, breaks ties), each at least 10 cm
    from the others."""
    px, py, pz = (float(v) for v in picked_from)
    pts = [(px, py, "picked from")]
    xs = [workspace.x[0] + EDGE + 0.1 * k for k in range(int((workspace.x[1] - workspace.x[0] - 2 * EDGE) / 0.1) + 1)]
    ys = [workspace.y[0] + EDGE + 0.1 * k for k in range(int((workspace.y[1] - workspace.y[0] - 2 * EDGE) / 0.1) + 1)]
    hx, hy = (float(here[0]), float(here[1])) if here is not None else (px, py)
    grid = sorted(((x, y) for x in xs for y in ys),
                  key=lambda q: (round(math.hypot(q[0] - px, q[1] - py), 3), math.hypot(q[0] - hx, q[1] - hy)))
    for x, y in grid:
        if len(pts) >= limit:
            break
        if all(math.hypot(x - q[0], y - q[1]) >= 0.10 for q in pts):
            pts.append((x, y, "free spot"))
    return PlacePlan(tuple((x, y, pz) for x, y, _ in pts), tuple(w for _, _, w in pts), None)

