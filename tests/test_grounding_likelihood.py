"""The grounding likelihood: the fast path against one full grid pass per configuration, and its
behaviour with the shipped weights (unique / absent / ambiguous referents, "it", chunking)."""

import math

import pytest
import torch
from hypothesis import given, settings, strategies as st

from reground_ppl.anchoring.scene import Anchor, Scene, load_scene
from reground_ppl.errors import GridError, ProgramError
from reground_ppl.grounding.executor import Grounder
from reground_ppl.grounding.likelihood import LOG_FLOOR, GroundingLikelihood
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.vocabulary import vocabulary

V = vocabulary()
NOUNS = ["mug", "ball", "can", "pot", "bowl", "apple"]
ADJS = ["red", "black", "white", "big", "small", "round"]
PREPS = ["left of", "in front of", "near", "on", "far from", "in", "under", "next to"]


def _random_grounder(seed: int, bias_lo: float) -> Grounder:
    g = Grounder(seed=seed).double()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for det in (g.nouns, g.adjectives):
            det.weight.copy_(torch.randn(det.weight.shape, generator=gen, dtype=torch.float64) * 0.5 + 0.3)
            det.bias.copy_(torch.rand(det.bias.shape, generator=gen, dtype=torch.float64) * (0.3 - bias_lo) + bias_lo)
        g.shifts.kernel.copy_(torch.randn(g.shifts.kernel.shape, generator=gen, dtype=torch.float64) * 0.4 + 0.1)
        g.locate.log_scale.fill_(math.log(6.0))
        g.locate.null_logit.fill_(2.0)
        g.calibration.copy_(torch.tensor([0.7, 0.4]))
    return g


ref_leaf = st.builds(lambda n, a: Ref.make(n, a), st.sampled_from(NOUNS + ["object"]),
                     st.lists(st.sampled_from(ADJS), max_size=2))
ref_tree = st.recursive(ref_leaf, lambda inner: st.builds(
    lambda n, a, rels: Ref.make(n, a, rels), st.sampled_from(NOUNS), st.lists(st.sampled_from(ADJS), max_size=1),
    st.lists(st.builds(Relation, st.sampled_from(PREPS), inner), min_size=1, max_size=2)), max_leaves=3)
step = st.one_of(st.builds(Pick, ref_tree),
                 st.builds(Place, st.one_of(st.just(IT), ref_leaf), st.sampled_from(PREPS), ref_tree))
programs = st.builds(lambda s: Program(tuple(s)), st.lists(step, min_size=1, max_size=2))


@st.composite
def scenes(draw):
    n = draw(st.integers(0, 6))
    # a few cells only, so that anchors often share one (the grid's union semantics)
    cells = draw(st.lists(st.tuples(st.integers(0, 15), st.integers(0, 15), st.integers(0, 3)), min_size=1, max_size=4))
    anchors = []
    for k in range(n):
        i, j, l = draw(st.sampled_from(cells))
        pos = (0.05 * i + 0.02, -0.4 + 0.05 * j + 0.02, 0.075 * l + 0.03)
        colour = draw(st.one_of(st.none(), st.sampled_from(["red", "black", "white"]),
                                st.just({"white": 0.7, "gray": 0.3})))
        size = draw(st.one_of(st.none(), st.sampled_from(["big", "small"])))
        shape = draw(st.one_of(st.none(), st.just("round")))
        anchors.append(Anchor(f"a{k}", pos, {draw(st.sampled_from(NOUNS)): 1.0}, colour, size, shape))
    return Scene(tuple(anchors))


@settings(max_examples=40)
@given(scenes(), programs, st.integers(0, 1000), st.sampled_from([-0.3, 0.01]))
def test_fast_path_equals_plain_path(scene, program, seed, bias_lo):
    """Same numbers to 1e-9 (float64) in both regimes: relu(b) = 0 (sparse) and relu(b) > 0 (dense)."""
    g = _random_grounder(seed, bias_lo)
    lk = GroundingLikelihood(g, scene, program, dtype=torch.float64)
    gen = torch.Generator().manual_seed(seed)
    pool = torch.tensor([V.noun_index(n) for n in NOUNS] + [0, 101])  # some labels beyond the scene's
    configs = pool[torch.randint(0, len(pool), (9, len(scene)), generator=gen)]
    fast, plain = lk.log_prob(configs), lk.log_prob_plain(configs)
    assert fast.shape == (9,) and torch.all(fast >= LOG_FLOOR - 1e-12) and torch.all(fast <= 0)
    torch.testing.assert_close(fast, plain, atol=1e-9, rtol=0)


