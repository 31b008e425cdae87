"""`reground ground`, `reground eval`, `reground train` through the CLI, bad inputs included."""

import io
import json
import shutil

import pytest
import torch

from reground_ppl.cli import main
from reground_ppl.grounding.weights import DEFAULT_WEIGHTS, checksum_path, load_grounder

SHOWCASE = "examples/showcase.json"


def _json(capsys):
    out = capsys.readouterr().out
    return json.loads(out)


def test_ground_showcase(capsys):
    assert main(["ground", SHOWCASE, "pick up the ball in front of the can", "--json"]) == 0
    doc = _json(capsys)
    assert doc["instruction"] == "pick up the ball in front of the can"
    assert doc["steps"] == [{"action": "pick", "target": "ball-1", "probability": doc["steps"][0]["probability"]}]
    assert doc["grounded"] is True
    assert main(["ground", SHOWCASE, "drop it in front of the mug", "--held", "ball-1"]) == 0
    text = capsys.readouterr().out
    assert "grounded: false" in text and "(no referent)" in text


def test_ground_from_stdin(monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO(open(SHOWCASE).read()))
    assert main(["ground", "-", "grab the yellow ball", "--json"]) == 0
    assert _json(capsys)["steps"][0]["target"] == "ball-2"


@pytest.mark.parametrize("argv, word", [
    (["ground", SHOWCASE, "pick up the spaceship"], "spaceship"),
    (["ground", "no-such-scene.json", "pick up the ball"], "no-such-scene.json"),
    (["ground", SHOWCASE, "   "], "instruction"),
    (["ground", SHOWCASE, "pick up the ball", "--held", "ghost-1"], "ghost-1"),
    (["eval", "--scenarios", "7"], "scenarios"),
    (["eval", "--samples", "0"], "samples"),
])
def test_bad_inputs_exit_2(argv, word, capsys):
    assert _code(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and word in err and err.count("\n") == 1


def _code(argv) -> int:
    """main()'s exit code, whether returned or raised (argparse usage errors exit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def test_bad_scene_attributes_exit_2(tmp_path, capsys):
    bad = tmp_path / "s.json"
    bad.write_text(json.dumps({"anchors": [{"id": "a", "position": [0.1, 0, 0.02], "labels": {"mug": 1.0},
                                            "color": "plaid"}]}))
    assert main(["ground", str(bad), "pick up the mug"]) == 2
    assert "plaid" in capsys.readouterr().err


def test_mismatched_weights_exit_2(tmp_path, capsys):
    path = tmp_path / "g.pt"
    shutil.copy(DEFAULT_WEIGHTS, path)
    checksum_path(path).write_text("0" * 64 + "  g.pt\n")
    assert main(["ground", SHOWCASE, "pick up the ball", "--weights", str(path)]) == 2
    assert "sha256" in capsys.readouterr().err
    assert main(["eval", "--samples", "5", "--weights", str(path)]) == 2


def test_eval_json(capsys):
    assert main(["eval", "--samples", "150", "--seed", "3", "--json"]) == 0
    doc = _json(capsys)
    assert doc["split"] == "unconstrained" and doc["seed"] == 3 and set(doc["scenarios"]) == set("123456")
    for r in doc["scenarios"].values():
        assert r["samples"] == 150 and r["accuracy"] >= 0.98
        assert r["parser_accuracy"] >= 0.98 and r["parse_exact"] == 1.0
    assert main(["eval", "--scenarios", "2", "--samples", "20", "--no-parser"]) == 0
    assert capsys.readouterr().out.startswith("scenario 2: accuracy")


@pytest.mark.slow
def test_eval_done_when(capsys):
    """The issue's bar: ≥ 99.5 % on every scenario over 2,000 fresh unconstrained worlds each."""
    assert main(["eval", "--json", "--samples", "2000"]) == 0
    for r in _json(capsys)["scenarios"].values():
        assert r["accuracy"] >= 0.995 and r["parser_accuracy"] >= 0.995


def test_train_smoke_and_bad_ranges(tmp_path, capsys):
    for bad in ("0-6", "1-7", "4-2", "a", "1,1"):
        with pytest.raises(SystemExit) as e:
            main(["train", "--scenarios", bad, "--out", str(tmp_path / "x.pt")])
        assert e.value.code == 2
    assert main(["train", "--out", str(tmp_path / "nodir" / "x.pt")]) == 2
    assert list(tmp_path.iterdir()) == []  # nothing written
    capsys.readouterr()
    out = tmp_path / "g.pt"
    assert main(["train", "--scenarios", "1-2", "--max-steps", "3", "--out", str(out), "--quiet"]) == 0
    g = load_grounder(out)
    assert g.meta["scenarios"] == [1, 2] and g.meta["steps"] == {"1": 3, "2": 3}
    assert (tmp_path / "g-learning-curve.png").stat().st_size > 1000
    assert json.loads((tmp_path / "g-record.json").read_text())["scenarios"]["1"]["steps"] == 3
    # same seed, same weights
    assert main(["train", "--scenarios", "1-2", "--max-steps", "3", "--out", str(tmp_path / "h.pt"), "--quiet"]) == 0
    h = load_grounder(tmp_path / "h.pt")
    for (k, a), (_, b) in zip(g.state_dict().items(), h.state_dict().items()):
        assert torch.equal(a, b), k
