r"""The closed loop on LIBERO: task ``i`` × init state ``j`` of a suite, judged by the environment.

One **episode** (:func:`episode`) is LIBERO's protocol with zero demonstrations: the environment
starts from the task's ``j``-th fixed init state (:class:`~reground_ppl.perception.libero.LiberoWorld`,
the objects let settle for LIBERO's 10 no-op steps); the arm parks out of the camera's box; the
:class:`~reground_ppl.loop.loop.ClosedLoop` perceives the agentview RGB-D frame, is told the task's instruction,
reasons and acts with LIBERO's Panda through its own controller
(:class:`~reground_ppl.action.libero.LiberoArm`) within the suite's step limit, then parks and
looks again: a place whose object is not seen at its spot is reported not done (the row's
action says what the robot sensed). Success is the environment's own goal check
(``_check_success`` over the BDDL goal) at any step of the episode.

Conditions (as :mod:`reground_ppl.loop.bench`'s): ``full`` — the posterior with the perception's priors;
``perception_only`` — perception's top-1 labels, no relabelling; ``oracle`` — the true categories as
perception (one-hot labels on the anchors matched to the objects, from the segmentation render:
what is left is the parse's, the grounder's and the arm's share). ``full`` and ``perception_only``
need the LIBERO classifier (``models/libero_classifier.safetensors``); without it they are refused.

A failure is put down to the first stage that went wrong (:data:`STAGES`): the parse; perception
(an object the goal names not perceived); a question asked; no referent (also when a module the
program needs cannot run: the row's ``error`` says which); a wrong referent (the
pick names another anchor than the one matched to the goal's object); the grasp; the place; the
goal not reached after every command was carried out. The truth (the segmentation render, the
goal's object names) is read here only, to judge and for the oracle, never by the loop.

Each condition runs its own episode from the init state, so a row is a pure function of
``(suite, task, init, condition)`` (the simulator, the renderer and every seeded step are
deterministic; tested).
"""

from __future__ import annotations

import os
import time
from typing import Iterable

from ..errors import ParseError, ProgramError, SimulationError

__all__ = ["CONDITIONS", "STAGES", "TOP_K", "episode", "task_rows", "check_conditions", "check_request", "run_libero",
           "summarise", "LIBERO_MODEL"]

CONDITIONS = ("full", "perception_only", "oracle")
STAGES = ("parse", "perception", "clarification", "no_referent", "wrong_referent", "grasp", "place", "goal")
LIBERO_MODEL = "libero_classifier.safetensors"
# the reasoning enumerates every candidate label the anchoring keeps (its rule lists 1–3): the
# LIBERO classifier, less sure than the table's, often ranks the true category third (the milk:
# ketchup 0.44, orange juice 0.15, milk 0.13), where two candidates would leave "the milk" no referent
TOP_K = 3
_CACHE: dict[str, object] = {}


def _vocabulary_nouns() -> frozenset[str]:
    from ..vocabulary import vocabulary

    return frozenset(vocabulary().categories)


def _libero_model():
    """The LIBERO classifier shipped in models/, or None."""
    if "model" not in _CACHE:
        from ..perception.classifier import load_classifier
        from ..resources import models_dir

        path = os.path.join(models_dir(), LIBERO_MODEL)
        _CACHE["model"] = load_classifier(path) if os.path.exists(path) else None
    return _CACHE["model"]


def check_conditions(conditions: Iterable[str]) -> tuple[str, ...]:
    """The conditions, validated (:class:`SimulationError` names the fault)."""
    out = tuple(conditions)
    for c in out:
        if c not in CONDITIONS:
            raise SimulationError(f"condition {c!r}: expected one of {', '.join(CONDITIONS)}")
    if not out:
        raise SimulationError("conditions: at least one is needed")
    if any(c != "oracle" for c in out) and _libero_model() is None:
        raise SimulationError(f"conditions {', '.join(c for c in out if c != 'oracle')} need the LIBERO classifier "
                              f"models/{LIBERO_MODEL}; train it with `reground train --model libero-classifier` "
                              "or run --conditions oracle")
    return out


