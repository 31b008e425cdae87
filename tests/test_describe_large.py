"""A question on a 200-anchor scene tells its options apart (issue 12: "the banana on the left
(obj-1) or the banana on the left (obj-31)" read the same words twice)."""

import numpy as np
from hypothesis import given, settings, strategies as st

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.reasoning.relabel import describe

CATEGORIES = ["banana", "apple", "cup", "mug", "bowl", "plate", "can", "ball"]


def _scene(seed: int, n: int = 200):
    rng = np.random.default_rng(seed)
    anchors = [{"id": f"obj-{i + 1}", "position": [float(rng.uniform(0, 0.8)), float(rng.uniform(-0.4, 0.4)), 0.03],
                "labels": {CATEGORIES[i % len(CATEGORIES)]: 0.9, "pear": 0.1}, "color": "yellow"}
               for i in range(n)]
    return parse_scene({"anchors": anchors})


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), k=st.integers(2, 3), data=st.data())
def test_options_on_a_200_anchor_scene_are_told_apart(seed, k, data):
    scene = _scene(seed)
    bananas = [a.id for a in scene.anchors if a.top_label == "banana"]
    options = data.draw(st.lists(st.sampled_from(bananas), min_size=k, max_size=k, unique=True))
    names = describe(scene, options)
    assert len(names) == k and len(set(names)) == k
    assert all("banana" in n for n in names)
