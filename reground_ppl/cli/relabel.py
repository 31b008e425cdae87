"""``reground relabel SCENE.json "INSTRUCTION"`` — revise the scene's labels from what the
instruction implies (CONTRACT.md ``relabel``; paper §4).

Every input is checked before anything heavy is loaded or computed: the limits of
:mod:`reground_ppl.reasoning.limits` (``--budget`` ≤ 2²⁴ configurations, ``--samples`` ≤ 10⁷,
``--seed`` in [0, 2⁶⁴ − 1]), ``--out``'s writability (a probe file), the scene, the instruction.
torch, Pyro and spaCy are imported only after that, in :func:`run`.

Times in ``--json``: ``seconds`` is the inference alone (enumeration or sampling and the MAP
refinement, as before); ``seconds_total`` is the whole request inside the command — reading the
scene, parsing (with spaCy's import and load on a parse-cache miss), importing torch and Pyro,
loading the grounder, setting the likelihood up (which grows ~N² with the anchors), inference,
grounding under the MAP — and ``timings`` splits it (``load_scene``, ``parse``, ``imports``,
``load_grounder``, ``likelihood_setup``, ``relabel`` ⊇ ``inference``, ``write``). Only the
interpreter's start-up and the CLI's own import come before it (README, "Robustness and cold start").

**Backends.** Under ``--method auto`` a scene of at most 1,024 configurations (within
``--budget``) is answered in numpy (:mod:`reground_ppl.reasoning.fast`: exact enumeration with the
grounder's own tensors from ``grounder.arrays.safetensors``, the same decision code) — torch and
Pyro are then never imported; ``"backend": "numpy"`` in ``--json`` says so (``"torch"`` otherwise;
``--method exact`` always takes torch). Without an arrays file belonging to ``--weights`` the torch
path runs, as before.
"""

from __future__ import annotations

import argparse
import time

from ..reasoning.limits import (DEFAULT_BUDGET, DEFAULT_SAMPLES, MAX_BUDGET, MAX_SAMPLES, MAX_SEED, METHODS,
                                PROPOSALS, TARGET_ERROR, TARGET_MAX_SAMPLES, check_int)
from . import print_json

HELP = "revise perception labels from what an instruction implies (Bayesian belief revision)"

__all__ = ["HELP", "add_arguments", "run", "add_risk_argument", "risk_threshold", "check_answers"]


def add_risk_argument(p: argparse.ArgumentParser) -> None:
    """``--risk EPS`` (``relabel`` and ``run``)."""
    from ..reasoning.risk import EPS_MAX

    p.add_argument("--risk", type=float, default=None, metavar="EPS",
                   help="the largest accepted rate of acting on a wrong referent (default: the calibration's, "
                        f"models/risk.md); the act/ask threshold is calibrated for it; outside the calibrated "
                        f"range (up to {EPS_MAX:g}) it is an error")


def check_answers(answers) -> None:
    """Every ``--answer`` is a reply (not empty, not over-long, text), before any work."""
    from ..errors import Errors, ReplyError
    from ..language.reply import check_reply

    for n, text in enumerate(answers, 1):
        try:
            check_reply(text)
        except ReplyError as exc:
            raise ReplyError(Errors.R001.format(n=n, reason=exc)) from None


