"""Segmentation of object percepts from one RGB-D image (opencv + numpy; no simulator truth).

1. **Back-projection.** Every pixel becomes a point in the table frame through the known camera
   model (:meth:`Camera.backproject`).
2. **Table plane.** RANSAC on the points near the calibrated plane ``z = 0`` finds the supporting
   plane ``n·p + d = 0`` (so a slightly wrong extrinsic calibration is absorbed); a least-squares
   refit on its inliers fixes it. Each point's height above the table is ``h = n·p + d``.
3. **Object mask.** Points ``h ∈ (h_min, z_max]`` above the table and inside the workspace's
   footprint; points above the workspace (the person's hand) are not objects.
4. **Percepts.** Neighbouring pixels belong together when their 3-D points are closer than
   ``τ(Z) = τ_0 + τ_1 Z``: a depth discontinuity separates an object from the one it occludes or
   stands beside. Where two objects of other colours touch with no depth step between them (a
   lemon resting against a plate's rim), a component is cut at colour edges into its colours
   (:func:`_split_colours`; shading keeps a hue, so one object lit two ways stays whole).
   Components closer than ``merge_gap`` on the table plane (a bottle cut in two by
   the hand above it), or a small part within 3 cm in 3-D (a mug's handle), are one object and are
   merged — but only when their colours agree (Bhattacharyya coefficient of their HSV histograms
   ``≥ colour_min``): the robot puts objects down closer than the scenes' spacing, and a bottle set
   1.5 cm beside a ball is two objects whose depth edge and colour edge both say so. Two parts of
   one colour that a nearer object cuts apart in the image (a plate behind a bottle) are joined
   (:func:`_merge_across_occluders`). Fragments too small to be an object join the nearest
   component within 2 cm in 3-D, or are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..frame import DEFAULT_WORKSPACE, Workspace
from .attributes import hsv_histogram
from .camera import Camera

__all__ = ["Plane", "Percept", "fit_table_plane", "height_above", "object_mask", "above_table", "default_min_area",
           "percepts_of", "segment", "lab_image", "colour_cuts"]


@dataclass(frozen=True)
class Plane:
    """``normal · p + offset = 0``; ``normal`` points up (into the half-space of the objects)."""

    normal: tuple[float, float, float]
    offset: float
    inliers: int


@dataclass
class Percept:
    """One segmented region: its pixels, its 3-D points (table frame) and its image box."""

    index: int
    mask: np.ndarray  # (H, W) bool
    points: np.ndarray  # (N, 3) table frame, heights above the fitted plane in column 2
    pixels: np.ndarray  # (N, 2) (row, col)
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive)
    rgb: np.ndarray  # (N, 3) uint8
    base: float = 0.0  # the height it rests at: 0 on the table; a stacked object's support top
    support: int = -1  # the index of the percept it stands on (−1: the table, or not seen)
    hidden: bool = False  # its near, lower part hidden by what stands in front (a bowl in a drawer)

    @property
    def area(self) -> int:
        """The number of pixels."""
        return int(len(self.pixels))


def fit_table_plane(points: np.ndarray, rng: np.random.Generator, iterations: int = 60,
                    threshold: float = 0.004, prior_band: float = 0.05) -> Plane:
    """RANSAC plane through points within ``prior_band`` of the calibrated table plane.

    A candidate plane is three random points; its score is the number of points within
    ``threshold``; the winner is refitted by least squares (SVD) on its inliers.
    """
    pts = points[np.abs(points[:, 2]) < prior_band]
    if len(pts) < 50:
        return Plane((0.0, 0.0, 1.0), 0.0, 0)
    sample = pts[rng.integers(0, len(pts), size=min(len(pts), 4000))]
    best_n, best_d, best_count = np.array([0.0, 0.0, 1.0]), 0.0, -1
    for _ in range(iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        if n[2] < 0:
            n = -n
        if n[2] < 0.9:  # a table is close to horizontal in the calibrated frame
            continue
        d = -float(n @ a)
        count = int(np.sum(np.abs(sample @ n + d) < threshold))
        if count > best_count:
            best_n, best_d, best_count = n, d, count
    inl = pts[np.abs(pts @ best_n + best_d) < threshold]
    if len(inl) >= 3:
        inl = inl[:: max(1, len(inl) // 5000)]
        centroid = inl.mean(0)
        _, _, vt = np.linalg.svd(inl - centroid, full_matrices=False)
        n = vt[-1]
        if n[2] < 0:
            n = -n
        best_n, best_d = n, -float(n @ centroid)
    return Plane(tuple(float(v) for v in best_n), float(best_d), int(len(inl)))


def height_above(points: np.ndarray, plane: Plane) -> np.ndarray:
    """Each point's signed height above the table ``plane`` (metres, positive above)."""
    return points @ np.asarray(plane.normal) + plane.offset


