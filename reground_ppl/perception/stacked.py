r"""Segmentation of scenes where objects touch and stand on each other (LIBERO's bowl on a cookie box,
on a ramekin, on the stove, at a plate's rim), from one RGB-D frame and the camera model alone.

:func:`~reground_ppl.perception.segment.segment` assumes objects stand apart on the table (it merges components within
2.5 cm on the table plane). Here the same back-projection, table plane and object mask
(:func:`~reground_ppl.perception.segment.above_table`) are cut into *fragments* along two kinds of edges:

* **depth edges** — 4-neighbours whose 3-D points are farther apart than ``τ(Z) = τ_0 + τ_1 Z``
  (the farther pixel is cut, as in :func:`~reground_ppl.perception.segment.segment`);
* **colour edges** — 4-neighbours whose CIE L*a*b* colours differ by more than ``ΔE_cut``
  (a black bowl at a white plate's rim, where depth is continuous).

A fragment is also cut at a **waist**: an image row where the fragment is narrower than a third
of its widest rows both above and below it, with a fifth of its pixels or more on either side (a
bowl's foot resting in a ramekin of its colour: depth and colour run on across the contact, the
outline narrows to the foot and widens again).

Fragments that touch in the image (within three pixels, across a cut) are then joined into objects
when they are one object seen in two parts: **not stacked**, mean colours within ``ΔE_merge``
(lightness weighted a quarter: shading darkens one surface unevenly, a black bowl's inside reads
darker than its lit outside) and **not side by side** on the table. Side by side: neither
footprint lies mostly (half its points or more) within 2 cm of the other's smallest enclosing
circle, and the circle around both has more than ``grow`` times the larger one's radius (a
fragment too small to widen a circle must lie within). A bowl's outer wall lies on its rim's
circle, and its inside, seen beyond its rim, widens the rim's circle little; a ramekin beside
the bowl lies outside the bowl's circle and widens it by half or more. Each test is made on the groups
joined so far, so no chain of fragments links two objects.

Stacked: fragment ``a`` stands on fragment ``b`` when ``a`` is the higher one and its low points
lie at or above ``b``'s top where ``a`` stands (``b``'s points within 1 cm of ``a``'s circle: a
bowl on a stove's burner, not on its back panel),

.. math:: h_{5\%}(a) \ge h_{95\%}(b \mid a) - \delta \quad\text{and}\quad h_{95\%}(a) > h_{95\%}(b) + \delta,

(a bowl's outside wall starts where the box's lid is and rises above it; a bowl's far rim is as
high as its near one). Fragments smaller than the minimum area join the
neighbour they share the longest border with, or are dropped.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..frame import DEFAULT_WORKSPACE, Workspace
from .camera import Camera
from .segment import Percept, Plane, _cuts, _groups, above_table, colour_cuts, default_min_area, lab_image, percepts_of

__all__ = ["segment_stacked", "waist_cuts", "supports"]

# neighbour offsets within three pixels (one direction each): fragments separated by a cut band (the
# depth and colour cuts of a rim together, slivers too small to be fragments) still touch
_OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1), (0, 2), (2, 0), (2, 2), (2, -2), (0, 3), (3, 0), (1, 3), (3, 1), (1, -3), (3, -1))


def waist_cuts(labels: np.ndarray, n: int, ratio: float = 1.0 / 3.0, share: float = 0.2,
               min_pixels: int = 60) -> tuple[np.ndarray, int]:
    """Fragments ``0..n-1`` of ``labels`` (``-1`` none) cut at a waist (module docstring): the
    pixels below the waist row get a new label; ``(labels, n)`` after the cuts."""
    out = labels.copy()
    w = labels.shape[1]
    for idx in _groups(labels + 1, n + 1)[1:]:
        if len(idx) < min_pixels:
            continue
        rows = idx // w
        r0 = int(rows.min())
        width = np.bincount(rows - r0).astype(float)
        if len(width) < 5:
            continue
        below = np.cumsum(width)  # pixels in rows up to and including r
        above_max = np.maximum.accumulate(width)
        below_max = np.maximum.accumulate(width[::-1])[::-1]
        cand = [(width[r], r) for r in range(1, len(width) - 1)
                if width[r] <= ratio * min(above_max[r - 1], below_max[r + 1])
                and below[r - 1] >= share * len(idx) and len(idx) - below[r] >= share * len(idx)]
        if not cand:
            continue
        _, r = min(cand)
        low = idx[rows - r0 > r]
        out.ravel()[low] = n
        n += 1
    return out, n


def _colour_distance(a: np.ndarray, b: np.ndarray) -> float:
    """L*a*b* distance with lightness weighted a quarter: shading darkens one surface unevenly."""
    d = np.asarray(a) - np.asarray(b)
    return float(np.sqrt((d[0] / 4.0) ** 2 + d[1] ** 2 + d[2] ** 2))


def _top_under(xy_upper: np.ndarray, xy_lower: np.ndarray, h_lower: np.ndarray, margin: float = 0.01) -> float:
    """The lower group's top where the upper one stands: the 95th height percentile of its points
    within ``margin`` of the upper's smallest enclosing circle (a bowl on a stove's burner, not
    on its knobs' back panel); of all its points where fewer than ten are there."""
    c, r = _enclosing(xy_upper)
    near = np.hypot(*(xy_lower - c).T) <= r + margin
    return float(np.percentile(h_lower[near] if near.sum() >= 10 else h_lower, 95))


