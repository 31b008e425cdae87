"""Elongated neighbours as oriented rectangles in the place planner (issue 10: table 19's ball set
down on a book's corner that its disc left out), checked against brute-force point sampling and on
the recorded percepts of table 19."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.action.place import Disc, distance_to, free_spot, rect_distance, rect_of

rect = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi), st.floats(0.005, 0.15),
                 st.floats(0.005, 0.15))


def _samples(r, n: int = 40):
    """Points filling the rectangle ``(cx, cy, θ, half_long, half_short)`` (its boundary included)."""
    cx, cy, th, hl, hs = r
    c, s = math.cos(th), math.sin(th)
    return [(cx + a * c - b * s, cy + a * s + b * c)
            for a in (hl * (2 * i / n - 1) for i in range(n + 1)) for b in (hs * (2 * j / n - 1) for j in range(n + 1))]


@settings(max_examples=60, deadline=None)
@given(rect, rect)
def test_rectangle_distance_is_the_least_distance_between_their_points(a, b):
    """rect_distance(a, b) = min over point pairs (sampled at ≤ 7.5 mm spacing: within 1 cm of it,
    never more than it) and 0 exactly when they overlap."""
    pa, pb = _samples(a), _samples(b)
    brute = min(math.hypot(x - u, y - v) for x, y in pa[::7] + _edge(a) for u, v in pb[::7] + _edge(b))
    d = rect_distance(a, b)
    assert d >= 0.0
    assert d <= brute + 1e-9
    assert brute - d <= 0.011


def _edge(r, n: int = 80):
    cx, cy, th, hl, hs = r
    c, s = math.cos(th), math.sin(th)
    pts = []
    for k in range(n + 1):
        t = 2 * k / n - 1
        for a, b in ((hl * t, hs), (hl * t, -hs), (hl, hs * t), (-hl, hs * t)):
            pts.append((cx + a * c - b * s, cy + a * s + b * c))
    return pts


@settings(max_examples=80, deadline=None)
@given(rect, st.floats(-0.4, 0.4), st.floats(-0.4, 0.4))
def test_point_distance_to_a_rectangle_matches_its_sampled_edge(r, x, y):
    """distance_to: 0 inside, else the least distance to the sampled boundary (within its spacing)."""
    cx, cy, th, hl, hs = r
    o = Disc(cx, cy, math.hypot(hl, hs), math.inf, th, hl, hs)
    d = distance_to(o, x, y)
    edge = min(math.hypot(x - u, y - v) for u, v in _edge(r))
    c, s = math.cos(th), math.sin(th)
    inside = abs((x - cx) * c + (y - cy) * s) <= hl and abs(-(x - cx) * s + (y - cy) * c) <= hs
    if inside:
        assert d == 0.0
    else:
        assert d <= edge + 1e-9 and edge - d <= 0.004


# table 19 (loop benchmark, seed 0): "pick up the ball | put it left of the cyan book" — the
# percepts the robot saw at the place (x, y, θ, long, short, height), the held ball's disc radius
BOOK = (0.32, -0.0282, -0.8002, 0.2515, 0.2021, 0.0399)
NEIGHBOURS = [Disc(0.652, 0.005, 0.04, 0.09), rect_of(0.5933, 0.1837, 1.4282, 0.1618, 0.1206, 0.032),
              Disc(0.599, -0.164, 0.085, 0.021), Disc(0.402, 0.242, 0.055, 0.131),
              rect_of(0.4487, -0.2499, -1.1299, 0.0693, 0.0564, 0.065), Disc(0.234, -0.27, 0.033, 0.166),
              Disc(0.158, 0.205, 0.084, 0.02), Disc(0.138, -0.199, 0.053, 0.102)]
# the simulator's book (truth, for the check only): the category's 0.2 × 0.15 m box at scale 1.307
TRUE_BOOK = (0.3219999, -0.0235622, -0.7997574, 0.100 * 1.3074766, 0.075 * 1.3074766)
BALL_R = 0.024  # the ball's true radius


def _spot(book):
    ref = Disc(BOOK[0], BOOK[1], 0.5 * math.hypot(BOOK[3], BOOK[4]))
    return free_spot((0.3101, 0.075), 0.029, NEIGHBOURS + [book], relation="left of", reference=ref, gap=0.02)


def test_table_19_ball_is_put_down_clear_of_the_book_corner():
    """With the book as its rectangle the spot keeps the ball 3 cm off the true book; with the disc of
    its extent (the model before) the nearest spot left 3 mm (the robot, going on to the next spots
    for its hand, set the ball onto the book's corner: it rolled off the relation's wedge)."""
    x, y, th, lng, sh, h = BOOK
    book = Disc(x, y, 0.5 * sh + 0.25 * (lng - sh) + 0.005, h + 0.005)  # the old disc
    old = _spot(book)
    assert old is not None and rect_distance((*old, 0.0, 0.0, 0.0), TRUE_BOOK) < BALL_R + 0.01
    new = _spot(rect_of(x, y, th, lng, sh, h + 0.005))
    assert new is not None and rect_distance((*new, 0.0, 0.0, 0.0), TRUE_BOOK) >= BALL_R + 0.025


@pytest.mark.slow
@pytest.mark.parametrize("table", [19, 280, 293])
def test_loop_oracle_places_that_failed(table):
    """Tables 19 (book corner), 280 (a can kept by one finger after the release) and 293 (the park
    swept a pot over): the oracle condition now succeeds (about 10 s each)."""
    from reground_ppl.loop.bench import rollout

    (row,) = rollout(table, ("oracle",))
    assert row["success"], row