def test_fast_path_chunks_agree():
    scene = load_scene("examples/showcase.json")
    g = _random_grounder(4, -0.3)
    prog = Program((Pick(Ref.make("ball", [], [Relation("in front of", Ref.make("can"))])),))
    configs = torch.randint(0, len(g.vocab.nouns), (500, len(scene)), generator=torch.Generator().manual_seed(0))
    a = GroundingLikelihood(g, scene, prog, dtype=torch.float64).log_prob(configs)
    b = GroundingLikelihood(g, scene, prog, dtype=torch.float64, chunk=37).log_prob(configs)
    torch.testing.assert_close(a, b, atol=1e-12, rtol=0)


def test_bad_configurations_and_programs():
    scene = load_scene("examples/showcase.json")
    g = _random_grounder(1, -0.3)
    lk = GroundingLikelihood(g, scene, Program((Pick(Ref.make("mug")),)))
    past_nouns = len(g.vocab.nouns)  # the first index that is not a noun channel
    for bad in (torch.zeros(3, 2, dtype=torch.long), torch.full((2, 6), past_nouns), torch.full((1, 6), -1),
                torch.zeros(2, 6)):
        with pytest.raises(GridError):
            lk.log_prob(bad)
    with pytest.raises(ProgramError, match="spaceship"):
        GroundingLikelihood(g, scene, Program((Pick(Ref("spaceship")),)))


# --- with the shipped weights -------------------------------------------------------------------


@pytest.fixture(scope="module")
def shipped():
    return load_grounder()


def _cfg(scene, **labels):
    return torch.tensor([[V.noun_index(labels.get(a.id.replace("-", "_"), a.top_label)) for a in scene.anchors]])


def test_unique_absent_ambiguous(shipped):
    scene = load_scene("examples/showcase.json")
    prog = Program((Place(IT, "in front of", Ref.make("mug")),))
    lk = GroundingLikelihood(shipped, scene, prog, held="ball-1")
    unique = lk.log_prob(_cfg(scene, pot_1="mug"))[0]
    absent = lk.log_prob(_cfg(scene))[0]  # top labels: no mug
    two = lk.log_prob(_cfg(scene, pot_1="mug", bowl_1="mug"))[0]  # two equally good mugs
    assert unique > math.log(0.9)
    assert absent < math.log(0.01) and absent >= LOG_FLOOR
    assert two < unique - 1.0  # the definite article presupposes one
    # the black mug disambiguates two mugs
    prog2 = Program((Place(IT, "in front of", Ref.make("mug", ["black"])),))
    lk2 = GroundingLikelihood(shipped, scene, prog2, held="ball-1")
    assert lk2.log_prob(_cfg(scene, pot_1="mug", bowl_1="mug"))[0] > math.log(0.9)


def test_it_contributes_no_factor(shipped):
    scene = load_scene("examples/showcase.json")
    ref = Ref.make("ball", [], [Relation("in front of", Ref.make("can"))])
    configs = torch.randint(0, 101, (64, len(scene)), generator=torch.Generator().manual_seed(2))
    configs[:, 0] = V.noun_index("can")
    a = GroundingLikelihood(shipped, scene, Program((Pick(ref),))).log_prob(configs)
    b = GroundingLikelihood(shipped, scene, Program((Place(IT, "near", ref),)), held="ball-1").log_prob(configs)
    torch.testing.assert_close(a, b)


def test_shipped_fast_equals_plain_float32(shipped):
    scene = load_scene("examples/showcase.json")
    prog = Program((Pick(Ref.make("ball", ["blue"], [Relation("in front of", Ref.make("can", ["red"]))])),
                    Place(IT, "in front of", Ref.make("mug"))))
    lk = GroundingLikelihood(shipped, scene, prog)
    top2 = [[V.noun_index(n) for n, _ in a.top_labels(2)] for a in scene.anchors]
    configs = torch.tensor([[top2[j][(k >> j) & 1] for j in range(len(scene))] for k in range(2 ** len(scene))])
    torch.testing.assert_close(lk.log_prob(configs), lk.log_prob_plain(configs), atol=1e-5, rtol=0)


def test_calibration_on_held_out_worlds(shipped):
    from reground_ppl.grounding.evaluate import calibration_report

    r = calibration_report(shipped, samples=600, seed=123)
    assert r["ece"] < 0.05 and r["auroc"] > 0.98
    assert r["mean_p"]["positive"] > 0.9 > 0.2 > r["mean_p"]["ambiguous"] > r["mean_p"]["absent"]
