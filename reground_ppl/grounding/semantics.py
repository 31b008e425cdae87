"""What the spatial words mean on the grid: the ground truth the synthetic data is built from.

A relation holds between a target cell ``t`` and a reference cell ``r`` by their offset
``d = t − r = (dx, dy, dz)`` in cells (table frame: +x behind, +y left, +z up), following the
preposition's ``kind`` and ``direction`` in ``vocabulary.json`` — never its name:

==============  ================================================================================
kind            holds when
==============  ================================================================================
direction       one axis ``u`` (left, right, front, behind): ``s = d·u ≥ 1`` and the other
                horizontal offset ``|d⊥| ≤ s`` (a 90° wedge); two axes (front left, …):
                ``dx·ux ≥ 1`` and ``dy·uy ≥ 1`` (a quadrant). Any ``dz``.
adjacent        ``1 ≤ max(|dx|, |dy|) ≤ 2`` and ``|dz| ≤ 1`` (next to, beside, by, against)
proximity       ``1 ≤ max(|dx|, |dy|) ≤ 4`` and ``|dz| ≤ 1`` (near, close to, around)
distance        ``max(|dx|, |dy|) ≥ 6`` (far from, away from)
support         ``dx = dy = 0`` and ``dz ∈ {0, 1}`` (on, on top of: resting on it; the same cell
                when the reference is flat)
vertical        ``dx = dy = 0`` and ``dz·uz ≥ 1`` (above/over ``uz = +1``; under/below ``uz = −1``)
containment     ``dx = dy = 0`` and ``dz ∈ {−1, 0}`` (in, inside: within the container's cell or
                the one below its centre)
==============  ================================================================================

:func:`region` gives the relation as a boolean map over kernel offsets, shaped like a Shift
kernel ``(2W+1, 2H+1, 2L+1)`` (offset ``d`` at index ``d + (W, H, L)``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from ..vocabulary import Preposition, Vocabulary, vocabulary

if TYPE_CHECKING:
    import torch

__all__ = ["holds", "region", "ADJACENT", "NEAR", "FAR"]

ADJACENT = 2  # cells (5 cm each on the default grid)
NEAR = 4
FAR = 6


def holds(prep: Preposition, d: tuple[int, int, int]) -> bool:
    """Whether ``prep`` relates a target at offset ``d`` (cells) from its reference."""
    dx, dy, dz = d
    kind = prep.kind
    ux, uy, uz = prep.direction
    cheb = max(abs(dx), abs(dy))
    if kind == "direction":
        if ux and uy:
            return dx * ux >= 1 and dy * uy >= 1
        if ux:
            s = dx * ux
            return s >= 1 and abs(dy) <= s
        s = dy * uy
        return s >= 1 and abs(dx) <= s
    if kind == "adjacent":
        return 1 <= cheb <= ADJACENT and abs(dz) <= 1
    if kind == "proximity":
        return 1 <= cheb <= NEAR and abs(dz) <= 1
    if kind == "distance":
        return cheb >= FAR
    if kind == "support":
        return cheb == 0 and dz in (0, 1)
    if kind == "vertical":
        return cheb == 0 and dz * uz >= 1
    if kind == "containment":
        return cheb == 0 and dz in (-1, 0)
    raise ValueError(f"unknown preposition kind {kind!r}")


def _offsets_map(prep, shape: tuple[int, int, int]) -> "torch.Tensor":
    import torch  # here, not at the top: Position (holds) runs on the torch-free relabel path

    W, H, L = shape
    out = torch.zeros(2 * W + 1, 2 * H + 1, 2 * L + 1, dtype=torch.bool)
    for i in range(2 * W + 1):
        for j in range(2 * H + 1):
            for k in range(2 * L + 1):
                out[i, j, k] = holds(prep, (i - W, j - H, k - L))
    return out


@lru_cache(maxsize=None)
def _region(name: str, shape: tuple[int, int, int]) -> torch.Tensor:
    return _offsets_map(vocabulary().preposition(name), shape)  # the packaged vocabulary only


def region(name: str, shape: tuple[int, int, int] = (16, 16, 4), vocab: Vocabulary | None = None) -> torch.Tensor:
    """The relation ``name`` as a boolean map over offsets, shaped like a Shift kernel."""
    vocab = vocab or vocabulary()
    if vocab.digest == vocabulary().digest:
        return _region(name, tuple(shape))
    return _offsets_map(vocab.preposition(name), tuple(shape))
