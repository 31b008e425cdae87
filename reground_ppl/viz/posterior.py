r"""Pictures of a revision: prior against posterior per anchor and label, methods side by side, and
a prior sweep.

The prior is the perception's distribution renormalised over each anchor's top-:math:`K` labels;
the posterior is :math:`p(l_a \mid g, i)` (paper Eq. 1–4 with that prior; Eq. 13 for the paper's
method, normalised per anchor).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import Errors, PlotError
from .common import new_axes, require_columns

__all__ = ["plot_prior_posterior", "plot_methods", "plot_prior_sweep", "plot_what_if"]


def _bars(ax, groups: list[str], series: Mapping[str, Sequence[float]], ylabel: str) -> None:
    x = np.arange(len(groups))
    width = 0.8 / max(len(series), 1)
    for k, (name, values) in enumerate(series.items()):
        ax.bar(x + (k - (len(series) - 1) / 2) * width, values, width, label=name)
    ax.set_xticks(x)
    ax.set_xticklabels(groups, fontsize=7, rotation=0)
    ncol = min(len(series), 3)
    ax.set_ylim(0, 1.2 + 0.12 * ((len(series) + ncol - 1) // ncol))  # headroom for the legend above the bars
    ax.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, loc="upper center", ncol=ncol)


@dataclass(frozen=True)
class _Revision:
    id: str
    prior: dict
    posterior: dict
    relabelled: bool


def plot_prior_posterior(result, ax=None, *, title: str | None = None, anchors: Sequence[str] | None = None):
    """Grouped bars: for every anchor (or ``anchors``) and candidate label, prior and posterior
    probability. ``result``: a :class:`~reground_ppl.reasoning.relabel.RelabelResult` or its JSON. Relabelled anchors are starred in the tick labels."""
    if isinstance(result, dict):  # a relabel --json document (CONTRACT.md), e.g. a loop step's "relabel"
        revisions = [_Revision(a["id"], a["prior"], a["posterior"], bool(a["relabelled"])) for a in result["anchors"]
                     if anchors is None or a["id"] in anchors]
        instruction, method = result.get("instruction", ""), result.get("method", "")
    else:
        revisions = [a for a in result.anchors if anchors is None or a.id in anchors]
        instruction, method = result.instruction, result.method
    if not revisions:
        raise PlotError(Errors.P010.format(what="prior/posterior bars", items="anchors to draw"))
    groups, prior, post = [], [], []
    for a in revisions:
        for label in a.posterior:
            groups.append(f"{a.id}{'*' if a.relabelled else ''}\n{label}")
            prior.append(a.prior.get(label, 0.0))
            post.append(a.posterior[label])
    fig, ax = new_axes(ax, (max(5.0, 0.55 * len(groups)), 3.2))
    _bars(ax, groups, {"prior p(l)": prior, "posterior p(l | g, i)": post}, "probability")
    ax.set_xlabel("anchor and candidate label (* relabelled)")
    ax.set_title(title or f"prior vs posterior: “{instruction}” ({method})")
    return fig


def plot_methods(marginals: Mapping[str, Mapping[str, float]], ax=None, *, title: str = "",
                 ylabel: str = "p(label | g, i)"):
    """One anchor's label probabilities by each method: ``{method: {label: p}}``, grouped by label."""
    if not marginals:
        raise PlotError(Errors.P010.format(what="method comparison", items="methods"))
    labels = list(dict.fromkeys(lb for m in marginals.values() for lb in m))
    fig, ax = new_axes(ax, (5.0, 3.0))
    _bars(ax, labels, {m: [v.get(lb, 0.0) for lb in labels] for m, v in marginals.items()}, ylabel)
    ax.set_xlabel("candidate label")
    ax.set_title(title or "the same query by each method")
    return fig


def plot_prior_sweep(sweeps: Mapping[str, list[dict[str, Any]]], ax=None, *, label: str = "", title: str = ""):
    """Posterior against prior of one label, one line per instruction (rows of
    :func:`~.queries.prior_sweep`), with the diagonal (an instruction that says nothing)."""
    if not sweeps:
        raise PlotError(Errors.P010.format(what="prior sweep", items="instructions"))
    fig, ax = new_axes(ax, (5.0, 3.6))
    for name, rows in sweeps.items():
        require_columns(rows, ("prior", "posterior"), f"sweep {name!r}")
        ax.plot([r["prior"] for r in rows], [r["posterior"] for r in rows], marker="o", ms=3, label=f"“{name}”")
    ax.plot([0, 1], [0, 1], color="0.6", ls="--", lw=1, label="posterior = prior (no evidence)")
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(f"prior p({label}) from perception")
    ax.set_ylabel(f"posterior p({label} | g, i)")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(title or f"how much perception it takes to overrule the instruction: p({label})")
    return fig


def plot_what_if(before: Mapping[str, Mapping[str, float]], after: Mapping[str, Mapping[str, float]], ax=None, *,
                 title: str = "", condition: str = ""):
    """Every anchor's most changed label before and after a what-if condition (``{id: {label: p}}``)."""
    ids = [i for i in before if i in after]
    if not ids:
        raise PlotError(Errors.P010.format(what="what-if", items="common anchors"))
    groups, b, a = [], [], []
    for i in ids:
        lab = max(before[i], key=lambda n: abs(after[i].get(n, 0.0) - before[i][n]))
        groups.append(f"{i}\n{lab}")
        b.append(before[i][lab])
        a.append(after[i].get(lab, 0.0))
    fig, ax = new_axes(ax, (max(5.0, 0.8 * len(ids)), 3.2))
    _bars(ax, groups, {"posterior": b, f"posterior given {condition}" if condition else "conditioned": a},
          "probability")
    ax.set_xlabel("anchor and its most-moved label")
    ax.set_title(title or f"what if {condition}?")
    return fig
