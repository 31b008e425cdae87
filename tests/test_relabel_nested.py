"""Nested referring expressions: the Locate maps come in walk order (outermost first), the answer
speaks of the top-level expressions and names a missing nested one."""

import pytest
import torch

from reground_ppl.anchoring.scene import load_scene
from reground_ppl.grounding.likelihood import GroundingLikelihood
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language import parse_instruction
from reground_ppl.reasoning.relabel import referent_shares, relabel
from reground_ppl.resources import showcase_example


@pytest.fixture(scope="module")
def grounder():
    torch.set_num_threads(1)
    return load_grounder()


@pytest.fixture(scope="module")
def scene():
    return load_scene(str(showcase_example()))


def test_walk_order_slots(grounder, scene):
    program = parse_instruction("take the ball that is behind the bowl and put it next to the can")
    lik = GroundingLikelihood(grounder, scene, program)
    assert [e.noun for e in lik.expressions] == ["ball", "bowl", "can"]
    assert lik.top_slots == [0, 2]


def test_a_missing_nested_reference_is_named_not_an_index_error(grounder, scene):
    result = relabel(scene, parse_instruction("pick up the ball in front of the spoon"), grounder=grounder)
    doc = result.to_json()
    assert doc["outcome"] == "no referent"
    assert "'the spoon'" in doc["reason"]
    assert not any(a["relabelled"] for a in doc["anchors"])


def test_second_step_shares_are_the_second_expressions_own(grounder, scene):
    """The shares of "the can" in a two-step program equal those of "pick up the can" alone (the
    can's Locate does not depend on the first step) — not the nested bowl's."""
    two = parse_instruction("take the ball that is behind the bowl and put it next to the can")
    one = parse_instruction("pick up the can")
    r2 = relabel(scene, two, grounder=grounder, method="exact")
    r1 = relabel(scene, one, grounder=grounder, method="exact")
    s2 = referent_shares(GroundingLikelihood(grounder, scene, two), r2.posterior, two)
    s1 = referent_shares(GroundingLikelihood(grounder, scene, one), r1.posterior, one)
    assert len(s2) == 2
    top2 = max(s2[1], key=s2[1].get)
    assert top2 == max(s1[0], key=s1[0].get) and scene.anchor(top2).top_label in ("can", "cup")
