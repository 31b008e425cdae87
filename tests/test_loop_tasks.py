"""The benchmark's tables and truth-generated tasks, the success rule, the summary, the showcase
constants (re-checked on the rendered image), and bad input to the loop's commands."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.cli import main
from reground_ppl.language import parse_instruction
from reground_ppl.loop.bench import CONDITIONS, STAGES, summarise, table_seeds
from reground_ppl.loop.tasks import (CONFUSABLE, PLACE_RELATIONS, bench_table, graspable, make_task, relation_holds_m,
                                     satisfied)


def test_tables_are_seeded_and_hold_a_confusable_category():
    for seed in range(30):
        a, b = bench_table(seed), bench_table(seed)
        assert [(o.category, o.x, o.y, o.yaw) for o in a] == [(o.category, o.x, o.y, o.yaw) for o in b]
        assert 4 <= len(a) <= 10
        cats = {o.category for o in a}
        assert any(c in cats for pair in CONFUSABLE for c in pair)


def test_tasks_parse_and_name_true_objects():
    kinds = set()
    for seed in range(60):
        objects = bench_table(seed)
        task = make_task(seed, objects)
        assert task == make_task(seed, objects)
        if task is None:  # no graspable object can be named uniquely (a few tables in a hundred)
            assert not any(graspable(o) and sum(x.category == o.category for x in objects) == 1 for o in objects)
            continue
        kinds.add(task.kind)
        ids = {o.id for o in objects}
        assert set(task.named) <= ids
        for text in task.instructions:
            parse_instruction(text)
        if task.kind == "pick_place":
            assert task.instructions[1].startswith("put it ")
    assert kinds == {"pick", "relational_pick", "pick_place", "put"}


@pytest.mark.parametrize("category,expect", [("mug", True), ("pot", True), ("bowl", True), ("bottle", True),
                                             ("plate", False), ("book", False), ("box", False), ("banana", True)])
def test_graspable_from_truth(category, expect):
    """Vessels have a rim, the bottle a neck; otherwise the narrowest true width must fit the open
    hand with the planner's clearance (a box is 9–11 cm across its short side; a banana 3.8 cm)."""
    import numpy as np

    from reground_ppl.perception.sim import make_object

    assert all(graspable(make_object("sim-1", category, np.random.default_rng(k))) == expect for k in range(8))


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["ball", "can", "cup", "block", "egg", "lemon", "orange", "jar"]), st.integers(0, 10_000),
       st.floats(-3.2, 3.2))
def test_graspable_is_the_width_rule_at_any_yaw(category, seed, yaw):
    """Rotating the object does not change its narrowest width; the rule is width + 2·clearance ≤ opening."""
    from dataclasses import replace

    import numpy as np

    from reground_ppl.action import ArmConfig
    from reground_ppl.loop.tasks import GRASP_CLEARANCE, min_width
    from reground_ppl.perception.sim import make_object

    o = make_object("sim-1", category, np.random.default_rng(seed))
    V = np.asarray(o.geometry.corners())[:, :2]
    c, s = math.cos(yaw), math.sin(yaw)
    W = V @ np.array([[c, s], [-s, c]])
    naive = min(float(np.ptp(W @ np.array([math.cos(a), math.sin(a)]))) for a in np.radians(np.arange(0, 180, 0.25)))
    assert abs(min_width(o) - naive) < 2e-3 * max(naive, 0.01) + 1e-4
    assert graspable(replace(o, yaw=yaw)) == (min_width(o) + 2 * GRASP_CLEARANCE <= ArmConfig().opening)


def test_tasks_name_only_visible_objects_and_never_ask_what_already_holds():
    for seed in range(80):
        objects = bench_table(seed)
        visible = {o.id for o in objects[1:]}  # pretend the first is hidden
        task = make_task(seed, objects, visible)
        if task is None:
            continue
        assert set(task.named) <= visible
        assert all(graspable(o) for o in objects if o.id == task.target)
        if task.reference is not None:
            t = next(o for o in objects if o.id == task.target)
            r = next(o for o in objects if o.id == task.reference)
            assert not relation_holds_m(task.relation, (t.x, t.y), (r.x, r.y))


