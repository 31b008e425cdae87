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
adjacent        ``1 ≤ max(|dx|, |dy|) ≤ 3`` and ``|dz| ≤ 1`` (next to, beside, by, against: centres
                up to ~15–20 cm apart on 5 cm cells — two objects a hand's width apart)
proximity       ``1 ≤ max(|dx|, |dy|) ≤ 4`` and ``|dz| ≤ 1`` (near, close to, around)
distance        ``max(|dx|, |dy|) ≥ 6`` (far from, away from)
support         ``dx = dy = 0`` and ``dz ∈ {0, 1}``, or ``max(|dx|, |dy|) = 1`` and ``dz = 1`` (on, on
                top of: resting on it — the same cell when the reference is flat, the cell above
                or a neighbour of it when the object rests off the reference's centre)
vertical        ``dx = dy = 0`` and ``dz·uz ≥ 1`` (above/over ``uz = +1``; under/below ``uz = −1``)
containment     ``dx = dy = 0`` and ``dz ∈ {−1, 0}`` (in, inside: within the container's cell or
                the one below its centre) — for a container without an extent; a container with
                one (a basket, a tray, a cabinet) holds within its footprint: :func:`contains`
==============  ================================================================================

**A container's extent.** "in" / "inside" / "into" a container whose category has a half-width in
the vocabulary (``half_width``, metres) holds anywhere within its footprint, not only in its
column: with ``d = t − c`` from the container's cell ``c`` and its reach
``ρ = clamp(round(h / 5 cm), 0, 3)`` cells (:func:`container_reach`: a basket's 8 cm → 2, a tray's
14 cm → 3, a bowl's 7 cm → 1; 0 — the column above — without a ``half_width``),
:func:`contains` holds when ``max(|dx|, |dy|) ≤ ρ`` and ``|dz| ≤ 1`` (an object resting on
another one inside the container is in it too; two layers up it is above it). This is the region
of the container's parts without a selector (:func:`part_region` with ``word=None``), so "in the
cabinet" and "in a drawer of the cabinet" name the same cells. As a destination ("put the soup in
the basket") the object goes to a free spot inside the footprint (:mod:`.position`).

:func:`region` gives the relation as a boolean map over kernel offsets, shaped like a Shift
kernel ``(2W+1, 2H+1, 2L+1)`` (offset ``d`` at index ``d + (W, H, L)``).

**Forms past the paper's grammar** (``docs/guide/grammar.md``). They are the ground truth of
the synthetic data's oracle (:func:`~.data.resolve`), which the trained modules of :mod:`.forms`
learn (a count is executed by two of the ordinal Selects, :meth:`~.forms.Forms.exactly`). On a set
``S`` of candidate cells:

==================  ============================================================================
form                its cells
==================  ============================================================================
between A and B     :func:`between`: ``t ∉ {a, b}``, ``t``'s projection on the segment ``ab``
                    lies strictly inside it (``0 < λ < 1``), its horizontal distance from the
                    segment is ≤ 1 cell and ``|dz| ≤ 1`` from the segment's height
not P               the cells of ``S`` for which ``P`` holds with *no* cell of the reference's set
leftmost, …         :func:`select`: the cells of ``S`` with the ``rank``-th largest ``c·u``
(axis ``u``)        (``u`` the superlative's direction: leftmost +y, frontmost −x, topmost +z;
                    ties share the rank, so a tie at the asked rank is no unique referent)
middle              the median along the row's longer axis (the axis of larger spread of ``S``);
                    needs an odd ``|S| ≥ 3``
closest, farthest   the ``rank``-th smallest / largest Euclidean distance (in cells) to the
                    reference's one cell; without a reference the person at the front edge:
                    closest = frontmost, farthest = backmost
biggest, smallest   the cells of ``S`` whose size word is big (small) when the others are not
places of the       :func:`table_place`: the table's thirds — left side ``j ≥ ⌈2H/3⌉``, right
table               side ``j < ⌊H/3⌋``, front ``i < ⌊W/3⌋``, back ``i ≥ ⌈2W/3⌉``, center
                    both middle thirds; any layer
part of W           :func:`part_region`: a part is a region of its whole, never an anchor (the
                    perception sees a cabinet, not its drawers). The whole's reach
                    ``ρ = clamp(round(h / 5 cm), 1, 3)`` cells (:func:`part_reach`; ``h`` the
                    half-width of its category in the vocabulary, ``half_width``: a caddy's
                    15 cm → 3, a cabinet's 10 cm → 2; 1 without one). With ``d = t − w`` from the
                    whole's cell ``w``, inside its footprint ``max(|dx|, |dy|) ≤ ρ``: the top
                    part ``dz ≥ 1``, the bottom ``dz ≤ −1``, the middle ``dz = 0``; the back
                    ``dx ≥ 1``, the front ``dx ≤ −1``, the left ``dy ≥ 1``, the right
                    ``dy ≤ −1`` (each ``|dz| ≤ 1``); a part without a selector, the footprint at
                    ``|dz| ≤ 1``. A relation of support or containment to a part ("in the top
                    drawer of the cabinet", "on the bottom shelf") holds in the part's cells;
                    the other relations hold from any of them
both N              exactly two cells in ``S`` (checked before a count's "k-th from the left")
==================  ============================================================================
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from ..vocabulary import Preposition, Vocabulary, vocabulary

if TYPE_CHECKING:
    import torch

__all__ = ["holds", "region", "between", "select", "table_place", "part_of", "part_region", "part_reach", "PART_WORDS",
           "PART_REACH", "container_reach", "contains", "ADJACENT", "NEAR", "FAR", "semantics_digest", "LEGACY_RELATIONS_DIGEST"]

ADJACENT = 3  # cells (5 cm each on the default grid)
NEAR = 4
FAR = 6
# The selectors a part takes ("the top drawer", "the back compartment"); None: the part without one.
PART_WORDS = (None, "topmost", "bottommost", "middle", "leftmost", "rightmost", "frontmost", "backmost")
PART_REACH = 3  # the largest reach of a whole's parts, in cells (a 30 cm caddy on 5 cm cells)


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
        return (cheb == 0 and dz in (0, 1)) or (cheb == 1 and dz == 1)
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


Cell = tuple[int, int, int]


def between(t: Cell, a: Cell, b: Cell) -> bool:
    """Whether cell ``t`` lies between cells ``a`` and ``b`` (see the module's table)."""
    if t == a or t == b:
        return False
    ax, ay = b[0] - a[0], b[1] - a[1]
    n2 = ax * ax + ay * ay
    if n2 == 0:
        return False
    tx, ty = t[0] - a[0], t[1] - a[1]
    lam = (tx * ax + ty * ay) / n2
    if not 0.0 < lam < 1.0:
        return False
    cross = tx * ay - ty * ax
    if cross * cross > n2:  # horizontal distance from the line ≤ 1 cell
        return False
    z = a[2] + lam * (b[2] - a[2])
    return abs(t[2] - z) <= 1.0


def part_reach(noun: str | None, vocab: Vocabulary | None = None, cell: float = 0.05) -> int:
    """The reach ``ρ`` in cells of the parts of a whole of category ``noun``: its half-width in the
    vocabulary (``half_width``, metres) over the cell size, rounded, within ``1..PART_REACH``; 1
    for a category without one (or no noun)."""
    return _reach(noun, vocab, cell, 1)


def _reach(noun: str | None, vocab: Vocabulary | None, cell: float, least: int) -> int:
    """``clamp(round(half_width / cell), least, PART_REACH)`` for the category ``noun``; ``least``
    without a noun, an entry or its half-width."""
    if noun is None:
        return least
    vocab = vocab or vocabulary()
    try:
        half = vocab.noun(noun).half_width
    except Exception:  # noqa: BLE001 - an unknown noun is the validator's business
        return least
    if half is None:
        return least
    return max(least, min(PART_REACH, int(round(half / cell))))


def container_reach(noun: str | None, vocab: Vocabulary | None = None, cell: float = 0.05) -> int:
    """The reach ``ρ`` in cells of the inside of a container of category ``noun``: its half-width in
    the vocabulary (``half_width``, metres) over the cell size, rounded, within ``0..PART_REACH``;
    0 (the container's column: :func:`holds`' ``containment``) for a category without one."""
    return _reach(noun, vocab, cell, 0)


def contains(d: Cell, reach: int) -> bool:
    """Whether a target at offset ``d`` (cells) from a container's cell is in it, for a container
    whose inside reaches ``reach`` cells (:func:`container_reach`): within its footprint
    ``max(|dx|, |dy|) ≤ reach`` at ``|dz| ≤ 1``; ``reach = 0`` is the column rule of ``containment``
    (``dx = dy = 0``, ``dz ∈ {−1, 0}``)."""
    dx, dy, dz = d
    if reach <= 0:
        return dx == 0 and dy == 0 and dz in (-1, 0)
    return max(abs(dx), abs(dy)) <= reach and abs(dz) <= 1


def part_of(t: Cell, whole: Cell, reach: int = 1) -> bool:
    """Whether a part at ``t`` belongs to the whole at ``whole``: inside its footprint
    (``reach`` cells, :func:`part_reach`), any height."""
    return max(abs(t[0] - whole[0]), abs(t[1] - whole[1])) <= reach


def part_region(word: str | None, d: Cell, reach: int = 1) -> bool:
    """Whether the cell at offset ``d`` from its whole's cell lies in the part that the selector
    ``word`` names (:data:`PART_WORDS`; see the module's table), for a whole whose parts reach
    ``reach`` cells (:func:`part_reach`): "the top drawer of the cabinet" is
    ``part_region("topmost", d, part_reach("cabinet"))``."""
    dx, dy, dz = d
    if max(abs(dx), abs(dy)) > reach:
        return False
    if word == "topmost":
        return dz >= 1
    if word == "bottommost":
        return dz <= -1
    if word == "middle":
        return dz == 0
    if abs(dz) > 1:
        return False
    if word is None:
        return True
    side = {"backmost": dx >= 1, "frontmost": dx <= -1, "leftmost": dy >= 1, "rightmost": dy <= -1}
    if word not in side:
        raise ValueError(f"{word!r} names no part of a whole; one of {', '.join(w for w in PART_WORDS if w)}")
    return side[word]


_DIGESTS: dict = {}


def semantics_digest(kind: str = "forms", vocab: Vocabulary | None = None, shape: tuple[int, int, int] = (16, 16, 4)) -> str:
    """A hash of the truth tables that trained weights learned, so that weights trained on other
    semantics are refused (``forms_weights.load_forms``, ``weights.load_grounder``): ``"relations"``
    — :func:`holds` of every preposition over the offsets ``|dx|, |dy| ≤ 8``, ``|dz| ≤ 3`` (the base
    grounder's Shift kernels); ``"forms"`` — those, :func:`part_region` for every selector and reach,
    :func:`contains` for every reach, :func:`table_place` of every place word, :func:`between` on a
    lattice of cells."""

    vocab = vocab or vocabulary()
    if kind not in ("relations", "forms"):
        raise ValueError(f"kind must be 'relations' or 'forms', got {kind!r}")
    key = (kind, vocab.digest, tuple(shape))
    if key not in _DIGESTS:
        _DIGESTS[key] = _truth_digest(kind, vocab, tuple(shape))
    return _DIGESTS[key]


def _truth_digest(kind: str, vocab: Vocabulary, shape: tuple[int, int, int]) -> str:
    import hashlib

    box = [(dx, dy, dz) for dx in range(-8, 9) for dy in range(-8, 9) for dz in range(-3, 4)]
    h = hashlib.sha256()
    for p in vocab.prepositions:
        h.update(p.name.encode())
        h.update(bytes(holds(p, d) for d in box))
    if kind == "forms":
        for reach in range(1, PART_REACH + 1):
            for w in PART_WORDS:
                h.update(bytes(part_region(w, d, reach) for d in box))
            h.update(bytes(contains(d, reach) for d in box))
        W, H, L = shape
        for w in ("leftmost", "rightmost", "frontmost", "backmost", "middle"):
            h.update(bytes(table_place(w, (i, j, 0), shape, vocab) for i in range(W) for j in range(H)))
        lattice = [(i, j, k) for i in range(0, 9, 2) for j in range(0, 9, 2) for k in range(2)]
        h.update(bytes(between(t, (0, 0, 0), (8, 4, 1)) for t in lattice))
        h.update(bytes(between(t, (2, 8, 0), (6, 0, 0)) for t in lattice))
    return h.hexdigest()[:16]


# The relations digest of the grounder weights written before the digest was recorded with them
# (models/grounder.pt d77eb09f…): a file without one is read as trained on these semantics.
LEGACY_RELATIONS_DIGEST = "c2357491028e247a"


def table_place(word: str, t: Cell, shape: tuple[int, int, int], vocab: Vocabulary | None = None) -> bool:
    """Whether cell ``t`` is in the place of the table that the superlative ``word`` names
    ("leftmost" → the left side, "middle" → the center)."""
    vocab = vocab or vocabulary()
    W, H, _ = shape
    sup = vocab.superlative(word)
    i, j, _ = t
    if sup.kind == "middle":
        return W // 3 <= i < W - W // 3 and H // 3 <= j < H - H // 3
    if sup.kind != "axis":
        raise ValueError(f"{word!r} names no place of the table")
    ux, uy, _ = sup.direction
    if ux:
        return i >= W - W // 3 if ux > 0 else i < W // 3
    if uy:
        return j >= H - H // 3 if uy > 0 else j < H // 3
    raise ValueError(f"{word!r} names no place of the table")


def select(word: str, rank: int, cells, vocab: Vocabulary | None = None, reference: Cell | None = None,
           big: set | None = None) -> frozenset:
    """The cells of ``cells`` that the superlative ``word`` with ordinal ``rank`` picks (see the
    module's table); ``big``: the cells whose size word is big (for biggest / smallest). An empty
    or many-celled answer means no unique referent."""
    vocab = vocab or vocabulary()
    cells = sorted(set(cells))
    sup = vocab.superlative(word)
    if not cells:
        return frozenset()
    if sup.kind == "axis":
        return _ranked(cells, lambda c: sum(a * b for a, b in zip(c, sup.direction)), rank)
    if sup.kind == "distance":
        if reference is None:  # the person at the front edge
            sign = -1 if sup.direction[2] < 0 else 1
            return _ranked(cells, lambda c: sign * c[0], rank)
        sign = -1 if sup.direction[2] < 0 else 1
        return _ranked(cells, lambda c: sign * sum((a - b) ** 2 for a, b in zip(c, reference)), rank)
    if sup.kind == "middle":
        if len(cells) < 3 or len(cells) % 2 == 0 or rank != 1:
            return frozenset()
        spread = [max(c[a] for c in cells) - min(c[a] for c in cells) for a in (0, 1)]
        axis = 1 if spread[1] >= spread[0] else 0
        values = sorted(c[axis] for c in cells)
        mid = values[len(values) // 2]
        if values.count(mid) != 1:
            return frozenset()
        return frozenset(c for c in cells if c[axis] == mid)
    # size: the big ones (biggest) or the small ones (smallest), when they differ from the rest
    big = big or set()
    want = {c for c in cells if (c in big) == (sup.direction[2] > 0)}
    return frozenset(want) if rank == 1 and len(want) < len(cells) else frozenset()


def _ranked(cells, key, rank: int) -> frozenset:
    """The cells with the ``rank``-th largest key (ties share a rank)."""
    values = sorted({key(c) for c in cells}, reverse=True)
    if rank > len(values):
        return frozenset()
    v = values[rank - 1]
    return frozenset(c for c in cells if key(c) == v)
