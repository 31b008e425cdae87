r"""The act/ask decision calibrated on the closed loop's own tables (``reground calibrate --loop``).

The stated risk's calibration (:mod:`reground_ppl.reasoning.risk`) holds for fresh scenes of the
kind it was calibrated on. The independent evaluation generator's contested scenes mix pairs
with ties and lures that the referent share gets right; on the loop's perceived tables where two
objects fit the named category (:mod:`.dialogue_bench`) every contested step is such a pair, and a
threshold calibrated on the generator acts there more often wrongly than the risk stated. So the
loop's contested class is calibrated on tables of its own kind: perceived pair tables
(:func:`~.dialogue_bench.pair_table`) of seeds apart from the benchmark's, each the first decision
of "pick up the N" at threshold 0 (:func:`~reground_ppl.reasoning.risk.decision_row`; wrong: the
referent is not the anchor matched to the meant object), with perception's probability of N on the
anchor acted on (``p_acted``) and the largest on any other anchor (``p_other``). The same risk-controlling threshold on
them (:mod:`reground_ppl.reasoning.risk`: a binomial upper confidence bound at level δ) bounds the
rate of acting on a wrong referent on fresh tables of that distribution by EPS, with probability
at least 1 − δ over the calibration tables; the clear class keeps the generator's calibration
(the loop's tables give no clear class here). The coverage is checked on the benchmark's own
tables (seeds 0–399 by default), which calibration never sees.

**Which score.** The rule thresholds the referent share :math:`s`. On a pair table perception's
probabilities of the named noun :math:`N` are calibrated (:mod:`.dialogue_bench`: among anchors
given :math:`N` at probability :math:`p`, a share :math:`p` are one), and exactly one of the two
anchors is an :math:`N`; so the probability that the chosen anchor :math:`c` is the meant one,
given all that perception says, is the two-anchor Bayes rule

.. math:: P(c \text{ is the } N \mid \text{perception}) = \frac{p_c (1 - p_o)}{p_c (1 - p_o) + p_o (1 - p_c)}

(:func:`pair_posterior`), and the share equals it (the grounder's "the :math:`N`" presupposes one
referent). Among rules that act on a set of tables, acting where this probability is highest
gives the fewest questions for a given rate of wrong actions (Neyman–Pearson), so no other function of perception's
evidence — the chosen anchor's probability, the margin over its rival, which label is each
anchor's first — orders the tables better: a table where both labels are wrong at 0.78 reads
exactly as one where both are right with the two anchors swapped, and the share's 0.93 is the
rate at which such a reading is right. :func:`compare_scores` calibrates other scores
(:data:`SCORES`) by the same bound on the same tables, so that this can be measured
(``reground calibrate --loop`` writes it to ``risk_loop_scores.csv``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["table_row", "table_rows", "calibrate_loop", "SCORES", "share_score", "evidence_score", "margin_score",
           "pair_posterior", "compare_scores", "COMPARE_EPS", "drawn_rows"]


# --- act/ask scores compared (module docstring, "Which score") ---------------------------------------


def share_score(row: dict) -> float:
    r"""The referent share :math:`s = \max_a P(\text{ref} = a \mid g, i)`: what the loop thresholds."""
    return float(row["s"])


def evidence_score(row: dict) -> float:
    r"""The share discounted by perception's own evidence for the chosen anchor,
    :math:`s \cdot p_c(N)`, :math:`p_c(N)` perception's probability (before the instruction) that the
    anchor acted on is an :math:`N`: low where the share leans on the instruction more than on what
    was seen."""
    return float(row["s"]) * float(row["p_acted"])


def margin_score(row: dict) -> float:
    r"""Perception's margin for the chosen anchor over its strongest rival,
    :math:`\tfrac12\,(1 + p_c(N) - \max_{o \ne c} p_o(N))`, in :math:`[0, 1]`."""
    return 0.5 * (1.0 + float(row["p_acted"]) - float(row["p_other"]))


def pair_posterior(row: dict) -> float:
    r"""The chosen anchor's probability of being the one :math:`N` of the two, from perception's
    probabilities alone: :math:`\frac{p_c (1 - p_o)}{p_c (1 - p_o) + p_o (1 - p_c)}`,
    :math:`p_c = p_c(N)`, :math:`p_o = \max_{o \ne c} p_o(N)` — what the share equals on a pair table
    where exactly one of the two anchors is an :math:`N`."""
    pc, po = float(row["p_acted"]), float(row["p_other"])
    num, den = pc * (1.0 - po), pc * (1.0 - po) + po * (1.0 - pc)
    return num / den if den > 0 else 0.0


SCORES = {"share": share_score, "share x prior": evidence_score, "prior margin": margin_score,
          "pair posterior": pair_posterior}
COMPARE_EPS = (0.01, 0.02, 0.03, 0.05, 0.1)


def compare_scores(calibration: list[dict], test: list[dict], eps_grid=COMPARE_EPS, delta: float | None = None) -> list[dict]:
    r"""Each of :data:`SCORES` calibrated like the share (the risk-controlling binomial bound at level
    ``delta``, default :data:`~reground_ppl.reasoning.risk.DELTA`, on the contested ``calibration``
    rows: act iff the row can act, its share is at least the floor and its score exceeds
    :math:`\hat t(\varepsilon)`) and checked on the ``test`` rows: per score and EPS the threshold,
    wrong actions (with the one-sided 95 % Clopper–Pearson upper bound) and questions; and
    ``hindsight_questions``, the fewest questions any threshold on that score asks on the test rows
    with at most :math:`\lfloor \varepsilon n \rfloor` wrong actions there (chosen on the test rows:
    a limit, not a rule)."""
    import math

    from ..reasoning.risk import DELTA, FLOOR, allowed_wrong, upper_bound

    delta = DELTA if delta is None else delta
    cal = [r for r in calibration if r["class"] == "contested"]
    out = []
    for name, score in SCORES.items():
        wrong = sorted((score(r) for r in cal if r["acts"] and r["wrong"]), reverse=True)
        can = [r for r in test if r["acts"] and r["s"] >= FLOOR]
        ranked = sorted(can, key=score, reverse=True)
        for eps in eps_grid:
            k = allowed_wrong(len(cal), eps, delta)
            # below the calibrated range (k < 0) no threshold has the bound: never act
            t = math.inf if k < 0 else -math.inf if k >= len(wrong) else wrong[k]
            acted = [r for r in can if score(r) > t]
            w = sum(r["wrong"] for r in acted)
            limit, bad, best = math.floor(eps * len(test) + 1e-9), 0, 0
            for j, r in enumerate(ranked, 1):
                bad += r["wrong"]
                if bad > limit:
                    break
                best = j
            n = len(test)
            fewest = sum(r["forced_question"] for r in test) + sum(r["acts"] for r in test) - best
            asked = sum(r["forced_question"] for r in test) + sum(r["acts"] for r in test) - len(acted)
            out.append({"score": name, "eps": eps, "threshold": t, "tables": n, "acted": len(acted),
                        "wrong_actions": w, "wrong_action_rate": w / n if n else None,
                        "wrong_action_upper95": upper_bound(w, n) if n else None,
                        "questions": asked, "question_rate": asked / n if n else None,
                        "hindsight_questions": fewest / n if n else None})
    return out


def drawn_rows(n: int, seed: int = 0) -> list[dict]:
    r"""``n`` rows as pair tables give them when the share is the two-anchor rule
    (:func:`pair_posterior`), drawn as the benchmark draws perception's labels
    (:func:`~.dialogue_bench.uncertain_pair`): for the meant anchor and its rival each
    :math:`p \sim U(` :data:`~.dialogue_bench.PAIR_CONFIDENCE` :math:`)` and the top label right with
    probability :math:`p`. No table, no grounder: what any score can do on this distribution, with
    as many tables as wanted (:func:`compare_scores`'s ``hindsight_questions`` on many rows is the
    fewest questions a threshold on that score can ask there)."""
    import numpy as np

    from .dialogue_bench import PAIR_CONFIDENCE

    rng = np.random.default_rng([int(seed), 22])
    pm, po = rng.uniform(*PAIR_CONFIDENCE, n), rng.uniform(*PAIR_CONFIDENCE, n)
    a_meant = np.where(rng.random(n) < pm, pm, 1.0 - pm)  # its N-probability: its top label is N iff right
    a_rival = np.where(rng.random(n) < po, 1.0 - po, po)  # the rival's top label is N iff wrong
    rows = []
    for am, ar in zip(a_meant.tolist(), a_rival.tolist()):
        right = pair_posterior({"p_acted": am, "p_other": ar}) >= 0.5
        pc, pr = (am, ar) if right else (ar, am)
        rows.append({"class": "contested", "acts": True, "forced_question": False, "wrong": not right,
                     "p_acted": pc, "p_other": pr, "s": pair_posterior({"p_acted": pc, "p_other": pr})})
    return rows


def table_row(table_seed: int, frames: int = 3) -> dict | None:
    """The first decision on pair table ``table_seed`` at threshold 0 (module docstring), or
    ``None`` when the table does not qualify."""
    from ..reasoning.risk import decision_row
    from .dialogue_bench import pair_table

    loop, task, person = pair_table(table_seed, frames)
    with loop:
        if task is None:
            return None
        scene = loop.scene()
        row = decision_row(loop.grounder, scene, task.instructions[0], person.meant_anchor, loop.seed)
        # perception's evidence for the named noun: on the anchor acted on, and the most on any other
        noun = task.instructions[0].removeprefix("pick up the ").replace(" ", "_")
        prior = {a.id: a.labels.get(noun, 0.0) for a in scene.anchors}
        return {"table_seed": int(table_seed), "instruction": task.instructions[0], **row,
                "p_acted": prior.get(row["acted"], 0.0),
                "p_other": max((p for i, p in prior.items() if i != row["acted"]), default=0.0)}


def table_rows(first: int, n: int, progress: bool = False) -> tuple[list[dict], int]:
    """:func:`table_row` of seeds ``first`` … ``first + n − 1``: the rows and how many did not qualify."""
    from tqdm import tqdm

    rows, skipped = [], 0
    for seed in tqdm(range(first, first + n), desc="tables", disable=not progress):
        row = table_row(seed)
        if row is None:
            skipped += 1
        else:
            rows.append(row)
    return rows, skipped


def calibrate_loop(tables: int = 400, first: int = 10_000, test_tables: int = 400, test_first: int = 0,
                   progress: bool = False) -> tuple[dict[str, Any], list[dict], list[dict], list[dict]]:
    """Calibrate the loop's contested class on ``tables`` pair-table seeds from ``first``, check
    the coverage on ``test_tables`` from ``test_first``; the document (``models/risk_loop.json``),
    the test rows, the risk–questions curve on them and the scores compared (:func:`compare_scores`)."""
    from pathlib import Path

    from ..reasoning.risk import load_calibration, loop_document
    from ..resources import grounder_weights

    cal, cal_skipped = table_rows(first, tables, progress)
    test, test_skipped = table_rows(test_first, test_tables, progress)
    sums = Path(grounder_weights()).with_suffix(".sha256")
    meta = {"domain": "closed loop: perceived pair tables (reground_ppl/loop/dialogue_bench.py)",
            "calibration": {"generator": "reground_ppl/loop/dialogue_bench.py pair_table", "seeds": [first, first + tables - 1],
                            "tables": len(cal), "not_qualified": cal_skipped},
            "clear_class": "copied from models/risk.json (the independent evaluation generator's clear scenes)",
            "test": {"seeds": [test_first, test_first + test_tables - 1], "tables": len(test),
                     "not_qualified": test_skipped},
            "grounder_sha256": sums.read_text(encoding="utf-8").split()[0] if sums.exists() else None}
    doc, rows = loop_document(load_calibration(), cal, test, meta)
    return doc, test, rows, compare_scores(cal, test)
