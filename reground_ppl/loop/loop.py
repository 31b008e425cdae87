r"""The closed loop (paper Fig. 2 and §6): perceive → anchor → instruct → relabel → act → re-acquire.

One :class:`ClosedLoop` holds a world (:class:`~reground_ppl.perception.world.World`: the pybullet
table or a LIBERO environment), its camera's :class:`~reground_ppl.perception.pipeline.Perceiver`,
the :class:`~reground_ppl.anchoring.system.AnchoringSystem` (its Kalman trackers and label beliefs)
and the arm (:class:`~reground_ppl.action.interface.Manipulator`: the pybullet
:class:`~reground_ppl.action.Robot` by default). It talks to the world only through those two
interfaces, so nothing below branches on which world it is.

* :meth:`ClosedLoop.perceive` renders the camera, perceives and steps the anchoring system; the
  held anchor is not in view (the arm parks out of the image) and follows the gripper by
  proprioception: its tracker is reset to the forward-kinematics estimate and it is marked seen,
  so it neither times out nor gets matched to a percept.
* :meth:`ClosedLoop.tell` parses the instruction and computes the posterior over labellings

  .. math:: p(c \mid g, i) \propto p(g \mid c, i)\, \prod_j p(c_j \mid \text{perception}),

  (the grounding likelihood times the anchors' perception distributions as priors, Eq. 9–12 with
  proper Bayes; ``paper_eq13`` uses the paper's Eq. 13 instead). An ambiguous referent returns a
  question and nothing is done; an instruction with no referent is answered and nothing moves;
  otherwise the posterior is written back into the anchors
  (:meth:`~reground_ppl.anchoring.system.AnchoringSystem.revise`, a likelihood ratio that survives
  later fusion), the arm acts on the grounding, parks, and the table is perceived again. The
  carried object keeps its anchor: after a place its tracker is set to the place spot, and the
  percept that appears there is re-acquired through the Kalman gate and the learned matcher.

When an action does not go as planned the loop recovers (:mod:`.recovery`): a missed grasp is
retried from a fresh look, a refused place tried at other spots of the relation, and an object it
cannot place as told is put back down rather than held in the air.

Nothing here reads the simulator's truth. The mode ``perception_only`` grounds under perception's
top-1 labels and never revises (the benchmark's baseline); ``labeller`` lets a benchmark swap the
perceived labels for others (the oracle condition) — the loop itself does not know where they come
from.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, Callable

import numpy as np

from ..anchoring.scene import Anchor, Scene
from ..anchoring.system import AnchoringSystem, StepResult
from ..errors import SimulationError

__all__ = ["ClosedLoop", "StepReport", "MODES", "FRAME_DT", "anchor_rows", "PARK_POSITION", "arm_config", "replay_beliefs"]

MODES = ("full", "perception_only", "paper_eq13")
FRAME_DT = 0.2  # seconds between perceived frames (5 Hz, as the anchoring benchmark)
Labeller = Callable[["ClosedLoop", Scene], Scene]
# Where the loop parks the gripper between actions: beyond the workspace's far edge (x > 0.8 m),
# low enough (z = 0.3 m) that the next place's transfer from there is reachable. Perception segments
# only the workspace box, so neither the arm nor what it holds becomes a percept there (tested).
# (The arm's own folded posture, 1.13 m up under the hanging base, leaves the place's transfer
# height out of reach.)
PARK_POSITION = (0.90, 0.0, 0.30)
TIGHT_CLEARANCE = 0.003  # m a side: the loop's last-resort body grasp (ArmConfig.tight_clearance)


@lru_cache(maxsize=1)
def arm_config():
    """The arm's configuration for the loop: its own, parked at :data:`PARK_POSITION` (top-down
    grasp frame, solved once by the arm's inverse kinematics)."""
    from ..action import ArmConfig, ArmKinematics, top_down

    base = ArmConfig()
    kin = ArmKinematics(base.base_position, base.base_yaw, base.inverted, np.array(base.comfort))
    res = kin.ik(top_down(PARK_POSITION, 0.0))
    if not res.reachable:
        raise SimulationError(f"park: {PARK_POSITION} is out of the arm's reach ({res.position_error:.4f} m)")
    # a body grasp with 3 mm a side where every other grasp is refused: 21 of 21 such grasps of 6.2–7.8 cm
    # wide cans, jars, boxes, balls and fruit lifted (docs/benchmarks/loop.md); 8 mm refused a 6.6 cm can
    return replace(base, park=tuple(float(v) for v in res.q), tight_clearance=TIGHT_CLEARANCE)


