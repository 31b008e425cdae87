"""Matching percepts to anchors: similarities, a learned match function, Hungarian assignment.

**Similarities** of an anchor ``a`` and a percept ``q`` (after the authors' anchoring system):

- category: over the labels both give more than 5 %, the mean of ``exp(−|p_a − p_q| / (p_a + p_q))``
  (0 when they share none);
- colour: the Bhattacharyya coefficient ``Σ_b √(h_a(b) h_q(b))`` of the HSV histograms;
- position: ``exp(−d²/2)`` with ``d²`` the squared Mahalanobis distance under the anchor's Kalman
  prediction (:mod:`.tracker`), and ``d = √d²`` itself;
- size: ``exp(−|log(m_a / m_q)| / 0.15)`` of the extents;
- time: ``2 / (1 + exp|Δt|)`` with ``Δt`` the seconds since the anchor was last seen.

**Match function.** ``P(match | s) = σ(w · s + b)``, a logistic regression fitted (Newton's method,
L2) on anchor–percept pairs from simulated sequences where the truth is known (:mod:`.learn`).

**Assignment.** Many percepts to many anchors at once: with the gain of a pair
``g = logit P − logit θ`` (θ the acceptance threshold), the best set of disjoint pairs maximises
``Σ g`` over pairs with ``g > 0``. Giving every other pair gain 0 ("leave both unmatched") makes
that a square assignment problem, solved by ``scipy.optimize.linear_sum_assignment``; assigned pairs
with ``g ≤ 0`` are dropped. A percept left over acquires a new anchor.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..files import atomic_write

from ..errors import WeightsError
from ..resources import MODELS_ENV, matcher_weights

__all__ = [
    "FEATURES",
    "category_similarity",
    "colour_similarity",
    "size_similarity",
    "time_similarity",
    "pair_features",
    "MatchFunction",
    "fit_match_function",
    "time_balanced_weights",
    "assign",
    "load_match_function",
    "DEFAULT_MATCHER",
]

FEATURES = ("category", "colour", "position", "distance", "size", "time")
DEFAULT_MATCHER = matcher_weights()  # lookup and override: reground_ppl/resources.py


def category_similarity(p: np.ndarray, q: np.ndarray, floor: float = 0.05) -> float:
    """Mean of ``exp(−|p−q|/(p+q))`` over categories with ``p, q > floor`` (0 if none)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shared = (p > floor) & (q > floor)
    if not shared.any():
        return 0.0
    a, b = p[shared], q[shared]
    return float(np.mean(np.exp(-np.abs(a - b) / (a + b))))


def colour_similarity(h1: np.ndarray, h2: np.ndarray) -> float:
    """Bhattacharyya coefficient of two normalised histograms, in [0, 1]."""
    return float(np.clip(np.sum(np.sqrt(np.asarray(h1) * np.asarray(h2))), 0.0, 1.0))


def size_similarity(m1: float, m2: float, scale: float = 0.15) -> float:
    """Similarity of two sizes ``m1``, ``m2``: ``exp(-|log(m1 / m2)| / scale)``, 1 for equal sizes."""
    return float(math.exp(-abs(math.log(max(m1, 1e-4) / max(m2, 1e-4))) / scale))


def time_similarity(dt: float) -> float:
    """Similarity of a time gap ``dt`` (seconds): ``2 / (1 + e^|dt|)``, 1 at no gap, falling towards 0."""
    return float(2.0 / (1.0 + math.exp(min(abs(dt), 50.0))))


def pair_features(cat_a, cat_q, hist_a, hist_q, d2: float, extent_a: float, extent_q: float, dt: float) -> np.ndarray:
    """The similarity vector of :data:`FEATURES`."""
    d2 = float(min(d2, 400.0))
    return np.array([
        category_similarity(cat_a, cat_q),
        colour_similarity(hist_a, hist_q),
        math.exp(-0.5 * d2),
        math.sqrt(d2) / 5.0,
        size_similarity(extent_a, extent_q),
        time_similarity(dt),
    ])


