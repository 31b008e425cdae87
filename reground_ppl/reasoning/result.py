r"""What every inference method returns — torch-free, so that the numpy backend
(:mod:`.fast`) and the torch/Pyro ones (:mod:`.exact`, :mod:`.importance`, :mod:`.paper`) share it.

A :class:`Posterior` holds per-anchor marginals :math:`p(l_a \mid g, i)`, the joint MAP
configuration :math:`c^* = \arg\max_c p(g \mid c, i)\,p(c)`, its log joint, and the log evidence
:math:`\log p(g \mid i)` (exact, or the importance estimate). Its arrays are torch tensors or numpy
arrays, as the backend made them; everything read off it here is plain Python numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Posterior", "CandidateShape"]


class CandidateShape:
    """The shape of a candidate table (``ids``, ``labels``, ``nouns`` ``(N, K_max)``), whatever
    array library holds it: :class:`~.model.Candidates` (torch) and :class:`~.fast.ArrayCandidates`
    (numpy) share these."""

    ids: tuple[str, ...]
    labels: tuple[tuple[str, ...], ...]
    nouns: Any

    @property
    def n_anchors(self) -> int:
        """The number of anchors."""
        return len(self.ids)

    @property
    def sizes(self) -> tuple[int, ...]:
        """:math:`K_j`, the number of candidates of each anchor."""
        return tuple(len(r) for r in self.labels)

    @property
    def k_max(self) -> int:
        """The most candidates any anchor has."""
        return self.nouns.shape[1]

    @property
    def n_configurations(self) -> int:
        """:math:`N_c = \\prod_j K_j` (a Python int: exact however large)."""
        return math.prod(self.sizes)

    def labels_of(self, idx) -> tuple[str, ...]:
        """One configuration's candidate positions → its labels (one per anchor)."""
        return tuple(self.labels[j][int(k)] for j, k in enumerate(idx))


@dataclass
class Posterior:
    """A posterior over label configurations: each anchor's marginals over its candidates, the joint MAP, the
    log evidence ``log p(g | i)`` and the method's diagnostics (configurations enumerated, or samples, ESS
    and Pareto k̂)."""
    candidates: Any  # model.Candidates or fast.ArrayCandidates
    marginals: Any  # (N, K_max) float64, 0 at the padding
    map_index: Any  # (N,) long: candidate positions of the joint MAP
    map_log_joint: float  # log p(g | c*, i) + log p(c*)
    log_evidence: float  # log p(g | i)
    method: str
    configurations: int | None = None  # enumerated (exact)
    samples: int | None = None  # drawn (importance)
    ess: float | None = None
    pareto_k: float | None = None
    warning: str | None = None
    referent_probability: float | None = None  # mass of the MAP's referent pattern
    extra: dict = field(default_factory=dict)

    @property
    def map_labels(self) -> tuple[str, ...]:
        """The joint MAP's label of each anchor."""
        return self.candidates.labels_of(self.map_index)

    @property
    def map_probability(self) -> float:
        """:math:`p(c^* \\mid g, i)` (an estimate under importance sampling)."""
        return math.exp(min(0.0, self.map_log_joint - self.log_evidence))

    def marginal(self, j: int) -> dict[str, float]:
        """Anchor ``j``'s posterior over its candidate labels."""
        return {name: float(self.marginals[j, k]) for k, name in enumerate(self.candidates.labels[j])}

    def label_probability(self, j: int, label: str) -> float:
        """The posterior probability that anchor ``j`` is ``label`` (0 for a label outside its candidates)."""
        return self.marginal(j).get(label, 0.0)
