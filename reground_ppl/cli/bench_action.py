"""``reground bench action [--trials N] [--seed S] [--json] [--reach]``: the robot's figures."""

from __future__ import annotations

import argparse
import sys

from ..errors import ActionError, Errors

__all__ = ["HELP", "add_arguments", "run"]

HELP = "the arm's figures: grasp success, transfers, placement error, IK, FK (simulated Panda)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--trials", type=int, default=300, help="pick-and-place trials (default 300)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--reach", action="store_true", help="also measure the reachable share of a 2 cm grid")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    if not 1 <= args.trials <= 100000:
        raise ActionError(Errors.A001.format(n=args.trials, max=100000))
    if args.seed < 0:
        raise ActionError(Errors.A002.format(seed=args.seed))
    from ..action.bench import action_bench
    from . import print_json

    def progress(k, cat, reason):  # on stderr: stdout keeps the one JSON document
        sys.stderr.write(f"trial {k + 1}/{args.trials} {cat}: {reason or 'ok'}\n")
        sys.stderr.flush()

    out = action_bench(args.trials, args.seed, args.reach, progress)
    if args.json:
        print_json(out)
        return 0
    for key in ("trials", "graspable_trials", "grasp_success", "held_after_transfer", "place_error_median_m",
                "place_error_p95_m", "pick_and_place_wall_s_median", "pick_and_place_cpu_s_median", "ik_success", "ik_median_ms", "fk_max_error",
                "reach_fraction", "reach_fraction_vertical"):
        if key in out:
            print(f"{key}: {out[key]}")
    print(f"failures: {out['failures']}")
    return 0
