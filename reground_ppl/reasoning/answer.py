r"""The answer of a relabelling, shared by both inference backends and free of torch: the result
types, the decision rules on the posterior (paper §4 and §6; CONTRACT.md ``relabel``), the
descriptions a question uses, and belief revision.

:mod:`~reground_ppl.reasoning.relabel` (torch and Pyro: exact enumeration, Pyro, importance sampling, Eq. 13) and
:mod:`.fast` (numpy exact enumeration for small scenes, the command line's cold start) compute a
posterior; everything after it — which relabels stand (:func:`decide`), the question to ask, the
revision written back (:func:`revise`), the JSON — is this one module, so both backends answer
alike by construction. The rules only read plain numbers off the posterior and the likelihood
(``log_prob``, ``occupied_mass`` of the MAP configuration; the referent shares of
:func:`~.relabel.referent_shares` or :func:`~.fast.referent_shares`, whichever backend the
likelihood belongs to).

**Decision** (:func:`decide`) and **clarification** (:func:`clarification`): see their docstrings.
**Belief revision** (:func:`revise`): within the top-K candidates the perception's probabilities
are replaced by the posterior, scaled to the mass the top-K had; labels beyond the top-K keep theirs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from ..anchoring.scene import Scene
from ..language.program import Pick, Place, Program, is_region, referent
from ..vocabulary import vocabulary
from .result import Posterior

__all__ = ["CLARIFY_THRESHOLD", "CLARIFY_MIN_SHARE", "REPORT_MIN", "GroundFn", "AnchorRevision", "RelabelResult",
           "Decision", "NO_REFERENT_P", "KEEP_PRIOR", "REFERENT_ENUM", "REFERENT_SAMPLES", "MATERIAL",
           "program_nouns", "decide", "clarification", "describe", "revise", "finish"]


def program_nouns(program: Program) -> set[str]:
    """The category nouns a program names (every referring expression, nested ones too)."""
    generic = {n.name for n in vocabulary().nouns if n.generic}
    return {r.noun for step in program.steps for ref in step.refs() for r in ref.walk()} - generic


CLARIFY_THRESHOLD = 2 / 3  # ask when the best reading is less than twice as likely as all others
CLARIFY_MIN_SHARE = 0.1
REPORT_MIN = 1e-3  # beyond the top-K (vocabulary proposal), report labels at least this probable
GroundFn = Callable[[Scene, Program, list[str]], dict]


@dataclass
class AnchorRevision:
    """One anchor's revision: its prior and posterior over the candidate labels, the prior's most likely label
    (``before``) and its label in the joint MAP (``after``)."""
    id: str
    prior: dict[str, float]
    posterior: dict[str, float]
    before: str
    after: str

    @property
    def relabelled(self) -> bool:
        """Whether the MAP label differs from the prior's most likely one."""
        return self.before != self.after

    def to_json(self) -> dict[str, Any]:
        """The entry of ``relabel --json``'s ``anchors``."""
        return {"id": self.id, "prior": _rounded(self.prior), "posterior": _rounded(self.posterior),
                "before": self.before, "after": self.after, "relabelled": self.relabelled}


@dataclass
class RelabelResult:
    """The result of :func:`~reground_ppl.reasoning.relabel.relabel`: the posterior, each anchor's revision,
    the grounding under the MAP labelling and the question to ask, if any. :meth:`to_json` is the ``relabel
    --json`` document."""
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
        """The inference method used."""
        return self.posterior.method

    @property
    def map_configuration(self) -> dict[str, str]:
        """The joint MAP labelling, anchor id → label."""
        return {a.id: a.after for a in self.anchors}

    @property
    def relabelled(self) -> dict[str, tuple[str, str]]:
        """The relabelled anchors, id → (before, after)."""
        return {a.id: (a.before, a.after) for a in self.anchors if a.relabelled}

    def to_json(self) -> dict[str, Any]:
        """The ``relabel --json`` document."""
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


