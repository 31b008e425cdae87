"""Programs back into English: varied instructions that :func:`~.parse.parse_instruction` reads back.

The inverse of the parser, for synthetic data (paper §5.1) and for the parser's round-trip tests.
Every choice (verb, wrapper, spellings and aliases, determiners, relative clauses, particles,
punctuation) is drawn from a seeded :class:`random.Random`, so a seed fixes the sentence.

It follows the parser's attachment rules (see :mod:`~reground_ppl.language.parse`), which fix what English can say
unambiguously:

* a modifier attaches to the nearest preceding noun, an ``and`` modifier to the noun the modifier
  before it attached to — so in a referring expression only the *last* relation may carry a chain
  of its own (:func:`renderable` checks this);
* in a place step the destination is the last bare phrase — so the object's relations may be bare
  or relative clauses, and the reference's relations are always relative clauses ("on the plate
  that is left of the bowl"); with "it" as the object the reference's relations may be bare.
"""

from __future__ import annotations

import random

from ..vocabulary import Vocabulary, vocabulary
from .program import IT, Pick, Program, Ref

__all__ = ["renderable", "render_instruction", "render_ref"]

_WRAPPERS = ("", "", "", "please ", "could you ", "could you please ", "can you ", "would you please ",
             "i'd like you to ", "i want you to ", "i need you to ", "now ", "robot, ", "hey robot, please ")
_TRAILERS = ("", "", "", " please", ", please", "!", "?", ".", " please.", " for me", ", thanks")
_JOINERS = (" and ", ", then ", " and then ", ", ", ". ", "; ", " then ", ", and then ", ". after that, ")
_LATER_WRAPPERS = ("", "", "", "please ", "also ", "finally ")
_REL = ("that is ", "which is ", "that's ", "located ", "which is located ", "that is placed ", "sitting ")
_IT = ("it", "it", "that", "this", "this one", "that one")
_DETS = ("the", "the", "the", "the", "a", "this", "that")


def renderable(program: Program) -> bool:
    """Whether the attachment rules can express every referring expression of ``program``
    (only a referring expression's last relation may have relations of its own)."""

    def ok(ref: Ref) -> bool:
        return all(not r.object.relations for r in ref.relations[:-1]) and all(ok(r.object) for r in ref.relations)

    return all(ok(ref) for step in program.steps for ref in step.refs())


def _spell(name: str, aliases, rng: random.Random) -> str:
    return rng.choice((name.replace("_", " "),) + tuple(aliases))


def render_ref(ref: Ref, rng: random.Random, vocab: Vocabulary | None = None, *, relative: bool = False,
               closed: bool = False) -> str:
    """One referring expression; ``relative`` forces relative clauses on every relation (nested too);
    ``closed`` (the object of a relation that another ``and`` relation follows) forbids a
    predicative clause ("the cup that is red"), whose ``and`` would capture the next relation."""
    vocab = vocab or vocabulary()
    nouns = {n.name: n for n in vocab.nouns}
    adjs = {a.name: a for a in vocab.adjectives}
    preps = {p.name: p for p in vocab.prepositions}
    noun = nouns[ref.noun]
    words = [a for a in ref.adjectives]
    rng.shuffle(words)
    predicative = bool(words) and not closed and rng.random() < 0.15
    attributive = [] if predicative else words
    parts = [rng.choice(_DETS)]
    for n, a in enumerate(attributive):
        if adjs[a].kind == "size" and rng.random() < 0.1:
            parts.append("very")
        spelled = _spell(a, adjs[a].aliases, rng)
        if n and rng.random() < 0.1:
            parts[-1] += ","
        parts.append(spelled)
    if noun.generic and attributive and rng.random() < 0.3:
        parts.append("one")
    else:
        parts.append(_spell(noun.name, noun.aliases, rng))
    if predicative:
        spelled = [_spell(a, adjs[a].aliases, rng) for a in words]
        parts.append(rng.choice(("that is", "which is", "that's")) + " " + " and ".join(spelled))
    for n, rel in enumerate(ref.relations):
        p = preps[rel.preposition]
        lead = ""
        if n or predicative:
            lead = "and " + (rng.choice(_REL) if rng.random() < 0.3 else "")
        elif relative or rng.random() < 0.35:
            lead = rng.choice(_REL)
        parts.append(lead + _spell(p.name, p.aliases, rng) + " " + render_ref(rel.object, rng, vocab, relative=relative,
                                                                           closed=n < len(ref.relations) - 1))
    return " ".join(parts)


def _step(step, rng: random.Random, vocab: Vocabulary) -> str:
    verbs = vocab.verbs_of(step.action)
    verb = rng.choice(verbs)
    if isinstance(step, Pick):
        if verb == "pick" and not step.object.relations and rng.random() < 0.5:
            return f"pick {render_ref(step.object, rng, vocab)} up"
        return f"{verb} {render_ref(step.object, rng, vocab)}"
    if step.object == IT:
        obj = rng.choice(_IT)
        relative = False
    else:
        obj = render_ref(step.object, rng, vocab)
        relative = True
    if verb in ("put", "set", "lay", "place") and rng.random() < 0.2:
        obj += " down"
    p = next(q for q in vocab.prepositions if q.name == step.relation)
    ref = render_ref(step.reference, rng, vocab, relative=relative)
    return f"{verb} {obj} {_spell(p.name, p.aliases, rng)} {ref}"


def render_instruction(program: Program, rng: random.Random, vocab: Vocabulary | None = None) -> str:
    """An English instruction for ``program`` (``parse_instruction`` of it == ``program``).

    :raises ValueError: when the program is not :func:`renderable`.
    """
    vocab = vocab or vocabulary()
    if not renderable(program):
        raise ValueError("program has a non-final relation with relations of its own: no unambiguous English")
    text = rng.choice(_WRAPPERS)
    for n, step in enumerate(program.steps):
        if n:
            text += rng.choice(_JOINERS) + rng.choice(_LATER_WRAPPERS)
        text += _step(step, rng, vocab)
    return text + rng.choice(_TRAILERS)
