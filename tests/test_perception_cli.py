"""``reground perceive`` through the CLI: the good path (CONTRACT.md) and bad inputs (exit 2)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.cli import main


@pytest.fixture(scope="module")
def seed1():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["perceive", "--scene-seed", "1", "--with-truth", "--json"])
    assert rc == 0
    return json.loads(buf.getvalue())


def test_perceive_seed1_matches_the_truth(seed1):
    doc = seed1
    truth = doc.pop("truth")
    scene = parse_scene(doc)  # without "truth" the output is a scene document
    assert len(scene.anchors) == len(truth)
    by_id = {a.id: a for a in scene.anchors}
    matched = [t["anchor"] for t in truth]
    assert None not in matched and len(set(matched)) == len(matched)
    for t in truth:
        a = by_id[t["anchor"]]
        assert np.linalg.norm(np.subtract(a.position, t["position"])) <= 0.02
        assert 1 <= len(a.labels) <= 3 and sum(a.labels.values()) <= 1 + 1e-6
        assert set(t) == {"id", "category", "color", "size", "position", "anchor"}


@pytest.fixture(scope="module")
def seed17():
    """A table where perception is unsure of some objects: its anchors' top labels are 0.32, 0.71,
    0.90 and ≥ 0.98 (so every branch of the candidate rule is taken)."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["perceive", "--scene-seed", "17", "--objects", "8", "--json"])
    assert rc == 0
    return json.loads(buf.getvalue())


def _rule(top: float) -> int:
    return 1 if top > 0.95 else 2 if top > 0.65 else 3


def test_perceive_labels_follow_the_candidate_rule(seed17):
    counts = []
    for a in seed17["anchors"]:
        values = list(a["labels"].values())
        assert values == sorted(values, reverse=True)  # the top candidates, most likely first
        top = values[0]
        # probabilities are floored to 1e-4: a top of 0.95004 prints as 0.95 and keeps one label
        assert len(values) in {_rule(top), _rule(top + 1e-4)}, a
        counts.append(len(values))
    assert sorted(set(counts)) == [1, 2, 3]  # the fixture exercises every branch of the rule


def test_perceive_writes_pngs_and_text(tmp_path, capsys):
    out = tmp_path / "pics"
    assert main(["perceive", "--scene-seed", "2", "--objects", "4", "--frames", "1", "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["anchors.png", "rgb.png", "segmentation.png"]
    text = capsys.readouterr().out
    assert "4 anchors from 4 objects" in text or "anchors from 4 objects" in text


@pytest.mark.parametrize("argv", [
    ["--objects", "0"],
    ["--objects", "-3"],
    ["--objects", "500"],
    ["--scene-seed", "-1"],
    ["--scene-seed", str(2**40)],
    ["--frames", "0"],
    ["--frames", "100000"],
    ["--objects", "three"],
])
def test_perceive_bad_inputs_exit_2(argv, capsys):
    assert _run(["perceive", *argv, "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.err.startswith("error:") and len(cap.err.strip().splitlines()) == 1
    assert cap.out == ""


def test_perceive_out_that_is_a_file_exits_2_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert _run(["perceive", "--out", str(f)]) == 2
    assert capsys.readouterr().err.startswith("error: out:")
    assert f.read_text() == "keep me"
    missing = tmp_path / "no" / "such" / "dir"
    assert _run(["perceive", "--out", str(missing)]) == 2
    assert not (tmp_path / "no").exists()


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        return int(exc.code)


def test_bad_input_through_the_console_script_is_one_error_line():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "perceive", "--objects", "0", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == ["error: objects: 0 is outside 1..12"]


def test_perceive_out_appears_whole_or_not_at_all(tmp_path, monkeypatch):
    """A failure while the pictures are written (here: the third one) leaves no partial set."""
    from reground_ppl.cli import main
    from reground_ppl.perception import draw

    real, calls = draw.write_png, []

    def failing(path, img):
        calls.append(path)
        if len(calls) == 3:
            raise KeyboardInterrupt  # as Ctrl-C / SIGTERM mid-write
        real(path, img)

    monkeypatch.setattr(draw, "write_png", failing)
    out = tmp_path / "pics"
    code = main(["perceive", "--scene-seed", "3", "--objects", "4", "--out", str(out), "--json"])
    assert code == 130  # "error: interrupted"
    assert len(calls) == 3 and not out.exists() and list(tmp_path.iterdir()) == []
