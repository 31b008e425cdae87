"""The closed loop's recoveries: retry a missed grasp from a fresh look, another spot for
a refused place, put the held object down rather than hold it in the air, and what the robot's own
perception says was disturbed. The plans are :mod:`reground_ppl.action.recover`'s; this module
executes them on a :class:`~.loop.ClosedLoop` (its robot, its anchoring system) and records every
attempt in the action's JSON (additive fields: ``attempts``, ``disturbed``, ``put_down``).

Nothing here reads the simulator's truth.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..action.interface import grasp_kind
from ..action.place import Disc
from ..action.recover import (MAX_PICK_ATTEMPTS, PUT_DOWN_BUDGET, RECOVERY_BUDGET, RECOVERY_EDGE, TRY_BUDGET,
                              place_alternatives, put_down_points)

__all__ = ["retry_pick", "place_elsewhere", "put_down", "disturbed", "fingers_empty", "seen_at_spot", "MOVED_SEEN",
           "SEEN_AT"]

MOVED_SEEN = 0.03  # m: an anchor that moved farther than this while the arm acted was disturbed


def disturbed(before: dict, scene, exclude) -> list[str]:
    """The anchors of ``before`` (id → position) other than ``exclude`` that the scene now has more
    than :data:`MOVED_SEEN` away, or no longer has."""
    now = {a.id: a.position for a in scene.anchors}
    out = []
    for aid, p in before.items():
        if aid in exclude:
            continue
        q = now.get(aid)
        if q is None or math.hypot(q[0] - p[0], q[1] - p[1]) > MOVED_SEEN:
            out.append(aid)
    return sorted(out)


def _brief(rec: dict) -> dict:
    return {k: rec.get(k) for k in ("executed", "reason", "seconds_simulated")} | \
        {k: rec["detail"][k] for k in ("why", "spot", "grasp", "planning") if k in rec.get("detail", {})}


def _spent(res) -> int:
    return int(res.detail.get("planning", {}).get("ik_iterations", 0))


def retry_pick(loop, aid: str, anchors: dict, first: dict, record) -> dict:
    """After a missed grasp of ``aid``: park, perceive again (the tracker re-acquires the object
    where it now is), stop if an other anchor moved (the miss disturbed it: reported, no second
    sweep), else pick again from the fresh position — at most :data:`MAX_PICK_ATTEMPTS` tries in
    all. ``record(res)`` makes an action's row; the last try's row is returned, every try listed
    under ``attempts``."""
    attempts = [_brief(first)]
    last = first
    before = {i: a.position for i, a in anchors.items() if i != aid}
    while len(attempts) < MAX_PICK_ATTEMPTS and not loop.robot.holding and last.get("reason") == "missed":
        if loop._unparked:
            loop._park()
        loop._still()
        loop.perceive()
        scene = loop.perceived_scene()
        moved = disturbed(before, scene, {aid})
        fresh = {a.id: a for a in scene.anchors}
        if moved:
            last = dict(last, reason="disturbed", disturbed=moved)
            attempts[-1]["disturbed"] = moved
            break
        if aid not in fresh:
            last = dict(last, reason="missed", lost=True)
            attempts[-1]["lost"] = True
            break
        # the decision's beliefs (its label plans the grasp), the object's position as now seen
        anchor = replace(anchors[aid], position=fresh[aid].position)
        others = [replace(a, position=fresh[i].position) if i in fresh else a
                  for i, a in anchors.items() if i != aid and i != loop.held]
        res = loop.robot.pick(anchor, others, missed=grasp_kind(last.get("detail", {})))
        loop.t += float(res.seconds_simulated)
        loop._unparked = True
        if loop.robot.holding:
            loop._took(aid, anchor)
        last = record(res, aid)
        attempts.append(_brief(last))
    out = dict(last)
    out["attempts"] = attempts
    return out


def place_elsewhere(loop, aid: str, step: dict, anchors: dict, first: dict, record) -> dict:
    """A refused place (``blocked``, ``unreachable``) tried at other commanded points that keep
    the relation (:func:`~reground_ppl.action.recover.place_alternatives`) until one is done —
    each try's search within :data:`~reground_ppl.action.recover.TRY_BUDGET` IK iterations, all
    of them within :data:`~reground_ppl.action.recover.RECOVERY_BUDGET` (``budget_spent`` on
    the row when it ran out), the object's footprint allowed up to
    :data:`~reground_ppl.action.recover.RECOVERY_EDGE` past the workspace's edge."""
    ref = anchors.get(step.get("reference"))
    rdisc = Disc(float(ref.position[0]), float(ref.position[1]), 0.04) if ref is not None else None
    plan = place_alternatives(step["position"], step.get("relation"), rdisc)
    attempts = [_brief(first) | {"position": [round(float(v), 4) for v in step["position"]], "try": "commanded"}]
    last = first
    # the commanded point again with the hand's quarter turns, then the other points with all yaws
    points = [(tuple(step["position"]), "other yaws")] + list(zip(plan.points, plan.why))
    left = RECOVERY_BUDGET
    for point, why in points:
        if not loop.robot.holding:
            break
        if left <= 0:
            last = dict(last, budget_spent=True)
            break
        res = loop.robot.place(point, loop._others(anchors, aid), relation=step.get("relation"), reference=ref,
                               any_yaw=True, budget=min(TRY_BUDGET, left), edge=RECOVERY_EDGE)
        left -= _spent(res)
        loop.t += float(res.seconds_simulated)
        loop._released(aid, res, point, anchors)
        last = record(res, aid)
        attempts.append(_brief(last) | {"position": [round(float(v), 4) for v in point], "try": why})
        if res.executed or res.reason not in ("blocked", "unreachable"):
            break
    out = dict(last)
    out["attempts"] = attempts
    return out


