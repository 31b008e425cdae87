"""The program executor (paper §2.2): runs a module program on a batch of grids.

A referring expression ``Ref(n, (a1, …), ((p1, r1), …))`` (see :mod:`reground_ppl.language.program`)
is executed as the layout the parser produces::

    A(r) = And(Detect[n](x), Detect[a1](x), …, Shift[p1](A(r1)), …)
    Locate(A) = softmax(α·A, β)                      # cells + the null ("no referent") class

As in the paper, a Shift remaps the nested noun phrase's *attention map* ``A(r1)`` ("an output of
a subgraph for a noun phrase is an attention map that highlights the positions for the
corresponding objects"); the ``Locate?`` of the layout string is that nested expression's own
Locate, evaluated alongside — not fed forward — so that training can supervise it and the
likelihood can ask whether the reference resolved. (Feeding the softmax forward instead spreads
a tiny background over every cell, whose gradients Adam amplifies until every kernel entry never
seen in training has decayed: measured, the dz = +3 layer of "left of" fell from 0.1 to 0.007.)
An absent reference has a zero map, so it shifts nothing. Every Locate of an expression tree is
returned, outermost first (the order of :meth:`Ref.walk`).

Programs are batched by *structure* (the shape of the relation tree, :func:`structure`): samples
whose expressions have the same structure share one pass; their words are index tensors and
missing adjectives are padded with ``-1`` (an identity factor).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch
from torch import nn

from ..errors import Errors, ProgramError
from ..frame import GridSpec
from ..language.program import Program, Ref, program_refs
from ..vocabulary import Vocabulary, vocabulary
from .forms import Forms, contain_reach, is_part, is_place, part_index, place_index, selector_kind, uses_forms
from .modules import Detect, Locate, Shift, distinct_gate

__all__ = ["RefBatch", "SparseGrids", "structure", "batch_refs", "Grounder", "program_refs"]


@dataclass(frozen=True)
class RefBatch:
    """``B`` referring expressions of one structure, as word indices.

    The forms past the paper's grammar (:mod:`.forms`) add: per relation its ``kind`` (``shift``,
    ``between`` or ``place`` — a relation to a place of the table —, prefixed ``not-`` when
    negated; ``part`` — a relation of support or containment to a part of a whole; ``contain`` —
    in a container with an extent, whose relation tensor holds the container's reach ``ρ`` instead of
    a preposition) and, for ``between``, the ``second`` object; ``place``: the region index when the expression names a
    place of the table; ``selector``: ``(kind, word, rank, reference)``; ``part``: ``((B,) part
    index, the whole)`` when the expression names a part of a whole."""

    noun: torch.Tensor  # (B,) noun index
    adjectives: torch.Tensor  # (B, A) adjective index, -1 = none
    relations: tuple[tuple[torch.Tensor, "RefBatch"], ...]  # ((B,) preposition index, nested)
    kinds: tuple[str, ...] = ()  # per relation; () = all "shift"
    seconds: tuple["RefBatch | None", ...] = ()
    place: torch.Tensor | None = None  # (B,) region index (forms.PLACE_WORDS, WHOLE_TABLE)
    selector: tuple | None = None  # (kind, (B,) superlative index, (B,) rank, RefBatch | None)
    part: tuple | None = None  # ((B,) part index (forms.PART_WORDS), RefBatch of the whole)
    count: int | None = None  # an expanded count's n: exactly n candidates (Forms.exactly)

    @property
    def size(self) -> int:
        """The number of expressions in the batch."""
        return int(self.noun.shape[0])

    def expand(self, B: int) -> "RefBatch":
        """A batch of one expression repeated ``B`` times (no copy)."""
        sel = None
        if self.selector is not None:
            kind, word, rank, ref = self.selector
            sel = (kind, word.expand(B), rank.expand(B), None if ref is None else ref.expand(B))
        part = None if self.part is None else (self.part[0].expand(B), self.part[1].expand(B))
        return RefBatch(self.noun.expand(B), self.adjectives.expand(B, -1),
                        tuple((p.expand(B), r.expand(B)) for p, r in self.relations), self.kinds,
                        tuple(None if r is None else r.expand(B) for r in self.seconds),
                        None if self.place is None else self.place.expand(B), sel, part, self.count)


@dataclass(frozen=True)
class SparseGrids:
    """A batch of grids given by their occupied cells (the synthetic worlds hold ≤ 10 of 1,024).

    ``vectors[b, m]`` is the (union) channel vector of flat cell ``cells[b, m]``; padding rows have
    ``cells = n_cells`` and zero vectors. ``empty[b]`` is one unoccupied cell of grid ``b``. The
    executor evaluates the very same modules on this form (Detect per occupied cell, Shift by
    :meth:`~.modules.Shift.sparse`); :meth:`dense` gives the ``(B, W, H, L, C)`` tensor. ``alone[b, m]``
    (optional): whether cell ``cells[b, m]`` holds exactly one anchor — there no object stands in a
    relation to itself (:mod:`.modules`)."""

    vectors: torch.Tensor  # (B, M, C)
    cells: torch.Tensor  # (B, M) long
    empty: torch.Tensor  # (B,) long
    shape: tuple[int, int, int]
    alone: torch.Tensor | None = None  # (B, M) bool

    def alone_map(self) -> torch.Tensor | None:
        """:attr:`alone` as a flat ``(B, n)`` float map over every cell (None when not given)."""
        if self.alone is None:
            return None
        B = len(self)
        out = torch.zeros(B, self.n_cells + 1, dtype=self.vectors.dtype)
        return out.scatter(1, self.cells, self.alone.to(out.dtype))[:, :-1]

    @property
    def n_cells(self) -> int:
        """The number of cells of one grid."""
        W, H, L = self.shape
        return W * H * L

    def __len__(self) -> int:
        return int(self.cells.shape[0])

    def rows(self, index: torch.Tensor) -> "SparseGrids":
        """The grids selected by ``index``."""
        return SparseGrids(self.vectors[index], self.cells[index], self.empty[index], self.shape,
                           None if self.alone is None else self.alone[index])

    def dense(self) -> torch.Tensor:
        """The grids as a dense ``(B, cells + 1, C)`` tensor (the last cell collects padding)."""
        B, M, C = self.vectors.shape
        out = torch.zeros(B, self.n_cells + 1, C, dtype=self.vectors.dtype)
        out.scatter_(1, self.cells.unsqueeze(2).expand(B, M, C), self.vectors)
        return out[:, :-1].reshape(B, *self.shape, C)


_HOLDS_IN_PART = ("support", "containment")  # "in / on the top drawer": within the part's cells


def _relation_kind(rel, vocab: Vocabulary | None = None) -> str:
    vocab = vocab or vocabulary()
    if rel.second is not None:
        base = "between"
    elif is_place(rel.object, vocab):
        base = "place"
    elif is_part(rel.object) and vocab.preposition(rel.preposition).kind in _HOLDS_IN_PART:
        base = "part"
    elif contain_reach(rel, vocab):
        base = "contain"
    else:
        base = "shift"
    return f"not-{base}" if rel.negated else base


def structure(ref: Ref, vocab: Vocabulary | None = None) -> tuple:
    """The shape of a relation tree: refs with equal structure batch together (a form past the
    paper's grammar is part of the shape: its kind, a selector's kind, a place)."""
    vocab = vocab or vocabulary()
    if is_place(ref, vocab):
        return ("place",)
    if is_part(ref):
        return ("part", structure(ref.part_of, vocab))
    out = []
    for r in ref.relations:
        kind = _relation_kind(r, vocab)
        if kind == "shift":
            out.append(structure(r.object, vocab))
        else:
            out.append((kind, structure(r.object, vocab), None if r.second is None else structure(r.second, vocab)))
    if ref.selector is not None:
        sref = ref.selector.reference
        out.append(("select", selector_kind(ref.selector.word, vocab), None if sref is None else structure(sref, vocab)))
    if ref.count is not None:
        out.append(("count", ref.count))
    return tuple(out)


def batch_refs(refs: Sequence[Ref], vocab: Vocabulary | None = None) -> RefBatch:
    """Index a list of expressions of one :func:`structure`; unknown words → :class:`ProgramError`."""
    vocab = vocab or vocabulary()
    if not refs:
        raise ProgramError(Errors.N024.format())
    shape = structure(refs[0], vocab)
    if any(structure(r, vocab) != shape for r in refs):
        raise ProgramError(Errors.N025.format())
    nouns, adjs = _indices(vocab)
    if shape == ("place",):
        try:
            place = torch.tensor([place_index(r) for r in refs], dtype=torch.long)
        except ValueError:
            raise ProgramError(Errors.N026.format()) from None
        return RefBatch(torch.zeros(len(refs), dtype=torch.long), torch.full((len(refs), 0), -1, dtype=torch.long),
                        (), place=place)
    if shape and shape[0] == "part":
        try:
            index = torch.tensor([part_index(r, vocab) for r in refs], dtype=torch.long)
        except ValueError as exc:
            raise ProgramError(Errors.N027.format(reason=exc)) from None
        return RefBatch(torch.zeros(len(refs), dtype=torch.long), torch.full((len(refs), 0), -1, dtype=torch.long),
                        (), part=(index, batch_refs([r.part_of for r in refs], vocab)))
    try:
        noun = torch.tensor([nouns[r.noun] for r in refs], dtype=torch.long)
    except KeyError as exc:
        raise ProgramError(Errors.N006.format(noun=exc.args[0])) from None
    width = max(len(r.adjectives) for r in refs)
    adj = torch.full((len(refs), width), -1, dtype=torch.long)
    for n, r in enumerate(refs):
        for k, a in enumerate(r.adjectives):
            if a not in adjs:
                raise ProgramError(Errors.N007.format(adjective=a))
            adj[n, k] = adjs[a]
    preps = {p: i for i, p in enumerate(vocab.preposition_names)}
    relations, kinds, seconds = [], [], []
    for k in range(len(refs[0].relations)):
        kind = _relation_kind(refs[0].relations[k], vocab)
        if kind.endswith("between"):
            p = torch.zeros(len(refs), dtype=torch.long)
        elif kind.endswith("contain"):  # the container's reach, not a preposition
            p = torch.tensor([contain_reach(r.relations[k], vocab) for r in refs], dtype=torch.long)
        else:
            try:
                p = torch.tensor([preps[r.relations[k].preposition] for r in refs], dtype=torch.long)
            except KeyError as exc:
                raise ProgramError(Errors.N004.format(preposition=exc.args[0])) from None
        relations.append((p, batch_refs([r.relations[k].object for r in refs], vocab)))
        kinds.append(kind)
        seconds.append(batch_refs([r.relations[k].second for r in refs], vocab) if kind.endswith("between") else None)
    selector = None
    if refs[0].selector is not None:
        sups = {w: i for i, w in enumerate(vocab.superlative_names)}
        sref = [r.selector.reference for r in refs]
        selector = (selector_kind(refs[0].selector.word, vocab),
                    torch.tensor([sups[r.selector.word] for r in refs], dtype=torch.long),
                    torch.tensor([r.selector.rank for r in refs], dtype=torch.long),
                    None if sref[0] is None else batch_refs(sref, vocab))
    plain = all(k == "shift" for k in kinds)
    return RefBatch(noun, adj, tuple(relations), () if plain else tuple(kinds), () if plain else tuple(seconds),
                    None, selector, None, refs[0].count)


_INDEX_CACHE: dict[str, tuple[dict[str, int], dict[str, int]]] = {}


def _indices(vocab: Vocabulary) -> tuple[dict[str, int], dict[str, int]]:
    if vocab.digest not in _INDEX_CACHE:
        _INDEX_CACHE[vocab.digest] = ({n: i for i, n in enumerate(vocab.noun_names)},
                                      {a: i for i, a in enumerate(vocab.adjective_names)})
    return _INDEX_CACHE[vocab.digest]


class Grounder(nn.Module):
    """The paper's module network: Detect banks for the 129 nouns and 26 adjectives, a Shift
    bank for the 27 prepositions, one Locate; plus the likelihood's calibration (Platt scaling,
    ``p = σ(a·z + b)``, see :mod:`.likelihood`), stored with the weights.

    :param impl: the Shift convolution (``"fft"`` or ``"conv3d"``).
    """

    def __init__(self, vocab: Vocabulary | None = None, spec: GridSpec | None = None, seed: int = 0,
                 impl: str = "fft"):
        super().__init__()
        self.vocab = vocab or vocabulary()
        self.spec = spec or GridSpec()
        g = torch.Generator().manual_seed(seed)
        C = self.vocab.n_channels
        self.nouns = Detect(len(self.vocab.nouns), C, generator=g)
        self.adjectives = Detect(len(self.vocab.adjectives), C, generator=g)
        self.shifts = Shift(len(self.vocab.prepositions), self.spec.shape, generator=g)
        self.locate = Locate()
        self.register_buffer("calibration", torch.tensor([1.0, 0.0]))  # Platt (a, b)
        self.impl = impl

    @property
    def shape(self) -> tuple[int, int, int]:
        """The grid shape ``(W, H, L)`` the modules run on."""
        return self.spec.shape

    # --- execution ------------------------------------------------------------------------
    def _detect(self, bank, x, words):
        if isinstance(x, SparseGrids):
            return bank.sparse(x.vectors, x.cells, x.n_cells, words)
        d = bank(x, words)
        return d.reshape(d.shape[0], -1), torch.relu(bank.bias[words])

    @property
    def forms(self) -> Forms:
        """The trained modules of the forms past the paper's grammar (:mod:`.forms`): those set with
        :meth:`use_forms`, else the shipped ``models/forms.safetensors``, loaded on first use
        (:func:`~.forms_weights.load_forms`). Not a submodule: the base weights stay what they are."""
        f = self.__dict__.get("_forms")
        if f is None:
            from .forms_weights import load_forms

            f = load_forms(vocab=self.vocab, shape=self.shape)
            object.__setattr__(self, "_forms", f)
        return f

    def calibration_for(self, program: Program) -> torch.Tensor:
        """The Platt scaling ``(a, b)`` the likelihood reads ``program`` with: the forms' own for the
        program's family of forms (fitted on the form scenarios, :meth:`~.forms.Forms.calibration_of`)
        when it uses a form past the paper's grammar, else the grounder's."""
        refs = [r for step in program.steps for r in step.refs()]
        if any(uses_forms(r, self.vocab) for r in refs):
            return self.forms.calibration_of(refs)
        return self.calibration

    def use_forms(self, forms: Forms | None) -> "Grounder":
        """Execute the forms with ``forms`` (None: the shipped weights, on next use). Returns self."""
        object.__setattr__(self, "_forms", forms)
        return self

    def _word_map(self, bank, x, word: int, B: int) -> torch.Tensor:
        """A single Detect word's flat map ``(B, n)`` (``Detect[object]``, ``Detect[big]``)."""
        return self._detect(bank, x, torch.full((B,), word, dtype=torch.long))[0]

    def attend(self, ref: RefBatch, x, alone: torch.Tensor | None = None) -> tuple[torch.Tensor, list[torch.Tensor], bool]:
        """The flat attention map ``(B, W·H·L)`` of an expression, its nested Locate logits, and
        whether the map is constant off the occupied cells (what the sparse Shift needs).

        ``x``: dense grids ``(B, W, H, L, C)`` or :class:`SparseGrids` (the same numbers).
        ``alone`` ``(B, W·H·L)``: 1 at the cells that hold exactly one anchor (for sparse grids,
        their own :attr:`~SparseGrids.alone` when not given). There a relation never counts the
        candidate itself as its reference: every relation map from a reference (a Shift, a Between,
        a negation, the candidates of closest / farthest from X) is multiplied by the probability
        that the candidate is not the reference (:func:`~.modules.distinct_gate`)."""
        B = ref.size
        if alone is None and isinstance(x, SparseGrids):
            alone = x.alone_map()
        if ref.place is not None:  # a place of the table: a learned region
            return self.forms.place(ref.place), [], False
        if ref.part is not None:  # a part of a whole: a learned region of the whole's map
            index, whole = ref.part
            forms = self.forms
            if not getattr(forms, "has_parts", True):
                raise ProgramError(Errors.N028.format(module="part"))
            w, w_nested, _ = self.attend(whole, x, alone)
            return forms.part(w, index), [self.locate(w)] + w_nested, False
        a, bg = self._detect(self.nouns, x, ref.noun)
        for k in range(ref.adjectives.shape[1]):
            col = ref.adjectives[:, k]
            d, dbg = self._detect(self.adjectives, x, col.clamp(min=0))
            on = col >= 0
            a = a * torch.where(on.unsqueeze(1), d, torch.ones_like(d))
            bg = bg * torch.where(on, dbg, torch.ones_like(dbg))
        nested: list[torch.Tensor] = []
        B = a.shape[0]
        for n, (prep, sub) in enumerate(ref.relations):
            kind = ref.kinds[n] if ref.kinds else "shift"
            negated = kind.startswith("not-")
            base = kind[4:] if negated else kind
            p, sub_nested, sub_const = self.attend(sub, x, alone)
            sub_logits = [self.locate(p)] + sub_nested
            gate = None if base in ("place", "part") else self._distinct(p, alone)
            if base == "contain":  # in a container with an extent: within its footprint
                s = self._contain(p, prep)
            elif base == "between":
                p2, nested2, _ = self.attend(ref.seconds[n], x, alone)
                sub_logits += [self.locate(p2)] + nested2
                s = self.forms.between(p, p2, float(self.locate.scale))
                if gate is not None:
                    gate = gate * self._distinct(p2, alone)
            elif base == "place":
                objects = self._word_map(self.nouns, x, self.vocab.noun_names.index("object"), B)
                s = self.forms.on_place(p, objects)
            elif base == "part":
                s = p  # in / on a part: within its cells
            elif isinstance(x, SparseGrids) and sub_const:
                if bool((bg == 0).all()) and not negated:
                    # this map is 0 off the occupied cells whatever the Shift says there
                    occ = self.shifts.sparse(p, x.cells, x.empty, prep, occupied_only=True)
                    s = occ.new_zeros(B, x.n_cells + 1).scatter(1, x.cells, occ)[:, :-1]
                else:
                    s = self.shifts.sparse(p, x.cells, x.empty, prep)
            else:
                s = self.shifts(p.reshape(B, *self.shape), prep, self.impl).reshape(B, -1)
            if negated:  # Not reads the relation map as trained; then the candidate is not the reference
                s = self.forms.negate(s, base)
            if gate is not None:  # the candidate is not its own reference
                s = s * gate
            a = a * s
            nested.extend(sub_logits)
        if ref.selector is not None:
            kind, word, rank, sref = ref.selector
            pref = None
            if sref is not None:
                pref, sub_nested, _ = self.attend(sref, x, alone)
                nested.extend([self.locate(pref)] + sub_nested)
                gate = self._distinct(pref, alone)
                if gate is not None:  # "the mug closest to the red mug" is another mug
                    a = a * gate
            big = self._word_map(self.adjectives, x, self.vocab.adjective_names.index("big"), B) if kind == "size" else None
            candidates = a
            a = self.forms.select(a, kind, word, rank, pref, big, float(self.locate.scale))
            if ref.count is not None:  # one of exactly n (an expanded count)
                a = a * self.forms.exactly(candidates, ref.count, float(self.locate.scale), float(self.locate.null_logit))
        const = bool((bg == 0).all()) or (not ref.relations and ref.selector is None)
        return a, nested, const

    def _contain(self, container: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
        forms = self.forms
        if not getattr(forms, "has_contain", True):
            raise ProgramError(Errors.N028.format(module="container"))
        return forms.contain(container, reach)

    def _distinct(self, reference: torch.Tensor, alone: torch.Tensor | None) -> torch.Tensor | None:
        return distinct_gate(reference, float(self.locate.scale), float(self.locate.null_logit), alone)

    def _resolve(self, ref: RefBatch, x, alone: torch.Tensor | None = None) -> tuple[list[torch.Tensor], bool]:
        a, nested, const = self.attend(ref, x, alone)
        return [self.locate(a)] + nested, const

    def resolve(self, ref: RefBatch, x, alone: torch.Tensor | None = None) -> list[torch.Tensor]:
        """Locate logits ``(B, W·H·L + 1)`` of every expression of the tree, outermost first
        (``alone``: see :meth:`attend`)."""
        return self._resolve(ref, x, alone)[0]

    def execute(self, program: Program, x: torch.Tensor, alone: torch.Tensor | None = None) -> list[list[torch.Tensor]]:
        """Run one program on ``B`` grids ``(B, W, H, L, C)`` (or :class:`SparseGrids`): for each top-level expression (in
        :func:`program_refs` order) the list of Locate logits of its tree. ``alone`` ``(B, W·H·L)``
        or ``(W·H·L,)``: the cells holding exactly one anchor (:meth:`attend`)."""
        if isinstance(x, SparseGrids):
            B = len(x)
        elif x.dim() != 5 or tuple(x.shape[1:4]) != tuple(self.shape):
            raise ProgramError(Errors.N029.format(shape=", ".join(map(str, self.shape)), got=tuple(x.shape)))
        else:
            B = x.shape[0]
        if alone is not None:
            alone = alone.reshape(-1, self.spec.n_cells).expand(B, -1).to(torch.get_default_dtype())
        return [self.resolve(batch_refs([r], self.vocab).expand(B), x, alone) for r in program_refs(program)]

