"""The perception and anchoring benchmark: simulated sequences, CLEAR-MOT-style figures.

Each sequence (:func:`~reground_ppl.perception.sim.random_sequence`) is rendered at 640 × 480 and
perceived once; the anchoring system and a baseline then run on the same observations:

- **anchoring** — this package's system: Kalman prediction and gating, learned match function,
  Hungarian assignment;
- **nearest** — the baseline: each percept greedily takes the nearest anchor within 5 cm of where
  that anchor was last seen (no motion model, no attributes).

Per frame, the ground truth (evaluation only) is every simulated object with ≥ 150 visible pixels;
a percept shows the object covering most of its pixels. Figures: detection recall / precision
(percept IoU ≥ 0.5), classifier top-1 / top-2 per percept, identity switches (an object's anchor
differs from the one it had when last tracked), false acquisitions (a new anchor for an object that
already has a live one, or for no object), misses, false positives, ``MOTA = 1 − (FN + FP +
IDSW) / GT``, identity kept across the carry and across the occlusion, and frames per second of
perception + anchoring.

``python -m reground_ppl.anchoring.bench [--sequences 50] [--frames 24] [--quick] [--out DIR]``
prints the summary as one JSON document on stdout (progress goes to stderr) and writes
``anchoring.csv``, ``summary.json`` and ``anchoring.png`` into ``DIR`` (default: a fresh folder
``anchoring-bench-N``; the recorded figures are ``results/perception/``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RegroundError, SimulationError
from ..resources import fresh_dir
from ..perception.pipeline import Perceiver, perceive_sequence, truth_of
from ..perception.sim import random_sequence
from .system import AnchoringSystem, StepResult

__all__ = ["NearestAnchoring", "run_benchmark", "Tally"]

OUT = None  # the default of run_benchmark: write nothing; main() picks a fresh folder
MIN_VISIBLE = 150
CONFUSABLE = ("mug", "pot", "cup", "can", "ball", "orange")


class NearestAnchoring:
    """Baseline: greedy nearest anchor within ``radius`` of its last position; else a new anchor."""

    def __init__(self, categories, radius: float = 0.05, timeout: float = 3.0):
        self.categories = tuple(categories)
        self.radius = radius
        self.timeout = timeout
        self.anchors: dict[str, tuple[np.ndarray, float]] = {}
        self._n = 0

    def step(self, observations, t: float) -> StepResult:
        """Match one frame's ``observations`` at time ``t`` greedily to the nearest anchor within the gate;
        unmatched ones acquire new anchors."""
        res = StepResult(t, [""] * len(observations))
        pairs = []
        for aid, (pos, _) in self.anchors.items():
            for j, o in enumerate(observations):
                d = float(np.linalg.norm(o.position - pos))
                if d < self.radius:
                    pairs.append((d, aid, j))
        used_a, used_o = set(), set()
        for d, aid, j in sorted(pairs):
            if aid in used_a or j in used_o:
                continue
            used_a.add(aid)
            used_o.add(j)
            self.anchors[aid] = (observations[j].position.copy(), t)
            res.assignment[j] = aid
            res.reacquired.append(aid)
        for j, o in enumerate(observations):
            if j not in used_o:
                self._n += 1
                aid = f"{self.categories[int(np.argmax(o.category))]}-{self._n}"
                self.anchors[aid] = (o.position.copy(), t)
                res.assignment[j] = aid
                res.acquired.append(aid)
        for aid in [a for a, (_, ts) in self.anchors.items() if t - ts > self.timeout]:
            del self.anchors[aid]
            res.retired.append(aid)
        return res


@dataclass
class Tally:
    """CLEAR-MOT-style counts for one system."""

    gt: int = 0
    matches: int = 0
    fn: int = 0
    fp: int = 0
    idsw: int = 0
    false_acq: int = 0
    true_acq: int = 0
    occlusion_kept: int = 0
    occlusion_total: int = 0
    carry_kept: int = 0
    carry_total: int = 0
    seconds: float = 0.0

    def add(self, other: "Tally") -> None:
        """Add ``other``'s counts to this tally, field by field."""
        for k in self.__dataclass_fields__:
            setattr(self, k, getattr(self, k) + getattr(other, k))

    def summary(self) -> dict:
        """The tally's figures: matches, misses, false positives, identity switches, MOTA and the rates."""
        gt = max(self.gt, 1)
        return {
            "gt": self.gt, "matches": self.matches, "misses": self.fn, "false_positives": self.fp,
            "id_switches": self.idsw, "id_switch_rate": self.idsw / max(self.matches, 1),
            "false_acquisitions": self.false_acq, "true_acquisitions": self.true_acq,
            "false_acquisition_rate": self.false_acq / max(self.false_acq + self.true_acq, 1),
            "mota": 1.0 - (self.fn + self.fp + self.idsw) / gt,
            "occlusion_id_kept": self.occlusion_kept / max(self.occlusion_total, 1), "occlusions": self.occlusion_total,
            "carry_id_kept": self.carry_kept / max(self.carry_total, 1), "carries": self.carry_total,
            "anchoring_ms_per_frame": None,
        }


