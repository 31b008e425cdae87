"""Limits of a simulation request, checked before anything is imported or rendered."""

from __future__ import annotations

from ..errors import Errors, SimulationError

__all__ = ["MAX_OBJECTS", "MAX_SEED", "check_request"]

MAX_OBJECTS = 12
MAX_SEED = 2**32 - 1


def _is_int(value) -> bool:
    import numbers

    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_request(n_objects, seed) -> None:
    """Refuse absurd requests with a :class:`SimulationError` naming the parameter."""
    if not _is_int(n_objects):
        raise SimulationError(Errors.M001.format(got=n_objects))
    if not 1 <= n_objects <= MAX_OBJECTS:
        raise SimulationError(Errors.M002.format(n=n_objects, max=MAX_OBJECTS))
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise SimulationError(Errors.M003.format(max=MAX_SEED, got=seed))
