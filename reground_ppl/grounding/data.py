"""Synthetic grid worlds for the grounder (paper §5.1): six scenarios, constrained and unconstrained.

A world holds at most 10 objects — a target, an auxiliary (reference) object where the scenario
needs one, 2 distractors and unrelated noise objects — each with a category (one of the
vocabulary's 127), a colour (a word, or sometimes a soft distribution such as ``{"white": 0.85,
"gray": 0.15}``), a size (``big``/``small``; the grid sets the near-synonyms too) and a shape, in
a grid cell. The scenarios, in increasing difficulty (§5.1):

1. the target's **name** alone localises it (its distractors are of other categories but look alike);
2. two distractors share the target's category; discriminative **adjective(s)** resolve it;
3. the world of 2, resolved by a **prepositional phrase** with a single reference object;
4. the world of 3, described with the phrase **and** the target's (redundant) **adjectives**;
5. the distractors have exactly the target's features, so only the **position** separates them; a
   same-category "foil" with other features inside the relation's region makes the
   **adjectives necessary** too;
6. a **random** choice among 1–5.

Most samples are a *pick*; some are a *place* ("put the red mug left of the plate") or two steps
("pick up the ball behind the can and put it on the plate"), whose place reference is a further
object. The ground truth is computed by an oracle on the grid's cells (:func:`resolve`), with the
relation semantics of :mod:`.semantics` and the grid's union semantics for a cell shared by two
objects, so data, Shift kernels and placement all mean the same thing.

**Constrained vs unconstrained** (§5.2). :class:`Constraints` allows each category only 75 % of
its colours, shapes and sizes (rounded up: 11 of 14, 6 of 8, 2 of 2) and 75 % of the table's grid
columns (192 of 256), drawn from a seed and saved with the model. Training worlds obey them;
test worlds do not, so they contain compositions never seen in training ("red mug" after
"red book" and "black mug").

**Variants** for the likelihood's calibration: ``"absent"`` (one expression's referent is changed
to another category — as a wrong label would — or loses an attribute it is described by) and
``"ambiguous"`` (a second, equally good referent is added).

Every sample has its ground-truth :class:`~reground_ppl.language.program.Program` and, through
:func:`render`, English instructions in varied phrasings (verbs, preposition spellings and noun /
adjective aliases from the vocabulary, relative clauses, polite wrappers), which the parser must
map back to the same program.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import torch

from ..anchoring.scene import Anchor, Scene
from ..errors import SimulationError
from ..frame import GridSpec
from ..language.program import IT, Pick, Place, Program, Ref, Relation
from ..vocabulary import Vocabulary, vocabulary
from .grid import unknown_attribute
from .semantics import between, container_reach, contains, holds, part_reach, part_region, select, table_place

__all__ = ["Obj", "World", "Sample", "Constraints", "generate", "generate_batch", "resolve", "render",
           "SCENARIOS", "SIZES", "MAX_OBJECTS", "N_DISTRACTORS", "GridBuilder"]

SCENARIOS = (1, 2, 3, 4, 5, 6)
MAX_OBJECTS = 10
N_DISTRACTORS = 2
SIZES = ("big", "small")  # an anchor's size; the grid also sets the group ("large", "little")
COLUMNAR = ("support", "vertical", "containment")
SOFT_COLOUR_RATE = 0.15  # share of objects whose colour is a distribution
TALL_RATE = 0.05  # share of free-standing objects whose centre lies in the second layer
OFF_CENTRE_RATE = 0.4  # share of "on" pairs one layer up whose target rests in a neighbouring column
SPREAD = ("direction", "distance")  # relation kinds whose region reaches across the table


# --- worlds -------------------------------------------------------------------------------------------


@dataclass
class Obj:
    """A world's object; ``colour`` / ``size`` / ``shape`` may be ``None`` (the scene leaves them
    out: CONTRACT.md makes every attribute optional)."""

    category: str
    colour: str | dict | None
    size: str | None
    shape: str | None
    cell: tuple[int, int, int]

    @property
    def colour_word(self) -> str | None:
        """The object's colour as one word (the most likely one of a distribution), or None."""
        if self.colour is None or isinstance(self.colour, str):
            return self.colour
        return max(self.colour.items(), key=lambda kv: kv[1])[0]

    def attributes(self) -> dict[str, str]:
        """The object's colour, size and shape words that are set."""
        out = {"colour": self.colour_word, "size": self.size, "shape": self.shape}
        return {k: v for k, v in out.items() if v is not None}


@dataclass
class World:
    """A synthetic training or evaluation world: objects in the cells of a grid."""
    objects: list[Obj]
    spec: GridSpec = field(default_factory=GridSpec)

    def flat(self, n: int) -> int:
        """The flat cell index of the ``n``-th object."""
        return self.spec.flat_index(self.objects[n].cell)

    def cells(self) -> dict[int, list[int]]:
        """Flat cell → indices of the objects in it."""
        out: dict[int, list[int]] = {}
        for n in range(len(self.objects)):
            out.setdefault(self.flat(n), []).append(n)
        return out

    def to_scene(self, seed: int = 0, held: str | None = None) -> Scene:
        """The world as a scene: each object an anchor at a random point of its cell, its category
        as a certain label (``{category: 1.0}``)."""
        rng = random.Random(seed)
        counts: dict[str, int] = {}
        anchors = []
        for o in self.objects:
            counts[o.category] = counts.get(o.category, 0) + 1
            lo = [self.spec.workspace.lo[a] + o.cell[a] * self.spec.cell_size[a] for a in range(3)]
            pos = tuple(lo[a] + (0.15 + 0.7 * rng.random()) * self.spec.cell_size[a] for a in range(3))
            colour = o.colour if o.colour is None or isinstance(o.colour, str) else dict(o.colour)
            anchors.append(Anchor(f"{o.category}-{counts[o.category]}", pos, {o.category: 1.0}, colour, o.size, o.shape))
        return Scene(tuple(anchors), self.spec.workspace, held)


