"""``reground calibrate`` — the dialogue's act/ask threshold calibrated to a stated risk
(a risk-controlling threshold on the independent evaluation generator; :mod:`reground_ppl.reasoning.risk`).

Writes into ``--out`` (default: a fresh folder ``calibrate-risk-N``) ``risk.json`` (what
``models/risk.json`` ships), ``risk.sha256``, ``risk_test.csv`` (the test scenes' rows) and
``risk_curve.csv`` and ``risk_curve.png`` (wrong-action and question rates against EPS on the test
seeds, beside the fixed 2/3 share), all together or none.

``--loop`` calibrates the closed loop's contested class on its own perceived pair tables instead
(:mod:`reground_ppl.loop.calibration`; ``--tables``/``--table-seed`` to calibrate, ``--test-tables``/
``--test-table-seed`` to check): ``risk_loop.json`` (what ``models/risk_loop.json`` ships),
``risk_loop.sha256``, ``risk_loop_test.csv``, ``risk_loop_curve.csv``, ``risk_loop_curve.png`` and
``risk_loop_scores.csv`` (other act/ask scores calibrated and checked on the same tables,
:func:`~reground_ppl.loop.calibration.compare_scores`).
"""

from __future__ import annotations

import argparse

HELP = "calibrate the act/ask threshold to a stated risk of acting on a wrong referent (binomial bound)"

