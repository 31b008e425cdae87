"""The synthetic curriculum data: scenarios as the paper lists them, constraints, variants,
determinism, relation semantics, and English that the parser reads back."""

import random

import pytest
import torch
from hypothesis import given, settings, strategies as st

from reground_ppl.errors import SimulationError
from reground_ppl.grounding.data import (MAX_OBJECTS, Constraints, World, generate, generate_batch, render,
                                         resolve)
from reground_ppl.grounding.semantics import holds, region
from reground_ppl.language.program import IT, Pick, Place
from reground_ppl.vocabulary import vocabulary

V = vocabulary()
CONS = Constraints.draw(0)


def _target_object(sample):
    spec = sample.world.spec
    cell = next(iter(sample.targets[0][0]))
    noun = sample.program.steps[0].object.noun
    return next(o for o in sample.world.objects if spec.flat_index(o.cell) == cell and noun in (o.category, "object"))


@settings(max_examples=30)
@given(st.integers(1, 6), st.integers(0, 10_000), st.booleans())
def test_positive_samples_resolve_uniquely(scenario, seed, constrained):
    s = generate(scenario, random.Random(seed), CONS if constrained else None)
    assert s.grounded and s.variant == "positive"
    assert len(s.world.objects) <= MAX_OBJECTS
    assert s.kind == scenario or scenario == 6
    # the oracle's answer is stored, and every expression has exactly one cell
    recomputed = [resolve(s.world, ref) for step in s.program.steps for ref in step.refs()]
    assert recomputed == s.targets
    s.program.validate()


@settings(max_examples=30)
@given(st.integers(1, 6), st.integers(0, 10_000), st.sampled_from(["absent", "ambiguous"]))
def test_negative_samples_do_not_ground(scenario, seed, variant):
    s = generate(scenario, random.Random(seed), CONS, variant)
    assert not s.grounded and len(s.world.objects) <= MAX_OBJECTS
    sizes = [len(c) for tree in s.targets for c in tree]
    assert (0 in sizes) if variant == "absent" else any(n >= 2 for n in sizes)


def test_scenarios_are_the_papers():
    rng = random.Random(3)
    for _ in range(40):
        s1 = generate(1, rng, action="pick")
        ref = s1.program.steps[0].object
        assert not ref.adjectives and not ref.relations
        assert sum(o.category == ref.noun for o in s1.world.objects) == 1  # the name is enough
        s2 = generate(2, rng, action="pick")
        ref = s2.program.steps[0].object
        assert ref.adjectives and not ref.relations
        t = _target_object(s2)
        same = [o for o in s2.world.objects if o.category == t.category and o is not t]
        assert len(same) >= 2  # two distractors of the target's category
        for n in (3, 4, 5):
            s = generate(n, rng, action="pick")
            ref = s.program.steps[0].object
            assert len(ref.relations) == 1 and not ref.relations[0].object.relations
            assert (not ref.adjectives) if n == 3 else bool(ref.adjectives)
        s5 = generate(5, rng, action="pick")
        t = _target_object(s5)
        twins = [o for o in s5.world.objects if o is not t and (o.category, o.colour, o.size, o.shape)
                 == (t.category, t.colour, t.size, t.shape)]
        assert len(twins) == 2  # only the position tells the target from its distractors


def test_place_and_two_step_programs():
    rng = random.Random(5)
    a = generate(2, rng, action="place")
    assert isinstance(a.program.steps[0], Place) and a.program.steps[0].object != IT
    b = generate(4, rng, action="place")  # a relation on the object → pick it, then put "it"
    assert isinstance(b.program.steps[0], Pick) and b.program.steps[1].object == IT
    assert len(b.targets) == 2 and all(len(c) == 1 for tree in b.targets for c in tree)


