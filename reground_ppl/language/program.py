"""Module programs: what the parser produces and the grounder executes (paper §2.2).

A :class:`Program` is a tuple of steps; each step is a :class:`Pick` or a :class:`Place` over
referring expressions (:class:`Ref`). All are frozen dataclasses with canonical contents
(adjectives in vocabulary order), so two programs that mean the same are *equal* — the synthetic
data generator's ground truth and the parser's output are compared with ``==``.

The module layout (paper Fig. 1) of a referring expression ``Ref(n, (a1, …), ((p, r), …))`` is::

    And(Detect[n], Detect[a1], …, Shift[p](Locate?(r)), …)

with ``Locate`` over the result for the step's target, and ``Position[p](object, Locate(reference))``
for a place step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Union

from ..errors import ProgramError
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["IT", "Ref", "Relation", "Pick", "Place", "Step", "Program", "program_refs"]

IT = "it"  # the held / last picked object


@dataclass(frozen=True)
class Relation:
    """A spatial relation of a referring expression: a canonical preposition and the expression it relates to."""
    preposition: str
    object: "Ref"

    def to_json(self) -> dict[str, Any]:
        """The relation as in ``parse --json``: preposition and the nested expression."""
        return {"preposition": self.preposition, "object": self.object.to_json()}


@dataclass(frozen=True)
class Ref:
    """A referring expression: a noun, its adjectives, and relations to other expressions."""

    noun: str
    adjectives: tuple[str, ...] = ()
    relations: tuple[Relation, ...] = ()

    @classmethod
    def make(cls, noun: str, adjectives=(), relations=(), vocab: Vocabulary | None = None) -> "Ref":
        """Build with adjectives put in canonical (vocabulary) order, duplicates dropped."""
        vocab = vocab or vocabulary()
        order = {a: i for i, a in enumerate(vocab.adjective_names)}
        adjs = tuple(sorted(set(adjectives), key=lambda a: order.get(a, len(order))))
        return cls(noun, adjs, tuple(relations))

    def to_json(self) -> dict[str, Any]:
        """The expression as in ``parse --json``: noun, adjectives, relations."""
        return {"noun": self.noun, "adjectives": list(self.adjectives), "relations": [r.to_json() for r in self.relations]}

    def layout(self) -> str:
        """The expression's module layout, e.g. ``And(Detect[mug], Detect[black])``."""
        parts = [f"Detect[{self.noun}]"] + [f"Detect[{a}]" for a in self.adjectives]
        parts += [f"Shift[{r.preposition}](Locate?({r.object.layout()}))" for r in self.relations]
        return parts[0] if len(parts) == 1 else f"And({', '.join(parts)})"

    def walk(self) -> Iterator["Ref"]:
        """This expression and every nested one, outermost first."""
        yield self
        for r in self.relations:
            yield from r.object.walk()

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


Step = Union[Pick, Place]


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
        nouns, adjs, preps = set(vocab.noun_names), set(vocab.adjective_names), set(vocab.preposition_names)
        if not self.steps:
            raise ProgramError("program: no steps")
        for step in self.steps:
            if isinstance(step, Place):
                if step.relation not in preps:
                    raise ProgramError(f"program: unknown preposition {step.relation!r}")
                if isinstance(step.object, str) and step.object != IT:
                    raise ProgramError(f"program: place object must be a referring expression or 'it', got {step.object!r}")
            for ref in step.refs():
                for r in ref.walk():
                    if r.noun not in nouns:
                        raise ProgramError(f"program: unknown noun {r.noun!r}")
                    for a in r.adjectives:
                        if a not in adjs:
                            raise ProgramError(f"program: unknown adjective {a!r}")
                    for rel in r.relations:
                        if rel.preposition not in preps:
                            raise ProgramError(f"program: unknown preposition {rel.preposition!r}")
        return self

    @classmethod
    def from_json(cls, steps: Any, vocab: Vocabulary | None = None) -> "Program":
        """Inverse of :meth:`to_json` (validated; :class:`ProgramError` on any fault)."""
        vocab = vocab or vocabulary()

        def ref(doc: Any, where: str) -> Ref:
            if not isinstance(doc, dict) or not isinstance(doc.get("noun"), str):
                raise ProgramError(f"{where}: expected a referring expression with a 'noun'")
            adjs = doc.get("adjectives", [])
            rels = doc.get("relations", [])
            if not isinstance(adjs, list) or not isinstance(rels, list):
                raise ProgramError(f"{where}: 'adjectives' and 'relations' must be lists")
            relations = []
            for n, r in enumerate(rels):
                if not isinstance(r, dict) or not isinstance(r.get("preposition"), str):
                    raise ProgramError(f"{where}.relations[{n}]: expected a preposition and an object")
                relations.append(Relation(r["preposition"], ref(r.get("object"), f"{where}.relations[{n}].object")))
            return Ref.make(doc["noun"], adjs, relations, vocab)

        if not isinstance(steps, list):
            raise ProgramError("program: expected a list of steps")
        out: list[Step] = []
        for n, s in enumerate(steps):
            where = f"steps[{n}]"
            if not isinstance(s, dict) or s.get("action") not in ("pick", "place"):
                raise ProgramError(f"{where}: 'action' must be 'pick' or 'place'")
            if s["action"] == "pick":
                out.append(Pick(ref(s.get("object"), f"{where}.object")))
            else:
                obj = s.get("object")
                obj = obj if obj == IT else ref(obj, f"{where}.object")
                if not isinstance(s.get("relation"), str):
                    raise ProgramError(f"{where}: a place step needs a 'relation'")
                out.append(Place(obj, s["relation"], ref(s.get("reference"), f"{where}.reference")))
        return cls(tuple(out)).validate(vocab)


def program_refs(program: Program) -> list[Ref]:
    """The top-level referring expressions of a program, step by step ("it" is none)."""
    out: list[Ref] = []
    for step in program.steps:
        out.extend(step.refs())
    return out
