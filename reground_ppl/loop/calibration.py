r"""The act/ask decision calibrated on the closed loop's own tables (``reground calibrate --loop``).

The stated risk's calibration (:mod:`reground_ppl.reasoning.risk`) holds in expectation over the
scenes it was calibrated on. The independent evaluation generator's contested scenes mix pairs
with ties and lures that the referent share gets right; on the loop's perceived tables where two
objects fit the named category (:mod:`.dialogue_bench`) every contested step is such a pair, and a
threshold calibrated on the generator acts there more often wrongly than the risk stated. So the
loop's contested class is calibrated on tables of its own kind: perceived pair tables
(:func:`~.dialogue_bench.pair_table`) of seeds apart from the benchmark's, each the first decision
of "pick up the N" at threshold 0 (:func:`~reground_ppl.reasoning.risk.decision_row`; wrong: the
referent is not the anchor matched to the meant object). The same risk-controlling threshold on
them (:mod:`reground_ppl.reasoning.risk`: a binomial upper confidence bound at level δ) bounds the
rate of acting on a wrong referent on fresh tables of that distribution by EPS, with probability
at least 1 − δ over the calibration tables; the clear class keeps the generator's calibration
(the loop's tables give no clear class here). The coverage is checked on the benchmark's own
tables (seeds 0–99 by default), which calibration never sees.
"""

from __future__ import annotations

from typing import Any

__all__ = ["table_row", "table_rows", "calibrate_loop"]


def table_row(table_seed: int, frames: int = 3) -> dict | None:
    """The first decision on pair table ``table_seed`` at threshold 0 (module docstring), or
    ``None`` when the table does not qualify."""
    from ..reasoning.risk import decision_row
    from .dialogue_bench import pair_table

    loop, task, person = pair_table(table_seed, frames)
    with loop:
        if task is None:
            return None
        row = decision_row(loop.grounder, loop.scene(), task.instructions[0], person.meant_anchor, loop.seed)
        return {"table_seed": int(table_seed), "instruction": task.instructions[0], **row}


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
                   progress: bool = False) -> tuple[dict[str, Any], list[dict], list[dict]]:
    """Calibrate the loop's contested class on ``tables`` pair-table seeds from ``first``, check
    the coverage on ``test_tables`` from ``test_first``; the document (``models/risk_loop.json``),
    the test rows and the risk–questions curve on them."""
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
    return doc, test, rows
