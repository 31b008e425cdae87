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
the true object), the grasp, the place. The truth is read here only, never by the loop.

A one-instruction task is decided by all four conditions on one perceived table, and each
distinct decision (the commands it gives the robot) is carried out once: equal commands on the
same seeded world give the same final state, so conditions that agree share one physics run (a
condition's row still carries its own reasoning, and the seconds of the run it shares).
Two-instruction tasks run each condition from scratch.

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
from .tasks import Task, bench_table, make_task, satisfied

__all__ = ["CONDITIONS", "STAGES", "rollout", "run_bench", "summarise", "write_results", "table_seeds",
           "truth_matching"]

CONDITIONS = ("full", "perception_only", "paper_eq13", "oracle")
STAGES = ("parse", "perception_missed", "clarification", "no_referent", "wrong_relabel", "wrong_referent",
          "grasp_failed", "place_failed")
MAX_TABLES = 10_000
_CACHE: dict[str, object] = {}


def table_seeds(tables: int, seed: int) -> list[int]:
    """The tables of a run: ``seed·100000 + k`` for ``k < tables`` (disjoint runs for seeds)."""
    return [int(seed) * 100_000 + k for k in range(int(tables))]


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
    """What a decision makes the robot do: equal keys, equal physics (the world is deterministic)."""
    if report.answer is not None:
        return "answer"
    steps = [{k: v for k, v in s.items() if k in ("action", "target", "object", "reference", "relation", "position")}
             for s in report.grounding["steps"]]
    return json.dumps(steps, sort_keys=True)


def _table_rows(table_seed: int, objects, task: Task, conditions: tuple[str, ...], frames: int) -> list[dict]:
    """Every condition on one table. A one-instruction task is decided by every condition on one
    perceived table; each distinct decision is then carried out once (on a fresh, identical world
    after the first), since equal commands on the same seeded world give the same final state.
    Two-instruction tasks run each condition's loop from scratch."""
    t0 = time.perf_counter()
    base = _build(table_seed, objects, frames)
    build_seconds = time.perf_counter() - t0
    match = truth_matching(base)
    category = {o.id: o.category for o in objects}
    truth_cat = {aid: category[sid] for sid, aid in match.items()}
    labels0 = {sid: base.anchoring.anchors[aid].labels() for sid, aid in match.items()}
    rows = []
    try:
        if len(task.instructions) == 1:
            decisions, parse_failed = {}, False
            for c in conditions:
                _setup(base, c, truth_cat)
                try:
                    decisions[c] = base.decide(task.instructions[0])
                except ParseError:
                    parse_failed = True
            decide_seconds = {c: r.wall_seconds for c, r in decisions.items()}
            outcomes: dict[str, tuple] = {}
            for c in conditions:
                if parse_failed:
                    rows.append(_row(table_seed, c, objects, task, [], match, truth_cat, labels0, True, False,
                                     build_seconds))
                    continue
                report = decisions[c]
                key = _decision_key(report)
                if key not in outcomes:
                    t1 = time.perf_counter()
                    loop = base if not outcomes else _build(table_seed, objects, frames)
                    _setup(loop, c, truth_cat)
                    loop.execute(report)
                    poses = {i: loop.world.pose4(i) for i in loop.world.objects}
                    outcomes[key] = (report.actions, poses, time.perf_counter() - t1)
                    if loop is not base:
                        loop.close()
                actions, poses, seconds = outcomes[key]
                report.actions = actions
                rows.append(_row(table_seed, c, objects, task, [report], match, truth_cat, labels0, False,
                                 satisfied(task, poses), build_seconds + decide_seconds[c] + seconds))
            return rows
        for k, c in enumerate(conditions):
            t1 = time.perf_counter()
            loop = base if k == 0 else _build(table_seed, objects, frames)
            _setup(loop, c, truth_cat)
            reports, parse_failed = [], False
            try:
                for text in task.instructions:
                    reports.append(loop.tell(text))
            except ParseError:
                parse_failed = True
            poses = {i: loop.world.pose4(i) for i in loop.world.objects}
            if loop is not base:
                loop.close()
            rows.append(_row(table_seed, c, objects, task, reports, match, truth_cat, labels0, parse_failed,
                             satisfied(task, poses), time.perf_counter() - t1 + (build_seconds if k == 0 else 0.0)))
        return rows
    finally:
        base.close()


def _row(table_seed, condition, objects, task, reports, match, truth_cat, labels0, parse_failed, success,
         seconds) -> dict:
    category = {o.id: o.category for o in objects}
    top = {sid: list(labels0.get(sid, {})) for sid in task.named}
    return {
        "table_seed": table_seed, "condition": condition, "kind": task.kind, "objects": len(objects),
        "instructions": " | ".join(task.instructions), "success": bool(success),
        "stage": None if success else _stage(task, reports, match, truth_cat, parse_failed),
        "clarifications": sum(r.clarification is not None for r in reports),
        "seconds": round(seconds, 3),
        "top2": all(category[s] in top[s][:2] for s in task.named),
        "top1_wrong": any(not top[s] or top[s][0] != category[s] for s in task.named),
        "relabelled": ";".join(f"{a}:{v['before']}->{v['after']}" for r in reports for a, v in r.revised.items()
                               if v["before"] != v["after"]),
    }


def _stage(task: Task, reports, match: dict[str, str], truth_cat: dict[str, str], parse_failed: bool) -> str:
    """The first stage that went wrong, instruction by instruction (see the module docstring)."""
    if parse_failed:
        return "parse"
    if any(s not in match for s in task.named):
        return "perception_missed"
    want_target, want_ref = match.get(task.target), match.get(task.reference) if task.reference else None
    for r in reports:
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
    return "place_failed" if task.reference is not None else "grasp_failed"


def rollout(table_seed: int, conditions: Iterable[str] = CONDITIONS, frames: int = 3) -> list[dict]:
    """Every condition on one table: one row each (a pure function of ``table_seed``)."""
    objects = bench_table(table_seed)
    task = make_task(table_seed, objects)
    if task is None:
        return []
    return _table_rows(table_seed, objects, task, tuple(conditions), frames)


def _ray_rollout(table_seed: int, conditions: tuple[str, ...], frames: int) -> list[dict]:
    return rollout(table_seed, conditions, frames)


def run_bench(tables: int = 300, seed: int = 0, workers: int = 1, address: str | None = None,
              conditions: tuple[str, ...] = CONDITIONS, frames: int = 3,
              progress: Callable[[int, int], None] | None = None,
              on_rows: Callable[[int, list[dict]], None] | None = None) -> list[dict]:
    """All rows of a run, in table order. ``workers > 1`` or an ``address`` runs on Ray.
    ``on_rows(k, rows)`` is called as each table's rows arrive (to keep partial results)."""
    if not 1 <= int(tables) <= MAX_TABLES:
        raise SimulationError(f"tables: {tables} is outside 1..{MAX_TABLES}")
    if not 1 <= int(workers) <= 256:
        raise SimulationError(f"workers: {workers} is outside 1..256")
    if not 0 <= int(seed) <= 40_000:
        raise SimulationError(f"seed: {seed} is outside 0..40000")
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise SimulationError(f"condition: {unknown[0]!r} is not one of {', '.join(CONDITIONS)}")
    seeds = table_seeds(tables, seed)
    rows: list[dict] = []
    if workers == 1 and address is None:
        for k, s in enumerate(seeds):
            rows.extend(rollout(s, conditions, frames))
            if on_rows:
                on_rows(k, rows[-len(conditions):])
            if progress:
                progress(k + 1, len(seeds))
        return rows
    import ray  # only here: the serial path never imports it

    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        if address is None:
            kwargs["num_cpus"] = int(workers)
        ray.init(address=address, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_ray_rollout)
        pending = {remote.remote(s, tuple(conditions), frames): k for k, s in enumerate(seeds)}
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
        }
    if wall_seconds is not None:
        out["wall_seconds"] = round(wall_seconds, 1)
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
    """``rows.csv``, ``summary.json`` and ``success.png`` into ``out``, all together or none."""
    from ..files import output_dir

    with output_dir(out) as tmp:
        (tmp / "rows.csv").write_text(rows_csv(rows), encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        bar_chart(summary, str(tmp / "success.png"))
    return [os.path.join(out, n) for n in ("rows.csv", "summary.json", "success.png")]

