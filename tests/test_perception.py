"""Perception in simulation: camera model, scenes, segmentation, attribute grounding, classifier."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.errors import SimulationError, WeightsError
from reground_ppl.perception.attributes import (
    COLOUR_WORDS,
    geometry,
    hsv_histogram,
    size_distribution,
    top_words,
)
from reground_ppl.perception.camera import DEFAULT_CAMERA, Camera
from reground_ppl.perception.classifier import DEFAULT_PATH, load_classifier
from reground_ppl.perception.pipeline import Perceiver, truth_of
from reground_ppl.perception.segment import segment
from reground_ppl.perception.sim import CATALOGUE, PALETTE, World, make_object, random_scene

# --- camera --------------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.2, 2.5))
def test_backprojection_inverts_projection(u, v, z):
    cam = DEFAULT_CAMERA
    depth = np.full((480, 640), z)
    pts = cam.backproject(depth)
    i, j = int(v), int(u)
    uv = cam.project(pts[i, j][None])[0]
    assert np.allclose(uv, [j, i], atol=1e-6)


def test_rendering_agrees_with_the_camera_model():
    """A ball rendered where the model says: the mask's centre is the projected centre."""
    rng = np.random.default_rng(0)
    ball = make_object("sim-1", "ball", rng, color="blue", size="big")
    with World() as w:
        w.add(ball)
        for x, y in ((0.2, 0.2), (0.6, -0.25), (0.4, 0.0)):
            w.set_pose("sim-1", (x, y, 0.0, 0.0))
            f = w.render(noise=False)
            rows, cols = np.nonzero(f.truth == 0)
            centre = np.array([[x, y, ball.geometry.radius]])
            u, v = DEFAULT_CAMERA.project(centre)[0]
            assert abs(cols.mean() - u) < 2.5 and abs(rows.mean() - v) < 2.5
            # the depth back-projects onto the ball's surface
            pts = DEFAULT_CAMERA.backproject(f.depth.astype(float))[f.truth == 0]
            r = np.linalg.norm(pts - centre, axis=1)
            assert np.median(np.abs(r - ball.geometry.radius)) < 0.004  # the sphere is tessellated


# --- the simulated table ----------------------------------------------------------------------------


def test_catalogue_covers_at_least_15_vocabulary_categories_and_colours():
    from reground_ppl.vocabulary import vocabulary

    v = vocabulary()
    assert len(CATALOGUE) >= 15
    assert set(CATALOGUE) <= set(v.categories)
    assert set(PALETTE) == set(v.words_of_kind("colour"))
    assert {m.shape for m in CATALOGUE.values()} <= set(v.words_of_kind("shape"))


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_random_scenes_are_seeded_and_do_not_overlap(seed):
    a = random_scene(seed, 10)
    b = random_scene(seed, 10)
    assert [(o.category, o.color, o.x, o.y) for o in a] == [(o.category, o.color, o.x, o.y) for o in b]
    for i, o in enumerate(a):
        assert 0.0 <= o.x - o.radius and o.x + o.radius <= 0.8 and abs(o.y) + o.radius <= 0.4
        for p in a[i + 1:]:
            assert math.hypot(o.x - p.x, o.y - p.y) >= o.radius + p.radius
    assert [o.category for o in random_scene(seed + 100, 10)] != [o.category for o in a]


@pytest.mark.parametrize("n,seed", [(0, 1), (13, 1), (-2, 1), (3, -1), (3, 2**40), (True, 1)])
def test_absurd_scene_requests_are_refused(n, seed):
    with pytest.raises(SimulationError):
        random_scene(seed, n)


# --- segmentation -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered():
    objects = random_scene(3, 8)
    with World(noise_seed=3) as w:
        for o in objects:
            w.add(o)
        frame = w.render()
        w.set_hand((0.35, 0.0, 0.40))  # the person's hand above the workspace
        hand = w.render()
    return objects, frame, hand


def _iou(mask, truth, k):
    t = truth == k
    return (mask & t).sum() / (mask | t).sum()


def test_segmentation_finds_every_visible_object_and_nothing_else(rendered):
    _, frame, _ = rendered
    percepts, height, plane = segment(frame.rgb, frame.depth, frame.camera)
    assert plane.normal[2] > 0.9999 and abs(plane.offset) < 0.003  # the table is z = 0
    visible = [k for k in range(len(frame.objects)) if (frame.truth == k).sum() >= 150]
    found = set()
    for pc in percepts:
        k = truth_of(pc.mask, frame.truth)
        assert k is not None, "a percept that is no object"
        assert _iou(pc.mask, frame.truth, k) > 0.5
        found.add(k)
    assert set(visible) <= found
    assert len(percepts) == len(found)  # no object split in two
    # the table and the background are not objects
    assert not any(pc.mask[frame.truth == -1].sum() > 0.1 * pc.area for pc in percepts)


def test_the_hand_above_the_workspace_is_not_a_percept(rendered):
    _, _, hand = rendered
    percepts, _, _ = segment(hand.rgb, hand.depth, hand.camera)
    for pc in percepts:
        assert truth_of(pc.mask, hand.truth) is not None
        assert pc.points[:, 2].max() <= 0.3


# --- attributes --------------------------------------------------------------------------------------


