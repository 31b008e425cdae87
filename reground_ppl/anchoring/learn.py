"""Learning the match function from simulated sequences where the truth is known.

The anchoring system runs over rendered sequences (:func:`~reground_ppl.perception.sim.random_sequence`)
in *oracle* mode: each percept goes to the anchor of the simulated object it shows (the
simulator's mask says which — training only). Every anchor–percept pair inside the Kalman gate is
a training example: its similarity vector (:data:`~.matching.FEATURES`) and whether it is the
true pair. A logistic regression on those examples, weighted so that matches and non-matches
have equal mass within each bin of elapsed time (:func:`~.matching.time_balanced_weights`), is the
match function (:func:`~.matching.fit_match_function`); the acceptance threshold is the one that
gives the fewest identity switches + false acquisitions when the anchoring system is re-run on
the same training sequences (the pairs' F1 optimum is recorded too; it accepts too little: the
assignment already settles competition, and a carried object in the air changes its looks).

``python -m reground_ppl.anchoring.learn [--sequences 30] [--seed 0] [--out DIR/matcher.json]`` (default: a fresh
folder ``train-matcher-N/``)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import numpy as np

from ..errors import SimulationError
from ..resources import fresh_dir
from ..perception.pipeline import Perceiver, perceive_sequence, truth_of
from ..perception.sim import random_sequence
from .matching import DEFAULT_MATCHER, FEATURES, MatchFunction, fit_match_function, time_balanced_weights
from .system import AnchoringSystem

__all__ = ["collect_pairs", "train_matcher", "TRAIN_SEED_BASE"]

TRAIN_SEED_BASE = 100_000  # training sequences never share a seed with the benchmark's


def oracle_for(observations, frame, truth_to_anchor: dict[str, str], alive) -> tuple[dict[int, str | None | bool], list]:
    """Which anchor each percept truly belongs to (the largest percept of an object wins; a
    second percept of it, or one of an object without a live anchor, starts a new anchor; a
    percept of no object is skipped)."""
    tids = []
    for o in observations:
        k = truth_of(o.mask, frame.truth)
        tids.append(frame.objects[k].id if k is not None else None)
    oracle: dict[int, str | None | bool] = {}
    seen = set()
    for j in sorted(range(len(observations)), key=lambda j: -int(observations[j].mask.sum())):
        tid = tids[j]
        aid = truth_to_anchor.get(tid) if tid is not None else None
        if tid is None:
            oracle[j] = False  # no object: not an anchor to learn from
        elif tid in seen or aid not in alive:
            oracle[j] = None
        else:
            oracle[j] = aid
        if tid is not None:
            seen.add(tid)
    return oracle, tids


def collect_pairs(seeds, perceiver: Perceiver, n_objects=(4, 9), n_frames: int = 24, log=None,
                  n_sequences: int | None = None, replay: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs from the sequences of ``seeds`` (the first ``n_sequences`` usable ones: a scene where
    nothing can be carried cleanly is skipped).

    ``replay``, if given, receives per sequence its events and per frame ``(t, observations,
    truth ids, visible truth ids, percept areas)`` (masks dropped), to re-run anchoring cheaply.
    """
    X, y = [], []
    null = MatchFunction((0.0,) * len(FEATURES), 0.0)
    used = 0
    for seed in seeds:
        if n_sequences is not None and used >= n_sequences:
            break
        rng = np.random.default_rng(seed)
        try:
            seq = random_sequence(int(seed), int(rng.integers(n_objects[0], n_objects[1] + 1)), n_frames)
        except SimulationError:
            continue
        used += 1
        system = AnchoringSystem(perceiver.model.categories, match=null)
        truth_to_anchor: dict[str, str] = {}
        frames = []
        for state, frame, obs, _ in perceive_sequence(seq, perceiver, noise_seed=int(seed)):
            oracle, tids = oracle_for(obs, frame, truth_to_anchor, system.anchors)
            if replay is not None:
                visible = {t.id for k, t in enumerate(frame.objects) if int((frame.truth == k).sum()) >= 150}
                areas = [int(o.mask.sum()) for o in obs]
                frames.append((state.t, [replace(o, mask=None) for o in obs], list(tids), visible, areas))
            result = system.step(obs, state.t, oracle)
            for j, aid in enumerate(result.assignment):
                if aid and tids[j] is not None and (oracle[j] is not None or tids[j] not in truth_to_anchor
                                            or truth_to_anchor[tids[j]] not in system.anchors):
                    truth_to_anchor[tids[j]] = aid
        for _, _, row in system.training_pairs:
            X.append(row[:-1])
            y.append(row[-1])
        if replay is not None:
            replay.append((seq.events, frames))
        if log:
            log(f"  sequence {used}/{n_sequences or len(seeds)} (seed {seed}): {len(y)} pairs")
    return np.asarray(X), np.asarray(y)