@dataclass
class StepReport:
    """What one instruction did (CONTRACT.md ``run --json`` step)."""

    instruction: str
    program: str | None = None
    relabel: dict | None = None
    grounding: dict | None = None
    clarification: str | None = None
    answer: str | None = None
    actions: list[dict] = field(default_factory=list)
    revised: dict[str, dict] = field(default_factory=dict)  # anchor id → {before, after, posterior}
    disturbed: list[str] = field(default_factory=list)  # anchors the arm moved, by the loop's own perception
    anchors: list[dict] = field(default_factory=list)
    held: str | None = None
    wall_seconds: float = 0.0
    dialogue: list[dict] = field(default_factory=list)  # questions and replies (reasoning/dialogue.py)

    @property
    def moved(self) -> bool:
        """Whether any action of the step was executed."""
        return any(a["executed"] for a in self.actions)

    def to_json(self) -> dict[str, Any]:
        """The step as in ``run --json``."""
        return {"instruction": self.instruction, "program": self.program, "relabel": self.relabel,
                "grounding": self.grounding, "actions": self.actions, "clarification": self.clarification,
                "answer": self.answer, "revised": self.revised, "anchors": self.anchors, "held": self.held,
                "disturbed": self.disturbed, "wall_seconds": round(self.wall_seconds, 3), "dialogue": self.dialogue}


def anchor_rows(scene: Scene) -> list[dict]:
    """The anchors as CONTRACT.md's step rows: id, labels, position (and colour)."""
    rows = []
    for a in scene.anchors:
        colour = a.attribute("color")
        rows.append({"id": a.id, "labels": dict(a.labels), "position": [round(v, 4) for v in a.position],
                     "color": max(colour.items(), key=lambda kv: kv[1])[0] if colour else None})
    return rows


def _cannot_yet(program, grounder=None) -> str | None:
    """The answer to a program the grounder cannot execute yet (an open / turn on step, a count,
    a part as the object to move …; a part of a whole with forms weights that predate the part
    module), else None."""
    from ..language.program import unsupported

    why = unsupported(program)
    if why is None and grounder is not None and any(r.part_of is not None for step in program.steps
                                                    for ref in step.refs() for r in ref.walk()):
        from ..errors import RegroundError

        try:
            has_parts = getattr(getattr(grounder, "forms", None), "has_parts", True)
        except RegroundError:  # no forms weights at all: grounding says so itself
            has_parts = True
        if not has_parts:
            why = "a part of a whole with these forms weights (they predate the part module)"
    return None if why is None else f"I cannot do that yet: the grounder does not execute {why}."


