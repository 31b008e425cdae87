"""Attributes of a percept: position, extent, colour, size and shape (the anchoring system's symbols).

**Position** (table frame). The camera sees an object's front and top. With robust extremes
``lo = q_{2%}``, ``hi = q_{98%}`` of its points, the footprint centre is

.. math:: y_c = (lo_y + hi_y)/2,\\qquad x_c = \\max\\big((lo_x + hi_x)/2,\\; lo_x + w_y/2\\big),

(``w_y = hi_y − lo_y``: where the back of the object is hidden, its depth is taken as its width) and
``z_c = hi_z / 2`` for an object standing on the table: the centre of its bounding box.

**Colour.** An HSV histogram of the percept's pixels (16 hue × 4 saturation × 4 value bins,
L1-normalised) is mapped to a distribution over the vocabulary's 14 colour words by a softmax
regression on the histogram's square root (the Hellinger embedding), trained with the classifier on
rendered percepts (the authors used an SVM over HSV features; the symbols are the same).

**Size.** The extent ``m = \\sqrt{h · l}`` (height times the long side of the footprint's minimum-area
rectangle) relative to the category's nominal extent ``m_c`` gives
``P(big | c) = σ(\\log(m / m_c) / τ)``; the size word's distribution is its mixture under the
category distribution, ``P(big) = Σ_c p(c) P(big | c)`` (a "big mug" is big for a mug).

**Shape.** The categories' shape words mixed under the category distribution, corrected by
geometry where it can be told: *flat* when ``h < 0.25 l``, *long* when ``l > 2 s`` (``s`` the short
side).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..vocabulary import vocabulary

__all__ = [
    "Geometry",
    "Observation",
    "COLOUR_WORDS",
    "HIST_BINS",
    "geometry",
    "hsv_histogram",
    "colour_features",
    "colour_distribution",
    "size_distribution",
    "shape_distribution",
    "top_words",
]

COLOUR_WORDS: tuple[str, ...] = vocabulary().words_of_kind("colour")
HIST_BINS = (16, 4, 4)


@dataclass(frozen=True)
class Geometry:
    """Metric description of a percept's points (table frame, metres)."""

    position: tuple[float, float, float]
    height: float
    long_side: float
    short_side: float
    width_y: float

    @property
    def extent(self) -> float:
        """``m = √(h · l)``: the size measure."""
        return float(np.sqrt(max(self.height, 1e-3) * max(self.long_side, 1e-3)))

    def features(self) -> np.ndarray:
        """The classifier's metric input (decimetres, so the values are of order one)."""
        return np.array([self.height, self.long_side, self.short_side, self.width_y], dtype=np.float32) * 10.0


@dataclass
class Observation:
    """What perception tells the anchoring system about one percept at one time."""

    position: np.ndarray  # (3,) table frame
    category: np.ndarray  # (C,) distribution over the classifier's categories
    colour_hist: np.ndarray  # (B,) HSV histogram
    colour: dict[str, float]
    size: dict[str, float]
    shape: dict[str, float]
    extent: float
    geometry: Geometry
    t: float = 0.0
    mask: np.ndarray | None = field(default=None, repr=False)  # for drawing and evaluation only
    bbox: tuple[int, int, int, int] | None = None


