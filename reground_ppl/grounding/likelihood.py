r"""The grounding likelihood ``log p(g | c, i)`` — the reasoning layer's factor (paper §4, Eq. 11–12).

Given a scene, a program (the parsed instruction ``i``) and a batch of label configurations ``c``
(one noun index per anchor), :class:`GroundingLikelihood` returns for each configuration the
log-probability that the instruction is *grounded*: every referring expression — the targets, the
place references and every nested reference — resolves to exactly one anchor.

For an expression ``r`` the grounder's Locate gives a distribution over the cells and the null class;
its largest cell probability ``q_r = max_cells softmax(α·A_r, β)`` is near 1 when exactly one cell
matches, about ``1/k`` when ``k`` cells match equally well (the definite article's uniqueness
presupposition fails) and near 0 when nothing matches (the null class or the empty cells win).
With ``s = Σ_r log q_r`` and ``z = logit(e^s)``, Platt scaling fitted on held-out positive, absent
and ambiguous worlds (:mod:`~reground_ppl.grounding.train`) gives

.. math::  \log p(g \mid c, i) = \max\bigl(\log σ(a z + b),\ \log 10^{-6}\bigr),

floored so that a posterior stays defined. ``"it"`` (the held object) contributes no factor.

**Fast path.** A configuration changes only the category channel of each anchor, and the modules
are local: Detect and And act per cell, and Shift is linear before its relu. So a scene is
compiled once — per Detect word ``w`` and occupied cell ``m`` the base pre-activation
``w·u_m + b`` (``u_m`` the label-free union vector of the anchors in ``m``) and a table
``T_w[l, m] = w_l (1 − u_{m,l})`` — and a configuration then costs a table look-up per anchor
(adding each *distinct* label of a shared cell once: grid.py's union semantics). Empty cells have
the constant ``relu(b)``. Where some Detect of an expression has ``b ≤ 0`` its attention is exactly 0
on every empty cell, so only the ``M`` occupied cells matter; a Shift from a map ``a`` that is constant
(``a_0``) on empty cells is then

.. math:: (K ⊗ a)(c_m) = a_0 \, Σ_{c'} K(c_m − c') + Σ_{m'} (a_{m'} − a_0) K(c_m − c_{m'}),

a ``(B, M) × (M, M)`` product. Expressions without that zero fall back to exact per-configuration
maps over all cells (never to a full 155-channel grid pass).

**No object stands in a relation to itself.** In the enumeration over labellings, a candidate
referent at an occupied cell ``m`` that holds exactly one anchor ``i`` (``e_m = 1``) is that
anchor; under a configuration the reference ``r`` is ``i`` with its Locate probability

.. math:: π_m = \frac{e^{α a_{r,m}}}{Σ_{m'} e^{α a_{r,m'}} + n_\varnothing e^{α a_{r,0}} + e^{β}}

(``n_∅`` empty cells at the background ``a_{r,0}``, ``β`` the null logit). Every relation map
from ``r`` — the Shift ``y_m`` above, a Between, a negation, the candidates of closest / farthest
from ``r`` — is multiplied at ``m`` by ``D_m = 1 − e_m π_m``, the probability that the reference is
another object (:func:`~.modules.distinct_gate`): the reference distribution of candidate ``i``
excludes ``i``. ``D = 1`` off the lone anchors' cells, so a relation map stays constant on the
empty cells and the ``(M, M)`` product is untouched. :meth:`log_prob_plain` runs the executor with
the same mask, so the two paths agree. :meth:`GroundingLikelihood.log_prob_plain`
is the reference: one full grid and executor pass per configuration.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..anchoring.scene import Scene
from ..errors import Errors, GridError, ProgramError
from ..language.program import Program, Ref, referent_slots
from .executor import Grounder, _relation_kind, program_refs
from .forms import contain_reach, is_part, is_place, part_index, place_index, scored, selector_kind
from .grid import encode_scene, grids
from .modules import distinct_gate, shift_conv

__all__ = ["GroundingLikelihood", "LOG_FLOOR", "resolution_feature", "calibrated_log_prob", "log_q_dense"]

LOG_FLOOR = math.log(1e-6)


# --- the shared arithmetic --------------------------------------------------------------------


def log_q_dense(logits: torch.Tensor) -> torch.Tensor:
    """``log max_cells softmax(logits)`` for Locate logits ``(B, n_cells + 1)`` (last = null),
    computed as ``−softplus(lse(others) − max)`` so that it stays accurate when ``q → 1``."""
    cells = logits[:, :-1]
    top, arg = cells.max(dim=1)
    others = logits.scatter(1, arg.unsqueeze(1), float("-inf"))
    return -F.softplus(torch.logsumexp(others, dim=1) - top)


def resolution_feature(log_q: torch.Tensor) -> torch.Tensor:
    """``z = logit(Π_r q_r)`` from ``log q`` of shape ``(B, R)``."""
    s = log_q.sum(dim=1).clamp(max=0.0)
    return s - torch.log(-torch.expm1(s))


def calibrated_log_prob(z: torch.Tensor, calibration: torch.Tensor) -> torch.Tensor:
    """Platt scaling ``log σ(a z + b)``, floored at ``log 1e-6``."""
    a, b = calibration[0].to(z.dtype), calibration[1].to(z.dtype)
    out = F.logsigmoid(a * z + b)
    return torch.nan_to_num(out, nan=LOG_FLOOR).clamp(min=LOG_FLOOR)


# --- compiled scene ------------------------------------------------------------------------------


@dataclass
class _Sparse:
    """A map known on the ``M`` occupied cells plus one value shared by all empty cells."""

    occ: torch.Tensor  # (B, M)
    bg: torch.Tensor  # (B,)


@dataclass
class _Dense:
    full: torch.Tensor  # (B, n_cells)


class GroundingLikelihood:
    """``log p(g | c, i)`` for batches of label configurations of one scene and one program.

    :param grounder: a trained :class:`~reground_ppl.grounding.executor.Grounder` (its weights are
        read once, here).
    :param scene: the anchors; ``configs`` columns follow ``scene.anchors``.
    :param program: the instruction's program (validated: an unknown word → ProgramError).
    :param held: the anchor "it" names (default ``scene.held``); it contributes no factor.
    :param dtype: arithmetic precision (``torch.float32``; ``float64`` for reference comparisons).
    :param chunk: configurations per internal batch of the fast path (memory stays bounded).
    """

    def __init__(self, grounder: Grounder, scene: Scene, program: Program, held: str | None = None,
                 dtype: torch.dtype = torch.float32, chunk: int = 65536, plain_chunk: int = 32):
        program.validate(grounder.vocab)
        self.grounder = grounder
        self.scene = scene
        self.program = program
        self.held = held if held is not None else scene.held
        if self.held is not None:
            scene.anchor(self.held)  # SceneError if it names no anchor
        self.dtype = dtype
        self.chunk = int(chunk)
        self.plain_chunk = int(plain_chunk)
        self.enc = encode_scene(scene, grounder.spec, grounder.vocab)
        self.refs = program_refs(program)
        self.counted = [ok for r in self.refs for ok in scored(r, grounder.vocab)]  # places: no factor
        self.n_nouns = len(grounder.vocab.nouns)
        self._compile()

    @property
    def expressions(self) -> list:
        """Every referring expression, nested ones included, in walk order (outermost first, step
        by step): the order of the columns of :meth:`occupied_mass` and of the list
        :meth:`referent_probabilities` returns."""
        return [e for r in self.refs for e in r.walk()]

    @property
    def top_slots(self) -> list[int]:
        """The walk-order position of each top-level expression of :attr:`refs` — of its referent:
        for a part of a whole ("the back compartment of the caddy") its whole's."""
        return referent_slots(self.refs)

    @property
    def n_anchors(self) -> int:
        """The number of anchors of the scene."""
        return self.enc.n_anchors

    # --- compilation (once per scene × program) ---------------------------------------------
    def _compile(self) -> None:
        g, dt = self.grounder, self.dtype
        spec = self.enc.spec
        W, H, L = spec.shape
        self.n_cells = spec.n_cells
        cells = self.enc.cells
        uniq, inverse = torch.unique(cells, sorted=True, return_inverse=True)
        self.occupied = uniq  # (M,) flat cell indices
        self.cell_of_anchor = inverse  # (N,) → 0..M-1
        M, N = len(uniq), len(cells)
        self.M = M
        self.n_empty = self.n_cells - M
        C = self.enc.attributes.shape[1] if N else g.vocab.n_channels
        union = torch.zeros(M, C, dtype=torch.float64)
        if N:
            union.scatter_reduce_(0, inverse.view(N, 1).expand(N, C), self.enc.attributes.double(),
                                  reduce="amax", include_self=True)
        self.union = union
        # earlier anchors of the same cell: a label counts once per cell (multi-hot union)
        self.same_cell_pairs = [(i, j) for j in range(N) for i in range(j) if int(cells[i]) == int(cells[j])]
        self.shared = bool(self.same_cell_pairs)
        self._cell_order = torch.argsort(inverse)  # anchor of each occupied cell (one a cell)
        # e: the cells of exactly one anchor, where no object stands in a relation to itself
        self.alone_full = self.enc.alone().to(self.dtype)  # (n_cells,)
        self.alone_occ = self.alone_full[uniq]  # (M,)
        # offsets between cells, as flat kernel indices
        coords = torch.stack(torch.meshgrid(torch.arange(W), torch.arange(H), torch.arange(L), indexing="ij"), -1).view(-1, 3)
        occ_xyz = coords[uniq]  # (M, 3)
        dims = torch.tensor([2 * W + 1, 2 * H + 1, 2 * L + 1])
        pad = torch.tensor([W, H, L])

        def kflat(d: torch.Tensor) -> torch.Tensor:  # offsets (..., 3) → flat kernel index
            k = d + pad
            return (k[..., 0] * dims[1] + k[..., 1]) * dims[2] + k[..., 2]

        # K[c_m − c_{m'}]: output at occupied m from source m'
        self._idx_mm = kflat(occ_xyz.view(M, 1, 3) - occ_xyz.view(1, M, 3))  # (M, M)
        # K[c_m − c'] for every grid cell c' (sum → the empty-cell background's contribution)
        self._idx_m_all = kflat(occ_xyz.view(M, 1, 3) - coords.view(1, -1, 3))  # (M, n_cells)
        # K[c − c_{m'}]: output at any cell c from source m'
        self._idx_all_m = kflat(coords.view(-1, 1, 3) - occ_xyz.view(1, M, 3))  # (n_cells, M)
        self._detect_cache: dict[tuple[str, int], tuple[torch.Tensor, torch.Tensor, float]] = {}
        self._shift_cache: dict[int, dict[str, torch.Tensor]] = {}
        with torch.no_grad():
            self.scale = math.exp(float(g.locate.log_scale))
            self.null = float(g.locate.null_logit)
            self.calibration = g.calibration_for(self.program).detach().to(dt).clone()
            self._plan = [self._compile_ref(r) for r in self.refs]

    def _detect(self, bank: str, word: int):
        key = (bank, word)
        if key not in self._detect_cache:
            det = getattr(self.grounder, bank)
            w = det.weight[word].detach().double()
            b = float(det.bias[word].detach())
            base = (self.union @ w + b).to(self.dtype)  # (M,)
            nouns = w[: self.n_nouns]
            table = (nouns.view(-1, 1) * (1.0 - self.union[:, : self.n_nouns].T)).to(self.dtype)  # (n_nouns, M)
            self._detect_cache[key] = (base, table, max(b, 0.0))
        return key

    def _shift(self, prep: int) -> dict[str, torch.Tensor]:
        if prep not in self._shift_cache:
            K = self.grounder.shifts.kernel[prep].detach().to(self.dtype)
            flat = K.reshape(-1)
            self._shift_cache[prep] = {
                "kernel": K,
                "mm": flat[self._idx_mm],  # (M, M)
                "m_sum": flat[self._idx_m_all].sum(dim=1),  # (M,)
                "all_m": flat[self._idx_all_m],  # (n_cells, M)
                "all_sum": None,  # Σ_{c'} K[c − c'] for every c, lazily
            }
        return self._shift_cache[prep]

    def _compile_ref(self, ref: Ref) -> dict:
        v = self.grounder.vocab
        if is_place(ref, v):  # a place of the table: a learned region (forms.py), not a referent
            return {"place": place_index(ref), "forms": True}
        if is_part(ref):  # a part of a whole: a learned region of the whole's map (forms.py)
            try:
                index = part_index(ref, self.grounder.vocab)
            except ValueError as exc:
                raise ProgramError(Errors.N027.format(reason=exc)) from None
            return {"part": index, "whole": self._compile_ref(ref.part_of), "forms": True}
        words = [self._detect("nouns", v.noun_names.index(ref.noun))]
        words += [self._detect("adjectives", v.adjective_names.index(a)) for a in ref.adjectives]
        relations, forms = [], []
        for r in ref.relations:
            kind = _relation_kind(r, v)
            if kind.endswith("between"):
                forms.append((kind, self._compile_ref(r.object), self._compile_ref(r.second)))
                continue
            p = v.preposition_names.index(r.preposition)
            if kind == "shift":
                relations.append((p, self._compile_ref(r.object)))
            elif kind.endswith("contain"):  # in a container with an extent: its reach, not a Shift
                forms.append((kind, self._compile_ref(r.object), contain_reach(r, v)))
                continue
            else:
                forms.append((kind, self._compile_ref(r.object), p))
            if not kind.endswith(("place", "part")):
                self._shift(p)
        selector = None
        if ref.selector is not None:
            sref = ref.selector.reference
            selector = (selector_kind(ref.selector.word, v), v.superlative_names.index(ref.selector.word),
                        ref.selector.rank, None if sref is None else self._compile_ref(sref))
        bg = 1.0
        for key in words:
            bg *= self._detect_cache[key][2]
        if forms or selector is not None:
            # the forms' modules act on whole maps: this expression is evaluated densely; its
            # relations keep their order (walk order of the nested Locates)
            order = []
            for r in ref.relations:
                kind = _relation_kind(r, v)
                order.append(relations.pop(0) + ("shift",) if kind == "shift" else forms.pop(0))
            return {"words": words, "order": order, "selector": selector, "bg": bg, "forms": True, "count": ref.count,
                    "object": self._detect("nouns", v.noun_names.index("object")),
                    "big": self._detect("adjectives", v.adjective_names.index("big"))}
        # sparse: the map is exactly 0 on empty cells (some relu(b) = 0), or constant (no relations)
        sparse = bg == 0.0 or not relations
        return {"words": words, "relations": relations, "bg": bg, "sparse": sparse}

    # --- evaluation ---------------------------------------------------------------------------
    def _check(self, configs: torch.Tensor) -> torch.Tensor:
        if not isinstance(configs, torch.Tensor) or configs.dim() != 2 or configs.shape[1] != self.n_anchors:
            shape = tuple(configs.shape) if isinstance(configs, torch.Tensor) else type(configs).__name__
            raise GridError(Errors.G002.format(n=self.n_anchors, got=shape))
        if configs.dtype not in (torch.int64, torch.int32, torch.int16, torch.uint8):
            raise GridError(Errors.G003.format(dtype=configs.dtype))
        configs = configs.long()
        if configs.numel() and (int(configs.min()) < 0 or int(configs.max()) >= self.n_nouns):
            raise GridError(Errors.G004.format(high=self.n_nouns - 1))
        return configs

    def log_prob(self, configs: torch.LongTensor) -> torch.Tensor:
        """``(B,)`` log p(g | c, i), fast path (see the module docstring)."""
        configs = self._check(configs)
        out = [self._fast_chunk(configs[s:s + self.chunk]) for s in range(0, configs.shape[0], self.chunk)]
        return torch.cat(out) if out else torch.zeros(0, dtype=self.dtype)

    def log_prob_plain(self, configs: torch.LongTensor) -> torch.Tensor:
        """``(B,)`` log p(g | c, i): one full grid + executor pass per configuration (reference)."""
        configs = self._check(configs)
        g = self.grounder if self.dtype == torch.float32 else copy.deepcopy(self.grounder).to(self.dtype)
        out = []
        with torch.no_grad():
            for s in range(0, configs.shape[0], self.plain_chunk):
                x = grids(self.enc, configs[s:s + self.plain_chunk]).to(self.dtype)
                logits = [lg for tree in g.execute(self.program, x, self.alone_full) for lg in tree]
                log_q = torch.stack([log_q_dense(lg) if ok else torch.zeros(lg.shape[0], dtype=lg.dtype)
                                     for lg, ok in zip(logits, self.counted)], dim=1)
                out.append(calibrated_log_prob(resolution_feature(log_q), g.calibration_for(self.program)))
        return torch.cat(out) if out else torch.zeros(0, dtype=self.dtype)

    def log_q(self, configs: torch.LongTensor) -> torch.Tensor:
        """``(B, R)`` uncalibrated ``log q_r`` of every expression (walk order), fast path."""
        configs = self._check(configs)
        with torch.no_grad():
            return torch.cat([self._log_q_chunk(configs[s:s + self.chunk]) for s in range(0, configs.shape[0], self.chunk)])

    def referent_probabilities(self, configs: torch.LongTensor) -> list[torch.Tensor]:
        r"""Per expression (walk order), ``(B, M)``: which occupied cell the expression refers to
        under each configuration — its Locate softmax restricted to the occupied cells,
        :math:`\pi_m = e^{\alpha A_m} / \sum_{m'} e^{\alpha A_{m'}}` (two equally good cells get
        one half each). Columns follow :attr:`occupied`; :attr:`cell_of_anchor` maps anchors to them."""
        out: list[list[torch.Tensor]] = []
        for maps in self._maps_by_chunk(configs):
            out.append([torch.softmax(self.scale * (m.occ if isinstance(m, _Sparse) else m.full[:, self.occupied])
                                      .to(torch.float64), dim=1) for m in maps])
        return [torch.cat([chunk[r] for chunk in out]) for r in range(len(out[0]))] if out else []

    def _maps_by_chunk(self, configs: torch.LongTensor):
        """Yield, chunk by chunk of ``configs``, every expression's Locate map in walk order."""
        configs = self._check(configs)
        for s in range(0, configs.shape[0], self.chunk):
            part = configs[s:s + self.chunk]
            maps: dict = {}
            with torch.no_grad():  # maps without a graph: the consumers only read them
                ctx = {"configs": part, "keep": self._keep(part), "B": part.shape[0], "detect": {}, "maps": maps}
                log_qs: list = []
                for plan in self._plan:
                    self._eval_ref(plan, ctx, log_qs)
            yield [maps[k] for k in sorted(maps)]

    def occupied_mass(self, configs: torch.LongTensor) -> torch.Tensor:
        """``(B, R)``: per expression, the Locate mass on occupied cells — near 1 when some anchor
        (or several, equally) fits, near 0 when the null class or the empty cells win (no referent)."""
        rows = []
        for maps in self._maps_by_chunk(configs):
            cols = []
            for m in maps:
                null = self._null(m).unsqueeze(1)
                if isinstance(m, _Dense):
                    logits = self.scale * m.full
                    occ = logits[:, self.occupied]
                    lse_all = torch.logsumexp(torch.cat([logits, null], dim=1), dim=1)
                else:
                    occ = self.scale * m.occ
                    parts = [occ, null]
                    if self.n_empty:
                        parts.append((self.scale * m.bg + math.log(self.n_empty)).unsqueeze(1))
                    lse_all = torch.logsumexp(torch.cat(parts, dim=1), dim=1)
                cols.append(torch.exp(torch.logsumexp(occ, dim=1) - lse_all))
            rows.append(torch.stack(cols, dim=1))
        return torch.cat(rows)

    def _fast_chunk(self, configs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return calibrated_log_prob(resolution_feature(self._log_q_chunk(configs)), self.calibration)

    def _keep(self, configs: torch.Tensor) -> torch.Tensor | None:
        """``(B, N)`` 0 where an anchor's label is already present in its cell (the union adds it once)."""
        if not self.shared:
            return None
        keep = torch.ones(configs.shape[0], self.n_anchors, dtype=self.dtype)
        for i, j in self.same_cell_pairs:
            keep[:, j] *= (configs[:, i] != configs[:, j]).to(self.dtype)
        return keep

    def _log_q_chunk(self, configs: torch.Tensor) -> torch.Tensor:
        ctx = {"configs": configs, "keep": self._keep(configs), "B": configs.shape[0], "detect": {}}
        log_qs: list[torch.Tensor] = []
        for plan in self._plan:
            self._eval_ref(plan, ctx, log_qs)
        return torch.stack(log_qs, dim=1)

    def _detect_occ(self, key, ctx) -> torch.Tensor:
        """``relu`` of a Detect word at the occupied cells: ``(B, M)``."""
        if key not in ctx["detect"]:
            base, table, _ = self._detect_cache[key]
            configs, B = ctx["configs"], ctx["B"]
            if self.n_anchors == 0:
                pre = base.expand(B, 0)
            else:
                look = table[configs, self.cell_of_anchor.view(1, -1)]  # (B, N)
                if ctx["keep"] is not None:
                    look = look * ctx["keep"]
                    pre = base.expand(B, -1).index_add(1, self.cell_of_anchor, look)
                else:  # one anchor a cell: a permutation
                    pre = base + look[:, self._cell_order]
            ctx["detect"][key] = torch.relu(pre)
        return ctx["detect"][key]

    def _eval_ref(self, plan: dict, ctx: dict, log_qs: list) -> _Sparse | _Dense:
        """Evaluate an expression tree; append ``log q`` of each expression (walk order)."""
        if plan.get("forms"):
            return self._eval_forms(plan, ctx, log_qs)
        B = ctx["B"]
        occ = None
        for key in plan["words"]:
            d = self._detect_occ(key, ctx)
            occ = d if occ is None else occ * d
        bg = torch.full((B,), plan["bg"], dtype=self.dtype)
        slot = len(log_qs)
        log_qs.append(None)  # this expression's own log q comes first (walk order)
        subs = []
        for prep, sub_plan in plan["relations"]:
            sub = self._eval_ref(sub_plan, ctx, log_qs)
            subs.append((prep, self._as_input(sub)))
        if plan["sparse"]:
            for prep, probs in subs:
                occ = occ * self._shift_at_occupied(prep, probs) * self._distinct_occ(probs)
            if subs:
                bg = torch.zeros(B, dtype=self.dtype)
            out: _Sparse | _Dense = _Sparse(occ, bg)
        else:
            full = torch.full((B, self.n_cells), plan["bg"], dtype=self.dtype)
            full[:, self.occupied] = occ
            for prep, probs in subs:
                full = full * self._shift_full(prep, probs)
                full[:, self.occupied] *= self._distinct_occ(probs)
            out = _Dense(full)
        log_qs[slot] = self._log_q(out)
        if "maps" in ctx:  # referent_probabilities: keep this expression's map (walk order)
            ctx["maps"][slot] = out
        return out

    def _dense(self, m: _Sparse | _Dense) -> torch.Tensor:
        """A map over every cell ``(B, n_cells)``."""
        if isinstance(m, _Dense):
            return m.full
        full = m.bg.unsqueeze(1).expand(-1, self.n_cells).clone()
        full[:, self.occupied] = m.occ
        return full

    def _dense_word(self, key, ctx) -> torch.Tensor:
        """One Detect word's map over every cell (``relu(b)`` off the occupied ones)."""
        return self._dense(_Sparse(self._detect_occ(key, ctx), torch.full((ctx["B"],), self._detect_cache[key][2],
                                                                          dtype=self.dtype)))

    def _eval_forms(self, plan: dict, ctx: dict, log_qs: list) -> _Dense:
        """An expression with a form past the paper's grammar (:mod:`.forms`), over every cell —
        the executor's arithmetic on the same maps."""
        B = ctx["B"]
        forms = self.grounder.forms
        slot = len(log_qs)
        log_qs.append(None)
        if "place" in plan:
            out = _Dense(forms.place(torch.full((B,), plan["place"], dtype=torch.long)).to(self.dtype))
            log_qs[slot] = torch.zeros(B, dtype=self.dtype)  # a region, not a referent: no factor
            if "maps" in ctx:
                ctx["maps"][slot] = out
            return out
        if "part" in plan:
            if not getattr(forms, "has_parts", True):
                raise ProgramError(Errors.N028.format(module="part"))
            whole = self._dense(self._eval_ref(plan["whole"], ctx, log_qs))
            out = _Dense(forms.part(whole, torch.full((B,), plan["part"], dtype=torch.long)).to(self.dtype))
            log_qs[slot] = torch.zeros(B, dtype=self.dtype)  # a region, not a referent: no factor
            if "maps" in ctx:
                ctx["maps"][slot] = out
            return out
        occ = None
        for key in plan["words"]:
            d = self._detect_occ(key, ctx)
            occ = d if occ is None else occ * d
        full = self._dense(_Sparse(occ, torch.full((B,), plan["bg"], dtype=self.dtype)))
        scale = self.scale
        for entry in plan["order"]:
            if entry[-1] == "shift":
                prep, sub_plan, _ = entry
                probs = self._as_input(self._eval_ref(sub_plan, ctx, log_qs))
                s = self._shift_full(prep, probs)
                s[:, self.occupied] *= self._distinct_occ(probs)
            else:
                kind, sub_plan, extra = entry
                negated = kind.startswith("not-")
                base = kind[4:] if negated else kind
                sub = self._dense(self._eval_ref(sub_plan, ctx, log_qs))
                gate = None if base in ("place", "part") else self._distinct(sub)
                if base == "between":
                    second = self._dense(self._eval_ref(extra, ctx, log_qs))
                    s = forms.between(sub, second, scale)
                    gate = gate * self._distinct(second)
                elif base == "place":
                    s = forms.on_place(sub, self._dense_word(plan["object"], ctx))
                elif base == "part":
                    s = sub  # in / on a part: within its cells
                elif base == "contain":  # in a container with an extent: within its footprint
                    if not getattr(forms, "has_contain", True):
                        raise ProgramError(Errors.N028.format(module="container"))
                    s = forms.contain(sub, torch.full((B,), extra, dtype=torch.long))
                else:
                    s = self._shift_full(extra, ("dense", sub))
                if negated:  # Not reads the relation map as trained; then the candidate is not the reference
                    s = forms.negate(s, base)
                if gate is not None:  # the candidate is not its own reference
                    s = s * gate
            full = full * s.to(self.dtype)
        if plan["selector"] is not None:
            kind, word, rank, sub_plan = plan["selector"]
            pref = None if sub_plan is None else self._dense(self._eval_ref(sub_plan, ctx, log_qs))
            if pref is not None:  # "the mug closest to the red mug" is another mug
                full = full * self._distinct(pref)
            big = self._dense_word(plan["big"], ctx) if kind == "size" else None
            candidates = full
            full = forms.select(full, kind, torch.full((B,), word, dtype=torch.long),
                                torch.full((B,), rank, dtype=torch.long), pref, big, scale).to(self.dtype)
            if plan["count"] is not None:  # one of exactly n (an expanded count)
                full = full * forms.exactly(candidates, plan["count"], scale, self.null).to(self.dtype)
        out = _Dense(full)
        log_qs[slot] = self._log_q(out)
        if "maps" in ctx:
            ctx["maps"][slot] = out
        return out

    def _distinct(self, reference: torch.Tensor) -> torch.Tensor:
        """``D = 1 − e π`` over every cell for a dense reference map (module docstring)."""
        return distinct_gate(reference, self.scale, self.null, self.alone_full).to(self.dtype)

    def _distinct_occ(self, probs) -> torch.Tensor:
        """``D_m = 1 − e_m π_m`` at the occupied cells ``(B, M)`` for a Shift input (module docstring)."""
        if probs[0] == "dense":
            return self._distinct(probs[1])[:, self.occupied]
        occ, bg = probs[1].double(), probs[2].double()  # in float64, as the numpy path
        parts = [self.scale * occ, torch.full_like(occ[:, :1], self.null)]
        if self.n_empty:
            parts.append((self.scale * bg + math.log(self.n_empty)).unsqueeze(1))
        lse = torch.logsumexp(torch.cat(parts, dim=1), dim=1, keepdim=True)
        return (1.0 - self.alone_occ.double() * torch.exp(self.scale * occ - lse)).to(self.dtype)

    def _null(self, m: _Sparse | _Dense) -> torch.Tensor:
        """The null logit, one per configuration."""
        B = m.occ.shape[0] if isinstance(m, _Sparse) else m.full.shape[0]
        return torch.full((B,), self.null, dtype=self.dtype)

    @staticmethod
    def _as_input(m: _Sparse | _Dense):
        """A nested expression's attention map as a Shift input (the map itself, as in the paper)."""
        if isinstance(m, _Dense):
            return ("dense", m.full)
        return ("sparse", m.occ, m.bg)

    def _log_q(self, m: _Sparse | _Dense) -> torch.Tensor:
        a = self.scale
        null = self._null(m)
        if isinstance(m, _Dense):
            return log_q_dense(torch.cat([a * m.full, null.unsqueeze(1)], dim=1))
        occ = a * m.occ
        bg = a * m.bg
        neg = torch.full_like(bg, float("-inf"))
        if self.M:
            top_occ, arg = occ.max(dim=1)
        else:
            top_occ, arg = neg, None
        bg_is_top = (bg > top_occ) if self.n_empty else torch.zeros_like(bg, dtype=torch.bool)
        top = torch.where(bg_is_top, bg, top_occ)
        # the other entries: all occupied cells but the top one (unless an empty cell is on top),
        # the empty cells (one fewer if one of them is on top) and the null class
        if self.M:
            occ_others = occ.scatter(1, arg.unsqueeze(1), float("-inf"))
            occ_lse_wo = torch.logsumexp(occ_others, dim=1)
            occ_lse_all = torch.logsumexp(occ, dim=1)
            occ_part = torch.where(bg_is_top, occ_lse_all, occ_lse_wo)
        else:
            occ_part = neg
        if self.n_empty:
            n_all = math.log(self.n_empty)
            n_wo = math.log(self.n_empty - 1) if self.n_empty > 1 else float("-inf")
            empty_part = bg + torch.where(bg_is_top, torch.full_like(bg, n_wo), torch.full_like(bg, n_all))
        else:
            empty_part = neg
        others = torch.logsumexp(torch.stack([occ_part, empty_part, null], dim=1), dim=1)
        return -F.softplus(others - top)

    def _shift_at_occupied(self, prep: int, probs) -> torch.Tensor:
        S = self._shift_cache[prep]
        if probs[0] == "sparse":
            _, p_occ, p_bg = probs
            y = p_bg.unsqueeze(1) * S["m_sum"] + (p_occ - p_bg.unsqueeze(1)) @ S["mm"].T
        else:
            y = self._conv_dense(prep, probs[1])[:, self.occupied]
        return torch.relu(y)

    def _shift_full(self, prep: int, probs) -> torch.Tensor:
        S = self._shift_cache[prep]
        if probs[0] == "sparse":
            _, p_occ, p_bg = probs
            if S["all_sum"] is None:
                W, H, L = self.enc.spec.shape
                ones = torch.ones(1, W, H, L, dtype=self.dtype)
                S["all_sum"] = shift_conv(ones, S["kernel"], "conv3d").reshape(-1)
            y = p_bg.unsqueeze(1) * S["all_sum"] + (p_occ - p_bg.unsqueeze(1)) @ S["all_m"].T
        else:
            y = self._conv_dense(prep, probs[1])
        return torch.relu(y)

    def _conv_dense(self, prep: int, p: torch.Tensor) -> torch.Tensor:
        W, H, L = self.enc.spec.shape
        K = self._shift_cache[prep]["kernel"]
        return shift_conv(p.reshape(-1, W, H, L), K, "fft").reshape(p.shape[0], -1)
