r"""What every inference method returns, and the streaming log-space accumulator they share.

A :class:`Posterior` holds per-anchor marginals :math:`p(l_a \mid g, i)`, the joint MAP
configuration :math:`c^* = \arg\max_c p(g \mid c, i)\,p(c)`, its log joint, and the log evidence
:math:`\log p(g \mid i)` (exact, or the importance estimate).

:class:`WeightedSum` streams weighted configurations chunk by chunk and keeps, in log space with a
running maximum (a streaming log-sum-exp), the total weight and the weight of every (anchor,
candidate) pair — so memory is ``O(N · K)`` whatever the number of configurations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from .model import Candidates

__all__ = ["Posterior", "WeightedSum"]


@dataclass
class Posterior:
    candidates: Candidates
    marginals: torch.Tensor  # (N, K_max) float64, 0 at the padding
    map_index: torch.Tensor  # (N,) long: candidate positions of the joint MAP
    map_log_joint: float  # log p(g | c*, i) + log p(c*)
    log_evidence: float  # log p(g | i)
    method: str
    configurations: int | None = None  # enumerated (exact)
    samples: int | None = None  # drawn (importance)
    ess: float | None = None
    pareto_k: float | None = None
    warning: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def map_labels(self) -> tuple[str, ...]:
        return self.candidates.labels_of(self.map_index)

    @property
    def map_probability(self) -> float:
        """:math:`p(c^* \\mid g, i)` (an estimate under importance sampling)."""
        return math.exp(min(0.0, self.map_log_joint - self.log_evidence))

    def marginal(self, j: int) -> dict[str, float]:
        return {name: float(self.marginals[j, k]) for k, name in enumerate(self.candidates.labels[j])}

    def label_probability(self, j: int, label: str) -> float:
        return self.marginal(j).get(label, 0.0)


class WeightedSum:
    """Streaming sums of ``exp(log_w)`` overall and per (anchor, candidate), plus the best
    configuration by ``score``.

    ``add(idx, log_w, score)``: ``idx`` ``(B, N)`` candidate positions, ``log_w`` ``(B,)`` log
    weights (the log joint for exact enumeration), ``score`` ``(B,)`` what the MAP maximises
    (default ``log_w``). Ties in the score go to the first configuration seen."""

    def __init__(self, cands: Candidates) -> None:
        self.cands = cands
        self.shift = -math.inf  # running max of log_w
        self.total = torch.zeros((), dtype=torch.float64)  # Σ exp(log_w − shift)
        self.per = torch.zeros(cands.n_anchors * cands.k_max, dtype=torch.float64)
        self.best_score = -math.inf
        self.best_index = torch.zeros(cands.n_anchors, dtype=torch.long)
        self.count = 0

    def add(self, idx: torch.Tensor, log_w: torch.Tensor, score: torch.Tensor | None = None) -> None:
        log_w = log_w.to(torch.float64)
        score = log_w if score is None else score.to(torch.float64)
        self.count += idx.shape[0]
        if idx.shape[0] == 0:
            return
        b = int(torch.argmax(score))
        if float(score[b]) > self.best_score:
            self.best_score = float(score[b])
            self.best_index = idx[b].clone()
        m = float(log_w.max())
        if m == -math.inf:
            return
        new = max(self.shift, m)
        if self.shift != -math.inf and new > self.shift:
            scale = math.exp(self.shift - new)
            self.total *= scale
            self.per *= scale
        self.shift = new
        w = torch.exp(log_w - new)
        self.total += w.sum()
        n = self.cands.n_anchors
        if n:
            self.per.index_add_(0, self.cands.flat(idx).reshape(-1), w.unsqueeze(1).expand(-1, n).reshape(-1))

    @property
    def log_total(self) -> float:
        return self.shift + math.log(float(self.total)) if float(self.total) > 0 else -math.inf

    def log_per(self) -> torch.Tensor:
        """``(N, K_max)`` log of the per-(anchor, candidate) sums."""
        return (self.per.log() + self.shift).reshape(self.cands.n_anchors, self.cands.k_max)

    def marginals(self) -> torch.Tensor:
        per = self.per.reshape(self.cands.n_anchors, self.cands.k_max)
        if float(self.total) <= 0:
            return torch.full_like(per, math.nan)
        return per / self.total