class ClosedLoop:
    """The world, the camera and perceiver, the anchoring system and the robot, in one loop.

    :param world: a :class:`~reground_ppl.perception.world.World`; the loop closes it on :meth:`close`.
    :param robot: a :class:`~reground_ppl.action.interface.Manipulator` acting in ``world`` (default:
        a :class:`~reground_ppl.action.Robot` on the pybullet table).
    :param mode: one of :data:`MODES`.
    :param frames: frames perceived and fused at each :meth:`perceive`.
    :param seed: seeds the importance sampler when ``auto`` falls back to it.
    :param labeller: ``(loop, scene) → scene`` applied to the perceived scene before reasoning.
    :param threshold: the act/ask share (default: calibrated for the default risk, ``--risk``).
    :param top_k: the candidate labels of each anchor the reasoning enumerates (default
        :data:`~reground_ppl.reasoning.model.DEFAULT_TOP_K`; 3 keeps every candidate the anchoring's
        rule lists).
    """

    def __init__(self, world, robot=None, perceiver=None, grounder=None, anchoring: AnchoringSystem | None = None,
                 mode: str = "full", frames: int = 3, seed: int = 0, labeller: Labeller | None = None,
                 method: str | None = None, threshold: float | None = None, top_k: int | None = None):
        if mode not in MODES:
            raise SimulationError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        if not 1 <= int(frames) <= 50:
            raise SimulationError(f"frames: {frames} is outside 1..50")
        from ..perception.pipeline import Perceiver

        self.world = world
        self.perceiver = perceiver if perceiver is not None else Perceiver(camera=world.camera)
        self.anchoring = anchoring if anchoring is not None else AnchoringSystem(self.perceiver.model.categories)
        if robot is None:
            from ..action import Robot

            robot = Robot(world, arm_config(), seed=seed)
        self.robot = robot
        if grounder is None:
            from ..grounding.weights import load_grounder

            grounder = load_grounder()
        self.grounder = grounder
        self.mode = mode
        self.method = method or ("paper" if mode == "paper_eq13" else "auto")  # the reasoning's inference
        from ..reasoning.model import DEFAULT_TOP_K

        self.top_k = DEFAULT_TOP_K if top_k is None else int(top_k)
        self.frames = int(frames)
        self.seed = int(seed)
        self.labeller = labeller
        self.t = 0.0
        self.held: str | None = None
        self.history: list[StepReport] = []
        self.last_frame = None  # the last rendered frame, its observations and their anchors (pictures)
        self.last_observations: list = []
        self.last_step: StepResult | None = None
        self.percepts: dict = {}  # anchor id → its latest Observation (footprint for grasps, pictures)
        self._frame_no = 0
        self._rest_z: dict[str, float] = {}  # a held anchor's centre height when it stood on the table
        self._picked_from: dict[str, tuple] = {}  # … and where it stood (a put-down puts it back there)
        self._unparked = False  # the arm acted since it last parked
        self.belief_log: list[tuple] | None = None  # when a list: what execute did to the anchoring system
        from .asking import Asking

        self.asking = Asking(threshold)  # the pending question, if any

    # --- life cycle -------------------------------------------------------------------------------
    def __enter__(self) -> "ClosedLoop":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the world's physics client and the robot's own (its collision checker's
        kinematic copy): a benchmark worker builds hundreds of tables, each left open held ~0.1 GB."""
        close_robot = getattr(self.robot, "close", None)
        if close_robot is not None:
            close_robot()
        self.world.close()

    # --- perception -------------------------------------------------------------------------------
    def perceive(self, frames: int | None = None) -> Scene:
        """Render and perceive ``frames`` frames (default :attr:`frames`), step the anchoring system."""
        for _ in range(frames or self.frames):
            self._follow_held()
            frame = self.world.render()  # the world interface: rgb, metric depth, camera
            obs = self.perceiver.perceive(frame.rgb, frame.depth, t=self.t, seed=self._frame_no)
            self._note("step", obs, self.t)
            self.last_step = self.anchoring.step(obs, self.t)
            self.last_frame, self.last_observations = frame, obs
            for o, aid in zip(obs, self.last_step.assignment):
                self.percepts[aid] = o
            self._frame_no += 1
            self.t += FRAME_DT
        return self.scene()

    def _follow_held(self) -> None:
        """Proprioception: the held anchor is where forward kinematics says the gripper holds it."""
        if self.held is None:
            return
        position = self.robot.gripper_position()
        self._note("reset", self.held, tuple(float(v) for v in position), self.t)
        if self.held in self.anchoring.anchors:
            _reset_tracker(self.anchoring.anchors[self.held], position, self.t)

    def _still(self) -> None:
        """After the arm acted: what it did not carry has not moved by itself, so the trackers'
        velocity estimates (noise, over three frames) are not extrapolated over the seconds the
        action took; positions stay, and the grown covariance widens the gate for re-acquisition."""
        self._note("still", self.held)
        _hold_still(self.anchoring, self.held)

    def _note(self, *op) -> None:
        if self.belief_log is not None:
            self.belief_log.append(op)

    def perceived_scene(self) -> Scene:
        """The anchoring system's world model, with what the robot holds."""
        held = self.held if self.held in self.anchoring.anchors else None
        return self.anchoring.scene(held=held)

    def scene(self) -> Scene:
        """The scene the reasoning sees: :meth:`perceived_scene`, through the ``labeller`` if any."""
        scene = self.perceived_scene()
        return self.labeller(self, scene) if self.labeller is not None else scene

    # --- one instruction -------------------------------------------------------------------------
    def tell(self, instruction: str | None = None, *, reply: str | None = None) -> StepReport:
        """Parse, reason, act, perceive again (see the module docstring): :meth:`execute` of
        :meth:`decide`. Parse faults raise :class:`~reground_ppl.errors.ParseError`; everything else
        is an answer in the report. ``reply``: the person's reply to the last question instead
        (:meth:`hear`; :class:`~reground_ppl.errors.ReplyError` when none is pending)."""
        if (instruction is None) == (reply is None):
            raise SimulationError("tell: give an instruction or a reply, not both or neither")
        return self.execute(self.hear(reply) if reply is not None else self.decide(instruction))

    @property
    def question(self) -> str | None:
        """The question awaiting the person's reply, if any."""
        return self.asking.pending

    def hear(self, reply: str) -> StepReport:
        """The reply to the pending question: the instruction's step decided again with it as
        evidence (:mod:`.asking`); nothing changes yet (as :meth:`decide`)."""
        import time

        start = time.perf_counter()
        result, exchanges = self.asking.hear(reply)
        report = StepReport(self.asking.instruction, self.asking.program.layout())
        self._take(report, result)
        report.dialogue = exchanges
        report.wall_seconds = time.perf_counter() - start
        report._scene = self.asking.scene  # type: ignore[attr-defined]
        return report

    def _take(self, report: StepReport, result) -> None:
        """A relabelling's answer into the step's report: the revisions to write, the question, or
        why nothing is done."""
        report.relabel = result.to_json()
        report.grounding = grounding = result.grounding
        report.clarification = result.clarification
        if result.clarification is None and grounding is not None and grounding.get("grounded"):
            report.revised = self._revisions(result)
        if report.clarification is not None:
            report.answer = report.clarification
        elif result.extra.get("outcome") == "cannot tell":
            report.answer = result.extra["reason"] + "."
        elif grounding is None or not grounding.get("grounded"):
            report.answer = _no_referent(grounding, report.program)

    def decide(self, instruction: str) -> StepReport:
        """Parse and reason on the current scene; nothing changes yet (the report says what
        :meth:`execute` will revise and act on)."""
        import time

        from ..language import parse_instruction

        start = time.perf_counter()
        program = parse_instruction(instruction)
        # a new instruction replaces a question still pending (a reply now is refused, not read as
        # an answer about the last instruction's options); a parse fault above leaves it pending
        self.asking.drop()
        report = StepReport(instruction, program.layout())
        cannot = _cannot_yet(program, self.grounder)
        if cannot is not None:  # parsed, but past what the grounder executes: say so, move nothing
            report.answer = cannot
            report.wall_seconds = time.perf_counter() - start
            return report
        scene = self.scene()
        if self.mode == "perception_only":
            from ..grounding.ground import ground

            report.grounding = grounding = ground(self.grounder, scene, program, held=scene.held,
                                                  instruction=instruction)
            if not grounding.get("grounded"):
                report.answer = _no_referent(grounding, report.program)
        else:
            self._take(report, self.asking.reason(self.grounder, scene, program, instruction, self.method, self.seed,
                                                  top_k=self.top_k))
        report.wall_seconds = time.perf_counter() - start
        report._scene = scene  # type: ignore[attr-defined]
        return report

    def execute(self, report: StepReport, perceive: bool = True) -> StepReport:
        """Carry out a :meth:`decide` report: revise the anchors, act, perceive again (unless
        ``perceive`` is false: a benchmark's last instruction, judged on the simulator's state). A
        question or an answer without referent does nothing."""
        import time

        start = time.perf_counter()
        acting = report.answer is None
        grounding = report.grounding
        if not acting and self.held is not None and _puts_held(report, self.held):
            # told to put it somewhere, but a question is pending (or no referent): not held in the
            # air until an answer comes — put down, saying so
            why = "a question is pending" if report.clarification is not None else "I found no referent"
            grounding = {"steps": [{"action": "put_down", "object": self.held, "why": why}]}
            acting = True
        if acting:
            for aid, v in (report.revised.items() if report.answer is None else ()):
                self.anchoring.revise(aid, v["posterior"])
            # the arm acts on the revised beliefs (a grasp is planned from the anchor's label too)
            scene = self.scene() if report.revised or getattr(report, "_scene", None) is None else report._scene
            before = {a.id: a.position for a in scene.anchors}
            report.actions = self._act(grounding, scene, park=perceive)
            self._still()
            if perceive:
                self.perceive()
                from .recovery import disturbed, seen_at_spot

                report.disturbed = disturbed(before, self.perceived_scene(),
                                             {a["anchor"] for a in report.actions} | {self.held})
                seen_at_spot(self, report.actions)
        report.held = self.held
        report.anchors = anchor_rows(self.perceived_scene())
        report.wall_seconds += time.perf_counter() - start
        self.history.append(report)
        return report

    def configure(self, mode: str, labeller: Labeller | None = None) -> None:
        """Switch the reasoning (a benchmark compares conditions on one perceived table)."""
        if mode not in MODES:
            raise SimulationError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        self.mode, self.labeller = mode, labeller
        self.method = "paper" if mode == "paper_eq13" else "auto"

    def _revisions(self, result) -> dict[str, dict]:
        """The anchors whose label distribution the posterior moves, with the posterior to write."""
        known = set(self.anchoring.categories)
        out = {}
        for rev in result.anchors:
            if rev.id not in self.anchoring.anchors:
                continue
            post = {c: p for c, p in rev.posterior.items() if c in known}
            prior = rev.prior
            moved = max((abs(post.get(c, 0.0) - prior.get(c, 0.0)) for c in set(post) | set(prior)), default=0.0)
            if not post or sum(post.values()) <= 0 or moved < 1e-3:
                continue
            out[rev.id] = {"before": rev.before, "after": rev.after,
                           "posterior": {c: float(p) for c, p in post.items()}}
        return out

    # --- acting -----------------------------------------------------------------------------------
    def _act(self, grounding: dict, scene: Scene, park: bool = True) -> list[dict]:
        """The grounding's steps in order. The arm parks out of the camera's view between actions
        and, with ``park``, after the last one (before the next perception); without it the world
        is only let come to rest (a benchmark's last instruction, judged on the simulator's state)."""
        anchors = {a.id: a for a in scene.anchors}
        records: list[dict] = []
        self._unparked = False
        try:
            self._steps(grounding, anchors, records)
        finally:
            if self._unparked:
                if park:
                    self._park()
                else:
                    self.t += float(self.world.settle(max_seconds=1.0))
        return records

    def _park(self) -> None:
        res = self.robot.park()
        self.t += float(res.seconds_simulated)
        self._unparked = False

    def _steps(self, grounding: dict, anchors: dict[str, Anchor], records: list[dict]) -> None:
        from .recovery import put_down

        for step in grounding["steps"]:
            if step["action"] == "pick":
                records.append(self._pick(step["target"], anchors))
                continue
            if step["action"] == "put_down":
                records.append(put_down(self, step["object"], anchors, step["why"], _record))
                continue
            obj = step["object"]
            if self.held != obj:
                if self.held is not None:
                    records.append(_refused("place", obj, "holding another object"))
                    break
                records.append(self._pick(obj, anchors))
                if self.held != obj:
                    break
            records.append(self._place(obj, step, anchors))
            if self.held == obj and self.robot.holding:  # not placed: never left holding it in the air
                why = "it came up on the open fingers" if records[-1].get("reason") == "still in the fingers" else \
                    f"the place {step.get('relation') or ''} was refused ({records[-1].get('reason')})"
                records.append(put_down(self, obj, anchors, why, _record))

    def _others(self, anchors: dict[str, Anchor], *exclude: str) -> list[Anchor]:
        return [a for i, a in anchors.items() if i not in exclude and i != self.held]

    def _pick(self, aid: str, anchors: dict[str, Anchor]) -> dict:
        if self.held == aid:
            return _refused("pick", aid, "already held")
        if self.held is not None:
            return _refused("pick", aid, "holding another object")
        anchor = anchors[aid]
        if self._unparked:
            self._park()
        res = self.robot.pick(anchor, self._others(anchors, aid))
        self.t += float(res.seconds_simulated)
        if self.robot.holding:
            self._took(aid, anchor)
        self._unparked = True
        if not self.robot.holding and res.reason == "missed":
            from .recovery import retry_pick

            return retry_pick(self, aid, anchors, _record(res, aid), _record)
        return _record(res, aid)

    def _took(self, aid: str, anchor: Anchor) -> None:
        self.held = aid
        self._rest_z[aid] = float(anchor.position[2])
        self._picked_from[aid] = tuple(float(v) for v in anchor.position)

    def _place(self, aid: str, step: dict, anchors: dict[str, Anchor]) -> dict:
        if step.get("position") is None:
            return _refused("place", aid, "no place position")
        if not self.robot.holding and getattr(self.robot, "held", None) is None:  # the fingers hold nothing
            return _refused("place", aid, "it hangs on the open fingers")
        from ..action.recover import PLACE_BUDGET

        ref = anchors.get(step.get("reference"))
        if self._unparked:
            self._park()
        res = self.robot.place(tuple(float(v) for v in step["position"]), self._others(anchors, aid),
                               relation=step.get("relation"), reference=ref, budget=PLACE_BUDGET)
        self.t += float(res.seconds_simulated)
        self._released(aid, res, step["position"], anchors)
        self._unparked = True
        if res.executed:
            from .recovery import fingers_empty

            return fingers_empty(self, aid, _record(res, aid))
        if not res.executed and res.reason in ("blocked", "unreachable") and self.robot.holding:
            from .recovery import place_elsewhere

            return place_elsewhere(self, aid, step, anchors, _record(res, aid), _record)
        return _record(res, aid)

    def _released(self, aid: str, res, commanded, anchors: dict[str, Anchor]) -> None:
        """After a place: where the fingers let go, the anchor's tracker is set to the spot."""
        if self.robot.holding:
            return
        spot = res.detail.get("place_position") or res.detail.get("spot") or commanded
        z = self._rest_z.get(aid, float(anchors[aid].position[2]))
        self._note("reset", aid, (float(spot[0]), float(spot[1]), z), self.t)
        if aid in self.anchoring.anchors:
            _reset_tracker(self.anchoring.anchors[aid], (float(spot[0]), float(spot[1]), z), self.t)
        self.held = None


