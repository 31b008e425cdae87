"""The grid preprocessor (paper §2.2, "Preprocessor"): anchors → a ``(W, H, L, C)`` tensor.

Each anchor becomes a multi-hot vector over the ``C = 155`` channels of the vocabulary (129 noun
channels, then 26 adjective channels) placed in the cell its position falls in:

* its category channel (the label chosen for it — the top label, or the one a label configuration
  assigns) and the generic ``object`` channel, which every anchor has;
* its colour / size / shape channels: 1 for a word, the probabilities for a distribution
  (a *soft* multi-hot); a size also sets its near-synonyms (``big`` sets ``large``). An attribute
  the scene leaves out (CONTRACT.md: all optional) is *unknown*, not absent: it is spread evenly
  over its kind's words (:func:`unknown_attribute`; sizes: big / small 0.5 each). Zeros would read as
  "none of these", and the trained Detect modules then score the noun itself low (a
  reference without size and shape lost its relation, p(g) 0.02 → 0.91 with this reading).

**Two anchors in one cell** are not lost: the cell holds the element-wise maximum (the multi-hot
union) of both vectors, and :attr:`SceneEncoding.collisions` lists such cells so a caller can warn or
choose a finer grid. Because labels are the only thing a configuration changes, a scene is encoded
once (:func:`encode_scene`) and any batch of label configurations is then a cheap scatter
(:func:`grids`), leading dimension ``B``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from ..anchoring.scene import Scene
from ..errors import GridError
from ..frame import GridSpec
from ..vocabulary import Vocabulary, vocabulary
from .encoding import ATTRIBUTE_KINDS, anchor_cells, attribute_values, unknown_attribute  # noqa: F401 (re-exported)

__all__ = ["SceneEncoding", "encode_scene", "grids", "grid", "label_indices", "attribute_vector", "unknown_attribute"]


@dataclass(frozen=True)
class SceneEncoding:
    """What a scene contributes to every grid, whatever the labels.

    ``cells[j]`` is anchor ``j``'s flat cell index; ``attributes[j]`` its ``(C,)`` channel vector
    without a category (object + colour + size + shape)."""

    spec: GridSpec
    ids: tuple[str, ...]
    cells: torch.Tensor  # (N,) long
    attributes: torch.Tensor  # (N, C) float
    collisions: tuple[tuple[int, tuple[str, ...]], ...]  # (flat cell, anchor ids) with ≥ 2 anchors

    @property
    def n_anchors(self) -> int:
        """The number of anchors encoded."""
        return len(self.ids)

    def alone(self) -> torch.Tensor:
        """``(n_cells,)`` float: 1 at the cells that hold exactly one anchor — where no object may
        stand in a relation to itself (:mod:`.modules`)."""
        counts = torch.bincount(self.cells, minlength=self.spec.n_cells) if len(self.cells) else \
            torch.zeros(self.spec.n_cells, dtype=torch.long)
        return (counts == 1).to(torch.get_default_dtype())


def attribute_vector(anchor, vocab: Vocabulary) -> torch.Tensor:
    """An anchor's channels apart from its category: ``object``, colour, size and shape
    (:func:`.encoding.attribute_values`)."""
    return torch.tensor(attribute_values(anchor, vocab), dtype=torch.float32)


def encode_scene(scene: Scene, spec: GridSpec | None = None, vocab: Vocabulary | None = None) -> SceneEncoding:
    """Encode the label-independent part of a scene; the grid spans the scene's workspace."""
    vocab = vocab or vocabulary()
    shape = spec.shape if spec is not None else GridSpec().shape
    spec = GridSpec(shape, scene.workspace)
    cells, collisions = anchor_cells(scene, spec)
    attrs = [attribute_vector(a, vocab) for a in scene.anchors]
    attributes = torch.stack(attrs) if attrs else torch.zeros(0, vocab.n_channels)
    return SceneEncoding(spec, scene.ids, torch.tensor(cells, dtype=torch.long), attributes, collisions)


def label_indices(scene: Scene, labels: Sequence[str] | None = None, vocab: Vocabulary | None = None) -> torch.Tensor:
    """Noun index per anchor: ``labels`` (one per anchor) or each anchor's top label. ``(N,)``."""
    vocab = vocab or vocabulary()
    labels = [a.top_label for a in scene.anchors] if labels is None else list(labels)
    if len(labels) != len(scene):
        raise GridError(f"expected {len(scene)} labels (one per anchor), got {len(labels)}")
    out = []
    for a, name in zip(scene.anchors, labels):
        if name not in vocab.categories:
            raise GridError(f"anchor {a.id!r}: label {name!r} is not a category of the vocabulary")
        out.append(vocab.noun_channel(name))
    return torch.tensor(out, dtype=torch.long)


def grids(enc: SceneEncoding, configs: torch.Tensor) -> torch.Tensor:
    """Grids for a batch of label configurations.

    ``configs``: ``(B, N)`` noun channels (one per anchor). Returns ``(B, W, H, L, C)``.
    Anchors sharing a cell are merged by element-wise max (the multi-hot union)."""
    if configs.dim() != 2 or configs.shape[1] != enc.n_anchors:
        raise GridError(f"configurations must have shape (B, {enc.n_anchors}), got {tuple(configs.shape)}")
    B, N = configs.shape
    C = enc.attributes.shape[1]
    W, H, L = enc.spec.shape
    out = torch.zeros(B, W * H * L, C)
    if N:
        # per-anchor vectors (B, N, C): attributes plus a one-hot category
        vec = enc.attributes.unsqueeze(0).expand(B, N, C).clone()
        vec.scatter_(2, configs.unsqueeze(2), 1.0)
        index = enc.cells.view(1, N, 1).expand(B, N, C)
        out.scatter_reduce_(1, index, vec, reduce="amax", include_self=True)
    return out.view(B, W, H, L, C)


def grid(scene: Scene, labels: Sequence[str] | None = None, spec: GridSpec | None = None,
         vocab: Vocabulary | None = None) -> torch.Tensor:
    """One scene under one labelling (default: top labels) → ``(W, H, L, C)``."""
    vocab = vocab or vocabulary()
    enc = encode_scene(scene, spec, vocab)
    return grids(enc, label_indices(scene, labels, vocab).unsqueeze(0))[0]
