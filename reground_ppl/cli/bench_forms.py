"""``reground bench forms``: the trained modules of the forms past the paper's grammar on
independent test scenes (:mod:`~reground_ppl.grounding.forms_independent`: scene documents laid out
in metres — rows of three at 5–30 cm, edges, stacks two high, drawers and compartments — never
trained on), grounded through the shipped path; the accuracy per form."""

from __future__ import annotations

import argparse

from . import print_json

__all__ = ["HELP", "add_arguments", "run"]

HELP = "the forms' trained modules on independent scenes (between, not, ordinals, middle, closest, biggest, places, stacks, parts)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    from ..grounding.forms_independent import FORMS

    p.add_argument("--scenes", type=int, default=50, help="scenes per form (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenes (default 0)")
    p.add_argument("--forms", default=",".join(FORMS), help=f"comma-separated forms (default all: {','.join(FORMS)})")
    p.add_argument("--weights", default=None, help="the base grounder's weights (default: the shipped ones)")
    p.add_argument("--json", action="store_true", help="print one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark on the parsed ``args``; returns the exit code."""
    from ..errors import RegroundError
    from ..grounding.forms_independent import FORMS, run_independent
    from ..grounding.weights import load_grounder

    forms = tuple(f.strip() for f in args.forms.split(",") if f.strip())
    bad = [f for f in forms if f not in FORMS]
    if bad or not forms:
        raise RegroundError(f"--forms: unknown form {bad[0]!r}; one of {', '.join(FORMS)}" if bad
                            else "--forms: name at least one form")
    if not 1 <= args.scenes <= 100_000:
        raise RegroundError(f"--scenes must be between 1 and 100000, got {args.scenes}")
    grounder = load_grounder(args.weights)
    doc = run_independent(grounder, forms, args.scenes, args.seed)
    doc["forms_weights_sha256"] = _forms_sha(grounder)
    if args.json:
        print_json(doc)
        return 0
    for form, r in doc["forms"].items():
        print(f"{form}: {r['accuracy']:.4f} on {r['scenes']} scenes")
    for form, why in doc.get("not_run", {}).items():
        print(f"{form}: not run ({why})")
    return 0


def _forms_sha(grounder) -> str | None:
    """The sha256 of the forms' weights file in use (None for modules set in Python)."""
    from ..grounding.weights import sha256_of
    from ..resources import forms_weights

    try:
        return sha256_of(forms_weights().read_bytes())
    except OSError:
        return None
