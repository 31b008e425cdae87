"""``reground demo``: the paper's showcase, end to end, on the shipped example and weights."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
from pathlib import Path

from ..resources import showcase_example

HELP = "run the paper's showcase on examples/showcase.json (parse, ground, relabel)"

SHOWCASE_STEPS = ("pick up the ball in front of the can", "drop it in front of the mug")
# the grounder alone cannot ground the third (no anchor's top label is "mug"); relabelling can
MORE = (
    "could you please grab the red can?",
    "pick up the apple to the right of the black mug",
    "put the yellow ball on the big white bowl",
    "take the ball that is behind the bowl and put it next to the can",
)


def _showcase() -> Path:
    return showcase_example()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default=str(_showcase()), help="scene file (default: examples/showcase.json)")
    p.add_argument("--out", default=None, help="directory to write the demo's JSON results into")


def run(args: argparse.Namespace) -> int:
    from ..anchoring.scene import load_scene
    from ..errors import SimulationError
    from ..grounding.grid import encode_scene
    from ..language.parse import parse_instruction

    if args.out is not None and os.path.exists(args.out) and not os.path.isdir(args.out):
        raise SimulationError(f"--out {args.out!r} exists and is not a directory")
    scene = load_scene(args.scene)
    enc = encode_scene(scene)
    print(f"scene {args.scene}: {len(scene)} anchors, grid {enc.spec.shape}, {len(enc.collisions)} shared cells")
    for a in scene.anchors:
        labels = ", ".join(f"{k} {v:.2f}" for k, v in a.top_labels())
        print(f"  {a.id:8s} at {tuple(round(v, 3) for v in a.position)}  labels: {labels}")
    results: dict = {"scene": args.scene, "parses": []}
    print("\nparse → module programs")
    for text in SHOWCASE_STEPS + MORE:
        program = parse_instruction(text)
        print(f"  {text!r}\n    {program.layout()}")
        results["parses"].append({"instruction": text, "program": program.layout(), "steps": program.to_json()})

    for stage in _stages():
        results[stage.__name__] = stage(scene)

    if args.out is not None:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "demo.json"), "w", encoding="utf-8") as f:
            json.dump(results, f, indent=2)
        print(f"\nwrote {os.path.join(args.out, 'demo.json')}")
    return 0


def _stages():
    """The later stages of the showcase that this build has (grounder, reasoning)."""
    stages = []
    if importlib.util.find_spec("reground_ppl.cli.ground") is not None:
        stages.append(grounding)
    if importlib.util.find_spec("reground_ppl.reasoning.relabel") is not None:
        stages.append(relabelling)
    return stages


def grounding(scene) -> list:
    from ..grounding.ground import ground
    from ..grounding.weights import load_grounder
    from ..language.parse import parse_instruction

    grounder = load_grounder()
    print("\nground (most likely labelling)")
    out = []
    for text in SHOWCASE_STEPS[:1] + MORE[:2]:
        g = ground(grounder, scene, parse_instruction(text))
        print(f"  {text!r}: " + "; ".join(_step(s) for s in g["steps"]) + ("" if g["grounded"] else "  [not grounded]"))
        out.append(g)
    return out


def _step(s: dict) -> str:
    if s["action"] == "pick":
        if s.get("target") is None:
            return "pick: no referent under these labels"
        return f"pick {s['target']} (p={s['probability']:.2f})"
    pos = s.get("position")
    where = f" at {[round(v, 3) for v in pos]}" if pos else ""
    return f"place {s['object']} {s['relation']} {s['reference']}{where} (p={s['probability']:.2f})"


def relabelling(scene) -> list:
    from ..grounding.weights import load_grounder
    from ..reasoning.relabel import BeliefState

    state = BeliefState(scene, grounder=load_grounder())
    print("\nrelabel — the paper's showcase, two instructions in sequence (belief revision)")
    out = []
    for text in SHOWCASE_STEPS:
        result = state.tell(text)
        doc = result.to_json()
        print(f"  {text!r}: method {doc['method']}, {doc['configurations']} configurations, "
              f"log p(g|i) = {doc['log_evidence']:.3f}, {1000 * doc['seconds']:.1f} ms")
        for a in doc["anchors"]:
            post = ", ".join(f"{k} {v:.3f}" for k, v in a["posterior"].items())
            mark = "  <- relabelled" if a["relabelled"] else ""
            print(f"    {a['id']:8s} {a['before']:>6s} -> {a['after']:<6s} posterior: {post}{mark}")
        g = doc["grounding"] or {}
        print("    acts: " + "; ".join(_step(s) for s in g.get("steps", [])))
        if doc["clarification"]:
            print(f"    asks: {doc['clarification']}")
        out.append(doc)
    print(f"  now holding: {state.scene.held}; pot-1 labels: {state.scene.anchor('pot-1').labels}")
    return out
