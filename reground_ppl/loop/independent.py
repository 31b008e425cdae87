r"""A second, independent task generator for the closed loop — tasks a person would give.

Written from CONTRACT.md's frame words and the simulator's truth alone, apart from
:mod:`.tasks` (whose tasks pass the planner's own feasibility rules: its grasp clearance, its
``±1.5`` cm relation margins, its place spot 10 cm out). Only **physical** limits exclude a task:

* an object is pickable when its true narrowest horizontal width fits the open hand
  (:data:`OPENING` less :data:`FINGER_ROOM` a side), or it has a rim (an open vessel: its
  geometry is a shell) or a neck (a body at least twice as tall as wide whose top quarter is at
  most half its width) — so plates and big balls, apples, oranges and jars are out, small ones in;
* a place is asked only where some spot satisfies the relation *clearly* (below) on the table
  (its footprint inside the workspace by 1 cm) and has room for the object
  (:data:`ROOM` between its footprint and every other's) — next to tall objects and near the
  table's edges included.

Tables are :func:`~reground_ppl.perception.sim.random_scene` tables (``reground run --scene-seed
N --objects K`` builds the same one; ``K`` = :func:`table_objects`), not the benchmark's
confusable-pair tables. Objects are named as a person names them: "the X" (its category unique),
"the C X" (its colour unique in the category), or for a pick by a relation to another object.

**Relations, as a person judges them** (table frame: left +y, right −y, behind +x, in front −x).
For ``t`` REL ``r`` with unit axis ``u``, offset ``d = t − r`` (centres, metres), ``s = d·u``,
``c = |d × u|`` and the footprints' gap ``g = ‖d‖ − ρ_t − ρ_r`` (footprint radii):

.. math:: \text{holds} \iff s > 0,\ c \le s,\ -0.01 \le g \le 0.15

(on that side rather than another, and near it rather than across the table); "next to" holds for
``-0.01 ≤ g ≤ 0.08``. *Clearly* (a place spot, a relational pick's target) asks ``c ≤ 0.6 s`` and
``0.01 ≤ g ≤ 0.12`` (next to: ``0.01 ≤ g ≤ 0.04``); *clearly not* (a relational pick's rival) ``s ≤
0`` or ``c ≥ 1.5 s`` or ``g > 0.30`` (next to: ``g > 0.20``).

**Kinds**: ``pick`` ("pick up the X" and other verbs), ``relational_pick`` ("grab the X left of
the Y", every other X clearly not so), ``pick_place`` ("pick up the X", "put it REL the Y"),
``put`` ("put the X REL the Y"). A place is never asked where the relation already holds.

:func:`judge` decides on the simulator's final state: a pick holds the target off the table; a
place leaves it resting on the table (its frame within 2 cm of the table top), in the relation,
not held; and nothing else moved more than :data:`MOVED` (from its settled pose at the start) nor
fell off the table.
"""

from __future__ import annotations

import math

import numpy as np

from ..frame import DEFAULT_WORKSPACE
from ..perception.sim import SimObject, random_scene
from .tasks import Task
from .tasks import _describe as _name  # how a person names an object: its category, else its colour too

__all__ = ["independent_table", "independent_task", "judge", "moved_objects", "holds", "clearly", "table_objects",
           "pickable", "narrowest", "OPENING", "FINGER_ROOM", "ROOM", "MOVED", "AXES"]

OPENING = 0.08  # the Panda hand's largest opening (m)
FINGER_ROOM = 0.002  # a side: a finger closing beside the object, not on it
ROOM = 0.02  # m between a place spot's footprint and every other object's
MOVED = 0.02  # m: another object moved farther than this was disturbed
ON_TABLE = (-0.01, 0.02)  # the target's frame height when it rests on the table
OFF_TABLE = -0.02  # below the table top: fell off
AXES = {"left of": (0.0, 1.0), "right of": (0.0, -1.0), "behind": (1.0, 0.0), "in front of": (-1.0, 0.0)}
RELATIONS = tuple(AXES) + ("next to",)
PICK_VERBS = ("pick up", "grab", "take", "get")
PUT_VERBS = ("put", "place", "set", "move")
KINDS = ("pick", "relational_pick", "pick_place", "put")
KIND_P = (0.2, 0.2, 0.35, 0.25)


