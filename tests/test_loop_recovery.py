"""Issue 21: the loop's recoveries (another spot, putting down, retrying a missed grasp) and the
independent task generator. The planners are pure and checked against the place's own relation
rule; the physics tests are tables where the recovery is needed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.place import Disc, satisfies
from reground_ppl.action.recover import MAX_ALTERNATIVES, MAX_PICK_ATTEMPTS, place_alternatives, put_down_points
from reground_ppl.frame import DEFAULT_WORKSPACE as WS

RELS = ("left of", "right of", "behind", "in front of", "next to")


@settings(max_examples=60, deadline=None)
@given(rx=st.floats(0.05, 0.75), ry=st.floats(-0.35, 0.35), rel=st.sampled_from(RELS),
       dx=st.floats(-0.2, 0.2), dy=st.floats(-0.2, 0.2))
def test_alternative_spots_keep_the_relation_inside_the_table(rx, ry, rel, dx, dy):
    ref = Disc(rx, ry, 0.04)
    commanded = (min(max(rx + dx, 0.0), 0.8), min(max(ry + dy, -0.4), 0.4), 0.1)
    plan = place_alternatives(commanded, rel, ref)
    assert len(plan) <= MAX_ALTERNATIVES and len(plan.why) == len(plan)
    dists = [math.hypot(p[0] - commanded[0], p[1] - commanded[1]) for p in plan.points]
    assert dists == sorted(dists)
    for k, p in enumerate(plan.points):
        assert satisfies(p[:2], rel, ref, commanded)  # the place's own rule, with its margin
        assert WS.x[0] < p[0] < WS.x[1] and WS.y[0] < p[1] < WS.y[1] and p[2] == commanded[2]
        assert math.hypot(p[0] - commanded[0], p[1] - commanded[1]) >= 0.04 - 1e-9
        assert all(math.hypot(p[0] - q[0], p[1] - q[1]) >= 0.04 - 1e-9 for q in plan.points[:k])


def test_alternatives_reach_out_to_the_relation_limit():
    plan = place_alternatives((0.4, 0.1, 0.1), "left of", Disc(0.4, 0.0, 0.04), limit=40)
    along = [p[1] for p in plan.points]
    assert max(along) > 0.2  # farther out, to the band's 23.5 cm
    assert any(abs(p[0] - 0.4) > 0.03 for p in plan.points)  # and to the sides within the wedge
    assert place_alternatives((0.4, 0.1, 0.1), None, None).points == ()


def test_another_spot_may_reach_past_the_workspace_edge_onto_the_table():
    """A ball 12.5 cm from the workspace's front edge: "in front of" it leaves no spot 2 cm inside the
    edge (its 5 cm footprint, the 2 cm gap); the other spots may reach 1.5 cm past it."""
    from reground_ppl.action.place import free_spots
    from reground_ppl.action.recover import RECOVERY_EDGE

    ball = Disc(0.125, 0.18, 0.05)
    spots = lambda edge: list(free_spots((0.06, 0.18), 0.031, [ball], WS, "in front of", ball, gap=0.02,  # noqa: E731
                                         margin=edge))
    assert spots(0.02) == []
    found = spots(RECOVERY_EDGE)
    assert found and all(x - 0.031 >= WS.x[0] + RECOVERY_EDGE - 1e-9 for x, _ in found)
    assert all(satisfies(q, "in front of", ball, (0.06, 0.18)) for q in found)


def test_put_down_goes_back_where_it_was_picked_first():
    plan = put_down_points((0.3, -0.1, 0.04), here=(0.7, 0.0, 0.3))
    assert plan.points[0] == (0.3, -0.1, 0.04) and plan.why[0] == "picked from"
    assert plan.relation is None and len(plan) == 6
    d = [round(math.hypot(p[0] - 0.3, p[1] + 0.1), 3) for p in plan.points]
    assert d == sorted(d)
    assert all(math.hypot(a[0] - b[0], a[1] - b[1]) >= 0.1 - 1e-9
               for i, a in enumerate(plan.points) for b in plan.points[:i])


# --- the independent generator ---------------------------------------------------------------

def test_independent_tasks_name_pickable_objects_and_places_not_already_so():
    from reground_ppl.loop.independent import (RELATIONS, holds, independent_table, independent_task, narrowest,
                                               pickable)

    kinds = set()
    for seed in range(40):
        objects = independent_table(seed)
        task = independent_task(seed, objects)
        assert task == independent_task(seed, independent_table(seed))  # seeded
        if task is None:
            continue
        kinds.add(task.kind)
        by = {o.id: o for o in objects}
        t = by[task.target]
        assert pickable(t) and t.category != "plate"
        assert narrowest(t.geometry.corners()) <= 0.076 or t.geometry.shell is not None or t.category == "bottle"
        if task.reference is not None:
            r = by[task.reference]
            assert task.relation in RELATIONS
            from reground_ppl.loop.independent import _radius

            assert not holds(task.relation, (t.x, t.y), (r.x, r.y), _radius(t), _radius(r))
    assert kinds == {"pick", "relational_pick", "pick_place", "put"}


def test_pickable_is_physical():
    from reground_ppl.loop.independent import pickable
    from reground_ppl.perception.sim import make_object

    rng = np.random.default_rng(0)
    assert not pickable(make_object("a", "plate", rng))
    assert pickable(make_object("b", "bottle", rng, size="big"))  # its neck
    assert pickable(make_object("c", "bowl", rng, size="big"))  # its rim
    assert pickable(make_object("d", "block", rng))
    assert not pickable(make_object("e", "jar", rng, size="big"))  # 12 cm, no rim, no neck


def test_the_independent_judge():
    from reground_ppl.loop.independent import independent_table, judge
    from reground_ppl.loop.tasks import Task

    objects = independent_table(1)[:3]
    a, b, c = objects
    start = {o.id: (o.x, o.y, 0.0, 0.0) for o in objects}
    task = Task(1, "put", ("put it",), a.id, b.id, "left of")
    from reground_ppl.loop.independent import _radius

    gap = _radius(a) + _radius(b) + 0.04
    there = dict(start, **{a.id: (b.x, b.y + gap, 0.0, 0.0)})
    assert judge(task, objects, start, there)
    assert not judge(task, objects, start, dict(there, **{a.id: (b.x, b.y + gap, 0.2, 0.0)}))  # held up
    assert not judge(task, objects, start, dict(there, **{a.id: (b.x, b.y - gap, 0.0, 0.0)}))  # right of it
    assert not judge(task, objects, start, dict(there, **{c.id: (c.x + 0.025, c.y, 0.0, 0.0)}))  # pushed 2.5 cm
    assert judge(task, objects, start, dict(there, **{c.id: (c.x + 0.015, c.y, 0.0, 0.0)}))
    pick = Task(1, "pick", ("pick up",), a.id)
    assert judge(pick, objects, start, dict(start, **{a.id: (a.x, a.y, 0.1, 0.0)}))
    assert not judge(pick, objects, start, start)


def test_bench_rejects_an_unknown_task_set():
    from reground_ppl.errors import SimulationError
    from reground_ppl.loop.bench import rollout, run_bench

    with pytest.raises(SimulationError, match="tasks"):
        rollout(0, ("oracle",), tasks="mine")
    with pytest.raises(SimulationError, match="tasks"):
        run_bench(1, tasks="mine")


def test_cli_rejects_an_unknown_task_set(capsys):
    from reground_ppl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["bench", "loop", "--tables", "1", "--tasks", "mine"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "--tasks" in err[-1]


def test_cli_rejects_an_unknown_condition(capsys):
    from reground_ppl.cli import main

    for bad in ("full,mine", ","):
        assert main(["bench", "loop", "--tables", "1", "--conditions", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith("error:") and "conditions" in err[-1]


# --- physics ---------------------------------------------------------------------------------

from tests.test_loop import _loop, resources  # noqa: E402,F401  (the module's fixture)


def test_a_refused_place_is_done_at_another_spot(resources):
    """Table 918 (issue 21): no spot left of the orange 2 cm inside the workspace's front edge (a
    14 cm mug beside a bowl); the other spots may reach past that edge onto the table top, and the
    first of them, at the hand's other yaws, is done."""
    from reground_ppl.action.place import Disc, satisfies
    from reground_ppl.perception.sim import random_scene

    loop = _loop(random_scene(918, 6), 918, resources)
    with loop:
        loop.tell("pick up the mug")
        r = loop.tell("put it left of the orange")
        mug, orange = loop.world.pose4("sim-4"), loop.world.pose4("sim-1")
    (place,) = r.actions
    assert place["action"] == "place" and place["executed"]
    assert [a["try"] for a in place["attempts"]] == ["commanded", "other yaws"]
    assert place["attempts"][0]["reason"] == "blocked" and place["sensed"]["seen_at_spot"]
    assert r.held is None and not loop.robot.holding and abs(mug[2]) < 0.02
    assert satisfies(mug[:2], "left of", Disc(orange[0], orange[1], 0.04), mug[:2], margin=0.0)


