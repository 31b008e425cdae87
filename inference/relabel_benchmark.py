"""The relabelling benchmark: 1,000 generated inconsistent scenes (the implicated anchor's true label
is its second candidate; the instruction names it) and 1,000 consistent ones; % correctly relabelled
and % of scenes with a wrong flip, for proper Bayes (joint MAP), Eq. 13 (per-anchor argmax), the
uniform-prior posterior (Eq. 7), perception only, and importance sampling.
Writes ``relabel_benchmark.csv`` (summary), ``…_by_kind.csv``, ``…_by_distance.csv``, ``…_failures.csv``
(every method on the scenes where Bayes went wrong) and ``relabel_benchmark.png``.

    python inference/relabel_benchmark.py --out inference/results
    python inference/relabel_benchmark.py --quick      # 40 + 40 scenes
    python inference/relabel_benchmark.py --independent --scenes 1000 --out inference/results

``--independent`` runs the suite of :mod:`reground_ppl.reasoning.evalscenes` (an evaluation-scene
generator written apart from the training worlds) through ``relabel(..., method="auto")`` — what
``reground relabel --method auto --json`` runs — ``--scenes`` cases per kind, and writes
``relabel_benchmark_independent.csv`` (per kind), ``…_independent_cases.csv`` (every case) and
``…_independent.png``.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import machine, parser, setup, table  # noqa: E402

from reground_ppl.reasoning.bench import relabel_benchmark, write_csv  # noqa: E402


def main(argv=None):
    p = parser(__doc__, __file__)
    p.add_argument("--scenes", type=int, default=1000, help="scenes per set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--symbolic", action="store_true",
                   help="use the rule-based likelihood instead of the grounder (checks the cases are solvable)")
    p.add_argument("--independent", action="store_true",
                   help="the independent evaluation suite (reasoning/evalscenes.py), --scenes per kind")
    p.add_argument("--kinds", default=None, metavar="K1,K2",
                   help="with --independent: only these kinds (default all); runs can be split and merged")
    p.add_argument("--rule", choices=("referent", "pattern"), default="referent",
                   help="with --independent: the answer rule (pattern: the one before issue 8, for comparison)")
    p.add_argument("--from-cases", nargs="+", default=None, metavar="CASES.csv",
                   help="with --independent: summarise and plot these per-case files (split runs) instead of running")
    args = p.parse_args(argv)
    n = 40 if args.quick else args.scenes
    if args.independent:
        return independent(args, 10 if args.quick else args.scenes)
    if args.symbolic:
        import torch

        from reground_ppl.reasoning.factors import SymbolicLikelihood

        torch.set_num_threads(args.threads)
        os.makedirs(args.out, exist_ok=True)
        cases, summary = relabel_benchmark(None, n, seed=args.seed, progress=not args.no_progress,
                                           likelihood_factory=lambda s, p: SymbolicLikelihood(s, p))
    else:
        cases, summary = relabel_benchmark(setup(args), n, seed=args.seed, progress=not args.no_progress)
    name = ("relabel_benchmark_symbolic" if args.symbolic else "relabel_benchmark") + ("_quick" if args.quick else "")
    write_csv(summary, os.path.join(args.out, f"{name}.csv"))
    # every method's decision on the scenes where proper Bayes went wrong (the full per-case table is
    # large; rerun with the same seed to get it)
    failed = {(c["set"], c["seed"]) for c in cases
              if c["method"] == "bayes (joint MAP)" and (not c["correct"] or c["wrong_flips"])}
    write_csv([c for c in cases if (c["set"], c["seed"]) in failed] or [{"set": None}],
              os.path.join(args.out, f"{name}_failures.csv"))
    by_kind = []
    for kind in dict.fromkeys(c["kind"] for c in cases):
        for method in dict.fromkeys(c["method"] for c in cases):
            sel = [c for c in cases if c["kind"] == kind and c["method"] == method and c["set"] == "inconsistent"]
            if sel:
                by_kind.append({"kind": kind, "method": method, "scenes": len(sel),
                                "correct_pct": 100.0 * sum(c["correct"] for c in sel) / len(sel)})
    write_csv(by_kind, os.path.join(args.out, f"{name}_by_kind.csv"))
    # relational cases by the distance between target and reference (the grounder's Shift weakens with it)
    by_distance = []
    for lo, hi in ((1, 4), (5, 8), (9, 99)):
        for method in dict.fromkeys(c["method"] for c in cases):
            sel = [c for c in cases if c["method"] == method and c["distance"] is not None and lo <= c["distance"] <= hi]
            if sel:
                by_distance.append({"distance_cells": f"{lo}-{hi}" if hi < 99 else f">={lo}", "method": method,
                                    "scenes": len(sel),
                                    "correct_pct": 100.0 * sum(c["correct"] for c in sel) / len(sel),
                                    "wrong_flips": sum(c["wrong_flips"] for c in sel)})
    write_csv(by_distance, os.path.join(args.out, f"{name}_by_distance.csv"))
    plot(summary, os.path.join(args.out, f"{name}.png"),
         "rule-based likelihood (--symbolic)" if args.symbolic else "learned grounder likelihood")
    print(f"# relabelling benchmark, {n} + {n} scenes, seed {args.seed} ({machine()})")
    table(summary, ["set", "method", "scenes", "correct_pct", "wrong_flip_scenes_pct", "wrong_flips"])
    print()
    table(by_kind, ["kind", "method", "scenes", "correct_pct"])
    print()
    table([r for r in by_distance if r["method"] in ("bayes (joint MAP)", "uniform prior (eq7)")],
          ["distance_cells", "method", "scenes", "correct_pct", "wrong_flips"])
    return cases, summary


def independent(args, n):
    import time

    from reground_ppl.reasoning.bench import independent_benchmark

    from reground_ppl.reasoning.bench import independent_summary

    start = time.perf_counter()
    if args.from_cases:
        cases = [row for path in args.from_cases for row in _read_cases(path)]
        summary = independent_summary(cases)
        n = min(r["scenes"] for r in summary if r["kind"] != "all")
        os.makedirs(args.out, exist_ok=True)
    else:
        kinds = args.kinds.split(",") if args.kinds else None
        cases, summary = independent_benchmark(setup(args), n, seed=args.seed, kinds=kinds,
                                               progress=not args.no_progress, rule=args.rule)
    name = "relabel_benchmark_independent" + ("_quick" if args.quick else "")
    if args.rule != "referent":
        name += f"_{args.rule}_rule"
    if args.kinds and not args.from_cases:
        name += "_" + args.kinds.replace(",", "_") + f"_seed{args.seed}"
    write_csv(summary, os.path.join(args.out, f"{name}.csv"))
    write_csv(cases, os.path.join(args.out, f"{name}_cases.csv"))
    plot_independent(summary, os.path.join(args.out, f"{name}.png"), n)
    print(f"# independent relabelling suite, {n} scenes per kind, seed {args.seed}, "
          f"{time.perf_counter() - start:.0f} s ({machine()})")
    table(summary, ["kind", "scenes", "correct_pct", "wrong_flips", "wrong_flips_consistent", "asked_pct",
                    "needless_question", "no_question", "relabel_missed", "no_referent", "wrong_object",
                    "seconds_per_scene"])
    return cases, summary


def _read_cases(path):
    """A per-case CSV back into rows (numbers and booleans restored)."""
    import csv

    def value(k, v):
        if v in ("True", "False"):
            return v == "True"
        if v == "":
            return None
        if k in ("instruction", "kind", "base", "method", "outcome", "relation"):
            return v
        return float(v) if any(c in v for c in ".e") else int(v)

    with open(path, newline="") as f:
        return [{k: value(k, v) for k, v in row.items()} for row in csv.DictReader(f)]


def plot_independent(summary, path, n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in summary if r["kind"] != "all"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    kinds = [r["kind"] for r in rows]
    vals = [r["correct_pct"] for r in rows]
    ax.barh(kinds, vals, color="tab:blue")
    for y, (v, r) in enumerate(zip(vals, rows)):
        ax.text(v, y, f" {v:.1f} % of {r['scenes']:,}  (asked {r['asked_pct']:.1f} %)", va="center", fontsize=8)
    ax.axvline(98, color="tab:red", linestyle="--", label="target 98 %")
    ax.set_xlim(0, 150)
    ax.set_xlabel("scenes answered correctly (%)")
    ax.set_ylabel("kind of scene")
    ax.set_title("Independent evaluation scenes (evalscenes.py), relabel --method auto", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(summary, path, label="grounder likelihood"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r["method"] for r in summary))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, (set_name, key, title) in zip(axes, (("inconsistent", "correct_pct", "inconsistent scenes: % correct"),
                                                 ("consistent", "wrong_flip_scenes_pct", "consistent scenes: % wrong flip"))):
        vals = [next(r[key] for r in summary if r["set"] == set_name and r["method"] == m) for m in methods]
        ax.barh(methods, vals)
        for y, v in enumerate(vals):
            ax.text(v, y, f" {v:.1f}", va="center")
        ax.set_xlim(0, 110)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("% of scenes" if key == "correct_pct" else "% of scenes with a wrong flip")
    axes[0].set_ylabel("method")
    axes[0].invert_yaxis()
    fig.suptitle(f"Relabelling benchmark (generated scenes), {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
