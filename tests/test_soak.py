"""The soak benchmark (long sessions, anchors scored on truth): a four-instruction session in the
default suite, ten tables of a hundred instructions under ``-m slow``, and its command's bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reground_ppl.cli import main
from reground_ppl.loop.soak import SoakTally, soak_instruction, soak_table, summarise_soak
from reground_ppl.perception.sim import random_scene


def test_instructions_name_one_object_and_follow_the_hand():
    objs = random_scene(5, 8)
    rng = np.random.default_rng(0)
    for _ in range(50):
        pick = soak_instruction(rng, objs, holding=False)
        assert pick.startswith("pick up the ")
        put = soak_instruction(rng, objs, holding=True)
        assert put.split(" the ")[0] in {"put it left of", "put it right of", "put it behind", "put it in front of"}
    # two yellow lemons on table 5: neither can be named
    lemons = [o for o in objs if o.category == "lemon"]
    assert len(lemons) == 2
    named = {soak_instruction(np.random.default_rng(k), objs, False) for k in range(200)}
    assert "pick up the lemon" not in named
    assert soak_instruction(rng, lemons, holding=False) is None  # two yellow lemons: nothing nameable


@pytest.fixture(scope="module")
def session():
    return soak_table(4, 4)  # four instructions on table 4 (random_scene(4, 8), noise and robot seed 4)


def test_a_short_session_keeps_every_anchor(session):
    row = session
    assert row["instructions"] == 4 and row["object_steps"] >= 4 * 6
    assert row["anchored"] + row["far"] + row["wrong_label"] + row["no_anchor"] == row["object_steps"]
    assert row["lost_for_good"] == 0 and row["retired_present"] == 0
    assert row["anchored"] / row["object_steps"] >= 0.95, row["first_unanchored"]
    assert len(row["anchored_by_step"]) == 4
    s = summarise_soak([row])
    assert s["tables"] == 1 and s["anchored"] == pytest.approx(row["anchored"] / row["object_steps"])
    assert set(SoakTally.__dataclass_fields__) <= set(row)
    # every unanchored object-step is in one object's entry, with its first and last reason
    missed = row["object_steps"] - row["anchored"]
    assert sum(m[2] for m in row["unanchored_objects"]) == missed
    assert all(m[0] == 4 and m[3] <= m[5] and m[4] and m[6] for m in row["unanchored_objects"])
    assert sum(m[2] for m in s["unanchored_objects"]) == missed


@pytest.mark.slow
def test_soak_ten_tables_of_a_hundred_instructions():
    from reground_ppl.loop.soak import run_soak

    rows = run_soak(10, 100, seed=0, workers=1)  # one core: the machine is shared
    s = summarise_soak(rows)
    assert s["instructions"] >= 10 * 90  # a session ends early only when nothing can be named
    assert s["anchored"] >= 0.98, s["first_unanchored"]
    assert s["lost_for_good"] == 0
    assert s["rss_mb_growth_max"] < 200  # no leak over a hundred instructions


def _row(seed, steps, anchored, far, wrong, none):
    return {"table_seed": seed, "object_steps": steps, "anchored": anchored, "far": far, "wrong_label": wrong,
            "no_anchor": none, "never_seen": 0, "id_switches": 0, "duplicates": 0, "phantoms": 3,
            "retired_present": 0, "lost_for_good": 0, "knocked": 1, "instructions": 10, "executed": 7,
            "seconds": 20.0, "cpu_seconds": 10.0, "first_unanchored": [], "first_switches": [],
            "rss_mb_start": 700.0, "rss_mb_after_first": 710.0, "rss_mb_end": 712.0}


def test_the_anchored_share_splits_into_within_the_radius_and_the_label():
    rows = [_row(0, 100, 90, 6, 2, 2), _row(1, 50, 50, 0, 0, 0)]
    s = summarise_soak(rows)
    assert s["anchored"] == pytest.approx(140 / 150)
    assert s["within_radius"] == pytest.approx(142 / 150)  # far and no anchor are outside
    assert s["label_top2_within"] == pytest.approx(140 / 142)  # a wrong label only counts within
    t0, t1 = s["per_table"]
    assert (t0["within_radius"], t0["label_top2_within"]) == (pytest.approx(0.92), pytest.approx(90 / 92))
    assert (t1["within_radius"], t1["label_top2_within"]) == (1.0, 1.0)
    assert (t0["knocked"], t0["phantoms"], t0["executed"]) == (1, 3, 7)
    # the objects ever unanchored, most steps first, across tables (rows written before: none)
    rows[0]["unanchored_objects"] = [[0, "cup", 2, 3, "cup-1 3.4 cm away", 4, "no anchor"],
                                     [0, "lemon", 8, 1, "lemon-1 5.0 cm away", 9, "lemon-1 5.0 cm away"]]
    rows[1]["unanchored_objects"] = [[1, "mug", 5, 2, "mug-1 labelled cup/can", 6, "no anchor"]]
    assert [(m[0], m[2]) for m in summarise_soak(rows)["unanchored_objects"]] == [(0, 8), (1, 5), (0, 2)]


@pytest.mark.parametrize("argv", [
    ["--tables", "0"], ["--tables", "5000"], ["--instructions", "0"], ["--objects", "1"],
    ["--objects", "11"], ["--workers", "0"], ["--tables", "two"], ["--first", "-1"],
    ["--tables", "2", "--first", "999"], ["--merge", "nowhere"],
])
def test_bench_soak_bad_inputs_exit_2(argv, capsys):
    try:
        rc = main(["bench", "soak", *argv, "--json"])
    except SystemExit as exc:  # argparse's own refusals
        rc = exc.code
    assert rc == 2
    cap = capsys.readouterr()
    assert cap.err.startswith("error:") and len(cap.err.strip().splitlines()) == 1
    assert cap.out == ""


def test_bench_soak_out_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    assert main(["bench", "soak", "--tables", "1", "--instructions", "1", "--out", str(f)]) == 2
    assert capsys.readouterr().err.startswith("error:")
    assert f.read_text() == "keep"


def test_bench_soak_json(tmp_path, capsys):
    out = tmp_path / "soak"
    assert main(["bench", "soak", "--tables", "1", "--instructions", "2", "--seed", "3", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("anchored", "lost_for_good", "id_switches", "retired_present", "duplicates", "rss_mb_max",
                "object_steps", "seconds_per_instruction", "cpu_seconds_per_instruction"):
        assert key in doc
    assert doc["tables"] == 1 and doc["instructions"] == 2
    assert json.loads((out / "summary.json").read_text())["object_steps"] == doc["object_steps"]
    assert len(json.loads((out / "rows.json").read_text())) == 1


@pytest.fixture(scope="module")
def chunks(tmp_path_factory):
    """Two chunks of one run (seed 3, one instruction a table): tables 3000 and 3001."""
    root = tmp_path_factory.mktemp("soak-chunks")
    for k in (0, 1):
        assert main(["bench", "soak", "--tables", "1", "--first", str(k), "--instructions", "1", "--seed", "3",
                     "--out", str(root / f"chunk-{k}")]) == 0
    return root


def test_bench_soak_chunks_merge(chunks, capsys):
    capsys.readouterr()
    parts = [json.loads((chunks / f"chunk-{k}" / "rows.json").read_text()) for k in (0, 1)]
    assert [p[0]["table_seed"] for p in parts] == [3000, 3001]
    assert main(["bench", "soak", "--merge", str(chunks / "chunk-1"), str(chunks / "chunk-0"),
                 "--out", str(chunks / "all"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tables"] == 2 and doc["object_steps"] == sum(p[0]["object_steps"] for p in parts)
    assert [t["table_seed"] for t in doc["per_table"]] == [3000, 3001]
    assert doc["per_table"][0]["object_steps"] == parts[0][0]["object_steps"]
    assert len(doc["chunks"]) == 2 and doc["instructions_per_table"] == 1
    assert json.loads((chunks / "all" / "rows.json").read_text()) == parts[0] + parts[1]


def test_bench_soak_merge_refuses_overlaps_and_other_runs(chunks, tmp_path, capsys):
    c0 = str(chunks / "chunk-0")
    assert main(["bench", "soak", "--merge", c0, c0, "--out", str(tmp_path / "a")]) == 2
    assert "table 3000 is in two chunks" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "rows.json").write_text((chunks / "chunk-1" / "rows.json").read_text())
    info = json.loads((chunks / "chunk-1" / "summary.json").read_text())
    (other / "summary.json").write_text(json.dumps(dict(info, instructions_per_table=100)))
    assert main(["bench", "soak", "--merge", c0, str(other), "--out", str(tmp_path / "b")]) == 2
    assert "differ in instructions_per_table" in capsys.readouterr().err
    assert main(["bench", "soak", "--merge", c0]) == 2  # no --out
    assert capsys.readouterr().err.startswith("error:")