def test_a_place_that_cannot_be_done_puts_the_object_down_within_its_budgets(resources):
    """Independent table 424200078: the 25 cm bottle cannot be set in front of the pot (every
    search of the commanded place and of the other spots spends its planning budget); each search
    stops at its budget, and the bottle is put down upright — where it was picked up, else at the
    nearest free spot —, saying so. (Table 69, once half an hour of planning, then refused within
    its budgets, is placed now from a lower top.)"""
    from reground_ppl.action.recover import PLACE_BUDGET, PUT_DOWN_BUDGET, RECOVERY_BUDGET, TRY_BUDGET
    from reground_ppl.loop.independent import independent_table

    loop = _loop(independent_table(424200078), 424200078, resources)
    with loop:
        r = loop.tell("set the bottle in front of the pot")
        bottle = loop.world.pose4("sim-5")
        picked = loop._picked_from["bottle-1"]
    pick, place, down = r.actions
    assert pick["executed"] and not place["executed"] and place["reason"] == "blocked"
    assert down["action"] == "put_down" and down["executed"] and down["put_down"] in ("picked from", "free spot")
    assert "refused" in down["reason"] and down["said"].startswith("I put it down")
    assert r.held is None and loop.held is None and not loop.robot.holding
    where = picked[:2] if down["put_down"] == "picked from" else down["detail"]["spot"]
    assert abs(bottle[2]) < 0.02 and math.hypot(bottle[0] - where[0], bottle[1] - where[1]) < 0.04
    # every search stayed within its budget (one IK, ≤ 13 restarts × 200 iterations, may overrun it)
    spent = [a["planning"]["ik_iterations"] for a in place["attempts"]]
    assert spent[0] <= PLACE_BUDGET + 2600 and all(s <= TRY_BUDGET + 2600 for s in spent[1:])
    assert sum(spent[1:]) <= RECOVERY_BUDGET + 2600 and "planning budget" in place["attempts"][0]["why"]
    assert sum(a["planning"]["ik_iterations"] for a in down["attempts"]) <= PUT_DOWN_BUDGET + 2600