def object_mask(points: np.ndarray, height: np.ndarray, workspace: Workspace = DEFAULT_WORKSPACE,
                min_height: float = 0.006, valid: np.ndarray | None = None) -> np.ndarray:
    """Pixels whose points stand on the table inside the workspace (not the table, not the hand)."""
    x, y = points[..., 0], points[..., 1]
    m = (height > min_height) & (height <= workspace.z[1])
    m &= (x >= workspace.x[0]) & (x <= workspace.x[1]) & (y >= workspace.y[0]) & (y <= workspace.y[1])
    if valid is not None:
        m &= valid
    return m


def _cuts(points: np.ndarray, depth: np.ndarray, mask: np.ndarray, tau0: float, tau1: float) -> np.ndarray:
    """Pixels on the far side of a depth discontinuity: 4-neighbours whose 3-D points are farther
    apart than ``τ(Z) = τ_0 + τ_1 Z``. Marking the farther pixel of each such pair leaves every
    object's silhouette whole and puts a one-pixel barrier in front of what it occludes."""
    tau = tau0 + tau1 * depth
    cut = np.zeros(mask.shape, dtype=bool)
    for axis in (0, 1):
        a = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
        b = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
        diff = points[b] - points[a]
        gap = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        broken = (gap > tau[a]) & mask[a] & mask[b]
        far_b = depth[b] > depth[a]
        cut[b] |= broken & far_b
        cut[a] |= broken & ~far_b
    return cut


def lab_image(rgb: np.ndarray) -> np.ndarray:
    """CIE L*a*b* of an ``(H, W, 3)`` uint8 RGB image: ``L* ∈ [0, 100]``, ``a*, b*`` centred on 0."""
    lab = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2LAB).astype(np.float64)
    lab[..., 0] *= 100.0 / 255.0  # opencv's 8-bit L* spans 0..255
    lab[..., 1:] -= 128.0
    return lab


def colour_cuts(lab: np.ndarray, mask: np.ndarray, threshold: float) -> np.ndarray:
    """Pixels on a colour edge: both 4-neighbours of a pair whose L*a*b* distance exceeds ``threshold``."""
    cut = np.zeros(mask.shape, dtype=bool)
    for a, b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                 ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        d = np.linalg.norm(lab[b] - lab[a], axis=-1)
        edge = (d > threshold) & mask[a] & mask[b]
        cut[a] |= edge
        cut[b] |= edge
    return cut


def _other_colour(a: np.ndarray, b: np.ndarray, hue_apart: float = 30.0, vivid: float = 0.25,
                  grey: float = 0.15) -> bool:
    """Two surfaces' mean L*a*b* colours are two objects' colours, not one colour lit two ways.
    Shading scales a surface's lightness ``L*`` and chroma ``C* = |(a*, b*)|`` together and keeps its
    hue angle ``atan2(b*, a*)``: a yellow block's lit top and shaded side, a green book's cover and
    edge differ by ΔE 28–32 but by 1–2° of hue. So: both vivid (``C*/L* ≥ vivid``) and hues more than
    ``hue_apart`` degrees apart (a yellow lemon, 97°, against a green plate, 142°), or one grey
    (``C*/L* < grey``) and the other vivid enough for no shadow to make it so (``≥ 2 vivid``)."""
    ca, cb = float(np.hypot(a[1], a[2])), float(np.hypot(b[1], b[2]))
    ra, rb = ca / max(float(a[0]), 1.0), cb / max(float(b[0]), 1.0)
    if min(ra, rb) < grey:
        return bool(max(ra, rb) >= 2 * vivid)
    if min(ra, rb) < vivid:
        return False
    dh = abs(float(np.degrees(np.arctan2(a[2], a[1]) - np.arctan2(b[2], b[1])))) % 360.0
    return bool(min(dh, 360.0 - dh) > hue_apart)


