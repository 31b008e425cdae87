"""The independent evaluation-scene generator (reasoning/evalscenes.py): valid CONTRACT scenes,
deterministic, the geometry it promises, and one right answer per case."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.frame import DEFAULT_WORKSPACE
from reground_ppl.language import parse_instruction
from reground_ppl.reasoning.evalscenes import BASE_KINDS, KINDS, MIN_GAP, RELATIONS, eval_case, inside, outside


@pytest.mark.parametrize("kind", KINDS)
def test_cases_are_valid_deterministic_and_parse_as_meant(kind):
    for seed in range(25):
        case = eval_case(kind, seed)
        assert case == eval_case(kind, seed)  # same seed, same case
        assert parse_scene(case.scene.to_json()) == case.scene  # a CONTRACT scene (validated)
        assert parse_instruction(case.instruction) == case.program
        n = len(case.scene)
        assert (18 <= n <= 30) if kind == "large" else (6 <= n <= 12)
        pts = [a.position for a in case.scene.anchors]
        for p in pts:
            assert DEFAULT_WORKSPACE.contains(p)
        for i in range(n):
            for j in range(i):
                assert math.dist(pts[i][:2], pts[j][:2]) >= MIN_GAP - 1e-3
        assert set(case.truth) == set(case.scene.ids)
        for a in case.scene.anchors:  # the truth is one of the listed labels
            assert case.truth[a.id] in a.labels


def test_cases_differ_across_seeds_and_cover_the_workspace():
    xs, ys, cats = [], [], set()
    for seed in range(200):
        case = eval_case("consistent", seed)
        for a in case.scene.anchors:
            xs.append(a.position[0])
            ys.append(a.position[1])
            cats.add(a.top_label)
    assert min(xs) < 0.04 and max(xs) > 0.76 and min(ys) < -0.36 and max(ys) > 0.36  # edges and corners
    assert len(cats) > 70


def _referents(case):
    """Anchors satisfying the expression under the *true* labels, by the generator's own geometry."""
    ref = case.program.steps[0].object if hasattr(case.program.steps[0], "object") and \
        not isinstance(case.program.steps[0].object, str) else case.program.steps[0].reference
    anchors = case.scene.anchors

    def fits(a, r):
        if case.truth[a.id] != r.noun:
            return False
        for adj in r.adjectives:
            col = a.attribute("color")
            if col.get(adj, 0.0) < 0.5:
                return False
        for rel in r.relations:
            partners = [b for b in anchors if fits(b, rel.object)]
            if not any(inside(rel.preposition, (a.position[0] - b.position[0], a.position[1] - b.position[1]))
                       for b in partners):
                return False
        return True

    return [a.id for a in anchors if fits(a, ref)]


@pytest.mark.parametrize("kind", BASE_KINDS)
def test_one_right_answer_under_the_truth(kind):
    for seed in range(40):
        case = eval_case(kind, seed)
        found = _referents(case)
        if case.ask:
            assert case.expect is None
            named = case.program.steps[0].object.noun
            listing = [a.id for a in case.scene.anchors if named in a.labels]
            assert len(listing) == 2
            a, b = (case.scene.anchor(i) for i in listing)
            assert a.labels[named] == b.labels[named] and a.color == b.color
        else:
            assert found == [case.expect], (kind, seed, case.instruction, found)


def test_relational_decoys_are_clearly_outside():
    for seed in range(40):
        case = eval_case("implied-reference", seed)
        ref = case.program.steps[0].object
        rel = ref.relations[0]
        partner = next(a for a in case.scene.anchors if case.truth[a.id] == rel.object.noun)
        same = [a for a in case.scene.anchors if case.truth[a.id] == ref.noun and a.id != case.expect
                and a.attribute("color").get(ref.adjectives[0], 0.0) >= 0.5]
        for a in same:  # same category, same colour: told apart only by the relation
            assert outside(rel.preposition, (a.position[0] - partner.position[0], a.position[1] - partner.position[1]))


@given(st.sampled_from(RELATIONS), st.floats(-0.8, 0.8), st.floats(-0.8, 0.8))
def test_inside_and_outside_exclude_each_other(rel, dx, dy):
    assert not (inside(rel, (dx, dy)) and outside(rel, (dx, dy)))


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind"):
        eval_case("nonsense", 0)


def test_the_benchmark_runs_the_relabel_path_and_scores_it():
    import torch

    from reground_ppl.grounding.weights import load_grounder
    from reground_ppl.reasoning.bench import independent_benchmark

    torch.set_num_threads(1)
    rows, summary = independent_benchmark(load_grounder(), 3, seed=5, kinds=BASE_KINDS, progress=False)
    assert len(rows) == 15 and {r["kind"] for r in rows} == set(BASE_KINDS)
    assert all(r["parsed_as_meant"] for r in rows)
    assert all(r["asked"] for r in rows if r["kind"] == "tie")
    assert sum(r["correct"] for r in rows) >= 14  # the recorded run: 99.8 % of 5,000
    total = next(s for s in summary if s["kind"] == "all")
    assert total["scenes"] == 15 and total["correct_pct"] == 100.0 * sum(r["correct"] for r in rows) / 15
    again, _ = independent_benchmark(load_grounder(), 1, seed=5, kinds=("consistent",), progress=False)
    same = next(r for r in rows if r["kind"] == "consistent" and r["seed"] == 5)
    assert {k: v for k, v in again[0].items() if k != "seconds"} == {k: v for k, v in same.items() if k != "seconds"}
