r"""Exact inference in the label model: every configuration, two ways.

:func:`exact_posterior` — the fast path. The :math:`N_c = \prod_j K_j` configurations are numbered
in mixed radix and streamed through the batched likelihood in chunks of ``chunk``; each chunk's
log joint :math:`\log p(g \mid c, i) + \sum_j \log p(l_j)` goes into a streaming log-sum-exp
(:class:`~.posterior.WeightedSum`), which yields

.. math::

    \log p(g \mid i) = \operatorname{logsumexp}_c \bigl[\log p(g \mid c, i) + \log p(c)\bigr], \qquad
    p(l_a = l \mid g, i) = \frac{\sum_{c : c_a = l} p(g \mid c, i)\,p(c)}{p(g \mid i)},

and the joint MAP. Memory is one chunk (``chunk × N`` indices plus whatever the likelihood needs
for ``chunk`` configurations) plus ``O(N K)`` — bounded whatever :math:`N`. Time is linear in
:math:`N_c`, so it refuses beyond ``budget`` configurations (use importance sampling there);
``budget`` itself is capped at :data:`~.limits.MAX_BUDGET` (2²⁴, ≈ 33 s on 2 shared cores), both
refused before any work. Long runs show a progress bar on a terminal (tqdm, stderr); Ctrl-C
stops between chunks and nothing has been written.

:func:`pyro_posterior` — the same numbers through Pyro: the model of :mod:`.model` with every site
enumerated in parallel; ``TraceEnum_ELBO(max_plate_nesting=0).compute_marginals`` gives the
marginals, ``TraceEnum_ELBO.loss`` with an empty guide gives :math:`-\log p(g \mid i)` (with every
latent enumerated in the model the ELBO is exact), and ``infer_discrete(temperature=0)`` gives the
joint MAP (max-product). The factor couples all sites, so Pyro materialises the whole
:math:`K_1 × … × K_N` factor tensor; its einsum backend also allows at most 26 enumerated
dimensions. Both limits are refused up front with :class:`~reground_ppl.errors.InferenceError`.
"""

from __future__ import annotations

import hashlib
import math
import warnings

import pyro
import torch
from pyro.infer import TraceEnum_ELBO, infer_discrete

from ..errors import Errors, InferenceError
from .limits import DEFAULT_BUDGET, MAX_BUDGET, check_int, progress_bar, threads
from .model import DEFAULT_CHUNK, Candidates, LogLikelihood, chunked, label_model, site_name
from .posterior import Posterior, ReferentPattern, WeightedSum

__all__ = ["exact_posterior", "pyro_posterior", "DEFAULT_BUDGET", "MAX_BUDGET", "PYRO_MAX_SITES", "check_budget"]

PYRO_MAX_SITES = 26  # Pyro's einsum backend fails on more enumerated dimensions


def check_budget(cands: Candidates, budget: int) -> int:
    """The number of configurations, after checking ``budget`` (≤ :data:`MAX_BUDGET`) and that they fit it."""
    check_int("budget", budget, 1, MAX_BUDGET)
    n = cands.n_configurations
    if n > budget:
        raise InferenceError(Errors.I022.format(n=n, budget=budget, anchors=cands.n_anchors, k=cands.k_max))
    return n


def exact_posterior(cands: Candidates, loglik: LogLikelihood, budget: int = DEFAULT_BUDGET,
                    chunk: int = DEFAULT_CHUNK, nouns: set[str] | None = None, progress: bool | None = None,
                    n_threads: int | None = None) -> Posterior:
    """Exact marginals, joint MAP and log evidence by streaming all configurations.

    :param cands: the anchors' candidate labels and priors.
    :param loglik: batched ``(B, N)`` noun indices → ``(B,)`` log p(g | c, i).
    :param budget: refuse (``InferenceError``) when :math:`N_c` exceeds it.
    :param chunk: configurations per likelihood call.
    :param nouns: the instruction's nouns; if given, the posterior mass of the MAP's referent
        pattern (:class:`~.posterior.ReferentPattern`) is computed too.
    :param progress: a progress bar on stderr (default: on a terminal, from 2²⁰ configurations).
    :param n_threads: torch threads for the run (default :func:`~.limits.threads`' rule: 1).
    """
    total = check_budget(cands, budget)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InferenceError(Errors.I013.format(value=chunk))
    ll = chunked(loglik, chunk)
    acc = WeightedSum(cands, ReferentPattern(cands, nouns) if nouns else None)
    bar = progress_bar(total, progress, "configurations")
    try:
        with threads(n_threads):
            for start in range(0, total, chunk):
                idx = cands.decode(torch.arange(start, min(total, start + chunk), dtype=torch.long))
                log_joint = ll(cands.to_nouns(idx)) + cands.log_prior_of(idx)
                acc.add(idx, log_joint)
                if bar is not None:
                    bar.update(idx.shape[0])
    finally:
        if bar is not None:
            bar.close()
    log_z = acc.log_total
    if log_z == -math.inf:
        raise InferenceError(Errors.I021.format())
    return Posterior(cands, acc.marginals(), acc.best_index, acc.best_score, log_z, "exact", configurations=total,
                     referent_probability=acc.pattern_probability(acc.best_index))