def _poses(objects, **moved):
    return {o.id: moved.get(o.id.replace("-", "_"), (o.x, o.y, 0.0, o.yaw)) for o in objects}


def test_success_rule_on_truth():
    seed = next(s for s in range(50) if make_task(s, bench_table(s)).kind in ("pick_place", "put"))
    objects = bench_table(seed)
    task = make_task(seed, objects)
    assert task.relation in PLACE_RELATIONS
    tgt = next(o for o in objects if o.id == task.target)
    ref = next(o for o in objects if o.id == task.reference)
    assert not satisfied(task, _poses(objects))  # nothing moved
    ux, uy = PLACE_RELATIONS[task.relation]
    good = {task.target.replace("-", "_"): (ref.x + 0.10 * ux, ref.y + 0.10 * uy, 0.0, 0.0)}
    assert satisfied(task, _poses(objects, **good))
    wrong_side = {task.target.replace("-", "_"): (ref.x - 0.10 * ux, ref.y - 0.10 * uy, 0.0, 0.0)}
    assert not satisfied(task, _poses(objects, **wrong_side))
    still_held = {task.target.replace("-", "_"): (ref.x + 0.10 * ux, ref.y + 0.10 * uy, 0.3, 0.0)}
    assert not satisfied(task, _poses(objects, **still_held))
    assert tgt.id != ref.id
    # a neighbour knocked off the table (or over: its base frame lifted) fails the task; one pushed
    # a few centimetres along the table, still standing, does not
    other = next(o for o in objects if o.id not in (task.target, task.reference))
    key = other.id.replace("-", "_")
    assert not satisfied(task, _poses(objects, **good, **{key: (other.x, -0.6, -0.62, 0.0)}))
    assert not satisfied(task, _poses(objects, **good, **{key: (other.x, other.y, 0.03, 0.0)}))
    assert satisfied(task, _poses(objects, **good, **{key: (other.x + 0.03, other.y, 0.0, 0.5)}))
    from reground_ppl.loop.tasks import knocked

    assert knocked(task, _poses(objects, **good, **{key: (other.x, -0.6, -0.62, 0.0)})) == {other.id}


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(PLACE_RELATIONS)), st.floats(0.0, 0.3), st.floats(-0.3, 0.3))
def test_relation_in_metres_is_the_wedge(rel, along, across):
    ux, uy = PLACE_RELATIONS[rel]
    t = (0.4 + ux * along - uy * across, 0.0 + uy * along + ux * across)
    expect = 0.03 <= along <= 0.25 and abs(across) <= along
    if abs(abs(across) - along) > 1e-9 and min(abs(along - 0.03), abs(along - 0.25)) > 1e-9:
        assert relation_holds_m(rel, t, (0.4, 0.0)) == expect


def test_summary_counts_stages_and_subsets():
    rows = []
    for k, c in enumerate(CONDITIONS):
        rows.append({"table_seed": 0, "condition": c, "kind": "pick", "success": k % 2 == 0,
                     "stage": None if k % 2 == 0 else "wrong_referent", "clarifications": 0, "seconds": 1.0,
                     "top2": True, "top1_wrong": k == 1})
    s = summarise(rows, 2.0)
    assert s["full"]["success"] == 1.0 and s["perception_only"]["success"] == 0.0
    assert s["perception_only"]["failures"]["wrong_referent"] == 1
    assert set(s["full"]["failures"]) == set(STAGES)
    assert s["perception_only"]["success_top1_wrong"] == 0.0 and s["full"]["success_top1_wrong"] is None
    assert table_seeds(3, 2) == [200000, 200001, 200002]


