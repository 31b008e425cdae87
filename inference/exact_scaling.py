"""Exact inference time against the number of anchors N (K = 2): the fast streaming path, Pyro's
``compute_marginals`` and the per-configuration loop (one plain grid pass per configuration, the
paper's way), measured in one run. Writes ``exact_scaling.csv`` and ``exact_scaling.png``.

    python inference/exact_scaling.py            # N = 2 … 24
    python inference/exact_scaling.py --quick    # N = 2 … 10
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import machine, parser, setup, table  # noqa: E402

from reground_ppl.reasoning.bench import exact_scaling, write_csv  # noqa: E402


def main(argv=None) -> list[dict]:
    p = parser(__doc__, __file__)
    p.add_argument("--max-n", type=int, default=24)
    p.add_argument("--pyro-max", type=int, default=22)
    p.add_argument("--loop-max", type=int, default=10)
    args = p.parse_args(argv)
    grounder = setup(args)
    ns = list(range(2, (10 if args.quick else args.max_n) + 1, 2))
    rows = exact_scaling(grounder, ns, pyro_max=min(args.pyro_max, 10 if args.quick else 99),
                         loop_max=min(args.loop_max, 8 if args.quick else 99), progress=not args.no_progress)
    name = "exact_scaling_quick" if args.quick else "exact_scaling"
    write_csv(rows, os.path.join(args.out, f"{name}.csv"))
    plot(rows, os.path.join(args.out, f"{name}.png"))
    print(f"# exact inference vs N ({machine()})")
    table(rows, ["n", "configurations", "fast_s", "fast_us_per_config", "pyro_s", "loop_s", "loop_measured",
                 "pyro_over_fast", "loop_over_fast", "rss_mb"])
    return rows


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["n"] for r in rows]
    ax.semilogy(n, [r["fast_s"] for r in rows], "o-", label="fast exact (streaming)")
    pr = [r for r in rows if "pyro_s" in r]
    ax.semilogy([r["n"] for r in pr], [r["pyro_s"] for r in pr], "s-", label="Pyro compute_marginals")
    lm = [r for r in rows if r.get("loop_measured")]
    le = [r for r in rows if "loop_s" in r and not r.get("loop_measured")]
    ax.semilogy([r["n"] for r in lm], [r["loop_s"] for r in lm], "^-", label="per-configuration loop")
    if le:
        ax.semilogy([lm[-1]["n"]] + [r["n"] for r in le], [lm[-1]["loop_s"]] + [r["loop_s"] for r in le], "^:",
                    color=ax.lines[-1].get_color(), label="loop (extrapolated)")
    ax.set_xlabel("anchors N (K = 2: 2^N configurations)")
    ax.set_ylabel("seconds per query")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
