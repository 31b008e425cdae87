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
    if ref.count is not None:
        words = f"{ref.count} × {words}"
    if ref.selector is not None:
        rank = "" if ref.selector.rank == 1 else f" #{ref.selector.rank}"
        of = "" if ref.selector.reference is None else f" to {_ref(ref.selector.reference)}"
        words = f"{ref.selector.word}{rank}{of} {words}"
    rels = [("not " if r.negated else "") + f"{r.preposition} " + " and ".join(_ref(o) for o in r.objects())
            for r in ref.relations]
    if ref.part_of is not None:
        rels.append(f"of {_ref(ref.part_of)}")
    rels_text = " and ".join(rels)
    return f"the {words}" + (f" [{rels_text}]" if rels_text else "")


def describe(step) -> str:
    """One readable line for a step, in canonical words ("place it on the plate")."""
    if step.action == "pick":
        return f"pick {_ref(step.object)}"
    obj = step.object if isinstance(step.object, str) else _ref(step.object)
    if step.action != "place":
        dest = "" if step.reference is None else f" {step.relation} {_ref(step.reference)}"
        return f"{step.action.replace('_', ' ')} {obj}{dest}"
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
