"""Importance sampling: consistency with exact inference, the three proposals, diagnostics, seeds."""

from __future__ import annotations

import math

import pytest
import torch

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.errors import InferenceError
from reground_ppl.language.program import Pick, Program, Ref
from reground_ppl.reasoning.exact import exact_posterior
from reground_ppl.reasoning.factors import SymbolicLikelihood, TableLikelihood
from reground_ppl.reasoning.importance import (effective_sample_size, importance_posterior, instruction_proposal,
                                               make_proposal, pareto_k, prior_proposal, program_nouns,
                                               pyro_importance, vocabulary_proposal)
from reground_ppl.reasoning.model import Candidates
from reground_ppl.vocabulary import vocabulary

CATS = vocabulary().categories


def random_candidates(n, k, seed):
    g = torch.Generator().manual_seed(seed)
    labels, priors = [], []
    for j in range(n):
        pick = torch.randperm(len(CATS), generator=g)[:k].tolist()
        labels.append(tuple(CATS[i] for i in pick))
        p = torch.rand(k, generator=g, dtype=torch.float64) + 0.05
        priors.append((p / p.sum()).tolist())
    return Candidates.build([f"a{j}" for j in range(n)], labels, priors)


def max_err(a, b):
    return float((a.marginals - b.marginals).abs().max())


@pytest.mark.parametrize("proposal", ["prior", "instruction"])
def test_importance_converges_to_exact_as_samples_grow(proposal):
    cands = random_candidates(8, 3, seed=1)
    lik = TableLikelihood(8, seed=7)
    exact = exact_posterior(cands, lik.log_prob)
    nouns = {cands.labels[2][1], cands.labels[5][2]}
    q = prior_proposal(cands) if proposal == "prior" else instruction_proposal(cands, nouns)
    errs = [max_err(importance_posterior(q, lik.log_prob, s, seed=3), exact) for s in (300, 3_000, 100_000)]
    assert errs[2] < errs[0] and errs[2] < 0.01, errs
    est = importance_posterior(q, lik.log_prob, 100_000, seed=3)
    assert abs(est.log_evidence - exact.log_evidence) < 0.02
    assert est.map_labels == exact.map_labels  # the best sample is the exact MAP here
    assert est.ess > 1000 and est.warning is None


def test_vocabulary_proposal_matches_full_vocabulary_enumeration():
    scene = parse_scene({"anchors": [
        {"id": "x", "position": [0.3, 0.0, 0.05], "labels": {"apple": 0.6, "pear": 0.25}},
        {"id": "y", "position": [0.5, 0.1, 0.05], "labels": {"mug": 0.5, "pot": 0.3, "cup": 0.1}}]})
    lik = TableLikelihood(2, seed=5)
    q = vocabulary_proposal(scene, 2, epsilon=0.2)
    full = q.target
    assert full.n_configurations == len(CATS) ** 2
    exact = exact_posterior(full, lik.log_prob)
    est = importance_posterior(q, lik.log_prob, 100_000, seed=0)
    assert max_err(est, exact) < 0.01
    assert abs(est.log_evidence - exact.log_evidence) < 0.02
    # the target prior: listed labels as listed, the remainder spread over the unlisted ones
    prior = full.prior
    pos = {n: i for i, n in enumerate(full.labels[0])}
    assert float(prior[0, pos["apple"]]) == pytest.approx(0.6)
    assert float(prior[0, pos["banana"]]) == pytest.approx(0.15 / (len(CATS) - 2))
    assert float(prior[1, pos["cup"]]) == pytest.approx(0.1)  # beyond the top-2, still its own mass
    assert float(prior.sum(1).max()) == pytest.approx(1.0)


def test_same_seed_same_answer_other_seed_other_answer():
    cands = random_candidates(10, 2, seed=4)
    lik = TableLikelihood(10, seed=4)
    q = prior_proposal(cands)
    a, b = (importance_posterior(q, lik.log_prob, 2000, seed=9) for _ in range(2))
    c = importance_posterior(q, lik.log_prob, 2000, seed=10)
    assert torch.equal(a.marginals, b.marginals) and a.log_evidence == b.log_evidence
    assert not torch.equal(a.marginals, c.marginals)


def test_pyro_vectorized_importance_weights_agree_with_ours():
    cands = random_candidates(6, 3, seed=2)
    lik = TableLikelihood(6, seed=2)
    q = instruction_proposal(cands, {cands.labels[0][1]})
    log_w, idx = pyro_importance(q, lik.log_prob, 4000, seed=1)
    ours = lik.log_prob(cands.to_nouns(idx)) + cands.log_prior_of(idx) - q.log_q_of(idx)
    assert torch.allclose(log_w, ours, atol=1e-9)
    # and they estimate the same posterior
    exact = exact_posterior(cands, lik.log_prob)
    w = torch.softmax(log_w, 0)
    marg0 = torch.stack([(w * (idx[:, 0] == k)).sum() for k in range(3)])
    assert float((marg0 - exact.marginals[0]).abs().max()) < 0.05