def _revisions(scene: Scene, cands: Any, post: Posterior) -> list[AnchorRevision]:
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
    options: tuple[str, ...] = ()  # what the question offers, in the order it names them
    expression: int | None = None  # the expression asked about (index into the likelihood's refs)

    @property
    def referent_probability(self) -> float | None:
        """How sure the answer is of its referents: the smallest top share over the expressions."""
        if self.outcome in ("no referent", "nothing held"):
            return 0.0
        if not self.referents:
            return None
        return min(max(r.values(), default=0.0) for r in self.referents)

    def to_json(self) -> dict[str, Any]:
        """The decision's fields of ``relabel --json``: outcome, reason, referent probability and shares,
        withheld anchors."""
        return {"outcome": self.outcome, "reason": self.reason,
                "referent_probability": _finite(self.referent_probability),
                "referents": [_rounded(r) for r in self.referents], "withheld": list(self.kept),
                "map_likelihood": _finite(self.map_likelihood), "options": list(self.options),
                "expression": self.expression}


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
           threshold: float | None = None, min_share: float = CLARIFY_MIN_SHARE, seed: int = 0,
           shares: Callable | None = None) -> Decision:
    r"""The answer the posterior supports.

    1. **Nothing held** — a step says "it" and the robot holds nothing: nothing is revised.
    2. **No referent** — under the MAP configuration :math:`c^*` the grounding probability
       :math:`p(g \mid c^*, i)` is below :data:`NO_REFERENT_P` and some expression's Locate puts
       less than half its mass on occupied cells (:meth:`GroundingLikelihood.occupied_mass`; two
       equally good anchors keep it near 1 — that is ambiguity, step 4): no labelling grounds the
       instruction, the posterior only redistributes the floor, and nothing is revised.
    3. **The uniqueness of "the"** — the MAP relabels an anchor *away* from a noun the instruction
       names although perception gave that noun at least :data:`KEEP_PRIOR`: that relabel serves
       only to make "the N" unique, so it is withheld and the person is asked which one is meant
       (once a reply has said which one, nothing is withheld for that noun).
    4. **Clarification** — per expression, the posterior share of each anchor being its referent
       (:func:`referent_shares`); when the largest is below ``threshold``, the anchors with a share
       of at least ``min_share`` that do not contradict a said adjective are offered (one of them
       alone as a yes/no question).

    ``threshold``: a share, or a stated risk's :class:`~.risk.RiskRule` (its share for the scene's
    class; after a reply, the clear class's); default the rule calibrated for the default risk (:func:`~.risk.default_threshold`;
    ``reground relabel --risk EPS``), which replaced the fixed :data:`CLARIFY_THRESHOLD`.

    ``shares``: the referent shares of the likelihood's backend (:func:`~.fast.referent_shares` or
    :func:`~.relabel.referent_shares`), passed by the backend so that this module needs neither.
    Without a likelihood that exposes referents (a rule-based one), 2–4 fall back to the label
    pattern rule of :func:`clarification`."""
    if threshold is None:
        from .risk import default_threshold

        threshold = default_threshold()
    if hasattr(threshold, "for_scene"):  # a stated risk's rule: the share calibrated for this class of scene
        # once the person has said which one is meant the step goes on as if the instruction had
        # been clear: the clear class's share (the contested one is calibrated on unanswered steps)
        answered_now = bool(getattr(likelihood, "answered", ()))
        threshold = threshold.for_class("clear") if answered_now else threshold.for_scene(scene, program)
    if _nothing_held(scene, program):
        return Decision("nothing held", reason="nothing is held: 'it' names no object",
                        kept=tuple(a.id for a in scene.anchors))
    cands = post.candidates
    if likelihood is None:
        q = clarification(scene, post, program, CLARIFY_THRESHOLD if threshold is None else threshold, min_share)
        return Decision("ambiguous" if q else "grounded", q)
    if shares is None:
        raise TypeError("decide: with a likelihood, pass its backend's referent_shares as shares=")
    referent_shares = shares
    map_nouns = cands.to_nouns(post.map_index[None])  # (1, N), a torch or numpy row alike
    map_lik = math.exp(float(likelihood.log_prob(map_nouns)[0]))
    ids = [a.id for a in scene.anchors]
    mass = [float(m) for m in likelihood.occupied_mass(map_nouns)[0]] if likelihood.refs else []
    # a place of the table or a part of a whole is a region, not a referent: its mass says nothing
    counted = getattr(likelihood, "counted", None) or [True] * len(mass)
    empty = [k for k, m in enumerate(mass) if m < 0.5 and counted[k]]
    if map_lik < NO_REFERENT_P and empty:  # low, and not because of two fits
        refs = referent_shares(likelihood, post, program, seed)
        # mass columns are in walk order (nested after their parent): name the innermost failure,
        # the cause ("the ball in front of the spoon" fails because there is no spoon)
        missing = likelihood.expressions[max(empty)]
        what = f"'the {missing.noun.replace('_', ' ')}'" if missing.noun else "the instruction"
        if getattr(missing, "count", None) is not None:  # "both moka pots" with three, or one, of them
            what += f" as one of exactly {missing.count}, counted from the left,"
        moved = [st.object for st in program.steps if isinstance(st, (Pick, Place)) and not isinstance(st.object, str)]
        if missing not in moved:  # a part is a place to put or take from, never the object to move
            what += _part_hint(missing)
        return Decision("no referent", reason=f"no object fits {what} under any labelling (p = {map_lik:.3g})",
                        kept=tuple(ids), referents=refs, map_likelihood=map_lik)
    nouns = program_nouns(program)
    # expressions a reply spoke about (reasoning/dialogue.py): the person said which one is meant,
    # so "the N" need not be made unique — relabelling the other anchor away from the noun is what
    # the answer implies, not withheld (pinning it would hide the answer from the referent shares) —
    # and one option left is asked as a yes/no question
    answered = getattr(likelihood, "answered", frozenset())
    said = {likelihood.refs[k].noun for k in answered if k < len(likelihood.refs)}
    fixed = {}
    for j, a in enumerate(scene.anchors):
        before, after = a.top_label, cands.labels[j][int(post.map_index[j])]
        if before != after and before in nouns and before not in said and before in cands.labels[j] \
                and a.labels.get(before, 0.0) >= KEEP_PRIOR:
            fixed[j] = cands.labels[j].index(before)
    refs = referent_shares(likelihood, post, program, seed, fixed)
    kept = tuple(ids[j] for j in fixed)
    for k, (ref, shares) in enumerate(zip(likelihood.refs, refs)):
        if is_region(ref):
            continue  # a place of the table: a region, no anchor to ask about
        ref = referent(ref)  # a part of a whole: which whole is meant
        top = max(shares.values(), default=0.0)
        unique = k not in answered and fixed and ref.noun in {scene.anchors[j].top_label for j in fixed}
        if top >= threshold and not unique:
            continue
        options = [i for i, p in shares.items() if p >= min_share and not _contradicts(scene.anchor(i), ref)][:3]
        # one option below the threshold is asked too (a yes/no question): acting on it would be the
        # risk the threshold is calibrated against (reasoning/risk.py counts every such scene as asked)
        if options:
            return Decision("ambiguous", _question(scene, options, ref), f"'the {ref.noun}' could be any of "
                            f"{', '.join(options)}", kept, refs, map_lik, tuple(options), k)
    return Decision("grounded", None, None, kept, refs, map_lik)


