"""The hand's lean under the hanging base, grasp depth, and the fold to the park (real physics)."""

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action import ArmConfig, Robot, top_down
from reground_ppl.action.arm import ArmKinematics
from reground_ppl.action.grasp import PALM_DEPTH, Footprint, plan_grasp
from reground_ppl.action.robot import COMFORT_HANGING
from reground_ppl.anchoring.scene import Anchor
from reground_ppl.perception.sim import CATALOGUE, World, make_object

angle = st.floats(-math.pi, math.pi)
small = st.floats(-0.3, 0.3)


@settings(max_examples=100, deadline=None)
@given(angle, small, small)
def test_a_lean_keeps_the_fingertips_level_and_a_roll_keeps_the_fingers_upright_across(yaw, tilt, roll):
    R = top_down((0.3, 0.1, 0.05), yaw, tilt).rotation
    # the lean turns about the closing direction (the frame's y): it stays horizontal, along yaw − π/2
    assert abs(R[2, 1]) < 1e-12
    assert abs(R[0, 1] - math.cos(yaw - math.pi / 2)) < 1e-9 and abs(R[1, 1] - math.sin(yaw - math.pi / 2)) < 1e-9
    assert abs(math.acos(np.clip(-R[2, 2], -1, 1)) - abs(tilt)) < 1e-9
    # a roll turns about the frame's x: the closing direction rises by the roll, x stays level
    Q = top_down((0.3, 0.1, 0.05), yaw, 0.0, roll).rotation
    assert abs(Q[2, 0]) < 1e-12 and abs(abs(Q[2, 1]) - math.sin(abs(roll))) < 1e-9


def _kin():
    c = ArmConfig()
    return ArmKinematics(c.base_position, c.base_yaw, c.inverted, np.array(COMFORT_HANGING))


def test_the_disc_under_the_base_is_reached_leaning_not_straight_down():
    k = _kin()
    for x, y in ((0.45, 0.0), (0.42, 0.03), (0.48, -0.04)):
        straight = [k.ik(top_down((x, y, 0.015), a), restarts=6).reachable for a in np.arange(4) * math.pi / 4]
        leaning = [k.ik(top_down((x, y, 0.015), a, t), restarts=6).reachable
                   for t in (0.1, -0.1) for a in np.arange(4) * math.pi / 4]
        assert not any(straight) and any(leaning), (x, y)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.02, 0.25), st.floats(0.02, 0.06))
def test_a_body_grasp_is_never_deeper_than_the_palm_allows(height, width):
    fp = Footprint(0.3, 0.0, 0.0, width, width, height)
    g = plan_grasp(fp, "can")
    assert g.kind == "body"
    assert height - g.position[2] <= PALM_DEPTH + 1e-12 and g.position[2] >= 0.015 - 1e-12


def _anchor(obj, aid=None):
    return Anchor(aid or f"{obj.category}-1", (obj.x, obj.y, 0.5 * obj.height), {obj.category: 1.0},
                  shape=CATALOGUE[obj.category].shape)


def test_pick_and_place_under_the_base_leans_the_hand():
    rng = np.random.default_rng(4)
    can = replace(make_object("sim-1", "can", rng, size="small"), x=0.45, y=0.0)
    with World() as w:
        w.add(can)
        w.settle()
        robot = Robot(w, seed=4)
        picked = robot.pick(_anchor(can))
        assert picked.executed and robot.holding, picked.to_json()
        assert abs(picked.detail["tilt"]) > 0  # straight down is out of reach there
        placed = robot.place((0.25, 0.2, 0.0))
        assert placed.executed, placed.to_json()
        x, y, z, _ = w.pose4("sim-1")
        tilt = w.tilt("sim-1")
        robot.close()
    assert math.hypot(x - 0.25, y - 0.2) <= 0.03 and abs(z) <= 0.005 and tilt <= 0.1


def test_the_fold_to_the_park_leaves_the_table_behind_the_base_alone():
    # a pot picked at the front, tall objects behind the base: folding the stretched arm swept them
    rng = np.random.default_rng(18)
    pot = replace(make_object("sim-1", "pot", rng, size="big"), x=0.12, y=0.03)
    can = replace(make_object("sim-2", "can", rng, size="big"), x=0.64, y=0.13)
    jar = replace(make_object("sim-3", "pot", rng, size="big"), x=0.54, y=-0.02)
    with World() as w:
        for o in (pot, can, jar):
            w.add(o)
        w.settle()
        before = {i: np.array(w.pose4(i)[:3]) for i in ("sim-2", "sim-3")}
        robot = Robot(w, seed=18)
        picked = robot.pick(_anchor(pot), [_anchor(can, "can-1"), _anchor(jar, "pot-2")])
        assert picked.executed, picked.to_json()
        parked = robot.park()
        assert parked.detail["checked_clear"] and robot.holding
        after = {i: np.array(w.pose4(i)[:3]) for i in ("sim-2", "sim-3")}
        robot.close()
    for i in before:
        assert np.linalg.norm(after[i] - before[i]) <= 0.005, i


def test_parked_with_an_object_the_hand_points_down_out_of_the_cameras_view():
    from reground_ppl.perception.sim import p

    rng = np.random.default_rng(18)
    pot = replace(make_object("sim-1", "pot", rng, size="big"), x=0.12, y=0.03)
    with World() as w:
        w.add(pot)
        w.settle()
        robot = Robot(w, seed=18)
        assert robot.pick(_anchor(pot)).executed
        robot.park()
        # hanging about as it was grasped: the joint move to the carry posture turns the hand up to
        # 2 rad off pointing down on the way and a rim-held pot pivots in the fingers (0.18 rad on an
        # AMD EPYC, < 0.1 on the machine before: contacts amplify floating-point differences)
        assert robot.holding and w.tilt("sim-1") < 0.25
        cam = w.camera
        _, _, _, _, seg = p.getCameraImage(cam.width, cam.height, cam.view_matrix(), cam.projection_matrix(),
                                           renderer=p.ER_TINY_RENDERER, physicsClientId=w.client)
        bodies = set(np.unique(np.asarray(seg).reshape(-1) & ((1 << 24) - 1)).tolist())
        assert robot.arm.body not in bodies and w.body("sim-1") not in bodies
        placed = robot.place((0.4, -0.2, 0.0))
        assert placed.executed, placed.to_json()
        x, y, z, _ = w.pose4("sim-1")
        robot.close()
    assert math.hypot(x - 0.4, y + 0.2) <= 0.03 and abs(z) <= 0.005
