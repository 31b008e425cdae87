"""The label-independent part of a scene's grid, without torch (paper §2.2, "Preprocessor").

One source for both backends: :mod:`.grid` (torch tensors) and the torch-free likelihood of
:mod:`.array_likelihood` read an anchor's channels and cell from here. An anchor's channels apart
from its category are the generic ``object`` channel (every anchor has it) and its colour / size /
shape words — the probabilities of a distribution (a *soft* multi-hot), a word's near-synonyms set
too, and an attribute the scene leaves out spread evenly over its kind (:func:`unknown_attribute`).
"""

from __future__ import annotations

from ..errors import GridError, VocabularyError
from ..frame import GridSpec
from ..vocabulary import Vocabulary

__all__ = ["ATTRIBUTE_KINDS", "unknown_attribute", "attribute_values", "anchor_cells"]

ATTRIBUTE_KINDS = {"color": "colour", "size": "size", "shape": "shape"}  # scene key → adjective kind


def unknown_attribute(kind: str, vocab: Vocabulary) -> dict[str, float]:
    """An attribute of ``kind`` that is not given: uniform over the kind's words, one per group of
    near-synonyms (big and large are one size)."""
    words: list[str] = []
    for w in vocab.words_of_kind(kind):
        if not any(w in vocab.group_of(u) for u in words):
            words.append(w)
    return {w: 1.0 / len(words) for w in words}


def attribute_values(anchor, vocab: Vocabulary) -> list[float]:
    """An anchor's ``C`` channel values apart from its category: ``object``, colour, size, shape."""
    v = [0.0] * vocab.n_channels
    for n in vocab.nouns:
        if n.generic:
            v[vocab.noun_channel(n.name)] = 1.0
    for key, kind in ATTRIBUTE_KINDS.items():
        for word, p in (anchor.attribute(key) or unknown_attribute(kind, vocab)).items():
            try:
                group = vocab.group_of(word)
            except VocabularyError:
                raise GridError(f"anchor {anchor.id!r}: attribute {word!r} has no grid channel") from None
            for w in group:
                c = vocab.adjective_channel(w)
                v[c] = max(v[c], float(p))
    return v


def anchor_cells(scene, spec: GridSpec) -> tuple[list[int], tuple[tuple[int, tuple[str, ...]], ...]]:
    """Each anchor's flat cell on ``spec``'s grid, and the cells holding two or more anchors."""
    cells, by_cell = [], {}
    for a in scene.anchors:
        if not scene.workspace.contains(a.position):
            raise GridError(f"anchor {a.id!r}: position {list(a.position)} is outside the grid")
        c = spec.flat_index(spec.cell_of(a.position))
        cells.append(c)
        by_cell.setdefault(c, []).append(a.id)
    collisions = tuple((c, tuple(ids)) for c, ids in sorted(by_cell.items()) if len(ids) > 1)
    return cells, collisions
