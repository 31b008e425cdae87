"""Exact inference: the fast path and Pyro's enumeration against the brute-force reference."""

from __future__ import annotations

import itertools
import math

import pyro
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.errors import InferenceError
from reground_ppl.reasoning.brute import brute_eq13, brute_posterior
from reground_ppl.reasoning.exact import PYRO_MAX_SITES, exact_posterior, pyro_posterior
from reground_ppl.reasoning.factors import TableLikelihood
from reground_ppl.reasoning.model import Candidates, label_model, site_name
from reground_ppl.reasoning.paper import eq13, uniform_prior_posterior
from reground_ppl.vocabulary import vocabulary

CATS = vocabulary().categories
TOL = 1e-5


@st.composite
def candidate_sets(draw, max_anchors=6, max_k=3):
    """Random anchors, 1–max_k candidates each, priors with zeros (all-zero → uniform)."""
    n = draw(st.integers(1, max_anchors))
    labels, priors = [], []
    for _ in range(n):
        k = draw(st.integers(1, max_k))
        names = draw(st.lists(st.sampled_from(CATS), min_size=k, max_size=k, unique=True))
        w = draw(st.lists(st.integers(0, 6), min_size=k, max_size=k))
        w = [1] * k if sum(w) == 0 else w
        labels.append(tuple(names))
        priors.append([x / sum(w) for x in w])
    ids = [f"a{j}" for j in range(n)]
    return Candidates.build(ids, labels, priors)


def assert_same(post, ref, tol=TOL, map_too=True):
    assert torch.allclose(post.marginals, ref.marginals, atol=tol, rtol=0), (post.marginals, ref.marginals)
    assert abs(post.log_evidence - ref.log_evidence) < tol
    if map_too:
        assert abs(post.map_log_joint - ref.map_log_joint) < tol
        assert post.map_labels == ref.map_labels


@settings(max_examples=60)
@given(candidate_sets(), st.integers(0, 10_000))
def test_exact_equals_brute_force(cands, seed):
    lik = TableLikelihood(cands.n_anchors, seed=seed)
    assert_same(exact_posterior(cands, lik.log_prob, chunk=5), brute_posterior(cands, lik.log_prob_plain))


@settings(max_examples=8)
@given(candidate_sets(max_anchors=5), st.integers(0, 10_000))
def test_pyro_enumeration_equals_brute_force(cands, seed):
    lik = TableLikelihood(cands.n_anchors, seed=seed)
    assert_same(pyro_posterior(cands, lik.log_prob), brute_posterior(cands, lik.log_prob_plain))


def test_pyro_equals_fast_on_a_larger_scene():
    labels = [tuple(CATS[3 * j: 3 * j + 2]) for j in range(12)]
    g = torch.Generator().manual_seed(3)
    priors = [(lambda p: [p, 1 - p])(float(torch.rand((), generator=g))) for _ in labels]
    cands = Candidates.build([f"a{j}" for j in range(12)], labels, priors)
    lik = TableLikelihood(12, seed=5)
    fast, pyr = exact_posterior(cands, lik.log_prob), pyro_posterior(cands, lik.log_prob)
    assert_same(pyr, fast, tol=1e-9)
    assert pyr.extra["likelihood_calls"] == 2  # all 4096 configurations once + the MAP once


@settings(max_examples=30)
@given(candidate_sets(max_anchors=5), st.integers(0, 10_000))
def test_eq13_equals_its_brute_force_and_normalises_to_bayes(cands, seed):
    lik = TableLikelihood(cands.n_anchors, seed=seed)
    paper = eq13(cands, lik.log_prob, chunk=3)
    raw = paper.extra["eq13"]
    assert torch.allclose(raw, brute_eq13(cands, lik.log_prob_plain), atol=1e-12, rtol=1e-9)
    # normalised per anchor, Eq. 13 is the Bayes marginal (N_c and the uniform evidence cancel)
    bayes = exact_posterior(cands, lik.log_prob)
    assert torch.allclose(paper.marginals, bayes.marginals, atol=TOL)
    # … but the raw values are not a distribution
    if cands.n_configurations > 1:
        assert float(raw.sum(1).max()) < 1.0