def _resources():
    """The grounder (with the forms' modules), the parser and the perception model, loaded once
    per process, before any episode's decision is timed."""
    if "grounder" not in _CACHE:
        import torch

        from ..grounding.weights import load_grounder
        from ..language import parse_instruction
        from ..perception.classifier import default_model

        torch.set_num_threads(1)
        grounder = load_grounder()
        grounder.forms  # noqa: B018 (loaded on first use otherwise: inside the first decision)
        parse_instruction("pick up the bowl between the plate and the mug and place it on the plate")
        _CACHE["grounder"] = grounder
        _CACHE["fallback"] = default_model()
    return _CACHE["grounder"], _libero_model() or _CACHE["fallback"]


def _world(suite: str, task: int):
    """The task's environment, kept per process (building one costs ~15 s; a reset ~0.3 s)."""
    from ..perception.libero import LiberoWorld, load_task

    key = f"world:{suite}:{task}"
    if key not in _CACHE:
        for k in [k for k in _CACHE if k.startswith("world:")]:
            _CACHE.pop(k).close()  # one environment at a time (each holds ~0.5 GB)
        world = LiberoWorld(load_task(suite, task), truth_masks=True)
        world.render()  # the renderer's first frame costs ~1 s more than the next: not any episode's decision
        _CACHE[key] = world
    return _CACHE[key]


def _goal(world) -> tuple[str | None, str | None, str | None]:
    """The BDDL goal's first predicate: ``(relation, object, reference)`` (judging only)."""
    goal = world.env.env.parsed_problem.get("goal_state") or []
    first = goal[0] if goal else []
    while first and isinstance(first[0], list):  # (and (on a b) …)
        first = first[0]
    if len(first) >= 2 and isinstance(first[0], str):
        return first[0], first[1], first[2] if len(first) > 2 else None
    return None, None, None


def episode(suite: str, task: int, init: int, condition: str = "oracle", frames: str | None = None) -> dict:
    """One episode of ``condition`` (module docstring): its row. With ``frames`` (a folder), a
    failed episode leaves there a PNG of the agentview frame it perceived beside its last one,
    named in the row's ``frame``."""
    from ..action.libero import LiberoArm
    from ..frame import DEFAULT_WORKSPACE, GridSpec
    from ..perception.libero import LIBERO_WORKSPACE
    from ..perception.pipeline import Perceiver
    from ..perception.stacked import segment_stacked
    from .loop import ClosedLoop

    t0 = time.perf_counter()
    world = _world(suite, task)
    world.reset(init)
    grounder, model = _resources()
    # a stacked object where the grid reads "on" its support (Perceiver's stack_grid): the grounder's
    # grid over the scene's workspace
    grid = GridSpec(tuple(grounder.shape), DEFAULT_WORKSPACE)
    arm = LiberoArm(world, grid=grid)
    arm.park()
    perceiver = Perceiver(model, camera=world.camera, workspace=LIBERO_WORKSPACE, segmenter=segment_stacked,
                          stack_grid=grid)
    loop = ClosedLoop(world, arm, perceiver, grounder, frames=1, seed=init, top_k=TOP_K)
    t_decide = time.perf_counter()
    loop.perceive()
    # the judge's segmentation render (truth masks) is not the robot's: out of the decision's time
    t_perceived = time.perf_counter() - t_decide - world.truth_seconds
    relation, obj, ref = _goal(world)
    match = _matching(loop)  # simulated object → anchor (judging; the oracle's labels)
    nouns = _vocabulary_nouns()
    category = {o.id: o.category for o in loop.last_frame.objects}
    truth_cat = {aid: category[sid] for sid, aid in match.items() if category[sid] in nouns}
    if condition == "oracle":
        loop.configure("full", lambda lp, scene: _oracle(scene, truth_cat))
    else:
        loop.configure(condition)
    row = {"suite": suite, "task": int(task), "init": int(init), "condition": condition,
           "language": world.task.language, "goal": [relation, obj, ref]}
    report, stage = None, None
    t0_decide = time.perf_counter()
    try:
        report = loop.decide(world.task.language)
    except ParseError as err:
        stage, row["error"] = "parse", str(err)
    except ProgramError as err:  # parsed, but a module it needs cannot run: no referent, said why
        stage, row["error"] = "no_referent", str(err)
    decision = t_perceived + time.perf_counter() - t0_decide
    if report is not None:
        # then the arm parks and the loop looks again: a place whose object is not seen at its spot
        # is not done (the robot's own sensing; the success is still the environment's to say)
        loop.execute(report, perceive=True)
        stage = _stage(report, match, obj, ref)
    world.settle(0.5)
    success = bool(world.succeeded)
    row.update({
        "success": success,
        "stage": None if success else stage or "goal",
        "program": getattr(report, "program", None),
        "actions": [{"action": a["action"], "executed": a["executed"], "reason": a["reason"],
                     **({"sensed": a["sensed"]} if a.get("sensed") else {})}
                    for a in (report.actions if report else [])],
        "steps": int(world.steps), "success_step": world.success_step, "max_steps": int(world.task.max_steps),
        "seconds": round(time.perf_counter() - t0, 2),
        "decision_seconds": round(decision, 3),  # perceive → parse → posterior
    })
    if frames is not None and not success:
        row["frame"] = _failure_frame(frames, row, loop.last_frame.rgb, world.render().rgb)
    return row


