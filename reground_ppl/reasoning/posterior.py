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

import torch

from .model import Candidates
from .result import Posterior  # noqa: F401 (the result type lives in the torch-free result.py)

__all__ = ["Posterior", "WeightedSum", "ReferentPattern"]

DENSE_BITS = 22  # up to 4M patterns kept densely (32 MB)


class ReferentPattern:
    r"""Which anchors carry the instruction's nouns: the part of a configuration that decides what
    the referring expressions can refer to.

    For every (anchor, candidate) pair whose label is one of ``nouns`` (and whose prior is
    positive) one bit, :math:`[c_j = l]`; a configuration's pattern is that bit vector, packed into
    ``int64`` words. Its posterior mass (:attr:`Posterior.referent_probability`) says how sure the
    model is about the referents, whatever the other anchors' labels."""

    def __init__(self, cands: Candidates, nouns: set[str]) -> None:
        pairs = [(j, k) for j, row in enumerate(cands.labels) for k, name in enumerate(row)
                 if name in nouns and float(cands.log_prior[j, k]) > -math.inf]
        self.anchors = torch.tensor([j for j, _ in pairs], dtype=torch.long)
        self.positions = torch.tensor([k for _, k in pairs], dtype=torch.long)
        self.pairs = pairs

    @property
    def n_bits(self) -> int:
        """The number of (expression, anchor) pairs the pattern tracks."""
        return len(self.pairs)

    def codes(self, idx: torch.Tensor) -> torch.Tensor:
        """``(B, N)`` candidate positions → ``(B, W)`` packed bit words (``W ≥ 1``)."""
        bits = (idx[:, self.anchors] == self.positions).to(torch.long) if self.pairs else idx.new_zeros(idx.shape[0], 0)
        words = []
        for s in range(0, max(self.n_bits, 1), 62):
            chunk = bits[:, s : s + 62]
            weights = torch.ones(chunk.shape[1], dtype=torch.long) << torch.arange(chunk.shape[1])
            words.append((chunk * weights).sum(1))
        return torch.stack(words, 1)


class WeightedSum:
    """Streaming sums of ``exp(log_w)`` overall and per (anchor, candidate), plus the best
    configuration by ``score``.

    ``add(idx, log_w, score)``: ``idx`` ``(B, N)`` candidate positions, ``log_w`` ``(B,)`` log
    weights (the log joint for exact enumeration), ``score`` ``(B,)`` what the MAP maximises
    (default ``log_w``). Ties in the score go to the first configuration seen."""

    def __init__(self, cands: Candidates, pattern: "ReferentPattern | None" = None) -> None:
        self.cands = cands
        self.pattern = pattern
        self.pattern_codes: torch.Tensor | None = None  # (P, W) distinct patterns seen
        self.pattern_w = torch.zeros(0, dtype=torch.float64)  # their weights (same shift)
        # few bits: one dense slot per pattern (index_add, no sorting)
        self.dense = pattern is not None and pattern.n_bits <= DENSE_BITS
        if self.dense:
            self.pattern_w = torch.zeros(1 << pattern.n_bits, dtype=torch.float64)
        self.shift = -math.inf  # running max of log_w
        self.total = torch.zeros((), dtype=torch.float64)  # Σ exp(log_w − shift)
        self.per = torch.zeros(cands.n_anchors * cands.k_max, dtype=torch.float64)
        self.best_score = -math.inf
        self.best_index = torch.zeros(cands.n_anchors, dtype=torch.long)
        self.count = 0

    def add(self, idx: torch.Tensor, log_w: torch.Tensor, score: torch.Tensor | None = None) -> None:
        """Add a batch of configurations ``idx`` with log weights ``log_w`` (and log scores ``score`` for the
        MAP, default the weights) to the running sums."""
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
            self.pattern_w *= scale
        self.shift = new
        w = torch.exp(log_w - new)
        self.total += w.sum()
        n = self.cands.n_anchors
        if n:
            self.per.index_add_(0, self.cands.flat(idx).reshape(-1), w.unsqueeze(1).expand(-1, n).reshape(-1))
        if self.dense:
            self.pattern_w.index_add_(0, self.pattern.codes(idx)[:, 0], w)
        elif self.pattern is not None:
            codes = self.pattern.codes(idx)
            if self.pattern_codes is not None:
                codes = torch.cat([self.pattern_codes, codes])
                w = torch.cat([self.pattern_w, w])
            uniq, inverse = torch.unique(codes, dim=0, return_inverse=True)
            self.pattern_codes = uniq
            self.pattern_w = torch.zeros(uniq.shape[0], dtype=torch.float64).index_add_(0, inverse, w)

    @property
    def log_total(self) -> float:
        """The log of the summed weights (the log evidence for exact enumeration)."""
        return self.shift + math.log(float(self.total)) if float(self.total) > 0 else -math.inf

    def log_per(self) -> torch.Tensor:
        """``(N, K_max)`` log of the per-(anchor, candidate) sums."""
        return (self.per.log() + self.shift).reshape(self.cands.n_anchors, self.cands.k_max)

    def pattern_probability(self, idx: torch.Tensor) -> float | None:
        """Posterior mass of the referent pattern of configuration ``idx`` ``(N,)``."""
        if self.pattern is None or float(self.total) <= 0:
            return None
        code = self.pattern.codes(idx.unsqueeze(0))
        if self.dense:
            return float(self.pattern_w[int(code[0, 0])] / self.total)
        if self.pattern_codes is None:
            return None
        hit = (self.pattern_codes == code).all(1)
        return float(self.pattern_w[hit].sum() / self.total)

    def marginals(self) -> torch.Tensor:
        """The normalised marginals ``(N, K_max)``; NaN when no weight was positive."""
        per = self.per.reshape(self.cands.n_anchors, self.cands.k_max)
        if float(self.total) <= 0:
            return torch.full_like(per, math.nan)
        return per / self.total
