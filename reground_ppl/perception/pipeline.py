r"""The perceptual system end to end: one RGB-D frame → :class:`~.attributes.Observation` per percept.

Segmentation (:mod:`.segment`) → geometry and HSV histogram (:mod:`.attributes`) → the classifier
on all crops at once (:mod:`.classifier`) → colour, size and shape distributions. Only the image,
the depth and the camera model go in.

A frame also says where nothing is. :meth:`Perceiver.perceive` returns its observations as a
:class:`Percepts` list carrying the frame's :class:`View`: for a point ``p`` of the table frame,
its pixel ``(u, v)`` and its depth ``Z_p`` along the optical axis, the measured depth ``Z_m(u, v)``
tells

.. math:: Z_m > Z_p + δ:\ \text{seen through (nothing at } p\text{)},\qquad
          Z_m < Z_p - δ:\ \text{hidden (something in front)},\qquad
          \text{else: occupied}.

The anchoring system counts an unmatched anchor as *missed* only when its place is seen through
(negative information): an object occluded by another, merged with a neighbour in the image or
under the person's hand leaves its anchor alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..frame import DEFAULT_WORKSPACE, GridSpec, Workspace
from .attributes import (
    Observation,
    colour_distribution,
    geometry,
    hsv_histogram,
    shape_distribution,
    size_distribution,
)
from .camera import DEFAULT_CAMERA, Camera
from .classifier import PerceptionModel, crop, default_model
from .segment import segment

__all__ = ["Perceiver", "Percepts", "View", "perceive_sequence", "truth_of", "stacked_positions"]


@dataclass(frozen=True)
class View:
    """A frame's depth along every pixel's ray: evidence of where no object stands.

    :param margin: ``δ`` (metres): depth agreement within it is "occupied"; it covers the depth
        noise (σ ≈ 1.2 mm · Z² at the table's far edge ≈ 1.3 mm) many times over.
    """

    camera: Camera
    depth: np.ndarray  # (H, W) metric depth; NaN where the sensor gave nothing
    margin: float = 0.01

    def seen_through(self, points) -> np.ndarray:
        """Per table-frame point ``(N, 3)``: 1 seen through, 0 occupied, −1 hidden, −2 out of view
        (or no depth measured there)."""
        cam = self.camera
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        z_p = (pts - cam.translation) @ cam.rotation[:, 2]
        uv = np.rint(cam.project(pts)).astype(int)
        h, w = self.depth.shape
        out = np.full(len(pts), -2, dtype=int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & (z_p > cam.near)
        for k in np.flatnonzero(inside):
            z_m = self.depth[uv[k, 1], uv[k, 0]]
            if not np.isfinite(z_m):
                continue
            out[k] = 1 if z_m > z_p[k] + self.margin else 0 if z_m >= z_p[k] - self.margin else -1
        return out

    def empty(self, position, extent: float) -> bool:
        """Whether the frame shows nothing where an object of ``extent`` (m) would stand at
        ``position``: its centre and four points half-way to its rim (at least 1.5 cm above the
        table, so a plate's spot is tested inside the plate), at least three seen through and none
        occupied or hidden (an object partly hidden is not shown absent)."""
        x, y, z = (float(v) for v in position)
        z = max(z, 0.015)
        r = 0.25 * max(float(extent), 0.02)
        probe = np.array([[x, y, z], [x + r, y, z], [x - r, y, z], [x, y + r, z], [x, y - r, z]])
        s = self.seen_through(probe)
        return bool((s == 1).sum() >= 3 and not ((s == 0) | (s == -1)).any())


class Percepts(list):
    """A frame's :class:`~.attributes.Observation` list, with the frame's :class:`View` (``None``
    when there is no depth to judge by)."""

    view: View | None = None

    def __init__(self, observations=(), view: View | None = None):
        super().__init__(observations)
        self.view = view


@dataclass
class Perceiver:
    """The perception pipeline: the classifier (default the shipped one), the camera model and the workspace
    percepts are kept in. ``segmenter`` has :func:`~reground_ppl.perception.segment.segment`'s signature (LIBERO's
    stacked scenes: :func:`~reground_ppl.perception.stacked.segment_stacked`).

    ``stack_grid`` (``None``: off): the grounding grid. An object the segmenter saw standing on
    another (:attr:`~.segment.Percept.support`) is then anchored where the grid reads "on" (the
    cell above the reference's, or a neighbour of it): in the middle of the layer above its
    support's anchor,

    .. math:: z = z_0 + \\left(\\left\\lfloor \\frac{z_s - z_0}{L} \\right\\rfloor + 1.5\\right) L,

    and, on a support narrower than two cells across the view whose cell its centre lies farther from, in the
    middle of the neighbouring cell toward it (along each table axis). A bowl on the 23 cm cabinet
    has its centre two layers above the cabinet's; a bowl leaning on a 4 cm ramekin's far rim, 8 cm
    behind the ramekin's centre, in the ramekin's layer two cells behind it. (On a wide support
    the centre keeps its cells: a bowl at the back of the cabinet's top is not in its front
    drawer.) Its metric centre stays in the observation's
    :class:`~.attributes.Geometry` (the arm grasps at what its own look measures)."""

    model: PerceptionModel | None = None
    camera: Camera = DEFAULT_CAMERA
    workspace: Workspace = DEFAULT_WORKSPACE
    segmenter: Callable = segment
    stack_grid: GridSpec | None = None

    def __post_init__(self) -> None:
        if self.model is None:
            self.model = default_model()

    def perceive(self, rgb: np.ndarray, depth: np.ndarray, t: float = 0.0, seed: int = 0) -> "Percepts":
        """The observations of one RGB-D frame: segment the percepts, compute their position, extent, colour,
        size and shape, classify them; a :class:`Percepts` list, with the frame's :class:`View`."""
        model = self.model
        assert model is not None
        percepts, height, _ = self.segmenter(rgb, depth, self.camera, self.workspace, seed=seed)
        view = View(self.camera, np.asarray(depth))
        if not percepts:
            return Percepts((), view)
        geoms = [geometry(pc.points, pc.base, pc.hidden) for pc in percepts]
        positions = stacked_positions(percepts, geoms, self.stack_grid)
        crops = np.stack([crop(rgb, height, pc) for pc in percepts])
        probs = model.predict(crops, np.stack([g.features() for g in geoms]))
        shapes = model.shapes
        out = []
        for pc, g, p, position in zip(percepts, geoms, probs, positions):
            hist = hsv_histogram(pc.rgb)
            out.append(Observation(
                position=position,
                category=p,
                colour_hist=hist,
                colour=colour_distribution(hist, model.colour_weight, model.colour_bias),
                size=size_distribution(g.extent, p, model.nominal_extent),
                shape=shape_distribution(g, p, shapes),
                extent=g.extent,
                geometry=g,
                t=t,
                mask=pc.mask,
                bbox=pc.bbox,
            ))
        return Percepts(out, view)


def stacked_positions(percepts, geoms, grid: GridSpec | None) -> list[np.ndarray]:
    """The observations' positions (:class:`Perceiver`'s ``stack_grid``): each geometry's centre;
    a stacked object's in the layer above its support's position and, on a narrow support, at
    most one cell from it across the table (its support's own support first)."""
    out: list[np.ndarray] = [np.asarray(g.position, dtype=float) for g in geoms]
    if grid is None:
        return out
    lo, hi, size = np.asarray(grid.workspace.lo), np.asarray(grid.workspace.hi), np.asarray(grid.cell_size)
    done: set[int] = set()

    def resolve(k: int, seen: frozenset) -> np.ndarray:
        s = percepts[k].support
        if k in done or s < 0 or s >= len(percepts) or s in seen:
            done.add(k)
            return out[k]
        ref = np.floor((resolve(s, seen | {k}) - lo) / size)
        cell = np.floor((out[k] - lo) / size)
        p = out[k].copy()
        small = geoms[s].width_y < 2 * min(size[0], size[1])  # a support narrower than two cells across the view
        for a in (0, 1):  # across the table: the neighbouring cell toward it, where it lies farther
            if small and abs(cell[a] - ref[a]) > 1:
                p[a] = lo[a] + (ref[a] + np.sign(cell[a] - ref[a]) + 0.5) * size[a]
        p[2] = lo[2] + (ref[2] + 1.5) * size[2]
        out[k] = np.minimum(p, hi - 1e-6)
        done.add(k)
        return out[k]

    for k in range(len(percepts)):
        resolve(k, frozenset())
    return out


def truth_of(observation_mask: np.ndarray, truth: np.ndarray, purity: float = 0.5) -> int | None:
    """Evaluation only: the simulated object covering most of a percept (``None`` below ``purity``)."""
    labels = truth[observation_mask]
    if labels.size == 0:
        return None
    ks, cs = np.unique(labels, return_counts=True)
    k = int(ks[np.argmax(cs)])
    return k if k >= 0 and cs.max() >= purity * labels.size else None


def perceive_sequence(sequence, perceiver: "Perceiver", lighting=None, noise_seed: int = 0):
    """Render a :class:`~.sim.Sequence` frame by frame and perceive it.

    Yields ``(state, frame, observations, seconds)`` where ``seconds`` is the perception time.
    """
    import time

    from .sim import Lighting, World

    with World(perceiver.camera, noise_seed=noise_seed) as world:
        for k, state in enumerate(sequence.frames):
            world.apply(state, sequence)
            frame = world.render(lighting or Lighting())
            t0 = time.perf_counter()
            obs = perceiver.perceive(frame.rgb, frame.depth, t=state.t, seed=k)
            yield state, frame, obs, time.perf_counter() - t0