def risk_threshold(eps: float | None, loop: bool = False):
    """The act/ask share for ``--risk`` (the default risk when not given), from the shipped
    calibration (``loop``: the closed loop's, ``models/risk_loop.json``); an EPS outside its range
    is an ``error:`` (exit 2)."""
    from ..reasoning.risk import default_eps, loop_threshold, threshold_for

    if loop:
        return loop_threshold(eps)
    return threshold_for(default_eps() if eps is None else eps)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("scene", metavar="SCENE.json", help="scene file, or - for standard input")
    p.add_argument("instruction", metavar="INSTRUCTION")
    p.add_argument("--method", default="auto", metavar="|".join(m for m in METHODS),
                   help="auto (exact while the configurations fit --budget, else importance to a target "
                        f"error of {TARGET_ERROR}), exact, importance, paper (Eq. 13 literally), "
                        "pyro (exact through Pyro enumeration)")
    p.add_argument("--top-k", type=int, default=2, metavar="K", help="candidate labels per anchor (default 2)")
    p.add_argument("--samples", type=int, default=None, metavar="S",
                   help=f"importance samples (default {DEFAULT_SAMPLES:,}; with a target error the most to draw, "
                        f"default {TARGET_MAX_SAMPLES:,}); at most {MAX_SAMPLES:,}")
    p.add_argument("--target-error", type=float, default=None, metavar="E",
                   help="importance: draw samples in rounds until the largest marginal's Monte Carlo standard "
                        f"error is <= E (auto uses {TARGET_ERROR}); the achieved error is reported")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help=f"importance sampling seed, any integer in [0, 2^64 - 1] (default 0)")
    p.add_argument("--proposal", default="instruction", metavar="|".join(PROPOSALS),
                   help="importance proposal (default instruction)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="N",
                   help=f"most configurations to enumerate exactly (default {DEFAULT_BUDGET:,}; at most "
                        f"{MAX_BUDGET:,}, about 35 s)")
    p.add_argument("--held", metavar="ID", default=None, help="the anchor the robot holds (what 'it' means)")
    p.add_argument("--weights", metavar="PATH", default=None, help="grounder weights (default: the shipped ones)")
    p.add_argument("--out", metavar="SCENE.json", default=None,
                   help="also write the revised scene (posterior written back) there")
    p.add_argument("--answer", action="append", default=[], metavar="TEXT",
                   help="the person's reply to the question the instruction raises (repeatable: the first "
                        "reply to the first question, and so on), e.g. 'the blue one', 'the second', 'neither'")
    add_risk_argument(p)
    p.add_argument("--json", action="store_true",
                   help="print one JSON document (seconds: inference only; seconds_total: the whole request)")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    t0 = time.perf_counter()
    from ..errors import Errors, InferenceError, ParseError
    from ..files import check_writable

    # 1. the options, against their limits; the output path — before any file is read
    if args.method not in METHODS:
        raise InferenceError(Errors.I024.format(choices=", ".join(METHODS), name=args.method))
    if args.proposal not in PROPOSALS:
        raise InferenceError(Errors.I011.format(choices=", ".join(PROPOSALS), name=args.proposal))
    check_int("top-k", args.top_k, 1, 1 << 16)
    if args.samples is not None:
        check_int("samples", args.samples, 1, MAX_SAMPLES)
    check_int("budget", args.budget, 1, MAX_BUDGET)
    check_int("seed", args.seed, 0, MAX_SEED)
    if args.target_error is not None and not 0.0 < args.target_error < 0.5:
        raise InferenceError(Errors.I012.format(value=args.target_error))
    if args.target_error is not None and args.method not in ("auto", "importance"):
        raise InferenceError(Errors.I025.format(method=args.method))
    if not args.instruction.strip():
        raise ParseError(Errors.L001.format())
    check_answers(args.answer)
    threshold = risk_threshold(args.risk)
    if args.out:
        check_writable(args.out, kind="file")
    timings: dict[str, float] = {}

    def lap(name: str, since: float) -> float:
        now = time.perf_counter()
        timings[name] = round(now - since, 6)
        return now

    # 2. the inputs: the scene (and --held), the instruction — still no torch
    from ..anchoring.scene import load_scene, save_scene

    t = time.perf_counter()
    scene = load_scene(args.scene)
    if args.held is not None:
        scene = scene.with_held(args.held)  # SceneError: held names no anchor
    t = lap("load_scene", t)
    from ..language.cache import parse_cached  # spaCy loads only on a cache miss

    program = parse_cached(args.instruction)
    t = lap("parse", t)

    # 3. the model and 4. inference (its own `seconds`), the grounding under the MAP, the question:
    # a small scene under `auto` in numpy (reasoning/fast.py: the same weights, posterior and
    # answer, without torch's seconds of import), else through torch and Pyro
    from ..reasoning.answer import revise
    from ..reasoning.fast import fast_applicable

    result, backend = None, "torch"
    from ..grounding.form_words import uses_forms  # torch-free (the forms' modules run in torch only)

    if fast_applicable(scene, args.top_k, args.budget, args.method) and not any(
            uses_forms(r) for step in program.steps for r in step.refs()):
        from ..grounding.array_likelihood import ArrayLikelihood
        from ..grounding.arrays import load_arrays
        from ..reasoning.fast import relabel_fast
        from ..resources import grounder_weights

        t = lap("imports", t)  # numpy's modules only
        arrays = load_arrays(args.weights or grounder_weights())  # None: no arrays for these weights
        t = lap("load_grounder", t)
        if arrays is not None:
            likelihood = ArrayLikelihood(arrays, scene, program, held=scene.held)
            t = lap("likelihood_setup", t)
            def rerun(lik):
                return relabel_fast(scene, program, arrays, top_k=args.top_k, budget=args.budget, seed=args.seed,
                                    instruction=args.instruction, likelihood=lik, clarify_threshold=threshold)

            result = rerun(likelihood)
            t = lap("relabel", t)
            backend = "numpy"
    if result is None:
        from ..grounding.likelihood import GroundingLikelihood
        from ..grounding.weights import load_grounder
        from ..reasoning.relabel import relabel

        t = lap("imports", t)  # torch and Pyro, on first use
        grounder = load_grounder(args.weights)
        t = lap("load_grounder", t)
        likelihood = GroundingLikelihood(grounder, scene, program, held=scene.held)
        t = lap("likelihood_setup", t)
        def rerun(lik):
            return relabel(scene, program, lik, grounder=grounder, method=args.method, top_k=args.top_k,
                           samples=args.samples, seed=args.seed, budget=args.budget, proposal=args.proposal,
                           instruction=args.instruction, target_error=args.target_error,
                           clarify_threshold=threshold)

        result = rerun(likelihood)
        t = lap("relabel", t)
    # 5. the person's replies to the questions, in order (reasoning/dialogue.py)
    from ..reasoning.dialogue import Dialogue

    dialogue = Dialogue(result, likelihood, rerun)
    answers = list(args.answer)
    while answers and dialogue.pending is not None:
        result = dialogue.reply(answers.pop(0))
    if args.answer:
        t = lap("dialogue", t)
    timings["inference"] = round(result.seconds, 6)
    if args.out:
        save_scene(revise(scene, result), args.out)
        t = lap("write", t)
    doc = result.to_json()
    post = result.posterior
    if post.extra.get("mc_error") is not None:
        doc["mc_error"] = post.extra["mc_error"]
        doc["target_error"] = post.extra.get("target_error")
    doc["risk"] = {**threshold.to_json(), "default": args.risk is None}
    doc["dialogue"] = dialogue.to_json()
    doc["unused_answers"] = answers  # replies given with no question pending (CONTRACT: not an error)
    doc["backend"] = backend  # numpy (the small-scene path) or torch
    doc["seconds_total"] = round(time.perf_counter() - t0, 6)
    doc["timings"] = timings
    if args.json:
        print_json(doc)
        return 0
    size = _count(doc["configurations"], "configuration") if doc["configurations"] is not None else \
        f"{_count(doc['samples'], 'sample')}, ESS {doc['ess']:.0f}"
    if doc.get("mc_error") is not None:
        size += f", Monte Carlo error {doc['mc_error']:.4f}"
    print(f"{doc['method']}: {size}, log p(g|i) = {doc['log_evidence']:.4f}, "
          f"{doc['seconds'] * 1000:.1f} ms inference, {doc['seconds_total']:.2f} s in all")
    for a in doc["anchors"]:
        post_s = ", ".join(f"{k} {v:.3f}" for k, v in a["posterior"].items())
        mark = f"  RELABELLED {a['before']} -> {a['after']}" if a["relabelled"] else ""
        print(f"  {a['id']:<12} {a['after']:<14} [{post_s}]{mark}")
    for e in doc["dialogue"]:
        print(f"asked: {e['question']}\nreply: {e['answer']!r} ({'understood' if e['understood'] else 'not understood'}"
              f"; referent {_shares(e['posterior_before'])} -> {_shares(e['posterior_after'])})")
    for text in answers:
        print(f"unused answer (no question pending): {text!r}")
    g = doc["grounding"]
    if g is not None:
        print(f"grounded: {str(g.get('grounded')).lower()}")
    if doc.get("reason"):  # why nothing is revised or moved (nothing held, no referent, …)
        print(f"answer: {doc['reason']}")
    if doc["warning"]:
        print(f"warning: {doc['warning']}")
    if doc["clarification"]:
        print(doc["clarification"])
    from .ground import robot_would

    print(robot_would(g, doc["clarification"]))
    return 0


def _shares(d: dict) -> str:
    return ", ".join(f"{k} {v:.3f}" for k, v in d.items())


def _count(n: int, noun: str) -> str:
    """``1 configuration``, ``1,024 configurations``."""
    return f"{n:,} {noun}" + ("" if n == 1 else "s")
