r"""Hand-written grounding likelihoods: real functions of a label configuration.

They let the inference algorithms be tested and studied independently of the learned grounder
(the algorithms only ever see a batched ``loglik(configs)``). Each has a vectorised
``log_prob(configs)`` and a ``log_prob_plain(configs)`` written differently (Python loops, one
configuration at a time) so that comparing paths exercises both.

* :class:`TableLikelihood` — a seeded random function: per-(anchor, noun) scores plus a penalty
  for every label that several anchors share, squashed to a log-probability.
* :class:`SymbolicLikelihood` — a rule-based grounder of a :class:`~reground_ppl.language.Program`:
  :math:`p(g \mid c, i)` is ``hit`` when every referring expression resolves to exactly one
  anchor under the labels ``c`` (noun, adjectives and spatial relations checked on the grid as
  the grounder's training data defines them), ``miss`` otherwise. The definite article's
  uniqueness is built in.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from ..anchoring.scene import Scene
from ..frame import GridSpec
from ..language.program import IT, Place, Program, Ref
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["TableLikelihood", "SymbolicLikelihood"]


class TableLikelihood:
    """``log σ(Σ_j U[j, c_j] + Σ_n W[n] · max(count_n(c) − 1, 0) + b)`` with seeded random U, W, b."""

    def __init__(self, n_anchors: int, seed: int = 0, n_nouns: int | None = None, scale: float = 2.0) -> None:
        n_nouns = n_nouns or len(vocabulary().nouns)
        g = torch.Generator().manual_seed(seed)
        self.U = torch.randn(n_anchors, n_nouns, generator=g, dtype=torch.float64) * scale
        self.W = -torch.rand(n_nouns, generator=g, dtype=torch.float64) * scale
        self.b = float(torch.randn((), generator=g, dtype=torch.float64))
        self.n_anchors, self.n_nouns = n_anchors, n_nouns

    def log_prob(self, configs: torch.Tensor) -> torch.Tensor:
        """The log-likelihood of each configuration of ``configs`` ``(B, N)``, vectorised."""
        B, N = configs.shape
        score = self.U.gather(1, configs.T).sum(0) if N else torch.zeros(B, dtype=torch.float64)
        counts = torch.zeros(B, self.n_nouns, dtype=torch.float64).scatter_add_(
            1, configs, torch.ones(B, N, dtype=torch.float64))
        score = score + ((counts - 1).clamp(min=0) * self.W).sum(1) + self.b
        return F.logsigmoid(score)

    def log_prob_plain(self, configs: torch.Tensor) -> torch.Tensor:
        """The same as :meth:`log_prob`, one configuration at a time in plain Python (the reference it is
        tested against)."""
        out = []
        for row in configs.tolist():
            s = math.fsum(float(self.U[j, n]) for j, n in enumerate(row))
            for n in set(row):
                s += float(self.W[n]) * (row.count(n) - 1)
            s += self.b
            out.append(-math.log1p(math.exp(-s)) if s > -30 else s - math.log1p(math.exp(s)))
        return torch.tensor(out, dtype=torch.float64)

    __call__ = log_prob


class SymbolicLikelihood:
    """A rule-based grounding likelihood of ``program`` in ``scene`` (see the module docstring).

    A preposition holds between two anchors as in the grounder's training data
    (:mod:`reground_ppl.grounding.semantics`, on the anchors' grid cells). An adjective holds when
    the anchor's attribute gives it (or a near-synonym) probability ≥ 0.5. ``it`` must name the
    held anchor."""

    def __init__(self, scene: Scene, program: Program, held: str | None = None, hit: float = 0.98,
                 miss: float = 0.01, vocab: Vocabulary | None = None) -> None:
        self.scene, self.program = scene, program
        self.held = held if held is not None else scene.held
        self.log_hit, self.log_miss = math.log(hit), math.log(miss)
        self.vocab = vocab or vocabulary()
        self.spec = GridSpec(GridSpec().shape, scene.workspace)
        self.refs = [r for step in program.steps for ref in step.refs() for r in ref.walk()]
        self.needs_held = any(isinstance(s, Place) and s.object == IT for s in program.steps)

    # --- static facts -------------------------------------------------------------------------
    def _adjectives_hold(self, ref: Ref) -> torch.Tensor:
        ok = torch.ones(len(self.scene), dtype=torch.bool)
        for word in ref.adjectives:
            kind = self.vocab.adjective(word).kind
            key = {"colour": "color", "size": "size", "shape": "shape"}[kind]
            group = set(self.vocab.group_of(word))
            ok &= torch.tensor([sum(p for w, p in a.attribute(key).items() if w in group) >= 0.5
                                for a in self.scene.anchors], dtype=torch.bool)
        return ok

    def relation(self, preposition: str) -> torch.Tensor:
        """``R[a, b]``: anchor ``a`` is ``preposition`` anchor ``b`` — the grid semantics the
        grounder is trained on (:func:`reground_ppl.grounding.semantics.holds` on cell offsets)."""
        from ..grounding.semantics import holds

        p = self.vocab.preposition(preposition)
        cells = [self.spec.cell_of(a.position) for a in self.scene.anchors]
        n = len(cells)
        r = torch.zeros(n, n, dtype=torch.bool)
        for i in range(n):
            for j in range(n):
                if i != j:
                    r[i, j] = holds(p, tuple(x - y for x, y in zip(cells[i], cells[j])))
        return r

    # --- evaluation ---------------------------------------------------------------------------
    def _members(self, ref: Ref, configs: torch.Tensor) -> torch.Tensor:
        """``(B, N)`` bool: which anchors ``ref`` describes under each configuration."""
        generic = any(n.generic and n.name == ref.noun for n in self.vocab.nouns)
        m = torch.ones_like(configs, dtype=torch.bool) if generic else configs == self.vocab.noun_index(ref.noun)
        m = m & self._adjectives_hold(ref)
        for rel in ref.relations:
            obj = self._members(rel.object, configs).to(torch.float64)  # (B, N)
            m = m & ((obj @ self.relation(rel.preposition).T.to(torch.float64)) > 0)
        return m

    def log_prob(self, configs: torch.Tensor) -> torch.Tensor:
        """The rule-based log-likelihood of each configuration of ``configs`` ``(B, N)``."""
        B = configs.shape[0]
        ok = torch.ones(B, dtype=torch.bool)
        if self.needs_held and self.held is None:
            ok &= False
        for r in self.refs:
            ok &= self._members(r, configs).sum(1) == 1
        return torch.where(ok, self.log_hit, self.log_miss).to(torch.float64)

    def log_prob_plain(self, configs: torch.Tensor) -> torch.Tensor:
        """The same as :meth:`log_prob`, one configuration at a time (the reference)."""
        return torch.cat([self.log_prob(configs[b : b + 1]) for b in range(configs.shape[0])])

    __call__ = log_prob

    def ground(self, labels: list[str], step: float = 0.1) -> dict:
        """The rule-based grounding under ``labels`` in ``ground --json`` form: targets/references
        are the unique members (``None`` if not unique); a place position is ``step`` metres from
        the reference in the preposition's direction, clipped to the workspace."""
        configs = torch.tensor([[self.vocab.noun_index(n) for n in labels]], dtype=torch.long)
        p = math.exp(float(self.log_prob(configs)[0]))

        def unique(ref: Ref) -> str | None:
            m = self._members(ref, configs)[0]
            return self.scene.ids[int(m.nonzero()[0])] if int(m.sum()) == 1 else None

        steps, grounded = [], True
        for s in self.program.steps:
            if isinstance(s, Place):
                obj = self.held if s.object == IT else unique(s.object)
                ref = unique(s.reference)
                pos = None
                if ref is not None:
                    d = self.vocab.preposition(s.relation).direction
                    base = self.scene.anchor(ref).position
                    lo, hi = self.scene.workspace.lo, self.scene.workspace.hi
                    pos = [min(max(b + step * di, l), h) for b, di, l, h in zip(base, d, lo, hi)]
                grounded &= obj is not None and ref is not None
                steps.append({"action": "place", "object": obj, "reference": ref, "relation": s.relation,
                              "position": pos, "probability": p})
            else:
                t = unique(s.object)
                grounded &= t is not None
                steps.append({"action": "pick", "target": t, "probability": p})
        return {"instruction": self.program.layout(), "steps": steps, "grounded": bool(grounded)}