def _question(scene: Scene, options: list[str], ref) -> str:
    names = describe(scene, options)
    if len(names) == 1:
        return f"Do you mean {names[0]}?"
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
                  min_share: float = CLARIFY_MIN_SHARE, likelihood: Any = None,
                  shares: Callable | None = None) -> str | None:
    """A question when the instruction's referent stays ambiguous, else ``None``.

    With ``likelihood`` (one that exposes referents, e.g. ``GroundingLikelihood``) this is
    :func:`decide`'s question. Without, the label pattern rule: when the posterior mass of the MAP's
    referent pattern is below ``threshold``, the anchors carrying a named noun with posterior at
    least ``min_share`` are offered."""
    if likelihood is not None and hasattr(likelihood, "referent_probabilities"):
        return decide(scene, program, post, likelihood, threshold, min_share, shares=shares).question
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
    if result.extra.get("outcome") in ("no referent", "nothing held", "cannot tell"):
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


def finish(scene: Scene, program: Program, cands: Any, post: Posterior, likelihood: Any, method: str, top_k: int,
           start: float, ground_fn: Callable[[list[str]], dict] | None, instruction: str | None,
           clarify_threshold: float | None,
           seed: int, shares: Callable | None = None) -> RelabelResult:
    """Everything after inference, for both backends: the revisions, the decision (withheld
    relabels, the question), the grounding under the answer's labels and the result.
    ``start``: when inference began (``seconds`` runs to the end of the decision); ``shares``: the
    backend's referent shares (:func:`decide`)."""
    anchors = _revisions(scene, cands, post)
    decision = decide(scene, program, post, likelihood if hasattr(likelihood, "referent_probabilities") else None,
                      clarify_threshold, seed=seed, shares=shares) if method != "paper" else None
    if decision is not None:
        kept = set(decision.kept)
        anchors = [replace(a, after=a.before) if a.id in kept else a for a in anchors]
    seconds = time.perf_counter() - start
    labels = [a.after for a in anchors]
    answered_labels = getattr(likelihood, "grounding_labels", None)  # a reply named the referent
    if answered_labels is not None and decision is not None and decision.outcome == "grounded":
        labels = answered_labels(labels, decision.referents, cands)
    grounding = ground_fn(labels) if ground_fn is not None else None
    if grounding is not None and instruction is not None:
        grounding = {**grounding, "instruction": instruction}
    if decision is not None:
        question = decision.question
        extra = decision.to_json()
    else:
        question, extra = None, {}
    return RelabelResult(instruction if instruction is not None else program.layout(), scene, program, post,
                         top_k, seconds, anchors, grounding, question, extra)


def _part_hint(ref) -> str:
    """For a part noun said alone ("the compartment": no side, no whole, so a category no anchor is
    perceived as), how to say the part of a whole: " (a part: say 'the compartment of the caddy')"."""
    if not ref.noun or ref.part_of is not None or ref.selector is not None:
        return ""
    wholes = vocabulary().wholes_of(ref.noun)
    if not wholes:
        return ""
    noun, whole = ref.noun.replace("_", " "), wholes[0].replace("_", " ")
    return f" (for a part of a {whole}, say 'the {noun} of the {whole}')"