def test_uniform_prior_baseline_ignores_the_perception():
    cands = Candidates.build(["a", "b"], [("mug", "pot"), ("ball", "apple")], [[0.9, 0.1], [0.5, 0.5]])
    flat = lambda c: torch.zeros(c.shape[0])  # noqa: E731 — the grounding says nothing
    u = uniform_prior_posterior(cands, flat)
    assert torch.allclose(u.marginals, torch.full((2, 2), 0.5, dtype=torch.float64))
    b = exact_posterior(cands, flat)
    assert torch.allclose(b.marginals, cands.prior)  # nothing learnt: posterior = prior


def test_decode_follows_itertools_product_order():
    cands = Candidates.build(["a", "b", "c"], [("mug",), ("pot", "cup", "can"), ("ball", "apple")],
                             [[1.0], [0.2, 0.3, 0.5], [0.5, 0.5]])
    idx = cands.decode(torch.arange(cands.n_configurations))
    assert [tuple(r) for r in idx.tolist()] == list(itertools.product(range(1), range(3), range(2)))


def test_chunking_does_not_change_the_answer():
    cands = Candidates.build([f"a{j}" for j in range(7)], [("mug", "pot", "cup")] * 7, [[0.5, 0.3, 0.2]] * 7)
    lik = TableLikelihood(7, seed=11)
    ref = exact_posterior(cands, lik.log_prob, chunk=1 << 20)
    for chunk in (1, 13, 256):
        assert_same(exact_posterior(cands, lik.log_prob, chunk=chunk), ref, tol=1e-12)


def test_scaling_the_likelihood_shifts_only_the_evidence():
    cands = Candidates.build([f"a{j}" for j in range(4)], [("mug", "pot")] * 4, [[0.7, 0.3]] * 4)
    lik = TableLikelihood(4, seed=2)
    a = exact_posterior(cands, lik.log_prob)
    b = exact_posterior(cands, lambda c: lik.log_prob(c) - 3.0)
    assert torch.allclose(a.marginals, b.marginals, atol=1e-12)
    assert abs((a.log_evidence - 3.0) - b.log_evidence) < 1e-12


def test_from_scene_uses_the_renormalised_top_k():
    scene = parse_scene({"anchors": [
        {"id": "x", "position": [0.3, 0.0, 0.05], "labels": {"apple": 0.5, "pear": 0.3, "peach": 0.1}},
        {"id": "y", "position": [0.5, 0.1, 0.05], "labels": {"mug": 0.0, "pot": 0.0}},
        {"id": "z", "position": [0.5, -0.1, 0.05], "labels": {"can": 0.7}}]})
    c = Candidates.from_scene(scene, 2)
    assert c.labels == (("apple", "pear"), ("mug", "pot"), ("can",))
    assert torch.allclose(c.prior[0, :2], torch.tensor([0.625, 0.375], dtype=torch.float64))
    assert torch.allclose(c.prior[1], torch.tensor([0.5, 0.5], dtype=torch.float64))  # all-zero → uniform
    assert c.n_configurations == 4 and c.sizes == (2, 2, 1)
    assert math.exp(float(c.log_listed[0, 0])) == pytest.approx(0.5)


def test_budget_refusal_names_importance():
    cands = Candidates.build([f"a{j}" for j in range(21)], [("mug", "pot")] * 21, [[0.5, 0.5]] * 21)
    with pytest.raises(InferenceError, match="importance"):
        exact_posterior(cands, lambda c: torch.zeros(c.shape[0]))
    with pytest.raises(InferenceError, match="importance"):
        eq13(cands, lambda c: torch.zeros(c.shape[0]))


def test_pyro_refuses_beyond_its_einsum_limit():
    n = PYRO_MAX_SITES + 1
    cands = Candidates.build([f"a{j}" for j in range(n)], [("mug", "pot")] * n, [[0.5, 0.5]] * n)
    with pytest.raises(InferenceError, match="einsum limit"):
        pyro_posterior(cands, lambda c: torch.zeros(c.shape[0]), budget=1 << 40)


def test_zero_likelihood_everywhere_and_nan_are_refused():
    cands = Candidates.build(["a", "b"], [("mug", "pot")] * 2, [[0.5, 0.5]] * 2)
    with pytest.raises(InferenceError, match="zero likelihood"):
        exact_posterior(cands, lambda c: torch.full((c.shape[0],), -math.inf))
    with pytest.raises(InferenceError, match="NaN"):
        exact_posterior(cands, lambda c: torch.full((c.shape[0],), math.nan))
    with pytest.raises(InferenceError, match="shape"):
        exact_posterior(cands, lambda c: torch.zeros(c.shape[0], 2))


