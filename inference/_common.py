"""Shared set-up of the study scripts (not a package: each script is run as ``python inference/<x>.py``)."""

from __future__ import annotations

import argparse
import os
import platform
import sys

import torch


class _StudyParser(argparse.ArgumentParser):
    """Resolves the default ``--out`` after parsing: a fresh folder ``<study>-N`` in the working
    directory, so that a rerun never overwrites the recorded ``inference/results/`` silently."""

    stem = "study"

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        ns = super().parse_args(args, namespace)
        if getattr(ns, "out", None) is None:
            from reground_ppl.resources import fresh_dir

            ns.out = str(fresh_dir(self.stem))
        return ns


def parser(doc: str, script: str | None = None) -> argparse.ArgumentParser:
    """The study's options; ``--help`` shows the docstring's whole first paragraph and its examples."""
    head, _, rest = doc.strip().partition("\n\n")
    p = _StudyParser(description=head, epilog=("examples:\n" + rest) if rest.strip() else None,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    p.stem = os.path.splitext(os.path.basename(script))[0] if script else "study"
    p.add_argument("--quick", action="store_true", help="small sizes, for the tests (seconds)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"folder for the CSV and PNG files (default: a fresh folder {p.stem}-N; the "
                        "recorded results are inference/results/)")
    p.add_argument("--weights", default=None, help="grounder weights (default: the shipped models/grounder.pt)")
    p.add_argument("--untrained", action="store_true",
                   help="time with an untrained grounder (same arithmetic, meaningless posteriors)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: the machine is shared, and oversubscribed threads spin)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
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


def table(rows: list[dict], cols: list[str], file=None) -> None:
    """A Markdown table of ``rows`` (floats to 4 significant digits) on ``file`` (default: the
    current ``sys.stdout``, looked up at call time, not at import)."""
    file = sys.stdout if file is None else file
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    file.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
    for r in rows:
        file.write("| " + " | ".join(fmt(r.get(c)) for c in cols) + " |\n")
