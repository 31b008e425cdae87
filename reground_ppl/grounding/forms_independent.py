r"""Independent test scenes for the forms past the paper's grammar — never trained on.

Written from the scene contract (CONTRACT.md: anchors in metres in the table frame, +x away from
the person, +y to the person's left, +z up; the default 0.8 × 0.8 × 0.3 m workspace) and the grid
definitions of :mod:`.semantics` alone, apart from :mod:`.forms_data` (whose worlds are cells drawn
on the training grid): every scene here is a *scene document* of metric positions laid out as a
person sets a table — rows of three at 5–30 cm spacings, objects at the table's edges and corners,
stacks two high, a cabinet with things in its drawers, a caddy with things in its compartments —
and an instruction in this module's own wording. The expected answer is the object the layout puts
there, kept only when the grid semantics (:mod:`.semantics`, on the cells the contract's grid
assigns) single it out; a layout whose answer the semantics do not single out is drawn again.

==============  ===========================================================================
form            the layout
==============  ===========================================================================
``between``     two references 10–30 cm apart (along x, y or a diagonal); the target on the
                segment, a same-category object 10 cm beside it or anywhere not between
``not``         "not next to / not near / not left of": one object within the relation, the
                target outside it (15–30 cm away)
``ordinal``     a row of three (5–30 cm apart) along x or y, at the table's edge half the time:
                leftmost … backmost, "second from the left", "last from the front"
``middle``      a row of three (5–30 cm apart): "the middle one"
``distance``    three objects 5–30 cm from a reference: closest / farthest to it
``size``        one big and two small (or the reverse): biggest / smallest
``place``       one object in a third of the table (left / right side, front, back, center),
                the others out of it
``stack``       stacks two high (an object on a box, 7.5 cm up): the top one, the one on the
                box, the one on the table
``part``        a cabinet (its centre 11 cm up) with one object in a drawer — anywhere over the
                cabinet's footprint, up to 7 cm off its centre — and one in another or beside it;
                a caddy with objects in two compartments, 4–14.5 cm from its centre
``contain``     a container (a basket 16 cm wide, a tray 28 cm, a bowl 14 cm) with one object in it —
                at its centre, anywhere over its footprint, at its rim, or stacked on a box
                inside it — and a same-category object just outside its rim (5 cm past the
                footprint's edge), stacked on a box outside, or elsewhere; "the X in / inside /
                from the basket", "the X not in the basket"
``into``        "put the X in the basket / tray / bowl" (the container empty, or holding one
                thing at its centre, a basket or a tray): right when the place step's reference is the container, the
                spot lies inside its footprint (:func:`~.semantics.contains` on the contract's
                grid) and 4 cm or more from what is in it already (beside it, not onto it)
``none``        an instruction that describes nothing: the third of two, the middle of two, "not
                on the table" when every one is, between two things 5 cm apart, an empty drawer —
                right when the grounding has no referent or ``p(g) < 1/2`` (relabelling asks or
                refuses rather than acts)
==============  ===========================================================================

Every scene also has 0–3 other things on it (:data:`CLUTTER`: categories no instruction names).
:func:`independent_scenes` gives the cases; :func:`run_independent` grounds each through the
shipped path (the spaCy parse, the executor with the trained modules, :func:`~.ground.ground`)
and reports the accuracy per form — ``reground bench forms``.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass
from typing import Any, Callable

from ..anchoring.scene import Scene, parse_scene
from ..frame import GridSpec
from ..vocabulary import Vocabulary, vocabulary
from .semantics import between, container_reach, contains, holds, part_reach, part_region, select, table_place

__all__ = ["FORMS", "NONE", "CLUTTER", "Case", "independent_scenes", "run_independent"]

FORMS = ("between", "not", "ordinal", "middle", "distance", "size", "place", "stack", "part", "contain", "into", "none")
INSIDE = "inside"  # the expected answer of an "into" case: the place step puts the object in the container
INTO_GAP = 0.04  # an "into" spot keeps this far (horizontally) from what is in the container already
CONTAINERS = {"basket": 0.04, "tray": 0.02, "bowl": 0.03}  # a container's centre height (metres)
NONE = "none"  # the expected answer of a "none" case: no referent
# things a person puts on a table (all in the vocabulary); references are drawn from the same list
THINGS = ("mug", "bowl", "cup", "apple", "can", "ball", "plate", "bottle", "book", "box", "banana", "ramekin")
Z_TABLE = 0.03  # an object's centre height on the table (layer 0 of 7.5 cm)
Z_STACKED = 0.105  # on a box: the second layer
SPEC = GridSpec()


@dataclass(frozen=True)
class Case:
    """One scene document (CONTRACT.md), an instruction and the id of the anchor it means
    (:data:`NONE` when it describes nothing)."""

    form: str
    scene: dict
    instruction: str
    expected: str
    note: str  # the layout, for a failure's message


class _Layout:
    """Anchors being placed: metric positions, one category a anchor."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.anchors: list[dict] = []
        self.counts: dict[str, int] = {}

    def add(self, category: str, x: float, y: float, z: float = Z_TABLE, size: str | None = None) -> str:
        self.counts[category] = self.counts.get(category, 0) + 1
        aid = f"{category}-{self.counts[category]}"
        a: dict[str, Any] = {"id": aid, "position": [round(x, 4), round(y, 4), round(z, 4)], "labels": {category: 1.0}}
        if size is not None:
            a["size"] = size
        self.anchors.append(a)
        return aid

    def cell(self, aid: str) -> tuple[int, int, int]:
        pos = next(a["position"] for a in self.anchors if a["id"] == aid)
        return SPEC.cell_of(pos)

    def cells_of(self, category: str) -> dict[str, tuple[int, int, int]]:
        return {a["id"]: SPEC.cell_of(a["position"]) for a in self.anchors if category in a["labels"]}

    def free(self, x: float, y: float, gap: float = 0.07) -> bool:
        return all(max(abs(x - a["position"][0]), abs(y - a["position"][1])) >= gap for a in self.anchors)

    def spot(self, ok: Callable[[float, float], bool] = lambda x, y: True, gap: float = 0.07) -> tuple[float, float]:
        for _ in range(200):
            x, y = self.cell_centre(self.rng.uniform(0.02, 0.78), self.rng.uniform(-0.38, 0.38))
            if self.free(x, y, gap) and ok(x, y):
                return x, y
        raise _Again

    def cell_centre(self, x: float, y: float) -> tuple[float, float]:
        """The centre of the 5 cm cell holding (x, y), jittered by up to 1 cm: a position that no
        rounding moves to a neighbouring cell."""
        i, j, _ = SPEC.cell_of((x, y, Z_TABLE))
        cx, cy, _ = SPEC.cell_center((i, j, 0))
        return cx + self.rng.uniform(-0.01, 0.01), cy + self.rng.uniform(-0.01, 0.01)

    def doc(self) -> dict:
        return {"workspace": {"x": [0.0, 0.8], "y": [-0.4, 0.4], "z": [0.0, 0.3]}, "anchors": list(self.anchors)}


