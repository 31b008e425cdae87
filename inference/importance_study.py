"""Importance sampling: max-abs marginal error and time against samples, N and K, per proposal,
against exact inference where feasible, else a 10^6-sample reference. Also the target point
N = 50, K = 5. Writes ``importance_study.csv`` and ``importance_study.png``.

    python inference/importance_study.py --out my-study
    python inference/importance_study.py --quick
    python inference/importance_study.py --plot-csv inference/results/importance_study.csv --out DIR
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import machine, parser, setup, table  # noqa: E402

from reground_ppl.reasoning.bench import importance_study, write_csv  # noqa: E402


def main(argv=None) -> list[dict]:
    p = parser(__doc__, __file__)
    p.add_argument("--reference-samples", type=int, default=1_000_000,
                   help="samples of the reference where exact inference is out of reach (default 10^6)")
    p.add_argument("--plot-csv", default=None, metavar="CSV",
                   help="only redraw the figure from a recorded CSV (no sampling), into --out")
    args = p.parse_args(argv)
    if args.plot_csv:
        rows = read_csv(args.plot_csv)
        os.makedirs(args.out, exist_ok=True)
        stem = os.path.splitext(os.path.basename(args.plot_csv))[0]
        plot(rows, os.path.join(args.out, f"{stem}.png"))
        return rows
    grounder = setup(args)
    if args.quick:
        rows = importance_study(grounder, samples=(100, 1000, 10_000), ns=(6, 10), ks=(2, 3), base_n=8,
                                base_samples=2000, reference_samples=50_000, target=None,
                                progress=not args.no_progress)
    else:
        rows = importance_study(grounder, reference_samples=args.reference_samples, progress=not args.no_progress)
    name = "importance_study_quick" if args.quick else "importance_study"
    write_csv(rows, os.path.join(args.out, f"{name}.csv"))
    plot(rows, os.path.join(args.out, f"{name}.png"))
    print(f"# importance sampling ({machine()})")
    table(rows, ["sweep", "proposal", "n", "k", "samples", "max_abs_error", "log_evidence_error", "seconds", "ess",
                 "pareto_k", "reference"])
    return rows


def read_csv(path: str) -> list[dict]:
    """A CSV written by ``write_csv`` back to rows: integers, floats, text; empty cells → None."""
    import csv

    def value(text: str):
        if text == "":
            return None
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        return text

    with open(path, newline="", encoding="utf-8") as f:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(f)]


TARGET_ERROR = 0.02  # the target: max |marginal error| ≤ 0.02 at N = 50, K = 5


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = [s for s in ("samples", "n", "k", "target") if any(r["sweep"] == s for r in rows)]
    fig, axes = plt.subplots(1, len(sweeps), figsize=(4.2 * len(sweeps), 3.6), squeeze=False)
    for ax, sweep in zip(axes[0], sweeps):
        x_key = {"samples": "samples", "n": "n", "k": "k", "target": "samples"}[sweep]
        for prop in dict.fromkeys(r["proposal"] for r in rows):
            sel = [r for r in rows if r["sweep"] == sweep and r["proposal"] == prop]
            ax.plot([r[x_key] for r in sel], [r["max_abs_error"] for r in sel], "o-", label=prop)
        if x_key == "samples":
            ax.set_xscale("log")
            ax.minorticks_off()
            xs = sorted({r[x_key] for r in rows if r["sweep"] == sweep})
            ax.set_xticks(xs, [f"{x:.0e}".replace("e+0", "e") for x in xs])
        ax.set_yscale("log")
        ax.axhline(TARGET_ERROR, color="gray", ls=":", lw=1, label=f"target {TARGET_ERROR}")
        first = next(r for r in rows if r["sweep"] == sweep)
        title = {"samples": f"N={first['n']}, K={first['k']}", "n": f"K={first['k']}, S={first['samples']}",
                 "k": f"N={first['n']}, S={first['samples']}", "target": f"N={first['n']}, K={first['k']}"}[sweep]
        ax.set_title(title)
        ax.set_xlabel(x_key)
        ax.set_ylabel("max |marginal error|")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
