"""The stated risk (issue 22): the conformal threshold against a brute-force search, the shipped
calibration's checksum and range, the coverage on the test seeds, ``--risk`` outside the range."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.errors import InferenceError, WeightsError
from reground_ppl.reasoning.risk import (DELTA, EPS_MAX, FLOOR, RiskCalibration, allowed_wrong, binomial_cdf, curve,
                                         load_calibration, threshold_for, upper_bound)
from reground_ppl.resources import models_dir

DATA = os.path.join(os.path.dirname(__file__), "data")


def _brute(n: int, wrong: list[float], eps: float) -> float:
    """The smallest t (over -inf and the wrong shares) with (#{w > t} + 1) / (n + 1) <= eps."""
    for t in [-math.inf] + sorted(set(wrong)):
        if (sum(w > t for w in wrong) + 1) / (n + 1) <= eps + 1e-12:
            return t
    raise AssertionError("no threshold")


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.integers(1, 300), st.data())
def test_threshold_is_the_smallest_with_the_bound(n, data):
    wrong = data.draw(st.lists(st.floats(0.0, 1.0), max_size=n))
    eps = data.draw(st.floats(1.0 / (n + 1), EPS_MAX))
    cal = RiskCalibration({"clear": n, "contested": n}, {"clear": tuple(sorted(wrong, reverse=True)),
                                                         "contested": ()}, {})
    assert cal.threshold(eps, "clear") == _brute(n, wrong, eps)
    assert cal.threshold(eps, "contested") == -math.inf


def _brute_ucb(n: int, wrong: list[float], eps: float, delta: float) -> float:
    """The smallest t (over -inf and the wrong shares) whose Clopper–Pearson upper bound of the
    wrong-action rate, from #{w > t} of n at level delta, is within eps (scipy's binomial)."""
    from scipy.stats import binom

    for t in [-math.inf] + sorted(set(wrong)):
        if binom.cdf(sum(w > t for w in wrong), n, eps) <= delta * (1 + 1e-9):
            return t
    raise AssertionError("no threshold")


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.integers(1, 600), st.data())
def test_risk_controlling_threshold_is_the_smallest_with_the_bound(n, data):
    """With δ in the file (the shipped method), the threshold is the smallest whose binomial upper
    confidence bound at level δ is within EPS; EPS below 1 − δ^(1/n) is refused."""
    wrong = data.draw(st.lists(st.floats(0.0, 1.0), max_size=n))
    delta = data.draw(st.sampled_from([0.05, DELTA, 0.2]))
    cal = RiskCalibration({"clear": n, "contested": n}, {"clear": tuple(sorted(wrong, reverse=True)),
                                                         "contested": ()}, {"delta": delta})
    lo = 1 - delta ** (1 / n)
    assert cal.eps_range[0] == pytest.approx(lo, rel=1e-9)
    if lo > EPS_MAX:
        return
    eps = data.draw(st.floats(cal.eps_range[0], EPS_MAX))
    assert cal.threshold(eps, "clear") == _brute_ucb(n, wrong, eps, delta)
    with pytest.raises(InferenceError, match="outside the calibrated range"):
        cal.threshold(lo * (1 - 1e-6), "clear")


def test_binomial_helpers_match_scipy():
    from scipy.stats import beta, binom

    for k, n, p in ((0, 74, 0.01), (3, 297, 0.02), (40, 490, 0.1), (250, 561, 0.45)):
        assert binomial_cdf(k, n, p) == pytest.approx(binom.cdf(k, n, p), rel=1e-9)
        assert upper_bound(k, n) == pytest.approx(beta.ppf(0.95, k + 1, n - k), rel=1e-9)
    assert upper_bound(5, 5) == 1.0 and binomial_cdf(-1, 5, 0.5) == 0.0
    assert allowed_wrong(297, 0.01) == 0 and allowed_wrong(223, 0.01) == -1  # (0.99)^223 = 0.106 > δ


def test_eps_outside_the_range_is_refused():
    cal = RiskCalibration({"clear": 199, "contested": 99}, {"clear": (), "contested": (0.9, 0.5)}, {})
    for eps in (0.0, 0.009, 0.51, float("nan"), -1.0):
        with pytest.raises(InferenceError, match="outside the calibrated range"):
            cal.threshold(eps, "contested")
    assert cal.threshold(0.01, "contested") == 0.9 and cal.threshold(0.03, "contested") == -math.inf
    rule = cal.rule(0.01)  # just above the threshold, never below the fixed share
    assert rule.for_class("contested") == math.nextafter(0.9, 1.0) and rule.for_class("clear") == FLOOR


