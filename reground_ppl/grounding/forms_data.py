"""Synthetic worlds for the forms past the paper's grammar: one scenario per form.

Every scenario builds a world with a target that only the form tells apart from same-category
distractors, and its program; the ground truth is the oracle :func:`~.data.resolve` (the grid
semantics of :mod:`.semantics`), never the builder's intention — a world whose target the oracle
does not find uniquely is drawn again. As for the paper's scenarios (:mod:`.data`), training worlds
obey the grounder's :class:`~.data.Constraints` (75 % of each category's colours, sizes, shapes and
columns) and test worlds do not.

==============  ===========================================================================
scenario        the target is
==============  ===========================================================================
``between``     the one of 2–3 same-category objects between two references (2–8 cells apart)
``not``         the one for which a relation does *not* hold ("not next to", "not between",
                "not on the table": the one stacked on another object)
``ordinal``     the ``rank``-th along an axis among 2–5 (leftmost … backmost; rows or scattered)
``distance``    the closest / farthest (``rank``-th) to a reference, or to the person (front edge)
``size``        the biggest / smallest: the one big (small) object among small (big) ones
``middle``      the middle one of a row of 3 or 5 along one table axis
``place``       the one on a place of the table (center, a side, front, back) or, of a stack,
                the one resting on the table
``part``        the one in (or on, or not in) a part of a whole: "the mug in the top drawer of
                the cabinet", "the book in the back compartment of the caddy" — the others in
                another part of the same whole or elsewhere; the whole at any layer, edge
                columns included (a part's cells off the grid are no cells); half of the wholes
                are of a category whose parts reach past ±1 cell (cabinet, caddy, shelf,
                microwave: :func:`~.semantics.part_reach`)
``contain``     the one in (or, negated, not in) a container: within its footprint
                (:func:`~.semantics.contains`; a basket 2 cells, a tray 3, a bowl 1) at the
                container's layer or one up or down, the others on its rim just outside
                (one cell past the footprint), two layers up, or elsewhere; a fifth of the
                targets rest on another object inside the container (a stack); 15 % of the
                containers have no extent (their column: the base ``Shift[in]``)
==============  ===========================================================================

Variants: ``"positive"``, and ``"absent"`` (the target's category is changed to one the program
does not name, so nothing fits), for the likelihood's calibration.
"""

from __future__ import annotations

import random

from ..errors import SimulationError
from ..frame import GridSpec
from ..language.program import Pick, Program, Ref, Relation, Selector, BETWEEN
from ..vocabulary import Vocabulary, vocabulary
from .data import MAX_OBJECTS, Constraints, Obj, Sample, World, _Builder, _palette, _Retry, _targets
from .semantics import PART_WORDS, between, container_reach, contains, holds, part_reach, part_region, table_place

__all__ = ["FORM_SCENARIOS", "runnable_scenarios", "generate_form", "generate_form_batch", "render_form"]

FORM_SCENARIOS = ("between", "not", "ordinal", "distance", "size", "middle", "place", "part", "contain")


def runnable_scenarios(forms) -> tuple[str, ...]:
    """The scenarios a :class:`~.forms.Forms` instance can run: all, but ``part`` for weights that
    predate the part module (``has_parts`` false) and ``contain`` for those that predate the
    container module (``has_contain`` false)."""
    return tuple(n for n in FORM_SCENARIOS if (n != "part" or getattr(forms, "has_parts", True))
                 and (n != "contain" or getattr(forms, "has_contain", True)))


_AXES = ("leftmost", "rightmost", "frontmost", "backmost")
_PLACES = ("leftmost", "rightmost", "frontmost", "backmost", "middle", None)
_PLAIN_KINDS = ("direction", "adjacent", "proximity", "distance")
NOT_PLACE_RATE = 0.15  # "not" worlds whose relation is "on the table" (the target stacked on another object)


