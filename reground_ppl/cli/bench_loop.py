"""``reground bench loop``: the closed-loop benchmark, four conditions on the same seeded tables."""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["HELP", "add_arguments", "run"]

HELP = "closed-loop benchmark: seeded tables, instructions from truth, full / perception_only / paper_eq13 / oracle"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--tables", type=int, default=300, help="number of seeded tables (default 300)")
    p.add_argument("--seed", type=int, default=0, help="run seed: tables seed·100000 + k")
    p.add_argument("--workers", type=int, default=1, help="rollouts in parallel on Ray (1: serial, no Ray)")
    p.add_argument("--address", default=None, help="a Ray cluster's address (default: start Ray locally)")
    p.add_argument("--first", type=int, default=0,
                   help="index of the first table (a chunk of a run: --first 0, 50, 100, … with --tables 50)")
    p.add_argument("--tasks", default="present", choices=("present", "independent"),
                   help="task set: present (loop/tasks.py, default) or independent (loop/independent.py: "
                        "a person's tasks on random_scene tables, judged by the final state)")
    p.add_argument("--conditions", default=None, metavar="C,D",
                   help="the conditions to run, comma-separated (default: full,perception_only,paper_eq13,oracle)")
    p.add_argument("--out", default=None, help="directory for rows.csv, rows.json, summary.json and success.png")
    p.add_argument("--merge", nargs="+", metavar="DIR", default=None,
                   help="run nothing: merge the result folders of a run's chunks into --out (summary recomputed)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from ..files import check_writable
    from ..loop.bench import CONDITIONS, merge_results, run_bench, summarise, write_results

    if args.out is not None:
        check_writable(args.out, kind="dir")
    if args.merge is not None:
        from ..loop.chunks import merge_into

        return _report(args, merge_into(args.merge, args.out, merge_results, write_results))
    conditions = CONDITIONS
    if args.conditions is not None:
        from ..errors import SimulationError

        conditions = tuple(c.strip() for c in args.conditions.split(",") if c.strip())
        bad = [c for c in conditions if c not in CONDITIONS] or ([] if conditions else [args.conditions])
        if bad:
            raise SimulationError(f"conditions: {bad[0]!r} is not one of {', '.join(CONDITIONS)}")
    start = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{done}/{total} tables")
            sys.stderr.flush()

    rows = run_bench(args.tables, args.seed, args.workers, args.address, progress=progress, first=args.first,
                     tasks=args.tasks, conditions=conditions)
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    summary = summarise(rows, time.perf_counter() - start)
    summary.update({"seed": args.seed, "first": args.first, "workers": args.workers, "tasks": args.tasks})
    if args.out is not None:
        write_results(args.out, rows, summary)
    return _report(args, summary)


def _report(args: argparse.Namespace, summary: dict) -> int:
    from ..loop.bench import CONDITIONS
    from . import print_json

    if args.json:
        print_json(summary)
        return 0
    workers = summary.get("workers", args.workers)
    print(f"closed loop ({summary.get('tasks', 'present')} tasks): {summary['tables']} tables, {summary['wall_seconds']:.0f} s with {workers} worker(s)"
          + (f" ({len(summary['chunks'])} chunks merged)" if "chunks" in summary else ""))
    print(f"{'condition':<16}{'success':>9}{'top-2':>9}{'top-1 wrong':>13}{'asked':>7}{'s/task':>8}  failures")
    for c in CONDITIONS:
        s = summary[c]
        if not s["tasks"]:
            continue  # a condition not run
        pct = lambda v: "-" if v is None else f"{100 * v:.1f}%"  # noqa: E731
        fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items() if v)
        print(f"{c:<16}{pct(s['success']):>9}{pct(s['success_top2']):>9}{pct(s['success_top1_wrong']):>13}"
              f"{s['clarifications']:>7}{s['seconds_per_task'] or 0.0:>8.2f}  {fails or '-'}")
    f = summary["full"]
    if "ends_holding" in f:
        print(f"full: {f['ends_holding']} place task(s) ending held ({f['ends_holding_unexplained']} without a word why), "
              f"{f['off_table']} object(s) off the table, {f['pick_attempts']} pick attempts")
    if args.out is not None:
        print(f"wrote {args.out}/ (rows.csv, rows.json, summary.json, success.png)")
    return 0
