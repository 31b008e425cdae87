r"""Trained modules for the forms past the paper's grammar: ``between``, a relation's negation,
superlatives and ordinals, and the places of the table.

They act on the base modules' attention maps (``(B, n)`` flat maps over the ``n = W·H·L`` cells,
:mod:`.modules`), never on the grid's channels, so they compose with whatever base grounder
(Detect / Shift / Locate) is loaded; their weights live in their own file
(``models/forms.safetensors``, :mod:`.forms_weights`). Each is a small network trained on the grid
semantics of :mod:`.semantics` (``reground train --model forms``, :mod:`.forms_train`); none
computes a form's rule itself.

* :meth:`Forms.between` — ``Between(a_A, a_B)``. Both references are definite descriptions, so
  each is summarised by its expected cell under a sharpened Locate softmax,
  :math:`μ_X = Σ_c \mathrm{softmax}(κ α a_X)_c \, c` (a reference that does not resolve already
  fails through its own Locate in the likelihood). An MLP scores every cell ``t`` from its
  coordinates in the references' frame — the position along ``v = μ_B − μ_A`` as a fraction of
  its length, the distance across it, the length, and the heights above the two — and so learns
  where between is (how far along, how far across, how high); the two orders are averaged, since
  "between A and B" is "between B and A".
* :meth:`Forms.negate` — ``Not(s)`` of a relation map ``s`` (a Shift of the reference's
  *attention map*, so every cell of the reference's set counts, or a Between): a pointwise MLP of
  ``s`` and ``s / max s`` ending in a sigmoid — 1 where the relation holds with no reference cell,
  0 where it holds. It multiplies the expression's map like any relation
  (``And(Detect[n], Not(Shift[p](A_r)))``).
* :meth:`Forms.select` — ``Select[w, rank](a, key)``: a soft rank. The candidates are the cells
  where ``a`` is high; each cell gets a scalar key ``k`` and the soft count
  of candidates ahead of it, :math:`h(t) = Σ_{c ≠ t} ã_c σ(k_c − k_t)` — each distinct key
  counted once, as ties share a rank (:meth:`Forms._counts`) — (over the ``K`` strongest
  candidate cells, ``ã = relu(tanh(γ (a − θ)))``: exactly 0 off the candidates); a learned gate ``g = σ(β (τ − |h − (rank − 1)|))`` keeps the cell whose count matches the
  rank, and the output is ``a · g`` (so Locate reads it as it reads a Detect map). Ties give equal
  counts and equal outputs: Locate splits its mass, which is the likelihood's "no unique referent".
  Biggest / smallest also need a candidate *behind* the cell (the soft count of distinct keys
  below it, gated like the rank, ``σ(β_s (h_behind − τ_s))``): a lone bowl, or bowls all of one
  size, have no biggest one. The key is learned per superlative: a direction ``u_w·c`` over the cell coordinates (axes; and
  closest / farthest without a reference, the person standing at the front edge), a learned
  metric ``κ_w Σ_d m_d (c_d − μ_d)^2`` around the reference's expected cell (closest / farthest to
  X), or ``κ_w`` times the base grounder's ``Detect[big]`` map (biggest / smallest). "Middle" has two
  learned directions; an MLP reads the counts ahead and behind along each and the candidates'
  spread along each (the median along the row's longer axis).
* :meth:`Forms.place` — a place of the table (``the table center``, ``the left side of the
  table`` …, and the whole table): a learned region map per place word over the ``W × H`` columns,
  any layer. A relation to a place (``on the table center``, ``from the left side``) is
  :meth:`Forms.on_place`: the region times a learned "rests on the table" map, a sigmoid of a small
  learned convolution of the occupancy (the base grounder's ``Detect[object]`` map) — an object
  stacked on another rests on that object, not on the table.

* :meth:`Forms.part` — a part of a whole ("the top drawer of the cabinet", "the back compartment
  of the caddy"): a region of the whole's attention map, ``σ(b_{w,ρ} + K_{w,ρ} ⊗ a_W)`` with a
  learned kernel ``K_{w,ρ}`` over the offsets ``|dx|, |dy| ≤ 3``, ``|dz| < L`` per part selector
  ``w`` (:data:`PART_WORDS`: top, bottom, middle, back, front, left, right, or none) and reach
  ``ρ ∈ {1, 2, 3}`` of the whole's parts (:func:`~.semantics.part_reach`: the whole's extent — a
  caddy's side compartments lie 3 cells from its centre), trained on
  :func:`~.semantics.part_region`. A relation of support or containment to a part ("the bowl in the
  top layer of the cabinet") is the part's map itself; the others shift it like any map.

* :meth:`Forms.contain` — "in / inside / into" a container with an extent ("the can in the
  basket", "put the soup in the basket"): ``σ(b_ρ + K_ρ ⊗ a_C)`` over the container's attention map
  ``a_C``, a learned kernel over the offsets ``|dx|, |dy| ≤ 3``, ``|dz| < L`` per reach
  ``ρ ∈ {1, 2, 3}`` of the container's inside (:func:`~.semantics.container_reach`: its
  half-width in the vocabulary — a basket's 8 cm → 2, a tray's 14 cm → 3), trained on
  :func:`~.semantics.contains` (the footprint ``max(|dx|, |dy|) ≤ ρ`` at ``|dz| ≤ 1``). A
  container without an extent keeps the base ``Shift[in]`` (its cell column). Like a Shift it is
  a relation from a referent: the candidate is never its own container (the distinct gate), and
  "not in the basket" negates it as a region.

* :meth:`Forms.exactly` — a count ("put both moka pots on the stove", expanded into one step per
  object, the ``k``-th from the left: :func:`~reground_ppl.language.program.expand_counts`): *exactly
  n* objects fit when the ``n``-th from the left is the first from the right. With the Locate
  softmaxes ``π_L``, ``π_R`` of the two trained ordinal Selects of the candidate map ``a``,

  .. math:: κ = Σ_c π_{L_n}(c)\, π_{R_1}(c),

  near 1 for exactly ``n`` (the same cell) and near 0 for more (two different cells) or fewer (the
  ``n``-th from the left has no referent); each step's map is multiplied by ``κ``. No new weights.

A place of the table and a part are regions, not referents: their Locates contribute no factor
to the likelihood (:func:`scored`); a part's whole is a referent and does.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ..vocabulary import Vocabulary, vocabulary
from .semantics import PART_REACH
from .form_words import (FAMILIES, PART_WORDS, PLACE_WORDS, TOP_K, WHOLE_TABLE, contain_reach, family,  # noqa: F401
                         is_part, is_place, part_index, place_index, scored, selector_kind, uses_forms)

__all__ = ["Forms", "MLP", "PLACE_WORDS", "WHOLE_TABLE", "TOP_K", "PART_WORDS", "PART_TENSORS", "CONTAIN_TENSORS",
           "FAMILIES", "scored", "contain_reach",
           "is_place", "is_part", "uses_forms", "place_index", "part_index", "selector_kind", "family"]

# The part module's tensors: a weights file written before it existed lacks them, and loads with
# ``has_parts = False`` (grounding a part then says so).
PART_TENSORS = ("part_kernels", "part_bias")
CONTAIN_TENSORS = ("contain_kernels", "contain_bias")  # the container module's

class MLP(nn.Module):
    """A small perceptron ``d_in → hidden → … → 1`` with SiLU units, applied to the last axis."""

    def __init__(self, d_in: int, hidden: int, layers: int = 2, generator: torch.Generator | None = None):
        super().__init__()
        dims = [d_in] + [hidden] * layers + [1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:]):
            self.weights.append(nn.Parameter(torch.randn(a, b, generator=generator) / math.sqrt(a)))
            self.biases.append(nn.Parameter(torch.zeros(b)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(..., d_in) → (...)``: the network's output before any squashing."""
        n = len(self.weights)
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.to(x.dtype) + b.to(x.dtype)
            if k < n - 1:
                x = F.silu(x)
        return x.squeeze(-1)


