"""Relabelling correctness on the rule-based likelihood (no learned weights needed), belief
revision, clarification, the JSON document, and the CLI's bad inputs."""

from __future__ import annotations

import json

import pytest

from reground_ppl.anchoring.scene import load_scene
from reground_ppl.cli import main
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.reasoning.factors import SymbolicLikelihood
from reground_ppl.reasoning.relabel import BeliefState, relabel, revise


@pytest.fixture
def showcase(showcase_path):
    return load_scene(str(showcase_path))


def run(scene, program, miss=0.01, **kw):
    lik = SymbolicLikelihood(scene, program, miss=miss)
    return relabel(scene, program, lik, ground_fn=lambda s, p, labels: lik.ground(labels), **kw)


DROP_MUG = Program((Place(IT, "in front of", Ref("mug")),))
PICK_BALL_CAN = Program((Pick(Ref("ball", (), (Relation("in front of", Ref("can")),))),))


@pytest.mark.parametrize("method", ["exact", "pyro", "importance", "paper", "auto"])
def test_showcase_pot_becomes_mug(showcase, method):
    r = run(showcase.with_held("ball-1"), DROP_MUG, method=method)
    assert r.relabelled == {"pot-1": ("pot", "mug")}
    pot = next(a for a in r.anchors if a.id == "pot-1")
    assert pot.posterior["mug"] >= 0.9
    assert r.grounding["grounded"] and r.grounding["steps"][0]["reference"] == "pot-1"
    assert r.clarification is None


def test_consistent_instruction_relabels_nothing(showcase):
    r = run(showcase, PICK_BALL_CAN)
    assert r.relabelled == {}
    assert r.grounding["steps"][0]["target"] == "ball-1"
    assert r.clarification is None


def test_target_relabel_apple_to_pear(showcase):
    r = run(showcase, Program((Pick(Ref("pear")),)))
    assert r.relabelled == {"apple-1": ("apple", "pear")}
    assert r.grounding["steps"][0]["target"] == "apple-1"


def test_relational_relabel_of_the_reference(showcase):
    program = Program((Pick(Ref("bowl", (), (Relation("in front of", Ref("mug")),))),))
    r = run(showcase, program)
    assert r.relabelled == {"pot-1": ("pot", "mug")}
    assert r.grounding["steps"][0]["target"] == "bowl-1"


def test_no_candidate_relabels_nothing_and_is_not_grounded(showcase):
    r = run(showcase, Program((Pick(Ref("banana")),)))
    assert r.relabelled == {}
    assert r.grounding["grounded"] is False and r.grounding["steps"][0]["target"] is None
    assert r.clarification is None


def test_two_candidates_ask_for_clarification(showcase):
    scene = showcase.with_held("ball-1").with_labels({"bowl-1": {"bowl": 0.6, "mug": 0.4}})
    r = run(scene, DROP_MUG)
    assert r.clarification == "Do you mean the white bowl or the black pot?"
    assert r.posterior.referent_probability < 0.75


def test_two_identical_referents_ask_with_distinct_descriptions(showcase):
    scene = showcase.with_labels({"ball-2": {"ball": 0.86, "apple": 0.09}})
    r = run(scene, Program((Pick(Ref("ball")),)))
    assert r.clarification == "Do you mean the blue ball or the yellow ball?"


def test_belief_revision_the_papers_sequence(showcase):
    state = BeliefState(showcase, likelihood_factory=lambda s, p: SymbolicLikelihood(s, p),
                        ground_fn=lambda s, p, labels: SymbolicLikelihood(s, p).ground(labels))
    first = state.tell(PICK_BALL_CAN)
    assert first.relabelled == {} and state.scene.held == "ball-1"
    second = state.tell(DROP_MUG)
    assert second.relabelled == {"pot-1": ("pot", "mug")}
    assert state.scene.anchor("pot-1").top_label == "mug"
    assert state.scene.held is None
    others = {a.id: a.top_label for a in state.scene.anchors if a.id != "pot-1"}
    assert others == {a.id: a.top_label for a in showcase.anchors if a.id != "pot-1"}
    # the next instruction starts from the revised belief: "the mug" now needs no relabelling
    third = state.tell(Program((Pick(Ref("mug")),)))
    assert third.relabelled == {} and third.grounding["steps"][0]["target"] == "pot-1"