def put_down(loop, aid: str, anchors: dict, why: str, record) -> dict:
    """Put the held ``aid`` down (not kept in the air): back where it was picked up, else at the
    free spot nearest that (:func:`~reground_ppl.action.recover.put_down_points`), each point's
    search within :data:`~reground_ppl.action.recover.TRY_BUDGET` IK iterations, all within
    :data:`~reground_ppl.action.recover.PUT_DOWN_BUDGET`. The row says what was done and why
    (``put_down``: where; ``reason``: why it was not placed as told)."""
    picked = loop._picked_from.get(aid) or anchors[aid].position
    plan = put_down_points(picked, here=loop.robot.gripper_position())
    tried = []
    if loop._unparked:
        loop._park()
    left = PUT_DOWN_BUDGET
    for point, where in zip(plan.points, plan.why):
        if not loop.robot.holding or left <= 0:
            break
        res = loop.robot.place(point, loop._others(anchors, aid), any_yaw=True, budget=min(TRY_BUDGET, left))
        left -= _spent(res)
        loop.t += float(res.seconds_simulated)
        loop._unparked = True
        loop._released(aid, res, point, anchors)
        tried.append({"where": where, "executed": bool(res.executed), "reason": res.reason,
                      "planning": res.detail.get("planning")})
        if res.executed:
            rec = record(res, aid)
            rec.update({"action": "put_down", "reason": why, "put_down": where, "attempts": tried,
                        "said": f"I put it down {'where I picked it up' if where == 'picked from' else 'at a free spot'}"
                                f" because {why}."})
            return rec
        if res.reason == "slipped":
            break
    return {"action": "put_down", "anchor": aid, "executed": False, "reason": why, "attempts": tried,
            "seconds_simulated": 0.0, "said": f"I could not put it down anywhere ({why}); I am still holding it."
            if loop.robot.holding else f"It slipped from the fingers ({why})."}


SEEN_AT = 0.05  # m: a placed object's anchor re-acquired this near the spot confirms the place


def fingers_empty(loop, aid: str, rec: dict) -> dict:
    """A place is done only when the fingers, open, touch nothing: one that still feels the object
    after the retreat carries it (a mug hanging on a finger) — the row says so and ``held`` stays."""
    touching = loop.robot._touching()
    rec.setdefault("sensed", {})["fingers_empty"] = not loop.robot.holding and not touching
    if touching:
        rec.update(executed=False, reason="still in the fingers")
        loop.held = aid
    return rec


def seen_at_spot(loop, records: list[dict]) -> None:
    """After the next perception: each done place's object is perceived at its spot (its anchor
    matched to a percept in the last frame, within :data:`SEEN_AT`), else the place is not done."""
    step = loop.last_step
    matched = set(step.assignment) if step is not None else set()
    for rec in records:
        if rec.get("action") not in ("place", "put_down") or not rec.get("executed"):
            continue
        spot = rec.get("detail", {}).get("spot")
        aid = rec.get("anchor")
        rec_anchor = loop.anchoring.anchors.get(aid)
        if spot is None or rec_anchor is None:
            continue
        x, y = rec_anchor.tracker.kf.x[0], rec_anchor.tracker.kf.x[2]
        seen = aid in matched and math.hypot(x - spot[0], y - spot[1]) <= SEEN_AT
        rec.setdefault("sensed", {})["seen_at_spot"] = bool(seen)
        if not seen:
            rec.update(executed=False, reason="not seen at the spot")