def _enclosing(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle around a footprint (every 400th of its points at most)."""
    sub = np.ascontiguousarray(xy[:: max(1, len(xy) // 400)], dtype=np.float32).reshape(-1, 1, 2)
    (cx, cy), r = cv2.minEnclosingCircle(sub)
    return np.array([cx, cy]), float(r)


def _side_by_side(xy_a: np.ndarray, xy_b: np.ndarray, grow: float, small: int, inside: float = 0.5,
                  margin: float = 0.02) -> bool:
    """Whether two groups' footprints on the table lie side by side (module docstring): neither
    lies mostly (``inside`` of its points) within ``margin`` of the other's smallest enclosing
    circle, and the circle around both is more than ``grow`` times the larger of their own (a
    group of fewer than ``small`` pixels, too few to widen a circle, must lie within)."""
    (ca, ra), (cb, rb) = _enclosing(xy_a), _enclosing(xy_b)
    for xy, c, r in ((xy_b, ca, ra), (xy_a, cb, rb)):
        o = xy[:: max(1, len(xy) // 400)]
        if np.mean(np.hypot(*(o - c).T) <= r + margin) >= inside:
            return False
    if min(len(xy_a), len(xy_b)) < small:
        return True
    return _enclosing(np.concatenate([xy_a, xy_b]))[1] > grow * max(ra, rb)


def _shift(labels: np.ndarray, dy: int, dx: int) -> tuple[np.ndarray, np.ndarray]:
    """``labels`` and its neighbour at ``(+dy, +dx)``, both cropped to where both exist."""
    h, w = labels.shape
    a = labels[max(0, -dy): h - max(0, dy), max(0, -dx): w - max(0, dx)]
    b = labels[max(0, dy): h - max(0, -dy) or None, max(0, dx): w - max(0, -dx) or None]
    return a, b


def _borders(labels: np.ndarray, n: int) -> np.ndarray:
    """``(n, n)`` counts of neighbouring pixel pairs (within three pixels) between fragments."""
    counts = np.zeros((n, n), dtype=np.int64)
    for dy, dx in _OFFSETS:
        a, b = _shift(labels, dy, dx)
        sel = (a >= 0) & (b >= 0) & (a != b)
        np.add.at(counts, (a[sel], b[sel]), 1)
    return counts + counts.T


def _gap(xy, points: np.ndarray, most: int = 2000) -> float:
    """The distance on the table from the point ``xy`` to the nearest of ``points`` ``(N, 2)``."""
    if len(points) > most:
        points = points[:: len(points) // most]
    return float(np.min(np.hypot(points[:, 0] - xy[0], points[:, 1] - xy[1])))


def segment_stacked(rgb: np.ndarray, depth: np.ndarray, camera: Camera, workspace: Workspace = DEFAULT_WORKSPACE,
                    seed: int = 0, min_area: int | None = None, tau0: float = 0.006, tau1: float = 0.008,
                    colour_cut: float = 28.0, colour_merge: float = 10.0, stack_gap: float = 0.012, grow: float = 1.35,
                    exclude: np.ndarray | None = None, join_gap: float = 0.03) -> tuple[list[Percept], np.ndarray, Plane]:
    """Percepts of one RGB-D frame: ``(percepts, height map (H, W), table plane)`` (module docstring).

    :param exclude: ``(H, W)`` bool pixels that are not objects whatever their height (the robot's
        own hand, from its kinematics).
    :param join_gap: a fragment too small to be an object joins a bordering object only when its
        median point on the table lies within this distance (m) of that object's points.
    """
    h, w = depth.shape
    if min_area is None:
        min_area = default_min_area(h, w)
    valid, pts, plane, height, mask = above_table(depth, camera, workspace, seed)
    if exclude is not None:
        mask &= ~exclude
    lab = lab_image(rgb)
    cut = _cuts(pts, depth, mask, tau0, tau1) | colour_cuts(lab, mask, colour_cut)
    n, labels = cv2.connectedComponents((mask & ~cut).astype(np.uint8), connectivity=4)
    labels = labels.astype(np.int32) - 1
    labels, n = waist_cuts(labels, n - 1)
    n += 1
    groups = _groups(labels + 1, n)[1:]
    n = len(groups)
    if n == 0:
        return [], np.where(valid, height, 0.0).astype(np.float32), plane
    flat_h = height.ravel()
    flat_lab = lab.reshape(-1, 3)
    size = np.array([len(g) for g in groups])
    colour = np.stack([flat_lab[g].mean(0) if len(g) else np.zeros(3) for g in groups])
    border = _borders(labels, n)
    # join same-surface fragments of real size, the longest shared borders first
    pairs = [(border[i, j], i, j) for i in range(n) for j in range(i + 1, n)
             if border[i, j] > 0 and size[i] >= 4 and size[j] >= 4]
    flat_xy = pts.reshape(-1, 3)[:, :2]
    members = {i: [i] for i in range(n)}  # a joined group's fragments, under its first fragment
    owner = list(range(n))  # the group each fragment belongs to now

    def stats(r: int):
        """A group's (pixels, mean colour, low and high heights): merges are judged on the groups
        joined so far, so that no chain of fragments links two objects."""
        idx = np.concatenate([groups[k] for k in members[r]])
        w = size[members[r]].astype(float)
        return idx, (colour[members[r]] * w[:, None]).sum(0) / w.sum(), np.percentile(flat_h[idx], 5), \
            np.percentile(flat_h[idx], 95)

    for _, i, j in sorted(pairs, reverse=True):
        ri, rj = owner[i], owner[j]
        if ri == rj:
            continue
        (ia, ca, la, ha), (ib, cb, lb, hb) = stats(ri), stats(rj)
        (iu, lu, hu), il = ((ia, la, ha), ib) if ha > hb else ((ib, lb, hb), ia)
        if lu >= _top_under(flat_xy[iu], flat_xy[il], flat_h[il]) - stack_gap and hu > min(ha, hb) + stack_gap:
            continue  # one stands on the other
        if _colour_distance(ca, cb) > colour_merge:
            continue  # other colours
        if _side_by_side(flat_xy[ia], flat_xy[ib], grow, min_area):
            continue  # side by side on the table
        for k in members[rj]:
            owner[k] = ri
        members[ri] += members.pop(rj)
    merged: dict[int, list[int]] = {}
    for i in range(n):
        merged.setdefault(owner[i], []).append(i)
    objects = [m for m in merged.values() if size[m].sum() >= min_area]
    owner = np.full(n, -1)
    for k, m in enumerate(objects):
        owner[m] = k
    # a fragment too small to be an object joins the object it borders most of those it lies
    # beside on the table (a sliver of a near object at a far one's silhouette is not part of it)
    object_xy = [flat_xy[np.concatenate([groups[k] for k in m])] for m in objects]
    for m in merged.values():
        if size[m].sum() >= min_area:
            continue
        b = border[m].sum(0)
        b[m] = 0
        b[owner < 0] = 0
        here = np.median(flat_xy[np.concatenate([groups[k] for k in m])], axis=0)
        for j in np.flatnonzero(b):
            if _gap(here, object_xy[owner[j]]) > join_gap:
                b[j] = 0
        if b.max() > 0:
            owner[m] = owner[int(np.argmax(b))]
    keep = np.full(labels.size, -1, dtype=np.int32)
    for i, g in enumerate(groups):
        keep[g] = owner[i]
    labels = keep.reshape(labels.shape)
    percepts = percepts_of(labels, len(objects), pts, height, rgb)
    for pc, (support, base) in zip(percepts, supports(labels, len(objects), flat_xy, flat_h, stack_gap)):
        pc.support, pc.base = support, base
        pc.hidden = support < 0 and base > 0.0  # resting on nothing seen: its foot hidden in front
    return percepts, np.where(valid, height, 0.0).astype(np.float32), plane


def supports(labels: np.ndarray, n: int, xy: np.ndarray, h: np.ndarray, stack_gap: float = 0.012,
             hidden: float = 0.1, raised: float = 0.025, margin: float = 0.01) -> list[tuple[int, float]]:
    """For each object ``0..n-1`` of ``labels``: ``(support, base)`` — the object it stands on
    (−1: none) and the height it rests at.

    Among the objects it borders in the image, ``b`` is ``a``'s support when the stacking test of
    the module docstring holds on ``b``'s points under ``a`` (ten or more of them within
    ``margin`` of ``a``'s smallest enclosing circle), their top is above ``raised`` and ``b`` is
    at least half ``a``'s size in the image (a bowl on a ramekin, on the stove's burner, on the
    cabinet; not a flat sliver of the same object cut off by a colour edge, nor a 2 cm cookie box,
    which the grid reads as the table); of several, the one with the highest top, and ``a``'s base
    is that top. On no support, the base is ``a``'s lowest points (5th height percentile) where
    they lie above ``hidden`` (a bowl in a drawer whose front hides its foot), else the table (0)."""
    groups = _groups(labels.ravel() + 1, n + 1)[1:]
    border = _borders(labels, n)
    low = [float(np.percentile(h[g], 5)) for g in groups]
    high = [float(np.percentile(h[g], 95)) for g in groups]
    out = []
    for k, g in enumerate(groups):
        c, r = _enclosing(xy[g])
        best, top_best = -1, -np.inf
        for j in np.flatnonzero(border[k] > 0):
            if high[k] <= high[j] + stack_gap:
                continue
            under = groups[j][np.hypot(*(xy[groups[j]] - c).T) <= r + margin]
            if len(under) < 10:
                continue
            top = float(np.percentile(h[under], 95))
            if low[k] >= top - stack_gap and top > top_best:
                best, top_best = int(j), top
        if best >= 0 and top_best > raised and len(groups[best]) >= 0.5 * len(g):
            out.append((best, top_best))
        else:
            out.append((-1, low[k] if low[k] > hidden else 0.0))
    return out
