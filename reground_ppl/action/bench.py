"""The action stage's figures (``reground bench action``): grasps, transfers, placements, IK, FK.

**Trials.** Trial ``k`` (seed ``S + k``) puts an object of category ``CATEGORIES[k mod 18]`` (random
size, position and yaw) on the table with two other random objects, lets it settle, and perceives
the table (segmentation of a rendered RGB-D frame: each anchor's position is its percept's, its
label the true category, as a perfect classifier would give). The robot picks the target anchor and
places it at a random free spot at least 15 cm away. Grasp success is the pick holding the object;
*held after transfer* is the share of grasped objects still in the fingers above the place spot;
placement error is the distance between the resting position (simulator truth) and the commanded
spot. Failures are counted by reason and category. Times are CPU seconds of this process
(``time.process_time``) as well as wall seconds: the machine's two cores are shared.

**IK.** 1,000 random top-down targets (x, y in the workspace, z ∈ [1.5, 30] cm, yaw in
[−π/2, π/2): a parallel gripper's yaw is defined modulo a half turn). A target
is *reachable* when the default solver or an exhaustive one (40 restarts × 400 iterations) reaches
it; IK success is the default solver's share of the reachable ones. **FK.** 200 random joint
configurations (fingers included): the largest distance between pinocchio's and pybullet's link
frames. **Reach.** The share of a 2 cm grid over the workspace at table height (grasp frame 1.5 cm
above the table) that a top-down grasp reaches at some yaw, straight down
(``reach_fraction_vertical``) and leaning at most 0.1 rad (``reach_fraction``: the robot's grasps).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..anchoring.scene import Anchor
from ..frame import DEFAULT_WORKSPACE
from ..perception.attributes import geometry
from ..perception.segment import segment
from ..perception.sim import CATALOGUE, CATEGORIES, World, _place, make_object, p
from .arm import PANDA_URDF, ArmKinematics, top_down
from .robot import ArmConfig, Robot

__all__ = ["run_trials", "ik_figures", "fk_error", "reach_fraction", "action_bench"]


def _perceived_anchors(world: World, seed: int) -> list[tuple[Anchor, str]]:
    """Anchors from the rendered table (positions from percepts), paired with the truth id."""
    frame = world.render()
    percepts, _, _ = segment(frame.rgb, frame.depth, world.camera, seed=seed)
    out = []
    for k, pc in enumerate(percepts):
        g = geometry(pc.points)
        ids, counts = np.unique(frame.truth[pc.mask], return_counts=True)
        idx = int(ids[np.argmax(counts)])
        if idx < 0:
            continue
        t = frame.objects[idx]
        pos = tuple(float(np.clip(v, lo, hi)) for v, lo, hi in zip(g.position, DEFAULT_WORKSPACE.lo, DEFAULT_WORKSPACE.hi))
        out.append((Anchor(f"{t.category}-{k + 1}", pos, {t.category: 1.0}, shape=CATALOGUE[t.category].shape), t.id))
    return out


def run_trials(n: int, seed: int = 0, progress=None, only=None) -> dict:
    """``n`` trials from ``seed`` (or, with ``only``, just the trials ``k`` in it: a subset to rerun
    by index). ``records`` holds each trial's index, category, failure reason and grasp kind."""
    grasped = held = 0
    records = []
    errors, walls, cpus, sims, failures, per_cat = [], [], [], [], {}, {}
    attempts = 0
    for k in range(n):
        if only is not None and k not in only:
            continue
        cat = CATEGORIES[k % len(CATEGORIES)]
        rng = np.random.default_rng([seed, k, 9])
        target = make_object("sim-1", cat, rng)
        placed = []
        t = _place(target, placed, rng)
        placed.append(t)
        for j in range(2):
            o = _place(make_object(f"sim-{j + 2}", str(rng.choice(CATEGORIES)), rng), placed, rng)
            if o is not None:
                placed.append(o)
        rec = per_cat.setdefault(cat, {"trials": 0, "grasped": 0, "failures": {}})
        rec["trials"] += 1
        with World(noise_seed=seed + k) as world:
            for o in placed:
                world.add(o)
            world.settle()
            anchors = _perceived_anchors(world, seed + k)
            mine = [a for a, tid in anchors if tid == "sim-1"]
            others = [a for a, tid in anchors if tid != "sim-1"]
            robot = Robot(world, ArmConfig(), seed=seed + k)
            reason = None
            kind = None
            place: dict = {}
            t0, c0 = time.perf_counter(), time.process_time()
            if not mine:
                reason = "missed"
            else:
                res = robot.pick(mine[0], others)
                kind = res.detail.get("grasp", {}).get("kind")
                attempts += 1
                if res.executed and res.detail.get("object") == "sim-1":
                    grasped += 1
                    rec["grasped"] += 1
                    # a free spot at least 15 cm away
                    spot = None
                    for _ in range(200):
                        x, y = rng.uniform(0.1, 0.7), rng.uniform(-0.3, 0.3)
                        far = math.hypot(x - placed[0].x, y - placed[0].y) >= 0.15
                        if far and all(math.hypot(x - o.x, y - o.y) > o.radius + target.radius + 0.03 for o in placed[1:]):
                            spot = (x, y)
                            break
                    res2 = robot.place((spot[0], spot[1], 0.0), others)
                    if res2.reason == "slipped":
                        reason = "slipped"
                    else:
                        held += 1
                        if res2.executed:
                            x, y, _, _ = world.pose4("sim-1")
                            errors.append(math.hypot(x - spot[0], y - spot[1]))
                            place = {"error_m": round(errors[-1], 4), "tilt": round(world.tilt("sim-1"), 3)}
                            # the free spot the robot chose (its footprint spaced from the others')
                            s = res2.detail.get("spot")
                            if s is not None:
                                place["spot_moved_m"] = round(math.hypot(s[0] - spot[0], s[1] - spot[1]), 4)
                                place["spot_error_m"] = round(math.hypot(x - s[0], y - s[1]), 4)
                            walls.append(time.perf_counter() - t0)
                            cpus.append(time.process_time() - c0)
                            sims.append(res.seconds_simulated + res2.seconds_simulated)
                        else:
                            reason = f"place {res2.reason}"
                else:
                    reason = res.reason or "missed"
            robot.close()
        if reason is not None:
            failures[reason] = failures.get(reason, 0) + 1
            rec["failures"][reason] = rec["failures"].get(reason, 0) + 1
        records.append({"trial": k, "category": cat, "reason": reason, "grasp": kind, **place})
        if progress:
            progress(k, cat, reason)
    graspable = sum(1 for c in per_cat.values() for _ in range(c["trials"])) - failures.get("too wide", 0)
    err = np.asarray(errors) if errors else np.array([float("nan")])
    n = len(records)
    return {
        "trials": n,
        "graspable_trials": graspable,
        "grasp_success": grasped / max(graspable, 1),
        "held_after_transfer": held / max(grasped, 1),
        "place_error_median_m": float(np.median(err)),
        "place_error_p95_m": float(np.percentile(err, 95)),
        "pick_and_place_wall_s_median": float(np.median(walls)) if walls else None,
        "pick_and_place_cpu_s_median": float(np.median(cpus)) if cpus else None,
        "pick_and_place_simulated_s_median": float(np.median(sims)) if sims else None,
        "failures": failures,
        "per_category": per_cat,
        "records": records,
    }