def _object_words(o: Obj, vocab: Vocabulary) -> set[str]:
    """The adjectives true of an object on the grid (a soft colour: its likely word)."""
    words = set(vocab.group_of(o.size)) if o.size is not None else set()
    if o.shape is not None:
        words.add(o.shape)
    if isinstance(o.colour, str):
        words.add(o.colour)
    elif o.colour is not None:
        words |= {w for w, p in o.colour.items() if p >= 0.5}
    return words


def _cell_table(world: World, vocab: Vocabulary) -> dict[int, tuple[set[str], set[str]]]:
    """Flat cell → (categories, adjectives) of the union of its objects (grid.py's semantics)."""
    out: dict[int, tuple[set[str], set[str]]] = {}
    for n, o in enumerate(world.objects):
        cats, words = out.setdefault(world.flat(n), (set(), set()))
        cats.add(o.category)
        words |= _object_words(o, vocab)
    return out


def resolve(world: World, ref: Ref, vocab: Vocabulary | None = None, _table=None) -> list[frozenset[int]]:
    """The oracle: for ``ref`` and each nested expression (walk order), the set of flat cells it
    describes. An expression resolves when its set has exactly one cell; a relation holds with any
    cell of its reference's set (an ambiguous reference is already a failure of grounding)."""
    vocab = vocab or vocabulary()
    table = _table if _table is not None else _cell_table(world, vocab)
    generic = {n.name for n in vocab.nouns if n.generic}
    spec = world.spec
    out: list[frozenset[int]] = []

    places = {n.name for n in vocab.all_nouns if n.place}
    occupied = {spec.unflat(c) for c in table}

    def walk(r: Ref) -> frozenset[int]:
        slot = len(out)
        out.append(frozenset())
        if r.noun in places:  # the table: its cells, or those of the place a selector names
            W, H, L = spec.shape
            out[slot] = frozenset(spec.flat_index((i, j, k)) for i in range(W) for j in range(H) for k in range(L)
                                  if r.selector is None or table_place(r.selector.word, (i, j, k), spec.shape, vocab))
            return out[slot]
        if r.part_of is not None:  # a part of a whole: a region of the whole's cells, not an anchor
            W, H, L = spec.shape
            word = None if r.selector is None else r.selector.word
            wholes = [spec.unflat(c) for c in walk(r.part_of)]
            reach = part_reach(r.part_of.noun, vocab)  # how far the whole's parts reach: its extent
            out[slot] = frozenset(spec.flat_index((i, j, k)) for i in range(W) for j in range(H) for k in range(L)
                                  if any(part_region(word, (i - w[0], j - w[1], k - w[2]), reach) for w in wholes))
            return out[slot]
        cand = [c for c, (cats, words) in table.items()
                if (r.noun in generic or r.noun in cats) and all(a in words for a in r.adjectives)]
        for rel in r.relations:
            if rel.second is not None:  # between A and B
                suba = [spec.unflat(c) for c in walk(rel.object)]
                subb = [spec.unflat(c) for c in walk(rel.second)]
                test = lambda t: any(between(t, a, b) for a in suba for b in subb)  # noqa: E731
            elif rel.object.noun in places:  # on the table (resting on it, not on another object) / a place of it
                region = {spec.unflat(c) for c in walk(rel.object)}
                test = lambda t: t in region and (t[2] == 0 or (t[0], t[1], t[2] - 1) not in occupied)  # noqa: E731
            elif rel.object.part_of is not None and vocab.preposition(rel.preposition).kind in ("support", "containment"):
                region = {spec.unflat(c) for c in walk(rel.object)}  # in / on a part: within its cells
                test = lambda t: t in region  # noqa: E731
            elif vocab.preposition(rel.preposition).kind == "containment" and container_reach(rel.object.noun, vocab):
                reach = container_reach(rel.object.noun, vocab)  # in a container with an extent: its footprint
                subc = [spec.unflat(c) for c in walk(rel.object)]
                test = lambda t: any(contains((t[0] - s[0], t[1] - s[1], t[2] - s[2]), reach) for s in subc)  # noqa: E731
            else:
                prep = vocab.preposition(rel.preposition)
                subc = [spec.unflat(c) for c in walk(rel.object)]
                test = lambda t: any(holds(prep, (t[0] - s[0], t[1] - s[1], t[2] - s[2])) for s in subc)  # noqa: E731
            cand = [c for c in cand if test(spec.unflat(c)) != rel.negated]
        if r.count is not None and len(cand) != r.count:  # exactly n, before a count's "k-th from the left"
            cand = []
        if r.selector is not None:
            ref_cell = None
            if r.selector.reference is not None:
                sub = walk(r.selector.reference)
                ref_cell = spec.unflat(next(iter(sub))) if len(sub) == 1 else None
            if r.selector.reference is not None and ref_cell is None:
                cand = []  # "closest to the plate" with no one plate
            else:
                big = {spec.unflat(c) for c in cand if "big" in table[c][1]}
                picked = select(r.selector.word, r.selector.rank, [spec.unflat(c) for c in cand], vocab, ref_cell, big)
                cand = [spec.flat_index(t) for t in picked]
        out[slot] = frozenset(cand)
        return out[slot]

    walk(ref)
    return out


