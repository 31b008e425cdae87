"""``reground ground SCENE.json "INSTRUCTION" [--json]``: the grounding under the most likely
labelling — each step's target anchor, probability and placement position (CONTRACT.md)."""

from __future__ import annotations

import argparse

from ..anchoring.scene import load_scene
from ..errors import Errors, ParseError
from . import print_json

HELP = "ground an instruction in a scene under its most likely labelling"

__all__ = ["HELP", "add_arguments", "run", "robot_would"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("scene", metavar="SCENE.json", help="scene file, or - for standard input")
    p.add_argument("instruction", metavar="INSTRUCTION")
    p.add_argument("--held", metavar="ID", default=None, help="the anchor the robot holds (what 'it' means)")
    p.add_argument("--weights", metavar="PATH", default=None, help="grounder weights (default: the shipped ones)")
    p.add_argument("--json", action="store_true", help="print one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    scene = load_scene(args.scene)  # validated first: nothing else runs on a bad scene
    if args.held is not None:
        scene = scene.with_held(args.held)
    if not args.instruction.strip():
        raise ParseError(Errors.L001.format())
    from ..grounding.ground import ground
    from ..grounding.grid import encode_scene
    from ..grounding.weights import load_grounder
    from ..language import parse_instruction

    program = parse_instruction(args.instruction)
    grounder = load_grounder(args.weights)
    encode_scene(scene, grounder.spec, grounder.vocab)  # GridError on a scene the grid cannot encode
    doc = ground(grounder, scene, program, instruction=args.instruction)
    if args.json:
        print_json(doc)
        return 0
    for n, s in enumerate(doc["steps"], 1):
        if s["action"] == "pick":
            what = s["target"] or "(no referent)"
            print(f"step {n}: pick {what}  p={s['probability']:.3f}")
        else:
            pos = "(none)" if s["position"] is None else "(" + ", ".join(f"{v:.3f}" for v in s["position"]) + ")"
            print(f"step {n}: place {s['object'] or '(nothing held)'} {s['relation']} "
                  f"{s['reference'] or '(no referent)'} at {pos}  p={s['probability']:.3f}")
    print(f"grounded: {str(doc['grounded']).lower()}")
    return 0


def robot_would(grounding: dict | None, clarification: str | None = None) -> str:
    """One line saying what the robot would do with a grounding (``ground --json``'s document):
    the picks and placements in order, or why it moves nothing (a question, no referent)."""
    if clarification:
        return "the robot would ask first and move nothing"
    if not grounding or not grounding.get("steps"):
        return "the robot would do nothing (no steps)"
    if not grounding.get("grounded"):
        missing = []
        for s in grounding["steps"]:
            if s["action"] == "pick" and s.get("target") is None:
                missing.append("the object to pick")
            elif s["action"] == "place" and s.get("object") is None:
                missing.append("the object to place (nothing is held)")
            elif s["action"] == "place" and s.get("reference") is None:
                missing.append(f"the reference of '{s['relation']}'")
        return "the robot would do nothing: no referent for " + (", ".join(missing) or "an expression")
    acts = []
    for s in grounding["steps"]:
        if s["action"] == "pick":
            acts.append(f"pick up {s['target']} (p={s['probability']:.2f})")
        else:
            pos = s.get("position")
            where = "" if pos is None else " at (" + ", ".join(f"{v:.3f}" for v in pos) + ")"
            acts.append(f"place {s['object']} {s['relation']} {s['reference']}{where} (p={s['probability']:.2f})")
    return "the robot would " + ", then ".join(acts)
