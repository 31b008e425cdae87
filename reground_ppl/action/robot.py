"""The robot: a Panda hanging over the table that picks up anchored objects and puts them down.

One URDF, two models: pybullet simulates the arm (joint position control with the URDF's force
limits, friction grasps: no constraint ever glues an object to the hand, no object is ever moved
but by contact), pinocchio plans it (:mod:`.arm`). The base hangs 1.05 m above the table's centre
line (``x = 0.45``): mounted on the table, the Panda's top-down reach (≈ 0.72 m) leaves at best
78 % of the 0.8 × 0.8 m workspace reachable (measured for bases behind, beside and in front of the
workspace); hanging, it reaches nearly all of it (figures in the README).

**A pick** (:meth:`Robot.pick`): look (render the world's camera, segment, take the percept nearest
the anchor: :mod:`.grasp`), plan a grasp, then pre-grasp 10 cm above → straight descent → close
(force-limited) → lift to the transfer height. **A place** (:meth:`Robot.place`): the nearest free
spot that keeps the relation and has room for the hand (:mod:`.place`) → transfer at a safe height
→ descend until the object's bottom is 1 cm above its support (a rim- or neck-held one, hanging
tilted, onto it: it turns back level about the fingers) → open (wider while a finger still touches
it) → retreat. Every Cartesian segment is IK at 1 cm
waypoints and joint interpolation (:mod:`.motion`), checked for collisions before it is executed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ..anchoring.scene import Anchor
from ..errors import ActionError
from ..frame import DEFAULT_WORKSPACE, Workspace
from ..perception.segment import segment
from ..perception.sim import Lighting, World, p
from .arm import ARM_DOF, ArmKinematics, top_down
from .grasp import LEAN_SHARE, NECKED, Footprint, Grasp, footprint_of, is_lying, is_round, mug_rim_grasps, \
    plan_grasp
from .motion import Arm, CollisionChecker, Obstacle
from .place import HANGING_SLACK, Disc, Hand, distance_to, free_spots, hand_clear, rect_of, spot_rank
from .plan import HeldObject, PickPlan, PlacePlan, Refusal

__all__ = ["ArmConfig", "ActionResult", "Robot", "PARK", "COMFORT_HANGING"]

# folded up behind the hanging base, above the camera's field of view
PARK = (0.0, 1.3, 0.0, -2.31, 0.0, 1.83, 0.785)
# the highest transfer: above it the poses near the hanging base run out of reach
MAX_TRANSFER = 0.45
# the null-space posture of the IK: reaching down in front of the base, gripper vertical
COMFORT_HANGING = (0.0, -1.4, 0.0, -0.5, 0.0, 2.2, 0.785)
# the hand's lean about its closing direction (rad), tried in turn: straight down first; under the
# hanging base straight down runs out of reach (a ~6 cm disc at table height), 0.1 rad covers it
TILTS = (0.0, 0.1, -0.1, 0.2, -0.2)
PLACE_GAP = 0.02  # between the placed object's footprint and the others' (m)
EDGE_MARGIN = 0.02  # between the placed object's footprint and the workspace's edge (m)
# where the hand, pointing down, waits with an object out of the camera's view (the view's top
# edge passes 0.33 m above the table's far side, x = 0.75)
CARRY = np.array([0.75, 0.0, 0.58])
# obstacles this near (m, between footprints) the grasped object set the height it is lifted to
NEAR = 0.10
# the largest joint change (rad) of a joint move up at the start of a park (a vertical line's stand-in)
MAX_JOINT_RISE = 2.0
# how far (rad) a rim- or neck-held object is taken to hang tilted in the carried object's collision
# check: at 0.35 table 92's mug (hanging ~35°) no longer sweeps the pot, the arm bench's rim/neck
# placements stay as they were (at 0.6 trial 220's bowl, carried higher, swung and landed 4.5 cm off)
HANG_TILT = 0.35
# how far (m) a held object may have slid down in the fingers since the grasp: a transfer keeps it
# clear so first (independent table 85: a block grasped 2 cm off its centre slid 2.9 cm on the lift,
# and the joint move across, clear by 3.5 cm for the object as grasped, pushed a mug 4 cm)
SLIP = 0.03
# a footprint this many times as long as wide is planned around as its rectangle, else as a disc
ELONGATED = 1.15
# how far (m) the open hand steps back along the closing axis from a placed object one finger still
# touches, before it rises (:meth:`Robot._step_off`)
STEP_OFF = 0.012
# the fingers held apart this far (m) past the hand's opening: an object pressing between them
FORCED_OPEN = 0.0005
NECK_START = 0.72  # a bottle's collision cylinder narrows above this share of its height …
NECK_SHARE = 0.5  # … to this share of its body's radius


@dataclass(frozen=True)
class ArmConfig:
    """Where the arm hangs and how it grasps: the base's position and yaw (upside down by default), the parked
    and comfortable postures, the hand's opening and the finger forces."""
    base_position: tuple[float, float, float] = (0.45, 0.0, 1.05)
    base_yaw: float = 0.0
    inverted: bool = True
    park: tuple[float, ...] = PARK
    comfort: tuple[float, ...] = COMFORT_HANGING
    opening: float = 0.08  # the Panda hand's largest opening (m)
    # a body grasp with this clearance a side (m) where every other grasp is refused (None: "too wide")
    tight_clearance: float | None = None
    finger_force: float = 20.0  # N per finger
    # N per finger for a rim or neck grasp (the object hangs off a small contact and swings): 70 N
    # in all, the Panda hand's continuous force; a bottle's neck grasp tilts half as much as at 20 N
    hanging_force: float = 35.0
    pregrasp: float = 0.10  # above the grasp (m)
    transfer_clearance: float = 0.06  # the held object's bottom above the tallest obstacle (m)
    release_height: float = 0.01  # the held object's bottom above its support at release (m)
    # a rim- or neck-held object hangs tilted about the fingers (a bowl by its wall's slope): its
    # bottom is put down onto the support — the low side touches first and the object turns back
    # level about the fingers as the hand comes down — its bottom this far (m) above the support
    # at the release (dropped from 1 cm, a tilted bowl lands on its low side and slides)
    hanging_release_height: float = 0.0
    # a neck-held bottle's transfer takes this many times as long: swung fast, a 25 cm bottle turned
    # in the fingers (1.2 rad, staying at 0.64) and toppled when put down (measured on the bottles of
    # trials 9 + 18k: at 2, 225 upright 2.7 cm off instead of toppled; 207 topples either way)
    neck_slowdown: float = 2.0
    speed: float = 0.30  # Cartesian (m/s)
    joint_speed: float = 1.5  # rad/s at the fastest joint in joint moves
    look_resolution: tuple[int, int] = (320, 240)
    workspace: Workspace = field(default_factory=lambda: DEFAULT_WORKSPACE)


@dataclass
class ActionResult:
    """What one pick, place or park did: whether it was executed, the reason when not (``unreachable``,
    ``blocked``, ``too wide``, ``slipped``, ``missed``), the object's resting pose (the simulator's truth,
    for checking only), the simulated seconds and details."""
    action: str  # "pick" | "place" | "park"
    executed: bool
    reason: str | None  # None | "unreachable" | "blocked" | "too wide" | "slipped" | "missed"
    object_pose: tuple[float, float, float, float] | None  # simulator truth after the action
    seconds_simulated: float
    detail: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The result as the ``actions[]`` entry of ``run --json``: action, executed, reason, simulated
        seconds, the object's pose."""
        doc = {"action": self.action, "executed": self.executed, "reason": self.reason,
               "seconds_simulated": round(self.seconds_simulated, 3)}
        if self.object_pose is not None:
            doc["object_pose"] = [round(float(v), 4) for v in self.object_pose]
        doc["detail"] = self.detail
        return doc


