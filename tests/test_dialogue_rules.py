"""Several act/ask rules on the same dialogue tables (issue 22): a rule's outcome read off the
branch its first decision takes equals rolling the table out under that rule; the scores compared
by the loop's calibration are calibrated as the share is."""

from __future__ import annotations

import math

import pytest

from reground_ppl.loop.calibration import SCORES, compare_scores, pair_posterior
from reground_ppl.reasoning.risk import FIXED_SHARE, FLOOR, RiskCalibration, RiskRule, allowed_wrong


def _strip(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "seconds"}


def test_branches_equal_the_rules_own_rollouts():
    """Table 32 (first share 0.684): the fixed share acts, a rule at 0.9 asks; each branch's row is
    the row of the table rolled out under that rule (naive reference), but for the seconds."""
    from reground_ppl.loop.dialogue_bench import rollout, rollouts

    high = RiskRule(0.01, {"clear": FLOOR, "contested": 0.9})
    rules = {"fixed": FIXED_SHARE, "high": high}
    table = rollouts(32, rules)
    assert table is not None and table["rules"] == {"fixed": "act", "high": "ask"}
    assert FIXED_SHARE <= table["decision"]["s"] < 0.9 and table["decision"]["acts"]
    for name, rule in rules.items():
        branch = table["branches"][table["rules"][name]]
        assert _strip(branch) == _strip(rollout(32, threshold=rule)), name
        assert branch["first_share"] == pytest.approx(table["decision"]["s"], abs=1e-9)
    assert table["branches"]["ask"]["questions"] >= 1 and table["branches"]["act"]["questions"] == 0


def _row(s, wrong, p_acted=0.7, p_other=0.3, acts=True):
    return {"class": "contested", "s": s, "acts": acts, "wrong": wrong, "forced_question": False,
            "p_acted": p_acted, "p_other": p_other}


def test_compare_scores_calibrates_the_share_as_the_shipped_rule():
    """The share's threshold is the calibration's (RiskCalibration.threshold on the same wrong
    shares); questions and wrong actions are counted on the test rows; the hindsight limit is the
    longest run of top-scored test rows within floor(eps n) wrong actions."""
    cal = [_row(0.70 + 0.0004 * i, wrong=(i % 9 == 0)) for i in range(600)]
    test = [_row(0.95, True), _row(0.9, False), _row(0.8, False), _row(0.7, True), _row(0.6, False),
            _row(0.0, False, acts=False)]
    rows = [r for r in compare_scores(cal, test, eps_grid=(0.05,)) if r["score"] == "share"]
    wrong = tuple(sorted((r["s"] for r in cal if r["wrong"]), reverse=True))
    t = RiskCalibration({"clear": len(cal), "contested": len(cal)}, {"clear": (), "contested": wrong}, {"delta": 0.1}) \
        .threshold(0.05, "contested")
    (r,) = rows
    assert r["threshold"] == t and allowed_wrong(len(cal), 0.05) < len(wrong)
    acted = [x for x in test if x["acts"] and x["s"] >= FLOOR and x["s"] > t]
    assert r["acted"] == len(acted) and r["wrong_actions"] == sum(x["wrong"] for x in acted)
    assert r["questions"] == sum(x["acts"] for x in test) - len(acted)
    # floor(0.05 * 6) = 0 wrong allowed in hindsight: the top row is wrong, so nothing acts
    assert r["hindsight_questions"] == pytest.approx(5 / 6)


def test_compare_scores_below_the_range_never_acts():
    (r,) = [r for r in compare_scores([_row(0.9, True)] * 10, [_row(0.99, False)], eps_grid=(0.01,))
            if r["score"] == "share"]
    assert r["threshold"] == math.inf and r["acted"] == 0


def test_pair_posterior_is_the_two_anchor_bayes_rule():
    """p_c (1 - p_o) / (p_c (1 - p_o) + p_o (1 - p_c)): both labels right at 0.78 gives the share a
    pair table's 'both wrong at 0.78' gets too (0.927: perception cannot tell the two apart)."""
    assert pair_posterior({"p_acted": 0.78, "p_other": 0.22}) == pytest.approx(0.78 ** 2 / (0.78 ** 2 + 0.22 ** 2))
    assert pair_posterior({"p_acted": 0.5, "p_other": 0.5}) == pytest.approx(0.5)
    assert set(SCORES) >= {"share", "pair posterior"}


def test_on_the_benchmarks_label_draw_no_score_asks_less_than_the_share():
    """drawn_rows: the share is calibrated there (wrong actions ≈ Σ (1 − s), within 4 standard
    errors), and the fewest questions a threshold on any other score can ask for a wrong-action
    rate ≤ EPS (hindsight on 40,000 rows) are at least the share's, but for the sampling noise."""
    from reground_ppl.loop.calibration import drawn_rows

    rows = drawn_rows(40_000, seed=3)
    expected = sum(1 - r["s"] for r in rows)
    assert abs(sum(r["wrong"] for r in rows) - expected) < 4 * math.sqrt(expected)
    fewest = {(r["score"], r["eps"]): r["hindsight_questions"] for r in compare_scores(rows[:300], rows)}
    for (score, eps), q in fewest.items():
        assert q >= fewest[("share", eps)] - 0.005, (score, eps)
    assert fewest[("share", 0.01)] > 0.85  # a pair table's share stays below ~0.94: a low risk costs questions