def _hold_still(anchoring: AnchoringSystem, held: str | None) -> None:
    for aid, rec in anchoring.anchors.items():
        if aid != held:
            rec.tracker.kf.x[[1, 3, 5]] = 0.0


def replay_beliefs(anchoring: AnchoringSystem, revised: dict[str, dict], log: list[tuple]) -> None:
    """Bring another copy of the anchoring system through an :meth:`ClosedLoop.execute` recorded
    in ``log`` (``belief_log``): its own revisions first, then the same tracker resets, holds and
    perceived frames. The world's part of the execution (the arm, the physics, the rendered frames)
    is the same for every copy; so a copy ends as the loop's own would have, had it executed the
    same commands with these revisions (a benchmark's conditions share one physics run)."""
    for aid, v in revised.items():
        anchoring.revise(aid, v["posterior"])
    for op in log:
        if op[0] == "step":
            anchoring.step(op[1], op[2])
        elif op[0] == "reset":
            if op[1] in anchoring.anchors:
                _reset_tracker(anchoring.anchors[op[1]], op[2], op[3])
        else:
            _hold_still(anchoring, op[1])


def _reset_tracker(rec, position, t: float) -> None:
    """Put an anchor's filter at a known position (proprioception: no velocity, measurement-tight)."""
    kf = rec.tracker.kf
    p = np.asarray(position, dtype=float)
    kf.x = np.array([p[0], 0.0, p[1], 0.0, p[2], 0.0])
    sm = float(np.sqrt(kf.R[0, 0]))
    kf.P = np.diag([sm**2, 0.2**2] * 3)
    rec.tracker.t = float(t)
    rec.last_seen = float(t)


