"""The place planner's room for the hand, its relation rule against the benchmark's judge, and the
margin of the benchmark's relational picks (issue 10: the ``disturbed`` and borderline failures)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.place import (DIRECTION_BAND, FINGER_PREFERENCE, HAND_BELOW, RELATION_MARGIN, Disc, Hand,
                                       free_spot, free_spots, hand_clear, satisfies)
from reground_ppl.loop.tasks import (PLACE_RELATIONS, REFERENCE_MARGIN, bench_table, make_task, relation_holds_m,
                                     relation_robust)

RELATIONS = sorted(PLACE_RELATIONS)
coord_x = st.floats(0.1, 0.7)
coord_y = st.floats(-0.3, 0.3)
disc = st.builds(Disc, coord_x, coord_y, st.floats(0.02, 0.06), st.floats(0.02, 0.3))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(RELATIONS), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.0, 1.0),
       st.floats(0.0, 2 * math.pi))
def test_a_spot_the_planner_accepts_is_judged_in_relation_despite_a_reference_error(rel, dx, dy, share, angle):
    """place.py's rule with its margin ⊂ the benchmark's judge: a spot ``satisfies`` accepts stays
    in the relation (tasks.relation_holds_m) when the true reference is anywhere within
    RELATION_MARGIN of the perceived one; without the margin the two rules are the same."""
    ref = Disc(0.4, 0.0, 0.04)
    spot = (ref.x + dx, ref.y + dy)
    assert satisfies(spot, rel, ref, spot, margin=0.0) == relation_holds_m(rel, spot, (ref.x, ref.y))
    if satisfies(spot, rel, ref, spot):
        e = share * RELATION_MARGIN * (1 - 1e-9)
        true_ref = (ref.x + e * math.cos(angle), ref.y + e * math.sin(angle))
        assert relation_holds_m(rel, spot, true_ref)


def test_the_judge_and_the_planner_agree_with_the_grid_semantics_away_from_cell_edges():
    """The metric rule is the grid's "direction" kind in metres: where the metric wedge holds with
    two cells to spare the grid relation holds at any placement of the pair on the grid, and where
    the grid holds the metric wedge holds within a cell's diagonal (seeded offsets)."""
    from reground_ppl.frame import DEFAULT_GRID
    from reground_ppl.grounding.semantics import holds
    from reground_ppl.vocabulary import vocabulary

    rng = np.random.default_rng(0)
    size = DEFAULT_GRID.cell_size[0]
    checked = 0
    for _ in range(3000):
        rel = RELATIONS[int(rng.integers(4))]
        r = np.array([rng.uniform(0.15, 0.65), rng.uniform(-0.25, 0.25), 0.03])
        d = np.array([rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), 0.0])
        t = r + d
        if not (0.0 < t[0] < 0.8 and -0.4 < t[1] < 0.4):
            continue
        u = PLACE_RELATIONS[rel]
        cells = tuple(a - b for a, b in zip(DEFAULT_GRID.cell_of(t), DEFAULT_GRID.cell_of(r)))
        grid = holds(vocabulary().preposition(rel), cells)
        along = d[0] * u[0] + d[1] * u[1]
        across = abs(d[0] * u[1] - d[1] * u[0])
        if along >= DIRECTION_BAND[0] + 2 * size and along - across >= 2 * size:
            assert grid
            checked += 1
        if grid:
            assert along - across >= -2 * size * math.sqrt(2) and along > 0
    assert checked > 200


@settings(max_examples=150, deadline=None)
@given(st.tuples(coord_x, coord_y), st.floats(0.02, 0.05), st.lists(disc, max_size=6), st.floats(-math.pi, math.pi),
       st.floats(0.01, 0.06), st.tuples(st.floats(-0.04, 0.04), st.floats(-0.04, 0.04)))
