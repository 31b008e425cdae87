r"""An independent generator of evaluation scenes for relabelling — never trained on.

Written from CONTRACT.md's semantics alone, in metres and in the table frame, and sharing no code
with the grounder's training worlds (:mod:`reground_ppl.grounding.data`, which places objects on grid
cells): positions are continuous over the whole workspace, edges and corners included; every attribute
is a word, a perception-like distribution, or — where nothing depends on it — left out (CONTRACT.md
makes them optional); perception priors follow the anchoring system's rule (top-1 label alone above 0.95, top-2 above 0.65, else
top-3); categories, colours, sizes and shapes are drawn from the whole vocabulary; a category may
appear several times with contrasting colours; and *lures* — anchors whose top label is something
else but which list a named noun second — are everywhere.

A relation :math:`\mathrm{REL}(t, r)` is judged on the horizontal offset :math:`d = t - r` (metres).
For a direction word with unit axis :math:`u` (left +y, right −y, behind +x, in front −x) a
partner is *clearly inside* when :math:`s = d\cdot u \in [0.10, 0.30]` and the sideways offset
:math:`|d_\perp| \le 0.4\,s` (within 22° of the axis), and *clearly outside* when :math:`s \le -0.05`
or :math:`|d_\perp| \ge 2.5\,|s| + 0.10`. Two-axis words (front left …) want both components in
[0.08, 0.22] and are clearly outside when one of them is ≤ −0.05. "next to" wants
:math:`\lVert d \rVert \in [0.06, 0.09]`, "near" :math:`[0.06, 0.14]`; both are clearly outside
beyond 0.30 m. Objects stand at least 6 cm apart.

Kinds (each scene knows its expected answer — the true labels, the expected target or reference,
and whether a question is due):

``target``
    "pick up the pear": the pear's top label is wrong and *pear* is its second label (a lure may
    list *pear* too, then a colour the lure does not have is said).
``reference``
    "put it left of the pear" with an object held: the reference is one anchor's second label.
``tie``
    two anchors list the named noun second with identical priors and look alike: a question is due.
``implied-reference``
    "get the red tomato to the right of the hammer": the hammer is one anchor's second label; the
    target is told apart from other tomatoes by colour and by the relation.
``consistent``
    every referent exists by its top label, perceived at 0.65–0.99 (with colour contrasts within
    the category, and relational variants); one or two lures list a named noun second;
    same-category distractors are uncertain about their own labels. Nothing may be relabelled and
    no question asked.
``large``
    the kinds above, 18–30 anchors.

One kind beyond :data:`KINDS` (the relabelling suite's) serves the dialogue's risk calibration
(:mod:`.risk`, :data:`DIALOGUE_KINDS`):

``uncertain-pair``
    "pick up the pear" where two anchors list *pear* with uncertain probabilities
    :math:`p_1, p_2 \sim U(0.2, 0.8)` (first or second label) and the truth is drawn from those
    priors (each is a pear with its probability, at least one is): perception's probabilities taken
    at their word. The person means the pear — one of the two at random when both are; then a
    question is due. The pair is alike in colour half the time.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace

from ..anchoring.scene import Anchor, Scene
from ..frame import DEFAULT_WORKSPACE
from ..language.program import IT, Pick, Place, Program, Ref, Relation
from ..vocabulary import vocabulary

__all__ = ["EvalCase", "KINDS", "BASE_KINDS", "DIALOGUE_KINDS", "eval_case", "eval_cases", "inside", "outside",
           "RELATIONS"]

BASE_KINDS = ("target", "reference", "tie", "implied-reference", "consistent")
KINDS = BASE_KINDS + ("large",)
DIALOGUE_KINDS = ("uncertain-pair",)
PAIR_PRIOR = (0.2, 0.8)  # uncertain-pair: each anchor's probability of the named noun
AXES = {"left of": (0.0, 1.0), "right of": (0.0, -1.0), "behind": (1.0, 0.0), "in front of": (-1.0, 0.0)}
DIAGONALS = {"front left of": (-1.0, 1.0), "front right of": (-1.0, -1.0), "back left of": (1.0, 1.0),
             "back right of": (1.0, -1.0)}
CLOSE = {"next to": (0.06, 0.09), "near": (0.06, 0.14)}
RELATIONS = tuple(AXES) + tuple(DIAGONALS) + tuple(CLOSE)
REFERENT_TOP = (0.65, 0.99)  # consistent scenes: the referents' own top-label probability
MISSING = 0.2  # an attribute nothing depends on is left out this often (CONTRACT: all optional)
SOFT = 0.3  # an attribute is a distribution, as perception writes it, this often
MIN_GAP = 0.06  # metres between object centres
EDGE = 0.01  # how close to the workspace's border a centre may be
PICK_VERBS = ("pick up", "grab", "fetch", "get", "take", "hand me")
PUT_VERBS = ("put it", "place it", "drop it", "set it", "move it")


@dataclass(frozen=True)
class EvalCase:
    """A scene, its instruction, and the expected answer."""

    kind: str
    seed: int
    scene: Scene
    instruction: str
    program: Program  # what the instruction means (the parser must produce it)
    truth: dict[str, str]  # anchor id → true category
    expect: str | None  # the expected target (pick) or reference (place); None for a tie
    ask: bool  # whether a question is due
    relation: str | None = None
    partner_distance: float | None = None  # metres between target and reference (relational)
    base: str = ""  # the construction (the kind itself, or for ``large`` the kind it scales up)


# --- geometry in metres ---------------------------------------------------------------------------


def inside(rel: str, d: tuple[float, float]) -> bool:
    """``d = target − reference`` (x, y in metres) is clearly inside ``rel`` (module docstring)."""
    dx, dy = d
    if rel in AXES:
        ux, uy = AXES[rel]
        s, perp = dx * ux + dy * uy, abs(-dx * uy + dy * ux)
        return 0.10 <= s <= 0.30 and perp <= 0.4 * s
    if rel in DIAGONALS:
        ux, uy = DIAGONALS[rel]
        return 0.08 <= dx * ux <= 0.22 and 0.08 <= dy * uy <= 0.22
    lo, hi = CLOSE[rel]
    return lo <= math.hypot(dx, dy) <= hi


def outside(rel: str, d: tuple[float, float]) -> bool:
    """``d`` is clearly outside ``rel`` (module docstring)."""
    dx, dy = d
    if rel in AXES:
        ux, uy = AXES[rel]
        s, perp = dx * ux + dy * uy, abs(-dx * uy + dy * ux)
        return s <= -0.05 or perp >= 2.5 * abs(s) + 0.10
    if rel in DIAGONALS:
        ux, uy = DIAGONALS[rel]
        return dx * ux <= -0.05 or dy * uy <= -0.05
    return math.hypot(dx, dy) >= 0.30


class _Table:
    """Positions drawn uniformly over the workspace, at least :data:`MIN_GAP` apart."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        ws = DEFAULT_WORKSPACE
        self.x = (ws.lo[0] + EDGE, ws.hi[0] - EDGE)
        self.y = (ws.lo[1] + EDGE, ws.hi[1] - EDGE)
        self.points: list[tuple[float, float]] = []

    def free(self, p: tuple[float, float]) -> bool:
        return (self.x[0] <= p[0] <= self.x[1] and self.y[0] <= p[1] <= self.y[1]
                and all(math.hypot(p[0] - q[0], p[1] - q[1]) >= MIN_GAP for q in self.points))

    def place(self, ok=lambda p: True, tries: int = 4000) -> tuple[float, float] | None:
        for _ in range(tries):
            p = (self.rng.uniform(*self.x), self.rng.uniform(*self.y))
            if self.free(p) and ok(p):
                self.points.append(p)
                return p
        return None

    def near_point(self, rel: str, ref: tuple[float, float], tries: int = 4000) -> tuple[float, float] | None:
        """A free point clearly inside ``rel`` of ``ref`` (drawn in its region, then checked)."""
        rng = self.rng
        for _ in range(tries):
            if rel in AXES:
                ux, uy = AXES[rel]
                s = rng.uniform(0.10, 0.30)
                perp = rng.uniform(-0.4, 0.4) * s
                d = (s * ux - perp * uy, s * uy + perp * ux)
            elif rel in DIAGONALS:
                ux, uy = DIAGONALS[rel]
                d = (rng.uniform(0.08, 0.22) * ux, rng.uniform(0.08, 0.22) * uy)
            else:
                r, a = rng.uniform(*CLOSE[rel]), rng.uniform(0, 2 * math.pi)
                d = (r * math.cos(a), r * math.sin(a))
            p = (ref[0] + d[0], ref[1] + d[1])
            if self.free(p) and inside(rel, d):
                self.points.append(p)
                return p
        return None


