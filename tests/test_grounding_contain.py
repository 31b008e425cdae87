"""In / inside / into a container with an extent ("the mug in the basket", "put the soup in the
basket"): grid semantics (``semantics.contains``, ``container_reach``), the oracle, the routing
of a containment to the trained container module (``Forms.contain``) and of the paper grammar's
curriculum past it, the shipped module against its regions, the likelihood's fast path against
the executor, placement inside the footprint, and weights that predate the module.

Scenes are written here by hand (containers of three widths, things at the rim and just outside,
stacks), never generated."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.anchoring.scene import Anchor, Scene
from reground_ppl.errors import ProgramError, WeightsError
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import Obj, World, resolve
from reground_ppl.grounding.executor import _relation_kind, structure
from reground_ppl.grounding.form_words import contain_reach, family, uses_forms, FAMILIES
from reground_ppl.grounding.semantics import PART_REACH, container_reach, contains, holds, part_region
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import Ref, Relation, program_refs
from reground_ppl.vocabulary import vocabulary

SPEC = GridSpec()
CELL = SPEC.cell_size[0]


# --- grid semantics -------------------------------------------------------------------------------------


def test_reach_from_the_vocabulary():
    assert container_reach("basket") == 2 and container_reach("tray") == 3 and container_reach("bowl") == 1
    assert container_reach("caddy") == 3 and container_reach("cabinet") == 2
    assert container_reach("mug") == 0 and container_reach(None) == 0 and container_reach("no such noun") == 0


def test_inside_the_footprint():
    assert contains((0, 0, 0), 2) and contains((2, -2, 0), 2) and contains((1, 2, 1), 2) and contains((0, 0, -1), 1)
    assert not contains((3, 0, 0), 2) and not contains((0, 0, 2), 3) and not contains((2, 0, 0), 1)
    # no extent: the column rule of the base relation
    for d in ((0, 0, 0), (0, 0, -1), (0, 0, 1), (1, 0, 0)):
        assert contains(d, 0) == holds(vocabulary().preposition("in"), d)


@settings(max_examples=200, deadline=None)
@given(st.integers(-4, 4), st.integers(-4, 4), st.integers(-3, 3), st.integers(1, PART_REACH))
def test_inside_is_the_footprint_of_a_part_without_a_selector(dx, dy, dz, reach):
    # "in the cabinet" and "in a drawer of the cabinet" name the same cells
    assert contains((dx, dy, dz), reach) == part_region(None, (dx, dy, dz), reach)


def world(*objects) -> World:
    return World([Obj(o[0], "white", "small", "round", o[1]) for o in objects], SPEC)


def ref(text: str) -> Ref:
    return program_refs(parse_instruction(text))[0]


def targets(w: World, text: str):
    return resolve(w, ref(text))[0]


BASKET = world(("basket", (6, 6, 0)), ("mug", (8, 7, 0)), ("mug", (9, 6, 0)), ("mug", (2, 2, 0)))
STACK = world(("tray", (8, 8, 0)), ("box", (10, 5, 0)), ("can", (10, 5, 1)), ("can", (12, 8, 0)), ("can", (8, 8, 2)))


def test_the_oracle_reads_the_footprint():
    f = SPEC.flat_index
    assert targets(BASKET, "pick up the mug in the basket") == {f((8, 7, 0))}  # at the rim: 2 cells off
    assert targets(BASKET, "pick up the mug inside the basket") == {f((8, 7, 0))}
    assert targets(BASKET, "pick up the mug not in the basket") == {f((9, 6, 0)), f((2, 2, 0))}  # just outside
    assert targets(STACK, "pick up the can in the tray") == {f((10, 5, 1))}  # stacked on a box inside, 3 cells off
    # a container without an extent: its column
    cup = world(("cup", (5, 5, 0)), ("ball", (5, 5, 0)), ("ball", (6, 5, 0)))
    assert targets(cup, "pick up the ball in the cup") == {f((5, 5, 0))}


def test_routing_to_the_container_module():
    v = vocabulary()
    into_basket = ref("pick up the mug in the basket").relations[0]
    into_cup = ref("pick up the mug in the cup").relations[0]
    on_basket = ref("pick up the mug on the basket").relations[0]
    assert contain_reach(into_basket) == 2 and _relation_kind(into_basket, v) == "contain"
    assert contain_reach(into_cup) == 0 and _relation_kind(into_cup, v) == "shift"
    assert _relation_kind(on_basket, v) == "shift"
    negated = ref("pick up the mug not in the basket")
    assert _relation_kind(negated.relations[0], v) == "not-contain"
    assert uses_forms(ref("pick up the mug in the basket")) and not uses_forms(ref("pick up the mug in the cup"))
    assert FAMILIES[family([ref("pick up the mug in the tray")])] == "contain"
    # a drawer is a part of the cabinet (its own module), not a container
    assert _relation_kind(ref("pick up the mug in the top drawer of the cabinet").relations[0], v) == "part"


def test_the_paper_grammar_curriculum_keeps_containers_to_their_column():
    # the base grounder's training reads "in the basket" as its Shift[in] (the column), as it was trained
    points = vocabulary().without_extents()
    assert points.digest == vocabulary().digest and container_reach("basket", points) == 0
    r = ref("pick up the mug in the basket")
    assert _relation_kind(r.relations[0], points) == "shift" and not uses_forms(r, points)
    assert structure(r, points) != structure(r)
    f = SPEC.flat_index
    assert resolve(BASKET, r, points)[0] == frozenset()  # no mug in the basket's column
    assert resolve(world(("basket", (6, 6, 0)), ("mug", (6, 6, 0)), ("mug", (7, 6, 0))), r, points)[0] == {f((6, 6, 0))}


# --- the trained module ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grounder():
    from reground_ppl.grounding.weights import load_grounder

    try:
        g = load_grounder()
        forms = g.forms
    except WeightsError as exc:
        pytest.skip(f"no shipped weights: {exc}")
    if not forms.has_contain:
        pytest.skip("the shipped forms predate the container module")
    return g


def test_the_shipped_module_draws_every_footprint(grounder):
    forms = grounder.forms
    W, H, L = forms.shape
    for reach in range(1, PART_REACH + 1):
        for cz in (0, 1):
            a = torch.zeros(1, W * H * L)
            c = (7, 8, cz)
            a[0, SPEC.flat_index(c)] = 1.5  # a container's attention, as Detect gives it
            out = forms.contain(a, torch.tensor([reach])).view(W, H, L)
            for i in range(W):
                for j in range(H):
                    for k in range(L):
                        want = contains((i - c[0], j - c[1], k - c[2]), reach)
                        assert (float(out[i, j, k]) > 0.5) == want, (reach, c, (i, j, k), float(out[i, j, k]))


def anchor(aid: str, x: float, y: float, z: float = 0.03, label: str | None = None) -> Anchor:
    return Anchor(aid, (x, y, z), {label or aid.split("-")[0]: 1.0})


def scene(*anchors: Anchor) -> Scene:
    return Scene(tuple(anchors))


def _pick(grounder, sc: Scene, text: str) -> dict:
    from reground_ppl.grounding.ground import ground

    return ground(grounder, sc, parse_instruction(text))


# cell centres: x = 0.025 + 0.05 i, y = −0.375 + 0.05 j
def at(i: int, j: int) -> tuple[float, float]:
    return 0.025 + CELL * i + 0.004, -0.375 + CELL * j - 0.003


SCENES = [
    # a basket (reach 2): one can at its rim (10 cm off), one just outside (15 cm)
    (scene(anchor("basket-1", *at(6, 6), 0.04), anchor("can-1", *at(8, 6)), anchor("can-2", *at(6, 9))),
     {"pick up the can in the basket": "can-1", "take the can from the basket": "can-1",
      "grab the can that is not in the basket": "can-2"}),
    # a tray (reach 3): a mug on a box inside at a corner, another on a box just outside
    (scene(anchor("tray-1", *at(8, 8), 0.02), anchor("box-1", *at(11, 5)), anchor("mug-1", *at(11, 5), 0.105),
           anchor("box-2", *at(12, 8)), anchor("mug-2", *at(12, 8), 0.105)),
     {"pick up the mug inside the tray": "mug-1", "pick up the mug not in the tray": "mug-2"}),
    # a bowl (reach 1): an apple beside its centre, one 2 cells off
    (scene(anchor("bowl-1", *at(3, 12)), anchor("apple-1", *at(4, 13)), anchor("apple-2", *at(3, 14)),
           anchor("plate-1", *at(10, 2))),
     {"pick up the apple in the bowl": "apple-1", "pick up the apple that is not in the bowl": "apple-2"}),
]


@pytest.mark.parametrize("index", range(len(SCENES)))
def test_grounding_in_a_container(grounder, index):
    sc, cases = SCENES[index]
    for text, want in cases.items():
        doc = _pick(grounder, sc, text)
        assert doc["grounded"] and doc["steps"][0]["target"] == want, (text, doc["steps"])
        assert doc["log_likelihood"] > math.log(0.5), (text, doc["log_likelihood"])


def test_nothing_in_an_empty_basket(grounder):
    sc = scene(anchor("basket-1", *at(6, 6), 0.04), anchor("can-1", *at(9, 6)), anchor("can-2", *at(2, 2)))
    doc = _pick(grounder, sc, "pick up the can in the basket")
    assert not doc["grounded"] or doc["log_likelihood"] < math.log(0.5)


def test_the_fast_path_agrees_with_the_executor(grounder):
    from reground_ppl.grounding.grid import label_indices
    from reground_ppl.grounding.likelihood import GroundingLikelihood

    g = torch.Generator().manual_seed(0)
    cats = len(grounder.vocab.categories)
    for sc, cases in SCENES:
        for text in cases:
            lik = GroundingLikelihood(grounder, sc, parse_instruction(text))
            n = len(sc.anchors)
            configs = label_indices(sc, None, grounder.vocab).unsqueeze(0).repeat(8, 1)
            for b in range(1, 8):  # other labellings: a can called a mug, the basket a box, …
                configs[b, int(torch.randint(n, (1,), generator=g))] = int(torch.randint(cats, (1,), generator=g))
            torch.testing.assert_close(lik.log_prob(configs), lik.log_prob_plain(configs), atol=1e-5, rtol=0)


# --- as a destination --------------------------------------------------------------------------------------


def test_put_it_in_the_basket_lands_inside_the_footprint(grounder):
    from reground_ppl.grounding.ground import ground

    for busy in (False, True):
        anchors = [anchor("basket-1", *at(6, 6), 0.04), anchor("soup-1", *at(12, 12), 0.04, "alphabet_soup")]
        if busy:  # a can already at the basket's centre: the soup goes beside it, still inside
            anchors.append(anchor("can-1", *at(6, 6)))
        sc = scene(*anchors)
        doc = ground(grounder, sc, parse_instruction("put the alphabet soup in the basket"))
        place = doc["steps"][-1]
        assert doc["grounded"] and place["reference"] == "basket-1", doc
        t, c = SPEC.cell_of(place["position"]), SPEC.cell_of(sc.anchor("basket-1").position)
        assert contains(tuple(p - q for p, q in zip(t, c)), 2), (busy, place)
        off = math.hypot(place["position"][0] - sc.anchor("basket-1").position[0],
                         place["position"][1] - sc.anchor("basket-1").position[1])
        assert off <= 2 * CELL / 2 + 2e-4  # within ρ · 2.5 cm of the centre (positions to 0.1 mm): inside the walls
        if not busy:
            assert off < 1e-3 and place["fits"]  # the centre, when free
        else:
            assert off > 0.0


def test_two_puts_into_one_basket_plan_around_each_other(grounder):
    """"put both the alphabet soup and the tomato sauce in the basket": the second put is planned
    with the soup where the first put leaves it (the basket's centre), so the sauce goes beside it,
    inside the footprint — never onto the soup's spot."""
    from reground_ppl.grounding.ground import ground

    sc = scene(anchor("basket-1", *at(6, 6), 0.04), anchor("alphabet_soup-1", *at(12, 12), 0.04, "alphabet_soup"),
               anchor("tomato_sauce-1", *at(12, 2), 0.04, "tomato_sauce"))
    doc = ground(grounder, sc, parse_instruction("put both the alphabet soup and the tomato sauce in the basket"))
    soup, sauce = doc["steps"]
    assert doc["grounded"] and (soup["object"], sauce["object"]) == ("alphabet_soup-1", "tomato_sauce-1"), doc
    centre = sc.anchor("basket-1").position
    assert math.hypot(soup["position"][0] - centre[0], soup["position"][1] - centre[1]) < 1e-3
    apart = math.hypot(sauce["position"][0] - soup["position"][0], sauce["position"][1] - soup["position"][1])
    assert apart > 0.02, doc  # beside the soup (before: the same spot, "fits" true)
    t, c = SPEC.cell_of(sauce["position"]), SPEC.cell_of(centre)
    assert contains(tuple(p - q for p, q in zip(t, c)), 2)


def test_place_position_without_an_extent_keeps_the_centre():
    from reground_ppl.grounding.position import place_position

    sc = scene(anchor("cup-1", *at(4, 4)), anchor("ball-1", *at(10, 10)))
    p = place_position(sc, "ball-1", "in", "cup-1", SPEC, vocabulary())
    assert p.position[:2] == pytest.approx(sc.anchor("cup-1").position[:2], abs=1e-4)


# --- weights that predate the module ------------------------------------------------------------------------


def test_forms_without_the_container_module_say_so(grounder, tmp_path):
    from reground_ppl.grounding.forms import CONTAIN_TENSORS
    from reground_ppl.grounding.forms_weights import load_forms, save_forms

    old = copy.deepcopy(grounder.forms)
    for k in CONTAIN_TENSORS:
        delattr(old, k)
    path = tmp_path / "forms.safetensors"
    save_forms(old, path)
    loaded = load_forms(path)
    assert not loaded.has_contain and loaded.has_parts
    g = copy.copy(grounder).use_forms(loaded)
    sc, _ = SCENES[0]
    with pytest.raises(ProgramError, match="no trained container module"):
        _pick(g, sc, "pick up the can in the basket")
    # the column rule still runs through the base Shift
    cup = scene(anchor("cup-1", *at(4, 4)), anchor("ball-1", *at(4, 4), 0.03), anchor("ball-2", *at(9, 9)))
    assert _pick(g, cup, "pick up the ball in the cup")["steps"][0]["target"] == "ball-1"
