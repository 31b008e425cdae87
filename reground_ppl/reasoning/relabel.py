r"""Relabelling: scene + instruction → revised labels, the grounding under them, and a question
when the referent stays ambiguous (paper §4 and §6, the showcase; CONTRACT.md ``relabel``).

:func:`relabel` runs one inference method on the label model of :mod:`.model`:

* ``exact`` — :func:`~.exact.exact_posterior` (all :math:`N_c` configurations),
* ``pyro`` — the same through Pyro's enumeration (:func:`~.exact.pyro_posterior`),
* ``importance`` — :func:`~.importance.importance_posterior` with a chosen proposal,
* ``paper`` — Eq. 13 literally (:func:`~.paper.eq13`),
* ``auto`` — ``exact`` while :math:`N_c \le` ``budget``, else ``importance``.

Per anchor, ``before`` is the perception's most likely label and ``after`` its label in the joint
MAP configuration :math:`c^*` (for ``paper``: the per-anchor argmax of Eq. 13, which is all the
paper defines); ``relabelled`` is ``before != after``.

**Belief revision** (:func:`revise`, :class:`BeliefState`): the posterior is written back into the
scene's anchors, so that the next instruction starts from it. Within the top-K candidates the
perception's probabilities are replaced by the posterior, scaled to the mass the top-K had; labels
beyond the top-K keep theirs (the model said nothing about them), so each anchor's distribution
still sums to what it did. :class:`BeliefState` also tracks what the robot holds ("pick" → held,
"place" → put down at the grounded position), which is how the paper's sequence "pick up the ball
in front of the can", then "drop it in front of the mug" is run.

**Clarification** (:func:`clarification`): the *referent pattern* of a configuration is which
anchors carry the nouns the instruction names (:class:`~.posterior.ReferentPattern`). When the
posterior mass of the MAP's pattern is below ``threshold`` and two or more anchors each carry one
of those nouns with posterior probability at least ``min_share``, the model cannot tell which
anchor is meant, and a question is returned: "Do you mean the black pot or the white bowl?"
(each anchor described by its colour and current label). Otherwise ``None``. The joint MAP's own
probability is not used: it also shrinks with every unrelated uncertain anchor.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from ..anchoring.scene import Scene
from ..errors import InferenceError
from ..language.program import Program
from .exact import DEFAULT_BUDGET, exact_posterior, pyro_posterior
from .importance import DEFAULT_SAMPLES, PROPOSALS, importance_posterior, make_proposal, program_nouns
from .model import DEFAULT_CHUNK, DEFAULT_TOP_K, Candidates, LogLikelihood
from .paper import eq13
from .posterior import Posterior

__all__ = ["METHODS", "RelabelResult", "relabel", "revise", "clarification", "describe", "BeliefState",
           "CLARIFY_THRESHOLD"]

METHODS = ("auto", "exact", "importance", "paper", "pyro")
CLARIFY_THRESHOLD = 0.75
CLARIFY_MIN_SHARE = 0.1
REPORT_MIN = 1e-3  # beyond the top-K (vocabulary proposal), report labels at least this probable
GroundFn = Callable[[Scene, Program, list[str]], dict]


@dataclass
class AnchorRevision:
    id: str
    prior: dict[str, float]
    posterior: dict[str, float]
    before: str
    after: str

    @property
    def relabelled(self) -> bool:
        return self.before != self.after

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "prior": _rounded(self.prior), "posterior": _rounded(self.posterior),
                "before": self.before, "after": self.after, "relabelled": self.relabelled}


@dataclass
class RelabelResult:
    instruction: str
    scene: Scene
    program: Program
    posterior: Posterior
    top_k: int
    seconds: float
    anchors: list[AnchorRevision]
    grounding: dict | None = None
    clarification: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def method(self) -> str:
        return self.posterior.method

    @property
    def map_configuration(self) -> dict[str, str]:
        return {a.id: a.after for a in self.anchors}

    @property
    def relabelled(self) -> dict[str, tuple[str, str]]:
        return {a.id: (a.before, a.after) for a in self.anchors if a.relabelled}

    def to_json(self) -> dict[str, Any]:
        p = self.posterior
        doc: dict[str, Any] = {
            "instruction": self.instruction,
            "method": self.method,
            "configurations": p.configurations,
            "samples": p.samples,
            "ess": _finite(p.ess),
            "log_evidence": _finite(p.log_evidence),
            "seconds": round(self.seconds, 6),
            "map_configuration": self.map_configuration,
            "anchors": [a.to_json() for a in self.anchors],
            "grounding": self.grounding,
            "clarification": self.clarification,
            # extensions (CONTRACT: extend freely)
            "top_k": self.top_k,
            "held": self.scene.held,
            "map_probability": _finite(p.map_probability) if self.method != "paper" else None,
            "referent_probability": _finite(p.referent_probability),
            "pareto_k": _finite(p.pareto_k),
            "proposal": p.extra.get("proposal"),
            "warning": p.warning,
        }
        if self.method == "paper":
            raw = p.extra["eq13"]
            for j, a in enumerate(doc["anchors"]):
                a["eq13"] = {name: float(raw[j, k]) for k, name in enumerate(p.candidates.labels[j])}
        doc.update(self.extra)
        return doc


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _rounded(d: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 6) for k, v in d.items()}


# --- the entry point --------------------------------------------------------------------------


def relabel(scene: Scene, program: Program, likelihood: Any = None, *, grounder: Any = None,
            ground_fn: GroundFn | None = None, method: str = "auto", top_k: int = DEFAULT_TOP_K,
            samples: int = DEFAULT_SAMPLES, seed: int = 0, budget: int = DEFAULT_BUDGET,
            proposal: str = "instruction", chunk: int = DEFAULT_CHUNK, instruction: str | None = None,
            clarify_threshold: float = CLARIFY_THRESHOLD) -> RelabelResult:
    """Revise ``scene``'s labels given the instruction ``program``.

    :param likelihood: the grounding likelihood — a batched ``loglik(configs)`` or an object with
        ``log_prob`` (``GroundingLikelihood``). Default: ``GroundingLikelihood(grounder, scene,
        program, scene.held)`` with ``grounder`` (default: the shipped weights).
    :param ground_fn: ``(scene, program, labels) → ground --json dict`` for the grounding under the
        MAP labels; default: the grounder's ``ground`` when a grounder is in use, else none.
    :param method: one of :data:`METHODS`. ``top_k``, ``samples``, ``seed``, ``budget``,
        ``proposal`` (:data:`~.importance.PROPOSALS`) and ``chunk`` tune them.
    """
    _validate(method, top_k, samples, seed, budget, proposal)
    if likelihood is None:
        grounder = grounder if grounder is not None else _load_grounder()
        likelihood = _grounding_likelihood(grounder, scene, program)
    if ground_fn is None and grounder is not None:
        ground_fn = _ground_with(grounder)
    loglik: LogLikelihood = likelihood.log_prob if hasattr(likelihood, "log_prob") else likelihood
    nouns = program_nouns(program)
    cands = Candidates.from_scene(scene, top_k)
    if method == "auto":
        method = "exact" if cands.n_configurations <= budget else "importance"
    start = time.perf_counter()
    if method == "exact":
        post = exact_posterior(cands, loglik, budget, chunk, nouns=nouns)
    elif method == "pyro":
        post = pyro_posterior(cands, loglik, budget, chunk=chunk)
    elif method == "paper":
        post = eq13(cands, loglik, budget, chunk)
    else:
        q = make_proposal(proposal, scene, program, top_k, cands)
        post = importance_posterior(q, loglik, samples, seed, chunk, nouns=nouns)
    seconds = time.perf_counter() - start
    anchors = _revisions(scene, cands, post)
    labels = [a.after for a in anchors]
    grounding = ground_fn(scene, program, labels) if ground_fn is not None else None
    if grounding is not None and instruction is not None:
        grounding = {**grounding, "instruction": instruction}
    question = clarification(scene, post, program, clarify_threshold) if method != "paper" else None
    return RelabelResult(instruction if instruction is not None else program.layout(), scene, program, post,
                         top_k, seconds, anchors, grounding, question)


def _validate(method, top_k, samples, seed, budget, proposal) -> None:
    if method not in METHODS:
        raise InferenceError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    for name, value, low in (("top-k", top_k, 1), ("samples", samples, 1), ("budget", budget, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InferenceError(f"{name}: expected an integer >= {low}, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InferenceError(f"seed: expected a non-negative integer, got {seed!r}")
    if proposal not in PROPOSALS:
        raise InferenceError(f"proposal: expected one of {', '.join(PROPOSALS)}, got {proposal!r}")


def _revisions(scene: Scene, cands: Candidates, post: Posterior) -> list[AnchorRevision]:
    target = post.candidates
    map_labels = post.map_labels
    out = []
    for j, a in enumerate(scene.anchors):
        marginal = post.marginal(j)
        prior = dict(zip(target.labels[j], target.prior[j].tolist()))
        if target is cands or target.labels == cands.labels:
            shown = list(cands.labels[j])
        else:  # the full-vocabulary model: the top-K, then whatever else gained mass
            extra = sorted((name for name, p in marginal.items() if p >= REPORT_MIN and name not in cands.labels[j]),
                           key=lambda n: -marginal[n])
            shown = list(cands.labels[j]) + extra
            if map_labels[j] not in shown:
                shown.append(map_labels[j])
        out.append(AnchorRevision(a.id, {n: prior[n] for n in shown}, {n: marginal[n] for n in shown},
                                  a.top_label, map_labels[j]))
    return out


# --- the grounder, imported late (reasoning sits above grounding; tests may run without weights) --


def _load_grounder():
    from ..grounding.weights import load_grounder

    return load_grounder()


def _grounding_likelihood(grounder, scene: Scene, program: Program):
    from ..grounding.likelihood import GroundingLikelihood

    return GroundingLikelihood(grounder, scene, program, held=scene.held)


def _ground_function() -> Callable:
    import importlib

    for name in ("..grounding.ground", "..grounding.executor", "..grounding"):
        try:
            mod = importlib.import_module(name, __package__)
        except ImportError:
            continue
        fn = getattr(mod, "ground", None)
        if callable(fn):
            return fn
    raise ImportError("the grounder's ground() function is not available")


def _ground_with(grounder) -> GroundFn:
    ground = _ground_function()

    def fn(scene: Scene, program: Program, labels: list[str]) -> dict:
        return ground(grounder, scene, program, labels=labels, held=scene.held)

    return fn


# --- clarification ----------------------------------------------------------------------------


def describe(scene: Scene, anchor_ids: list[str]) -> list[str]:
    """Short descriptions "the black pot" (colour + current label), made distinct by the size,
    then the side of the table, then the id, where two would read the same."""
    def word(a, key):
        dist = a.attribute(key)
        return max(dist.items(), key=lambda kv: kv[1])[0] if dist else None

    def name(label: str) -> str:
        return label.replace("_", " ")

    anchors = [scene.anchor(i) for i in anchor_ids]
    base = [" ".join(w for w in (word(a, "color"), name(a.top_label)) if w) for a in anchors]
    if len(set(base)) < len(base):
        base = [" ".join(w for w in (word(a, "size"), word(a, "color"), name(a.top_label)) if w) for a in anchors]
    if len(set(base)) < len(base):
        sides = ["on the left" if a.position[1] > 0 else "on the right" for a in anchors]
        base = [f"{b} {s}" for b, s in zip(base, sides)]
    if len(set(base)) < len(base):
        base = [f"{b} ({a.id})" for b, a in zip(base, anchors)]
    return [f"the {b}" for b in base]


def clarification(scene: Scene, post: Posterior, program: Program, threshold: float = CLARIFY_THRESHOLD,
                  min_share: float = CLARIFY_MIN_SHARE) -> str | None:
    """A question when the instruction's referent stays ambiguous (see the module docstring)."""
    rho = post.referent_probability
    if rho is None or rho >= threshold:
        return None
    order = []
    for step in program.steps:
        for ref in step.refs():
            for r in ref.walk():
                if r.noun in program_nouns(program) and r.noun not in order:
                    order.append(r.noun)
    for noun in order:
        contenders = [(post.label_probability(j, noun), a.id) for j, a in enumerate(scene.anchors)]
        contenders = sorted(((p, i) for p, i in contenders if p >= min_share), key=lambda t: -t[0])[:3]
        if len(contenders) >= 2:
            names = describe(scene, [i for _, i in contenders])
            body = names[0] + " or " + names[1] if len(names) == 2 else ", ".join(names[:-1]) + " or " + names[-1]
            return f"Do you mean {body}?"
    return None