def test_shipped_calibration_is_verified(tmp_path):
    cal = load_calibration()
    assert sum(cal.n.values()) >= 1000 and cal.eps_range[0] < 0.01
    assert cal.delta == DELTA  # the risk-controlling bound, not only in expectation
    assert cal.doc["calibration"]["seeds"][1] < cal.doc["test"]["seeds"][0]  # distinct seeds
    bad = tmp_path / "risk.json"
    shutil.copy(models_dir() / "risk.sha256", tmp_path / "risk.sha256")
    bad.write_bytes((models_dir() / "risk.json").read_bytes().replace(b'"n": ', b'"n": 1'))
    with pytest.raises(WeightsError, match="sha256 does not match"):
        load_calibration(str(bad))
    (tmp_path / "risk.sha256").unlink()
    with pytest.raises(WeightsError, match="no checksum file"):
        load_calibration(str(bad))
    with pytest.raises(WeightsError, match="reground calibrate writes it"):
        load_calibration(str(tmp_path / "missing.json"))


def test_coverage_on_the_test_seeds():
    """On scenes not used to calibrate, the wrong-action rate stays within EPS (plus the binomial
    noise of the test's size: 3 standard errors) and the question rate falls as EPS grows."""
    cal = load_calibration()
    check = [r for r in cal.doc["coverage_check"] if "eps" in r]
    for tag in ("", "_clear", "_contested"):
        n = check[0]["scenes" + tag]
        for r in check:
            se = math.sqrt(r["eps"] * (1 - r["eps"]) / n)
            assert r["wrong_action_rate" + tag] <= r["eps"] + 3 * se, (tag, r)
    rates = [r["question_rate"] for r in sorted(check, key=lambda r: r["eps"])]
    assert all(a >= b for a, b in zip(rates, rates[1:]))


def test_curve_counts():
    rows = [{"acts": True, "s": 0.9, "wrong": False, "forced_question": False, "class": "clear"},
            {"acts": True, "s": 0.55, "wrong": True, "forced_question": False, "class": "contested"},
            {"acts": False, "s": 0.0, "wrong": False, "forced_question": True, "class": "clear"}]
    (a, b) = curve(rows, {"low": 0.5, "high": 0.6})
    assert (a["wrong_actions"], a["questions"]) == (1, 1) and (b["wrong_actions"], b["questions"]) == (0, 2)


@pytest.mark.parametrize("eps", ["0.9", "0.004"])
def test_cli_risk_outside_the_range_exits_2(eps):
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", os.path.join(DATA, "perceived_seed5.json"),
                           "pick up the apple", "--risk", eps], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith(f"error: risk: {eps} is outside the calibrated range")
    assert proc.stderr.rstrip().endswith("reground calibrate rebuilds it)") and proc.stderr.count("\n") == 1
    assert not proc.stdout


def test_cli_risk_sets_the_threshold():
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", os.path.join(DATA, "perceived_seed5.json"),
                           "pick up the apple", "--risk", "0.05", "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["risk"] == {**threshold_for(0.05).to_json(), "default": False}


def test_shipped_loop_calibration():
    """The closed loop's calibration (models/risk_loop.json): verified, its clear class the
    generator's, its tables apart from the test's, its default the fixed share's rule, its
    coverage on the test tables within EPS plus 3 standard errors."""
    from reground_ppl.reasoning.risk import loop_calibration, loop_threshold

    loop, scenes = loop_calibration(), load_calibration()
    assert loop.n["clear"] == scenes.n["clear"] and loop.wrong_shares["clear"] == scenes.wrong_shares["clear"]
    assert loop.n["contested"] >= 300 and loop.delta == DELTA and loop.eps_range[0] < 0.01
    (a, b), (c, d) = loop.doc["calibration"]["seeds"], loop.doc["test"]["seeds"]
    assert b < c or d < a
    assert loop_threshold().thresholds == {"clear": FLOOR, "contested": FLOOR}
    check = [r for r in loop.doc["coverage_check"] if "eps" in r]
    n = check[0]["scenes_contested"]
    for r in check:
        assert r["wrong_action_rate_contested"] <= r["eps"] + 3 * math.sqrt(r["eps"] * (1 - r["eps"]) / n), r
    assert loop_threshold(0.01).for_class("contested") > threshold_for(0.01).for_class("contested")


def test_cli_calibrate_loop(tmp_path, capsys):
    from reground_ppl.cli import main

    assert main(["calibrate", "--loop", "--tables", "10", "--table-seed", "5", "--test-tables", "10"]) == 2
    assert capsys.readouterr().err.startswith("error: seeds: calibration tables 5…14 and test tables 0…9 overlap")
    out = tmp_path / "cal"
    assert main(["calibrate", "--loop", "--tables", "2", "--table-seed", "10000", "--test-tables", "1",
                 "--out", str(out), "--json"]) == 0
    raw = (out / "risk_loop.json").read_bytes()
    assert (out / "risk_loop.sha256").read_text().split()[0] == hashlib.sha256(raw).hexdigest()
    doc = json.loads(raw)
    assert doc == json.loads(capsys.readouterr().out)
    assert doc["calibration"]["tables"] + doc["calibration"]["not_qualified"] == 2
    assert doc["classes"]["contested"]["n"] <= 2 and doc["test"]["seeds"] == [0, 0]
    assert load_calibration(str(out / "risk_loop.json")).n["clear"] == load_calibration().n["clear"]


