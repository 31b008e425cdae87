"""Objects closer together than the scenes' spacing: separated by their colour edge; one object cut
apart by a nearer one: joined (the robot puts things down where the scene generator never would)."""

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
    # without the colour edge the footprints' 1.2 cm gap merges them into one percept
    merged, _, _ = segment(touching.rgb, touching.depth, touching.camera, colour_min=0.0)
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