def test_a_question_while_holding_puts_the_object_down(resources):
    from tests.test_loop import twin_mugs

    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        loop.tell("pick up the bowl")
        assert loop.held is not None
        r = loop.tell("put it in front of the mug")
        bowl = loop.world.pose4("sim-3")
    assert r.clarification is not None
    assert [a["action"] for a in r.actions] == ["put_down"] and r.actions[0]["executed"]
    assert r.actions[0]["reason"] == "a question is pending"
    assert r.held is None and abs(bowl[2]) < 0.02


def test_a_place_search_stops_at_its_budget(resources):
    """A place whose search may spend no IK iteration is refused, saying so, and nothing moves;
    with the commanded place's budget the same place is done, having spent a part of it."""
    from tests.test_loop import twin_mugs

    from reground_ppl.action.recover import PLACE_BUDGET

    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        loop.tell("pick up the bowl")
        assert loop.robot.holding
        where = loop._picked_from["bowl-1"]
        others = loop._others({a.id: a for a in loop.perceived_scene().anchors}, "bowl-1")
        q = loop.robot.arm.joints().copy()
        res = loop.robot.place(where, others, budget=0)
        assert not res.executed and res.reason == "blocked" and "planning budget" in res.detail["why"]
        assert res.detail["planning"]["ik_iterations"] == 0
        assert np.allclose(loop.robot.arm.joints(), q) and loop.robot.holding
        res = loop.robot.place(where, others, budget=PLACE_BUDGET)
        assert res.executed and 0 < res.detail["planning"]["ik_iterations"] < PLACE_BUDGET