class _Again(Exception):
    """The layout does not fit or its answer is not unique: draw again."""


def _unique(picked, cells: dict[str, tuple]) -> str:
    ids = [aid for aid, c in cells.items() if c in picked]
    if len(ids) != 1 or len(picked) != 1:
        raise _Again
    return ids[0]


def _two(rng: random.Random, *avoid: str) -> tuple[str, str]:
    a = rng.choice([t for t in THINGS if t not in avoid])
    return a, rng.choice([t for t in THINGS if t not in avoid and t != a])


_SIDE = {"leftmost": "left", "rightmost": "right", "frontmost": "front", "backmost": "back"}
_AXIS_WORD = {"leftmost": ("leftmost", "one on the far left"), "rightmost": ("rightmost", "one on the far right"),
              "frontmost": ("frontmost", "one closest to you"), "backmost": ("backmost", "one farthest from you")}


def _row(L: _Layout, T: str, along: int, spacing: float, edge: bool) -> list[str]:
    """Three T in a row along x (``along`` 0) or y (1), ``spacing`` apart; at the table's edge."""
    rng = L.rng
    span = 2 * spacing
    if along == 0:
        x0 = rng.uniform(0.03, 0.77 - span)
        y = rng.choice((-0.375, 0.375)) if edge else rng.uniform(-0.3, 0.3)
        pts = [(x0 + k * spacing, y) for k in range(3)]
    else:
        y0 = rng.uniform(-0.37, 0.37 - span)
        x = rng.choice((0.025, 0.775)) if edge else rng.uniform(0.1, 0.7)
        pts = [(x, y0 + k * spacing) for k in range(3)]
    ids = []
    for x, y in pts:
        cx, cy = L.cell_centre(x, y)
        if not L.free(cx, cy, 0.045):
            raise _Again
        ids.append(L.add(T, cx, cy))
    return ids