def test_constraints_hold_in_training_worlds_and_not_in_test_worlds():
    cats = list(V.categories)
    colours = list(V.words_of_kind("colour"))
    assert int(CONS.colours[0].sum()) == 11 and int(CONS.shapes[0].sum()) == 6
    assert int(CONS.columns[0].sum()) == 192  # 75 % of the 256 columns
    seen_outside = 0
    for s in generate_batch(6, 300, 1, CONS):
        for o in s.world.objects:
            k = cats.index(o.category)
            assert CONS.colours[k, colours.index(o.colour_word)]
            assert CONS.columns[k, o.cell[0], o.cell[1]]
    for s in generate_batch(6, 300, 2, None):
        for o in s.world.objects:
            k = cats.index(o.category)
            seen_outside += not bool(CONS.colours[k, colours.index(o.colour_word)])
    assert seen_outside > 50  # test worlds hold compositions training never shows


def test_constraints_are_seeded():
    assert torch.equal(Constraints.draw(4).colours, Constraints.draw(4).colours)
    assert not torch.equal(Constraints.draw(4).columns, Constraints.draw(5).columns)


def test_same_seed_same_samples():
    a = generate_batch(6, 25, 9, CONS, negative_rate=0.3)
    b = generate_batch(6, 25, 9, CONS, negative_rate=0.3)
    assert [s.program for s in a] == [s.program for s in b]
    assert [[(o.category, o.cell) for o in s.world.objects] for s in a] == \
           [[(o.category, o.cell) for o in s.world.objects] for s in b]
    assert render(a[0].program, random.Random(1)) == render(b[0].program, random.Random(1))


def test_bad_requests():
    with pytest.raises(SimulationError, match="scenario"):
        generate(7, random.Random(0))
    with pytest.raises(SimulationError, match="variant"):
        generate(1, random.Random(0), variant="maybe")


def test_relation_semantics_follow_kind_and_direction():
    left, front, near, far, on, under, inside = (V.preposition(n) for n in
                                                 ("left of", "in front of", "near", "far from", "on", "under", "in"))
    assert holds(left, (0, 3, 0)) and holds(left, (2, 3, 0)) and not holds(left, (4, 3, 0)) and not holds(left, (0, -1, 0))
    assert holds(front, (-3, 0, 0)) and not holds(front, (3, 0, 0))
    assert holds(near, (2, -3, 0)) and not holds(near, (0, 0, 0)) and not holds(near, (5, 0, 0))
    assert holds(far, (0, 9, 0)) and not holds(far, (3, 3, 0))
    assert holds(on, (0, 0, 1)) and holds(on, (0, 0, 0)) and not holds(on, (2, 0, 1))
    # resting off the reference's centre: a neighbouring column one layer up, never level beside it
    assert holds(on, (1, 0, 1)) and holds(on, (-1, 1, 1)) and not holds(on, (1, 0, 0)) and not holds(on, (1, 1, 2))
    nxt = V.preposition("next to")  # LIBERO's "next to": centres 12–13 cm apart, 2–3 cells
    assert holds(nxt, (3, 0, 0)) and holds(nxt, (2, -3, 1)) and not holds(nxt, (4, 0, 0)) and not holds(nxt, (0, 0, 0))
    assert holds(under, (0, 0, -2)) and not holds(under, (0, 0, 1))
    assert holds(inside, (0, 0, -1)) and not holds(inside, (0, 0, 1))
    # synonyms mean the same; the kernel-shaped map agrees with holds()
    assert torch.equal(region("left of"), region("left of"))
    assert torch.equal(region("on"), region("on top of")) and torch.equal(region("near"), region("close to"))
    r = region("behind")
    assert r.shape == (33, 33, 9) and bool(r[16 + 2, 16 + 1, 4]) == holds(V.preposition("behind"), (2, 1, 0))


def test_resolve_uses_cell_union_semantics():
    from reground_ppl.grounding.data import Obj
    w = World([Obj("apple", "red", "small", "round", (3, 3, 0)), Obj("bowl", "white", "big", "round", (3, 3, 0)),
               Obj("mug", "black", "small", "cylindrical", (8, 3, 0))])
    from reground_ppl.language.program import Ref, Relation
    assert resolve(w, Ref.make("apple", ["white"]))[0] == {w.flat(0)}  # the shared cell is white
    assert resolve(w, Ref.make("apple", [], [Relation("in", Ref.make("bowl"))])) == [{w.flat(0)}, {w.flat(1)}]
    assert resolve(w, Ref.make("mug", [], [Relation("behind", Ref.make("apple"))]))[0] == {w.flat(2)}
    assert resolve(w, Ref.make("mug", [], [Relation("behind", Ref.make("pear"))])) == [set(), set()]