def _split_colours(groups: list[np.ndarray], lab: np.ndarray, edges: np.ndarray, min_area: int) -> list[np.ndarray]:
    """Cut each component where two objects of other colours touch with no depth step between them
    (a lemon resting against a plate's rim): its pixels off the colour edges ``edges`` fall into
    pieces; pieces of one colour (:func:`_other_colour` false) are joined, and when two or more
    colours of at least ``min_area`` pixels remain, every pixel of the component goes to the
    colour whose piece is nearest in the image. A component of one colour stays whole."""
    from scipy import ndimage

    h, w = edges.shape
    flat_lab, flat_edges = lab.reshape(-1, 3), edges.ravel()
    out: list[np.ndarray] = []
    for g in groups:
        r, c = np.divmod(g, w)
        r0, c0 = int(r.min()), int(c.min())
        box = np.zeros((int(r.max()) - r0 + 1, int(c.max()) - c0 + 1), dtype=np.uint8)
        keep = ~flat_edges[g]
        box[r[keep] - r0, c[keep] - c0] = 1
        k, lab_box = cv2.connectedComponents(box, connectivity=4)
        piece = lab_box[r - r0, c - c0]
        pieces = [g[keep & (piece == i)] for i in range(1, k)]
        pieces = [p for p in pieces if len(p) >= min_area]
        if len(pieces) < 2:
            out.append(g)
            continue
        means = [flat_lab[p].mean(0) for p in pieces]
        colours = _join([np.array([i]) for i in range(len(pieces))],
                        lambda i, j: not _other_colour(means[i], means[j]))
        if len(colours) < 2:
            out.append(g)
            continue
        seed = np.zeros(box.shape, dtype=np.int32)
        for n_, members in enumerate(colours, start=1):
            for i in members:
                pr, pc = np.divmod(pieces[int(i)], w)
                seed[pr - r0, pc - c0] = n_
        _, (nr, nc) = ndimage.distance_transform_edt(seed == 0, return_indices=True)
        owner = seed[nr[r - r0, c - c0], nc[r - r0, c - c0]]
        out.extend(g[owner == n_] for n_ in range(1, len(colours) + 1))
    return out