def test_the_ik_answers_kept_are_the_solver_s_own(resources):
    """An IK from the comfortable posture is kept (the same target: the same answer, no iteration
    spent); one from another start is solved afresh."""
    from reground_ppl.action import Robot, top_down
    from reground_ppl.loop.loop import arm_config
    from reground_ppl.perception.sim import World

    world = World(resources[0].camera, noise_seed=0)
    robot = Robot(world, arm_config(), seed=0)
    try:
        comfort = np.array(robot.config.comfort)
        q1 = robot._ik([0.5, -0.1, 0.2], 0.3, comfort)
        spent = robot.ik_iterations
        assert spent > 0
        q2 = robot._ik([0.5, -0.1, 0.2], 0.3, comfort)
        assert robot.ik_iterations == spent and np.array_equal(q1, q2)
        fresh = robot.kin.ik(top_down([0.5, -0.1, 0.2], 0.3), q0=comfort, seed=0)
        assert np.array_equal(fresh.q, q1)
        robot._ik([0.5, -0.1, 0.2], 0.3, q1)  # another start: solved
        assert robot.ik_iterations > spent
    finally:
        robot.close()
        world.close()


def test_the_tight_grasp_is_only_a_last_resort():
    from dataclasses import replace

    from reground_ppl.action.grasp import Footprint, plan_grasp

    can = Footprint(0.3, 0.1, 0.0, 0.072, 0.072, 0.11, front=0.26, front_width=0.07, round_=True, across=0.072)
    assert plan_grasp(can, "can") == "too wide"  # 8 mm a side: 7.2 + 1.6 > 8 cm
    g = plan_grasp(can, "can", tight=0.003)
    assert g.kind == "body" and g.width == pytest.approx(0.072) and g.opening == pytest.approx(0.08)
    assert plan_grasp(can, "can", tight=0.005) == "too wide"  # 7.2 + 1.0 > 8
    duck = Footprint(0.3, 0.1, 0.0, 0.082, 0.082, 0.07, front=0.26, front_width=0.07, round_=True, across=0.07)
    assert plan_grasp(duck, "toy", tight=0.003).kind == "across"
    # a duck turned along y: 9.6 cm "diameter" and across; its rectangle 9.6 × 5 cm is no disc —
    # held across the rectangle's short side at its centre, as a last resort only
    turned = Footprint(0.41, 0.0, 0.0, 0.096, 0.096, 0.09, front=0.37, front_width=0.06, round_=True, across=0.09,
                       box=(0.395, -0.007, -1.2, 0.096, 0.05))
    assert plan_grasp(turned, "toy") == "too wide"
    g = plan_grasp(turned, "toy", tight=0.003)
    assert g.kind == "body" and g.position[:2] == (0.395, -0.007) and g.width == 0.05
    assert math.isclose(math.cos(2 * (g.yaw + 1.2)), 1.0, abs_tol=1e-9)  # along the rectangle (mod π)
    disc = replace(turned, box=(0.395, -0.007, -1.2, 0.096, 0.09))  # a 9.6 × 9 cm "rectangle": a disc
    assert plan_grasp(disc, "toy", tight=0.003) == "too wide"
    narrow = Footprint(0.3, 0.1, 0.4, 0.09, 0.05, 0.06, front=0.28, front_width=0.05)
    assert plan_grasp(narrow, "box", tight=0.003) == plan_grasp(narrow, "box")  # nothing changes where a grasp was
    pot = Footprint(0.3, 0.1, 0.0, 0.072, 0.072, 0.1, front=0.26, front_width=0.07, round_=True, across=0.072)
    assert plan_grasp(pot, "pot", tight=0.003).kind == "rim"  # vessels keep their measured rim grasp
    # after a rim grasp closed on nothing, a retry holds the 7.2 cm pot by its body (3 mm a side)
    assert plan_grasp(pot, "pot", tight=0.003, missed="rim").kind == "body"
    assert plan_grasp(pot, "pot", missed="rim").kind == "rim"  # not without the last-resort clearance
    bowl = replace(pot, long=0.17, short=0.17, across=0.17, height=0.06)
    assert plan_grasp(bowl, "bowl", tight=0.003, missed="rim").kind == "rim"  # a wide one: its rim again