def _matching(loop) -> dict[str, str]:
    """Judging only: each simulated object → the anchor whose percept holds most of its pixels in
    the last frame (of the percepts it is the main object of: a stove seen in three parts is
    matched to the largest, not to the first)."""
    from ..perception.pipeline import truth_of

    frame, step = loop.last_frame, loop.last_step
    best: dict[str, tuple[int, str]] = {}
    for o, aid in zip(loop.last_observations, step.assignment if step else []):
        i = truth_of(o.mask, frame.truth)
        if i is None or aid not in loop.anchoring.anchors:
            continue
        n = int((frame.truth[o.mask] == i).sum())
        sid = frame.objects[i].id
        if n > best.get(sid, (0, ""))[0]:
            best[sid] = (n, aid)
    return {sid: aid for sid, (_, aid) in best.items()}


def _failure_frame(folder: str, row: dict, first, last) -> str:
    """The perceived frame beside the last one, as ``<suite>-t<task>-i<init>-<condition>.png`` in ``folder``."""
    import cv2
    import numpy as np

    os.makedirs(folder, exist_ok=True)
    name = f"{row['suite']}-t{row['task']}-i{row['init']}-{row['condition']}.png"
    image = np.concatenate([np.asarray(first, dtype=np.uint8), np.asarray(last, dtype=np.uint8)], axis=1)
    tmp = os.path.join(folder, f".{name}.tmp.png")
    cv2.imwrite(tmp, np.ascontiguousarray(image[..., ::-1]))
    os.replace(tmp, os.path.join(folder, name))
    return name


def _oracle(scene, truth_cat: dict[str, str]):
    """The true categories as perception: the anchors matched to an object the vocabulary has a
    word for, labelled one-hot; a percept of no such object (a fixture or an object the vocabulary
    cannot name, a fragment) has no true category and is not in the oracle's scene."""
    from dataclasses import replace

    keep = tuple(a.with_labels({truth_cat[a.id]: 1.0}) for a in scene.anchors
                 if a.id in truth_cat or a.id == scene.held)
    return replace(scene, anchors=keep)


def _region_owner(name: str | None, objects) -> str | None:
    """The object a BDDL region belongs to: ``basket_1_contain_region`` → ``basket_1`` when
    ``basket_1`` is among ``objects`` (the longest such prefix); otherwise ``name`` itself."""
    if name is None or name in objects:
        return name
    owners = [o for o in objects if name.startswith(o + "_")]
    return max(owners, key=len) if owners else name


def _stage(report, match: dict[str, str], obj: str | None, ref: str | None) -> str | None:
    """The first stage that went wrong (None: every command carried out). A goal's reference may
    be a region of an object (``basket_1_contain_region``): it is judged by that object."""
    ref = _region_owner(ref, match)
    if obj is not None and obj not in match or ref is not None and ref not in match:
        return "perception"
    if report.clarification is not None:
        return "clarification"
    if report.answer is not None:
        return "no_referent"
    for step in (report.grounding or {}).get("steps", []):
        target = step.get("target") if step["action"] == "pick" else step.get("object")
        if obj is not None and target != match.get(obj):
            return "wrong_referent"
    for a in report.actions:
        if not a["executed"]:
            return "grasp" if a["action"] == "pick" else "place"
    return None


def task_rows(suite: str, task: int, inits: Iterable[int], conditions: Iterable[str],
              frames: str | None = None) -> list[dict]:
    """Every init state × condition of one task (one environment built for them all)."""
    return [episode(suite, task, j, c, frames) for j in inits for c in conditions]


