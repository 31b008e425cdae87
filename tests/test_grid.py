import pytest
import torch
from hypothesis import given, strategies as st

from reground_ppl.anchoring.scene import parse_scene, load_scene
from reground_ppl.errors import GridError
from reground_ppl.frame import DEFAULT_GRID, GridSpec
from reground_ppl.grounding.grid import encode_scene, grid, grids, label_indices
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


def test_shape_and_channels(showcase_path):
    s = load_scene(str(showcase_path))
    g = grid(s)
    assert g.shape == (16, 16, 4, V.n_channels) and V.n_channels == 155  # 129 nouns + 26 adjectives
    pot = s.anchor("pot-1")
    i, j, k = DEFAULT_GRID.cell_of(pot.position)
    cell = g[i, j, k]
    assert cell[V.noun_channel("pot")] == 1 and cell[V.noun_channel("mug")] == 0
    assert cell[V.noun_channel("object")] == 1 and cell[V.adjective_channel("black")] == 1
    assert cell[V.adjective_channel("orange")] == 0
    # soft multi-hot for a colour distribution, size synonyms set together
    bowl = s.anchor("bowl-1")
    c = g[DEFAULT_GRID.cell_of(bowl.position)]
    assert c[V.adjective_channel("white")] == pytest.approx(0.85) and c[V.adjective_channel("gray")] == pytest.approx(0.15)
    assert c[V.adjective_channel("big")] == 1 and c[V.adjective_channel("large")] == 1
    # occupied cells only
    assert int((g.sum(-1) > 0).sum()) == len(s)


def test_labels_override(showcase_path):
    s = load_scene(str(showcase_path))
    labels = [a.top_label for a in s.anchors]
    labels[s.index("pot-1")] = "mug"
    g = grid(s, labels)
    cell = g[DEFAULT_GRID.cell_of(s.anchor("pot-1").position)]
    assert cell[V.noun_channel("mug")] == 1 and cell[V.noun_channel("pot")] == 0
    with pytest.raises(GridError, match="spaceship"):
        grid(s, ["spaceship"] * len(s))
    with pytest.raises(GridError, match="one per anchor"):
        grid(s, ["mug"])


def test_two_anchors_in_one_cell_union():
    s = parse_scene({"anchors": [
        {"id": "a", "position": [0.41, 0.01, 0.01], "labels": {"mug": 1.0}, "color": "red"},
        {"id": "b", "position": [0.42, 0.02, 0.02], "labels": {"apple": 1.0}, "color": "green"}]})
    enc = encode_scene(s)
    assert len(enc.collisions) == 1 and enc.collisions[0][1] == ("a", "b")
    g = grid(s)
    cell = g[DEFAULT_GRID.cell_of((0.41, 0.01, 0.01))]
    for ch in (V.noun_channel("mug"), V.noun_channel("apple"), V.adjective_channel("red"), V.adjective_channel("green")):
        assert cell[ch] == 1


def test_cell_edges():
    spec = GridSpec()
    assert spec.cell_of((0.0, -0.4, 0.0)) == (0, 0, 0)
    assert spec.cell_of((0.8, 0.4, 0.3)) == (15, 15, 3)
    assert spec.cell_of((0.05, -0.35, 0.075)) == (1, 1, 1)
    for idx in (0, 17, 1023):
        assert spec.flat_index(spec.unflat(idx)) == idx


@st.composite
def scene_and_configs(draw):
    n = draw(st.integers(1, 6))
    anchors = []
    for i in range(n):
        pos = [draw(st.floats(0, 0.8)), draw(st.floats(-0.4, 0.4)), draw(st.floats(0, 0.3))]
        cats = draw(st.lists(st.sampled_from(V.categories), min_size=2, max_size=2, unique=True))
        colour = draw(st.sampled_from(V.words_of_kind("colour")))
        anchors.append({"id": f"x{i}", "position": pos, "labels": {cats[0]: 0.6, cats[1]: 0.4}, "color": colour})
    s = parse_scene({"anchors": anchors})
    B = draw(st.integers(1, 5))
    configs = [[draw(st.sampled_from(list(a.labels))) for a in s.anchors] for _ in range(B)]
    return s, configs


@given(scene_and_configs())
def test_batch_equals_one_at_a_time(sc):
    s, configs = sc
    enc = encode_scene(s)
    idx = torch.stack([label_indices(s, c) for c in configs])
    batch = grids(enc, idx)
    for b, c in enumerate(configs):
        assert torch.equal(batch[b], grid(s, c))