@dataclass
class _Track:
    system: object
    tally: Tally = field(default_factory=Tally)
    last: dict = field(default_factory=dict)  # truth id → anchor id when last tracked
    first_anchor: dict = field(default_factory=dict)
    before: dict = field(default_factory=dict)  # event → anchor id of its object when the event began
    done: set = field(default_factory=set)  # events whose outcome is counted


def _evaluate_frame(track: _Track, result: StepResult, tids: list, visible: set, k: int, events: dict,
                    areas: list[int]) -> None:
    ty = track.tally
    ty.gt += len(visible)
    by_truth: dict[str, list[int]] = {}
    for j, tid in enumerate(tids):
        if tid is None:
            ty.fp += 1
        else:
            by_truth.setdefault(tid, []).append(j)
    alive = set(getattr(track.system, "anchors", {}))
    for j in range(len(tids)):
        aid = result.assignment[j]
        if aid in result.acquired:
            tid = tids[j]
            if tid is None or (tid in track.first_anchor and track.last.get(tid, track.first_anchor[tid]) in alive
                               and track.last.get(tid, track.first_anchor[tid]) != aid):
                ty.false_acq += 1
            else:
                ty.true_acq += 1
            if tid is not None:
                track.first_anchor.setdefault(tid, aid)
    for tid in visible:
        js = by_truth.get(tid, [])
        if not js:
            ty.fn += 1
            continue
        ty.fp += len(js) - 1  # a second percept of one object is a false positive
        aid = result.assignment[max(js, key=lambda j: areas[j])]  # the object is its largest percept
        if tid in track.last and track.last[tid] != aid:
            ty.idsw += 1
        track.last[tid] = aid
        ty.matches += 1
    for event, key, frames in (("occlusion", "occluded", "occlusion_frames"), ("carry", "carried", "carry_frames")):
        obj, (start, end) = events[key], events[frames]
        if k == start and obj in track.last:
            track.before[event] = track.last[obj]
        if (k >= end and event not in track.done and track.before.get(event) is not None
                and obj in visible and obj in by_truth):
            setattr(ty, f"{event}_total", getattr(ty, f"{event}_total") + 1)
            setattr(ty, f"{event}_kept", getattr(ty, f"{event}_kept") + int(track.last[obj] == track.before[event]))
            track.done.add(event)


def _sequence_seeds(seed_base: int, n: int, n_frames: int):
    """The first ``n`` seeds from ``seed_base`` on whose scene has somewhere to carry an object."""
    if not 8 <= n_frames <= 1000:  # checked here: the loop below skips scenes it cannot use
        raise SimulationError(f"frames: {n_frames} is outside 8..1000 (a carry and a 4-7 frame occlusion must fit)")
    if n < 1:
        raise SimulationError(f"sequences: {n}; at least 1")
    out, seed = [], seed_base
    while len(out) < n:
        if seed - seed_base > 100 * n:  # a scene without a clear carry path is rare; never loop forever
            raise SimulationError(f"sequences: found only {len(out)} usable scenes in {seed - seed_base} seeds")
        rng = np.random.default_rng([seed, 3])
        try:
            out.append((seed, random_sequence(seed, int(rng.integers(5, 10)), n_frames)))
        except SimulationError:
            pass
        seed += 1
    return out


def _to_stderr(message: str) -> None:
    """Progress lines: stderr, so that stdout holds only the JSON summary."""
    print(message, file=sys.stderr, flush=True)


