"""Procedural meshes for the simulated objects: surfaces of revolution, swept tubes, OBJ files.

A mesh is ``(vertices (N, 3), triangles (M, 3), normals (N, 3))`` in the object's frame: origin at
the centre of its footprint, ``z = 0`` on the table. Open containers (pot, bowl) get an inner wall,
so the camera sees into them as it sees into the pybullet_data mug.

A surface of revolution sweeps a profile ``[(r_0, z_0), …]`` about the z axis; each profile segment
gets its own ring of vertices whose normal is the segment's outward normal ``(dz, −dr)`` in the
``(r, z)`` half-plane, so the profile's corners stay sharp while the surface is smooth around the
axis.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["Mesh", "lathe", "swept_tube", "load_obj", "rotate", "ellipsoid_profile"]

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray]


def _orient(tri: list[tuple[int, int, int]], verts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Wind every triangle counter-clockwise seen from its vertices' normal side."""
    t = np.asarray(tri, dtype=np.int64)
    a, b, c = verts[t[:, 0]], verts[t[:, 1]], verts[t[:, 2]]
    face = np.cross(b - a, c - a)
    n = normals[t[:, 0]] + normals[t[:, 1]] + normals[t[:, 2]]
    flip = np.einsum("ij,ij->i", face, n) < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    return t


def lathe(profile: list[tuple[float, float]], segments: int = 28) -> Mesh:
    """Surface of revolution of ``profile`` (a polyline of ``(radius, height)``) about z."""
    verts: list[np.ndarray] = []
    norms: list[np.ndarray] = []
    tri: list[tuple[int, int, int]] = []
    angles = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    cos, sin = np.cos(angles), np.sin(angles)
    for (r0, z0), (r1, z1) in zip(profile[:-1], profile[1:]):
        dr, dz = r1 - r0, z1 - z0
        length = math.hypot(dr, dz)
        if length == 0:
            continue
        nr, nz = dz / length, -dr / length
        base = sum(len(v) for v in verts)
        ring = []
        for r, z in ((r0, z0), (r1, z1)):
            ring.append(np.stack([r * cos, r * sin, np.full(segments, z)], axis=1))
        verts.append(np.concatenate(ring))
        norms.append(np.tile(np.stack([nr * cos, nr * sin, np.full(segments, nz)], axis=1), (2, 1)))
        for k in range(segments):
            k2 = (k + 1) % segments
            a, b, c, d = base + k, base + k2, base + segments + k, base + segments + k2
            tri += [(a, b, d), (a, d, c)]
    V = np.concatenate(verts)
    N = np.concatenate(norms)
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    # a degenerate ring (radius 0) makes zero-area triangles: harmless, but drop them
    T = _orient(tri, V, N)
    area = np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
    return V, T[area > 1e-12], N


def ellipsoid_profile(radius: float, half_length: float, n: int = 14, pointed: float = 0.0) -> list[tuple[float, float]]:
    """Profile of a closed body of revolution along z from ``0`` to ``2·half_length``.

    ``pointed > 0`` sharpens the ends (a lemon), an egg uses an asymmetric ``radius`` via :func:`lathe`.
    """
    out = []
    for k in range(n + 1):
        t = math.pi * k / n
        r = radius * math.sin(t) ** (1.0 + pointed)
        z = half_length * (1 - math.cos(t))
        out.append((r, z))
    return out


def swept_tube(path: np.ndarray, radii: np.ndarray, sides: int = 14) -> Mesh:
    """A tube of varying radius swept along a 3-D polyline (a banana), ends closed by fans."""
    path = np.asarray(path, dtype=float)
    radii = np.asarray(radii, dtype=float)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0])
    verts, norms, tri = [], [], []
    ang = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    for p, t, r in zip(path, tangents, radii):
        side = np.cross(t, up)
        side /= np.linalg.norm(side)
        nrm = np.cross(side, t)
        ring_n = np.cos(ang)[:, None] * side + np.sin(ang)[:, None] * nrm
        verts.append(p + r * ring_n)
        norms.append(ring_n)
    V = np.concatenate(verts)
    N = np.concatenate(norms)
    m = len(path)
    for i in range(m - 1):
        for k in range(sides):
            k2 = (k + 1) % sides
            a, b, c, d = i * sides + k, i * sides + k2, (i + 1) * sides + k, (i + 1) * sides + k2
            tri += [(a, b, d), (a, d, c)]
    # end caps: a centre vertex fanned to the end ring
    for end, sign in ((0, -1.0), (m - 1, 1.0)):
        centre = len(V)
        V = np.vstack([V, path[end]])
        N = np.vstack([N, sign * tangents[end]])
        for k in range(sides):
            tri.append((centre, end * sides + k, end * sides + (k + 1) % sides))
    return V, _orient(tri, V, N), N


def rotate(mesh: Mesh, R: np.ndarray) -> Mesh:
    """The mesh ``(vertices, triangles, normals)`` rotated by the 3 × 3 matrix ``R``."""
    V, T, N = mesh
    return V @ R.T, T, N @ R.T


@lru_cache(maxsize=8)
def load_obj(path: str) -> Mesh:
    """Vertices and triangles of a Wavefront OBJ file, with area-weighted smooth normals."""
    verts: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    faces.append((idx[0], idx[k], idx[k + 1]))
    V = np.asarray(verts, dtype=float)
    T = np.asarray(faces, dtype=np.int64)
    face_n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, T[:, k], face_n)
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    return V, T, N
