r"""The closed-loop benchmark: seeded tables, instructions from truth, four conditions, on Ray.

For each table seed (:func:`~.tasks.bench_table`, :func:`~.tasks.make_task`) one **rollout**
(:func:`rollout`) runs the task's instructions through a fresh :class:`~.loop.ClosedLoop` once per
condition, on the same table:

* ``full`` — the system: posterior over labellings with perception priors (``auto``), questions,
  belief revision;
* ``perception_only`` — perception's top-1 labels, grounded directly, no relabelling;
* ``paper_eq13`` — the paper's Eq. 13 in place of the posterior;
* ``oracle`` — the full system with the true categories as perception (one-hot labels on the
  anchors matched to the objects): what is left is the grounder's and the arm's share.

Success is :func:`~.tasks.satisfied` on the simulator's final poses. A failure is put down to the
first stage that went wrong (:data:`STAGES`): the parse, perception missing a named object, a
question asked, no referent found, a wrong relabel (an anchor revised to a label that is not its
object's category), a wrong referent (the grounding names another anchor than the one matched to
the true object), the grasp, the place, another object disturbed (knocked over or off the
table while the commands were carried out). The truth is read here only, never by the loop.

The conditions share what is equal (:func:`_table_rows`): all decide on one built and perceived
table, each with its own beliefs, and each distinct decision (the commands it gives the robot on
the scene the arm reads) is carried out once — equal commands on the same seeded world give the
same final state — so conditions that agree share one physics run (a condition's row still carries
its own reasoning and revisions, and the seconds of the run it shares); a disagreement continues on
a fresh loop replayed to the shared state. A row equals the row of that condition rolled out alone
(tested).

Rollouts are independent and a pure function of their seed, so :func:`run_bench` maps them
serially or on Ray (``ray.init()`` locally, ``address`` for a cluster; one CPU per task) and gets
identical rows either way; the serial path never imports ray.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from typing import Callable, Iterable

import numpy as np

from ..errors import ParseError, SimulationError
from .chunks import merge_chunks, read_chunk
from .loop import replay_beliefs
from .tasks import OFF_TABLE, Task, bench_table, knocked, make_task, satisfied, visible_ids

__all__ = ["CONDITIONS", "TASK_SETS", "STAGES", "rollout", "run_bench", "summarise", "write_results", "table_seeds",
           "truth_matching", "merge_results", "read_chunk"]

CONDITIONS = ("full", "perception_only", "paper_eq13", "oracle")
TASK_SETS = ("present", "independent")  # loop/tasks.py's tasks, or loop/independent.py's
STAGES = ("parse", "perception_missed", "clarification", "no_referent", "wrong_relabel", "wrong_referent",
          "grasp_failed", "place_failed", "disturbed")
MAX_TABLES = 10_000
_CACHE: dict[str, object] = {}


def table_seeds(tables: int, seed: int, first: int = 0) -> list[int]:
    """The tables of a run: ``seed·100000 + first + k`` for ``k < tables`` (disjoint runs for
    seeds; consecutive chunks of one run for ``first`` = 0, N, 2N, …)."""
    return [int(seed) * 100_000 + int(first) + k for k in range(int(tables))]


def _resources():
    """The perceiver and grounder, loaded once per process (each Ray worker has its own)."""
    if not _CACHE:
        import torch

        from ..grounding.weights import load_grounder
        from ..perception.pipeline import Perceiver

        torch.set_num_threads(1)
        _CACHE["perceiver"] = Perceiver()
        _CACHE["grounder"] = load_grounder()
    return _CACHE["perceiver"], _CACHE["grounder"]


def truth_matching(loop) -> dict[str, str]:
    """Evaluation only: simulated object id → the anchor its pixels were assigned to last frame."""
    from ..perception.pipeline import truth_of

    frame, step = loop.last_frame, loop.last_step
    out: dict[str, str] = {}
    for o, aid in zip(loop.last_observations, step.assignment if step else []):
        i = truth_of(o.mask, frame.truth)
        if i is not None and aid in loop.anchoring.anchors and frame.objects[i].id not in out:
            out[frame.objects[i].id] = aid
    return out


def _build(table_seed: int, objects, frames: int):
    """A fresh world with the table settled, the robot parked, the loop perceiving it once."""
    from ..action import Robot
    from ..perception.sim import World
    from .loop import ClosedLoop, arm_config

    perceiver, grounder = _resources()
    world = World(perceiver.camera, noise_seed=table_seed)
    for o in objects:
        world.add(o)
    world.settle()
    robot = Robot(world, arm_config(), seed=table_seed)
    loop = ClosedLoop(world, robot, perceiver, grounder, frames=frames, seed=table_seed)
    loop.perceive()
    return loop


def _setup(loop, condition: str, truth_cat: dict[str, str]) -> None:
    def oracle(loop, scene):  # the true category as perception, on the anchors matched to objects
        return scene.with_labels({aid: {truth_cat[aid]: 1.0} for aid in scene.ids if aid in truth_cat})

    loop.configure({"oracle": "full"}.get(condition, condition), oracle if condition == "oracle" else None)


def _decision_key(report) -> str:
    """What a decision makes the robot do, and everything of the scene the arm reads (the anchors'
    ids, positions and shape words; the acted-on anchor's label): equal keys on equal worlds give
    equal worlds after (the world and the arm are deterministic)."""
    if report.answer is not None:
        return "answer"
    steps = [{k: v for k, v in s.items() if k in ("action", "target", "object", "reference", "relation", "position")}
             for s in report.grounding["steps"]]
    # the arm plans a grasp from the held anchor's label too (a rim for a vessel, a neck for a bottle)
    scene = {a.id: a for a in getattr(report, "_scene").anchors}
    for st in steps:
        aid = st.get("target") or st.get("object")
        if aid in report.revised:
            st["label"] = report.revised[aid]["after"]
        elif aid in scene:
            st["label"] = scene[aid].top_label
    shapes = {a.id: max(a.attribute("shape").items(), key=lambda kv: kv[1])[0] if a.attribute("shape") else None
              for a in scene.values()}
    doc: dict = {"steps": steps, "anchors": [[i, list(a.position), shapes[i]] for i, a in sorted(scene.items())]}
    return json.dumps(doc, sort_keys=True)


def _copy_beliefs(anchoring):
    """An independent copy of an anchoring system's state (its learned matcher shared, not copied)."""
    import copy

    return copy.deepcopy(anchoring, {id(anchoring.match): anchoring.match})


def _in_hand(loop, sid: str) -> bool:
    """Evaluation only: whether the arm (its fingers) touches simulated object ``sid`` (held, or hooked)."""
    from ..perception.sim import p

    world = loop.world
    if sid not in world.objects:
        return False
    return bool(p.getContactPoints(loop.robot.arm.body, world.body(sid), physicsClientId=world.client))


def _poses(loop) -> dict:
    """Each object's ``(x, y, z, yaw)`` as the judges read it: its frame (the footprint's centre,
    at its base). A sphere's frame is its bottom point only while it has not rolled: rolled by θ,
    that point turns up its side to r(1 − cos θ) and r·sin θ aside (present table 106: a ball set
    down behind a bowl, rolled ~70°, read 2.1 cm "lifted" off the table it rests on) — a sphere is
    given by its centre, less its radius in z."""
    world, out = loop.world, {}
    for i, obj in world.objects.items():
        x, y, z, yaw = world.pose4(i)
        if obj.geometry.kind == "sphere":
            pos, R = world.pose(i)
            r = float(obj.geometry.radius)
            c = pos + R @ np.array([0.0, 0.0, r])
            x, y, z = float(c[0]), float(c[1]), float(c[2]) - r
        out[i] = (x, y, z, yaw)
    return out


def _replay(table_seed: int, objects, frames: int, history: list[str], condition: str, truth_cat: dict):
    """A fresh loop brought to the state a branch shares: the table built again and the earlier
    instructions decided and carried out again under one of the branch's conditions."""
    loop = _build(table_seed, objects, frames)
    _setup(loop, condition, truth_cat)
    for text in history:
        loop.execute(loop.decide(text))
    return loop


def _table_rows(table_seed: int, objects, task: Task, conditions: tuple[str, ...], frames: int, base,
                build_seconds: float, judge: Callable | None = None, knock: Callable | None = None) -> list[dict]:
    """Every condition on one table, sharing what is equal.

    The conditions start on one built and perceived table. Each condition keeps its own beliefs
    (a copy of the anchoring system: revisions differ between conditions), the world is shared. At
    each instruction every condition of a branch (conditions whose physical histories are equal)
    decides on the branch's world with its own beliefs; the conditions whose decisions agree — the
    same commands to the robot, the same scene as the arm reads it (:func:`_decision_key`) — stay
    one branch and their decision is carried out once, the others' beliefs brought through the same
    execution (:func:`~.loop.replay_beliefs`: their own revisions, the same frames); a disagreement
    splits the branch, and each new branch continues on a fresh loop replayed to the shared state
    (:func:`_replay`; its decision is checked to be the one taken on the original). Equal commands on
    equal deterministic worlds give equal final worlds, so each condition's row is the one a rollout
    of it alone gives (``tests/test_loop.py`` compares both). The table is perceived again only before a
    later instruction; success is judged on the simulator's state: ``judge(task, poses)`` (default
    :func:`~.tasks.satisfied`), another object disturbed by ``knock(task, poses)`` (default
    :func:`~.tasks.knocked`). ``base`` is the built table (closed here)."""
    judge = judge or satisfied
    knock = knock or knocked
    match = truth_matching(base)
    category = {o.id: o.category for o in objects}
    truth_cat = {aid: category[sid] for sid, aid in match.items()}
    labels0 = {sid: base.anchoring.anchors[aid].labels() for sid, aid in match.items()}
    reports: dict[str, list] = {c: [] for c in conditions}
    seconds = {c: build_seconds for c in conditions}
    knocks: dict[str, list[bool]] = {c: [] for c in conditions}  # another object knocked, per instruction
    final: dict[str, dict] = {}
    in_hand: dict[str, bool] = {}  # the target touched by the fingers at the end (truth)
    parse_failed: set[str] = set()
    opened = [base]
    beliefs = {c: base.anchoring for c in conditions}
    if len(task.instructions) > 1:  # later instructions read the beliefs the earlier ones revised
        beliefs.update({c: _copy_beliefs(base.anchoring) for c in conditions[1:]})
    try:
        branches = [(base, list(conditions))]
        for k, text in enumerate(task.instructions):
            last = k == len(task.instructions) - 1
            following = []
            for loop, conds in branches:
                decided = {}
                try:
                    for c in conds:
                        loop.anchoring = beliefs[c]
                        _setup(loop, c, truth_cat)
                        decided[c] = loop.decide(text)
                except ParseError:  # the parse does not depend on the condition
                    parse_failed.update(conds)
                    final.update({c: _poses(loop) for c in conds})
                    continue
                split: dict[str, list[str]] = {}
                for c in conds:
                    split.setdefault(_decision_key(decided[c]), []).append(c)
                # the other branches' loops are replayed before this one acts
                targets = [(loop, decided[split_conds[0]]) for split_conds in list(split.values())[:1]]
                for key, split_conds in list(split.items())[1:]:
                    fresh = _replay(table_seed, objects, frames, list(task.instructions[:k]), split_conds[0], truth_cat)
                    opened.append(fresh)
                    beliefs[split_conds[0]] = fresh.anchoring
                    _setup(fresh, split_conds[0], truth_cat)
                    again = fresh.decide(text)
                    if _decision_key(again) != key:
                        raise SimulationError(f"table {table_seed}: a replayed loop decided otherwise ({text!r})")
                    targets.append((fresh, again))
                for (target, report), split_conds in zip(targets, split.values()):
                    t1 = time.perf_counter()
                    target.anchoring = beliefs[split_conds[0]]
                    _setup(target, split_conds[0], truth_cat)
                    target.belief_log = [] if not last else None
                    target.execute(report, perceive=not last)
                    for c in split_conds[1:]:
                        if not last:
                            replay_beliefs(beliefs[c], decided[c].revised, target.belief_log)
                    target.belief_log = None
                    acted = time.perf_counter() - t1
                    poses = _poses(target)  # one world for the branch's conditions
                    for c in split_conds:
                        mine = decided[c]
                        mine.actions, mine.held, mine.anchors = report.actions, report.held, report.anchors
                        reports[c].append(mine)
                        # the acting condition's report timed the execution; the others add it
                        seconds[c] += mine.wall_seconds + (0.0 if mine is report else acted)
                        if last:
                            final[c] = dict(poses)
                            in_hand[c] = _in_hand(target, task.target)
                        else:
                            knocks[c].append(bool(knock(task, poses)))
                    if not last:
                        following.append((target, split_conds))
            branches = following
        return [_row(table_seed, c, objects, task, reports[c], match, truth_cat, labels0, c in parse_failed,
                     c not in parse_failed and judge(task, final[c]), seconds[c], final[c], knocks[c], knock,
                     in_hand.get(c, False))
                for c in conditions]
    finally:
        for loop in opened:
            loop.close()


def _row(table_seed, condition, objects, task, reports, match, truth_cat, labels0, parse_failed, success,
         seconds, poses, knocks=(), knock=knocked, in_hand: bool = False) -> dict:
    category = {o.id: o.category for o in objects}
    top = {sid: list(labels0.get(sid, {})) for sid in task.named}
    # a place task that ends with the target in the fingers (truth: in contact with a finger), and
    # whether the robot said why (an answer, a refused action, a put-down it reported)
    holding = task.reference is not None and in_hand
    said = any(r.answer is not None or any(not a["executed"] and a.get("reason") for a in r.actions)
               for r in reports)
    return {
        "table_seed": table_seed, "condition": condition, "kind": task.kind, "objects": len(objects),
        "instructions": " | ".join(task.instructions), "success": bool(success),
        "stage": None if success else _stage(task, reports, match, truth_cat, parse_failed, poses, knocks, knock),
        "clarifications": sum(r.clarification is not None for r in reports),
        "seconds": round(seconds, 3),
        "top2": all(category[s] in top[s][:2] for s in task.named),
        "top1_wrong": any(not top[s] or top[s][0] != category[s] for s in task.named),
        "relabelled": ";".join(f"{a}:{v['before']}->{v['after']}" for r in reports for a, v in r.revised.items()
                               if v["before"] != v["after"]),
        "ends_holding": bool(holding), "ends_holding_unexplained": bool(holding and not said),
        "off_table": sum(p[2] < OFF_TABLE for p in poses.values()),
        "attempts": sum(len(a.get("attempts", ())) or 1 for r in reports for a in r.actions if a["action"] == "pick"),
    }


def _stage(task: Task, reports, match: dict[str, str], truth_cat: dict[str, str], parse_failed: bool,
           poses: dict, knocks=(), knock=knocked) -> str:
    """The first stage that went wrong, instruction by instruction (see the module docstring):
    ``disturbed`` as soon as an instruction's execution left another object off the table top
    (``knocks[k]``, :func:`~.tasks.knocked` after instruction ``k`` — a pick that knocks a pot over
    is that, not the question the next instruction then raises about the fallen "box"); when every
    command was carried out, ``disturbed`` if another object ended so, else the grasp or the place
    missed."""
    if parse_failed:
        return "parse"
    if any(s not in match for s in task.named):
        return "perception_missed"
    want_target, want_ref = match.get(task.target), match.get(task.reference) if task.reference else None
    for k, r in enumerate(reports):
        if r.clarification is not None:
            return "clarification"
        if r.answer is not None:
            return "no_referent"
        for aid, v in r.revised.items():
            if v["before"] != v["after"] and truth_cat.get(aid) not in (None, v["after"]):
                return "wrong_relabel"
        for step in (r.grounding or {}).get("steps", []):
            if step["action"] == "pick" and step.get("target") != want_target:
                return "wrong_referent"
            if step["action"] == "place" and (step.get("object") != want_target or step.get("reference") != want_ref):
                return "wrong_referent"
        for a in r.actions:
            if not a["executed"]:
                return "grasp_failed" if a["action"] == "pick" else "place_failed"
        if k < len(knocks) and knocks[k]:
            return "disturbed"
    if knock(task, poses):
        return "disturbed"
    return "place_failed" if task.reference is not None else "grasp_failed"


def rollout(table_seed: int, conditions: Iterable[str] = CONDITIONS, frames: int = 3,
            tasks: str = "present") -> list[dict]:
    """Every condition on one table: one row each (a pure function of ``table_seed``). The task
    names only objects in the camera's view of the built table (:func:`~.tasks.visible_ids`).
    ``tasks``: :data:`TASK_SETS` — ``present`` (:func:`~.tasks.bench_table`,
    :func:`~.tasks.make_task`, :func:`~.tasks.satisfied`) or ``independent``
    (:mod:`.independent`: a person's tasks on ``random_scene`` tables, judged by
    :func:`~.independent.judge`, another object moved > 2 cm counting as disturbed)."""
    if tasks not in TASK_SETS:
        raise SimulationError(f"tasks: expected one of {', '.join(TASK_SETS)}, got {tasks!r}")
    if tasks == "independent":
        from . import independent as ind

        objects = ind.independent_table(table_seed)
    else:
        objects = bench_table(table_seed)
    t0 = time.perf_counter()
    base = _build(table_seed, objects, frames)
    build_seconds = time.perf_counter() - t0
    judge = knock = None
    if tasks == "independent":
        start = _poses(base)
        task = ind.independent_task(table_seed, objects, visible_ids(base.last_frame))
        judge = lambda task, poses: ind.judge(task, objects, start, poses)  # noqa: E731
        knock = lambda task, poses: ind.moved_objects(task, start, poses)  # noqa: E731
    else:
        task = make_task(table_seed, objects, visible_ids(base.last_frame))
    if task is None:
        base.close()
        return []
    rows = _table_rows(table_seed, objects, task, tuple(conditions), frames, base, build_seconds, judge, knock)
    if tasks != "present":
        for r in rows:
            r["tasks"] = tasks
    return rows


def _ray_rollout(table_seed: int, conditions: tuple[str, ...], frames: int, tasks: str = "present") -> list[dict]:
    return rollout(table_seed, conditions, frames, tasks)


def run_bench(tables: int = 300, seed: int = 0, workers: int = 1, address: str | None = None,
              conditions: tuple[str, ...] = CONDITIONS, frames: int = 3,
              progress: Callable[[int, int], None] | None = None,
              on_rows: Callable[[int, list[dict]], None] | None = None, first: int = 0,
              tasks: str = "present") -> list[dict]:
    """All rows of a run, in table order. ``workers > 1`` or an ``address`` runs on Ray.
    ``on_rows(k, rows)`` is called as each table's rows arrive (to keep partial results);
    ``tasks`` picks the task set (:func:`rollout`)."""
    if tasks not in TASK_SETS:
        raise SimulationError(f"tasks: expected one of {', '.join(TASK_SETS)}, got {tasks!r}")
    if not 1 <= int(tables) <= MAX_TABLES:
        raise SimulationError(f"tables: {tables} is outside 1..{MAX_TABLES}")
    if not 1 <= int(workers) <= 256:
        raise SimulationError(f"workers: {workers} is outside 1..256")
    if not 0 <= int(seed) <= 40_000:
        raise SimulationError(f"seed: {seed} is outside 0..40000")
    if not 0 <= int(first) <= 100_000 - int(tables):
        raise SimulationError(f"first: {first} is outside 0..{100_000 - int(tables)} (tables of a seed: 100000)")
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise SimulationError(f"condition: {unknown[0]!r} is not one of {', '.join(CONDITIONS)}")
    seeds = table_seeds(tables, seed, first)
    rows: list[dict] = []
    if workers == 1 and address is None:
        for k, s in enumerate(seeds):
            table = rollout(s, conditions, frames, tasks)
            rows.extend(table)
            if on_rows:
                on_rows(k, table)
            if progress:
                progress(k + 1, len(seeds))
        return rows
    import ray  # only here: the serial path never imports it

    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        if address is None:
            kwargs["num_cpus"] = int(workers)
            # Ray starts its workers at niceness 15: on a shared machine they then starve behind
            # every other process; a local run's rollouts run at the driver's own priority
            kwargs["_system_config"] = {"worker_niceness": 0}
        ray.init(address=address, **kwargs)
        started = True
    try:
        # a worker process is replaced after 50 tables: its memory stays bounded whatever a
        # library keeps per table (the loop closes every physics client it opens)
        remote = ray.remote(num_cpus=1, max_calls=50)(_ray_rollout)
        pending = {remote.remote(s, tuple(conditions), frames, tasks): k for k, s in enumerate(seeds)}
        results: dict[int, list[dict]] = {}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                k = pending.pop(ref)
                results[k] = ray.get(ref)
                if on_rows:
                    on_rows(k, results[k])
            if progress:
                progress(len(results), len(seeds))
        for k in range(len(seeds)):
            rows.extend(results[k])
    finally:
        if started:
            ray.shutdown()
    return rows


def _rate(rows: list[dict]) -> float | None:
    return None if not rows else round(sum(r["success"] for r in rows) / len(rows), 4)


def summarise(rows: list[dict], wall_seconds: float | None = None) -> dict:
    """``bench loop --json``: per condition success, tasks, failures by stage, clarifications,
    seconds per task; ``success_top2`` / ``success_top1_wrong`` on the subsets of tasks."""
    out: dict = {"tables": len({r["table_seed"] for r in rows}), "conditions": list(CONDITIONS)}
    for c in CONDITIONS:
        rs = [r for r in rows if r["condition"] == c]
        failures = {s: sum(r["stage"] == s for r in rs) for s in STAGES}
        out[c] = {
            "success": _rate(rs), "tasks": len(rs), "failures": failures,
            "clarifications": sum(r["clarifications"] for r in rs),
            "seconds_per_task": round(float(np.mean([r["seconds"] for r in rs])), 3) if rs else None,
            "success_top2": _rate([r for r in rs if r["top2"]]), "tasks_top2": sum(r["top2"] for r in rs),
            "success_top1_wrong": _rate([r for r in rs if r["top1_wrong"]]),
            "tasks_top1_wrong": sum(r["top1_wrong"] for r in rs),
            "by_kind": {k: _rate([r for r in rs if r["kind"] == k]) for k in sorted({r["kind"] for r in rs})},
            # place tasks ending with the target held in the air (and of those, without a word why);
            # objects below the table top at the end; pick attempts in all
            "ends_holding": sum(bool(r.get("ends_holding")) for r in rs),
            "ends_holding_unexplained": sum(bool(r.get("ends_holding_unexplained")) for r in rs),
            "off_table": sum(int(r.get("off_table", 0)) for r in rs),
            "pick_attempts": sum(int(r.get("attempts", 0)) for r in rs),
        }
    if wall_seconds is not None:
        out["wall_seconds"] = round(wall_seconds, 1)
        out["wall_seconds_per_table"] = round(wall_seconds / out["tables"], 2) if out["tables"] else None
    return out


COLUMNS = ("table_seed", "condition", "kind", "objects", "instructions", "success", "stage", "clarifications",
           "seconds", "top2", "top1_wrong", "relabelled")


def rows_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    return buf.getvalue()


def bar_chart(summary: dict, path: str) -> None:
    """Success per condition (all tasks, top-2 subset, top-1-wrong subset) and the failure split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(CONDITIONS))
    for k, (key, name) in enumerate((("success", "all tasks"), ("success_top2", "true labels in top-2"),
                                     ("success_top1_wrong", "perception's top-1 wrong"))):
        vals = [100 * (summary[c][key] or 0.0) for c in CONDITIONS]
        ax.bar(x + (k - 1) * 0.27, vals, 0.27, label=name)
    ax.set_xticks(x, CONDITIONS)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"closed loop, {summary['tables']} tables")
    ax.legend(loc="lower right", fontsize=8)
    bottom = np.zeros(len(CONDITIONS))
    for s in STAGES:
        vals = np.array([summary[c]["failures"][s] for c in CONDITIONS], dtype=float)
        bx.bar(x, vals, 0.6, bottom=bottom, label=s)
        bottom += vals
    bx.set_xticks(x, CONDITIONS)
    bx.set_ylabel("failed tasks")
    bx.set_title("failures by stage")
    bx.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    from ..files import atomic_write

    atomic_write(path, buf.getvalue())


def write_results(out: str, rows: list[dict], summary: dict) -> list[str]:
    """``rows.csv`` (and ``rows.json``, the same rows for :func:`merge_results`), ``summary.json``
    and ``success.png`` into ``out``, all together or none."""
    from ..files import output_dir

    with output_dir(out) as tmp:
        (tmp / "rows.csv").write_text(rows_csv(rows), encoding="utf-8")
        (tmp / "rows.json").write_text(json.dumps(rows, allow_nan=False) + "\n", encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        bar_chart(summary, str(tmp / "success.png"))
    return [os.path.join(out, n) for n in ("rows.csv", "rows.json", "summary.json", "success.png")]


def merge_results(dirs: list[str]) -> tuple[list[dict], dict]:
    """The rows and summary of one run from the result folders of its chunks (``--first``): rows
    in table order, the wall seconds summed, each chunk's tables and seconds listed. Chunks must
    be of one run seed and must not overlap."""
    order = {c: k for k, c in enumerate(CONDITIONS)}
    rows, chunks = merge_chunks(
        dirs, "bench loop", "benchmark rows", COLUMNS, ("seed", "first", "tables", "wall_seconds", "workers", "tasks"),
        {"seed": "the chunks come from different run seeds {values}",
         "tasks": "the chunks come from different task sets {values}"},
        lambda r: (r["table_seed"], r["condition"]), lambda k: f"table {k[0]} ({k[1]})",
        lambda r: (r["table_seed"], order.get(r["condition"], len(order))))
    wall = sum(float(c["wall_seconds"] or 0.0) for c in chunks)
    summary = summarise(rows, wall)
    summary.update({"seed": chunks[0]["seed"] if chunks else None, "chunks": chunks})
    if chunks and chunks[0]["tasks"] is not None:
        summary["tasks"] = chunks[0]["tasks"]
    if len({c["workers"] for c in chunks}) == 1 and chunks[0]["workers"] is not None:
        summary["workers"] = chunks[0]["workers"]
    return rows, summary

