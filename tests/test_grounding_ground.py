"""Grounding under one labelling and the Position module (shipped weights)."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from reground_ppl.anchoring.scene import Anchor, Scene, load_scene, parse_scene
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.ground import ground
from reground_ppl.grounding.position import CLEARANCE, place_position
from reground_ppl.grounding.semantics import holds
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


@pytest.fixture(scope="module")
def g():
    return load_grounder()


@pytest.fixture(scope="module")
def showcase():
    return load_scene("examples/showcase.json")


def test_showcase_pick_and_drop(g, showcase):
    pick = Program((Pick(Ref.make("ball", [], [Relation("in front of", Ref.make("can"))])),))
    doc = ground(g, showcase, pick)
    assert doc["steps"][0]["target"] == "ball-1" and doc["grounded"] is True
    assert doc["steps"][0]["probability"] > 0.9
    yellow = ground(g, showcase, Program((Pick(Ref.make("ball", ["yellow"])),)))
    assert yellow["steps"][0]["target"] == "ball-2"
    drop = Program((Place(IT, "in front of", Ref.make("mug")),))
    # under the top labels there is no mug …
    absent = ground(g, showcase, drop, held="ball-1")
    assert absent["grounded"] is False and absent["steps"][0]["reference"] is None
    assert absent["steps"][0]["position"] is None
    # … with pot-1 labelled a mug the ball goes in front of it (smaller x), on the table
    doc = ground(g, showcase, drop, labels={"pot-1": "mug"}, held="ball-1")
    step = doc["steps"][0]
    assert doc["grounded"] and step["object"] == "ball-1" and step["reference"] == "pot-1"
    pot = showcase.anchor("pot-1").position
    assert step["position"][0] < pot[0] - 0.05 and abs(step["position"][1] - pot[1]) < 0.1
    assert doc["log_likelihood"] > math.log(0.9) > absent["log_likelihood"]


def test_it_is_the_object_picked_before(g, showcase):
    prog = Program((Pick(Ref.make("ball", ["yellow"])), Place(IT, "next to", Ref.make("bowl"))))
    doc = ground(g, showcase, prog, held="ball-1")
    assert [s.get("target", s.get("object")) for s in doc["steps"]] == ["ball-2", "ball-2"]
    assert doc["steps"][1]["reference"] == "bowl-1" and doc["grounded"]
    nothing = ground(g, showcase, Program((Place(IT, "next to", Ref.make("bowl")),)))
    assert nothing["steps"][0]["object"] is None and nothing["grounded"] is False


def test_shared_cell_names_the_fitting_anchor(g):
    scene = parse_scene({"anchors": [
        {"id": "bowl-1", "position": [0.41, 0.01, 0.03], "labels": {"bowl": 0.9}, "color": "white", "shape": "round"},
        {"id": "apple-1", "position": [0.42, 0.02, 0.04], "labels": {"apple": 0.9}, "color": "red", "shape": "round"},
        {"id": "mug-1", "position": [0.2, 0.3, 0.04], "labels": {"mug": 0.9}, "color": "black"}]})
    assert ground(g, scene, Program((Pick(Ref.make("apple")),)))["steps"][0]["target"] == "apple-1"
    assert ground(g, scene, Program((Pick(Ref.make("bowl")),)))["steps"][0]["target"] == "bowl-1"


# --- Position -------------------------------------------------------------------------------------


@st.composite
def placement_cases(draw):
    n = draw(st.integers(2, 8))
    anchors = [Anchor(f"o{k}", (draw(st.floats(0.02, 0.78)), draw(st.floats(-0.38, 0.38)), draw(st.floats(0.01, 0.12))),
                      {"mug": 1.0}) for k in range(n)]
    return Scene(tuple(anchors)), draw(st.sampled_from(V.preposition_names)), draw(st.booleans())


@settings(max_examples=80)
@given(placement_cases())
def test_position_is_inside_free_and_related(case):
    scene, rel, known = case
    obj, ref = ("o0" if known else None), "o1"
    p = place_position(scene, obj, rel, ref)
    assert scene.workspace.contains(p.position)
    prep = V.preposition(rel)
    stack = prep.kind in ("support", "vertical", "containment")
    spec = GridSpec((16, 16, 4), scene.workspace)
    r = scene.anchor(ref).position
    if stack:
        assert math.hypot(p.position[0] - r[0], p.position[1] - r[1]) < 1e-4  # rounded to 0.1 mm
        if prep.kind == "support" or prep.direction[2] > 0:
            assert p.position[2] > r[2]
    if p.fits:
        for a in scene.anchors:
            if a.id != obj and not (stack and a.id == ref):
                assert math.hypot(p.position[0] - a.position[0], p.position[1] - a.position[1]) >= CLEARANCE - 1e-4
        if not stack:
            t, c = spec.cell_of(p.position), spec.cell_of(r)
            assert holds(prep, (t[0] - c[0], t[1] - c[1], t[2] - c[2]))


def test_position_directions_in_the_table_frame(showcase):
    pot = showcase.anchor("pot-1").position
    for rel, axis, sign in (("in front of", 0, -1), ("behind", 0, 1), ("left of", 1, 1), ("right of", 1, -1)):
        p = place_position(showcase, "ball-1", rel, "pot-1")
        assert p.fits and sign * (p.position[axis] - pot[axis]) >= 0.1 - 1e-9, rel
    on = place_position(showcase, "ball-1", "on", "pot-1")
    assert on.position[:2] == pot[:2] and on.position[2] > pot[2]
