"""The tracker's noise model (process noise Q, its cap) and keeping anchors through long absences.

The process noise ``Q(Δ) = σ_a² diag₃[[Δ⁴/4, Δ³/2], [Δ³/2, Δ²]]`` is what lets an anchor that goes
unseen grow its uncertainty even after many static observations have shrunk its velocity
variance: with Q removed from :meth:`AnchorTracker.predict` (``Q = 0``) the textbook step, the
growth of an unseen anchor, the cap's velocity gain (all three gaps), Q's scaling with ``σ_a`` and
an object pushed 12 cm while hidden (kept only through the grown gate) fail: 7 tests.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.anchoring.system import AnchoringSystem
from reground_ppl.anchoring.tracker import AnchorTracker
from reground_ppl.perception.camera import DEFAULT_CAMERA, _rays
from reground_ppl.perception.pipeline import Percepts, View

from test_anchoring_system import CATS, HAND, _scene_obs


def _static(track_frames: int = 50, dt: float = 0.2, p=(0.4, 0.0, 0.05)) -> AnchorTracker:
    tr = AnchorTracker(list(p), 0.0)
    for k in range(1, track_frames + 1):
        tr.predict(dt * k)
        tr.update(list(p))
    return tr


def _naive_predict(x, P, dt, var):
    """Textbook constant-velocity prediction per axis, written out without filterpy."""
    F1 = np.array([[1.0, dt], [0.0, 1.0]])
    Q1 = var * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    F = np.kron(np.eye(3), F1)
    Q = np.kron(np.eye(3), Q1)
    return F @ x, F @ P @ F.T + Q


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 1.0), st.floats(0.05, 2.0), st.integers(0, 2**31 - 1))
def test_predict_is_the_textbook_constant_velocity_step_with_process_noise(dt, sigma_a, seed):
    rng = np.random.default_rng(seed)
    tr = AnchorTracker(list(rng.uniform(0, 0.5, 3)), 0.0, sigma_accel=sigma_a, sigma_max=10.0)
    A = rng.normal(size=(6, 6)) * 0.01
    tr.kf.P = A @ A.T + np.eye(6) * 1e-4  # any positive definite covariance
    tr.kf.x = rng.normal(size=6) * 0.1
    x, P = _naive_predict(tr.kf.x.copy(), tr.kf.P.copy(), dt, sigma_a**2)
    tr.predict(dt)
    assert np.allclose(tr.kf.x, x, atol=1e-12)
    assert np.allclose(tr.kf.P, P, rtol=1e-9, atol=1e-14)


def test_an_unseen_static_anchor_grows_its_uncertainty_by_the_process_noise():
    tr = _static()
    before = np.diag(tr.kf.P)[[0, 2, 4]].copy()
    dt = 0.3
    tr.predict(10.0 + dt)  # unseen for 0.3 s
    grown = np.diag(tr.kf.P)[[0, 2, 4]] - before
    q_pos = tr.sigma_accel**2 * dt**4 / 4  # the white-noise acceleration's share of the growth
    assert np.all(grown >= q_pos)
    # and the velocity's variance stays at Q's steady state instead of collapsing to nothing
    assert tr.kf.P[1, 1] > 0.05**2


def test_after_a_long_static_track_an_object_put_back_nearby_is_still_inside_the_gate():
    tr = _static()
    tr.predict(10.0 + 1.6)  # eight frames under the hand
    assert tr.gate([[0.43, 0.02, 0.05]])[0]  # put back 3.6 cm away
    assert not tr.gate([[0.4, 0.3, 0.05]])[0]  # across the table: a new percept


def test_the_growth_is_capped_and_the_covariance_stays_positive_definite():
    tr = _static()
    tr.predict(10.0 + 600.0)  # ten minutes unseen (a long session)
    sd = np.sqrt(np.diag(tr.kf.P))
    assert np.allclose(sd[[0, 2, 4]], tr.sigma_max)
    assert np.all(np.linalg.eigvalsh(tr.kf.P) > 0)
    assert tr.gate([[0.4 + 0.1, 0.0, 0.05]])[0]  # 10 cm: within the capped gate
    assert not tr.gate([[0.4 + 0.4, 0.0, 0.05]])[0]


@pytest.mark.parametrize("gap", [1.4, 5.0, 30.0])
def test_the_cap_keeps_the_velocity_gain_of_the_uncapped_filter(gap):
    """An object found 5 cm from where it was ``gap`` seconds ago moved 5 cm in that time: the
    capped filter's velocity is the uncapped one's (≈ 2 · 5 cm / gap), and the next frame's
    prediction stays by the percept (scaling the position rows alone made it 2 m/s and 40 cm)."""
    capped, free = _static(), _static()
    free.sigma_max = 10.0  # never reached: the textbook filter
    for tr in (capped, free):
        tr.predict(10.0 + gap)
        tr.update([0.45, 0.0, 0.05])
    assert np.sqrt(np.diag(capped.kf.P))[0] < np.sqrt(np.diag(free.kf.P))[0]  # the cap acted
    assert capped.velocity[0] == pytest.approx(free.velocity[0], rel=0.1)
    assert capped.velocity[0] < 0.2 / gap
    capped.predict(10.0 + gap + 0.2)
    assert abs(capped.position[0] - 0.45) < 0.015


def test_process_noise_scales_with_sigma_accel():
    quiet, loud = _static(), _static()
    quiet.sigma_accel, loud.sigma_accel = 0.1, 1.0
    dt = 0.3
    quiet.predict(10.0 + dt)
    loud.predict(10.0 + dt)
    # the F P Fᵀ term is shared; what differs is Q's position entry, (1.0² − 0.1²) Δ⁴/4
    assert loud.kf.P[0, 0] - quiet.kf.P[0, 0] == pytest.approx((1.0 - 0.01) * dt**4 / 4, rel=1e-9)


# --- keeping anchors while unseen -----------------------------------------------------------------


def _table_depth(camera=DEFAULT_CAMERA) -> np.ndarray:
    """Metric depth of the empty table plane z = 0 for every pixel (the rays hit it)."""
    rays = _rays(camera, camera.height, camera.width)
    return (-camera.translation[2] / rays[..., 2]).astype(np.float32)


def test_view_tells_seen_through_from_occupied_and_hidden():
    cam = DEFAULT_CAMERA
    depth = _table_depth(cam)
    p = np.array([[0.45, 0.05, 0.03]])
    assert View(cam, depth).seen_through(p)[0] == 1  # the ray reaches the table behind it
    z_p = float((p[0] - cam.translation) @ cam.rotation[:, 2])
    u, v = np.rint(cam.project(p)[0]).astype(int)
    at = depth.copy()
    at[v - 3: v + 4, u - 3: u + 4] = z_p  # a surface right there
    assert View(cam, at).seen_through(p)[0] == 0
    front = depth.copy()
    front[v - 3: v + 4, u - 3: u + 4] = z_p - 0.2  # something between the camera and it
    assert View(cam, front).seen_through(p)[0] == -1
    assert View(cam, depth).seen_through([[0.4, 3.0, 0.03]])[0] == -2  # out of view
    assert View(cam, depth).empty((0.45, 0.05, 0.03), 0.06)
    assert not View(cam, front).empty((0.45, 0.05, 0.03), 0.06)


def test_an_anchor_hidden_for_long_keeps_its_state_and_is_reacquired():
    cam = DEFAULT_CAMERA
    s = AnchoringSystem(CATS, match=HAND, timeout=2.0)
    for k in range(5):
        s.step(_scene_obs(0.2 * k), 0.2 * k)
    mug = s.anchors["mug-1"]
    u, v = np.rint(cam.project(np.array([mug.position]))[0]).astype(int)
    hidden = _table_depth(cam)
    hidden[max(v - 40, 0): v + 40, max(u - 40, 0): u + 40] = 0.3  # a tall object put in front of it
    t = 1.0
    for k in range(60):  # twelve seconds of frames, and a 20 s arm action in the middle
        t += 20.0 if k == 30 else 0.2
        r = s.step(Percepts(_scene_obs(t)[1:], View(cam, hidden)), t)
        assert r.retired == []
    assert "mug-1" in s.anchors and np.allclose(s.anchors["mug-1"].position, (0.3, 0.1, 0.05), atol=0.01)
    r = s.step(Percepts(_scene_obs(t + 0.2, mug_pos=(0.32, 0.11, 0.05)), View(cam, _table_depth(cam))), t + 0.2)
    assert r.assignment[0] == "mug-1" and r.acquired == []


def test_an_object_pushed_while_hidden_is_reacquired_through_the_grown_gate():
    """Under the hand for a 5 s action, the mug is pushed 12 cm: beyond the matcher's 10 cm reach,
    its old place still hidden (no evidence to relocate). Only the gate that Q grew while the mug
    was unseen admits the percept; with Q removed the gate stays ~5 cm and the mug is a new anchor."""
    cam = DEFAULT_CAMERA
    s = AnchoringSystem(CATS, match=HAND, timeout=2.0)
    for k in range(50):  # ten seconds seen, static: the velocity variance settles at Q's level
        s.step(Percepts(_scene_obs(0.2 * k), View(cam, _table_depth(cam))), 0.2 * k)
    mug = s.anchors["mug-1"]
    u, v = np.rint(cam.project(np.array([mug.position]))[0]).astype(int)
    hidden = _table_depth(cam)
    hidden[max(v - 40, 0): v + 40, max(u - 40, 0): u + 40] = 0.3  # the hand over the mug's place
    t = 9.8 + 5.0
    r = s.step(Percepts(_scene_obs(t)[1:], View(cam, hidden)), t)
    assert r.retired == []
    pushed = (0.42, 0.1, 0.05)
    assert np.linalg.norm(np.subtract(pushed, mug.position)) > s.reach
    t += 0.2
    r = s.step(Percepts(_scene_obs(t, mug_pos=pushed), View(cam, hidden)), t)
    assert r.assignment == ["mug-1", "ball-1"] and r.acquired == [] and r.relocated == []
    assert np.linalg.norm(s.anchors["mug-1"].position - pushed) < 0.02


def test_an_anchor_whose_place_is_seen_empty_is_retired_after_the_misses():
    cam = DEFAULT_CAMERA
    s = AnchoringSystem(CATS, match=HAND, timeout=2.0, misses=5)
    for k in range(5):
        s.step(_scene_obs(0.2 * k), 0.2 * k)
    empty = View(cam, _table_depth(cam))
    t = 0.8 + 30.0  # an arm action of 30 s: long past the timeout, but only one frame of evidence
    r = s.step(Percepts(_scene_obs(t)[1:], empty), t)
    assert r.retired == []
    retired_at = None
    for k in range(1, 10):
        r = s.step(Percepts(_scene_obs(t + 0.2 * k)[1:], empty), t + 0.2 * k)
        if "mug-1" in r.retired:
            retired_at = k
            break
    assert retired_at == 4  # the fifth frame showing its place empty
    assert "ball-1" in s.anchors


def test_misses_must_be_positive():
    from reground_ppl.errors import SceneError

    with pytest.raises(SceneError):
        AnchoringSystem(CATS, match=HAND, misses=0)


# --- re-acquiring an object seen far from its emptied place ----------------------------------------


def _tracked(cam=DEFAULT_CAMERA) -> AnchoringSystem:
    s = AnchoringSystem(CATS, match=HAND, timeout=2.0)
    for k in range(5):
        s.step(Percepts(_scene_obs(0.2 * k), View(cam, _table_depth(cam))), 0.2 * k)
    return s


def test_an_object_seen_far_from_its_emptied_place_keeps_its_anchor():
    cam = DEFAULT_CAMERA
    s = _tracked(cam)
    t = 1.0  # from one frame to the next the arm pushed the mug 20 cm: outside its gate and the matcher's reach
    r = s.step(Percepts(_scene_obs(t, mug_pos=(0.30, -0.10, 0.05)), View(cam, _table_depth(cam))), t)
    assert r.assignment == ["mug-1", "ball-1"] and r.acquired == [] and r.relocated == ["mug-1"]
    mug = s.anchors["mug-1"]
    assert np.allclose(mug.position, (0.30, -0.10, 0.05), atol=1e-6) and mug.n_obs == 6
    assert np.allclose(np.sqrt(np.diag(mug.tracker.kf.P))[[0, 2, 4]], 0.01)  # a fresh filter: motion unknown
    r = s.step(Percepts(_scene_obs(t + 0.2, mug_pos=(0.30, -0.10, 0.05)), View(cam, _table_depth(cam))), t + 0.2)
    assert r.assignment == ["mug-1", "ball-1"] and r.relocated == []  # then tracked as before


def test_a_look_alike_does_not_take_an_anchor_whose_place_is_not_seen_empty():
    cam = DEFAULT_CAMERA
    s = _tracked(cam)
    mug = s.anchors["mug-1"]
    u, v = np.rint(cam.project(np.array([mug.position]))[0]).astype(int)
    hidden = _table_depth(cam)
    hidden[max(v - 40, 0): v + 40, max(u - 40, 0): u + 40] = 0.3  # something in front of the mug's place
    t = 1.0
    r = s.step(Percepts(_scene_obs(t, mug_pos=(0.30, -0.10, 0.05)), View(cam, hidden)), t)
    assert r.acquired == ["mug-2"] and r.relocated == [] and "mug-1" in s.anchors
    assert np.allclose(s.anchors["mug-1"].position, (0.3, 0.1, 0.05), atol=0.01)


def test_an_object_of_another_colour_is_a_new_anchor_and_no_view_is_no_evidence():
    cam = DEFAULT_CAMERA
    s = _tracked(cam)
    green = _scene_obs(1.0, mug_pos=(0.30, -0.10, 0.05))
    green[0].colour_hist = np.roll(green[0].colour_hist, 100)  # the same shape, another colour
    r = s.step(Percepts(green, View(cam, _table_depth(cam))), 1.0)
    assert r.acquired == ["mug-2"] and r.relocated == []
    s = _tracked(cam)
    r = s.step(_scene_obs(1.0, mug_pos=(0.30, -0.10, 0.05)), 1.0)  # a plain list: no view to tell the place empty
    assert r.acquired == ["mug-2"] and r.relocated == []
