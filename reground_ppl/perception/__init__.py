"""Perception in simulation (paper §2.1): a pybullet kitchen table, an RGB-D camera, segmentation,
attributes and an object classifier. The simulator's segmentation mask is ground truth for
evaluation only; perception sees the RGB-D image and the camera model.

Modules: :mod:`.camera` (pinhole model), :mod:`.sim` (the table, objects, scenes, sequences),
:mod:`.segment` (table plane, percepts), :mod:`.attributes` (position, colour, size, shape),
:mod:`.classifier` (the CNN, training, verified loading), :mod:`.pipeline` (frame → observations).
"""

from .camera import DEFAULT_CAMERA, Camera

__all__ = ["Camera", "DEFAULT_CAMERA", "Perceiver", "World", "random_scene", "random_sequence"]

_LAZY = {"Perceiver": ".pipeline", "World": ".sim", "random_scene": ".sim", "random_sequence": ".sim"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
