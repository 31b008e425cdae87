"""Anchoring: the robot's symbolic world model — anchors and scenes (paper §2.1)."""

from .scene import Anchor, Scene, load_scene, parse_scene, save_scene

__all__ = ["Anchor", "Scene", "load_scene", "parse_scene", "save_scene"]
