"""Perception in simulation (paper §2.1): a pybullet kitchen table, an RGB-D camera, segmentation,
attributes and an object classifier. The simulator's segmentation mask is ground truth for
evaluation only; perception sees the RGB-D image and the camera model."""

from .camera import DEFAULT_CAMERA, Camera

__all__ = ["Camera", "DEFAULT_CAMERA"]