@dataclass(frozen=True)
class MatchFunction:
    """``P(match) = σ(w · s + b)``; pairs with ``P > threshold`` may be re-acquired."""

    weights: tuple[float, ...]
    bias: float
    threshold: float = 0.5
    features: tuple[str, ...] = FEATURES

    def probability(self, s: np.ndarray) -> np.ndarray:
        """The match probability of each similarity vector in ``s`` (rows of :data:`FEATURES`): a logistic
        function of the weighted sum."""
        z = np.asarray(s, dtype=float) @ np.asarray(self.weights) + self.bias
        return 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))

    def to_json(self) -> dict:
        """The function as a JSON object: features, weights, bias, threshold."""
        return {"features": list(self.features), "weights": list(self.weights), "bias": self.bias,
                "threshold": self.threshold}

    def save(self, path: str | os.PathLike, extra: dict | None = None) -> None:
        """Write the parameters and, beside them, ``<stem>.sha256`` (atomically)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({**self.to_json(), **({"training": extra} if extra else {})}, indent=1) + "\n"
        for target, content in ((path, text), (path.with_suffix(".sha256"), hashlib.sha256(text.encode()).hexdigest() + "\n")):
            atomic_write(target, content)


def load_match_function(path: str | os.PathLike = DEFAULT_MATCHER) -> MatchFunction:
    """Load and verify against ``<stem>.sha256``."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
        expected = path.with_suffix(".sha256").read_bytes().decode("utf-8").strip()
    except UnicodeDecodeError:
        raise WeightsError(f"match function {str(path)!r} or its .sha256 is not UTF-8 text") from None
    except OSError as exc:
        raise WeightsError(f"match function {str(path)!r}: {exc.strerror or exc} "
                           f"(retrain with `reground train --model matcher --out {path.name}`, or set "
                           f"{MODELS_ENV} to a folder holding {path.name} and its .sha256)") from None
    actual = hashlib.sha256(text.encode()).hexdigest()
    if actual != expected:
        raise WeightsError(f"match function {str(path)!r}: sha256 {actual[:12]}… does not match {expected[:12]}…")
    try:
        doc = json.loads(text)
        features = tuple(doc["features"])
        fn = MatchFunction(tuple(float(w) for w in doc["weights"]), float(doc["bias"]), float(doc["threshold"]))
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise WeightsError(f"match function {str(path)!r} is not valid: {str(exc)[:80]}") from None
    except (KeyError, TypeError) as exc:
        raise WeightsError(f"match function {str(path)!r}: field missing or malformed ({type(exc).__name__}: "
                           f"{str(exc)[:60]})") from None
    if features != FEATURES:
        raise WeightsError(f"match function {str(path)!r} was fitted on other features: {list(features)[:8]}")
    if len(fn.weights) != len(FEATURES) or not all(map(math.isfinite, (*fn.weights, fn.bias, fn.threshold))):
        raise WeightsError(f"match function {str(path)!r}: weights not {len(FEATURES)} finite numbers")
    return fn


def fit_match_function(X: np.ndarray, y: np.ndarray, l2: float = 1e-3, iterations: int = 50,
                       weight: np.ndarray | None = None) -> MatchFunction:
    """Weighted logistic regression by Newton's method (IRLS) with an L2 penalty on the weights."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    sw = np.ones(len(y)) if weight is None else np.asarray(weight, dtype=float)
    A = np.hstack([X, np.ones((len(X), 1))])
    w = np.zeros(A.shape[1])
    reg = np.full(A.shape[1], l2 * sw.sum())
    reg[-1] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(A @ w, -50, 50)))
        grad = A.T @ (sw * (p - y)) + reg * w
        Hm = (A * (sw * p * (1 - p))[:, None]).T @ A + np.diag(reg) + 1e-9 * np.eye(A.shape[1])
        step = np.linalg.solve(Hm, grad)
        w -= step
        if np.max(np.abs(step)) < 1e-9:
            break
    return MatchFunction(tuple(float(v) for v in w[:-1]), float(w[-1]))


def time_balanced_weights(X: np.ndarray, y: np.ndarray, bins: int = 6) -> np.ndarray:
    """Weights giving matches and non-matches equal mass within each bin of the time similarity.

    In the training sequences the anchors unseen for long (occluded, taken away) meet many more
    wrong percepts than right ones, so elapsed time alone would look like evidence against a
    match, and an occluded object coming back would not be re-acquired. Balancing within time
    bins removes that marginal association; time still acts through its interactions with the
    other similarities (and through the Kalman gate, which widens with it).
    """
    t = np.asarray(X, dtype=float)[:, FEATURES.index("time")]
    edges = np.quantile(t, np.linspace(0, 1, bins + 1)[1:-1])
    b = np.digitize(t, edges)
    w = np.zeros(len(y))
    for k in np.unique(b):
        for label in (0.0, 1.0):
            m = (b == k) & (np.asarray(y) == label)
            if m.any():
                w[m] = 0.5 / m.sum()
    return w * len(y) / w.sum()


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return np.log(p) - np.log1p(-p)


def assign(prob: np.ndarray, feasible: np.ndarray | None = None, threshold: float = 0.5) -> list[tuple[int, int]]:
    """Disjoint (anchor, percept) pairs maximising ``Σ logit P − logit θ`` over accepted pairs.

    ``prob`` is ``(A, Q)``; ``feasible`` (same shape, bool) masks pairs outside the gate.
    """
    prob = np.asarray(prob, dtype=float)
    if prob.size == 0:
        return []
    gain = _logit(prob) - float(_logit(np.array(threshold)))
    if feasible is not None:
        gain = np.where(feasible, gain, 0.0)
    gain = np.maximum(gain, 0.0)  # a pair not worth matching costs as much as leaving both free
    rows, cols = linear_sum_assignment(-gain)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if gain[r, c] > 0]