def test_a_neck_grasp_opens_past_the_cap():
    """A bottle's cap is up to 3.6 cm wide, its footprint centre up to 1 cm off: the fingers open
    7 cm round the neck (at 5 cm one came down on the cap and pushed the bottle over)."""
    from reground_ppl.action.grasp import NECK_OPENING, Footprint, plan_grasp

    bottle = Footprint(0.24, 0.22, 0.0, 0.08, 0.08, 0.245, front=0.2, front_width=0.05, round_=True, across=0.08)
    g = plan_grasp(bottle, "bottle", tight=0.003)
    assert g.kind == "neck" and g.opening == NECK_OPENING == 0.07
    assert 0.5 * g.opening - 0.018 - 0.010 >= 0.005  # past a 3.6 cm cap 1 cm off, 5 mm to spare


def test_a_missed_grasp_is_retried_from_a_fresh_look(resources):
    """A lone 7.7 cm can (inference/grasp_width.py, object 48) at the 3 mm last-resort clearance: the
    first grasp closes on nothing; the loop parks, looks again, and the second grasp lifts it."""
    from dataclasses import replace

    from reground_ppl.action import Robot
    from reground_ppl.loop.loop import ClosedLoop, arm_config
    from reground_ppl.perception.sim import World, make_object

    rng = np.random.default_rng([48, 77])
    can = make_object("sim-1", str(rng.choice(("can", "cup", "jar", "ball", "apple", "orange", "toy", "box", "book"))),
                      rng)
    can = replace(can, x=float(rng.uniform(0.15, 0.65)), y=float(rng.uniform(-0.25, 0.25)))
    assert can.category == "can"
    perceiver, grounder = resources
    world = World(perceiver.camera, noise_seed=48)
    world.add(can)
    world.settle()
    loop = ClosedLoop(world, Robot(world, arm_config(), seed=48), perceiver, grounder, seed=48)
    with loop:
        loop.perceive()
        r = loop.tell("pick up the can")
        z = world.pose4("sim-1")[2]
    (pick,) = r.actions
    reasons = [a["reason"] for a in pick["attempts"]]
    # the first grasp closes on nothing and a second follows from a fresh look. What the retry meets
    # is physics: on one CPU (Intel Xeon) the second grasp lifts the can; on another (AMD EPYC) the
    # miss tips it over 3.6 cm away and the fresh look finds no upright can where it stood. Either
    # way the report must be the truth.
    assert reasons[0] == "missed" and 2 <= len(reasons) <= MAX_PICK_ATTEMPTS
    assert all(a == "missed" for a in reasons[:-1])
    if pick["executed"]:
        assert reasons[-1] is None and r.held == "can-1" and z > 0.02
    else:
        # not claimed, and not in the hand: on the table, upright or on its side (z ≈ its radius)
        assert reasons[-1] == "missed" and r.held is None and z < 0.05
    assert r.disturbed == []


def test_a_park_holding_a_pot_at_the_far_corner_rises_clear_first(resources):
    """Independent table 91: a rim-held pot lifted at the workspace's far right corner, where every
    vertical line up passes a singularity and every joint move up turns the wrist more than the
    vertical line's stand-in allows; the park rises by a joint move that is checked clear (unchecked,
    the fold from the lift swept the hanging pot through a box 7 cm)."""
    from reground_ppl.loop.independent import independent_table

    loop = _loop(independent_table(91), 91, resources)
    with loop:
        start = {i: loop.world.pose4(i) for i in loop.world.objects}
        parks = []
        park = loop.robot.park

        def logged():
            res = park()
            parks.append(res.detail)
            return res

        loop.robot.park = logged
        r = loop.tell("grab the pot")
        end = {i: loop.world.pose4(i) for i in loop.world.objects}
    assert r.actions[0]["executed"] and r.held is not None
    assert parks and parks[-1]["checked_clear"]
    moved = [i for i in start if i != "sim-5" and math.dist(start[i][:3], end[i][:3]) > 0.02]
    assert moved == [] and r.to_json()["disturbed"] == []


