r"""Relabelling: scene + instruction → revised labels, the grounding under them, and a question
when the referent stays ambiguous (paper §4 and §6, the showcase; CONTRACT.md ``relabel``).

:func:`relabel` runs one inference method on the label model of :mod:`.model`:

* ``exact`` — :func:`~.exact.exact_posterior` (all :math:`N_c` configurations),
* ``pyro`` — the same through Pyro's enumeration (:func:`~.exact.pyro_posterior`),
* ``importance`` — :func:`~.importance.importance_posterior` with a chosen proposal,
* ``paper`` — Eq. 13 literally (:func:`~.paper.eq13`),
* ``auto`` — ``exact`` while :math:`N_c \le` ``budget``, else ``importance``.

Per anchor, ``before`` is the perception's most likely label and ``after`` its label in the joint
MAP configuration :math:`c^*` (for ``paper``: the per-anchor argmax of Eq. 13, which is all the
paper defines); ``relabelled`` is ``before != after``.

**Belief revision** (:func:`revise`, :class:`BeliefState`): the posterior is written back into the
scene's anchors, so that the next instruction starts from it. Within the top-K candidates the
perception's probabilities are replaced by the posterior, scaled to the mass the top-K had; labels
beyond the top-K keep theirs (the model said nothing about them), so each anchor's distribution
still sums to what it did. :class:`BeliefState` also tracks what the robot holds ("pick" → held,
"place" → put down at the grounded position), which is how the paper's sequence "pick up the ball
in front of the can", then "drop it in front of the mug" is run.

**Clarification** (:func:`clarification`): the *referent pattern* of a configuration is which
anchors carry the nouns the instruction names (:class:`~.posterior.ReferentPattern`). When the
posterior mass of the MAP's pattern is below ``threshold`` and two or more anchors each carry one
of those nouns with posterior probability at least ``min_share``, the model cannot tell which
anchor is meant, and a question is returned: "Do you mean the black pot or the white bowl?"
(each anchor described by its colour and current label). Otherwise ``None``. The joint MAP's own
probability is not used: it also shrinks with every unrelated uncertain anchor.

Everything after inference (the result types, :func:`decide`, :func:`clarification`,
:func:`describe`, :func:`revise`) is torch-free and lives in :mod:`.answer`, shared with the numpy
backend :mod:`.fast`; this module re-exports it. :func:`referent_shares` (torch) stays here.
"""

from __future__ import annotations

import math
import time

from typing import Any, Callable

import torch

from ..anchoring.scene import Scene
from ..errors import Errors, InferenceError
from ..language.program import Program, referent
from .answer import (CLARIFY_MIN_SHARE, CLARIFY_THRESHOLD, KEEP_PRIOR, MATERIAL, NO_REFERENT_P,  # noqa: F401
                     REFERENT_ENUM, REFERENT_SAMPLES, REPORT_MIN, AnchorRevision, Decision, GroundFn, RelabelResult,
                     _act, _contradicts, _nothing_held, _revisions, clarification, decide, describe, finish,
                     program_nouns, revise)
from .exact import DEFAULT_BUDGET, exact_posterior, pyro_posterior
from .importance import DEFAULT_SAMPLES, PROPOSALS, importance_posterior, make_proposal
from .limits import MAX_BUDGET, MAX_SAMPLES, MAX_SEED, METHODS, TARGET_ERROR, check_int
from .model import DEFAULT_CHUNK, DEFAULT_TOP_K, Candidates, LogLikelihood
from .paper import eq13
from .posterior import Posterior

__all__ = ["METHODS", "RelabelResult", "relabel", "revise", "clarification", "describe", "BeliefState",
           "CLARIFY_THRESHOLD", "Decision", "decide", "referent_shares", "NO_REFERENT_P", "KEEP_PRIOR"]

# --- the entry point --------------------------------------------------------------------------


