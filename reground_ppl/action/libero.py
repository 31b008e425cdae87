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

* **rim** for open vessels (bowl, ramekin, mug, basket, pot): the fingers straddle the wall at a
  rim point, closing radially, 2 cm below the rim;
* **top** for everything else: the fingers straddle the object's centre across its narrow side
  (or its long side, where that fits between them), ``min(2.5 cm, h/2)`` below its top; where
  the hand's body would come down on a neighbour, across the narrow side 1–3 cm off the middle
  along the long side (the pads still on the object; the held offset records the shift), or
  across it at a slant of :data:`SLANTS` where the slanted chord still fits between the open
  fingers (closing, they turn the object square to their pads; the hand's body turns away);

of the candidates, the first whose fingers and hand come down clear of what stands around
(:func:`plan_grasp`, :func:`grasp_clearance`). An object the look sees leaning on a narrower
support (a bowl over a ramekin's rim) is aimed by the foot it will settle onto when let go, not
by its centre (:func:`leaning_rest`).

A place lowers the held object's bottom to 1 cm above the target's top (``on``: the reference
anchor's top; else the table) and opens.

**Transits** (to above a grasp, above a place, to the park) keep clear of what stands on the table,
as the arm's last look saw it (its RGB-D points, the picked object's own left out): the hand rises
first when anything within the hand's reach of the straight path (:data:`HAND_REACH` either side:
the Panda's hand is 20 cm across its fingers) stands higher than the hand would pass,

.. math:: z_{pass} = \max\Big(\max_{d(q,\,\text{path}) < r} q_z + c - u,\;
          \max_{d(q,\,\text{path} + o) < r_o + c} q_z + c + b\Big),

with ``c`` the clearance, ``u`` the hand's underside above its point, ``b`` how far the held
object hangs below the hand, ``o`` its centre's offset from the hand and ``r_o`` its radius (the
object must clear what is under its own path, the hand what is beside it).

Success is not the arm's to say: the benchmark asks the
environment's goal check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import cv2
import numpy as np

from ..anchoring.scene import Anchor
from ..frame import GridSpec, Workspace
from ..perception.attributes import geometry
from ..perception.libero import BASE_X, LIBERO_WORKSPACE
from ..perception.pipeline import stacked_positions
from ..perception.stacked import segment_stacked
from .robot import ActionResult

__all__ = ["LiberoArm", "GraspPlan", "plan_grasp", "pass_height", "body_obstacle", "grasp_clearance", "held_offset", "leaning_rest", "stopped_near", "RIM_LABELS", "HAND_BODY", "SLANTS", "PARK", "HAND_REACH", "CLEARANCE", "APPROACH"]

RIM_LABELS = frozenset({"bowl", "ramekin", "mug", "cup", "basket", "pot", "pan", "mixing_bowl"})
PARK = (0.62, 0.0, 0.42)  # table frame: above the workspace's far half, above z = 0.3 (not perceived)
POS_SCALE, ROT_SCALE = 0.05, 0.5  # OSC's output limits for ±1
APPROACH = 0.08  # the hand comes down onto a grasp or a place from this high above it, and lifts as high (m)
CARRY_SPEED = 0.5  # the held object's lift and descents: at most 2.5 cm a step (50 cm/s)
INTEGRAL_GAIN = 0.2  # the servo's integral term, per step (its proportional gain is 1)
TRANSIT_SPEED = 0.7  # the held object's moves between them: at most 3.5 cm a step
FINGER_OPEN = 0.039  # finger joint when open (m); the two fingers together span twice that
# the Panda hand's body around its site (m): half length along the fingers' axis, half width across,
# its underside's height above the site (the fingers alone reach below)
HAND_BODY = (0.11, 0.04, 0.031)
PAD_HALF = 0.015  # half a finger pad's width across the fingers' axis (m)
LEAN_GAP = 0.01  # a leaning object's foot rests this far outside its support's wall (m)
SLANTS = (0.4, 0.7)  # a top grasp's slants off the narrow side (rad), where the hand's body needs them
HAND_REACH = 0.12  # how far the hand's body reaches either side of its path (m)
CLEARANCE = 0.03  # what a transit keeps above what stands beside and under it (m)


@dataclass(frozen=True)
class GraspPlan:
    """Where the hand closes (table frame), its yaw, and the held object's geometry."""

    kind: str  # "rim" | "top"
    point: tuple[float, float, float]
    yaw: float  # the fingers' closing axis in the table frame (rad)
    offset: tuple[float, float, float]  # the object's centre minus the grasp point (table frame)
    height: float  # the object's height
    bottom_below: float  # how far the object's bottom is below the grasp point


def plan_grasp(anchor: Anchor, points: np.ndarray | None = None, cloud: np.ndarray | None = None,
               centre=None, rest=None) -> GraspPlan:
    """The grasp for ``anchor`` (module docstring). ``points``: its percept's ``(N, 3)`` points
    (table ``x, y``, height above the table), when the arm's look found them: the top, the rim's
    radius and the narrow axis come from them; without them a 6 cm object of the anchor's height.
    ``cloud``: the rest of the look's points; of the candidate grasps (a rim's four sides, the
    side facing the table's middle line first; a top grasp across the narrow side, or across the
    long one where it fits the open fingers, then across the narrow side 1, 2 or 3 cm either way
    along the long side while the pads stay on it, then across it at a slant, 0.4 or 0.7 rad
    either way, where the chord ``w / cos a`` fits the open fingers) the first whose fingers and hand come down clear of
    them (:func:`grasp_clearance`) within 5 mm of the clearest. ``centre``: the object's centre
    on the table as the look measured it (default the anchor's: a stacked object's anchor is
    where the grid reads "on", not its centre). ``rest``: where on the table the object comes to
    rest when let go, where that is not its centre (:func:`leaning_rest`): the plan's offset
    points there, so that a place aims it."""
    c = np.asarray(anchor.position, dtype=float).copy()
    if centre is not None:
        c[:2] = np.asarray(centre, dtype=float)[:2]
    have = points is not None and len(points) > 10
    top = float(np.percentile(points[:, 2], 98)) if have else max(2.0 * c[2], 0.02)
    # its bottom: its lowest points (an object standing on a box or the cabinet is not on the table)
    bottom = max(float(np.percentile(points[:, 2], 1)), 0.0) if have else 0.0
    cz = 0.5 * (top + bottom) if have else float(c[2])  # its centre's height (a stacked anchor's is the grid's)
    xy = points[:, :2] if have else None
    plans = []
    if anchor.top_label in RIM_LABELS:
        radius = 0.03
        if have:  # half the width across the view (the far side's depth is hidden, not its width)
            lo, hi = np.percentile(xy[:, 1], [2, 98])
            radius = 0.5 * float(hi - lo)
        radius = max(radius - 0.006, 0.01)  # the wall's middle, a little inside the outline
        z = max(top - 0.02, 0.01)
        # the fingers close radially at the rim point: first the side facing the table's middle line
        # (y = 0, the yaw the hand starts with), then the robot's side, the other side, the far side
        side = -1.0 if c[1] > 0 else 1.0
        for u in ((0.0, side), (1.0, 0.0), (0.0, -side), (-1.0, 0.0)):
            point = (c[0] + u[0] * radius, c[1] + u[1] * radius, z)
            plans.append(GraspPlan("rim", point, math.atan2(u[1], u[0]), (-u[0] * radius, -u[1] * radius, cz - z),
                                   top - bottom, z - bottom))
    else:
        closings, z = [-0.5 * math.pi], max(top - min(0.025, 0.5 * top), 0.01)
        shifts: list[tuple[float, float]] = []
        if have:
            P = xy - xy.mean(0)
            _, V = np.linalg.eigh(P.T @ P)
            minor = math.atan2(V[1, 0], V[0, 0])  # the minor axis: fingers close across the narrow side
            closings = [minor]
            lo, hi = np.percentile(P @ V[:, 1], [2, 98])
            if hi - lo < 2 * FINGER_OPEN - 0.01:  # the long side fits between the open fingers too
                closings.append(minor + 0.5 * math.pi)
            # across the narrow side off the middle, along the long side, the pads still on the object
            reach = 0.5 * float(hi - lo) - PAD_HALF
            shifts = [(minor, sign * d) for d in (0.01, 0.02, 0.03) if d <= reach for sign in (1.0, -1.0)]
            # across the narrow side at a slant, where the slanted chord still fits between the open
            # fingers (closing, they turn the object square to their pads): the hand's body turns away
            lo, hi = np.percentile(P @ V[:, 0], [2, 98])
            shifts += [(minor + sign * a, 0.0) for a in SLANTS
                       if (hi - lo) / math.cos(a) < 2 * FINGER_OPEN - 0.01 for sign in (1.0, -1.0)]
        for closing in closings:
            closing = (closing + math.pi) % math.pi - math.pi  # in [−π, 0): a gripper is symmetric under π
            plans.append(GraspPlan("top", (c[0], c[1], z), closing, (0.0, 0.0, cz - z), top - bottom, z - bottom))
        for closing, d in shifts:
            u = (-math.sin(closing) * d, math.cos(closing) * d)  # along the long side
            closing = (closing + math.pi) % math.pi - math.pi
            plans.append(GraspPlan("top", (c[0] + u[0], c[1] + u[1], z), closing, (-u[0], -u[1], cz - z),
                                   top - bottom, z - bottom))
    if rest is not None:
        plans = [replace(p, offset=(float(rest[0]) - p.point[0], float(rest[1]) - p.point[1], p.offset[2]))
                 for p in plans]
    if cloud is None or len(plans) == 1:
        return plans[0]
    over = [grasp_clearance(cloud, p) for p in plans]
    best = min(over)
    return next(p for p, o in zip(plans, over) if o <= best + 0.005)


def leaning_rest(centre, width: float, support_centre, support_width: float, gap: float = LEAN_GAP):
    r"""Where an object seen on a narrower support comes to rest when let go, or None where it
    stands on it. ``centre``, ``support_centre``: table ``x, y``; ``width``, ``support_width``:
    their widths across the view. An object wider than its support whose centre lies beyond the
    support's rim (``d > r_s``, ``d`` the centres' distance) cannot stand flat on it: it leans on
    the support's rim, its foot on the support's far side from its centre, against the support's
    wall, and when let go it settles onto that foot (libero_spatial task 5: the bowl on the
    ramekin lies 51° over, its centre 8 cm from the ramekin's; it came to rest where its foot
    was). The foot:

    .. math:: f = s + (r_s + g)\,\frac{c - s}{\lVert c - s\rVert}

    with ``g`` the gap of the foot outside the wall."""
    c, sc = np.asarray(centre, dtype=float)[:2], np.asarray(support_centre, dtype=float)[:2]
    rs, d = 0.5 * float(support_width), float(np.linalg.norm(c - sc))
    if support_width >= width or d <= rs:
        return None
    return sc + (rs + gap) * (c - sc) / d


def grasp_clearance(cloud: np.ndarray | None, plan: GraspPlan) -> float:
    """How far what stands around ``plan``'s grasp rises into the open fingers' way (their pads
    reach 1.2 cm below the grasp point, between :data:`FINGER_OPEN` and 6.6 cm either side of it)
    or the hand's (:data:`HAND_BODY`) as the hand comes down; 0 when clear."""
    if cloud is None or len(cloud) == 0:
        return 0.0
    d = cloud[:, :2] - np.asarray(plan.point[:2])
    along = np.abs(d @ np.array([math.cos(plan.yaw), math.sin(plan.yaw)]))
    across = np.abs(d @ np.array([-math.sin(plan.yaw), math.cos(plan.yaw)]))
    z = plan.point[2]
    over = 0.0
    fingers = (along > FINGER_OPEN - 0.004) & (along < 0.07) & (across < PAD_HALF)
    if fingers.any():
        over = max(over, float(cloud[fingers, 2].max()) - (z - 0.012))
    body = (along < HAND_BODY[0]) & (across < HAND_BODY[1])
    if body.any():
        over = max(over, float(cloud[body, 2].max()) - (z + HAND_BODY[2] - 0.005))
    return max(over, 0.0)


def _segment_distance(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points ``(N, 2)`` to the segment ``a``–``b``; ``inf`` for those behind ``a``
    (what the motion leaves behind it stood beside the hand and the object before they moved)."""
    ab = b - a
    t = ((xy - a) @ ab) / max(float(ab @ ab), 1e-9)
    d = np.linalg.norm(xy - (a + np.clip(t, 0.0, 1.0)[:, None] * ab), axis=1)
    return np.where(t > 0.0, d, np.inf)


def pass_height(cloud: np.ndarray | None, start, end, hang: float = 0.0, offset=(0.0, 0.0), radius: float = 0.0,
                reach: float = HAND_REACH, clearance: float = CLEARANCE) -> float:
    """The lowest height the hand may pass at from ``start`` to ``end`` (table ``x, y``) over the
    points ``cloud`` ``(N, 3)`` (module docstring, "Transits"): its body (its underside
    :data:`HAND_BODY` above the hand's point) clear of what stands within ``reach`` of its path,
    the held object (centred ``offset`` from the hand, ``radius`` across, hanging ``hang`` below
    it) clear of what stands under its own path; 0 when nothing is near."""
    if cloud is None or len(cloud) == 0:
        return 0.0
    a, b = np.asarray(start, dtype=float)[:2], np.asarray(end, dtype=float)[:2]
    xy, z = cloud[:, :2], cloud[:, 2]
    need = 0.0
    near = _segment_distance(xy, a, b) < reach
    if near.any():
        need = float(z[near].max()) + clearance - HAND_BODY[2]
    if hang > 0.0:
        off = np.asarray(offset, dtype=float)[:2]
        under = _segment_distance(xy, a + off, b + off) < radius + clearance
        if under.any():
            need = max(need, float(z[under].max()) + clearance + hang)
    return max(need, 0.0)


def body_obstacle(cloud: np.ndarray | None, xy, yaw: float) -> float:
    """The highest point under the hand's body (:data:`HAND_BODY`) with the hand at ``xy`` and its
    fingers closing along ``yaw`` (table frame); 0 when nothing is there."""
    if cloud is None or len(cloud) == 0:
        return 0.0
    d = cloud[:, :2] - np.asarray(xy, dtype=float)[:2]
    along = d @ np.array([math.cos(yaw), math.sin(yaw)])
    across = d @ np.array([-math.sin(yaw), math.cos(yaw)])
    under = (np.abs(along) < HAND_BODY[0]) & (np.abs(across) < HAND_BODY[1])
    return float(cloud[under, 2].max()) if under.any() else 0.0


def stopped_near(target, hand, stall: float) -> bool:
    """Whether a descent that stopped with the hand at ``hand`` reached ``target`` (table frame):
    within ``stall`` of it across the table and not stopped more than ``stall`` above it. Below it
    counts as there: the arm's controller lags across on a long reach and sinks a little, and a
    hand at or below a grasp's height has its fingers round the object."""
    d = np.asarray(target, dtype=float) - np.asarray(hand, dtype=float)
    return bool(-d[2] < stall and np.hypot(d[0], d[1]) < stall)


def held_offset(offset, turn: float) -> np.ndarray:
    """A held object's centre minus the hand's point (``offset``, ``(3,)``, table frame) after the
    hand turns by ``turn`` (rad) about its downward axis: its ``x, y`` turned with it, its height
    kept. The table frame is the world turned a half turn about z, so a turn is the same in both."""
    c, s = math.cos(turn), math.sin(turn)
    o = np.asarray(offset, dtype=float)
    return np.array([c * o[0] - s * o[1], s * o[0] + c * o[1], o[2]])


def _azimuth(p) -> float:
    """A table-frame point's bearing about the robot's base (world frame: the table frame turned a
    half turn, the base at ``x =`` :data:`~reground_ppl.perception.libero.BASE_X`)."""
    return math.atan2(-float(p[1]), BASE_X - float(p[0]))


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

    def __init__(self, world, workspace: Workspace = LIBERO_WORKSPACE, grid: GridSpec | None = None):
        self.world = world
        self.workspace = workspace
        self.grid = grid  # the perceiver's stack_grid: a look places stacked objects as perception does
        self.looks = 0
        self._grasp: GraspPlan | None = None
        self._grasp_theta: float | None = None  # the hand's yaw (world frame) when the grasp closed
        self._cloud: np.ndarray | None = None  # the last look's points on the table (transits keep clear)
        self._centre = None  # the last look's centre of the object it found (table frame)
        self._rest = None  # where that object comes to rest when let go, if not its centre (leaning_rest)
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
        """The points of the percept nearest ``anchor`` (within ``limit``; positions as perception
        gives them, a stacked object's where the grid reads "on", :attr:`grid`), from a fresh RGB-D
        frame of the world's camera (as the pybullet arm looks before it grasps); its measured centre
        is kept for the grasp."""
        frame = self.world.render()
        self.looks += 1
        percepts, height, _ = segment_stacked(frame.rgb, frame.depth, frame.camera, self.workspace, seed=self.looks)
        best, dist, mask = None, limit, None
        self._rest = None
        geoms = [geometry(pc.points, pc.base, pc.hidden) for pc in percepts]
        for pc, g, p in zip(percepts, geoms, stacked_positions(percepts, geoms, self.grid)):
            d = float(np.linalg.norm(np.asarray(p) - np.asarray(anchor.position)))
            if d < dist:
                best, dist, mask, self._centre = pc.points, d, pc.mask, g.position
                s = getattr(pc, "support", -1)
                self._rest = None if s is None or s < 0 else \
                    leaning_rest(g.position, g.width_y, geoms[s].position, geoms[s].width_y)
        self._cloud = self._scene_points(frame, height, mask)
        return best

    def _scene_points(self, frame, height: np.ndarray, skip: np.ndarray | None) -> np.ndarray:
        """The frame's points on the table (``x, y`` and height above it), every 2nd pixel, the
        ``skip`` pixels (the object about to be picked) left out."""
        pts = frame.camera.backproject(frame.depth.astype(np.float64))
        ws = self.workspace
        keep = (height > 0.005) & (pts[..., 0] >= ws.x[0]) & (pts[..., 0] <= ws.x[1]) & \
            (pts[..., 1] >= ws.y[0]) & (pts[..., 1] <= ws.y[1]) & (height < ws.z[1])
        if skip is not None:
            keep &= ~cv2.dilate(skip.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        keep[1::2, :] = False
        keep[:, 1::2] = False
        out = pts[keep]
        out[:, 2] = height[keep]
        return out

    def _transit(self, target, yaw: float, hang: float = 0.0, offset=(0.0, 0.0), radius: float = 0.0,
                 **servo) -> bool:
        """Servo to ``target`` (as :meth:`_go`), over what stands near the straight path: up to the
        pass height first where it is higher than the hand and the target (module docstring)."""
        target = np.asarray(target, dtype=float)
        p, _ = self.hand()
        z = pass_height(self._cloud, p, target, hang, offset, radius)
        if z > min(p[2], target[2]) + 0.005:
            z = max(z, target[2])
            if z > p[2] + 0.005:  # up where the hand stands
                servo_up = dict(servo, tol=max(servo.get("tol", 0.01), 0.03))
                if not self._go((p[0], p[1], z), yaw, **servo_up):
                    return False
            if z > target[2] + 0.005:  # across at that height, then down
                servo_over = dict(servo, tol=max(servo.get("tol", 0.01), 0.03))
                if not self._go((target[0], target[1], z), yaw, **servo_over):
                    return False
        return self._go(target, yaw, **servo)

    def hand_yaw(self) -> float:
        """The hand's yaw about the world's z (its x axis, the fingers' closing axis), from the joint state."""
        _, R = self.hand()
        return math.atan2(R[1, 0], R[0, 0])

    def _wrist_margin(self, target, theta: float) -> float:
        """The wrist's last joint's margin to its limits (rad; negative: past one) with the hand at
        ``target`` (table frame) and yaw ``theta`` (world frame) (:meth:`_wrist_yaw`)."""
        p0, _ = self.hand()
        now = self.hand_yaw()
        q7 = float(self.world.env.sim.data.qpos[self._robot._ref_joint_pos_indexes[-1]])
        lo, hi = self.world.env.sim.model._model.jnt_range[self._robot._ref_joint_indexes[-1]]
        turn = _azimuth(target) - _azimuth(p0)  # the base joint's turn, about the robot's base
        return float(min(q7 + turn - (theta - now) - lo, hi - (q7 + turn - (theta - now))))

    def _wrist_yaw(self, target, yaw: float) -> tuple[float, float]:
        """The hand's yaw (world frame) for fingers closing along ``yaw`` (table frame) at
        ``target``, and the wrist's last joint's margin to its limits there (rad; negative: past a
        limit). Of the yaws equal under a half turn (the gripper's symmetry), the nearest to the
        hand's while its wrist stays inside its limits, else the nearest that keeps 0.2 rad from
        them, else the one farthest inside them: that
        joint turns the hand about its downward axis and the base joint about the world's z, so the
        hand's yaw is the base's angle minus the wrist's (plus a constant), and the base turns
        toward the target. A wrist driven against its limit leaves the controller's rotation
        unmet, and the operational-space controller then swings the whole arm."""
        now = self.hand_yaw()
        base = yaw + math.pi * round((now - yaw) / math.pi)
        options = sorted((base + k * math.pi for k in (-1, 0, 1)), key=lambda t: abs(t - now))
        margins = [self._wrist_margin(target, t) for t in options]
        # the nearest while it stays inside the limits (a half-turn flip of a held object on the way
        # down swings it off its place), else the nearest with 0.2 rad to spare, else the most inside
        k = 0 if margins[0] > 0.05 else next((i for i, m in enumerate(margins) if m > 0.2), int(np.argmax(margins)))
        return options[k], float(margins[k])

    def _go(self, target, yaw: float, tol: float = 0.01, allowance: int = 40, gain: float = 1.0,
            gripper: float | None = None, speed: float = 1.0, stall: float = 0.0, theta: float | None = None) -> bool:
        """Servo the hand to ``target`` (table frame), its fingers closing along ``yaw`` (table
        frame), or with ``theta`` the hand's yaw itself (world frame: a held object's offset from
        the hand turns with it, and a half turn would put it on the other side); True when reached."""
        target = np.asarray(target, dtype=float)
        # the fingers close along the hand's x; the table frame is the world turned half a turn, which
        # the gripper's symmetry under a half turn absorbs: of the yaws equal to ``yaw`` under a half
        # turn, the nearest to the hand's that the wrist's last joint reaches: that joint turns the
        # hand about its downward axis and the base joint about the world's z, so the hand's yaw
        # is the base's angle minus the wrist's (plus a constant), and the base turns toward the target
        if theta is None:
            theta, _ = self._wrist_yaw(target, yaw)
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
        integral = np.zeros(3)
        for _ in range(allowance):
            if self.steps_left <= 0:
                return False
            p, R = self.hand()
            err = target - p
            if np.linalg.norm(err) < tol:
                return True
            trail.append(p)
            if stall and len(trail) > 3 and np.linalg.norm(trail[-1] - trail[-4]) < 0.002:
                return stopped_near(target, p, stall)  # stopped (by contact: a descent onto a support)
            if len(trail) > 6 and np.linalg.norm(err) < 2 * tol and np.linalg.norm(trail[-1] - trail[-6]) < 0.003:
                return True  # settled near enough: the rest of the allowance would buy millimetres
            d_world = np.array([-err[0], -err[1], err[2]])  # table → world directions
            if np.linalg.norm(err) < 0.04:  # the integral takes out the controller's offset (a held weight, a far reach)
                integral += d_world
            a = np.zeros(7)
            v = (gain * d_world + INTEGRAL_GAIN * integral) / POS_SCALE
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
    def pick(self, anchor: Anchor, others: Sequence[Anchor] = (), *, points: np.ndarray | None = None,
             missed: str | None = None) -> ActionResult:
        """Grasp ``anchor``'s object (module docstring) and lift it :data:`APPROACH` (8 cm) (``missed``,
        the kind of a grasp that missed before, changes nothing: this arm plans its grasps itself)."""
        s0 = self.world.steps
        self._centre = self._rest = None
        if points is None:
            points = self.look(anchor)
        plan = plan_grasp(anchor, points, self._cloud, self._centre, self._rest)
        x, y, z = plan.point
        above = (x, y, z + APPROACH)
        ok = self._transit(above, plan.yaw, tol=0.015, allowance=60, gripper=-1.0)
        ok = ok and self._go((x, y, z), plan.yaw, tol=0.008, allowance=30, gain=0.8, gripper=-1.0, stall=0.015)
        if not ok:
            return self._result("pick", False, "unreachable" if self.steps_left > 0 else "step limit", s0,
                                {"grasp": {"kind": plan.kind}})
        self._gripper(1.0, 10)
        self._grasp = plan
        self._grasp_theta = self.hand_yaw()  # the held object's offset is the plan's at this hand yaw
        self._go((x, y, z + APPROACH), plan.yaw, tol=0.015, allowance=30, gripper=1.0, speed=CARRY_SPEED)
        if not self.holding:
            self._grasp = None
            return self._result("pick", False, "missed", s0, {"grasp": {"kind": plan.kind}, "gap": self.finger_gap()})
        return self._result("pick", True, None, s0, {"grasp": {"kind": plan.kind}, "gap": round(self.finger_gap(), 4)})

    def place(self, position, others: Sequence[Anchor] = (), *, relation: str | None = None,
              reference: Anchor | None = None, any_yaw: bool = False, budget: int | None = None,
              edge: float | None = None) -> ActionResult:
        """Lower the held object at ``position`` (``on`` a reference: onto its top) and let go (no spot
        search: ``any_yaw``, the planning ``budget`` and the ``edge`` margin have nothing to bound).
        The result's ``spot`` is where the object's centre was aimed: the loop's next look confirms
        the place there or takes it back."""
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
        hz = support + 0.01 + plan.bottom_below  # the held object's bottom 1 cm above the support
        theta, offset, hz = self._place_pose(plan, target, hz)
        # the hand goes where the object's centre lands at the target
        hx, hy = target[0] - offset[0], target[1] - offset[1]
        # the held object's radius about its centre: a rim-held bowl's is its rim's; a top-held object's half width
        radius = float(np.hypot(*plan.offset[:2])) + 0.01 if plan.kind == "rim" else 0.04
        # slowly (a rim-held bowl swings about the fingers' axis), then a pause for the swing to die down
        ok = self._transit((hx, hy, max(hz, 0.0) + APPROACH), theta, plan.bottom_below, offset, radius, tol=0.015,
                           allowance=60, gripper=1.0, speed=TRANSIT_SPEED, theta=theta)
        self._gripper(1.0, 4)
        ok = ok and self._go((hx, hy, hz), theta, tol=0.01, allowance=30, gain=1.0, gripper=1.0, speed=CARRY_SPEED,
                             stall=0.03, theta=theta)
        if getattr(self, "debug", None) is not None:
            self.debug(self, (hx, hy, hz))
        self._gripper(-1.0, 8)
        self._grasp = None
        self._go((hx, hy, hz + 0.08), theta, tol=0.02, allowance=15, gripper=-1.0, theta=theta)
        if not ok:
            return self._result("place", False, "unreachable" if self.steps_left > 0 else "step limit", s0,
                                {"place_position": [round(v, 4) for v in (target[0], target[1])]})
        return self._result("place", True, None, s0,
                            {"place_position": [round(float(target[0]), 4), round(float(target[1]), 4), float(support)],
                             "spot": [round(float(target[0]), 4), round(float(target[1]), 4)]})

    def _place_pose(self, plan: GraspPlan, target: np.ndarray, hz: float) -> tuple[float, np.ndarray, float]:
        """The hand's yaw at the place (world frame), the held object's offset from the hand there
        and the hand's height. The offset turns with the hand: by :func:`held_offset` of the hand's
        turn since the grasp closed (a rim-held bowl hangs on the side of the hand its wall was on,
        so a half turn of the hand, equal for the fingers, is not equal for the bowl). Of the grasp's
        yaw and a quarter turn either way (a half turn only where none of them is in the wrist's
        reach), those the wrist reaches at the place (:meth:`_wrist_margin`) first, then the one
        whose hand body (:data:`HAND_BODY`) has least standing under it at the place; where
        something still stands under it, the object is let go above it."""
        now = self.hand_yaw()
        theta0 = now if self._grasp_theta is None else self._grasp_theta
        theta0 = now + (theta0 - now + math.pi) % (2 * math.pi) - math.pi  # the grasp's yaw, on the hand's side of ±π
        best = None
        for turn in (0.0, 0.5 * math.pi, -0.5 * math.pi, math.pi):
            if turn == math.pi and best[3]:
                break
            theta = theta0 + turn
            off = held_offset(plan.offset, turn)
            over = body_obstacle(self._cloud, target[:2] - off[:2], theta) - (hz + HAND_BODY[2])
            wrist = self._wrist_margin((target[0] - off[0], target[1] - off[1], hz), theta) > 0.2
            # a turn where the wrist reaches it, and only where it clears a centimetre more
            if best is None or (wrist, -over) > (best[3], -best[0] + 0.01):
                best = (over, theta, off, wrist)
        over, theta, off, _ = best
        return theta, off, hz + max(0.0, over + CLEARANCE / 3)

    def park(self) -> ActionResult:
        """Move the hand above the workspace's far half and above its top (out of perception's box).
        Holding something, the hand stays where the pick lifted it: nothing is perceived between a
        pick and its place, and the suite's step limit has no steps for the round trip."""
        s0 = self.world.steps
        if self._grasp is not None:
            return self._result("park", True, None, s0, {"held": True})
        ok = self._transit(PARK, -0.5 * math.pi, tol=0.03, allowance=40)
        return self._result("park", ok, None if ok else "unreachable", s0, {})
