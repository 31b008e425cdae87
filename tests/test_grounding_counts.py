"""Counts ("put both moka pots on the stove"): one put step per object, each the k-th from the left
of *exactly* n — two moka pots ground, three or one have no referent (never two of three)."""

import json

import pytest
import torch

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.errors import ProgramError
from reground_ppl.grounding.grid import label_indices
from reground_ppl.grounding.ground import ground
from reground_ppl.grounding.likelihood import GroundingLikelihood
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language import parse_instruction
from reground_ppl.language.program import Place, Program, Ref, Selector, expand_counts, program_refs, unsupported
from reground_ppl.reasoning.relabel import relabel
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


@pytest.fixture(scope="module")
def g():
    return load_grounder()


def _pots_doc(xys) -> dict:
    anchors = [{"id": f"moka_pot-{k + 1}", "position": [x, y, 0.06], "labels": {"moka_pot": 0.9}, "color": "gray"}
               for k, (x, y) in enumerate(xys)]
    anchors.append({"id": "stove-1", "position": [0.60, -0.25, 0.04], "labels": {"stove": 0.9}, "color": "black"})
    return {"anchors": anchors}


def _pots(ys, x=0.40):
    return parse_scene(_pots_doc([(x, y) for y in ys]))


BOTH = "put both moka pots on the stove"


def test_both_parses_into_one_put_per_object():
    p = parse_instruction(BOTH)
    pot = Ref.make("moka_pot", count=2)
    assert p == Program(tuple(Place(Ref.make("moka_pot", selector=Selector("leftmost", k), count=2), "on",
                                    Ref.make("stove")) for k in (1, 2)))
    assert expand_counts(Program((Place(pot, "on", Ref.make("stove")),))) == p
    assert unsupported(p) is None and len(program_refs(p)) == 4
    assert expand_counts(p) == p  # expanded once


def test_a_pick_of_two_is_not_executed():
    p = parse_instruction("pick up both mugs")
    assert "at once" in unsupported(p)
    with pytest.raises(ProgramError, match="at once"):
        program_refs(p)


def test_two_moka_pots_go_one_after_the_other(g):
    scene = _pots([0.20, 0.00])
    doc = ground(g, scene, parse_instruction(BOTH))
    assert doc["grounded"] and [s["object"] for s in doc["steps"]] == ["moka_pot-1", "moka_pot-2"]
    assert all(s["reference"] == "stove-1" and s["probability"] > 0.9 for s in doc["steps"])
    result = relabel(scene, parse_instruction(BOTH), grounder=g)
    assert [s["object"] for s in result.grounding["steps"]] == ["moka_pot-1", "moka_pot-2"]


@pytest.mark.parametrize("ys", [[0.25, 0.10, -0.05], [0.10]])
def test_three_or_one_moka_pot_is_no_referent(g, ys):
    scene = _pots(ys)
    doc = ground(g, scene, parse_instruction(BOTH))
    assert doc["grounded"] is False and all(s["object"] is None for s in doc["steps"])
    result = relabel(scene, parse_instruction(BOTH), grounder=g)
    objects = [s["object"] for s in (result.grounding or {"steps": []})["steps"]]
    assert all(o is None for o in objects) or result.clarification is not None


def test_count_fast_path_equals_the_executor(g):
    scene = _pots([0.25, 0.10, -0.05])
    lik = GroundingLikelihood(g, scene, parse_instruction(BOTH), dtype=torch.float64)
    pot, stove = V.noun_names.index("moka_pot"), V.noun_names.index("stove")
    cfg = torch.tensor([[pot, pot, pot, stove], [pot, V.noun_names.index("mug"), pot, stove],
                        [pot, V.noun_names.index("mug"), V.noun_names.index("mug"), stove]])
    fast, plain = lik.log_prob(cfg), lik.log_prob_plain(cfg)
    assert torch.allclose(fast, plain, atol=1e-6)
    assert float(fast[1]) > -0.1 > float(fast[0]) and float(fast[2]) < -5  # only exactly two grounds
    assert torch.equal(label_indices(scene, None, V), cfg[0])


def test_two_in_one_column_tie_and_have_no_referent(g):
    """A count takes its objects from the left: two moka pots one behind the other (the same column
    of cells) tie on "from the left", so neither step has a referent (docs/benchmarks/language.md,
    known limits) — said, never guessed."""
    doc = ground(g, parse_scene(_pots_doc([(0.20, 0.0), (0.45, 0.0)])), parse_instruction(BOTH))
    assert doc["grounded"] is False and all(s["object"] is None for s in doc["steps"])


def test_three_moka_pots_at_the_command_line(tmp_path, capsys):
    """Three fit where "both" needs two: exit 0 and an answer that says so, no traceback."""
    from reground_ppl.cli import main

    path = tmp_path / "three.json"
    path.write_text(json.dumps(_pots_doc([(0.40, 0.25), (0.40, 0.10), (0.40, -0.05)])))
    assert main(["relabel", str(path), BOTH]) == 0
    out, err = capsys.readouterr()
    assert "no object fits 'the moka pot' as one of exactly 2, counted from the left" in out, out
    assert "Traceback" not in out + err


def test_the_loop_says_a_count_needs_exactly_that_many(g):
    """The closed loop's answer to a count without referents names the count (the grounding and the
    program's layout as the loop has them); a missing destination names its relation."""
    from reground_ppl.loop.loop import _no_referent

    program = parse_instruction(BOTH)
    doc = ground(g, _pots([0.25, 0.10, -0.05]), program)
    assert _no_referent(doc, program.layout()) == \
        "I see no such objects: that needs exactly 2 of them, counted from the left."
    basket = parse_instruction("put the moka pot in the basket")
    doc = ground(g, _pots([0.10]), basket)
    assert _no_referent(doc, basket.layout()) == "I see no such object to put it in."
