r"""The label model: perception priors times the grounding likelihood, as a Pyro program (paper §4).

Notation. A scene has anchors :math:`j = 1 … N`. The perception gives each anchor a distribution
:math:`p(l_j)` over category labels; like the paper we keep each anchor's top-:math:`K` labels
(:math:`K_j = \min(K, \#\text{listed})`) and renormalise :math:`p(l_j)` over them. A **label
configuration** :math:`c = (l_1, …, l_N)` assigns one candidate label to every anchor, so there are
:math:`N_c = \prod_j K_j` of them. The grounder (previous stage) gives the likelihood
:math:`p(g \mid c, i)` that instruction :math:`i` is grounded — every referring expression has its
referent — when the scene is labelled by :math:`c`.

**The model.** Perception is the prior over configurations and the grounding is the evidence:

.. math::

    p(c) = \prod_j p(l_j), \qquad
    p(c \mid g, i) = \frac{p(g \mid c, i)\, p(c)}{p(g \mid i)}, \qquad
    p(g \mid i) = \sum_c p(g \mid c, i) \prod_j p(l_j),

and the revised belief about one anchor is the marginal

.. math::

    p(l_a = l \mid g, i) = \sum_{c \,:\, c_a = l} p(c \mid g, i)
                        = \frac{\sum_{c : c_a = l} p(g \mid c, i) \prod_j p(l_j)}
                               {\sum_c p(g \mid c, i) \prod_j p(l_j)} .

This is paper Eq. 1–3 with :math:`p(l \mid c) = [c_a = l]` — the indicator that the paper's own
text argues for ("1 if it matches the label in the configuration and 0 otherwise") — and Eq. 4 with
the perception as the prior :math:`p(c)` (Eq. 5's assumption that :math:`c` and :math:`i` are
independent is kept). **Where the paper's Eq. 13 differs:** it writes :math:`p(l \mid c)` not as the
indicator but as :math:`\prod_{j} p(l_j) / N_c` (Eq. 5bis), and it takes the prior over
configurations to be uniform, :math:`p(c) = 1/N_c` (Eq. 6–7), so its
:math:`p(c \mid g, i) = p(g \mid c, i) / \sum_c p(g \mid c, i)` ignores the perception. Multiplying
the two gives Eq. 13, whose values do not sum to one over :math:`l`; :mod:`.paper` evaluates it
literally for comparison.

**As a Pyro program** (:func:`label_model`): one ``pyro.sample`` site per anchor — a
``Categorical`` over that anchor's :math:`K_j` candidates with the renormalised perception
probabilities — and one ``pyro.factor("grounding", log p(g | c, i))`` over the *joint*
configuration. There is deliberately no ``pyro.plate`` over anchors: the factor couples all of them
(the definite article presupposes a unique referent, relations tie two anchors), so the anchors are
not conditionally independent. Under parallel enumeration each site becomes one tensor dimension
and the factor is evaluated on the broadcast grid of shape :math:`(K_{N}, …, K_1)` — all
:math:`N_c` configurations in one batched likelihood call (reshaped to ``(N_c, N)``, in chunks).
Sites with a single candidate are observed (their value is known), so they add no dimension.

The likelihood is any batched callable ``loglik(configs) -> log p(g | c, i)`` with ``configs`` a
``(B, N)`` ``LongTensor`` of **noun indices** (:meth:`Vocabulary.noun_index`) and a ``(B,)``
result; the grounder's ``GroundingLikelihood.log_prob`` is one, hand-written functions of the
configuration are others (:mod:`.factors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import pyro
import pyro.distributions as dist
import torch

from ..anchoring.scene import Scene
from ..errors import Errors, InferenceError
from ..vocabulary import Vocabulary, vocabulary
from .result import CandidateShape

__all__ = [
    "LogLikelihood",
    "Candidates",
    "label_model",
    "site_name",
    "chunked",
    "DEFAULT_TOP_K",
    "DEFAULT_CHUNK",
]

LogLikelihood = Callable[[torch.Tensor], torch.Tensor]
DEFAULT_TOP_K = 2
DEFAULT_CHUNK = 1 << 15  # configurations per likelihood call: bounds memory, amortises overhead


@dataclass(frozen=True)
class Candidates(CandidateShape):
    r"""Each anchor's candidate labels and their prior — the support of the label model.

    ``nouns[j, k]`` is the noun index of anchor ``j``'s ``k``-th candidate and ``log_prior[j, k]``
    its log prior probability; rows are padded to ``K_max = max_j K_j`` (padding: ``-inf`` prior,
    never enumerated). ``log_listed`` holds the perception's *raw* probabilities of the same labels
    (before renormalising; the paper's Eq. 13 uses them).
    """

    ids: tuple[str, ...]
    labels: tuple[tuple[str, ...], ...]
    nouns: torch.Tensor  # (N, K_max) long
    log_prior: torch.Tensor  # (N, K_max) float64
    log_listed: torch.Tensor  # (N, K_max) float64

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_scene(cls, scene: Scene, k: int = DEFAULT_TOP_K, vocab: Vocabulary | None = None) -> "Candidates":
        """Top-``k`` labels of every anchor, prior renormalised over them (:meth:`Anchor.prior`)."""
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise InferenceError(Errors.I003.format(k=k))
        vocab = vocab or vocabulary()
        labels, priors, listed = [], [], []
        for a in scene.anchors:
            prior = a.prior(k)
            names = tuple(prior)
            labels.append(names)
            priors.append([prior[n] for n in names])
            listed.append([a.labels[n] for n in names])
        return cls.build(scene.ids, labels, priors, listed, vocab)

    @classmethod
    def full_vocabulary(cls, scene: Scene, vocab: Vocabulary | None = None) -> "Candidates":
        r"""Every category for every anchor (101 candidates), for proposals beyond the top-K.

        The scene lists only some labels; the **remainder mass** :math:`r_j = 1 − \sum_\text{listed}
        p_j(l)` is spread uniformly over the unlisted categories, so that
        :math:`p_j(l) = p_j^\text{listed}(l)` for a listed label and :math:`r_j / (101 − n_j)`
        otherwise (where nothing is listed with positive mass, uniform). Then normalised (the
        listed values may sum to 1 + 1e-6)."""
        vocab = vocab or vocabulary()
        cats = vocab.categories
        labels, priors = [], []
        for a in scene.anchors:
            listed_total = sum(a.labels.values())
            unlisted = [c for c in cats if c not in a.labels]
            rest = max(0.0, 1.0 - listed_total) / len(unlisted) if unlisted else 0.0
            p = [a.labels.get(c, rest) for c in cats]
            total = sum(p)
            p = [x / total for x in p] if total > 0 else [1.0 / len(cats)] * len(cats)
            labels.append(tuple(cats))
            priors.append(p)
        return cls.build(scene.ids, labels, priors, priors, vocab)

    @classmethod
    def build(cls, ids: Sequence[str], labels: Sequence[Sequence[str]], priors: Sequence[Sequence[float]],
              listed: Sequence[Sequence[float]] | None = None, vocab: Vocabulary | None = None) -> "Candidates":
        """From explicit per-anchor candidate names and prior probabilities (each row sums to 1)."""
        vocab = vocab or vocabulary()
        n = len(ids)
        listed = priors if listed is None else listed
        if not (len(labels) == len(priors) == len(listed) == n):
            raise InferenceError(Errors.I004.format())
        k_max = max((len(row) for row in labels), default=1)
        nouns = torch.zeros(n, k_max, dtype=torch.long)
        log_prior = torch.full((n, k_max), -math.inf, dtype=torch.float64)
        log_listed = torch.full((n, k_max), -math.inf, dtype=torch.float64)
        for j, (names, p, q) in enumerate(zip(labels, priors, listed)):
            if not names or len(names) != len(p) or len(names) != len(q):
                raise InferenceError(Errors.I005.format(id=ids[j]))
            if any(not (0.0 <= x <= 1.0 + 1e-6) for x in p) or abs(sum(p) - 1.0) > 1e-6:
                raise InferenceError(Errors.I006.format(id=ids[j]))
            idx = [vocab.noun_index(name) for name in names]
            nouns[j, : len(idx)] = torch.tensor(idx)
            nouns[j, len(idx):] = idx[0]  # padding: a valid noun, never enumerated
            log_prior[j, : len(p)] = torch.tensor(p, dtype=torch.float64).log()
            log_listed[j, : len(q)] = torch.tensor(q, dtype=torch.float64).log()
        return cls(tuple(ids), tuple(tuple(r) for r in labels), nouns, log_prior, log_listed)

    # --- shape: n_anchors, sizes, k_max, n_configurations, labels_of (result.CandidateShape) ------
    @property
    def prior(self) -> torch.Tensor:
        """``(N, K_max)`` prior probabilities (0 at the padding)."""
        return self.log_prior.exp()

    # --- configurations -----------------------------------------------------------------------
    @property
    def _offsets(self) -> torch.Tensor:
        return torch.arange(self.n_anchors, dtype=torch.long) * self.k_max

    def flat(self, idx: torch.Tensor) -> torch.Tensor:
        """Candidate positions ``(B, N)`` → flat indices into ``(N · K_max)`` tables."""
        return idx + self._offsets

    def to_nouns(self, idx: torch.Tensor) -> torch.Tensor:
        """Candidate positions ``(B, N)`` (``k`` per anchor) → noun indices ``(B, N)``."""
        return self.nouns.reshape(-1)[self.flat(idx)]

    def log_prior_of(self, idx: torch.Tensor) -> torch.Tensor:
        """:math:`\\log p(c) = \\sum_j \\log p(l_j)` for candidate positions ``(B, N)`` → ``(B,)``."""
        return self.log_prior.reshape(-1)[self.flat(idx)].sum(1)

    def decode(self, linear: torch.Tensor) -> torch.Tensor:
        """Linear configuration numbers ``(B,)`` → candidate positions ``(B, N)``.

        Mixed radix, the last anchor varying fastest — the order of ``itertools.product``."""
        sizes = torch.tensor(self.sizes, dtype=torch.long)
        strides = torch.ones(self.n_anchors, dtype=torch.long)
        for j in range(self.n_anchors - 2, -1, -1):
            strides[j] = strides[j + 1] * sizes[j + 1]
        return (linear.unsqueeze(1) // strides) % sizes

    def named_mask(self, nouns: set[str]) -> torch.Tensor:
        """``(N, K_max)`` bool: candidates whose label is one of ``nouns`` (never the padding)."""
        mask = torch.zeros(self.n_anchors, self.k_max, dtype=torch.bool)
        for j, row in enumerate(self.labels):
            for k, name in enumerate(row):
                mask[j, k] = name in nouns
        return mask


def site_name(anchor_id: str) -> str:
    """The Pyro sample site of an anchor's label."""
    return f"label[{anchor_id}]"


def chunked(loglik: LogLikelihood, chunk: int = DEFAULT_CHUNK) -> LogLikelihood:
    """The same likelihood evaluated ``chunk`` configurations at a time (bounded memory)."""

    def call(configs: torch.Tensor) -> torch.Tensor:
        if configs.shape[0] <= chunk:
            return _checked(loglik, configs)
        return torch.cat([_checked(loglik, configs[s : s + chunk]) for s in range(0, configs.shape[0], chunk)])

    return call


def _checked(loglik: LogLikelihood, configs: torch.Tensor) -> torch.Tensor:
    out = torch.as_tensor(loglik(configs)).to(torch.float64)
    if out.shape != (configs.shape[0],):
        raise InferenceError(Errors.I007.format(shape=tuple(out.shape), n=configs.shape[0]))
    if torch.isnan(out).any() or (out == math.inf).any():
        raise InferenceError(Errors.I008.format())
    return out


def _broadcast_gather(values: Sequence[torch.Tensor], shape: torch.Size, flat: torch.Tensor) -> torch.Tensor:
    """Row ``flat`` of ``stack([v.expand(shape) for v in values], -1).reshape(-1, N)`` without
    materialising the expanded stack (under enumeration it has ``N_c × N`` entries)."""
    bstrides = [math.prod(shape[d + 1 :]) for d in range(len(shape))]
    cols = []
    for v in values:
        v = v.reshape((1,) * (len(shape) - v.dim()) + tuple(v.shape))
        offset = torch.zeros_like(flat)
        vstride = 1
        for d in range(len(shape) - 1, -1, -1):
            if v.shape[d] != 1:
                offset += ((flat // bstrides[d]) % shape[d]) * vstride
            vstride *= v.shape[d]
        cols.append(v.reshape(-1)[offset])
    return torch.stack(cols, 1) if cols else torch.zeros(flat.shape[0], 0, dtype=torch.long)


def label_model(cands: Candidates, loglik: LogLikelihood, parallel: bool = True,
                chunk: int = DEFAULT_CHUNK) -> Callable[[], torch.Tensor]:
    r"""The Pyro model :math:`p(c)\,p(g \mid c, i)` over ``cands``.

    One ``Categorical`` site per anchor (:func:`site_name`), annotated for parallel enumeration
    when ``parallel``; a site with one candidate is observed at it. Then
    ``pyro.factor("grounding", log p(g | c, i))`` on the joint configuration: whatever shape the
    sites' values have (scalars when sampled, ``(K_j, 1, …)`` when enumerated, ``(S,)`` under a
    vectorised particle plate), it is broadcast, flattened to ``(B, N)`` noun indices, evaluated
    in chunks of ``chunk`` and reshaped back. Returns the candidate positions, broadcast.
    """
    infer = {"enumerate": "parallel"} if parallel else {}
    probs = [cands.prior[j, : k].to(torch.float64) for j, k in enumerate(cands.sizes)]
    ll = chunked(loglik, chunk)

    def model() -> torch.Tensor:
        values = []
        for j, anchor_id in enumerate(cands.ids):
            d = dist.Categorical(probs=probs[j])
            if cands.sizes[j] == 1:
                values.append(pyro.sample(site_name(anchor_id), d, obs=torch.tensor(0)))
            else:
                values.append(pyro.sample(site_name(anchor_id), d, infer=infer))
        shape = torch.broadcast_shapes(*(v.shape for v in values)) if values else torch.Size()
        total = math.prod(shape)
        out = torch.empty(total, dtype=torch.float64)
        for s in range(0, max(total, 1), chunk):
            flat = torch.arange(s, min(total, s + chunk), dtype=torch.long)
            idx = _broadcast_gather(values, shape, flat)
            out[s : s + chunk] = ll(cands.to_nouns(idx))
        pyro.factor("grounding", out.reshape(shape))
        return values

    return model
