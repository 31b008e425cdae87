r"""Benchmark tables and instructions generated from the simulator's **truth** (CONTRACT.md, "bench loop").

:func:`bench_table` draws a seeded table of 4–10 objects that always holds a confusable category
(mug/pot, ball/orange, cup/can; half of the tables hold both members of the pair).
:func:`make_task` writes one task for it from the true categories, colours and positions:

* ``pick`` — "pick up the (colour) X", X told apart by its category, else by colour;
* ``relational_pick`` — "pick up the X REL the Y": the relation holds for the target and for no
  other object of its category, by the grid semantics the grounder was trained on
  (:func:`reground_ppl.grounding.semantics.holds` on cell offsets), **with a margin**
  (:func:`_robustly`): it holds (for a rival: fails) for every shift of the two objects' centres by
  up to :data:`REFERENCE_MARGIN` = 1.5 cm along x and y (perception places an anchor up to ~1.5 cm
  off the truth), so no task rests on a cell boundary; a direction also holds in metres, the object's
  offset inside the relation's 90° wedge by that margin (:func:`reground_ppl.action.place.in_direction`,
  no upper distance for a pick) — "the ball in front of the cup" is never an object further to
  the cup's right than in front of it;
* ``pick_place`` — "pick up the X", then "put it REL the Y" (``it`` = the held object);
* ``put`` — "put the X REL the Y" in one instruction.

Confusable objects are named first (the interesting case: perception's top-1 may be the other
member of the pair). A place's relation is one of the four directions, chosen so that the spot
10 cm from the reference that way lies on the table and clear of the other objects.

:func:`satisfied` judges a task on the simulator's final state: a pick holds the target (lifted
off the table) and nothing else; a place leaves the target resting on the table in the relation's
90° wedge of the reference, 3–25 cm from it (the grid semantics' "direction" kind in metres:
:func:`reground_ppl.action.place.in_direction`, the rule the place planner chooses its spot by,
with a margin there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..frame import DEFAULT_GRID
from ..perception.sim import CATEGORIES, GAP, PLACEMENT_X, PLACEMENT_Y, SimObject, make_object

__all__ = ["Task", "CONFUSABLE", "PLACE_RELATIONS", "bench_table", "make_task", "satisfied", "scatter",
           "relation_holds_m", "LIFTED", "graspable", "min_width", "GRASP_CLEARANCE", "visible_ids",
           "REFERENCE_MARGIN", "relation_robust", "OFF_TABLE", "knocked"]

CONFUSABLE = (("mug", "pot"), ("ball", "orange"), ("cup", "can"))
PLACE_RELATIONS = {"in front of": (-1.0, 0.0), "behind": (1.0, 0.0), "left of": (0.0, 1.0), "right of": (0.0, -1.0)}
PICK_RELATIONS = ("in front of", "behind", "left of", "right of", "next to")
KINDS = ("pick", "relational_pick", "pick_place", "put")
KIND_P = (0.3, 0.2, 0.3, 0.2)
LIFTED = 0.02  # an object frame this far above the table is off it (held, knocked over, on another)
OFF_TABLE = -0.02  # … this far below the table top, it fell off the table
PLACE_DISTANCE = 0.10
GRASP_CLEARANCE = 0.008  # per finger, as the arm's grasp planner (reground_ppl.action.grasp.plan_grasp)
REFERENCE_MARGIN = 0.015  # m: a relational pick's relation holds (a rival's fails) under shifts this large
# (a "next to" pair — 1–3 cells apart — survives it only away from the band's two edges)


@dataclass(frozen=True)
class Task:
    """A benchmark task written from a table's truth: its kind, the instructions, the target object and the
    reference and relation it names."""
    table_seed: int
    kind: str
    instructions: tuple[str, ...]
    target: str  # the simulated object's id
    reference: str | None = None  # the place step's reference
    relation: str | None = None  # the place step's relation
    pick_reference: str | None = None  # a relational pick's reference

    @property
    def named(self) -> tuple[str, ...]:
        """The ids of the objects the task names (target, pick reference, place reference)."""
        return tuple(i for i in (self.target, self.pick_reference, self.reference) if i is not None)

    def to_json(self) -> dict:
        """The task as a JSON object (a row of the loop benchmark)."""
        return {"table_seed": self.table_seed, "kind": self.kind, "instructions": list(self.instructions),
                "target": self.target, "reference": self.reference, "relation": self.relation,
                "pick_reference": self.pick_reference}


def _free(x: float, y: float, r: float, placed: list[SimObject], gap: float = GAP) -> bool:
    return all(math.hypot(x - o.x, y - o.y) >= r + o.radius + gap for o in placed)


def scatter(objects: list[SimObject], rng: np.random.Generator, placed: list[SimObject] | None = None,
            keep: list[SimObject] = ()) -> list[SimObject] | None:
    """Place ``objects`` (largest footprint first) clear of ``placed`` and ``keep`` (spots to leave
    free); ``None`` when one does not fit."""
    placed = list(placed or [])
    out = []
    for o in sorted(objects, key=lambda o: -o.radius):
        for _ in range(400):
            x = rng.uniform(PLACEMENT_X[0] + o.radius, PLACEMENT_X[1] - o.radius)
            y = rng.uniform(PLACEMENT_Y[0] + o.radius, PLACEMENT_Y[1] - o.radius)
            if _free(x, y, o.radius, placed + list(keep)):
                o = replace(o, x=float(x), y=float(y))
                placed.append(o)
                out.append(o)
                break
        else:
            return None
    return sorted(out, key=lambda o: int(o.id.split("-")[1]))


def bench_table(seed: int) -> list[SimObject]:
    """A seeded table of 4–10 objects holding a confusable category (see the module docstring)."""
    for attempt in range(50):
        rng = np.random.default_rng([int(seed), 23, attempt])
        n = int(rng.integers(4, 11))
        pair = CONFUSABLE[int(rng.integers(len(CONFUSABLE)))]
        cats = [pair[int(rng.integers(2))]] if rng.random() < 0.5 else list(pair)
        cats += [str(c) for c in rng.choice(CATEGORIES, size=n - len(cats))]
        objects = [make_object(f"sim-{k + 1}", c, rng) for k, c in enumerate(cats)]
        table = scatter(objects, rng)
        if table is not None:
            return table
    raise ValueError(f"bench table {seed}: cannot place the objects")  # pragma: no cover


def _describe(obj: SimObject, objects: list[SimObject]) -> str | None:
    """"the X" if X's category is unique, "the C X" if its colour and category are, else None."""
    name = obj.category.replace("_", " ")
    same = [o for o in objects if o.category == obj.category]
    if len(same) == 1:
        return f"the {name}"
    if sum(o.color == obj.color for o in same) == 1:
        return f"the {obj.color} {name}"
    return None