def run_benchmark(n_sequences: int = 50, n_frames: int = 24, seed_base: int = 0, out_dir: str | os.PathLike | None = OUT,
                  perceiver: Perceiver | None = None, log=_to_stderr, systems: dict | None = None) -> dict:
    """Run the benchmark; write CSV / JSON / PNG under ``out_dir`` (``None``: write nothing).

    ``systems`` maps a name to a factory ``categories → system`` (default: the anchoring system
    and the nearest-neighbour baseline); every system sees the same observations.
    """
    perceiver = perceiver or Perceiver()
    cats = perceiver.model.categories
    systems = systems or {"anchoring": AnchoringSystem, "nearest": NearestAnchoring}
    totals = {name: Tally() for name in systems}
    det = {"visible": 0, "found": 0, "percepts": 0, "true_percepts": 0}
    cls = {"n": 0, "top1": 0, "top2": 0, "conf_n": 0, "conf_top1": 0, "conf_top2": 0}
    fused = {"n": 0, "top1": 0, "conf_n": 0, "conf_top1": 0}
    pos_err = []
    perception_s, frames, render_s = 0.0, 0, 0.0
    rows = []
    example = None
    t_start = time.time()
    seeds = _sequence_seeds(seed_base, n_sequences, n_frames)
    for n, (seed, seq) in enumerate(seeds):
        tracks = {name: _Track(factory(cats)) for name, factory in systems.items()}
        t_render = time.perf_counter()
        for k, (state, frame, obs, secs) in enumerate(perceive_sequence(seq, perceiver, noise_seed=seed)):
            perception_s += secs
            frames += 1
            by_index = {i: t for i, t in enumerate(frame.objects)}
            areas = {t.id: int((frame.truth == i).sum()) for i, t in by_index.items()}
            visible = {tid for tid, a in areas.items() if a >= MIN_VISIBLE}
            tids, ious = [], []
            for o in obs:
                i = truth_of(o.mask, frame.truth)
                tid = by_index[i].id if i is not None else None
                tids.append(tid)
                if i is not None:
                    inter = int((frame.truth[o.mask] == i).sum())
                    ious.append(inter / (int(o.mask.sum()) + areas[tid] - inter))
                else:
                    ious.append(0.0)
            det["visible"] += len(visible)
            det["found"] += len({tid for tid, iou in zip(tids, ious) if tid in visible and iou >= 0.5})
            det["percepts"] += len(obs)
            det["true_percepts"] += sum(iou >= 0.5 for iou in ious)
            for o, tid, iou in zip(obs, tids, ious):
                if tid is None or iou < 0.5:
                    continue
                truth = next(t for t in frame.objects if t.id == tid)
                order = np.argsort(-o.category)
                y = cats.index(truth.category)
                hit1, hit2 = int(order[0] == y), int(y in order[:2])
                cls["n"] += 1
                cls["top1"] += hit1
                cls["top2"] += hit2
                if truth.category in CONFUSABLE:
                    cls["conf_n"] += 1
                    cls["conf_top1"] += hit1
                    cls["conf_top2"] += hit2
                pos_err.append(float(np.linalg.norm(o.position - np.asarray(truth.position))))
            for name, tr in tracks.items():
                t0 = time.perf_counter()
                result = tr.system.step(obs, state.t)
                tr.tally.seconds += time.perf_counter() - t0
                _evaluate_frame(tr, result, tids, visible, k, seq.events, [int(o.mask.sum()) for o in obs])
                if name == next(iter(systems)) and n == 0 and k == (seq.events["carry_frames"][0] + seq.events["carry_frames"][1]) // 2:
                    example = (frame.rgb.copy(), [o.mask for o in obs],
                               [f"{a}\n" + " ".join(f"{c} {p:.2f}" for c, p in list(tr.system.anchors[a].labels().items())[:2])
                                for a in result.assignment])
        render_s += time.perf_counter() - t_render
        # fused category of each object's anchor at the end vs its truth
        anch = tracks[next(iter(systems))]
        truth_cat = {o.id: o.category for o in seq.objects}
        for tid, aid in anch.last.items():
            if aid in anch.system.anchors:
                top = anch.system.anchors[aid].categories[int(np.argmax(anch.system.anchors[aid].belief()))]
                fused["n"] += 1
                fused["top1"] += int(top == truth_cat[tid])
                if truth_cat[tid] in CONFUSABLE:
                    fused["conf_n"] += 1
                    fused["conf_top1"] += int(top == truth_cat[tid])
        for name, tr in tracks.items():
            totals[name].add(tr.tally)
            s = tr.tally.summary()
            rows.append({"seed": seed, "system": name, "objects": len(seq.objects), "frames": n_frames,
                         **{k: s[k] for k in ("gt", "misses", "false_positives", "id_switches", "false_acquisitions",
                                              "mota")},
                         "occlusions_kept": tr.tally.occlusion_kept, "occlusions": tr.tally.occlusion_total,
                         "carries_kept": tr.tally.carry_kept, "carries": tr.tally.carry_total})
        if log and (n + 1) % 10 == 0:
            a = totals[next(iter(systems))].summary()
            log(f"  {n + 1}/{n_sequences} sequences: MOTA {a['mota']:.4f}, IDSW {a['id_switches']}, "
                f"false acq {a['false_acquisitions']} ({time.time() - t_start:.0f} s)")
    summary = {
        "sequences": n_sequences, "frames_per_sequence": n_frames, "frames": frames, "resolution": [640, 480],
        "detection": {"recall": det["found"] / max(det["visible"], 1),
                      "precision": det["true_percepts"] / max(det["percepts"], 1),
                      "visible_object_frames": det["visible"], "percepts": det["percepts"]},
        "classifier_per_percept": {"n": cls["n"], "top1": cls["top1"] / max(cls["n"], 1), "top2": cls["top2"] / max(cls["n"], 1),
                                   "confusable_n": cls["conf_n"], "confusable_top1": cls["conf_top1"] / max(cls["conf_n"], 1),
                                   "confusable_top2": cls["conf_top2"] / max(cls["conf_n"], 1),
                                   "others_top1": (cls["top1"] - cls["conf_top1"]) / max(cls["n"] - cls["conf_n"], 1)},
        "fused_anchor_category": {"n": fused["n"], "top1": fused["top1"] / max(fused["n"], 1),
                                  "confusable_top1": fused["conf_top1"] / max(fused["conf_n"], 1)},
        "position_error_m": {"mean": float(np.mean(pos_err)) if pos_err else None,
                             "p95": float(np.percentile(pos_err, 95)) if pos_err else None,
                             "max": float(np.max(pos_err)) if pos_err else None},
        "systems": {},
        "perception_ms_per_frame": 1000 * perception_s / max(frames, 1),
        "render_and_total_seconds": round(render_s, 1),
    }
    for name, ty in totals.items():
        s = ty.summary()
        s["anchoring_ms_per_frame"] = 1000 * ty.seconds / max(frames, 1)
        summary["systems"][name] = s
    a_ms = summary["systems"][next(iter(systems))]["anchoring_ms_per_frame"]
    summary["fps_perception_plus_anchoring"] = 1000.0 / (summary["perception_ms_per_frame"] + a_ms)
    summary = _rounded(summary)
    if out_dir is not None:
        _write(Path(out_dir), rows, summary, example)
    return summary


