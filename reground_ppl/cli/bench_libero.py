"""``reground bench libero``: LIBERO / LIBERO-PRO carried out by the closed loop, judged by the
environment's own goal check (CONTRACT.md, "LIBERO")."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

__all__ = ["HELP", "add_arguments", "run"]

HELP = "LIBERO / LIBERO-PRO benchmark: task i x init state j of a suite, the environment's own success check"


def _indices(text: str) -> list[int]:
    try:
        out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of task indices such as 0,3,7") from None
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}: no task index")
    return out


def _conditions(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the benchmark's options to the sub-command parser ``p``."""
    p.add_argument("--suite", required=True, metavar="NAME",
                   help="a suite of the installed benchmark: libero_spatial, libero_object, libero_goal, libero_10, "
                        "libero_90, or a LIBERO-PRO suite such as libero_spatial_swap")
    p.add_argument("--tasks", type=_indices, default=None, metavar="I,J",
                   help="task indices (default: every task of the suite)")
    p.add_argument("--episodes", type=int, default=50, metavar="N",
                   help="episodes a task: its init states 0..N-1 (default 50, LIBERO's protocol)")
    p.add_argument("--conditions", type=_conditions, default=["full"], metavar="C,D",
                   help="full, perception_only, oracle (default full)")
    p.add_argument("--workers", type=int, default=1, help="episodes in parallel on Ray (1: serial, no Ray)")
    p.add_argument("--out", default=None, metavar="DIR", help="directory for rows.json, summary.json and frames/ (a PNG per failed episode)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document")


def run(args: argparse.Namespace) -> int:
    """Validate the request, run the episodes, print (or ``--json``) and write the summary."""
    from ..files import check_writable
    from ..loop.libero import check_conditions, check_request, run_libero, summarise

    if args.out is not None:
        check_writable(args.out, kind="dir")
    # every fault of the request before the first environment is built
    if args.workers < 1:
        from ..errors import SimulationError

        raise SimulationError(f"--workers {args.workers}: at least 1")
    check_request(args.suite, args.tasks, args.episodes)
    check_conditions(args.conditions)
    start = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{done}/{total} jobs")
            sys.stderr.flush()

    frames = os.path.abspath(os.path.join(args.out, "frames")) if args.out is not None else None
    rows = run_libero(args.suite, args.tasks, args.episodes, args.conditions, args.workers, progress=progress,
                      frames=frames)
    summary = summarise(args.suite, rows, time.perf_counter() - start)
    summary["workers"] = args.workers
    if args.out is not None:
        os.makedirs(args.out, exist_ok=True)
        for name, doc in (("rows.json", rows), ("summary.json", summary)):
            tmp = os.path.join(args.out, f".{name}.tmp")
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(doc, f, indent=1)
                f.write("\n")
            os.replace(tmp, os.path.join(args.out, name))
    if args.json:
        from . import print_json

        print_json(summary)
        return 0
    print(f"{summary['suite']}: {sum(summary['episodes'].values())} episodes, {summary['wall_seconds']:.0f} s "
          f"with {args.workers} worker(s)")
    for c in ("full", "perception_only", "oracle"):
        if c in summary:
            s = summary[c]
            fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items() if v)
            print(f"  {c:<16}{100 * s['success']:6.1f}%  {s['seconds_per_episode']:.1f} s/episode  "
                  f"decision {s['decision_seconds']:.2f} s  {fails or '-'}")
    for t in summary["tasks"]:
        print(f"  task {t['task']}: " + ", ".join(f"{c} {100 * v:.0f}%" for c, v in t["success"].items())
              + f"  {t['language']}")
    return 0