def _figure(text: str, value: float, percent: bool = True) -> bool:
    """``text`` ("0.38", "10.9") is ``value`` (a rate; ``percent``: printed ×100) to its printed digits."""
    digits = len(text.split(".")[1]) if "." in text else 0
    return abs(float(text) - (100 * value if percent else value)) <= 0.5 * 10 ** -digits + 1e-9


def _coverage_rows(page: str):
    """(EPS or None for the fixed share, cells) of each coverage-table row on ``page``."""
    import re

    for line in page.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("| ") else []
        if len(cells) in (4, 6) and (re.match(r"\d", cells[0]) or cells[0] == "fixed 2/3 share"):
            yield (None if cells[0].startswith("fixed") else float(cells[0].split()[0])), cells


@pytest.mark.parametrize("page", ["models/risk.md", "docs/benchmarks/dialogue.md"])
def test_the_pages_state_the_shipped_calibrations(page):
    """The card's checksums are the shipped sidecars'; every coverage row of the card and of the
    benchmark page (4 cells: the loop's, 6: the generator's) is the shipped file's check."""
    import re

    root = models_dir().parent
    text = (root / page).read_text(encoding="utf-8")
    for name in ("risk", "risk_loop"):
        line = (models_dir() / f"{name}.sha256").read_text().strip()
        assert (f"`{line}`" if page.startswith("models") else f"`{line[:8]}…`") in text, name
    files = {4: load_calibration(str(models_dir() / "risk_loop.json")), 6: load_calibration()}
    seen = {4: 0, 6: 0}
    for eps, cells in _coverage_rows(text):
        checks = {r["eps"]: r for r in files[len(cells)].doc["coverage_check"] if r["rule"] != "fixed 2/3"}
        checks[None] = next(r for r in files[len(cells)].doc["coverage_check"] if r["rule"] == "fixed 2/3")
        r, tag = checks[eps], "" if len(cells) == 6 else "_contested"
        wrong = cells[2]
        rate, k, ub = re.match(r"([\d.]+) % \((\d+); ≤ ([\d.]+) %\)", wrong).groups()
        assert _figure(rate, r["wrong_action_rate" + tag]) and int(k) == r["wrong_actions" + tag], (page, cells)
        assert _figure(ub, r["wrong_action_upper95" + tag]), (page, cells)
        assert _figure(cells[-1 if len(cells) == 4 else 4].split()[0], r["question_rate"]), (page, cells)
        shares = cells[1].split(" / ")
        assert _figure(shares[-1], r["threshold_contested"], percent=False), (page, cells)
        if len(cells) == 6:
            assert _figure(shares[0], r["threshold_clear"], percent=False)
            c, kc, ubc = re.match(r"([\d.]+) % \((\d+); ≤ ([\d.]+) %\)", cells[3]).groups()
            assert _figure(c, r["wrong_action_rate_contested"]) and int(kc) == r["wrong_actions_contested"]
            assert _figure(ubc, r["wrong_action_upper95_contested"]) and _figure(cells[5].split()[0],
                                                                                   r["question_rate_contested"])
        seen[len(cells)] += 1
    assert seen[4] >= 7 and seen[6] >= 7, seen


def test_the_defaults_are_the_fixed_share():
    """By default ``relabel`` (``models/risk.json``) and the closed loop (``models/risk_loop.json``:
    ``run``, ``bench loop``, ``bench soak``, LIBERO) act and ask exactly where the fixed 2/3 share
    did: every class's share is that share, so no benchmark that does not answer changes."""
    from reground_ppl.reasoning.answer import CLARIFY_THRESHOLD
    from reground_ppl.reasoning.risk import default_threshold, loop_threshold

    assert FLOOR == CLARIFY_THRESHOLD == 2 / 3
    for rule in (default_threshold(), loop_threshold()):
        assert rule.thresholds == {"clear": CLARIFY_THRESHOLD, "contested": CLARIFY_THRESHOLD}
    # the next risk down on either grid is the first to ask more
    assert threshold_for(0.05).for_class("contested") > CLARIFY_THRESHOLD
    assert loop_threshold(0.1).for_class("contested") > CLARIFY_THRESHOLD


@pytest.mark.slow
def test_bench_loop_rows_under_the_default_rule_are_the_fixed_shares(monkeypatch):
    """``bench loop`` (present tasks, ``full``) under the loop's default rule and with the fixed 2/3
    share in its place, on the same tables: the same rows but the seconds (docs/benchmarks/dialogue.md,
    "Figures of the other benchmarks", measures 30 tables)."""
    import reground_ppl.reasoning.risk as risk
    from reground_ppl.loop.bench import run_bench
    from reground_ppl.reasoning.answer import CLARIFY_THRESHOLD

    def rows():
        return [{k: v for k, v in r.items() if k != "seconds"} for r in run_bench(3, 0, 1, conditions=("full",))]

    default = rows()
    monkeypatch.setattr(risk, "loop_threshold", lambda eps=None: CLARIFY_THRESHOLD)
    assert rows() == default and len(default) >= 2
