"""``reground eval [--scenarios 1-6] [--samples N] [--seed N] [--json]``: accuracy of the grounder
on fresh unconstrained worlds, per scenario, with ground-truth programs and through the parser."""

from __future__ import annotations

import argparse
import sys

from . import print_json
from .train import _positive, scenario_range

HELP = "evaluate the grounder on fresh unconstrained synthetic worlds, per scenario"

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--scenarios", type=scenario_range, default=(1, 2, 3, 4, 5, 6), metavar="RANGE",
                   help="scenarios to evaluate (default 1-6)")
    p.add_argument("--samples", type=_positive, default=2000, metavar="N", help="worlds per scenario (default 2000)")
    p.add_argument("--seed", type=int, default=7, metavar="N", help="seed of the test worlds (default 7)")
    p.add_argument("--weights", metavar="PATH", default=None, help="grounder weights (default: the shipped ones)")
    p.add_argument("--no-parser", action="store_true", help="skip the accuracy through the spaCy parser")
    p.add_argument("--calibration", action="store_true",
                   help="also report the likelihood's ECE / AUROC on held-out positive, absent and ambiguous worlds")
    p.add_argument("--forms", action="store_true",
                   help="also evaluate the form scenarios (between, not, ordinal, distance, size, middle, place, part, "
                        "contain)")
    p.add_argument("--only-forms", action="store_true", help="evaluate the form scenarios only (implies --forms)")
    p.add_argument("--json", action="store_true", help="print one JSON document")


def _progress_bar(total: int, samples: int):
    """A bar on stderr counting scenarios (each ``samples`` worlds), shown only on a terminal:
    ``eval --samples 2000`` takes minutes, and a pipe or a log file gets no bar characters."""
    from tqdm import tqdm

    return tqdm(total=total, unit="scenario", desc=f"eval ({samples:,} worlds each)", file=sys.stderr,
                disable=not sys.stderr.isatty(), dynamic_ncols=True)


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from ..grounding.evaluate import calibration_report, evaluate, evaluate_forms, forms_calibration_report
    from ..grounding.weights import load_grounder

    grounder = load_grounder(args.weights)
    from ..grounding.forms_data import runnable_scenarios

    args.forms = args.forms or args.only_forms
    base = () if args.only_forms else args.scenarios
    n_forms = len(runnable_scenarios(grounder.forms)) if args.forms else 0
    bar = _progress_bar(len(base) + n_forms + bool(args.calibration) * ((not args.only_forms) + bool(args.forms)),
                        args.samples)
    try:
        doc = evaluate(grounder, base, args.samples, args.seed, parser=not args.no_parser,
                       progress=lambda done, total: bar.update(1))
        if args.forms:
            doc["forms"] = evaluate_forms(grounder, None, args.samples, args.seed, parser=not args.no_parser,
                                          progress=lambda done, total: bar.update(1))
        if args.calibration:
            bar.set_description("calibration")
            if not args.only_forms:
                doc["calibration"] = calibration_report(grounder, samples=2 * args.samples, seed=args.seed + 1)
                bar.update(1)
            if args.forms:
                doc["forms"]["calibration"] = forms_calibration_report(grounder, samples=2 * args.samples,
                                                                       seed=args.seed + 1)
                bar.update(1)
    finally:
        bar.close()
    if args.json:
        print_json(doc)
        return 0
    for s, r in doc["scenarios"].items():
        line = f"scenario {s}: accuracy {r['accuracy']:.4f} on {r['samples']} worlds"
        if "parser_accuracy" in r:
            line += f"; through the parser {r['parser_accuracy']:.4f} (parsed exactly {r['parse_exact']:.4f})"
        print(line)
    for s, r in doc.get("forms", {}).get("scenarios", {}).items():
        line = f"form {s}: accuracy {r['accuracy']:.4f} on {r['samples']} worlds"
        if "parser_accuracy" in r:
            line += f"; through the parser {r['parser_accuracy']:.4f} (parsed exactly {r['parse_exact']:.4f})"
        print(line)
    if "calibration" in doc:
        c = doc["calibration"]
        print(f"likelihood: ECE {c['ece']:.4f}, AUROC {c['auroc']:.4f} on {c['samples']} held-out worlds")
    if "calibration" in doc.get("forms", {}):
        c = doc["forms"]["calibration"]
        print(f"likelihood, forms: ECE {c['ece']:.4f}, AUROC {c['auroc']:.4f} on {c['samples']} held-out worlds")
    return 0