def test_instruction_proposal_raises_named_candidates_and_keeps_support():
    cands = Candidates.build(["a", "b", "c"], [("pot", "mug"), ("bowl", "mug"), ("can", "cup")],
                             [[0.6, 0.4], [0.9, 0.1], [0.8, 0.2]])
    q = instruction_proposal(cands, {"mug"}, weight=0.5).log_q.exp()
    # α = 0.5 shared by the two "mug" contenders in proportion to their prior 0.4 : 0.1
    a, b = 0.5 * 0.4 / 0.5, 0.5 * 0.1 / 0.5
    assert float(q[0, 1]) == pytest.approx((1 - a) * 0.4 + a)
    assert float(q[1, 1]) == pytest.approx((1 - b) * 0.1 + b)
    assert torch.allclose(q[2], cands.prior[2])  # names nothing: its prior
    assert bool((q[cands.prior > 0] > 0).all())
    assert torch.allclose(q.sum(1), torch.ones(3, dtype=torch.float64))


def test_vocabulary_proposal_matches_the_prior_beyond_the_top_k():
    scene = parse_scene({"anchors": [
        {"id": "x", "position": [0.3, 0.0, 0.05], "labels": {"apple": 0.5, "pear": 0.2, "peach": 0.1}},
        {"id": "y", "position": [0.5, 0.1, 0.05], "labels": {"mug": 0.7, "pot": 0.3}}]})
    q = vocabulary_proposal(scene, 2).log_q.exp()
    full = Candidates.full_vocabulary(scene).prior
    assert torch.allclose(q[0], full[0], atol=1e-12)  # 0.3 beyond the top-2 ≥ ε: q = the prior
    pos = {n: i for i, n in enumerate(Candidates.full_vocabulary(scene).labels[0])}
    assert float(q[1, pos["mug"]]) == pytest.approx(0.7) and float(q[1, pos["cup"]]) == 0.0  # nothing beyond
    boosted = vocabulary_proposal(scene, 2, {"cup"}).log_q.exp()
    assert float(boosted[0, pos["cup"]]) > 0.4  # the only anchor where "cup" has prior mass


def test_ess_and_low_ess_warning():
    assert effective_sample_size(torch.zeros(500, dtype=torch.float64)) == pytest.approx(500)
    cands = Candidates.build([f"a{j}" for j in range(10)], [("mug", "pot")] * 10, [[0.5, 0.5]] * 10)
    # only the all-"pot" configuration grounds: the prior proposal rarely hits it
    lik = lambda c: torch.where((c == vocabulary().noun_index("pot")).all(1), 0.0, -40.0)  # noqa: E731
    post = importance_posterior(prior_proposal(cands), lik, 2000, seed=0)
    assert post.ess < 100 and "effective sample size" in post.warning


def test_pareto_k_flags_heavy_tails():
    g = torch.Generator().manual_seed(0)
    light = torch.rand(5000, generator=g, dtype=torch.float64).log()  # bounded weights
    heavy = torch.distributions.StudentT(1.0).sample((5000,)).abs().log().double()  # k ≈ 1
    k_light, k_heavy = pareto_k(light), pareto_k(heavy)
    assert k_light is None or k_light < 0.5
    assert k_heavy is not None and k_heavy > 0.7
    assert pareto_k(torch.zeros(5, dtype=torch.float64)) is None  # too few samples
    # a finite configuration space: the same few weights drawn again → no meaningful fit
    clumps = torch.tensor([0.0, -0.5, -1.0, -3.0], dtype=torch.float64).repeat(1250)
    assert pareto_k(clumps) is None


def test_two_hundred_anchors_answer_through_importance():
    n = 200
    cands = random_candidates(n, 2, seed=8)
    lik = TableLikelihood(n, seed=8)
    post = importance_posterior(prior_proposal(cands), lik.log_prob, 4000, seed=0, chunk=1024)
    assert post.marginals.shape == (n, 2) and torch.isfinite(post.marginals).all()
    assert torch.allclose(post.marginals.sum(1), torch.ones(n, dtype=torch.float64))


def test_importance_bad_sizes_are_refused():
    cands = random_candidates(3, 2, seed=0)
    with pytest.raises(InferenceError, match="samples"):
        importance_posterior(prior_proposal(cands), TableLikelihood(3).log_prob, 0)
    with pytest.raises(InferenceError, match="proposal"):
        make_proposal("bogus", None, None, 2)


def test_symbolic_showcase_through_importance_matches_exact():
    scene = parse_scene({"held": "b", "anchors": [
        {"id": "b", "position": [0.3, 0.0, 0.03], "labels": {"ball": 0.9, "orange": 0.1}},
        {"id": "p", "position": [0.5, 0.1, 0.05], "labels": {"pot": 0.62, "mug": 0.38}},
        {"id": "w", "position": [0.5, -0.2, 0.05], "labels": {"bowl": 0.7, "plate": 0.3}}]})
    program = Program((Pick(Ref("mug")),))
    lik = SymbolicLikelihood(scene, program)
    cands = Candidates.from_scene(scene, 2)
    exact = exact_posterior(cands, lik, nouns=program_nouns(program))
    for name in ("prior", "instruction", "vocabulary"):
        q = make_proposal(name, scene, program, 2, cands)
        est = importance_posterior(q, lik, 20_000, seed=1, nouns=program_nouns(program))
        j = 1
        assert est.label_probability(j, "mug") == pytest.approx(exact.label_probability(j, "mug"), abs=0.02), name
        assert est.referent_probability == pytest.approx(exact.referent_probability, abs=0.02)
    assert math.isfinite(exact.log_evidence)
