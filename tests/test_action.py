"""The action stage: kinematics against pybullet, IK, real friction pick-and-place, bad requests."""

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from reground_ppl.action import ArmConfig, Robot, top_down
from reground_ppl.action.arm import ArmKinematics
from reground_ppl.action.bench import fk_error
from reground_ppl.action.robot import COMFORT_HANGING
from reground_ppl.anchoring.scene import Anchor
from reground_ppl.errors import ActionError
from reground_ppl.perception.sim import CATALOGUE, World, make_object


def _kin():
    c = ArmConfig()
    return ArmKinematics(c.base_position, c.base_yaw, c.inverted, np.array(COMFORT_HANGING))


def _anchor(obj, aid=None):
    return Anchor(aid or f"{obj.category}-1", (obj.x, obj.y, 0.5 * obj.height), {obj.category: 1.0},
                  shape=CATALOGUE[obj.category].shape)


def test_fk_pinocchio_equals_pybullet_on_200_configurations():
    out = fk_error(200, seed=0)
    assert out["fk_max_error"] <= 1e-6 and out["fk_max_rotation_error"] <= 1e-6


def test_ik_reaches_random_reachable_top_down_targets():
    k = _kin()
    rng = np.random.default_rng(3)
    for _ in range(20):
        # away from the singular line under the base, at grasp and transfer heights
        r, a = rng.uniform(0.18, 0.45), rng.uniform(-math.pi, math.pi)
        pos = (0.45 + r * math.cos(a), r * math.sin(a), rng.uniform(0.02, 0.12))
        target = top_down(pos, rng.uniform(-math.pi / 2, math.pi / 2))
        res = k.ik(target)
        assert res.reachable, pos
        pe, re = k.residual(res.q, target)
        assert pe <= 1e-3 and re <= 0.01
        assert np.all(res.q >= k.lower - 1e-12) and np.all(res.q <= k.upper + 1e-12)


def test_ik_unreachable_is_a_result_not_an_exception():
    k = _kin()
    res = k.ik(top_down((2.5, 0.0, 0.0), 0.0), restarts=2)
    assert not res.reachable and res.position_error > 0.5


def test_objects_rest_on_the_table_after_settling():
    rng = np.random.default_rng(0)
    with World() as w:
        objs = [replace(make_object(f"sim-{k}", c, rng), x=0.15 + 0.15 * k, y=0.1 * (-1) ** k)
                for k, c in enumerate(("mug", "ball", "box", "bowl"))]
        for o in objs:
            w.add(o)
        w.settle()
        before = {o.id: np.array(w.pose4(o.id)[:3]) for o in objs}
        w.step(1.0)
        for o in objs:
            assert np.linalg.norm(np.array(w.pose4(o.id)[:3]) - before[o.id]) <= 0.002
            assert w.truth()[objs.index(o)].position[2] > 0  # read from the physics pose


def test_parked_arm_is_out_of_the_camera_image():
    rng = np.random.default_rng(1)
    obj = replace(make_object("sim-1", "can", rng), x=0.4, y=0.0)
    with World() as bare:
        bare.add(obj)
        a = bare.render(noise=False)
    with World() as w:
        w.add(obj)
        robot = Robot(w)
        b = w.render(noise=False)
        robot.close()
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)


def _pick_and_place(category, start, goal, seed, park=False):
    rng = np.random.default_rng(seed)
    obj = replace(make_object("sim-1", category, rng, size="small"), x=start[0], y=start[1])
    other = replace(make_object("sim-2", "can", rng, size="small"), x=0.55, y=-0.25)
    with World() as w:
        w.add(obj)
        w.add(other)
        w.settle()
        robot = Robot(w, seed=seed)
        picked = robot.pick(_anchor(obj), [_anchor(other)])
        assert picked.executed, picked.to_json()
        assert robot.holding and picked.object_pose[2] > 0.05  # lifted off the table
        if park:  # out of the camera's view with the object in hand, then down from there
            parked = robot.park()
            assert parked.executed and robot.holding and parked.seconds_simulated < 10
        placed = robot.place((goal[0], goal[1], 0.0), [_anchor(other)])
        assert placed.executed, placed.to_json()
        # released and retreated, no finger touches it (a vessel's wall left leaning on the inner
        # finger was carried off by the retreat)
        assert not robot._touching()
        x, y, z, _ = w.pose4("sim-1")
        tilt = w.tilt("sim-1")
        centre_z = w.truth()[0].position[2]  # the bounding box's centre: half the height when resting
        log = np.array(robot.arm.joint_log)
        lower, upper = robot.arm.lower, robot.arm.upper
        robot.close()
    assert math.hypot(x - goal[0], y - goal[1]) <= 0.03
    # on the table and upright (a sphere has no up: it may roll when the fingers open, and its
    # frame's origin, its lowest point when upright, rolls with it)
    if CATALOGUE[category].shape == "spherical":
        assert abs(centre_z - 0.5 * obj.height) <= 0.005
    else:
        assert abs(z) <= 0.005 and tilt <= 0.1
    # joint limits never exceeded along the executed trajectories
    assert np.all(log >= lower - 1e-3) and np.all(log <= upper + 1e-3)
    return picked, placed


def test_pick_and_place_a_ball():
    _pick_and_place("ball", (0.25, 0.2), (0.3, -0.2), seed=0, park=True)


def test_pick_and_place_a_mug():
    _pick_and_place("mug", (0.2, -0.1), (0.62, 0.2), seed=2)


def test_too_wide_object_is_reported_not_attempted():
    rng = np.random.default_rng(0)
    book = replace(make_object("sim-1", "book", rng), x=0.3, y=0.1)
    with World() as w:
        w.add(book)
        w.settle()
        robot = Robot(w)
        q0 = robot.arm.joints()
        res = robot.pick(_anchor(book))
        assert not res.executed and res.reason == "too wide" and res.seconds_simulated == 0
        assert np.allclose(robot.arm.joints(), q0)
        robot.close()


@pytest.mark.parametrize("position", [(float("nan"), 0.1, 0.02), (1.5, 0.0, 0.02), (0.3, 0.1)])
def test_bad_anchor_positions_are_errors(position):
    with World() as w:
        robot = Robot(w)
        with pytest.raises(ActionError):
            robot.pick(Anchor("ball-1", position, {"ball": 1.0}))
        with pytest.raises(ActionError):
            robot.place(position)
        robot.close()


def test_place_with_an_empty_gripper_and_unknown_relation_are_errors():
    with World() as w:
        robot = Robot(w)
        with pytest.raises(ActionError, match="holds nothing"):
            robot.place((0.3, 0.1, 0.0))
        with pytest.raises(ActionError, match="relation"):
            robot.place((0.3, 0.1, 0.0), relation="beneath-ish")
        with pytest.raises(ActionError, match="anchor"):
            robot.pick("ball-1")  # an id is not an anchor
        robot.close()


@pytest.mark.parametrize("argv", [["--trials", "0"], ["--seed", "-3"], ["--trials", "x"]])
def test_bench_cli_bad_input_is_one_error_line(argv):
    r = subprocess.run([sys.executable, "-m", "reground_ppl", "bench", "action", *argv], capture_output=True, text=True)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:")
