"""Which parts of a program need the forms' modules (:mod:`.forms`), without torch: the
command line's torch-free relabel path asks these before it chooses numpy or torch."""

from __future__ import annotations

from ..language.program import Ref
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["PLACE_WORDS", "WHOLE_TABLE", "TOP_K", "PART_WORDS", "FAMILIES", "scored", "is_place", "is_part",
           "uses_forms", "place_index", "part_index", "selector_kind", "family", "contain_reach"]

PLACE_WORDS = ("leftmost", "rightmost", "frontmost", "backmost", "middle")  # the places a selector names
WHOLE_TABLE = len(PLACE_WORDS)  # the region index of the table itself
TOP_K = 16  # candidate cells a Select compares (a synthetic world holds ≤ 10 objects)
# the selectors of a part of a whole (semantics.part_region); index 0: a part without a selector
PART_WORDS = (None, "topmost", "bottommost", "middle", "leftmost", "rightmost", "frontmost", "backmost")
FAMILIES = ("not", "between", "select", "place", "part", "contain")  # each has its own Platt scaling of the likelihood


def is_place(ref: Ref, vocab: Vocabulary | None = None) -> bool:
    """Whether ``ref`` names the table or a place of it (a region, not an anchor)."""
    vocab = vocab or vocabulary()
    try:
        return vocab.noun(ref.noun).place
    except Exception:  # an unknown noun is the validator's business
        return False


def is_part(ref: Ref) -> bool:
    """Whether ``ref`` names a part of a whole ("the top drawer of the cabinet"): a region of the
    whole's cells (:func:`~.semantics.part_region`), not an anchor."""
    return ref.part_of is not None


def part_index(ref: Ref, vocab: Vocabulary | None = None) -> int:
    """The part module's kernel index of a part expression: its selector (:data:`PART_WORDS`) and
    its whole's reach ``ρ`` (:func:`~.semantics.part_reach`), ``PART_WORDS.index(word) · PART_REACH
    + ρ − 1``; ValueError for a selector that names no part."""
    from .semantics import PART_REACH, part_reach

    word = None if ref.selector is None else ref.selector.word
    if word not in PART_WORDS or (ref.selector is not None and ref.selector.rank != 1):
        raise ValueError(f"{word!r} names no part of a whole")
    reach = part_reach(None if ref.part_of is None else ref.part_of.noun, vocab)
    return PART_WORDS.index(word) * PART_REACH + reach - 1


def contain_reach(rel, vocab: Vocabulary | None = None) -> int:
    """The reach ``ρ`` (cells) of the container that the relation ``rel`` puts its object in — "in /
    inside / into the basket": :func:`~.semantics.container_reach` of the reference's noun — or 0
    where the relation is no containment, its reference a part or a place, or the container has no
    extent (the base Shift's column rule then holds). ρ ≥ 1 runs through the trained container
    module (:meth:`~.forms.Forms.contain`)."""
    from .semantics import container_reach

    vocab = vocab or vocabulary()
    if rel.second is not None or is_part(rel.object) or is_place(rel.object, vocab):
        return 0
    try:
        kind = vocab.preposition(rel.preposition).kind
    except Exception:  # noqa: BLE001 - an unknown preposition is the validator's business
        return 0
    return container_reach(rel.object.noun, vocab) if kind == "containment" else 0


def place_index(ref: Ref) -> int:
    """The region index of a place expression: its selector's place word, or the whole table."""
    if ref.selector is None:
        return WHOLE_TABLE
    return PLACE_WORDS.index(ref.selector.word)


def selector_kind(word: str, vocab: Vocabulary | None = None) -> str:
    """The superlative's kind (``axis``, ``distance``, ``size``, ``middle``)."""
    return (vocab or vocabulary()).superlative(word).kind


def scored(ref: Ref, vocab: Vocabulary | None = None) -> list[bool]:
    """Per node of ``ref`` (walk order): does its Locate count in the likelihood? A place of the
    table and a part of a whole are regions, not referents, and do not (the whole does)."""
    vocab = vocab or vocabulary()
    return [not is_place(r, vocab) and not is_part(r) for r in ref.walk()]


def uses_forms(ref: Ref, vocab: Vocabulary | None = None) -> bool:
    """Whether ``ref`` (or a nested expression) needs the :class:`Forms` modules."""
    vocab = vocab or vocabulary()
    for r in ref.walk():
        if r.selector is not None or is_place(r, vocab) or is_part(r):
            return True
        for rel in r.relations:
            if rel.negated or rel.second is not None or is_place(rel.object, vocab) or contain_reach(rel, vocab):
                return True
    return False


def family(refs, vocab: Vocabulary | None = None) -> int | None:
    """The index in :data:`FAMILIES` of the forms that the expressions ``refs`` use — the first of
    *not*, *between*, *select* (superlatives, ordinals, middle), *place*, *part*, *contain* (in a
    container with an extent) that any of them
    needs (a negation of a between is read as a negation) — or ``None`` when none needs a form."""
    vocab = vocab or vocabulary()
    found = set()
    for ref in refs:
        for r in ref.walk():
            if r.selector is not None and not is_place(r, vocab) and not is_part(r):
                found.add("select")
            if is_place(r, vocab):
                found.add("place")
            if is_part(r):
                found.add("part")
            for rel in r.relations:
                if rel.negated:
                    found.add("not")
                if rel.second is not None:
                    found.add("between")
                if is_place(rel.object, vocab):
                    found.add("place")
                if contain_reach(rel, vocab):
                    found.add("contain")
    return next((k for k, f in enumerate(FAMILIES) if f in found), None)
