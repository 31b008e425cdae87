"""Which parts of a program need the forms' modules (:mod:`.forms`), without torch: the
command line's torch-free relabel path asks these before it chooses numpy or torch."""

from __future__ import annotations

from ..language.program import Ref
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["PLACE_WORDS", "WHOLE_TABLE", "TOP_K", "scored", "is_place", "uses_forms", "place_index", "selector_kind"]

PLACE_WORDS = ("leftmost", "rightmost", "frontmost", "backmost", "middle")  # the places a selector names
WHOLE_TABLE = len(PLACE_WORDS)  # the region index of the table itself
TOP_K = 16  # candidate cells a Select compares (a synthetic world holds ≤ 10 objects)


def is_place(ref: Ref, vocab: Vocabulary | None = None) -> bool:
    """Whether ``ref`` names the table or a place of it (a region, not an anchor)."""
    vocab = vocab or vocabulary()
    try:
        return vocab.noun(ref.noun).place
    except Exception:  # an unknown noun is the validator's business
        return False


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
    table is a region, not a referent, and does not."""
    vocab = vocab or vocabulary()
    return [not is_place(r, vocab) for r in ref.walk()]


def uses_forms(ref: Ref) -> bool:
    """Whether ``ref`` (or a nested expression) needs the :class:`Forms` modules."""
    for r in ref.walk():
        if r.selector is not None or is_place(r):
            return True
        for rel in r.relations:
            if rel.negated or rel.second is not None or is_place(rel.object):
                return True
    return False
