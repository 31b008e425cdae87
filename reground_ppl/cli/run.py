"""``reground run``: carry out instructions on a seeded simulated table through the closed loop."""

from __future__ import annotations

import argparse
import sys

from ..errors import SimulationError

__all__ = ["HELP", "MAX_INSTRUCTIONS", "add_arguments", "check_instructions", "run", "write_outputs", "print_anchors",
           "print_session"]

HELP = "carry out instructions on a seeded simulated table: perceive, relabel, act with the arm, perceive again"

MAX_INSTRUCTIONS = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("instructions", nargs="+", metavar="INSTRUCTION", help="instructions, carried out in order")
    p.add_argument("--scene-seed", type=int, default=0, help="seed of the simulated table (as `perceive`)")
    p.add_argument("--objects", type=int, default=6, help="number of objects on the table (1 … 12)")
    p.add_argument("--out", default=None, help="directory for run.json, PNG frames and the arm's GIF")
    p.add_argument("--json", action="store_true", help="print the run as one JSON document (docs/guide/commands.md)")
    p.add_argument("--with-truth", action="store_true", help="add the simulator's final state (for checking)")
    p.add_argument("--answer", action="append", default=[], metavar="TEXT",
                   help="a reply to the robot's questions (repeatable, consumed in order); on a terminal the "
                        "robot asks for what is not given")
    from .relabel import add_risk_argument

    add_risk_argument(p)


def check_instructions(instructions) -> list:
    """Parse every instruction before anything moves: a fault is an error, nothing half-done."""
    from ..language import parse_instruction

    if len(instructions) > MAX_INSTRUCTIONS:
        raise SimulationError(f"instructions: {len(instructions)} given, at most {MAX_INSTRUCTIONS}")
    return [parse_instruction(t) for t in instructions]


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from ..files import check_writable
    from ..perception.requests import check_request
    from ..perception.sim import random_scene
    from ..loop.session import build_loop, run_session
    from . import print_json

    from .relabel import check_answers, risk_threshold

    check_request(args.objects, args.scene_seed)
    check_instructions(args.instructions)
    check_answers(args.answer)
    threshold = risk_threshold(args.risk, loop=True)  # calibrated on the loop's own tables
    if args.out is not None:
        check_writable(args.out, kind="dir")
    loop = build_loop(random_scene(args.scene_seed, args.objects), noise_seed=args.scene_seed, seed=args.scene_seed,
                      threshold=threshold)
    with loop:
        session = run_session(loop, args.instructions, args.scene_seed, args.with_truth, pictures=args.out is not None,
                              answers=args.answer, ask=_prompt if sys.stdin.isatty() else None)
        if args.out is not None:
            write_outputs(args.out, session, "run.json")
    if args.json:
        print_json(session.doc)
    else:
        print_session(session.doc, f"scene-seed {args.scene_seed}, {args.objects} objects")
        if args.out is not None:
            print(f"wrote {args.out}/ (run.json, PNG frames, motion.gif)")
    return 0


def _prompt(question: str) -> str | None:
    """Ask on the terminal (stderr, so that ``--json`` stays one document); an empty line or the
    end of input is no reply."""
    sys.stderr.write(f"robot: {question}\nyou: ")
    sys.stderr.flush()
    try:
        line = input()
    except EOFError:
        return None
    return line if line.strip() else None


def write_outputs(out: str, session, json_name: str, extra: dict | None = None) -> None:
    """The JSON log, the PNG frames and the arm's GIF into ``out``, all together or none."""
    import json

    from ..files import output_dir
    from ..perception.draw import write_png

    with output_dir(out) as tmp:
        for name, img in session.pictures.items():
            write_png(str(tmp / f"{name}.png"), img)
        if session.recorder is not None:
            session.recorder.gif(str(tmp / "motion.gif"))
        doc = dict(session.doc, **(extra or {}))
        (tmp / json_name).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _labels(labels: dict) -> str:
    return " ".join(f"{c} {p:.2f}" for c, p in list(labels.items())[:3])


def print_anchors(rows: list[dict], indent: str = "  ") -> None:
    """Print one line per anchor row: id, position, top labels, colour."""
    for a in rows:
        x, y, z = a["position"]
        print(f"{indent}{a['id']:<11} ({x:.3f}, {y:.3f}, {z:.3f})  {_labels(a['labels']):<30} {a.get('color') or ''}")


def print_session(doc: dict, title: str) -> None:
    """Each step as a person reads it: anchors, parse, relabels, questions and replies, actions,
    what is held; the ``--answer`` replies no question took."""
    from .relabel import _shares

    print(f"table ({title}): {len(doc['initial_anchors'])} anchors perceived")
    print_anchors(doc["initial_anchors"])
    for step in doc["steps"]:
        print(f"\n> {step['instruction']!r}")
        print(f"  parse: {step['program']}")
        rel = step.get("relabel")
        if rel is not None:
            print(f"  reasoning: {rel['method']}, {rel['configurations'] or rel['samples']} "
                  f"{'configurations' if rel['configurations'] else 'samples'}, {1000 * rel['seconds']:.1f} ms")
        for aid, v in step["revised"].items():
            post = ", ".join(f"{c} {p:.3f}" for c, p in v["posterior"].items())
            mark = f"relabelled {v['before']} → {v['after']}" if v["before"] != v["after"] else "revised"
            print(f"  {aid}: {mark} (posterior {post})")
        for e in step.get("dialogue", []):
            print(f"  asked: {e['question']}\n  reply: {e['answer']!r} "
                  f"({'understood' if e['understood'] else 'not understood'}; "
                  f"referent {_shares(e['posterior_before'])} -> {_shares(e['posterior_after'])})")
        if step["clarification"]:
            print(f"  asks: {step['clarification']}  (nothing done)")
        elif step["answer"]:
            print(f"  answers: {step['answer']}  (nothing moved)")
        for a in step["actions"]:
            state = "done" if a["executed"] else f"failed: {a['reason']}"
            print(f"  acts: {a['action']} {a['anchor']} — {state} ({a['seconds_simulated']:.1f} s simulated)")
        print(f"  holding: {step['held'] or 'nothing'}; anchors now:")
        print_anchors(step["anchors"], "    ")
    for text in doc.get("unused_answers", []):
        print(f"\nunused answer (no question pending): {text!r}")
    if "truth" in doc:
        print("\ntruth (the simulator's final state):")
        for t in doc["truth"]:
            x, y, z = t["position"]
            print(f"  {t['id']:<7} {t['category']:<8} ({x:.3f}, {y:.3f}, {z:.3f}) → {t['anchor']}"
                  f"{'  held' if t['held'] else ''}")
