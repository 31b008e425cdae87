r"""LIBERO's Panda as a :class:`~reground_ppl.action.interface.Manipulator`: grasps planned from the
percepts, motion by the environment's own operational-space controller.

The arm is commanded only as a LIBERO policy is: one 7-vector a control step (20 Hz) — a position
delta (±1 ↦ ±5 cm), a rotation delta (±1 ↦ ±0.5 rad, axis-angle in the world frame) and the gripper
(−1 open, +1 closed) — through :meth:`~reground_ppl.perception.libero.LiberoWorld.step`. No teleport,
no weld, no state set after the init state. Waypoints are Cartesian (table frame); each step sends
the proportional command toward the next one,

.. math:: a_{1:3} = \operatorname{clip}\!\Big(\frac{k\,(p^* - p)}{0.05}, -1, 1\Big),\qquad
          a_{4:6} = \operatorname{clip}\!\Big(\frac{\log(R^* R^\top)^\vee}{0.5}, -1, 1\Big),

until the hand is within tolerance or the waypoint's step allowance is spent; ``p`` and ``R`` are
the hand's site pose from the arm's own joint state (proprioception). The hand points down; its
yaw sets the fingers' closing axis.

Grasps (from the anchor's position, its label and its percept's footprint extent):

* **rim** for open vessels (bowl, ramekin, mug, basket, pot): the fingers straddle the wall at the
  rim point nearest the robot, closing radially, 2 cm below the rim;
* **top** for everything else: the fingers straddle the object's centre across its narrow side,
  ``min(2.5 cm, h/2)`` below its top.

A place lowers the held object's bottom to 1 cm above the target's top (``on``: the reference
anchor's top; else the table) and opens. Success is not the arm's to say: the benchmark asks the
environment's goal check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..anchoring.scene import Anchor
from ..frame import Workspace
from ..perception.attributes import geometry
from ..perception.libero import LIBERO_WORKSPACE
from ..perception.stacked import segment_stacked
from .robot import ActionResult

__all__ = ["LiberoArm", "GraspPlan", "plan_grasp", "RIM_LABELS", "PARK"]

RIM_LABELS = frozenset({"bowl", "ramekin", "mug", "cup", "basket", "pot", "pan", "mixing_bowl"})
PARK = (0.62, 0.0, 0.42)  # table frame: above the workspace's far half, above z = 0.3 (not perceived)
POS_SCALE, ROT_SCALE = 0.05, 0.5  # OSC's output limits for ±1
CARRY_SPEED = 0.3  # the held object's moves: at most 1.5 cm a step (30 cm/s)
FINGER_OPEN = 0.039  # finger joint when open (m); the two fingers together span twice that


@dataclass(frozen=True)
class GraspPlan:
    """Where the hand closes (table frame), its yaw, and the held object's geometry."""

    kind: str  # "rim" | "top"
    point: tuple[float, float, float]
    yaw: float  # the fingers' closing axis in the table frame (rad)
    offset: tuple[float, float, float]  # the object's centre minus the grasp point (table frame)
    height: float  # the object's height
    bottom_below: float  # how far the object's bottom is below the grasp point


def plan_grasp(anchor: Anchor, points: np.ndarray | None = None) -> GraspPlan:
    """The grasp for ``anchor`` (module docstring). ``points``: its percept's ``(N, 3)`` points
    (table ``x, y``, height above the table), when the arm's look found them: the top, the rim's
    radius and the narrow axis come from them; without them a 6 cm object of the anchor's height."""
    c = np.asarray(anchor.position, dtype=float)
    have = points is not None and len(points) > 10
    top = float(np.percentile(points[:, 2], 98)) if have else max(2.0 * c[2], 0.02)
    xy = points[:, :2] if have else None
    if anchor.top_label in RIM_LABELS:
        radius = 0.03
        if have:  # half the width across the view (the far side's depth is hidden, not its width)
            lo, hi = np.percentile(xy[:, 1], [2, 98])
            radius = 0.5 * float(hi - lo)
        radius = max(radius - 0.006, 0.01)  # the wall's middle, a little inside the outline
        # the rim point on the side facing the table's middle line (y = 0), fingers closing along
        # y (radially there): the yaw the hand starts with
        side = -1.0 if c[1] > 0 else 1.0
        point = (c[0], c[1] + side * radius, max(top - 0.02, 0.01))
        return GraspPlan("rim", point, -0.5 * math.pi, (0.0, -side * radius, c[2] - point[2]), top, point[2])
    closing = -0.5 * math.pi
    if have:
        P = xy - xy.mean(0)
        _, V = np.linalg.eigh(P.T @ P)
        closing = math.atan2(V[1, 0], V[0, 0])  # the minor axis: fingers close across the narrow side
        closing = (closing + math.pi) % math.pi - math.pi  # in [−π, 0): a gripper is symmetric under π
    z = max(top - min(0.025, 0.5 * top), 0.01)
    return GraspPlan("top", (c[0], c[1], z), closing, (0.0, 0.0, c[2] - z), top, z)


