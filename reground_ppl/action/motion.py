"""Executing and checking arm motions in pybullet.

**Trajectories.** A path is a list of joint waypoints ``q_0 … q_n`` (IK solutions at Cartesian
waypoints 1 cm apart, or the two ends of a joint move). It is followed piecewise-linearly in joint
space under a minimum-jerk time scaling ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (zero velocity and
acceleration at both ends), over a duration set by the path's Cartesian length and its largest
joint excursion. Position control with each joint's force limit from the URDF; the physics steps at
240 Hz and the set-points change at 60 Hz.

**Collision checks** run on a kinematic copy of the arm in a second ``DIRECT`` client: the table's
top as a box, the other objects as upright cylinders of their footprint's radius and height.
A configuration is clear when every link keeps ``margin`` from each of them
(``getClosestPoints``); the fingers may touch the table's plane only in a grasp of a low object,
which is not checked against the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..perception.sim import PHYSICS_HZ, p
from .arm import ARM_DOF, PANDA_URDF

__all__ = ["Arm", "CollisionChecker", "Obstacle", "min_jerk", "FINGER_JOINTS"]

FINGER_JOINTS = (9, 10)
HAND_LINKS = (8, 9, 10, 11)  # hand, fingers, grasp target
CONTROL_EVERY = 4  # physics steps per set-point (60 Hz)
SETTLED_RAD = 2e-3  # a joint within this of its set-point …
SETTLED_RAD_S = 0.02  # … and slower than this has arrived
SETTLED_FINGER_M_S = 2e-3  # fingers slower than this stand still


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk time scaling ``10 t^3 - 15 t^4 + 6 t^5`` of ``tau`` clipped to [0, 1]: 0 at the start,
    1 at the end, zero velocity and acceleration at both."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)


@dataclass(frozen=True)
class Obstacle:
    """An obstacle for the motion planner: an upright cylinder at ``(x, y)`` of ``radius`` and ``height`` on
    the table (metres), with an optional narrower ``neck`` above a height (a bottle)."""
    x: float
    y: float
    radius: float
    height: float
    # a bottle's neck: ``(z, r)`` — above ``z`` the collision checker's cylinder narrows to radius
    # ``r`` (the rest of the planner keeps the whole cylinder)
    neck: tuple[float, float] | None = None


class Arm:
    """The Panda body in the world's pybullet client: joint control, gripper, proprioception."""

    def __init__(self, client: int, base_position, base_orientation, q0: np.ndarray, finger_friction: float = 1.6):
        self.client = client
        self.body = p.loadURDF(PANDA_URDF, list(base_position), list(base_orientation), useFixedBase=True,
                               flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT, physicsClientId=client)
        info = [p.getJointInfo(self.body, j, physicsClientId=client) for j in range(ARM_DOF)]
        self.forces = np.array([i[10] for i in info])
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        for j, q in enumerate(q0):
            p.resetJointState(self.body, j, float(q), physicsClientId=client)
        for j in FINGER_JOINTS:
            p.resetJointState(self.body, j, 0.04, physicsClientId=client)
            p.changeDynamics(self.body, j, lateralFriction=finger_friction, spinningFriction=0.003,
                             frictionAnchor=True, physicsClientId=client)
        self.q_cmd = np.asarray(q0, dtype=float).copy()
        self.finger_cmd = 0.04
        self.finger_force = 20.0
        self.steps = 0  # physics steps this arm has run
        self.joint_log: list[np.ndarray] = []  # executed joint positions (checked against the limits)
        self._command()

    def joints(self) -> np.ndarray:
        """The 7 arm joints' current positions in the physics world (radians)."""
        return np.array([s[0] for s in p.getJointStates(self.body, list(range(ARM_DOF)), physicsClientId=self.client)])

    def finger_width(self) -> float:
        """The current opening between the two fingers (metres)."""
        s = p.getJointStates(self.body, list(FINGER_JOINTS), physicsClientId=self.client)
        return float(s[0][0] + s[1][0])

    def _command(self) -> None:
        c = self.client
        p.setJointMotorControlArray(self.body, list(range(ARM_DOF)), p.POSITION_CONTROL,
                                    targetPositions=self.q_cmd.tolist(), forces=self.forces.tolist(),
                                    positionGains=[0.3] * ARM_DOF, physicsClientId=c)
        p.setJointMotorControlArray(self.body, list(FINGER_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=[self.finger_cmd] * 2, forces=[self.finger_force] * 2,
                                    positionGains=[0.2] * 2, physicsClientId=c)

    def _run(self, world, steps: int, callback: Callable[[], None] | None) -> None:
        for _ in range(steps):
            world.step(1.0 / PHYSICS_HZ)
            self.steps += 1
            if callback is not None and self.steps % (PHYSICS_HZ // 10) == 0:
                callback()

    def follow(self, world, path: list[np.ndarray], duration: float, callback=None, settle: float = 0.15,
               stop: Callable[[], bool] | None = None) -> bool:
        """Follow joint waypoints under a minimum-jerk time scaling over ``duration`` seconds.

        ``stop``: a guard read after every set-point (a sense, it moves nothing); when it answers
        true the arm holds where it is and the move ends there. Returns whether it stopped so."""
        Q = np.asarray(path, dtype=float)
        seg = np.linalg.norm(np.diff(Q, axis=0), axis=1) if len(Q) > 1 else np.zeros(0)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = cum[-1]
        n = max(1, int(round(duration * PHYSICS_HZ / CONTROL_EVERY)))
        for k in range(1, n + 1):
            s = float(min_jerk(np.array(k / n))) * total
            i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, max(len(Q) - 2, 0)))
            if total <= 0 or len(Q) == 1:
                q = Q[-1]
            else:
                u = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
                q = Q[i] + np.clip(u, 0.0, 1.0) * (Q[i + 1] - Q[i])
            self.q_cmd = np.clip(q, self.lower, self.upper)
            self._command()
            self._run(world, CONTROL_EVERY, callback)
            self.joint_log.append(self.joints())
            if stop is not None and stop():
                self.q_cmd = np.clip(self.joints(), self.lower, self.upper)
                self._command()
                self._run(world, CONTROL_EVERY, callback)
                return True
        # up to ``settle`` s for the joints to catch up with the last set-point: no longer than
        # they need (every simulated step is the benchmarks' and the loop's time)
        for _ in range(int(settle * PHYSICS_HZ) // CONTROL_EVERY):
            s = p.getJointStates(self.body, list(range(ARM_DOF)), physicsClientId=self.client)
            lag = max(abs(v[0] - c) for v, c in zip(s, self.q_cmd))
            if lag < SETTLED_RAD and max(abs(v[1]) for v in s) < SETTLED_RAD_S:
                break
            self._run(world, CONTROL_EVERY, callback)
        self.joint_log.append(self.joints())
        return False

    def gripper(self, world, width: float, force: float, seconds: float, callback=None,
                least: float = 0.1) -> None:
        """Drive both fingers to ``width`` in total, each pushing at most ``force`` newtons, for up
        to ``seconds``: after ``least`` seconds it stops waiting once the fingers stand still (at
        the width, or closed on an object; the command stays on and keeps the force)."""
        self.finger_cmd = float(np.clip(width / 2, 0.0, 0.04))
        self.finger_force = float(force)
        self._command()
        n, first = int(seconds * PHYSICS_HZ), min(int(least * PHYSICS_HZ), int(seconds * PHYSICS_HZ))
        self._run(world, first, callback)
        for _ in range((n - first) // CONTROL_EVERY):
            s = p.getJointStates(self.body, list(FINGER_JOINTS), physicsClientId=self.client)
            if max(abs(v[1]) for v in s) < SETTLED_FINGER_M_S:
                break
            self._run(world, CONTROL_EVERY, callback)

    def set_posture(self, q: np.ndarray) -> None:
        """Start-up only (before any task): put the arm in a posture without moving through space."""
        for j, v in enumerate(q):
            p.resetJointState(self.body, j, float(v), physicsClientId=self.client)
        self.q_cmd = np.asarray(q, float).copy()
        self._command()


class CollisionChecker:
    """A kinematic copy of the arm with the table and the obstacles, in its own ``DIRECT`` client."""

    def __init__(self, base_position, base_orientation):
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.arm = p.loadURDF(PANDA_URDF, list(base_position), list(base_orientation), useFixedBase=True,
                              physicsClientId=c)
        table = p.createCollisionShape(p.GEOM_BOX, halfExtents=[1.0, 1.0, 0.05], physicsClientId=c)
        self.table = p.createMultiBody(0, table, basePosition=[0.5, 0.0, -0.05], physicsClientId=c)
        self.obstacles: list[int] = []

    def close(self) -> None:
        """Disconnect the checker's own physics client (safe to call twice)."""
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def set_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Replace the obstacles the checker tests against with ``obstacles``."""
        c = self.client
        for b in self.obstacles:
            p.removeBody(b, physicsClientId=c)
        self.obstacles = []
        for o in obstacles:
            self.obstacles.append(self._cylinder(o.x, o.y, o.radius, 0.0, o.neck[0] if o.neck else o.height))
            if o.neck is not None:  # the neck: a second, narrow cylinder on top
                self.obstacles.append(self._cylinder(o.x, o.y, o.neck[1], o.neck[0], o.height))

    def _cylinder(self, x: float, y: float, r: float, z0: float, z1: float) -> int:
        c = self.client
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=z1 - z0, physicsClientId=c)
        return p.createMultiBody(0, shape, basePosition=[x, y, 0.5 * (z0 + z1)], physicsClientId=c)

    def clear(self, q: np.ndarray, margin: float = 0.01, table: bool = True, fingers_ok: bool = False) -> bool:
        """Whether configuration ``q`` keeps every link ``margin`` from the obstacles (and the table).

        ``fingers_ok``: the hand and fingers are not checked (they straddle the object at a grasp)."""
        c = self.client
        for j, v in enumerate(q):
            p.resetJointState(self.arm, j, float(v), physicsClientId=c)
        bodies = self.obstacles + ([self.table] if table else [])
        for b in bodies:
            for pt in p.getClosestPoints(self.arm, b, margin, physicsClientId=c):
                if fingers_ok and pt[3] in HAND_LINKS:
                    continue
                return False
        return True

    def clear_path(self, path, **kw) -> bool:
        """Whether every configuration of ``path`` is clear (:meth:`clear` with ``kw``)."""
        return all(self.clear(q, **kw) for q in path)
