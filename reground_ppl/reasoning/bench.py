r"""The inference study: generated scenes, timings, errors, the relabelling benchmark.

The functions here return rows (dicts); the scripts in ``inference/`` run them with the full
settings and write CSV + PNG into ``--out`` (default: a fresh folder; the recorded ones are
``inference/results/``); the tests run quick variants.
``python -m reground_ppl.reasoning.bench {scaling,importance,relabel,all} [--quick]`` does the same.

* :func:`exact_scaling` — time of exact inference against the number of anchors :math:`N`
  (K = 2): the fast streaming path, Pyro's ``compute_marginals``, and the per-configuration loop
  (one plain grid pass per configuration, the paper's way), as ratios measured in one run.
* :func:`importance_study` — max-abs marginal error and time of importance sampling against
  samples, :math:`N` and :math:`K`, for each proposal, against exact inference where it is
  feasible, else a :math:`10^6`-sample reference.
* :func:`relabel_benchmark` — generated inconsistent scenes (the implicated anchor's true label is
  its second candidate, and the instruction names it) and consistent ones: the share correctly
  relabelled and the share with a wrong flip, for proper Bayes (joint MAP), the paper's Eq. 13
  (per-anchor argmax), the uniform-prior posterior (Eq. 7: the grounding alone) and perception
  alone (no revision), and importance sampling.
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import statistics
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import torch

from ..anchoring.scene import Anchor, Scene
from ..frame import GridSpec
from ..language.program import IT, Pick, Place, Program, Ref, Relation
from ..vocabulary import vocabulary
from .exact import exact_posterior, pyro_posterior
from .importance import PROPOSALS, importance_posterior, make_proposal, program_nouns
from .model import Candidates
from .paper import eq13, uniform_prior_posterior
from .relabel import clarification, referent_shares

__all__ = ["Case", "random_scene", "make_case", "exact_scaling", "importance_study", "relabel_benchmark",
           "independent_case", "independent_benchmark", "independent_summary",
           "median_time", "peak_rss_mb", "write_csv", "main"]

RELATIONS = ("left of", "right of", "in front of", "behind", "next to", "near")


# --- generated scenes -------------------------------------------------------------------------


def _cells(rng: random.Random, n: int, spec: GridSpec, spacing: int = 2) -> list[tuple[int, int, int]]:
    """``n`` distinct table-level cells at least ``spacing`` cells apart (Chebyshev)."""
    W, H, _ = spec.shape
    out: list[tuple[int, int, int]] = []
    tries = 0
    while len(out) < n:
        c = (rng.randrange(W), rng.randrange(H), 0)
        tries += 1
        if all(max(abs(c[0] - o[0]), abs(c[1] - o[1])) >= (spacing if tries < 5000 else 1) for o in out):
            out.append(c)
        if tries > 100_000:
            raise RuntimeError("cannot place the anchors")
    return out


def _centre(spec: GridSpec, cell: tuple[int, int, int]) -> tuple[float, float, float]:
    return tuple(lo + (i + 0.5) * s for lo, i, s in zip(spec.workspace.lo, cell, spec.cell_size))  # type: ignore


def _attributes(rng: random.Random) -> dict[str, str]:
    v = vocabulary()
    return {"color": rng.choice(v.words_of_kind("colour")), "size": rng.choice(v.words_of_kind("size")),
            "shape": rng.choice(v.words_of_kind("shape"))}


def _labels(rng: random.Random, top: str, k: int, pool: list[str], p_top: tuple[float, float],
            second: str | None = None) -> dict[str, float]:
    """``top`` with probability in ``p_top``, then ``k − 1`` other candidates sharing the rest."""
    p1 = rng.uniform(*p_top)
    others = [second] if second is not None else []
    while len(others) < k - 1:
        c = rng.choice(pool)
        if c != top and c not in others:
            others.append(c)
    rest = 1.0 - p1
    cuts = sorted(rng.uniform(0.0, rest) for _ in range(len(others)))
    shares = [b - a for a, b in zip([0.0] + cuts[:-1], cuts)] if others else []
    shares = sorted(shares, reverse=True)
    labels = {top: p1}
    for name, p in zip(others, shares):
        labels[name] = min(p, p1 - 1e-3)
    return labels


def random_scene(n: int, k: int = 2, seed: int = 0, spacing: int = 2) -> Scene:
    """``n`` anchors of distinct random categories in distinct cells, ``k`` listed labels each."""
    rng = random.Random(seed)
    spec = GridSpec()
    cats = list(vocabulary().categories)
    truth = rng.sample(cats, n) if n <= len(cats) else [rng.choice(cats) for _ in range(n)]
    cells = _cells(rng, n, spec, spacing if n <= 40 else 1) if n <= 200 else None
    anchors = []
    for j in range(n):
        pos = _centre(spec, cells[j]) if cells else (rng.uniform(0.01, 0.79), rng.uniform(-0.39, 0.39), 0.03)
        anchors.append(Anchor(f"o{j}", pos, _labels(rng, truth[j], k, cats, (0.4, 0.9)), **_attributes(rng)))
    return Scene(tuple(anchors))


@dataclass(frozen=True)
class Case:
    """A benchmark scene: the instruction, the true labels, and which anchor is mislabelled."""

    scene: Scene
    program: Program
    truth: dict[str, str]
    implicated: str | None  # the anchor whose top-1 label is wrong (None: consistent scene)
    kind: str  # "target", "reference", "relational-target", "relational-reference"
    distance: int | None = None  # relational kinds: cells between target and reference (Chebyshev)


def _holding(spec: GridSpec, a: Anchor, b: Anchor) -> list[str]:
    from ..grounding.semantics import holds

    ca, cb = spec.cell_of(a.position), spec.cell_of(b.position)
    d = tuple(x - y for x, y in zip(ca, cb))
    v = vocabulary()
    return [p for p in RELATIONS if holds(v.preposition(p), d)]


def make_case(seed: int, inconsistent: bool, n_range: tuple[int, int] = (3, 8), decoy: float = 0.5) -> Case:
    """One generated scene and instruction (see the module docstring).

    The named category is unique under the true labels. In an inconsistent case the implicated
    anchor's top label is wrong (p ∈ [0.5, 0.75]) and its true label is the second candidate; with
    probability ``decoy`` another anchor also lists the named label as its second candidate, at
    prior odds below 0.8 × the implicated's (so that the case has one right answer), and the prior
    or the relation must decide."""
    rng = random.Random(seed)
    spec = GridSpec()
    v = vocabulary()
    cats = list(v.categories)
    for _ in range(1000):
        n = rng.randint(*n_range)
        truth = rng.sample(cats, n)
        cells = _cells(rng, n, spec)
        anchors = [Anchor(f"o{j}", _centre(spec, cells[j]), {}, **_attributes(rng)) for j in range(n)]
        kind = rng.choice(("target", "reference", "relational-target", "relational-reference"))
        j = rng.randrange(n)  # the anchor the instruction names
        named = truth[j]
        others = [i for i in range(n) if i != j]
        held = program = distance = None
        if kind == "target":
            program = Program((Pick(Ref(named)),))
        elif kind == "reference":
            h = rng.choice(others)
            held = anchors[h].id
            program = Program((Place(IT, rng.choice(RELATIONS[:4]), Ref(named)),))
        else:
            pairs = []
            for i in others:
                t, r = (j, i) if kind == "relational-target" else (i, j)
                for p in _holding(spec, anchors[t], anchors[r]):
                    pairs.append((i, p))
            if not pairs:
                continue
            i, p = rng.choice(pairs)
            ci, cj = cells[i], cells[j]
            distance = max(abs(ci[0] - cj[0]), abs(ci[1] - cj[1]))
            if kind == "relational-target":
                program = Program((Pick(Ref(named, (), (Relation(p, Ref(truth[i])),))),))
            else:
                program = Program((Pick(Ref(truth[i], (), (Relation(p, Ref(named)),))),))
        # perception: top-2 labels
        unused = [c for c in cats if c not in truth]
        labelled = []
        decoy_at = rng.choice([i for i in others if anchors[i].id != held]) if others and rng.random() < decoy else None
        odds = None
        if inconsistent:
            wrong = rng.choice(unused)
            p1 = rng.uniform(0.5, 0.75)
            p2 = min(rng.uniform(0.15, 1.0 - p1), p1 - 1e-3)
            odds = p2 / p1
            labels_j = {wrong: p1, named: p2}
        for i, a in enumerate(anchors):
            if i == j and inconsistent:
                labels = labels_j
            elif i == decoy_at:
                labels = _labels(rng, truth[i], 2, unused, (0.55, 0.95), second=named)
                if odds is not None:  # the decoy's prior odds for the named label stay below the implicated's
                    labels[named] = min(labels[named], 0.8 * odds * labels[truth[i]])
            else:
                labels = _labels(rng, truth[i], 2, unused, (0.55, 0.95))
            labelled.append(Anchor(a.id, a.position, labels, a.color, a.size, a.shape))
        scene = Scene(tuple(labelled), held=held)
        return Case(scene, program, {a.id: t for a, t in zip(anchors, truth)},
                    anchors[j].id if inconsistent else None, kind, distance)
    raise RuntimeError("could not generate a case")


# --- measuring --------------------------------------------------------------------------------


def median_time(fn: Callable[[], Any], min_repeats: int = 3, min_seconds: float = 0.3,
                max_repeats: int = 50) -> tuple[float, Any]:
    """Median wall time of ``fn()`` (seconds) over repeats, and its last result."""
    times, out, start = [], None, time.perf_counter()
    while len(times) < min_repeats or (time.perf_counter() - start < min_seconds and len(times) < max_repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _likelihood(grounder, scene: Scene, program: Program):
    from ..grounding.likelihood import GroundingLikelihood

    return GroundingLikelihood(grounder, scene, program, held=scene.held)


def _scaling_program(scene: Scene) -> Program:
    a, b = scene.anchors[0], scene.anchors[-1]
    return Program((Pick(Ref(a.top_labels(2)[-1][0], (), (Relation("near", Ref(b.top_label)),))),))


def per_configuration_loop(cands: Candidates, plain) -> float:
    """The paper's way: one plain grid pass per configuration, then Eq. 13's sums (seconds)."""
    t = time.perf_counter()
    from .brute import brute_posterior

    brute_posterior(cands, plain)
    return time.perf_counter() - t


def exact_scaling(grounder, ns: Iterable[int] = range(2, 25, 2), k: int = 2, pyro_max: int = 22,
                  loop_max: int = 10, seed: int = 0, progress: bool = True) -> list[dict]:
    """Rows: N, configurations, fast / Pyro / loop seconds (loop extrapolated beyond ``loop_max``
    from its per-configuration time at the largest measured N), and the ratios."""
    from tqdm import tqdm

    rows, loop_per_config = [], None
    for n in tqdm(list(ns), desc="exact vs N", disable=not progress):
        scene = random_scene(n, k, seed=seed + n)
        program = _scaling_program(scene)
        lik = _likelihood(grounder, scene, program)
        cands = Candidates.from_scene(scene, k)
        nc = cands.n_configurations
        budget = max(nc, 1)
        fast, post = median_time(lambda: exact_posterior(cands, lik.log_prob, budget=budget),
                                 min_repeats=1 if nc > 1e5 else 3)
        row = {"n": n, "k": k, "configurations": nc, "fast_s": fast, "fast_us_per_config": fast / nc * 1e6,
               "rss_mb": peak_rss_mb()}
        if n <= pyro_max:
            pyr, ppost = median_time(lambda: pyro_posterior(cands, lik.log_prob, budget=budget, map_and_evidence=False),
                                     min_repeats=1 if nc > 1e5 else 3)
            row["pyro_s"] = pyr
            row["pyro_over_fast"] = pyr / fast
            row["pyro_max_abs_diff"] = float((ppost.marginals - post.marginals).abs().max())
        if n <= loop_max:
            loop = per_configuration_loop(cands, lik.log_prob_plain)
            loop_per_config = loop / nc
            row["loop_s"], row["loop_measured"] = loop, True
        elif loop_per_config is not None:
            row["loop_s"], row["loop_measured"] = loop_per_config * nc, False
        if "loop_s" in row:
            row["loop_over_fast"] = row["loop_s"] / fast
        rows.append(row)
    return rows


def importance_study(grounder, samples=(100, 1_000, 10_000, 100_000), ns=(8, 12, 16, 30, 50),
                     ks=(2, 3, 4, 5), proposals=PROPOSALS, base_n: int = 12, base_k: int = 2,
                     base_samples: int = 10_000, reference_samples: int = 1_000_000, budget: int = 1 << 20,
                     seed: int = 0, progress: bool = True, target: tuple[int, int] | None = (50, 5)) -> list[dict]:
    """Rows: sweep ("samples" | "n" | "k" | "target"), proposal, N, K, samples, max-abs marginal
    error, error of the log evidence, seconds, ESS, k-hat, and how the reference was obtained."""
    from tqdm import tqdm

    jobs = [("samples", base_n, base_k, s) for s in samples]
    jobs += [("n", n, base_k, base_samples) for n in ns]
    jobs += [("k", 8, k, base_samples) for k in ks]
    if target is not None:
        jobs += [("target", target[0], target[1], s) for s in (2_000, 5_000, 10_000, 20_000, 50_000)]
    refs: dict[tuple, tuple[Any, str]] = {}
    rows = []
    for sweep, n, k, s in tqdm(jobs, desc="importance", disable=not progress):
        scene = random_scene(n, k, seed=seed + 100 * n + k)
        program = _study_program(scene, seed + n)
        lik = _likelihood(grounder, scene, program)
        cands = Candidates.from_scene(scene, k)
        lik.log_prob(cands.to_nouns(cands.decode(torch.arange(1))))  # warm the likelihood's caches
        for name in proposals:
            key = (n, k, name == "vocabulary")
            if key not in refs:
                refs[key] = _reference(scene, program, lik, cands, k, name == "vocabulary", budget,
                                       reference_samples, seed)
            ref, how = refs[key]
            q = make_proposal(name, scene, program, k, cands)
            t = time.perf_counter()
            post = importance_posterior(q, lik.log_prob, s, seed=seed + 1)
            dt = time.perf_counter() - t
            rows.append({"sweep": sweep, "proposal": name, "n": n, "k": k, "samples": s,
                         "max_abs_error": float((post.marginals - ref.marginals).abs().max()),
                         "log_evidence_error": abs(post.log_evidence - ref.log_evidence),
                         "seconds": dt, "ess": post.ess, "pareto_k": post.pareto_k, "reference": how})
    return rows


def _study_program(scene: Scene, seed: int) -> Program:
    """A relational pick naming the *second* candidates of two anchors that the relation does
    relate (so the posterior moves, and a top-K configuration grounds it)."""
    rng = random.Random(seed)
    spec = GridSpec(GridSpec().shape, scene.workspace)
    anchors = list(scene.anchors)
    for _ in range(200):
        a, b = rng.sample(anchors, 2)
        preps = _holding(spec, a, b)
        if preps:
            break
    else:
        preps = ["near"]
    return Program((Pick(Ref(a.top_labels(2)[-1][0], (), (Relation(rng.choice(preps), Ref(b.top_labels(2)[-1][0])),))),))


def _reference(scene, program, lik, cands, k, vocab_target, budget, reference_samples, seed):
    if not vocab_target and cands.n_configurations <= budget:
        return exact_posterior(cands, lik.log_prob, budget=budget), "exact"
    name = "vocabulary" if vocab_target else "instruction"
    q = make_proposal(name, scene, program, k, cands)
    return importance_posterior(q, lik.log_prob, reference_samples, seed=seed + 12345,
                                chunk=1 << 16), f"importance {reference_samples:.0e} ({name})"


# --- the relabelling benchmark ----------------------------------------------------------------


def relabel_benchmark(grounder, n_scenes: int = 1000, seed: int = 0, samples: int = 2000,
                      progress: bool = True, likelihood_factory: Callable | None = None) -> tuple[list[dict], list[dict]]:
    """Per-case rows and a summary per (set, method): % correct, % with a wrong flip.

    The likelihood is the grounder's, or ``likelihood_factory(scene, program)`` (e.g. the
    rule-based :class:`~.factors.SymbolicLikelihood`, to check that the cases are solvable)."""
    from tqdm import tqdm

    per_case = []
    jobs = [(False, seed + i) for i in range(n_scenes)] + [(True, seed + 10**6 + i) for i in range(n_scenes)]
    for inconsistent, s in tqdm(jobs, desc="relabel benchmark", disable=not progress):
        case = make_case(s, inconsistent)
        lik = (likelihood_factory or (lambda sc, pr: _likelihood(grounder, sc, pr)))(case.scene, case.program)
        cands = Candidates.from_scene(case.scene, 2)
        nouns = program_nouns(case.program)
        before = [a.top_label for a in case.scene.anchors]
        bayes = exact_posterior(cands, lik.log_prob, nouns=nouns)
        asked = clarification(case.scene, bayes, case.program, likelihood=lik, shares=referent_shares) is not None
        decisions = {
            "bayes (joint MAP)": bayes.map_labels,
            # what BeliefState commits: no revision when it asks the person instead
            "bayes + clarification": tuple(before) if asked else bayes.map_labels,
            "eq13 (per-anchor argmax)": eq13(cands, lik.log_prob).map_labels,
            "uniform prior (eq7)": _argmax_labels(uniform_prior_posterior(cands, lik.log_prob)),
            "perception only": tuple(before),
            "importance (instruction, %d)" % samples: importance_posterior(
                make_proposal("instruction", case.scene, case.program, 2, cands), lik.log_prob, samples,
                seed=s, nouns=nouns).map_labels,
        }
        truth = [case.truth[a.id] for a in case.scene.anchors]
        for method, after in decisions.items():
            wrong = sum(1 for b, a, t in zip(before, after, truth) if b == t and a != t)
            correct = all(a == t for a, t in zip(after, truth))
            per_case.append({"set": "inconsistent" if inconsistent else "consistent", "seed": s, "kind": case.kind,
                             "distance": case.distance, "n": len(case.scene), "method": method, "correct": correct, "wrong_flips": wrong,
                             "relabelled": sum(1 for b, a in zip(before, after) if b != a),
                             "asked": asked and method == "bayes + clarification"})
    summary = []
    for set_name in ("inconsistent", "consistent"):
        for method in dict.fromkeys(r["method"] for r in per_case):
            rows = [r for r in per_case if r["set"] == set_name and r["method"] == method]
            summary.append({"set": set_name, "method": method, "scenes": len(rows),
                            "correct_pct": 100.0 * sum(r["correct"] for r in rows) / len(rows),
                            "wrong_flip_scenes_pct": 100.0 * sum(r["wrong_flips"] > 0 for r in rows) / len(rows),
                            "wrong_flips": sum(r["wrong_flips"] for r in rows),
                            "asked_pct": 100.0 * sum(r["asked"] for r in rows) / len(rows)})
    return per_case, summary


# --- the independent suite: the relabel() path on scenes of evalscenes.py ------------------


def independent_case(grounder, case, method: str = "auto", seed: int = 0, rule: str = "referent") -> dict:
    """One :class:`~.evalscenes.EvalCase` through what ``reground relabel --method auto --json`` runs
    (the spaCy parse of the instruction, then :func:`~.relabel.relabel`), scored against the case.

    ``correct``: for a tie, a question is asked; else no question, every anchor's MAP label is its
    true category and the step acts on the expected anchor. ``outcome`` names the first failure.
    ``rule="pattern"`` measures the older answer rule (no referent posterior, no
    no-referent or uniqueness outcome; a question when the MAP's label pattern has < 0.75)."""
    from ..language import parse_instruction
    from .relabel import relabel

    program = parse_instruction(case.instruction)
    start = time.perf_counter()
    if rule == "pattern":  # a plain callable exposes no referents: relabel() falls back to the label pattern
        from ..grounding.likelihood import GroundingLikelihood

        lik = GroundingLikelihood(grounder, case.scene, program, held=case.scene.held)
        result = relabel(case.scene, program, lambda c: lik.log_prob(c), grounder=grounder, method=method, seed=seed,
                         instruction=case.instruction, clarify_threshold=0.75)
    else:
        result = relabel(case.scene, program, grounder=grounder, method=method, seed=seed,
                         instruction=case.instruction)
    seconds = time.perf_counter() - start
    asked = result.clarification is not None
    truth = case.truth
    # what is committed: nothing when the answer asks (BeliefState), else the answer's labels
    flips = 0 if asked else sum(1 for a in result.anchors if a.before == truth[a.id] and a.after != truth[a.id])
    missed = sum(1 for a in result.anchors if a.before != truth[a.id] and a.after != truth[a.id])
    steps = (result.grounding or {}).get("steps") or [{}]
    step = steps[0]
    acted = step.get("target") if step.get("action") == "pick" else step.get("reference")
    if case.ask:
        outcome = "asked" if asked else "no question"
    elif asked:
        outcome = "needless question"
    elif flips:
        outcome = "wrong flip"
    elif missed:
        outcome = "relabel missed"
    elif acted is None:
        outcome = "no referent"
    elif acted != case.expect:
        outcome = "wrong object"
    else:
        outcome = "correct"
    return {"kind": case.kind, "base": case.base, "seed": case.seed, "n": len(case.scene), "method": result.method,
            "correct": outcome in ("correct", "asked"), "outcome": outcome, "asked": asked, "wrong_flips": flips,
            "relabelled": len(result.relabelled), "parsed_as_meant": program == case.program,
            "relation": case.relation, "partner_distance_m": case.partner_distance,
            "referent_probability": result.extra.get("referent_probability", result.posterior.referent_probability), "seconds": seconds,
            "instruction": case.instruction}


def independent_benchmark(grounder, n_per_kind: int = 1000, seed: int = 0, kinds: Iterable[str] | None = None,
                          progress: bool = True, rule: str = "referent") -> tuple[list[dict], list[dict]]:
    """Per-case rows (:func:`independent_case`) and a summary per kind: % correct, wrong flips,
    % asked (needless on consistent scenes, due on ties), seconds per scene."""
    from tqdm import tqdm

    from .evalscenes import KINDS, eval_case

    kinds = tuple(kinds) if kinds is not None else KINDS
    jobs = [(k, seed + i) for k in kinds for i in range(n_per_kind)]
    rows = [independent_case(grounder, eval_case(k, s), rule=rule) for k, s in tqdm(jobs, desc="independent suite",
                                                                      disable=not progress)]
    return rows, independent_summary(rows)


def independent_summary(rows: list[dict]) -> list[dict]:
    """The independent suite's rows summarised per kind and for all: scenes, correct share, wrong flips,
    questions asked."""
    out = []
    groups = [(k, [r for r in rows if r["kind"] == k]) for k in dict.fromkeys(r["kind"] for r in rows)]
    for kind, sel in groups + [("all", rows)]:
        if not sel:
            continue
        n = len(sel)
        consistent = [r for r in sel if r["kind"] == "consistent" or (r["kind"] == "large" and r["base"] == "consistent")]
        row = {"kind": kind, "scenes": n, "correct_pct": 100.0 * sum(r["correct"] for r in sel) / n,
               "wrong_flips": sum(r["wrong_flips"] for r in sel),
               "wrong_flips_consistent": sum(r["wrong_flips"] for r in consistent),
               "asked_pct": 100.0 * sum(r["asked"] for r in sel) / n,
               "seconds_per_scene": sum(r["seconds"] for r in sel) / n}
        for outcome in ("needless question", "no question", "wrong flip", "relabel missed", "no referent",
                        "wrong object"):
            row[outcome.replace(" ", "_")] = sum(r["outcome"] == outcome for r in sel)
        out.append(row)
    return out


def _argmax_labels(post) -> tuple[str, ...]:
    idx = torch.argmax(post.marginals, dim=1)
    return post.candidates.labels_of(idx)


# --- output -----------------------------------------------------------------------------------


def write_csv(rows: list[dict], path: str) -> None:
    """Rows → CSV (columns: the union of keys, first-seen order), written atomically."""
    import csv

    from ..files import atomic_path

    keys = list(dict.fromkeys(k for r in rows for k in r))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with atomic_path(path, suffix=".csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def main(argv: list[str] | None = None) -> int:
    """``python -m reground_ppl.reasoning.bench STUDY``: run a study (scaling, importance, relabel, all) and
    write its CSV and PNG files."""
    p = argparse.ArgumentParser(prog="python -m reground_ppl.reasoning.bench", description=__doc__.split("\n")[0])
    p.add_argument("study", choices=("scaling", "importance", "relabel", "all"))
    p.add_argument("--quick", action="store_true", help="small sizes (seconds)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for the CSV and PNG files (default: a fresh folder per study, <study>-N; "
                        "the recorded results are inference/results/)")
    p.add_argument("--weights", default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--untrained", action="store_true", help="time with an untrained grounder")
    args = p.parse_args(argv)
    import importlib.util
    import sys

    root = os.path.join(os.path.dirname(__file__), "..", "..", "inference")
    for study in (("scaling", "importance", "relabel") if args.study == "all" else (args.study,)):
        script = {"scaling": "exact_scaling", "importance": "importance_study", "relabel": "relabel_benchmark"}[study]
        spec = importlib.util.spec_from_file_location(script, os.path.join(root, f"{script}.py"))
        if spec is None or spec.loader is None:
            sys.stderr.write(f"error: inference/{script}.py not found (run from a source checkout)\n")
            return 2
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.main((["--out", args.out] if args.out else []) + ["--threads", str(args.threads)]
                 + (["--quick"] if args.quick else [])
                 + (["--weights", args.weights] if args.weights else [])
                 + (["--untrained"] if args.untrained and study != "relabel" else []))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
