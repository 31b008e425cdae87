r"""Exact against approximate inference: error against samples, time against anchors, diagnostics.

Self-normalised importance sampling's marginals converge at the Monte Carlo rate: the error of
an estimate from :math:`S` samples shrinks like :math:`S^{-1/2}`, so on log–log axes the error
curves run parallel to a line of slope :math:`-1/2` (:func:`plot_error_vs_samples` draws that
reference through the data's geometric mean). Exact enumeration costs :math:`\prod_j K_j = K^N`
likelihood evaluations — exponential in :math:`N` — while importance sampling costs
:math:`S` whatever :math:`N`. The diagnostics are the effective sample size
:math:`\mathrm{ESS} = (\sum w)^2 / \sum w^2` and the Pareto :math:`\hat k` of the weights' tail
(:math:`\hat k > 0.7`: unreliable).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..errors import Errors, PlotError
from .common import new_axes, require_columns

__all__ = ["plot_error_vs_samples", "plot_time_vs_anchors", "plot_diagnostics", "reference_rate",
           "KHAT_WARN"]

KHAT_WARN = 0.7


def _groups(rows, by: str) -> dict[Any, list[dict]]:
    out: dict[Any, list[dict]] = {}
    for r in rows:
        out.setdefault(r[by], []).append(r)
    return out


def _mean_by(rows, x: str, y: str) -> tuple[list[float], list[float]]:
    g = _groups(rows, x)
    xs = sorted(g)
    return xs, [float(np.mean([r[y] for r in g[v]])) for v in xs]


def reference_rate(samples: Sequence[float], errors: Sequence[float]) -> float:
    """The constant :math:`c` of the :math:`c / \\sqrt{S}` line through the points' geometric mean."""
    pts = [(s, e) for s, e in zip(samples, errors) if s > 0 and e > 0 and math.isfinite(e)]
    if not pts:
        raise PlotError(Errors.P012.format())
    return math.exp(float(np.mean([math.log(e) + 0.5 * math.log(s) for s, e in pts])))


def plot_error_vs_samples(rows: list[dict], ax=None, *, by: str = "proposal", title: str = ""):
    """Log–log: mean largest absolute marginal error against samples, one line per ``by`` value, plus the
    :math:`1/\\sqrt{S}` reference. ``rows`` need ``samples``, ``max_abs_error`` and ``by``."""
    require_columns(rows, ("samples", "max_abs_error", by), "error vs samples")
    fig, ax = new_axes(ax, (5.0, 3.8))
    all_s, all_e = [], []
    for name, sel in _groups(rows, by).items():
        sel = [r for r in sel if r["max_abs_error"] is not None and math.isfinite(r["max_abs_error"])]
        if not sel:
            continue
        xs, ys = _mean_by(sel, "samples", "max_abs_error")
        ax.plot(xs, ys, marker="o", ms=4, label=str(name))
        all_s += xs
        all_e += ys
    c = reference_rate(all_s, all_e)
    grid = np.geomspace(min(all_s), max(all_s), 20)
    ax.plot(grid, c / np.sqrt(grid), color="0.4", ls="--", lw=1, label="reference c/√S")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("importance samples S")
    ax.set_ylabel("max |marginal error| vs exact")
    ax.legend(fontsize=7)
    ax.set_title(title or "importance sampling converges at the Monte Carlo rate")
    return fig


def plot_time_vs_anchors(rows: list[dict], ax=None, *, by: str = "method", title: str = ""):
    """Semi-log: seconds against the number of anchors ``n``, one line per ``by`` value."""
    require_columns(rows, ("n", "seconds", by), "time vs anchors")
    fig, ax = new_axes(ax, (5.0, 3.8))
    for name, sel in _groups(rows, by).items():
        sel = [r for r in sel if r["seconds"] is not None]
        if sel:
            xs, ys = _mean_by(sel, "n", "seconds")
            ax.plot(xs, ys, marker="o", ms=4, label=str(name))
    ax.set_yscale("log")
    ax.set_xlabel("anchors N (K = 2 candidates each)")
    ax.set_ylabel("time (s)")
    ax.legend(fontsize=7)
    ax.set_title(title or "exact enumeration grows as K^N, importance sampling does not")
    return fig


def plot_diagnostics(rows: list[dict], *, by: str = "proposal", title: str = ""):
    """Two panels against samples: ESS (with ESS = S) and Pareto k̂ (with the 0.7 warning line)."""
    import matplotlib.pyplot as plt

    require_columns(rows, ("samples", "ess", by), "diagnostics")
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.5, 3.4))
    for name, sel in _groups(rows, by).items():
        xs, ys = _mean_by(sel, "samples", "ess")
        a.plot(xs, ys, marker="o", ms=4, label=str(name))
        ks = [r for r in sel if r.get("pareto_k") is not None and math.isfinite(r["pareto_k"])]
        if ks:
            kx, ky = _mean_by(ks, "samples", "pareto_k")
            b.plot(kx, ky, marker="o", ms=4, label=str(name))
    s = sorted({r["samples"] for r in rows})
    a.plot(s, s, color="0.5", ls="--", lw=1, label="ESS = S (perfect proposal)")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("importance samples S")
    a.set_ylabel("effective sample size")
    a.set_title("ESS")
    a.legend(fontsize=7)
    b.axhline(KHAT_WARN, color="tab:red", ls="--", lw=1, label=f"k̂ = {KHAT_WARN}: unreliable above")
    b.set_xscale("log")
    b.set_xlabel("importance samples S")
    b.set_ylabel("Pareto k̂ of the weights")
    b.set_title("Pareto k̂")
    b.legend(fontsize=7)
    fig.suptitle(title or "importance diagnostics", fontsize=10)
    fig.tight_layout()
    return fig
