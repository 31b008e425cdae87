"""Shared set-up of the study scripts (not a package: each script is run as ``python inference/<x>.py``)."""

from __future__ import annotations

import argparse
import os
import platform
import sys

import torch


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true", help="small sizes, for the tests (seconds)")
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    p.add_argument("--weights", default=None, help="grounder weights (default: the shipped models/grounder)")
    p.add_argument("--untrained", action="store_true",
                   help="time with an untrained grounder (same arithmetic, meaningless posteriors)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: the machine is shared, and oversubscribed threads spin)")
    p.add_argument("--no-progress", action="store_true")
    return p


def setup(args) -> object:
    torch.set_num_threads(args.threads)
    os.makedirs(args.out, exist_ok=True)
    if args.untrained:
        from reground_ppl.grounding.executor import Grounder

        return Grounder(seed=0)
    from reground_ppl.grounding.weights import load_grounder

    return load_grounder(args.weights)


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads, torch {torch.__version__}"


def table(rows: list[dict], cols: list[str], file=sys.stdout) -> None:
    """A Markdown table of ``rows`` (floats to 4 significant digits)."""
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    file.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
    for r in rows:
        file.write("| " + " | ".join(fmt(r.get(c)) for c in cols) + " |\n")
