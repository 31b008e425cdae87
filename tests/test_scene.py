import json
import math

import pytest
from hypothesis import given, strategies as st

from reground_ppl.anchoring.scene import load_scene, parse_scene, save_scene
from reground_ppl.errors import SceneError
from reground_ppl.vocabulary import vocabulary


def anchor(**kw):
    a = {"id": "mug-1", "position": [0.4, 0.0, 0.05], "labels": {"mug": 0.6, "cup": 0.3}}
    a.update(kw)
    return a


def test_showcase_loads(showcase_path):
    s = load_scene(str(showcase_path))
    assert len(s) == 6
    pot = s.anchor("pot-1")
    assert pot.top_label == "pot" and pot.prior(2) == pytest.approx({"pot": 0.62, "mug": 0.38})
    assert s.anchor("bowl-1").attribute("color") == {"white": 0.85, "gray": 0.15}


def test_round_trip_is_lossless(showcase_path, tmp_path):
    doc = json.loads(showcase_path.read_text())
    s = parse_scene(doc)
    assert s.to_json() == doc
    out = tmp_path / "s.json"
    save_scene(s, str(out))
    assert json.loads(out.read_text()) == doc
    assert load_scene(str(out)) == s


def test_aliases_are_canonicalised():
    s = parse_scene({"anchors": [anchor(color="grey", labels={"spatual": 0.7})]})
    assert s.anchors[0].color == "gray" and s.anchors[0].labels == {"spatula": 0.7}


BAD = [
    ({"anchors": [anchor(labels={"spaceship": 0.5})]}, "spaceship"),
    ({"anchors": [anchor(labels={"mug": 0.7, "cup": 0.5})]}, "sum"),
    ({"anchors": [anchor(labels={"mug": -0.1})]}, "outside"),
    ({"anchors": [anchor(labels={"mug": 1.5})]}, "outside"),
    ({"anchors": [anchor(labels={})]}, "labels"),
    ({"anchors": [anchor(position=[0.4, 0.0])]}, "position"),
    ({"anchors": [anchor(position=[2.0, 0.0, 0.0])]}, "outside the workspace"),
    ({"anchors": [anchor(position=[0.4, "a", 0.0])]}, "number"),
    ({"anchors": [anchor(), anchor()]}, "duplicate id"),
    ({"anchors": [anchor(color="sparkly")]}, "sparkly"),
    ({"anchors": [anchor(color="big")]}, "colour word"),
    ({"anchors": [anchor(size={"big": 0.8, "tiny": 0.5})]}, "sum"),
    ({"anchors": [{"position": [0.4, 0, 0], "labels": {"mug": 1}}]}, "'id'"),
    ({"anchors": [{"id": "a", "labels": {"mug": 1}}]}, "'position'"),
    ({"anchors": [{"id": "a", "position": [0.4, 0, 0]}]}, "'labels'"),
    ({"anchors": [anchor()], "held": "ball-9"}, "held"),
    ({"anchors": [anchor()], "workspace": {"x": [1, 0], "y": [0, 1], "z": [0, 1]}}, "workspace.x"),
    ({"anchors": "nope"}, "anchors"),
    ({}, "anchors"),
    ([], "object"),
    ({"anchors": [anchor(colour="red")]}, "colour"),
]


@pytest.mark.parametrize("doc,needle", BAD)
def test_bad_scenes(doc, needle):
    with pytest.raises(SceneError, match=needle):
        parse_scene(doc)


def test_nan_and_infinity_are_rejected(tmp_path):
    for text in ('{"anchors": [{"id": "a", "position": [NaN, 0, 0], "labels": {"mug": 1}}]}',
                 '{"anchors": [{"id": "a", "position": [Infinity, 0, 0], "labels": {"mug": 1}}]}'):
        p = tmp_path / "s.json"
        p.write_text(text)
        with pytest.raises(SceneError):
            load_scene(str(p))


def test_not_json_and_missing_file(tmp_path):
    p = tmp_path / "s.json"
    p.write_text("{not json")
    with pytest.raises(SceneError, match="not JSON"):
        load_scene(str(p))
    with pytest.raises(SceneError, match="missing.json"):
        load_scene(str(tmp_path / "missing.json"))


CATS = vocabulary().categories


@st.composite
def scenes(draw):
    n = draw(st.integers(1, 8))
    anchors = []
    for i in range(n):
        k = draw(st.integers(1, 3))
        labels = draw(st.lists(st.sampled_from(CATS), min_size=k, max_size=k, unique=True))
        raw = draw(st.lists(st.floats(0, 1), min_size=k, max_size=k))
        total = sum(raw) or 1.0
        scale = draw(st.floats(0.2, 1.0))
        probs = {l: r / total * scale for l, r in zip(labels, raw)}
        pos = [draw(st.floats(0, 0.8)), draw(st.floats(-0.4, 0.4)), draw(st.floats(0, 0.3))]
        anchors.append({"id": f"a-{i}", "position": pos, "labels": probs})
    return {"anchors": anchors}


@given(scenes())
def test_round_trip_property(doc):
    s = parse_scene(doc)
    assert parse_scene(json.loads(json.dumps(s.to_json()))) == s
    for a in s.anchors:
        p = a.prior(2)
        assert math.isclose(sum(p.values()), 1.0, rel_tol=1e-9)
        assert list(p) == [name for name, _ in a.top_labels(2)]


def test_with_labels_revises_beliefs(showcase_path):
    s = load_scene(str(showcase_path))
    t = s.with_labels({"pot-1": {"mug": 0.97, "pot": 0.03}})
    assert t.anchor("pot-1").top_label == "mug" and s.anchor("pot-1").top_label == "pot"
    assert t.anchor("ball-1") == s.anchor("ball-1")
