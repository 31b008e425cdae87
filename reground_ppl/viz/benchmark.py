r"""Pictures of the relabelling benchmark (``inference/relabel_benchmark.py``,
:func:`reground_ppl.reasoning.bench.relabel_benchmark`): % correct per method and scene set, by
relation kind, by target–reference distance; and one case drawn.

The methods compared: proper Bayes (joint MAP of :math:`p(c \mid g, i) \propto p(g \mid c, i)
\prod_j p(l_j)`), the same with clarification (nothing committed when it asks), the paper's Eq. 13
(per-anchor argmax), importance sampling, the uniform prior (Eq. 7: grounding only) and
perception only (no revision).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import Errors, PlotError
from .common import new_axes, require_columns

__all__ = ["plot_benchmark", "plot_by_kind", "plot_by_distance", "summarise"]


def summarise(per_case: list[dict], by: Sequence[str] = ("set", "method")) -> list[dict]:
    """Per-case rows (``correct``, ``wrong_flips`` and the ``by`` columns) → one row per distinct
    ``by`` value (first-seen order): scenes, correct_pct, wrong_flips — the recorded summaries' columns."""
    by = tuple(by)
    require_columns(per_case, (*by, "correct", "wrong_flips"), "benchmark cases")
    groups: dict[tuple, list[dict]] = {}
    for r in per_case:
        groups.setdefault(tuple(r[c] for c in by), []).append(r)
    return [{**dict(zip(by, k)), "scenes": len(sel),
             "correct_pct": 100.0 * sum(bool(r["correct"]) for r in sel) / len(sel),
             "wrong_flips": sum(int(r["wrong_flips"]) for r in sel)} for k, sel in groups.items()]


def plot_benchmark(summary: list[dict], ax=None, *, title: str = ""):
    """Horizontal bars: % correct per method, one bar per scene set (``set``, ``method``,
    ``correct_pct``), wrong flips written at the bar ends when the rows have them."""
    require_columns(summary, ("set", "method", "correct_pct"), "benchmark summary")
    methods = list(dict.fromkeys(r["method"] for r in summary))
    sets = list(dict.fromkeys(r["set"] for r in summary))
    fig, ax = new_axes(ax, (6.5, 0.32 * len(methods) * len(sets) + 1.2))
    y = np.arange(len(methods))
    h = 0.8 / len(sets)
    for k, s in enumerate(sets):
        rows = {r["method"]: r for r in summary if r["set"] == s}
        vals = [rows[m]["correct_pct"] if m in rows else 0.0 for m in methods]
        pos = y + (k - (len(sets) - 1) / 2) * h
        ax.barh(pos, vals, h, label=f"{s} scenes")
        for p, m in zip(pos, methods):
            if m in rows and rows[m].get("wrong_flips") is not None:
                ax.text(min(rows[m]["correct_pct"], 100) + 1, p, f"{rows[m]['wrong_flips']} wrong flips",
                        va="center", fontsize=6.5)
    ax.set_yticks(y)
    ax.set_yticklabels(methods, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 125)
    ax.set_xlabel("scenes with every label right (%)")
    ax.set_ylabel("method")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(title or "relabelling benchmark")
    return fig


def _per_method(rows: list[dict], column: str, methods: Sequence[str] | None, what: str):
    """``(methods, categories, {method: {category: correct_pct}})`` of rows grouped by ``column``."""
    require_columns(rows, (column, "method", "correct_pct"), what)
    methods = list(methods or dict.fromkeys(r["method"] for r in rows))
    cats = list(dict.fromkeys(r[column] for r in rows))
    got = {m: {r[column]: r["correct_pct"] for r in rows if r["method"] == m} for m in methods}
    missing = [m for m in methods if not got[m]]
    if missing:
        raise PlotError(Errors.P001.format(what=what, method=missing[0]))
    return methods, cats, got


def _percent_axes(ax, labels: list[str], xlabel: str, title: str) -> None:
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_ylim(0, 105)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("correct (%)")
    ax.legend(fontsize=6.5, loc="lower left")
    ax.set_title(title)


def plot_by_kind(rows: list[dict], ax=None, *, methods: Sequence[str] | None = None, title: str = ""):
    """Grouped bars: % correct per relation kind (``kind``, ``method``, ``correct_pct``)."""
    methods, kinds, got = _per_method(rows, "kind", methods, "benchmark by kind")
    fig, ax = new_axes(ax, (7.0, 3.4))
    x = np.arange(len(kinds))
    w = 0.8 / len(methods)
    for k, m in enumerate(methods):
        ax.bar(x + (k - (len(methods) - 1) / 2) * w, [got[m].get(c, 0.0) for c in kinds], w, label=m)
    _percent_axes(ax, kinds, "what the mislabelled anchor is in the instruction",
                  title or "inconsistent scenes: correct by kind")
    return fig


def plot_by_distance(rows: list[dict], ax=None, *, methods: Sequence[str] | None = None, title: str = ""):
    """% correct per target–reference distance bucket (``distance_cells``, ``method``, ``correct_pct``)."""
    methods, buckets, got = _per_method(rows, "distance_cells", methods, "benchmark by distance")
    fig, ax = new_axes(ax, (5.0, 3.4))
    for m in methods:
        ax.plot(range(len(buckets)), [got[m].get(b, np.nan) for b in buckets], marker="o", label=m)
    _percent_axes(ax, [str(b) for b in buckets], "target–reference distance (grid cells of 5 cm, Chebyshev)",
                  title or "relational scenes: correct by distance")
    return fig
