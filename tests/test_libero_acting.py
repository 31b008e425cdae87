"""LIBERO's arm carrying a held object to its place: the object's offset from the hand turns with
the hand's own yaw, so a rim-held bowl lands where the place aims it."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-0.05, 0.05), st.floats(-4.0, 4.0), st.floats(-4.0, 4.0))
def test_a_held_offset_turns_with_the_hand(x, y, z, a, b):
    from reground_ppl.action.libero import held_offset

    o = np.array([x, y, z])
    turned = held_offset(o, a)
    assert np.linalg.norm(turned[:2]) == pytest.approx(np.hypot(x, y), abs=1e-12) and turned[2] == z
    assert held_offset(turned, b) == pytest.approx(held_offset(o, a + b), abs=1e-12)
    # a half turn of the hand puts the held object on its other side
    assert held_offset(o, math.pi)[:2] == pytest.approx(-o[:2], abs=1e-12)


@pytest.fixture
def arm():
    from reground_ppl.action.libero import LiberoArm
    from reground_ppl.loop.libero import _world

    world = _world("libero_spatial", 8)
    world.reset(0)
    return LiberoArm(world)


@pytest.mark.parametrize("target", [(0.18, -0.19), (0.18, 0.19), (0.30, 0.0), (0.12, -0.25)])
def test_the_place_aims_the_held_objects_centre_with_the_hands_own_yaw(arm, target):
    """A bowl held by its rim hangs 4.2 cm to one side of the hand. Whatever yaw the place picks
    (a quarter turn where the wrist needs it), the offset it aims with is the grasp's turned by
    the hand's own turn from the yaw it had when the grasp closed — never a half turn off (which
    puts the bowl 8 cm from the spot; libero_spatial task 2 lost 5 of 10 init states so)."""
    from reground_ppl.action.libero import GraspPlan, held_offset

    plan = GraspPlan("rim", (0.33, -0.04, 0.03), -0.5 * math.pi, (0.0, 0.042, -0.005), 0.05, 0.03)
    arm._grasp, arm._grasp_theta = plan, arm.hand_yaw()
    theta, off, _ = arm._place_pose(plan, np.array([*target, 0.01]), 0.06)
    turn = theta - arm._grasp_theta
    assert min(abs(turn), abs(abs(turn) - 0.5 * math.pi)) < 1e-9  # the grasp's yaw or a quarter turn
    assert off == pytest.approx(held_offset(plan.offset, turn), abs=1e-9)
    hand = np.array(target) - off[:2]
    assert arm._wrist_margin((*hand, 0.06), theta) > 0.2


@pytest.mark.slow
def test_the_bowl_from_the_table_centre_lands_on_the_plate():
    """libero_spatial task 2, init state 1, judged by the environment: the bowl is held by its far
    rim and turned a quarter turn on the way; it lands on the plate (it landed 7.8 cm off, tipped
    on the plate's rim, when the offset was turned by the fingers' yaw instead of the hand's). The
    arm, parked, sees it at its spot, its fingers empty."""
    from reground_ppl.loop.libero import episode

    row = episode("libero_spatial", 2, 1, "oracle")
    assert row["success"] and row["stage"] is None, row
    assert row["actions"][-1]["sensed"] == {"fingers_empty": True, "seen_at_spot": True}, row


def test_a_stopped_descent_counts_as_there_below_its_target_not_above_or_aside():
    """libero_spatial task 3, init 7: the hand, reaching far for the bowl on the cookie box, stopped
    9 mm below its grasp point and 13 mm short across (the controller's lag): there. Stopped by
    contact 2 cm above it, or 2 cm aside: not."""
    from reground_ppl.action.libero import stopped_near

    grasp = (0.168, -0.002, 0.048)
    assert stopped_near(grasp, (0.155, -0.002, 0.039), 0.015)
    assert stopped_near(grasp, (0.168, -0.002, 0.060), 0.015)
    assert not stopped_near(grasp, (0.168, -0.002, 0.068), 0.015)
    assert not stopped_near(grasp, (0.148, -0.002, 0.048), 0.015)


@pytest.mark.slow
def test_a_grasp_yaw_recorded_across_pi_places_within_reach():
    """libero_spatial task 2, init state 9: the yaw recorded when the grasp closed (−3.1414) and
    the hand's at the place (+3.1408) lie on the two sides of ±π — one direction. Taken as
    different, every quarter turn looked out of the wrist's range and the half turn put the hand
    0.79 m out, unreachable; taken as one, the bowl lands on the plate."""
    from reground_ppl.loop.libero import episode

    row = episode("libero_spatial", 2, 9, "full")
    assert row["success"] and row["stage"] is None, row


def _box(lo, hi, top, n=400, seed=0):
    """Points of a box's top face ``(N, 3)``: ``x, y`` uniform in ``lo``–``hi``, at height ``top``."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(lo, hi, (n, 2))
    return np.column_stack([xy, np.full(n, top)])


def test_a_flat_box_with_a_can_beside_its_narrow_side_is_grasped_off_its_middle():
    """libero_object task 1: the cream cheese (8.3 × 4.3 cm, 2 cm high) with the tomato sauce can
    (7.6 cm high) 10 cm beyond its narrow side. Across the narrow side at the middle the hand's
    body (20 cm along the fingers' axis) comes down on the can; the long side does not fit the open
    fingers. The grasp moves along the long side, away from the can, the pads still on the box,
    and the held offset records the shift; with nothing beside the box it stays in the middle."""
    from reground_ppl.action.libero import PAD_HALF, grasp_clearance, plan_grasp
    from reground_ppl.anchoring.scene import Anchor

    box = _box((0.223, 0.081), (0.306, 0.124), 0.018)
    can = _box((0.175, 0.165), (0.245, 0.235), 0.076, seed=1)
    anchor = Anchor("cream_cheese-1", (0.2645, 0.1025, 0.009), {"cream_cheese": 1.0})
    plan = plan_grasp(anchor, box, can)
    assert plan.kind == "top" and grasp_clearance(can, plan) == 0.0
    assert abs(math.sin(plan.yaw)) > 0.99  # the fingers close across the narrow side (along y)
    assert plan.point[0] > 0.2645 + 0.005  # moved along the long side, away from the can
    assert 0.223 < plan.point[0] - PAD_HALF and plan.point[0] + PAD_HALF < 0.306  # the pads on the box
    centre = np.asarray(anchor.position[:2])
    assert np.asarray(plan.point[:2]) + np.asarray(plan.offset[:2]) == pytest.approx(centre, abs=1e-9)
    alone = plan_grasp(anchor, box, can[:0])
    assert alone.point[:2] == pytest.approx(tuple(centre), abs=1e-9) and alone.offset[:2] == (0.0, 0.0)


def test_a_flat_box_whose_shifted_grasps_all_meet_the_can_is_grasped_at_a_slant():
    """libero_object task 1 init 1: the cream cheese seen 7.4 cm long (too long for the open
    fingers), the tomato sauce can beside it. Every grasp across the narrow side, at the middle or
    shifted 1–2 cm along the long side, brings the hand's body down on the can; across it at a
    slant (the slanted chord still between the open fingers) the body turns away and clears it."""
    from reground_ppl.action.libero import FINGER_OPEN, grasp_clearance, plan_grasp
    from reground_ppl.anchoring.scene import Anchor

    box = _box((0.213, 0.0815), (0.287, 0.1245), 0.018)
    can = _box((0.176, 0.165), (0.242, 0.235), 0.083, seed=1)
    anchor = Anchor("cream_cheese-1", (0.25, 0.103, 0.009), {"cream_cheese": 1.0})
    plan = plan_grasp(anchor, box, can)
    assert plan.kind == "top" and grasp_clearance(can, plan) == 0.0
    across = abs(math.sin(plan.yaw))  # cos of the slant off the narrow side (along y)
    assert 0.5 < across < 0.99  # slanted, not square
    assert 0.043 / across < 2 * FINGER_OPEN - 0.01  # the slanted chord fits between the open fingers
    assert plan.point[:2] == pytest.approx((0.25, 0.103), abs=1e-9)
    # square across the narrow side, at the middle or shifted along it, the body meets the can
    from dataclasses import replace

    for dx in (0.0, 0.01, 0.02, -0.01, -0.02):
        square = replace(plan, yaw=-0.5 * math.pi, point=(0.25 + dx, 0.103, plan.point[2]))
        assert grasp_clearance(can, square) > 0.0


def test_a_bowl_leaning_on_a_narrower_support_is_aimed_by_its_foot():
    """libero_spatial task 5: the bowl on the ramekin (8.9 cm across) lies 51° over, its centre
    8.3 cm from the ramekin's; let go above the plate it settled onto its foot, 5.9 cm from where
    its centre was aimed, and the goal (within 3 cm of the plate's centre) did not hold. Its foot
    lies against the ramekin's wall on the bowl's side; the grasp's offset points there. A bowl
    centred on a ramekin, or on a wider support (the plate, the cookie box's top under a bowl
    centred on it), stands on it: no rest point."""
    from reground_ppl.action.libero import LEAN_GAP, leaning_rest, plan_grasp
    from reground_ppl.anchoring.scene import Anchor

    ramekin, bowl = (0.447, -0.202), (0.530, -0.224)
    foot = leaning_rest(bowl, 0.108, ramekin, 0.089)
    u = (np.subtract(bowl, ramekin)) / np.linalg.norm(np.subtract(bowl, ramekin))
    assert foot == pytest.approx(np.asarray(ramekin) + (0.0445 + LEAN_GAP) * u, abs=1e-12)
    # within a centimetre of its foot in the simulator (its body's origin): (0.502, −0.210)
    assert np.linalg.norm(foot - np.array([0.502, -0.210])) < 0.01
    assert leaning_rest((0.46, -0.21), 0.108, ramekin, 0.089) is None  # centred on it: stands
    assert leaning_rest(bowl, 0.108, ramekin, 0.138) is None  # a support wider than the bowl
    # the plan's offset, turned with the hand, aims the foot
    rim = _box((0.488, -0.265), (0.529, -0.177), 0.096)
    anchor = Anchor("bowl-1", (0.475, -0.221, 0.112), {"bowl": 1.0})
    plan = plan_grasp(anchor, rim, None, bowl, foot)
    assert plan.kind == "rim"
    assert np.add(plan.point[:2], plan.offset[:2]) == pytest.approx(foot, abs=1e-12)
    plain = plan_grasp(anchor, rim, None, bowl)
    assert np.add(plain.point[:2], plain.offset[:2]) == pytest.approx(bowl, abs=1e-12)