def _record(res, aid: str) -> dict:
    doc = res.to_json() if hasattr(res, "to_json") else {}
    doc.update({"action": res.action, "anchor": aid, "executed": bool(res.executed), "reason": res.reason,
                "seconds_simulated": round(float(res.seconds_simulated), 3)})
    return doc


def _refused(action: str, aid: str | None, reason: str) -> dict:
    return {"action": action, "anchor": aid, "executed": False, "reason": reason, "seconds_simulated": 0.0}


def _puts_held(report: StepReport, held: str) -> bool:
    """Whether the instruction puts the held object somewhere ("put it …", or it by name)."""
    if "](it," in (report.program or ""):
        return True
    return any(s.get("action") == "place" and s.get("object") == held for s in (report.grounding or {}).get("steps", []))


def _no_referent(grounding: dict | None, program: str | None = None) -> str:
    """What the loop says when the instruction has no referent: the first step that lacks one, and
    for a count ("put both moka pots on the stove", ``Count[2]`` in the program's layout) that it
    needs exactly that many."""
    if not grounding:
        return "I cannot ground that instruction."
    count = re.search(r"Count\[(\d+)\]", program or "")
    if count and any(s.get("target" if s["action"] == "pick" else "object") is None for s in grounding.get("steps", [])):
        return f"I see no such objects: that needs exactly {count.group(1)} of them, counted from the left."
    for step in grounding.get("steps", []):
        if step["action"] == "pick" and step.get("target") is None:
            return "I see no such object to pick up."
        if step["action"] == "place":
            if step.get("object") is None:
                # "put it …" with nothing held, or the object named not seen
                return "I am not holding anything." if program is None or "](it," in program else \
                    "I see no such object to put there."
            if step.get("reference") is None:
                return f"I see no such object to put it {step.get('relation') or 'next to'}."
    return "I cannot ground that instruction."
