"""Relabelling with the learned grounder (the shipped weights): CONTRACT's "done when", the issue's
correctness cases, exact = Pyro = brute force on the real likelihood, and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from reground_ppl.anchoring.scene import load_scene, parse_scene
from reground_ppl.cli import main
from reground_ppl.errors import WeightsError
from reground_ppl.language import parse_instruction
from reground_ppl.reasoning.brute import brute_posterior
from reground_ppl.reasoning.exact import exact_posterior, pyro_posterior
from reground_ppl.reasoning.importance import importance_posterior, make_proposal, program_nouns
from reground_ppl.reasoning.model import Candidates
from reground_ppl.reasoning.relabel import BeliefState, relabel

HELD = Path(__file__).parent / "data" / "showcase_held.json"


@pytest.fixture(scope="module")
def grounder():
    from reground_ppl.grounding.weights import load_grounder

    try:
        return load_grounder()
    except WeightsError as exc:  # the grounder helper ships models/grounder.*
        pytest.skip(f"no shipped grounder weights: {exc}")


@pytest.fixture
def showcase(showcase_path):
    return load_scene(str(showcase_path))


def likelihood(grounder, scene, text):
    from reground_ppl.grounding.likelihood import GroundingLikelihood

    program = parse_instruction(text)
    return program, GroundingLikelihood(grounder, scene, program, held=scene.held)


def cli_json(capsys, *argv):
    assert main(["relabel", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_done_when_showcase_pot_becomes_mug(grounder, capsys, showcase_path):
    for argv in ((str(showcase_path), "drop it in front of the mug", "--held", "ball-1"),
                 (str(HELD), "drop it in front of the mug")):
        doc = cli_json(capsys, *argv)
        anchors = {a["id"]: a for a in doc["anchors"]}
        assert anchors["pot-1"]["relabelled"] and anchors["pot-1"]["after"] == "mug"
        assert anchors["pot-1"]["posterior"]["mug"] >= 0.9
        assert [a for a in anchors if anchors[a]["relabelled"]] == ["pot-1"]
        assert doc["method"] == "exact" and doc["configurations"] == 64
        assert doc["grounding"]["grounded"] is True
        assert doc["grounding"]["steps"][0]["reference"] == "pot-1"
        assert doc["clarification"] is None


@pytest.mark.parametrize("method", ["importance", "paper", "pyro"])
def test_showcase_every_method(grounder, capsys, method):
    doc = cli_json(capsys, str(HELD), "drop it in front of the mug", "--method", method, "--samples", "4000")
    assert doc["method"] == method
    assert doc["map_configuration"]["pot-1"] == "mug"
    assert sum(a["relabelled"] for a in doc["anchors"]) == 1


def test_consistent_instruction_relabels_nothing(grounder, showcase):
    r = relabel(showcase, parse_instruction("pick up the ball in front of the can"), grounder=grounder)
    assert r.relabelled == {}
    assert r.grounding["steps"][0]["target"] == "ball-1"


def test_target_relabel_apple_to_pear(grounder, showcase):
    r = relabel(showcase, parse_instruction("pick up the pear"), grounder=grounder)
    assert r.relabelled == {"apple-1": ("apple", "pear")}
    assert r.grounding["steps"][0]["target"] == "apple-1"


def test_relational_relabel_of_the_reference(grounder, showcase):
    r = relabel(showcase, parse_instruction("pick up the bowl in front of the mug"), grounder=grounder)
    assert r.relabelled == {"pot-1": ("pot", "mug")}
    assert r.grounding["steps"][0]["target"] == "bowl-1"


def test_no_candidate_relabels_nothing(grounder, showcase):
    r = relabel(showcase, parse_instruction("pick up the banana"), grounder=grounder)
    assert r.relabelled == {}
    assert r.grounding["grounded"] is False


def test_two_candidates_ask_for_clarification(grounder, showcase):
    scene = showcase.with_held("ball-1").with_labels({"bowl-1": {"bowl": 0.6, "mug": 0.4}})
    r = relabel(scene, parse_instruction("drop it in front of the mug"), grounder=grounder)
    assert r.clarification is not None and "black pot" in r.clarification and "white bowl" in r.clarification


def test_the_papers_sequence(grounder, showcase):
    state = BeliefState(showcase, grounder=grounder)
    first = state.tell("pick up the ball in front of the can")
    assert first.relabelled == {} and state.scene.held == "ball-1"
    second = state.tell("drop it in front of the mug")
    assert second.relabelled == {"pot-1": ("pot", "mug")}
    assert {a.id: a.top_label for a in state.scene.anchors} == {
        "can-1": "can", "ball-1": "ball", "ball-2": "ball", "pot-1": "mug", "bowl-1": "bowl", "apple-1": "apple"}


def test_exact_pyro_brute_agree_on_the_real_likelihood(grounder, showcase):
    scene = showcase.with_held("ball-1")
    for text in ("drop it in front of the mug", "pick up the ball in front of the can"):
        _, lik = likelihood(grounder, scene, text)
        cands = Candidates.from_scene(scene, 2)
        brute = brute_posterior(cands, lik.log_prob_plain)
        for post in (exact_posterior(cands, lik.log_prob), pyro_posterior(cands, lik.log_prob)):
            assert torch.allclose(post.marginals, brute.marginals, atol=1e-5)
            assert abs(post.log_evidence - brute.log_evidence) < 1e-5
            assert post.map_labels == brute.map_labels


def test_importance_approaches_exact_on_the_real_likelihood(grounder, showcase):
    scene = showcase.with_held("ball-1")
    program, lik = likelihood(grounder, scene, "drop it in front of the mug")
    cands = Candidates.from_scene(scene, 2)
    exact = exact_posterior(cands, lik.log_prob)
    errs = []
    for s in (200, 20_000):
        q = make_proposal("instruction", scene, program, 2, cands)
        est = importance_posterior(q, lik.log_prob, s, seed=0, nouns=program_nouns(program))
        errs.append(float((est.marginals - exact.marginals).abs().max()))
    assert errs[1] < 0.02 and errs[1] <= errs[0]


def test_two_hundred_anchors_answer_through_auto(grounder, tmp_path, capsys):
    from reground_ppl.reasoning.bench import random_scene

    scene = random_scene(200, 2, seed=1)
    path = tmp_path / "big.json"
    path.write_text(json.dumps(scene.to_json()))
    name = scene.anchors[7].top_labels(2)[1][0]
    doc = cli_json(capsys, str(path), f"pick up the {name.replace('_', ' ')}", "--samples", "3000")
    assert doc["method"] == "importance" and doc["samples"] == 3000 and doc["configurations"] is None
    assert len(doc["anchors"]) == 200 and doc["ess"] > 0


def test_top_k_three_and_text_output(grounder, capsys):
    assert main(["relabel", str(HELD), "drop it in front of the mug", "--top-k", "3"]) == 0
    out = capsys.readouterr().out
    assert "RELABELLED pot -> mug" in out


def test_out_writes_the_revised_scene(grounder, tmp_path):
    out = tmp_path / "revised.json"
    assert main(["relabel", str(HELD), "drop it in front of the mug", "--out", str(out)]) == 0
    revised = parse_scene(json.loads(out.read_text()))
    assert revised.anchor("pot-1").top_label == "mug"