def tracking_errors(fn: MatchFunction, replay: list, categories) -> int:
    """Identity switches + false acquisitions of the anchoring system with ``fn`` on replayed
    training sequences (the benchmark's counting, on training data only)."""
    from .bench import _evaluate_frame, _Track

    total = 0
    for events, frames in replay:
        track = _Track(AnchoringSystem(categories, match=fn))
        for k, (t, obs, tids, visible, areas) in enumerate(frames):
            obs = [replace(o, position=o.position.copy()) for o in obs]
            result = track.system.step(obs, t)
            _evaluate_frame(track, result, tids, visible, k, events, areas)
        total += track.tally.idsw + track.tally.false_acq
    return total


def _tracking_threshold(fn: MatchFunction, replay: list, categories) -> tuple[float, dict[float, int]]:
    """The acceptance threshold with the fewest tracking errors on the training sequences.

    The pairs' F1 optimum is not the tracking optimum: the assignment already settles which of
    several candidates a percept goes to, so the threshold only decides between re-acquiring the
    best candidate and acquiring a new anchor — and a percept that changed its looks (a carried
    object in the air) should still re-acquire its anchor.
    """
    grid = [round(float(v), 2) for v in np.linspace(0.1, 0.9, 17)]
    errors = {th: tracking_errors(MatchFunction(fn.weights, fn.bias, th), replay, categories) for th in grid}
    best = min(grid, key=lambda th: (errors[th], abs(th - 0.5)))
    return best, errors


def _weighted_f1(p: np.ndarray, y: np.ndarray, weight: np.ndarray, th: float) -> float:
    pred, pos = p > th, y > 0.5
    return 2 * float(np.sum(weight[pred & pos])) / max(1e-12, float(np.sum(weight[pred])) + float(np.sum(weight[pos])))


def _best_threshold(p: np.ndarray, y: np.ndarray, weight: np.ndarray) -> tuple[float, float]:
    """The threshold maximising the (weighted) F1 score of the pairs."""
    best = (0.5, -1.0)
    pos = y > 0.5
    for th in np.linspace(0.05, 0.95, 91):
        pred = p > th
        tp = float(np.sum(weight[pred & pos]))
        f1 = 2 * tp / max(1e-12, float(np.sum(weight[pred])) + float(np.sum(weight[pos])))
        if f1 > best[1] + 1e-12:
            best = (float(th), f1)
    return best


def train_matcher(out_path=DEFAULT_MATCHER, seed: int = 0, n_sequences: int = 30, perceiver: Perceiver | None = None,
                  log=print, pairs: str | None = None) -> tuple[MatchFunction, dict]:
    """Collect pairs from ``n_sequences`` training sequences, fit, pick the threshold, save.

    ``pairs``: an ``.npz`` path to keep the collected pairs in (for inspection).
    """
    t0 = time.time()
    perceiver = perceiver or Perceiver()
    rng = np.random.default_rng(seed)
    seeds = [TRAIN_SEED_BASE + int(s) for s in rng.choice(100_000, size=4 * n_sequences, replace=False)]
    replay: list = []
    X, y = collect_pairs(seeds, perceiver, log=log, n_sequences=n_sequences, replay=replay)
    if pairs:
        np.savez_compressed(pairs, X=X, y=y)
    weight = time_balanced_weights(X, y)
    fn = fit_match_function(X, y, weight=weight)
    p = fn.probability(X)
    f1_th, _ = _best_threshold(p, y, weight)
    th, errors = _tracking_threshold(fn, replay, perceiver.model.categories)
    f1 = _weighted_f1(p, y, weight, th)
    fn = MatchFunction(fn.weights, fn.bias, th)
    long = X[:, FEATURES.index("time")] < 0.8  # unseen for more than ~0.45 s: back from an occlusion
    metrics = {"seed": seed, "sequences": n_sequences, "pairs": int(len(y)), "positives": int(y.sum()),
               "threshold": th, "threshold_by_pair_f1": f1_th,
               "training_tracking_errors_by_threshold": {str(k): v for k, v in errors.items()},
               "train_weighted_f1": round(f1, 5),
               "train_accuracy": round(float(((p > th) == (y > 0.5)).mean()), 5),
               "matches_accepted": round(float((p[y > 0.5] > th).mean()), 5),
               "matches_after_an_absence_accepted": round(float((p[(y > 0.5) & long] > th).mean()), 5),
               "matches_after_an_absence": int(((y > 0.5) & long).sum()),
               "non_matches_rejected": round(float((p[y < 0.5] <= th).mean()), 5),
               "seconds": round(time.time() - t0, 1), "classifier_sha256": perceiver.model.sha256}
    fn.save(out_path, metrics)
    log(json.dumps({**fn.to_json(), **metrics}, indent=1))
    return fn, metrics


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m reground_ppl.anchoring.learn")
    ap.add_argument("--sequences", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None,
                    help="where to write the matcher (default: a fresh folder train-matcher-N/matcher.json, "
                         "never the shipped one)")
    ap.add_argument("--pairs", default=None, help="also save the collected pairs (.npz)")
    args = ap.parse_args(argv)
    out = args.out or str(fresh_dir("train-matcher") / DEFAULT_MATCHER.name)
    train_matcher(out, args.seed, args.sequences, pairs=args.pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