# --- belief revision --------------------------------------------------------------------------


def revise(scene: Scene, result: RelabelResult) -> Scene:
    """The scene with the posterior written back into its anchors' label distributions."""
    post = result.posterior
    target = post.candidates
    new: dict[str, dict[str, float]] = {}
    full = post.extra.get("proposal") == "vocabulary"
    for j, a in enumerate(scene.anchors):
        marginal = post.marginal(j)
        if full:  # the full-vocabulary model replaces the whole distribution
            labels = {n: p for n, p in marginal.items() if p >= 1e-9}
        else:
            mass = sum(a.labels[n] for n in target.labels[j])
            mass = mass if mass > 0 else 1.0 - sum(v for n, v in a.labels.items() if n not in target.labels[j])
            labels = {n: v for n, v in a.labels.items() if n not in target.labels[j]}
            labels.update({n: marginal[n] * mass for n in target.labels[j]})
        total = sum(labels.values())
        if total > 1.0:  # rounding: keep the scene valid
            labels = {n: v / total for n, v in labels.items()}
        new[a.id] = dict(sorted(labels.items(), key=lambda kv: -kv[1]))
    return scene.with_labels(new)


def _act(scene: Scene, result: RelabelResult) -> Scene:
    """What the steps did: a pick holds its target; a place puts the object at its position."""
    g = result.grounding
    if not g or not g.get("grounded"):
        return scene
    for step in g.get("steps", []):
        if step.get("action") == "pick" and step.get("target") is not None:
            scene = scene.with_held(step["target"])
        elif step.get("action") == "place" and step.get("object") is not None:
            obj, pos = step["object"], step.get("position")
            if pos is not None and scene.workspace.contains(pos):
                anchors = tuple(replace(a, position=tuple(float(v) for v in pos)) if a.id == obj else a
                                for a in scene.anchors)
                scene = replace(scene, anchors=anchors)
            if scene.held == obj:
                scene = scene.with_held(None)
    return scene


