"""No object stands in a relation to itself: "the pot left of the violet pot" is never the violet
pot, in every path that computes a relation from a reference (the executor, the torch fast
likelihood, the numpy likelihood, relabelling on both backends, the forms)."""

import copy
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

from reground_ppl.anchoring.scene import Anchor, Scene, parse_scene
from reground_ppl.grounding.array_ground import ground_arrays
from reground_ppl.grounding.array_likelihood import ArrayLikelihood
from reground_ppl.grounding.arrays import load_arrays
from reground_ppl.grounding.executor import Grounder, batch_refs
from reground_ppl.grounding.grid import encode_scene, grids, label_indices
from reground_ppl.grounding.ground import ground
from reground_ppl.grounding.likelihood import GroundingLikelihood, log_q_dense
from reground_ppl.grounding.modules import shift_conv
from reground_ppl.grounding.weights import DEFAULT_WEIGHTS, load_grounder
from reground_ppl.language import parse_instruction
from reground_ppl.language.program import Pick, Program, Ref, Relation
from reground_ppl.reasoning.fast import relabel_fast
from reground_ppl.reasoning.relabel import relabel
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


@pytest.fixture(scope="module")
def g():
    return load_grounder()


@pytest.fixture(scope="module")
def arrays():
    return load_arrays(DEFAULT_WEIGHTS, strict=True)


def _pots(violet_y: float, other_y: float) -> Scene:
    """Two pots 20 cm apart on one row (+y is left), the violet one at ``violet_y``, and a mug."""
    return parse_scene({"anchors": [
        {"id": "pot-1", "position": [0.40, violet_y, 0.05], "labels": {"pot": 0.9}, "color": "violet"},
        {"id": "pot-2", "position": [0.40, other_y, 0.05], "labels": {"pot": 0.9}, "color": "red"},
        {"id": "mug-1", "position": [0.20, -0.30, 0.04], "labels": {"mug": 0.9}, "color": "black"}]})


LEFTMOST = (0.20, 0.00)  # the violet pot is the leftmost: nothing is left of it
RIGHTMOST = (0.00, 0.20)  # the red pot is left of the violet one


@pytest.mark.parametrize("text", ["pick up the pot left of the violet pot", "pick up the pot on the violet pot"])
def test_the_reference_is_not_its_own_referent(g, arrays, text):
    scene = _pots(*LEFTMOST)
    program = parse_instruction(text)
    doc = ground(g, scene, program)
    assert doc["steps"][0]["target"] != "pot-1"
    assert doc["grounded"] is False and doc["steps"][0]["target"] is None
    assert ground_arrays(ArrayLikelihood(arrays, scene, program), [a.top_label for a in scene.anchors])["grounded"] is False
    for result in (relabel(scene, program, grounder=g), relabel_fast(scene, program, arrays)):
        target = (result.grounding or {"steps": [{}]})["steps"][0].get("target")
        assert target != "pot-1"
        assert target is None or result.clarification is not None


def test_the_other_pot_is_left_of_the_violet_one(g, arrays):
    scene = _pots(*RIGHTMOST)
    program = parse_instruction("pick up the pot left of the violet pot")
    doc = ground(g, scene, program)
    assert doc["grounded"] and doc["steps"][0]["target"] == "pot-2" and doc["steps"][0]["probability"] > 0.9
    assert ground_arrays(ArrayLikelihood(arrays, scene, program), [a.top_label for a in scene.anchors])["steps"][0]["target"] == "pot-2"
    for result in (relabel(scene, program, grounder=g), relabel_fast(scene, program, arrays)):
        assert result.grounding["steps"][0]["target"] == "pot-2" and result.clarification is None


@pytest.mark.parametrize("text", ["pick up the pot closest to the violet pot", "pick up the pot not next to the violet pot"])
def test_forms_do_not_pick_the_reference(g, text):
    scene = _pots(*LEFTMOST)
    doc = ground(g, scene, parse_instruction(text))
    assert doc["steps"][0]["target"] == "pot-2" and doc["grounded"]


def test_a_stacked_pair_in_one_cell_keeps_its_relation(g):
    """Two anchors of one cell are different objects: a bowl resting on a flat plate is on it."""
    scene = parse_scene({"anchors": [
        {"id": "plate-1", "position": [0.41, 0.01, 0.01], "labels": {"plate": 0.9}, "color": "white"},
        {"id": "bowl-1", "position": [0.42, 0.02, 0.03], "labels": {"bowl": 0.9}, "color": "red"},
        {"id": "bowl-2", "position": [0.20, 0.30, 0.03], "labels": {"bowl": 0.9}, "color": "red"}]})
    doc = ground(g, scene, parse_instruction("pick up the bowl on the plate"))
    assert doc["grounded"] and doc["steps"][0]["target"] == "bowl-1"


