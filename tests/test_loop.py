"""The closed loop in simulation: the showcase end to end (physics check), the carried object's
anchor identity, a revised label surviving later perception, a question stopping the robot,
"it" with nothing held and an instruction without referent moving nothing, and the benchmark
giving identical rows serially and on Ray."""

import math

import numpy as np
import pytest

from reground_ppl.loop.showcase import INSTRUCTIONS, SHOWCASE_SEED, SHOWCASE_YAW, check, showcase_objects


@pytest.fixture(scope="module")
def resources():
    import torch

    from reground_ppl.grounding.weights import load_grounder
    from reground_ppl.perception.pipeline import Perceiver

    torch.set_num_threads(1)
    return Perceiver(), load_grounder()


def _loop(objects, seed, resources):
    from reground_ppl.loop.session import build_loop

    perceiver, grounder = resources
    return build_loop(objects, noise_seed=seed, seed=seed, perceiver=perceiver, grounder=grounder)


def _poses(world):
    return {i: np.array(world.pose4(i)[:3]) for i in world.objects}


@pytest.fixture(scope="module")
def showcase(resources):
    loop = _loop(showcase_objects(SHOWCASE_SEED, SHOWCASE_YAW), SHOWCASE_SEED, resources)
    initial = {a.id: a for a in loop.perceived_scene().anchors}
    reports = [loop.tell(text) for text in INSTRUCTIONS]
    yield loop, initial, reports
    loop.close()


def test_showcase_passes_the_physics_check(showcase):
    loop, initial, (pick, place) = showcase
    result = check(loop.world.truth())
    assert result.passed, result
    assert pick.grounding["steps"][0]["target"] == "ball-1"
    assert pick.actions[0]["action"] == "pick" and pick.actions[0]["executed"]
    assert place.revised["pot-1"]["before"] == "pot" and place.revised["pot-1"]["after"] == "mug"
    assert place.revised["pot-1"]["posterior"]["mug"] >= 0.9
    assert [a for a, v in place.revised.items() if v["before"] != v["after"]] == ["pot-1"]


def test_the_carried_object_keeps_its_anchor(showcase):
    loop, initial, (pick, place) = showcase
    assert pick.held == "ball-1" and place.held is None
    # held out of view for longer than the anchoring timeout (3 s): it follows the gripper instead
    assert sum(a["seconds_simulated"] for a in pick.actions) > loop.anchoring.timeout
    assert "ball-1" in {a["id"] for a in pick.anchors}
    after = {a["id"]: a for a in place.anchors}
    assert set(after) == set(initial)  # no anchor lost, none acquired
    spot = place.grounding["steps"][0]["position"]
    ball = after["ball-1"]["position"]
    assert math.hypot(ball[0] - spot[0], ball[1] - spot[1]) < 0.05  # re-acquired where it was put
    assert math.hypot(ball[0] - initial["ball-1"].position[0], ball[1] - initial["ball-1"].position[1]) > 0.1


def test_a_revised_label_survives_the_next_perception(showcase):
    loop = showcase[0]
    loop.perceive(3)
    labels = loop.perceived_scene().anchor("pot-1").labels
    assert max(labels, key=labels.get) == "mug" and labels["mug"] >= 0.9


def test_the_parked_arm_is_outside_what_perception_sees(showcase, resources):
    """Parked (holding the ball, after the pick) the gripper is beyond the workspace's far edge."""
    from reground_ppl.loop.loop import PARK_POSITION, arm_config

    loop, initial, (pick, place) = showcase
    assert PARK_POSITION[0] > loop.anchoring.scene().workspace.hi[0]
    kin_q = np.array(arm_config().park)
    assert kin_q.shape == (7,)
    # after the pick the table was perceived with the arm parked: the same anchors, none acquired
    assert {a["id"] for a in pick.anchors} == set(initial)


def test_it_with_nothing_held_and_no_referent_move_nothing(resources):
    from reground_ppl.perception.sim import random_scene

    loop = _loop(random_scene(1, 6), 1, resources)
    with loop:
        before = _poses(loop.world)
        r1 = loop.tell("put it in front of the bowl")
        r2 = loop.tell("pick up the apple")
        after = _poses(loop.world)
    for r in (r1, r2):
        assert r.actions == [] and r.answer is not None and r.clarification is None and r.revised == {}
    assert all(np.linalg.norm(after[i] - before[i]) < 2e-3 for i in before)
    assert loop.held is None


