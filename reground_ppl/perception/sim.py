"""A simulated kitchen table in pybullet (``p.DIRECT``, TinyRenderer: no GPU, no window).

The world is the table frame of CONTRACT.md: the table top is the plane ``z = 0``, the person stands
at low ``x`` looking along ``+x``; the camera (:mod:`.camera`) stands on the person's side. Objects
of :data:`CATALOGUE`'s 18 vocabulary categories are built from pybullet primitives, from the meshes
``pybullet_data`` ships (the mug, the duck) and from procedural surfaces of revolution
(:mod:`.meshes`). Each object has a colour word of the vocabulary (albedo from :data:`PALETTE`,
jittered), a size word (``small`` or ``big``: a scale band relative to its category's nominal size)
and a shape word. Some categories are confusable from the camera on purpose: a mug whose handle is
turned away looks like the pot, a lidded takeaway cup like a can, an orange ball like an orange.

:func:`random_scene` draws a seeded scene without overlap; :func:`random_sequence` a seeded sequence
of frames in which one object is carried across the table, one is hidden under the person's hand for
several frames, one is nudged, one may be taken away and one put down. :class:`World` renders
RGB-D frames; its segmentation mask is ground truth for evaluation, never an input to perception.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .requests import MAX_OBJECTS, check_request
from .world import Frame, TruthObject  # the world interface's frame and truth (re-exported)


def _import_pybullet():
    """Import pybullet with its build-time banner (written to file descriptor 2) silenced, so a
    command's stderr carries only its own messages."""
    import sys

    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        import pybullet

        return pybullet
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            import pybullet
    finally:
        os.dup2(saved, fd)
        os.close(saved)
    return pybullet


p = _import_pybullet()
import pybullet_data  # noqa: E402

from ..errors import SimulationError
from .camera import DEFAULT_CAMERA, Camera
from .meshes import Mesh, ellipsoid_profile, lathe, load_obj, rotate, swept_tube

__all__ = [
    "PALETTE",
    "CATALOGUE",
    "CATEGORIES",
    "CategoryModel",
    "SimObject",
    "Lighting",
    "Frame",
    "TruthObject",
    "World",
    "random_scene",
    "random_sequence",
    "Sequence",
    "FrameState",
    "MAX_OBJECTS",
    "SIZE_BANDS",
    "PHYSICS_HZ",
    "MASS",
]

DATA = pybullet_data.getDataPath()

# Albedo of each colour word (linear RGB in [0, 1]); objects jitter around these.
PALETTE: dict[str, tuple[float, float, float]] = {
    "white": (0.93, 0.93, 0.92),
    "gray": (0.50, 0.50, 0.52),
    "black": (0.07, 0.07, 0.08),
    "magenta": (0.88, 0.10, 0.78),
    "pink": (1.00, 0.62, 0.76),
    "red": (0.82, 0.07, 0.07),
    "brown": (0.45, 0.26, 0.11),
    "orange": (1.00, 0.50, 0.04),
    "yellow": (0.96, 0.86, 0.10),
    "green": (0.13, 0.62, 0.18),
    "cyan": (0.10, 0.80, 0.85),
    "blue": (0.10, 0.20, 0.85),
    "violet": (0.62, 0.48, 0.95),
    "purple": (0.42, 0.08, 0.52),
}
ALL_COLOURS = tuple(PALETTE)
# A size word is a scale band relative to the category's nominal size.
SIZE_BANDS = {"small": (0.74, 0.88), "big": (1.14, 1.32)}


@dataclass(frozen=True)
class CategoryModel:
    """How to build one category: ``mesh(rng)`` returns the geometry at scale 1, or a primitive."""

    name: str
    shape: str
    colours: tuple[str, ...]
    build: Callable[[np.random.Generator], "Geometry"]


