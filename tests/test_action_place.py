"""Free spots and relations for placing (property tests) and a short seeded bench run (slow)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.grasp import Footprint, footprint_of, plan_grasp
from reground_ppl.action.place import Disc, free_spot, satisfies

coord_x = st.floats(0.1, 0.7)
coord_y = st.floats(-0.3, 0.3)
disc = st.builds(Disc, coord_x, coord_y, st.floats(0.02, 0.06))


@settings(max_examples=200, deadline=None)
@given(st.tuples(coord_x, coord_y), st.floats(0.02, 0.05), st.lists(disc, max_size=6))
def test_free_spot_is_free_inside_and_nearest(position, radius, others):
    spot = free_spot(position, radius, others)
    if spot is None:
        return
    assert all(math.hypot(spot[0] - o.x, spot[1] - o.y) >= radius + o.r + 0.01 - 1e-9 for o in others)
    assert 0.0 + radius <= spot[0] <= 0.8 - radius and -0.4 + radius <= spot[1] <= 0.4 - radius
    # nothing free lies on a ring nearer than the spot's (up to the ring step)
    d = math.hypot(spot[0] - position[0], spot[1] - position[1])
    if d > 0.011:
        inner = free_spot(position, radius, others, max_shift=d - 0.011)
        assert inner is None


@settings(max_examples=200, deadline=None)
@given(disc, st.sampled_from(["in front of", "behind", "left of", "right of"]), st.floats(0.08, 0.2),
       st.lists(disc, max_size=5))
def test_shifted_spot_keeps_the_relation(ref, relation, dist, others):
    u = {"in front of": (-1, 0), "behind": (1, 0), "left of": (0, 1), "right of": (0, -1)}[relation]
    commanded = (ref.x + dist * u[0], ref.y + dist * u[1])
    spot = free_spot(commanded, 0.03, [o for o in others] + [ref], relation=relation, reference=ref)
    if spot is None:
        return
    d = np.array([spot[0] - ref.x, spot[1] - ref.y])
    along = float(d @ np.array(u, float))
    assert along > 0 and abs(float(d[0] * u[1] - d[1] * u[0])) <= along + 1e-9
    assert satisfies(spot, relation, ref, commanded)


def test_grasp_choice_by_width_and_label():
    narrow = Footprint(0.3, 0.1, 0.4, 0.09, 0.05, 0.06, front=0.28, front_width=0.05)
    wide = Footprint(0.3, 0.1, 0.4, 0.16, 0.12, 0.05, front=0.24, front_width=0.1, side=(0.3, 0.04))
    g = plan_grasp(narrow, "box")
    assert g.kind == "body" and g.width == pytest.approx(0.05)
    # fingers close across the short side: closing direction yaw − π/2 ⟂ the long side θ
    assert abs(math.cos(g.yaw - math.pi / 2 - 0.4)) < 1e-9
    assert plan_grasp(wide, "book") == "too wide"
    assert plan_grasp(wide, "bowl").kind == "rim"
    assert plan_grasp(wide, "bottle").kind == "neck"


def _lying_ellipse(a: float, b: float, phi: float, n: int = 4000, seed: int = 0) -> np.ndarray:
    """Points of a lying ellipsoid's footprint (semi-axes a ≥ b, long axis at ``phi`` from x)."""
    rng = np.random.default_rng(seed)
    r, t = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * math.pi, n)
    u, v = a * r * np.cos(t), b * r * np.sin(t)
    x = 0.4 + u * math.cos(phi) - v * math.sin(phi)
    y = 0.1 + u * math.sin(phi) + v * math.cos(phi)
    return np.stack([x, y, b * np.sqrt(np.clip(1 - r**2, 0, 1)) + b], axis=1)


def test_elongated_round_object_is_grasped_across_the_line_of_sight():
    # a big lying egg, its long axis near the line of sight: the diameter (7.2 cm) leaves no
    # clearance in the 8 cm opening, its width along y (≈ 5.7 cm) does
    fp = footprint_of(_lying_ellipse(0.036, 0.028, 0.26), round_=True)
    assert fp.long > 0.065 and fp.across < 0.06
    g = plan_grasp(fp, "egg")
    assert g.kind == "across" and g.width == pytest.approx(fp.across)
    assert abs(math.sin(g.yaw)) < 1e-9  # closing direction yaw − π/2 lies along y
    # the same egg broadside to the camera: nothing fits
    assert plan_grasp(footprint_of(_lying_ellipse(0.036, 0.028, 1.4), round_=True), "egg") == "too wide"
    # vessels and bottles keep their rim and neck grasps
    assert plan_grasp(fp, "bowl").kind == "rim"


@settings(max_examples=40, deadline=None)
@given(st.floats(0.025, 0.05), st.floats(0.5, 1.0), st.floats(-math.pi, math.pi))
def test_an_across_grasp_opens_wider_than_the_object_along_y(a, ratio, phi):
    b = a * ratio
    g = plan_grasp(footprint_of(_lying_ellipse(a, b, phi, n=1500), round_=True), "egg")
    true_y = 2 * math.sqrt((a * math.sin(phi)) ** 2 + (b * math.cos(phi)) ** 2)
    if not isinstance(g, str) and g.kind == "across":
        assert g.opening >= true_y + 0.01 and g.width + 0.016 <= 0.08 + 1e-9


