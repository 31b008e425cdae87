"""The anchoring system: acquire and re-acquire anchors from percepts, frame after frame (paper §2.1).

An **anchor** links a percept stream to a symbol with a stable id (``mug-2``: the category it was
first perceived as, and a counter). At each frame, every anchor's Kalman filter
(:mod:`.tracker`) predicts its position; anchor–percept pairs inside the Mahalanobis gate are
scored by the learned match function over their similarities (:mod:`.matching`), and the
Hungarian algorithm assigns many percepts to many anchors at once. A matched anchor is
**re-acquired**: its filter is updated and its attributes fused. A percept left over **acquires** a
new anchor. (Pairs within ``reach`` of the prediction are candidates too: a pushed object jumps
further than its filter expects.)

**Keeping an anchor while it is not seen.** An anchor no percept matches keeps its last state and
only its filter's prediction runs, so its uncertainty grows (up to the tracker's cap) and its gate
widens until the object is seen again and re-acquired. It is retired only on evidence that the
object is gone: unseen for more than ``timeout`` seconds **and** *missed* in at least
``misses`` frames, a frame counting as a miss only when its :class:`~reground_ppl.perception.pipeline.View`
shows the anchor's place empty (the camera sees through it to the table behind). A place hidden
by another object, covered by a neighbour's percept, or under the person's hand is no evidence;
an arm action that takes seconds between two frames is not either. Observations without a view
(a plain list) count every unmatched frame as a miss.

**A view that changes the label is not a new object.** An anchor the match function did not take in
a frame keeps a percept that no anchor took when the percept lies inside its Kalman gate and its
colour and size agree (thresholds ``relocate_colour``, ``relocate_size``), whatever the classifier
says it is: the object partly hidden behind the arm or a held object reads "can" where the whole
cup read "cup", and the learned match function, which weighs the category heavily, refuses the
pair (soak table 1: a cup 2 cm from its anchor, category similarity 0, match probability 0.013, a
second anchor ``can-1`` for two instructions). Where the object stands and what it looks like are
the evidence that it is the same; the label it is fused with is a running mean, so a few odd
views move it little.

**Re-acquiring an object seen elsewhere.** An object can reappear far beyond its anchor's gate:
a lemon that rolled off its place, a mug the arm pushed, an object set down where the release left
it. A percept that no anchor matched is first offered to the anchors not matched in this frame
whose place the frame shows empty (the camera sees the table where they stood): when its colour,
category and size agree with one of them (thresholds ``relocate_*``; within ``relocate_reach`` on
the table), that anchor is **relocated** — re-acquired there, its filter started again at the
percept, its fused labels and revisions kept — instead of a new anchor being acquired beside a
phantom left at the empty place. A place hidden or occupied is no evidence, so a look-alike
elsewhere never takes an anchor whose object may still stand there.

**Category fusion.** The perceptual category distribution is the running mean of the classifier's
outputs over re-observations, ``p̄_n = (1/n) Σ_k p_k`` (as in the authors' system). A product of the
outputs would treat successive frames of one view as independent evidence and grow
overconfident; the mean stays calibrated where the views are correlated.

**Belief revision.** The reasoning layer may overwrite an anchor's label distribution with its
posterior ``π`` over candidate labels ``K`` (those it was given). That is kept as the evidence it
implies, a likelihood ratio ``L(c) = π(c) / b_K(c)`` against the belief ``b`` it revised
(``b_K``: ``b`` renormalised over ``K``; ``L = 1`` off ``K``), and the label belief is

.. math:: b(c) ∝ \\bar p_n(c) \\prod_j L_j(c),

so later frames refine ``p̄`` without erasing what the instruction implied: the revision survives
fusion, and a second revision multiplies in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..errors import SceneError
from ..frame import DEFAULT_WORKSPACE, Workspace
from ..perception.attributes import COLOUR_WORDS, Observation, top_words
from .matching import (
    FEATURES,
    MatchFunction,
    assign,
    category_similarity,
    colour_similarity,
    load_match_function,
    pair_features,
    size_similarity,
)
from .scene import Anchor, Scene
from .tracker import GATE_CHI2, AnchorTracker

__all__ = ["AnchorRecord", "AnchoringSystem", "StepResult", "candidate_count"]


def candidate_count(p_max: float) -> int:
    """The authors' rule for how many candidate labels an anchor keeps: 1, 2 or 3."""
    return 1 if p_max > 0.95 else 2 if p_max > 0.65 else 3