def ik_figures(n: int = 1000, seed: int = 0, config: ArmConfig = ArmConfig()) -> dict:
    """IK on ``n`` random top-down targets in the workspace: the share solved among the reachable ones, and
    the CPU time per solve (median, p95)."""
    k = ArmKinematics(config.base_position, config.base_yaw, config.inverted, np.array(config.comfort))
    rng = np.random.default_rng(seed)
    ws = DEFAULT_WORKSPACE
    ok = extra = 0
    times = []
    for _ in range(n):
        pos = (rng.uniform(*ws.x), rng.uniform(*ws.y), rng.uniform(0.015, 0.30))
        # a parallel gripper's yaw is defined modulo a half turn
        T = top_down(pos, rng.uniform(-math.pi / 2, math.pi / 2))
        t0 = time.process_time()  # CPU time: the 2 cores are shared, wall time measures the neighbours
        res = k.ik(T)
        times.append(time.process_time() - t0)
        if res.reachable:
            ok += 1
        elif k.ik(T, restarts=40, iterations=400, seed=1).reachable:
            extra += 1
    return {"ik_targets": n, "ik_reachable": ok + extra, "ik_success": ok / max(ok + extra, 1),
            "ik_median_ms": 1000 * float(np.median(times)), "ik_p95_ms": 1000 * float(np.percentile(times, 95))}