def _rounded(value, digits: int = 6):
    """Floats to ``digits`` significant digits, recursively (figures, not 16-digit noise)."""
    if isinstance(value, float):
        return float(f"{value:.{digits}g}")
    if isinstance(value, dict):
        return {k: _rounded(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v, digits) for v in value]
    return value


def _write(out: Path, rows: list[dict], summary: dict, example) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "anchoring.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(out / "summary.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=1)
        f.write("\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..perception.draw import overlay

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.35, 1]})
    if example is not None:
        axes[0].imshow(overlay(*example))
        axes[0].set_title("sequence 0, mid-carry: anchors (id, top labels)")
    axes[0].axis("off")
    names = list(summary["systems"])
    keys = [("mota", "MOTA"), ("id_switch_rate", "ID-switch rate"), ("false_acquisition_rate", "false-acq. rate"),
            ("occlusion_id_kept", "id kept: occlusion"), ("carry_id_kept", "id kept: carry")]
    x = np.arange(len(keys))
    for i, name in enumerate(names):
        vals = [summary["systems"][name][k] for k, _ in keys]
        bars = axes[1].bar(x + (i - 0.5) * 0.38, vals, 0.38, label=name)
        for b, v in zip(bars, vals):
            axes[1].text(b.get_x() + b.get_width() / 2, v + 0.01, f"{v:.3f}", ha="center", fontsize=7)
    axes[1].set_xticks(x, [lab for _, lab in keys], rotation=20)
    axes[1].set_ylim(0, 1.1)
    axes[1].legend()
    axes[1].set_title(f"{summary['sequences']} sequences × {summary['frames_per_sequence']} frames")
    fig.tight_layout()
    fig.savefig(out / "anchoring.png", dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m reground_ppl.anchoring.bench",
                                 description="The perception and anchoring benchmark: the anchoring system and a "
                                             "nearest-neighbour baseline on the same rendered sequences. Prints "
                                             "one JSON summary on stdout; progress goes to stderr.")
    ap.add_argument("--sequences", type=int, default=50, help="seeded sequences (default 50)")
    ap.add_argument("--frames", type=int, default=24, help="frames per sequence, at 5 Hz (default 24)")
    ap.add_argument("--seed", type=int, default=0, help="first sequence seed (default 0)")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for anchoring.csv, summary.json, anchoring.png (default: a fresh folder "
                         "anchoring-bench-N; never the recorded results/perception/)")
    ap.add_argument("--quick", action="store_true", help="3 sequences × 12 frames (a smoke run)")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = str(fresh_dir("anchoring-bench"))
    elif os.path.exists(args.out) and not os.path.isdir(args.out):
        print(f"error: --out {args.out!r} exists and is not a directory", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)
    n, f = (3, 12) if args.quick else (args.sequences, args.frames)
    try:
        summary = run_benchmark(n, f, args.seed, args.out)
    except RegroundError as exc:  # bad sizes: one line, exit 2 (as the CLI does)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=1))
    _to_stderr(f"wrote {args.out}/anchoring.csv, summary.json, anchoring.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
