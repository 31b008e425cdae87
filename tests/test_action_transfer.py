"""A rim- or neck-held object hangs from the finger pads and pivots about them: its transfer keeps
the hand's lean (only the yaw turns), going round the hanging base where a straight line passes
under it."""

from __future__ import annotations

import math

import numpy as np

from reground_ppl.action import Robot
from reground_ppl.action.bench import run_trials
from reground_ppl.perception.sim import World


def test_the_level_transfer_keeps_the_hand_pointing_down_round_the_base():
    # trial 238's transfer (the hand turned a half turn): from beside the hanging base (x 0.45) to
    # the far side of it; the joint move leaned the hand 0.87 rad on the way, a straight line
    # passes a singularity under the base
    a, b = np.array([0.506, 0.087, 0.152]), np.array([0.223, -0.17, 0.133])
    with World() as w:
        robot = Robot(w)
        q0 = robot._ik(a, -math.pi / 2, np.array(robot.config.comfort))
        level = robot._level_line(q0, a, b, -math.pi / 2, -math.pi / 2 + math.pi, 0.0, [])
        robot.close()
        assert level is not None
        path, length = level
        assert length >= float(np.linalg.norm(b - a))
        assert np.linalg.norm(robot.kin.fk(path[-1]).translation - b) < 0.002
        for q in path:
            z = robot.kin.fk(q).rotation[:, 2]
            assert math.acos(min(1.0, abs(float(z[2])))) < 0.02  # pointing straight down all the way
        assert max(float(np.max(np.abs(q2 - q1))) for q1, q2 in zip(path[:-1], path[1:])) <= 0.35


def test_a_rim_held_bowl_carried_past_the_base_is_put_down_where_commanded():
    # trial 256: a 18 cm bowl held at its front rim; the joint move of the transfer leaned the
    # hand, the bowl swung round the pads 6 cm sideways, stayed so and was set down 8.6 cm off
    rec = run_trials(257, seed=0, only={256})["records"][0]
    assert rec["reason"] is None and rec["grasp"] == "rim", rec
    assert rec["tilt"] <= 0.1 and rec["error_m"] <= 0.03, rec
