"""What every plot helper shares: notebook set-up, colours, axes checks, key figures, project files.

Notebooks call :func:`setup` once (Agg-independent inline figures at ~80 dpi, seeded torch) and
print the figures a staleness check compares with :func:`key` (``[key] name :: value`` lines:
``tests/test_notebooks.py`` re-executes each notebook and compares them with the committed ones).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..errors import Errors, PlotError
from ..resources import examples_dir

__all__ = ["setup", "key", "KEY_PREFIX", "KEY_SEP", "colour_of", "new_axes", "project_path", "read_results",
           "require_columns", "anchor_colour", "DPI"]

DPI = 80  # notebook figures: small PNGs, still readable
KEY_PREFIX = "[key] "
KEY_SEP = " :: "

# the vocabulary's 14 colour words as matplotlib colours (white drawn off-white, edged in black)
_COLOURS = {"white": "#f2f2f2", "gray": "#8c8c8c", "black": "#1a1a1a", "magenta": "#d62fd6", "pink": "#f4a6c6",
            "red": "#d62728", "brown": "#8c564b", "orange": "#ff7f0e", "yellow": "#e6c619", "green": "#2ca02c",
            "cyan": "#17becf", "blue": "#1f5fd6", "violet": "#8e5ad6", "purple": "#6a2c91"}


def setup(dpi: int = DPI, seed: int = 0, threads: int = 1) -> None:
    """Notebook defaults: figure dpi, one torch thread (2 shared cores), seeded torch / random / numpy."""
    import random

    import matplotlib
    import numpy as np
    import torch

    matplotlib.rcParams.update({"figure.dpi": dpi, "savefig.dpi": dpi, "font.size": 9,
                                "axes.titlesize": 10, "figure.max_open_warning": 0})
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    random.seed(seed)
    np.random.seed(seed)


def key(name: str, value: Any, digits: int = 4) -> None:
    """Print one key figure as ``[key] name :: value`` (floats to ``digits`` significant digits).
    Only deterministic figures are keys: never a time. (Returns nothing, so that a cell ending in
    a key shows no ``Out[…]``.)"""
    if not name.strip() or KEY_SEP.strip() in name or "\n" in name:
        raise PlotError(Errors.P002.format(name=name))
    if isinstance(value, float):
        text = "nan" if math.isnan(value) else f"{value:.{digits}g}"
    else:
        text = str(value)
    print(f"{KEY_PREFIX}{name}{KEY_SEP}{text}")


def colour_of(word: str | None) -> str:
    """A vocabulary colour word → a matplotlib colour (unknown / none: light gray)."""
    return _COLOURS.get(word or "", "#cccccc")


def anchor_colour(anchor) -> str:
    """The most likely colour word of an anchor, as a matplotlib colour."""
    dist = anchor.attribute("color")
    return colour_of(max(dist.items(), key=lambda kv: kv[1])[0] if dist else None)


def new_axes(ax=None, figsize: tuple[float, float] = (5.0, 4.0)):
    """``(figure, axes)``: the given axes' figure, or a new figure with one axes."""
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=figsize)
    return fig, ax


def project_path(relative: str) -> Path:
    """A file of the project (``examples/showcase.json``, ``inference/results/…``) found from the
    package itself, so a notebook runs from any working directory. Raises :class:`PlotError` when
    it is not there (an installed wheel has no ``examples/``)."""
    if not relative or os.path.isabs(relative) or ".." in Path(relative).parts:
        raise PlotError(Errors.P003.format(path=relative))
    root = Path(__file__).resolve().parents[2]
    parts = Path(relative).parts
    # examples ship inside the installed package too (reground_ppl.resources)
    path = examples_dir().joinpath(*parts[1:]) if parts[0] == "examples" else root / relative
    if not path.exists():
        raise PlotError(Errors.P004.format(path=relative, root=str(root)))
    return path


def _number(text: str) -> Any:
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return None if text == "" else text


def read_results(name: str, columns: Iterable[str] = ()) -> list[dict[str, Any]]:
    """Rows of a recorded study, ``inference/results/<name>.csv``, read by column name (numbers
    converted, empty cells ``None``). ``columns`` must all be present, else :class:`PlotError`."""
    path = project_path(f"inference/results/{name}.csv")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = [{k: _number(v) for k, v in r.items()} for r in csv.DictReader(f)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PlotError(Errors.P005.format(path=str(path), reason=exc)) from None
    require_columns(rows, columns, str(path))
    return rows


def require_columns(rows: list[Mapping[str, Any]], columns: Iterable[str], what: str = "rows") -> None:
    """:class:`PlotError` unless ``rows`` is non-empty and every row has every column."""
    columns = list(columns)
    if not rows:
        raise PlotError(Errors.P006.format(what=what))
    for c in columns:
        if any(c not in r for r in rows):
            raise PlotError(Errors.P007.format(what=what, column=c))