@pytest.mark.slow
def test_bench_18_trials_grasp_and_place():
    from reground_ppl.action.bench import run_trials

    out = run_trials(18, seed=5)
    assert out["grasp_success"] >= 0.75 and out["held_after_transfer"] >= 0.9
    assert out["place_error_median_m"] <= 0.02


def test_a_clear_spot_is_near_the_reference_and_within_30_degrees_of_the_axis():
    """The spots a place tries first (:func:`~reground_ppl.action.place.clearly_so`): a 3 cm
    object in front of (−x) a 5 cm reference at the origin."""
    from reground_ppl.action.place import CLEAR_GAP, CLEAR_MIN, CLEAR_NEXT, clearly_so, satisfies

    ref = Disc(0.4, 0.0, 0.05)
    r = 0.03
    for gap in (CLEAR_MIN + 1e-6, 0.05, CLEAR_GAP - 1e-6):
        d = r + ref.r + gap
        assert clearly_so((ref.x - d, 0.0), "in front of", ref, r)
        a = math.radians(29.0)  # within 30° of the axis
        assert clearly_so((ref.x - d * math.cos(a), d * math.sin(a)), "in front of", ref, r)
        a = math.radians(31.0)
        assert not clearly_so((ref.x - d * math.cos(a), d * math.sin(a)), "in front of", ref, r)
    for gap in (CLEAR_MIN - 0.005, CLEAR_GAP + 0.005):  # over the reference's disc, or across the table
        assert not clearly_so((ref.x - (r + ref.r + gap), 0.0), "in front of", ref, r)
    assert not clearly_so((ref.x + 0.12, 0.0), "in front of", ref, r)  # behind it
    # every clear direction spot 4.5–23.5 cm out is one the place admits
    for gap in (CLEAR_MIN + 1e-6, CLEAR_GAP - 1e-6):
        d = r + ref.r + gap
        assert satisfies((ref.x - d, 0.0), "in front of", ref, (ref.x - 0.1, 0.0))
    for gap, ok in ((CLEAR_MIN + 1e-6, True), (CLEAR_NEXT - 1e-6, True), (CLEAR_NEXT + 0.005, False), (0.0, False)):
        t = math.radians(70.0)
        d = r + ref.r + gap
        assert clearly_so((ref.x + d * math.cos(t), d * math.sin(t)), "next to", ref, r) is ok
    assert clearly_so((0.9, 0.9), None, ref, r) and clearly_so((0.9, 0.9), "in front of", None, r)


def test_spot_rank_tries_the_admitted_commanded_point_first_then_clear_spots_with_room():
    """:func:`~reground_ppl.action.place.spot_rank` on a 3 cm object in front of (−x) a 5 cm
    reference: the commanded point first where its disc keeps off the reference's (even at less
    than :data:`CLEAR_MIN`, the showcase's ball), else ranked as any spot; clear spots with
    :data:`CLEAR_ROOM` before the other clear ones, before the rest."""
    from reground_ppl.action.place import CLEAR_MIN, CLEAR_ROOM, COMMANDED_MIN, clearly_so, spot_rank

    ref = Disc(0.4, 0.0, 0.05)
    r = 0.03

    def at(gap, angle=0.0):
        d = r + ref.r + gap
        return (ref.x - d * math.cos(math.radians(angle)), d * math.sin(math.radians(angle)))

    near = at(0.5 * (COMMANDED_MIN + CLEAR_MIN))  # off the disc, not clearly so
    assert not clearly_so(near, "in front of", ref, r)
    assert spot_rank(near, near, "in front of", ref, r) == 0
    assert spot_rank(near, at(0.05), "in front of", ref, r) == 3  # not the commanded point
    over = at(COMMANDED_MIN - 0.005)  # the commanded point over the reference's disc: ranked as any
    assert spot_rank(over, over, "in front of", ref, r) == 3
    assert spot_rank(at(CLEAR_ROOM + 0.005), near, "in front of", ref, r) == 1
    assert spot_rank(at(0.5 * (CLEAR_MIN + CLEAR_ROOM)), near, "in front of", ref, r) == 2
    assert spot_rank(at(0.05, 40.0), near, "in front of", ref, r) == 3  # 40° off the axis
    ranks = [spot_rank(s, near, "in front of", ref, r) for s in (at(0.05, 40.0), at(0.02), at(0.05), near)]
    assert sorted(ranks) == [0, 1, 2, 3]
    assert spot_rank((0.9, 0.9), (0.1, 0.1), None, ref, r) == 0
    # held hanging (a rim-held mug lands up to 2 cm off): the commanded point first only with the slack
    from reground_ppl.action.place import HANGING_SLACK

    close = at(COMMANDED_MIN + 0.5 * HANGING_SLACK)
    assert spot_rank(close, close, "in front of", ref, r) == 0
    assert spot_rank(close, close, "in front of", ref, r, HANGING_SLACK) > 0
    roomy = at(COMMANDED_MIN + HANGING_SLACK + 0.001)
    assert spot_rank(roomy, roomy, "in front of", ref, r, HANGING_SLACK) == 0