def test_free_spots_with_a_hand_leave_room_for_it(position, radius, others, yaw, tcp_z, offset):
    """Every spot clears the hand's body (at its yaw or a half turn); the spots within
    FINGER_PREFERENCE that clear the open fingers too come first, nearest first; then the others,
    nearest first; each once, and all of them free spots without the hand."""
    hand = Hand(yaw, tcp_z, 0.08, offset)
    spots = list(free_spots(position, radius, others, hand=hand, max_shift=0.08))
    plain = list(free_spots(position, radius, others, max_shift=0.08))
    assert set(spots) <= set(plain) and len(set(spots)) == len(spots)

    def clears(x, y, fingers):
        return any(hand_clear((x - s * offset[0], y - s * offset[1]), yaw + (0 if s > 0 else math.pi), tcp_z, 0.08,
                              others, fingers=fingers) for s in (1, -1))

    assert [s for s in plain if clears(*s, False)] == sorted(spots, key=plain.index)
    dist = [math.hypot(x - position[0], y - position[1]) for x, y in spots]
    preferred = [clears(x, y, True) and d <= FINGER_PREFERENCE + 1e-9 for (x, y), d in zip(spots, dist)]
    k = sum(preferred)
    assert all(preferred[:k]) and not any(preferred[k:])
    for part in (dist[:k], dist[k:]):  # nearest first (up to rounding within a ring)
        assert all(b >= a - 1e-9 for a, b in zip(part, part[1:]))


def test_hand_clear_sees_the_neighbour_along_the_fingers_axis_only_when_it_is_tall():
    """Table 27 of the benchmark: the orange set down 10.4 cm to the right of a 9 cm cup with the
    fingers opening along y — the hand's body (its underside 3.5 cm above the TCP at 4 cm) meets
    the cup's top; turned a quarter turn, or beside an object lower than its underside (with the
    fingers opened 6 cm: at 8 cm they would reach 7.1 cm out, within 1 cm of the cup), it does not."""
    cup = Disc(0.689, 0.213, 0.028, 0.090)
    tcp = (0.6847, 0.1091)
    assert not hand_clear(tcp, 0.0, 0.04, 0.08, [cup])
    assert hand_clear(tcp, math.pi / 2, 0.04, 0.08, [cup])
    low = Disc(cup.x, cup.y, cup.r, 0.04 + HAND_BELOW - 0.005)
    assert hand_clear(tcp, 0.0, 0.04, 0.08, [low])
    assert hand_clear(tcp, 0.0, 0.04, 0.06, [low], fingers=True) and not hand_clear(tcp, 0.0, 0.04, 0.08, [low], fingers=True)
    # the planner moves the spot until the hand clears the cup and the relation still holds
    spot = free_spot(tcp, 0.032, [cup], relation="right of", reference=cup, gap=0.02, hand=Hand(0.0, 0.04))
    assert spot is not None and hand_clear(spot, 0.0, 0.04, 0.08, [cup])
    assert relation_holds_m("right of", spot, (cup.x, cup.y))


@pytest.fixture(scope="module")
def checker_arm():
    from reground_ppl.action import Robot
    from reground_ppl.loop.loop import arm_config
    from reground_ppl.perception.pipeline import Perceiver
    from reground_ppl.perception.sim import World

    world = World(Perceiver().camera, noise_seed=0)
    robot = Robot(world, arm_config(), seed=0)
    yield robot
    robot.close()
    world.close()


def test_the_fingers_are_a_preference_the_body_a_constraint():
    """Table 12 of seed 0: the mug sent 9.9 cm behind the orange (fingers opening along x, toward
    it) with a 15 cm box 19 cm on along the same axis. The nearest spot that also clears the
    fingers lies within FINGER_PREFERENCE; without one there the commanded spot (the body clear)
    is taken, not a spot far away."""
    orange = Disc(0.209, -0.131, 0.035, 0.068)
    box = Disc(0.493, -0.168, 0.06, 0.153)
    hand = Hand(math.pi / 2, 0.053)
    sent = (0.308, -0.13)
    assert hand_clear(sent, hand.yaw, hand.tcp_z, 0.08, [orange, box])
    assert not hand_clear(sent, hand.yaw, hand.tcp_z, 0.08, [orange, box], fingers=True)
    spot = free_spot(sent, 0.036, [orange, box], relation="behind", reference=orange, gap=0.02, hand=hand)
    assert math.hypot(spot[0] - sent[0], spot[1] - sent[1]) <= FINGER_PREFERENCE + 1e-9
    assert hand_clear(spot, hand.yaw, hand.tcp_z, 0.08, [orange, box], fingers=True)
    wall = [orange, box] + [Disc(0.308 + dx, -0.13 + dy, 0.01, 0.2) for dx, dy in
                            ((0.0, 0.075), (0.0, -0.075), (0.075, 0.0), (0.055, 0.055), (0.055, -0.055))]
    pinned = free_spot(sent, 0.036, wall, relation="behind", reference=orange, gap=0.02, hand=hand)
    assert pinned is not None and hand_clear(pinned, hand.yaw, hand.tcp_z, 0.08, wall)