def _centre(o: SimObject) -> tuple[float, float, float]:
    return (o.x, o.y, o.height / 2)


def _holds_grid(rel: str, target: SimObject, reference: SimObject) -> bool:
    from ..grounding.semantics import holds
    from ..vocabulary import vocabulary

    t, r = DEFAULT_GRID.cell_of(_centre(target)), DEFAULT_GRID.cell_of(_centre(reference))
    return holds(vocabulary().preposition(rel), tuple(a - b for a, b in zip(t, r)))


def relation_robust(rel: str, target: SimObject, reference: SimObject, margin: float = REFERENCE_MARGIN) -> bool | None:
    """``True`` when ``rel`` holds for ``target`` and ``reference`` by the grid semantics for every
    shift of either centre by ``0, ±margin`` along x and y (and, for a direction, in metres inside
    its wedge by ``margin``); ``False`` when it fails for every such shift; ``None`` in between (a
    borderline pair: no task is made of it)."""
    from ..action.place import in_direction
    from ..grounding.semantics import holds
    from ..vocabulary import vocabulary

    prep = vocabulary().preposition(rel)
    shifts = [(a, b) for a in (-margin, 0.0, margin) for b in (-margin, 0.0, margin)]
    tc, rc = _centre(target), _centre(reference)
    seen = set()
    for sx, sy in shifts:
        t = DEFAULT_GRID.cell_of((tc[0] + sx, tc[1] + sy, tc[2]))
        for qx, qy in shifts:
            r = DEFAULT_GRID.cell_of((rc[0] + qx, rc[1] + qy, rc[2]))
            seen.add(holds(prep, tuple(a - b for a, b in zip(t, r))))
        if len(seen) > 1:
            return None
    value = seen.pop()
    if prep.kind == "direction" and any(prep.direction[:2]):
        d = (target.x - reference.x, target.y - reference.y)
        metric = in_direction(prep.direction[:2], d, margin, band=(0.03, math.inf))
        if metric != in_direction(prep.direction[:2], d, -margin, band=(0.03, math.inf)):
            return None  # within the margin of the wedge's edge in metres
        if metric != value:
            return None  # the grid and the metric wedge disagree: not a clear case either way
    return value