class _Memo:
    """Pyro runs the model once per query (marginals, evidence, MAP): evaluate the likelihood once
    per distinct chunk of configurations (keyed by a digest of the indices) and reuse it."""

    def __init__(self, loglik: LogLikelihood) -> None:
        self.loglik = loglik
        self.cache: dict[tuple, torch.Tensor] = {}
        self.calls = 0

    def __call__(self, configs: torch.Tensor) -> torch.Tensor:
        c = configs.contiguous()
        key = (tuple(c.shape), hashlib.blake2b(c.numpy().tobytes(), digest_size=16).digest())
        if key not in self.cache:
            self.calls += 1
            self.cache[key] = torch.as_tensor(self.loglik(configs))
        return self.cache[key]


def pyro_posterior(cands: Candidates, loglik: LogLikelihood, budget: int = DEFAULT_BUDGET,
                   map_and_evidence: bool = True, chunk: int = DEFAULT_CHUNK) -> Posterior:
    """Exact inference through Pyro's parallel enumeration.

    :param map_and_evidence: also compute the joint MAP (``infer_discrete``, temperature 0) and the
        log evidence (``TraceEnum_ELBO.loss``); otherwise those fields are NaN / the prior mode.
    :param chunk: configurations per likelihood call inside the model.
    """
    enumerated = sum(1 for k in cands.sizes if k > 1)
    if enumerated > PYRO_MAX_SITES:
        raise InferenceError(Errors.I023.format(enumerated=enumerated, limit=PYRO_MAX_SITES))
    total = check_budget(cands, budget)
    memo = _Memo(loglik)
    model = label_model(cands, memo, parallel=True, chunk=chunk)
    guide = lambda: None  # noqa: E731 — every latent site is enumerated in the model
    elbo = TraceEnum_ELBO(max_plate_nesting=0)
    with torch.no_grad(), warnings.catch_warnings(), threads(None):
        # every anchor with one candidate: nothing to enumerate, which Pyro warns about
        warnings.filterwarnings("ignore", message=".*no sample sites configured for enumeration")
        marg = elbo.compute_marginals(model, guide)
        marginals = torch.zeros(cands.n_anchors, cands.k_max, dtype=torch.float64)
        for j, anchor_id in enumerate(cands.ids):
            if cands.sizes[j] == 1:
                marginals[j, 0] = 1.0
            else:
                marginals[j, : cands.sizes[j]] = marg[site_name(anchor_id)].probs.to(torch.float64)
        if map_and_evidence:
            log_z = -float(elbo.loss(model, guide))
            trace = pyro.poutine.trace(infer_discrete(model, first_available_dim=-1, temperature=0)).get_trace()
            map_index = torch.tensor([int(trace.nodes[site_name(a)]["value"]) for a in cands.ids], dtype=torch.long)
            log_joint = float(memo.loglik(cands.to_nouns(map_index.unsqueeze(0)))[0]) + float(
                cands.log_prior_of(map_index.unsqueeze(0))[0])
        else:
            log_z, map_index, log_joint = math.nan, torch.zeros(cands.n_anchors, dtype=torch.long), math.nan
    if map_and_evidence and log_z == -math.inf:
        raise InferenceError(Errors.I021.format())
    return Posterior(cands, marginals, map_index, log_joint, log_z, "pyro", configurations=total,
                     extra={"likelihood_calls": memo.calls})
