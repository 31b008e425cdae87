"""The closed loop at the top of the one-way flow: perceive → anchor → instruct → relabel → act → re-acquire.

* :mod:`.loop` — :class:`~.loop.ClosedLoop`: world, camera, anchoring, belief revision and robot in one object.
* :mod:`.showcase` — the paper's showcase table (found by search over seeds and yaws) and its physics check.
* :mod:`.tasks` — benchmark tables and instructions generated from the simulator's truth.
* :mod:`.bench` — the closed-loop benchmark over four conditions, serially or on Ray.
* :mod:`.record` — pictures of a run: labelled anchors, the arm's frames as a GIF.
"""

from .loop import MODES, ClosedLoop, StepReport

__all__ = ["ClosedLoop", "StepReport", "MODES"]
