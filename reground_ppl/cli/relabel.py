"""``reground relabel SCENE.json "INSTRUCTION"`` — revise the scene's labels from what the
instruction implies (CONTRACT.md ``relabel``; paper §4)."""

from __future__ import annotations

import argparse

from ..anchoring.scene import load_scene, save_scene
from ..errors import InferenceError
from ..reasoning.exact import DEFAULT_BUDGET
from ..reasoning.importance import DEFAULT_SAMPLES, PROPOSALS
from ..reasoning.relabel import METHODS, _validate, relabel, revise
from . import print_json

HELP = "revise perception labels from what an instruction implies (Bayesian belief revision)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE.json", help="scene file, or - for standard input")
    p.add_argument("instruction", metavar="INSTRUCTION")
    p.add_argument("--method", default="auto", metavar="|".join(m for m in METHODS),
                   help="auto (exact while the configurations fit --budget, else importance), exact, "
                        "importance, paper (Eq. 13 literally), pyro (exact through Pyro enumeration)")
    p.add_argument("--top-k", type=int, default=2, metavar="K", help="candidate labels per anchor (default 2)")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, metavar="S",
                   help=f"importance samples (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="importance sampling seed (default 0)")
    p.add_argument("--proposal", default="instruction", metavar="|".join(PROPOSALS),
                   help="importance proposal (default instruction)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="N",
                   help=f"most configurations to enumerate exactly (default {DEFAULT_BUDGET:,})")
    p.add_argument("--held", metavar="ID", default=None, help="the anchor the robot holds (what 'it' means)")
    p.add_argument("--weights", metavar="PATH", default=None, help="grounder weights (default: the shipped ones)")
    p.add_argument("--out", metavar="SCENE.json", default=None,
                   help="also write the revised scene (posterior written back) there")
    p.add_argument("--json", action="store_true", help="print one JSON document")


def run(args: argparse.Namespace) -> int:
    # every input is checked before the grounder is loaded or anything is written
    scene = load_scene(args.scene)
    if args.held is not None:
        scene = scene.with_held(args.held)  # SceneError: held names no anchor
    _validate(args.method, args.top_k, args.samples, args.seed, args.budget, args.proposal)
    if not args.instruction.strip():
        raise InferenceError("instruction: empty")
    from ..grounding.weights import load_grounder
    from ..language import parse_instruction

    program = parse_instruction(args.instruction)
    grounder = load_grounder(args.weights)
    result = relabel(scene, program, grounder=grounder, method=args.method, top_k=args.top_k,
                     samples=args.samples, seed=args.seed, budget=args.budget, proposal=args.proposal,
                     instruction=args.instruction)
    if args.out:
        save_scene(revise(scene, result), args.out)
    if args.json:
        print_json(result.to_json())
        return 0
    doc = result.to_json()
    size = f"{doc['configurations']:,} configurations" if doc["configurations"] is not None else \
        f"{doc['samples']:,} samples, ESS {doc['ess']:.0f}"
    print(f"{doc['method']}: {size}, log p(g|i) = {doc['log_evidence']:.4f}, {doc['seconds'] * 1000:.1f} ms")
    for a in doc["anchors"]:
        post = ", ".join(f"{k} {v:.3f}" for k, v in a["posterior"].items())
        mark = f"  RELABELLED {a['before']} -> {a['after']}" if a["relabelled"] else ""
        print(f"  {a['id']:<12} {a['after']:<14} [{post}]{mark}")
    g = doc["grounding"]
    if g is not None:
        print(f"grounded: {str(g.get('grounded')).lower()}")
    if doc["warning"]:
        print(f"warning: {doc['warning']}")
    if doc["clarification"]:
        print(doc["clarification"])
    return 0
