"""Grasps of objects near the open hand's width (the planner's "too wide"): lone objects 6.2–7.8 cm wide
by truth (cans, cups, jars, balls, apples, oranges, the toy duck, boxes, books) on the simulated
table, each picked once through the closed loop ("pick up the X"), with the loop's arm at a given
last-resort clearance a side (``none``: the planner's 8 mm only). Prints one JSON line per object
(category, true narrowest width, the grasp kind or the refusal, tries, lifted) and the count lifted.

    python inference/grasp_width.py none 24     # 8 mm a side: 14 of 24 lifted (2026-12-21, Intel Xeon)
    python inference/grasp_width.py 0.003 24    # 3 mm: 21 of 24
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np

from reground_ppl.action import Robot
from reground_ppl.loop.independent import narrowest
from reground_ppl.loop.loop import ClosedLoop, arm_config
from reground_ppl.perception.pipeline import Perceiver
from reground_ppl.perception.sim import World, make_object

CATEGORIES = ("can", "cup", "jar", "ball", "apple", "orange", "toy", "box", "book")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    tight = None if argv[0] == "none" else float(argv[0])
    n = int(argv[1]) if len(argv) > 1 else 24
    perceiver, out, k = Perceiver(), [], 0
    while len(out) < n:
        k += 1
        rng = np.random.default_rng([k, 77])
        o = make_object("sim-1", str(rng.choice(CATEGORIES)), rng)
        w = narrowest(o.geometry.corners())
        if not 0.062 <= w <= 0.078:
            continue
        o = replace(o, x=float(rng.uniform(0.15, 0.65)), y=float(rng.uniform(-0.25, 0.25)))
        world = World(perceiver.camera, noise_seed=k)
        world.add(o)
        world.settle()
        loop = ClosedLoop(world, Robot(world, replace(arm_config(), tight_clearance=tight), seed=k), perceiver,
                          None, seed=k)
        with loop:
            loop.perceive()
            r = loop.tell(f"pick up the {o.category}")
            a = r.actions[0] if r.actions else {}
            out.append({"k": k, "category": o.category, "width": round(w, 4), "kind": a.get("detail", {}).get(
                "grasp", {}).get("kind"), "reason": a.get("reason"), "tries": len(a.get("attempts", [])) or 1,
                "lifted": bool(world.pose4("sim-1")[2] > 0.02 and loop.robot.holding)})
        print(json.dumps(out[-1]), flush=True)
    print(f"lifted {sum(r['lifted'] for r in out)} of {len(out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
