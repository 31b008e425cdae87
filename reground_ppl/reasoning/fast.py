r"""Exact relabelling in numpy, for small scenes: the command line's answer without torch or Pyro.

Importing torch costs ≈ 4 s on the project's 2-core machine and Pyro ≈ 1 s more, while the
showcase's whole inference takes milliseconds. For a scene of at most :data:`FAST_MAX`
configurations this module computes the *same* posterior as :func:`~.exact.exact_posterior` — the
label model of :mod:`.model`,

.. math::
    p(c \mid g, i) = \frac{p(g \mid c, i) \prod_j p(l_j)}{\sum_{c'} p(g \mid c', i) \prod_j p(l'_j)},

every configuration enumerated in the same mixed-radix order (the last anchor fastest; the first
of equal maxima is the MAP) — with the grounder's own tensors (:mod:`..grounding.arrays`) through
the numpy likelihood (:class:`~..grounding.array_likelihood.ArrayLikelihood`), and then answers
through the very same code as the torch path (:func:`~.answer.finish`: the decision rules,
the question, the grounding document). :func:`referent_shares` is the numpy form of
:func:`~.relabel.referent_shares` (its enumerated branch: the named anchors' candidates of a small
scene never exceed :data:`~.answer.REFERENT_ENUM`).

:func:`fast_applicable` says when the path is taken: ``method="auto"`` (or ``"fast"`` asked for
explicitly through :func:`relabel_fast`), at most :data:`FAST_MAX` configurations within
``budget``, torch not imported yet (once it is, its path costs nothing more), and an arrays file
that belongs to the weights in use. Equality with the torch path — marginals, MAP, evidence,
referent shares, the answer, the CLI's JSON — is tested on ≥ 200 random scenes
(``tests/test_fast_relabel.py``).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
import numpy as np

from ..anchoring.scene import Scene
from ..errors import InferenceError
from ..language.program import Program, referent
from ..vocabulary import Vocabulary, vocabulary
from .answer import MATERIAL, REFERENT_ENUM, RelabelResult, finish, program_nouns
from .limits import DEFAULT_BUDGET, MAX_BUDGET, MAX_SEED, check_int
from .result import CandidateShape, Posterior

__all__ = ["FAST_MAX", "ArrayCandidates", "exact_posterior_arrays", "referent_shares", "fast_applicable",
           "relabel_fast"]

FAST_MAX = 1 << 10  # configurations: the numpy enumeration's whole batch (~ms); beyond, torch is worth its import


@dataclass(frozen=True)
class ArrayCandidates(CandidateShape):
    """Each anchor's top-``k`` labels and renormalised prior (:meth:`Anchor.prior`), as numpy
    arrays padded to ``K_max`` (padding: ``-inf`` prior) — :class:`~.model.Candidates`' layout."""

    ids: tuple[str, ...]
    labels: tuple[tuple[str, ...], ...]
    nouns: np.ndarray  # (N, K_max) int64
    log_prior: np.ndarray  # (N, K_max) float64

    @classmethod
    def from_scene(cls, scene: Scene, k: int, vocab: Vocabulary | None = None) -> "ArrayCandidates":
        """Each anchor's top-``k`` labels of ``scene`` and their renormalised log prior, as arrays."""
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise InferenceError(f"top-k: expected an integer >= 1, got {k!r}")
        vocab = vocab or vocabulary()
        rows = [a.prior(k) for a in scene.anchors]
        labels = tuple(tuple(r) for r in rows)
        k_max = max((len(r) for r in labels), default=1)
        n = len(rows)
        nouns = np.zeros((n, k_max), dtype=np.int64)
        log_prior = np.full((n, k_max), -np.inf, dtype=np.float64)
        for j, (names, prior) in enumerate(zip(labels, rows)):
            idx = [vocab.noun_index(name) for name in names]
            nouns[j, : len(idx)] = idx
            nouns[j, len(idx):] = idx[0]
            with np.errstate(divide="ignore"):
                log_prior[j, : len(idx)] = np.log(np.asarray([prior[x] for x in names], dtype=np.float64))
        return cls(scene.ids, labels, nouns, log_prior)

    @property
    def prior(self) -> np.ndarray:
        """The renormalised prior over each anchor's candidates ``(N, K_max)``."""
        return np.exp(self.log_prior)

    def decode(self, linear: np.ndarray) -> np.ndarray:
        """Configuration numbers ``(B,)`` → candidate positions ``(B, N)``, the last anchor fastest."""
        sizes = np.asarray(self.sizes, dtype=np.int64)
        strides = np.ones(self.n_anchors, dtype=np.int64)
        for j in range(self.n_anchors - 2, -1, -1):
            strides[j] = strides[j + 1] * sizes[j + 1]
        return (linear[:, None] // strides) % sizes

    def to_nouns(self, idx: np.ndarray) -> np.ndarray:
        """The vocabulary noun indices of configurations given as candidate positions ``idx`` ``(B, N)``."""
        return np.take_along_axis(self.nouns, np.asarray(idx).T, axis=1).T if self.n_anchors else np.zeros_like(idx)

    def log_prior_of(self, idx: np.ndarray) -> np.ndarray:
        """The log prior of each configuration of ``idx`` ``(B, N)``."""
        if not self.n_anchors:
            return np.zeros(idx.shape[0])
        return np.take_along_axis(self.log_prior, idx.T, axis=1).sum(axis=0)



def exact_posterior_arrays(cands: ArrayCandidates, likelihood, budget: int = DEFAULT_BUDGET,
                           nouns: set[str] | None = None) -> Posterior:
    r"""Exact marginals, joint MAP, log evidence and the MAP's referent-pattern mass, every
    configuration at once (:func:`~.exact.exact_posterior`'s definitions)."""
    total = cands.n_configurations
    if total > min(budget, FAST_MAX):
        raise InferenceError(f"numpy exact inference: {total:,} label configurations exceed "
                             f"{min(budget, FAST_MAX):,}; use the torch path (--method exact or auto)")
    idx = cands.decode(np.arange(total, dtype=np.int64))
    log_joint = likelihood.log_prob(cands.to_nouns(idx)).astype(np.float64) + cands.log_prior_of(idx)
    best = int(np.argmax(log_joint))  # the first of equal maxima, as the torch stream keeps it
    shift = float(log_joint.max())
    if shift == -math.inf:
        raise InferenceError("the instruction has zero likelihood under every label configuration")
    w = np.exp(log_joint - shift)
    z = float(w.sum())
    marginals = np.zeros((cands.n_anchors, cands.k_max), dtype=np.float64)
    for j in range(cands.n_anchors):
        marginals[j] = np.bincount(idx[:, j], weights=w, minlength=cands.k_max) / z
    rho = None
    if nouns:  # the posterior mass of configurations whose named-noun bits equal the MAP's
        pairs = [(j, k) for j, row in enumerate(cands.labels) for k, name in enumerate(row)
                 if name in nouns and cands.log_prior[j, k] > -math.inf]
        same = np.ones(total, dtype=bool)
        for j, k in pairs:
            same &= (idx[:, j] == k) == (idx[best, j] == k)
        rho = float(w[same].sum() / z)
    return Posterior(cands, marginals, idx[best].copy(), float(log_joint[best]), shift + math.log(z), "exact",
                     configurations=total, referent_probability=rho)


def referent_shares(likelihood, post: Posterior, program: Program, seed: int = 0,
                    fixed: dict[int, int] | None = None) -> list[dict[str, float]]:
    r""":func:`~.relabel.referent_shares` in numpy: per top-level expression,
    :math:`P(\text{ref}_r = a \mid g, i) = \sum_c p(c \mid g, i)\, \pi_{r,c}(a)` over the candidates
    of the anchors that list a named noun (the others at their MAP label; ``fixed`` pins anchors)."""
    cands = post.candidates
    nouns = program_nouns(program)
    fixed = fixed or {}
    relevant = [j for j in range(cands.n_anchors) if j not in fixed and any(n in nouns for n in cands.labels[j])]
    base = np.array(post.map_index, dtype=np.int64)
    for j, k in fixed.items():
        base[j] = k
    sizes = [cands.sizes[j] for j in relevant]
    total = math.prod(sizes) if relevant else 1
    if total > REFERENT_ENUM:  # pragma: no cover - FAST_MAX keeps small scenes below it
        raise InferenceError("numpy referent shares: too many configurations to enumerate; use the torch path")
    idx = np.tile(base, (total, 1))
    rest = np.arange(total, dtype=np.int64)
    for col, size in zip(reversed(relevant), reversed(sizes)):  # mixed radix, last fastest
        idx[:, col] = rest % size
        rest = rest // size
    configs = cands.to_nouns(idx)
    log_w = likelihood.log_prob(configs).astype(np.float64) + cands.log_prior_of(idx)
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    pis = likelihood.referent_probabilities(configs)
    ids = [a.id for a in likelihood.scene.anchors]
    cell = likelihood.cell_of_anchor
    M = len(likelihood.occupied)
    onehot = np.zeros((len(ids), M))
    onehot[np.arange(len(ids)), cell] = 1.0
    in_cell = onehot.sum(axis=0)
    out = []
    for ref, pi in zip(likelihood.refs, (pis[k] for k in likelihood.top_slots)):
        carries = (configs == likelihood.vocab.noun_names.index(referent(ref).noun)).astype(np.float64)  # (B, N)
        per_cell = (carries @ onehot)[:, cell]
        frac = np.where(per_cell > 0, carries / np.maximum(per_cell, 1.0), 1.0 / in_cell[cell])
        share = (w[:, None] * pi[:, cell] * frac).sum(axis=0)
        order = np.argsort(-share, kind="stable")
        out.append({ids[j]: float(share[j]) for j in order.tolist() if float(share[j]) >= MATERIAL})
    return out


def fast_applicable(scene: Scene, top_k: int, budget: int = DEFAULT_BUDGET, method: str = "auto") -> bool:
    """Whether ``method`` on this scene takes the numpy path: ``auto``, torch not imported yet, and
    at most :data:`FAST_MAX` configurations within ``budget`` (the weights' arrays are checked by
    the caller, :func:`~..grounding.arrays.load_arrays`)."""
    if method != "auto" or "torch" in sys.modules:
        return False
    n = 1
    for a in scene.anchors:
        n *= len(a.prior(top_k))  # at most top_k labels
        if n > FAST_MAX:
            return False
    return n <= budget


def relabel_fast(scene: Scene, program: Program, arrays, *, top_k: int = 2, budget: int = DEFAULT_BUDGET,
                 seed: int = 0, instruction: str | None = None, clarify_threshold: float | None = None,
                 likelihood=None) -> RelabelResult:
    """:func:`~.relabel.relabel` with ``method="exact"`` for a small scene, in numpy.

    :param arrays: the grounder's arrays (:func:`~..grounding.arrays.load_arrays`).
    :param likelihood: an :class:`~..grounding.array_likelihood.ArrayLikelihood` (default: built here).
    :raises InferenceError: more than :data:`FAST_MAX` configurations (or than ``budget``)."""
    from ..grounding.array_ground import ground_arrays
    from ..grounding.array_likelihood import ArrayLikelihood

    check_int("top-k", top_k, 1, 1 << 16)
    check_int("budget", budget, 1, MAX_BUDGET)
    check_int("seed", seed, 0, MAX_SEED)
    if likelihood is None:
        likelihood = ArrayLikelihood(arrays, scene, program, held=scene.held)
    cands = ArrayCandidates.from_scene(scene, top_k, likelihood.vocab)
    start = time.perf_counter()
    post = exact_posterior_arrays(cands, likelihood, budget, nouns=program_nouns(program))
    return finish(scene, program, cands, post, likelihood, "exact", top_k, start,
                  lambda labels: ground_arrays(likelihood, labels), instruction, clarify_threshold, seed,
                  shares=referent_shares)