def table_objects(seed: int) -> int:
    """The number of objects on independent table ``seed`` (4–8)."""
    return int(np.random.default_rng([int(seed), 43]).integers(4, 9))


def independent_table(seed: int) -> list[SimObject]:
    """Table ``seed``: ``random_scene(seed, table_objects(seed))``."""
    return random_scene(int(seed), table_objects(seed))


def narrowest(points: np.ndarray) -> float:
    """The narrowest horizontal width of a point set (projections on a 1° grid of directions)."""
    phi = np.radians(np.arange(180.0))
    proj = np.asarray(points, float)[:, :2] @ np.stack([np.cos(phi), np.sin(phi)])
    return float(np.min(proj.max(axis=0) - proj.min(axis=0))) if len(proj) else 0.0


def _radius(o: SimObject) -> float:
    V = np.asarray(o.geometry.corners(), float)
    return float(np.max(np.hypot(V[:, 0], V[:, 1])))


def pickable(o: SimObject) -> bool:
    """Whether a parallel hand opening :data:`OPENING` can hold ``o`` top-down (see the module)."""
    V = np.asarray(o.geometry.corners(), float)
    width = narrowest(V)
    limit = OPENING - 2 * FINGER_ROOM
    if width <= limit or o.geometry.shell is not None:
        return True
    h = float(V[:, 2].max())
    top = V[(V[:, 2] >= 0.75 * h) & (V[:, 2] <= 0.95 * h)]
    return h >= 2 * width and len(top) >= 3 and narrowest(top) <= min(limit, 0.5 * width)


def _parts(rel: str, t, r, rt: float, rr: float) -> tuple[float, float, float]:
    d = (t[0] - r[0], t[1] - r[1])
    g = math.hypot(*d) - rt - rr
    if rel not in AXES:
        return 1.0, 0.0, g
    ux, uy = AXES[rel]
    return d[0] * ux + d[1] * uy, abs(d[0] * uy - d[1] * ux), g


def holds(rel: str, t, r, rt: float, rr: float) -> bool:
    """Whether ``t`` (xy, footprint radius ``rt``) stands ``rel`` ``r`` as a person judges it."""
    s, c, g = _parts(rel, t, r, rt, rr)
    if rel not in AXES:
        return -0.01 <= g <= 0.08
    return s > 0 and c <= s and -0.01 <= g <= 0.15


def clearly(rel: str, t, r, rt: float, rr: float) -> bool:
    """The relation without doubt (a place spot, a relational pick's target)."""
    s, c, g = _parts(rel, t, r, rt, rr)
    if rel not in AXES:
        return 0.01 <= g <= 0.04
    return s > 0 and c <= 0.6 * s and 0.01 <= g <= 0.12


def clearly_not(rel: str, t, r, rt: float, rr: float) -> bool:
    s, c, g = _parts(rel, t, r, rt, rr)
    if rel not in AXES:
        return g > 0.20
    return g > 0.30 or s <= 0 or c >= 1.5 * s


def _spot_exists(rel: str, target: SimObject, ref: SimObject, objects: list[SimObject]) -> bool:
    """Some 1 cm grid point where ``target`` would stand clearly ``rel`` ``ref``, on the table, with room."""
    ws = DEFAULT_WORKSPACE
    rt, rr = _radius(target), _radius(ref)
    others = [(o.x, o.y, _radius(o)) for o in objects if o.id != target.id]
    for x in np.arange(ws.x[0] + rt + 0.01, ws.x[1] - rt - 0.01, 0.01):
        for y in np.arange(ws.y[0] + rt + 0.01, ws.y[1] - rt - 0.01, 0.01):
            if not clearly(rel, (x, y), (ref.x, ref.y), rt, rr):
                continue
            if all(math.hypot(x - ox, y - oy) >= rt + orr + ROOM for ox, oy, orr in others):
                return True
    return False