def _noise(b: _Builder, rng: random.Random, cats: list[str], taken: set[str], most: int) -> None:
    for _ in range(rng.randint(0, most)):
        if len(b.objects) >= MAX_OBJECTS:
            return
        n = rng.choice([c for c in cats if c not in taken])
        try:
            col = b.column(n)
        except _Retry:
            return
        b.add(n, b.attrs(n), (*col, 0))


def _same(b: _Builder, T: str, base: tuple, rng: random.Random) -> tuple:
    """A distractor's attributes: the target's (half the time) or another allowed look."""
    return base if rng.random() < 0.5 else b.attrs(T)


def _build(name: str, rng: random.Random, b: _Builder, vocab: Vocabulary) -> Ref:
    cats = b.pal.categories
    W, H = b.W, b.H
    T = rng.choice(cats)
    tat = b.attrs(T)
    if name == "between" or (name == "not" and rng.random() < 0.3):
        A, B = rng.sample([c for c in cats if c != T], 2)
        ca = b.column(A)
        cb = b.column(B, lambda c: 2 <= max(abs(c[0] - ca[0]), abs(c[1] - ca[1])) <= 8)
        b.add(A, b.attrs(A), (*ca, 0))
        b.add(B, b.attrs(B), (*cb, 0))
        inside = lambda c: between((*c, 0), (*ca, 0), (*cb, 0))  # noqa: E731
        rel = Relation(BETWEEN, Ref.make(A), name == "not", Ref.make(B))
        if rng.random() < 0.5:
            rel = Relation(BETWEEN, Ref.make(B), name == "not", Ref.make(A))
        first = b.column(T, inside if name == "between" else (lambda c: not inside(c)))
        b.add(T, tat, (*first, 0))
        for _ in range(rng.randint(1, 2)):
            col = b.column(T, (lambda c: not inside(c)) if name == "between" else inside)
            b.add(T, _same(b, T, tat, rng), (*col, 0))
        _noise(b, rng, cats, {T, A, B}, 3)
        return Ref.make(T, (), (rel,), vocab)
    if name == "not" and rng.random() < NOT_PLACE_RATE:  # "the T not on the table": the one on something
        S = rng.choice([c for c in cats if c != T])
        col = b.column(S, lambda c: b.allowed_column(T, c))
        b.add(S, b.attrs(S), (*col, 0))
        b.add(T, tat, (*col, 1))
        for _ in range(rng.randint(1, 2)):
            b.add(T, _same(b, T, tat, rng), (*b.column(T), 0))
        _noise(b, rng, cats, {T, S}, 3)
        return Ref.make(T, (), (Relation("on", Ref("table"), True),), vocab)
    if name == "not":
        R = rng.choice([c for c in cats if c != T])
        prep = vocab.preposition(rng.choice([p.name for p in vocab.prepositions if p.kind in _PLAIN_KINDS]))
        rc = b.column(R)
        b.add(R, b.attrs(R), (*rc, 0))
        rel_ok = lambda c: holds(prep, (c[0] - rc[0], c[1] - rc[1], 0))  # noqa: E731
        b.add(T, tat, (*b.column(T, lambda c: not rel_ok(c)), 0))
        for _ in range(rng.randint(1, 2)):
            b.add(T, _same(b, T, tat, rng), (*b.column(T, rel_ok), 0))
        _noise(b, rng, cats, {T, R}, 3)
        return Ref.make(T, (), (Relation(prep.name, Ref.make(R), True),), vocab)
    if name == "ordinal" and rng.random() < 0.2:  # a stack two high: the top / bottom one
        S = rng.choice([c for c in cats if c != T])
        col = b.column(T)
        b.add(T, tat, (*col, 0))
        b.add(T, _same(b, T, tat, rng), (*col, 1))
        if rng.random() < 0.5:
            b.add(S, b.attrs(S), (*b.column(S), 0))
        _noise(b, rng, cats, {T, S}, 3)
        return Ref.make(T, (), (), vocab, Selector(rng.choice(("topmost", "bottommost")), 1))
    if name in ("ordinal", "middle"):
        k = rng.choice((3, 5)) if name == "middle" else rng.randint(2, 5)
        if name == "middle" or rng.random() < 0.5:  # a row along one axis, 1–6 cells apart
            along = rng.randint(0, 1)
            step = rng.randint(1, 6 if k <= 3 else 3)
            jitter = 0 if rng.random() < 0.6 else 1
            span = step * (k - 1)
            n_along = W if along == 0 else H
            n_across = H if along == 0 else W
            if span >= n_along:
                raise _Retry
            start = rng.randint(0, n_along - 1 - span)
            across = rng.randint(jitter, n_across - 1 - jitter)
            for i in range(k):
                off = rng.randint(-jitter, jitter)
                c = (start + i * step, across + off) if along == 0 else (across + off, start + i * step)
                if c in b.columns:
                    raise _Retry
                b.add(T, _same(b, T, tat, rng), (*c, 0))
        else:
            for _ in range(k):
                b.add(T, _same(b, T, tat, rng), (*b.column(T), 0))
        _noise(b, rng, cats, {T}, 3)
        if name == "middle":
            return Ref.make(T, (), (), vocab, Selector("middle", 1))
        rank = rng.choice([1, 1, 2] + list(range(1, k + 1)))
        return Ref.make(T, (), (), vocab, Selector(rng.choice(_AXES), rank))
    if name == "distance":
        k = rng.randint(2, 4)
        word = rng.choice(("closest", "farthest"))
        rank = rng.choice([1, 1, 1] + list(range(1, k + 1)))
        ref = None
        if rng.random() >= 0.8:
            rank = 1  # the person at the front edge: "the mug closest to you" (the parser says frontmost)
        else:
            R = rng.choice([c for c in cats if c != T])
            b.add(R, b.attrs(R), (*b.column(R), 0))
            ref = Ref.make(R)
        for _ in range(k):
            b.add(T, _same(b, T, tat, rng), (*b.column(T), 0))
        _noise(b, rng, cats, {T} | ({ref.noun} if ref else set()), 3)
        return Ref.make(T, (), (), vocab, Selector(word, rank, ref))
    if name == "size":
        k = rng.randint(2, 3)
        word = rng.choice(("biggest", "smallest"))
        want = "big" if word == "biggest" else "small"
        other = "small" if want == "big" else "big"
        sizes = b.pal.allowed(T)[1]
        if want not in sizes or other not in sizes:
            raise _Retry
        b.add(T, (tat[0], want, tat[2]), (*b.column(T), 0))
        for _ in range(k - 1):
            at = _same(b, T, tat, rng)
            b.add(T, (at[0], other, at[2]), (*b.column(T), 0))
        _noise(b, rng, cats, {T}, 3)
        return Ref.make(T, (), (), vocab, Selector(word, 1))
    if name == "place":
        word = rng.choice(_PLACES)
        shape = (W, H, b.L)
        if word is None:  # "the T on the table": the other one is stacked on something
            S = rng.choice([c for c in cats if c != T])
            col = b.column(S, lambda c: b.allowed_column(T, c))
            b.add(S, b.attrs(S), (*col, 0))
            b.add(T, _same(b, T, tat, rng), (*col, 1))
            b.add(T, tat, (*b.column(T), 0))
            _noise(b, rng, cats, {T, S}, 3)
        else:
            inside = lambda c: table_place(word, (*c, 0), shape, vocab)  # noqa: E731
            b.add(T, tat, (*b.column(T, inside), 0))
            for _ in range(rng.randint(1, 2)):
                b.add(T, _same(b, T, tat, rng), (*b.column(T, lambda c: not inside(c)), 0))
            _noise(b, rng, cats, {T}, 3)
        table = Ref("table", (), (), None if word is None else Selector(word, 1))
        return Ref.make(T, (), (Relation("on", table),), vocab)
    if name == "part":
        return _build_part(rng, b, vocab, T, tat)
    if name == "contain":
        return _build_contain(rng, b, vocab, T, tat)
    raise SimulationError(f"unknown form scenario {name!r}; one of {', '.join(FORM_SCENARIOS)}")


