"""A mug's rim grasp from its rim circle, and a pick whose way to the pre-grasp keeps clear of the
object itself: the circle fitted to the rim's points finds the body's centre and the handle's
direction past the handle's points (a geometric property); on loop tables whose mugs the
rectangle's grasp missed (a finger on the handle, the hand on a neighbour) the rim grasp holds the
mug and leaves the neighbour standing; table 199's pot is no longer swept by the hand on the way
to its pre-grasp. Real physics, no mocks."""

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action import ArmConfig, Robot
from reground_ppl.action.grasp import plan_grasp, rim_circle
from reground_ppl.anchoring.scene import Anchor
from reground_ppl.loop.loop import arm_config
from reground_ppl.loop.tasks import bench_table
from reground_ppl.perception.sim import CATALOGUE, World


@given(st.floats(0.028, 0.055), st.floats(-math.pi, math.pi), st.floats(0.1, 0.6), st.floats(-0.2, 0.2),
       st.integers(0, 10**6))
@settings(max_examples=60, deadline=None)
def test_rim_circle_finds_the_body_past_the_handle(r, handle, x, y, seed):
    # a mug's percept: its rim ring (the top 8 mm, seen as a ring 4 mm wide), its front wall,
    # and a handle as high as the rim sticking out 2.5 cm in direction ``handle``
    rng = np.random.default_rng(seed)
    h = 0.1
    a = rng.uniform(0, 2 * math.pi, 300)
    rr = r - rng.uniform(0, 0.004, 300)
    ring = np.c_[x + rr * np.cos(a), y + rr * np.sin(a), h - rng.uniform(0, 0.007, 300)]
    b = rng.uniform(0.5 * math.pi, 1.5 * math.pi, 300)
    wall = np.c_[x + r * np.cos(b), y + r * np.sin(b), rng.uniform(0, h, 300)]
    s, t = rng.uniform(r + 0.003, r + 0.025, 80), rng.uniform(-0.006, 0.006, 80)
    hnd = np.c_[x + s * math.cos(handle) - t * math.sin(handle), y + s * math.sin(handle) + t * math.cos(handle),
                rng.uniform(0.3 * h, h, 80)]
    fit = rim_circle(np.vstack([ring, wall, hnd]))
    assert fit is not None
    (cx, cy, outer), direction = fit
    assert math.hypot(cx - x, cy - y) < 0.003
    assert abs(outer - r) < 0.006
    assert direction is not None and abs((direction - handle + math.pi) % (2 * math.pi) - math.pi) < math.radians(10)


def _anchor(obj, world):
    x, y = world.pose4(obj.id)[:2]
    return Anchor(f"{obj.category}-{obj.id}", (x, y, 0.5 * obj.height), {obj.category: 1.0},
                  shape=CATALOGUE[obj.category].shape)


def _pick(table: int, target: str, others: tuple[str, ...]):
    objs = {o.id: o for o in bench_table(table)}
    with World() as w:
        for i in (target,) + others:
            w.add(objs[i])
        w.settle()
        before = {i: np.array(w.pose4(i)[:3]) for i in others}
        robot = Robot(w, replace(ArmConfig(), park=arm_config().park), seed=table)
        res = robot.pick(_anchor(objs[target], w), [_anchor(objs[i], w) for i in others])
        holding, lifted = robot.holding, w.pose4(target)[2]
        moved = [float(np.linalg.norm(np.array(w.pose4(i)[:3]) - before[i])) for i in others]
        robot.close()
    return res, holding, lifted, moved


def test_mug_held_at_its_rim_beside_a_can():
    # loop table 172: the small mug's handle points to −y, a 14 cm can stands 12 cm in front of it;
    # the front-rim grasp on the rectangle's centre line (2 cm off the body's, pulled by the
    # handle) put the hand, 20 cm long across the wall, on the can: the fingers closed on nothing
    res, holding, lifted, moved = _pick(172, "sim-1", ("sim-7",))
    assert res.executed and holding and res.detail["grasp"]["kind"] == "rim", res.to_json()
    assert lifted > 0.05 and max(moved) <= 0.005, (lifted, moved)
    # not at the front (−x) of the rim: the hand turned round the rim away from the can
    (gx, gy), (cx, cy) = res.detail["grasp"]["position"][:2], res.detail["footprint"]["rim"][:2]
    assert abs(math.atan2(gy - cy, gx - cx)) < math.radians(170)


def test_rim_grasp_of_a_mug_whose_handle_is_its_right_most_point():
    # loop table 246: a big mug, handle to −y: the handle's tip, the percept's lowest y, was taken
    # for the right-most wall and the fingers closed on air beside it
    res, holding, lifted, _ = _pick(246, "sim-5", ())
    assert res.executed and holding and res.detail["grasp"]["kind"] == "rim", res.to_json()
    assert lifted > 0.05
    fp = res.detail["footprint"]
    assert fp["handle"] is not None and abs(fp["handle"] + 1.25) < 0.2  # −72° (truth: −71.9°)


def test_plan_grasp_keeps_a_mug_without_a_rim_circle_on_the_rectangle():
    from reground_ppl.action.grasp import Footprint

    fp = Footprint(0.3, 0.0, 0.0, 0.09, 0.09, 0.08, front=0.26, front_width=0.08, round_=True)
    g = plan_grasp(fp, "mug")
    assert g.kind == "rim" and math.isclose(g.position[0], 0.2625)


def test_the_way_to_the_pre_grasp_keeps_clear_of_the_object_itself():
    # loop table 199: from the park, the joint move to a big pot's pre-grasp (10 cm above its rim
    # grasp) swept the hand through the pot, 13 cm tall, below its top: it tipped, the fingers
    # closed on nothing (the pot was no obstacle of the collision check, only its neighbours)
    res, holding, lifted, _ = _pick(199, "sim-4", ())
    assert res.executed and holding and res.detail["grasp"]["kind"] == "rim", res.to_json()
    assert lifted > 0.05


def test_a_big_mug_whose_anchor_is_far_from_its_points_centre_is_picked():
    # dialogue table 44: a big mug's anchor 1.9 cm behind the mug (as fused perception put it) and
    # the look's points centred 4 cm in front of it (its near wall and handle): 6.2 cm apart, over
    # the 6 cm that matches an anchor to its percept, so every try "missed"; the anchor lies among
    # the mug's points, which alone pass within 2 cm of it
    from reground_ppl.loop.dialogue_bench import pair_objects

    objs = {o.id: o for o in pair_objects(44)}
    mug = objs["sim-1"]
    assert mug.category == "mug"
    with World() as w:
        for o in objs.values():
            w.add(o)
        w.settle()
        robot = Robot(w, replace(ArmConfig(), park=arm_config().park), seed=44)
        x, y = w.pose4(mug.id)[:2]
        anchor = Anchor("mug-1", (x + 0.019, y, 0.5 * mug.height), {"mug": 1.0}, shape=CATALOGUE["mug"].shape)
        assert robot._match([anchor], robot.look())[0] is None  # by the points' centre: no percept
        others = [_anchor(o, w) for i, o in objs.items() if i != mug.id]
        res = robot.pick(anchor, others)
        holding, lifted = robot.holding, w.pose4(mug.id)[2]
        robot.close()
    assert res.executed and holding and lifted > 0.05, res.to_json()
