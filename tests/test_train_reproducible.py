"""``reground train`` writes the same bytes for the same command wherever ``--out`` points (issue 12):
the weights hold no path and no wall time; those go to the training record."""

from __future__ import annotations

import json
import subprocess
import sys

import torch


def _train(tmp, name, cwd):
    out = tmp / name
    out.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "train", "--seed", "3", "--scenarios", "1",
                           "--max-steps", "2", "--out", str(out), "--quiet"], cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out


def test_same_command_same_bytes_and_timings_in_the_record(tmp_path):
    a = _train(tmp_path, "a/grounder.pt", tmp_path)
    b = _train(tmp_path, "b/deeper/other.pt", tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    meta = json.loads(torch.load(a, weights_only=True)["meta"])
    assert meta["command"] == "reground train --seed 3 --scenarios 1 --max-steps 2"
    assert "train_seconds" not in meta and str(tmp_path) not in json.dumps(meta)
    record = json.loads((a.parent / "grounder-record.json").read_text())
    assert record["train_seconds"] > 0 and "--out" in record["invocation"]
