"""``reground bench soak``: long sessions of random pick / put instructions; do the anchors hold?"""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["HELP", "add_arguments", "run"]

HELP = "soak benchmark: long sessions of random pick / put instructions on seeded tables, anchors scored on truth"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``reground bench soak`` (sizes, seed, workers, output)."""
    p.add_argument("--tables", type=int, default=10, help="seeded tables, one session each (default 10)")
    p.add_argument("--first", type=int, default=0,
                   help="index of the first table (a chunk of a run: --tables 1 --first 0, 1, …; default 0)")
    p.add_argument("--instructions", type=int, default=100, help="instructions per session (default 100)")
    p.add_argument("--seed", type=int, default=0, help="run seed: tables seed·1000 + k (default 0)")
    p.add_argument("--objects", type=int, default=8, help="objects on each table (default 8)")
    p.add_argument("--workers", type=int, default=1, help="sessions in parallel, one process each (default 1)")
    p.add_argument("--out", default=None,
                   help="write rows.json and summary.json into this directory (rewritten as each table finishes)")
    p.add_argument("--merge", nargs="+", metavar="DIR", default=None,
                   help="run nothing: merge the result folders of a run's chunks into --out (summary recomputed)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the soak benchmark; print its summary (``--json``: one document); bad sizes exit 2."""
    from ..files import check_writable
    from ..loop.soak import check_soak_args, merge_soak, run_soak, summarise_soak

    if args.out is not None:
        check_writable(args.out, kind="dir")
    if args.merge is not None:
        from ..loop.chunks import merge_into

        return _report(args, merge_into(args.merge, args.out, merge_soak, _write))
    check_soak_args(args.tables, args.instructions, args.objects, args.workers, args.first)
    meta = {"seed": args.seed, "first": args.first, "instructions_per_table": args.instructions,
            "objects": args.objects, "workers": args.workers}

    def progress(table: int, done: int, total: int) -> None:
        if sys.stderr.isatty():
            sys.stderr.write(f"\rtable {table}: {done}/{total} instructions")
            sys.stderr.flush()

    start = time.perf_counter()
    finished: list[dict] = []

    def done(row: dict) -> None:  # a long run keeps every table it finished
        finished.append(row)
        if args.out is not None:
            partial = summarise_soak(finished, time.perf_counter() - start)
            partial.update(meta)
            _write(args.out, finished, partial)

    rows = run_soak(args.tables, args.instructions, args.seed, args.objects, args.workers, progress=progress,
                    first=args.first, done=done)
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    summary = summarise_soak(rows, time.perf_counter() - start)
    summary.update(meta)
    if args.out is not None:
        _write(args.out, rows, summary)
    return _report(args, summary)


def _write(out_dir: str, rows: list[dict], summary: dict) -> None:
    import json
    from pathlib import Path

    from ..files import atomic_write

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "rows.json", json.dumps(rows, indent=1) + "\n")
    atomic_write(out / "summary.json", json.dumps(summary, indent=1) + "\n")


def _report(args: argparse.Namespace, summary: dict) -> int:
    if args.json:
        from . import print_json

        print_json(summary)
        return 0
    print(f"soak: {summary['tables']} tables, {summary['instructions']} instructions ({summary['executed']} moved "
          f"something), {summary['wall_seconds']:.0f} s"
          + (f" ({len(summary['chunks'])} chunks merged)" if "chunks" in summary else f" with {args.workers} worker(s)"))
    print(f"anchored within {100 * summary['radius_m']:.0f} cm with the true label in the top 2: "
          f"{100 * summary['anchored']:.2f} % of {summary['object_steps']} object-steps "
          f"(far {summary['far']}, wrong label {summary['wrong_label']}, no anchor {summary['no_anchor']}); "
          f"within {100 * summary['radius_m']:.0f} cm {100 * summary['within_radius']:.2f} %, of those the true label "
          f"in the top 2 {100 * summary['label_top2_within']:.2f} %")
    print(f"anchors lost for good {summary['lost_for_good']}, retired while present {summary['retired_present']}, "
          f"id switches {summary['id_switches']}, duplicates {summary['duplicates']}, phantoms {summary['phantoms']}, "
          f"knocked {summary['knocked']}")
    for t in summary["per_table"]:
        print(f"  table {t['table_seed']}: {100 * t['anchored']:.2f} % of {t['object_steps']} object-steps "
              f"(within {100 * t['within_radius']:.2f} %, label {100 * t['label_top2_within']:.2f} %), "
              f"lost for good {t['lost_for_good']}, id switches {t['id_switches']}, memory {t['rss_mb_start']:.0f} → "
              f"{t['rss_mb_end']:.0f} MB, {t['seconds_per_instruction']:.2f} s per instruction"
              + _cpu(t['cpu_seconds_per_instruction']))
    print(f"memory: max RSS {summary['rss_mb_max']:.0f} MB, largest growth after the first instruction "
          f"{summary['rss_mb_growth_max']:.1f} MB; {summary['seconds_per_instruction']:.2f} s per instruction"
          + _cpu(summary['cpu_seconds_per_instruction']))
    return 0


def _cpu(seconds: float | None) -> str:
    return "" if seconds is None else f" ({seconds:.2f} s of CPU)"
