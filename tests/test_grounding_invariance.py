"""What keeps the trained modules indifferent to what does not decide the answer: the Shift kernels'
invariance term (against a brute-force sum; it moves only entries inside a relation's region), the
Detect filters' invariance term (against a brute-force sum; it leaves a filter's own word alone), and
the shipped weights on ties — two referents equally good by the grid semantics — whose Locate
should split them instead of choosing."""

import pytest
import torch
from hypothesis import given, settings, strategies as st

from reground_ppl.grounding.semantics import holds, region
from reground_ppl.grounding.train import filter_groups, filter_invariance, kernel_invariance, relation_regions
from reground_ppl.vocabulary import vocabulary

V = vocabulary()
SHAPE = (4, 3, 2)  # a small grid: kernels of 9 x 7 x 5


def _brute(kernel, names):
    total = 0.0
    W, H, L = SHAPE
    for p, name in enumerate(names):
        prep = V.preposition(name)
        inside = [float(kernel[p, i, j, k]) for i in range(2 * W + 1) for j in range(2 * H + 1) for k in range(2 * L + 1)
                  if holds(prep, (i - W, j - H, k - L))]
        if inside:
            m = sum(inside) / len(inside)
            total += sum((v - m) ** 2 for v in inside)
    return total


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_invariance_is_the_spread_inside_each_region(seed):
    R = relation_regions(V, SHAPE)
    k = torch.rand(len(V.preposition_names), *R.shape[1:], generator=torch.Generator().manual_seed(seed),
                   dtype=torch.float64)
    assert float(kernel_invariance(k, R.double())) == pytest.approx(_brute(k, V.preposition_names), rel=1e-9, abs=1e-12)
    # constant inside every region, anything outside: no spread
    flat = torch.where(R.bool(), 0.3, k)
    assert float(kernel_invariance(flat, R.double())) < 1e-24


def test_invariance_moves_only_the_entries_inside_the_region():
    R = relation_regions(V, SHAPE)
    assert torch.equal(R[V.preposition_names.index("left of")].bool(), region("left of", SHAPE))
    k = torch.rand(len(V.preposition_names), *R.shape[1:], generator=torch.Generator().manual_seed(0)).requires_grad_()
    kernel_invariance(k, R).backward()
    outside = ~R.bool()
    assert float(k.grad[outside].abs().max()) == 0.0 and float(k.grad[R.bool()].abs().max()) > 0
    # a gradient step shrinks the spread and keeps each region's mean
    with torch.no_grad():
        step = k - 0.1 * k.grad
        mean = lambda t: (t * R).sum(dim=(1, 2, 3)) / R.sum(dim=(1, 2, 3)).clamp(min=1)  # noqa: E731
        assert float(kernel_invariance(step, R)) < float(kernel_invariance(k, R))
        assert torch.allclose(mean(step), mean(k), atol=1e-6)


def _filter_brute(nouns, adjectives):
    """Σ over noun filters and adjective kinds, and over adjective filters and the noun channels and
    the other kinds, of the squared deviations from the group's mean — one channel at a time."""
    kinds = {}
    for a in V.adjectives:
        kinds.setdefault(a.kind, []).append(V.adjective_channel(a.name))
    noun_channels = list(range(len(V.nouns)))
    total = 0.0

    def dev(w, chans):
        vals = [float(w[c]) for c in chans]
        m = sum(vals) / len(vals)
        return sum((v - m) ** 2 for v in vals)

    for w in nouns:
        total += sum(dev(w, chans) for chans in kinds.values())
    for a, w in zip(V.adjectives, adjectives):
        total += dev(w, noun_channels) + sum(dev(w, chans) for kind, chans in kinds.items() if kind != a.kind)
    return total


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_filter_invariance_is_the_spread_over_unread_channels(seed):
    g = torch.Generator().manual_seed(seed)
    C = V.n_channels
    nouns = torch.rand(len(V.nouns), C, generator=g, dtype=torch.float64)
    adjectives = torch.rand(len(V.adjectives), C, generator=g, dtype=torch.float64)
    masks, held = filter_groups(V)
    got = float(filter_invariance(nouns, adjectives, masks.double(), held.double()))
    assert got == pytest.approx(_filter_brute(nouns, adjectives), rel=1e-9)