def _case(form: str, rng: random.Random, vocab: Vocabulary) -> Case:
    L = _Layout(rng)
    T, R = _two(rng)
    spacing = rng.choice((0.05, 0.10, 0.15, 0.20, 0.25, 0.30))
    if form == "between":
        A, B = R, rng.choice([t for t in THINGS if t not in (T, R)])
        s = rng.choice((0.10, 0.15, 0.20, 0.25, 0.30))
        d = rng.choice(((1, 0), (0, 1), (1, 1), (1, -1)))
        n = (d[0] ** 2 + d[1] ** 2) ** 0.5
        ax, ay = L.spot(lambda x, y: 0.0 < x + s * d[0] / n < 0.8 and -0.4 < y + s * d[1] / n < 0.4)
        bx, by = L.cell_centre(ax + s * d[0] / n, ay + s * d[1] / n)
        a, b = L.add(A, ax, ay), L.add(B, bx, by)
        tx, ty = L.cell_centre((ax + bx) / 2, (ay + by) / 2)
        if not L.free(tx, ty, 0.045):
            raise _Again
        target = L.add(T, tx, ty)
        if rng.random() < 0.5:  # just off the segment: 10 cm to the side of the target
            ox, oy = L.cell_centre(tx - 0.10 * d[1] / n, ty + 0.10 * d[0] / n)
            if not (0 < ox < 0.8 and -0.4 < oy < 0.4) or not L.free(ox, oy, 0.045):
                raise _Again
            L.add(T, ox, oy)
        else:
            L.add(T, *L.spot(lambda x, y: not between(SPEC.cell_of((x, y, Z_TABLE)), L.cell(a), L.cell(b))))
        first, second = (A, B) if rng.random() < 0.5 else (B, A)
        text = f"pick up the {T} between the {first} and the {second}"
        picked = {c for c in L.cells_of(T).values() if between(c, L.cell(a), L.cell(b))}
    elif form == "not":
        prep = vocab.preposition(rng.choice(("next to", "near", "left of", "in front of")))
        r = L.add(R, *L.spot())
        rc = L.cell(r)
        rel = lambda x, y: holds(prep, tuple(p - q for p, q in zip(SPEC.cell_of((x, y, Z_TABLE)), rc)))  # noqa: E731
        L.add(T, *L.spot(rel, 0.045))
        target = L.add(T, *L.spot(lambda x, y: not rel(x, y) and 0.15 <= max(abs(x - L.anchors[0]["position"][0]),
                                                                               abs(y - L.anchors[0]["position"][1])) <= 0.30))
        text = f"grab the {T} that is not {prep.name} the {R}"
        picked = {c for c in L.cells_of(T).values() if not holds(prep, tuple(p - q for p, q in zip(c, rc)))}
    elif form in ("ordinal", "middle"):
        along = rng.randint(0, 1)
        ids = _row(L, T, along, spacing, edge=rng.random() < 0.5)
        if rng.random() < 0.5:
            L.add(R, *L.spot())
        cells = L.cells_of(T)
        if form == "middle":
            text = f"pick up the middle {T}"
            picked = select("middle", 1, cells.values(), vocab)
        else:
            words = ("backmost", "frontmost") if along == 0 else ("leftmost", "rightmost")
            word = rng.choice(words)
            rank = rng.choice((1, 1, 2, 3))
            if rank == 1:
                phrase = rng.choice(_AXIS_WORD[word])
                text = f"pick up the {phrase.replace('one', T, 1)}" if phrase.startswith("one") else \
                    f"pick up the {phrase} {T}"
            elif rank == 3 and rng.random() < 0.5:  # the third of three from a side is the last from it
                text = f"pick up the last {T} from the {_SIDE[word]}"
            else:
                text = f"pick up the {('second', 'third')[rank - 2]} {T} from the {_SIDE[word]}"
            picked = select(word, rank, cells.values(), vocab)
        target = _unique(picked, cells)
        return Case(form, L.doc(), text, target, f"row along {'xy'[along]} {spacing:.2f} m")
    elif form == "distance":
        r = L.add(R, *L.spot(lambda x, y: 0.2 < x < 0.6 and -0.2 < y < 0.2))
        rx, ry, _ = L.anchors[0]["position"]
        for dist in rng.sample((0.05, 0.10, 0.15, 0.20, 0.25, 0.30), 3):
            ang = rng.uniform(0, 2 * math.pi)
            x, y = L.cell_centre(rx + dist * math.cos(ang), ry + dist * math.sin(ang))
            if not (0 < x < 0.8 and -0.4 < y < 0.4) or not L.free(x, y, 0.045):
                raise _Again
            L.add(T, x, y)
        word = rng.choice(("closest", "farthest"))
        said = rng.choice(("closest to", "nearest to")) if word == "closest" else "farthest from"
        text = f"take the {T} {said} the {R}"
        picked = select(word, 1, L.cells_of(T).values(), vocab, L.cell(r))
        target = _unique(picked, L.cells_of(T))
    elif form == "size":
        word = rng.choice(("biggest", "smallest"))
        odd, rest = ("big", "small") if word == "biggest" else ("small", "big")
        target = L.add(T, *L.spot(), size=odd)
        for _ in range(rng.randint(1, 2)):
            L.add(T, *L.spot(), size=rest)
        text = f"pick up the {word} {T}"
        big = {c for aid, c in L.cells_of(T).items()
               if next(a for a in L.anchors if a["id"] == aid).get("size") == "big"}
        picked = select(word, 1, L.cells_of(T).values(), vocab, None, big)
    elif form == "place":
        word = rng.choice(("leftmost", "rightmost", "frontmost", "backmost", "middle"))
        inside = lambda x, y: table_place(word, SPEC.cell_of((x, y, Z_TABLE)), SPEC.shape, vocab)  # noqa: E731
        target = L.add(T, *L.spot(inside))
        for _ in range(rng.randint(1, 2)):
            L.add(T, *L.spot(lambda x, y: not inside(x, y)))
        said = {"leftmost": "on the left side of the table", "rightmost": "on the right side of the table",
                "frontmost": "at the front of the table", "backmost": "at the back of the table",
                "middle": rng.choice(("in the middle of the table", "from table center"))}[word]
        text = f"pick up the {T} {said}"
        picked = {c for c in L.cells_of(T).values() if table_place(word, c, SPEC.shape, vocab)}
    elif form == "stack":
        box = L.add("box", *L.spot())
        bx, by, _ = L.anchors[0]["position"]
        up = L.add(T, bx, by, Z_STACKED)
        down = L.add(T, *L.spot())
        kind = rng.choice(("top", "on box", "on table"))
        on = vocab.preposition("on")
        if kind == "top":
            text, target = f"pick up the top {T}", up
            picked = select("topmost", 1, L.cells_of(T).values(), vocab)
        elif kind == "on box":
            text, target = f"lift the {T} from the box", up
            picked = {c for c in L.cells_of(T).values()
                      if holds(on, tuple(p - q for p, q in zip(c, L.cell(box))))}
        else:
            text, target = f"pick up the {T} on the table", down
            occupied = {L.cell(a["id"]) for a in L.anchors}
            picked = {c for c in L.cells_of(T).values() if c[2] == 0 or (c[0], c[1], c[2] - 1) not in occupied}
    elif form == "part":
        if rng.random() < 0.5:
            whole, z = "cabinet", 0.11  # layer 1: drawers at layers 0 (bottom), 1 (middle), 2–3 (top)
            words = ("topmost", "bottommost")
            noun = rng.choice(("drawer", "layer"))
            heights = {"topmost": 0.19, "bottommost": 0.03}
        else:
            whole, z = "caddy", 0.04
            words = ("backmost", "frontmost", "leftmost", "rightmost")
            noun = "compartment"
            heights = {}
        reach = part_reach(whole, vocab) * 0.05  # the whole's extent: a caddy's side compartments 5–15 cm out
        wx, wy = L.spot(lambda x, y: 0.03 + reach < x < 0.77 - reach and -0.37 + reach < y < 0.37 - reach, 0.12)
        w = L.add(whole, wx, wy, z)
        wc = L.cell(w)
        word, other = rng.sample(words, 2)

        def into(side: str) -> tuple[float, float, float]:
            if side in heights:  # a drawer: anywhere over the cabinet's footprint
                off = reach - 0.03
                return wx + rng.uniform(-off, off), wy + rng.uniform(-off, off), heights[side]
            out, across = rng.uniform(0.04, reach - 0.005), rng.uniform(-0.02, 0.02)
            d = {"backmost": (out, across), "frontmost": (-out, across), "leftmost": (across, out),
                 "rightmost": (across, -out)}
            dx, dy = d[side]
            return wx + dx, wy + dy, z

        target = L.add(T, *into(word))
        if rng.random() < 0.5:
            L.add(T, *into(other))
        else:
            L.add(T, *L.spot(lambda x, y: max(abs(x - wx), abs(y - wy)) > reach + 0.1))
        side = {"topmost": "top", "bottommost": "bottom", "backmost": "back", "frontmost": "front",
                "leftmost": "left", "rightmost": "right"}[word]
        text = rng.choice((f"pick up the {T} in the {side} {noun} of the {whole}",
                           f"take the {T} from the {side} {noun} of the {whole}"))
        picked = {c for c in L.cells_of(T).values()
                  if part_region(word, tuple(p - q for p, q in zip(c, wc)), part_reach(whole, vocab))}
    elif form in ("contain", "into"):
        return _contained(form, L, T, vocab)
    elif form == "none":
        return _no_referent(L, T, R, spacing, vocab)
    else:
        raise ValueError(f"unknown form {form!r}; one of {', '.join(FORMS)}")
    if _unique(picked, L.cells_of(T)) != target:
        raise _Again  # the semantics single out another object than the layout meant
    return Case(form, L.doc(), text, target, f"spacing {spacing:.2f} m")


