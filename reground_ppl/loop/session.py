"""A closed-loop session on a seeded table: build the world and the loop, run instructions, keep
the pictures (``reground run`` and ``reground demo``; CONTRACT.md "Acting in simulation").

:func:`build_loop` puts the objects on the physics table, lets them settle, parks the arm out of
the camera's view and perceives the table. :func:`run_session` tells the loop the instructions in
order and returns the ``run --json`` document plus the pictures: the labelled anchors before and
after every instruction and the arm's frames (a :class:`~.record.Recorder`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .loop import ClosedLoop, StepReport, anchor_rows, arm_config
from .record import Recorder, anchors_picture, truth_rows

__all__ = ["build_loop", "run_session", "Session"]


def build_loop(objects, noise_seed: int, seed: int = 0, frames: int = 3, perceiver=None, grounder=None,
               mode: str = "full", threshold: float | None = None) -> ClosedLoop:
    """The world with ``objects`` settled, the robot parked, the loop holding both; perceived once."""
    from ..action import Robot
    from ..perception.pipeline import Perceiver
    from ..perception.sim import World

    perceiver = perceiver or Perceiver()
    world = World(perceiver.camera, noise_seed=noise_seed)
    try:
        for o in objects:
            world.add(o)
        world.settle()
        robot = Robot(world, arm_config(), seed=seed)
        loop = ClosedLoop(world, robot, perceiver, grounder, mode=mode, frames=frames, seed=seed, threshold=threshold)
    except BaseException:
        world.close()
        raise
    loop.perceive()
    return loop


@dataclass
class Session:
    """A closed-loop session's outcome: the ``run --json`` document, each step's report, the pictures, the
    arm's frames and the final anchor ↔ object matching."""
    doc: dict
    reports: list[StepReport]
    pictures: dict[str, np.ndarray] = field(default_factory=dict)
    recorder: Recorder | None = None
    matching: dict[str, str] = field(default_factory=dict)


def run_session(loop: ClosedLoop, instructions, scene_seed: int | None = None, with_truth: bool = False,
                pictures: bool = False, names: list[str] | None = None, answers: list[str] | None = None,
                ask: Callable[[str], str | None] | None = None) -> Session:
    """Tell ``loop`` each instruction; the ``run --json`` document (``truth`` with ``with_truth``),
    and, with ``pictures``, the labelled anchors before / after each step and the arm's frames.
    ``names`` are the picture names after each step (default ``after-1`` …).

    A question is answered by the next of ``answers`` (consumed in order over the whole session),
    else by ``ask(question)`` (a terminal's prompt; ``None``: no reply); the step's document then
    lists the exchange under ``dialogue``. Answers left over are ``unused_answers``."""
    answers = list(answers or [])
    recorder = Recorder(loop.world, loop.robot) if pictures else None
    shots: dict[str, np.ndarray] = {}
    if pictures:
        shots["before"] = anchors_picture(loop, "before: perceived anchors")
    initial = anchor_rows(loop.perceived_scene())
    reports = []
    for k, text in enumerate(instructions):
        report = loop.tell(text)
        while loop.question is not None:
            reply = answers.pop(0) if answers else (ask(loop.question) if ask is not None else None)
            if reply is None:
                break
            report = loop.tell(reply=reply)
        reports.append(report)
        if pictures:
            name = names[k] if names and k < len(names) else f"after-{k + 1}"
            shots[name] = anchors_picture(loop, f"after: {text}")
    doc = {"scene_seed": scene_seed, "initial_anchors": initial, "steps": [r.to_json() for r in reports],
           "held": loop.held, "unused_answers": answers}
    from .bench import truth_matching

    matching = truth_matching(loop) if (with_truth and loop.last_step is not None) else {}
    if with_truth:
        doc["truth"] = truth_rows(loop, matching)
    return Session(doc, reports, shots, recorder, matching)