class BeliefState:
    """A scene that learns from a sequence of instructions (the paper's showcase, Fig. 5).

    ``tell(instruction)`` relabels, writes the posterior back (:func:`revise`) and applies the
    grounded actions (what is held, where a placed object now is); ``history`` keeps every result.
    When the result asks a clarification, the labels are left as they were (the question is
    asked instead of committing to one reading).

    :param likelihood_factory: ``(scene, program) → likelihood``; default the grounder's
        ``GroundingLikelihood``. ``options`` go to :func:`relabel`."""

    def __init__(self, scene: Scene, grounder: Any = None, likelihood_factory: Callable | None = None,
                 ground_fn: GroundFn | None = None, act: bool = True, **options) -> None:
        self.scene = scene
        self.grounder = grounder
        self.likelihood_factory = likelihood_factory
        self.ground_fn = ground_fn
        self.act = act
        self.options = options
        self.history: list[RelabelResult] = []

    def tell(self, instruction: str | Program) -> RelabelResult:
        if isinstance(instruction, str):
            from ..language import parse_instruction

            program, text = parse_instruction(instruction), instruction
        else:
            program, text = instruction, instruction.layout()
        if self.likelihood_factory is not None:
            likelihood = self.likelihood_factory(self.scene, program)
        else:
            if self.grounder is None:
                self.grounder = _load_grounder()
            likelihood = _grounding_likelihood(self.grounder, self.scene, program)
        result = relabel(self.scene, program, likelihood, grounder=self.grounder, ground_fn=self.ground_fn,
                         instruction=text, **self.options)
        # an ambiguous referent is a question for the person, not evidence to revise on
        scene = revise(self.scene, result) if result.clarification is None else self.scene
        self.scene = _act(scene, result) if self.act else scene
        self.history.append(result)
        return result

