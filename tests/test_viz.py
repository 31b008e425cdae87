"""The notebooks' plot helpers and queries (reground_ppl.viz): pictures carry titles, labelled axes
and legends; Locate maps agree with the grounder; queries agree with exact enumeration."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from reground_ppl import viz  # noqa: E402
from reground_ppl.anchoring import load_scene, parse_scene  # noqa: E402
from reground_ppl.errors import InferenceError, PlotError, RegroundError  # noqa: E402
from reground_ppl.grounding.ground import ground  # noqa: E402
from reground_ppl.grounding.weights import load_grounder  # noqa: E402
from reground_ppl.language import parse_instruction  # noqa: E402
from reground_ppl.reasoning.bench import random_scene, relabel_benchmark  # noqa: E402
from reground_ppl.reasoning.exact import exact_posterior  # noqa: E402
from reground_ppl.reasoning.factors import TableLikelihood  # noqa: E402
from reground_ppl.reasoning.model import Candidates  # noqa: E402
from reground_ppl.reasoning.relabel import relabel  # noqa: E402
from reground_ppl.resources import showcase_example  # noqa: E402
from reground_ppl.viz.notebook import keys  # noqa: E402

TWO = {"anchors": [
    {"id": "pot-1", "position": [0.55, 0.10, 0.05], "labels": {"pot": 0.62, "mug": 0.38}, "color": "black"},
    {"id": "cup-1", "position": [0.30, -0.22, 0.04], "labels": {"cup": 0.60, "mug": 0.40}, "color": "white"},
    {"id": "plate-1", "position": [0.55, -0.06, 0.01], "labels": {"plate": 0.88, "bowl": 0.12}, "color": "blue"},
]}


@pytest.fixture(scope="module")
def grounder():
    return load_grounder()


@pytest.fixture(scope="module")
def showcase():
    return load_scene(str(showcase_example()))


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def check_figure(fig) -> None:
    """Every axes that shows data has a title (or the figure a suptitle), both axis labels, and a
    legend when it draws more than one labelled series."""
    suptitle = fig._suptitle.get_text() if fig._suptitle is not None else ""
    drawn = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert drawn
    for ax in drawn:
        assert ax.get_title() or suptitle, "a panel without a title"
        assert ax.get_xlabel() and ax.get_ylabel(), f"unlabelled axes in {ax.get_title()!r}"
        handles, labels = ax.get_legend_handles_labels()
        if len([lb for lb in labels if not lb.startswith("_")]) > 1:
            assert ax.get_legend() is not None, f"several series and no legend in {ax.get_title()!r}"


def texts(fig) -> str:
    return "\n".join(t.get_text() for ax in fig.axes for t in ax.texts)


# --- the table and Locate ----------------------------------------------------------------------


def test_draw_scene_names_every_anchor(showcase):
    fig = viz.draw_scene(showcase, roles={"ball-1": "held", "pot-1": "target"})
    check_figure(fig)
    for a in showcase.anchors:
        assert a.id in texts(fig)
        assert f"{a.top_label} {a.labels[a.top_label]:.2f}" in texts(fig)
    ax = fig.axes[0]
    assert ax.get_xlim()[0] > ax.get_xlim()[1], "+y (the person's left) is drawn on the left"
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"held", "target"}


def test_draw_scene_shows_given_labels(showcase):
    fig = viz.draw_scene(showcase, labels={"pot-1": "mug"}, probs={"pot-1": {"pot": 0.1, "mug": 0.9}})
    assert "pot-1\nmug 0.90" in texts(fig)


def test_draw_scene_bad_role_and_anchor(showcase):
    with pytest.raises(PlotError):
        viz.draw_scene(showcase, roles={"ball-1": "thrown"})
    with pytest.raises(RegroundError):
        viz.draw_scene(showcase, roles={"nobody": "held"})


def test_locate_maps_are_distributions_and_agree_with_ground(grounder, showcase):
    program = parse_instruction("pick up the ball in front of the can")
    maps = viz.locate_maps(grounder, showcase, program)
    assert [m.expression for m in maps] == ["the ball in front of the can", "the can"]
    for m in maps:
        assert m.cells.shape == (16, 16, 4) and m.table.shape == (16, 16)
        assert m.cells.sum() + m.null == pytest.approx(1.0, abs=1e-9)
        assert (m.cells >= 0).all()
    g = ground(grounder, showcase, program)
    assert maps[0].anchor == g["steps"][0]["target"] == "ball-1"
    assert maps[1].anchor == "can-1"
    # ground()'s step probability is the product over the expression tree of the best cell's probability
    assert math.prod(m.best for m in maps) == pytest.approx(g["steps"][0]["probability"], abs=2e-6)


def test_locate_maps_under_prior_and_posterior(grounder, showcase):
    scene = showcase.with_held("ball-1")
    program = parse_instruction("drop it in front of the mug")
    prior = viz.locate_maps(grounder, scene, program)
    post = viz.locate_maps(grounder, scene, program, {"pot-1": "mug"})
    assert prior[0].anchor is None and prior[0].null > 0.5  # no mug under the top labels
    assert post[0].anchor == "pot-1" and post[0].null < 0.01
    assert post[0].role == "step 1 reference"
    fig = viz.draw_locate(scene, post[0])
    check_figure(fig)
    assert "p(cell)" in fig.axes[1].get_ylabel()
    assert all(a.id in texts(fig) for a in scene.anchors)


def test_locate_maps_bad_labels(grounder, showcase):
    program = parse_instruction("pick up the ball")
    with pytest.raises(PlotError, match="names no anchor"):
        viz.locate_maps(grounder, showcase, program, {"nobody": "mug"})
    with pytest.raises(PlotError, match="one per anchor"):
        viz.locate_maps(grounder, showcase, program, ["mug"])
    m = viz.locate_maps(grounder, showcase, program)[0]
    bad = viz.LocateMap(m.expression, m.role, m.cells[:8], m.null, m.anchor, m.labels)
    with pytest.raises(PlotError):
        viz.draw_locate(showcase, bad)


# --- queries ---------------------------------------------------------------------------------------


@settings(max_examples=25)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 5), pick=st.integers(0, 4), which=st.integers(0, 1))
def test_what_if_equals_exact_enumeration_of_the_agreeing_configurations(seed, n, pick, which):
    scene = random_scene(n, 2, seed=seed)
    lik = TableLikelihood(n, seed=seed)
    cands = Candidates.from_scene(scene, 2)
    j = pick % n
    label = cands.labels[j][which]
    got = viz.what_if(scene, parse_instruction("pick up the ball"), {scene.anchors[j].id: label},
                      likelihood=lik.log_prob)
    # the same query by enumeration: anchor j's only candidate is the conditioned label
    labels = [row if i != j else (label,) for i, row in enumerate(cands.labels)]
    priors = [cands.prior[i, : len(row)].tolist() if i != j else [1.0] for i, row in enumerate(labels)]
    want = exact_posterior(Candidates.build(cands.ids, labels, priors), lik.log_prob)
    for i, a in enumerate(scene.anchors):
        for k, name in enumerate(labels[i]):
            assert got[a.id][name] == pytest.approx(float(want.marginals[i, k]), abs=1e-9)


def test_what_if_refuses_a_label_outside_the_candidates(showcase):
    with pytest.raises(InferenceError, match="top-2"):
        viz.what_if(showcase, parse_instruction("pick up the ball"), {"pot-1": "bowl"},
                    likelihood=TableLikelihood(len(showcase)).log_prob)


@given(p=st.floats(0.0, 1.0), second=st.floats(0.01, 0.5))
def test_with_prior_sets_one_label_and_keeps_the_ratios(p, second):
    scene = parse_scene({"anchors": [{"id": "a", "position": [0.4, 0.0, 0.02],
                                      "labels": {"pot": 1.0 - second - 0.05, "mug": second, "cup": 0.05}}]})
    labels = viz.with_prior(scene, "a", "mug", p).anchor("a").labels
    assert labels["mug"] == pytest.approx(p)
    assert labels["pot"] + labels["cup"] == pytest.approx(1.0 - p)
    if p < 1.0:
        assert labels["pot"] / labels["cup"] == pytest.approx((1.0 - second - 0.05) / 0.05)


def test_with_prior_bad_input():
    scene = parse_scene(TWO)
    for p in (-0.1, 1.5, float("nan")):
        with pytest.raises(InferenceError):
            viz.with_prior(scene, "pot-1", "mug", p)
    with pytest.raises(InferenceError):
        viz.with_prior(scene, "pot-1", "bowl", 0.5)


def test_prior_sweep_is_monotone_and_matches_relabel(grounder):
    scene = parse_scene(TWO)
    program = parse_instruction("pick up the mug")
    rows = viz.prior_sweep(scene, program, "pot-1", "mug", [0.1, 0.38, 0.6, 0.9], grounder=grounder)
    post = [r["posterior"] for r in rows]
    assert post == sorted(post) and post[0] < 0.5 < post[-1]
    direct = relabel(scene, program, grounder=grounder, method="exact").posterior.label_probability(0, "mug")
    assert rows[1]["posterior"] == pytest.approx(direct, abs=1e-9)


def test_error_sweep_errors_shrink_with_samples(grounder, showcase):
    scene = showcase.with_held("ball-1")
    rows = viz.error_sweep(scene, parse_instruction("drop it in front of the mug"), [50, 20_000], grounder=grounder,
                           proposals=("prior",), seeds=(0, 1))
    assert len(rows) == 4 and all(0.0 <= r["max_abs_error"] <= 1.0 for r in rows)
    small = np.mean([r["max_abs_error"] for r in rows if r["samples"] == 50])
    big = np.mean([r["max_abs_error"] for r in rows if r["samples"] == 20_000])
    assert big < small and big < 0.02
    fig = viz.plot_error_vs_samples(rows)
    check_figure(fig)
    assert fig.axes[0].get_xscale() == "log" and fig.axes[0].get_yscale() == "log"
    assert "reference c/√S" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    check_figure(viz.plot_diagnostics(rows))


@given(c=st.floats(1e-3, 10.0), s=st.lists(st.integers(1, 10**6), min_size=1, max_size=6))
def test_reference_rate_recovers_c(c, s):
    assert viz.reference_rate(s, [c / math.sqrt(x) for x in s]) == pytest.approx(c, rel=1e-9)


def test_reference_rate_and_plots_refuse_no_data():
    with pytest.raises(PlotError):
        viz.reference_rate([10], [0.0])
    with pytest.raises(PlotError, match="no rows"):
        viz.plot_error_vs_samples([])
    with pytest.raises(PlotError, match="column 'seconds'"):
        viz.plot_time_vs_anchors([{"n": 3, "method": "exact"}])


def test_posterior_plots(grounder, showcase):
    scene = showcase.with_held("ball-1")
    r = relabel(scene, parse_instruction("drop it in front of the mug"), grounder=grounder, method="exact")
    fig = viz.plot_prior_posterior(r)
    check_figure(fig)
    assert "pot-1*\nmug" in [t.get_text() for t in fig.axes[0].get_xticklabels()]
    with pytest.raises(PlotError):
        viz.plot_prior_posterior(r, anchors=["nobody"])
    check_figure(viz.plot_methods({"exact": {"pot": 0.1, "mug": 0.9}, "paper": {"pot": 0.2, "mug": 0.8}}))
    check_figure(viz.plot_prior_sweep({"x": [{"prior": 0.1, "posterior": 0.2}, {"prior": 0.9, "posterior": 0.95}]}))
    check_figure(viz.plot_what_if({"a": {"pot": 0.5, "mug": 0.5}}, {"a": {"pot": 0.0, "mug": 1.0}}, condition="b = cup"))
    with pytest.raises(PlotError):
        viz.plot_what_if({"a": {"pot": 1.0}}, {"b": {"pot": 1.0}})


def test_time_plot():
    rows = [{"method": m, "n": n, "seconds": 1e-3 * (2 ** n if m == "exact" else 10)} for m in ("exact", "is")
            for n in (2, 4, 6)]
    fig = viz.plot_time_vs_anchors(rows)
    check_figure(fig)
    assert fig.axes[0].get_yscale() == "log"


# --- the benchmark -----------------------------------------------------------------------------------


def test_summarise_equals_the_benchmark_summary(grounder):
    per_case, summary = relabel_benchmark(grounder, n_scenes=4, seed=3, samples=200, progress=False)
    mine = {(r["set"], r["method"]): r for r in viz.summarise(per_case)}
    assert len(mine) == len(summary)
    for r in summary:
        m = mine[(r["set"], r["method"])]
        assert m["scenes"] == r["scenes"] and m["wrong_flips"] == r["wrong_flips"]
        assert m["correct_pct"] == pytest.approx(r["correct_pct"])
    check_figure(viz.plot_benchmark(summary))
    by_kind = viz.summarise(per_case, by=("kind", "method"))
    assert sum(r["scenes"] for r in by_kind) == len(per_case)
    check_figure(viz.plot_by_kind(by_kind))


def test_recorded_benchmark_plots():
    summary = viz.read_results("relabel_benchmark", ["set", "method", "correct_pct", "wrong_flips"])
    assert all(isinstance(r["correct_pct"], float | int) for r in summary)
    fig = viz.plot_benchmark(summary)
    check_figure(fig)
    assert any("wrong flips" in t for t in texts(fig).split("\n"))
    check_figure(viz.plot_by_kind(viz.read_results("relabel_benchmark_by_kind")))
    check_figure(viz.plot_by_distance(viz.read_results("relabel_benchmark_by_distance")))
    with pytest.raises(PlotError, match="no rows for method"):
        viz.plot_by_kind(viz.read_results("relabel_benchmark_by_kind"), methods=["nobody"])


def test_read_results_faults(tmp_path):
    with pytest.raises(PlotError, match="not found"):
        viz.read_results("no_such_study")
    with pytest.raises(PlotError, match="column 'nope'"):
        viz.read_results("exact_scaling", ["n", "nope"])
    for bad in ("", "/etc/passwd", "../x", "inference/../../x"):
        with pytest.raises(PlotError):
            viz.project_path(bad)


# --- frames -----------------------------------------------------------------------------------------


def test_frames():
    rgb = np.full((60, 80, 3), 200, np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[20:40, 30:50] = True
    img = viz.anchor_overlay(rgb, [mask], ["mug-1"], {"mug-1": {"pot": 0.3, "mug": 0.7}})
    assert img.shape == rgb.shape and (img[mask] != 200).any()
    check_figure(viz.show_image(img, title="overlay"))
    assert viz.segmentation((60, 80), [mask])[mask].any()
    from reground_ppl.viz.frames import captions_of

    assert captions_of(["mug-1"], {"mug-1": {"pot": 0.3, "mug": 0.7}}) == ["mug-1\nmug 0.70 pot 0.30"]
    with pytest.raises(PlotError):
        viz.anchor_overlay(rgb, [mask, mask], ["mug-1"], {})
    with pytest.raises(PlotError):
        viz.show_image(np.zeros((0,)), title="empty")


def test_label_distributions(showcase):
    fig = viz.plot_label_distributions(showcase)
    check_figure(fig)
    assert "pot 0.62" in texts(fig) and "mug 0.38" in texts(fig)
    with pytest.raises(PlotError):
        viz.plot_label_distributions(showcase, labels={})


# --- notebook support -------------------------------------------------------------------------------


def test_key_prints_and_reads_back(capsys):
    assert viz.key("p(pot-1 = mug | g, i)", 0.123456789) is None
    viz.key("relabelled", {"pot-1": ("pot", "mug")})
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "[key] p(pot-1 = mug | g, i) :: 0.1235"
    nb = {"cells": [{"cell_type": "code", "outputs": [{"output_type": "stream", "name": "stdout", "text": out}]}]}
    import nbformat

    got = keys(nbformat.from_dict(nb))
    assert got == {"p(pot-1 = mug | g, i)": "0.1235", "relabelled": "{'pot-1': ('pot', 'mug')}"}
    with pytest.raises(PlotError):
        keys(nbformat.from_dict({"cells": [{"cell_type": "code", "outputs": [
            {"output_type": "stream", "name": "stdout", "text": out + out}]}]}))
    for bad in ("", "a :: b", "two\nlines"):
        with pytest.raises(PlotError):
            viz.key(bad, 1)


def test_frame_strip():
    frames = [np.full((30, 40, 3), k, np.uint8) for k in range(10)]
    fig = viz.plot_frame_strip(frames, title="arm", n=4, seconds_per_frame=0.5)
    check_figure(fig)
    assert [ax.get_title() for ax in fig.axes] == ["frame 1/10, t = 0.0 s", "frame 4/10, t = 1.5 s",
                                                  "frame 7/10, t = 3.0 s", "frame 10/10, t = 4.5 s"]
    assert len(viz.plot_frame_strip(frames[:2], title="two", n=6).axes) == 2
    with pytest.raises(PlotError):
        viz.plot_frame_strip([], title="none")
    with pytest.raises(PlotError):
        viz.plot_frame_strip(frames, title="zero", n=0)


def test_prior_posterior_from_relabel_json(grounder, showcase):
    r = relabel(showcase.with_held("ball-1"), parse_instruction("drop it in front of the mug"), grounder=grounder,
                method="exact")
    a, b = viz.plot_prior_posterior(r), viz.plot_prior_posterior(r.to_json())
    heights = [[p.get_height() for p in f.axes[0].patches] for f in (a, b)]
    assert heights[0] == pytest.approx(heights[1], abs=1e-6)


def test_label_distribution_legend_names_every_rank(showcase):
    fig = viz.plot_label_distributions(showcase)
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["label ranked 1", "label ranked 2"]