# --- perception priors ------------------------------------------------------------------------------


def _listed(rng: random.Random, labels: list[str], top: float) -> dict[str, float]:
    """A label distribution with ``labels[0]`` at ``top``; the anchoring rule decides how many are
    listed (one above 0.95, two above 0.65, else three), the rest share what remains unevenly."""
    n = 1 if top > 0.95 else 2 if top > 0.65 else 3
    n = min(n, len(labels))
    out = {labels[0]: top}
    rest = 1.0 - top
    for i, name in enumerate(labels[1:n]):
        share = rest * rng.uniform(0.55, 0.9) if i < n - 2 else rest * rng.uniform(0.6, 0.95)
        share = min(share, out[labels[i]] - 0.01)
        out[name] = share
        rest -= share
    return {k: round(v, 4) for k, v in out.items()}


def _second(rng: random.Random, wrong: str, true: str, others: list[str], p1: tuple[float, float],
            p2_share: tuple[float, float]) -> dict[str, float]:
    """Top label ``wrong``, second ``true`` (a mislabelled anchor, or a lure when ``true`` is not its
    category), maybe a third."""
    top = rng.uniform(*p1)
    second = min((1.0 - top) * rng.uniform(*p2_share), top - 0.02)
    out = {wrong: round(top, 4), true: round(second, 4)}
    rest = 1.0 - top - second
    others = [o for o in others if o not in (wrong, true)]
    if top <= 0.65 and rest > 0.02 and others:
        out[rng.choice(others)] = round(min(rest * rng.uniform(0.5, 0.95), second - 0.01), 4)
    return out


