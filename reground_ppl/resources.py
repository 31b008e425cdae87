"""Where the package finds the files it ships: weights, model cards, checksums, the showcase scene.

In the repository they live in the top-level ``models/`` and ``examples/`` folders; the wheel maps
those folders into the package as ``reground_ppl/_models/`` and ``reground_ppl/_examples/``
(``setup.py``), so an installed, non-editable package finds them from any working directory.
The lookup, first match wins:

1. the environment variable ``REGROUND_MODELS`` (a folder holding ``grounder.pt`` … — for weights
   retrained with ``reground train --out DIR/…``), and ``REGROUND_EXAMPLES`` for the examples;
2. ``reground_ppl/_models`` / ``reground_ppl/_examples`` beside this file (an installed wheel);
3. ``models`` / ``examples`` beside the package (a source checkout or an editable install).

Each function only names a path; the loaders report a missing or bad file as ``error: …`` naming it.

Reproduction commands (``reground train``, the benchmarks, the studies in ``inference/``) write by
default into a *fresh* folder (:func:`fresh_dir`: ``train-grounder-1``, ``train-grounder-2``, …),
never onto the shipped files or the recorded results; ``--out`` names any other place.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = [
    "MODELS_ENV",
    "EXAMPLES_ENV",
    "models_dir",
    "examples_dir",
    "grounder_weights",
    "classifier_weights",
    "forms_weights",
    "matcher_weights",
    "showcase_example",
    "lookup_note",
    "fresh_dir",
]

MODELS_ENV = "REGROUND_MODELS"
EXAMPLES_ENV = "REGROUND_EXAMPLES"
_HERE = Path(__file__).resolve().parent


def _folder(env: str, packaged: str, checkout: str) -> Path:
    override = os.environ.get(env)
    if override:
        return Path(override).expanduser()
    inside = _HERE / packaged
    # the wheel's copy, else the checkout's folder (also the answer when neither exists, so that
    # the loader's error names the path a developer expects)
    return inside if inside.is_dir() else _HERE.parent / checkout


def models_dir() -> Path:
    """The folder of the shipped weights, their model cards and ``.sha256`` checksums."""
    return _folder(MODELS_ENV, "_models", "models")


def examples_dir() -> Path:
    """The folder of the shipped example scenes."""
    return _folder(EXAMPLES_ENV, "_examples", "examples")


def grounder_weights() -> Path:
    """The neural-module grounder, ``grounder.pt`` (checksum ``grounder.sha256``)."""
    return models_dir() / "grounder.pt"


def forms_weights() -> Path:
    """The modules of the forms past the paper's grammar, ``forms.safetensors`` (checksum
    ``forms.sha256``)."""
    return models_dir() / "forms.safetensors"


def classifier_weights() -> Path:
    """The perception CNN, ``classifier.safetensors`` (card and checksum in ``classifier.json``)."""
    return models_dir() / "classifier.safetensors"


def matcher_weights() -> Path:
    """The anchoring match function, ``matcher.json`` (checksum ``matcher.sha256``)."""
    return models_dir() / "matcher.json"


def showcase_example() -> Path:
    """The paper's showcase table, ``showcase.json`` (``reground demo`` runs it)."""
    return examples_dir() / "showcase.json"


def lookup_note() -> str:
    """One clause for error messages: where the weights were looked for and how to point elsewhere."""
    return f"looked in {str(models_dir())!r}; set {MODELS_ENV} to a folder holding the weights"


def fresh_dir(stem: str, parent: str | os.PathLike = ".") -> Path:
    """The first of ``parent/stem-1``, ``parent/stem-2``, … that does not exist (not created here:
    the command creates it when it writes, so a failed run leaves nothing behind)."""
    n = 1
    while True:
        candidate = Path(parent) / f"{stem}-{n}"
        if not candidate.exists() and not candidate.is_symlink():
            return candidate
        n += 1