def _place_spot(rel: str, target: SimObject, reference: SimObject, objects: list[SimObject]) -> bool:
    ux, uy = PLACE_RELATIONS[rel]
    d = PLACE_DISTANCE + reference.radius * 0.5
    x, y = reference.x + ux * d, reference.y + uy * d
    if not (PLACEMENT_X[0] <= x <= PLACEMENT_X[1] and PLACEMENT_Y[0] <= y <= PLACEMENT_Y[1]):
        return False
    others = [o for o in objects if o.id not in (target.id, reference.id)]
    return _free(x, y, target.radius, others, gap=0.01)


def min_width(obj: SimObject) -> float:
    r"""The object's true narrowest horizontal width: :math:`\min_\phi (\max_i - \min_i)\, v_i \cdot
    (\cos\phi, \sin\phi)` over its geometry's points, φ on a 1° grid (yaw does not change it)."""
    V = np.asarray(obj.geometry.corners(), dtype=float)[:, :2]
    phi = np.radians(np.arange(180.0))
    proj = V @ np.stack([np.cos(phi), np.sin(phi)])
    return float(np.min(proj.max(axis=0) - proj.min(axis=0)))


def graspable(obj: SimObject) -> bool:
    """Whether the arm can grasp the object top-down, judged on **truth**: its narrowest width fits
    the open hand with the grasp planner's clearance on each side, or it has a rim (an open vessel)
    or a neck (a bottle) to hold. Flat objects (plate, book) never are. A task asks the robot to
    pick only what this admits, so a refused grasp is the loop's failure, not the task's."""
    from ..action import ArmConfig
    from ..action.grasp import NECKED, VESSELS

    if obj.category in ("plate", "book"):
        return False
    if obj.category in VESSELS + NECKED:
        return True
    return min_width(obj) + 2 * GRASP_CLEARANCE <= ArmConfig().opening


def visible_ids(frame, share: float = 2.0) -> set[str]:
    """The objects the camera sees (evaluation: the rendered frame's truth mask): at least ``share``
    times perception's smallest segment (150 pixels at 640 × 480) are in view. A task names only
    these — an object hidden behind another is not there for any camera."""
    h, w = frame.truth.shape
    least = share * max(12, int(150 * (h * w) / (640 * 480)))
    counts = np.bincount(frame.truth[frame.truth >= 0].ravel(), minlength=len(frame.objects))
    return {t.id for t, n in zip(frame.objects, counts) if n >= least}


