"""Evaluation of the grounder on fresh *unconstrained* worlds (paper §5.2) and of the likelihood's
calibration.

* :func:`evaluate` — per scenario, the accuracy of the located cells: a sample is correct when
  every top-level expression (the pick's target; for a place also the reference) is located in its
  one expected cell (the most probable cell, as the paper predicts). Also per scenario
  ``target_accuracy``, ``reference_accuracy`` (place steps) and — through the spaCy parser —
  ``parser_accuracy``: each sample's program is rendered into English (:func:`~.data.render`),
  parsed back (:func:`~reground_ppl.language.parse_instruction`), and the *parsed* program is
  executed; ``parse_exact`` is the share parsed back to exactly the ground-truth program.
* :func:`calibration_report` — on held-out worlds (half positive, a quarter absent, a quarter
  ambiguous) the expected calibration error (15 equal-width bins) and the AUROC of
  ``p(g | c, i)`` for "grounded".
"""

from __future__ import annotations

import random
from typing import Callable

import torch

from ..errors import RegroundError
from .data import GridBuilder, Sample, generate_batch, render
from .executor import Grounder
from .likelihood import calibrated_log_prob
from .train import calibration_features, predictions

__all__ = ["evaluate", "evaluate_forms", "calibration_report", "forms_calibration_report", "expected_calibration_error",
           "auroc"]


def _correct(trees) -> list[bool]:
    return [len(exp) == 1 and p == next(iter(exp)) for p, exp, _ in trees]


def evaluate(grounder: Grounder, scenarios=(1, 2, 3, 4, 5, 6), samples: int = 2000, seed: int = 7,
             parser: bool = True, progress: Callable[[int, int], None] | None = None) -> dict:
    """CONTRACT.md's ``eval --json`` document for ``samples`` fresh unconstrained worlds a scenario."""
    builder = GridBuilder(grounder.spec, grounder.vocab, alone=True)  # as a scene is grounded
    parse = None
    if parser:
        try:
            from ..language import parse_instruction as parse
        except ImportError:  # pragma: no cover - the parser ships with the package
            parse = None
    out: dict = {"scenarios": {}, "split": "unconstrained", "seed": seed}
    for n, s in enumerate(scenarios):
        data = generate_batch(s, samples, seed * 1000 + s, None)
        preds = predictions(grounder, data, builder)
        ok = [all(_correct(t)) for t in preds]
        target = [_correct(t)[0] for t in preds]
        refs = [c for smp, t in zip(data, preds) for c, is_ref in zip(_correct(t), _is_reference(smp)) if is_ref]
        doc = {"accuracy": _mean(ok), "samples": samples, "target_accuracy": _mean(target),
               "reference_accuracy": _mean(refs) if refs else None, "place_samples": len(refs)}
        if parse is not None:
            doc.update(_parser_accuracy(grounder, data, parse, builder, random.Random(seed * 1000 + s + 500)))
        out["scenarios"][str(s)] = doc
        if progress:
            progress(n + 1, len(scenarios))
    return out


def evaluate_forms(grounder: Grounder, scenarios=None, samples: int = 2000, seed: int = 7, parser: bool = True,
                   progress: Callable[[int, int], None] | None = None) -> dict:
    """Per form scenario (:data:`~.forms_data.FORM_SCENARIOS`), the accuracy on ``samples`` fresh
    unconstrained worlds with the ground-truth program and through the parser (each program
    rendered by :func:`~.forms_data.render_form` and parsed back)."""
    from .forms_data import FORM_SCENARIOS, generate_form_batch, render_form, runnable_scenarios

    scenarios = tuple(scenarios or runnable_scenarios(grounder.forms))
    builder = GridBuilder(grounder.spec, grounder.vocab, alone=True)  # as a scene is grounded
    parse = None
    if parser:
        from ..language import parse_instruction as parse
    out: dict = {"scenarios": {}, "split": "unconstrained", "seed": seed}
    missing = [n for n in FORM_SCENARIOS if n not in runnable_scenarios(grounder.forms)]
    if missing:
        out["not_run"] = {n: "the forms weights predate this scenario's module" for n in missing}
    for name in scenarios:
        n = FORM_SCENARIOS.index(name)  # each scenario's seeds stay what they are whichever are run
        data = generate_form_batch(name, samples, seed * 1000 + 100 + n, None)
        preds = predictions(grounder, data, builder)
        doc = {"accuracy": _mean(all(_correct(t)) for t in preds), "samples": samples}
        if parse is not None:
            rng = random.Random(seed * 1000 + 600 + n)
            parsed, exact = [], 0
            for smp in data:
                try:
                    prog = parse(render_form(smp.program, rng))
                except RegroundError:
                    parsed.append(None)
                    continue
                exact += prog == smp.program
                parsed.append(Sample(smp.scenario, smp.kind, smp.variant, smp.world, prog, smp.targets))
            live = [k for k, p in enumerate(parsed) if p is not None]
            ok = [False] * len(data)
            for k, t in zip(live, predictions(grounder, [parsed[k] for k in live], builder) if live else []):
                ok[k] = all(_correct(t))
            doc.update(parser_accuracy=_mean(ok), parse_exact=round(exact / max(len(data), 1), 6))
        out["scenarios"][name] = doc
        if progress:
            progress(len(out["scenarios"]), len(scenarios))
    return out


