"""Fuzzing the scene reader: every document is a Scene or a SceneError, never another exception;
every accepted scene saves and reads back exactly and prints as UTF-8.

The quick run (default suite) draws 300 documents through ``parse_scene`` and 150 file contents
through ``load_scene``, and 20 files through ``reground relabel`` in-process (which stops at the
scene for the bad ones); ``-m slow`` draws 10,000 documents and 10,000 file contents (counts in
README). The seeded corpus runs in full every time.
"""

from __future__ import annotations

import json
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _fuzz import CATEGORIES, CORPUS, dumps, scene_doc, scene_text, valid_position
from reground_ppl.anchoring.scene import Scene, load_scene, parse_scene, save_scene
from reground_ppl.cli import main
from reground_ppl.errors import SceneError

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


def accepted(scene: Scene, tmp) -> None:
    """An accepted scene round-trips exactly through a file and prints as UTF-8."""
    save_scene(scene, tmp)
    again = load_scene(str(tmp))
    assert again.to_json() == scene.to_json() or _close(again, scene)
    text = json.dumps(scene.to_json(), ensure_ascii=False)
    text.encode("utf-8")  # no lone surrogate can reach the output
    for a in scene.anchors:
        f"{a.id:<12}".encode("utf-8")


def _close(a: Scene, b: Scene) -> bool:
    """save_scene may round positions (µm) and probabilities (1e-6): ids and words exactly, numbers closely."""
    if a.ids != b.ids or a.held != b.held:
        return False
    for x, y in zip(a.anchors, b.anchors):
        if set(x.labels) != set(y.labels) or any(abs(x.labels[k] - y.labels[k]) > 2e-6 for k in x.labels):
            return False
        if any(abs(p - q) > 2e-6 for p, q in zip(x.position, y.position)):
            return False
    return True


def doc_outcome(doc, tmp) -> str:
    try:
        scene = parse_scene(doc)
    except SceneError as exc:
        str(exc).encode("utf-8", "backslashreplace")
        assert "\n" not in str(exc)
        return "error"
    accepted(scene, tmp)
    return "scene"


def text_outcome(content, path, tmp) -> str:
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
    try:
        scene = load_scene(str(path))
    except SceneError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return "error"
    accepted(scene, tmp)
    return "scene"


@st.composite
def valid_doc(draw) -> dict:
    """A document the reader must accept: mixed into the draws so that every run, whatever
    Hypothesis's generation does under load, also exercises the accepting path (save, read back)."""
    n = draw(st.integers(1, 5))
    anchors = []
    for i in range(n):
        cats = draw(st.lists(st.sampled_from(CATEGORIES), min_size=1, max_size=3, unique=True))
        ws = [draw(st.floats(0.01, 1.0)) for _ in cats]
        anchors.append({"id": f"o{i}", "position": draw(valid_position),
                        "labels": {c: w / sum(ws) for c, w in zip(cats, ws)}})
    return {"anchors": anchors}


def _run_docs(n: int, tmp_path) -> Counter:
    counts: Counter = Counter()

    @settings(max_examples=n, **SETTINGS)
    @given(st.one_of(scene_doc(), scene_doc(), scene_doc(), valid_doc()))
    def check(doc):
        counts[doc_outcome(doc, tmp_path / "saved.json")] += 1

    check()
    return counts


def _run_texts(n: int, tmp_path) -> Counter:
    counts: Counter = Counter()

    @settings(max_examples=n, **SETTINGS)
    @given(scene_text())
    def check(content):
        counts[text_outcome(content, tmp_path / "in.json", tmp_path / "saved.json")] += 1

    check()
    return counts


def test_corpus_scene_texts(tmp_path):
    counts = Counter(text_outcome(t, tmp_path / "in.json", tmp_path / "saved.json") for t in CORPUS["scene_texts"])
    assert sum(counts.values()) == len(CORPUS["scene_texts"])
    assert counts["error"] >= 20 and counts["scene"] >= 2


def test_fuzz_scene_documents_quick(tmp_path):
    counts = _run_docs(300, tmp_path)
    assert sum(counts.values()) >= 300 and counts["scene"] > 0 and counts["error"] > 0, counts


def test_fuzz_scene_files_quick(tmp_path):
    counts = _run_texts(150, tmp_path)
    assert sum(counts.values()) >= 150 and counts["error"] > 0, counts


@pytest.mark.slow
def test_fuzz_scenes_long(tmp_path, capsys):
    docs = _run_docs(10_000, tmp_path)
    texts = _run_texts(10_000, tmp_path)
    with capsys.disabled():
        print(f"\nfuzz scene documents (parse_scene): {sum(docs.values())}, {dict(docs)}")
        print(f"fuzz scene files (load_scene): {sum(texts.values())}, {dict(texts)}")
    assert sum(docs.values()) >= 10_000 and sum(texts.values()) >= 10_000


def test_fuzz_scene_files_through_the_cli(tmp_path, capsys):
    """A sample of files through `reground relabel … --json`: a scene fault is one error line, exit 2;
    an accepted scene goes on to inference (exit 0, or 2 for an inference-level refusal)."""
    codes: Counter = Counter()

    @settings(max_examples=20, **SETTINGS)
    @given(scene_text())
    def check(content):
        path = tmp_path / "in.json"
        path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
        capsys.readouterr()
        code = main(["relabel", str(path), "pick up the mug", "--json"])
        out, err = capsys.readouterr()
        assert code in (0, 2), (code, err)
        if code == 2:
            assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
        else:
            json.loads(out)
        codes[code] += 1

    check()
    assert sum(codes.values()) >= 20


def test_unusual_unicode_ids_round_trip_exactly(tmp_path):
    ids = ["é", "e\u0301", "ß", "İ", "中文-1", "мяч", "😀", "🏳️\u200d🌈", "a b", " lead", "\u00a0nbsp", "x" * 256, "ﬁ"]
    doc = {"anchors": [{"id": i, "position": [0.1 + 0.02 * n, 0.0, 0.0], "labels": {"mug": 1.0}} for n, i in enumerate(ids)]}
    scene = parse_scene(doc)
    save_scene(scene, tmp_path / "s.json")
    assert load_scene(str(tmp_path / "s.json")).ids == tuple(ids)


@pytest.mark.parametrize("bad", ["\ud83d", "a\ud83d\ude00", "a\x00", "\x1b[2J", "a\u2028b", "\u202eevil", "\ue000", "x" * 257])
def test_ids_that_cannot_round_trip_or_print_are_refused(bad):
    with pytest.raises(SceneError, match="anchors\\[0\\]\\.id"):
        parse_scene({"anchors": [{"id": bad, "position": [0.1, 0.0, 0.0], "labels": {"mug": 1.0}}]})
