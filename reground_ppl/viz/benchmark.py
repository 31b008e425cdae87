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

from ..errors import PlotError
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


def plot_by_kind(rows: list[dict], ax=None, *, methods: Sequence[str] | None = None, title: str = ""):
    """Grouped bars: % correct per relation kind (``kind``, ``method``, ``correct_pct``)."""
    require_columns(rows, ("kind", "method", "correct_pct"), "benchmark by kind")
    methods = list(methods or dict.fromkeys(r["method"] for r in rows))
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    fig, ax = new_axes(ax, (7.0, 3.4))
    x = np.arange(len(kinds))
    w = 0.8 / len(methods)
    for k, m in enumerate(methods):
        got = {r["kind"]: r["correct_pct"] for r in rows if r["method"] == m}
        if not got:
            raise PlotError(f"benchmark by kind: no rows for method {m!r}")
        ax.bar(x + (k - (len(methods) - 1) / 2) * w, [got.get(c, 0.0) for c in kinds], w, label=m)
    ax.set_xticks(x)
    ax.set_xticklabels(kinds, fontsize=7)
    ax.set_ylim(0, 105)
    ax.set_xlabel("what the mislabelled anchor is in the instruction")
    ax.set_ylabel("correct (%)")
    ax.legend(fontsize=6.5, loc="lower left")
    ax.set_title(title or "inconsistent scenes: correct by kind")
    return fig


def plot_by_distance(rows: list[dict], ax=None, *, methods: Sequence[str] | None = None, title: str = ""):
    """% correct per target–reference distance bucket (``distance_cells``, ``method``, ``correct_pct``)."""
    require_columns(rows, ("distance_cells", "method", "correct_pct"), "benchmark by distance")
    methods = list(methods or dict.fromkeys(r["method"] for r in rows))
    buckets = list(dict.fromkeys(r["distance_cells"] for r in rows))
    fig, ax = new_axes(ax, (5.0, 3.4))
    for m in methods:
        got = {r["distance_cells"]: r["correct_pct"] for r in rows if r["method"] == m}
        if not got:
            raise PlotError(f"benchmark by distance: no rows for method {m!r}")
        ax.plot(range(len(buckets)), [got.get(b, np.nan) for b in buckets], marker="o", label=m)
    ax.set_xticks(range(len(buckets)))
    ax.set_xticklabels([str(b) for b in buckets])
    ax.set_ylim(0, 105)
    ax.set_xlabel("target–reference distance (grid cells of 5 cm, Chebyshev)")
    ax.set_ylabel("correct (%)")
    ax.legend(fontsize=6.5, loc="lower left")
    ax.set_title(title or "relational scenes: correct by distance")
    return fig