def test_filter_invariance_leaves_a_filters_own_word_alone():
    masks, held = filter_groups(V)
    g = torch.Generator().manual_seed(0)
    nouns = torch.rand(len(V.nouns), V.n_channels, generator=g).requires_grad_()
    adjectives = torch.rand(len(V.adjectives), V.n_channels, generator=g).requires_grad_()
    filter_invariance(nouns, adjectives, masks, held).backward()
    assert float(nouns.grad[:, :len(V.nouns)].abs().max()) == 0.0  # a noun's noun channels: the data's
    big = V.adjective_names.index("big")
    sizes = [V.adjective_channel(a) for a in V.words_of_kind("size")]
    assert float(adjectives.grad[big, sizes].abs().max()) == 0.0  # "big" on the size channels: the data's
    assert float(adjectives.grad[big, :len(V.nouns)].abs().max()) > 0  # but not on the nouns


def test_shipped_noun_filters_weigh_sizes_alike():
    """"the yellow lemon" with a big and a small lemon is an even tie: the shipped noun filters weigh
    the values of each adjective kind alike — spread 0.0016 in all, the lemon's four size entries
    0.0113–0.0114, the widest range of a noun over one kind 0.016 (weights trained without the filter
    invariance term: spread 15.0, the lemon's "big" 0.021 against "small" −0.004)."""
    from reground_ppl.grounding.weights import load_grounder

    g = load_grounder()
    masks, held = filter_groups(V)
    assert float(filter_invariance(g.nouns.weight, g.adjectives.weight, masks, held)) < 0.05
    w = g.nouns.weight[V.noun_index("lemon")]
    sizes = [float(w[V.adjective_channel(a)]) for a in V.words_of_kind("size")]
    assert max(sizes) - min(sizes) < 0.002


def _tie_shares(grounder, samples):
    """For every expression with exactly two referent cells: the larger of their two Locate shares."""
    from reground_ppl.grounding.data import GridBuilder
    from reground_ppl.grounding.train import collate, tree_logits

    out = []
    with torch.no_grad():
        x, groups = collate(samples, GridBuilder(grounder.spec, grounder.vocab))
        for grp in groups:
            for node, lg in enumerate(tree_logits(grounder, x, grp)):
                p = torch.softmax(lg, 1)
                for k, tg in enumerate(grp["targets"]):
                    if len(tg[node]) == 2:
                        a, b = (float(p[k, c]) for c in sorted(tg[node]))
                        out.append(max(a, b) / (a + b))
    return torch.tensor(out)


def test_shipped_weights_split_ties():
    """Held-out unconstrained ties (seed 8): two referents equally good by the grid semantics, either
    exact copies at two offsets or differing in what the expression leaves unsaid. An even split is
    0.5; the answer acts on a share of 2/3. Mean larger share: the shipped weights 0.544 (exact copies)
    / 0.545 (unsaid attributes differ); without the Detect filter invariance term 0.540 / 0.657;
    without the Shift invariance term too and with exact-copy ties only (the 102-noun vocabulary's
    weights) 0.574 / 0.708."""
    from reground_ppl.grounding.data import generate_batch
    from reground_ppl.grounding.weights import load_grounder

    torch.set_num_threads(1)
    g = load_grounder()
    for tie_rate, bound in ((0.0, 0.56), (1.0, 0.57)):
        data = [s for s in generate_batch(6, 400, 8, None, negative_rate=1.0, tie_rate=tie_rate) if s.variant == "ambiguous"]
        shares = _tie_shares(g, data)
        assert len(shares) > 150 and float(shares.mean()) < bound, (tie_rate, float(shares.mean()))
