"""Objects closer together than the scenes' spacing: separated by their colour edge, or, of one
colour, by the depth edge between two footprints; one object cut apart by a nearer one: joined (the
robot puts things down where the scene generator never would)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reground_ppl.anchoring.system import AnchoringSystem
from reground_ppl.perception.pipeline import Perceiver, truth_of
from reground_ppl.perception.segment import segment
from reground_ppl.perception.sim import World, make_object, random_scene


def _pair_frame(gap: float):
    """A green bottle and a blue ball with ``gap`` metres between their footprints."""
    rng = np.random.default_rng(3)
    bottle = make_object("sim-1", "bottle", rng, color="green", size="small")
    ball = make_object("sim-2", "ball", rng, color="blue", size="small")
    d = bottle.radius + ball.radius + gap
    objs = [replace(ball, x=0.30, y=-0.05), replace(bottle, x=0.30 + 0.6 * d, y=-0.05 - 0.8 * d)]
    with World(noise_seed=1) as w:
        for o in objs:
            w.add(o)
        w.settle()
        return w.render()


@pytest.fixture(scope="module")
def touching():
    return _pair_frame(0.012)


def _owners(percepts, frame) -> list[int | None]:
    return [truth_of(p.mask, frame.truth) for p in percepts]


def test_a_bottle_put_down_beside_a_ball_stays_two_percepts(touching):
    percepts, _, _ = segment(touching.rgb, touching.depth, touching.camera)
    assert sorted(_owners(percepts, touching)) == [0, 1]  # ball, bottle
    # either edge alone keeps them apart; without both the footprints' 1.2 cm gap merges them
    for colour_min, apart in ((0.0, True), (0.5, False)):
        percepts, _, _ = segment(touching.rgb, touching.depth, touching.camera, colour_min=colour_min, apart=apart)
        assert sorted(_owners(percepts, touching)) == [0, 1]
    merged, _, _ = segment(touching.rgb, touching.depth, touching.camera, colour_min=0.0, apart=False)
    assert len(merged) == 1


def test_two_anchors_stay_when_the_bottle_is_put_down_beside_the_ball(touching):
    """Issue 21's tenth instruction: "put it left of the block" set the bottle 9.8 cm from the
    block's centre, and one anchor was left for the two. Here: seen apart, then put together."""
    perceiver = Perceiver()
    apart = _pair_frame(0.06)
    s = AnchoringSystem(perceiver.model.categories)
    for k in range(3):
        s.step(perceiver.perceive(apart.rgb, apart.depth, t=0.2 * k), 0.2 * k)
    assert len(s.anchors) == 2
    t = 10.0  # an arm action later, the bottle set down beside the ball: its anchor is put at the
    bottle = next(a for a in s.anchors.values() if a.position[1] < -0.06)  # spot (the loop's proprioception)
    put = next(o for o in perceiver.perceive(touching.rgb, touching.depth) if o.position[1] < -0.06)
    bottle.tracker.kf.x[[0, 2, 4]] = put.position
    for k in range(6):
        r = s.step(perceiver.perceive(touching.rgb, touching.depth, t=t + 0.2 * k), t + 0.2 * k)
        assert r.retired == [] and r.acquired == []
    assert len(s.anchors) == 2


def test_a_plate_cut_in_two_by_a_bottle_in_front_is_one_percept():
    """Table 0: the bottle in front of the plate splits it into a large part and a sliver; the
    sliver alone was a second "plate" and pulled the first one's centre 4.6 cm off."""
    perceiver = Perceiver()
    with World(perceiver.camera, noise_seed=0) as w:
        for o in random_scene(0, 8):
            w.add(o)
        w.settle()
        frame = w.render()
    plate = next(k for k, t in enumerate(frame.objects) if t.category == "plate")
    obs = perceiver.perceive(frame.rgb, frame.depth)
    mine = [o for o in obs if truth_of(o.mask, frame.truth) == plate]
    assert len(mine) == 1
    assert np.linalg.norm(mine[0].position - np.asarray(frame.objects[plate].position)) < 0.015
    assert len(obs) == len(frame.objects)


def _side_by_side(a: tuple[str, str], b: tuple[str, str], gap: float = 0.008):
    """Two objects of one colour side by side across the camera's view, ``gap`` metres apart."""
    rng = np.random.default_rng(3)
    first = make_object("sim-1", a[0], rng, color=a[1], size="small")
    second = make_object("sim-2", b[0], rng, color=b[1], size="small")
    with World(noise_seed=1) as w:
        w.add(replace(first, x=0.35, y=0.0))
        w.add(replace(second, x=0.35, y=first.radius + second.radius + gap))
        w.settle()
        return w.render()


@pytest.mark.parametrize("a,b,gap", [
    (("lemon", "yellow"), ("lemon", "yellow"), 0.002), (("cup", "yellow"), ("lemon", "yellow"), 0.005),
    (("pot", "red"), ("toy", "red"), 0.005), (("can", "red"), ("can", "red"), 0.008),
])
def test_two_objects_of_one_colour_side_by_side_stay_two_percepts(a, b, gap):
    frame = _side_by_side(a, b, gap)
    percepts, _, _ = segment(frame.rgb, frame.depth, frame.camera)
    assert sorted(_owners(percepts, frame)) == [0, 1]
    # without the depth edge's footprints test their colours agree and they are merged into one
    merged, _, _ = segment(frame.rgb, frame.depth, frame.camera, apart=False)
    assert len(merged) == 1