@dataclass
class AnchorRecord:
    """One anchor's state: tracker, fused attributes, revision, bookkeeping."""

    id: str
    tracker: AnchorTracker
    categories: tuple[str, ...]
    category_sum: np.ndarray
    colour_hist: np.ndarray
    colour_sum: np.ndarray
    big_sum: float
    shape_sum: dict[str, float]
    extent: float
    created: float
    last_seen: float
    n_obs: int = 1
    missed: int = 0  # frames since last seen whose view showed the anchor's place empty
    revision: np.ndarray | None = None  # likelihood ratio L(c) from belief revisions
    revisions: int = 0

    @property
    def perceptual(self) -> np.ndarray:
        """``p̄_n``: the running mean of the classifier's distributions."""
        return self.category_sum / self.n_obs

    def belief(self) -> np.ndarray:
        """The label belief: ``p̄_n`` times the revisions' likelihood ratios, normalised."""
        b = self.perceptual
        if self.revision is not None:
            b = b * self.revision
        total = b.sum()
        return b / total if total > 0 else np.full(len(b), 1.0 / len(b))

    def labels(self, k: int | None = None) -> dict[str, float]:
        """The top candidate labels (``k`` by default from :func:`candidate_count`), rounded down."""
        b = self.belief()
        order = np.argsort(-b, kind="stable")
        k = k or candidate_count(float(b[order[0]]))
        return {self.categories[i]: float(np.floor(b[i] * 1e4) / 1e4) for i in order[:k]}

    @property
    def position(self) -> np.ndarray:
        """The tracker's current position estimate (metres, table frame)."""
        return self.tracker.position

    def colour(self) -> dict[str, float]:
        """The fused distribution over the colour words."""
        return {w: float(v) for w, v in zip(COLOUR_WORDS, self.colour_sum / self.n_obs)}

    def size(self) -> dict[str, float]:
        """The fused size belief: ``{"big": p, "small": 1 - p}``."""
        p = self.big_sum / self.n_obs
        return {"big": p, "small": 1.0 - p}

    def shape(self) -> dict[str, float]:
        """The fused distribution over the shape words."""
        return {w: v / self.n_obs for w, v in self.shape_sum.items()}

    def fuse(self, obs: Observation, t: float) -> None:
        """Fuse the matched observation ``obs`` at time ``t``: update the tracker and the running category,
        colour, size and shape beliefs."""
        self.tracker.update(obs.position)
        self._fuse_attributes(obs, t)

    def relocate(self, obs: Observation, t: float, sigma_measure: float, sigma_accel: float) -> None:
        """Re-acquire the anchor where ``obs`` shows its object now, far from where it was: its
        filter starts again at the percept (the motion between is unknown), its fused attributes
        and revisions are kept and ``obs`` is fused into them."""
        self.tracker = AnchorTracker(obs.position, t, sigma_measure, sigma_accel)
        self._fuse_attributes(obs, t)

    def _fuse_attributes(self, obs: Observation, t: float) -> None:
        self.category_sum = self.category_sum + obs.category
        self.colour_hist = 0.7 * self.colour_hist + 0.3 * obs.colour_hist
        self.colour_sum = self.colour_sum + np.array([obs.colour.get(w, 0.0) for w in COLOUR_WORDS])
        self.big_sum += obs.size.get("big", 0.5)
        for w, v in obs.shape.items():
            self.shape_sum[w] = self.shape_sum.get(w, 0.0) + v
        self.extent = 0.8 * self.extent + 0.2 * obs.extent
        self.last_seen = t
        self.n_obs += 1
        self.missed = 0


@dataclass
class StepResult:
    """What one frame did: ``assignment[j]`` is the anchor id percept ``j`` went to."""

    t: float
    assignment: list[str]
    acquired: list[str] = field(default_factory=list)
    reacquired: list[str] = field(default_factory=list)
    retired: list[str] = field(default_factory=list)
    relocated: list[str] = field(default_factory=list)  # re-acquired far from where they were (in reacquired too)
    kept: list[str] = field(default_factory=list)  # re-acquired in their gate despite the label (in reacquired too)