def make_task(seed: int, objects: list[SimObject], visible: set[str] | None = None) -> Task | None:
    """One seeded task for the table (``None`` when no object can be named uniquely or grasped).
    With ``visible`` (:func:`visible_ids`) only objects in view are named; a place is never asked
    where its relation already holds."""
    rng = np.random.default_rng([int(seed), 29])
    confusable = {c for pair in CONFUSABLE for c in pair}
    seen = (lambda o: True) if visible is None else (lambda o: o.id in visible)
    objects_seen = [o for o in objects if seen(o)]
    order = sorted([o for o in objects_seen if graspable(o)], key=lambda o: (o.category not in confusable, rng.random()))
    kinds = [str(k) for k in rng.choice(KINDS, size=len(KINDS), replace=False, p=KIND_P)]
    for kind in kinds:
        for target in order:
            desc = _describe(target, objects)
            if kind == "pick" and desc:
                return Task(seed, kind, (f"pick up {desc}",), target.id)
            if kind == "relational_pick":
                for rel in map(str, rng.permutation(PICK_RELATIONS)):
                    for ref in rng.permutation(np.array(objects_seen, dtype=object)):
                        rdesc = _describe(ref, objects)
                        if ref.id == target.id or rdesc is None or not _holds_grid(str(rel), target, ref) \
                                or relation_robust(str(rel), target, ref) is not True:
                            continue
                        # every other object of the category clearly fails the relation
                        rivals = [o for o in objects if o.category == target.category and o.id != target.id
                                  and relation_robust(str(rel), o, ref) is not False]
                        if not rivals:
                            name = target.category.replace("_", " ")
                            return Task(seed, kind, (f"pick up the {name} {rel} {rdesc}",), target.id,
                                        pick_reference=ref.id)
            if kind in ("pick_place", "put") and desc:
                for rel in map(str, rng.permutation(list(PLACE_RELATIONS))):
                    for ref in rng.permutation(np.array(objects_seen, dtype=object)):
                        rdesc = _describe(ref, objects)
                        if ref.id == target.id or rdesc is None or not _place_spot(str(rel), target, ref, objects):
                            continue
                        if relation_holds_m(str(rel), (target.x, target.y), (ref.x, ref.y)):
                            continue  # already so: nothing to do, nothing to judge
                        if kind == "put":
                            text = (f"put {desc} {rel} {rdesc}",)
                        else:
                            text = (f"pick up {desc}", f"put it {rel} {rdesc}")
                        return Task(seed, kind, text, target.id, ref.id, str(rel))
    return None


def relation_holds_m(rel: str, target_xy, reference_xy) -> bool:
    """A direction relation in metres: 3–25 cm along its axis, within its 90° wedge — the place
    planner's rule without its margin (:func:`reground_ppl.action.place.in_direction`)."""
    from ..action.place import in_direction

    offset = (target_xy[0] - reference_xy[0], target_xy[1] - reference_xy[1])
    return in_direction(PLACE_RELATIONS[rel], offset, 0.0)


def knocked(task: Task, poses: dict[str, tuple[float, float, float, float]]) -> set[str]:
    """The objects other than the target that no longer stand on the table top: their frame lifted
    (knocked over — an object's frame is at its base —, or onto another) or below the top (off the
    table). A neighbour pushed along the table, still standing, is not counted: only the target's
    pose is judged for that."""
    return {i for i, p in poses.items() if i != task.target and (p[2] > LIFTED or p[2] < OFF_TABLE)}


def satisfied(task: Task, poses: dict[str, tuple[float, float, float, float]]) -> bool:
    """Whether the final simulator poses (id → object frame ``(x, y, z, yaw)``) satisfy the task:
    the right object moved (and nothing else was knocked over or off the table, :func:`knocked`);
    for a place, it rests on the table in the named relation to the right reference."""
    lifted = {i for i, p in poses.items() if p[2] > LIFTED}
    if knocked(task, poses):
        return False
    if task.kind in ("pick", "relational_pick"):
        return lifted == {task.target}
    if lifted or task.reference is None:
        return False
    t, r = poses[task.target], poses[task.reference]
    return relation_holds_m(task.relation, t[:2], r[:2]) and -0.01 <= t[2] <= LIFTED