def _contained(form: str, L: _Layout, T: str, vocab: Vocabulary) -> Case:
    """A container of one of three widths and things in it, at its rim, just outside it and
    stacked (the module docstring's ``contain`` and ``into``)."""
    rng = L.rng
    C = rng.choice(sorted(c for c in CONTAINERS if c != T))  # a bowl is never in itself
    reach = container_reach(C, vocab)
    cell = SPEC.cell_size[0]
    margin = (reach + 2) * cell
    cx, cy = L.spot(lambda x, y: margin < x < 0.8 - margin and -0.4 + margin < y < 0.4 - margin, 0.12)
    c = L.add(C, cx, cy, CONTAINERS[C])
    cc = L.cell(c)

    def at(k: tuple[int, int], z: float = Z_TABLE) -> tuple[float, float, float]:
        """The centre of the cell ``k`` cells from the container's, jittered by up to 1 cm."""
        x, y, _ = SPEC.cell_center((cc[0] + k[0], cc[1] + k[1], 0))
        return x + rng.uniform(-0.01, 0.01), y + rng.uniform(-0.01, 0.01), z

    ring = lambda r: [(i, j) for i in range(-r, r + 1) for j in range(-r, r + 1) if max(abs(i), abs(j)) == r]  # noqa: E731
    if form == "into":
        if reach >= 2 and rng.random() < 0.5:  # one thing in it already (a bowl holds one)
            L.add(rng.choice([t for t in THINGS if t not in (T, C)]), *at((0, 0)))
        obj = L.add(T, *L.spot(lambda x, y: max(abs(x - cx), abs(y - cy)) > margin + 0.05))
        prep = rng.choice(("in", "into", "inside"))
        text = rng.choice((f"put the {T} {prep} the {C}", f"pick up the {T} and place it {prep} the {C}"))
        return Case(form, L.doc(), text, f"{INSIDE}:{c}:{reach}", f"{C} (reach {reach}), {obj}")
    kind = rng.choice(("centre", "footprint", "rim", "stacked"))
    k = {"centre": (0, 0), "rim": rng.choice(ring(reach)),
         "footprint": rng.choice([(i, j) for i in range(-reach, reach + 1) for j in range(-reach, reach + 1)]),
         "stacked": rng.choice([(i, j) for i in range(-reach, reach + 1) for j in range(-reach, reach + 1) if i or j])}[kind]
    negated = rng.random() < 0.25
    if kind == "stacked":
        L.add("box", *at(k))
        inside = L.add(T, *at(k, Z_STACKED))
    else:
        inside = L.add(T, *at(k))
    other = rng.choice(("just outside", "stacked outside", "elsewhere"))
    if other == "just outside":
        outside = L.add(T, *at(rng.choice(ring(reach + 1))))
    elif other == "stacked outside":
        k2 = rng.choice(ring(reach + 2))
        L.add("box", *at(k2))
        outside = L.add(T, *at(k2, Z_STACKED))
    else:
        outside = L.add(T, *L.spot(lambda x, y: max(abs(x - cx), abs(y - cy)) > margin + 0.05))
    if negated:
        text, target = rng.choice((f"pick up the {T} that is not in the {C}", f"grab the {T} not inside the {C}")), outside
    else:
        text = rng.choice((f"pick up the {T} in the {C}", f"grab the {T} inside the {C}", f"take the {T} from the {C}",
                           f"lift the {T} that is in the {C}"))
        target = inside
    picked = {t for t in L.cells_of(T).values() if contains(tuple(p - q for p, q in zip(t, cc)), reach) != negated}
    if _unique(picked, L.cells_of(T)) != target:
        raise _Again
    return Case(form, L.doc(), text, target, f"{C} (reach {reach}), {kind}, the other {other}")


