"""Grasps from what perception knows: an object's footprint from the RGB-D image, and a top-down
grasp across its short side.

**Footprint.** A percept's table-frame points (:func:`reground_ppl.perception.segment.segment`)
give the minimum-area rectangle of their ``(x, y)`` (centre ``c``, long side ``l``, short side
``s``, the long side's direction ``θ``) and the top ``h = q_{98%}(z)``. The camera sees an object's
front and top; the top alone spans the footprint of the objects on this table.

**Grasp.** The fingers close along the short side, so the grasp frame's yaw is ``ψ = θ`` (the frame's
y axis, the fingers' closing direction, lies along ``θ − π/2 + π/2``… see :func:`~.arm.top_down`:
closing direction ``ψ − π/2`` equals the short side's direction ``θ + π/2`` up to a half turn).
Depth from the percept's height: ``z_g = clip(max(min(h − 3 cm, h / 2), h − 3.5 cm), 1.5 cm, ·)`` —
the equator of a ball, the upper half of a can, never so deep that the palm (4.7 cm above the
grasp frame) meets the top. An object wider than the opening minus a clearance on each side gets
a **rim** grasp if it is an open vessel (one finger inside the wall, one outside, at the rim side
nearest the arm) or a **neck** grasp if it is a bottle; otherwise it is reported ``too wide``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Footprint", "Grasp", "footprint_of", "plan_grasp", "mug_rim_grasps", "rim_circle", "is_round", "is_lying",
           "VESSELS", "NECKED", "ROUND_SHAPES", "LYING_SHAPES"]

VESSELS = ("pot", "bowl", "mug")  # open containers: a rim grasp when the body is too wide
NECKED = ("bottle",)  # a neck to hold when the body is too wide
MIN_LEAN = 0.15  # a wall leaning less than this (rad) is held as a vertical one
# the share of a sloping wall's lean the fingers take, measured on the 17 bowls of trials 4 + 18k
# (``reground bench action``, bowls put down on their bottom, see ``ArmConfig.hanging_release_height``):
# at 0 the bowl hangs tilted by its slope (0.45–0.79 rad) and swings, 7/17 placed > 3 cm off (two
# on their side); at 0.5 two of 17 rims are missed (the leaning finger shoves the bowl 6–10 cm);
# at 0.3 all 17 grasped, 15 placed ≤ 2.5 cm off, two 6–7 cm
LEAN_SHARE = 0.3
# how far the fingers open round a bottle's neck: its cap is 3–3.6 cm wide and a tall bottle's
# footprint centre up to 1 cm off (seen from the side); at 5 cm a finger came down on the cap
# (independent tables 29, 88, 97: missed, the bottle pushed over) — at 7 cm 1.7 cm a side are left
NECK_OPENING = 0.07
ELONGATED_BOX = 1.15  # a round footprint's rectangle this many times as long as wide is no disc
PALM_DEPTH = 0.035  # the deepest grasp below an object's top (m): the palm 4.7 cm above the grasp frame


@dataclass(frozen=True)
class Footprint:
    """An object's footprint on the table, from its percept (table frame, metres)."""

    x: float
    y: float
    theta: float  # direction of the long side (rad)
    long: float
    short: float
    height: float
    front: float | None = None  # x of the surface nearest the camera on the centre line (a vessel's wall)
    front_width: float = 0.0  # how wide (y) the object is just behind that front: narrow → a handle
    side: tuple[float, float] | None = None  # (x, y) of the object's right-most (lowest y) wall
    across: float = 0.0  # a round footprint's fully visible width across the line of sight (y)

    round_: bool = False  # from a round shape word: ``long`` is the diameter
    wall_lean: float = 0.0  # how far a vessel's wall leans out from the vertical (rad): a bowl's
    # a round footprint's rim circle (:func:`rim_circle`): centre and outer radius (m), and the
    # direction (rad) from that centre of what sticks out of it (a mug's handle), None if nothing
    rim: tuple[float, float, float] | None = None
    handle: float | None = None
    # a round footprint's minimum-area rectangle (centre x, y, long side's direction, long, short):
    # an elongated body with a round shape word (the toy duck, 10 × 7 cm) is held across its width
    box: tuple[float, float, float, float, float] | None = None

    @property
    def radius(self) -> float:
        """Half the rectangle's diagonal: generous for a round footprint (by √2), which covers what
        the camera may not see of it (a mug's handle behind it) and the percept's centre error."""
        return 0.5 * math.hypot(self.long, self.short)

    @property
    def extent(self) -> float:
        """The disc the object takes on the table when things are set down beside it: half the
        short side and a quarter of the difference to the long one (between the inscribed and the
        circumscribed circle of an elongated footprint), + 5 mm; a round one's radius + 5 mm. The
        generous :attr:`radius` moved a wide bowl's spot ~4 cm off the commanded one (its √2 is
        for collision checks, where a miss knocks a neighbour over)."""
        return 0.5 * self.short + 0.25 * (self.long - self.short) + 0.005

    def to_json(self) -> dict:
        """The footprint as a JSON object (metres and radians, rounded to 0.1 mm); unset fields are left out."""
        doc = {k: round(float(getattr(self, k)), 4) for k in ("x", "y", "theta", "long", "short", "height", "front",
                                                               "front_width", "across", "wall_lean", "handle")
               if getattr(self, k) is not None}
        if self.rim is not None:
            doc["rim"] = [round(float(v), 4) for v in self.rim]
        if self.box is not None:
            doc["box"] = [round(float(v), 4) for v in self.box]
        return doc