# --- constraints ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Constraints:
    """Per category, the allowed colours / sizes / shapes and grid columns (boolean masks)."""

    colours: torch.Tensor  # (n_categories, n_colours) bool
    sizes: torch.Tensor  # (n_categories, 2)
    shapes: torch.Tensor  # (n_categories, n_shapes)
    columns: torch.Tensor  # (n_categories, W, H)
    seed: int

    FRACTION = 0.75

    @classmethod
    def draw(cls, seed: int, spec: GridSpec | None = None, vocab: Vocabulary | None = None) -> "Constraints":
        """The seeded training constraints: which colours, sizes, shapes and grid columns each category may
        show in training worlds (75 % of each)."""
        vocab = vocab or vocabulary()
        spec = spec or GridSpec()
        g = torch.Generator().manual_seed(int(seed))
        n = len(vocab.categories)
        W, H, _ = spec.shape

        def subset(k: int) -> torch.Tensor:
            keep = math.ceil(cls.FRACTION * k)
            mask = torch.zeros(n, k, dtype=torch.bool)
            for c in range(n):
                mask[c, torch.randperm(k, generator=g)[:keep]] = True
            return mask

        colours = subset(len(vocab.words_of_kind("colour")))
        sizes = subset(len(SIZES))
        shapes = subset(len(vocab.words_of_kind("shape")))
        columns = subset(W * H).view(n, W, H)
        return cls(colours, sizes, shapes, columns, int(seed))

    def tensors(self) -> dict[str, torch.Tensor]:
        """The constraints as named boolean tensors, for saving with the weights."""
        return {"constraints.colours": self.colours, "constraints.sizes": self.sizes,
                "constraints.shapes": self.shapes, "constraints.columns": self.columns}

    @classmethod
    def from_tensors(cls, t: dict[str, torch.Tensor], seed: int) -> "Constraints":
        """The constraints read back from :meth:`tensors`' output ``t`` (and the ``seed`` they were drawn
        with)."""
        return cls(t["constraints.colours"].bool(), t["constraints.sizes"].bool(), t["constraints.shapes"].bool(),
                   t["constraints.columns"].bool(), int(seed))


class _Palette:
    """Allowed values per category (all of them when unconstrained), as plain lists."""

    def __init__(self, vocab: Vocabulary, spec: GridSpec, constraints: Constraints | None):
        self.vocab = vocab
        self.categories = list(vocab.categories)
        self.colours = list(vocab.words_of_kind("colour"))
        self.shapes = list(vocab.words_of_kind("shape"))
        W, H, _ = spec.shape
        all_cols = [(i, j) for i in range(W) for j in range(H)]
        self._cache: dict[str, tuple] = {}
        self.constraints = constraints
        self.all_cols = all_cols

    def allowed(self, category: str) -> tuple[list[str], list[str], list[str], list[tuple[int, int]], set]:
        if category not in self._cache:
            c = self.constraints
            if c is None:
                cols = self.all_cols
                entry = (self.colours, list(SIZES), self.shapes, cols, set(cols))
            else:
                k = self.categories.index(category)
                colours = [w for w, ok in zip(self.colours, c.colours[k].tolist()) if ok]
                sizes = [w for w, ok in zip(SIZES, c.sizes[k].tolist()) if ok]
                shapes = [w for w, ok in zip(self.shapes, c.shapes[k].tolist()) if ok]
                cols = [tuple(ij) for ij in torch.nonzero(c.columns[k]).tolist()]
                entry = (colours, sizes, shapes, cols, set(cols))
            self._cache[category] = entry
        return self._cache[category]


# --- generation -------------------------------------------------------------------------------------------


@dataclass
class Sample:
    """A world, its ground-truth program and, per top-level expression (program order), the
    oracle's cell sets for the expression and every nested one (walk order)."""

    scenario: int  # the scenario asked for (6 = random)
    kind: int  # the scenario actually built (1–5)
    variant: str  # "positive" | "absent" | "ambiguous"
    world: World
    program: Program
    targets: list[list[frozenset[int]]]
    held: int | None = None  # object index "it" names, where the program starts with a place of "it"

    @property
    def grounded(self) -> bool:
        """Every expression resolves to exactly one cell — every referent: a place of the table
        ("on the left side of the table") is a region, not a referent, and its many cells count
        for nothing (:func:`~.form_words.scored`, as in the likelihood)."""
        from .form_words import scored

        flags = [scored(ref) for step in self.program.steps for ref in step.refs()]
        return all(len(s) == 1 for tree, fl in zip(self.targets, flags) for s, ok in zip(tree, fl) if ok)


class _Retry(Exception):
    pass


