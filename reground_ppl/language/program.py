"""Module programs: what the parser produces and the grounder executes (paper §2.2).

A :class:`Program` is a tuple of steps; each step is a :class:`Pick` or a :class:`Place` over
referring expressions (:class:`Ref`). All are frozen dataclasses with canonical contents
(adjectives in vocabulary order), so two programs that mean the same are *equal* — the synthetic
data generator's ground truth and the parser's output are compared with ``==``.

The module layout (paper Fig. 1) of a referring expression ``Ref(n, (a1, …), ((p, r), …))`` is::

    And(Detect[n], Detect[a1], …, Shift[p](Locate?(r)), …)

with ``Locate`` over the result for the step's target, and ``Position[p](object, Locate(reference))``
for a place step.

Forms past the paper's grammar (their grid semantics: ``docs/guide/grammar.md``):

* a :class:`Selector` on an expression — a superlative ("the leftmost mug", "the mug closest to
  the plate", "the biggest bowl"), an ordinal ("the second mug from the left") or "the middle
  mug"; on the noun ``table`` it names a place of the table ("the table center", "the left side of
  the table");
* a relation's negation ("the bowl that is not next to the plate") and ``between`` with two
  objects ("between the plate and the ramekin");
* a part of a whole (``part_of``: "the top drawer of the cabinet": a region of the whole, its
  selector saying which) and a count ("both moka pots"; :func:`expand_counts` makes a put of ``n``
  objects ``n`` put steps, the ``k``-th over "the ``k``-th from the left of exactly ``n``");
* an :class:`Operate` step: the other verbs LIBERO uses (open, close, turn on / off, push).

The grounder executes the paper's forms and, with the trained modules of
``grounding/forms.py``, ``between``, negation, superlatives, ordinals, the places of the table and
the parts of a whole and the expanded counts; :func:`unsupported` names the first of the others a
program uses (a count that is not expanded, the other verbs, nouns without a grid channel, a part as the object to move), so that grounding
says what it cannot do instead of guessing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Iterator, Union

from ..errors import Errors, ProgramError
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["IT", "Ref", "Relation", "Selector", "Pick", "Place", "Operate", "Step", "Program", "program_refs",
           "unsupported", "referent", "referent_slots", "is_region", "expand_counts", "attach_wholes", "COUNT_AXIS",
           "OPERATE_ACTIONS", "BETWEEN"]

IT = "it"  # the held / last picked object
OPERATE_ACTIONS = ("open", "close", "turn_on", "turn_off", "push")
BETWEEN = "between"


@dataclass(frozen=True)
class Selector:
    """Which of an expression's referents is meant: ``word`` a canonical superlative of the
    vocabulary (``leftmost``, ``frontmost``, ``middle``, ``closest``, ``biggest`` …), ``rank`` its
    ordinal (1 = the first: "the second mug from the left" is ``leftmost`` rank 2; "the last …
    from the left" is ``rightmost`` rank 1) and, for ``closest`` / ``farthest``, the ``reference``
    (None: the person at the table's front edge)."""

    word: str
    rank: int = 1
    reference: "Ref | None" = None

    def to_json(self) -> dict[str, Any]:
        """The selector as in ``parse --json``: word, rank (and the reference when set)."""
        out: dict[str, Any] = {"word": self.word, "rank": self.rank}
        if self.reference is not None:
            out["reference"] = self.reference.to_json()
        return out

    def layout(self) -> str:
        """The selector's layout with ``{}`` for the expression it selects from."""
        rank = "" if self.rank == 1 else f"#{self.rank}"
        ref = "" if self.reference is None else f", Locate({self.reference.layout()})"
        return f"Select[{self.word}{rank}]({{}}{ref})"


@dataclass(frozen=True)
class Relation:
    """A spatial relation of a referring expression: a canonical preposition and the expression it
    relates to; ``between`` also has a ``second`` object; ``negated``: the relation must not hold
    ("not next to")."""

    preposition: str
    object: "Ref"
    negated: bool = False
    second: "Ref | None" = None

    def to_json(self) -> dict[str, Any]:
        """The relation as in ``parse --json``: preposition and the nested expression (for
        ``between`` also ``objects``; ``negated`` when true)."""
        out: dict[str, Any] = {"preposition": self.preposition, "object": self.object.to_json()}
        if self.second is not None:
            out["objects"] = [self.object.to_json(), self.second.to_json()]
        if self.negated:
            out["negated"] = True
        return out

    def objects(self) -> tuple["Ref", ...]:
        """The related expressions: one, or two for ``between``."""
        return (self.object,) if self.second is None else (self.object, self.second)

    def layout(self) -> str:
        """The relation's module layout, e.g. ``Shift[left of](Locate?(Detect[mug]))``."""
        if self.second is not None:
            inner = f"Between(Locate?({self.object.layout()}), Locate?({self.second.layout()}))"
        else:
            inner = f"Shift[{self.preposition}](Locate?({self.object.layout()}))"
        return f"Not({inner})" if self.negated else inner


@dataclass(frozen=True)
class Ref:
    """A referring expression: a noun, its adjectives, and relations to other expressions."""

    noun: str
    adjectives: tuple[str, ...] = ()
    relations: tuple[Relation, ...] = ()
    selector: Selector | None = None
    part_of: "Ref | None" = None  # "the top drawer of the cabinet": the drawer, part of the cabinet
    count: int | None = None  # "both moka pots": 2

    @classmethod
    def make(cls, noun: str, adjectives=(), relations=(), vocab: Vocabulary | None = None,
             selector: Selector | None = None, part_of: "Ref | None" = None, count: int | None = None) -> "Ref":
        """Build with adjectives put in canonical (vocabulary) order, duplicates dropped."""
        vocab = vocab or vocabulary()
        order = {a: i for i, a in enumerate(vocab.adjective_names)}
        adjs = tuple(sorted(set(adjectives), key=lambda a: order.get(a, len(order))))
        return cls(noun, adjs, tuple(relations), selector, part_of, count)

    def to_json(self) -> dict[str, Any]:
        """The expression as in ``parse --json``: noun, adjectives, relations (and selector,
        part_of, count when set)."""
        out: dict[str, Any] = {"noun": self.noun, "adjectives": list(self.adjectives),
                               "relations": [r.to_json() for r in self.relations]}
        if self.selector is not None:
            out["selector"] = self.selector.to_json()
        if self.part_of is not None:
            out["part_of"] = self.part_of.to_json()
        if self.count is not None:
            out["count"] = self.count
        return out

    def layout(self) -> str:
        """The expression's module layout, e.g. ``And(Detect[mug], Detect[black])``; a part of a
        whole is ``Part[drawer, topmost](Locate?(Detect[cabinet]))`` (a region of the whole)."""
        if self.part_of is not None and not (self.adjectives or self.relations or self.count is not None):
            side = "" if self.selector is None else f", {self.selector.word}" + (
                "" if self.selector.rank == 1 else f"#{self.selector.rank}")
            return f"Part[{self.noun}{side}](Locate?({self.part_of.layout()}))"
        parts = [f"Detect[{self.noun}]"] + [f"Detect[{a}]" for a in self.adjectives]
        parts += [r.layout() for r in self.relations]
        if self.part_of is not None:
            parts.append(f"PartOf(Locate?({self.part_of.layout()}))")
        out = parts[0] if len(parts) == 1 else f"And({', '.join(parts)})"
        if self.selector is not None:
            out = self.selector.layout().replace("{}", out, 1)
        if self.count is not None:
            out = f"Count[{self.count}]({out})"
        return out

    def walk(self) -> Iterator["Ref"]:
        """This expression and every nested one, outermost first."""
        yield self
        for r in self.relations:
            for o in r.objects():
                yield from o.walk()
        if self.part_of is not None:
            yield from self.part_of.walk()
        if self.selector is not None and self.selector.reference is not None:
            yield from self.selector.reference.walk()

    def beyond_paper(self) -> str | None:
        """The first form of this expression (nested ones included) past the paper's grammar."""
        for r in self.walk():
            if r.selector is not None:
                return f"{'a place of the table' if r.noun == 'table' else 'the selector'} {r.selector.word!r}"
            if r.part_of is not None:
                return f"a part ({r.noun!r} of {r.part_of.noun!r})"
            if r.count is not None:
                return f"a count ({r.count} × {r.noun!r})"
            if r.noun == "table":
                return "the table as a referent"
            for rel in r.relations:
                if rel.second is not None:
                    return "'between'"
                if rel.negated:
                    return f"a negated relation ('not {rel.preposition}')"
        return None

    @property
    def depth(self) -> int:
        """The nesting depth: 1 for an expression without relations."""
        return 1 + max((r.object.depth for r in self.relations), default=0)


@dataclass(frozen=True)
class Pick:
    """A pick step: pick up the object the expression refers to."""
    object: Ref
    action = "pick"

    def to_json(self) -> dict[str, Any]:
        """The step as in ``parse --json``."""
        return {"action": "pick", "object": self.object.to_json()}

    def layout(self) -> str:
        """The step's module layout, ``Locate(…)``."""
        return f"Locate({self.object.layout()})"

    def refs(self) -> tuple[Ref, ...]:
        """The step's top-level referring expressions: the object."""
        return (self.object,)


@dataclass(frozen=True)
class Place:
    """A place step: put the object (an expression, or ``"it"`` for the held one) in ``relation`` to the
    reference."""
    object: Union[Ref, str]  # a Ref, or IT
    relation: str
    reference: Ref
    action = "place"

    def to_json(self) -> dict[str, Any]:
        """The step as in ``parse --json`` (the object is ``"it"`` for the held one)."""
        obj = self.object if isinstance(self.object, str) else self.object.to_json()
        return {"action": "place", "object": obj, "relation": self.relation, "reference": self.reference.to_json()}

    def layout(self) -> str:
        """The step's module layout, ``Position[relation](object, Locate(reference))``."""
        obj = self.object if isinstance(self.object, str) else f"Locate({self.object.layout()})"
        return f"Position[{self.relation}]({obj}, Locate({self.reference.layout()}))"

    def refs(self) -> tuple[Ref, ...]:
        """The step's top-level referring expressions: the object (unless it is ``it``) and the reference."""
        return (self.reference,) if isinstance(self.object, str) else (self.object, self.reference)


@dataclass(frozen=True)
class Operate:
    """A verb past pick and place (``action`` in :data:`OPERATE_ACTIONS`): "open the top drawer",
    "turn on the stove", "push the plate to the front of the stove" (``relation`` and
    ``reference``: where to, optional). ``object`` is a :class:`Ref` or :data:`IT`."""

    action: str
    object: Union[Ref, str]
    relation: str | None = None
    reference: Ref | None = None

    def to_json(self) -> dict[str, Any]:
        """The step as in ``parse --json``: action, object (and relation, reference for a push)."""
        obj = self.object if isinstance(self.object, str) else self.object.to_json()
        out: dict[str, Any] = {"action": self.action, "object": obj}
        if self.reference is not None:
            out["relation"] = self.relation
            out["reference"] = self.reference.to_json()
        return out

    def layout(self) -> str:
        """The step's layout, e.g. ``Open(Locate(Detect[drawer]))``."""
        obj = self.object if isinstance(self.object, str) else f"Locate({self.object.layout()})"
        dest = "" if self.reference is None else f", Position[{self.relation}](Locate({self.reference.layout()}))"
        return f"{self.action.title().replace('_', '')}({obj}{dest})"

    def refs(self) -> tuple[Ref, ...]:
        """The step's top-level expressions: the object (unless "it"), then the reference."""
        out = () if isinstance(self.object, str) else (self.object,)
        return out + (() if self.reference is None else (self.reference,))


Step = Union[Pick, Place, Operate]


@dataclass(frozen=True)
class Program:
    """A parsed instruction: its steps in order (one or two)."""
    steps: tuple[Step, ...]

    def to_json(self) -> list[dict[str, Any]]:
        """The steps as in ``parse --json``."""
        return [s.to_json() for s in self.steps]

    def layout(self) -> str:
        """The program's module layout, the steps joined by ``;``."""
        return "; ".join(s.layout() for s in self.steps)

    def validate(self, vocab: Vocabulary | None = None) -> "Program":
        """Raise :class:`ProgramError` naming the first word the vocabulary lacks."""
        vocab = vocab or vocabulary()
        nouns = {n.name for n in vocab.all_nouns}
        adjs, preps = set(vocab.adjective_names), set(vocab.preposition_names)
        sels = set(vocab.superlative_names)
        if not self.steps:
            raise ProgramError(Errors.N001.format())
        for step in self.steps:
            if isinstance(step, Operate):
                if step.action not in OPERATE_ACTIONS:
                    raise ProgramError(Errors.N002.format(action=step.action))
                if (step.reference is None) != (step.relation is None):
                    raise ProgramError(Errors.N003.format())
            if isinstance(step, (Place, Operate)):
                if step.relation is not None and step.relation not in preps:
                    raise ProgramError(Errors.N004.format(preposition=step.relation))
                if isinstance(step.object, str) and step.object != IT:
                    raise ProgramError(Errors.N005.format(got=step.object))
            for ref in step.refs():
                for r in ref.walk():
                    if r.noun not in nouns:
                        raise ProgramError(Errors.N006.format(noun=r.noun))
                    for a in r.adjectives:
                        if a not in adjs:
                            raise ProgramError(Errors.N007.format(adjective=a))
                    for rel in r.relations:
                        if rel.preposition == BETWEEN:
                            if rel.second is None:
                                raise ProgramError(Errors.N008.format())
                        elif rel.preposition not in preps:
                            raise ProgramError(Errors.N004.format(preposition=rel.preposition))
                        elif rel.second is not None:
                            raise ProgramError(Errors.N009.format(preposition=rel.preposition))
                    if r.selector is not None:
                        if r.selector.word not in sels:
                            raise ProgramError(Errors.N010.format(selector=r.selector.word))
                        if r.selector.rank < 1:
                            raise ProgramError(Errors.N011.format(rank=r.selector.rank))
                    if r.count is not None and r.count < 2:
                        raise ProgramError(Errors.N012.format(count=r.count))
        return self

    @classmethod
    def from_json(cls, steps: Any, vocab: Vocabulary | None = None) -> "Program":
        """Inverse of :meth:`to_json` (validated; :class:`ProgramError` on any fault)."""
        vocab = vocab or vocabulary()

        def ref(doc: Any, where: str) -> Ref:
            if not isinstance(doc, dict) or not isinstance(doc.get("noun"), str):
                raise ProgramError(Errors.N013.format(where=where))
            adjs = doc.get("adjectives", [])
            rels = doc.get("relations", [])
            if not isinstance(adjs, list) or not isinstance(rels, list):
                raise ProgramError(Errors.N014.format(where=where))
            relations = []
            for n, r in enumerate(rels):
                if not isinstance(r, dict) or not isinstance(r.get("preposition"), str):
                    raise ProgramError(Errors.N015.format(where=where, index=n))
                objs = r.get("objects")
                second = None
                if objs is not None:
                    if not isinstance(objs, list) or len(objs) != 2:
                        raise ProgramError(Errors.N016.format(where=where, index=n))
                    second = ref(objs[1], f"{where}.relations[{n}].objects[1]")
                relations.append(Relation(r["preposition"], ref(r.get("object"), f"{where}.relations[{n}].object"),
                                          bool(r.get("negated", False)), second))
            selector = None
            if doc.get("selector") is not None:
                sel = doc["selector"]
                if not isinstance(sel, dict) or not isinstance(sel.get("word"), str) or not isinstance(sel.get("rank", 1), int):
                    raise ProgramError(Errors.N017.format(where=where))
                sref = None if sel.get("reference") is None else ref(sel["reference"], f"{where}.selector.reference")
                selector = Selector(sel["word"], sel.get("rank", 1), sref)
            part_of = None if doc.get("part_of") is None else ref(doc["part_of"], f"{where}.part_of")
            count = doc.get("count")
            if count is not None and (not isinstance(count, int) or isinstance(count, bool)):
                raise ProgramError(Errors.N018.format(where=where))
            return Ref.make(doc["noun"], adjs, relations, vocab, selector, part_of, count)

        if not isinstance(steps, list):
            raise ProgramError(Errors.N019.format())
        out: list[Step] = []
        actions = ("pick", "place", *OPERATE_ACTIONS)
        for n, s in enumerate(steps):
            where = f"steps[{n}]"
            if not isinstance(s, dict) or s.get("action") not in actions:
                raise ProgramError(Errors.N020.format(where=where, choices=", ".join(actions)))
            if s["action"] in OPERATE_ACTIONS:
                obj = s.get("object")
                obj = obj if obj == IT else ref(obj, f"{where}.object")
                dest = None if s.get("reference") is None else ref(s["reference"], f"{where}.reference")
                rel = s.get("relation")
                if dest is not None and not isinstance(rel, str):
                    raise ProgramError(Errors.N021.format(where=where))
                out.append(Operate(s["action"], obj, rel if dest is not None else None, dest))
            elif s["action"] == "pick":
                out.append(Pick(ref(s.get("object"), f"{where}.object")))
            else:
                obj = s.get("object")
                obj = obj if obj == IT else ref(obj, f"{where}.object")
                if not isinstance(s.get("relation"), str):
                    raise ProgramError(Errors.N022.format(where=where))
                out.append(Place(obj, s["relation"], ref(s.get("reference"), f"{where}.reference")))
        return cls(tuple(out)).validate(vocab)


_PLACE_WORDS = ("leftmost", "rightmost", "frontmost", "backmost", "middle")  # grounding/forms.py's regions
_PART_WORDS = ("topmost", "bottommost", "middle", "leftmost", "rightmost", "frontmost", "backmost")  # its parts


def _not_executable(ref: Ref, vocab: Vocabulary, place_ok: bool, part_ok: bool | None = None) -> str | None:
    """The first part of ``ref`` the grounder cannot execute; ``place_ok``: the table (or a place of
    it) may stand here — as a relation's object or a place step's destination; ``part_ok`` (default
    ``place_ok``): so may a part of a whole (a region too)."""
    part_ok = place_ok if part_ok is None else part_ok
    places = {n.name for n in vocab.all_nouns if n.place}
    if ref.noun in places:
        if not place_ok:
            return "the table as a referent (it is a place: say 'on the table center', 'to the left side of the table')"
        if ref.relations or ref.adjectives or ref.part_of is not None or ref.count is not None:
            return "a place of the table with modifiers"
        if ref.selector is not None and (ref.selector.word not in _PLACE_WORDS or ref.selector.rank != 1):
            return f"the place of the table {ref.selector.word!r}"
        return None
    if ref.part_of is not None:
        said = f"{ref.noun!r} of {ref.part_of.noun!r}"
        if not part_ok:
            return (f"a part ({said}) as the object to move: a part is a region of its whole, not an object "
                    f"(say what is in it: 'the bowl in the top drawer of the cabinet')")
        if ref.adjectives or ref.relations or ref.count is not None:
            return f"a part with modifiers ({said})"
        if ref.selector is not None and (ref.selector.word not in _PART_WORDS or ref.selector.rank != 1):
            return (f"the part {ref.selector.word!r}{'' if ref.selector.rank == 1 else f' #{ref.selector.rank}'} "
                    f"({said}): a part is the whole's top, bottom, middle, back, front, left or right")
        return _not_executable(ref.part_of, vocab, place_ok=False)
    if ref.count is not None and not counted_one(ref):
        return f"a count ({ref.count} × {ref.noun!r})"
    if ref.noun not in set(vocab.noun_names):
        return f"the noun {ref.noun!r} (no grid channel: the vocabulary marks it parse-only)"
    for rel in ref.relations:
        for k, o in enumerate(rel.objects()):
            why = _not_executable(o, vocab, place_ok=rel.second is None, part_ok=True)
            if why is not None:
                return why
    if ref.selector is not None and ref.selector.reference is not None:
        return _not_executable(ref.selector.reference, vocab, place_ok=False, part_ok=True)
    return None


COUNT_AXIS = ("leftmost", "rightmost")  # a count's objects one by one, and its check (expand_counts)


def counted_one(ref: Ref) -> bool:
    """Whether ``ref`` is one object of an expanded count: ``count = n`` with the selector
    "the ``k``-th from the left" (``1 ≤ k ≤ n``), as :func:`expand_counts` writes it."""
    sel = ref.selector
    return (ref.count is not None and sel is not None and sel.word == COUNT_AXIS[0] and sel.reference is None
            and 1 <= sel.rank <= ref.count)


def expand_counts(program: Program) -> Program:
    """A put of ``n`` objects ("put both moka pots on the stove": ``Count[2](Detect[moka_pot])``) as
    ``n`` put steps, one object each: the ``k``-th step's object is the ``k``-th from the left of the
    objects the expression describes, still marked ``count = n``. The grounder executes the mark as
    *exactly n*: the ``n``-th from the left must be the first from the right (the trained ordinal
    Selects, ``grounding/forms.py``: :meth:`~reground_ppl.grounding.forms.Forms.exactly`), so three
    moka pots, or one, leave every step without a referent. A pick of a count, or a count with a
    selector of its own, is left as it is (:func:`unsupported` names it)."""
    steps: list = []
    for step in program.steps:
        obj = getattr(step, "object", None)
        if isinstance(step, Place) and isinstance(obj, Ref) and obj.count is not None and obj.selector is None:
            steps.extend(Place(replace(obj, selector=Selector(COUNT_AXIS[0], k)), step.relation, step.reference)
                         for k in range(1, obj.count + 1))
        else:
            steps.append(step)
    return Program(tuple(steps))


def attach_wholes(program: Program, vocab: Vocabulary | None = None) -> Program:
    """A part said without its whole ("take the bowl from the top drawer") as the part of the one
    category whose wholes have it (the vocabulary's ``parts``: a drawer is a cabinet's), so that it
    grounds as "the top drawer of the cabinet": one cabinet in the scene — its drawer; several — a
    question which; none — no referent. Only a part with its side (``topmost`` …, the part words)
    where a place is meant — a relation's object, a put's destination, an opened or closed thing —
    is read so; "pick up the top drawer" keeps naming an anchor, and a part noun that several
    categories have is left as it is."""
    vocab = vocab or vocabulary()

    def fix(ref: Ref, place: bool) -> Ref:
        rels = tuple(replace(r, object=fix(r.object, True), second=None if r.second is None else fix(r.second, True))
                     for r in ref.relations)
        sel = ref.selector
        if sel is not None and sel.reference is not None:
            sel = replace(sel, reference=fix(sel.reference, False))
        whole = None if ref.part_of is None else fix(ref.part_of, False)
        if whole is None and place and sel is not None and sel.word in _PART_WORDS and sel.rank == 1 \
                and sel.reference is None:
            wholes = vocab.wholes_of(ref.noun)
            if len(wholes) == 1:
                whole = Ref.make(wholes[0])
        return replace(ref, relations=rels, selector=sel, part_of=whole)

    def fix_step(step):
        if isinstance(step, Pick):
            return Pick(fix(step.object, False))
        if isinstance(step, Place):
            return Place(step.object if isinstance(step.object, str) else fix(step.object, False), step.relation,
                         fix(step.reference, True))
        if isinstance(step, Operate):
            return replace(step, object=step.object if isinstance(step.object, str) else fix(step.object, True),
                           reference=None if step.reference is None else fix(step.reference, True))
        return step

    return Program(tuple(fix_step(s) for s in program.steps))


def unsupported(program: Program, vocab: Vocabulary | None = None) -> str | None:
    """What of ``program`` the grounder cannot execute yet (the actions other than pick and place,
    a count, a noun without a grid channel, the table or a part of a whole as the object to move,
    a part with modifiers), as a phrase for a message; None if all. ``between``, negation,
    superlatives, ordinals, the places of the table, the parts of a whole ("in the top drawer of
    the cabinet", as a relation's object or a destination) and the inside of a container ("in the
    basket") execute (``grounding/forms.py``)."""
    vocab = vocab or vocabulary()
    for step in program.steps:
        if isinstance(step, Operate):
            return f"the action {step.action!r}"
        if isinstance(step, Pick) and step.object.count is not None:
            return (f"a pick of {step.object.count} objects at once ({step.object.count} × {step.object.noun!r}: the "
                    f"arm holds one; say where to put them)")
        for ref in step.refs():
            dest = isinstance(step, Place) and ref is step.reference
            why = _not_executable(ref, vocab, place_ok=dest)
            if why is not None:
                return why
    return None


def referent(ref: Ref) -> Ref:
    """The expression whose Locate names ``ref``'s anchor: ``ref`` itself, or for a part of a whole
    ("the top drawer of the cabinet", a region of it) the whole."""
    while ref.part_of is not None:
        ref = ref.part_of
    return ref


def referent_slots(refs) -> list[int]:
    """Per top-level expression of ``refs``, the walk-order position (over all their nodes, one
    expression after the other) of the node that names its anchor (:func:`referent`)."""
    slots, at = [], 0
    for r in refs:
        nodes = list(r.walk())
        who = referent(r)
        slots.append(at + next(k for k, n in enumerate(nodes) if n is who))
        at += len(nodes)
    return slots


def is_region(ref: Ref, vocab: Vocabulary | None = None) -> bool:
    """Whether ``ref`` names a place of the table ("the left side of the table"): a region that no
    anchor is, so no question can ask which anchor it means."""
    vocab = vocab or vocabulary()
    try:
        return vocab.noun(ref.noun).place
    except Exception:  # noqa: BLE001 - an unknown noun is the validator's business
        return False


def program_refs(program: Program) -> list[Ref]:
    """The top-level referring expressions of a program, step by step ("it" is none).

    :raises ProgramError: for a program the grounder cannot execute (:func:`unsupported`)."""
    why = unsupported(program)
    if why is not None:
        raise ProgramError(Errors.N023.format(why=why))
    out: list[Ref] = []
    for step in program.steps:
        out.extend(step.refs())
    return out
