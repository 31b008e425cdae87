"""The Panda arm's kinematics with pinocchio: one URDF (``pybullet_data``'s ``franka_panda/panda.urdf``)
for forward kinematics, frame Jacobians and closed-loop inverse kinematics on SE(3).

**Forward kinematics.** ``oMf(q) = oM_base · baseMf(q)``: pinocchio's frame placements of the URDF
model (root at the arm's base), composed with the base's placement on the table.

**Inverse kinematics** (the closed-loop IK of pinocchio's documentation, with joint limits). For a
target ``oM_d`` and the current ``oM_f(q)``, the error is the twist ``e = log_6(oM_f^{-1} · oM_d)``
in the frame's local coordinates; its Jacobian is ``J_e = J_{log6}(fM_d^{-1}) · J_f(q)`` with
``J_f`` the local frame Jacobian (arm joints only). Each step is damped least squares

.. math:: \\dot q = J_e^T (J_e J_e^T + λ^2 I)^{-1} e + (I - J_e^+ J_e)\\, k\\,(q_c - q),

the second term a null-space pull to a comfortable posture ``q_c`` (away from the limits); ``q``
is clamped into the joint limits after every step. A run that stalls restarts from another seed
(the current posture, the comfortable one, then seeded random postures). Converged is
``‖e_pos‖ ≤ 1 mm`` and ``‖e_rot‖ ≤ 0.01 rad``; an unreachable target is a result
(``reachable = False`` with the residual), never an exception.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet_data

__all__ = ["PANDA_URDF", "ARM_DOF", "GRASP_FRAME", "IKResult", "ArmKinematics", "top_down", "COMFORT", "base_placement"]

PANDA_URDF = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
ARM_DOF = 7
GRASP_FRAME = "panda_grasptarget"  # between the finger pads
# a comfortable posture: elbow up, wrist down, every joint well inside its limits
COMFORT = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
POS_TOL = 1e-3
ROT_TOL = 0.01
_EYE6 = np.eye(6)
_EYE7 = np.eye(ARM_DOF)


@dataclass(frozen=True)
class IKResult:
    """``q`` the 7 arm joints; ``reachable`` when within 1 mm / 0.01 rad of the target."""

    q: np.ndarray
    reachable: bool
    position_error: float
    rotation_error: float
    iterations: int
    restarts: int

    def to_json(self) -> dict:
        """The result as a JSON object: reachable, position and rotation errors, iterations, restarts."""
        return {"reachable": self.reachable, "position_error": self.position_error,
                "rotation_error": self.rotation_error, "iterations": self.iterations, "restarts": self.restarts}


def top_down(position, yaw: float, tilt: float = 0.0, roll: float = 0.0) -> pin.SE3:
    """The grasp frame at ``position`` pointing straight down (its z along −z of the table), turned
    by ``yaw`` about the vertical. The fingers close along the frame's y axis, i.e. along the
    table direction ``yaw − π/2``.

    ``tilt`` turns the frame about its own y axis (the closing direction) by that angle: the
    fingers lean in the plane across the closing direction, both fingertips at the same height —
    under the hanging base, where straight down runs out of reach (README, "Acting: the arm").
    ``roll`` then turns it about its x axis: the closing direction rises on one side, so the pads
    lie along a sloping wall (a bowl's rim grasp)."""
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.diag([1.0, -1.0, -1.0])  # a half turn about x: z down
    R = Rz @ Rx
    if tilt:
        ct, st = math.cos(tilt), math.sin(tilt)
        R = R @ np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    if roll:
        cr, sr = math.cos(roll), math.sin(roll)
        R = R @ np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return pin.SE3(R, np.asarray(position, dtype=float))


def base_placement(position, yaw: float = 0.0, inverted: bool = False) -> pin.SE3:
    """The arm base's placement in the table frame: turned ``yaw`` about z, upside down if ``inverted``."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if inverted:
        R = R @ np.diag([1.0, -1.0, -1.0])
    return pin.SE3(R, np.asarray(position, dtype=float))


_LIBRARIES: dict[tuple, list] = {}


def _seed_library(kin: "ArmKinematics") -> list:
    """IK solutions on a 6 × 6 grid over the workspace at 10 cm height, two yaws each, solved with
    many restarts; cached per base placement."""
    key = tuple(np.round(kin.base.homogeneous.reshape(-1), 9)) + tuple(np.round(kin.comfort, 9))
    if key not in _LIBRARIES:
        lib = []
        kin._library = []  # no library while building it
        for x in np.linspace(0.05, 0.75, 6):
            for y in np.linspace(-0.35, 0.35, 6):
                for yaw in (0.0, math.pi / 2):
                    res = kin.ik(top_down((x, y, 0.10), yaw), restarts=12, seed=7)
                    if res.reachable:
                        lib.append((np.array([x, y, 0.10]), yaw, res.q))
        _LIBRARIES[key] = lib
    return _LIBRARIES[key]


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


class ArmKinematics:
    """Pinocchio model of the Panda with its base at ``base_position`` turned ``base_yaw`` about z
    (``inverted``: hanging from above, its base's z axis pointing down)."""

    def __init__(self, base_position=(0.0, 0.0, 0.0), base_yaw: float = 0.0, inverted: bool = False,
                 comfort: np.ndarray | None = None):
        self.model = pin.buildModelFromUrdf(PANDA_URDF)
        self.data = self.model.createData()
        self.base = base_placement(base_position, base_yaw, inverted)
        self.comfort = COMFORT.copy() if comfort is None else np.asarray(comfort, float)
        self.grasp_id = self.model.getFrameId(GRASP_FRAME)
        self.lower = self.model.lowerPositionLimit[:ARM_DOF].copy()
        self.upper = self.model.upperPositionLimit[:ARM_DOF].copy()
        self.fingers = np.array([0.04, 0.04])

    # --- forward kinematics ---------------------------------------------------------------------
    def full_q(self, q: np.ndarray, fingers=None) -> np.ndarray:
        """The model's configuration vector: the 7 arm joints of ``q`` followed by the finger joints
        (``fingers``, default the kinematics' own)."""
        f = self.fingers if fingers is None else np.asarray(fingers, float)
        return np.concatenate([np.asarray(q, float)[:ARM_DOF], f])

    def frames(self, q: np.ndarray, fingers=None) -> dict[str, pin.SE3]:
        """Every link frame of the URDF in the table frame."""
        qf = self.full_q(q, fingers)
        pin.framesForwardKinematics(self.model, self.data, qf)
        return {f.name: self.base * self.data.oMf[k] for k, f in enumerate(self.model.frames)
                if f.type == pin.FrameType.BODY}

    def fk(self, q: np.ndarray, frame: str = GRASP_FRAME) -> pin.SE3:
        """The world pose (``pin.SE3``) of ``frame`` at the arm configuration ``q`` (the grasp frame by
        default)."""
        qf = self.full_q(q)
        pin.framesForwardKinematics(self.model, self.data, qf)
        return self.base * self.data.oMf[self.model.getFrameId(frame)]

    # --- inverse kinematics ---------------------------------------------------------------------
    def _solve(self, target_local: pin.SE3, q: np.ndarray, iterations: int, damping: float, pull: float):
        # the textbook step of the module docstring; the arithmetic is numpy's own (``‖x‖`` is
        # ``√(x·x)``, as ``np.linalg.norm`` computes it) without its per-call overhead: this loop
        # runs a few hundred thousand times in a long session
        model, data, fid = self.model, self.data, self.grasp_id
        qf = self.full_q(q)
        err = np.zeros(6)
        best, since = np.inf, 0
        lower, upper = self.lower, self.upper
        at_lower, at_upper = lower + 1e-9, upper - 1e-9
        damped = damping**2 * _EYE6
        for it in range(1, iterations + 1):
            pin.forwardKinematics(model, data, qf)
            pin.updateFramePlacement(model, data, fid)
            fMd = data.oMf[fid].actInv(target_local)
            err = pin.log6(fMd).vector
            e_pos, e_rot = err[:3], err[3:]
            n_pos, n_rot = math.sqrt(e_pos.dot(e_pos)), math.sqrt(e_rot.dot(e_rot))
            e = n_pos + 0.1 * n_rot
            if n_pos < 1e-4 and n_rot < 1e-3:
                return qf[:ARM_DOF], err, it
            # a run that stops improving is stuck at a limit or a local minimum: restart instead
            if e < 0.9 * best:
                best, since = e, 0
            else:
                since += 1
                if since >= 12:
                    return qf[:ARM_DOF], err, it
            J = pin.computeFrameJacobian(model, data, qf, fid, pin.ReferenceFrame.LOCAL)[:, :ARM_DOF]
            Je = pin.Jlog6(fMd.inverse()) @ J
            q = qf[:ARM_DOF]
            free = np.ones(ARM_DOF, dtype=bool)
            for _ in range(2):  # active set: a joint at its limit that the step pushes outwards is frozen
                Jf = Je * free
                JJt = Jf @ Jf.T + damped
                dq = Jf.T @ np.linalg.solve(JJt, err)
                if pull:  # null-space pull towards the comfortable posture
                    Jpinv = Jf.T @ np.linalg.solve(JJt, _EYE6)
                    dq += ((_EYE7 - Jpinv @ Jf) @ (pull * (self.comfort - q))) * free
                stuck = ((q <= at_lower) & (dq < 0)) | ((q >= at_upper) & (dq > 0))
                if not (stuck & free).any():
                    break
                free &= ~stuck
            step = math.sqrt(dq.dot(dq))
            if step > 0.5:  # trust region: long steps overshoot on SE(3)
                dq *= 0.5 / step
            qf[:ARM_DOF] = np.minimum(np.maximum(qf[:ARM_DOF] + dq, lower), upper)
        return qf[:ARM_DOF], err, iterations

    def _library_seeds(self, target: pin.SE3, k: int = 2) -> list[np.ndarray]:
        """Solutions of the nearest targets of a coarse library (solved once per base placement)."""
        if not hasattr(self, "_library"):
            self._library = _seed_library(self)
        if not self._library:
            return []
        t = target.translation
        yaw = math.atan2(target.rotation[1, 0], target.rotation[0, 0])
        def cost(e):
            dy = abs(_wrap(yaw - e[1]))
            return float(np.linalg.norm(e[0][:2] - t[:2])) + 0.05 * dy
        return [e[2].copy() for e in sorted(self._library, key=cost)[:k]]

    def _aimed_seeds(self, target: pin.SE3) -> list[np.ndarray]:
        """The comfortable posture turned about joint 1 to face the target, its last joint turned to
        the target's yaw: a seed on the branch that reaches out towards the target."""
        out = []
        c0 = self.fk(self.comfort).translation
        base = self.base.translation
        want = math.atan2(target.translation[1] - base[1], target.translation[0] - base[0])
        have = math.atan2(c0[1] - base[1], c0[0] - base[0])
        for sign in (1.0, -1.0):  # joint 1 turns the reach one way or the other in the table frame
            q = self.comfort.copy()
            q[0] = float(np.clip(_wrap(q[0] + sign * (want - have)), self.lower[0], self.upper[0]))
            if abs(math.atan2(*(self.fk(q).translation[[1, 0]] - base[[1, 0]])) - want) % (2 * math.pi) > 0.3 and \
                    abs(abs(math.atan2(*(self.fk(q).translation[[1, 0]] - base[[1, 0]])) - want) - 2 * math.pi) > 0.3:
                continue
            for s7 in (1.0, -1.0):
                R = self.fk(q).rotation
                dyaw = _wrap(math.atan2(target.rotation[1, 0], target.rotation[0, 0]) - math.atan2(R[1, 0], R[0, 0]))
                q7 = q.copy()
                q7[6] = float(np.clip(_wrap(q[6] + s7 * dyaw), self.lower[6], self.upper[6]))
                out.append(q7)
            break
        return out

    def residual(self, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
        """Position (m) and rotation (rad) distance of the grasp frame at ``q`` from ``target``."""
        M = self.fk(q)
        return (float(np.linalg.norm(M.translation - target.translation)),
                float(np.linalg.norm(pin.log3(M.rotation.T @ target.rotation))))

    def ik(self, target: pin.SE3, q0: np.ndarray | None = None, restarts: int = 12, seed: int = 0,
           iterations: int = 200, damping: float = 1e-3, pull: float = 0.05) -> IKResult:
        """Joints that put the grasp frame at ``target`` (table frame), or the best residual."""
        target_local = self.base.actInv(target)
        rng = np.random.default_rng(seed)
        def seeds():
            # lazily: the warm start, the library's nearest solutions, the comfortable posture (with
            # the null-space pull), the aimed postures, then seeded random postures
            if q0 is not None:
                yield np.asarray(q0, float), 0.0
            for q in self._library_seeds(target):
                yield q, 0.0
            yield self.comfort.copy(), pull
            for q in self._aimed_seeds(target):
                yield q, 0.0
            while True:
                yield rng.uniform(self.lower + 0.2, self.upper - 0.2), 0.0

        best = None
        total = 0
        for r, (start, k_pull) in zip(range(restarts + 1), seeds()):
            q, _, it = self._solve(target_local, np.clip(start, self.lower, self.upper), iterations, damping, k_pull)
            total += it
            pe, re = self.residual(q, target)
            if best is None or pe + 0.1 * re < best[1] + 0.1 * best[2]:
                best = (q, pe, re)
            if pe <= POS_TOL and re <= ROT_TOL:
                return IKResult(q, True, pe, re, total, r)
        q, pe, re = best  # type: ignore[misc]
        return IKResult(q, False, pe, re, total, restarts)