@dataclass(frozen=True)
class Geometry:
    kind: str  # "mesh" | "box" | "sphere"
    mesh: Mesh | None = None
    half_extents: tuple[float, float, float] | None = None
    radius: float | None = None
    # an open vessel (pot, bowl): its outer profile ``[(r, z), …]`` and wall thickness, so that its
    # collision shape is a hollow shell (floor + wall slabs) instead of the mesh's convex hull
    shell: tuple[tuple[float, float], ...] | None = None
    wall: float | None = None
    shell_centre: tuple[float, float] = (0.0, 0.0)  # the vessel's axis in the object frame
    handle: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None  # box: centre, half sizes

    def scaled(self, s: float) -> "Geometry":
        if self.kind == "mesh":
            V, T, N = self.mesh  # type: ignore[misc]
            shell = None if self.shell is None else tuple((r * s, z * s) for r, z in self.shell)
            wall = None if self.wall is None else self.wall * s
            handle = None if self.handle is None else tuple(tuple(v * s for v in part) for part in self.handle)
            return replace(self, mesh=(V * s, T, N), shell=shell, wall=wall, handle=handle,  # type: ignore[arg-type]
                           shell_centre=(self.shell_centre[0] * s, self.shell_centre[1] * s))
        if self.kind == "box":
            return replace(self, half_extents=tuple(h * s for h in self.half_extents))  # type: ignore[union-attr]
        return replace(self, radius=self.radius * s)  # type: ignore[operator]

    def corners(self) -> np.ndarray:
        """Points whose hull contains the geometry (object frame, origin on the table)."""
        if self.kind == "mesh":
            return self.mesh[0]  # type: ignore[index]
        if self.kind == "box":
            hx, hy, hz = self.half_extents  # type: ignore[misc]
            return np.array([[sx * hx, sy * hy, hz + sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        r = self.radius
        ang = np.linspace(0, 2 * math.pi, 32, endpoint=False)
        ring = np.stack([r * np.cos(ang), r * np.sin(ang), np.full(32, r)], axis=1)
        return np.vstack([ring, [[0, 0, 0], [0, 0, 2 * r]]])


def _box(h: tuple[float, float, float], jitter: float = 0.12):
    def build(rng: np.random.Generator) -> Geometry:
        return Geometry("box", half_extents=tuple(float(v * rng.uniform(1 - jitter, 1 + jitter)) for v in h))

    return build


def _lathe(profile, segments: int = 28):
    mesh = lathe(profile, segments)
    return lambda rng: Geometry("mesh", mesh=mesh)


def _vessel(outer: list[tuple[float, float]], wall: float, segments: int = 28):
    """An open container: the rendered surface of :func:`_open`, a hollow collision shell."""
    mesh = lathe(_open(outer, wall), segments)
    return lambda rng: Geometry("mesh", mesh=mesh, shell=tuple(outer), wall=wall)


def _lying(profile, segments: int = 20):
    """A body of revolution laid on its side (axis along x), resting on the table."""
    V, T, N = lathe(profile, segments)
    zc = 0.5 * (V[:, 2].max() + V[:, 2].min())
    V = V - [0, 0, zc]
    R = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # z axis → x axis
    V, T, N = rotate((V, T, N), R)
    V = V - [0, 0, V[:, 2].min()]
    mesh = (V, T, N)
    return lambda rng: Geometry("mesh", mesh=mesh)


def _obj(path: str, scale: float, R: np.ndarray | None = None):
    def build(rng: np.random.Generator) -> Geometry:
        V, T, N = load_obj(path)
        if R is not None:
            V, T, N = rotate((V, T, N), R)
        V = V * scale
        c = 0.5 * (V.min(0) + V.max(0))
        V = V - [c[0], c[1], V[:, 2].min()]
        return Geometry("mesh", mesh=(V, T, N))

    return build


def _mug(rng: np.random.Generator) -> Geometry:
    """pybullet_data's mug: rendered from its mesh; its collision shape is the pot's hollow shell
    about the body's axis (its body is the pot's profile) plus a box for the handle."""
    g = _obj(_MUG, 1.0)(rng)
    V = g.mesh[0]  # type: ignore[index]
    r = _POT_OUTER[0][0]
    body_y = float(V[:, 1].min()) + r  # the handle sticks out along +y
    top = float(V[:, 2].max())
    handle = V[V[:, 1] > body_y + r - 0.002]
    lo, hi = handle.min(0), handle.max(0)
    box = (tuple(float(v) for v in 0.5 * (lo + hi)), tuple(float(v) for v in 0.5 * (hi - lo)))
    return replace(g, shell=((r, 0.0), (r, top)), wall=_WALL, shell_centre=(0.0, body_y), handle=box)


def _banana(rng: np.random.Generator) -> Geometry:
    bend = rng.uniform(0.9, 1.3)  # radians of arc
    R = 0.095
    s = np.linspace(-bend / 2, bend / 2, 18)
    path = np.stack([R * np.sin(s), R * (1 - np.cos(s)), np.zeros_like(s)], axis=1)
    u = np.linspace(0, 1, len(s))
    radii = 0.019 * np.sin(np.pi * np.clip(u, 0.04, 0.96)) ** 0.55
    V, T, N = swept_tube(path, radii)
    c = 0.5 * (V.min(0) + V.max(0))
    V = V - [c[0], c[1], V[:, 2].min()]
    return Geometry("mesh", mesh=(V, T, N))


def _sphere(radius: float):
    return lambda rng: Geometry("sphere", radius=radius)


def _open(outer: list[tuple[float, float]], wall: float) -> list[tuple[float, float]]:
    """Profile of an open container: floor, outer wall up, over the rim, inner wall down, inner floor."""
    inner = [(max(r - wall, 0.0), max(z, wall)) for r, z in outer]
    return [(0.0, 0.0)] + list(outer) + list(reversed(inner)) + [(0.0, wall)]


_POT_OUTER = [(0.041, 0.0), (0.041, 0.100)]  # the mug's body without its handle
_BOWL_OUTER = [(0.035, 0.0), (0.055, 0.012), (0.068, 0.030), (0.076, 0.055)]
_WALL = 0.004
_PLATE = [(0.0, 0.0), (0.075, 0.0), (0.110, 0.017), (0.106, 0.019), (0.072, 0.010), (0.0, 0.010)]
_CUP = [(0.0, 0.0), (0.031, 0.0), (0.035, 0.108), (0.036, 0.108), (0.036, 0.113), (0.030, 0.116), (0.0, 0.116)]  # lidded, barely tapered
_CAN = [(0.0, 0.0), (0.029, 0.0), (0.033, 0.006), (0.033, 0.112), (0.030, 0.117), (0.027, 0.117), (0.026, 0.114), (0.0, 0.114)]
_BOTTLE = [(0.0, 0.0), (0.034, 0.0), (0.034, 0.125), (0.026, 0.148), (0.014, 0.162), (0.013, 0.195), (0.015, 0.196), (0.015, 0.205), (0.0, 0.205)]
_JAR = [(0.0, 0.0), (0.046, 0.0), (0.046, 0.088), (0.040, 0.094), (0.043, 0.095), (0.043, 0.115), (0.0, 0.115)]
_APPLE = [(0.0, 0.012)] + [(0.041 * math.sin(t) ** 0.8, 0.036 - 0.034 * math.cos(t)) for t in np.linspace(0.25, math.pi - 0.35, 12)] + [(0.0, 0.062)]
_ORANGE = ellipsoid_profile(0.040, 0.037)
_LEMON = ellipsoid_profile(0.030, 0.043, pointed=0.6)
_EGG = [(0.023 * math.sin(t) * (1 + 0.12 * math.cos(t)), 0.029 * (1 - math.cos(t))) for t in np.linspace(0, math.pi, 14)]
_MUG = os.path.join(DATA, "objects", "mug.obj")
_DUCK = os.path.join(DATA, "duck.obj")
_Y_UP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # the duck's y-up → z-up

_ARTEFACT = ALL_COLOURS
CATALOGUE: dict[str, CategoryModel] = {
    m.name: m
    for m in [
        CategoryModel("mug", "cylindrical", _ARTEFACT, _mug),
        CategoryModel("pot", "cylindrical", _ARTEFACT, _vessel(_POT_OUTER, _WALL)),
        CategoryModel("cup", "cylindrical", _ARTEFACT, _lathe(_CUP)),
        CategoryModel("can", "cylindrical", _ARTEFACT, _lathe(_CAN)),
        CategoryModel("bowl", "round", _ARTEFACT, _vessel(_BOWL_OUTER, _WALL, 32)),
        CategoryModel("plate", "flat", _ARTEFACT, _lathe(_PLATE, 36)),
        CategoryModel("box", "rectangular", _ARTEFACT, _box((0.070, 0.050, 0.045))),
        CategoryModel("book", "rectangular", _ARTEFACT, _box((0.100, 0.075, 0.016), 0.08)),
        CategoryModel("block", "cubic", _ARTEFACT, _box((0.024, 0.024, 0.024), 0.03)),
        CategoryModel("bottle", "cylindrical", _ARTEFACT, _lathe(_BOTTLE)),
        CategoryModel("jar", "cylindrical", _ARTEFACT, _lathe(_JAR)),
        CategoryModel("ball", "spherical", _ARTEFACT, _sphere(0.038)),
        CategoryModel("apple", "round", ("red", "green", "yellow"), _lathe(_APPLE, 24)),
        CategoryModel("orange", "spherical", ("orange",), _lathe(_ORANGE, 24)),
        CategoryModel("lemon", "long", ("yellow",), _lying(_LEMON)),
        CategoryModel("egg", "round", ("white", "brown"), _lying(_EGG)),
        CategoryModel("banana", "long", ("yellow", "green"), _banana),
        CategoryModel("toy", "round", ("yellow", "red", "blue", "green", "orange", "pink"), _obj(_DUCK, 0.05, _Y_UP)),
    ]
}
CATEGORIES: tuple[str, ...] = tuple(CATALOGUE)


@dataclass(frozen=True)
class SimObject:
    """One simulated object: what it is and where it stands (its footprint centre, yaw)."""

    id: str
    category: str
    color: str
    size: str
    scale: float
    rgb: tuple[float, float, float]
    x: float
    y: float
    yaw: float
    geometry: Geometry = field(repr=False, compare=False, default=None)  # type: ignore[assignment]

    @property
    def radius(self) -> float:
        """Footprint radius about ``(x, y)``: the placement keeps these discs apart."""
        V = self.geometry.corners()
        return float(np.max(np.hypot(V[:, 0], V[:, 1])))

    @property
    def height(self) -> float:
        """The object's height above its base (metres)."""
        return float(self.geometry.corners()[:, 2].max())


@dataclass(frozen=True)
class Lighting:
    """The renderer's light: its direction and the ambient, diffuse and specular coefficients, with or without
    shadows."""
    direction: tuple[float, float, float] = (0.4, 0.6, 1.0)
    ambient: float = 0.55
    diffuse: float = 0.45
    specular: float = 0.12
    shadow: bool = True

    @staticmethod
    def random(rng: np.random.Generator) -> "Lighting":
        """Lighting drawn from ``rng``: a random direction above the table and random intensities."""
        az, el = rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 1.45)
        return Lighting(
            (math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)),
            float(rng.uniform(0.4, 0.7)),
            float(rng.uniform(0.3, 0.6)),
            float(rng.uniform(0.0, 0.3)),
            bool(rng.random() < 0.7),
        )


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_object(obj_id: str, category: str, rng: np.random.Generator, color: str | None = None,
                size: str | None = None) -> SimObject:
    """Draw an object of ``category`` (colour, size band, shape variation) at the origin."""
    if category not in CATALOGUE:
        raise SimulationError(f"unknown simulated category {category!r}")
    model = CATALOGUE[category]
    color = color or str(rng.choice(model.colours))
    size = size or str(rng.choice(list(SIZE_BANDS)))
    scale = float(rng.uniform(*SIZE_BANDS[size]))
    rgb = tuple(float(np.clip(c + rng.normal(0, 0.025), 0.0, 1.0)) for c in PALETTE[color])
    geometry = model.build(rng).scaled(scale)
    return SimObject(obj_id, category, color, size, scale, rgb, 0.0, 0.0, float(rng.uniform(-math.pi, math.pi)), geometry)


# Where objects may stand: inside the workspace with a margin, and inside the camera's view.
PLACEMENT_X = (0.07, 0.72)
PLACEMENT_Y = (-0.30, 0.30)
GAP = 0.035  # footprints this far apart: perception merges parts of one object closer than 2.5 cm
CARRY_CLEARANCE = 0.03  # a carried object passes the others' footprints at least this far


def _free(x: float, y: float, r: float, placed: list[SimObject]) -> bool:
    return all(math.hypot(x - o.x, y - o.y) >= r + o.radius + GAP for o in placed)


def _place(obj: SimObject, placed: list[SimObject], rng: np.random.Generator, tries: int = 400) -> SimObject | None:
    r = obj.radius
    for _ in range(tries):
        x = rng.uniform(PLACEMENT_X[0] + r, PLACEMENT_X[1] - r)
        y = rng.uniform(PLACEMENT_Y[0] + r, PLACEMENT_Y[1] - r)
        if _free(x, y, r, placed):
            return replace(obj, x=float(x), y=float(y))
    return None


def random_scene(seed: int, n_objects: int = 6, categories: tuple[str, ...] | None = None,
                 distinct: bool = False) -> list[SimObject]:
    """A seeded scene: ``n_objects`` objects on the table, footprints at least ``GAP`` apart.

    Same seed → same scene. ``distinct`` draws categories without replacement.
    """
    check_request(n_objects, seed)
    cats = tuple(categories or CATEGORIES)
    for attempt in range(50):
        rng = np.random.default_rng([int(seed), attempt])
        names = rng.choice(cats, size=n_objects, replace=not distinct or n_objects > len(cats))
        placed: list[SimObject] = []
        # place large footprints first: they are the hardest to fit
        drawn = [make_object(f"sim-{k + 1}", str(c), rng) for k, c in enumerate(names)]
        for obj in sorted(drawn, key=lambda o: -o.radius):
            put = _place(obj, placed, rng)
            if put is None:
                break
            placed.append(put)
        else:
            return sorted(placed, key=lambda o: int(o.id.split("-")[1]))
    raise SimulationError(f"objects: cannot place {n_objects} objects without overlap (seed {seed})")


# --- sequences ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameState:
    """Where every present object stands at one frame (``z`` lifts a carried object)."""

    t: float
    poses: dict[str, tuple[float, float, float, float]]  # id → (x, y, z, yaw)
    hand: tuple[float, float, float] | None = None  # the person's hand, above the workspace


@dataclass(frozen=True)
class Sequence:
    """A scripted sequence of frames for the anchoring benchmark: the objects, each frame's poses and the
    events (carried, hidden, pushed, taken away, put down)."""
    objects: tuple[SimObject, ...]
    frames: tuple[FrameState, ...]
    events: dict[str, object]


def _hand_over(camera: Camera, target: tuple[float, float, float], z: float = 0.37) -> tuple[float, float, float]:
    """A point on the camera ray to ``target`` at height ``z``: a hand there hides the target."""
    eye = np.asarray(camera.eye)
    tgt = np.asarray(target)
    s = (eye[2] - z) / (eye[2] - tgt[2])
    h = eye + s * (tgt - eye)
    return (float(h[0]), float(h[1]), float(z))


def random_sequence(seed: int, n_objects: int = 6, n_frames: int = 24, dt: float = 0.2,
                    camera: Camera = DEFAULT_CAMERA) -> Sequence:
    """A seeded sequence: one object carried ≥ 25 cm across the table (lifted 3 cm, on a path
    that keeps ``CARRY_CLEARANCE`` from every other footprint), one hidden under the person's hand
    for 4–7 frames, one pushed 6 cm; with probability ½ one taken away and one put down later.
    No two footprints ever come closer than 2 cm. A scene where nothing can be carried cleanly is
    refused (:class:`SimulationError`), never faked."""
    if not 8 <= n_frames <= 1000:
        raise SimulationError(f"frames: {n_frames} is outside 8..1000")
    rng = np.random.default_rng([int(seed), 7])
    objects = random_scene(seed, n_objects)
    extra = None
    if rng.random() < 0.5:
        extra = make_object(f"sim-{n_objects + 1}", str(rng.choice(CATEGORIES)), rng)
    present = {o.id: o for o in objects}
    ids = [o.id for o in objects]
    order = list(rng.permutation(ids))
    # the carry: a path (straight, or bent once at a waypoint) of at least 25 cm to a free spot,
    # passing every other footprint at least CARRY_CLEARANCE away; the first object in a seeded
    # order that has one is carried
    found = None
    for cand in order:
        start = present[str(cand)]
        others = [o for o in objects if o.id != start.id]
        for _ in range(120):
            x, y = _uniform_spot(rng, start.radius)
            if math.hypot(x - start.x, y - start.y) < 0.25 or not _free(x, y, start.radius, others):
                continue
            for path in [[(start.x, start.y), (x, y)]] + [[(start.x, start.y), _uniform_spot(rng, start.radius), (x, y)]
                                                          for _ in range(12)]:
                if _clearance(path, start.radius, others) >= CARRY_CLEARANCE:
                    found = (start.id, path)
                    break
            if found:
                break
        if found:
            break
    if found is None:
        raise SimulationError(f"sequence {seed}: no clear path to carry an object across the table")
    carried, path = found
    start = present[carried]
    path_end = path[-1]
    rest = [str(c) for c in order if str(c) != carried]
    occluded, nudged = rest[0], rest[1 % len(rest)]
    removed = rest[2] if (extra is not None and len(rest) > 2) else None
    c0 = int(rng.integers(3, max(4, n_frames // 3)))
    c1 = min(c0 + int(rng.integers(6, 10)), n_frames - 2)
    o0 = int(rng.integers(3, max(4, n_frames - 9)))
    o1 = min(o0 + int(rng.integers(4, 8)), n_frames - 1)
    nudge_at = int(rng.integers(2, n_frames - 1))
    nudge = rng.normal(0, 1, 2)
    nudge = 0.06 * nudge / np.linalg.norm(nudge)
    pushed_to = replace(present[nudged], x=present[nudged].x + float(nudge[0]), y=present[nudged].y + float(nudge[1]))
    if nudged == carried or not _free(pushed_to.x, pushed_to.y, pushed_to.radius,
                                      [o for o in objects if o.id not in (nudged, carried)] +
                                      [replace(start, x=path_end[0], y=path_end[1])]) \
            or _clearance(path, start.radius, [pushed_to]) < CARRY_CLEARANCE:
        nudge = nudge * 0.0
    remove_at = int(rng.integers(n_frames // 3, n_frames - 3)) if removed else None
    arrive_at = int(rng.integers(n_frames // 3, n_frames - 4)) if extra is not None else None
    if extra is not None:
        pushed = present[nudged]
        obstacles = list(objects) + [replace(start, x=path_end[0], y=path_end[1]),
                                     replace(pushed, x=pushed.x + float(nudge[0]), y=pushed.y + float(nudge[1]))]
        placed = None
        for _ in range(30):  # a spot clear of every object, where it stands or will stand, and of the carry
            placed = _place(extra, obstacles, rng)
            if placed is None or _clearance(path, start.radius, [placed]) >= GAP:
                break
            placed = None
        extra = placed
        if extra is None:
            arrive_at = None

    frames = []
    for k in range(n_frames):
        poses: dict[str, tuple[float, float, float, float]] = {}
        for o in objects:
            if removed == o.id and remove_at is not None and k >= remove_at:
                continue
            x, y, z = o.x, o.y, 0.0
            if o.id == carried and k >= c0:
                s = min(1.0, (k - c0) / max(1, c1 - c0))
                x, y = _along(path, s)
                z = 0.03 * math.sin(math.pi * s)
            if o.id == nudged and k >= nudge_at and o.id != carried:
                x, y = x + float(nudge[0]), y + float(nudge[1])
            poses[o.id] = (float(x), float(y), float(z), o.yaw)
        if extra is not None and arrive_at is not None and k >= arrive_at:
            poses[extra.id] = (extra.x, extra.y, 0.0, extra.yaw)
        hand = None
        if o0 <= k < o1 and occluded in poses:
            ox, oy, _, _ = poses[occluded]
            hand = _hand_over(camera, (ox, oy, present[occluded].height / 2))
        frames.append(FrameState(k * dt, poses, hand))
    all_objects = tuple(objects) + ((extra,) if extra is not None and arrive_at is not None else ())
    events = {"carried": carried, "carry_frames": (c0, c1), "occluded": occluded, "occlusion_frames": (o0, o1),
              "nudged": nudged, "nudge_frame": nudge_at, "removed": removed, "remove_frame": remove_at,
              "arrived": extra.id if extra is not None and arrive_at is not None else None, "arrive_frame": arrive_at,
              "carry_path": [tuple(round(float(v), 4) for v in q) for q in path]}
    return Sequence(all_objects, tuple(frames), events)


def _uniform_spot(rng: np.random.Generator, r: float) -> tuple[float, float]:
    return (float(rng.uniform(PLACEMENT_X[0] + r, PLACEMENT_X[1] - r)),
            float(rng.uniform(PLACEMENT_Y[0] + r, PLACEMENT_Y[1] - r)))


def _clearance(path, r: float, others) -> float:
    """Smallest gap between the footprint of radius ``r`` moved along ``path`` and the others'."""
    return min((min(_segment_distance(a, b, (o.x, o.y)) for a, b in zip(path[:-1], path[1:])) - r - o.radius
                for o in others), default=1.0)


def _along(path, s: float) -> tuple[float, float]:
    """The point a fraction ``s`` of the way along a polyline."""
    pts = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    target = s * seg.sum()
    for (a, b), length in zip(zip(pts[:-1], pts[1:]), seg):
        if target <= length or length == seg[-1]:
            u = 0.0 if length == 0 else min(1.0, target / length)
            return float(a[0] + u * (b[0] - a[0])), float(a[1] + u * (b[1] - a[1]))
        target -= length
    return float(pts[-1, 0]), float(pts[-1, 1])


def _segment_distance(a, b, p) -> float:
    a, b, p = (np.asarray(v, dtype=float) for v in (a, b, p))
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p))


# --- physics ---------------------------------------------------------------------------------------

PHYSICS_HZ = 240
# Mass (kg) of each category at its nominal size; a scaled object weighs ``mass · scale³``.
MASS: dict[str, float] = {
    "mug": 0.30, "pot": 0.30, "cup": 0.12, "can": 0.35, "bowl": 0.30, "plate": 0.40, "box": 0.25,
    "book": 0.45, "block": 0.05, "bottle": 0.40, "jar": 0.45, "ball": 0.15, "apple": 0.18,
    "orange": 0.18, "lemon": 0.10, "egg": 0.06, "banana": 0.15, "toy": 0.05,
}
FRICTION = 0.9  # objects (rubber-on-wood-like); the table's top below
TABLE_FRICTION = 0.7
ROLLING_FRICTION = 0.0005  # a ball comes to rest instead of rolling off
SHELL_SLABS = 12  # wall slabs around a vessel's axis
MAX_COMPOUND = 16  # pybullet builds at most this many children of one compound shape (silently)


def _shell_shapes(g: Geometry) -> tuple[list, list, list, list]:
    """A vessel's hollow collision shape: a floor disc (a short cylinder) and, for every segment of
    its outer profile, ``SHELL_SLABS`` slabs of the wall's thickness tilted along the segment."""
    outer, t = g.shell, g.wall
    # one conical wall from the foot to the rim: pybullet's 16-children limit allows one ring of slabs
    outer = (outer[0], outer[-1])
    cx, cy = g.shell_centre
    types, halves, positions, orientations = [p.GEOM_CYLINDER], [[outer[0][0], outer[0][0], t / 2]], \
        [[cx, cy, t / 2]], [[0.0, 0.0, 0.0, 1.0]]
    for (r0, z0), (r1, z1) in zip(outer[:-1], outer[1:]):
        dr, dz = r1 - r0, z1 - z0
        length = math.hypot(dr, dz)
        phi = math.atan2(dr, dz)  # tilt of the wall from the vertical, outwards
        rm, zm = 0.5 * (r0 + r1), 0.5 * (z0 + z1)
        # the slab lies inside the outer surface: its centre is t/2 inward along the wall's normal
        rc, zc = rm - 0.5 * t * math.cos(phi), zm + 0.5 * t * math.sin(phi)
        half_w = 1.08 * math.pi * max(r0, r1) / SHELL_SLABS  # slabs overlap a little: no gaps
        for k in range(SHELL_SLABS):
            th = 2 * math.pi * k / SHELL_SLABS
            types.append(p.GEOM_BOX)
            halves.append([t / 2, half_w, length / 2])
            positions.append([cx + rc * math.cos(th), cy + rc * math.sin(th), zc])
            orientations.append(list(p.getQuaternionFromEuler([0.0, phi, th])))
    if g.handle is not None:
        (hx, hy, hz), half = g.handle
        types.append(p.GEOM_BOX)
        halves.append(list(half))
        positions.append([hx, hy, hz])
        orientations.append([0.0, 0.0, 0.0, 1.0])
    return types, halves, positions, orientations


def _collision_shape(g: Geometry, client: int) -> int:
    """Primitives where the geometry is one; a hollow shell for a vessel; else the convex hull of
    the mesh's vertices (pybullet builds the hull from a vertex list without indices)."""
    if g.kind == "box":
        return p.createCollisionShape(p.GEOM_BOX, halfExtents=list(g.half_extents),
                                      collisionFramePosition=[0, 0, g.half_extents[2]], physicsClientId=client)
    if g.kind == "sphere":
        return p.createCollisionShape(p.GEOM_SPHERE, radius=g.radius, collisionFramePosition=[0, 0, g.radius],
                                      physicsClientId=client)
    if g.shell is not None:
        types, halves, positions, orientations = _shell_shapes(g)
        if len(types) > MAX_COMPOUND:
            raise SimulationError(f"collision shape of {len(types)} parts: pybullet keeps only {MAX_COMPOUND}")
        radii = [h[0] for h in halves]
        lengths = [2 * h[2] for h in halves]
        return p.createCollisionShapeArray(shapeTypes=types, halfExtents=halves, radii=radii, lengths=lengths,
                                           collisionFramePositions=positions,
                                           collisionFrameOrientations=orientations, physicsClientId=client)
    V = g.mesh[0]  # type: ignore[index]
    return p.createCollisionShape(p.GEOM_MESH, vertices=V.tolist(), physicsClientId=client)


def _centre_of_mass(g: Geometry) -> np.ndarray:
    """Object frame → its centre of mass, taken as the centre of its bounding box (a vessel's lower:
    its floor and walls weigh, its air does not)."""
    V = g.corners()
    c = 0.5 * (V.min(0) + V.max(0))
    if g.shell is not None:
        c[2] *= 0.7
    return c


# --- the world -----------------------------------------------------------------------------------


class World:
    """A pybullet ``DIRECT`` client holding the table, the objects and the person's hand.

    Use as a context manager (or call :meth:`close`): each world owns its own physics client.
    """

    def __init__(self, camera: Camera = DEFAULT_CAMERA, noise_seed: int = 0, depth_noise: float = 0.0012):
        self.camera = camera
        self.client = p.connect(p.DIRECT)
        self._rng = np.random.default_rng(noise_seed)
        self.depth_noise = depth_noise
        p.setAdditionalSearchPath(DATA, physicsClientId=self.client)
        # table.urdf's top is 1.5 × 1 m at z = 0.625: lower it so its top is the plane z = 0 and put
        # its near edge 5 cm in front of the workspace (x = 0).
        self.table = p.loadURDF("table/table.urdf", basePosition=[0.70, 0.0, -0.625], useFixedBase=True,
                                physicsClientId=self.client)
        # physics: gravity, 240 Hz steps; nothing moves until step() or settle() is called, so a
        # world that is only rendered renders exactly as it did without physics
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setTimeStep(1.0 / PHYSICS_HZ, physicsClientId=self.client)
        p.changeDynamics(self.table, -1, lateralFriction=TABLE_FRICTION, physicsClientId=self.client)
        self.objects: dict[str, SimObject] = {}
        self._bodies: dict[str, int] = {}
        self._poses: dict[str, tuple[float, float, float, float]] = {}
        self._com: dict[str, np.ndarray] = {}
        self._hand: int | None = None
        self.stepped = False  # once physics has run, poses are read from the simulator
        self.time = 0.0  # simulated seconds stepped

    # context management
    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the world's physics client (safe to call twice)."""
        if self.client is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    # objects
    def add(self, obj: SimObject, pose: tuple[float, float, float, float] | None = None) -> None:
        """Put ``obj`` on the table, at ``pose`` ``(x, y, z, yaw)`` or its own."""
        g = obj.geometry
        rgba = [*obj.rgb, 1.0]
        c = self.client
        if g.kind == "mesh":
            V, T, N = g.mesh
            vs = p.createVisualShape(p.GEOM_MESH, vertices=V.tolist(), indices=T.reshape(-1).tolist(),
                                     normals=N.tolist(), rgbaColor=rgba, specularColor=[0.3, 0.3, 0.3], physicsClientId=c)
        elif g.kind == "box":
            vs = p.createVisualShape(p.GEOM_BOX, halfExtents=list(g.half_extents), rgbaColor=rgba,
                                     visualFramePosition=[0, 0, g.half_extents[2]], specularColor=[0.2, 0.2, 0.2],
                                     physicsClientId=c)
        else:
            vs = p.createVisualShape(p.GEOM_SPHERE, radius=g.radius, rgbaColor=rgba,
                                     visualFramePosition=[0, 0, g.radius], specularColor=[0.3, 0.3, 0.3], physicsClientId=c)
        cs = _collision_shape(g, c)
        com = _centre_of_mass(g)
        body = p.createMultiBody(baseMass=MASS[obj.category] * obj.scale**3, baseCollisionShapeIndex=cs,
                                 baseVisualShapeIndex=vs, baseInertialFramePosition=com.tolist(), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=FRICTION, rollingFriction=ROLLING_FRICTION,
                         spinningFriction=0.001, physicsClientId=c)
        self.objects[obj.id] = obj
        self._bodies[obj.id] = body
        self._com[obj.id] = com
        self.set_pose(obj.id, pose or (obj.x, obj.y, 0.0, obj.yaw))

    def body(self, obj_id: str) -> int:
        """The pybullet body id of an object (for contact queries; moving it is the physics' job)."""
        return self._bodies[obj_id]

    def set_pose(self, obj_id: str, pose: tuple[float, float, float, float]) -> None:
        """Put an object at ``(x, y, z, yaw)`` (its frame: footprint centre, on the table at z = 0).

        Setting up a scene or a scripted sequence only: a robot task never calls it."""
        x, y, z, yaw = pose
        # pybullet's base pose is its centre of mass'; the object frame sits ``com`` below it
        com = _yaw_matrix(yaw) @ self._com[obj_id] + [x, y, z]
        p.resetBasePositionAndOrientation(self._bodies[obj_id], com.tolist(), p.getQuaternionFromEuler([0, 0, yaw]),
                                          physicsClientId=self.client)
        p.resetBaseVelocity(self._bodies[obj_id], [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self._poses[obj_id] = (float(x), float(y), float(z), float(yaw))

    def pose(self, obj_id: str) -> tuple[np.ndarray, np.ndarray]:
        """The object frame's position and rotation matrix, from the simulator once physics ran."""
        if not self.stepped:
            x, y, z, yaw = self._poses[obj_id]
            return np.array([x, y, z]), _yaw_matrix(yaw)
        pos, quat = p.getBasePositionAndOrientation(self._bodies[obj_id], physicsClientId=self.client)
        R = np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return np.asarray(pos) - R @ self._com[obj_id], R

    def pose4(self, obj_id: str) -> tuple[float, float, float, float]:
        """``(x, y, z, yaw)`` of an object's frame (yaw about the table's z)."""
        pos, R = self.pose(obj_id)
        return (float(pos[0]), float(pos[1]), float(pos[2]), float(math.atan2(R[1, 0], R[0, 0])))

    def tilt(self, obj_id: str) -> float:
        """Angle (rad) between the object's up axis and the table's: 0 when upright."""
        _, R = self.pose(obj_id)
        return float(math.acos(np.clip(R[2, 2], -1.0, 1.0)))

    # physics
    def step(self, seconds: float, callback: Callable[[], None] | None = None, every: float = 0.1) -> None:
        """Advance physics by ``seconds`` at :data:`PHYSICS_HZ` (``callback`` every ``every`` s)."""
        n = max(0, int(round(seconds * PHYSICS_HZ)))
        k_every = max(1, int(round(every * PHYSICS_HZ)))
        self.stepped = True
        for k in range(n):
            p.stepSimulation(physicsClientId=self.client)
            self.time += 1.0 / PHYSICS_HZ
            if callback is not None and (k + 1) % k_every == 0:
                callback()

    def settle(self, max_seconds: float = 3.0, speed: float = 2e-3, spin: float = 2e-2,
               callback: Callable[[], None] | None = None) -> float:
        """Step in 0.1 s chunks until every object is at rest (linear speed < ``speed`` m/s and
        angular < ``spin`` rad/s) or ``max_seconds`` passed; returns the simulated seconds it took."""
        t = 0.0
        while t < max_seconds:
            self.step(0.1, callback)  # 0.1 s chunks: the callback's period
            t += 0.1
            v = [p.getBaseVelocity(b, physicsClientId=self.client) for b in self._bodies.values()]
            if not any(np.linalg.norm(lin) > speed or np.linalg.norm(ang) > spin for lin, ang in v):
                break
        return t

    def remove(self, obj_id: str) -> None:
        """Take the object ``obj_id`` off the table."""
        p.removeBody(self._bodies.pop(obj_id), physicsClientId=self.client)
        self.objects.pop(obj_id)
        self._poses.pop(obj_id)
        self._com.pop(obj_id)

    def set_hand(self, position: tuple[float, float, float] | None) -> None:
        """Hold the person's hand (a skin-coloured slab) at ``position``, or take it away."""
        if position is None:
            if self._hand is not None:
                p.removeBody(self._hand, physicsClientId=self.client)
                self._hand = None
            return
        if self._hand is None:
            vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.055, 0.065, 0.015], rgbaColor=[0.87, 0.68, 0.55, 1],
                                     physicsClientId=self.client)
            self._hand = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, physicsClientId=self.client)
        p.resetBasePositionAndOrientation(self._hand, list(position), [0, 0, 0, 1], physicsClientId=self.client)

    def apply(self, state: FrameState, sequence: Sequence) -> None:
        """Make the world match one frame of a sequence (objects put down, taken away, moved)."""
        by_id = {o.id: o for o in sequence.objects}
        for obj_id in list(self.objects):
            if obj_id not in state.poses:
                self.remove(obj_id)
        for obj_id, pose in state.poses.items():
            if obj_id in self.objects:
                self.set_pose(obj_id, pose)
            else:
                self.add(by_id[obj_id], pose)
        self.set_hand(state.hand)

    def truth(self) -> tuple[TruthObject, ...]:
        """Every object's true category, attributes and current physics pose."""
        out = []
        for obj_id, obj in self.objects.items():
            pos, R = self.pose(obj_id)
            V = obj.geometry.corners() @ R.T + pos
            c = 0.5 * (V.min(0) + V.max(0))
            out.append(TruthObject(obj_id, obj.category, obj.color, obj.size, CATALOGUE[obj.category].shape,
                                   (float(c[0]), float(c[1]), float(c[2]))))
        return tuple(out)

    # rendering
    def _state_key(self) -> tuple:
        """Every body's base pose and joint positions: equal keys, equal rendered images."""
        c, key = self.client, []
        for k in range(p.getNumBodies(physicsClientId=c)):
            b = p.getBodyUniqueId(k, physicsClientId=c)
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=c)
            n = p.getNumJoints(b, physicsClientId=c)
            joints = tuple(s[0] for s in p.getJointStates(b, range(n), physicsClientId=c)) if n else ()
            key.append((b, pos, orn, joints))
        return tuple(key)

    def _camera_image(self, cam: Camera, lighting: Lighting):
        """pybullet's image, reused while nothing in the world moved: a loop perceiving several
        frames of a still table renders it once (the sensor noise is still drawn per frame)."""
        key = (cam, lighting, self._state_key())
        cached = getattr(self, "_image_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        image = p.getCameraImage(
            cam.width, cam.height, cam.view_matrix(), cam.projection_matrix(),
            renderer=p.ER_TINY_RENDERER, shadow=int(lighting.shadow), lightDirection=list(lighting.direction),
            lightAmbientCoeff=lighting.ambient, lightDiffuseCoeff=lighting.diffuse,
            lightSpecularCoeff=lighting.specular, physicsClientId=self.client,
        )[2:]
        self._image_cache = (key, image)
        return image

    def render(self, lighting: Lighting = Lighting(), camera: Camera | None = None, noise: bool = True) -> Frame:
        """Render the camera's RGB-D frame (with the sensor's depth noise) and the segmentation; a still world
        is rendered once."""
        cam = camera or self.camera
        rgba, depth_buf, seg = self._camera_image(cam, lighting)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3].copy()
        depth = cam.metric_depth(np.asarray(depth_buf, dtype=np.float64).reshape(cam.height, cam.width))
        if noise and self.depth_noise > 0:
            # a structured-light sensor's error grows with the square of the distance
            depth = depth + self._rng.normal(0.0, 1.0, depth.shape) * self.depth_noise * depth**2
        seg = np.asarray(seg, dtype=np.int64).reshape(cam.height, cam.width)
        truth_objects = self.truth()
        body_to_index = {self._bodies[t.id]: k for k, t in enumerate(truth_objects)}
        truth = np.full(seg.shape, -1, dtype=np.int32)
        body = seg & ((1 << 24) - 1)  # the mask packs (link << 24) | body
        body[seg < 0] = -1
        for b, k in body_to_index.items():
            truth[body == b] = k
        return Frame(rgb, depth.astype(np.float32), cam, truth, truth_objects)
