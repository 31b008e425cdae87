"""Training worlds with ``far_rate`` spread target–reference offsets over the whole table, so every
Shift kernel offset is trained (the fix for wrong flips at long distances), and stay correct."""

from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import SPREAD, generate_batch
from reground_ppl.vocabulary import vocabulary

SPEC = GridSpec()
V = vocabulary()


def distances(samples):
    out = []
    for s in samples:
        ref = s.program.steps[0].object
        if not ref.relations or V.preposition(ref.relations[0].preposition).kind not in SPREAD:
            continue
        (t,), (r,) = s.targets[0][0], s.targets[0][1]
        (ti, tj, _), (ri, rj, _) = SPEC.unflat(t), SPEC.unflat(r)
        out.append(max(abs(ti - ri), abs(tj - rj)))
    return out


def test_far_pairs_are_correct_and_spread():
    # 400 worlds: about a third hold a direction / distance relation (how many depends on the
    # vocabulary's size, which moves the seeded draws)
    far = generate_batch(3, 400, seed=11, action="pick", far_rate=1.0)
    assert all(s.grounded for s in far)  # every expression still resolves to its one object
    d_far = distances(far)
    d_base = distances(generate_batch(3, 400, seed=11, action="pick"))
    assert len(d_far) > 100 and min(d_far) <= 2 and max(d_far) >= 12
    share = lambda d: sum(x >= 12 for x in d) / len(d)  # the rarely trained far offsets
    assert share(d_far) > 2 * share(d_base)


def test_far_rate_zero_keeps_the_test_worlds():
    a = generate_batch(6, 40, seed=5)
    b = generate_batch(6, 40, seed=5, far_rate=0.0)
    assert [s.program for s in a] == [s.program for s in b]
    assert [s.world for s in a] == [s.world for s in b]