CLUTTER = ("lemon", "spoon", "toy", "key", "egg", "jar", "pear", "fork")  # never named by an instruction


def _with_clutter(case: Case, rng: random.Random) -> Case:
    """0–3 other things on the table (categories no instruction here names), each 7 cm clear of
    every anchor: a table is rarely bare, and they change no answer."""
    L = _Layout(rng)
    L.anchors = [dict(a) for a in case.scene["anchors"]]
    for _ in range(rng.randint(0, 3)):
        try:
            L.add(rng.choice(CLUTTER), *L.spot())
        except _Again:
            break
    return Case(case.form, L.doc(), case.instruction, case.expected, case.note)


def _no_referent(L: _Layout, T: str, R: str, spacing: float, vocab: Vocabulary) -> Case:
    """An instruction that describes nothing here (the expected answer is none): the third of
    two, the middle of two, "not on the table" when every one is, between two things 5 cm apart,
    in an empty drawer."""
    rng = L.rng
    kind = rng.choice(("third of two", "middle of two", "not on the table", "between touching", "empty drawer"))
    if kind in ("third of two", "middle of two", "not on the table"):
        for _ in range(2):
            L.add(T, *L.spot())
        cells = list(L.cells_of(T).values())
        if kind == "third of two":
            word = rng.choice(("leftmost", "rightmost", "frontmost", "backmost"))
            text = f"pick up the third {T} from the {_SIDE[word]}"
            picked = select(word, 3, cells, vocab)
        elif kind == "middle of two":
            text, picked = f"pick up the middle {T}", select("middle", 1, cells, vocab)
        else:
            text, picked = f"pick up the {T} that is not on the table", {c for c in cells if c[2] > 0}
    elif kind == "between touching":
        A = rng.choice([t for t in THINGS if t not in (T, R)])
        ax, ay = L.spot(lambda x, y: x < 0.7, 0.1)
        a, b = L.add(R, ax, ay), L.add(A, *L.cell_centre(ax + 0.05, ay))
        L.add(T, *L.spot(gap=0.1))
        text = f"pick up the {T} between the {R} and the {A}"
        picked = {c for c in L.cells_of(T).values() if between(c, L.cell(a), L.cell(b))}
    else:
        wx, wy = L.spot(lambda x, y: 0.1 < x < 0.7 and -0.3 < y < 0.3, 0.12)
        w = L.add("cabinet", wx, wy, 0.11)
        L.add(T, wx, wy, 0.03)  # in the bottom drawer; the top one holds nothing
        text = f"pick up the {T} in the top drawer of the cabinet"
        picked = {c for c in L.cells_of(T).values()
                  if part_region("topmost", tuple(p - q for p, q in zip(c, L.cell(w))), part_reach("cabinet", vocab))}
    if len(picked) == 1:
        raise _Again
    return Case("none", L.doc(), text, NONE, kind)