_PART_NOUNS = {None: ("drawer", "compartment"), "topmost": ("drawer", "shelf"), "bottommost": ("drawer", "shelf"),
               "middle": ("drawer", "shelf"), "leftmost": ("compartment",), "rightmost": ("compartment",),
               "frontmost": ("compartment",), "backmost": ("compartment",)}


def _build_part(rng: random.Random, b: _Builder, vocab: Vocabulary, T: str, tat: tuple) -> Ref:
    """The ``part`` scenario: a whole, its part (:func:`~.semantics.part_region`), the target in it
    (or, negated, out of it) and 1–2 same-category objects on the other side."""
    cats = b.pal.categories
    wholes = [c for c in cats if c != T and part_reach(c, vocab) > 1]  # a cabinet, a caddy: parts past ±1 cell
    Wc = rng.choice(wholes) if wholes and rng.random() < 0.5 else rng.choice([c for c in cats if c != T])
    word = rng.choice(PART_WORDS)
    lo, hi = {"topmost": (0, b.L - 2), "bottommost": (1, b.L - 1)}.get(word, (0, b.L - 1))
    wz = rng.randint(lo, hi)
    cw = b.column(Wc)
    b.add(Wc, b.attrs(Wc), (*cw, wz))
    whole = (*cw, wz)
    reach = part_reach(Wc, vocab)  # the whole's extent: how far its parts reach
    span = range(-reach, reach + 1)
    foot = [(cw[0] + dx, cw[1] + dy, k) for dx in span for dy in span for k in range(b.L)
            if 0 <= cw[0] + dx < b.W and 0 <= cw[1] + dy < b.H and (cw[0] + dx, cw[1] + dy, k) != whole]
    inside = [c for c in foot if part_region(word, (c[0] - cw[0], c[1] - cw[1], c[2] - wz), reach)]
    other = [c for c in foot if c not in inside]
    negated = rng.random() < 0.15
    want, away = (other, inside) if negated else (inside, other)
    want = [c for c in want if b.allowed_column(T, c[:2])]
    if not want:
        raise _Retry
    used = {rng.choice(want)}
    b.add(T, tat, next(iter(used)))
    for _ in range(rng.randint(1, 2)):
        if rng.random() < 0.6:  # in another part of the same whole
            opts = [c for c in away if c not in used and b.allowed_column(T, c[:2])]
            if not opts:
                continue
            c = rng.choice(opts)
        else:  # elsewhere on the table
            col = b.column(T, lambda c: max(abs(c[0] - cw[0]), abs(c[1] - cw[1])) > reach)
            c = (*col, 0)
        used.add(c)
        b.add(T, _same(b, T, tat, rng), c)
    _noise(b, rng, cats, {T, Wc}, 2)
    prep = rng.choice(("in", "in", "inside", "on"))
    part = Ref(rng.choice(_PART_NOUNS[word]), (), (), None if word is None else Selector(word, 1), Ref.make(Wc))
    return Ref.make(T, (), (Relation(prep, part, negated),), vocab)


