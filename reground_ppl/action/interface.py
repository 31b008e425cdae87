"""The robot's side of the world interface: pick, place, park (see :mod:`reground_ppl.perception.world`).

The closed loop acts only through these calls, with anchors (perceived positions, labels and
percept footprints) as arguments: today's pybullet :class:`~reground_ppl.action.robot.Robot` and
LIBERO's Panda (:class:`~reground_ppl.action.libero.LiberoArm`) conform. Each call returns an
:class:`~reground_ppl.action.robot.ActionResult`; ``seconds_simulated`` is the world time it took.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Sequence, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..anchoring.scene import Anchor
    from .robot import ActionResult

__all__ = ["Manipulator", "grasp_kind"]


def grasp_kind(detail: dict) -> str | None:
    """The kind of the grasp an action's ``detail`` records (``"rim"``, ``"across"`` …), or ``None``
    when no grasp was planned."""
    grasp = detail.get("grasp") or {}
    return grasp.get("kind")


@runtime_checkable
class Manipulator(Protocol):
    """An arm the closed loop can command (see the module docstring)."""

    @property
    def holding(self) -> bool:
        """The fingers hold something (proprioception, not the simulator's contacts)."""
        ...

    def gripper_position(self) -> np.ndarray:
        """The held object's estimated centre (table frame) from the arm's own kinematics."""
        ...

    def pick(self, anchor: "Anchor", others: Sequence["Anchor"] = (), *, missed: str | None = None) -> "ActionResult":
        """Pick up the object anchored by ``anchor``; ``others`` are obstacles; ``missed``: the
        kind of a grasp of it that missed before (a retry may grasp it otherwise). Where a grasp
        was planned, the result's ``detail["grasp"]`` is a dict with at least its ``"kind"``
        (:func:`grasp_kind` reads it)."""
        ...

    def place(self, position, others: Sequence["Anchor"] = (), *, relation: str | None = None,
              reference: "Anchor | None" = None, any_yaw: bool = False,
              budget: int | None = None, edge: float | None = None) -> "ActionResult":
        """Put the held object down at (the nearest free spot to) ``position``; ``any_yaw``: the hand
        may turn a quarter turn too; ``budget``: the most IK iterations its spot search may spend;
        ``edge``: how far the object keeps inside the workspace's edge (``None``: the arm's own)."""
        ...

    def park(self) -> "ActionResult":
        """Move out of the camera's view."""
        ...

    def close(self) -> None:
        """Release what the arm holds of the simulator (its own clients)."""
        ...