class _Builder:
    def __init__(self, rng: random.Random, palette: _Palette, spec: GridSpec):
        self.rng, self.pal, self.spec = rng, palette, spec
        self.objects: list[Obj] = []
        self.columns: set[tuple[int, int]] = set()  # columns taken by free-standing objects or stacks
        W, H, L = spec.shape
        self.W, self.H, self.L = W, H, L

    # attributes
    def attrs(self, category: str) -> tuple[str | dict, str, str]:
        colours, sizes, shapes, _, _ = self.pal.allowed(category)
        r = self.rng
        colour: str | dict = r.choice(colours)
        if r.random() < SOFT_COLOUR_RATE:
            other = r.choice([c for c in self.pal.colours if c != colour])
            p = round(r.uniform(0.6, 0.95), 2)
            colour = {colour: p, other: round(1.0 - p, 2)}
        return colour, r.choice(sizes), r.choice(shapes)

    def vary(self, category: str, base: tuple, kinds: list[str]) -> tuple:
        """``base`` with each attribute kind in ``kinds`` changed to another allowed value."""
        colours, sizes, shapes, _, _ = self.pal.allowed(category)
        colour, size, shape = base
        r = self.rng
        cw = colour if isinstance(colour, str) else max(colour.items(), key=lambda kv: kv[1])[0]
        for k in kinds:
            if k == "colour":
                opts = [c for c in colours if c != cw]
                if not opts:
                    raise _Retry
                colour = r.choice(opts)
            elif k == "size":
                opts = [s for s in sizes if s != size]
                if not opts:
                    raise _Retry
                size = r.choice(opts)
            else:
                opts = [s for s in shapes if s != shape]
                if not opts:
                    raise _Retry
                shape = r.choice(opts)
        return colour, size, shape

    # locations
    def column(self, category: str, ok=None) -> tuple[int, int]:
        _, _, _, cols, _ = self.pal.allowed(category)
        r = self.rng
        for _ in range(60):
            c = r.choice(cols)
            if c not in self.columns and (ok is None or ok(c)):
                return c
        cands = [c for c in cols if c not in self.columns and (ok is None or ok(c))]
        if not cands:
            raise _Retry
        return r.choice(cands)

    def standing_z(self) -> int:
        return 1 if self.rng.random() < TALL_RATE else 0

    def add(self, category: str, attrs: tuple, cell: tuple[int, int, int]) -> int:
        self.objects.append(Obj(category, attrs[0], attrs[1], attrs[2], cell))
        self.columns.add(cell[:2])
        return len(self.objects) - 1

    def allowed_column(self, category: str, col: tuple[int, int]) -> bool:
        return col in self.pal.allowed(category)[4]


def _pick_kinds(rng: random.Random) -> list[str]:
    k = rng.choices((1, 2, 3), weights=(0.6, 0.3, 0.1))[0]
    return rng.sample(["colour", "size", "shape"], k)


def _adjectives(o: Obj, kinds: list[str], rng: random.Random, vocab: Vocabulary) -> list[str]:
    out = []
    for k in kinds:
        if k == "colour":
            out.append(o.colour_word)
        elif k == "size":
            out.append(rng.choice(vocab.group_of(o.size)))  # "big" or "large" alike
        else:
            out.append(o.shape)
    return out


def _spread_pair(b: _Builder, R: str, T: str, prep, rng: random.Random):
    """Reference and target columns whose offset is drawn over everything the relation allows on the
    table: half the time a uniform Chebyshev distance and then a uniform offset at it, half the time
    a uniform offset of the whole region. With a uniform reference (the default), far pairs need the
    reference near an edge and are rare, so the far entries of a Shift kernel — and the wedge's
    edges — would hardly be trained. ``None`` when no such pair is free."""
    W, H = b.W, b.H
    rings = _rings(prep, W, H)
    if not rings:
        return None
    _, _, _, rcols, _ = b.pal.allowed(R)
    tset = b.pal.allowed(T)[4]
    for _ in range(20):
        if rng.random() < 0.5:  # every distance equally often
            dx, dy = rng.choice(rng.choice(rings))
        else:  # every offset equally often
            dx, dy = rng.choice(_offsets(prep, W, H))
        fits = [c for c in rcols if c not in b.columns and 0 <= c[0] + dx < W and 0 <= c[1] + dy < H
                and (c[0] + dx, c[1] + dy) in tset and (c[0] + dx, c[1] + dy) not in b.columns]
        if fits:
            rc = rng.choice(fits)
            return rc, (rc[0] + dx, rc[1] + dy)
    return None


_RINGS: dict[tuple, list] = {}


def _offsets(prep, W: int, H: int) -> list[tuple[int, int]]:
    """All of the relation's horizontal offsets on a W × H table (nearest first)."""
    return [d for ring in _rings(prep, W, H) for d in ring]


def _rings(prep, W: int, H: int) -> list[list[tuple[int, int]]]:
    """The relation's horizontal offsets on a W × H table, grouped by Chebyshev distance (non-empty
    groups, nearest first). Only for kinds that ignore ``dz`` (:data:`SPREAD`)."""
    key = (prep.name, prep.kind, tuple(prep.direction), W, H)
    if key not in _RINGS:
        groups: dict[int, list] = {}
        for dx in range(-(W - 1), W):
            for dy in range(-(H - 1), H):
                if holds(prep, (dx, dy, 0)):
                    groups.setdefault(max(abs(dx), abs(dy)), []).append((dx, dy))
        _RINGS[key] = [groups[k] for k in sorted(groups)]
    return _RINGS[key]


