"""The loop's reasoning over each anchor's candidates: ``top_k`` (ClosedLoop, Asking.reason).

The LIBERO bench enumerates every candidate the anchoring keeps (``loop.libero.TOP_K`` = 3, the
authors' rule lists 1–3): the milk of libero_object task 7, perceived as ketchup 0.44, orange juice
0.15, milk 0.13, has no referent among two candidates and is relabelled milk among three."""

from __future__ import annotations

import pytest

from reground_ppl.anchoring.scene import Anchor, Scene
from reground_ppl.language.parse import parse_instruction
from reground_ppl.loop.asking import Asking


@pytest.fixture(scope="module")
def grounder():
    from reground_ppl.grounding.weights import load_grounder

    return load_grounder()


def _scene() -> Scene:
    return Scene((Anchor("ketchup-1", (0.42, 0.24, 0.07), {"ketchup": 0.437, "orange_juice": 0.151, "milk": 0.126}),
                  Anchor("basket-1", (0.3, -0.27, 0.07), {"basket": 0.85, "stove": 0.05}),
                  Anchor("orange_juice-1", (0.16, -0.03, 0.07), {"orange_juice": 0.958})))


@pytest.mark.parametrize("top_k, grounded", [(2, False), (3, True), (None, False)])
def test_the_third_candidate_is_reasoned_over_only_with_top_k_3(grounder, top_k, grounded):
    program = parse_instruction("pick up the milk and place it in the basket")
    result = Asking().reason(grounder, _scene(), program, "pick up the milk and place it in the basket",
                             "auto", 0, top_k=top_k)
    doc = result.to_json()
    assert (doc["outcome"] == "grounded") is grounded, doc["reason"]
    if grounded:
        assert doc["map_configuration"]["ketchup-1"] == "milk"
        assert doc["grounding"]["steps"][0]["target"] == "ketchup-1"


def test_the_libero_bench_keeps_every_candidate():
    from reground_ppl.anchoring.system import candidate_count
    from reground_ppl.loop.libero import TOP_K

    assert TOP_K == max(candidate_count(p) for p in (0.3, 0.7, 0.99))
