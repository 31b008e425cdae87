r"""The showcase table (paper §6, Fig. 4–5) and its physics check.

The table: a can with a ball in front of it (−x, CONTRACT.md's frame), a black mug turned so that
the **shipped classifier on the rendered image** labels it *pot* above *mug* (its handle hidden from
the camera: the ambiguity comes from perception itself, no label is edited), and three other
objects placed clear of the spot in front of the mug. :func:`showcase_objects` builds it from a
seed and the mug's yaw; :func:`search` looks for the first ``(seed, yaw)`` whose perception meets
:func:`perception_fits`; the result is recorded as :data:`SHOWCASE_SEED` / :data:`SHOWCASE_YAW`
(``tests/test_loop_showcase.py`` re-checks them).

The instructions :data:`INSTRUCTIONS` are the paper's: "pick up the ball in front of the can",
then "drop it in front of the mug". No anchor's top label is *mug*; the instruction presupposes
one, and the posterior relabels the pot-looking anchor. :func:`check` judges the simulator's final
state (truth, used only here): the ball rests on the table in front of the mug, its x smaller than
the mug's by 3–20 cm and its y within 5 cm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..perception.sim import GAP, PLACEMENT_X, PLACEMENT_Y, SimObject, make_object

__all__ = ["SHOWCASE_SEED", "SHOWCASE_YAW", "INSTRUCTIONS", "showcase_objects", "perception_fits", "search",
           "check", "Check", "YAWS"]

INSTRUCTIONS = ("pick up the ball in front of the can", "drop it in front of the mug")
YAWS = tuple(float(v) for v in np.linspace(-math.pi, math.pi, 12, endpoint=False))  # 30° steps
# found by `python -m reground_ppl.loop.showcase` (search below); re-checked by the tests
SHOWCASE_SEED = 4
SHOWCASE_YAW = YAWS[8]  # π/3: the handle turned away from the camera
MUG_PRIOR = (0.25, 0.45)  # p(mug) of the mug's anchor: ambiguous as in the paper (pot 0.62, mug 0.38)
OTHERS = ("bowl", "apple", "banana", "book", "bottle", "plate", "lemon", "box")
DROP_OFFSET = 0.11  # the spot in front of the mug kept free (metres, −x)


def _free(x: float, y: float, r: float, placed: list[SimObject]) -> bool:
    return all(math.hypot(x - o.x, y - o.y) >= r + o.radius + GAP for o in placed)


def showcase_objects(seed: int = SHOWCASE_SEED, yaw: float = SHOWCASE_YAW) -> list[SimObject]:
    """The showcase table for ``seed`` with the mug at ``yaw`` (radians): can, ball, mug, 3 others."""
    rng = np.random.default_rng([int(seed), 11])
    can = make_object("sim-1", "can", rng, color="red")
    can = replace(can, x=0.45 + rng.uniform(-0.05, 0.05), y=-0.15 + rng.uniform(-0.05, 0.05))
    ball = make_object("sim-2", "ball", rng, color="blue", size="small")  # fits the gripper
    ball = replace(ball, x=can.x - 0.13, y=can.y + rng.uniform(-0.02, 0.02))
    mug = make_object("sim-3", "mug", rng, color="black")
    mug = replace(mug, x=0.52 + rng.uniform(-0.05, 0.05), y=0.15 + rng.uniform(-0.05, 0.05), yaw=float(yaw))
    placed = [can, ball, mug]
    keep = replace(ball, id="keep", x=mug.x - DROP_OFFSET, y=mug.y)  # where the ball will go
    for k, cat in enumerate(rng.choice(OTHERS, 3, replace=False)):
        o = make_object(f"sim-{4 + k}", str(cat), rng)
        for _ in range(400):
            x = rng.uniform(PLACEMENT_X[0] + o.radius, PLACEMENT_X[1] - o.radius)
            y = rng.uniform(PLACEMENT_Y[0] + o.radius, PLACEMENT_Y[1] - o.radius)
            if _free(x, y, o.radius, placed + [keep]):
                placed.append(replace(o, x=float(x), y=float(y)))
                break
    return placed


def perception_fits(labels: dict[str, dict[str, float]]) -> bool:
    """Whether perceived labels (truth id → anchor labels, the anchor matched to each object) make
    the showcase: every object anchored; the mug's anchor ``pot`` first and ``mug`` second with
    p(mug) in :data:`MUG_PRIOR`; the ball's and the can's anchors right by top-1; no other anchor
    lists mug, ball or can."""
    if set(labels) != {f"sim-{k}" for k in range(1, 7)}:
        return False
    mug = list(labels["sim-3"].items())
    if len(mug) < 2 or [mug[0][0], mug[1][0]] != ["pot", "mug"] or not MUG_PRIOR[0] <= mug[1][1] <= MUG_PRIOR[1]:
        return False
    if next(iter(labels["sim-2"])) != "ball" or next(iter(labels["sim-1"])) != "can":
        return False
    others = [v for k, v in labels.items() if k not in ("sim-1", "sim-2", "sim-3")]
    return not any(c in v for v in others for c in ("mug", "ball", "can"))


def perceived_labels(seed: int, yaw: float, perceiver=None, frames: int = 3) -> dict[str, dict[str, float]]:
    """Render the table (no arm), perceive and anchor ``frames`` frames: truth id → anchor labels.
    (The search's scoring only; the loop never sees the truth ids.)"""
    from ..anchoring.system import AnchoringSystem
    from ..perception.pipeline import Perceiver, truth_of
    from ..perception.sim import Lighting, World

    perceiver = perceiver or Perceiver()
    system = AnchoringSystem(perceiver.model.categories)
    with World(perceiver.camera, noise_seed=seed) as world:
        for o in showcase_objects(seed, yaw):
            world.add(o)
        world.settle()  # as the loop's table: objects at rest under physics
        for k in range(frames):
            frame = world.render(Lighting())
            obs = perceiver.perceive(frame.rgb, frame.depth, t=0.2 * k, seed=k)
            result = system.step(obs, 0.2 * k)
    out: dict[str, dict[str, float]] = {}
    for o, aid in zip(obs, result.assignment):
        i = truth_of(o.mask, frame.truth)
        if i is not None and aid in system.anchors:
            out[frame.objects[i].id] = system.anchors[aid].labels()
    return out


def search(seeds: range = range(0, 50), yaws: tuple[float, ...] = YAWS) -> tuple[int, float, dict] | None:
    """The first ``(seed, yaw)`` (seed-major) whose perception fits, with its labels."""
    from ..perception.pipeline import Perceiver

    perceiver = Perceiver()
    for seed in seeds:
        for yaw in yaws:
            labels = perceived_labels(seed, yaw, perceiver)
            if perception_fits(labels):
                return seed, yaw, labels
    return None


@dataclass(frozen=True)
class Check:
    """The showcase's physics check on the simulator's final state: the ball rests 3–20 cm in front of the
    mug, within 5 cm of its line, on the table."""
    passed: bool
    dx: float | None  # mug x − ball x (metres); 0.03 … 0.20 passes
    dy: float | None  # |ball y − mug y|; ≤ 0.05 passes
    on_table: bool
    ball: tuple[float, float, float] | None
    mug: tuple[float, float, float] | None

    def to_json(self) -> dict:
        """The check as in ``demo --json``: passed, the ball's offsets from the mug, whether it rests on the
        table, the mug's posterior."""
        r = lambda v: None if v is None else round(float(v), 4)  # noqa: E731
        return {"passed": self.passed, "dx_m": r(self.dx), "dy_m": r(self.dy), "on_table": self.on_table,
                "ball": None if self.ball is None else [r(v) for v in self.ball],
                "mug": None if self.mug is None else [r(v) for v in self.mug],
                "rule": "mug.x - ball.x in [0.03, 0.20] m, |ball.y - mug.y| <= 0.05 m, ball resting on the table"}


def check(truth) -> Check:
    """The physics check on the simulator's final state (``World.truth()``, bounding-box centres)."""
    by_cat = {t.category: t for t in truth}
    ball, mug = by_cat.get("ball"), by_cat.get("mug")
    if ball is None or mug is None:
        return Check(False, None, None, False, None, None)
    bx, by, bz = ball.position
    mx, my, mz = mug.position
    dx, dy = mx - bx, abs(by - my)
    # resting on the table: the ball's centre at about its radius (≤ 6 cm) and inside the table's top
    on_table = 0.0 < bz < 0.06 and -0.05 <= bx <= 0.85 and abs(by) <= 0.5
    passed = 0.03 <= dx <= 0.20 and dy <= 0.05 and on_table
    return Check(bool(passed), dx, dy, bool(on_table), tuple(ball.position), tuple(mug.position))


if __name__ == "__main__":  # re-run the search that fixed SHOWCASE_SEED / SHOWCASE_YAW
    import torch

    torch.set_num_threads(1)
    found = search()
    if found is None:
        print("no table found")
    else:
        seed, yaw, labels = found
        print(f"SHOWCASE_SEED = {seed}; SHOWCASE_YAW = {yaw!r} (YAWS[{YAWS.index(yaw)}])")
        for k, v in sorted(labels.items()):
            print(f"  {k}: {v}")