POINT_CONTAINER_RATE = 0.15  # contain worlds whose container has no extent (its column: the base Shift[in])
CONTAIN_STACK_RATE = 0.2  # contain worlds whose target rests on another object inside the container


def _build_contain(rng: random.Random, b: _Builder, vocab: Vocabulary, T: str, tat: tuple) -> Ref:
    """The ``contain`` scenario: a container, the target inside its footprint
    (:func:`~.semantics.contains`) — or, negated, outside it — and 1–2 same-category objects on the
    other side, most of them within a cell of the footprint's edge (the rim, just outside or just
    inside) or two layers up."""
    cats = b.pal.categories
    extent = [c for c in cats if c != T and container_reach(c, vocab) >= 1]
    point = [c for c in cats if c != T and container_reach(c, vocab) == 0]
    C = rng.choice(point) if not extent or rng.random() < POINT_CONTAINER_RATE else rng.choice(extent)
    reach = container_reach(C, vocab)
    cz = rng.choice((0, 0, 1))
    cc = b.column(C)
    b.add(C, b.attrs(C), (*cc, cz))
    span = range(-reach - 1, reach + 2)  # the footprint and its rim, one cell past it
    near = [(cc[0] + dx, cc[1] + dy, k) for dx in span for dy in span for k in range(b.L)
            if 0 <= cc[0] + dx < b.W and 0 <= cc[1] + dy < b.H]
    inside = [c for c in near if contains((c[0] - cc[0], c[1] - cc[1], c[2] - cz), reach)]
    outside = [c for c in near if c not in inside]
    negated = rng.random() < 0.15
    want, away = (outside, inside) if negated else (inside, outside)
    want = [c for c in want if b.allowed_column(T, c[:2])]  # the container's own cell too: inside it
    if not want:
        raise _Retry
    used = {(*cc, cz)}
    t = rng.choice(want)
    if not negated and rng.random() < CONTAIN_STACK_RATE and t[2] + 1 < b.L \
            and contains((t[0] - cc[0], t[1] - cc[1], t[2] + 1 - cz), reach) and t != (*cc, cz):
        S = rng.choice([c for c in cats if c not in (T, C)])  # the target rests on S, both inside
        b.add(S, b.attrs(S), t)
        used.add(t)
        t = (t[0], t[1], t[2] + 1)
    b.add(T, tat, t)
    used.add(t)
    for _ in range(rng.randint(1, 2)):
        if rng.random() < 0.7:  # on the other side of the container's edge
            opts = [c for c in away if c not in used and b.allowed_column(T, c[:2])]
            if not opts:
                continue
            c = rng.choice(opts)
        else:  # elsewhere on the table
            col = b.column(T, lambda c: max(abs(c[0] - cc[0]), abs(c[1] - cc[1])) > reach + 1)
            c = (*col, 0)
        used.add(c)
        b.add(T, _same(b, T, tat, rng), c)
    _noise(b, rng, cats, {T, C}, 2)
    prep = rng.choice(("in", "in", "inside"))
    return Ref.make(T, (), (Relation(prep, Ref.make(C), negated),), vocab)


