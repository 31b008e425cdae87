"""``reground parse "INSTRUCTION" [--json]``: an instruction → its module program (CONTRACT.md)."""

from __future__ import annotations

import argparse

from . import print_json

HELP = "parse an instruction into its module program"

__all__ = ["HELP", "add_arguments", "run", "describe"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    parser.add_argument("instruction", help='e.g. "pick up the apple to the right of the black mug"')
    parser.add_argument("--json", action="store_true", help="print one JSON document (instruction, steps, program)")


def _ref(ref) -> str:
    words = " ".join([*ref.adjectives, ref.noun.replace("_", " ")])
    rels = " and ".join(f"{r.preposition} {_ref(r.object)}" for r in ref.relations)
    return f"the {words}" + (f" [{rels}]" if rels else "")


def describe(step) -> str:
    """One readable line for a step, in canonical words ("place it on the plate")."""
    if step.action == "pick":
        return f"pick {_ref(step.object)}"
    obj = step.object if isinstance(step.object, str) else _ref(step.object)
    return f"place {obj} {step.relation} {_ref(step.reference)}"


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from ..language.cache import parse_cached  # spaCy loads only on a cache miss (language/cache.py)

    program = parse_cached(args.instruction)
    if args.json:
        print_json({"instruction": args.instruction, "steps": program.to_json(), "program": program.layout()})
        return 0
    print(f"program: {program.layout()}")
    for n, step in enumerate(program.steps, 1):
        print(f"step {n}: {describe(step)}")
    return 0