def test_the_parts_of_one_object_share_a_footprint_and_stay_one_percept():
    """A bottle's top and foot on either side of the person's hand, a bowl's inside within its rim:
    never two objects, whatever the depth step between them."""
    from reground_ppl.perception.segment import _stand_apart

    rng = np.random.default_rng(0)
    foot = np.c_[rng.uniform(-0.03, 0.03, (300, 2)), rng.uniform(0.0, 0.06, 300)]
    top = np.c_[rng.uniform(-0.02, 0.02, (300, 2)), rng.uniform(0.12, 0.18, 300)]
    assert not _stand_apart(foot, top)  # the top does not reach the table
    rim = np.c_[rng.uniform(-0.06, 0.06, (300, 2)), rng.uniform(0.0, 0.05, 300)]
    inside = np.c_[rng.uniform(-0.04, 0.04, (300, 2)), rng.uniform(0.005, 0.01, 300)]
    assert not _stand_apart(rim, inside)  # the inside lies within the rim's footprint
    beside = np.c_[rng.uniform(0.065, 0.125, 300), rng.uniform(-0.03, 0.03, 300), rng.uniform(0.0, 0.05, 300)]
    assert _stand_apart(rim, beside) and _stand_apart(beside, rim)  # two footprints side by side


@pytest.mark.parametrize("a,b,other", [
    ((86.3, -4.0, 83.0), (50.2, -3.0, 52.0), False),  # a yellow block's lit top and shaded side (ΔE 32)
    ((56.9, -54.0, 45.0), (31.8, -34.0, 27.0), False),  # a green book's cover and edge (ΔE 28)
    ((52.6, 31.2, -4.7), (42.4, 26.0, -4.0), False),  # a pink bowl's outside and inside
    ((70.3, -2.5, 1.8), (40.0, -1.5, 1.0), False),  # a white egg and its shaded side: grey both
    ((64.8, -7.5, 63.8), (57.3, -55.0, 42.3), True),  # soak table 2: a yellow lemon against a green plate
    ((70.3, -2.5, 1.8), (64.8, -7.5, 63.8), True),  # a white egg against the lemon
    ((55.0, 60.0, 45.0), (50.0, 50.0, 40.0), False),  # red and a darker red
])
def test_other_colour_is_another_hue_not_another_shade(a, b, other):
    from reground_ppl.perception.segment import _other_colour

    assert _other_colour(np.array(a), np.array(b)) is other
    assert _other_colour(np.array(b), np.array(a)) is other


def test_a_lemon_resting_against_a_plate_of_another_colour_is_its_own_percept():
    """Soak table 2 (``random_scene(2, 8)``) after its 15th instruction: the yellow lemon, rolled,
    rests behind the green plate's rim as the camera sees it; depth runs on across the contact,
    so plate and lemon were one component and one percept ``plate-1`` (the lemon 9 % of it) for
    the 86 instructions left, the lemon's anchor 3.3 cm off. The colour edge cuts them apart."""
    import pybullet as p

    poses = {  # the two bodies' base poses in that session (position, quaternion)
        "sim-4": ((0.360787, -0.096755, 0.013146), (2e-06, 1e-06, 0.571657, 0.820493)),
        "sim-6": ((0.541774, -0.129065, 0.039228), (-0.057884, 0.067783, 0.973216, -0.211909)),
    }
    perceiver = Perceiver()
    with World(perceiver.camera, noise_seed=2) as w:
        for o in random_scene(2, 8):
            w.add(o)
        for oid, (pos, quat) in poses.items():
            p.resetBasePositionAndOrientation(w._bodies[oid], pos, quat, physicsClientId=w.client)
        frame = w.render()
    lemon, plate = (next(k for k, t in enumerate(frame.objects) if t.category == c) for c in ("lemon", "plate"))
    merged, _, _ = segment(frame.rgb, frame.depth, frame.camera, split_colours=False)
    assert lemon not in _owners(merged, frame) and len(merged) == len(frame.objects) - 1  # the lemon in the plate's
    obs = perceiver.perceive(frame.rgb, frame.depth)
    assert sorted(_owners(obs, frame)) == list(range(len(frame.objects)))  # every object its own percept
    mine = next(o for o in obs if truth_of(o.mask, frame.truth) == lemon)
    assert int(mine.mask.sum()) >= 0.9 * int((frame.truth == lemon).sum())
    assert np.linalg.norm(mine.position - poses["sim-6"][0]) < 0.02  # its visible part: 1.5 cm off its centre
    theirs = next(o for o in obs if truth_of(o.mask, frame.truth) == plate)
    assert int((theirs.mask & (frame.truth == lemon)).sum()) <= 0.02 * int(theirs.mask.sum())  # none of the lemon