# --- the fast paths against a naive reference --------------------------------------------------------

PREPS = ["left of", "right of", "in front of", "behind", "next to", "near", "on", "in", "far from", "under"]
NOUNS = ["pot", "mug", "bowl"]


@st.composite
def cases(draw):
    n = draw(st.integers(1, 5))
    cells = draw(st.lists(st.tuples(st.integers(0, 15), st.integers(0, 15), st.integers(0, 2)), min_size=1, max_size=4))
    anchors = []
    for k in range(n):
        i, j, l = draw(st.sampled_from(cells))
        labels = {draw(st.sampled_from(NOUNS)): 0.6}
        anchors.append(Anchor(f"o{k}", (0.05 * i + 0.02, -0.4 + 0.05 * j + 0.02, 0.075 * l + 0.03), labels,
                              color=draw(st.sampled_from(["red", "violet"]))))
    target, reference = draw(st.sampled_from(NOUNS)), draw(st.sampled_from(NOUNS))
    prep = draw(st.sampled_from(PREPS))
    program = Program((Pick(Ref.make(target, [], [Relation(prep, Ref.make(reference, ["violet"]))])),))
    return Scene(tuple(anchors)), program, prep


def _naive_log_q(g: Grounder, scene: Scene, program: Program, prep: str) -> float:
    """The target's ``log q`` by the definition, anchor by anchor: a lone anchor's cell keeps the
    relation only with the probability that the reference (its Locate softmax, summed in a loop) is
    another anchor, ``1 − π_c``; the Shift itself by the direct convolution."""
    enc = encode_scene(scene, g.spec, V)
    x = grids(enc, label_indices(scene, None, V).unsqueeze(0)).double()
    gd = copy.deepcopy(g).double()
    ref = program.steps[0].object
    W, H, L = g.shape
    alpha, beta = float(gd.locate.scale), float(gd.locate.null_logit)
    with torch.no_grad():
        a_ref, _, _ = gd.attend(batch_refs([ref.relations[0].object], V), x)
        k = gd.shifts.kernel[V.preposition_names.index(prep)]
        y = torch.relu(shift_conv(a_ref.view(1, W, H, L), k, "conv3d").view(-1))
        values = [float(v) for v in a_ref[0]]
        top = max(values + [beta / alpha])
        z = sum(math.exp(alpha * (v - top)) for v in values) + math.exp(beta - alpha * top)
        cells = [int(c) for c in enc.cells]
        for i, c in enumerate(cells):
            if cells.count(c) == 1:  # anchor i alone in its cell: is the reference anchor i?
                y[c] = y[c] * (1.0 - math.exp(alpha * (values[c] - top)) / z)
        a_t, _ = gd._detect(gd.nouns, x, torch.tensor([V.noun_names.index(ref.noun)]))
        a = a_t.view(-1) * y
        return float(log_q_dense(gd.locate(a.view(1, -1)))[0])


@settings(max_examples=25, deadline=None)
@given(cases())
def test_fast_paths_equal_the_naive_reference(g, arrays, case):
    scene, program, prep = case
    cfg = label_indices(scene, None, V).unsqueeze(0)
    want = _naive_log_q(g, scene, program, prep)
    torch_fast = GroundingLikelihood(g, scene, program, dtype=torch.float64)
    assert math.isclose(float(torch_fast.log_q(cfg)[0, 0]), want, rel_tol=1e-6, abs_tol=1e-6)
    assert torch.allclose(torch_fast.log_prob(cfg), torch_fast.log_prob_plain(cfg), atol=1e-6)
    numpy_fast = ArrayLikelihood(arrays, scene, program, dtype=np.float64)
    assert math.isclose(float(numpy_fast.log_q(cfg.numpy())[0, 0]), want, rel_tol=1e-5, abs_tol=1e-5)


@settings(max_examples=15, deadline=None)
@given(cases(), st.sampled_from(["closest to", "between", "not"]))
def test_forms_fast_path_equals_the_executor(g, case, form):
    scene, program, prep = case
    ref = program.steps[0].object
    sub = ref.relations[0].object
    if form == "closest to":
        text = f"pick up the {ref.noun} closest to the violet {sub.noun}"
    elif form == "between":
        text = f"pick up the {ref.noun} between the violet {sub.noun} and the red {sub.noun}"
    else:
        text = f"pick up the {ref.noun} that is not {prep} the violet {sub.noun}"
    program = parse_instruction(text)
    lik = GroundingLikelihood(g, scene, program, dtype=torch.float64)
    cfg = label_indices(scene, None, V).unsqueeze(0)
    assert torch.allclose(lik.log_prob(cfg), lik.log_prob_plain(cfg), atol=1e-6)