def test_a_transfer_keeps_clear_of_a_block_that_slid_in_the_fingers(resources):
    """Independent table 85: the gray block, grasped 2 cm off its true centre and 15° off its
    yaw, slides ~3 cm down in the fingers on the lift; the transfer is planned first for the object
    hanging SLIP lower, so the joint move across passes over the mug instead of pushing it 4 cm.
    Held by a corner, the block swings in the fingers on the way and lands ~7 cm off its spot: the
    place is reported done exactly when the block lies within SEEN_AT of the spot."""
    from reground_ppl.loop.independent import independent_table
    from reground_ppl.loop.recovery import SEEN_AT

    loop = _loop(independent_table(85), 85, resources)
    with loop:
        start = {i: loop.world.pose4(i) for i in loop.world.objects}
        r = loop.tell("set the gray block in front of the mug")
        end = {i: loop.world.pose4(i) for i in loop.world.objects}
    pick, place = r.actions
    assert pick["executed"] and place["sensed"]["fingers_empty"] and r.held is None
    off = math.dist(end["sim-8"][:2], place["detail"]["spot"])
    assert place["executed"] == (off <= SEEN_AT) and abs(end["sim-8"][2]) < 0.04
    moved = [i for i in start if i != "sim-8" and math.dist(start[i][:3], end[i][:3]) > 0.02]
    assert moved == [] and r.to_json()["disturbed"] == []


def test_a_ball_the_open_hand_cannot_hold_is_not_left_on_the_fingers(resources):
    """Soak table 0, its first two instructions: the 8.7 cm ball was wedged between the open
    fingers, the place then reported it "still in the fingers", ``held`` stayed ``ball-1`` with
    the hand open and every later instruction was refused. Now each try's descent stops where the
    fingers meet it, the ball stays on the table, nothing is held, and the next instructions are
    done."""
    from reground_ppl.perception.sim import random_scene

    loop = _loop(random_scene(0, 8), 0, resources)
    with loop:
        start = loop.world.pose4("sim-2")
        r = loop.tell("pick up the ball")
        ball = loop.world.pose4("sim-2")
        (pick,) = r.actions
        assert not pick["executed"] and pick["reason"] in ("missed", "too wide")
        assert all(a["reason"] in ("missed", "too wide") for a in pick.get("attempts", [pick]))
        assert r.held is None and loop.held is None and not loop.robot.holding and not loop.robot._touching()
        assert ball[2] < 0.01 and math.hypot(ball[0] - start[0], ball[1] - start[1]) < 0.03
        r = loop.tell("put it right of the magenta mug")
        assert r.answer == "I am not holding anything." and r.actions == []
        r = loop.tell("pick up the pot")
        assert r.actions[-1]["executed"] and r.held is not None and loop.robot.holding


def test_a_place_beside_a_tall_bottle_under_the_base_comes_down_from_a_lower_top(resources):
    """Independent table 424200041: "move the banana left of the bottle", the spots under the
    hanging base where every top over the 20 cm bottle (≥ 0.33 m) is out of reach; a lower top
    (checked: the move passes nothing) sets it down at the first try."""
    from reground_ppl.action.place import Disc, satisfies
    from reground_ppl.loop.independent import independent_table

    loop = _loop(independent_table(424200041), 424200041, resources)
    with loop:
        r = loop.tell("move the banana left of the bottle")
        banana, bottle = loop.world.pose4("sim-1"), loop.world.pose4("sim-4")
    pick, place = r.actions
    assert pick["executed"] and place["action"] == "place" and place["executed"] and "attempts" not in place
    assert r.held is None and abs(banana[2]) < 0.02
    assert satisfies(banana[:2], "left of", Disc(bottle[0], bottle[1], 0.04), banana[:2], margin=0.0)


def test_an_object_under_the_parked_hand_is_no_held_object():
    """The held object's anchor travels with the hand; an anchor standing on the table under the
    parked hand (8 cm across, 40 cm below) is another object (an obstacle of the place)."""
    from reground_ppl.action.grasp import Footprint, Grasp
    from reground_ppl.action.plan import HeldObject
    from reground_ppl.action.robot import _same
    from reground_ppl.anchoring.scene import Anchor

    fp = Footprint(0.2, -0.1, 0.0, 0.077, 0.077, 0.25)
    held = HeldObject.of(Grasp((0.2, -0.1, 0.215), 0.0, 0.03, 0.07, "neck"), fp, 0.0, 0.0)
    centre = np.array([0.672, 0.052, 0.546 - held.offset + 0.125])  # the park pose, the bottle in the hand
    egg = Anchor("egg-1", (0.679, 0.006, 0.03), {"egg": 1.0})
    carried = Anchor("bottle-1", (0.668, 0.05, float(centre[2]) - 0.01), {"bottle": 1.0})
    assert not _same(egg, centre, held)
    assert _same(carried, centre, held)