def test_the_model_is_a_pyro_program_with_one_site_per_anchor_and_a_joint_factor():
    cands = Candidates.build(["a", "b", "c"], [("mug", "pot"), ("can",), ("ball", "apple")],
                             [[0.6, 0.4], [1.0], [0.3, 0.7]])
    lik = TableLikelihood(3, seed=4)
    pyro.set_rng_seed(0)
    tr = pyro.poutine.trace(label_model(cands, lik.log_prob, parallel=False)).get_trace()
    sites = [n for n, s in tr.nodes.items() if s["type"] == "sample"]
    assert sites == [site_name("a"), site_name("b"), site_name("c"), "grounding"]
    assert tr.nodes[site_name("b")]["is_observed"]  # one candidate: known
    idx = torch.tensor([[int(tr.nodes[site_name(a)]["value"]) for a in "abc"]])
    expected = float(cands.log_prior_of(idx)[0] + lik.log_prob(cands.to_nouns(idx))[0])
    assert float(tr.log_prob_sum()) == pytest.approx(expected, abs=1e-9)
    # no plate over anchors: nothing in the trace is a plate
    assert not any(s["type"] == "sample" and s["cond_indep_stack"] for s in tr.nodes.values())


@pytest.mark.parametrize("dense_bits", [22, 0])
def test_referent_probability_equals_brute_force(monkeypatch, dense_bits):
    import reground_ppl.reasoning.posterior as posterior

    monkeypatch.setattr(posterior, "DENSE_BITS", dense_bits)
    labels = [("mug", "pot"), ("bowl", "mug"), ("can", "cup"), ("mug", "cup", "pot")]
    priors = [[0.6, 0.4], [0.7, 0.3], [0.5, 0.5], [0.2, 0.5, 0.3]]
    cands = Candidates.build(list("abcd"), labels, priors)
    lik = TableLikelihood(4, seed=9)
    post = exact_posterior(cands, lik.log_prob, chunk=7, nouns={"mug", "cup"})
    configs = list(itertools.product(*(range(k) for k in cands.sizes)))
    idx = torch.tensor(configs)
    joint = lik.log_prob_plain(cands.to_nouns(idx)) + cands.log_prior_of(idx)
    p = torch.softmax(joint, 0)
    names = [cands.labels_of(c) for c in configs]
    mp = post.map_labels

    def pattern(ls):
        return tuple(l in ("mug", "cup") and l for l in ls)

    expected = sum(float(p[n]) for n, ls in enumerate(names) if pattern(ls) == pattern(mp))
    assert post.referent_probability == pytest.approx(expected, abs=1e-9)


@st.composite
def scenes(draw, max_anchors=5):
    """Scene documents: random positions, 1–3 listed labels (zeros allowed, sums ≤ 1)."""
    n = draw(st.integers(1, max_anchors))
    anchors = []
    for j in range(n):
        k = draw(st.integers(1, 3))
        names = draw(st.lists(st.sampled_from(CATS[:12]), min_size=k, max_size=k, unique=True))
        w = draw(st.lists(st.integers(0, 5), min_size=k, max_size=k))
        total = max(sum(w), 1) * draw(st.sampled_from([1.0, 1.25, 2.0]))
        anchors.append({"id": f"o{j}", "position": [draw(st.floats(0.0, 0.8)), draw(st.floats(-0.4, 0.4)), 0.03],
                        "labels": {nm: x / total for nm, x in zip(names, w)}})
    return parse_scene({"anchors": anchors})


@settings(max_examples=40)
@given(scenes(), st.sampled_from(CATS[:12]), st.integers(1, 3))
def test_exact_equals_brute_force_on_generated_scenes(scene, noun, k):
    from reground_ppl.language.program import Pick, Program, Ref
    from reground_ppl.reasoning.factors import SymbolicLikelihood

    lik = SymbolicLikelihood(scene, Program((Pick(Ref(noun)),)))
    cands = Candidates.from_scene(scene, k)
    fast, brute = exact_posterior(cands, lik.log_prob, chunk=4), brute_posterior(cands, lik.log_prob_plain)
    assert_same(fast, brute)  # ties (two-valued likelihood) go to the first configuration in both
    pyr = pyro_posterior(cands, lik.log_prob) if cands.n_configurations <= 64 else None
    if pyr is not None:
        assert_same(pyr, brute, map_too=False)
        assert abs(pyr.map_log_joint - brute.map_log_joint) < TOL  # a MAP (ties may differ)