def _build(kind: int, rng: random.Random, pal: _Palette, spec: GridSpec, vocab: Vocabulary,
           action: str, far_rate: float = 0.0) -> tuple[World, Program, dict]:
    b = _Builder(rng, pal, spec)
    cats = pal.categories
    T = rng.choice(cats)
    t_attrs = b.attrs(T)
    info: dict = {}
    needs_ref = kind >= 3
    R = prep = None
    if needs_ref:
        R = rng.choice([c for c in cats if c != T])
        prep = vocab.preposition(rng.choice(vocab.preposition_names))
    if kind == 5 and prep is not None and prep.kind in COLUMNAR and rng.random() < 0.7:
        prep = vocab.preposition(rng.choice([p.name for p in vocab.prepositions if p.kind not in COLUMNAR]))

    # --- the target and (for 3–5) the reference
    if not needs_ref:
        col = b.column(T)
        t = b.add(T, t_attrs, (*col, b.standing_z()))
    elif prep.kind in COLUMNAR:
        both = lambda c: b.allowed_column(R, c)  # noqa: E731 - a stack shares one column
        col = b.column(T, both)
        kindp, uz = prep.kind, prep.direction[2]
        if kindp == "support":
            rz = rng.choice((0, 0, 1))
            dz = rng.choice((1, 1, 0))
            r_cell, t_cell = (*col, rz), (*col, rz + dz)
            if dz == 1 and rng.random() < OFF_CENTRE_RATE:  # resting off the reference's centre
                tcols = b.pal.allowed(T)[4]
                beside = [(col[0] + dx, col[1] + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                          if (dx or dy) and (col[0] + dx, col[1] + dy) in tcols
                          and (col[0] + dx, col[1] + dy) not in b.columns]
                if beside:
                    t_cell = (*rng.choice(beside), rz + 1)
        elif kindp == "vertical" and uz > 0:
            rz = rng.choice((0, 0, 1))
            tz = rng.randint(rz + 1, b.L - 1)
            r_cell, t_cell = (*col, rz), (*col, tz)
        elif kindp == "vertical":
            tz = rng.choice((0, 0, 1))
            rz = rng.randint(tz + 1, b.L - 1)
            r_cell, t_cell = (*col, rz), (*col, tz)
        else:  # containment: the same cell, or the container's centre one layer up
            rz = rng.choice((0, 1))
            tz = rz if rz == 0 or rng.random() < 0.5 else rz - 1
            r_cell, t_cell = (*col, rz), (*col, tz)
        r = b.add(R, b.attrs(R), r_cell)
        t = b.add(T, t_attrs, t_cell)
    else:
        pair = _spread_pair(b, R, T, prep, rng) if far_rate > 0 and prep.kind in SPREAD and rng.random() < far_rate else None
        if pair is None:
            rcol = b.column(R)
        else:
            rcol, tcol = pair
        r = b.add(R, b.attrs(R), (*rcol, b.standing_z()))
        rc = b.objects[r].cell
        tz = b.standing_z()
        col = b.column(T, lambda c: holds(prep, (c[0] - rc[0], c[1] - rc[1], tz - rc[2]))) if pair is None else tcol
        t = b.add(T, t_attrs, (*col, tz))
    target = b.objects[t]

    # --- distractors
    kinds = _pick_kinds(rng)
    outside = None
    if needs_ref:
        rc = b.objects[r].cell
        outside = lambda c, z: not holds(prep, (c[0] - rc[0], c[1] - rc[1], z - rc[2]))  # noqa: E731
    for _ in range(N_DISTRACTORS):
        if kind == 1:
            D = rng.choice([c for c in cats if c not in (T, R)])
            # the look of the target (where the category allows it), another name
            colours, sizes, shapes, _, _ = pal.allowed(D)
            attrs = (target.colour_word if target.colour_word in colours else rng.choice(colours),
                     target.size if target.size in sizes else rng.choice(sizes),
                     target.shape if target.shape in shapes else rng.choice(shapes))
        elif kind in (2, 3, 4):
            vk = kinds if kind == 2 else [rng.choice(["colour", "size", "shape"])]
            attrs = b.vary(T, (target.colour_word, target.size, target.shape), vk)
            D = T
        else:  # 5: the very same features
            attrs = (target.colour, target.size, target.shape)
            D = T
        z = b.standing_z()
        col = b.column(D, (lambda c, z=z: outside(c, z)) if outside is not None and D == T else None)
        b.add(D, attrs, (*col, z))

    # scenario 5: a same-category foil inside the region, told apart by the adjectives only
    if kind == 5 and prep.kind not in COLUMNAR:
        rc = b.objects[r].cell
        z = b.standing_z()
        col = b.column(T, lambda c: holds(prep, (c[0] - rc[0], c[1] - rc[1], z - rc[2])))
        b.add(T, b.vary(T, (target.colour_word, target.size, target.shape), kinds), (*col, z))

    # --- the program
    if kind == 1:
        tref = Ref.make(T, (), (), vocab)
    elif kind == 2:
        adjs = _adjectives(target, kinds, rng, vocab)
        noun = "object" if rng.random() < 0.05 else T
        tref = Ref.make(noun, adjs, (), vocab)
    else:
        rref = Ref.make(R, _adjectives(b.objects[r], _pick_kinds(rng), rng, vocab)
                        if kind >= 4 and rng.random() < 0.3 else (), (), vocab)
        rel = (Relation(prep.name, rref),)
        if kind == 3:
            tref = Ref.make(T, (), rel, vocab)
        elif kind == 4:
            tref = Ref.make(T, _adjectives(target, _pick_kinds(rng), rng, vocab), rel, vocab)
        else:
            tref = Ref.make(T, _adjectives(target, kinds, rng, vocab), rel, vocab)

    # --- a place destination
    dest = None
    if action != "pick":
        taken = {o.category for o in b.objects}
        Dn = rng.choice([c for c in cats if c not in taken])
        dcol = b.column(Dn)
        dest = b.add(Dn, b.attrs(Dn), (*dcol, b.standing_z()))
        dadj = _adjectives(b.objects[dest], _pick_kinds(rng), rng, vocab) if kind >= 2 and rng.random() < 0.3 else ()
        dref = Ref.make(Dn, dadj, (), vocab)
        prep2 = rng.choice(vocab.preposition_names)

    # --- noise: other categories, anywhere free, up to 10 objects
    taken = {o.category for o in b.objects}
    free = MAX_OBJECTS - len(b.objects)
    for _ in range(rng.randint(0, max(free, 0))):
        N = rng.choice([c for c in cats if c not in taken])
        try:
            col = b.column(N)
        except _Retry:
            break
        b.add(N, b.attrs(N), (*col, b.standing_z()))

    if action == "pick":
        program = Program((Pick(tref),))
    elif action == "place" and not tref.relations:
        program = Program((Place(tref, prep2, dref),))
    else:  # two steps: pick it up, then put "it" somewhere
        program = Program((Pick(tref), Place(IT, prep2, dref)))
    info.update(target=t, reference=r if needs_ref else None, dest=dest)
    return World(b.objects, spec), program, info


def _targets(world: World, program: Program, vocab: Vocabulary) -> list[list[frozenset[int]]]:
    table = _cell_table(world, vocab)
    out = []
    for step in program.steps:
        for ref in step.refs():
            out.append(resolve(world, ref, vocab, table))
    return out


def _expected(world: World, program: Program, info: dict) -> list[list[frozenset[int]]]:
    """What the builder meant: the target / reference / destination cells, per expression."""
    f = world.flat
    out = []
    for step in program.steps:
        for ref in step.refs():
            is_dest = isinstance(step, Place) and ref is step.reference
            if is_dest:
                out.append([frozenset({f(info["dest"])})])
            else:
                tree = [frozenset({f(info["target"])})]
                if ref.relations:
                    tree.append(frozenset({f(info["reference"])}))
                out.append(tree)
    return out


def _refs_in_order(program: Program) -> list[tuple[int, int, Ref]]:
    """(tree, node, expression) for every expression of the program, walk order."""
    out = []
    tree = 0
    for step in program.steps:
        for ref in step.refs():
            for node, r in enumerate(ref.walk()):
                out.append((tree, node, r))
            tree += 1
    return out


def _negative(sample_world: World, program: Program, info: dict, variant: str, rng: random.Random,
              pal: _Palette, vocab: Vocabulary, tie_rate: float = 0.0) -> World:
    """Turn a positive world into an absent / ambiguous one by editing one expression's referent.

    The ambiguous world's second referent is a copy of the first in another column where the
    expression holds; with probability ``tie_rate`` the attribute kinds the expression does not say
    (colour, size, shape) are drawn afresh from the category's allowed values, so that the tie also
    spans what the instruction leaves open ("the yellow lemon" with a big and a small one)."""
    world = World([Obj(o.category, o.colour if isinstance(o.colour, str) else dict(o.colour), o.size, o.shape, o.cell)
                   for o in sample_world.objects], sample_world.spec)
    nodes = _refs_in_order(program)
    # the object each expression names: the trees' first node is a target / destination
    owners = []
    for tree_i, node_i, r in nodes:
        exp = _expected(sample_world, program, info)[tree_i][node_i]
        cell = next(iter(exp))
        owners.append((r, next(n for n in range(len(world.objects)) if world.flat(n) == cell
                                and (r.noun == "object" or world.objects[n].category == r.noun))))
    r, n = rng.choice(owners)
    o = world.objects[n]
    taken = {x.category for x in world.objects}
    if variant == "absent":
        if r.adjectives and rng.random() < 0.25:
            a = rng.choice(r.adjectives)
            kind = vocab.adjective(a).kind
            if kind == "colour":
                o.colour = rng.choice([c for c in pal.colours if c != o.colour_word])
            elif kind == "size":
                o.size = "small" if o.size == "big" else "big"
            else:
                o.shape = rng.choice([s for s in pal.shapes if s != o.shape])
        else:
            o.category = rng.choice([c for c in pal.categories if c not in taken])
        return world
    # ambiguous: a second referent, in a free column where the expression's relations hold too
    b = _Builder(rng, pal, world.spec)
    b.objects = world.objects
    b.columns = {x.cell[:2] for x in world.objects}
    def fits(c: tuple[int, int]) -> bool:
        probe = World(world.objects + [Obj(o.category, o.colour, o.size, o.shape, (*c, o.cell[2]))], world.spec)
        cell = world.spec.flat_index((*c, o.cell[2]))
        return cell in resolve(probe, r, vocab)[0]

    W, H, _ = world.spec.shape
    cols = [(i, j) for i in range(W) for j in range(H) if (i, j) not in b.columns]
    rng.shuffle(cols)
    colour, size, shape = o.colour, o.size, o.shape
    if tie_rate > 0 and rng.random() < tie_rate:
        said = {vocab.adjective(a).kind for a in r.adjectives}
        fresh = b.attrs(o.category)
        colour = colour if "colour" in said else fresh[0]
        size = size if "size" in said else fresh[1]
        shape = shape if "shape" in said else fresh[2]
    for c in cols[:80]:
        if not r.relations or fits(c):
            world.objects.append(Obj(o.category, colour, size, shape, (*c, o.cell[2] if r.relations else b.standing_z())))
            break
    else:
        raise _Retry
    if len(world.objects) > MAX_OBJECTS:  # drop a noise object (one no expression names)
        named = {n for _, n in owners} | {len(world.objects) - 1}
        named |= {info.get("reference")} | {info.get("dest")} | {info.get("target")}
        spare = [k for k in range(len(world.objects)) if k not in named
                 and world.objects[k].category not in {x.noun for _, _, x in nodes}]
        if not spare:
            raise _Retry
        world.objects.pop(rng.choice(spare))
    return world


_PALETTES: dict[tuple, _Palette] = {}


def _palette(vocab: Vocabulary, spec: GridSpec, constraints: Constraints | None) -> _Palette:
    key = (vocab.digest, spec, id(constraints))
    if key not in _PALETTES:
        _PALETTES.clear() if len(_PALETTES) > 8 else None
        _PALETTES[key] = _Palette(vocab, spec, constraints)
    return _PALETTES[key]


def generate(scenario: int, rng: random.Random, constraints: Constraints | None = None, variant: str = "positive",
             action: str | None = None, spec: GridSpec | None = None, vocab: Vocabulary | None = None,
             far_rate: float = 0.0, missing_rate: float = 0.0, tie_rate: float = 0.0) -> Sample:
    """One sample of ``scenario`` (1–6). ``constraints=None`` is the unconstrained (test) generator.

    :param variant: ``"positive"`` (every expression resolves to its one intended object),
        ``"absent"`` or ``"ambiguous"`` (some expression has no / two referents).
    :param action: ``"pick"``, ``"place"`` or ``"two-step"``; default a random mix (70/20/10 %).
    :param far_rate: share of direction / distance relations ("left of", "far from", …) whose
        target–reference distance is drawn uniformly over the distances the table allows (training
        uses it so that every offset of a Shift kernel is seen); ``0`` (the test generator): the
        target is a uniform free column of the relation's region from a uniform reference.
    :param missing_rate: per object and per attribute kind (colour, size, shape) that the
        instruction does not mention, the chance that the scene leaves it out — CONTRACT.md makes
        every attribute optional, and a grounder that has only seen complete objects reads a
        missing size or shape as evidence against the noun. Leaving out an unmentioned kind
        cannot change which objects the instruction refers to (the oracle reads only the said
        words), so the targets stay as they are. ``0`` (the test generator): never.
    :param tie_rate: share of ambiguous variants whose second referent differs from the first in
        the attribute kinds the expression does not mention (drawn afresh; the said ones are kept).
        The tie's target is an even split either way, so these worlds teach the Detect modules that
        an unsaid colour, size or shape is no evidence for one referent over the other; ``0`` (the
        test generator): the second referent is an exact copy.
    """
    if scenario not in SCENARIOS:
        raise SimulationError(f"scenario must be one of 1–6, got {scenario!r}")
    if variant not in ("positive", "absent", "ambiguous"):
        raise SimulationError(f"variant must be positive, absent or ambiguous, got {variant!r}")
    vocab = vocab or vocabulary()
    spec = spec or GridSpec()
    pal = _palette(vocab, spec, constraints)
    for _ in range(200):
        kind = scenario if scenario != 6 else rng.randint(1, 5)
        act = action or rng.choices(("pick", "place", "two-step"), weights=(0.7, 0.2, 0.1))[0]
        try:
            world, program, info = _build(kind, rng, pal, spec, vocab, act, far_rate)
            expected = _expected(world, program, info)
            targets = _targets(world, program, vocab)
            if targets != expected:
                continue  # an accidental second referent: draw again
            if variant != "positive":
                world = _negative(world, program, info, variant, rng, pal, vocab, tie_rate)
                targets = _targets(world, program, vocab)
                if all(len(s) == 1 for tree in targets for s in tree):
                    continue
        except _Retry:
            continue
        if missing_rate > 0:
            _leave_out(world, program, rng, missing_rate, vocab)
        return Sample(scenario, kind, variant, world, program, targets)
    raise SimulationError(f"could not build a scenario-{scenario} world in 200 tries")  # pragma: no cover


def _leave_out(world: World, program: Program, rng: random.Random, rate: float, vocab: Vocabulary) -> None:
    """Drop, with probability ``rate`` each, the attributes of kinds the program does not mention."""
    said = {vocab.adjective(a).kind for step in program.steps for ref in step.refs() for r in ref.walk()
            for a in r.adjectives}
    for o in world.objects:
        for kind, attr in (("colour", "colour"), ("size", "size"), ("shape", "shape")):
            if kind not in said and rng.random() < rate:
                setattr(o, attr, None)


def generate_batch(scenario: int, n: int, seed: int, constraints: Constraints | None = None,
                   negative_rate: float = 0.0, **kw) -> list[Sample]:
    """``n`` samples from one seed; a share ``negative_rate`` is absent / ambiguous (half each)."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        u = rng.random()
        variant = "positive" if u >= negative_rate else ("absent" if u < negative_rate / 2 else "ambiguous")
        out.append(generate(scenario, rng, constraints, variant, **kw))
    return out


# --- grids --------------------------------------------------------------------------------------------


class GridBuilder:
    """Worlds → grids ``(B, W, H, L, C)`` with grid.py's encoding (checked equal by the tests),
    without going through scene validation (the training loop builds thousands a second).

    ``alone``: :meth:`sparse` marks the cells that hold exactly one object, where the executor lets
    no object stand in a relation to itself (:mod:`.modules`) — as grounding a scene does. The
    base grounder was trained without the mark (it changes only same-category and stacked worlds)."""

    def __init__(self, spec: GridSpec | None = None, vocab: Vocabulary | None = None, alone: bool = False):
        self.vocab = vocab or vocabulary()
        self.alone = bool(alone)
        self.spec = spec or GridSpec()
        v = self.vocab
        self.C = v.n_channels
        self.obj = [v.noun_channel(n.name) for n in v.nouns if n.generic]
        self.noun = {n: v.noun_channel(n) for n in v.noun_names}
        self.adj = {a: v.adjective_channel(a) for a in v.adjective_names}
        self.groups = {a: [self.adj[g] for g in v.group_of(a)] for a in v.adjective_names}
        self.unknown = {kind: unknown_attribute(kind, v) for kind in ("colour", "size", "shape")}

    def vector(self, o: Obj) -> list[tuple[int, float]]:
        """The object's sparse multi-hot grid vector, ``(channel, value)`` pairs; a left-out attribute is
        spread over its kind's words."""
        out = [(self.noun[o.category], 1.0)] + [(c, 1.0) for c in self.obj]
        # a left-out attribute is unknown: spread over its kind's words, as grid.py reads a scene
        for value, kind in ((o.colour, "colour"), (o.size, "size"), (o.shape, "shape")):
            dist = self.unknown[kind] if value is None else {value: 1.0} if isinstance(value, str) else value
            for w, p in dist.items():
                out += [(c, float(p)) for c in self.groups[w]]
        return out

    def __call__(self, worlds: list[World]) -> torch.Tensor:
        W, H, L = self.spec.shape
        n_cells = W * H * L
        rows, chans, vals, cells = [], [], [], []
        for b, w in enumerate(worlds):
            for o in w.objects:
                k = len(cells)
                cells.append(b * n_cells + self.spec.flat_index(o.cell))
                for ch, p in self.vector(o):
                    rows.append(k)
                    chans.append(ch)
                    vals.append(p)
        k = len(cells)
        out = torch.zeros(len(worlds) * n_cells, self.C)
        if k:
            vec = torch.zeros(k, self.C)
            vec[torch.tensor(rows), torch.tensor(chans)] = torch.tensor(vals)
            index = torch.tensor(cells, dtype=torch.long).view(-1, 1).expand(k, self.C)
            out.scatter_reduce_(0, index, vec, reduce="amax", include_self=True)
        return out.view(len(worlds), W, H, L, self.C)

    def sparse(self, worlds: list[World]):
        """The same grids as :class:`~.executor.SparseGrids` (occupied cells only)."""
        from .executor import SparseGrids

        W, H, L = self.spec.shape
        n_cells = W * H * L
        B = len(worlds)
        slots = [w.cells() for w in worlds]
        M = max((len(s) for s in slots), default=0)
        M = max(M, 1)
        cells = torch.full((B, M), n_cells, dtype=torch.long)
        alone = torch.zeros(B, M, dtype=torch.bool)
        empty = torch.zeros(B, dtype=torch.long)
        rows, chans, vals = [], [], []
        for b, (w, slot) in enumerate(zip(worlds, slots)):
            taken = sorted(slot)
            for m, c in enumerate(taken):
                cells[b, m] = c
                alone[b, m] = len(slot[c]) == 1
                for n in slot[c]:
                    for ch, p in self.vector(w.objects[n]):
                        rows.append(b * M + m)
                        chans.append(ch)
                        vals.append(p)
            e = 0
            for c in taken:  # the first unoccupied flat index
                if c == e:
                    e += 1
                elif c > e:
                    break
            empty[b] = e
        flat = torch.zeros(B * M * self.C)
        if rows:  # amax: two objects of one cell merge as a multi-hot union
            flat.scatter_reduce_(0, torch.tensor(rows) * self.C + torch.tensor(chans), torch.tensor(vals),
                                 reduce="amax", include_self=True)
        vec = flat.view(B * M, self.C)
        return SparseGrids(vec.view(B, M, self.C), cells, empty, tuple(self.spec.shape), alone if self.alone else None)


# --- English -------------------------------------------------------------------------------------------

_POLITE = ("{}", "{}", "{}", "please {}", "could you please {}", "can you {}", "would you {}", "{} please",
           "could you {}", "please, {}")
_SIZE_ORDER = {"size": 0, "shape": 1, "colour": 2}  # English: size, shape, colour ("big round red ball")
_AVOID_ALIASES = {"lime"}  # "lime" names a fruit too


def _spell_noun(name: str, rng: random.Random, vocab: Vocabulary) -> str:
    n = next(x for x in vocab.nouns if x.name == name)
    options = [name.replace("_", " ")] * 3 + list(n.aliases)
    return rng.choice(options)


def _spell_adjective(name: str, rng: random.Random, vocab: Vocabulary) -> str:
    a = vocab.adjective(name)
    aliases = [x for x in a.aliases if x not in _AVOID_ALIASES]
    return rng.choice([name] * 3 + aliases)


def _spell_prep(name: str, rng: random.Random, vocab: Vocabulary) -> str:
    p = vocab.preposition(name)
    return rng.choice([name] * 2 + list(p.aliases))


def _render_ref(ref: Ref, rng: random.Random, vocab: Vocabulary, clause_ok: bool = True) -> str:
    adjs = sorted(ref.adjectives, key=lambda a: _SIZE_ORDER[vocab.adjective(a).kind])
    words = ["the"] + [_spell_adjective(a, rng, vocab) for a in adjs] + [_spell_noun(ref.noun, rng, vocab)]
    text = " ".join(words)
    for rel in ref.relations:
        phrase = f"{_spell_prep(rel.preposition, rng, vocab)} {_render_ref(rel.object, rng, vocab)}"
        u = rng.random()
        if clause_ok and u < 0.2:
            phrase = f"that is {phrase}"
        elif clause_ok and u < 0.35:
            phrase = f"which is {phrase}"
        text = f"{text} {phrase}"
    return text


def render(program: Program, rng: random.Random, vocab: Vocabulary | None = None) -> str:
    """An English instruction for ``program`` (varied: see the module docstring)."""
    vocab = vocab or vocabulary()
    picks = vocab.verbs_of("pick")
    places = vocab.verbs_of("place")
    clauses = []
    for step in program.steps:
        if isinstance(step, Pick):
            verb = rng.choice(picks)
            clauses.append(f"{verb} {_render_ref(step.object, rng, vocab)}")
        else:
            verb = rng.choice(places)
            obj = "it" if step.object == IT else _render_ref(step.object, rng, vocab, clause_ok=False)
            clauses.append(f"{verb} {obj} {_spell_prep(step.relation, rng, vocab)} {_render_ref(step.reference, rng, vocab, clause_ok=False)}")
    if len(clauses) == 2:
        text = rng.choice(("{} and {}", "{} and then {}", "{}, then {}", "{} and {}"))
        text = text.format(*clauses)
    else:
        text = " and then ".join(clauses)
    text = rng.choice(_POLITE).format(text)
    if rng.random() < 0.3:
        text += rng.choice((".", "!", "."))
    if rng.random() < 0.3:
        text = text[0].upper() + text[1:]
    return text