ROUND_SHAPES = ("cylindrical", "spherical", "round")
LYING_SHAPES = ("long",)  # a long body lies on its side: a tube or a body of revolution (lemon, banana)
RIM_BAND = 0.008  # the rim's points: this far (m) below the top
RIM_TOL = 0.003  # a point within this (m) of a candidate circle supports it
HANDLE_GAP = 0.010  # a point this far (m) outside the rim circle sticks out of the body (a handle)


def _circles(xy: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The circles through the point triples ``xy[tri]`` (centres x, y and radii; inf if collinear)."""
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    ok = np.abs(d) > 1e-12
    d = np.where(ok, d, 1.0)
    sa, sb, sc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
    ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
    uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    return ux, uy, np.where(ok, np.hypot(a[:, 0] - ux, a[:, 1] - uy), np.inf)


def rim_circle(points: np.ndarray, trials: int = 256) -> tuple[tuple[float, float, float], float | None] | None:
    """The rim circle of an upright round body's percept ``(N, 3)`` and the direction of what sticks
    out of it, or None.

    The camera, looking down at ~45°, sees a vessel's rim ring nearly whole, where its near wall is
    hidden below an obstacle's top (table 118's mug behind a bottle) or its handle widens the
    rectangle (tables 172, 246, 251, 269: the handle shifted the footprint's centre 2 cm and was
    taken for the right-most wall). The rim's points (the top ``RIM_BAND``) are fitted by a seeded
    RANSAC circle (the handle's top, as high, is an outlier) refined by least squares. The fit runs
    through the rim's top and the inner face seen past it: its radius + 4 mm is the outer wall's
    (measured 3–6 mm inside on the 6 mugs and pots of the failing tables; centre within 5 mm). The
    handle: the mean direction of the points more than ``HANDLE_GAP`` outside the circle (≥ 5).
    Returns ``((cx, cy, outer radius), handle direction or None)``."""
    pts = np.asarray(points, dtype=np.float64)
    top = float(np.percentile(pts[:, 2], 98))
    ring = pts[pts[:, 2] > top - RIM_BAND][:, :2]
    if len(ring) < 12:
        return None
    if len(ring) > 600:
        ring = ring[:: len(ring) // 600 + 1]
    rng = np.random.default_rng(0)
    tri = np.array([rng.choice(len(ring), 3, replace=False) for _ in range(trials)])
    ux, uy, r = _circles(ring, tri)
    near = np.abs(np.hypot(ring[None, :, 0] - ux[:, None], ring[None, :, 1] - uy[:, None]) - r[:, None]) < RIM_TOL
    score = np.where((r > 0.015) & (r < 0.1), near.sum(1), -1)
    k = int(np.argmax(score))
    if score[k] < 12:
        return None
    inl = ring[near[k]]
    A = np.c_[2 * inl, np.ones(len(inl))]
    sol = np.linalg.lstsq(A, (inl**2).sum(1), rcond=None)[0]
    cx, cy = float(sol[0]), float(sol[1])
    rr = math.sqrt(max(float(sol[2]) + cx * cx + cy * cy, 0.0))
    if not 0.015 < rr < 0.1:
        return None
    rel = pts[:, :2] - (cx, cy)
    out = rel[(np.hypot(rel[:, 0], rel[:, 1]) > rr + HANDLE_GAP) & (pts[:, 2] > 0.2 * top)]
    handle = float(math.atan2(out[:, 1].mean(), out[:, 0].mean())) if len(out) >= 5 else None
    return (cx, cy, rr + 0.004), handle


def footprint_of(points: np.ndarray, round_: bool = False, lying: bool = False,
                 eye: tuple[float, float] = (-0.30, 0.0)) -> Footprint:
    """Footprint of a percept's points ``(N, 3)`` (column 2: height above the table).

    The camera sees a round object's front half only, so its rectangle is cut short along the line
    of sight; a ``round_`` footprint (the anchor's shape word is cylindrical, spherical or round)
    takes its diameter from the fully visible width across, ``d = max(w_y, l)``, and its centre
    ``x_c = max(x_rect, lo_x + d/2)`` (as :func:`reground_ppl.perception.attributes.geometry`).
    It also keeps ``w_y`` as ``across``: for an elongated round object (a lying egg) ``d`` is its
    long axis, while ``w_y`` — seen whole — bounds the width the fingers meet closing along y.

    A ``lying`` body (shape word long: a tube on its side) is about as wide as it is high; where
    its short side is seen shorter than its height ``h``, the far part of it is hidden from the
    camera (at ``eye``, table frame): its centre moves ``(h − s)/2`` along the short side, away
    from the camera (a lemon's percept centre was 1.3–1.9 cm short, and the far finger of a grasp
    across it landed on it, rolled it off centre, and it was set down 3–5 cm off)."""
    pts = np.asarray(points, dtype=np.float64)
    top = float(np.percentile(pts[:, 2], 98))
    xy = pts[:, :2].astype(np.float32)
    if len(xy) > 3000:
        xy = xy[:: len(xy) // 3000]
    (cx, cy), (a, b), ang = cv2.minAreaRect(np.ascontiguousarray(xy).reshape(-1, 1, 2))
    theta = math.radians(ang) if a >= b else math.radians(ang) + math.pi / 2
    long, short = float(max(a, b)), float(min(a, b))
    lo = np.percentile(pts[:, :2], 1, axis=0)
    hi = np.percentile(pts[:, :2], 99, axis=0)
    ym = 0.5 * float(lo[1] + hi[1])
    line = pts[np.abs(pts[:, 1] - ym) < 0.006]
    front = float(np.percentile(line[:, 0], 2)) if len(line) >= 5 else None
    fw = 0.0
    if front is not None:
        near = pts[pts[:, 0] < front + 0.012]
        fw = float(np.percentile(near[:, 1], 98) - np.percentile(near[:, 1], 2)) if len(near) >= 5 else 0.0
    lean = 0.0
    if front is not None and len(line) >= 20:
        # how far a vessel's wall leans out: the camera sees no outer wall that leans away from
        # it, but the inner face of the far wall — the farthest point of each 5 mm slice of the
        # centre line, from 15 % to 90 % of the height (a bowl's leans out, a pot's stands)
        prof = []
        for z in np.arange(0.15 * top, 0.9 * top, 0.005):
            sl = line[(line[:, 2] >= z) & (line[:, 2] < z + 0.005), 0]
            if len(sl):
                prof.append((z, float(sl.max())))
        if len(prof) >= 4:
            zz, xx = np.array(prof).T
            lean = float(math.atan(max(0.0, np.polyfit(zz, xx, 1)[0])))
    edge = pts[pts[:, 1] < lo[1] + 0.004]
    side = (float(np.median(edge[:, 0])), float(lo[1])) if len(edge) >= 5 else None
    extra = dict(front=front, front_width=fw, side=side, wall_lean=lean)
    if round_:
        rim = rim_circle(pts)
        if rim is not None:
            extra.update(rim=rim[0], handle=rim[1])
        d = max(float(hi[1] - lo[1]), long)
        return Footprint(max(float(cx), float(lo[0]) + 0.5 * d), ym, 0.0, d, d, max(top, 0.005), **extra,
                         across=float(hi[1] - lo[1]), round_=True, box=(float(cx), float(cy), theta, long, short))
    if lying and top > short:
        ux, uy = -math.sin(theta), math.cos(theta)  # the short side's direction
        if ux * (cx - eye[0]) + uy * (cy - eye[1]) < 0:
            ux, uy = -ux, -uy
        cx, cy = cx + 0.5 * (top - short) * ux, cy + 0.5 * (top - short) * uy
    return Footprint(float(cx), float(cy), float(theta), long, short, max(top, 0.005), **extra)


def _shape_word(anchor) -> str | None:
    shape = anchor.attribute("shape") if hasattr(anchor, "attribute") else {}
    return max(shape.items(), key=lambda kv: kv[1])[0] if shape else None


def is_round(anchor) -> bool:
    """Whether an anchor's most likely shape word is a round one."""
    return _shape_word(anchor) in ROUND_SHAPES


def is_lying(anchor) -> bool:
    """Whether an anchor's most likely shape word is that of a body lying on its side (long)."""
    return _shape_word(anchor) in LYING_SHAPES


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp: the grasp frame's position and yaw, the width expected between the fingers,
    how far to open, and the kind (``body``, ``across``, ``rim``, ``neck``)."""

    position: tuple[float, float, float]
    yaw: float
    width: float
    opening: float
    kind: str
    lean: float = 0.0  # a rim grasp on a sloping wall: the fingers lean this far (rad) …
    inward: tuple[float, float] = (1.0, 0.0)  # … towards the vessel's axis, this way on the table

    def roll(self, yaw: float | None = None) -> float:
        """The hand's roll (:func:`~.arm.top_down`) that leans the fingers ``lean`` towards
        ``inward`` at ``yaw``: the closing direction ``c = yaw − π/2`` rises on the inner side."""
        if not self.lean:
            return 0.0
        c = (self.yaw if yaw is None else yaw) - math.pi / 2
        side = math.cos(c) * self.inward[0] + math.sin(c) * self.inward[1]
        return -self.lean if side >= 0 else self.lean

    def to_json(self) -> dict:
        """The grasp as a JSON object: position, yaw, width, opening, kind, and the lean when there is one."""
        doc = {"position": [round(v, 4) for v in self.position], "yaw": round(self.yaw, 4),
               "width": round(self.width, 4), "opening": round(self.opening, 4), "kind": self.kind}
        if self.lean:
            doc["lean"] = round(self.lean, 4)
        return doc


HANDLE_CLEAR = math.radians(80)  # a mug's rim grasp this far round the rim from its handle


def mug_rim_grasps(fp: Footprint, prefer_yaw: float = 0.0) -> list[Grasp]:
    """A mug's rim grasps on its rim circle, best first: at the rim side facing the camera (−x,
    whose outer wall it sees), then round the rim either way in 30° steps, none within
    ``HANDLE_CLEAR`` of the handle. The fingers close radially across the wall, one inside, one
    outside, 2.5 mm inside the outer wall (mid-wall) and 1.5 cm below the top. (The grasp from the
    rectangle — its front on the centre line, its right-most point — put a finger on the handle
    or the wall's top on tables 172, 246, 251 and 269.) The robot takes the first whose hand
    clears the neighbours (on table 172 the hand, 20 cm long across the wall, met a can 9 cm
    in front of the mug)."""
    cx, cy, r = fp.rim  # type: ignore[misc]
    z = max(0.015, fp.height - 0.015)
    turns = sorted({math.pi + math.radians(a) for a in range(-180, 181, 30)} |
                   ({fp.handle + HANDLE_CLEAR, fp.handle - HANDLE_CLEAR} if fp.handle is not None else set()),
                   key=lambda a: (abs(_wrap_angle(a - math.pi)), a))
    out = []
    for phi in turns:
        if fp.handle is not None and abs(_wrap_angle(phi - fp.handle)) < HANDLE_CLEAR - 1e-6:
            continue
        if any(abs(_wrap_angle(phi - g)) < 1e-6 for g in out):
            continue
        out.append(phi)
    grasps = []
    for phi in out:
        u = (math.cos(phi), math.sin(phi))
        pos = (cx + (r - 0.0025) * u[0], cy + (r - 0.0025) * u[1], z)
        # closing direction yaw − π/2 along u
        grasps.append(Grasp(pos, _wrap_yaw(phi + math.pi / 2, prefer_yaw), 0.006, 0.035, "rim", 0.0, (-u[0], -u[1])))
    return grasps


def _wrap_angle(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def _wrap_yaw(yaw: float, prefer: float = 0.0) -> float:
    """A parallel gripper is symmetric under a half turn: the yaw nearest ``prefer`` mod π."""
    return float(prefer + (yaw - prefer + math.pi / 2) % math.pi - math.pi / 2)


def plan_grasp(fp: Footprint, label: str, opening: float = 0.08, clearance: float = 0.008,
               towards: tuple[float, float] = (0.0, 0.0), prefer_yaw: float = 0.0,
               lean_share: float = LEAN_SHARE, tight: float | None = None, missed: str | None = None) -> Grasp | str:
    """The grasp for a footprint and the anchor's label, or the reason there is none (``too wide``).

    ``towards`` is the arm's base (a rim grasp takes the rim side nearest it). ``tight``: a smaller
    clearance a side for a body grasp where every other grasp is refused (not for vessels and
    bottles, whose rim and neck grasps are measured). ``missed``: the kind of a grasp that closed
    on nothing before — after a ``rim`` one a vessel whose body fits with ``tight`` a side is
    held by its body (a retry then tries another grasp, not the same one again)."""
    # the palm (the fingers' root) sits 4.7 cm above the grasp point: deeper than 3.5 cm below the
    # top it would land on a tall object's top (a bottle's cap) and knock it over
    z_body = float(np.clip(max(min(fp.height - 0.03, 0.5 * fp.height), fp.height - PALM_DEPTH), 0.015, 0.25))
    # closing direction along the short side: yaw − π/2 = θ + π/2 (mod π) → yaw = θ (mod π)
    # a mug's rectangle spans its handle, or falls short where its near wall is hidden: its body
    # is the rim circle's (too wide if either is)
    body_width = max(fp.short, 2 * fp.rim[2]) if label == "mug" and fp.rim is not None else fp.short
    if body_width + 2 * clearance <= opening:
        return Grasp((fp.x, fp.y, z_body), _wrap_yaw(fp.theta, prefer_yaw), fp.short,
                     min(opening, fp.short + 0.03), "body")
    if missed == "rim" and tight is not None and label in VESSELS and body_width + 2 * tight <= opening:
        return Grasp((fp.x, fp.y, z_body), _wrap_yaw(fp.theta, prefer_yaw), fp.short, opening, "body")
    if label in NECKED:
        z = max(0.015, 0.86 * fp.height)
        return Grasp((fp.x, fp.y, z), _wrap_yaw(fp.theta, prefer_yaw), 0.03, NECK_OPENING, "neck")
    if label == "mug" and fp.rim is not None:
        return mug_rim_grasps(fp, prefer_yaw)[0]
    if label in VESSELS and fp.front is not None:
        z = max(0.015, fp.height - 0.015)
        if label != "mug" or fp.front_width >= 0.5 * fp.short or fp.side is None:
            # the rim where the camera sees the wall best: its front, on the centre line; the
            # fingers close along x, across the wall (closing direction yaw − π/2 = 0)
            # on a sloping wall (a bowl's) the pads lie along it — else the vessel swings in the
            # fingers until they do and hangs tilted by the slope — and grip it deeper inside
            # (a bowl's only: a mug's or pot's wall stands; their measured "lean" — 0.6–0.9 rad on
            # tall mugs — is the far wall's profile seen past the rim, not a slope)
            lean = lean_share * fp.wall_lean if fp.wall_lean >= MIN_LEAN and label == "bowl" else 0.0
            x = fp.front + 0.0025 + (fp.height - z) * math.tan(lean)
            return Grasp((x, fp.y, z), _wrap_yaw(math.pi / 2, prefer_yaw), 0.006, 0.035, "rim", lean, (1.0, 0.0))
        # a mug's narrow front is its handle turned to the camera: take the rim at the right side,
        # the fingers closing along y
        sx, sy = fp.side
        return Grasp((sx, sy + 0.0025, z), _wrap_yaw(0.0, prefer_yaw), 0.006, 0.035, "rim")
    if label not in VESSELS + NECKED and 0.0 < fp.across and fp.across + 2 * clearance <= opening:
        # a round footprint too wide in diameter (its long axis) but narrow across the line of
        # sight, which the camera sees whole: close along y (closing direction yaw − π/2 = −π/2)
        return Grasp((fp.x, fp.y, z_body), _wrap_yaw(0.0, prefer_yaw), fp.across,
                     min(opening, fp.across + 0.03), "across")
    if label not in VESSELS + NECKED and tight is not None:
        # the last resort before "too wide": less room a side (at 8 mm a 6.6 cm can was
        # refused by the 8 cm hand; measured in docs/benchmarks/loop.md) — the body, else across
        if body_width + 2 * tight <= opening:
            return Grasp((fp.x, fp.y, z_body), _wrap_yaw(fp.theta, prefer_yaw), fp.short, opening, "body")
        if 0.0 < fp.across and fp.across + 2 * tight <= opening:
            return Grasp((fp.x, fp.y, z_body), _wrap_yaw(0.0, prefer_yaw), fp.across, opening, "across")
        if fp.box is not None and fp.box[3] > ELONGATED_BOX * fp.box[4] and fp.box[4] + 2 * tight <= opening:
            # a "round" footprint that is no disc (a duck: its diameter is its length): across the
            # rectangle's short side, at the rectangle's centre
            bx, by, btheta, _, bshort = fp.box
            return Grasp((bx, by, z_body), _wrap_yaw(btheta, prefer_yaw), bshort, opening, "body")
    return "too wide"
