"""Putting things down: a rim-held bowl arrives level where it was sent, nothing stays on a finger,
the free-spot search spaces the held object by the disc it takes (not its generous bounding disc).
Real physics (the benchmark's own seeded trials), no mocks."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.bench import run_trials
from reground_ppl.action.grasp import Footprint


@given(st.floats(0.01, 0.3), st.floats(0.0, 1.0), st.booleans())
@settings(max_examples=200, deadline=None)
def test_extent_lies_between_the_inscribed_and_the_bounding_disc(long, share, round_):
    short = long if round_ else long * share
    fp = Footprint(0.3, 0.0, 0.0, long, max(short, 1e-3), 0.05, round_=round_)
    assert 0.5 * fp.short < fp.extent <= fp.radius + 0.005
    if round_:  # a round footprint: its radius and 5 mm
        assert math.isclose(fp.extent, 0.5 * fp.long + 0.005)


def test_rim_held_bowl_is_put_down_level_where_commanded():
    # trial 220: a 19 cm bowl held at its front rim; it hung 0.65 rad tilted, swung to 1.7 rad in
    # the transfer and came to rest 8.4 cm off the commanded spot (4 cm of it the free-spot search
    # moving the spot by the bowl's bounding disc)
    rec = run_trials(221, seed=0, only={220})["records"][0]
    assert rec["reason"] is None and rec["grasp"] == "rim", rec
    assert rec["tilt"] <= 0.1, rec  # upright, not on its side or upside down
    assert rec["error_m"] <= 0.03 and rec["spot_error_m"] <= 0.025, rec
