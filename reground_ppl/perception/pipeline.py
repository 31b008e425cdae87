"""The perceptual system end to end: one RGB-D frame → :class:`~.attributes.Observation` per percept.

Segmentation (:mod:`.segment`) → geometry and HSV histogram (:mod:`.attributes`) → the classifier
on all crops at once (:mod:`.classifier`) → colour, size and shape distributions. Only the image,
the depth and the camera model go in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..frame import DEFAULT_WORKSPACE, Workspace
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

__all__ = ["Perceiver", "perceive_sequence", "truth_of"]


@dataclass
class Perceiver:
    """The perception pipeline: the classifier (default the shipped one), the camera model and the workspace
    percepts are kept in. ``segmenter`` has :func:`~reground_ppl.perception.segment.segment`'s signature (LIBERO's
    stacked scenes: :func:`~reground_ppl.perception.stacked.segment_stacked`)."""

    model: PerceptionModel | None = None
    camera: Camera = DEFAULT_CAMERA
    workspace: Workspace = DEFAULT_WORKSPACE
    segmenter: Callable = segment

    def __post_init__(self) -> None:
        if self.model is None:
            self.model = default_model()

    def perceive(self, rgb: np.ndarray, depth: np.ndarray, t: float = 0.0, seed: int = 0) -> list[Observation]:
        """The observations of one RGB-D frame: segment the percepts, compute their position, extent, colour,
        size and shape, classify them."""
        model = self.model
        assert model is not None
        percepts, height, _ = self.segmenter(rgb, depth, self.camera, self.workspace, seed=seed)
        if not percepts:
            return []
        geoms = [geometry(pc.points) for pc in percepts]
        crops = np.stack([crop(rgb, height, pc) for pc in percepts])
        probs = model.predict(crops, np.stack([g.features() for g in geoms]))
        shapes = model.shapes
        out = []
        for pc, g, p in zip(percepts, geoms, probs):
            hist = hsv_histogram(pc.rgb)
            out.append(Observation(
                position=np.asarray(g.position),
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