def independent_scenes(form: str, n: int, seed: int, vocab: Vocabulary | None = None) -> list[Case]:
    """``n`` cases of ``form`` (:data:`FORMS`) from one seed; each answer checked against the grid
    semantics (a layout whose answer they do not single out is drawn again)."""
    vocab = vocab or vocabulary()
    if form not in FORMS:
        raise ValueError(f"unknown form {form!r}; one of {', '.join(FORMS)}")
    rng = random.Random(f"{form}/{seed}")
    out: list[Case] = []
    while len(out) < n:
        for _ in range(500):
            try:
                case = _case(form, rng, vocab)
            except _Again:
                continue
            case = _with_clutter(case, rng)
            parse_scene(case.scene, vocab)  # a valid scene document, as any user would write it
            out.append(case)
            break
        else:  # pragma: no cover - the layouts above always fit somewhere
            raise RuntimeError(f"no {form!r} layout in 500 tries")
    return out


def _put_inside(doc: dict, scene: Scene, expected: str) -> str:
    """``expected`` (``inside:<container>:<reach>``) when the place step puts its object in the
    container — its reference, and a spot whose cell lies in the footprint — else what it did."""
    _, container, reach = expected.split(":")
    place = doc["steps"][-1]
    if place.get("action") != "place" or place.get("reference") != container or place.get("position") is None:
        return f"placed {place.get('relation')} {place.get('reference')}"
    spec = GridSpec(SPEC.shape, scene.workspace)
    t, c = spec.cell_of(place["position"]), spec.cell_of(scene.anchor(container).position)
    if not contains(tuple(p - q for p, q in zip(t, c)), int(reach)):
        return f"placed at {place['position']} (cell {t}), off the {container}'s footprint around {c}"
    for a in scene.anchors:  # beside what is in it already, not onto it
        if a.id not in (container, place.get("object")) and \
                math.hypot(a.position[0] - place["position"][0], a.position[1] - place["position"][1]) < INTO_GAP:
            return f"placed at {place['position']}, onto {a.id}"
    return expected