def generate_form(name: str, rng: random.Random, constraints: Constraints | None = None, variant: str = "positive",
                  spec: GridSpec | None = None, vocab: Vocabulary | None = None) -> Sample:
    """One sample of the form scenario ``name`` (:data:`FORM_SCENARIOS`); ``constraints=None`` is the
    unconstrained (test) generator. ``variant``: ``"positive"`` or ``"absent"``."""
    if name not in FORM_SCENARIOS:
        raise SimulationError(f"unknown form scenario {name!r}; one of {', '.join(FORM_SCENARIOS)}")
    if variant not in ("positive", "absent"):
        raise SimulationError(f"variant must be positive or absent, got {variant!r}")
    vocab = vocab or vocabulary()
    spec = spec or GridSpec()
    pal = _palette(vocab, spec, constraints)
    for _ in range(200):
        b = _Builder(rng, pal, spec)
        try:
            ref = _build(name, rng, b, vocab)
        except _Retry:
            continue
        world = World(b.objects, spec)
        program = Program((Pick(ref),))
        targets = _targets(world, program, vocab)
        if len(targets[0][0]) != 1:
            continue  # the form does not single out one object here: draw again
        if variant == "absent":
            cell = next(iter(targets[0][0]))
            named = {r.noun for r in ref.walk()}
            n = next(i for i in range(len(world.objects)) if world.flat(i) == cell and world.objects[i].category == ref.noun)
            world.objects[n].category = rng.choice([c for c in pal.categories if c not in named])
            targets = _targets(world, program, vocab)
        return Sample(name, 0, variant, world, program, targets)  # type: ignore[arg-type]
    raise SimulationError(f"could not build a {name!r} world in 200 tries")  # pragma: no cover


