r"""The naive reference: one plain likelihood call per configuration, in a Python loop.

This is the paper's way of evaluating Eq. 13 — ``itertools.product`` over each anchor's candidates,
one full grid pass per configuration (``GroundingLikelihood.log_prob_plain``) — and the yardstick
that :func:`~.exact.exact_posterior`, :func:`~.exact.pyro_posterior` and :mod:`.paper` are tested
against. Plain Python floats and :func:`math.fsum`, nothing shared with the fast paths.
"""

from __future__ import annotations

import itertools
import math

import torch

from ..errors import Errors, InferenceError
from .model import Candidates, LogLikelihood
from .posterior import Posterior

__all__ = ["brute_posterior", "brute_eq13", "brute_log_joints"]


def brute_log_joints(cands: Candidates, plain: LogLikelihood) -> tuple[list[tuple[int, ...]], list[float], list[float]]:
    """Every configuration (candidate positions), its log likelihood and its log prior."""
    configs, lls, lps = [], [], []
    for combo in itertools.product(*(range(k) for k in cands.sizes)):
        nouns = torch.tensor([[int(cands.nouns[j, k]) for j, k in enumerate(combo)]], dtype=torch.long)
        lls.append(float(plain(nouns)[0]))
        lps.append(math.fsum(float(cands.log_prior[j, k]) for j, k in enumerate(combo)))
        configs.append(combo)
    return configs, lls, lps


def _normalise(values: list[float]) -> tuple[list[float], float]:
    top = max(values)
    if top == -math.inf:
        raise InferenceError(Errors.I021.format())
    w = [math.exp(v - top) for v in values]
    z = math.fsum(w)
    return [x / z for x in w], top + math.log(z)


def brute_posterior(cands: Candidates, plain: LogLikelihood) -> Posterior:
    """Marginals, joint MAP (first maximum in ``itertools.product`` order) and log evidence."""
    configs, lls, lps = brute_log_joints(cands, plain)
    joint = [a + b for a, b in zip(lls, lps)]
    post, log_z = _normalise(joint)
    marg = torch.zeros(cands.n_anchors, cands.k_max, dtype=torch.float64)
    for j in range(cands.n_anchors):
        for k in range(cands.sizes[j]):
            marg[j, k] = math.fsum(p for c, p in zip(configs, post) if c[j] == k)
    best = max(range(len(joint)), key=lambda n: (joint[n], -n))
    return Posterior(cands, marg, torch.tensor(configs[best], dtype=torch.long), joint[best], log_z, "brute",
                     configurations=len(configs))


def brute_eq13(cands: Candidates, plain: LogLikelihood) -> torch.Tensor:
    r"""Paper Eq. 13 per (anchor, label), literally (see :mod:`.paper`):
    :math:`\sum_{c : c_a = l} \prod_j p(l_j)\,p(g \mid c, i) \,/\, (N_c \sum_c p(g \mid c, i))`,
    with the perception's raw probabilities :math:`p(l_j)`."""
    configs, lls, _ = brute_log_joints(cands, plain)
    n_c = len(configs)
    z = math.fsum(math.exp(v) for v in lls)
    out = torch.zeros(cands.n_anchors, cands.k_max, dtype=torch.float64)
    for j in range(cands.n_anchors):
        for k in range(cands.sizes[j]):
            num = math.fsum(
                math.exp(math.fsum(float(cands.log_listed[i, ki]) for i, ki in enumerate(c)) + ll)
                for c, ll in zip(configs, lls) if c[j] == k
            )
            out[j, k] = num / (n_c * z)
    return out
