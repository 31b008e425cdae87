"""Putting things down and picking up past neighbours: a rim-held bowl arrives level where it was
sent, the free-spot search spaces the held object by the disc it takes (not its generous bounding
disc), a pick whose joint move would sweep tall neighbours comes from above (no finger touching a
released object: ``tests/test_action.py``'s pick-and-places). Real physics, no mocks."""

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action import ArmConfig, Robot
from reground_ppl.action.bench import run_trials
from reground_ppl.action.grasp import Footprint
from reground_ppl.anchoring.scene import Anchor
from reground_ppl.loop.loop import arm_config
from reground_ppl.perception.sim import CATALOGUE, World, make_object


@given(st.floats(0.01, 0.3), st.floats(0.0, 1.0), st.booleans())
@settings(max_examples=200, deadline=None)
def test_extent_lies_between_the_inscribed_and_the_bounding_disc(long, share, round_):
    short = long if round_ else long * share
    fp = Footprint(0.3, 0.0, 0.0, long, max(short, 1e-3), 0.05, round_=round_)
    assert 0.5 * fp.short < fp.extent <= fp.radius + 0.005
    if round_:  # a round footprint: its radius and 5 mm
        assert math.isclose(fp.extent, 0.5 * fp.long + 0.005)


def test_rim_held_bowl_is_put_down_level_where_commanded():
    # trial 220: a 19 cm bowl held at its front rim; it hung 0.65 rad tilted, swung to 1.7 rad in
    # the transfer and came to rest 8.4 cm off the commanded spot (4 cm of it the free-spot search
    # moving the spot by the bowl's bounding disc)
    rec = run_trials(221, seed=0, only={220})["records"][0]
    assert rec["reason"] is None and rec["grasp"] == "rim", rec
    assert rec["tilt"] <= 0.1, rec  # upright, not on its side or upside down
    assert rec["error_m"] <= 0.03 and rec["spot_error_m"] <= 0.025, rec


def _anchor(obj):
    return Anchor(f"{obj.category}-{obj.id}", (obj.x, obj.y, 0.5 * obj.height), {obj.category: 1.0},
                  shape=CATALOGUE[obj.category].shape)


def test_a_pick_whose_joint_move_would_sweep_tall_neighbours_comes_from_above():
    # loop table 293: from the loop's park a joint move to the ball's pre-grasp passed the hand
    # through two tall neighbours, and the pick was given up as "blocked"
    rng = np.random.default_rng(0)
    ball = replace(make_object("sim-1", "ball", rng, size="small"), x=0.10, y=0.012)
    tall = [replace(make_object("sim-2", "bottle", rng), x=0.338, y=-0.069),
            replace(make_object("sim-3", "bottle", rng), x=0.154, y=-0.179)]
    with World() as w:
        for o in [ball] + tall:
            w.add(o)
        w.settle()
        before = {o.id: np.array(w.pose4(o.id)[:3]) for o in tall}
        robot = Robot(w, replace(ArmConfig(), park=arm_config().park))
        res = robot.pick(_anchor(ball), [_anchor(o) for o in tall])
        moved = [float(np.linalg.norm(np.array(w.pose4(o.id)[:3]) - before[o.id])) for o in tall]
        holding = robot.holding
        robot.close()
    assert res.executed and holding and res.detail["approach"] == "from above", res.to_json()
    assert max(moved) <= 0.005



def test_a_ball_wider_than_the_open_hand_is_not_wedged_between_the_fingers():
    """Soak table 0: an 8.7 cm ball seen in part (7.3 cm across) gets the tight last-resort grasp
    with the hand open 8 cm. Pressed on down, the fingers wedged it between them, it came up with
    the hand and stayed there with the fingers open. The descent now stops where the open fingers
    are pushed apart and backs up; the ball stays on the table, the fingers touch nothing."""
    from reground_ppl.perception.pipeline import DEFAULT_CAMERA
    from reground_ppl.perception.sim import random_scene

    objs = random_scene(0, 8)
    with World(DEFAULT_CAMERA, noise_seed=0) as w:
        for o in objs:
            w.add(o)
        w.settle()
        robot = Robot(w, arm_config(), seed=0)
        try:
            def anchor(o, aid):
                x, y, z, _ = w.pose4(o.id)
                return Anchor(aid, (x, y, max(z, 0.04)), {o.category: 1.0}, shape=CATALOGUE[o.category].shape)

            (ball,) = [o for o in objs if o.id == "sim-2"]
            assert 2 * ball.geometry.radius > robot.config.opening  # wider than the open hand
            res = robot.pick(anchor(ball, "ball-1"), [anchor(o, f"{o.category}-{k}") for k, o in enumerate(objs)
                                                      if o is not ball])
            pose = w.pose4("sim-2")
            assert not res.executed and res.reason in ("missed", "too wide") and res.detail["stopped_descent"]
            assert res.detail["grasp"]["kind"] == "across"
            assert not robot.holding and not robot._touching() and pose[2] < 0.01
            assert math.hypot(pose[0] - ball.x, pose[1] - ball.y) < 0.02
        finally:
            robot.close()