def twin_mugs(seed=3):
    """Two black mugs, both turned handle-away: 'the mug' could be either."""
    from dataclasses import replace

    from reground_ppl.loop.tasks import scatter
    from reground_ppl.perception.sim import make_object

    rng = np.random.default_rng([seed, 5])
    objs = [replace(make_object("sim-1", "mug", rng, color="black"), yaw=math.pi / 2),
            replace(make_object("sim-2", "mug", rng, color="black"), yaw=math.pi / 2),
            make_object("sim-3", "bowl", rng), make_object("sim-4", "banana", rng)]
    return scatter(objs, rng)


def test_a_clarification_stops_the_robot(resources):
    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        labels_before = {a.id: a.labels for a in loop.perceived_scene().anchors}
        before = _poses(loop.world)
        r = loop.tell("pick up the mug")
        after = _poses(loop.world)
        labels_after = {a.id: a.labels for a in loop.perceived_scene().anchors}
    assert r.clarification is not None and r.clarification.startswith("Do you mean")
    assert r.actions == [] and r.revised == {} and loop.held is None
    assert all(np.linalg.norm(after[i] - before[i]) < 2e-3 for i in before)
    assert labels_after == labels_before


def test_benchmark_rows_are_the_same_serially_and_on_ray():
    """A tiny run (one table, one condition) in the default suite; the 10-table one is slow."""
    from reground_ppl.loop.bench import run_bench

    serial = run_bench(1, seed=0, workers=1, conditions=("perception_only",))
    ray_rows = run_bench(1, seed=0, workers=2, conditions=("perception_only",))
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(serial) == strip(ray_rows) and len(serial) == 1


def test_a_still_world_is_rendered_once_and_the_same():
    """The loop perceives several frames of a still table: pybullet's image is reused, identical to
    a fresh render; once something moved it is rendered anew. The sensor noise is still per frame."""
    from reground_ppl.perception.sim import Lighting, World, random_scene

    with World(noise_seed=0) as world:
        objects = random_scene(2, 5)
        for o in objects:
            world.add(o)
        a = world.render(Lighting(), noise=False)
        b = world.render(Lighting(), noise=False)
        world._image_cache = None
        c = world.render(Lighting(), noise=False)
        for f in (b, c):
            assert np.array_equal(a.rgb, f.rgb) and np.array_equal(a.depth, f.depth) and np.array_equal(a.truth, f.truth)
        n1, n2 = world.render(Lighting()), world.render(Lighting())
        assert np.array_equal(n1.rgb, n2.rgb) and not np.array_equal(n1.depth, n2.depth)
        o = objects[0]
        world.set_pose(o.id, (o.x + 0.03, o.y, 0.0, o.yaw))
        moved = world.render(Lighting(), noise=False)
        assert not np.array_equal(a.rgb, moved.rgb)


def _one_pick_seed():
    from reground_ppl.loop.tasks import bench_table, make_task

    return next(s for s in range(40) if (t := make_task(s, bench_table(s))) is not None and t.kind == "pick"
                and len(bench_table(s)) <= 5)


def test_the_same_commands_on_the_same_table_give_the_same_final_state():
    """Why conditions that decide alike may share one physics run: two builds of a table, the same
    instruction decided and executed on each, end in bit-identical simulator poses."""
    from reground_ppl.loop.bench import _build, _decision_key
    from reground_ppl.loop.tasks import bench_table, make_task

    seed = _one_pick_seed()
    objects, finals, keys = bench_table(seed), [], []
    task = make_task(seed, objects)
    for _ in range(2):
        loop = _build(seed, objects, 3)
        with loop:
            report = loop.decide(task.instructions[0])
            keys.append(_decision_key(report))
            loop.execute(report, perceive=False)
            finals.append({i: loop.world.pose4(i) for i in loop.world.objects})
    assert keys[0] == keys[1] and keys[0] != "answer"
    assert finals[0] == finals[1]


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_shared_rollout_rows_equal_each_condition_alone():
    """The conditions share the table's build and the physics of equal decisions; each row equals
    the row of that condition rolled out alone (one table in the default suite; more under slow)."""
    from reground_ppl.loop.bench import rollout

    seed = _one_pick_seed()
    shared = rollout(seed, ("full", "perception_only"))
    alone = [rollout(seed, (c,))[0] for c in ("full", "perception_only")]
    assert _strip(shared) == _strip(alone) and len(shared) == 2