def _finite_point(value, what: str, n: int = 3) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ActionError(f"{what}: expected {n} numbers, got {value!r}") from None
    if v.shape[0] != n:
        raise ActionError(f"{what}: expected {n} numbers, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise ActionError(f"{what}: must be finite, got {v.tolist()}")
    return v


class _Unreachable(Exception):
    pass


class _OutOfBudget(Exception):
    """The planning budget of an action (IK iterations) is spent."""


@dataclass(frozen=True, eq=False)
class _PlaceSetting:
    """What a place is planned among (:meth:`Robot._place_setting`): the held object, the relation
    and the reference's footprint (``onto``: the object goes onto or into it, at ``support_z``), the
    others' collision cylinders, footprints (rectangles where elongated) and plain discs, where the
    hand is (``here``, joints ``q``), the release height ``g_z`` of the grasp point, the lowest safe
    transfer, the hand's leans, opening at the release, turns (``spin``: any quarter turn) and the
    hand the free spots must clear (``None``: checked per turn)."""

    held: HeldObject
    relation: str | None
    ref: Disc | None
    onto: bool
    support_z: float
    obstacles: list[Obstacle]
    discs: list[Disc]
    plain: list[Disc]
    here: np.ndarray
    q: np.ndarray
    g_z: float
    safe: float
    tilts: tuple[float, ...]
    release: float
    spin: bool
    turns: tuple[float, ...]
    hand: Hand | None

    def grasp_point(self, spot, turn: float) -> tuple[float, float, float]:
        """The grasp point and the hand's yaw for the object's centre at ``spot`` with the hand
        turned ``turn``: it sits ``xy_offset`` from the object's centre (a rim grasp: at its wall),
        turned with the hand."""
        c, s_ = math.cos(turn), math.sin(turn)
        ox, oy = self.held.xy_offset
        y_t = float((self.held.grasp.yaw + turn + math.pi) % (2 * math.pi) - math.pi)
        return spot[0] - (c * ox - s_ * oy), spot[1] - (s_ * ox + c * oy), y_t


class Robot:
    """The Panda in ``world`` (same pybullet client), planned by pinocchio. See the module's text."""

    def __init__(self, world: World, config: ArmConfig = ArmConfig(), seed: int = 0):
        self.world = world
        self.config = config
        self.seed = int(seed)
        self._rng = np.random.default_rng(seed)
        self.kin = ArmKinematics(config.base_position, config.base_yaw, config.inverted, np.array(config.comfort))
        R = self.kin.base.rotation
        quat = _quaternion(R)
        self.arm = Arm(world.client, config.base_position, quat, np.array(config.park))
        self.checker = CollisionChecker(config.base_position, quat)
        self.frame_callback: Callable[[], None] | None = None
        self.held: HeldObject | None = None  # what the fingers hold, as the pick measured it
        self._looks = 0
        # the hand's lean (about its closing direction) and roll as the last pick or place left it
        self._lean = (0.0, 0.0)
        self._seen: list[Obstacle] = []  # the obstacles of the last look (for the fold to the park)
        self._last_look: list | None = None  # the percepts of the last pick's look
        # IK from the comfortable posture is a pure function of its target (the solver's restarts are
        # seeded): each answer kept, so a spot search that asks again (the other footprint model,
        # the rise-first heights) does not solve again
        self._ik_memo: dict[tuple, tuple[np.ndarray, bool, float]] = {}
        self.ik_iterations = 0  # IK iterations solved since the last action began (its planning cost)
        self._ik_limit: int | None = None  # … and the most it may spend (a place's budget)

    def close(self) -> None:
        """Release the robot's collision checker (its second physics client)."""
        self.checker.close()

    # --- proprioception ---------------------------------------------------------------------
    @property
    def holding(self) -> bool:
        """Fingers closed on something: commanded shut but held apart by more than 2 mm (a small
        bowl's wall is 3.2 mm thick; shut on nothing they read 0)."""
        return self.arm.finger_cmd < 0.01 and self.arm.finger_width() > 0.002

    def gripper_position(self) -> np.ndarray:
        """The held object's estimated centre from forward kinematics (no simulator truth): the
        grasp point lowered to the middle of the object's height below it."""
        q = self.arm.joints()
        g = self.kin.fk(q).translation.copy()
        if self.held is not None:
            g[2] -= self.held.offset - 0.5 * self.held.height
        return g

    # --- perception for grasping --------------------------------------------------------------
    def look(self, full: bool = False) -> list:
        """Percepts' points of what the world's camera sees (RGB-D → segmentation); at the look
        resolution, or ``full``: the camera's own (a mostly hidden object is a fragment at the
        coarser one)."""
        cam = self.world.camera if full else self.world.camera.scaled(*self.config.look_resolution)
        frame = self.world.render(Lighting(), camera=cam, noise=False)
        depth = frame.depth.astype(np.float64)
        depth = depth + self._rng.normal(0.0, 1.0, depth.shape) * self.world.depth_noise * depth**2
        self._looks += 1
        percepts, _, _ = segment(frame.rgb, depth.astype(np.float32), cam, self.config.workspace, seed=self._looks)
        return [pc.points for pc in percepts]

    def _match(self, anchors, percepts: list, limit: float = 0.06) -> list[Footprint | None]:
        """Each anchor's footprint: the percept whose points' centre is nearest its position."""
        centres = [np.median(P[:, :2], axis=0) for P in percepts]
        out: list[Footprint | None] = []
        for a in anchors:
            d = [math.hypot(c[0] - a.position[0], c[1] - a.position[1]) for c in centres]
            k = int(np.argmin(d)) if d else -1
            out.append(footprint_of(percepts[k], is_round(a), is_lying(a), tuple(self.world.camera.eye[:2]))
                       if k >= 0 and d[k] <= limit else None)
        return out

    def _match_by_points(self, anchor, percepts: list, reach: float = 0.02) -> Footprint | None:
        """The footprint of the one percept whose points pass within ``reach`` of the anchor's
        position, when no other does (:meth:`_match` measures to the points' centre, which the
        camera's view of a big mug's near wall and handle pulls 4 cm towards it: dialogue table 44
        missed a mug whose anchor lay 6.2 cm from that centre and inside its points)."""
        near = [k for k, P in enumerate(percepts)
                if float(np.min(np.hypot(P[:, 0] - anchor.position[0], P[:, 1] - anchor.position[1]))) <= reach]
        if len(near) != 1:
            return None
        return footprint_of(percepts[near[0]], is_round(anchor), is_lying(anchor), tuple(self.world.camera.eye[:2]))

    # --- planning -----------------------------------------------------------------------------
    def _ik(self, position, yaw: float, q0: np.ndarray, tilt: float = 0.0, roll: float = 0.0) -> np.ndarray:
        if self._ik_limit is not None and self.ik_iterations >= self._ik_limit:
            raise _OutOfBudget()
        key = None
        if np.array_equal(q0, self.config.comfort):
            key = (*(float(v) for v in position), float(yaw), float(tilt), float(roll))
        hit = self._ik_memo.get(key) if key is not None else None
        if hit is None:
            res = self.kin.ik(top_down(position, yaw, tilt, roll), q0=q0, seed=self.seed)
            self.ik_iterations += res.iterations
            hit = (res.q, res.reachable, res.position_error)
            if key is not None:
                if len(self._ik_memo) >= 20_000:
                    self._ik_memo.clear()
                self._ik_memo[key] = hit
        if not hit[1]:
            raise _Unreachable(f"{np.round(position, 3).tolist()}: residual {hit[2]:.4f} m")
        return hit[0].copy()

    def _line(self, a, b, yaw: float, q0: np.ndarray, step: float = 0.01, tilt: float = 0.0,
              roll: float = 0.0) -> list[np.ndarray]:
        """IK along the straight segment a → b (warm-started waypoint to waypoint)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        path, q = [], q0
        for k in range(1, n + 1):
            q = self._ik(a + (b - a) * k / n, yaw, q, tilt, roll)
            path.append(q)
        # no jumps between neighbours: a flip of the wrist is not a straight line
        for q1, q2 in zip([q0] + path[:-1], path):
            if np.max(np.abs(q2 - q1)) > 0.35:
                raise _Unreachable("the straight line passes a singularity")
        return path

    def _duration(self, path, length: float) -> float:
        q = [self.arm.joints()] + list(path)
        excursion = max((np.max(np.abs(b - a)) for a, b in zip(q[:-1], q[1:])), default=0.0)
        joint_total = float(np.max(np.abs(np.asarray(q[-1]) - np.asarray(q[0]))))
        return max(0.3, length / self.config.speed * 1.6, joint_total / self.config.joint_speed,
                   excursion / self.config.joint_speed * (len(q) - 1))

    def _folds(self, a: np.ndarray, b: np.ndarray) -> list[list[np.ndarray]]:
        """Joint paths from ``a`` to ``b`` to check in turn: straight, or with the elbow folded
        while the shoulder swings (from the park behind the hanging base to the front, joint 2
        passes straight down: stretched, the arm sweeps the table under the base)."""
        ta, tb = a.copy(), b.copy()
        ta[3] = tb[3] = self.arm.lower[3] + 0.05
        return [self._joint_path(a, b, 24),
                self._joint_path(a, ta, 8) + self._joint_path(ta, tb, 16) + self._joint_path(tb, b, 8)]

    def _tucked(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the elbow folded to its limit, the wrist (joint 6) turned to keep the hand's
        pointing as it was: a held object is not swung about (chosen by forward kinematics)."""
        z0 = self.kin.fk(q).rotation[:, 2]
        best, out = -2.0, q
        for k6 in np.linspace(-2.5, 2.5, 51):
            t = q.copy()
            t[3] = self.arm.lower[3] + 0.05
            t[5] = float(np.clip(q[5] + k6 * (t[3] - q[3]) if t[3] != q[3] else q[5], self.arm.lower[5], self.arm.upper[5]))
            c = float(self.kin.fk(t).rotation[:, 2] @ z0)
            if c > best:
                best, out = c, t
        return out

    @staticmethod
    def _joint_path(a: np.ndarray, b: np.ndarray, n: int = 16) -> list[np.ndarray]:
        """A straight line in joint space, sampled for the collision check."""
        return [a + (b - a) * k / n for k in range(1, n + 1)]

    def _go(self, path, length: float, slow: float = 1.0, stop: Callable[[], bool] | None = None) -> bool:
        return self.arm.follow(self.world, [self.arm.joints()] + list(path), slow * self._duration(path, length),
                               self.frame_callback, stop=stop)

    def _forced_open(self) -> bool:
        """Touch through the finger joints: the fingers held apart wider than the hand opens
        (:data:`FORCED_OPEN` past it) — only an object pressing on them from between does that."""
        return self.arm.finger_width() > self.config.opening + FORCED_OPEN

    def _move_to(self, position, yaw: float) -> None:
        """A joint move to the pose (used between segments high above the table)."""
        q = self._ik(position, yaw, self.arm.joints())
        self._go([q], 0.0)

    def _approach(self, pre, yaw: float, q_pre: np.ndarray, tilt: float, roll: float, obstacles: list[Obstacle]):
        """The way to the pre-grasp ``pre``: a joint move (straight, or with the elbow folded) that
        keeps clear, else a joint move to high above it and a straight line down (from the park a
        joint move to a low pre-grasp swept the hand through 12 cm tall neighbours). Returns
        ``(joint path, line, q at the pre-grasp)`` or ``None``."""
        q = self.arm.joints()
        for path in self._folds(q, q_pre):
            if self.checker.clear_path(path):
                return path, [], q_pre
        tallest = max([o.height for o in obstacles], default=0.0)
        for z in sorted({min(MAX_TRANSFER, max(float(pre[2]) + 0.10, tallest + 0.15)), MAX_TRANSFER}):
            if z <= float(pre[2]) + 1e-3:
                continue
            top = np.array([pre[0], pre[1], z])
            try:
                q_top = self._ik(top, yaw, np.array(self.config.comfort), tilt, roll)
                line = self._line(top, pre, yaw, q_top, tilt=tilt, roll=roll)
            except _Unreachable:
                continue
            if not self.checker.clear_path(line):
                continue
            for path in self._folds(q, q_top):
                if self.checker.clear_path(path):
                    return path, line, line[-1]
        return None

    def _carried_clear(self, path, obstacles: list[Obstacle], margin: float = 0.01, slip: float = 0.0) -> bool:
        """Whether the held object (an upright cylinder of its footprint's radius and height, hanging
        from the grasp point by forward kinematics, ``slip`` lower) keeps ``margin`` from the
        obstacles and stays above the table along ``path``."""
        held = self.held
        if held is None:
            return True
        ox, oy = held.xy_offset
        r = held.radius
        drop = 0.0
        if held.hanging:
            # held at its rim or neck it hangs tilted about the fingers (a mug ~35°, table 92: carried
            # as an upright cylinder its low side swept a pot over): the cylinder tilted by
            # HANG_TILT reaches this much lower and wider
            drop, r = r * math.sin(HANG_TILT), r + held.height * math.sin(HANG_TILT)
        for q in path:
            M = self.kin.fk(q)
            t = M.translation
            turn = _yaw_of(M) - held.grasp.yaw  # the offset turns with the hand
            c, s = math.cos(turn), math.sin(turn)
            cx, cy = t[0] + c * ox - s * oy, t[1] + s * ox + c * oy
            bottom = t[2] - held.offset
            if bottom < 0.0:
                return False
            bottom -= drop + slip
            for o in obstacles:
                height = float(o.h if hasattr(o, "h") else o.height)
                if bottom < height + margin and distance_to(o, cx, cy) < r + margin:
                    return False
        return True

    def _level_line(self, q0: np.ndarray, a, b, y0: float, y1: float, tilt: float,
                    obstacles: list[Obstacle], roll: float = 0.0) -> tuple[list[np.ndarray], float] | None:
        """A path (and its length) from ``q0`` (the hand at ``a``, yaw ``y0``) to ``b`` at yaw ``y1`` that keeps the
        hand's lean (``tilt``, ``roll``) as it is, turning only about the vertical: the straight line,
        else round the hanging base (radius and angle about its axis interpolated: a line passing
        under it meets a singularity), the yaw turning evenly either way — the first that is clear
        (arm and carried object); else ``None``."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        dy = (y1 - y0 + math.pi) % (2 * math.pi) - math.pi
        c = np.asarray(self.config.base_position[:2], float)
        ra, rb = float(np.linalg.norm(a[:2] - c)), float(np.linalg.norm(b[:2] - c))
        ta, tb = math.atan2(a[1] - c[1], a[0] - c[0]), math.atan2(b[1] - c[1], b[0] - c[0])
        dt = (tb - ta + math.pi) % (2 * math.pi) - math.pi
        n = max(1, int(math.ceil(max(float(np.linalg.norm(b - a)), abs(dt) * max(ra, rb)) / 0.01)))
        u = np.arange(1, n + 1)[:, None] / n
        straight = a + (b - a) * u
        r, t = ra + (rb - ra) * u[:, 0], ta + dt * u[:, 0]
        around = np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t), a[2] + (b[2] - a[2]) * u[:, 0]])
        for points in (straight, around):
            for turn in sorted({dy, dy + 2 * math.pi, dy - 2 * math.pi}, key=abs)[:2]:
                path, q = [], q0
                try:
                    for k, x in enumerate(points):
                        q_next = self._ik(x, y0 + turn * float(u[k, 0]), q, tilt, roll)
                        if np.max(np.abs(q_next - q)) > 0.35:
                            raise _Unreachable("the path passes a singularity")
                        path.append(q_next)
                        q = q_next
                except _Unreachable:
                    continue
                if self.checker.clear_path(path) and self._carried_clear(path, obstacles):
                    return path, float(np.sum(np.linalg.norm(np.diff(np.vstack([a, points]), axis=0), axis=1)))
        return None

    def _obstacles(self, others, matched: list[Footprint | None]) -> list[Obstacle]:
        """The others' collision cylinders from their matched footprints (:meth:`_match`)."""
        out = []
        for a, fp in zip(others, matched):
            if fp is not None:
                # a bottle narrows to its neck above ~60 % of its height (the simulator's lathe: body
                # radius 3.4 cm to 61 %, shoulder to 79 %, neck 1.3–1.5 cm): the checker's cylinder
                # narrows there to half the body's (table 106: the elbow passing 4.7 cm from a 26 cm
                # bottle's axis at its top "met" the full cylinder, and the only descent to a ball
                # beside it was refused)
                neck = (NECK_START * fp.height, NECK_SHARE * fp.extent) if a.top_label in NECKED else None
                out.append(Obstacle(fp.x, fp.y, fp.extent, fp.height + 0.005, neck))
            else:  # an anchor we cannot see: a generous cylinder at its position
                out.append(Obstacle(float(a.position[0]), float(a.position[1]), 0.06, 2 * float(a.position[2]) + 0.05))
        return out

    def _place_footprints(self, matched: list[Footprint | None], obstacles: list[Obstacle]) -> list[Disc]:
        """The others' footprints as the place plans around them (the free spot, the hand's room,
        the carried object's way): an elongated or boxy percept's oriented rectangle (its ends lie
        outside :attr:`~.grasp.Footprint.extent`'s disc: table 19's ball, set down on a book's
        corner, rolled), a round or nearly square one's disc (a plate's percept is a square at any
        angle: its corners, where the plate is not, moved table 299's ball against the real rim);
        ``obstacles`` (:meth:`_obstacles`) for the rest."""
        out = []
        for o, fp in zip(obstacles, matched):
            if fp is not None and not fp.round_ and fp.long >= ELONGATED * fp.short:
                out.append(rect_of(fp.x, fp.y, fp.theta, fp.long, fp.short, o.height))
            else:
                out.append(Disc(o.x, o.y, o.radius, o.height))
        return out

    # --- the actions ----------------------------------------------------------------------------
    def _check_anchor(self, anchor: Anchor, what: str) -> np.ndarray:
        if not isinstance(anchor, Anchor):
            raise ActionError(f"{what}: expected an anchor, got {type(anchor).__name__}")
        pos = _finite_point(anchor.position, f"{what} {anchor.id!r} position")
        if not self.config.workspace.contains(pos.tolist()):
            raise ActionError(f"{what} {anchor.id!r}: position {pos.round(4).tolist()} is outside the workspace")
        return pos

    def pick(self, anchor: Anchor, others: list[Anchor] = (), *, footprint: Footprint | None = None,
             lean_share: float = LEAN_SHARE, missed: str | None = None) -> ActionResult:
        """Pick up the object anchored by ``anchor`` (its position, its percept's footprint); see the module.

        Look (the percept nearest the anchor), plan (:meth:`plan_pick`), carry the plan out
        (:meth:`execute`). A rim grasp on a sloping wall that closes on nothing is tried once more
        with the fingers upright (``lean_share = 0``), from a fresh look. ``missed``: the kind of a
        grasp of it that closed on nothing before (:func:`~.grasp.plan_grasp`: after a rim, the
        body where it fits)."""
        self._check_anchor(anchor, "anchor")
        others = [a for a in others if a.id != anchor.id]
        for a in others:
            self._check_anchor(a, "other anchor")
        if self.holding:
            raise ActionError(f"pick {anchor.id!r}: the gripper already holds an object")
        t0 = self.world.time
        footprints = self.look()
        self._last_look = footprints
        if footprint is None:
            footprint = self._match([anchor], footprints)[0]
        if footprint is None:  # hidden behind another object: look closer
            footprints = self.look(full=True)
            footprint = self._match([anchor], footprints)[0]
        if footprint is None:  # a big object's visible points centre far from its anchor: its points
            footprint = self._match_by_points(anchor, footprints)
        if footprint is None:
            return self._result("pick", False, "missed", t0, {"why": "no percept within 6 cm of the anchor"})
        plan = self.plan_pick(footprint, anchor.top_label, self._obstacles(others, self._match(others, footprints)),
                              lean_share=lean_share, missed=missed)
        if isinstance(plan, Refusal):
            return self._result("pick", False, plan.reason, t0, plan.detail)
        res = self.execute(plan, t0)
        if res.reason == "missed" and plan.grasp.lean:
            # the closing fingers may have pushed it: out of the camera's way, then the percept
            # nearest where it stood
            self.park()
            seen = self.look()
            fps = self._match([replace(anchor, position=(footprint.x, footprint.y, anchor.position[2]))], seen,
                              limit=0.12)
            detail = {k: v for k, v in res.detail.items() if k != "object"}
            again = self.pick(anchor, others, footprint=fps[0], lean_share=0.0) if fps[0] is not None else \
                self._result("pick", False, "missed", t0, {"why": "lost sight of it after a missed rim grasp"})
            again.detail["first"] = {**detail, "reason": "missed"}
            again.seconds_simulated = self.world.time - t0
            return again
        if res.reason == "missed":
            return self._result("pick", False, "missed", t0, res.detail, obj=self._nearest_truth(anchor))
        return res

    def plan_pick(self, footprint: Footprint, label: str, obstacles: list[Obstacle], *,
                  lean_share: float = LEAN_SHARE, missed: str | None = None) -> PickPlan | Refusal:
        """The pick of the object seen as ``footprint`` and labelled ``label`` among ``obstacles``
        (the others' collision cylinders): the grasp (:func:`~.grasp.plan_grasp`; a vessel's rim
        round its rim circle where the front is blocked), then, for the grasp's yaws (a half turn;
        a round body's eighth turns), the hand's leans (:data:`TILTS`) and two heights of the
        pre-grasp, the first descent and approach that the arm reaches and that keep clear.
        Moves nothing (it sets the collision checker's obstacles)."""
        bx, by = self.config.base_position[:2]
        grasp = plan_grasp(footprint, label, self.config.opening, towards=(bx, by),
                           prefer_yaw=self.config.park[6] - math.pi / 4, lean_share=lean_share,
                           tight=self.config.tight_clearance, missed=missed)
        detail = {"footprint": footprint.to_json()}
        if isinstance(grasp, str):
            return Refusal(grasp, detail)
        if grasp.kind == "rim" and label == "mug" and footprint.rim is not None:
            # round the rim to where the hand (and the open fingers) clear the neighbours
            rims = mug_rim_grasps(footprint, self.config.park[6] - math.pi / 4)
            grasp = next((r for fingers in (True, False) for r in rims
                          if hand_clear(r.position[:2], r.yaw, r.position[2], r.opening, obstacles, fingers=fingers)),
                         grasp)
        # a vessel's rim where the front one is blocked: round its rim circle (a wide bowl under the
        # hanging base: the forearm, reaching its front, met the bowl's own cylinder)
        candidates = [grasp] + _other_rims(footprint, label, grasp, self.config.park[6] - math.pi / 4)
        plan = None
        for grasp in candidates:
            detail["grasp"] = grasp.to_json()
            # the object itself is in the way to the pre-grasp (a joint move from the park swept the
            # hand through table 199's pot, 13 cm tall, below its top); only the descent, checked with
            # the hand and fingers left out, reaches it
            self.checker.set_obstacles(obstacles + [Obstacle(footprint.x, footprint.y, footprint.extent,
                                                             footprint.height + 0.005)])
            self._seen = obstacles
            plan, reason, why = self._pick_motion(grasp, footprint, obstacles)
            if plan is not None:
                break
        self.checker.set_obstacles(obstacles)
        if plan is None:
            return Refusal(reason, {**detail, "why": why})
        yaw, tilt, q_pre, down, up, pre, across, line = plan
        roll = grasp.roll(yaw)
        if yaw != grasp.yaw:
            grasp = replace(grasp, yaw=yaw)
            detail["grasp"] = grasp.to_json()
        detail["tilt"] = tilt
        return PickPlan(grasp, tilt, roll, footprint, pre, q_pre, tuple(across), tuple(line), tuple(down), tuple(up),
                        tuple(obstacles), detail)

    def _pick_motion(self, grasp: Grasp, footprint: Footprint, obstacles: list[Obstacle]):
        """For one grasp: ``(motion, reason, why)``, the motion ``(yaw, tilt, q_pre, down, up,
        pre, across, line)`` of the first yaw, lean and pre-grasp height that is reachable and
        clear (else ``None`` and why not)."""
        g = np.array(grasp.position)
        # lifted until the object's bottom clears its neighbours' tops (the transfer to the place
        # spot rises further where it must): a low lift stays in reach under the hanging base
        near = [o.height for o in obstacles
                if math.hypot(o.x - footprint.x, o.y - footprint.y) < o.radius + footprint.radius + NEAR]
        low_z = float(g[2] + max(self.config.pregrasp, footprint.height - g[2] + 0.03))
        lift_z = max(low_z, float(g[2] + max(near, default=0.0) + self.config.transfer_clearance))
        # a parallel gripper grasps the same at yaw and yaw + π, and a round body at any yaw: try
        # the alternatives in turn until one is reachable and clear; leaning only where straight
        # down is out of reach
        yaws = [grasp.yaw, grasp.yaw + math.pi]
        if grasp.kind == "body" and footprint.long == footprint.short:
            yaws += [grasp.yaw + a for a in (math.pi / 4, math.pi / 2, -math.pi / 4, 3 * math.pi / 4)]
        # yaws where the hand and the open fingers clear the neighbours first (at a tall one's
        # side the descending hand knocks it over), the others after: a grasp is not given up for it
        yaws.sort(key=lambda a: not hand_clear(g[:2], a, float(g[2]), grasp.opening, obstacles))
        reason, why = "unreachable", ""
        # the top of the vertical line (the constrained end under a hanging arm): high enough to
        # clear the neighbours, else just above the object (the transfer then rises clear)
        # last, a pre-grasp half as high (just over the object's top): straight under the hanging
        # base nothing above ~0.3 m is in reach, where a 25 cm bottle's neck put the pre-grasp
        lowest = float(g[2] + max(0.5 * self.config.pregrasp, footprint.height - g[2] + 0.02))
        heights = sorted({lift_z, low_z}, reverse=True) + ([lowest] if lowest < low_z - 1e-9 else [])
        for tilt, pre_z in [(t, z) for z in heights for t in TILTS]:
            for yaw in yaws:
                yaw = float((yaw + math.pi) % (2 * math.pi) - math.pi)
                pre = np.array([g[0], g[1], pre_z])
                try:
                    # solve the top first and descend from it: descent and lift are one line, one branch
                    q_pre = self._ik(pre, yaw, np.array(self.config.comfort), tilt, grasp.roll(yaw))
                    down = self._line(pre, g, yaw, q_pre, tilt=tilt, roll=grasp.roll(yaw))
                except _Unreachable as exc:
                    why = str(exc)
                    continue
                if not (self.checker.clear_path(down, fingers_ok=True) and
                        self.checker.clear_path(list(reversed(down[:-1]))[len(down) // 2:] + [q_pre], fingers_ok=True)):
                    reason, why = "blocked", "the approach collides"
                    continue
                approach = self._approach(pre, yaw, q_pre, tilt, grasp.roll(yaw), obstacles)
                if approach is None:
                    reason, why = "blocked", "the approach collides"
                    continue
                across, line, q_pre = approach
                if line:  # the descent starts where the line from above ended
                    try:
                        down = self._line(pre, g, yaw, q_pre, tilt=tilt, roll=grasp.roll(yaw))
                    except _Unreachable as exc:
                        why = str(exc)
                        continue
                    # another branch than the one checked above: checked again (table 117: its elbow,
                    # lower, met a 25 cm bottle's top 14 cm off and knocked it over) — for contact
                    # (table 106: the only descent to a ball passes 1–9 mm from a bottle's neck)
                    if not self.checker.clear_path(down, fingers_ok=True, margin=0.0):
                        reason, why = "blocked", "the approach collides"
                        continue
                up = list(reversed(down[:-1])) + [q_pre]
                return (yaw, tilt, q_pre, down, up, pre, across, line), reason, why
        return None, reason, why

    def execute(self, plan: PickPlan | PlacePlan, t0: float | None = None) -> ActionResult:
        """Carry a plan out (:meth:`plan_pick`, :meth:`plan_place`), reading the robot's own senses
        on the way; ``t0``: the simulated time the action began (its look), default now."""
        t0 = self.world.time if t0 is None else t0
        if isinstance(plan, PickPlan):
            return self._execute_pick(plan, t0)
        if isinstance(plan, PlacePlan):
            return self._execute_place(plan, t0)
        raise ActionError(f"execute: expected a PickPlan or a PlacePlan, got {type(plan).__name__}")

    def _execute_pick(self, plan: PickPlan, t0: float) -> ActionResult:
        """Open, approach, descend (guarded: :meth:`_forced_open` backs off), close (force-limited),
        lift; held when the fingers stay apart (``missed`` else)."""
        grasp, pre, g = plan.grasp, plan.pre, plan.point
        detail = dict(plan.detail)
        self._lean = (plan.tilt, plan.roll)
        self.arm.gripper(self.world, grasp.opening, 40.0, 0.0)
        self._go(plan.across, 0.0)
        detail["approach"] = "from above" if plan.line else "joint move"
        if plan.line:  # down from high above to the pre-grasp
            self._go(plan.line, float(np.linalg.norm(self.kin.fk(plan.across[-1]).translation - pre)))
        self.arm.gripper(self.world, grasp.opening, 40.0, 0.2, self.frame_callback, least=0.0)
        if self._go(plan.down, float(np.linalg.norm(pre - g)), stop=self._forced_open):
            return self._back_off(plan, t0, detail)
        force = self.config.hanging_force if grasp.kind in ("rim", "neck") else self.config.finger_force
        self.arm.gripper(self.world, 0.0, force, 0.6, self.frame_callback, least=0.15)
        self.held = HeldObject.of(grasp, plan.footprint, plan.tilt, plan.roll)
        self._go(plan.up, float(np.linalg.norm(pre - g)))
        detail["finger_width"] = round(self.arm.finger_width(), 4)
        self.held = replace(self.held, id=self._in_fingers())
        if not self.holding:
            self.held = None
            if grasp.lean:
                self.arm.gripper(self.world, self.config.opening, 40.0, 0.3, self.frame_callback)
            return self._result("pick", False, "missed", t0, detail)
        return self._result("pick", True, None, t0, detail)

    def _back_off(self, plan: PickPlan, t0: float, detail: dict) -> ActionResult:
        """The descent stopped with the open fingers pushed apart (:meth:`_forced_open`): a finger
        came down on the object's side or top (a percept seen in part measured it narrower, or off
        its centre). Pressed on down, the fingers wedge a wide object between them, and it stays
        there with the hand open (soak table 0: an 8.7 cm ball measured 7.3 cm across), or push a
        narrower one aside. Back up the checked descent to the pre-grasp, fingers open: ``too
        wide`` where both fingers met it, else ``missed`` (the loop looks again and retries).

        Backed up, a finger that still feels it says it came up between the open fingers (a
        10.8 cm lemon, 7.5 cm across its narrowest, its percept's rectangle turned off its long
        axis: the chord across the fingers was wider than the hand): the fingers close on it — held,
        it is a pick done (``wedged``; held as high in the fingers as where they met it); closing
        on nothing, it fell off them: ``missed`` (looked at again)."""
        down, q_pre, pre, grasp = list(plan.down), plan.q_pre, plan.pre, plan.grasp
        q = self.arm.joints()
        met_z = float(self.kin.fk(q).translation[2])
        k = int(np.argmin([float(np.max(np.abs(w - q))) for w in down]))
        width, both = round(self.arm.finger_width(), 4), len(self._touching_fingers()) == 2
        up = list(reversed(down[:k])) + [q_pre]
        self._go(up, float(np.linalg.norm(self.kin.fk(q).translation - pre)))
        why = "both open fingers met its sides on the way down: wider than the open hand" if both else \
            "a finger met it on the way down: it is wider than the open hand there, or off the grasp"
        detail = {**detail, "finger_width": width, "why": why, "stopped_descent": True}
        if self._touching():
            force = self.config.hanging_force if grasp.kind in ("rim", "neck") else self.config.finger_force
            self.arm.gripper(self.world, 0.0, force, 0.6, self.frame_callback, least=0.15)
            detail.update(wedged=True, finger_width=round(self.arm.finger_width(), 4))
            if self.holding:
                self.held = replace(HeldObject.of(grasp, plan.footprint, plan.tilt, plan.roll), offset=met_z,
                                    id=self._in_fingers())
                return self._result("pick", True, None, t0, detail)
            self.arm.gripper(self.world, self.config.opening, 40.0, 0.3, self.frame_callback)
            self.world.settle(1.0, callback=self.frame_callback)
            return self._result("pick", False, "missed", t0, detail)
        return self._result("pick", False, "too wide" if both else "missed", t0, detail)

    def place(self, position, others: list[Anchor] = (), *, relation: str | None = None,
              reference: Anchor | None = None, any_yaw: bool = False, budget: int | None = None,
              edge: float = EDGE_MARGIN) -> ActionResult:
        """Put the held object down at (the nearest free spot to) ``position``; release, retreat.

        Look (parked: a fresh look; else the pick's), plan (:meth:`plan_place`), carry the plan
        out (:meth:`execute`). ``any_yaw``: the hand may turn a quarter turn either way too (the
        object turns with it) — a retry's other hand yaws, for an object whose turn about the
        vertical no one minds. ``budget``: the most IK iterations the spot search may spend
        (``None``: unbounded); spent, the place is refused (``blocked``). ``detail["planning"]``
        records what it spent (IK iterations and seconds). ``edge``: how far (m) the object's
        footprint keeps inside the workspace's edge (negative: past it, onto the table top beyond,
        5 cm in front and 10 cm each side)."""
        pos = _finite_point(position, "place position")
        if not self.config.workspace.contains(pos.tolist()):
            raise ActionError(f"place position {pos.round(4).tolist()} is outside the workspace")
        for a in others:
            self._check_anchor(a, "other anchor")
        if reference is not None:
            self._check_anchor(reference, "reference")
        if relation is not None:
            from ..vocabulary import vocabulary

            if vocabulary().canonical_preposition(relation) is None:
                raise ActionError(f"relation {relation!r} is not a preposition of the vocabulary")
            relation = vocabulary().canonical_preposition(relation)
        if self.held is None:
            raise ActionError("place: the gripper holds nothing (pick first)")
        t0 = self.world.time
        if not self.holding:
            self.held = None
            return self._result("place", False, "slipped", t0, {"finger_width": round(self.arm.finger_width(), 4)})
        # a fresh look with the arm parked out of view; else the arm (and what it holds) would be
        # percepts among the others: the look of the pick then, when it was parked (the robot has
        # moved nothing else since)
        parked = float(np.max(np.abs(self.arm.joints() - np.array(self.config.park)))) < 0.05 or \
            float(np.linalg.norm(self.kin.fk(self.arm.joints()).translation - CARRY)) < 0.02
        footprints = self.look() if parked or self._last_look is None else self._last_look
        others = [a for a in others if self.held.id is None or not _same(a, self.gripper_position(), self.held)]
        plan = self.plan_place(pos, others, footprints, relation=relation, reference=reference, any_yaw=any_yaw,
                               budget=budget, edge=edge, parked=parked)
        if isinstance(plan, Refusal):
            return self._result("place", False, plan.reason, t0, plan.detail)
        return self.execute(plan, t0)

    def plan_place(self, pos: np.ndarray, others: list[Anchor], footprints: list, *, relation: str | None = None,
                   reference: Anchor | None = None, any_yaw: bool = False, budget: int | None = None,
                   edge: float = EDGE_MARGIN, parked: bool = False) -> PlacePlan | Refusal:
        """The place of the held object at (the nearest free spot to) ``pos`` among ``others``
        seen as ``footprints``, in three steps: what the place must keep clear of and where the
        hand carries the object (:meth:`_place_setting`); the candidate spots in the order they
        are tried — the free spots that keep the relation (:func:`~.place.free_spots`, the others'
        rectangles first, then their discs), a dozen at most of each (:meth:`_place_candidates`);
        at each, the hand's turns and leans until the descent, a transfer height and the move
        there are reachable and keep the arm and the carried object clear (:meth:`_plan_at`). A
        rim- or neck-held object is then carried across at the hand's lean where a path keeps it
        (:meth:`_level_transfer`). Moves nothing (it sets the collision checker's obstacles); the
        search stops at ``budget`` IK iterations."""
        s = self._place_setting(pos, others, footprints, relation, reference, any_yaw)
        detail: dict = {"commanded": [round(float(v), 4) for v in pos]}
        plan = None
        why = "no free spot within 20 cm"
        # the search is bounded (``budget``: IK iterations, a deterministic stand-in for its seconds)
        self.ik_iterations, self._ik_limit = 0, budget
        planning = time.perf_counter()
        discs = s.discs
        try:
            for spot, discs in self._place_candidates(s, pos, edge):
                plan, why_here = self._plan_at(s, spot, discs)
                why = why_here or why
                if plan is not None:
                    break
        except _OutOfBudget:
            plan, why = None, f"the planning budget is spent ({budget} IK iterations)"
        finally:
            self._ik_limit = None
        detail["planning"] = {"ik_iterations": self.ik_iterations,
                              "seconds": round(time.perf_counter() - planning, 2)}
        if plan is None:
            reason = "unreachable" if why.startswith("unreachable") else "blocked"
            return Refusal(reason, {**detail, "why": why})
        spot, target, z, up, across, down, retreat, tilt, turn = plan
        detail["spot"] = [round(spot[0], 4), round(spot[1], 4)]
        length = float(np.hypot(target[0] - s.here[0], target[1] - s.here[1]))
        if s.held.hanging and not parked and abs(tilt - s.held.tilt) < 1e-9:
            level = self._level_transfer(s, spot, turn, target, z, tilt, up, discs)
            if level is not None:
                (across, length), down, retreat = level
                detail["level_transfer"] = round(length, 3)
        return PlacePlan((float(spot[0]), float(spot[1])), target, float(z), float(s.g_z), s.here, tuple(up),
                         tuple(across), length, tuple(down), tuple(retreat), tilt, s.release, s.support_z,
                         tuple(s.obstacles), tuple(discs), detail)

    def _place_setting(self, pos: np.ndarray, others: list[Anchor], footprints: list, relation: str | None,
                       reference: Anchor | None, any_yaw: bool) -> "_PlaceSetting":
        """What a place keeps clear of and how the hand carries the object there: the others'
        collision cylinders and footprints, the reference's footprint and the support's height, the
        release height and the lowest safe transfer, the hand's leans and turns and opening."""
        held = self.held
        # once: the cylinders and the place's footprints; an anchor far from its percept's centre
        # (a tall box's front face pulls it 6.4 cm towards the camera) by the percept its position
        # lies in (independent table 515100040: the box was a 4 cm disc, the pot set against it)
        matched = [fp or self._match_by_points(a, footprints) for a, fp in zip(others, self._match(others, footprints))]
        obstacles = self._obstacles(others, matched)
        self.checker.set_obstacles(obstacles)
        self._seen = obstacles
        # heights too: the hand meets only the neighbours taller than its underside
        discs = self._place_footprints(matched, obstacles)
        plain = [Disc(o.x, o.y, o.radius, o.height) for o in obstacles]
        ref = rfp = None
        support_z = 0.0
        if reference is not None:
            rfp = self._match([reference], footprints)[0] or self._match_by_points(reference, footprints)
            ref = Disc(rfp.x, rfp.y, rfp.radius) if rfp is not None else \
                Disc(float(reference.position[0]), float(reference.position[1]), 0.04)
        kind = None
        if relation is not None:
            from ..vocabulary import vocabulary

            kind = vocabulary().preposition(relation).kind
        onto = kind in ("support", "containment") and ref is not None
        if onto and kind == "support":  # onto the reference's top, as perception measures it
            support_z = rfp.height if rfp is not None else max(float(pos[2]), 0.0)
        elif onto:  # into it: onto its floor
            support_z = 0.01
        grasp = held.grasp
        here = self.kin.fk(self.arm.joints()).translation
        tallest = max([o.height for o in obstacles] + [support_z])
        # transfer height: the held object's bottom clears the tallest obstacle on the way
        g_z = support_z + (self.config.hanging_release_height if held.hanging else self.config.release_height) + \
            held.offset
        # (from high up — parked — the hand comes down to the transfer height in the joint move)
        safe = max(min(here[2], MAX_TRANSFER), tallest + self.config.transfer_clearance + held.offset, g_z + 0.05)
        # the lean the object was grasped with keeps it upright; another only where that one is out
        # of reach, and at most 0.1 rad off (it then tips back upright from 1 cm at the release)
        tilts = [held.tilt] + [t for t in TILTS if t != held.tilt and abs(t - held.tilt) <= 0.1 + 1e-9]
        # open past the width the fingers hold (a percept seen in part plans too narrow an opening)
        release = min(self.config.opening, max(grasp.opening, self.arm.finger_width() + 0.02))
        # room for the hand and the open fingers beside the spot (a tall neighbour 7–13 cm off along
        # the opening axis was knocked over by the descending hand); onto/into a reference it is
        # the support
        # a round body looks the same turned about its axis: the hand may set it down at any of four
        # yaws (the spot is then checked for the hand at each below), else at yaw or a half turn
        spin = (grasp.kind == "body" and held.round_) or any_yaw
        turns = (0.0, math.pi, math.pi / 2, -math.pi / 2) if spin else (0.0, math.pi)
        hand = None if onto or spin else Hand(grasp.yaw, g_z, release, tuple(held.xy_offset))
        return _PlaceSetting(held, relation, ref, onto, support_z, obstacles, discs, plain, here, self.arm.joints(),
                             g_z, safe, tuple(tilts), release, spin, turns, hand)

    def _place_candidates(self, s: "_PlaceSetting", pos: np.ndarray, edge: float):
        """The candidate spots, in the order they are tried, each with the footprints it was found
        among: the others' rectangles first; where they leave no spot that works, the discs of the
        extents (the model before them: table 90's can between a box's corner and two plates found no
        spot) — a 2 cm gap between footprints (anchors' positions are ~1.5 cm off the truth at
        worst), a dozen spots at most of each model, in :func:`~.place.spot_rank`'s order (the
        commanded point where it is admitted, then the spots a person reads as in the relation
        without doubt; stable: each group nearest the commanded point first); a spot where no turn
        of the hand clears the neighbours is not counted."""
        held = s.held
        for discs in [s.discs] + ([s.plain] if s.plain != s.discs else []):
            n_spot = 0
            spots = free_spots(pos[:2], held.extent, discs, self.config.workspace, s.relation,
                               s.ref, gap=PLACE_GAP, margin=edge, support=s.ref if s.onto else None, hand=s.hand)
            if s.relation is not None and s.ref is not None and not s.onto:
                slack = HANGING_SLACK if held.hanging else 0.0
                spots = sorted(spots, key=lambda s_: spot_rank(s_, pos[:2], s.relation, s.ref, held.radius, slack))
            for spot in spots:
                if s.spin and not s.onto and not any(hand_clear(gp[:2], gp[2], s.g_z, s.release, discs)
                                                     for gp in (s.grasp_point(spot, t) for t in s.turns)):
                    continue
                n_spot += 1
                if n_spot > 12:
                    break
                yield spot, discs

    def _plan_at(self, s: "_PlaceSetting", spot, discs: list[Disc]):
        """The place at ``spot`` among ``discs``: the first turn and lean of the hand for which the
        release pose, a transfer height and the move there are reachable and clear — ``(plan,
        why)``, the plan ``None`` with why not."""
        held, grasp, yaw, q = s.held, s.held.grasp, s.held.grasp.yaw, s.q
        why = None
        near = [o.height for o in s.obstacles
                if math.hypot(o.x - spot[0], o.y - spot[1]) < o.radius + held.radius + NEAR]
        z_near = max(s.g_z + 0.05, max(near + [s.support_z], default=0.0) + self.config.transfer_clearance +
                     held.offset)
        tilt = held.tilt
        for turn, tilt in [(t, a) for a in s.tilts for t in s.turns]:
            # the hand may turn: the object turns with it
            gx, gy, y_t = s.grasp_point(spot, turn)
            if not s.onto and not hand_clear((gx, gy), y_t, s.g_z, s.release, discs):
                why = "the hand would meet a neighbour"
                continue
            target = np.array([gx, gy, s.g_z])
            try:
                # straight across in one joint move to the top of the descent where nothing
                # (arm or carried object) meets an obstacle on the way — higher tops first
                # lift the dip of a joint move —, else rise first, then across
                # a body-held object first where, had it slid SLIP down in the fingers,
                # it would still keep clear
                found = False
                for slip, z in [(s_, z_) for s_ in ((SLIP, 0.0) if grasp.kind == "body" else (0.0,))
                                for z_ in sorted({z_near, z_near + 0.05, z_near + 0.10, max(s.safe, z_near)})]:
                    up = []
                    try:
                        q_top = self._ik([gx, gy, z], y_t, np.array(self.config.comfort), tilt, held.roll)
                    except _Unreachable:
                        continue
                    for across in self._folds(q, q_top):
                        if self.checker.clear_path(across) and self._carried_clear(across, discs, slip=slip):
                            found = True
                            break
                    if found:
                        break
                out_of_reach = None
                try:
                    for extra in ((0.0, 0.05, 0.10) if not found else ()):
                        z = max(s.safe, z_near) + extra
                        up = self._line(s.here, [s.here[0], s.here[1], z], yaw, q, tilt=held.tilt, roll=held.roll) \
                            if z > s.here[2] + 1e-3 else []
                        start = up[-1] if up else q
                        q_top = self._ik([gx, gy, z], y_t, np.array(self.config.comfort), tilt, held.roll)
                        across = self._joint_path(start, q_top)
                        if self.checker.clear_path(up + across) and self._carried_clear(across, discs):
                            found = True
                            break
                except _Unreachable as exc:
                    out_of_reach = exc
                # lower tops, where the object's bottom clears only what the move passes (checked):
                # under the hanging base nothing above ~0.3 m is in reach, and a tall neighbour
                # (or a neck-held bottle's own height) put every top above there
                for slip, z in ([] if found else [(s_, z_) for s_ in ((SLIP, 0.0) if grasp.kind == "body" else (0.0,))
                                                  for z_ in self._low_tops(s, z_near)]):
                    up = []
                    try:
                        q_top = self._ik([gx, gy, z], y_t, np.array(self.config.comfort), tilt, held.roll)
                    except _Unreachable:
                        continue
                    across = next((a for a in self._folds(q, q_top) if self.checker.clear_path(a) and
                                   self._carried_clear(a, discs, slip=slip)), None)
                    if across is not None:
                        found = True
                        break
                if not found and out_of_reach is not None:
                    raise out_of_reach
                if not found:
                    why = "every transfer height is blocked"
                    continue
                down = self._line([gx, gy, z], target, y_t, q_top, tilt=tilt, roll=held.roll)
            except _Unreachable as exc:
                why = f"unreachable: {exc}"
                continue
            return (spot, target, z, up, across, down, list(reversed(down[:-1])) + [q_top], tilt, turn), why
        return None, why

    @staticmethod
    def _low_tops(s: "_PlaceSetting", z_near: float) -> list[float]:
        """Tops of the descent below the usual ones (``z_near``: the neighbours' heights and the
        transfer clearance over them), highest first: 15, 10 and 5 cm above the release."""
        return [z for z in (s.g_z + 0.15, s.g_z + 0.10, s.g_z + 0.05) if z < z_near - 1e-9]

    def _level_transfer(self, s: "_PlaceSetting", spot, turn: float, target, z: float, tilt: float, up, discs):
        """A rim- or neck-held object pivots about the finger pads: a joint move leaned the hand
        0.7–2 rad off its pointing on the way, a bowl swung 6 cm round in the fingers and stayed so
        (held by the pads' friction) — across at the hand's lean where a path keeps it and is clear
        (at the plan's turn: the other one, tried too, put 2 of 3 down worse); straight from the
        pick's lift only: from the carry pose (the closed loop's) 5 of 45 loop tables' vessels were
        then not put down (a mug lifted off again on the retreat). ``((across, length), down,
        retreat)``, or ``None`` where no such path is clear."""
        held = s.held
        start = up[-1] if up else s.q
        gx, gy, y_t = s.grasp_point(spot, turn)
        level = self._level_line(start, self.kin.fk(start).translation, (gx, gy, z), held.grasp.yaw, y_t, held.tilt,
                                 discs, roll=held.roll)
        if level is None:
            return None
        try:  # the descent from where the path ends (its last pose is solved afresh)
            d = self._line([gx, gy, z], target, y_t, level[0][-1], tilt=tilt, roll=held.roll)
        except _Unreachable:
            return None
        return level, d, list(reversed(d[:-1])) + [level[0][-1]]

    def _execute_place(self, plan: PlacePlan, t0: float) -> ActionResult:
        """Rise, across (slowly for a neck-held bottle), down, open (fully while a finger still
        feels it; stepping back off it where one finger alone does), retreat; a retreat that still
        feels the object closes on it again (:meth:`_close_again`)."""
        held = self.held
        grasp = held.grasp
        detail = dict(plan.detail)
        self.held = held = replace(held, tilt=plan.tilt)
        self._lean = (held.tilt, held.roll)
        z, g_z = plan.z, plan.g_z
        if plan.up:
            self._go(plan.up, z - plan.here[2])
        self._go(plan.across, plan.length, self.config.neck_slowdown if grasp.kind == "neck" else 1.0)
        if not self.holding:
            self.held = None
            return self._result("place", False, "slipped", t0, detail, obj=held.id)
        self._go(plan.down, z - g_z)
        self.arm.gripper(self.world, plan.release, 40.0, 0.4, self.frame_callback, least=0.25)
        if self._touching():
            # a finger still feels it (a vessel's wall leaning on the inner finger): lifted now,
            # the hand would carry it off or tip it over — open fully first
            self.arm.gripper(self.world, self.config.opening, 40.0, 0.4, self.frame_callback, least=0.1)
            detail["opened_fully"] = True
        touched = self._touching_fingers()
        retreat = list(plan.retreat)
        if len(touched) == 1:
            # one finger still on it at the fingers' widest: the fingers, both pushing their force,
            # slid together along the closing axis with the object in the transfer until one met its
            # joint limit (table 280: a can 1.1 cm off the hand's centre); lifted so, that finger
            # drags the object's side up and tips it over — the hand first steps back from it
            off = self._step_off(touched.pop(), z, list(plan.discs))
            if off is not None:
                self._go(off[0], STEP_OFF)
                retreat = off[1]
            detail["stepped_off"] = off is not None
        self.held = None
        # it stands there now: an obstacle for the way back up and the fold
        obstacles = list(plan.obstacles)
        self._seen = obstacles + [Obstacle(plan.spot[0], plan.spot[1], held.radius,
                                           plan.support_z + held.height + 0.005)]
        self.checker.set_obstacles(self._seen)
        self._go(retreat, z - g_z)
        self.world.settle(1.0, callback=self.frame_callback)
        if self._touching():
            return self._close_again(held, obstacles, t0, detail)
        return self._result("place", True, None, t0, detail, obj=held.id)

    def _close_again(self, held: HeldObject, obstacles: list[Obstacle], t0: float, detail: dict) -> ActionResult:
        """After a place's retreat a finger still touches the object: it came up on the open
        fingers (hanging on one, or pressed between them). The fingers close on it again: held, it
        is held as it was grasped (``still in the fingers``: the caller puts it down elsewhere);
        closing on nothing, it fell off them (``slipped``)."""
        force = self.config.hanging_force if held.hanging else self.config.finger_force
        self.arm.gripper(self.world, 0.0, force, 0.6, self.frame_callback, least=0.15)
        detail = {**detail, "closed_again": True, "finger_width": round(self.arm.finger_width(), 4)}
        if self.holding:
            self.held = held
            self._seen = obstacles
            self.checker.set_obstacles(obstacles)
            return self._result("place", False, "still in the fingers", t0, detail, obj=held.id)
        self.arm.gripper(self.world, self.config.opening, 40.0, 0.3, self.frame_callback)
        self.world.settle(1.0, callback=self.frame_callback)
        return self._result("place", False, "slipped", t0, detail, obj=held.id)

    def park(self) -> ActionResult:
        """Fold the arm (with whatever it holds) up out of the camera's view: rise, then joint
        moves — straight to the park posture, or through a point high up between the hand and
        the base (a fold from low down sweeps the table behind the base) —, the first of them
        that keeps the arm and the held object clear of the obstacles last seen."""
        t0 = self.world.time
        q = self.arm.joints()
        M = self.kin.fk(q)
        here = M.translation
        yaw = _yaw_of(M)
        park = np.array(self.config.park)
        if self.holding:
            # holding, the hand stays pointing down (the object hangs as it was grasped; folded up
            # behind the base it would turn over and fall out): high over the table's far side,
            # above the camera's view
            # (yaw or a half turn, the object turns with the hand: the posture whose elbow stays
            # highest, which keeps the arm above the view's top edge)
            best = None
            for y in (yaw, yaw + math.pi):
                try:
                    c = self._ik(CARRY, y, np.array(self.config.comfort), *self._lean)
                except _Unreachable:
                    continue
                low = min(self.kin.frames(c)[n].translation[2] for n in ("panda_link3", "panda_link4", "panda_link5"))
                if best is None or low > best[0]:
                    best = (low, c)
            if best is not None:
                park = best[1]
        bx, by = self.config.base_position[:2]
        choice = None
        # rising straight up to 0.3 m, or 0.38; only where neither vertical line is in reach (its IK
        # jumps between branches — table 293, the hand 35 cm before the hanging base at 0.13 m: the
        # fold from down there, unchecked, swept a finger through a pot), a joint move up to those
        # or lower heights that keeps clear, slowly (a held object swings)
        lower = [float(here[2]) + d for d in (0.15, 0.10, 0.05) if float(here[2]) + d < 0.3]
        heights = sorted({max(float(here[2]), 0.3), 0.38})
        jointed = False
        # holding, where no rise above keeps clear (the wrist at a far corner: every vertical line
        # there passes a singularity, the joint moves up turn it more than MAX_JOINT_RISE), a joint
        # move up of any size that keeps clear: the unchecked fold from down there swept a
        # rim-held pot through a box (independent table 91)
        wide = [(h, "wide") for h in heights + lower] if self.holding else []
        for z, joint_rise in [(h, False) for h in heights] + [(h, True) for h in heights + lower] + wide:
            if joint_rise is True and choice is not None:  # a straight rise was in reach: as before
                continue
            try:
                if not joint_rise:
                    rise = self._line(here, [here[0], here[1], z], yaw, q, tilt=self._lean[0], roll=self._lean[1]) \
                        if z > here[2] + 1e-3 else []
                else:
                    q_up = self._ik([here[0], here[1], z], yaw, q, *self._lean)
                    if joint_rise is True and float(np.max(np.abs(q_up - q))) > MAX_JOINT_RISE:
                        continue
                    rise = self._joint_path(q, q_up)
                    if not (self.checker.clear_path(rise) and self._carried_clear(rise, self._seen)):
                        continue
            except _Unreachable:
                continue
            top = rise[-1] if rise else q
            # straight to the park posture, or with the elbow folded first: the park lies behind the
            # hanging base, and the shoulder swinging the stretched arm back sweeps the table
            # under the base (joint 2 passes straight down)
            for via in ([], [self._tucked(top), self._tucked(park)]):
                legs = [top] + via + [park]
                fold = [x for a, b_ in zip(legs[:-1], legs[1:]) for x in self._joint_path(a, b_, 16)]
                clear = self.checker.clear_path(fold) and self._carried_clear(fold, self._seen)
                if choice is None or clear:
                    choice = (z, rise, via, clear)
                    jointed = joint_rise
                if clear:
                    break
            if choice is not None and choice[3]:
                break
        z, rise, via, clear = choice if choice is not None else (float(here[2]), [], [], False)
        # the rise at Cartesian speed, then the joint moves at joint speed
        if rise:
            joints = float(np.max(np.abs(rise[-1] - q))) / (0.5 * self.config.joint_speed) if jointed else 0.0
            self.arm.follow(self.world, [q] + rise, max(0.3, (z - here[2]) / self.config.speed * 1.6, joints),
                            self.frame_callback, settle=0.0)
        speed = self.config.joint_speed * (0.5 if self.holding else 1.0)  # a held object swings
        for target in via + [park]:
            last = self.arm.joints()
            self.arm.follow(self.world, [last, target], max(0.3, float(np.max(np.abs(target - last))) / speed),
                            self.frame_callback, settle=0.15 if target is park else 0.0)
        return self._result("park", True, None, t0, {"rise_to": round(z, 3), "via": bool(via),
                                                     "checked_clear": bool(clear)},
                            obj=self.held.id if self.holding and self.held is not None else None)

    # --- reporting (simulator truth: for checks and benchmarks, never for planning) ----------
    def _in_fingers(self) -> str | None:
        w = self.world
        touching = []
        for oid in w.objects:
            b = w.body(oid)
            links = {c[3] for c in p.getContactPoints(self.arm.body, b, physicsClientId=w.client)}
            if 9 in links and 10 in links:
                touching.append(oid)
        return touching[0] if touching else None

    def _step_off(self, link: int, z: float, discs: list[Disc]):
        """The hand's step of :data:`STEP_OFF` along the closing axis away from the object that finger
        ``link`` still touches (the left finger, link 9, sits on the grasp frame's −y side), and the
        straight line up to height ``z`` from there: ``(step, retreat)``, or ``None`` where either
        is out of reach or the hand's body would come near a neighbour."""
        q = self.arm.joints()
        M = self.kin.fk(q)
        yaw = _yaw_of(M)
        t = M.translation
        side = M.rotation[:, 1].copy()
        side[2] = 0.0
        side *= (-1.0 if link == 9 else 1.0) / max(float(np.linalg.norm(side)), 1e-9)
        # and down by the release height: the finger holds it up where it was let go (table 280's
        # can hung 1 cm above the table from the one finger); set down, the table takes it
        moved = t + STEP_OFF * side - np.array([0.0, 0.0, self.config.release_height])
        if not hand_clear(moved[:2], yaw, float(t[2]), self.config.opening, discs):
            return None
        try:
            step = self._line(t, moved, yaw, q, step=0.005, tilt=self._lean[0], roll=self._lean[1])
            up = self._line(moved, [moved[0], moved[1], max(z, float(moved[2]))], yaw, step[-1], tilt=self._lean[0],
                            roll=self._lean[1])
        except _Unreachable:
            return None
        return step, up

    def _touching_fingers(self) -> set[int]:
        """The fingers (links 9, 10) in contact with an object (the gripper's touch)."""
        w = self.world
        bodies = {w.body(oid) for oid in w.objects}
        return {link for link in (9, 10)
                if any(c[2] in bodies for c in p.getContactPoints(bodyA=self.arm.body, linkIndexA=link,
                                                                   physicsClientId=w.client))}

    def _touching(self) -> bool:
        """Touch: whether a finger (links 9, 10) is in contact with an object (the gripper's own
        sense; which object it is is not read)."""
        return bool(self._touching_fingers())

    def _nearest_truth(self, anchor: Anchor) -> str | None:
        w = self.world
        ids = list(w.objects)
        if not ids:
            return None
        return min(ids, key=lambda i: math.hypot(w.pose4(i)[0] - anchor.position[0], w.pose4(i)[1] - anchor.position[1]))

    def _result(self, action: str, ok: bool, reason, t0: float, detail: dict, obj: str | None = None) -> ActionResult:
        oid = obj if obj is not None else (self.held.id if action == "pick" and ok and self.held is not None else None)
        pose = self.world.pose4(oid) if oid is not None and oid in self.world.objects else None
        if oid is not None:
            detail = {**detail, "object": oid}
        return ActionResult(action, ok, reason, pose, self.world.time - t0, detail)


def _other_rims(fp: Footprint, label: str, grasp: Grasp, prefer_yaw: float) -> list[Grasp]:
    """A bowl's or pot's rim grasps round its rim circle after the front one (``grasp``), with the
    front one's lean and depth: 30° steps either way (:func:`~.grasp.mug_rim_grasps`'s points)."""
    if grasp.kind != "rim" or label not in ("bowl", "pot") or fp.rim is None:
        return []
    cx, cy, r = fp.rim
    out = []
    for g in mug_rim_grasps(replace(fp, handle=None), prefer_yaw)[1:]:
        ux, uy = -g.inward[0], -g.inward[1]  # outwards, from the centre to the rim point
        z = grasp.position[2]
        inset = 0.0025 + (fp.height - z) * math.tan(grasp.lean)
        out.append(replace(g, position=(cx + (r - inset) * ux, cy + (r - inset) * uy, z), lean=grasp.lean))
    return out


def _same(anchor: Anchor, held_at: np.ndarray, held: HeldObject) -> bool:
    """The anchor of the held object (it travels with the hand): within 8 cm across of its
    estimated centre ``held_at`` (:meth:`Robot.gripper_position`) and at its height (within
    :math:`h/2` + 5 cm). Across only, an object standing on the table under the parked hand was
    taken for it and left out of the place's obstacles (independent table 424200092: an egg 4.5 cm
    across from the park pose, 40 cm below it; the bottle set down on it fell and rolled off the
    table)."""
    return (math.hypot(anchor.position[0] - held_at[0], anchor.position[1] - held_at[1]) < 0.08 and
            abs(float(anchor.position[2]) - float(held_at[2])) < 0.5 * held.height + 0.05)


def _yaw_of(M) -> float:
    R = M.rotation
    return float(math.atan2(R[1, 0], R[0, 0]))


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    import pinocchio as pin

    q = pin.Quaternion(R)
    return (float(q.x), float(q.y), float(q.z), float(q.w))
