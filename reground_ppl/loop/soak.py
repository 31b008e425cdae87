r"""The soak benchmark: long sessions of random pick / put instructions, do the anchors hold?

One seeded table (:func:`~reground_ppl.perception.sim.random_scene`, 8 objects by default) is
built once (:func:`~.session.build_loop`) and told ``instructions`` instructions in a row through
:meth:`~.loop.ClosedLoop.tell`, each written from the simulator's truth at that moment
(:func:`soak_instruction`): "pick up the X" while the hand is empty, "put it REL the Y" while it
holds something, X and Y named by a category no other object on the table has (else by colour and
category). Nothing the loop does reads the truth; the benchmark reads it after every instruction
to score the anchors.

After every instruction, for every object **standing on the table** (its frame within
``[OFF_TABLE, LIFTED]`` of the table top: not held, not knocked over or off) that perception has
seen at least once — in view now or not — its anchor is the one its largest percept was assigned to in the last frame, or, when no
percept shows it (occluded, merged), the anchor it had before if that is still alive. An
**object-step is anchored** when that anchor exists, lies within ``radius`` (3 cm, in 3-D) of the
object's true centre and lists the true category among its top two labels. Figures:

- ``anchored``: the share of anchored object-steps (target ≥ 98 %);
- ``lost_for_good``: objects standing on the table at the end of a session whose anchor was
  retired while they stood there and that no anchor tracks at the end (target 0);
- ``retired_present``: anchors retired while their object stood on the table (re-acquired or not);
- ``id_switches``: an object's anchor changing from one live anchor to another (a change after a
  retirement is counted in ``retired_present``);
- ``duplicates``: object-steps where a second live anchor lies within ``radius`` of the object and
  is not another object's anchor (one object, two anchors);
- ``phantoms``: anchor-steps of live anchors, not held, with no object on the table within
  ``2 · radius`` (an anchor kept for an object that is not there);
- ``never_seen``: object-steps of objects hidden from the camera since the start (table 7's duck
  behind a jar): no anchor was ever there to keep, so they are not object-steps;
- ``knocked``: objects no longer standing on the table (a physics outcome, not the anchors');
- ``unanchored_objects``: each object ever unanchored, with its count of unanchored object-steps and
  the first and last instruction's reason (the anchor's distance, labels, or the object's pixels
  in view and the percept they went to), so that a failure class is read off the rows;
- memory: the process's resident set size when the table is built, after the first instruction
  (which loads spaCy, the reasoning and the planner) and at the end (MB); ``rss_mb_growth_max`` is
  the largest growth from the first instruction to the end; and seconds per instruction, wall
  and the process's CPU time (on a shared machine the wall seconds measure the load too).

``reground bench soak [--tables 10] [--first 0] [--instructions 100] [--seed 0] [--objects 8]
[--workers 1] [--out DIR] [--json]``; a long run goes in chunks (``--tables 1 --first K``, one
folder each) that ``--merge`` joins (:func:`merge_soak`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError
from .tasks import LIFTED, OFF_TABLE, PLACE_RELATIONS

__all__ = ["soak_instruction", "soak_table", "run_soak", "summarise_soak", "merge_soak", "SoakTally", "RADIUS",
           "check_soak_args", "table_figures"]

RADIUS = 0.03  # m: an anchor this close to its object's true centre is where the object is


def _rss_mb() -> float:
    """The process's resident set size now (MB; Linux ``/proc``, else the peak from ``resource``)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _name(obj, others) -> str | None:
    """The shortest description naming ``obj`` alone among ``others``: its category, else colour
    and category (``None`` when neither is unique)."""
    same = [o for o in others if o.id != obj.id and o.category == obj.category]
    if not same:
        return f"the {obj.category}"
    if all(o.color != obj.color for o in same):
        return f"the {obj.color} {obj.category}"
    return None


def soak_instruction(rng: np.random.Generator, standing: list, holding: bool) -> str | None:
    """One random instruction from the truth: a pick of a nameable standing object while the hand
    is empty, else "put it REL Y" for a nameable reference; ``None`` when nothing can be named."""
    order = [standing[int(k)] for k in rng.permutation(len(standing))]
    for obj in order:
        desc = _name(obj, standing)
        if desc is None:
            continue
        if not holding:
            return f"pick up {desc}"
        rel = str(rng.choice(list(PLACE_RELATIONS)))
        return f"put it {rel} {desc}"
    return None