@pytest.mark.slow
def test_shared_rollout_rows_equal_each_condition_alone_on_a_sample():
    """Tables whose conditions disagree (perception's top-1 wrong: a relabel, no referent) and
    two-instruction tasks, where a disagreement continues on a replayed loop."""
    from reground_ppl.loop.bench import CONDITIONS, rollout

    for seed in (12, 29, 30):
        shared = rollout(seed)
        alone = [row for c in CONDITIONS for row in rollout(seed, (c,))]
        assert _strip(shared) == _strip(alone), seed


@pytest.mark.slow
def test_ten_table_benchmark_serially_and_on_ray():
    from reground_ppl.loop.bench import CONDITIONS, run_bench

    serial = run_bench(10, seed=0, workers=1)
    ray_rows = run_bench(10, seed=0, workers=2)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(serial) == strip(ray_rows) and len(serial) == 10 * len(CONDITIONS)


def test_run_json_follows_the_contract(capsys):
    import json

    from reground_ppl.cli import main

    assert main(["run", "--scene-seed", "1", "--json", "--with-truth", "pick up the apple"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene_seed"] == 1 and doc["held"] is None
    (step,) = doc["steps"]
    assert step["instruction"] == "pick up the apple" and step["actions"] == [] and step["answer"]
    assert step["relabel"]["grounding"]["grounded"] is False and step["clarification"] is None
    assert {"id", "labels", "position"} <= set(step["anchors"][0])
    assert len(doc["truth"]) == 6 and not any(t["held"] for t in doc["truth"])
    assert {t["anchor"] for t in doc["truth"]} == {a["id"] for a in step["anchors"]}


def test_local_ray_workers_are_not_reniced(monkeypatch):
    """A local run's rollouts keep the driver's priority (Ray's default renices workers to 15, and
    on a loaded machine they starved)."""
    import os

    from reground_ppl.loop import bench

    monkeypatch.setattr(bench, "_ray_rollout", lambda *args: [{"nice": os.nice(0)}])
    assert bench.run_bench(1, workers=2) == [{"nice": os.nice(0)}]


def test_closing_the_loop_disconnects_every_physics_client(resources):
    """The world's client and the robot's collision checker's are both gone after close (a
    benchmark worker builds hundreds of tables; an open checker held ~0.1 GB each)."""
    import pybullet as p

    from reground_ppl.perception.sim import random_scene

    loop = _loop(random_scene(5, 4), 5, resources)
    clients = [loop.world.client, loop.robot.checker.client]
    assert all(p.isConnected(physicsClientId=c) for c in clients)
    loop.close()
    assert not any(p.isConnected(physicsClientId=c) for c in clients)


def test_a_place_beside_a_tall_reference_leaves_it_standing():
    """Loop table 27 (seed 0), "put the orange right of the cup": the spot 10.4 cm right of a 9 cm
    cup put the hand's body (±10.8 cm along the fingers' axis) onto the cup and knocked it over
    (``disturbed``). With the hand's clearance in the free-spot search the orange ends in the
    relation and no other object is knocked over or off the table (physics, oracle labels)."""
    from reground_ppl.loop.bench import rollout

    (row,) = rollout(27, ("oracle",))
    assert row["instructions"] == "put the orange right of the cup"
    assert row["success"] and row["stage"] is None, row


def test_the_forms_in_the_closed_loop(resources):
    """The forms act through the loop as through `ground`: "the near banana" (a superlative with the
    person as reference) picks the banana nearer the front edge, and "on the left side of the
    table" (a place of the table as a destination) sets it down in the table's left third; the
    other objects stay put."""
    from reground_ppl.frame import GridSpec
    from reground_ppl.loop.tasks import scatter
    from reground_ppl.perception.sim import make_object

    rng = np.random.default_rng([7, 5])
    objs = scatter([make_object("sim-1", "banana", rng), make_object("sim-2", "banana", rng),
                    make_object("sim-3", "plate", rng), make_object("sim-4", "can", rng)], rng)
    loop = _loop(objs, 7, resources)
    with loop:
        before = _poses(loop.world)
        near = min(("sim-1", "sim-2"), key=lambda i: before[i][0])
        r1 = loop.tell("pick up the near banana")
        r2 = loop.tell("put it on the left side of the table")
        after = _poses(loop.world)
    assert [(a["action"], a["executed"], a["detail"]["object"]) for a in r1.actions + r2.actions] == \
        [("pick", True, near), ("place", True, near)]
    assert r1.clarification is None and r2.clarification is None and loop.held is None
    spec = GridSpec()
    assert spec.cell_of(after[near])[1] >= -(-2 * spec.shape[1] // 3)  # the left third: j ≥ ⌈2H/3⌉
    assert all(np.linalg.norm(after[i] - before[i]) < 2e-3 for i in before if i != near)