def _merge_touching(groups: list[np.ndarray], flat_pts: np.ndarray, xy_gap: float = 0.025, part_gap: float = 0.03,
                    part_ratio: float = 0.34, colours: list[np.ndarray] | None = None,
                    colour_min: float = 0.5, apart: bool = True) -> list[np.ndarray]:
    """Merge components that are parts of one object cut apart by a depth step.

    Two components whose points come within ``xy_gap`` of each other *on the table plane* may be
    one object: the top and bottom of a bottle seen on either side of the hand above it. A small
    part (under ``part_ratio`` of the other's pixels) within ``part_gap`` in 3-D may be one too: a
    mug's handle seen beside its body. Either merges only when the parts' colour histograms
    (``colours``, one per group) agree, ``Σ_b √(h_i(b) h_j(b)) ≥ colour_min``: two objects standing
    close together (a bottle put down beside a ball) are separated by their colour edge; two of one
    colour (two lemons side by side) by the depth edge between them when each stands on its own
    footprint (:func:`_stand_apart`; ``apart``).
    """
    from scipy.spatial import cKDTree

    n = len(groups)
    if n < 2:
        return groups
    subs = [flat_pts[g[:: max(1, len(g) // 600)]] for g in groups]
    trees3 = [cKDTree(s_) for s_ in subs]
    trees2 = [cKDTree(s_[:, :2]) for s_ in subs]
    lo = np.stack([s_.min(0) for s_ in subs])
    hi = np.stack([s_.max(0) for s_ in subs])

    def same(i: int, j: int) -> bool:
        if np.any(lo[i, :2] - hi[j, :2] > part_gap) or np.any(lo[j, :2] - hi[i, :2] > part_gap):
            return False  # footprints' boxes apart: no point pair can be close
        if colours is not None and float(np.sum(np.sqrt(colours[i] * colours[j]))) < colour_min:
            return False  # a colour edge: two objects, however close
        small = min(len(groups[i]), len(groups[j])) < part_ratio * max(len(groups[i]), len(groups[j]))
        if apart and not small and _stand_apart(subs[i], subs[j]):
            return False  # a depth edge between two objects of one colour, each on its own footprint
        d2, _ = trees2[i].query(subs[j][:, :2], distance_upper_bound=xy_gap)
        if np.isfinite(d2).any():
            return True
        if small:
            d3, _ = trees3[i].query(subs[j], distance_upper_bound=part_gap)
            return bool(np.isfinite(d3).any())
        return False

    return _join(groups, same)


def _stand_apart(a: np.ndarray, b: np.ndarray, foot: float = 0.015, overlap: float = 0.2) -> bool:
    """Two components' table-frame points (column 2: the height above the table) are two objects
    standing side by side, not the parts of one: both reach down to the table (lowest point within
    ``foot`` of it) and each one's footprint lies outside the other's — at most ``overlap`` of
    either's points fall inside the other's convex hull on the table plane. The parts of one object
    that a depth step cuts apart share a footprint (a bottle's top above its foot, the inside of a
    bowl within its rim) or do not both reach the table (the top of a bottle above the hand)."""
    from scipy.spatial import Delaunay, QhullError

    if float(a[:, 2].min()) > foot or float(b[:, 2].min()) > foot:
        return False
    try:
        inside_a = Delaunay(a[:, :2]).find_simplex(b[:, :2]) >= 0
        inside_b = Delaunay(b[:, :2]).find_simplex(a[:, :2]) >= 0
    except QhullError:  # a degenerate footprint (a sliver): no evidence either way
        return False
    return bool(inside_a.mean() <= overlap and inside_b.mean() <= overlap)


def _join(groups: list[np.ndarray], same) -> list[np.ndarray]:
    """The unions of the groups that ``same(i, j)`` (asked for ``i < j``) links, transitively."""
    n = len(groups)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            if root(i) != root(j) and same(i, j):
                parent[root(j)] = root(i)
    merged: dict[int, list[np.ndarray]] = {}
    for i, g in enumerate(groups):
        merged.setdefault(root(i), []).append(g)
    return [np.concatenate(v) for v in merged.values()]


def _merge_across_occluders(groups: list[np.ndarray], flat_pts: np.ndarray, depth: np.ndarray,
                            colours: list[np.ndarray], colour_min: float = 0.5, max_gap: float = 0.10,
                            max_extent: float = 0.30, step_min: float = 0.02) -> list[np.ndarray]:
    """Join the parts of one object that a nearer object cuts apart in the image (amodal
    completion): a plate behind a bottle is seen as a large part and a sliver on the bottle's
    other side. Two components are one object when their colours agree
    (``Σ √(h_i h_j) ≥ colour_min``), their footprints come within ``max_gap`` on the table, the
    image segment between their nearest pixels runs over a surface at least ``step_min`` nearer
    the camera than both ends (the occluder: 70 % of its pixels, none farther), the two ends stand at about the same height
    (within 3 cm: one surface continued behind it), and together they span at most ``max_extent``.
    """
    from scipy.spatial import cKDTree

    n = len(groups)
    if n < 2:
        return groups
    h, w = depth.shape
    subs = [g[:: max(1, len(g) // 400)] for g in groups]
    pix = [np.stack(np.divmod(s_, w), axis=1) for s_ in subs]  # (row, col)

    def same(i: int, j: int) -> bool:
        if float(np.sum(np.sqrt(colours[i] * colours[j]))) < colour_min:
            return False
        pi, pj = flat_pts[subs[i]], flat_pts[subs[j]]
        span = np.vstack([pi[:, :2], pj[:, :2]])
        if np.any(span.max(0) - span.min(0) > max_extent):
            return False
        gap, _ = cKDTree(pi[:, :2]).query(pj[:, :2], k=1)
        if float(gap.min()) > max_gap:
            return False
        d, k = cKDTree(pix[i]).query(pix[j], k=1)
        b = int(np.argmin(d))
        a = int(k[b])
        (r0, c0), (r1, c1) = pix[i][a], pix[j][b]
        steps = int(max(abs(r1 - r0), abs(c1 - c0)))
        if steps < 3 or abs(float(pi[a, 2] - pj[b, 2])) > 0.03:
            return False  # adjacent in the image (a depth edge between them), or not one surface
        rr = np.rint(np.linspace(r0, r1, steps + 1)[1:-1]).astype(int)
        cc = np.rint(np.linspace(c0, c1, steps + 1)[1:-1]).astype(int)
        between = depth[rr, cc]
        ends = min(float(depth[r0, c0]), float(depth[r1, c1]))
        # the occluder covers the gap (the pixels at its silhouette may still show the object)
        return bool(np.all(between < ends + step_min) and np.mean(between < ends - step_min) >= 0.7)

    return _join(groups, same)


def _groups(labels: np.ndarray, n: int) -> list[np.ndarray]:
    """Flat pixel indices of each label ``0 … n−1`` (one sort instead of ``n`` scans)."""
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")
    bounds = np.searchsorted(flat[order], np.arange(n + 1))
    return [order[bounds[k]: bounds[k + 1]] for k in range(n)]


def default_min_area(h: int, w: int) -> int:
    """Pixels below which a component is a fragment: 150 at 640 × 480, scaled with the image."""
    return max(12, int(150 * (h * w) / (640 * 480)))


def above_table(depth: np.ndarray, camera: Camera, workspace: Workspace = DEFAULT_WORKSPACE, seed: int = 0):
    """Steps 1–3 of the module: ``(valid, points (H, W, 3), plane, height (H, W), object mask)``."""
    valid = np.isfinite(depth) & (depth > camera.near) & (depth < camera.far * 0.999)
    pts = camera.backproject(np.where(valid, depth, camera.far).astype(np.float64))
    plane = fit_table_plane(pts[::3, ::3][valid[::3, ::3]], np.random.default_rng(seed))  # a ninth is plenty
    height = height_above(pts, plane)
    mask = object_mask(pts, height, workspace, valid=valid)
    # open the mask a little: lone noisy pixels at silhouettes are not objects
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((2, 2), np.uint8)).astype(bool)
    return valid, pts, plane, height, mask


def segment(rgb: np.ndarray, depth: np.ndarray, camera: Camera, workspace: Workspace = DEFAULT_WORKSPACE,
            seed: int = 0, min_area: int | None = None, tau0: float = 0.006, tau1: float = 0.008,
            merge_gap: float = 0.025, colour_min: float = 0.5, apart: bool = True, split_colours: bool = True,
            colour_edge: float = 28.0) -> tuple[list[Percept], np.ndarray, Plane]:
    """Percepts of one RGB-D frame: ``(percepts, height map (H, W), table plane)``.

    ``min_area`` (pixels, default scaled to 150 at 640 × 480) separates objects from fragments;
    ``colour_min`` is the colour agreement two parts need to be merged into one percept (0: any);
    ``apart`` keeps two parts of one colour apart when each stands on its own footprint;
    ``split_colours`` cuts a component at colour edges (``L*a*b*`` ΔE over ``colour_edge``) where
    two objects of other colours touch (:func:`_split_colours`).
    """
    h, w = depth.shape
    if min_area is None:
        min_area = default_min_area(h, w)
    valid, pts, plane, height, mask = above_table(depth, camera, workspace, seed)
    cut = _cuts(pts, depth, mask, tau0, tau1)
    n, labels = cv2.connectedComponents((mask & ~cut).astype(np.uint8), connectivity=4)
    labels = labels.astype(np.int32) - 1  # −1: not an object pixel
    groups = _groups(labels + 1, n)[1:]
    flat_pts = pts.reshape(-1, 3)
    big = [g for g in groups if len(g) >= min_area]
    if split_colours and big:
        lab = lab_image(rgb)
        big = _split_colours(big, lab, colour_cuts(lab, mask, colour_edge), min_area)
    flat_rgb = rgb.reshape(-1, 3)
    big = _merge_touching(big, flat_pts, merge_gap, colours=[hsv_histogram(flat_rgb[g]) for g in big],
                          colour_min=colour_min, apart=apart)
    big = _merge_across_occluders(big, flat_pts, np.where(valid, depth, camera.far), [hsv_histogram(flat_rgb[g]) for g in big],
                                  colour_min=colour_min)
    small = [g for g in groups if 0 < len(g) < min_area]
    keep = np.full(labels.size, -1, dtype=np.int32)
    for k, g in enumerate(big):
        keep[g] = k
    # a fragment (a rim, a sliver cut off by noise) joins the object within 2 cm of it in 3-D
    small = [g for g in small if len(g) >= 4]
    if big and small:
        from scipy.spatial import cKDTree

        sub = [g[:: max(1, len(g) // 300)] for g in big]
        tree = cKDTree(flat_pts[np.concatenate(sub)])
        owner = np.concatenate([np.full(len(g), k) for k, g in enumerate(sub)])
        dist, nearest = tree.query(np.stack([flat_pts[g].mean(0) for g in small]), distance_upper_bound=0.02)
        for g, d, j in zip(small, dist, nearest):
            if np.isfinite(d):
                keep[g] = owner[j]
    labels = keep.reshape(labels.shape)
    return percepts_of(labels, len(big), pts, height, rgb), np.where(valid, height, 0.0).astype(np.float32), plane


def percepts_of(labels: np.ndarray, n: int, pts: np.ndarray, height: np.ndarray, rgb: np.ndarray) -> list[Percept]:
    """One :class:`Percept` per label ``0 … n−1`` of ``labels`` (−1: no object)."""
    percepts: list[Percept] = []
    points_up = pts.copy()
    points_up[..., 2] = height
    for k in range(n):
        m = labels == k
        rows, cols = np.nonzero(m)
        percepts.append(
            Percept(
                index=k,
                mask=m,
                points=points_up[m],
                pixels=np.stack([rows, cols], axis=1),
                bbox=(int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1),
                rgb=rgb[m],
            )
        )
    return percepts
