"""``reground bench dialogue``: the closed loop on tables where two objects fit the named category,
a simulated person answering the robot's questions from the simulator's truth
(:mod:`reground_ppl.loop.dialogue_bench`). Several rules (``--risk`` repeated, ``--fixed-share``)
are measured on the same tables (:func:`~reground_ppl.loop.dialogue_bench.rollouts`)."""

from __future__ import annotations

import argparse
import json

HELP = "closed loop with a simulated person who answers: success with at most one answer, wrong actions"

__all__ = ["HELP", "add_arguments", "run", "summarise_rules", "plot_rules"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    p.add_argument("--tables", type=int, default=60, help="table seeds to try (default 60; not all qualify)")
    p.add_argument("--first", type=int, default=0, help="the first table seed (default 0)")
    p.add_argument("--risk", type=float, action="append", default=None, metavar="EPS",
                   help="a stated risk; repeat to measure several on the same tables (default: the closed loop "
                        "calibration's, models/risk_loop.json)")
    p.add_argument("--fixed-share", action="store_true", help="measure the fixed 2/3 share too")
    p.add_argument("--max-answers", type=int, default=2, help="replies the person gives at most (default 2)")
    p.add_argument("--out", default=None, help="directory for rows.json and summary.json")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the tables, print (and with ``--out`` write) each rule's summary."""
    import sys

    from ..files import check_writable, output_dir
    from ..loop.dialogue_bench import rollouts
    from ..reasoning.limits import check_int
    from ..reasoning.risk import FIXED_SHARE
    from . import print_json
    from .relabel import risk_threshold

    check_int("tables", args.tables, 1, 10_000)
    check_int("first", args.first, 0, 1 << 31)
    check_int("max answers", args.max_answers, 0, 2)
    eps = args.risk or ([] if args.fixed_share else [None])  # None: the calibration's default risk
    rules = {"risk default" if e is None else f"risk {e:g}": risk_threshold(e, loop=True) for e in eps}
    if args.fixed_share:
        rules["fixed 2/3"] = FIXED_SHARE
    if args.out is not None:
        check_writable(args.out, kind="dir")
    tables, skipped = [], 0
    for seed in range(args.first, args.first + args.tables):
        table = rollouts(seed, rules, args.max_answers)
        if table is None:
            skipped += 1
        else:
            tables.append({"table_seed": seed, **table})
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{seed - args.first + 1}/{args.tables} tables, {len(tables)} qualified")
    summary = {**summarise_rules(tables, rules), "skipped": skipped, "first": args.first, "tried": args.tables}
    if args.out is not None:
        with output_dir(args.out) as tmp:
            (tmp / "rows.json").write_text(json.dumps(tables, indent=1) + "\n", encoding="utf-8")
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
            plot_rules(summary, str(tmp / "dialogue.png"))
    if args.json:
        print_json(summary)
    else:
        print(json.dumps(summary, indent=1))
    return 0


def summarise_rules(tables: list[dict], rules: dict) -> dict:
    """Each rule's summary (:func:`~reground_ppl.loop.dialogue_bench.summarise`) over the rows of
    the branch it takes on each table, its shares, and how many rollouts were run."""
    from ..loop.dialogue_bench import summarise

    return {"rules": {name: {**summarise([t["branches"][t["rules"][name]] for t in tables]),
                             "risk": rule.to_json() if hasattr(rule, "to_json") else {"share": rule}}
                      for name, rule in rules.items()},
            "rollouts": sum(len(t["branches"]) for t in tables)}


def plot_rules(summary: dict, path: str) -> None:
    """Per rule: success with at most one answer, wrong actions and questions (tables asked at
    least once), with the one-sided 95 % Clopper–Pearson bounds of the first two."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["rules"])
    rows = [summary["rules"][k] for k in names]
    fig, ax = plt.subplots(1, 3, figsize=(11, 3.6))
    x = range(len(names))
    panels = (("success_at_most_one_answer", "success_at_most_one_answer_lower95", "success with <= 1 answer", 0.98),
              ("wrong_action_rate", "wrong_action_upper95", "wrong actions", None),
              ("asked", None, "tables asked", None))
    for a, (key, bound, title, target) in zip(ax, panels):
        vals = [r.get(key, 0.0) for r in rows]
        a.bar_label(a.bar(x, vals, color="tab:blue"), fmt="%.3f", fontsize=7, label_type="center", color="w")
        if bound is not None:
            lo = [max(0.0, v - r[bound]) if r[bound] <= v else 0.0 for v, r in zip(vals, rows)]
            hi = [max(0.0, r[bound] - v) if r[bound] >= v else 0.0 for v, r in zip(vals, rows)]
            a.errorbar(x, vals, yerr=[lo, hi], fmt="none", ecolor="k", capsize=4, label="one-sided 95 % bound")
        if target is not None:
            a.axhline(target, color="tab:red", lw=1, ls="--", label="target")
        if key == "wrong_action_rate":
            for i, r in enumerate(rows):
                eps = (r.get("risk") or {}).get("eps")
                if isinstance(eps, float):
                    a.plot([i - 0.4, i + 0.4], [eps, eps], color="tab:red", lw=1.5, ls="--",
                           label="EPS" if i == 0 else None)
        a.set_xticks(list(x), names, fontsize=8)
        a.set_title(f"{title} ({rows[0]['tables'] if rows else 0} tables)", fontsize=9)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