class AnchoringSystem:
    """Acquire / re-acquire / retire anchors from a stream of observations."""

    def __init__(self, categories: tuple[str, ...], match: MatchFunction | None = None, timeout: float = 3.0,
                 gate: float = GATE_CHI2, reach: float = 0.10, sigma_measure: float = 0.01, sigma_accel: float = 0.5,
                 misses: int = 5, relocate_reach: float = 0.40, relocate_colour: float = 0.8,
                 relocate_category: float = 0.3, relocate_size: float = 0.1):
        self.categories = tuple(categories)
        self.match = match if match is not None else load_match_function()
        self.timeout = float(timeout)
        if int(misses) < 1:
            raise SceneError(f"anchoring: misses must be at least 1, got {misses}")
        self.misses = int(misses)
        self.gate = float(gate)
        self.reach = float(reach)
        self.sigma_measure = sigma_measure
        self.sigma_accel = sigma_accel
        self.relocate_reach = float(relocate_reach)
        self.relocate_colour = float(relocate_colour)
        self.relocate_category = float(relocate_category)
        self.relocate_size = float(relocate_size)
        self.anchors: dict[str, AnchorRecord] = {}
        self.retired: dict[str, AnchorRecord] = {}
        self._counters: dict[str, int] = {}
        self.t: float | None = None
        self.training_pairs: list[tuple[str, int, np.ndarray]] = []  # filled in oracle mode

    # --- one frame ------------------------------------------------------------------------
    def similarities(self, observations: list[Observation]) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
        """``(anchor ids, features (A, Q, F), squared Mahalanobis (A, Q), feasible (A, Q))`` now.

        A pair is feasible inside the Kalman gate ``d² ≤ gate``, or within ``reach`` metres of the
        prediction: an object pushed by the person jumps further than its filter expects, and the
        match function (which sees ``d``) decides whether the appearance makes up for it.
        """
        ids = list(self.anchors)
        A, Q = len(ids), len(observations)
        feats = np.zeros((A, Q, len(FEATURES)))
        d2 = np.zeros((A, Q))
        feasible = np.zeros((A, Q), dtype=bool)
        if A and Q:
            positions = np.stack([o.position for o in observations])
            for i, aid in enumerate(ids):
                a = self.anchors[aid]
                d2[i] = a.tracker.mahalanobis2(positions)
                feasible[i] = (d2[i] <= self.gate) | (np.linalg.norm(positions - a.position, axis=1) <= self.reach)
                cat = a.perceptual
                for j, o in enumerate(observations):
                    feats[i, j] = pair_features(cat, o.category, a.colour_hist, o.colour_hist, d2[i, j], a.extent,
                                                o.extent, o.t - a.last_seen)
        return ids, feats, d2, feasible

    def step(self, observations: list[Observation], t: float,
             oracle: Mapping[int, str | None | bool] | None = None, view=None) -> StepResult:
        """Process one frame's observations at time ``t`` (seconds, non-decreasing).

        ``view`` (default: the observations' own, when they are a
        :class:`~reground_ppl.perception.pipeline.Percepts` list) tells which unmatched anchors'
        places the frame shows empty (see the module docstring). ``oracle`` (training only) maps a percept index to the anchor id it truly belongs to
        (``None``: a new object; ``False``: no object, skip it); the system then follows it and
        records every gated pair's features with its truth in :attr:`training_pairs`.
        """
        if self.t is not None and t < self.t:
            raise SceneError(f"anchoring: time went backwards ({t} < {self.t})")
        self.t = float(t)
        for o in observations:
            o.t = float(t)
        for a in self.anchors.values():
            a.tracker.predict(t)
        ids, feats, d2, feasible = self.similarities(observations)
        if oracle is None:
            prob = self.match.probability(feats) if feats.size else np.zeros(d2.shape)
            pairs = assign(prob, feasible, self.match.threshold)
        else:
            index = {aid: i for i, aid in enumerate(ids)}
            pairs = [(index[aid], j) for j, aid in oracle.items() if isinstance(aid, str) and aid in index]
            truth = {(i, j) for i, j in pairs}
            for i in range(len(ids)):
                for j in range(len(observations)):
                    if feasible[i, j] and oracle.get(j) is not False:
                        self.training_pairs.append((ids[i], j, np.append(feats[i, j], float((i, j) in truth))))
        result = StepResult(float(t), [""] * len(observations))
        matched = set()
        for i, j in pairs:
            a = self.anchors[ids[i]]
            a.fuse(observations[j], t)
            result.assignment[j] = a.id
            result.reacquired.append(a.id)
            matched.add(j)
        view = view if view is not None else getattr(observations, "view", None)
        if oracle is None:
            for i, j in self._continuations(observations, matched, t, d2):
                a = self.anchors[ids[i]]
                a.fuse(observations[j], t)
                result.assignment[j] = a.id
                result.reacquired.append(a.id)
                result.kept.append(a.id)
                matched.add(j)
            for i, j in self._relocations(observations, matched, t, view):
                a = self.anchors[ids[i]]
                a.relocate(observations[j], t, self.sigma_measure, self.sigma_accel)
                result.assignment[j] = a.id
                result.reacquired.append(a.id)
                result.relocated.append(a.id)
                matched.add(j)
        for j, o in enumerate(observations):
            if j not in matched and not (oracle is not None and oracle.get(j) is False):
                a = self._acquire(o, t)
                result.assignment[j] = a.id
                result.acquired.append(a.id)
        self._count_misses(t, view)
        for aid in list(self.anchors):
            a = self.anchors[aid]
            if t - a.last_seen > self.timeout and a.missed >= self.misses:
                self.retired[aid] = self.anchors.pop(aid)
                result.retired.append(aid)
        return result

    def _look_alike(self, a: AnchorRecord, o: Observation) -> float:
        """``colour + size`` similarity of anchor ``a`` and percept ``o`` when both pass their
        thresholds (``relocate_colour``, ``relocate_size``), else 0."""
        colour, size = colour_similarity(a.colour_hist, o.colour_hist), size_similarity(a.extent, o.extent)
        return colour + size if colour >= self.relocate_colour and size >= self.relocate_size else 0.0

    def _continuations(self, observations: list[Observation], matched: set[int], t: float,
                       d2: np.ndarray) -> list[tuple[int, int]]:
        """Pairs ``(anchor index, percept index)`` of an anchor not matched in this frame and a
        percept no anchor took, inside the anchor's Kalman gate (``d2 ≤ gate``), of the anchor's
        colour and size (:meth:`_look_alike`), whatever its category: a partial view that the
        classifier names otherwise (the module docstring). Among several, the largest summed
        similarity wins (the Hungarian assignment)."""
        ids = list(self.anchors)
        free = [j for j in range(len(observations)) if j not in matched]
        idle = [i for i, aid in enumerate(ids) if self.anchors[aid].last_seen < t]
        if not free or not idle:
            return []
        score = np.array([[self._look_alike(self.anchors[ids[i]], observations[j]) if d2[i, j] <= self.gate else 0.0
                           for j in free] for i in idle])
        if not score.any():
            return []
        rows, cols = linear_sum_assignment(-score)
        return [(idle[r], free[c]) for r, c in zip(rows, cols) if score[r, c] > 0]

    def _relocations(self, observations: list[Observation], matched: set[int], t: float,
                     view) -> list[tuple[int, int]]:
        """Pairs ``(anchor index, percept index)`` of objects seen again far from where their anchor
        is (a rolled, pushed or knocked object; a place that ended elsewhere): the anchor is not
        matched in this frame, its place is seen empty in it (``view``; no view, no relocation), and
        a percept no anchor took looks like it — colour ``≥ relocate_colour`` (Bhattacharyya),
        category similarity ``≥ relocate_category``, size similarity ``≥ relocate_size`` —, within
        ``relocate_reach`` on the table. Among several, the pairs of largest summed similarity win
        (the Hungarian assignment)."""
        if view is None:
            return []
        ids = list(self.anchors)
        free = [j for j in range(len(observations)) if j not in matched]
        idle = [i for i, aid in enumerate(ids) if self.anchors[aid].last_seen < t]
        if not free or not idle:
            return []
        idle = [i for i in idle if view.empty(self.anchors[ids[i]].position, self.anchors[ids[i]].extent)]
        score = np.zeros((len(idle), len(free)))
        for r, i in enumerate(idle):
            a = self.anchors[ids[i]]
            for c, j in enumerate(free):
                o = observations[j]
                if np.linalg.norm(o.position[:2] - a.position[:2]) > self.relocate_reach:
                    continue
                sims = (colour_similarity(a.colour_hist, o.colour_hist), category_similarity(a.perceptual, o.category),
                        size_similarity(a.extent, o.extent))
                if sims[0] >= self.relocate_colour and sims[1] >= self.relocate_category and \
                        sims[2] >= self.relocate_size:
                    score[r, c] = sum(sims)
        if not score.any():
            return []
        rows, cols = linear_sum_assignment(-score)
        return [(idle[r], free[c]) for r, c in zip(rows, cols) if score[r, c] > 0]

    def _count_misses(self, t: float, view) -> None:
        """A frame is a miss for an unmatched anchor when ``view`` shows its place empty (or there
        is no view); an anchor marked seen at ``t`` (the loop's proprioception) is not missed."""
        for a in self.anchors.values():
            if a.last_seen >= t:  # matched in this frame, acquired in it, or held
                a.missed = 0
                continue
            if view is None or view.empty(a.position, a.extent):
                a.missed += 1

    def _acquire(self, o: Observation, t: float) -> AnchorRecord:
        top = self.categories[int(np.argmax(o.category))]
        self._counters[top] = self._counters.get(top, 0) + 1
        aid = f"{top}-{self._counters[top]}"
        a = AnchorRecord(
            id=aid,
            tracker=AnchorTracker(o.position, t, self.sigma_measure, self.sigma_accel),
            categories=self.categories,
            category_sum=np.asarray(o.category, dtype=float).copy(),
            colour_hist=np.asarray(o.colour_hist, dtype=float).copy(),
            colour_sum=np.array([o.colour.get(w, 0.0) for w in COLOUR_WORDS]),
            big_sum=float(o.size.get("big", 0.5)),
            shape_sum=dict(o.shape),
            extent=float(o.extent),
            created=float(t),
            last_seen=float(t),
        )
        self.anchors[aid] = a
        return a

    # --- belief revision ----------------------------------------------------------------------
    def revise(self, anchor_id: str, posterior: Mapping[str, float]) -> None:
        """Overwrite an anchor's label distribution over the candidates in ``posterior``.

        The listed candidates' share of the belief is redistributed as ``posterior`` says; the
        rest of the belief is untouched; the change persists through later fusion.
        """
        if anchor_id not in self.anchors:
            raise SceneError(f"revise: no anchor {anchor_id!r}")
        a = self.anchors[anchor_id]
        index = {c: k for k, c in enumerate(self.categories)}
        unknown = [c for c in posterior if c not in index]
        if unknown:
            raise SceneError(f"revise: {unknown[0]!r} is not one of the classifier's categories")
        total = sum(float(v) for v in posterior.values())
        if not posterior or not np.isfinite(total) or total <= 0 or any(float(v) < 0 for v in posterior.values()):
            raise SceneError("revise: the posterior must be a non-empty distribution with positive mass")
        b = a.belief()
        listed = np.array([index[c] for c in posterior])
        post = np.array([float(posterior[c]) for c in posterior]) / total
        b_k = np.maximum(b[listed], 1e-9)
        b_k = b_k / b_k.sum()
        ratio = np.ones(len(self.categories))
        ratio[listed] = np.clip(post / b_k, 1e-6, 1e6)
        a.revision = ratio if a.revision is None else np.clip(a.revision * ratio, 1e-12, 1e12)
        a.revisions += 1

    def revise_scene(self, labels: Mapping[str, Mapping[str, float]]) -> None:
        """Apply a reasoning layer's posteriors ``{anchor id: {label: p}}`` (as ``relabel`` gives)."""
        for aid, post in labels.items():
            self.revise(aid, post)

    # --- the world model ----------------------------------------------------------------------
    def scene(self, workspace: Workspace = DEFAULT_WORKSPACE, held: str | None = None) -> Scene:
        """The anchors as a :class:`Scene` (CONTRACT.md): positions clipped into the workspace."""
        anchors = []
        lo, hi = np.asarray(workspace.lo), np.asarray(workspace.hi)
        for a in self.anchors.values():
            pos = tuple(float(round(v, 4)) for v in np.clip(a.position, lo, hi))
            anchors.append(Anchor(a.id, pos, a.labels(), color=top_words(a.colour()),
                                  size=top_words(a.size(), k=2), shape=top_words(a.shape(), k=2)))
        return Scene(tuple(anchors), workspace, held, workspace_given=workspace != DEFAULT_WORKSPACE)