def check_request(suite: str, tasks: Iterable[int] | None, episodes: int) -> tuple[list[int], int]:
    """The run's task indices and episodes a task, validated against the installed suite."""
    from ..perception.libero import _suite

    s = _suite(suite)
    tasks = list(range(s.n_tasks)) if tasks is None else [int(t) for t in tasks]
    if not tasks:
        raise SimulationError("--tasks: no task index given")
    for t in tasks:
        if not 0 <= t < s.n_tasks:
            raise SimulationError(f"task index {t} is outside 0..{s.n_tasks - 1} of suite {suite!r}")
    if len(set(tasks)) != len(tasks):
        raise SimulationError("--tasks: a task index is listed twice")
    if not 1 <= int(episodes) <= 50:
        raise SimulationError(f"--episodes {episodes}: LIBERO has 50 init states a task (1..50)")
    return tasks, int(episodes)


def _remote_rows(suite: str, task: int, inits: list[int], conditions: tuple[str, ...],
                 frames: str | None = None) -> list[dict]:
    return task_rows(suite, task, inits, conditions, frames)


def run_libero(suite: str, tasks: Iterable[int] | None = None, episodes: int = 50,
               conditions: Iterable[str] = ("full",), workers: int = 1, progress=None,
               frames: str | None = None) -> list[dict]:
    """Every (task, init < ``episodes``) × condition of ``suite``: the rows, in order. Serial, or on
    Ray with ``workers`` processes (one task's episodes a job; identical rows either way). With
    ``frames``, each failed episode's frames as a PNG there (:func:`episode`)."""
    tasks, episodes = check_request(suite, tasks, episodes)
    conditions = check_conditions(conditions)
    jobs = [(t, list(range(episodes))) for t in tasks]
    rows: list[dict] = []
    if workers <= 1:
        for k, (t, inits) in enumerate(jobs):
            rows.extend(task_rows(suite, t, inits, conditions, frames))
            if progress:
                progress(k + 1, len(jobs))
        return rows
    import ray

    ray.init(num_cpus=int(workers), include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        remote = ray.remote(num_cpus=1)(_remote_rows)
        # a job per task and a slice of its init states, so that W workers share a short run
        size = max(1, -(-episodes * len(tasks) // (2 * int(workers) * len(tasks))))
        pieces = [(t, inits[i:i + size]) for t, inits in jobs for i in range(0, len(inits), size)]
        refs = [remote.remote(suite, t, part, conditions, frames) for t, part in pieces]
        for k, ref in enumerate(refs):
            rows.extend(ray.get(ref))
            if progress:
                progress(k + 1, len(refs))
    finally:
        ray.shutdown()
    return rows


def summarise(suite: str, rows: list[dict], wall_seconds: float | None = None) -> dict:
    """CONTRACT.md's ``bench libero --json`` document."""
    conditions = [c for c in CONDITIONS if any(r["condition"] == c for r in rows)]
    out: dict = {"suite": suite, "episodes": {}, "tasks": []}
    for r in rows:
        out["episodes"][str(r["task"])] = out["episodes"].get(str(r["task"]), 0) + (r["condition"] == conditions[0])
    for c in conditions:
        mine = [r for r in rows if r["condition"] == c]
        failures = {s: sum(r["stage"] == s for r in mine) for s in STAGES}
        out[c] = {"success": round(sum(r["success"] for r in mine) / len(mine), 4), "episodes": len(mine),
                  "failures": failures,
                  "seconds_per_episode": round(sum(r["seconds"] for r in mine) / len(mine), 2),
                  "decision_seconds": round(sum(r.get("decision_seconds", 0.0) for r in mine) / len(mine), 3),
                  "steps_per_success": round(sum(r["success_step"] for r in mine if r["success"]) /
                                             max(1, sum(r["success"] for r in mine)), 1)}
    for t in sorted({r["task"] for r in rows}):
        mine = [r for r in rows if r["task"] == t]
        out["tasks"].append({"task": t, "language": mine[0]["language"],
                             "success": {c: round(sum(r["success"] for r in mine if r["condition"] == c) /
                                                  max(1, sum(r["condition"] == c for r in mine)), 4)
                                         for c in conditions}})
    if wall_seconds is not None:
        out["wall_seconds"] = round(wall_seconds, 1)
    return out