@dataclass
class SoakTally:
    """Counts over one session (or many: :meth:`add`)."""

    object_steps: int = 0
    anchored: int = 0
    far: int = 0  # not anchored because the anchor is over ``radius`` away (or absent)
    wrong_label: int = 0  # near enough, but the true category not in the top two
    no_anchor: int = 0
    never_seen: int = 0  # object-steps of objects hidden since the start (not counted in object_steps)
    id_switches: int = 0
    duplicates: int = 0
    phantoms: int = 0
    retired_present: int = 0
    lost_for_good: int = 0
    knocked: int = 0
    instructions: int = 0
    executed: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0  # the process's CPU time over the instructions (a shared machine's load aside)
    first_unanchored: list = field(default_factory=list)  # (table, instruction k, category, reason)
    first_switches: list = field(default_factory=list)  # (table, instruction k, category, anchor before, after)
    # one entry an object ever unanchored: (table, category, object-steps unanchored, first k, its reason, last k, its reason)
    unanchored_objects: list = field(default_factory=list)

    def add(self, other: "SoakTally") -> None:
        """Add ``other``'s counts into this tally, field by field (sessions summed into a run)."""
        for k in self.__dataclass_fields__:
            v = getattr(other, k)
            setattr(self, k, getattr(self, k) + v)


def _standing(loop) -> dict[str, object]:
    """Truth objects whose frame stands on the table top (evaluation only)."""
    out = {}
    for t in loop.world.truth():
        z = loop.world.pose4(t.id)[2]
        if OFF_TABLE <= z <= LIFTED:
            out[t.id] = t
    return out


def _unseen(loop, oid: str) -> str:
    """Evaluation only: why the last frame's percepts do not show object ``oid`` — its visible
    pixels, and the percept holding most of them (its anchor and the object's share of it)."""
    frame = loop.last_frame
    if frame is None:
        return ""
    k = next((i for i, o in enumerate(frame.objects) if o.id == oid), None)
    if k is None:
        return ""
    mine = frame.truth == k
    n = int(mine.sum())
    if n == 0:
        return " (not in view)"
    best, share, owner = 0, 0.0, None
    for o, aid in zip(loop.last_observations, loop.last_step.assignment if loop.last_step else []):
        inside = int((mine & o.mask).sum())
        if inside > best:
            best, share, owner = inside, inside / max(int(o.mask.sum()), 1), aid
    if owner is None:
        return f" ({n} px in view, in no percept)"
    return f" ({n} px in view, {best} of them in {owner}'s percept, {100 * share:.0f} % of it)"


def _phantoms(loop, radius: float) -> int:
    """Live anchors, not held, with no object on the table (standing or knocked over) within
    ``2 · radius`` on the table plane: anchors kept for an object that is not there."""
    objects = [np.asarray(t.position[:2]) for t in loop.world.truth() if loop.world.pose4(t.id)[2] >= OFF_TABLE]
    return sum(1 for aid, a in loop.anchoring.anchors.items() if aid != loop.held
               and all(float(np.linalg.norm(a.position[:2] - p)) > 2 * radius for p in objects))


