"""The ``reground`` command line (CONTRACT.md): one module a command, one registry.

Each command module in this package defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. A :class:`~reground_ppl.errors.RegroundError` anywhere becomes one
``error: …`` line on stderr and exit code 2; any other exception is a bug (exit 1, traceback).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
from typing import Any, Sequence

from ..errors import RegroundError

__all__ = ["main", "COMMANDS", "print_json"]

# The registry, in CONTRACT.md's order. A command whose module is absent is simply not offered.
COMMANDS = ("parse", "ground", "relabel", "train", "eval", "perceive", "run", "demo", "bench")


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage faults as one ``error:`` line, exit 2 (as CONTRACT.md asks)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _available() -> list[str]:
    return [c for c in COMMANDS if importlib.util.find_spec(f"{__name__}.{c}") is not None]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="reground", description="Learning from what instructions imply (Can et al., 2019).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in _available():
        mod = importlib.import_module(f"{__name__}.{name}")
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def print_json(doc: Any) -> None:
    """Exactly one JSON document on stdout."""
    sys.stdout.write(json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _torch_threads() -> None:
    """One intra-op thread by default: the batched calls here are small, and on 2 shared cores a
    second thread made them 10–300× slower (measured by the grounder and reasoning benchmarks).
    ``REGROUND_THREADS=N`` overrides."""
    import torch

    torch.set_num_threads(max(1, int(os.environ.get("REGROUND_THREADS", "1") or 1)))


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command != "parse":  # parse never touches torch; don't pay for importing it
        _torch_threads()
    try:
        return int(args._run(args) or 0)
    except RegroundError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except BrokenPipeError:  # `reground … | head`
        return 0