def test_revise_keeps_mass_beyond_the_top_k(showcase):
    scene = showcase.with_held("ball-1").with_labels({"pot-1": {"pot": 0.5, "mug": 0.3, "cup": 0.1}})
    r = run(scene, DROP_MUG)
    new = revise(scene, r).anchor("pot-1").labels
    assert new["cup"] == pytest.approx(0.1)
    assert new["pot"] + new["mug"] == pytest.approx(0.8)
    assert new["mug"] > 0.7


def test_json_document_has_the_contract_fields(showcase):
    doc = run(showcase.with_held("ball-1"), DROP_MUG, method="exact", instruction="drop it in front of the mug").to_json()
    for key in ("instruction", "method", "configurations", "samples", "ess", "log_evidence", "seconds",
                "map_configuration", "anchors", "grounding", "clarification"):
        assert key in doc
    assert doc["method"] == "exact" and doc["configurations"] == 64 and doc["samples"] is None
    assert doc["map_configuration"]["pot-1"] == "mug"
    pot = next(a for a in doc["anchors"] if a["id"] == "pot-1")
    assert list(pot["posterior"]) == list(pot["prior"]) == ["pot", "mug"]
    assert pot["before"] == "pot" and pot["after"] == "mug" and pot["relabelled"] is True
    json.dumps(doc, allow_nan=False)
    imp = run(showcase.with_held("ball-1"), DROP_MUG, method="importance", samples=500).to_json()
    assert imp["method"] == "importance" and imp["samples"] == 500 and imp["ess"] > 0
    assert imp["configurations"] is None
    auto = run(showcase.with_held("ball-1"), DROP_MUG, method="auto", budget=10).to_json()
    assert auto["method"] == "importance"  # 64 configurations > budget 10
    paper = run(showcase.with_held("ball-1"), DROP_MUG, method="paper").to_json()
    assert paper["method"] == "paper" and "eq13" in paper["anchors"][0]


def test_vocabulary_proposal_can_relabel_beyond_the_top_k(showcase):
    # "cup" is not among the can's listed labels, but an unsure perception leaves it remainder mass
    # (0.6 over 99 unlisted categories); a sharp grounder (miss 1e-4) makes it the cup
    scene = showcase.with_labels({"can-1": {"can": 0.3, "bottle": 0.1}})
    r = run(scene, Program((Pick(Ref("cup")),)), miss=1e-4, method="importance", proposal="vocabulary",
            samples=20_000)
    can = next(a for a in r.anchors if a.id == "can-1")
    assert "cup" in can.posterior and can.after == "cup"
    assert r.grounding["steps"][0]["target"] == "can-1"


# --- the CLI: bad inputs exit 2 before anything is loaded ---------------------------------------


@pytest.mark.parametrize("extra, word", [
    (["--method", "magic"], "method"),
    (["--top-k", "0"], "top-k"),
    (["--samples", "0"], "samples"),
    (["--held", "nobody"], "nobody"),
    (["--seed", "-1"], "seed"),
    (["--proposal", "guess"], "proposal"),
])
def test_cli_bad_options_exit_2(showcase_path, capsys, extra, word):
    assert main(["relabel", str(showcase_path), "drop it in front of the mug", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and word in err and err.count("\n") == 1


def test_cli_bad_scene_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"anchors": [{"id": "x", "position": [9, 0, 0], "labels": {"mug": 1.0}}]}')
    assert main(["relabel", str(bad), "pick up the mug"]) == 2
    assert "outside the workspace" in capsys.readouterr().err
    assert main(["relabel", str(tmp_path / "missing.json"), "pick up the mug"]) == 2
    out = tmp_path / "out.json"
    assert main(["relabel", str(bad), "pick up the mug", "--out", str(out)]) == 2
    assert not out.exists()


from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from reground_ppl.errors import InferenceError  # noqa: E402


@given(top_k=st.integers(-3, 4), samples=st.integers(-3, 50), method=st.sampled_from(
    ["auto", "exact", "importance", "paper", "pyro", "brute", "", "EXACT"]))
def test_option_validation_property(top_k, samples, method):
    scene = load_scene(str(__import__("pathlib").Path(__file__).parent / "data" / "showcase_held.json"))
    bad = top_k < 1 or samples < 1 or method not in ("auto", "exact", "importance", "paper", "pyro")
    try:
        r = run(scene, DROP_MUG, method=method, top_k=top_k, samples=samples)
    except InferenceError as exc:
        assert bad, exc
    else:
        assert not bad
        assert r.method in ("exact", "importance", "paper", "pyro")
        assert all(len(a.posterior) == min(top_k, 2) for a in r.anchors)