__all__ = ["HELP", "add_arguments", "run", "plot_curve"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The calibration's options."""
    p.add_argument("--per-kind", type=int, default=150, metavar="N",
                   help="scenes of each kind for calibration, and as many for the coverage test (default 150)")
    p.add_argument("--calibration-seed", type=int, default=200_000, metavar="S",
                   help="first calibration seed (default 200000)")
    p.add_argument("--test-seed", type=int, default=300_000, metavar="S", help="first test seed (default 300000)")
    p.add_argument("--loop", action="store_true",
                   help="calibrate the closed loop's contested class on perceived pair tables (models/risk_loop.json)")
    p.add_argument("--tables", type=int, default=400, metavar="N", help="--loop: pair-table seeds to calibrate on (default 400)")
    p.add_argument("--table-seed", type=int, default=10_000, metavar="S", help="--loop: the first of them (default 10000)")
    p.add_argument("--test-tables", type=int, default=400, metavar="N",
                   help="--loop: pair-table seeds to check the coverage on (default 400: the dialogue benchmark's)")
    p.add_argument("--test-table-seed", type=int, default=0, metavar="S", help="--loop: the first of them (default 0)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: a fresh calibrate-risk-N)")
    p.add_argument("--json", action="store_true", help="print the calibration document")


def run(args: argparse.Namespace) -> int:
    """Calibrate, check the coverage, write the folder (all or nothing)."""
    from ..errors import InferenceError
    from ..files import check_writable
    from ..reasoning.limits import MAX_SEED, check_int
    from ..resources import fresh_dir

    if args.loop:
        check_int("tables", args.tables, 1, 100_000)
        check_int("test tables", args.test_tables, 1, 100_000)
        check_int("table seed", args.table_seed, 0, MAX_SEED)
        check_int("test table seed", args.test_table_seed, 0, MAX_SEED)
        a, b = (args.table_seed, args.tables), (args.test_table_seed, args.test_tables)
        if a[0] < b[0] + b[1] and b[0] < a[0] + a[1]:
            raise InferenceError(f"seeds: calibration tables {a[0]}…{a[0] + a[1] - 1} and test tables "
                                 f"{b[0]}…{b[0] + b[1] - 1} overlap; the coverage test needs tables not used to "
                                 "calibrate")
    else:
        check_int("per-kind", args.per_kind, 1, 100_000)
        check_int("calibration seed", args.calibration_seed, 0, MAX_SEED)
        check_int("test seed", args.test_seed, 0, MAX_SEED)
        lo, hi = sorted((args.calibration_seed, args.test_seed))
        if hi < lo + args.per_kind:
            raise InferenceError(f"seeds: calibration and test seeds overlap ({args.per_kind} from each of "
                                 f"{args.calibration_seed} and {args.test_seed}); the coverage test needs scenes "
                                 "not used to calibrate")
    out = args.out if args.out is not None else str(fresh_dir("calibrate-risk"))
    check_writable(out, kind="dir")
    if args.loop:
        from ..loop.calibration import calibrate_loop

        doc, test, rows, scores = calibrate_loop(args.tables, args.table_seed, args.test_tables, args.test_table_seed,
                                                 progress=not args.json)
    else:
        from ..grounding.weights import load_grounder
        from ..reasoning.risk import calibrate

        doc, test, rows = calibrate(load_grounder(), args.per_kind, args.calibration_seed, args.test_seed,
                                    progress=not args.json)
        scores = None
    _write(out, "risk_loop" if args.loop else "risk", doc, test, rows, args.json, scores)
    return 0


def _write(out: str, name: str, doc: dict, test: list[dict], rows: list[dict], as_json: bool,
           scores: list[dict] | None = None) -> None:
    """``NAME.json``, its checksum, the test rows, the curve (CSV and PNG) and, for the loop, the
    scores compared (``NAME_scores.csv``) into ``out``, all or none."""
    import hashlib
    import json

    from ..files import output_dir
    from ..reasoning.bench import write_csv
    from . import print_json

    raw = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
    with output_dir(out) as tmp:
        (tmp / f"{name}.json").write_bytes(raw)
        (tmp / f"{name}.sha256").write_text(hashlib.sha256(raw).hexdigest() + f"  {name}.json\n", encoding="utf-8")
        write_csv(test, str(tmp / f"{name}_test.csv"))
        write_csv(rows, str(tmp / f"{name}_curve.csv"))
        plot_curve(rows, str(tmp / f"{name}_curve.png"))
        if scores is not None:
            write_csv(scores, str(tmp / f"{name}_scores.csv"))
    if as_json:
        print_json(doc)
    else:
        _print_rows(rows)
        for r in scores or ():
            print(f"score {r['score']:<15} EPS {r['eps']:<5g} wrong actions {r['wrong_actions']}/{r['tables']}  "
                  f"questions {r['question_rate']:.4f}  (fewest in hindsight {r['hindsight_questions']:.4f})")
        print(f"wrote {out}/ ({name}.json, {name}.sha256, {name}_test.csv, {name}_curve.csv"
              + (f", {name}_scores.csv)" if scores is not None else ")"))


def _print_rows(rows: list[dict]) -> None:
    for r in rows:
        print(f"{r['rule']:<10} thresholds {r['threshold_clear']:.4f} / {r['threshold_contested']:.4f}  "
              f"wrong actions {r['wrong_action_rate']:.4f} ({r['wrong_actions']}/{r['scenes']}; contested "
              f"{r['wrong_actions_contested']}/{r['scenes_contested']})  questions {r['question_rate']:.4f}")


def plot_curve(rows: list[dict], path: str) -> None:
    """Wrong-action rate and question rate against EPS (log x), the bound y = EPS, the fixed share."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    risk = sorted((r for r in rows if "eps" in r), key=lambda r: r["eps"])
    fixed = next((r for r in rows if r["rule"].startswith("fixed")), None)
    eps = [r["eps"] for r in risk]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for tag, style, name in (("", "o-", "all test scenes"), ("_contested", "s:", "contested scenes")):
        ax[0].plot(eps, [r["wrong_action_rate" + tag] for r in risk], style, label=f"calibrated, {name}")
        ax[1].plot(eps, [r["question_rate" + tag] for r in risk], style, label=f"calibrated, {name}")
    ax[0].plot(eps, eps, "k--", lw=1, label="bound: EPS")
    if fixed is not None:
        for a, key in zip(ax, ("wrong_action_rate", "question_rate")):
            a.axhline(fixed[key], color="tab:red", lw=1, label="fixed 2/3 share, all")
            a.axhline(fixed[key.replace("rate", "rate_contested")], color="tab:red", lw=1, ls=":",
                      label="fixed 2/3 share, contested")
    for a, title in zip(ax, ("wrong-action rate", "question rate")):
        if eps:  # a calibration too small for any EPS of the grid has only the fixed share to show
            a.set_xscale("log")
        a.set_xlabel("stated risk EPS")
        a.set_title(title)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
