r"""The paper's Eq. 13, evaluated literally, for comparison with the proper posterior.

.. math::

    \text{Eq. 13:}\quad
    p(l \mid g, i) = \frac{\sum_c \bigl(\prod_{j \in c} p(l_j)\bigr)\, p(g \mid c, i)}
                          {N_c \sum_c p(g \mid c, i)} .

Read literally the right-hand side does not mention :math:`l` at all: it is the same number for
every label of every anchor. The only reading under which it is a function of :math:`l` is the one
the paper's own derivation of Eq. 3 gives — :math:`p(l \mid c)` is 1 when configuration :math:`c`
assigns :math:`l` to the anchor and 0 otherwise — so the sum in the numerator runs over the
configurations :math:`c` with :math:`c_a = l`. That is what :func:`eq13` computes, with the
perception's *raw* probabilities :math:`p(l_j)` (as listed in the scene) and
:math:`N_c = \prod_j K_j`:

.. math::

    E_a(l) = \frac{\sum_{c : c_a = l} \prod_j p(l_j)\, p(g \mid c, i)}{N_c \sum_c p(g \mid c, i)} .

How it relates to the proper posterior (:mod:`.model`): the denominator does not depend on
:math:`l`, so **normalising** :math:`E_a` over the anchor's labels gives exactly the Bayes marginal
:math:`p(l_a = l \mid g, i)` — the uniform prior of Eq. 6–7 cancels against the product of Eq. 5.
Unnormalised, :math:`\sum_l E_a(l) = \mathbb{E}_{\text{unif}}[\prod_j p(l_j) \mid g] \ll 1` (it
shrinks like :math:`\prod_j \max_l p(l_j) / N_c`), so :math:`E_a(l)` cannot be read as a
probability: a threshold on it or a comparison across anchors is meaningless. The decision the
paper takes from it is the per-anchor argmax, which equals the argmax of the Bayes *marginal* —
not the joint MAP configuration that :mod:`~reground_ppl.reasoning.relabel` uses. :func:`eq13` reports the raw values,
their per-anchor normalisation and those per-anchor argmaxes.
"""

from __future__ import annotations

import math

import torch

from ..errors import Errors, InferenceError
from .exact import DEFAULT_BUDGET, check_budget
from .model import DEFAULT_CHUNK, Candidates, LogLikelihood, chunked
from .posterior import Posterior, WeightedSum

__all__ = ["eq13", "uniform_prior_posterior"]


def eq13(cands: Candidates, loglik: LogLikelihood, budget: int = DEFAULT_BUDGET,
         chunk: int = DEFAULT_CHUNK) -> Posterior:
    """Eq. 13 per (anchor, label), by streaming all configurations once.

    Returns a :class:`~.posterior.Posterior` with ``method="paper"``: ``marginals`` are the
    per-anchor normalised values, ``map_index`` the per-anchor argmax, ``extra["eq13"]`` the raw
    ``(N, K_max)`` values, ``log_evidence`` the Bayes :math:`\\log p(g \\mid i)` (same pass)."""
    total = check_budget(cands, budget)
    ll = chunked(loglik, chunk)
    uniform = WeightedSum(cands)  # Σ_c p(g | c, i)
    weighted = WeightedSum(cands)  # Σ_{c: c_a = l} Π_j p_raw(l_j) p(g | c, i)
    bayes = WeightedSum(cands)  # for the evidence and the joint MAP
    for start in range(0, total, chunk):
        idx = cands.decode(torch.arange(start, min(total, start + chunk), dtype=torch.long))
        g = ll(cands.to_nouns(idx))
        uniform.add(idx, g)
        raw = cands.log_listed.reshape(-1)[cands.flat(idx)].sum(1)
        weighted.add(idx, g + raw)
        bayes.add(idx, g + cands.log_prior_of(idx))
    if uniform.log_total == -math.inf:
        raise InferenceError(Errors.I021.format())
    log_e = weighted.log_per() - math.log(total) - uniform.log_total
    raw = torch.exp(log_e)
    norm = raw / raw.sum(1, keepdim=True).clamp_min(1e-300)
    norm = torch.nan_to_num(norm, nan=0.0)
    best = torch.argmax(torch.where(torch.isfinite(log_e), log_e, -math.inf), dim=1)
    return Posterior(cands, norm, best, math.nan, bayes.log_total, "paper", configurations=total,
                     extra={"eq13": raw, "bayes_map": bayes.best_index})


def uniform_prior_posterior(cands: Candidates, loglik: LogLikelihood, budget: int = DEFAULT_BUDGET,
                            chunk: int = DEFAULT_CHUNK) -> Posterior:
    r"""Eq. 7 with the indicator :math:`p(l \mid c)`: :math:`p(l_a = l \mid g, i) = \sum_{c: c_a = l}
    p(g \mid c, i) / \sum_c p(g \mid c, i)` — the grounding alone, the perception ignored (the
    paper's uniform prior over configurations). A baseline of the relabelling benchmark."""
    total = check_budget(cands, budget)
    ll = chunked(loglik, chunk)
    acc = WeightedSum(cands)
    support = cands.log_prior > -math.inf
    for start in range(0, total, chunk):
        idx = cands.decode(torch.arange(start, min(total, start + chunk), dtype=torch.long))
        acc.add(idx, ll(cands.to_nouns(idx)))
    if acc.log_total == -math.inf:
        raise InferenceError(Errors.I021.format())
    marg = acc.marginals() * support
    return Posterior(cands, marg, acc.best_index, acc.best_score, acc.log_total - math.log(total), "uniform",
                     configurations=total)
