"""``reground bench action|loop``: the robot's figures and the closed-loop benchmark (CONTRACT.md,
"Acting in simulation").

Each benchmark lives in its own module (:mod:`.bench_action`, :mod:`.bench_loop`) with
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``, like a command; this module only
registers them as sub-commands. A benchmark whose module is absent is not offered.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util

__all__ = ["HELP", "BENCHMARKS", "add_arguments", "run"]

HELP = ("benchmarks of the acting system: 'bench action' (the arm), 'bench loop' (the closed loop), "
        "'bench libero' (LIBERO), 'bench dialogue' (answers), 'bench soak' (long sessions), "
        "'bench forms' (the new forms on independent scenes)")

BENCHMARKS = ("action", "loop", "libero", "dialogue", "soak", "forms")


def _available() -> list[str]:
    return [b for b in BENCHMARKS if importlib.util.find_spec(f"{__package__}.bench_{b}") is not None]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK", parser_class=type(p))
    sub.required = True
    for name in _available():
        mod = importlib.import_module(f"{__package__}.bench_{name}")
        q = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(q)
        q.set_defaults(_bench_run=mod.run)


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    return int(args._bench_run(args) or 0)
