"""The anchoring benchmark's quick variant: rendered sequences, CLEAR-MOT-style figures, files."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from reground_ppl.anchoring.bench import run_benchmark
from reground_ppl.perception.sim import random_sequence


def test_sequences_are_seeded_and_carry_and_occlude():
    a, b = random_sequence(5, 6, 16), random_sequence(5, 6, 16)
    assert a.events == b.events and a.frames == b.frames
    ev = a.events
    c0, c1 = ev["carry_frames"]
    start, end = a.frames[c0 - 1].poses[ev["carried"]], a.frames[c1].poses[ev["carried"]]
    assert abs(start[0] - end[0]) + abs(start[1] - end[1]) > 0.2  # carried across the table
    o0, o1 = ev["occlusion_frames"]
    assert o1 - o0 >= 4 and all(a.frames[k].hand is not None for k in range(o0, o1))
    assert a.frames[o0 - 1].hand is None


@pytest.mark.parametrize("seed", [0, 17, 52, 63])
def test_sequences_never_put_two_objects_in_one_place(seed):
    from reground_ppl.errors import SimulationError

    try:
        seq = random_sequence(seed, 8, 24)
    except SimulationError:  # nowhere to carry an object cleanly: refused, not faked
        return
    radius = {o.id: o.radius for o in seq.objects}
    for frame in seq.frames:
        poses = list(frame.poses.items())
        for i, (a, pa) in enumerate(poses):
            for b, pb in poses[i + 1:]:
                assert np.hypot(pa[0] - pb[0], pa[1] - pb[1]) >= radius[a] + radius[b] + 0.02, (frame.t, a, b)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return run_benchmark(2, 12, seed_base=0, out_dir=out, log=None), out


def test_quick_benchmark_reports_every_figure(quick):
    summary, out = quick
    assert summary["frames"] == 24
    for key in ("detection", "classifier_per_percept", "systems", "fps_perception_plus_anchoring"):
        assert key in summary
    a = summary["systems"]["anchoring"]
    for key in ("id_switches", "false_acquisitions", "mota", "occlusion_id_kept", "carry_id_kept"):
        assert key in a
    assert summary["detection"]["recall"] > 0.9 and summary["detection"]["precision"] > 0.9
    assert a["gt"] > 100 and a["id_switch_rate"] <= 0.05
    assert summary["systems"]["nearest"]["gt"] == a["gt"]  # both ran on the same observations
    rows = list(csv.DictReader(open(out / "anchoring.csv")))
    assert len(rows) == 4
    assert json.loads((out / "summary.json").read_text())["frames"] == 24
    assert (out / "anchoring.png").stat().st_size > 1000
