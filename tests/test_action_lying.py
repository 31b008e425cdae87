"""A body lying on its side (shape word long: a lemon, a banana): its far half is hidden from the
camera, and its footprint's centre is moved to where the body's height says its far edge is."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.bench import run_trials
from reground_ppl.action.grasp import footprint_of

EYE = np.array([-0.30, 0.0, 0.62])  # the default camera's eye (table frame)


def _visible_lying_cylinder(cx: float, cy: float, r: float, length: float, phi: float, n: int = 4000) -> np.ndarray:
    """Points of a cylinder lying on the table (axis at yaw ``phi``) that face the camera: a convex
    body's surface is seen where its normal points towards the eye."""
    rng = np.random.default_rng(0)
    s = rng.uniform(-length / 2, length / 2, n)
    a = rng.uniform(0.0, 2 * math.pi, n)
    u = np.array([math.cos(phi), math.sin(phi), 0.0])
    v = np.array([-math.sin(phi), math.cos(phi), 0.0])
    normal = np.outer(np.cos(a), v) + np.outer(np.sin(a), [0.0, 0.0, 1.0])
    P = np.array([cx, cy, r]) + np.outer(s, u) + r * normal
    return P[np.einsum("ij,ij->i", normal, EYE - P) > 0]


@given(st.floats(0.15, 0.65), st.floats(-0.25, 0.25), st.floats(0.02, 0.04), st.floats(-math.pi, math.pi))
@settings(max_examples=60, deadline=None)
def test_a_lying_bodys_centre_is_found_across_its_hidden_half(cx, cy, r, phi):
    P = _visible_lying_cylinder(cx, cy, r, 3.0 * r, phi)

    def error(lying: bool) -> float:  # the centre's error along the short side (the fingers' closing)
        fp = footprint_of(P, lying=lying, eye=tuple(EYE[:2]))
        return abs((fp.x - cx) * -math.sin(fp.theta) + (fp.y - cy) * math.cos(fp.theta))

    assert error(True) <= 0.002
    assert error(True) <= error(False) + 1e-4


def test_a_lemon_lying_across_the_line_of_sight_is_put_down_where_commanded():
    # trial 284: a lemon lying with its long axis across the camera's line of sight; its percept's
    # centre was 1.3 cm short, the far finger came down on it, rolled it 2.5 cm off the hand's
    # axis, and it came to rest 3.2 cm (recorded 3.6 cm) off the commanded spot
    rec = run_trials(285, seed=0, only={284})["records"][0]
    assert rec["reason"] is None and rec["grasp"] == "body", rec
    assert rec["error_m"] <= 0.03, rec
