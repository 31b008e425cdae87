"""Output a person reads (issue 12): progress on stderr only, parseable stdout, whole help texts,
figures not noise, what the robot would do, legible pictures, results never overwritten by default."""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from reground_ppl import resources

ROOT = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


# --- progress --------------------------------------------------------------------------------------


def test_eval_shows_progress_on_a_terminal_and_not_in_a_pipe(monkeypatch, capsys):
    from reground_ppl.cli import eval as cli_eval

    args = argparse.Namespace(scenarios=(1, 2), samples=8, seed=7, weights=None, no_parser=True,
                              calibration=False, json=True, forms=False, only_forms=False)
    term = _Terminal()
    monkeypatch.setattr("sys.stderr", term)
    assert cli_eval.run(args) == 0
    doc = json.loads(capsys.readouterr().out)  # stdout: the JSON document alone
    assert set(doc["scenarios"]) == {"1", "2"}
    bar = term.getvalue()
    assert "2/2" in bar and "scenario" in bar and "8 worlds each" in bar
    pipe = io.StringIO()
    monkeypatch.setattr("sys.stderr", pipe)
    assert cli_eval.run(args) == 0
    assert json.loads(capsys.readouterr().out) == doc  # same seed, same figures
    assert pipe.getvalue() == ""


def test_train_bar_counts_the_steps_actually_run(capsys):
    """Early stopping: the bar's total shrinks to the steps run (not the caps' sum), so its ETA holds."""
    from reground_ppl.grounding.train import TrainConfig, train

    config = TrainConfig(scenarios=(1, 2), batch=4, eval_every=5, eval_samples=8, window=2, threshold=1.0,
                         min_steps={1: 0, 2: 0}, max_steps={1: 400, 2: 400}, calibration_samples=16)
    _, record = train(config, progress=True)
    steps = sum(v["steps"] for v in record["scenarios"].values())
    assert steps == 20  # each scenario stops at its second evaluation, far below the 800 capped steps
    frames = capsys.readouterr().err.replace("\r", "\n").splitlines()
    last = [f for f in frames if "step" in f][-1]
    assert f"{steps}/{steps}" in last and "/800" not in last


def test_anchoring_bench_progress_goes_to_stderr(capsys):
    import inspect

    from reground_ppl.anchoring import bench

    assert inspect.signature(bench.run_benchmark).parameters["log"].default is bench._to_stderr
    bench._to_stderr("  10/50 sequences")
    out, err = capsys.readouterr()
    assert out == "" and err == "  10/50 sequences\n"


@pytest.mark.slow  # renders and perceives a sequence: ~20 s on a free machine, minutes on a loaded one
def test_anchoring_bench_stdout_is_one_json_document(tmp_path, capsys):
    from reground_ppl.anchoring import bench

    assert bench.main(["--sequences", "1", "--frames", "8", "--out", str(tmp_path / "b")]) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert summary["sequences"] == 1 and "wrote" in err
    assert json.loads((tmp_path / "b" / "summary.json").read_text()) == summary
    floats = []

    def walk(v):
        if isinstance(v, float):
            floats.append(v)
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(summary)
    assert floats and all(len(repr(abs(f)).replace(".", "").lstrip("0")) <= 8 for f in floats if f)