def test_a_place_keeps_clear_of_an_object_under_the_parked_hand(resources):
    """Independent table 424200092: "take the bottle", "move it behind the white egg". The brown
    egg stands 4.5 cm across from the parked hand; taken for the held bottle's own anchor it was
    left out of the place's obstacles, the 25 cm bottle was set down on it, fell, pushed both eggs
    (5 and 12 cm) and rolled off the table. Now it is an obstacle: the bottle stands behind the
    white egg and neither egg moves."""
    from reground_ppl.loop.independent import MOVED, independent_table

    loop = _loop(independent_table(424200092), 424200092, resources)
    with loop:
        eggs = {i: loop.world.pose4(i) for i in ("sim-5", "sim-6")}
        loop.tell("take the bottle")
        r = loop.tell("move it behind the white egg")
        bottle, tilt = loop.world.pose4("sim-4"), loop.world.tilt("sim-4")
        after = {i: loop.world.pose4(i) for i in eggs}
    (place,) = r.actions
    assert place["action"] == "place" and place["executed"] and r.held is None
    assert abs(bottle[2]) < 0.02 and tilt < 0.2
    assert bottle[0] > eggs["sim-5"][0] + 0.05  # behind the white egg
    assert all(math.dist(after[i][:2], eggs[i][:2]) < MOVED for i in eggs)


def _wedge_table(world):
    """A 7.5 cm-narrow, 10.8 cm-long lemon seen in part behind a book (its percept's rectangle
    turned off the lemon's long axis): the open fingers meet a chord wider than the hand."""
    from dataclasses import replace

    from reground_ppl.loop.independent import narrowest
    from reground_ppl.perception.sim import make_object

    rng = np.random.default_rng([12, 93])
    lemon = make_object("sim-1", "lemon", rng)
    while narrowest(lemon.geometry.corners()) < 0.074:
        lemon = make_object("sim-1", "lemon", rng)
    x, y = float(rng.uniform(0.3, 0.6)), float(rng.uniform(-0.2, 0.2))
    lemon = replace(lemon, x=x, y=y, yaw=float(rng.uniform(-math.pi, math.pi)))
    other = make_object("sim-2", str(rng.choice(["box", "book", "jar", "mug"])), rng)
    a, d = float(rng.uniform(-0.6, 0.6)), 0.11 + float(rng.uniform(0, 0.03))
    world.add(lemon)
    world.add(replace(other, x=x - d * math.cos(a), y=y - d * math.sin(a)))
    world.settle()


def test_a_lemon_that_comes_up_between_the_open_fingers_is_held_and_said_so(resources):
    """The guarded descent stops (both open fingers on the lemon) and backs up, but the lemon
    comes up wedged between them: the robot said ``too wide`` and held nothing while the lemon hung
    25 cm up in its fingers (independent tables of seed 6161, measured). Backed up, a finger that
    still feels it closes the fingers on it: held, a pick done, ``held`` the truth; and a place that
    cannot free it from the fingers says so and still holds it — never a claim that it does not."""
    from reground_ppl.action import Robot
    from reground_ppl.loop.bench import _in_hand
    from reground_ppl.loop.loop import ClosedLoop, arm_config
    from reground_ppl.perception.sim import World

    perceiver, _ = resources
    world = World(perceiver.camera, noise_seed=12)
    _wedge_table(world)
    loop = ClosedLoop(world, Robot(world, arm_config(), seed=12), perceiver, None, seed=12)
    with loop:
        loop.perceive()
        r = loop.tell("pick up the lemon")
        (pick,) = r.actions
        assert pick["executed"] and pick["detail"]["stopped_descent"] and pick["detail"]["wedged"]
        assert r.held is not None and _in_hand(loop, "sim-1") and world.pose4("sim-1")[2] > 0.1
        r = loop.tell("put it behind the book")
        held_truth = _in_hand(loop, "sim-1")
        assert (r.held is not None) == held_truth == loop.robot.holding
        if held_truth:
            assert r.actions[-1]["action"] == "put_down" and "still holding it" in r.actions[-1]["said"]