class Forms(nn.Module):
    """The trained modules of the forms past the paper's grammar (see the module docstring).

    :param vocab: the vocabulary (its superlatives index the Select parameters).
    :param shape: the grid shape ``(W, H, L)``.
    :param seed: seeds the initial weights.
    """

    def __init__(self, vocab: Vocabulary | None = None, shape: tuple[int, int, int] = (16, 16, 4), seed: int = 0):
        super().__init__()
        self.vocab = vocab or vocabulary()
        self.shape = tuple(shape)
        W, H, L = self.shape
        g = torch.Generator().manual_seed(seed)
        S = len(self.vocab.superlatives)
        # between
        self.between_net = MLP(5, 64, 2, g)
        self.between_sharp = nn.Parameter(torch.tensor(math.log(2.0)))
        # negation: of a Shift, of a Between, of a place
        self.not_shift = MLP(2, 16, 2, g)
        self.not_between = MLP(2, 16, 2, g)
        self.not_place = MLP(2, 16, 2, g)
        # select: candidates, keys, gates
        self.cand = nn.Parameter(torch.tensor([math.log(10.0), 0.5]))  # log γ, θ
        self.directions = nn.Parameter(0.3 * torch.randn(S, 3, generator=g))
        self.metric = nn.Parameter(torch.zeros(S, 3))  # log m_d
        self.key_scale = nn.Parameter(0.3 * torch.randn(S, generator=g))
        self.rank_gate = nn.Parameter(torch.tensor([math.log(4.0), 0.5]))  # log β, τ
        self.size_gate = nn.Parameter(torch.tensor([math.log(4.0), 0.5]))  # log β_s, τ_s: some candidate behind
        # the two directions start at the table's axes (a row lies along one) plus noise; both are learned
        self.middle_dirs = nn.Parameter(0.3 * torch.eye(3)[:2] + 0.03 * torch.randn(2, 3, generator=g))
        self.middle_gate = MLP(6, 32, 2, g)
        # places
        self.regions = nn.Parameter(0.01 * torch.randn(len(PLACE_WORDS) + 1, W, H, generator=g))
        self.occupancy = nn.Parameter(torch.tensor([math.log(10.0), 0.5]))  # log γ, θ
        self.rest_kernel = nn.Parameter(0.01 * torch.randn(3, 3, 3, generator=g))
        self.rest_bias = nn.Parameter(torch.tensor(2.0))
        # parts of a whole: a kernel over offsets (|dx|, |dy| ≤ R, |dz| < L) per part selector and reach
        R, n = PART_REACH, len(PART_WORDS) * PART_REACH
        self.part_kernels = nn.Parameter(0.01 * torch.randn(n, 2 * R + 1, 2 * R + 1, 2 * L - 1, generator=g))
        self.part_bias = nn.Parameter(torch.full((n,), -2.0))
        self.has_parts = True
        # in a container with an extent: a kernel over the same offsets per reach of its inside
        self.contain_kernels = nn.Parameter(0.01 * torch.randn(R, 2 * R + 1, 2 * R + 1, 2 * L - 1, generator=g))
        self.contain_bias = nn.Parameter(torch.full((R,), -2.0))
        self.has_contain = True
        # the likelihood's Platt scaling ``(a, b)`` per family of forms (:data:`FAMILIES`; fitted after training)
        self.register_buffer("calibration", torch.tensor([[1.0, 0.0]] * len(FAMILIES)))
        xyz = torch.stack(torch.meshgrid(torch.arange(W), torch.arange(H), torch.arange(L), indexing="ij"), -1)
        self.register_buffer("coords", xyz.reshape(-1, 3).float(), persistent=False)
        self.register_buffer("scale_ref", torch.tensor([W, H, L], dtype=torch.float32) / 4.0, persistent=False)

    def calibration_of(self, refs) -> torch.Tensor:
        """The Platt scaling ``(a, b)`` for a program whose expressions are ``refs``: its family's
        (:func:`~.form_words.family`; the first family's when it uses no form)."""
        k = family(refs, self.vocab)
        return self.calibration[0 if k is None else k]

    def _coords(self, dtype) -> torch.Tensor:
        return self.coords.to(dtype)

    # --- between ----------------------------------------------------------------------------------
    def expected_cell(self, a: torch.Tensor, locate_scale: float) -> torch.Tensor:
        """``(B, n)`` attention map → ``(B, 3)`` expected cell under a sharpened Locate softmax."""
        w = torch.softmax(a * (locate_scale * self.between_sharp.exp().to(a.dtype)), dim=1)
        return w @ self._coords(a.dtype)

    def between(self, a_first: torch.Tensor, a_second: torch.Tensor, locate_scale: float) -> torch.Tensor:
        """``Between(A, B)``: ``(B, n)`` maps of the two references → ``(B, n)`` in ``[0, 1]``."""
        c = self._coords(a_first.dtype).unsqueeze(0)
        return self.between_at(c, self.expected_cell(a_first, locate_scale), self.expected_cell(a_second, locate_scale))

    def between_at(self, cells: torch.Tensor, mu_first: torch.Tensor, mu_second: torch.Tensor) -> torch.Tensor:
        """The Between network at ``cells`` ``(B or 1, m, 3)`` for references at ``mu_*`` ``(B, 3)``:
        ``(B, m)`` in ``[0, 1]``, both orders averaged."""
        both = self.between_net(self._frame(cells, mu_first, mu_second)) \
            + self.between_net(self._frame(cells, mu_second, mu_first))
        return torch.sigmoid(0.5 * both)

    @staticmethod
    def _frame(cells: torch.Tensor, mu_a: torch.Tensor, mu_b: torch.Tensor) -> torch.Tensor:
        r"""Each cell in the references' frame: ``(λ, e, ℓ/8, z − z_a, z − z_b)`` with ``v`` the
        horizontal vector from A to B, ``ℓ = ‖v‖`` (cells), ``λ = (t − a)·v / ℓ²`` the position along
        it and ``e = |(t − a) × v| / ℓ`` the distance across it (cells)."""
        w = cells - mu_a.unsqueeze(1)  # (B, m, 3)
        v = (mu_b - mu_a)[:, :2].unsqueeze(1)  # (B, 1, 2)
        l2 = (v ** 2).sum(-1) + 1e-4
        lam = (w[..., :2] * v).sum(-1) / l2
        across = (w[..., 0] * v[..., 1] - w[..., 1] * v[..., 0]).abs() / l2.sqrt()
        length = l2.sqrt().expand_as(lam) / 8.0
        dz_b = cells[..., 2] - mu_b[:, 2].unsqueeze(1)
        return torch.stack([lam, across, length, w[..., 2], dz_b], -1)

    # --- negation -----------------------------------------------------------------------------------
    def negate(self, s: torch.Tensor, kind: str = "shift") -> torch.Tensor:
        """``Not(s)`` for a relation map ``s`` ``(B, n)`` (``kind``: shift, between, place, part or
        contain — a region map, negated as a place's) → ``[0, 1]``."""
        net = {"shift": self.not_shift, "between": self.not_between, "place": self.not_place,
               "part": self.not_place, "contain": self.not_place}[kind]
        top = s.max(dim=1, keepdim=True).values
        feats = torch.stack([s, s / (top + 1e-3)], -1)
        return torch.sigmoid(net(feats))

    # --- select ---------------------------------------------------------------------------------------
    def candidates(self, a: torch.Tensor) -> torch.Tensor:
        """``ã = relu(tanh(γ (a − θ)))``: how much each cell is a candidate of the selection —
        exactly 0 below ``θ``, so the many weak cells never add up to a count."""
        gamma, theta = self.cand[0].exp().to(a.dtype), self.cand[1].to(a.dtype)
        return torch.relu(torch.tanh(gamma * (a - theta)))

    def keys(self, word: torch.Tensor, kind: str, a: torch.Tensor, reference: torch.Tensor | None = None,
             big: torch.Tensor | None = None, locate_scale: float = 1.0) -> torch.Tensor:
        """Per cell the learned key of the superlative ``word`` ``(B,)``: ``(B, n)``."""
        c = self._coords(a.dtype)
        if kind == "size":
            return self.key_scale[word].to(a.dtype).unsqueeze(1) * 10.0 * big
        if kind == "distance" and reference is not None:
            mu = self.expected_cell(reference, locate_scale)  # (B, 3)
            m = self.metric[word].exp().to(a.dtype)  # (B, 3)
            d2 = (((c.unsqueeze(0) - mu.unsqueeze(1)) ** 2) * m.unsqueeze(1)).sum(-1)
            return self.key_scale[word].to(a.dtype).unsqueeze(1) * 10.0 * d2
        return torch.einsum("nd,bd->bn", c, 10.0 * self.directions[word].to(a.dtype))

    @staticmethod
    def _counts(cand: torch.Tensor, key: torch.Tensor, distinct: bool = False,
                k: int = TOP_K) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Soft counts of the candidates ahead of (larger key) and behind every cell, and the
        candidates' key spread (weighted variance), over the ``k`` strongest candidate cells.

        ``distinct``: count distinct keys, as a rank does (ties share a rank): each candidate
        weighs ``1 / m_c`` with ``m_c = Σ_c' ã_c' s(k_c − k_c')`` and the soft equality
        ``s(x) = 4 σ(x) σ(−x)``; the cell's own tie group (which ``σ(0)`` would count half) is
        taken out, ``½ Σ_c ã_c s(k_c − k_t) / m_c``."""
        k = min(k, cand.shape[1])
        top, idx = cand.topk(k, dim=1)  # (B, k)
        kk = key.gather(1, idx)  # (B, k)
        if distinct:
            pair = kk.unsqueeze(2) - kk.unsqueeze(1)
            mult = (top.unsqueeze(1) * 4.0 * torch.sigmoid(pair) * torch.sigmoid(-pair)).sum(-1)  # (B, k)
            weight = top / mult.clamp(min=1.0)  # a lone candidate weighs its own ã, a tie of two ½ each
        else:
            weight = top
        diff = kk.unsqueeze(1) - key.unsqueeze(2)  # (B, n, k): k_c − k_t
        ahead = (weight.unsqueeze(1) * torch.sigmoid(diff)).sum(-1)
        behind = (weight.unsqueeze(1) * torch.sigmoid(-diff)).sum(-1)
        if distinct:
            own = 0.5 * (weight.unsqueeze(1) * 4.0 * torch.sigmoid(diff) * torch.sigmoid(-diff)).sum(-1)
        else:
            own = torch.zeros_like(cand).scatter(1, idx, 0.5 * top)  # a candidate's σ(0) with itself
        tot = top.sum(1, keepdim=True) + 1e-6
        mean = (top * kk).sum(1, keepdim=True) / tot
        var = (top * (kk - mean) ** 2).sum(1) / tot.squeeze(1)
        return ahead - own, behind - own, var

    def select(self, a: torch.Tensor, kind: str, word: torch.Tensor, rank: torch.Tensor,
               reference: torch.Tensor | None = None, big: torch.Tensor | None = None,
               locate_scale: float = 1.0) -> torch.Tensor:
        """``Select[word, rank](a)``: ``(B, n)`` candidate map → ``(B, n)``, ``a`` times a learned gate."""
        cand = self.candidates(a)
        if kind == "middle":
            feats = []
            spreads = []
            for u in self.middle_dirs:
                key = self._coords(a.dtype) @ (10.0 * u.to(a.dtype))
                ahead, behind, var = self._counts(cand, key.unsqueeze(0).expand_as(a))
                feats += [ahead - behind, ahead + behind]
                spreads.append(var)
            spread = (spreads[0] - spreads[1]) / (spreads[0] + spreads[1] + 1e-3)
            feats += [spread.unsqueeze(1).expand_as(a), (cand.sum(1, keepdim=True) / 10.0).expand_as(a)]
            gate = torch.sigmoid(self.middle_gate(torch.stack(feats, -1)))
            return a * gate
        key = self.keys(word, kind, a, reference, big, locate_scale)
        ahead, behind, _ = self._counts(cand, key, distinct=True)
        d = ahead - (rank.to(a.dtype) - 1.0).unsqueeze(1)
        beta, tau = self.rank_gate[0].exp().to(a.dtype), self.rank_gate[1].to(a.dtype)
        out = a * torch.sigmoid(beta * (tau - d.abs()))
        if kind == "size":  # big (small) *when the others are not*: some candidate has a smaller key
            beta_s, tau_s = self.size_gate[0].exp().to(a.dtype), self.size_gate[1].to(a.dtype)
            out = out * torch.sigmoid(beta_s * (behind - tau_s))
        return out

    def exactly(self, a: torch.Tensor, n: int, locate_scale: float, null: float) -> torch.Tensor:
        """``κ`` ``(B, 1)``: whether exactly ``n`` candidates of the map ``a`` ``(B, n_cells)`` fit — the
        ``n``-th from the left is the first from the right (module docstring)."""
        B = a.shape[0]
        sups = self.vocab.superlative_names

        def located(word: str, rank: int) -> torch.Tensor:
            m = self.select(a, "axis", torch.full((B,), sups.index(word), dtype=torch.long),
                            torch.full((B,), rank, dtype=torch.long), locate_scale=locate_scale)
            logits = torch.cat([locate_scale * m, torch.full_like(m[:, :1], null)], dim=1)
            return torch.softmax(logits, dim=1)[:, :-1]

        return (located("leftmost", n) * located("rightmost", 1)).sum(1, keepdim=True)

    # --- places -----------------------------------------------------------------------------------------
    def place(self, index: torch.Tensor) -> torch.Tensor:
        """The learned region of each place index ``(B,)``: ``(B, n)`` in ``[0, 1]``, any layer."""
        W, H, L = self.shape
        r = torch.sigmoid(self.regions[index])  # (B, W, H)
        return r.unsqueeze(-1).expand(-1, W, H, L).reshape(index.shape[0], -1)

    def on_place(self, region: torch.Tensor, objects: torch.Tensor) -> torch.Tensor:
        """The cells of ``region`` ``(B, n)`` where an object rests on the table: the region times
        ``σ(b + K ⊗ occupancy)`` with ``occupancy = σ(γ (Detect[object] − θ))`` ``(B, n)``."""
        W, H, L = self.shape
        gamma, theta = self.occupancy[0].exp().to(objects.dtype), self.occupancy[1].to(objects.dtype)
        occ = torch.sigmoid(gamma * (objects - theta)).reshape(-1, 1, W, H, L)
        k = self.rest_kernel.to(objects.dtype).view(1, 1, 3, 3, 3)
        below = F.conv3d(occ, k, padding=1).reshape(objects.shape[0], -1)
        return region * torch.sigmoid(self.rest_bias.to(objects.dtype) + 10.0 * below)

    # --- parts of a whole ---------------------------------------------------------------------------------
    def part(self, whole: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """The part ``index`` ``(B,)`` (:func:`~.form_words.part_index`: selector and reach) of the
        whole whose attention map is ``whole`` ``(B, n)``: ``σ(b + K ⊗ a)`` ``(B, n)`` in ``[0, 1]``, the
        kernel indexed by the offset ``d = t − w`` from a whole's cell ``w`` to a part's cell ``t``
        (:mod:`.modules`' Shift convention)."""
        return self._region(self.part_kernels, self.part_bias, whole, index)

    def contain(self, container: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
        """In the container whose attention map is ``container`` ``(B, n)``, of inside reach ``reach``
        ``(B,)`` (cells, 1..3: :func:`~.semantics.container_reach`): ``σ(b_ρ + K_ρ ⊗ a)`` ``(B, n)`` in
        ``[0, 1]``, the kernel indexed by the offset ``d = t − c`` from a container's cell ``c``."""
        return self._region(self.contain_kernels, self.contain_bias, container, reach - 1)

    def _region(self, kernels: torch.Tensor, bias: torch.Tensor, a: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """``σ(b_i + 10 K_i ⊗ a)`` per row of ``a`` ``(B, n)`` with kernel ``index`` ``(B,)``."""
        W, H, L = self.shape
        B = a.shape[0]
        R = (kernels.shape[1] - 1) // 2
        k = kernels[index].to(a.dtype).flip(1, 2, 3).unsqueeze(1)  # conv3d correlates
        y = F.conv3d(a.reshape(1, B, W, H, L), k, padding=(R, R, L - 1), groups=B).reshape(B, -1)
        return torch.sigmoid(bias[index].to(a.dtype).unsqueeze(1) + 10.0 * y)