def test_showcase_constants_still_hold_on_the_rendered_image():
    """The recorded table: the shipped classifier on the rendered image says pot above mug."""
    from reground_ppl.loop.showcase import SHOWCASE_SEED, SHOWCASE_YAW, perceived_labels, perception_fits

    labels = perceived_labels(SHOWCASE_SEED, SHOWCASE_YAW)
    assert perception_fits(labels), labels
    assert math.isclose(SHOWCASE_YAW, math.pi / 3)


@pytest.mark.parametrize("argv,needle", [
    (["run", "--scene-seed", "-1", "pick up the ball"], "scene-seed"),
    (["run", "--objects", "40", "pick up the ball"], "objects"),
    (["run", "pick up the ball", "frobnicate the cup"], "frobnicate"),
    (["run", "--out", "/proc/nope/x", "pick up the ball"], "/proc/nope"),
    (["bench", "loop", "--tables", "0"], "tables"),
    (["bench", "loop", "--workers", "0"], "workers"),
    (["demo", "--out", "/proc/nope/x"], "/proc/nope"),
])
def test_bad_input_is_one_error_line(argv, needle, capsys):
    code = main(argv)
    assert code == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error:") and needle in err and err.count("\n") == 1


def test_the_serial_path_does_not_import_ray():
    import subprocess
    import sys

    code = ("import sys; import reground_ppl.loop.bench, reground_ppl.loop.session, reground_ppl.cli.bench_loop; "
            "from reground_ppl.cli import main; main(['bench', 'loop', '--tables', '0']); "
            "assert 'ray' not in sys.modules")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def _fake_rows(seeds):
    return [{"table_seed": s, "condition": c, "kind": "pick", "objects": 5, "instructions": "pick up the ball",
             "success": (s + k) % 3 != 0, "stage": None if (s + k) % 3 != 0 else "grasp_failed", "clarifications": 0,
             "seconds": 1.5, "top2": True, "top1_wrong": k == 1, "relabelled": ""}
            for s in seeds for k, c in enumerate(CONDITIONS)]


