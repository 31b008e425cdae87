"""``reground demo``: the paper's showcase (Fig. 4) in simulation, end to end, checked by physics.

The seeded showcase table (:mod:`reground_ppl.loop.showcase`) is rendered, perceived and anchored;
"pick up the ball in front of the can" and "drop it in front of the mug" go through the closed
loop (relabel the pot-looking mug, pick, place, re-perceive); the simulator's final state decides
the check. Exit 0 only when it holds (1 when it does not: the system failed, not the input).
"""

from __future__ import annotations

import argparse
import time

from ..resources import fresh_dir

__all__ = ["HELP", "add_arguments", "run"]

HELP = "the paper's showcase in simulation: perceive, 'pick up the ball in front of the can', 'drop it in front of the mug', check"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--out", default=None,
                   help="directory for demo.json, PNG frames and the arm's GIF (default: a fresh reground-demo-… folder)")
    p.add_argument("--json", action="store_true", help="print the run document plus the check as one JSON document")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from ..files import check_writable
    from ..loop.showcase import INSTRUCTIONS, SHOWCASE_SEED, SHOWCASE_YAW, check, showcase_objects
    from ..loop.session import build_loop, run_session
    from . import print_json
    from .run import print_session, write_outputs

    out = args.out if args.out is not None else str(fresh_dir("reground-demo"))
    check_writable(out, kind="dir")
    start = time.perf_counter()
    loop = build_loop(showcase_objects(SHOWCASE_SEED, SHOWCASE_YAW), noise_seed=SHOWCASE_SEED, seed=SHOWCASE_SEED)
    with loop:
        session = run_session(loop, INSTRUCTIONS, None, with_truth=True, pictures=True,
                              names=["after-pick", "after-place"])
        result = check(loop.world.truth())
        relabel = _relabelled(session.doc)
        doc = dict(session.doc, showcase={"seed": SHOWCASE_SEED, "mug_yaw": SHOWCASE_YAW},
                   check={**result.to_json(), "passed": bool(result.passed and relabel["ok"]), "relabel": relabel},
                   seconds=round(time.perf_counter() - start, 1))
        write_outputs(out, session, "demo.json", {k: doc[k] for k in ("showcase", "check", "seconds")})
    passed = doc["check"]["passed"]
    if args.json:
        print_json(doc)
        return 0 if passed else 1
    print_session(doc, f"the showcase: seed {SHOWCASE_SEED}, the mug turned {SHOWCASE_YAW:.2f} rad")
    c = doc["check"]
    print("\ncheck (the simulator's final state):")
    if c["dx_m"] is not None:
        print(f"  ball in front of the mug by {100 * c['dx_m']:.1f} cm (3–20), |Δy| {100 * c['dy_m']:.1f} cm (≤ 5), "
              f"on the table: {c['on_table']}")
    r = c["relabel"]
    print(f"  the mug's anchor {r['anchor']}: {r['before']} → {r['after']}, posterior p(mug) = {r['p_mug']} (≥ 0.9)")
    print(f"  {'PASSED' if passed else 'FAILED'} in {doc['seconds']:.0f} s; wrote {out}/ "
          "(demo.json, before.png, after-pick.png, after-place.png, motion.gif)")
    return 0 if passed else 1


def _relabelled(doc: dict) -> dict:
    """The anchor the place step's reference resolved to, and whether it went pot → mug at ≥ 0.9."""
    place = doc["steps"][-1]
    for aid, v in place["revised"].items():
        if v["after"] == "mug":
            p = v["posterior"].get("mug", 0.0)
            return {"anchor": aid, "before": v["before"], "after": v["after"], "p_mug": round(p, 4),
                    "ok": v["before"] == "pot" and p >= 0.9}
    return {"anchor": None, "before": None, "after": None, "p_mug": None, "ok": False}