def forms_calibration_report(grounder: Grounder, samples: int = 4000, seed: int = 11) -> dict:
    """ECE and AUROC of ``p(g | c, i)`` on held-out unconstrained form worlds (every scenario in
    turn; half positive, half absent — a target changed to another category)."""
    from .forms_data import FORM_SCENARIOS, generate_form_batch, runnable_scenarios

    builder = GridBuilder(grounder.spec, grounder.vocab, alone=True)  # as a scene is grounded
    per = max(samples // len(FORM_SCENARIOS), 1)
    run = runnable_scenarios(grounder.forms)
    data = [s for k, name in enumerate(FORM_SCENARIOS) if name in run
            for s in generate_form_batch(name, per, seed * 1000 + k, None, 0.5)]
    z, y = calibration_features(grounder, data, builder)
    cal = torch.stack([grounder.calibration_for(s.program) for s in data]).to(z.dtype)  # (N, 2): each its family's
    p = calibrated_log_prob(z, cal.T).exp()
    return {"samples": len(data), "seed": seed, "split": "unconstrained", "ece": round(expected_calibration_error(p, y), 6),
            "auroc": round(auroc(p, y), 6), "grounded_rate": round(float(y.mean()), 6)}


def _is_reference(sample: Sample) -> list[bool]:
    """Per top-level expression: is it a place step's reference?"""
    flags = []
    for step in sample.program.steps:
        for ref in step.refs():
            flags.append(getattr(step, "reference", None) is ref)
    return flags


def _mean(xs) -> float:
    xs = list(xs)
    return round(sum(xs) / len(xs), 6) if xs else float("nan")


def _parser_accuracy(grounder: Grounder, data: list[Sample], parse, builder: GridBuilder, rng: random.Random) -> dict:
    parsed: list[Sample | None] = []
    exact = 0
    for smp in data:
        text = render(smp.program, rng, grounder.vocab)
        try:
            prog = parse(text)
        except RegroundError:
            parsed.append(None)
            continue
        exact += prog == smp.program
        n_refs = sum(len(st.refs()) for st in prog.steps)
        if n_refs != len(smp.targets):
            parsed.append(None)
            continue
        parsed.append(Sample(smp.scenario, smp.kind, smp.variant, smp.world, prog, smp.targets))
    ok = [False] * len(data)
    live = [k for k, p in enumerate(parsed) if p is not None]
    if live:
        preds = predictions(grounder, [parsed[k] for k in live], builder)
        for k, t in zip(live, preds):
            ok[k] = all(_correct(t))
    return {"parser_accuracy": _mean(ok), "parse_exact": round(exact / max(len(data), 1), 6)}


# --- calibration ----------------------------------------------------------------------------------


def expected_calibration_error(p: torch.Tensor, y: torch.Tensor, bins: int = 15) -> float:
    """``Σ_b |B_b|/n · |mean(y) − mean(p)|`` over equal-width bins of ``p``."""
    p, y = p.double(), y.double()
    edges = torch.linspace(0, 1, bins + 1, dtype=torch.float64)
    idx = torch.bucketize(p, edges[1:-1], right=False)
    ece = 0.0
    for b in range(bins):
        m = idx == b
        if m.any():
            ece += float(m.double().mean() * (y[m].mean() - p[m].mean()).abs())
    return ece


def auroc(score: torch.Tensor, y: torch.Tensor) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative), ties counted half."""
    pos, neg = score[y > 0.5].double(), score[y <= 0.5].double()
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    greater = (pos.view(-1, 1) > neg.view(1, -1)).double().mean()
    ties = (pos.view(-1, 1) == neg.view(1, -1)).double().mean()
    return float(greater + 0.5 * ties)


def calibration_report(grounder: Grounder, samples: int = 4000, seed: int = 11, constrained: bool = False) -> dict:
    """ECE and AUROC of ``p(g | c, i)`` on held-out scenario-6 worlds (50 % positive, 25 % absent,
    25 % ambiguous), unconstrained unless ``constrained``."""
    builder = GridBuilder(grounder.spec, grounder.vocab, alone=True)  # as a scene is grounded
    cons = getattr(grounder, "constraints", None) if constrained else None
    data = generate_batch(6, samples, seed, cons, negative_rate=0.5)
    z, y = calibration_features(grounder, data, builder)
    logp = calibrated_log_prob(z, grounder.calibration)
    p = logp.exp()
    variants = {v: [k for k, d in enumerate(data) if d.variant == v] for v in ("positive", "absent", "ambiguous")}
    return {"samples": samples, "seed": seed, "split": "constrained" if constrained else "unconstrained",
            "ece": round(expected_calibration_error(p, y), 6), "auroc": round(auroc(p, y), 6),
            "mean_p": {v: round(float(p[idx].mean()), 6) for v, idx in variants.items() if idx},
            "grounded_rate": round(float(y.mean()), 6)}