# --- scenes -----------------------------------------------------------------------------------------


class _Builder:
    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.table = _Table(self.rng)
        v = vocabulary()
        self.cats = list(v.categories)
        self.colours = list(v.words_of_kind("colour"))
        self.shapes = list(v.words_of_kind("shape"))
        self.anchors: list[Anchor] = []
        self.truth: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.reserved: set[str] = set()  # categories that may appear only where the case puts them

    def fresh(self, n: int = 1) -> list[str]:
        pool = [c for c in self.cats if c not in self.reserved]
        picked = self.rng.sample(pool, n)
        self.reserved.update(picked)
        return picked

    def unused(self, n: int | None = None, besides: tuple[str, ...] = ()) -> str | list[str]:
        """A category (or ``n`` distinct ones) not reserved for the case and not in ``besides``."""
        pool = [c for c in self.cats if c not in self.reserved and c not in besides]
        return self.rng.choice(pool) if n is None else self.rng.sample(pool, n)

    def attribute(self, words: list[str], word: str | None = None, missing: float = MISSING):
        """A word, a perception-like distribution ``{word: 0.85–0.98, other: rest}``, or (only when
        ``word`` is not given: nothing depends on it) left out."""
        rng = self.rng
        u = rng.random()
        if word is None:
            if u < missing:
                return None
            word = rng.choice(words)
        if rng.random() < SOFT:
            p = round(rng.uniform(0.85, 0.98), 4)
            return {word: p, rng.choice([w for w in words if w != word]): round(1.0 - p, 4)}
        return word

    def add(self, truth: str, labels: dict[str, float], pos: tuple[float, float], colour: str | None = None) -> str:
        """An anchor; ``colour`` when the case depends on it (said, or a contrast), else any or none."""
        rng = self.rng
        name = max(labels, key=labels.get)
        self.counts[name] = self.counts.get(name, 0) + 1
        aid = f"{name}-{self.counts[name]}"
        z = round(rng.uniform(0.02, 0.06), 4)
        self.anchors.append(Anchor(aid, (round(pos[0], 4), round(pos[1], 4), z), labels,
                                   self.attribute(self.colours, colour), self.attribute(["big", "small"]),
                                   self.attribute(self.shapes)))
        self.truth[aid] = truth
        return aid

    def sure(self, truth: str, pos, colour=None, top: tuple[float, float] = (0.55, 0.99)) -> str:
        others = self.unused(2, besides=(truth,))
        return self.add(truth, _listed(self.rng, [truth] + others, self.rng.uniform(*top)), pos, colour)

    def filler(self, n: int, lures: list[str]) -> None:
        """``n`` unrelated anchors; where ``lures`` names nouns, one or two of them are lures that
        list a named noun second (their truth is their top label)."""
        n_lures = min(n, self.rng.randint(1, 2)) if lures else 0
        for i in range(n):
            pos = self.table.place()
            if pos is None:
                return
            cat = self.unused()
            if i < n_lures:
                self.add(cat, _second(self.rng, cat, self.rng.choice(lures), self.unused(2), (0.5, 0.8),
                                      (0.5, 0.9)), pos)
            else:
                self.sure(cat, pos)

    def scene(self, held: str | None = None) -> Scene:
        order = list(range(len(self.anchors)))
        self.rng.shuffle(order)
        return Scene(tuple(self.anchors[i] for i in order), DEFAULT_WORKSPACE, held)