def geometry(points: np.ndarray, base: float = 0.0, hidden: bool = False) -> Geometry:
    """Position and extent from a percept's points (column 2: height above the table). ``base``:
    the height the object rests at (0 on the table; a stacked object's support top): its centre
    is half-way between its base and its top, its height the difference. ``hidden``: its near
    part is hidden (a bowl in a drawer, behind the drawer's front): its centre is half its width
    across the view before its far edge."""
    lo = np.percentile(points, 2, axis=0)
    hi = np.percentile(points, 98, axis=0)
    wy = float(hi[1] - lo[1])
    xc = max(0.5 * (lo[0] + hi[0]), lo[0] + 0.5 * wy) if not hidden else hi[0] - 0.5 * wy
    yc = 0.5 * (lo[1] + hi[1])
    base = float(min(max(base, 0.0), max(hi[2], 0.0)))
    h = float(max(hi[2], 0.0)) - base
    xy = points[:, :2].astype(np.float32)
    if len(xy) > 2000:
        xy = xy[:: len(xy) // 2000]
    (_, _), (a, b), _ = cv2.minAreaRect(np.ascontiguousarray(xy).reshape(-1, 1, 2))
    return Geometry((float(xc), float(yc), base + 0.5 * h), h, float(max(a, b)), float(min(a, b)), wy)


def hsv_histogram(rgb: np.ndarray) -> np.ndarray:
    """L1-normalised HSV histogram of ``(N, 3)`` uint8 RGB pixels (``HIST_BINS`` bins, flattened)."""
    px = np.ascontiguousarray(rgb.reshape(-1, 1, 3), dtype=np.uint8)
    hsv = cv2.cvtColor(px, cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.int64)
    nh, ns, nv = HIST_BINS
    h = np.minimum(hsv[:, 0] * nh // 180, nh - 1)
    s = np.minimum(hsv[:, 1] * ns // 256, ns - 1)
    v = np.minimum(hsv[:, 2] * nv // 256, nv - 1)
    hist = np.bincount((h * ns + s) * nv + v, minlength=nh * ns * nv).astype(np.float64)
    return hist / max(hist.sum(), 1.0)


def colour_features(hist: np.ndarray) -> np.ndarray:
    """Hellinger embedding of a histogram (its square root)."""
    return np.sqrt(np.asarray(hist, dtype=np.float64))


def colour_distribution(hist: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> dict[str, float]:
    """Softmax regression ``softmax(W √hist + b)`` → {colour word: probability}."""
    z = colour_features(hist) @ weight + bias
    z = np.exp(z - z.max())
    z /= z.sum()
    return {w: float(p) for w, p in zip(COLOUR_WORDS, z)}


def _sigmoid(x: float) -> float:
    return float(1.0 / (1.0 + np.exp(-x)))


def size_distribution(extent: float, category: np.ndarray, nominal: np.ndarray, tau: float = 0.06) -> dict[str, float]:
    """``{"big": P, "small": 1 − P}`` with ``P = Σ_c p(c) σ(log(m / m_c) / τ)``."""
    ratio = np.log(max(extent, 1e-4) / np.asarray(nominal, dtype=float))
    p_big = float(np.sum(np.asarray(category) * (1.0 / (1.0 + np.exp(-ratio / tau)))))
    p_big = min(max(p_big, 0.0), 1.0)
    return {"big": p_big, "small": 1.0 - p_big}


def shape_distribution(geom: Geometry, category: np.ndarray, category_shapes: tuple[str, ...]) -> dict[str, float]:
    """Category shapes mixed under ``category``, corrected where geometry tells *flat* or *long*."""
    dist: dict[str, float] = {}
    for p, word in zip(category, category_shapes):
        dist[word] = dist.get(word, 0.0) + float(p)
    l, s, h = max(geom.long_side, 1e-3), max(geom.short_side, 1e-3), geom.height
    flat = _sigmoid((0.25 - h / l) / 0.03)
    long_ = _sigmoid((l / s - 2.0) / 0.15) * (1.0 - flat)
    for word, e in (("flat", flat), ("long", long_)):
        if e > 0.5:
            dist = {k: v * (1.0 - e) for k, v in dist.items()}
            dist[word] = dist.get(word, 0.0) + e
    total = sum(dist.values())
    return {k: v / total for k, v in dist.items()}


def top_words(dist: dict[str, float], k: int = 3, floor: float = 0.05, digits: int = 4) -> dict[str, float]:
    """The ``k`` most likely words above ``floor``, rounded down so the sum stays ≤ 1 (CONTRACT.md)."""
    ranked = sorted(dist.items(), key=lambda kv: (-kv[1], kv[0]))
    out = {w: float(np.floor(p * 10**digits) / 10**digits) for w, p in ranked[:k] if p >= floor}
    if not out and ranked:
        w, p = ranked[0]
        out = {w: float(np.floor(p * 10**digits) / 10**digits)}
    return out