def run_independent(grounder, forms=FORMS, n: int = 50, seed: int = 0,
                    progress: Callable[[int, int], None] | None = None) -> dict:
    """Ground every case through the shipped path and report, per form, the share whose pick
    targets the expected anchor (and the failures' instructions)."""
    from ..errors import RegroundError
    from ..language.parse import parse_instruction
    from .ground import ground

    out: dict = {"forms": {}, "seed": seed, "scenes_per_form": n}
    has_parts = getattr(grounder.forms, "has_parts", True)
    if "part" in forms and not has_parts:
        out["not_run"] = {"part": "the forms weights predate the part module"}
        forms = tuple(f for f in forms if f != "part")
    if not getattr(grounder.forms, "has_contain", True) and {"contain", "into"} & set(forms):
        out.setdefault("not_run", {}).update({f: "the forms weights predate the container module"
                                              for f in ("contain", "into") if f in forms})
        forms = tuple(f for f in forms if f not in ("contain", "into"))
    t0 = time.perf_counter()
    for k, form in enumerate(forms):
        cases = independent_scenes(form, n, seed, grounder.vocab)
        if not has_parts:  # "none" cases in an empty drawer need the part module
            cases = [c for c in cases if c.note != "empty drawer"]
        ok, failures = 0, []
        for case in cases:
            scene: Scene = parse_scene(case.scene, grounder.vocab)
            try:
                doc = ground(grounder, scene, parse_instruction(case.instruction))
                got = doc["steps"][0].get("target")
                if case.expected.startswith(INSIDE + ":"):
                    got = _put_inside(doc, scene, case.expected)
                if case.expected == NONE and (not doc["grounded"] or doc["log_likelihood"] < math.log(0.5)):
                    got = NONE
            except RegroundError as exc:
                got = f"error: {exc}"
            if got == case.expected:
                ok += 1
            elif len(failures) < 5:
                failures.append({"instruction": case.instruction, "expected": case.expected, "got": got,
                                 "layout": case.note})
        out["forms"][form] = {"accuracy": round(ok / max(len(cases), 1), 6), "scenes": len(cases),
                              "failures": failures}
        if progress:
            progress(k + 1, len(forms))
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out