def test_hand_model_contains_the_urdf_hand(checker_arm):
    """Comparison with pybullet: the hand's boxes contain the Panda's collision shapes. For seeded
    cylinders around a top-down TCP, whenever :func:`hand_clear` (gap 0) says clear, pybullet finds
    the hand and fingers (links 8–10, fingers 0.08 m apart) at ≥ −1 mm from the cylinder; and the
    model is not grossly cautious: clear whenever pybullet's distance exceeds 3 cm."""
    from reground_ppl.action.motion import Obstacle
    from reground_ppl.perception.sim import p

    robot = checker_arm
    c, arm = robot.checker.client, robot.checker.arm
    rng = np.random.default_rng(1)
    tcp = np.array([0.40, 0.0, 0.20])
    agree = 0
    for yaw in (0.0, 0.7, math.pi / 2):
        q = robot._ik(tcp.tolist(), yaw, np.array(robot.config.comfort), 0.0, 0.0)
        for j, v in enumerate(q):
            p.resetJointState(arm, j, float(v), physicsClientId=c)
        for j in (9, 10):
            p.resetJointState(arm, j, 0.04, physicsClientId=c)
        tcp_real = np.array(p.getLinkState(arm, 11, physicsClientId=c)[0])
        for _ in range(40):
            r, h = rng.uniform(0.02, 0.06), rng.uniform(0.05, 0.35)
            x, y = tcp_real[0] + rng.uniform(-0.2, 0.2), tcp_real[1] + rng.uniform(-0.2, 0.2)
            robot.checker.set_obstacles([Obstacle(float(x), float(y), float(r), float(h))])
            pts = [pt for pt in p.getClosestPoints(arm, robot.checker.obstacles[0], 0.2, physicsClientId=c)
                   if pt[3] in (8, 9, 10)]
            dist = min((pt[8] for pt in pts), default=0.2)
            clear = hand_clear(tcp_real[:2], yaw, float(tcp_real[2]), 0.08, [Disc(x, y, r, h)], gap=0.0, fingers=True)
            if clear:
                assert dist >= -0.001, (yaw, x, y, r, h, dist)
            if dist > 0.03:
                assert clear, (yaw, x, y, r, h, dist)
            agree += 1
    robot.checker.set_obstacles([])
    assert agree == 120


def test_relational_picks_are_unambiguous_by_the_margin():
    """Every generated relational pick: its relation holds for the target under any shift of the
    two centres by ±1.5 cm, and clearly fails for every other object of the target's category."""
    found = 0
    for seed in range(400):
        objects = bench_table(seed)
        task = make_task(seed, objects)
        if task is None or task.kind != "relational_pick":
            continue
        found += 1
        by_id = {o.id: o for o in objects}
        target, ref = by_id[task.target], by_id[task.pick_reference]
        rel = next(r for r in ("in front of", "behind", "left of", "right of", "next to") if f" {r} " in task.instructions[0])
        assert relation_robust(rel, target, ref, REFERENCE_MARGIN) is True
        for o in objects:
            if o.category == target.category and o.id != target.id:
                assert relation_robust(rel, o, ref, REFERENCE_MARGIN) is False
    assert found >= 40


def test_the_borderline_tasks_of_the_last_run_are_no_longer_made():
    """Tables 225 ("the ball in front of the cup": the ball 11 cm in front of and 17 cm to the right
    of the cup) and 255 ("the mug next to the cup": 12.8 cm apart on the 10 cm "next to" edge) were
    relational picks on cell boundaries; the margin rejects both pairs."""
    objects = {o.id: o for o in bench_table(225)}
    assert relation_robust("in front of", objects["sim-4"], objects["sim-1"]) is not True
    objects = {o.id: o for o in bench_table(255)}
    assert relation_robust("next to", objects["sim-1"], objects["sim-6"]) is not True