def soak_table(table_seed: int, instructions: int, objects: int = 8, radius: float = RADIUS,
               progress=None) -> dict:
    """One session: the table ``random_scene(table_seed, objects)``, ``instructions`` instructions.
    Returns a row: the :class:`SoakTally` as a dict plus memory and per-instruction anchored shares."""
    from ..perception.sim import random_scene
    from .bench import truth_matching
    from .session import build_loop

    loop = build_loop(random_scene(table_seed, objects), noise_seed=table_seed, seed=table_seed)
    rss0 = rss_warm = _rss_mb()  # after the models and the world are loaded
    rng = np.random.default_rng([int(table_seed), 211])
    ty = SoakTally()
    try:
        assoc: dict[str, str | None] = dict(truth_matching(loop))
        acquired: set[str] = set(assoc)  # objects perception has seen (an anchor to keep)
        lost: set[str] = set()
        misses: dict[str, list] = {}  # object id → its unanchored_objects entry
        per_step = []
        start, cpu0 = time.perf_counter(), time.process_time()
        for k in range(instructions):
            standing = _standing(loop)
            text = soak_instruction(rng, list(standing.values()), loop.held is not None)
            if text is None:
                break
            report = loop.tell(text)
            if k == 0:
                rss_warm = _rss_mb()  # spaCy, the reasoning and the planner load on the first instruction
            ty.instructions += 1
            ty.executed += int(report.moved)
            standing = _standing(loop)
            alive = loop.anchoring.anchors
            seen = truth_matching(loop)
            retired = set(loop.anchoring.retired)
            ok = counted = 0
            for oid, t in standing.items():
                before = assoc.get(oid)
                now = seen.get(oid) or (before if before in alive else None)
                if oid not in acquired and now is None:
                    ty.never_seen += 1  # hidden since the start: no anchor was ever there to keep
                    continue
                acquired.add(oid)
                counted += 1
                if before is not None and before in retired and oid not in lost:
                    ty.retired_present += 1
                    lost.add(oid)
                if before is not None and now is not None and now != before and before in alive:
                    ty.id_switches += 1
                    if len(ty.first_switches) < 10:
                        ty.first_switches.append((table_seed, k + 1, t.category, before, now))
                assoc[oid] = now
                ty.object_steps += 1
                good = False
                if now is None:
                    ty.no_anchor += 1
                    reason = "no anchor" + _unseen(loop, oid)
                else:
                    a = alive[now]
                    d = float(np.linalg.norm(a.position - np.asarray(t.position)))
                    top2 = a.labels(2)
                    if d > radius:
                        ty.far += 1
                        reason = f"{now} {100 * d:.1f} cm away" + (_unseen(loop, oid) if oid not in seen else "")
                    elif t.category not in top2:
                        ty.wrong_label += 1
                        reason = f"{now} labelled {'/'.join(top2)}"
                    else:
                        good = True
                if good:
                    ok += 1
                else:
                    if len(ty.first_unanchored) < 10:
                        ty.first_unanchored.append((table_seed, k + 1, t.category, reason))
                    m = misses.setdefault(oid, [table_seed, t.category, 0, k + 1, reason, k + 1, reason])
                    m[2] += 1
                    m[5:] = [k + 1, reason]
                mine = {assoc.get(o) for o in standing}
                ty.duplicates += sum(1 for aid, a in alive.items() if aid != now and aid not in mine
                                     and float(np.linalg.norm(a.position - np.asarray(t.position))) <= radius)
            ty.anchored += ok
            ty.phantoms += _phantoms(loop, radius)
            per_step.append(ok / max(counted, 1))
            if progress is not None:
                progress(table_seed, k + 1, instructions)
        ty.unanchored_objects = sorted(misses.values(), key=lambda m: -m[2])
        ty.seconds = time.perf_counter() - start
        ty.cpu_seconds = time.process_time() - cpu0
        standing = _standing(loop)
        ty.knocked = objects - len(standing)
        ty.lost_for_good = sum(1 for oid in lost if oid in standing and assoc.get(oid) is None)
        rss1 = _rss_mb()
    finally:
        loop.close()
    row = {k: getattr(ty, k) for k in SoakTally.__dataclass_fields__}
    row.update({"table_seed": table_seed, "objects": objects, "rss_mb_start": round(rss0, 1),
                "rss_mb_after_first": round(rss_warm, 1), "rss_mb_end": round(rss1, 1),
                "anchored_by_step": [round(v, 4) for v in per_step]})
    return row


def check_soak_args(tables: int, instructions: int, objects: int, workers: int, first: int = 0) -> None:
    """Bad sizes → :class:`SimulationError` (the CLI's ``error:`` line, exit 2)."""
    if not 1 <= int(tables) <= 1000:
        raise SimulationError(f"tables: {tables} is outside 1..1000")
    if not 0 <= int(first) <= 999 or int(first) + int(tables) > 1000:
        raise SimulationError(f"first: {first} is outside 0..{1000 - int(tables)} (a run seed has tables 0..999)")
    if not 1 <= int(instructions) <= 10000:
        raise SimulationError(f"instructions: {instructions} is outside 1..10000")
    if not 2 <= int(objects) <= 10:
        raise SimulationError(f"objects: {objects} is outside 2..10 (the scenes hold at most 10)")
    if not 1 <= int(workers) <= 64:
        raise SimulationError(f"workers: {workers} is outside 1..64")


def _worker(args) -> dict:
    import torch

    torch.set_num_threads(1)
    return soak_table(*args)


def run_soak(tables: int = 10, instructions: int = 100, seed: int = 0, objects: int = 8, workers: int = 1,
             progress=None, first: int = 0, done=None) -> list[dict]:
    """Rows of :func:`soak_table` for tables ``seed·1000 + k``, ``first ≤ k < first + tables``
    (``workers`` processes; each row depends only on its table seed, so the rows do not depend on
    ``workers`` or on how a run is cut into chunks). ``done(row)`` is called as each table
    finishes (with one worker): a long run keeps the tables it finished."""
    check_soak_args(tables, instructions, objects, workers, first)
    jobs = [(int(seed) * 1000 + k, int(instructions), int(objects)) for k in range(int(first), int(first) + int(tables))]
    if workers == 1:
        rows = []
        for job in jobs:
            rows.append(soak_table(*job, progress=progress))
            if done is not None:
                done(rows[-1])
        return rows
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(int(workers)) as pool:
        return list(pool.map(_worker, jobs, chunksize=1))


