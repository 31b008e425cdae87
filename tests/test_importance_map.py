"""The importance sampler's joint-MAP estimate: no spurious relabelling in large scenes, and never
worse than the best sample (greedy moves are scored exactly)."""

import math
import random

import pytest
import torch

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.reasoning.exact import exact_posterior
from reground_ppl.reasoning.factors import TableLikelihood
from reground_ppl.reasoning.importance import importance_posterior, prior_proposal, refine_map
from reground_ppl.reasoning.model import Candidates
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


def scene(n, seed, first=None):
    rng = random.Random(seed)
    anchors = []
    for i in range(n):
        a, b = rng.sample(V.categories, 2)
        p = rng.uniform(0.55, 0.9)
        anchors.append({"id": f"o-{i}", "position": [rng.uniform(0, 0.8), rng.uniform(-0.4, 0.4), 0.03],
                        "labels": {a: p, b: 1 - p}})
    if first:
        anchors[0]["labels"] = first
    return parse_scene({"anchors": anchors})


def test_large_scene_relabels_only_the_implicated_anchor():
    s = scene(120, 0, first={"pot": 0.62, "mug": 0.38})
    mug = V.noun_index("mug")

    def loglik(configs):  # "the mug": grounded iff exactly anchor 0 is the mug
        ok = (configs[:, 0] == mug) & ((configs[:, 1:] == mug).sum(1) == 0)
        return torch.where(ok, math.log(0.98), math.log(0.01)).double()

    cands = Candidates.from_scene(s, 2)
    post = importance_posterior(prior_proposal(cands), loglik, samples=4000, seed=3)
    labels = post.map_labels
    assert labels[0] == "mug"
    for a, label in zip(s.anchors[1:], labels[1:]):
        assert label == a.top_label or a.labels.get("mug") is not None


def test_refined_map_matches_exact_and_beats_best_sample():
    s = scene(10, 1)
    cands = Candidates.from_scene(s, 2)
    f = TableLikelihood(10, seed=5, scale=1.0)
    exact = exact_posterior(cands, f.log_prob)
    post = importance_posterior(prior_proposal(cands), f.log_prob, samples=3000, seed=0)
    assert post.map_labels == exact.map_labels
    assert post.map_log_joint == pytest.approx(exact.map_log_joint, rel=1e-9, abs=1e-9)
    # from a deliberately poor start the greedy moves never lose score
    start = torch.zeros(10, dtype=torch.long)
    start_score = float(f.log_prob(cands.to_nouns(start[None]))[0] + cands.log_prior_of(start[None])[0])
    idx, score = refine_map(cands, f.log_prob, start, start_score, torch.zeros(10, 2))
    assert score >= start_score