def fk_error(n: int = 200, seed: int = 0, config: ArmConfig = ArmConfig()) -> dict:
    """The largest difference between pinocchio's forward kinematics and pybullet's link frames over ``n``
    random configurations (metres and radians)."""
    import pinocchio as pin

    k = ArmKinematics(config.base_position, config.base_yaw, config.inverted)
    c = p.connect(p.DIRECT)
    try:
        q = pin.Quaternion(k.base.rotation)
        body = p.loadURDF(PANDA_URDF, list(config.base_position), [q.x, q.y, q.z, q.w], useFixedBase=True,
                          physicsClientId=c)
        names = {p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j for j in range(p.getNumJoints(body, physicsClientId=c))}
        rng = np.random.default_rng(seed)
        pos_err = rot_err = 0.0
        for _ in range(n):
            qa = rng.uniform(k.lower, k.upper)
            f = rng.uniform(0.0, 0.04, 2)
            for j in range(7):
                p.resetJointState(body, j, float(qa[j]), physicsClientId=c)
            p.resetJointState(body, 9, float(f[0]), physicsClientId=c)
            p.resetJointState(body, 10, float(f[1]), physicsClientId=c)
            frames = k.frames(qa, f)
            for name, j in names.items():
                ls = p.getLinkState(body, j, computeForwardKinematics=1, physicsClientId=c)
                M = frames[name]
                pos_err = max(pos_err, float(np.linalg.norm(np.asarray(ls[4]) - M.translation)))
                R = np.asarray(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
                rot_err = max(rot_err, float(np.linalg.norm(pin.log3(R.T @ M.rotation))))
    finally:
        p.disconnect(physicsClientId=c)
    return {"fk_configurations": n, "fk_max_error": pos_err, "fk_max_rotation_error": rot_err}


def reach_fraction(step: float = 0.02, z: float = 0.015, config: ArmConfig = ArmConfig()) -> dict:
    """The share of the grid a straight-down grasp reaches at yaw 0 or π/2, and the share it
    reaches when the hand may lean up to 0.1 rad about its closing direction (as
    :meth:`~.robot.Robot.pick` does where straight down is out of reach), at yaws 0, π/4, π/2, 3π/4."""
    k = ArmKinematics(config.base_position, config.base_yaw, config.inverted, np.array(config.comfort))
    ws = DEFAULT_WORKSPACE
    xs = np.arange(ws.x[0], ws.x[1] + 1e-9, step)
    ys = np.arange(ws.y[0], ws.y[1] + 1e-9, step)
    missed, leaning = [], []
    for x in xs:
        for y in ys:
            if not any(k.ik(top_down((x, y, z), a), restarts=6).reachable for a in (0.0, math.pi / 2)):
                missed.append([round(float(x), 3), round(float(y), 3)])
                if not any(k.ik(top_down((x, y, z), a, t), restarts=6).reachable
                           for t in (0.1, -0.1) for a in np.arange(4) * math.pi / 4):
                    leaning.append(missed[-1])
    n = len(xs) * len(ys)
    return {"reach_points": n, "reach_fraction": 1 - len(leaning) / n, "reach_fraction_vertical": 1 - len(missed) / n,
            "reach_lean_rad": 0.1, "unreachable_points": leaning, "unreachable_points_vertical": missed}


def action_bench(trials: int = 300, seed: int = 0, reach: bool = False, progress=None) -> dict:
    """The arm's benchmark (``reground bench action``): ``trials`` seeded pick-and-place trials, the IK and FK
    figures and, with ``reach``, the reachable share of the workspace."""
    out = run_trials(trials, seed, progress)
    out.update(ik_figures(1000, seed))
    out.update(fk_error(200, seed))
    if reach:
        out.update(reach_fraction())
    out["seed"] = seed
    return out