@settings(max_examples=25)
@given(st.integers(1, 6), st.integers(0, 100_000))
def test_instructions_parse_back_to_the_program(scenario, seed):
    """Every instruction the generator renders parses (spaCy) back to its ground-truth program."""
    from reground_ppl.language import parse_instruction

    rng = random.Random(seed)
    s = generate(scenario, rng, None, rng.choice(["positive", "absent", "ambiguous"]))
    text = render(s.program, rng)
    assert parse_instruction(text) == s.program, text


@settings(max_examples=30, deadline=None)
@given(st.sampled_from((1, 2, 3, 4, 5, 6)), st.integers(0, 10_000), st.sampled_from(("positive", "absent", "ambiguous")))
def test_left_out_attributes_keep_the_targets_and_encode_like_a_scene(scenario, seed, variant):
    from reground_ppl.grounding.data import GridBuilder, _targets
    from reground_ppl.grounding.grid import encode_scene, grids, label_indices

    v = vocabulary()
    s = generate(scenario, random.Random(seed), Constraints.draw(0), variant, missing_rate=0.6)
    assert _targets(s.world, s.program, v) == s.targets  # the oracle reads only the said words
    said = {v.adjective(a).kind for st_ in s.program.steps for r in st_.refs() for x in r.walk() for a in x.adjectives}
    for o in s.world.objects:  # a said kind is never left out
        assert all(getattr(o, k) is not None for k in said)
    scene = s.world.to_scene(seed)
    x = grids(encode_scene(scene), label_indices(scene, None, v).unsqueeze(0))[0]
    assert torch.equal(x, GridBuilder()([s.world])[0])


def test_missing_rate_zero_is_the_test_generator_and_training_leaves_some_out():
    a = generate_batch(4, 40, 11, None)
    b = generate_batch(4, 40, 11, None, missing_rate=0.0)
    assert [s.world.objects for s in a] == [s.world.objects for s in b]
    c = generate_batch(4, 200, 11, Constraints.draw(0), missing_rate=0.2)
    objs = [o for s in c for o in s.world.objects]
    share = sum(o.shape is None for o in objs) / len(objs)
    assert 0.05 < share < 0.25


def test_tie_rate_zero_is_the_test_generator_and_training_ties_vary_the_unsaid():
    """``tie_rate = 0`` (test worlds): an ambiguous world's second referent is an exact copy. In
    training (``tie_rate = 1``) it keeps what the expression says and draws the rest afresh, so the
    tie's even split spans attributes nobody said (a big and a small "yellow lemon")."""
    a = generate_batch(6, 60, 3, CONS, negative_rate=1.0)
    b = generate_batch(6, 60, 3, CONS, negative_rate=1.0, tie_rate=0.0)
    assert [s.world.objects for s in a] == [s.world.objects for s in b]
    differ = ties = 0
    for s in generate_batch(6, 200, 5, CONS, negative_rate=1.0, tie_rate=1.0):
        if s.variant != "ambiguous":
            continue
        copy = s.world.objects[-1]  # the added second referent (a dropped noise object is never it)
        first = [o for o in s.world.objects[:-1] if o.category == copy.category]
        refs = [r for step in s.program.steps for ref in step.refs() for r in ref.walk()
                if r.noun in (copy.category, "object")]
        assert first and refs
        said = {V.adjective(w).kind for r in refs for w in r.adjectives}
        ties += 1
        # what is said is kept for some referent of that noun; with nothing said about a kind, it varies
        assert any(all(getattr(o, k) == getattr(copy, k) for k in ("size", "shape") if k in said)
                   and ("colour" not in said or o.colour_word == copy.colour_word) for o in first)
        differ += all(o.attributes() != copy.attributes() for o in first)
    assert ties > 50 and differ / ties > 0.6
