"""The RGB-D camera model: a pinhole camera with known intrinsics and extrinsics in the table frame.

The camera stands on the person's side of the table (low x) and looks along +x and down. With the
OpenCV convention for the camera frame (x right, y down, z forward), a pixel ``(u, v)`` with metric
depth ``Z`` back-projects to

.. math::

    X_c = \\frac{u + ½ - c_x}{f}\\,Z,\\qquad Y_c = \\frac{v + ½ - c_y}{f}\\,Z,\\qquad
    p_{table} = R\\,[X_c, Y_c, Z]^T + t,

where ``f = (h/2) / tan(fov_y/2)`` (square pixels), ``c = (w/2, h/2)`` and ``R`` has the camera axes as
its columns. The same model produces pybullet's view and projection matrices, so rendering and
back-projection agree by construction. The renderer's depth buffer ``d ∈ [0, 1]`` becomes metric
depth by inverting the OpenGL projection, ``Z = f_{ar} n / (f_{ar} - (f_{ar} - n) d)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

__all__ = ["Camera", "DEFAULT_CAMERA"]


@dataclass(frozen=True)
class Camera:
    """A pinhole RGB-D camera; ``eye``/``target`` in the table frame (metres)."""

    width: int = 640
    height: int = 480
    fov_y: float = 50.0  # degrees
    eye: tuple[float, float, float] = (-0.30, 0.0, 0.62)
    target: tuple[float, float, float] = (0.42, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    near: float = 0.05
    far: float = 3.0

    # --- intrinsics ------------------------------------------------------------------------
    @property
    def focal(self) -> float:
        """The focal length in pixels, from the vertical field of view."""
        return (self.height / 2.0) / math.tan(math.radians(self.fov_y) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """The 3 × 3 intrinsic matrix."""
        f = self.focal
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0], [0.0, 0.0, 1.0]])

    # --- extrinsics ------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        """``R``: columns are the camera's x (right), y (down), z (forward) axes in the table frame."""
        eye, target, up = (np.asarray(v, dtype=float) for v in (self.eye, self.target, self.up))
        z = target - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return np.stack([x, y, z], axis=1)

    @property
    def translation(self) -> np.ndarray:
        """The camera's position in the table frame."""
        return np.asarray(self.eye, dtype=float)

    def scaled(self, width: int, height: int) -> "Camera":
        """The same camera at another resolution (same field of view)."""
        return replace(self, width=int(width), height=int(height))

    def jittered(self, rng: np.random.Generator, position: float = 0.04, look: float = 0.05) -> "Camera":
        """A nearby viewpoint (training data: distances and angles vary)."""
        eye = tuple(np.asarray(self.eye) + rng.uniform(-position, position, 3))
        target = tuple(np.asarray(self.target) + rng.uniform(-look, look, 3) * np.array([1, 1, 0.3]))
        return replace(self, eye=eye, target=target)

    # --- pybullet matrices -------------------------------------------------------------------
    def view_matrix(self) -> list[float]:
        """OpenGL view matrix (column-major, 16 floats): camera looks down its −z axis."""
        R = self.rotation
        # OpenGL camera axes: x right, y up, z backward = (x, −y, −z) of the OpenCV frame.
        Rgl = np.stack([R[:, 0], -R[:, 1], -R[:, 2]], axis=1)
        M = np.eye(4)
        M[:3, :3] = Rgl.T
        M[:3, 3] = -Rgl.T @ self.translation
        return [float(v) for v in M.T.reshape(-1)]

    def projection_matrix(self) -> list[float]:
        """The OpenGL projection matrix pybullet renders with (column-major, 16 values)."""
        f = 1.0 / math.tan(math.radians(self.fov_y) / 2.0)
        a = self.width / self.height
        n, fa = self.near, self.far
        P = np.array(
            [
                [f / a, 0, 0, 0],
                [0, f, 0, 0],
                [0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa)],
                [0, 0, -1, 0],
            ]
        )
        return [float(v) for v in P.T.reshape(-1)]

    # --- geometry ------------------------------------------------------------------------
    def metric_depth(self, buffer: np.ndarray) -> np.ndarray:
        """Depth buffer ``d ∈ [0, 1]`` → distance along the optical axis (metres)."""
        d = np.asarray(buffer, dtype=np.float64)
        return self.far * self.near / (self.far - (self.far - self.near) * d)

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Metric depth ``(H, W)`` → points ``(H, W, 3)`` in the table frame."""
        h, w = depth.shape
        rays = _rays(self, h, w)  # unit-depth rays, already rotated into the table frame
        return rays * depth[..., None] + self.translation

    def project(self, points: np.ndarray) -> np.ndarray:
        """Table-frame points ``(N, 3)`` → pixel coordinates ``(N, 2)`` (u, v; continuous)."""
        cam = (np.asarray(points, dtype=float) - self.translation) @ self.rotation
        f = self.focal
        u = f * cam[:, 0] / cam[:, 2] + self.width / 2.0 - 0.5
        v = f * cam[:, 1] / cam[:, 2] + self.height / 2.0 - 0.5
        return np.stack([u, v], axis=1)


@lru_cache(maxsize=16)
def _rays(camera: Camera, h: int, w: int) -> np.ndarray:
    f = camera.focal * (h / camera.height)
    u = (np.arange(w) + 0.5 - w / 2.0) / f
    v = (np.arange(h) + 0.5 - h / 2.0) / f
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((h, w))), axis=-1)
    out = rays @ camera.rotation.T
    out.setflags(write=False)
    return out


DEFAULT_CAMERA = Camera()
