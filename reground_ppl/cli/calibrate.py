"""``reground calibrate`` — the dialogue's act/ask threshold calibrated to a stated risk
(conformal risk control on the independent evaluation generator; :mod:`reground_ppl.reasoning.risk`).

Writes into ``--out`` (default: a fresh folder ``calibrate-risk-N``) ``risk.json`` (what
``models/risk.json`` ships), ``risk.sha256``, ``risk_test.csv`` (the test scenes' rows) and
``risk_curve.csv`` and ``risk_curve.png`` (wrong-action and question rates against EPS on the test
seeds, beside the fixed 2/3 share), all together or none.
"""

from __future__ import annotations

import argparse

HELP = "calibrate the act/ask threshold to a stated risk of acting on a wrong referent (conformal)"

__all__ = ["HELP", "add_arguments", "run", "plot_curve"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The calibration's options."""
    p.add_argument("--per-kind", type=int, default=150, metavar="N",
                   help="scenes of each kind for calibration, and as many for the coverage test (default 150)")
    p.add_argument("--calibration-seed", type=int, default=200_000, metavar="S",
                   help="first calibration seed (default 200000)")
    p.add_argument("--test-seed", type=int, default=300_000, metavar="S", help="first test seed (default 300000)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: a fresh calibrate-risk-N)")
    p.add_argument("--json", action="store_true", help="print the calibration document")


def run(args: argparse.Namespace) -> int:
    """Calibrate, check the coverage, write the folder (all or nothing)."""
    import hashlib
    import json

    from ..errors import InferenceError
    from ..files import check_writable, output_dir
    from ..reasoning.limits import MAX_SEED, check_int
    from ..resources import fresh_dir
    from . import print_json

    check_int("per-kind", args.per_kind, 1, 100_000)
    check_int("calibration seed", args.calibration_seed, 0, MAX_SEED)
    check_int("test seed", args.test_seed, 0, MAX_SEED)
    lo, hi = sorted((args.calibration_seed, args.test_seed))
    if hi < lo + args.per_kind:
        raise InferenceError(f"seeds: calibration and test seeds overlap ({args.per_kind} from each of "
                             f"{args.calibration_seed} and {args.test_seed}); the coverage test needs scenes not "
                             "used to calibrate")
    out = args.out if args.out is not None else str(fresh_dir("calibrate-risk"))
    check_writable(out, kind="dir")
    from ..grounding.weights import load_grounder
    from ..reasoning.bench import write_csv
    from ..reasoning.risk import calibrate

    doc, test, rows = calibrate(load_grounder(), args.per_kind, args.calibration_seed, args.test_seed,
                                progress=not args.json)
    raw = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
    with output_dir(out) as tmp:
        (tmp / "risk.json").write_bytes(raw)
        (tmp / "risk.sha256").write_text(hashlib.sha256(raw).hexdigest() + "  risk.json\n", encoding="utf-8")
        write_csv(test, str(tmp / "risk_test.csv"))
        write_csv(rows, str(tmp / "risk_curve.csv"))
        plot_curve(rows, str(tmp / "risk_curve.png"))
    if args.json:
        print_json(doc)
    else:
        for r in rows:
            print(f"{r['rule']:<10} thresholds {r['threshold_clear']:.4f} / {r['threshold_contested']:.4f}  "
                  f"wrong actions {r['wrong_action_rate']:.4f} ({r['wrong_actions']}/{r['scenes']}; contested "
                  f"{r['wrong_actions_contested']}/{r['scenes_contested']})  questions {r['question_rate']:.4f}")
        print(f"wrote {out}/ (risk.json, risk.sha256, risk_test.csv, risk_curve.csv)")
    return 0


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
        a.set_xscale("log")
        a.set_xlabel("stated risk EPS")
        a.set_title(title)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
