"""Anchoring: the Kalman tracker's gating, matching, assignment, acquire/re-acquire, fusion, revision."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.anchoring.matching import (
    FEATURES,
    MatchFunction,
    assign,
    category_similarity,
    colour_similarity,
    fit_match_function,
    load_match_function,
    time_similarity,
)
from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.anchoring.system import AnchoringSystem, candidate_count
from reground_ppl.anchoring.tracker import GATE_CHI2, AnchorTracker
from reground_ppl.errors import SceneError, WeightsError
from reground_ppl.perception.attributes import COLOUR_WORDS, Geometry, Observation

CATS = ("mug", "pot", "cup", "can", "ball")


def obs(position, category, colour="red", hist_bin=0, extent=0.07, t=0.0) -> Observation:
    p = np.asarray(category, dtype=float)
    h = np.zeros(256)
    h[hist_bin] = 1.0
    g = Geometry(tuple(position), 2 * position[2], 0.08, 0.08, 0.08)
    return Observation(np.asarray(position, dtype=float), p / p.sum(), h, {colour: 1.0}, {"big": 0.3, "small": 0.7},
                       {"cylindrical": 1.0}, extent, g, t)


# A fixed, hand-set match function: tests of the system logic must not depend on trained weights.
HAND = MatchFunction(weights=(2.0, 2.0, 3.0, -1.0, 1.0, 1.0), bias=-4.0, threshold=0.5)


# --- tracker --------------------------------------------------------------------------------


def test_mahalanobis_matches_the_textbook_formula():
    tr = AnchorTracker([0.3, 0.1, 0.05], 0.0)
    for k in range(1, 4):
        tr.predict(0.2 * k)
        tr.update([0.3 + 0.01 * k, 0.1, 0.05])
    tr.predict(1.0)
    z = np.array([[0.36, 0.12, 0.05], [0.3, 0.1, 0.05]])
    H, P, R, x = tr.kf.H, tr.kf.P, tr.kf.R, tr.kf.x
    S = H @ P @ H.T + R
    naive = [float((zi - H @ x) @ np.linalg.inv(S) @ (zi - H @ x)) for zi in z]
    assert np.allclose(tr.mahalanobis2(z), naive)


def test_gate_widens_through_an_occlusion_and_still_rejects_far_percepts():
    tr = AnchorTracker([0.4, 0.0, 0.05], 0.0)
    for k in range(1, 6):  # seen, static, for a second
        tr.predict(0.2 * k)
        tr.update([0.4, 0.0, 0.05])
    moved = np.array([[0.44, 0.02, 0.05]])  # put back 4.5 cm away after the occlusion
    far = np.array([[0.4, 0.3, 0.05]])
    tr_seen = AnchorTracker([0.4, 0.0, 0.05], 0.0)
    for k in range(1, 6):
        tr_seen.predict(0.2 * k)
        tr_seen.update([0.4, 0.0, 0.05])
    tr_seen.predict(1.2)
    d_seen = float(tr_seen.mahalanobis2(moved)[0])
    for k in range(6, 12):  # occluded: prediction only, 6 frames
        tr.predict(0.2 * k)
    d_occluded = float(tr.mahalanobis2(moved)[0])
    assert d_occluded < d_seen  # the gate grew while the anchor was unseen
    assert tr.gate(moved)[0]
    assert not tr.gate(far)[0]
    assert GATE_CHI2 == pytest.approx(21.108, abs=1e-2)


def test_constant_velocity_prediction_follows_a_carried_object():
    tr = AnchorTracker([0.2, -0.2, 0.05], 0.0)
    for k in range(1, 8):
        tr.predict(0.2 * k)
        tr.update([0.2 + 0.04 * k, -0.2 + 0.04 * k, 0.05])
    tr.predict(1.6)
    assert np.allclose(tr.position[:2], [0.2 + 0.04 * 8, -0.2 + 0.04 * 8], atol=0.01)
    assert tr.gate([[0.2 + 0.04 * 8, -0.2 + 0.04 * 8, 0.05]])[0]


# --- similarities and assignment ---------------------------------------------------------------


def test_category_similarity_follows_the_anchoring_formula():
    p = np.array([0.6, 0.4, 0.0, 0.0, 0.0])
    q = np.array([0.2, 0.8, 0.0, 0.0, 0.0])
    expected = np.mean([math.exp(-0.4 / 0.8), math.exp(-0.4 / 1.2)])
    assert category_similarity(p, q) == pytest.approx(expected)
    assert category_similarity(p, np.array([0, 0, 1.0, 0, 0])) == 0.0
    assert category_similarity(p, p) == pytest.approx(1.0)
    h = np.full(4, 0.25)
    assert colour_similarity(h, h) == pytest.approx(1.0)
    assert colour_similarity(np.array([1.0, 0, 0, 0]), np.array([0, 1.0, 0, 0])) == 0.0
    assert time_similarity(0.0) == pytest.approx(1.0)
    assert time_similarity(1.0) < time_similarity(0.2)


def _brute_force(prob, feasible, threshold):
    """Best set of disjoint pairs by enumeration (the reference for the Hungarian path)."""
    A, Q = prob.shape
    gain = np.log(prob / (1 - prob)) - math.log(threshold / (1 - threshold))
    best = 0.0
    for k in range(0, min(A, Q) + 1):
        for rows in itertools.combinations(range(A), k):
            for cols in itertools.permutations(range(Q), k):
                pairs = list(zip(rows, cols))
                if all(feasible[r, c] and gain[r, c] > 0 for r, c in pairs):
                    best = max(best, sum(gain[r, c] for r, c in pairs))
    return best


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_assignment_is_optimal_against_brute_force(A, Q, seed):
    rng = np.random.default_rng(seed)
    prob = rng.uniform(0.01, 0.99, (A, Q))
    feasible = rng.random((A, Q)) < 0.8
    pairs = assign(prob, feasible, 0.5)
    assert len({r for r, _ in pairs}) == len(pairs) == len({c for _, c in pairs})
    assert all(feasible[r, c] and prob[r, c] > 0.5 for r, c in pairs)
    gain = np.log(prob / (1 - prob))
    assert sum(gain[r, c] for r, c in pairs) == pytest.approx(_brute_force(prob, feasible, 0.5), abs=1e-9)


def test_time_balanced_weights_remove_the_marginal_time_effect():
    from reground_ppl.anchoring.matching import time_balanced_weights

    rng = np.random.default_rng(1)
    n = 2000
    t = rng.uniform(0.2, 1.0, n)
    y = (rng.random(n) < np.where(t < 0.5, 0.05, 0.7)).astype(float)  # time predicts the label
    X = np.zeros((n, len(FEATURES)))
    X[:, FEATURES.index("time")] = t
    w = time_balanced_weights(X, y)
    assert w.sum() == pytest.approx(n)
    plain = fit_match_function(X, y)
    balanced = fit_match_function(X, y, weight=w)
    k = FEATURES.index("time")
    assert abs(plain.weights[k]) > 3 and abs(balanced.weights[k]) < 0.5


def test_fit_match_function_separates_matches_from_non_matches():
    rng = np.random.default_rng(0)
    pos = rng.normal(0.8, 0.1, (300, len(FEATURES)))
    neg = rng.normal(0.2, 0.1, (300, len(FEATURES)))
    fn = fit_match_function(np.vstack([pos, neg]), np.r_[np.ones(300), np.zeros(300)])
    assert (fn.probability(pos) > 0.5).mean() > 0.98
    assert (fn.probability(neg) < 0.5).mean() > 0.98


def test_shipped_match_function_is_verified(tmp_path):
    fn = load_match_function()
    assert len(fn.weights) == len(FEATURES) and 0 < fn.threshold < 1
    # a pair that agrees on everything is a match, one that disagrees on everything is not
    assert fn.probability(np.array([1.0, 1.0, 1.0, 0.0, 1.0, 0.9])) > 0.8
    assert fn.probability(np.array([0.0, 0.0, 0.0, 1.0, 0.2, 0.5])) < 0.1
    # the same object back from under the hand after 1.4 s (time similarity 0.39) is re-acquired
    assert fn.probability(np.array([0.9, 0.99, 0.85, 0.08, 0.9, 0.39])) > fn.threshold
    bad = tmp_path / "matcher.json"
    bad.write_text('{"features": [], "weights": [], "bias": 0, "threshold": 0.5}\n')
    (tmp_path / "matcher.sha256").write_text("0" * 64 + "\n")
    with pytest.raises(WeightsError):
        load_match_function(bad)
    with pytest.raises(WeightsError):
        load_match_function(tmp_path / "absent.json")


# --- the system ------------------------------------------------------------------------------------


def _scene_obs(t, mug_pos=(0.3, 0.1, 0.05), ball_pos=(0.5, -0.2, 0.035), mug=(0.5, 0.4, 0.05, 0.05, 0.0)):
    return [obs(mug_pos, mug, "red", 3, 0.07, t), obs(ball_pos, (0.0, 0.0, 0.02, 0.02, 0.96), "blue", 200, 0.05, t)]


def test_acquire_then_reacquire_keeps_ids_and_fuses_the_running_mean():
    s = AnchoringSystem(CATS, match=HAND)
    r0 = s.step(_scene_obs(0.0), 0.0)
    assert sorted(r0.acquired) == ["ball-1", "mug-1"] and r0.reacquired == []
    r1 = s.step(_scene_obs(0.2, mug=(0.3, 0.6, 0.05, 0.05, 0.0)), 0.2)
    assert r1.acquired == [] and sorted(r1.reacquired) == ["ball-1", "mug-1"]
    mug = s.anchors["mug-1"]
    assert mug.n_obs == 2
    assert np.allclose(mug.perceptual, [0.4, 0.5, 0.05, 0.05, 0.0])  # (p1 + p2) / 2
    # the id is a name: it does not change when the fused label turns to pot
    labels = mug.labels()
    assert list(labels)[:2] == ["pot", "mug"] and len(labels) == 3  # max 0.5 ≤ 0.65 → three candidates
    assert labels["pot"] == pytest.approx(0.5, abs=1e-4) and labels["mug"] == pytest.approx(0.4, abs=1e-4)
    assert "mug-1" in s.anchors


def test_swapped_percept_order_does_not_swap_identities():
    s = AnchoringSystem(CATS, match=HAND)
    s.step(_scene_obs(0.0), 0.0)
    r = s.step(list(reversed(_scene_obs(0.2))), 0.2)
    assert r.assignment == ["ball-1", "mug-1"]


def test_an_anchor_survives_an_occlusion_and_is_retired_after_the_timeout():
    s = AnchoringSystem(CATS, match=HAND, timeout=2.0)
    for k in range(5):
        s.step(_scene_obs(0.2 * k), 0.2 * k)
    for k in range(5, 11):  # the mug is under the hand for 6 frames: only the ball is seen
        r = s.step(_scene_obs(0.2 * k)[1:], 0.2 * k)
        assert r.retired == []
    r = s.step(_scene_obs(2.2, mug_pos=(0.33, 0.12, 0.05)), 2.2)  # back, 3.6 cm from where it was
    assert r.assignment[0] == "mug-1" and r.acquired == []
    for k in range(12, 30):  # the mug is taken away for good
        r = s.step(_scene_obs(0.2 * k)[1:], 0.2 * k)
        if "mug-1" in r.retired:
            assert 0.2 * k - 2.2 > 2.0
            break
    assert "mug-1" not in s.anchors and "mug-1" in s.retired


def test_a_new_object_far_from_every_anchor_is_acquired():
    s = AnchoringSystem(CATS, match=HAND)
    s.step(_scene_obs(0.0), 0.0)
    extra = obs((0.6, 0.3, 0.05), (0.5, 0.4, 0.05, 0.05, 0.0), "red", 3, 0.07, 0.2)
    r = s.step(_scene_obs(0.2) + [extra], 0.2)
    assert r.acquired == ["mug-2"]


def test_belief_revision_survives_later_fusion():
    s = AnchoringSystem(CATS, match=HAND)
    pot_like = (0.38, 0.62, 0.0, 0.0, 0.0)
    s.step([obs((0.3, 0.1, 0.05), pot_like)], 0.0)
    aid = next(iter(s.anchors))
    assert aid == "pot-1"
    s.revise(aid, {"pot": 0.03, "mug": 0.97})  # what "the mug" in an instruction implied
    belief = dict(zip(CATS, s.anchors[aid].belief()))
    assert belief["mug"] == pytest.approx(0.97, abs=1e-6)
    for k in range(1, 11):  # ten more pot-ish views
        s.step([obs((0.3, 0.1, 0.05), pot_like, t=0.2 * k)], 0.2 * k)
    labels = s.anchors[aid].labels()
    assert list(labels)[0] == "mug" and labels["mug"] > 0.9
    # without the revision the same views say pot
    s2 = AnchoringSystem(CATS, match=HAND)
    for k in range(11):
        s2.step([obs((0.3, 0.1, 0.05), pot_like, t=0.2 * k)], 0.2 * k)
    assert list(s2.anchors["pot-1"].labels())[0] == "pot"
    with pytest.raises(SceneError):
        s.revise("nobody-1", {"mug": 1.0})
    with pytest.raises(SceneError):
        s.revise(aid, {"spaceship": 1.0})


def test_revision_keeps_mass_off_the_candidates():
    s = AnchoringSystem(CATS, match=HAND)
    s.step([obs((0.3, 0.1, 0.05), (0.5, 0.3, 0.2, 0.0, 0.0))], 0.0)
    a = s.anchors["mug-1"]
    s.revise("mug-1", {"mug": 0.1, "pot": 0.9})
    b = dict(zip(CATS, a.belief()))
    assert b["cup"] == pytest.approx(0.2)  # untouched
    assert b["pot"] == pytest.approx(0.8 * 0.9) and b["mug"] == pytest.approx(0.8 * 0.1)


@pytest.mark.parametrize("p,k", [(0.99, 1), (0.951, 1), (0.95, 2), (0.7, 2), (0.65, 3), (0.3, 3)])
def test_candidate_rule(p, k):
    assert candidate_count(p) == k


def test_scene_follows_the_contract():
    s = AnchoringSystem(CATS, match=HAND)
    s.step(_scene_obs(0.0) + [obs((0.85, 0.1, 0.05), (0.1, 0.1, 0.7, 0.1, 0.0), t=0.0)], 0.0)
    doc = s.scene().to_json()
    scene = parse_scene(doc)
    assert len(scene.anchors) == 3
    for a in scene.anchors:
        assert sum(a.labels.values()) <= 1 + 1e-9
        assert 1 <= len(a.labels) <= 3
        assert 0.0 <= a.position[0] <= 0.8  # clipped into the workspace
    ball = scene.anchor("ball-1")
    assert list(ball.labels) == ["ball"]  # max 0.96 > 0.95 → one label
    assert set(ball.attribute("color")) <= set(COLOUR_WORDS)


def test_time_must_not_go_backwards():
    s = AnchoringSystem(CATS, match=HAND)
    s.step([], 1.0)
    with pytest.raises(SceneError):
        s.step([], 0.5)


# --- a partial view that the classifier names otherwise ----------------------------------------------


def _cup_tracked(match=None):
    """A yellow cup seen for five frames as a cup, a ball far from it."""
    cup = (0.02, 0.02, 0.9, 0.04, 0.02)
    s = AnchoringSystem(CATS, match=match)
    for k in range(5):
        s.step(_scene_obs(0.2 * k, mug_pos=(0.65, -0.18, 0.07), mug=cup), 0.2 * k)
    return s


def test_a_view_read_as_another_category_in_the_gate_keeps_the_anchor():
    """Soak table 1: the cup, partly hidden behind the arm holding a bottle, read "can" 2 cm from
    its anchor; the shipped match function (category similarity 0) refused it and a second anchor
    ``can-1`` was acquired. Its place, colour and size say it is the cup."""
    import copy

    s = _cup_tracked()
    can = (0.02, 0.02, 0.02, 0.92, 0.02)
    t = 6.0  # after an action of five seconds
    seen = _scene_obs(t, mug_pos=(0.652, -0.16, 0.07), mug=can)
    before = copy.deepcopy(s)
    for a in before.anchors.values():
        a.tracker.predict(t)
    ids, feats, d2, _ = before.similarities(seen)
    assert before.match.probability(feats)[ids.index("cup-1"), 0] < s.match.threshold  # the matcher alone: a new anchor
    assert d2[ids.index("cup-1"), 0] <= s.gate
    r = s.step(seen, t)
    assert r.assignment == ["cup-1", "ball-1"] and r.acquired == [] and r.kept == ["cup-1"]
    cup = s.anchors["cup-1"]
    assert cup.n_obs == 6 and list(cup.labels(2))[0] == "cup"  # one odd view moves the running mean little
    assert np.linalg.norm(cup.position - (0.652, -0.16, 0.07)) < 0.02  # the filter updated towards it


def test_another_colour_or_size_or_a_percept_outside_the_gate_is_a_new_anchor():
    can = (0.02, 0.02, 0.02, 0.92, 0.02)
    for change in ("colour", "size", "far"):
        s = _cup_tracked()
        seen = _scene_obs(6.0, mug_pos=(0.80, 0.10, 0.07) if change == "far" else (0.652, -0.16, 0.07), mug=can)
        if change == "colour":
            seen[0].colour_hist = np.roll(seen[0].colour_hist, 100)
        if change == "size":
            seen[0].extent = 0.2
        r = s.step(seen, 6.0)
        assert r.kept == [] and r.acquired == ["can-1"] and "cup-1" in s.anchors, change