def summarise_soak(rows: list[dict], wall_seconds: float | None = None) -> dict:
    """The figures over all sessions (module docstring)."""
    total = SoakTally()
    for r in rows:
        total.add(SoakTally(**{k: r[k] for k in SoakTally.__dataclass_fields__ if k in r}))
    steps = max(total.object_steps, 1)
    return {
        "tables": len(rows), "instructions": total.instructions, "executed": total.executed,
        "object_steps": total.object_steps, "anchored": total.anchored / steps,
        **_shares(total.far, total.wrong_label, total.no_anchor, total.object_steps),
        "anchored_count": total.anchored, "far": total.far, "wrong_label": total.wrong_label,
        "no_anchor": total.no_anchor, "never_seen": total.never_seen, "id_switches": total.id_switches, "duplicates": total.duplicates,
        "phantoms": total.phantoms,
        "retired_present": total.retired_present, "lost_for_good": total.lost_for_good, "knocked": total.knocked,
        "seconds_per_instruction": total.seconds / max(total.instructions, 1),
        "cpu_seconds_per_instruction": total.cpu_seconds / max(total.instructions, 1)
        if all("cpu_seconds" in r for r in rows) else None,  # rows written before it was measured: none
        "rss_mb_max": max((r["rss_mb_end"] for r in rows), default=None),
        "rss_mb_growth_max": max((r["rss_mb_end"] - r.get("rss_mb_after_first", r["rss_mb_start"]) for r in rows),
                                 default=None),
        "worst_table": min(rows, key=lambda r: r["anchored"] / max(r["object_steps"], 1))["table_seed"] if rows else None,
        "first_unanchored": [list(x) for x in total.first_unanchored[:10]],
        "first_switches": [list(x) for x in total.first_switches[:10]],
        "unanchored_objects": sorted((list(x) for x in total.unanchored_objects), key=lambda m: -m[2]),
        "wall_seconds": None if wall_seconds is None else round(wall_seconds, 1),
        "radius_m": RADIUS,
        "per_table": [table_figures(r) for r in rows],
    }


def merge_soak(dirs: list[str]) -> tuple[list[dict], dict]:
    """The rows and summary of one run from the result folders of its chunks (``rows.json`` and
    ``summary.json`` each): rows in table order, wall seconds summed, each chunk listed. Chunks
    must share the run seed, the instructions and the objects, and must not overlap."""
    from .chunks import merge_chunks

    same = ("seed", "instructions_per_table", "objects")
    rows, chunks = merge_chunks(
        dirs, "bench soak", "soak rows",
        ("table_seed", "object_steps", "anchored", "instructions", "seconds", "lost_for_good", "id_switches",
         "retired_present", "rss_mb_start", "rss_mb_end"),
        ("seed", "first", "tables", "instructions_per_table", "objects", "wall_seconds"),
        {k: f"the chunks differ in {k} ({{values}})" for k in same},
        lambda r: r["table_seed"], lambda t: f"table {t}", lambda r: r["table_seed"])
    summary = summarise_soak(rows, sum(float(c["wall_seconds"] or 0.0) for c in chunks))
    summary.update({k: chunks[0][k] for k in same} if chunks else {})
    summary["chunks"] = chunks
    return rows, summary


def _shares(far: int, wrong_label: int, no_anchor: int, steps: int) -> dict:
    """The two halves of ``anchored``: the share of object-steps whose anchor lies within the radius
    (``within_radius``), and of those the share listing the true category in its top two labels
    (``label_top2_within``; the label of an anchor farther away is not scored)."""
    within = steps - far - no_anchor
    return {"within_radius": within / max(steps, 1), "label_top2_within": (within - wrong_label) / max(within, 1)}


def table_figures(row: dict) -> dict:
    """One session's figures (a row of the per-table table): anchored share and its two halves
    (:func:`_shares`), lost for good, ID switches, knocked over or off, memory after the first
    instruction and at the end, seconds per instruction."""
    return {"table_seed": row["table_seed"], "instructions": row["instructions"], "executed": row["executed"],
            "object_steps": row["object_steps"], "anchored": row["anchored"] / max(row["object_steps"], 1),
            **_shares(row["far"], row["wrong_label"], row["no_anchor"], row["object_steps"]),
            "knocked": row["knocked"], "phantoms": row["phantoms"], "lost_for_good": row["lost_for_good"],
            "id_switches": row["id_switches"], "retired_present": row["retired_present"],
            "rss_mb_start": row.get("rss_mb_after_first", row["rss_mb_start"]), "rss_mb_end": row["rss_mb_end"],
            "seconds_per_instruction": row["seconds"] / max(row["instructions"], 1),
            "cpu_seconds_per_instruction": row["cpu_seconds"] / max(row["instructions"], 1) if "cpu_seconds" in row
            else None}
