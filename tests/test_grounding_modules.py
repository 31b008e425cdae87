"""The neural modules and the executor: exact equations, and every fast form against its reference."""

import pytest
import torch
from hypothesis import given, settings, strategies as st

from reground_ppl.errors import ProgramError
from reground_ppl.grounding.data import GridBuilder, generate_batch
from reground_ppl.grounding.executor import Grounder, batch_refs, structure
from reground_ppl.grounding.grid import grid
from reground_ppl.grounding.modules import Detect, Locate, Shift, and_, kernel_box_sums, shift_conv
from reground_ppl.grounding.train import collate, tree_logits
from reground_ppl.language.program import Ref, Relation

SHAPE = (16, 16, 4)


def _random_grounder(seed: int) -> Grounder:
    g = Grounder(seed=seed).double()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        # both signs of bias: relu(b) > 0 exercises the non-sparse branches too
        g.nouns.bias.copy_(torch.rand(g.nouns.bias.shape, generator=gen, dtype=torch.float64) * 0.6 - 0.3)
        g.adjectives.bias.copy_(torch.rand(g.adjectives.bias.shape, generator=gen, dtype=torch.float64) * 0.6 - 0.3)
        g.shifts.kernel.copy_(torch.randn(g.shifts.kernel.shape, generator=gen, dtype=torch.float64) * 0.3 + 0.1)
    return g


@settings(max_examples=15)
@given(st.integers(0, 10_000), st.sampled_from([(4, 3, 2), (5, 5, 1), (16, 16, 4)]))
def test_fft_shift_equals_conv3d(seed, shape):
    gen = torch.Generator().manual_seed(seed)
    W, H, L = shape
    a = torch.rand(3, W, H, L, generator=gen, dtype=torch.float64)
    k = torch.randn(3, 2 * W + 1, 2 * H + 1, 2 * L + 1, generator=gen, dtype=torch.float64)
    torch.testing.assert_close(shift_conv(a, k, "fft"), shift_conv(a, k, "conv3d"), atol=1e-9, rtol=1e-9)


def test_shift_convention_is_offset_from_source():
    # a one-hot source at j and a kernel that is 1 at offset d only → output one-hot at j + d
    W, H, L = SHAPE
    a = torch.zeros(1, W, H, L, dtype=torch.float64)
    a[0, 5, 6, 1] = 1.0
    k = torch.zeros(2 * W + 1, 2 * H + 1, 2 * L + 1, dtype=torch.float64)
    k[W - 2, H + 3, L + 1] = 1.0  # d = (-2, +3, +1)
    y = shift_conv(a, k, "conv3d")
    assert torch.nonzero(y[0]).tolist() == [[3, 9, 2]]
    assert torch.equal(shift_conv(a, k, "fft").round(), y)


def test_box_sums_are_the_shift_of_ones():
    gen = torch.Generator().manual_seed(1)
    k = torch.randn(4, 33, 33, 9, generator=gen, dtype=torch.float64)
    ones = torch.ones(4, *SHAPE, dtype=torch.float64)
    torch.testing.assert_close(kernel_box_sums(k, SHAPE), shift_conv(ones, k, "conv3d").reshape(4, -1), atol=1e-9, rtol=0)


def test_detect_and_locate_equations():
    det = Detect(3, 128)
    x = torch.rand(2, *SHAPE, 128)
    w = torch.tensor([1, 2])
    manual = torch.relu((x * det.weight[w].view(2, 1, 1, 1, 128)).sum(-1) + det.bias[w].view(2, 1, 1, 1))
    torch.testing.assert_close(det(x, w), manual)
    a = torch.rand(2, *SHAPE)
    assert torch.equal(and_(a, a, a), a * a * a)
    loc = Locate(scale=4.0, null_logit=1.5)
    lg = loc(a)
    assert lg.shape == (2, 16 * 16 * 4 + 1)
    torch.testing.assert_close(lg[:, :-1], 4.0 * a.reshape(2, -1))
    assert torch.all(lg[:, -1] == 1.5)


def test_shift_bank_uses_each_samples_kernel():
    s = Shift(5, SHAPE).double()
    a = torch.rand(4, *SHAPE, dtype=torch.float64)
    words = torch.tensor([3, 0, 3, 4])
    y = s(a, words)
    for b in range(4):
        torch.testing.assert_close(y[b], torch.relu(shift_conv(a[b:b + 1], s.kernel[words[b]], "conv3d"))[0])


@settings(max_examples=12)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.3, 0.5]))
def test_sparse_executor_equals_dense(seed, negative_rate):
    """Training runs on occupied cells only: the same logits as the full grids, every node."""
    g = _random_grounder(seed % 97)
    builder = GridBuilder()
    samples = generate_batch(6, 12, seed, None, negative_rate=negative_rate)
    xs, gs = collate(samples, builder)
    xd, gd = collate(samples, builder, dense=True)
    xs = type(xs)(xs.vectors.double(), xs.cells, xs.empty, xs.shape)
    torch.testing.assert_close(xs.dense(), xd.double())
    for a, b in zip(gs, gd):
        for u, v in zip(tree_logits(g, xs, a), tree_logits(g, xd.double(), b)):
            torch.testing.assert_close(u, v, atol=1e-9, rtol=1e-9)


def test_grid_builder_matches_grid_preprocessor():
    builder = GridBuilder()
    samples = generate_batch(6, 40, 3, None, negative_rate=0.5)
    dense = builder([s.world for s in samples])
    for s, d in zip(samples, dense):
        assert torch.equal(d, grid(s.world.to_scene(seed=5)))


def test_batching_by_structure_and_bad_words():
    a = Ref.make("mug", ["red"], [Relation("left of", Ref.make("can"))])
    b = Ref.make("ball", [], [Relation("near", Ref.make("bowl", ["big", "white"]))])
    assert structure(a) == structure(b) == ((),)
    rb = batch_refs([a, b])
    assert rb.adjectives.tolist() == [[5], [-1]] and rb.relations[0][1].adjectives.tolist() == [[-1, -1], [0, 14]]
    with pytest.raises(ProgramError, match="different structure"):
        batch_refs([a, Ref.make("mug")])
    with pytest.raises(ProgramError, match="spaceship"):
        batch_refs([Ref.make("spaceship")])
    with pytest.raises(ProgramError, match="sideways"):
        batch_refs([Ref.make("mug", [], [Relation("sideways", Ref.make("can"))])])


def test_missing_adjective_is_identity():
    g = _random_grounder(3)
    samples = generate_batch(2, 6, 11, None)
    x = GridBuilder()([s.world for s in samples]).double()
    plain = Ref.make("mug")
    padded = batch_refs([Ref.make("mug"), Ref.make("mug", ["red", "big"])])
    one = g.resolve(batch_refs([plain]).expand(6), x)[0]
    both = g.resolve(type(padded)(padded.noun[:1].expand(6), padded.adjectives[:1].expand(6, -1), ()), x)[0]
    torch.testing.assert_close(one, both)