def independent_task(seed: int, objects: list[SimObject], visible: set[str] | None = None) -> Task | None:
    """One seeded task for the table (``None`` when nothing visible can be named and picked)."""
    rng = np.random.default_rng([int(seed), 47])
    seen = [o for o in objects if visible is None or o.id in visible]
    targets = [o for o in seen if pickable(o)]
    rng.shuffle(targets)
    kinds = [str(k) for k in rng.choice(KINDS, size=len(KINDS), replace=False, p=KIND_P)]
    pick_verb = str(rng.choice(PICK_VERBS))
    put_verb = str(rng.choice(PUT_VERBS))
    radius = {o.id: _radius(o) for o in objects}
    for kind in kinds:
        for target in targets:
            desc = _name(target, objects)
            if kind == "pick" and desc:
                return Task(seed, kind, (f"{pick_verb} {desc}",), target.id)
            if kind == "relational_pick":
                for rel in map(str, rng.permutation(RELATIONS)):
                    for ref in [seen[int(i)] for i in rng.permutation(len(seen))]:
                        rdesc = _name(ref, objects)
                        if ref.id == target.id or rdesc is None or not clearly(
                                rel, (target.x, target.y), (ref.x, ref.y), radius[target.id], radius[ref.id]):
                            continue
                        rivals = [o for o in objects if o.category == target.category and o.id != target.id]
                        if all(clearly_not(rel, (o.x, o.y), (ref.x, ref.y), radius[o.id], radius[ref.id])
                               for o in rivals):
                            name = target.category.replace("_", " ")
                            return Task(seed, kind, (f"{pick_verb} the {name} {rel} {rdesc}",), target.id,
                                        pick_reference=ref.id)
            if kind in ("pick_place", "put") and desc:
                for rel in map(str, rng.permutation(RELATIONS)):
                    for ref in [seen[int(i)] for i in rng.permutation(len(seen))]:
                        rdesc = _name(ref, objects)
                        if ref.id == target.id or rdesc is None:
                            continue
                        if holds(rel, (target.x, target.y), (ref.x, ref.y), radius[target.id], radius[ref.id]):
                            continue  # already so
                        if not _spot_exists(rel, target, ref, objects):
                            continue
                        if kind == "put":
                            text = (f"{put_verb} {desc} {rel} {rdesc}",)
                        else:
                            text = (f"{pick_verb} {desc}", f"{put_verb} it {rel} {rdesc}")
                        return Task(seed, kind, text, target.id, ref.id, rel)
    return None


def moved_objects(task: Task, start: dict, poses: dict) -> set[str]:
    """The objects other than the target that moved more than :data:`MOVED` from ``start`` or fell off."""
    out = set()
    for i, p in poses.items():
        if i == task.target:
            continue
        q = start.get(i, p)
        if math.dist(p[:3], q[:3]) > MOVED or p[2] < OFF_TABLE:
            out.add(i)
    return out


def judge(task: Task, objects: list[SimObject], start: dict, poses: dict) -> bool:
    """Whether the final poses (id → ``(x, y, z, yaw)``) satisfy ``task`` (see the module)."""
    if moved_objects(task, start, poses):
        return False
    t = poses[task.target]
    if t[2] < OFF_TABLE:
        return False
    if task.reference is None:
        return t[2] > ON_TABLE[1]
    if not ON_TABLE[0] <= t[2] <= ON_TABLE[1]:
        return False
    radius = {o.id: _radius(o) for o in objects}
    r = poses[task.reference]
    return holds(task.relation, t[:2], r[:2], radius[task.target], radius[task.reference])