def _say(noun: str, adjectives=()) -> str:
    return " ".join(["the", *adjectives, noun.replace("_", " ")])


def _phrase(rel: str) -> str:
    return {"right of": "to the right of", "left of": "to the left of"}.get(rel, rel)


def _pick_text(rng, target: Ref) -> str:
    text = f"{rng.choice(PICK_VERBS)} {_say(target.noun, target.adjectives)}"
    for r in target.relations:
        text += f" {_phrase(r.preposition)} {_say(r.object.noun, r.object.adjectives)}"
    return text


def _other_colour(rng, colours, not_these) -> str:
    return rng.choice([c for c in colours if c not in not_these])


def _build(kind: str, seed: int, n: int) -> EvalCase | None:
    b = _Builder(seed)
    rng = b.rng
    colours = b.colours
    if kind == "target":
        named, wrong = b.fresh(2)
        pos = b.table.place()
        colour = rng.choice(colours)
        tid = b.add(named, _second(rng, wrong, named, b.unused(2), (0.4, 0.75), (0.5, 0.95)), pos, colour)
        adjectives: tuple[str, ...] = ()
        if rng.random() < 0.5:  # a lure of another colour listing the named noun, weaker
            lure_cat = b.unused()
            lure = _second(rng, lure_cat, named, b.unused(2), (0.55, 0.8), (0.3, 0.7))
            lure[named] = round(min(lure[named], 0.6 * b.anchors[0].labels[named]), 4)
            b.add(lure_cat, lure, b.table.place(), _other_colour(rng, colours, [colour]))
            adjectives = (colour,)
        b.filler(n - len(b.anchors), [])
        ref = Ref(named, adjectives)
        return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, tid, False)
    if kind == "reference":
        named, wrong, held_cat = b.fresh(3)
        hid = b.sure(held_cat, b.table.place())
        rid = b.add(named, _second(rng, wrong, named, b.unused(2), (0.4, 0.75), (0.5, 0.95)), b.table.place())
        rel = rng.choice(tuple(AXES) + tuple(CLOSE))
        b.filler(n - len(b.anchors), [])
        text = f"{rng.choice(PUT_VERBS)} {_phrase(rel)} {_say(named)}"
        program = Program((Place(IT, rel, Ref(named)),))
        return EvalCase(kind, seed, b.scene(held=hid), text, program, b.truth, rid, False, rel)
    if kind == "tie":
        named, w1, w2 = b.fresh(3)
        top, share = rng.uniform(0.45, 0.7), rng.uniform(0.6, 0.95)
        second = round(min((1 - top) * share, top - 0.02), 4)
        colour, size, shape = (b.attribute(colours), b.attribute(["big", "small"]), b.attribute(b.shapes))
        ids = []
        for w in (w1, w2):  # alike: the same attributes (or the same ones missing)
            aid = b.add(w, {w: round(top, 4), named: second}, b.table.place())
            b.anchors[-1] = Anchor(aid, b.anchors[-1].position, b.anchors[-1].labels, colour, size, shape)
            ids.append(aid)
        # which one is the named object is not knowable: the truth is either; a question is due
        b.truth[ids[0]] = named
        b.filler(n - len(b.anchors), [])
        ref = Ref(named)
        return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, None, True)
    if kind == "implied-reference":
        tcat, named, wrong = b.fresh(3)
        rel = rng.choice(RELATIONS)
        rpos = b.table.place()
        tpos = b.table.near_point(rel, rpos)
        if tpos is None:
            return None
        colour = rng.choice(colours)
        rid = b.add(named, _second(rng, wrong, named, b.unused(2), (0.35, 0.7), (0.5, 0.95)), rpos)
        tid = b.sure(tcat, tpos, colour)
        # same category, same colour, clearly outside the relation; same category, other colour, anywhere
        for same_colour in (True, rng.random() < 0.7):
            p = b.table.place(lambda q: outside(rel, (q[0] - rpos[0], q[1] - rpos[1])))
            if p is None:
                return None
            b.sure(tcat, p, colour if same_colour else _other_colour(rng, colours, [colour]))
        b.filler(n - len(b.anchors), [])
        ref = Ref(tcat, (colour,), (Relation(rel, Ref(named)),))
        return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, tid, False,
                        rel, round(math.dist(tpos, rpos), 4))
    if kind == "uncertain-pair":
        named, c1, c2 = b.fresh(3)
        for _ in range(100):
            p = (rng.uniform(*PAIR_PRIOR), rng.uniform(*PAIR_PRIOR))
            is_named = tuple(rng.random() < q for q in p)
            if any(is_named):  # the instruction presupposes a pear: the truth given that one exists
                break
        alike = rng.random() < 0.5
        shared = rng.choice(colours)
        ids = []
        for q, other, yes in zip(p, (c1, c2), is_named):
            pos = b.table.place()
            if pos is None:
                return None
            labels = dict(sorted({named: round(q, 4), other: round(1.0 - q, 4)}.items(), key=lambda kv: -kv[1]))
            colour = shared if alike or not ids else _other_colour(rng, colours, [shared])
            ids.append(b.add(named if yes else other, labels, pos, colour))
        meant = rng.choice([i for i, yes in zip(ids, is_named) if yes])
        b.filler(n - len(b.anchors), [])
        ref = Ref(named)
        return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, meant,
                        all(is_named))
    if kind == "consistent":
        variant = rng.choice(("colour", "relation", "plain", "place"))
        tcat, rcat = b.fresh(2)
        colour = rng.choice(colours)
        if variant == "relation":
            rel = rng.choice(RELATIONS)
            rpos = b.table.place()
            tpos = b.table.near_point(rel, rpos)
            if tpos is None:
                return None
            rid = b.sure(rcat, rpos, top=REFERENT_TOP)
            tid = b.sure(tcat, tpos, colour, top=REFERENT_TOP)
            p = b.table.place(lambda q: outside(rel, (q[0] - rpos[0], q[1] - rpos[1])))
            if p is None:
                return None
            b.sure(tcat, p, colour, top=(0.55, 0.75))  # an uncertain same-category distractor
            b.filler(n - len(b.anchors), [tcat, rcat])
            ref = Ref(tcat, (), (Relation(rel, Ref(rcat)),))
            return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, tid,
                            False, rel, round(math.dist(tpos, rpos), 4))
        if variant == "place":
            rel = rng.choice(tuple(AXES) + tuple(CLOSE))
            hid = b.sure(tcat, b.table.place())
            rid = b.sure(rcat, b.table.place(), top=REFERENT_TOP)
            b.filler(n - len(b.anchors), [rcat])
            text = f"{rng.choice(PUT_VERBS)} {_phrase(rel)} {_say(rcat)}"
            return EvalCase(kind, seed, b.scene(held=hid), text, Program((Place(IT, rel, Ref(rcat)),)), b.truth,
                            rid, False, rel)
        tid = b.sure(tcat, b.table.place(), colour, top=REFERENT_TOP)
        adjectives = ()
        if variant == "colour":  # the same category in other colours, some unsure of their own label
            for _ in range(rng.randint(1, 2)):
                b.sure(tcat, b.table.place(), _other_colour(rng, colours, [colour]), top=(0.55, 0.9))
            adjectives = (colour,)
        b.filler(n - len(b.anchors), [tcat])
        ref = Ref(tcat, adjectives)
        return EvalCase(kind, seed, b.scene(), _pick_text(rng, ref), Program((Pick(ref),)), b.truth, tid, False)
    raise ValueError(f"unknown kind {kind!r}")


def eval_case(kind: str, seed: int) -> EvalCase:
    """One evaluation case of ``kind`` (:data:`KINDS`); the same seed gives the same case."""
    if kind not in KINDS + DIALOGUE_KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS + DIALOGUE_KINDS)}, got {kind!r}")
    rng = random.Random(f"{kind}:{seed}")
    for attempt in range(100):
        if kind == "large":
            sub, n = rng.choice(BASE_KINDS), rng.randint(18, 30)
        else:
            sub, n = kind, rng.randint(6, 12)
        case = _build(sub, rng.randrange(2**31), n)
        if case is not None and len(case.scene) >= min(n, 6):
            return replace(case, kind=kind, seed=seed, base=sub)
    raise RuntimeError(f"could not build a {kind} case for seed {seed}")


def eval_cases(kind: str, n: int, seed: int = 0) -> list[EvalCase]:
    """``n`` cases of ``kind``, seeds ``seed … seed + n − 1``."""
    return [eval_case(kind, seed + i) for i in range(n)]