def test_positions_are_grounded_within_2cm(rendered):
    _, frame, _ = rendered
    percepts, _, _ = segment(frame.rgb, frame.depth, frame.camera)
    for pc in percepts:
        k = truth_of(pc.mask, frame.truth)
        g = geometry(pc.points)
        err = np.linalg.norm(np.asarray(g.position) - np.asarray(frame.objects[k].position))
        assert err < 0.02, (frame.objects[k].category, err)


def test_hsv_histogram_is_a_distribution():
    rng = np.random.default_rng(1)
    px = rng.integers(0, 256, (500, 3), dtype=np.uint8)
    h = hsv_histogram(px)
    assert h.shape == (256,) and h.sum() == pytest.approx(1.0) and (h >= 0).all()


@settings(max_examples=40, deadline=None)
@given(st.floats(0.005, 0.5), st.floats(1.01, 3.0), st.integers(0, 2**31 - 1))
def test_size_is_monotone_in_extent(m, factor, seed):
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.ones(5))
    nominal = rng.uniform(0.03, 0.2, 5)
    small, large = size_distribution(m, p, nominal), size_distribution(m * factor, p, nominal)
    assert large["big"] >= small["big"] - 1e-12
    assert small["big"] + small["small"] == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=14))
def test_top_words_never_sum_over_one(values):
    total = sum(values) or 1.0
    dist = {w: v / total for w, v in zip(COLOUR_WORDS, values)}
    out = top_words(dist)
    assert sum(out.values()) <= 1.0 + 1e-9 and 1 <= len(out) <= 3


@pytest.fixture(scope="module")
def perceived():
    """Three shipped-model views of scenes the classifier never saw (seeds outside its training)."""
    perceiver = Perceiver()
    rows = []
    for seed in (11, 12, 13):
        objects = random_scene(seed, 8)
        with World(noise_seed=seed) as w:
            for o in objects:
                w.add(o)
            f = w.render()
        for o in perceiver.perceive(f.rgb, f.depth):
            k = truth_of(o.mask, f.truth)
            if k is not None:
                rows.append((o, f.objects[k]))
    return perceiver, rows


def test_colour_words_are_grounded(perceived):
    _, rows = perceived
    hits = [max(o.colour, key=o.colour.get) == t.color for o, t in rows]
    assert len(rows) >= 20 and np.mean(hits) >= 0.8


def test_size_words_are_grounded(perceived):
    _, rows = perceived
    hits = [(o.size["big"] > 0.5) == (t.size == "big") for o, t in rows]
    assert np.mean(hits) >= 0.75


def test_classifier_top2_on_fresh_scenes(perceived):
    perceiver, rows = perceived
    cats = perceiver.model.categories
    top2 = [cats.index(t.category) in np.argsort(-o.category)[:2] for o, t in rows]
    assert np.mean(top2) >= 0.85
    for o, _ in rows:
        assert o.category.sum() == pytest.approx(1.0)


# --- the shipped classifier ------------------------------------------------------------------------------


def test_shipped_classifier_loads_and_is_verified(tmp_path):
    m = load_classifier()
    assert set(m.categories) == set(CATALOGUE) and len(m.sha256) == 64
    assert DEFAULT_PATH.stat().st_size < 20 * 2**20
    bad = tmp_path / DEFAULT_PATH.name
    shutil.copy(DEFAULT_PATH, bad)
    shutil.copy(DEFAULT_PATH.with_suffix(".json"), tmp_path / DEFAULT_PATH.with_suffix(".json").name)
    with open(bad, "r+b") as f:  # flip one byte of the weights
        f.seek(-10, 2)
        b = f.read(1)
        f.seek(-10, 2)
        f.write(bytes([b[0] ^ 0xFF]))
    with pytest.raises(WeightsError):
        load_classifier(bad)
    with pytest.raises(WeightsError):
        load_classifier(tmp_path / "missing.safetensors")


def test_camera_scaled_keeps_the_field_of_view():
    small = DEFAULT_CAMERA.scaled(320, 240)
    assert isinstance(small, Camera) and small.focal == pytest.approx(DEFAULT_CAMERA.focal / 2)


def _naive_crop(rgb, height, percept, size):
    """Reference for :func:`crop`: mask and pad the whole frame, then cut the window."""
    import cv2

    from reground_ppl.perception.classifier import HEIGHT_SCALE

    x0, y0, x1, y1 = percept.bbox
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half = 0.5 * max(x1 - x0, y1 - y0) * 1.15 + 1
    H, W = percept.mask.shape
    a0, b0, a1, b1 = (int(round(v)) for v in (cx - half, cy - half, cx + half, cy + half))
    pad = max(0, -a0, -b0, a1 - W, b1 - H)
    img = np.concatenate([rgb, np.clip(height / HEIGHT_SCALE * 255.0, 0, 255)[..., None]], axis=-1)
    img = np.where(percept.mask[..., None], img, 0.0).astype(np.float32)
    img = np.pad(img, ((pad, pad), (pad, pad), (0, 0)))
    patch = cv2.resize(img[b0 + pad:b1 + pad, a0 + pad:a1 + pad], (size, size), interpolation=cv2.INTER_AREA)
    return np.clip(patch, 0, 255).astype(np.uint8).transpose(2, 0, 1)


def test_windowed_crop_equals_the_naive_full_frame_crop(rendered):
    from reground_ppl.perception.classifier import CROP, crop

    _, frame, _ = rendered
    percepts, height, _ = segment(frame.rgb, frame.depth, frame.camera)
    for pc in percepts:
        assert np.array_equal(crop(frame.rgb, height, pc), _naive_crop(frame.rgb, height, pc, CROP))
