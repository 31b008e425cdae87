"""The error catalogue: every fault a user can cause, in one place.

Each class is a :class:`RegroundError`; the CLI turns any of them into one ``error: …`` line on
stderr and exit code 2 (CONTRACT.md). Anything else escaping is a bug (exit 1).
"""

from __future__ import annotations

__all__ = [
    "RegroundError",
    "VocabularyError",
    "SceneError",
    "ParseError",
    "ProgramError",
    "GridError",
    "WeightsError",
    "InferenceError",
    "SimulationError",
    "ActionError",
    "PlotError",
    "OutputError",
    "ReplyError",
]


class RegroundError(ValueError):
    """Base of every bad-input error. ``str(err)`` is the one line shown to the user."""


class VocabularyError(RegroundError):
    """A word that is not in the vocabulary (or the vocabulary file is inconsistent)."""


class SceneError(RegroundError):
    """A scene document that does not follow CONTRACT.md's scene format."""


class ParseError(RegroundError):
    """An instruction the parser cannot turn into steps; the message names the word or part."""


class ProgramError(RegroundError):
    """A module program that names an unknown module word or has an impossible shape."""


class GridError(RegroundError):
    """A scene the grid preprocessor cannot encode (outside the grid, unknown attribute)."""


class WeightsError(RegroundError):
    """Weights whose checksum, vocabulary or grid geometry do not match this build."""


class InferenceError(RegroundError):
    """An inference request that cannot be honoured (budget exceeded, bad method or sizes)."""


class SimulationError(RegroundError):
    """A simulation request with absurd parameters (object count, seeds, sizes)."""


class PlotError(RegroundError):
    """A plot request that cannot be drawn: no rows, a missing column, an unknown anchor or file."""


class OutputError(RegroundError):
    """An output that cannot be written (``--out`` unwritable, under a file, a directory where a
    file goes; standard output closed or full) — found before any work where it can be."""


class ActionError(RegroundError):
    """A robot request that cannot be meant: NaN or out-of-workspace positions, an unknown anchor,
    placing with an empty gripper, picking with a full one."""


class ReplyError(RegroundError):
    """A reply to a clarifying question that is no reply: empty, over-long, not text, or given
    when no question is pending."""
