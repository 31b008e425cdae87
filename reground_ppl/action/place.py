r"""Where to put the held object down: the nearest free spot to the commanded position that still
satisfies the instruction's relation, with room for the hand that sets it down.

Candidates lie on rings of 1 cm steps around the commanded point ``p`` (nearest first). A spot
``s`` is **free** when the held object's footprint disc (radius ``r``) keeps a gap ``g`` from every
other anchor's footprint — a disc, ``‖s − o_j‖ ≥ r + r_j + g``, or an elongated object's oriented
rectangle (its percept's minimum-area rectangle), ``dist(s, R_j) ≥ r + g`` (:func:`distance_to`) —
and stays inside the placement area.

**Relations, in metres.** A directional relation (unit direction ``u`` of the vocabulary) to a
reference at ``o_ref`` holds for a point at offset ``d = s − o_ref`` when it lies in the relation's
90° wedge and band (:func:`in_direction`):

.. math:: a = d \cdot u,\qquad c = |d \times u|,\qquad
          A_0 \le a \le A_1,\qquad c \le a

with :data:`DIRECTION_BAND` ``(A_0, A_1) = (3, 25)`` cm — the grid semantics' "direction" kind
(:func:`reground_ppl.grounding.semantics.holds`: at least one 5 cm cell along ``u``, the
perpendicular offset no larger than the one along it) in metres, and the rule the closed-loop
benchmark judges a place by (:func:`reground_ppl.loop.tasks.relation_holds_m` calls it, so the
planner and the judge share one definition). A spot is chosen only where the relation holds with
:data:`RELATION_MARGIN` to spare, ``A_0 + m ≤ a ≤ A_1 − m`` and ``(a − c)/√2 ≥ m`` (every point
within ``m`` of the spot is inside the wedge): the reference is perceived ~1.5 cm off the truth at
worst and the object may roll a little after its release. A proximity relation ("next to",
"near") holds within ``max(1.5 ‖p − o_ref‖, r_ref + 10 cm)`` of the reference.

**The hand.** Setting the object down brings the Panda hand to the table around the grasp point
(TCP): its body spans ``±`` :data:`HAND_HALF_LONG` along the fingers' opening axis and
``±`` :data:`HAND_HALF_WIDE` across it, its underside :data:`HAND_BELOW` above the TCP; the open
fingers reach ``opening/2 +`` :data:`FINGER_BEYOND` along the axis, :data:`FINGER_BELOW` under the
TCP (measured on the URDF's collision shapes). A neighbour whose top rises above a part's underside
must keep ``gap`` from that part's rectangle (:func:`hand_clear`). The hand's **body** is a hard
constraint: a tall object 7–11 cm from the spot along the opening axis is otherwise knocked over
by the descending hand (the benchmark's ``disturbed`` failures, tables 27, 124, 135, 138, 215, 233,
252 of seed 0). The open **fingers** only push what they meet a few millimetres (measured: a book
shoved 3 cm, a can nudged 7 mm, nothing knocked over), so they are a preference: with a
:class:`Hand`, :func:`free_spots` yields first the spots within :data:`FINGER_PREFERENCE` of the
commanded point that clear the body and the fingers, then every spot that clears the body, nearest
first (table 12: squeezed between a box the body would meet 13 cm on and the reference its fingers
would brush, the spot stays where it was sent instead of moving 19 cm onto the box's corner).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frame import DEFAULT_WORKSPACE, Workspace
from ..vocabulary import vocabulary

__all__ = ["Disc", "rect_of", "distance_to", "rect_distance", "Hand", "free_spot", "free_spots", "satisfies",
           "in_direction", "hand_clear", "clearly_so", "spot_rank", "CLEAR_ANGLE", "CLEAR_ROOM", "COMMANDED_MIN", "HANGING_SLACK", "CLEAR_GAP", "CLEAR_MIN", "CLEAR_NEXT",
           "DIRECTION_BAND", "RELATION_MARGIN", "HAND_HALF_LONG", "HAND_HALF_WIDE", "HAND_BELOW",
           "FINGER_BEYOND", "FINGER_HALF_WIDE", "FINGER_BELOW", "FINGER_PREFERENCE"]

DIRECTION_BAND = (0.03, 0.25)  # m along a direction relation's axis (the grid's ≥ 1 cell, in metres)
RELATION_MARGIN = 0.015  # m a chosen spot keeps inside the relation's region
# the Panda hand in its grasp frame (AABBs of pybullet's panda.urdf collision shapes, top-down):
HAND_HALF_LONG = 0.108  # hand body, along the fingers' opening axis (measured −0.104 … +0.108)
HAND_HALF_WIDE = 0.037  # … across it (±0.036)
HAND_BELOW = 0.035  # its underside above the TCP
FINGER_BEYOND = 0.031  # a finger's outer face beyond half the opening (0.070 at a 0.08 m opening)
FINGER_HALF_WIDE = 0.015
FINGER_BELOW = 0.012  # the finger tips under the TCP
FINGER_PREFERENCE = 0.05  # m from the commanded point within which clear fingers are preferred
# a spot a person reads as in the relation without doubt (:func:`clearly_so`): within this angle
# of a direction's axis, its footprint at most CLEAR_GAP from the reference's (next to / near:
# CLEAR_NEXT)
CLEAR_ANGLE = math.radians(30.0)
CLEAR_GAP = 0.10
CLEAR_MIN = 0.01
CLEAR_NEXT = 0.05
CLEAR_ROOM = 0.03  # m between the discs of the spots clearly so that are tried first (:func:`spot_rank`)
COMMANDED_MIN = 0.0  # m: the commanded point goes first where its disc keeps off the reference's
# m: a rim-held mug pivots in the fingers and lands up to 2 cm off its spot (independent table
# 515100048: 2.1 cm towards the reference, its disc then over the egg's)
HANGING_SLACK = 0.02


@dataclass(frozen=True)
class Disc:
    """A footprint: centre, radius and (for the hand's clearance) height; unknown height = tall.

    With ``half_long > 0`` it is an **oriented rectangle** instead (the percept's minimum-area
    rectangle: ``±half_long`` along ``θ``, ``±half_short`` across it) and ``r`` only bounds it: a
    disc of an elongated footprint leaves its ends out (table 19: a ball set down on a book's
    corner 4 cm outside its disc rolled off the relation's wedge)."""
    x: float
    y: float
    r: float
    h: float = math.inf
    theta: float = 0.0
    half_long: float = 0.0
    half_short: float = 0.0

    @property
    def is_rect(self) -> bool:
        """Whether the footprint is an oriented rectangle (an elongated object) rather than a disc."""
        return self.half_long > 0.0


def rect_of(x: float, y: float, theta: float, long: float, short: float, h: float = math.inf,
            pad: float = 0.005) -> Disc:
    """The footprint ``long × short`` at ``θ`` around ``(x, y)``, each side ``pad`` wider (as the
    disc's extent, for the percept's edge points); ``r`` its half diagonal."""
    hl, hs = 0.5 * long + pad, 0.5 * short + pad
    return Disc(x, y, math.hypot(hl, hs), h, theta, hl, hs)


def distance_to(o, x: float, y: float) -> float:
    """Distance from the point ``(x, y)`` to footprint ``o``'s boundary (0 inside a rectangle, negative
    inside a disc): a disc ``r`` less than the distance to its centre."""
    if getattr(o, "half_long", 0.0) > 0.0:
        dx, dy = x - o.x, y - o.y
        c, s = math.cos(o.theta), math.sin(o.theta)
        along, across = dx * c + dy * s, -dx * s + dy * c
        return math.hypot(max(abs(along) - o.half_long, 0.0), max(abs(across) - o.half_short, 0.0))
    r = float(o.r if hasattr(o, "r") else o.radius)
    return math.hypot(x - o.x, y - o.y) - r


def _corners(cx: float, cy: float, theta: float, hl: float, hs: float) -> list[tuple[float, float]]:
    c, s = math.cos(theta), math.sin(theta)
    return [(cx + a * hl * c - b * hs * s, cy + a * hl * s + b * hs * c) for a in (-1, 1) for b in (-1, 1)]


def rect_distance(a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]) -> float:
    """Distance between two oriented rectangles ``(cx, cy, θ, half_long, half_short)``, 0 where they
    overlap: convex, so apart they are nearest at a corner of one (separating axes: the four
    sides' normals)."""
    ca, cb = _corners(*a), _corners(*b)
    for theta in (a[2], a[2] + math.pi / 2, b[2], b[2] + math.pi / 2):
        ux, uy = math.cos(theta), math.sin(theta)
        pa = [x * ux + y * uy for x, y in ca]
        pb = [x * ux + y * uy for x, y in cb]
        if max(pa) < min(pb) or max(pb) < min(pa):
            break
    else:
        return 0.0
    ra, rb = Disc(a[0], a[1], 0.0, math.inf, a[2], a[3], a[4]), Disc(b[0], b[1], 0.0, math.inf, b[2], b[3], b[4])
    return min(min(distance_to(rb, x, y) for x, y in ca), min(distance_to(ra, x, y) for x, y in cb))


@dataclass(frozen=True)
class Hand:
    """The hand as it sets the object down: its yaw (the fingers open along ``(−sin ψ, cos ψ)``),
    the TCP's height at the release, the fingers' opening then, and the TCP's offset from the
    object's centre (a rim grasp holds a vessel at its wall). The hand may also turn a half turn
    (the object turns with it, the offset flips): a spot clears the hand when either way does."""
    yaw: float
    tcp_z: float
    opening: float = 0.08
    offset: tuple[float, float] = (0.0, 0.0)


def in_direction(u, offset, margin: float = 0.0, band: tuple[float, float] = DIRECTION_BAND) -> bool:
    """Whether ``offset`` (target − reference, metres, xy) lies in the wedge and band of the unit
    direction ``u`` with ``margin`` to spare (see the module docstring)."""
    ux, uy = float(u[0]), float(u[1])
    n = math.hypot(ux, uy)
    ux, uy = ux / n, uy / n
    a = offset[0] * ux + offset[1] * uy
    c = abs(offset[0] * uy - offset[1] * ux)
    return band[0] + margin <= a <= band[1] - margin and (a - c) / math.sqrt(2.0) >= margin


def satisfies(spot, relation: str | None, reference: Disc | None, commanded,
              margin: float = RELATION_MARGIN) -> bool:
    """Whether ``spot`` stands in ``relation`` to ``reference`` (see the module's rule)."""
    if relation is None or reference is None:
        return True
    prep = vocabulary().preposition(relation)
    d = (spot[0] - reference.x, spot[1] - reference.y)
    if prep.kind == "direction" and any(prep.direction[:2]):
        return in_direction(prep.direction[:2], d, margin)
    if prep.kind in ("proximity", "adjacent"):
        c = np.array([commanded[0] - reference.x, commanded[1] - reference.y])
        return math.hypot(*d) <= max(1.5 * float(np.linalg.norm(c)), reference.r + 0.10)
    return True  # support / containment: the commanded point is on or in the reference itself


def clearly_so(spot, relation: str | None, reference: Disc | None, radius: float) -> bool:
    """Whether a spot for an object of footprint radius ``radius`` stands in ``relation`` to
    ``reference`` as a person reads it without doubt — the spots a place tries first (the others
    that :func:`satisfies` admits follow): for a direction, within :data:`CLEAR_ANGLE` of its axis
    (``c ≤ a·tan``) and the gap ``‖d‖ − r − r_ref`` between the footprints' bounding discs from
    :data:`CLEAR_MIN` to :data:`CLEAR_GAP` (beside it, not over a long box's corner, nor across
    the table); for "next to" / "near" from :data:`CLEAR_MIN` to :data:`CLEAR_NEXT`."""
    if relation is None or reference is None:
        return True
    prep = vocabulary().preposition(relation)
    d = (spot[0] - reference.x, spot[1] - reference.y)
    gap = math.hypot(*d) - radius - reference.r
    if prep.kind == "direction" and any(prep.direction[:2]):
        ux, uy = float(prep.direction[0]), float(prep.direction[1])
        n = math.hypot(ux, uy)
        a = (d[0] * ux + d[1] * uy) / n
        c = abs(d[0] * uy - d[1] * ux) / n
        return a > 0 and c <= a * math.tan(CLEAR_ANGLE) and CLEAR_MIN <= gap <= CLEAR_GAP
    if prep.kind in ("proximity", "adjacent"):
        return CLEAR_MIN <= gap <= CLEAR_NEXT
    return True


def spot_rank(spot, commanded, relation: str | None, reference: Disc | None, radius: float,
              slack: float = 0.0) -> int:
    """The order a place tries the free spots in (lower first; the spots of one rank nearest the
    commanded point first): 0 the commanded point itself, where it is free and its footprint's
    bounding disc keeps :data:`COMMANDED_MIN` + ``slack`` off the reference's (``slack``: how far
    off its spot the held object may land — :data:`HANGING_SLACK` for one held hanging by its
    rim or neck); 1 a spot clearly so
    (:func:`clearly_so`) with :data:`CLEAR_ROOM` between the discs — room for an object that rolls
    or is set down ~2 cm off after the release (a lemon rolled 2.7 cm back towards a book, a
    rim-held mug landed 2 cm off its spot); 2 the other spots clearly so; 3 the rest the place admits."""
    if relation is None or reference is None:
        return 0
    gap = math.hypot(spot[0] - reference.x, spot[1] - reference.y) - radius - reference.r
    if math.hypot(spot[0] - commanded[0], spot[1] - commanded[1]) < 1e-9 and gap >= COMMANDED_MIN + slack:
        return 0
    if not clearly_so(spot, relation, reference, radius):
        return 3
    return 1 if gap >= CLEAR_ROOM else 2


def _box_distance(dx: float, dy: float, yaw: float, half_long: float, half_wide: float) -> float:
    """Distance from a point at (dx, dy) from the TCP to the rectangle ±half_long along the opening
    axis (−sin ψ, cos ψ), ±half_wide across it (cos ψ, sin ψ)."""
    along = -dx * math.sin(yaw) + dy * math.cos(yaw)
    across = dx * math.cos(yaw) + dy * math.sin(yaw)
    return math.hypot(max(abs(along) - half_long, 0.0), max(abs(across) - half_wide, 0.0))


def hand_clear(tcp_xy, yaw: float, tcp_z: float, opening: float, obstacles, gap: float = 0.01,
               fingers: bool = False) -> bool:
    """Whether the hand at the release (TCP at ``tcp_xy``, height ``tcp_z``, fingers ``opening``
    apart, yaw ``yaw``) keeps ``gap`` from every obstacle (anything with ``x, y`` and a radius
    ``r`` or ``radius``; a height ``h`` or ``height``, unknown = tall) that rises above the part's
    underside: the hand's body, and with ``fingers`` the open fingers too (see the module
    docstring)."""
    parts = ((HAND_HALF_LONG, HAND_HALF_WIDE, tcp_z + HAND_BELOW),
             (opening / 2 + FINGER_BEYOND, FINGER_HALF_WIDE, tcp_z - FINGER_BELOW))[:2 if fingers else 1]
    for o in obstacles:
        r = float(o.r if hasattr(o, "r") else o.radius)
        h = float(o.h if hasattr(o, "h") else getattr(o, "height", math.inf))
        dx, dy = float(o.x) - float(tcp_xy[0]), float(o.y) - float(tcp_xy[1])
        rect = getattr(o, "half_long", 0.0) > 0.0
        for half_long, half_wide, underside in parts:
            if h <= underside:
                continue
            if rect:  # the part's rectangle (long along the opening axis, at ψ + π/2) to the footprint's
                d = rect_distance((float(tcp_xy[0]), float(tcp_xy[1]), yaw + math.pi / 2, half_long, half_wide),
                                  (o.x, o.y, o.theta, o.half_long, o.half_short))
                if d < gap:
                    return False
            elif _box_distance(dx, dy, yaw, half_long, half_wide) < r + gap:
                return False
    return True


def free_spot(position, radius: float, others: list[Disc], workspace: Workspace = DEFAULT_WORKSPACE,
              relation: str | None = None, reference: Disc | None = None, gap: float = 0.01,
              max_shift: float = 0.20, step: float = 0.01, margin: float = 0.02,
              support: Disc | None = None, hand: Hand | None = None) -> tuple[float, float] | None:
    """The nearest free spot to ``position`` (x, y) within ``max_shift``, or ``None``.

    ``support`` (the reference of "on"/"in") is not an obstacle: the object goes onto it."""
    return next(free_spots(position, radius, others, workspace, relation, reference, gap, max_shift, step, margin,
                           support, hand), None)


def free_spots(position, radius: float, others: list[Disc], workspace: Workspace = DEFAULT_WORKSPACE,
               relation: str | None = None, reference: Disc | None = None, gap: float = 0.01,
               max_shift: float = 0.20, step: float = 0.01, margin: float = 0.02, support: Disc | None = None,
               hand: Hand | None = None):
    """Every free spot within ``max_shift`` of ``position``, nearest first (see :func:`free_spot`);
    with ``hand``, only those where the hand's body clears the others too (:func:`hand_clear`),
    the ones within :data:`FINGER_PREFERENCE` where the open fingers clear them as well first."""
    if hand is None:
        yield from _spots(position, radius, others, workspace, relation, reference, gap, max_shift, step, margin,
                          support)
        return
    obstacles = [o for o in others if support is None or (o.x, o.y) != (support.x, support.y)]

    def clears(spot, fingers: bool) -> bool:  # at the hand's yaw or a half turn (the offset flips)
        return any(hand_clear((spot[0] - s * hand.offset[0], spot[1] - s * hand.offset[1]),
                              hand.yaw + (0.0 if s > 0 else math.pi), hand.tcp_z, hand.opening, obstacles,
                              fingers=fingers) for s in (1.0, -1.0))

    near = min(max_shift, FINGER_PREFERENCE)
    first = [s for s in _spots(position, radius, others, workspace, relation, reference, gap, near, step, margin,
                               support) if clears(s, True)]  # the fingers' check includes the body's
    yield from first
    taken = set(first)
    yield from (s for s in _spots(position, radius, others, workspace, relation, reference, gap, max_shift, step,
                                  margin, support) if s not in taken and clears(s, False))


def _spots(position, radius, others, workspace, relation, reference, gap, max_shift, step, margin, support):
    px, py = float(position[0]), float(position[1])
    lo_x, hi_x = workspace.x[0] + radius + margin, workspace.x[1] - radius - margin
    lo_y, hi_y = workspace.y[0] + radius + margin, workspace.y[1] - radius - margin
    obstacles = [o for o in others if support is None or (o.x, o.y) != (support.x, support.y)]
    for ring in range(int(max_shift / step) + 1):
        rad = ring * step
        n = 1 if ring == 0 else max(8, int(2 * math.pi * rad / step))
        for k in range(n):
            a = 2 * math.pi * k / n
            x, y = px + rad * math.cos(a), py + rad * math.sin(a)
            if not (lo_x <= x <= hi_x and lo_y <= y <= hi_y):
                continue
            if any(distance_to(o, x, y) < radius + gap for o in obstacles):
                continue
            if not satisfies((x, y), relation, reference, (px, py)):
                continue
            yield (x, y)