@pytest.mark.parametrize("argv,needle", [(["--frames", "3"], "frames: 3"), (["--sequences", "0"], "sequences: 0")])
def test_anchoring_bench_bad_sizes_are_one_error_line(argv, needle, tmp_path, capsys):
    """(--frames 3 used to loop forever: every seed's sequence was refused and skipped.)"""
    from reground_ppl.anchoring import bench

    assert bench.main([*argv, "--out", str(tmp_path / "b")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error:") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "b").exists()


def test_anchoring_bench_default_is_a_fresh_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "anchoring-bench-1").mkdir()
    assert resources.fresh_dir("anchoring-bench") == Path("anchoring-bench-2")


# --- help texts ------------------------------------------------------------------------------------


def _script(name):
    spec = importlib.util.spec_from_file_location(f"inference_help_{name}", ROOT / "inference" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["exact_scaling", "importance_study", "relabel_benchmark"])
def test_inference_help_is_whole_sentences(name, capsys, tmp_path, monkeypatch):
    mod = _script(name)
    with pytest.raises(SystemExit) as exc:
        mod.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    head = mod.__doc__.strip().split("\n\n")[0]
    assert head in text  # the docstring's whole first paragraph, not its first line
    assert head.rstrip().endswith(".")
    flat = " ".join(text.split())
    assert "a fresh folder" in flat and "examples:" in flat
    # the default --out is a fresh folder in the working directory, never inference/results
    monkeypatch.chdir(tmp_path)
    from _common import parser  # noqa: PLC0415 - put on sys.path by the script

    args = parser(mod.__doc__, mod.__file__).parse_args([])
    assert args.out == f"{name}-1" and not (tmp_path / args.out).exists()


def test_importance_figure_redraws_from_the_recorded_csv(tmp_path):
    mod = _script("importance_study")
    rows = mod.main(["--plot-csv", str(ROOT / "inference" / "results" / "importance_study.csv"),
                     "--out", str(tmp_path)])
    assert rows and isinstance(rows[0]["samples"], int) and isinstance(rows[0]["max_abs_error"], float)
    assert (tmp_path / "importance_study.png").stat().st_size > 10_000


def test_importance_target_line_is_labelled(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mod = _script("importance_study")
    rows = mod.read_csv(str(ROOT / "inference" / "results" / "importance_study.csv"))
    seen = []
    real = plt.Figure.savefig

    def keep(fig, *a, **k):
        seen.extend(t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts())
        return real(fig, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", keep)
    mod.plot(rows, str(tmp_path / "x.png"))
    assert f"target {mod.TARGET_ERROR}" in seen


def test_train_default_out_is_a_fresh_folder_not_models(tmp_path, monkeypatch):
    from reground_ppl.cli import train as cli_train

    monkeypatch.chdir(tmp_path)
    for model, name in cli_train.MODELS.items():
        assert "/" not in name  # a file name, placed into train-<model>-N/
    (tmp_path / "train-grounder-1").mkdir()
    assert resources.fresh_dir("train-grounder") / cli_train.MODELS["grounder"] == Path("train-grounder-2/grounder.pt")


# --- text a person reads ------------------------------------------------------------------------------


def _relabel(capsys, *argv):
    from reground_ppl.cli import main

    code = main(["relabel", str(ROOT / "examples" / "showcase.json"), *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_relabel_text_says_what_the_robot_would_do(capsys):
    out = _relabel(capsys, "drop it in front of the mug", "--held", "ball-1")
    assert "the robot would place ball-1 in front of pot-1 at (" in out
    out = _relabel(capsys, "pick up the ball in front of the can")
    assert "the robot would pick up ball-1" in out
    out = _relabel(capsys, "pick up the spoon")
    assert "the robot would do nothing: no referent for the object to pick" in out
    assert "answer: no object fits 'the spoon' under any labelling" in out


def test_relabel_text_says_nothing_is_held(capsys):
    out = _relabel(capsys, "drop it on the plate")
    assert "answer: nothing is held" in out


def test_counts_are_singular_or_plural(capsys):
    from reground_ppl.cli.relabel import _count

    assert _count(1, "configuration") == "1 configuration"
    assert _count(1024, "configuration") == "1,024 configurations"
    assert _count(0, "sample") == "0 samples"


def test_robot_would_names_what_is_missing():
    from reground_ppl.cli.ground import robot_would

    g = {"grounded": False, "steps": [{"action": "place", "object": None, "reference": "pot-1",
                                       "relation": "on", "position": None, "probability": 0.0}]}
    assert "nothing is held" in robot_would(g)
    assert robot_would(g, "Do you mean …?") == "the robot would ask first and move nothing"


def test_saved_scene_holds_figures_not_float_noise(tmp_path):
    from reground_ppl.anchoring.scene import load_scene, parse_scene, save_scene

    doc = {"anchors": [{"id": "can-1", "position": [0.7999999999999999, -0.15000000000000002, 0.06],
                        "labels": {"can": 0.8100000094759902, "cup": 0.13999999052400963},
                        "color": {"red": 0.6000000000000001}}]}
    out = tmp_path / "s.json"
    save_scene(parse_scene(doc), str(out))
    text = out.read_text()
    assert "0.7999999999999999" not in text and "0.8100000094759902" not in text
    a = json.loads(text)["anchors"][0]
    assert a["position"] == [0.8, -0.15, 0.06] and a["labels"] == {"can": 0.81, "cup": 0.14}
    assert a["color"] == {"red": 0.6}
    assert load_scene(str(out)).anchors[0].position == (0.8, -0.15, 0.06)


@given(st.lists(st.floats(0, 1, allow_nan=False), min_size=1, max_size=120))
def test_rounding_never_pushes_a_distribution_past_one(values):
    from reground_ppl.anchoring.scene import _rounded_distribution

    total = sum(values)
    if total > 1:
        values = [v / total for v in values]
        if sum(values) > 1:
            return
    dist = {f"c{k}": v for k, v in enumerate(values)}
    r = _rounded_distribution(dist)
    assert sum(r.values()) <= max(1.0, sum(dist.values())) + 1e-12
    assert all(abs(r[k] - dist[k]) <= 1e-6 + 1e-12 for k in dist)


# --- pictures ---------------------------------------------------------------------------------------------


def _wood_scene():
    """A wood-coloured image with two objects: a dark one and a light one near the top edge."""
    rgb = np.zeros((120, 200, 3), dtype=np.uint8)
    rgb[:] = (196, 160, 120)
    a = np.zeros((120, 200), dtype=bool)
    a[50:90, 30:70] = True
    b = np.zeros((120, 200), dtype=bool)
    b[2:30, 120:170] = True
    rgb[a] = (30, 30, 30)
    rgb[b] = (230, 80, 60)
    return rgb, [a, b], ["pot-1\npot 0.62 mug 0.38", "can-1\ncan 0.81"]


def test_overlay_keeps_the_objects_colours():
    from reground_ppl.perception.draw import _label_boxes, overlay

    rgb, masks, captions = _wood_scene()
    img = overlay(rgb, masks, captions)
    boxes = [p[0] for p in _label_boxes(masks, captions, rgb.shape[:2])]
    covered = np.zeros(rgb.shape[:2], dtype=bool)
    for x0, y0, x1, y1 in boxes:
        covered[y0:y1, x0:x1] = True
    for m in masks:
        inner = m & ~covered
        # erode by the 2-pixel outline: the inside is the object's own colour, untouched
        ys, xs = np.nonzero(inner)
        core = inner.copy()
        core[[ys.min(), ys.min() + 1, ys.max(), ys.max() - 1], :] = False
        core[:, [xs.min(), xs.min() + 1, xs.max(), xs.max() - 1]] = False
        assert core.any() and (img[core] == rgb[core]).all()


def _luma(px):
    px = np.asarray(px, dtype=float)
    return 0.299 * px[..., 0] + 0.587 * px[..., 1] + 0.114 * px[..., 2]


def test_labels_are_dark_text_on_a_light_box_inside_the_image():
    from reground_ppl.perception.draw import _label_boxes, overlay

    rgb, masks, captions = _wood_scene()
    img = overlay(rgb, masks, captions)
    placed = _label_boxes(masks, captions, rgb.shape[:2])
    H, W = rgb.shape[:2]
    for k, (box, line_h, lines) in enumerate(placed):
        x0, y0, x1, y1 = box
        assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H
        patch = _luma(img[y0 + 1:y1 - 1, x0 + 1:x1 - 1])
        background = np.median(patch)
        assert background > 230  # the light box
        dark = patch < 90
        assert dark.sum() > 20 * len(lines)  # the text, dark on it
        # contrast of text against box: WCAG-style ratio of relative luminance ≥ 7
        lo = float(np.percentile(patch[dark], 10))
        ratio = (background / 255 + 0.05) / (lo / 255 + 0.05)
        assert ratio >= 7, ratio
    # the two boxes do not overlap, and the label of the object at the top edge went below it
    (a, _, _), (b, _, _) = placed
    assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
    assert b[1] >= 30


@pytest.mark.parametrize("n", [1, 5, 12])
def test_many_labels_never_overlap(n):
    from reground_ppl.perception.draw import _label_boxes

    rng = np.random.default_rng(n)
    masks, captions = [], []
    for k in range(n):
        m = np.zeros((480, 640), dtype=bool)
        y, x = rng.integers(40, 440), rng.integers(0, 600)
        m[y:y + 20, x:x + 30] = True
        masks.append(m)
        captions.append(f"obj-{k}\nmug 0.{k:02d}")
    boxes = [p[0] for p in _label_boxes(masks, captions, (480, 640))]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)


def test_grounding_bench_text_is_figures_not_raw_dicts():
    from reground_ppl.grounding.bench import _figure, _text

    doc = json.loads((ROOT / "results" / "grounder" / "bench.json").read_text())
    lines = list(_text(doc))
    assert not any("{" in line or '"' in line for line in lines)
    assert "  shape: 16 × 16 × 4" in lines and "    configurations: 1,048,576" in lines
    assert _figure(4.291534423828125e-06) == "4.292e-06" and _figure(0.92) == "0.92"
    assert _figure(1139154.0) == "1,139,154" and _figure(True) == "true"


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_figures_are_short(v):
    from reground_ppl.grounding.bench import _figure

    text = _figure(v)
    digits = sum(c.isdigit() for c in text.split("e")[0])
    assert digits <= 4 or abs(v) >= 1e4  # large magnitudes are whole numbers with separators