def generate_form_batch(name: str, n: int, seed: int, constraints: Constraints | None = None,
                        negative_rate: float = 0.0, **kw) -> list[Sample]:
    """``n`` samples of ``name`` from one seed; a share ``negative_rate`` is absent."""
    rng = random.Random(seed)
    return [generate_form(name, rng, constraints, "absent" if rng.random() < negative_rate else "positive", **kw)
            for _ in range(n)]


_ORDINALS = {2: "second", 3: "third", 4: "fourth", 5: "fifth"}
_FROM = {"leftmost": "left", "rightmost": "right", "frontmost": "front", "backmost": "back"}
_ONE = {"leftmost": ("leftmost", "left-most", "{} on the far left"), "rightmost": ("rightmost", "{} on the far right"),
        "frontmost": ("frontmost", "front-most", "first {} from the front"),
        "backmost": ("backmost", "last {} from the front", "{} farthest from you"),
        "topmost": ("top", "topmost"), "bottommost": ("bottom", "bottommost"),
        "biggest": ("biggest", "largest"), "smallest": ("smallest",), "middle": ("middle", "central")}
_PLACE_TEXT = {"leftmost": ("on the left side of the table", "from the left side of the table"),
               "rightmost": ("on the right side of the table",), "frontmost": ("at the front of the table",),
               "backmost": ("at the back of the table", "on the back of the table"),
               "middle": ("from table center", "in the middle of the table", "in the center of the table"),
               None: ("on the table",)}


_PART_SIDE = {"topmost": "top", "bottommost": "bottom", "middle": "middle", "leftmost": "left", "rightmost": "right",
              "frontmost": "front", "backmost": "back"}


def _noun(name: str) -> str:
    return name.replace("_", " ")


def _text(ref: Ref, rng: random.Random) -> str:
    """An English phrase for a form scenario's expression (the parser maps it back)."""
    n = _noun(ref.noun)
    if ref.selector is not None:
        sel = ref.selector
        if sel.reference is not None:
            what = "closest" if sel.word == "closest" else "farthest"
            if sel.rank > 1:
                return f"the {_ORDINALS[sel.rank]} {what} {n} to the {_noun(sel.reference.noun)}"
            prep = rng.choice(("closest to", "nearest to")) if what == "closest" else rng.choice(("farthest from", "furthest from"))
            return f"the {n} {'that is ' if rng.random() < 0.2 else ''}{prep} the {_noun(sel.reference.noun)}"
        if sel.word in ("closest", "farthest"):  # the person at the front edge
            return f"the {n} {'closest to you' if sel.word == 'closest' else 'farthest from you'}"
        if sel.rank > 1:
            return f"the {_ORDINALS[sel.rank]} {n} from the {_FROM[sel.word]}"
        form = rng.choice(_ONE[sel.word])
        return f"the {form.format(n)}" if "{}" in form else f"the {form} {n}"
    rel = ref.relations[0]
    clause = "that is " if rng.random() < 0.3 else ""
    neg = "not " if rel.negated else ""
    if rel.object.part_of is not None:
        part = rel.object
        side = "" if part.selector is None else _PART_SIDE[part.selector.word] + " "
        whole = _noun(part.part_of.noun)
        said = f"the {side}{part.noun} of the {whole}" if rng.random() < 0.8 or not side or " " in whole \
            else f"the {whole}'s {side}{part.noun}"
        return f"the {n} {clause}{neg}{rel.preposition} {said}"
    if rel.second is not None:
        return f"the {n} {clause}{neg}between the {_noun(rel.object.noun)} and the {_noun(rel.second.noun)}"
    if rel.object.noun == "table":
        word = None if rel.object.selector is None else rel.object.selector.word
        if rel.negated:
            return f"the {n} {clause}not on the table"
        return f"the {n} {rng.choice(_PLACE_TEXT[word])}"
    return f"the {n} {clause}{neg}{rel.preposition} the {_noun(rel.object.noun)}"


def render_form(program: Program, rng: random.Random) -> str:
    """An English instruction for a form scenario's program (one pick)."""
    verb = rng.choice(("pick up", "grab", "take", "lift", "pick up"))
    return f"{verb} {_text(program.steps[0].object, rng)}"
