r"""Hearing the answer: the person's reply to a clarifying question as evidence about the referent.

When :func:`~.answer.decide` asks ("Do you mean the black pot or the white mug?") it offers the
options :math:`O = \{o_1, \dots, o_m\}` (:math:`m \le 3`) for one expression :math:`r` of the
instruction. The reply :math:`y` is parsed (:func:`~reground_ppl.language.reply.parse_reply`) and
read as evidence about the hypotheses :math:`h \in O \cup \{\varnothing\}` (:math:`\varnothing`: the
referent is none of the offered).

**The reply's likelihood.** :func:`compatibility` says how well the reply describes each hypothesis,
:math:`c_y(h) \in [0, 1]`: for a colour, size or shape word the option's perceived attribute
distribution gives the word (and its near-synonyms) — the same reading as
:func:`~.answer._contradicts`; a noun, the option's label; a neighbour ("the one left of the
bowl"), the relation's fit to the option's offset from the landmark; a side ("the left one"), the
option's rank along that axis; an ordinal, the option at that place in the question; "yes" / "no"
to a single offer, that option / :math:`\varnothing`; "neither", :math:`\varnothing`.

**The question's words.** The person answers the question as it was put: a colour, size or shape
word that the question's descriptions (:func:`~.answer.describe`) gave to some of the options but
not all ("Do you mean the black can or the white cup?" — "the white one") is read mostly as those
options, whatever perception's own doubt about the colour (the person re-uses the robot's words):
for such a word :math:`w`,

.. math:: c_w(h) = \beta\, \mathbb{1}[w \text{ describes } h \text{ in the question}] + (1 - \beta)\, P(w \mid h),

:math:`\beta` = :data:`ECHO`, :math:`P(w \mid h)` perception's attribute distribution. A word the
question did not use, or gave every option, is read by perception alone. A person can
be misunderstood (a slip, a word misheard, a reply the grammar misreads): with probability
:math:`\mu` (:data:`MISUNDERSTANDING`) the parsed reply carries no information about :math:`h`,

.. math:: p(y \mid h) \propto (1 - \mu)\, c_y(h) + \mu .

**Into the label model.** The referent of :math:`r` under a labelling :math:`c` is the Locate
share :math:`\pi_{r,c}(a)` of :func:`~.relabel.referent_shares` (paper Eq. 9–12: which anchor the
grounding points at when the anchors carry the labels :math:`c`). So the reply is a likelihood
factor on labellings,

.. math::
    p(y \mid c, i) = \sum_{o \in O} p(y \mid o)\, \pi_{r,c}(o)
                    + p(y \mid \varnothing) \Big(1 - \sum_{o \in O} \pi_{r,c}(o)\Big),

    p(c \mid g, y, i) \propto p(g \mid c, i)\, p(y \mid c, i) \prod_j p(c_j),

and the posterior after the answer is the same inference as before it with this factor
(:class:`AnsweredLikelihood` wraps the grounding likelihood; every reply so far is a factor). The
referent shares after the answer are then :math:`\sum_c p(c \mid g, y, i)\, \pi_{r,c}(a)`; the
decision rule is the one the instruction had (the stated risk or the fixed share) — a stated
risk's share for a *clear* scene, the person having said which one is meant (the contested share
is calibrated on steps nobody answered) — so the step proceeds as if the instruction had been
clear, or asks again — with one option left a yes/no
question — at most :data:`MAX_QUESTIONS` questions in all, or says it cannot tell. Labels follow
from the same posterior: an answer that picks the anchor whose top label is another category
relabels it (the belief state keeps what the answer implied, :func:`~.answer.revise`).

:class:`Dialogue` runs one instruction's exchange: ``reply(text)`` → the new
:class:`~.answer.RelabelResult`; ``exchanges`` lists (question, answer, posterior before/after).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from ..anchoring.scene import Anchor, Scene
from ..errors import ReplyError
from ..language.reply import SIDES, Reply, parse_reply
from ..vocabulary import vocabulary
from .answer import MATERIAL, RelabelResult, describe

__all__ = ["ECHO", "MISUNDERSTANDING", "MAX_QUESTIONS", "MATCH_MIN", "NONE", "AnswerEvidence", "AnsweredLikelihood",
           "Exchange", "Dialogue", "compatibility", "reply_likelihood", "referent_matrix"]

ECHO = 0.8  # β: the weight of the question's own words in reading a reply's colour / size / shape word
MISUNDERSTANDING = 0.01  # μ: the chance a parsed reply says nothing about the referent (a slip, a mishearing)
MAX_QUESTIONS = 3  # the first question and two more; then the step says it cannot tell
MATCH_MIN = 0.2  # a reply whose best fit c_y(h) is below this matches no option
NONE = "none"  # the hypothesis "none of the offered"
SIDE_SCALE = 0.005  # m: how sharply a side word tells options apart by their position along its axis
RELATION_SCALE = 0.02  # m: the sigmoid width of a direction relation's fit
NEAR_SCALE = 0.08  # m: the length scale of "next to" / "near"


# --- c_y(h): how well the reply describes each hypothesis ----------------------------------------


def _adjective_fit(anchor: Anchor, word: str) -> float:
    v = vocabulary()
    kind = v.adjective(word).kind
    dist = anchor.attribute({"colour": "color", "size": "size", "shape": "shape"}[kind])
    if not dist:
        return 0.5  # not perceived: the word neither fits nor contradicts
    return float(min(1.0, sum(p for w, p in dist.items() if w in v.group_of(word) or w == word)))


def _relation_fit(prep: str, d: tuple[float, float]) -> float:
    """How well the offset ``d`` (option − landmark, metres) fits ``prep``."""
    p = vocabulary().preposition(prep)
    dist = math.hypot(*d)
    if p.kind == "direction":
        u = np.asarray(p.direction[:2], dtype=float)
        u /= np.linalg.norm(u)
        s = d[0] * u[0] + d[1] * u[1]
        perp = abs(-d[0] * u[1] + d[1] * u[0])
        return float(1.0 / (1.0 + math.exp(-(s - 0.5 * perp) / RELATION_SCALE)))
    if p.kind == "distance":
        return float(1.0 - math.exp(-dist / (2 * NEAR_SCALE)))
    return float(math.exp(-dist / NEAR_SCALE))  # adjacent, proximity, support, containment: close


def _relative(values: dict[str, float]) -> dict[str, float]:
    top = max(values.values(), default=0.0)
    return {k: (v / top if top > 0 else 0.0) for k, v in values.items()}


def described_words(descriptions: Sequence[str]) -> list[frozenset[str]]:
    """The adjectives (canonical, with their near-synonyms) each of the question's descriptions
    ("the black can", "the small white cup next to the plate") gives its option."""
    v = vocabulary()
    out = []
    for text in descriptions:
        words: set[str] = set()
        for tok in text.lower().replace(",", " ").split():
            adj = v.canonical_adjective(tok)
            if adj is not None:
                words.update(v.group_of(adj))
        out.append(frozenset(words))
    return out


def compatibility(scene: Scene, reply: Reply, options: Sequence[str], noun: str | None = None,
                  descriptions: Sequence[str] | None = None) -> dict[str, float]:
    r""":math:`c_y(h)` for every option and for :data:`NONE` (module docstring). ``noun`` is the
    expression's noun (saying it again tells the options nothing); ``descriptions``: how the
    question named the options, in their order (the question's words, module docstring)."""
    opts = [scene.anchor(i) for i in options]
    said = described_words(descriptions) if descriptions is not None and len(descriptions) == len(opts) else None
    if reply.kind == "none" or (reply.kind == "no" and len(opts) > 1):
        return {**{a.id: 0.0 for a in opts}, NONE: 1.0}
    if reply.kind == "yes":
        return {**{a.id: (1.0 if len(opts) == 1 else 0.0) for a in opts}, NONE: 0.0}
    if reply.kind == "no":
        return {opts[0].id: 0.0, NONE: 1.0}
    if reply.kind != "select":
        return {**{a.id: 0.0 for a in opts}, NONE: 0.0}
    c = {a.id: 1.0 for a in opts}
    for word in reply.adjectives:
        echo = [float(word in w) for w in said] if said is not None else []
        tells = 0.0 < sum(echo) < len(opts)  # the question gave the word to some options, not all
        for j, a in enumerate(opts):
            fit = _adjective_fit(a, word)
            c[a.id] *= ECHO * echo[j] + (1.0 - ECHO) * fit if tells else fit
    if reply.noun is not None and reply.noun != noun:
        named = [a for a in opts if a.top_label == reply.noun]
        fit = {a.id: (1.0 if a.top_label == reply.noun else (0.0 if named else a.labels.get(reply.noun, 0.0)))
               for a in opts}
        for a in opts:
            c[a.id] *= fit[a.id]
    if reply.ordinal is not None:
        k = reply.ordinal - 1 if reply.ordinal > 0 else len(opts) + reply.ordinal
        for j, a in enumerate(opts):
            c[a.id] *= 1.0 if j == k else 0.0
    if reply.side is not None:
        c = {i: v * f for (i, v), f in zip(c.items(), _side_fit(opts, reply.side).values())}
    if reply.relation is not None:
        fit = _neighbour_fit(scene, opts, *reply.relation)
        c = {i: v * fit[i] for i, v in c.items()}
    if reply.negated:
        rel = _relative(c)
        c = {i: 1.0 - v for i, v in rel.items()}
    return {**c, NONE: 0.0}


def _side_fit(opts: list[Anchor], side: str) -> dict[str, float]:
    if SIDES[side] is None:  # the middle one of three
        if len(opts) != 3:
            return {a.id: 0.0 for a in opts}
        order = sorted(opts, key=lambda a: -a.position[1])
        return {a.id: (1.0 if a is order[1] else 0.0) for a in opts}
    ux, uy = SIDES[side]
    proj = {a.id: a.position[0] * ux + a.position[1] * uy for a in opts}
    best = max(proj.values())
    return {i: math.exp((p - best) / SIDE_SCALE) for i, p in proj.items()}


def _neighbour_fit(scene: Scene, opts: list[Anchor], prep: str, landmark: str, adjectives: tuple[str, ...]):
    """The relation's fit per option, averaged over the landmarks weighted by how sure perception
    is that each is a ``landmark`` with those adjectives; relative to the best option."""
    chosen = {a.id for a in opts}
    marks = []
    for m in scene.anchors:
        if m.id in chosen:
            continue
        w = 1.0 if m.top_label == landmark else m.labels.get(landmark, 0.0)
        for word in adjectives:
            w *= _adjective_fit(m, word)
        if w > 0.05:
            marks.append((m, w))
    if not marks:
        return {a.id: 0.0 for a in opts}
    total = sum(w for _, w in marks)
    fit = {a.id: sum(w * _relation_fit(prep, (a.position[0] - m.position[0], a.position[1] - m.position[1]))
                     for m, w in marks) / total for a in opts}
    return _relative(fit)


def reply_likelihood(c: dict[str, float], mu: float = MISUNDERSTANDING) -> dict[str, float]:
    r""":math:`p(y \mid h) \propto (1 - \mu)\, c_y(h) + \mu` (module docstring)."""
    if not 0.0 <= mu < 1.0:
        raise ValueError(f"misunderstanding probability: expected a number in [0, 1), got {mu!r}")
    return {h: (1.0 - mu) * v + mu for h, v in c.items()}


# --- the factor on labellings ----------------------------------------------------------------------


@dataclass(frozen=True)
class AnswerEvidence:
    """One understood reply: the expression it is about (index into the likelihood's ``refs``), its
    noun, and :math:`p(y \\mid h)` for the options and :data:`NONE`."""

    expression: int
    noun: str
    likelihood: dict[str, float]


def _as_numpy(x) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


def _like(template, values: np.ndarray):
    """``values`` as the array type (torch or numpy) and dtype of ``template``."""
    if hasattr(template, "detach"):
        import torch

        return torch.from_numpy(np.ascontiguousarray(values)).to(template.dtype)
    return values.astype(template.dtype)


def _split(likelihood, cfg: np.ndarray, expression: int) -> tuple[np.ndarray, np.ndarray]:
    """``frac`` ``(B, N)``: each anchor's part of its cell's share (split among the cell's anchors
    carrying the expression's noun, evenly when none does), and the anchor → cell one-hot ``(N, M)``."""
    cell = _as_numpy(likelihood.cell_of_anchor).astype(np.int64)
    vocab = getattr(likelihood, "vocab", None) or likelihood.grounder.vocab
    carries = (cfg == vocab.noun_names.index(likelihood.refs[expression].noun)).astype(np.float64)
    onehot = np.zeros((cfg.shape[1], len(likelihood.occupied)))
    onehot[np.arange(cfg.shape[1]), cell] = 1.0
    per_cell = (carries @ onehot)[:, cell]
    in_cell = onehot.sum(axis=0)[cell]
    return np.where(per_cell > 0, carries / np.maximum(per_cell, 1.0), 1.0 / in_cell), onehot


def referent_matrix(likelihood, configs, expression: int) -> np.ndarray:
    r""":math:`\pi_{r,c}(a)` per configuration and anchor, ``(B, N)`` float64 — the terms that
    :func:`~.relabel.referent_shares` (and its numpy twin) sum: the Locate share of the anchor's
    cell times the anchor's part of it."""
    pi = _as_numpy(likelihood.referent_probabilities(configs)[likelihood.top_slots[expression]]).astype(np.float64)
    frac, onehot = _split(likelihood, _as_numpy(configs), expression)
    return pi[:, _as_numpy(likelihood.cell_of_anchor).astype(np.int64)] * frac


class AnsweredLikelihood:
    r"""The grounding likelihood with every understood reply (module docstring): per labelling
    :math:`c` the factor :math:`p(y \mid c, i) = \sum_m \pi_{r,c}(m)\, \lambda_{c}(m)`, with
    :math:`\lambda_c(m) = \sum_{a \in m} \mathrm{frac}_c(a)\, p(y \mid h(a))` the reply's
    likelihood of the anchors in cell :math:`m` (:math:`h(a) = a` for an option, :data:`NONE`
    otherwise), multiplies :meth:`log_prob`; and the referent given :math:`c` is revised by Bayes,
    :math:`\pi'_{r,c}(m) \propto \pi_{r,c}(m)\, \lambda_c(m)` (:meth:`referent_probabilities`),
    so the referent shares after the answer are
    :math:`\sum_c p(c \mid g, y, i)\, \pi'_{r,c}(a)`. Everything else — occupied mass, the
    grounder — is the wrapped likelihood's, so both inference backends and
    :func:`~.answer.decide` use it unchanged.

    ``answered``: the expressions a reply spoke about (:func:`~.answer.decide` then no longer asks
    to make "the N" unique there, and :func:`~.answer.finish` grounds on the answered referent)."""

    def __init__(self, base: Any, evidence: Sequence[AnswerEvidence]) -> None:
        self.base = base
        self.evidence = tuple(evidence)
        self.answered = frozenset(e.expression for e in self.evidence)

    def __getattr__(self, name: str):
        return getattr(self.base, name)

    def _revised(self, configs) -> tuple[list, np.ndarray]:
        r"""The referent maps after the replies, and :math:`\log p(y \mid c, i)` ``(B,)``."""
        pis = list(self.base.referent_probabilities(configs))
        cfg = _as_numpy(configs)
        ids = [a.id for a in self.base.scene.anchors]
        log_factor = np.zeros(cfg.shape[0])
        for e in self.evidence:
            slot = self.base.top_slots[e.expression]
            pi = _as_numpy(pis[slot]).astype(np.float64)
            frac, onehot = _split(self.base, cfg, e.expression)
            per_anchor = np.asarray([e.likelihood.get(i, e.likelihood[NONE]) for i in ids])
            lam = (frac * per_anchor) @ onehot  # (B, M)
            z = np.maximum((pi * lam).sum(axis=1), 1e-300)
            log_factor += np.log(z)
            revised = pi * lam / z[:, None]
            pis[slot] = _like(pis[slot], revised)
        return pis, log_factor

    def referent_probabilities(self, configs) -> list:
        """The referent shares of each configuration in ``configs``, revised by the replies."""
        return self._revised(configs)[0]

    def log_prob(self, configs):
        """The base likelihood of ``configs`` times the replies' likelihood (in log space)."""
        base = self.base.log_prob(configs)
        return base + _like(base, self._revised(configs)[1])

    def grounding_labels(self, labels: list[str], referents: list[dict[str, float]], cands: Any) -> list[str]:
        """The labels to ground under once the referent is answered: the answered referent carries
        the expression's noun and no other anchor does (for the grounding only; the belief keeps
        the posterior). ``cands``: the candidate table (each anchor's labels)."""
        labels = list(labels)
        ids = [a.id for a in self.base.scene.anchors]
        for e in self.evidence:
            shares = referents[e.expression] if e.expression < len(referents) else {}
            if not shares:
                continue
            chosen = ids.index(max(shares, key=shares.get))
            if e.noun not in cands.labels[chosen]:
                continue
            labels[chosen] = e.noun
            named = {r.noun for r in getattr(self.base, "expressions", self.base.refs)}
            other = next(c for c in vocabulary().categories if c not in named)
            for j, row in enumerate(cands.labels):
                if j != chosen and labels[j] == e.noun:  # no other candidate: a category never named
                    labels[j] = next((n for n in row if n != e.noun), other)
        return labels


# --- one instruction's exchange --------------------------------------------------------------------


@dataclass
class Exchange:
    """A question, the reply, and the referent shares over the options (and :data:`NONE`) before
    and after it."""

    question: str
    answer: str
    reply: Reply
    understood: bool
    posterior_before: dict[str, float]
    posterior_after: dict[str, float]
    likelihood: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The exchange as an entry of ``dialogue`` in ``relabel --json``."""
        r = lambda d: {k: round(float(v), 6) for k, v in d.items()}  # noqa: E731
        return {"question": self.question, "answer": self.answer, "understood": self.understood,
                "reply": self.reply.to_json(), "reply_likelihood": r(self.likelihood),
                "posterior_before": r(self.posterior_before), "posterior_after": r(self.posterior_after)}


def _shares(result: RelabelResult, k: int, options: Sequence[str]) -> dict[str, float]:
    refs = result.extra.get("referents") or []
    shares = refs[k] if k < len(refs) else {}
    out = {o: float(shares.get(o, 0.0)) for o in options}
    out.update({a: float(p) for a, p in shares.items() if a not in out and p >= MATERIAL})
    out[NONE] = max(0.0, 1.0 - sum(float(p) for p in shares.values()))
    return out


class Dialogue:
    """One instruction and the replies to its questions (module docstring).

    :param result: the instruction's first answer (:func:`~.relabel.relabel` or
        :func:`~.fast.relabel_fast`).
    :param likelihood: the grounding likelihood it was computed with.
    :param rerun: ``likelihood → RelabelResult``: the same inference with another likelihood (the
        caller's method, seed, threshold).
    :param misunderstanding: :math:`\\mu`."""

    def __init__(self, result: RelabelResult, likelihood: Any, rerun: Callable[[Any], RelabelResult],
                 misunderstanding: float = MISUNDERSTANDING, max_questions: int = MAX_QUESTIONS) -> None:
        self.result = result
        self.base = likelihood
        self.rerun = rerun
        self.mu = misunderstanding
        self.max_questions = max_questions
        self.evidence: list[AnswerEvidence] = []
        self.exchanges: list[Exchange] = []
        self.questions = 1 if result.clarification else 0
        self.question = result.clarification  # the question itself, without a misread reply's preamble

    @property
    def pending(self) -> str | None:
        """The question awaiting a reply, if any."""
        return self.result.clarification

    def reply(self, text: str) -> RelabelResult:
        """Take the person's reply to :attr:`pending`; the new answer.

        :raises ReplyError: no question is pending, or the reply is empty / not text."""
        if self.pending is None:
            raise ReplyError("no question is pending: a reply answers the question an instruction raised")
        reply = parse_reply(text)
        extra = self.result.extra
        options, k = list(extra.get("options") or []), extra.get("expression")
        if not options or k is None:  # pragma: no cover - every question records its options
            raise ReplyError("the pending question lists no options")
        scene = self.result.scene
        noun = self._noun(k)
        c = compatibility(scene, reply, options, noun, describe(scene, options))
        before = _shares(self.result, k, options)
        informative = len(set(round(v, 9) for v in c.values())) > 1
        understood = reply.kind != "unknown" and max(c.values()) >= MATCH_MIN and informative
        lik = reply_likelihood(c, self.mu) if understood else {}
        question = self.pending
        if understood:
            self.evidence.append(AnswerEvidence(k, noun, lik))
            new = self.rerun(AnsweredLikelihood(self.base, self.evidence))
        else:
            new = self.result
        after = _shares(new, k, options) if understood else dict(before)
        self.exchanges.append(Exchange(question, text, reply, understood, before, after, lik))
        if new.clarification is not None:
            self.questions += 1
            same = set(new.extra.get("options") or []) == set(options)
            if understood and c[NONE] > 0.5 and same:  # "none of them", and nothing else fits
                new = self._cannot_tell(new, "you said none of them, and I see no other {noun}")
            elif self.questions > self.max_questions:
                new = self._cannot_tell(new)
            elif not understood:  # said again after what went wrong, once (not each earlier reply's preamble)
                new = replace(new, clarification=_not_understood(reply, len(options)) + " " + self.question)
            else:
                self.question = new.clarification
        self.result = new
        return new

    def _noun(self, k: int) -> str:
        refs = getattr(self.base, "refs", None) or []
        return refs[k].noun if k < len(refs) else ""

    def _cannot_tell(self, result: RelabelResult, why: str | None = None) -> RelabelResult:
        noun = self._noun(result.extra.get("expression") or 0).replace("_", " ") or "object"
        reason = f"I cannot tell which {noun} you mean" + (
            f": {why.format(noun=noun)}" if why else f" after {self.max_questions} questions")
        return replace(result, clarification=None, grounding=None,
                       extra={**result.extra, "outcome": "cannot tell", "reason": reason})

    def to_json(self) -> list[dict[str, Any]]:
        """Every exchange, in order, as in ``relabel --json``'s ``dialogue``."""
        return [e.to_json() for e in self.exchanges]


def _not_understood(reply: Reply, n_options: int) -> str:
    if reply.kind == "yes" and n_options > 1:
        return "Which one?"
    if reply.kind == "unknown":
        return f"I did not understand {reply.text.strip()!r}."
    return f"{reply.text.strip()!r} fits none of them."