def relabel(scene: Scene, program: Program, likelihood: Any = None, *, grounder: Any = None,
            ground_fn: GroundFn | None = None, method: str = "auto", top_k: int = DEFAULT_TOP_K,
            samples: int | None = None, seed: int = 0, budget: int = DEFAULT_BUDGET,
            proposal: str = "instruction", chunk: int = DEFAULT_CHUNK, instruction: str | None = None,
            clarify_threshold: float | None = None, target_error: float | None = None) -> RelabelResult:
    """Revise ``scene``'s labels given the instruction ``program``.

    :param likelihood: the grounding likelihood — a batched ``loglik(configs)`` or an object with
        ``log_prob`` (``GroundingLikelihood``). Default: ``GroundingLikelihood(grounder, scene,
        program, scene.held)`` with ``grounder`` (default: the shipped weights).
    :param ground_fn: ``(scene, program, labels) → ground --json dict`` for the grounding under the
        MAP labels; default: the grounder's ``ground`` when a grounder is in use, else none.
    :param method: one of :data:`METHODS`. ``top_k``, ``samples``, ``seed``, ``budget``,
        ``proposal`` (:data:`~.importance.PROPOSALS`) and ``chunk`` tune them.
    :param samples: importance samples (default 10,000), or the most to draw with a target error.
    :param target_error: importance sampling in rounds until the largest marginal's Monte Carlo
        standard error is at most this (:func:`~.importance.importance_posterior`); ``auto``
        uses :data:`~.limits.TARGET_ERROR` (0.005) when it samples.
    """
    _validate(method, top_k, samples, seed, budget, proposal)
    if likelihood is None:
        grounder = grounder if grounder is not None else _load_grounder()
        likelihood = _grounding_likelihood(grounder, scene, program)
    if ground_fn is None and grounder is not None:
        ground_fn = _ground_with(grounder)
    loglik: LogLikelihood = likelihood.log_prob if hasattr(likelihood, "log_prob") else likelihood
    nouns = program_nouns(program)
    cands = Candidates.from_scene(scene, top_k)
    auto = method == "auto"
    if auto:
        method = "exact" if cands.n_configurations <= budget else "importance"
    start = time.perf_counter()
    if method == "exact":
        post = exact_posterior(cands, loglik, budget, chunk, nouns=nouns)
    elif method == "pyro":
        post = pyro_posterior(cands, loglik, budget, chunk=chunk)
    elif method == "paper":
        post = eq13(cands, loglik, budget, chunk)
    else:
        q = make_proposal(proposal, scene, program, top_k, cands)
        post = importance_posterior(q, loglik, samples, seed, chunk, nouns=nouns,
                                    target_error=TARGET_ERROR if auto and target_error is None else target_error)
    ground = (lambda labels: ground_fn(scene, program, labels)) if ground_fn is not None else None
    return finish(scene, program, cands, post, likelihood, method, top_k, start, ground, instruction,
                  clarify_threshold, seed, shares=referent_shares)


def _validate(method, top_k, samples, seed, budget, proposal) -> None:
    if method not in METHODS:
        raise InferenceError(Errors.I024.format(choices=", ".join(METHODS), name=method))
    if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1:
        raise InferenceError(Errors.I003.format(k=top_k))
    # the limits (reasoning/limits.py), refused before any work
    if samples is not None:
        check_int("samples", samples, 1, MAX_SAMPLES)
    check_int("budget", budget, 1, MAX_BUDGET)
    check_int("seed", seed, 0, MAX_SEED)
    if proposal not in PROPOSALS:
        raise InferenceError(Errors.I011.format(choices=", ".join(PROPOSALS), name=proposal))


# --- the grounder, imported late (reasoning sits above grounding; tests may run without weights) --


def _load_grounder():
    from ..grounding.weights import load_grounder

    return load_grounder()


def _grounding_likelihood(grounder, scene: Scene, program: Program):
    from ..grounding.likelihood import GroundingLikelihood

    return GroundingLikelihood(grounder, scene, program, held=scene.held)


def _ground_function() -> Callable:
    import importlib

    for name in ("..grounding.ground", "..grounding.executor", "..grounding"):
        try:
            mod = importlib.import_module(name, __package__)
        except ImportError:
            continue
        fn = getattr(mod, "ground", None)
        if callable(fn):
            return fn
    raise ImportError("the grounder's ground() function is not available")


def _ground_with(grounder) -> GroundFn:
    ground = _ground_function()

    def fn(scene: Scene, program: Program, labels: list[str]) -> dict:
        return ground(grounder, scene, program, labels=labels, held=scene.held)

    return fn


def _named_noun_index(likelihood, noun: str) -> int:
    return likelihood.grounder.vocab.noun_names.index(noun)


