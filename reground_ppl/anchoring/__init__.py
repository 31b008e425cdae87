"""Anchoring: the robot's symbolic world model — anchors and scenes (paper §2.1)."""

from .scene import Anchor, Scene, load_scene, parse_scene, save_scene

__all__ = ["Anchor", "Scene", "load_scene", "parse_scene", "save_scene",
           "AnchoringSystem", "AnchorRecord", "AnchorTracker", "MatchFunction", "candidate_count"]

# The anchoring system pulls in opencv, scipy and filterpy: load it on first use only, so that
# commands needing just scenes stay quick to start.
_LAZY = {"AnchoringSystem": ".system", "AnchorRecord": ".system", "candidate_count": ".system",
         "AnchorTracker": ".tracker", "MatchFunction": ".matching"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
