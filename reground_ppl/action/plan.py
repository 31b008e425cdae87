r"""What the robot plans and what it holds, as values: the planners of :class:`~.robot.Robot`
(:meth:`~.robot.Robot.plan_pick`, :meth:`~.robot.Robot.plan_place`) return a frozen plan or a
:class:`Refusal`; its executor (:meth:`~.robot.Robot.execute`) carries a plan out, reading only
the robot's own senses (the finger joints, the fingers' touch) on the way. A planner moves
nothing; an executor plans nothing but the small corrections its senses call for (stepping off
an object one finger still touches).

The held object's state is one :class:`HeldObject`, made by the pick and dropped by the place.
Joint paths are tuples of joint vectors (radians, the arm's seven joints); positions are metres
in the table frame (``z = 0`` on the table top).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .grasp import Footprint, Grasp
from .motion import Obstacle
from .place import Disc

__all__ = ["HeldObject", "PickPlan", "PlacePlan", "Refusal"]

Path = tuple[np.ndarray, ...]


@dataclass(frozen=True, eq=False)
class HeldObject:
    """The object in the fingers as the pick measured it: the grasp, the grasp point's height
    :math:`o_z` above the object's bottom and the object's centre :math:`(o_x, o_y)` from the
    grasp point (turning with the hand), the footprint's height :math:`h`, bounding radius
    :math:`r` and extent (the disc the free-spot search spaces it by: round, its disc;
    elongated, its bounding disc), whether it is round (set down at any yaw), the hand's lean
    (``tilt`` about the closing direction, ``roll``) it is held with, and the simulated object
    (reporting only). Its estimated centre from the grasp point :math:`g` is
    :math:`g + (o_x, o_y, \tfrac{h}{2} - o_z)`."""

    grasp: Grasp
    offset: float
    xy_offset: tuple[float, float]
    height: float
    radius: float
    extent: float
    round_: bool
    tilt: float = 0.0
    roll: float = 0.0
    id: str | None = None

    @classmethod
    def of(cls, grasp: Grasp, fp: Footprint, tilt: float, roll: float) -> "HeldObject":
        """Held by ``grasp`` from the table (its bottom at ``z = 0``), measured by ``fp``."""
        g = grasp.position
        return cls(grasp, float(g[2]), (fp.x - float(g[0]), fp.y - float(g[1])), fp.height, fp.radius,
                   fp.extent if fp.round_ else fp.radius, fp.round_, tilt, roll)

    @property
    def hanging(self) -> bool:
        """Held at its rim or neck: it hangs tilted about the fingers."""
        return self.grasp.kind in ("rim", "neck")


@dataclass(frozen=True)
class Refusal:
    """A plan that cannot be made: the reason (``unreachable``, ``blocked``, ``too wide``,
    ``missed``) and what the planner found (``why``, the grasp it tried, its planning cost)."""

    reason: str
    detail: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class PickPlan:
    """A pick: the grasp (at the yaw chosen), the hand's lean (``tilt``, ``roll``), the joint
    move to the pre-grasp (``across``, then ``line`` down from high above where the joint move
    would sweep neighbours), the straight descent ``down`` from the pre-grasp ``pre`` to the grasp
    point, the lift ``up`` back to the pre-grasp, the footprint it was planned on and the
    obstacles it keeps clear of."""

    grasp: Grasp
    tilt: float
    roll: float
    footprint: Footprint
    pre: np.ndarray
    q_pre: np.ndarray
    across: Path
    line: Path
    down: Path
    up: Path
    obstacles: tuple[Obstacle, ...]
    detail: dict = field(default_factory=dict)

    @property
    def point(self) -> np.ndarray:
        """The grasp point."""
        return np.asarray(self.grasp.position, dtype=float)


@dataclass(frozen=True, eq=False)
class PlacePlan:
    """A place: the spot (the object's centre on its support at height ``support_z``), the hand's
    release pose ``target`` (the grasp point, the object's bottom ``release_height`` above the
    support) reached from ``z`` straight down, the rise ``up`` from the hand's position ``here``
    and the move ``across`` (of Cartesian length ``length``) to the top of the descent, the
    descent ``down`` and the ``retreat`` back up, the hand's lean ``tilt`` there, the opening
    ``release``, and the obstacles (collision cylinders) and footprints (``discs``) it kept clear
    of."""

    spot: tuple[float, float]
    target: np.ndarray
    z: float
    g_z: float
    here: np.ndarray
    up: Path
    across: Path
    length: float
    down: Path
    retreat: Path
    tilt: float
    release: float
    support_z: float
    obstacles: tuple[Obstacle, ...]
    discs: tuple[Disc, ...]
    detail: dict = field(default_factory=dict)
