"""The table frame and the grid geometry: the single source of truth for both.

Table frame (CONTRACT.md): metres; the person stands at the table's low-x edge looking along +x.
"behind X" is +x of X, "in front of X" is −x, "left of X" is +y, "right of X" is −y, "on" is +z.

The grid (paper §2.2, "Preprocessor") divides the workspace into ``W × H × L`` equal cells;
an anchor lands in the cell its position falls in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import Errors, GridError

__all__ = ["Workspace", "GridSpec", "DEFAULT_WORKSPACE", "DEFAULT_GRID"]

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box in the table frame, metres: ``lo[i] <= p[i] <= hi[i]``."""

    x: tuple[float, float] = (0.0, 0.8)
    y: tuple[float, float] = (-0.4, 0.4)
    z: tuple[float, float] = (0.0, 0.3)

    def __post_init__(self) -> None:
        for name in AXES:
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
                raise GridError(Errors.G001.format(axis=name, bounds=[lo, hi]))

    @property
    def lo(self) -> tuple[float, float, float]:
        """The low corner ``(x, y, z)``."""
        return (self.x[0], self.y[0], self.z[0])

    @property
    def hi(self) -> tuple[float, float, float]:
        """The high corner ``(x, y, z)``."""
        return (self.x[1], self.y[1], self.z[1])

    def contains(self, p: tuple[float, float, float] | list[float], tol: float = 1e-9) -> bool:
        """Whether the point ``p`` lies inside the workspace (within ``tol``)."""
        return all(lo - tol <= v <= hi + tol for v, lo, hi in zip(p, self.lo, self.hi))

    def to_json(self) -> dict:
        """The workspace as in the scene document: ``{"x": [lo, hi], "y": …, "z": …}``."""
        return {"x": list(self.x), "y": list(self.y), "z": list(self.z)}


DEFAULT_WORKSPACE = Workspace()


@dataclass(frozen=True)
class GridSpec:
    """``shape = (W, H, L)`` cells over ``workspace``; cell ``(i, j, k)`` covers
    ``[lo + i·dx, lo + (i+1)·dx)`` on x (and alike on y, z); the high edge belongs to the last cell."""

    shape: tuple[int, int, int] = (16, 16, 4)
    workspace: Workspace = field(default_factory=Workspace)

    @property
    def cell_size(self) -> tuple[float, float, float]:
        """The size of one cell along x, y and z (metres)."""
        return tuple((hi - lo) / n for lo, hi, n in zip(self.workspace.lo, self.workspace.hi, self.shape))  # type: ignore[return-value]

    @property
    def n_cells(self) -> int:
        """The number of cells, W · H · L."""
        W, H, L = self.shape
        return W * H * L

    def cell_of(self, p) -> tuple[int, int, int]:
        """The cell a point falls in (points on the high edge go to the last cell)."""
        out = []
        for v, lo, size, n in zip(p, self.workspace.lo, self.cell_size, self.shape):
            i = int(math.floor((float(v) - lo) / size))
            out.append(min(max(i, 0), n - 1))
        return tuple(out)  # type: ignore[return-value]

    def flat_index(self, cell: tuple[int, int, int]) -> int:
        """The row-major flat index of ``cell`` ``(i, j, k)``."""
        _, H, L = self.shape
        i, j, k = cell
        return (i * H + j) * L + k

    def unflat(self, index: int) -> tuple[int, int, int]:
        """The cell ``(i, j, k)`` of a flat ``index`` (the inverse of :meth:`flat_index`)."""
        _, H, L = self.shape
        return (index // (H * L), (index // L) % H, index % L)

    def cell_center(self, cell: tuple[int, int, int]) -> tuple[float, float, float]:
        """The centre of ``cell`` in the table frame (metres)."""
        return tuple(lo + (i + 0.5) * s for i, lo, s in zip(cell, self.workspace.lo, self.cell_size))  # type: ignore[return-value]

    def to_json(self) -> dict:
        """The grid as a JSON object: shape and workspace."""
        return {"shape": list(self.shape), "workspace": self.workspace.to_json()}


DEFAULT_GRID = GridSpec()
