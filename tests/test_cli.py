"""The command line as a whole: the registry offers CONTRACT.md's commands, usage faults are one
``error:`` line with exit 2, and the demo runs the showcase end to end."""

import json
import subprocess
import sys

import pytest

from reground_ppl.cli import build_parser, main

CONTRACT_COMMANDS = ["parse", "ground", "relabel", "train", "eval", "perceive", "demo"]


def test_every_contract_command_is_offered():
    text = build_parser().format_help()
    for name in CONTRACT_COMMANDS:
        assert name in text


@pytest.mark.parametrize("argv,needle", [
    ([], "COMMAND"),
    (["nope"], "invalid choice"),
    (["train", "--model", "nope"], "--model"),
    (["train", "--model", "classifier", "--out", "/nonexistent-dir/c.safetensors"], "does not exist"),
    (["relabel", "examples/showcase.json", "drop it in front of the mug", "--method", "magic"], "magic"),
    (["demo", "--out", "/etc/hostname/x"], "hostname"),
])
def test_usage_faults_are_one_error_line(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("error:") and needle in err and err.count("\n") == 1


def test_perceived_scene_with_truth_loads(tmp_path):
    from reground_ppl.anchoring.scene import parse_scene

    doc = {"anchors": [{"id": "mug-1", "position": [0.4, 0.0, 0.05], "labels": {"mug": 0.9}}],
           "truth": [{"id": "obj-0", "category": "mug", "anchor": "mug-1"}]}
    assert parse_scene(doc).ids == ("mug-1",)


def test_demo_runs_the_showcase(tmp_path):
    """`reground demo` (what `make demo` runs): the showcase in simulation, checked by physics."""
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "demo", "--json", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["check"]["passed"] and doc["check"]["relabel"]["p_mug"] >= 0.9
    pick, place = doc["steps"]
    assert "Detect[ball]" in pick["program"] and "Detect[can]" in pick["program"]
    assert "Position[in front of](it, Locate(Detect[mug]))" == place["program"]
    assert pick["actions"][0]["executed"] and place["actions"][-1]["executed"]
    mug = doc["check"]["relabel"]["anchor"]
    assert place["revised"][mug]["before"] == "pot" and place["revised"][mug]["after"] == "mug"
    for name in ("demo.json", "before.png", "after-pick.png", "after-place.png", "motion.gif"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "demo.json").read_text())["check"]["passed"]


def test_demo_default_out_is_the_next_fresh_folder(tmp_path, monkeypatch):
    """Without --out the demo names a fresh reground-demo-N/ (the same rule as train and the
    benches); checked before any work, so nothing is simulated here."""
    import argparse

    from reground_ppl import files
    from reground_ppl.cli import demo

    class Stop(Exception):
        pass

    seen = []

    def check(path, kind="file", option="--out"):
        seen.append((str(path), kind))
        raise Stop

    monkeypatch.chdir(tmp_path)
    (tmp_path / "reground-demo-1").mkdir()
    monkeypatch.setattr(files, "check_writable", check)
    with pytest.raises(Stop):
        demo.run(argparse.Namespace(out=None, json=False))
    assert seen == [("reground-demo-2", "dir")]
