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

import torch

from ..anchoring.scene import Scene
from ..errors import InferenceError
from ..language.program import Program
from .exact import DEFAULT_BUDGET, exact_posterior, pyro_posterior
from .importance import DEFAULT_SAMPLES, PROPOSALS, importance_posterior, make_proposal, program_nouns
from .limits import MAX_BUDGET, MAX_SAMPLES, MAX_SEED, METHODS, TARGET_ERROR, check_int
from .model import DEFAULT_CHUNK, DEFAULT_TOP_K, Candidates, LogLikelihood
from .paper import eq13
from .posterior import Posterior

__all__ = ["METHODS", "RelabelResult", "relabel", "revise", "clarification", "describe", "BeliefState",
           "CLARIFY_THRESHOLD", "Decision", "decide", "referent_shares", "NO_REFERENT_P", "KEEP_PRIOR"]

CLARIFY_THRESHOLD = 2 / 3  # ask when the best reading is less than twice as likely as all others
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
            samples: int | None = None, seed: int = 0, budget: int = DEFAULT_BUDGET,
            proposal: str = "instruction", chunk: int = DEFAULT_CHUNK, instruction: str | None = None,
            clarify_threshold: float = CLARIFY_THRESHOLD, target_error: float | None = None) -> RelabelResult:
    """Revise ``scene``'s labels given the instruction ``program``.

    :param likelihood: the grounding likelihood — a batched ``loglik(configs)`` or an object with
        ``log_prob`` (``GroundingLikelihood``). Default: ``GroundingLikelihood(grounder, scene,
        program, scene.held)`` with ``grounder`` (default: the shipped weights).
    :param ground_fn: ``(scene, program, labels) → ground --json dict`` for the grounding under the
        MAP labels; default: the grounder's ``ground`` when a grounder is in use, else none.
    :param method: one of :data:`METHODS`. ``top_k``, ``samples``, ``seed``, ``budget``,
        ``proposal`` (:data:`~.importance.PROPOSALS`) and ``chunk`` tune them.
    :param samples: importance samples (default 10,000), or the most to draw with a target error.
    :param target_error: importance sampling in rounds until the largest marginal's Monte Carlo
        standard error is at most this (:func:`~.importance.importance_posterior`); ``auto``
        uses :data:`~.limits.TARGET_ERROR` (0.005) when it samples.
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
    auto = method == "auto"
    if auto:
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
        post = importance_posterior(q, loglik, samples, seed, chunk, nouns=nouns,
                                    target_error=TARGET_ERROR if auto and target_error is None else target_error)
    anchors = _revisions(scene, cands, post)
    decision = decide(scene, program, post, likelihood if hasattr(likelihood, "referent_probabilities") else None,
                      clarify_threshold, seed=seed) if method != "paper" else None
    if decision is not None:
        kept = set(decision.kept)
        anchors = [replace(a, after=a.before) if a.id in kept else a for a in anchors]
    seconds = time.perf_counter() - start
    labels = [a.after for a in anchors]
    grounding = ground_fn(scene, program, labels) if ground_fn is not None else None
    if grounding is not None and instruction is not None:
        grounding = {**grounding, "instruction": instruction}
    if decision is not None:
        question = decision.question
        extra = decision.to_json()
    else:
        question, extra = None, {}
    return RelabelResult(instruction if instruction is not None else program.layout(), scene, program, post,
                         top_k, seconds, anchors, grounding, question, extra)


def _validate(method, top_k, samples, seed, budget, proposal) -> None:
    if method not in METHODS:
        raise InferenceError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1:
        raise InferenceError(f"top-k: expected an integer >= 1, got {top_k!r}")
    # the limits (reasoning/limits.py), refused before any work
    if samples is not None:
        check_int("samples", samples, 1, MAX_SAMPLES)
    check_int("budget", budget, 1, MAX_BUDGET)
    check_int("seed", seed, 0, MAX_SEED)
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


# --- the answer: no referent, the uniqueness of "the", clarification ------------------------------


@dataclass
class Decision:
    """What the answer makes of the posterior (:func:`decide`).

    ``outcome``: ``"grounded"``, ``"no referent"`` (no labelling grounds the instruction: nothing is
    revised), ``"nothing held"`` ("it" names no object: nothing is revised) or ``"ambiguous"`` (a
    question is asked). ``kept``: anchors whose MAP relabel the answer withholds. ``referents``: per
    expression (walk order) the posterior share of each anchor being its referent (≥ 0.001)."""

    outcome: str
    question: str | None = None
    reason: str | None = None
    kept: tuple[str, ...] = ()
    referents: list[dict[str, float]] = field(default_factory=list)
    map_likelihood: float | None = None

    @property
    def referent_probability(self) -> float | None:
        """How sure the answer is of its referents: the smallest top share over the expressions."""
        if self.outcome in ("no referent", "nothing held"):
            return 0.0
        if not self.referents:
            return None
        return min(max(r.values(), default=0.0) for r in self.referents)

    def to_json(self) -> dict[str, Any]:
        return {"outcome": self.outcome, "reason": self.reason,
                "referent_probability": _finite(self.referent_probability),
                "referents": [_rounded(r) for r in self.referents], "withheld": list(self.kept),
                "map_likelihood": _finite(self.map_likelihood)}


NO_REFERENT_P = 0.1  # p(g | c*, i) below this: the instruction fits no labelling
KEEP_PRIOR = 0.65  # an anchor perceived at least this sure as a named noun is not relabelled away
REFERENT_ENUM = 4096  # configurations of the instruction's candidate anchors enumerated for referents
REFERENT_SAMPLES = 4096  # else drawn from the posterior marginals and reweighted
MATERIAL = 1e-3  # referent shares reported


def _nothing_held(scene: Scene, program: Program) -> bool:
    from ..language.program import IT, Pick

    held = scene.held
    for step in program.steps:
        if isinstance(step, Pick):
            held = "picked"
        elif step.object == IT and held is None:
            return True
    return False


def _named_noun_index(likelihood, noun: str) -> int:
    return likelihood.grounder.vocab.noun_names.index(noun)


def referent_shares(likelihood, post: Posterior, program: Program, seed: int = 0,
                    fixed: dict[int, int] | None = None) -> list[dict[str, float]]:
    r"""Per top-level expression ``r`` of the program (step by step), :math:`P(\text{ref}_r = a \mid g, i)`.

    .. math:: P(\text{ref}_r = a \mid g, i) = \sum_c p(c \mid g, i)\, \pi_{r,c}(a)

    with :math:`\pi_{r,c}` the Locate softmax over the occupied cells under configuration ``c``
    (:meth:`GroundingLikelihood.referent_probabilities`; a shared cell's share goes to its anchors
    carrying the expression's noun). The sum runs over the candidates of the anchors that list a
    named noun (the others held at their MAP label): all of them while there are at most
    :data:`REFERENT_ENUM`, else :data:`REFERENT_SAMPLES` draws from the posterior marginals,
    self-normalised. ``fixed`` pins anchors (index → candidate position)."""
    cands = post.candidates
    nouns = program_nouns(program)
    fixed = fixed or {}
    relevant = [j for j in range(cands.n_anchors) if j not in fixed and any(n in nouns for n in cands.labels[j])]
    base = post.map_index.clone()
    for j, k in fixed.items():
        base[j] = k
    sizes = [cands.sizes[j] for j in relevant]
    total = math.prod(sizes) if relevant else 1
    log_q = None
    if total <= REFERENT_ENUM:
        idx = base.repeat(total, 1)
        rest = torch.arange(total)
        for col, size in zip(reversed(relevant), reversed(sizes)):  # mixed radix, last fastest
            idx[:, col] = rest % size
            rest = rest // size
    else:
        gen = torch.Generator().manual_seed(seed)
        probs = post.marginals[relevant].clamp(min=1e-12)
        draws = torch.multinomial(probs, REFERENT_SAMPLES, replacement=True, generator=gen).T  # (S, R)
        idx = base.repeat(REFERENT_SAMPLES, 1)
        idx[:, relevant] = draws
        log_q = torch.log(probs).gather(1, draws.T).sum(0)
    configs = cands.to_nouns(idx)
    log_w = likelihood.log_prob(configs).double() + cands.log_prior_of(idx)
    if log_q is not None:
        log_w = log_w - log_q
    w = torch.softmax(log_w, dim=0)
    pis = likelihood.referent_probabilities(configs)
    ids = [a.id for a in likelihood.scene.anchors]
    cell = likelihood.cell_of_anchor
    out = []
    # one answer per top-level expression: the list holds nested expressions too (walk order)
    for ref, pi in zip(likelihood.refs, (pis[k] for k in likelihood.top_slots)):
        carries = (configs == _named_noun_index(likelihood, ref.noun)).double()  # (B, N)
        per_cell = torch.zeros(pi.shape, dtype=torch.float64).index_add_(1, cell, carries)
        in_cell = torch.zeros(pi.shape[1], dtype=torch.float64).index_add_(0, cell, torch.ones(len(ids), dtype=torch.float64))
        frac = torch.where(per_cell[:, cell] > 0, carries / per_cell[:, cell].clamp(min=1),
                           1.0 / in_cell[cell].expand_as(carries))
        share = (w.unsqueeze(1) * pi[:, cell] * frac).sum(0)
        out.append({ids[j]: float(share[j]) for j in torch.argsort(share, descending=True).tolist()
                    if float(share[j]) >= MATERIAL})
    return out


def _contradicts(anchor, ref) -> bool:
    """Whether ``anchor`` lacks an adjective the person said (its attribute gives the word < 0.2)."""
    from ..vocabulary import vocabulary

    v = vocabulary()
    for word in ref.adjectives:
        kind = v.adjective(word).kind
        key = {"colour": "color", "size": "size", "shape": "shape"}.get(kind)
        dist = anchor.attribute(key) if key else {}
        if dist and sum(p for w, p in dist.items() if w in v.group_of(word) or w == word) < 0.2:
            return True
    return False


def decide(scene: Scene, program: Program, post: Posterior, likelihood: Any = None,
           threshold: float = CLARIFY_THRESHOLD, min_share: float = CLARIFY_MIN_SHARE, seed: int = 0) -> Decision:
    r"""The answer the posterior supports.

    1. **Nothing held** — a step says "it" and the robot holds nothing: nothing is revised.
    2. **No referent** — under the MAP configuration :math:`c^*` the grounding probability
       :math:`p(g \mid c^*, i)` is below :data:`NO_REFERENT_P` and some expression's Locate puts
       less than half its mass on occupied cells (:meth:`GroundingLikelihood.occupied_mass`; two
       equally good anchors keep it near 1 — that is ambiguity, step 4): no labelling grounds the
       instruction, the posterior only redistributes the floor, and nothing is revised.
    3. **The uniqueness of "the"** — the MAP relabels an anchor *away* from a noun the instruction
       names although perception gave that noun at least :data:`KEEP_PRIOR`: that relabel serves
       only to make "the N" unique, so it is withheld and the person is asked which one is meant.
    4. **Clarification** — per expression, the posterior share of each anchor being its referent
       (:func:`referent_shares`); when the largest is below ``threshold``, the anchors with a share
       of at least ``min_share`` that do not contradict a said adjective are offered.

    Without a likelihood that exposes referents (a rule-based one), 2–4 fall back to the label
    pattern rule of :func:`clarification`."""
    if _nothing_held(scene, program):
        return Decision("nothing held", reason="nothing is held: 'it' names no object",
                        kept=tuple(a.id for a in scene.anchors))
    cands = post.candidates
    if likelihood is None:
        q = clarification(scene, post, program, threshold, min_share)
        return Decision("ambiguous" if q else "grounded", q)
    map_nouns = cands.to_nouns(post.map_index.unsqueeze(0))
    map_lik = math.exp(float(likelihood.log_prob(map_nouns)[0]))
    ids = [a.id for a in scene.anchors]
    mass = likelihood.occupied_mass(map_nouns)[0] if likelihood.refs else torch.ones(0)
    if map_lik < NO_REFERENT_P and bool((mass < 0.5).any()):  # low, and not because of two fits
        refs = referent_shares(likelihood, post, program, seed)
        # mass columns are in walk order (nested after their parent): name the innermost failure,
        # the cause ("the ball in front of the spoon" fails because there is no spoon)
        missing = likelihood.expressions[int(torch.nonzero(mass < 0.5).max())].noun
        what = f"'the {missing.replace('_', ' ')}'" if missing else "the instruction"
        return Decision("no referent", reason=f"no object fits {what} under any labelling (p = {map_lik:.3g})",
                        kept=tuple(ids), referents=refs, map_likelihood=map_lik)
    nouns = program_nouns(program)
    fixed = {}
    for j, a in enumerate(scene.anchors):
        before, after = a.top_label, cands.labels[j][int(post.map_index[j])]
        if before != after and before in nouns and before in cands.labels[j] \
                and a.labels.get(before, 0.0) >= KEEP_PRIOR:
            fixed[j] = cands.labels[j].index(before)
    refs = referent_shares(likelihood, post, program, seed, fixed)
    kept = tuple(ids[j] for j in fixed)
    for ref, shares in zip(likelihood.refs, refs):
        top = max(shares.values(), default=0.0)
        if top >= threshold and not (fixed and ref.noun in {scene.anchors[j].top_label for j in fixed}):
            continue
        options = [i for i, p in shares.items() if p >= min_share and not _contradicts(scene.anchor(i), ref)][:3]
        if len(options) >= 2:
            return Decision("ambiguous", _question(scene, options, ref), f"'the {ref.noun}' could be any of "
                            f"{', '.join(options)}", kept, refs, map_lik)
    return Decision("grounded", None, None, kept, refs, map_lik)


def _question(scene: Scene, options: list[str], ref) -> str:
    names = describe(scene, options)
    body = names[0] + " or " + names[1] if len(names) == 2 else ", ".join(names[:-1]) + " or " + names[-1]
    return f"Do you mean {body}?"


def describe(scene: Scene, anchor_ids: list[str]) -> list[str]:
    """Descriptions that tell the options apart: colour + current label ("the black pot"), then
    the size, then the nearest clearly named neighbour ("the banana next to the plate"), then the
    position in a left-to-right order ("the leftmost banana", "the second banana from the left"),
    and the id only where all of these read the same."""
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
        base = _by_neighbour(scene, anchors, base) or _by_order(anchors, base)
    if len(set(base)) < len(base):
        base = [f"{b} ({a.id})" for b, a in zip(base, anchors)]
    return [f"the {b}" for b in base]


def _by_neighbour(scene: Scene, anchors: list, base: list[str]) -> list[str] | None:
    """``base`` + "next to / near the N", N the nearest anchor whose top label no other anchor has."""
    counts: dict[str, int] = {}
    for a in scene.anchors:
        counts[a.top_label] = counts.get(a.top_label, 0) + 1
    chosen = {a.id for a in anchors}
    landmarks = [a for a in scene.anchors if counts[a.top_label] == 1 and a.id not in chosen]
    if not landmarks:
        return None
    out = []
    for a, b in zip(anchors, base):
        near = min(landmarks, key=lambda m: math.dist(a.position[:2], m.position[:2]))
        d = math.dist(a.position[:2], near.position[:2])
        out.append(f"{b} {'next to' if d <= 0.1 else 'nearest to'} the {near.top_label.replace('_', ' ')}")
    return out if len(set(out)) == len(out) else None


def _by_order(anchors: list, base: list[str]) -> list[str]:
    """Ordinal position from the left (+y) among the options."""
    order = sorted(range(len(anchors)), key=lambda i: -anchors[i].position[1])
    rank = {i: r for r, i in enumerate(order)}
    words = ["leftmost", "second from the left", "third from the left"]
    out = []
    for i, b in enumerate(base):
        r = rank[i]
        if r == len(anchors) - 1:
            out.append(f"rightmost {b}")
        elif r == 0:
            out.append(f"leftmost {b}")
        else:
            out.append(f"{b} {words[r] if r < len(words) else f'number {r + 1} from the left'}")
    return out


def clarification(scene: Scene, post: Posterior, program: Program, threshold: float = CLARIFY_THRESHOLD,
                  min_share: float = CLARIFY_MIN_SHARE, likelihood: Any = None) -> str | None:
    """A question when the instruction's referent stays ambiguous, else ``None``.

    With ``likelihood`` (one that exposes referents, e.g. ``GroundingLikelihood``) this is
    :func:`decide`'s question. Without, the label pattern rule: when the posterior mass of the MAP's
    referent pattern is below ``threshold``, the anchors carrying a named noun with posterior at
    least ``min_share`` are offered."""
    if likelihood is not None and hasattr(likelihood, "referent_probabilities"):
        return decide(scene, program, post, likelihood, threshold, min_share).question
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
    """The scene with the posterior written back into its anchors' label distributions — unchanged
    where the answer is "no referent" or "nothing held", and for anchors whose relabel it withholds."""
    post = result.posterior
    target = post.candidates
    new: dict[str, dict[str, float]] = {}
    full = post.extra.get("proposal") == "vocabulary"
    if result.extra.get("outcome") in ("no referent", "nothing held"):
        return scene  # the evidence supports no labelling: nothing to revise
    withheld = set(result.extra.get("withheld", ()))
    for j, a in enumerate(scene.anchors):
        if a.id in withheld:
            new[a.id] = dict(a.labels)
            continue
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