def referent_shares(likelihood, post: Posterior, program: Program, seed: int = 0,
                    fixed: dict[int, int] | None = None) -> list[dict[str, float]]:
    r"""Per top-level expression ``r`` of the program (step by step), :math:`P(\text{ref}_r = a \mid g, i)`.

    .. math:: P(\text{ref}_r = a \mid g, i) = \sum_c p(c \mid g, i)\, \pi_{r,c}(a)

    with :math:`\pi_{r,c}` the Locate softmax over the occupied cells under configuration ``c``
    (:meth:`GroundingLikelihood.referent_probabilities`; a shared cell's share goes to its anchors
    carrying the expression's noun). The sum runs over the candidates of the anchors that list a
    named noun (the others held at their MAP label): all of them while there are at most
    :data:`REFERENT_ENUM`, else :data:`REFERENT_SAMPLES` draws from the posterior marginals,
    self-normalised. ``fixed`` pins anchors (index → candidate position)."""
    cands = post.candidates
    nouns = program_nouns(program)
    fixed = fixed or {}
    relevant = [j for j in range(cands.n_anchors) if j not in fixed and any(n in nouns for n in cands.labels[j])]
    base = post.map_index.clone()
    for j, k in fixed.items():
        base[j] = k
    sizes = [cands.sizes[j] for j in relevant]
    total = math.prod(sizes) if relevant else 1
    log_q = None
    if total <= REFERENT_ENUM:
        idx = base.repeat(total, 1)
        rest = torch.arange(total)
        for col, size in zip(reversed(relevant), reversed(sizes)):  # mixed radix, last fastest
            idx[:, col] = rest % size
            rest = rest // size
    else:
        gen = torch.Generator().manual_seed(seed)
        probs = post.marginals[relevant].clamp(min=1e-12)
        draws = torch.multinomial(probs, REFERENT_SAMPLES, replacement=True, generator=gen).T  # (S, R)
        idx = base.repeat(REFERENT_SAMPLES, 1)
        idx[:, relevant] = draws
        log_q = torch.log(probs).gather(1, draws.T).sum(0)
    configs = cands.to_nouns(idx)
    log_w = likelihood.log_prob(configs).double() + cands.log_prior_of(idx)
    if log_q is not None:
        log_w = log_w - log_q
    w = torch.softmax(log_w, dim=0)
    pis = likelihood.referent_probabilities(configs)
    ids = [a.id for a in likelihood.scene.anchors]
    cell = likelihood.cell_of_anchor
    out = []
    # one answer per top-level expression: the list holds nested expressions too (walk order)
    for ref, pi in zip(likelihood.refs, (pis[k] for k in likelihood.top_slots)):
        carries = (configs == _named_noun_index(likelihood, referent(ref).noun)).double()  # (B, N): a part's whole
        per_cell = torch.zeros(pi.shape, dtype=torch.float64).index_add_(1, cell, carries)
        in_cell = torch.zeros(pi.shape[1], dtype=torch.float64).index_add_(0, cell, torch.ones(len(ids), dtype=torch.float64))
        frac = torch.where(per_cell[:, cell] > 0, carries / per_cell[:, cell].clamp(min=1),
                           1.0 / in_cell[cell].expand_as(carries))
        share = (w.unsqueeze(1) * pi[:, cell] * frac).sum(0)
        out.append({ids[j]: float(share[j]) for j in torch.argsort(share, descending=True).tolist()
                    if float(share[j]) >= MATERIAL})
    return out


class BeliefState:
    """A scene that learns from a sequence of instructions (the showcase of the paper's Fig. 5).

    ``tell(instruction)`` relabels, writes the posterior back (:func:`revise`) and applies the
    grounded actions (what is held, where a placed object now is); ``history`` keeps every result.
    When the result asks a clarification, the labels are left as they were (the question is
    asked instead of committing to one reading).

    :param likelihood_factory: ``(scene, program) → likelihood``; default the grounder's
        ``GroundingLikelihood``. ``options`` go to :func:`relabel`."""

    def __init__(self, scene: Scene, grounder: Any = None, likelihood_factory: Callable | None = None,
                 ground_fn: GroundFn | None = None, act: bool = True, **options) -> None:
        self.scene = scene
        self.grounder = grounder
        self.likelihood_factory = likelihood_factory
        self.ground_fn = ground_fn
        self.act = act
        self.options = options
        self.history: list[RelabelResult] = []

    def tell(self, instruction: str | Program) -> RelabelResult:
        """Relabel with ``instruction`` (text or a parsed program), write the posterior back into
        :attr:`scene` and apply the grounded actions, unless the result asks a question; the result is also
        appended to :attr:`history`."""
        if isinstance(instruction, str):
            from ..language import parse_instruction

            program, text = parse_instruction(instruction), instruction
        else:
            program, text = instruction, instruction.layout()
        if self.likelihood_factory is not None:
            likelihood = self.likelihood_factory(self.scene, program)
        else:
            if self.grounder is None:
                self.grounder = _load_grounder()
            likelihood = _grounding_likelihood(self.grounder, self.scene, program)
        result = relabel(self.scene, program, likelihood, grounder=self.grounder, ground_fn=self.ground_fn,
                         instruction=text, **self.options)
        # an ambiguous referent is a question for the person, not evidence to revise on
        scene = revise(self.scene, result) if result.clarification is None else self.scene
        self.scene = _act(scene, result) if self.act else scene
        self.history.append(result)
        return result