def test_chunks_merge_into_the_summary_of_the_whole(tmp_path, capsys):
    """A run in chunks (--first) merged with --merge: the same rows and summary as in one piece."""
    import json

    from reground_ppl.loop.bench import write_results

    whole = _fake_rows(range(6))
    for name, seeds in (("b", range(3, 6)), ("a", range(0, 3))):
        part = _fake_rows(seeds)
        write_results(str(tmp_path / name), part, {**summarise(part, 10.0), "seed": 0, "first": seeds[0]})
    out = tmp_path / "merged"
    assert main(["bench", "loop", "--merge", str(tmp_path / "b"), str(tmp_path / "a"), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert json.loads((out / "rows.json").read_text()) == whole
    expect = summarise(whole, 20.0)
    assert {k: doc[k] for k in expect} == expect and len(doc["chunks"]) == 2
    assert (out / "rows.csv").read_text().count("\n") == len(whole) + 1 and (out / "success.png").stat().st_size > 0
    # the same chunk twice: overlapping tables
    code = main(["bench", "loop", "--merge", str(tmp_path / "a"), str(tmp_path / "a"), "--out", str(tmp_path / "m2")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and "two chunks" in err and not (tmp_path / "m2").exists()


def test_merged_chunks_keep_their_task_set(tmp_path, capsys):
    """Chunks of an independent-task run merge into an independent-task summary; chunks of two
    task sets are refused."""
    import json

    from reground_ppl.loop.bench import write_results

    for name, seeds, tasks in (("a", range(0, 3), "independent"), ("b", range(3, 6), "independent"),
                               ("c", range(6, 9), "present")):
        part = _fake_rows(seeds)
        write_results(str(tmp_path / name), part, {**summarise(part, 10.0), "seed": 0, "first": seeds[0],
                                                   "tasks": tasks})
    assert main(["bench", "loop", "--merge", str(tmp_path / "a"), str(tmp_path / "b"), "--out",
                 str(tmp_path / "m"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tasks"] == "independent"
    code = main(["bench", "loop", "--merge", str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(tmp_path / "m2")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and "task sets" in err and not (tmp_path / "m2").exists()


@pytest.mark.parametrize("argv,needle", [
    (["bench", "loop", "--merge", "/nonexistent/chunk", "--out", "/tmp/x"], "/nonexistent/chunk"),
    (["bench", "loop", "--merge", "/tmp"], "--out"),
    (["bench", "loop", "--tables", "10", "--first", "99995"], "first"),
    (["bench", "loop", "--first", "-1"], "first"),
])
def test_bad_chunk_input_is_one_error_line(argv, needle, capsys):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error:") and needle in err and err.count("\n") == 1


def test_a_knock_during_an_earlier_instruction_is_the_failing_stage():
    """Loop table 293 (seed 0): the pick knocked a pot over, the next instruction's question was
    about the fallen 'box' — the first thing that went wrong is the knock."""
    from types import SimpleNamespace

    from reground_ppl.loop.bench import _stage
    from reground_ppl.loop.tasks import Task

    task = Task(293, "pick_place", ("pick up the ball", "put it left of the box"), "sim-1", "sim-3", "left of")
    match = {"sim-1": "ball-1", "sim-3": "box-1"}
    pick = SimpleNamespace(clarification=None, answer=None, revised={},
                           grounding={"steps": [{"action": "pick", "target": "ball-1"}]},
                           actions=[{"action": "pick", "executed": True}])
    ask = SimpleNamespace(clarification="Do you mean the purple box or the pink box?",
                          answer="Do you mean the purple box or the pink box?", revised={}, grounding=None, actions=[])
    poses = {"sim-1": (0.75, 0.0, 0.55, 0.0), "sim-3": (0.34, -0.06, 0.0, 0.0), "sim-6": (0.2, -0.32, 0.049, 0.0)}
    args = (task, [pick, ask], match, {"ball-1": "ball", "box-1": "box"}, False, poses)
    assert _stage(*args, [True]) == "disturbed"
    assert _stage(*args, [False]) == "clarification"
    assert _stage(*args) == "clarification"


def test_the_judges_read_a_rolled_ball_by_its_centre():
    """A ball resting on the table, rolled 70° about x: its frame (the bottom point, upright) reads
    2.0 cm up and 2.7 cm aside; the judges' poses give its centre less its radius — on the table,
    where it lies — and a box tipped onto its side still reads lifted (its frame is its base)."""
    import types
    from dataclasses import replace

    import numpy as np

    from reground_ppl.loop.bench import _poses
    from reground_ppl.perception.sim import World, make_object, p

    rng = np.random.default_rng(0)
    with World() as w:
        ball = replace(make_object("sim-1", "ball", rng), x=0.3, y=0.1, yaw=0.0)
        box = replace(make_object("sim-2", "box", rng), x=0.5, y=-0.1, yaw=0.0)
        for o in (ball, box):
            w.add(o)
        w.settle()
        r = ball.geometry.radius
        body = w.body("sim-1")
        centre, _ = p.getBasePositionAndOrientation(body, physicsClientId=w.client)
        p.resetBasePositionAndOrientation(body, centre, p.getQuaternionFromEuler([math.radians(70), 0, 0]),
                                          physicsClientId=w.client)
        hx, hy, hz = box.geometry.half_extents
        p.resetBasePositionAndOrientation(w.body("sim-2"), [0.5, -0.1, hy + 0.001],
                                          p.getQuaternionFromEuler([math.radians(90), 0, 0]), physicsClientId=w.client)
        w.step(0.05)
        frame = w.pose4("sim-1")
        got = _poses(types.SimpleNamespace(world=w))
    assert frame[2] > r * (1 - math.cos(math.radians(70))) - 0.003 and frame[2] > 0.015
    assert abs(got["sim-1"][2]) < 0.003 and math.hypot(got["sim-1"][0] - centre[0], got["sim-1"][1] - centre[1]) < 0.003
    assert got["sim-2"][2] > 0.02  # a box on its side: its base stands up