def _axis_angle(R: np.ndarray) -> np.ndarray:
    """``log(R)^∨``: the rotation vector of ``R``."""
    cos = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    angle = math.acos(cos)
    if angle < 1e-6:
        return np.zeros(3)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sin(angle)
    if s < 1e-6:  # a half turn: the axis from the diagonal
        axis = np.sqrt(np.clip((np.diag(R) + 1.0) / 2.0, 0.0, None))
        return axis * angle
    return v / (2.0 * s) * angle


def _down(yaw_world: float) -> np.ndarray:
    """A hand pointing down (its z along −z), its x (the fingers' closing axis) at ``yaw_world``
    about the world's z (LIBERO's Panda starts at a quarter turn: x along the world's y)."""
    c, s = math.cos(yaw_world), math.sin(yaw_world)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ np.diag([1.0, -1.0, -1.0])


class LiberoArm:
    """The Panda of a :class:`~reground_ppl.perception.libero.LiberoWorld` (module docstring).

    :param world: the LIBERO world (its ``step``, its table-frame transforms, its simulator's
        joint state for proprioception).
    :param max_steps: the episode's step limit; a motion stops when it is spent.
    """

    def __init__(self, world, workspace: Workspace = LIBERO_WORKSPACE):
        self.world = world
        self.workspace = workspace
        self.looks = 0
        self._grasp: GraspPlan | None = None
        self.moves: list[tuple] = []  # (target, steps, final error) of each servo: the episode's record

    # --- proprioception -------------------------------------------------------------------------
    @property
    def _robot(self):
        return self.world.env.env.robots[0]

    def hand(self) -> tuple[np.ndarray, np.ndarray]:
        """The hand's site position (table frame) and orientation (world frame) from the joint state."""
        sim = self.world.env.sim
        r = self._robot
        p = np.array(sim.data.site_xpos[r.eef_site_id])
        R = np.array(sim.data.site_xmat[r.eef_site_id]).reshape(3, 3)
        return self.world.to_table(p), R

    def finger_gap(self) -> float:
        """The fingers' opening (m), from their joints."""
        q = self.world.env.sim.data.qpos[self._robot._ref_gripper_joint_pos_indexes]
        return float(abs(q[0]) + abs(q[1]))

    @property
    def holding(self) -> bool:
        """Commanded shut and held apart by more than 3 mm (shut on nothing they read ~0)."""
        return self.world.gripper > 0 and self.finger_gap() > 0.003

    def gripper_position(self) -> np.ndarray:
        """The held object's estimated centre: the hand plus the grasp's offset."""
        p, _ = self.hand()
        if self._grasp is not None:
            p = p + np.asarray(self._grasp.offset)
        return p

    def _touching(self) -> bool:
        """A finger pad in contact with something that is not the robot (the fingers' touch, as the
        loop's recoveries ask the pybullet arm)."""
        sim = self.world.env.sim
        m, d = sim.model, sim.data
        fingers = {m.body_name2id(n) for n in ("gripper0_leftfinger", "gripper0_rightfinger",
                                                "gripper0_finger_joint1_tip", "gripper0_finger_joint2_tip")}
        body = m._model.geom_bodyid
        robot = {b for b in range(m._model.nbody) if (m.body_id2name(b) or "").startswith(("robot0", "gripper0", "mount0"))}
        for c in d.contact[: d.ncon]:
            a, b = int(body[c.geom1]), int(body[c.geom2])
            if (a in fingers and b not in robot) or (b in fingers and a not in robot):
                return True
        return False

    def close(self) -> None:
        """Nothing to release: the arm is the world's (the world closes the environment)."""

    # --- motion ----------------------------------------------------------------------------------
    @property
    def steps_left(self) -> int:
        """Control steps left in the episode (the world's step limit)."""
        return self.world.steps_left

    def look(self, anchor: Anchor, limit: float = 0.05) -> np.ndarray | None:
        """The points of the percept nearest ``anchor`` on the table (within ``limit``), from a
        fresh RGB-D frame of the world's camera (as the pybullet arm looks before it grasps)."""
        frame = self.world.render()
        self.looks += 1
        percepts, _, _ = segment_stacked(frame.rgb, frame.depth, frame.camera, self.workspace, seed=self.looks)
        best, dist = None, limit
        for pc in percepts:
            c = geometry(pc.points).position
            d = math.hypot(c[0] - anchor.position[0], c[1] - anchor.position[1])
            if d < dist:
                best, dist = pc.points, d
        return best

    def _go(self, target, yaw: float, tol: float = 0.01, allowance: int = 40, gain: float = 1.0,
            gripper: float | None = None, speed: float = 1.0, stall: float = 0.0) -> bool:
        """Servo the hand to ``target`` (table frame), its fingers closing along ``yaw`` (table
        frame); True when reached."""
        target = np.asarray(target, dtype=float)
        # the fingers close along the hand's x; the table frame is the world turned half a turn, which
        # the gripper's symmetry under a half turn absorbs: the closest of the two yaws to the hand's
        _, R0 = self.hand()
        now = math.atan2(R0[1, 0], R0[0, 0])
        theta = yaw + math.pi * round((now - yaw) / math.pi)
        R_goal = _down(theta)
        g = self.world.gripper if gripper is None else gripper
        trail: list[np.ndarray] = []
        s0 = self.world.steps
        try:
            return self._servo(target, R_goal, g, tol, allowance, gain, speed, stall, trail)
        finally:
            self.moves.append((tuple(round(float(v), 3) for v in target), self.world.steps - s0,
                               round(float(np.linalg.norm(target - self.hand()[0])), 4)))

    def _servo(self, target, R_goal, g, tol, allowance, gain, speed, stall, trail) -> bool:
        for _ in range(allowance):
            if self.steps_left <= 0:
                return False
            p, R = self.hand()
            err = target - p
            if np.linalg.norm(err) < tol:
                return True
            trail.append(p)
            if stall and len(trail) > 3 and np.linalg.norm(trail[-1] - trail[-4]) < 0.002:
                return np.linalg.norm(err) < stall  # stopped by contact (a descent onto a support)
            d_world = np.array([-err[0], -err[1], err[2]])  # table → world directions
            a = np.zeros(7)
            v = gain * d_world / POS_SCALE
            n = np.linalg.norm(v)
            a[:3] = v * (speed / n) if n > speed else v  # along the line, at most ``speed`` × 5 cm a step
            a[3:6] = np.clip(_axis_angle(R_goal @ R.T) / ROT_SCALE, -1.0, 1.0)
            a[6] = g
            self.world.step(a)
        p, _ = self.hand()
        return bool(np.linalg.norm(target - p) < 2 * tol)

    def _gripper(self, command: float, steps: int = 8) -> None:
        p, _ = self.hand()
        for _ in range(steps):
            if self.steps_left <= 0:
                return
            self.world.step([0, 0, 0, 0, 0, 0, command])

    def _result(self, action: str, ok: bool, reason: str | None, s0: int, detail: dict) -> ActionResult:
        detail = dict(detail, steps=self.world.steps - s0, steps_left=self.steps_left)
        return ActionResult(action, ok, reason, None, (self.world.steps - s0) / 20.0, detail)

    # --- the interface -----------------------------------------------------------------------------
    def pick(self, anchor: Anchor, others: Sequence[Anchor] = (), *, points: np.ndarray | None = None) -> ActionResult:
        """Grasp ``anchor``'s object (module docstring) and lift it 12 cm."""
        s0 = self.world.steps
        if points is None:
            points = self.look(anchor)
        plan = plan_grasp(anchor, points)
        x, y, z = plan.point
        above = (x, y, z + 0.12)
        ok = self._go(above, plan.yaw, tol=0.015, allowance=60, gripper=-1.0)
        ok = ok and self._go((x, y, z), plan.yaw, tol=0.008, allowance=30, gain=0.6, gripper=-1.0, stall=0.015)
        if not ok:
            return self._result("pick", False, "unreachable" if self.steps_left > 0 else "step limit", s0,
                                {"grasp": plan.kind})
        self._gripper(1.0, 10)
        self._grasp = plan
        self._go((x, y, z + 0.12), plan.yaw, tol=0.015, allowance=30, gripper=1.0, speed=CARRY_SPEED)
        if not self.holding:
            self._grasp = None
            return self._result("pick", False, "missed", s0, {"grasp": plan.kind, "gap": self.finger_gap()})
        return self._result("pick", True, None, s0, {"grasp": plan.kind, "gap": round(self.finger_gap(), 4)})

    def place(self, position, others: Sequence[Anchor] = (), *, relation: str | None = None,
              reference: Anchor | None = None, any_yaw: bool = False, budget: int | None = None) -> ActionResult:
        """Lower the held object at ``position`` (``on`` a reference: onto its top) and let go (no spot
        search: ``any_yaw`` and the planning ``budget`` have nothing to bound)."""
        s0 = self.world.steps
        plan = self._grasp
        if plan is None or not self.holding:
            return self._result("place", False, "not holding", s0, {})
        target = np.asarray(position, dtype=float)
        support = 0.0
        if relation in ("on", "on top of", "in", "inside") and reference is not None:
            target = np.asarray(reference.position, dtype=float)
            support = 2.0 * float(reference.position[2])
            if relation in ("in", "inside"):
                support *= 0.3  # into a basket: down to near its floor
        # the hand goes where the object's centre lands at the target, its bottom 1 cm above the support
        hx, hy = target[0] - plan.offset[0], target[1] - plan.offset[1]
        hz = support + 0.01 + plan.bottom_below
        # slowly (a rim-held bowl swings about the fingers' axis), then a pause for the swing to die down
        ok = self._go((hx, hy, max(hz, 0.0) + 0.10), plan.yaw, tol=0.015, allowance=60, gripper=1.0, speed=CARRY_SPEED)
        self._gripper(1.0, 4)
        ok = ok and self._go((hx, hy, hz), plan.yaw, tol=0.01, allowance=30, gain=0.6, gripper=1.0, speed=CARRY_SPEED,
                             stall=0.03)
        if getattr(self, "debug", None) is not None:
            self.debug(self, (hx, hy, hz))
        self._gripper(-1.0, 8)
        self._grasp = None
        self._go((hx, hy, hz + 0.08), plan.yaw, tol=0.02, allowance=15, gripper=-1.0)
        if not ok:
            return self._result("place", False, "unreachable" if self.steps_left > 0 else "step limit", s0,
                                {"place_position": [round(v, 4) for v in (target[0], target[1])]})
        return self._result("place", True, None, s0,
                            {"place_position": [round(float(target[0]), 4), round(float(target[1]), 4), float(support)]})

    def park(self) -> ActionResult:
        """Move the hand above the workspace's far half and above its top (out of perception's box).
        Holding something, the hand stays where the pick lifted it: nothing is perceived between a
        pick and its place, and the suite's step limit has no steps for the round trip."""
        s0 = self.world.steps
        if self._grasp is not None:
            return self._result("park", True, None, s0, {"held": True})
        ok = self._go(PARK, -0.5 * math.pi, tol=0.03, allowance=40)
        return self._result("park", ok, None if ok else "unreachable", s0, {})
