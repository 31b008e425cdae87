"""The world behind one small interface: what the closed loop sees of it and what it may ask of it.

A world is a simulator holding a table, its objects and a camera: today's pybullet table
(:class:`~reground_ppl.perception.sim.World`) or a LIBERO environment
(:class:`~reground_ppl.perception.libero.LiberoWorld`). The loop asks it for three things only:

* :meth:`World.render` — one RGB-D :class:`Frame`: colour, metric depth along the optical axis and
  the :class:`~reground_ppl.perception.camera.Camera` (intrinsics and pose in the table frame) that
  took it. Perception reads ``rgb``, ``depth`` and ``camera``, nothing else.
* :meth:`World.settle` — let the world come to rest after the arm acted (simulated seconds).
* :meth:`World.truth` and :attr:`Frame.truth` / :attr:`Frame.objects` — the simulator's state, for
  judging and for labelling training renders only: no stage reads them to decide anything.

The robot's side (pick / place / park) is :class:`reground_ppl.action.interface.Arm`. Both are
:class:`typing.Protocol` classes: a world conforms by having the methods, not by inheriting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .camera import Camera

__all__ = ["Frame", "TruthObject", "World"]


@dataclass(frozen=True)
class TruthObject:
    """The simulator's truth about one object (judging only): id, category, colour, size and shape
    words, and the position of its bounding box's centre (table frame)."""

    id: str
    category: str
    color: str
    size: str
    shape: str
    position: tuple[float, float, float]  # centre of the object's bounding box, table frame

    def to_json(self) -> dict:
        """The object as in ``--with-truth`` output: id, category, colour, size, position."""
        return {"id": self.id, "category": self.category, "color": self.color, "size": self.size,
                "position": [round(v, 4) for v in self.position]}


@dataclass(frozen=True)
class Frame:
    """One RGB-D image: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) metres along the optical axis.

    ``truth`` (H, W) holds the index into ``objects`` of the object seen at each pixel (−1: table,
    hand or background) — ground truth for evaluation only.
    """

    rgb: np.ndarray
    depth: np.ndarray
    camera: Camera
    truth: np.ndarray
    objects: tuple[TruthObject, ...]


@runtime_checkable
class World(Protocol):
    """What the closed loop needs of a simulated world (see the module docstring)."""

    camera: Camera

    def render(self) -> Frame:
        """The camera's current RGB-D frame."""
        ...

    def settle(self, max_seconds: float = 3.0) -> float:
        """Let the world come to rest; returns the simulated seconds it took."""
        ...

    def truth(self) -> tuple[TruthObject, ...]:
        """The simulator's objects (judging only)."""
        ...

    def close(self) -> None:
        """Release the simulator."""
        ...
