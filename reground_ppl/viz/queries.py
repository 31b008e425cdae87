r"""Posterior queries a notebook asks, as functions: a what-if by Pyro conditioning, a sweep of one
anchor's prior, an error-vs-samples sweep of importance sampling.

**What-if** (:func:`what_if`): condition the label model of :mod:`reground_ppl.reasoning.model`
on some anchors' labels, :math:`p(c_{-A} \mid g, i, c_A = l_A) \propto p(g \mid c, i)\,\prod_j
p(l_j)` with the conditioned sites fixed, through ``pyro.condition`` and Pyro's exact enumeration
(``TraceEnum_ELBO.compute_marginals``). It equals exact enumeration over the configurations
that agree with the condition (tested).

**Prior sweep** (:func:`prior_sweep`): one anchor's prior :math:`p(l_a = l)` set to each value
(the anchor's other candidates keep their ratios and share the rest) and the exact posterior
:math:`p(l_a = l \mid g, i)` (paper Eq. 1–4 with the perception prior) recorded — how much
perception it takes to overrule the instruction.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Iterable, Mapping, Sequence

import torch

from ..anchoring.scene import Scene
from ..errors import Errors, InferenceError
from ..language.program import Program
from ..reasoning.exact import exact_posterior
from ..reasoning.importance import importance_posterior, make_proposal
from ..reasoning.model import Candidates, label_model, site_name
from ..reasoning.relabel import relabel

__all__ = ["what_if", "with_prior", "prior_sweep", "error_sweep"]


def _loglik(grounder, scene: Scene, program: Program):
    from ..grounding.likelihood import GroundingLikelihood

    return GroundingLikelihood(grounder, scene, program, held=scene.held).log_prob


def what_if(scene: Scene, program: Program, given: Mapping[str, str], *, grounder=None, likelihood=None,
            top_k: int = 2) -> dict[str, dict[str, float]]:
    """Marginals of every anchor given ``given`` = ``{anchor id: label}`` (each label one of that
    anchor's top-``top_k`` candidates), by ``pyro.condition`` on the label model and exact
    enumeration in Pyro. The conditioned anchors come back as probability 1 on their label.

    :param likelihood: a batched ``loglik(configs)``; default the grounder's likelihood."""
    import pyro
    from pyro.infer import TraceEnum_ELBO

    cands = Candidates.from_scene(scene, top_k)
    data = {}
    for anchor_id, label in given.items():
        j = scene.index(anchor_id)
        if label not in cands.labels[j]:
            raise InferenceError(Errors.I018.format(label=label, id=anchor_id, k=top_k, labels=list(cands.labels[j])))
        data[site_name(anchor_id)] = torch.tensor(cands.labels[j].index(label))
    if likelihood is None:
        from ..grounding.weights import load_grounder

        likelihood = _loglik(grounder if grounder is not None else load_grounder(), scene, program)
    model = pyro.condition(label_model(cands, likelihood), data=data)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no sample sites configured for enumeration")
        marg = TraceEnum_ELBO(max_plate_nesting=0).compute_marginals(model, lambda: None)
    out = {}
    for j, a in enumerate(scene.anchors):
        if a.id in given:
            out[a.id] = {name: float(name == given[a.id]) for name in cands.labels[j]}
        elif cands.sizes[j] == 1:
            out[a.id] = {cands.labels[j][0]: 1.0}
        else:
            probs = marg[site_name(a.id)].probs.to(torch.float64)
            out[a.id] = {name: float(probs[k]) for k, name in enumerate(cands.labels[j])}
    return out


def with_prior(scene: Scene, anchor_id: str, label: str, p: float) -> Scene:
    """``scene`` with ``anchor_id``'s probability of ``label`` set to ``p``; its other listed labels
    keep their ratios and share ``1 − p`` (the anchor must list ``label`` and one other)."""
    if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
        raise InferenceError(Errors.I019.format(p=p))
    a = scene.anchor(anchor_id)
    others = {n: v for n, v in a.labels.items() if n != label}
    if label not in a.labels or not others:
        raise InferenceError(Errors.I020.format(id=anchor_id, label=label, labels=list(a.labels)))
    rest = sum(others.values())
    new = {label: float(p)}
    new.update({n: (1.0 - p) * (v / rest if rest > 0 else 1.0 / len(others)) for n, v in others.items()})
    return scene.with_labels({anchor_id: new})


def prior_sweep(scene: Scene, program: Program, anchor_id: str, label: str, values: Iterable[float], *,
                grounder=None) -> list[dict[str, Any]]:
    """Rows ``{prior, posterior, relabelled}``: the exact posterior of ``label`` for ``anchor_id``
    (and whether the joint MAP gives it that label) at each prior value."""
    rows = []
    for p in values:
        r = relabel(with_prior(scene, anchor_id, label, p), program, grounder=grounder, method="exact")
        j = scene.index(anchor_id)
        rows.append({"prior": float(p), "posterior": r.posterior.label_probability(j, label),
                     "map_label": r.anchors[j].after})
    return rows


def error_sweep(scene: Scene, program: Program, samples: Sequence[int], *, grounder=None,
                proposals: Sequence[str] = ("prior", "instruction"), seeds: Sequence[int] = (0, 1, 2),
                top_k: int = 2) -> list[dict[str, Any]]:
    """Largest absolute marginal error of importance sampling against exact enumeration, per proposal, sample
    size and seed; also ESS and Pareto k̂ of each run. Rows: proposal, samples, seed,
    max_abs_error, ess, pareto_k, warning."""
    if grounder is None:
        from ..grounding.weights import load_grounder

        grounder = load_grounder()
    loglik = _loglik(grounder, scene, program)
    cands = Candidates.from_scene(scene, top_k)
    ref = exact_posterior(cands, loglik)
    rows = []
    for name in proposals:
        q = make_proposal(name, scene, program, top_k, cands)
        for s in samples:
            for seed in seeds:
                post = importance_posterior(q, loglik, int(s), seed=int(seed))
                err = float((post.marginals - ref.marginals).abs().max()) if post.candidates.labels == cands.labels \
                    else math.nan
                rows.append({"proposal": name, "samples": int(s), "seed": int(seed), "max_abs_error": err,
                             "ess": post.ess, "pareto_k": post.pareto_k, "warning": post.warning})
    return rows
