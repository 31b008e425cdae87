"""Scenes: the anchors the anchoring system hands to the language grounder (CONTRACT.md, "Scene").

A :class:`Scene` is a snapshot of anchors in the table frame. Every anchor carries the
perception's label distribution ``labels`` (possibly only its top candidates; the remainder is mass
on unlisted categories) and optional colour / size / shape attributes, each a vocabulary word or a
distribution over words. Loading validates everything CONTRACT.md lists and raises
:class:`~reground_ppl.errors.SceneError` naming the field at fault; aliases ("grey", "spatual")
are canonicalised, so saving writes canonical words and a canonical scene round-trips exactly.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from ..errors import SceneError
from ..files import atomic_write
from ..frame import DEFAULT_WORKSPACE, Workspace
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["Anchor", "Scene", "parse_scene", "load_scene", "save_scene", "PROB_TOL"]

PROB_TOL = 1e-6
ATTRIBUTES = {"color": "colour", "size": "size", "shape": "shape"}
Attribute = str | dict[str, float] | None


@dataclass(frozen=True)
class Anchor:
    """One anchored object. ``labels`` keeps the document's order; use :meth:`top_labels`."""

    id: str
    position: tuple[float, float, float]
    labels: dict[str, float]
    color: Attribute = None
    size: Attribute = None
    shape: Attribute = None

    def top_labels(self, k: int | None = None) -> list[tuple[str, float]]:
        """Candidate labels by decreasing probability (ties by name), at most ``k``."""
        ranked = sorted(self.labels.items(), key=lambda kv: (-kv[1], kv[0]))
        return ranked if k is None else ranked[:k]

    @property
    def top_label(self) -> str:
        return self.top_labels(1)[0][0]

    def prior(self, k: int) -> dict[str, float]:
        """The top-``k`` labels renormalised to sum to 1 (the reasoning layer's prior).

        Where every top-``k`` probability is zero, the prior is uniform over them."""
        top = self.top_labels(k)
        total = sum(p for _, p in top)
        if total <= 0:
            return {name: 1.0 / len(top) for name, _ in top}
        return {name: p / total for name, p in top}

    def attribute(self, name: str) -> dict[str, float]:
        """``color``/``size``/``shape`` as a distribution (a word is probability 1; absent is {})."""
        value = getattr(self, name)
        if value is None:
            return {}
        if isinstance(value, str):
            return {value: 1.0}
        return dict(value)

    def with_labels(self, labels: Mapping[str, float]) -> "Anchor":
        return replace(self, labels=dict(labels))

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"id": self.id, "position": list(self.position), "labels": dict(self.labels)}
        for key in ATTRIBUTES:
            value = getattr(self, key)
            if value is not None:
                doc[key] = value if isinstance(value, str) else dict(value)
        return doc


@dataclass(frozen=True)
class Scene:
    anchors: tuple[Anchor, ...]
    workspace: Workspace = field(default_factory=lambda: DEFAULT_WORKSPACE)
    held: str | None = None
    workspace_given: bool = False  # so that saving writes back exactly what was read

    def __post_init__(self) -> None:
        ids = [a.id for a in self.anchors]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise SceneError(f"anchors: duplicate id {dup!r}")
        if self.held is not None and self.held not in ids:
            raise SceneError(f"held: {self.held!r} names no anchor")

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.anchors)

    def __len__(self) -> int:
        return len(self.anchors)

    def anchor(self, anchor_id: str) -> Anchor:
        for a in self.anchors:
            if a.id == anchor_id:
                return a
        raise SceneError(f"no anchor {anchor_id!r} in the scene")

    def index(self, anchor_id: str) -> int:
        return self.ids.index(self.anchor(anchor_id).id)

    def with_labels(self, labels: Mapping[str, Mapping[str, float]]) -> "Scene":
        """A copy with the given anchors' label distributions replaced (belief revision)."""
        anchors = tuple(a.with_labels(labels[a.id]) if a.id in labels else a for a in self.anchors)
        return replace(self, anchors=anchors)

    def with_held(self, held: str | None) -> "Scene":
        return replace(self, held=held)

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {}
        if self.workspace_given or self.workspace != DEFAULT_WORKSPACE:
            doc["workspace"] = self.workspace.to_json()
        if self.held is not None:
            doc["held"] = self.held
        doc["anchors"] = [a.to_json() for a in self.anchors]
        return doc


# --- validation ---------------------------------------------------------------------------------


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise SceneError(f"{where}: must be finite, got {value!r}")
    return float(value)


def _probabilities(value: Any, where: str, canon, what: str) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise SceneError(f"{where}: expected a non-empty object of {what} → probability")
    out: dict[str, float] = {}
    for word, p in value.items():
        name = canon(word) if isinstance(word, str) else None
        if name is None:
            raise SceneError(f"{where}: unknown {what} {word!r} (not in the vocabulary)")
        if name in out:
            raise SceneError(f"{where}: {what} {word!r} listed twice")
        q = _number(p, f"{where}.{word}")
        if not 0.0 <= q <= 1.0:
            raise SceneError(f"{where}.{word}: probability {q} outside [0, 1]")
        out[name] = q
    total = sum(out.values())
    if total > 1.0 + PROB_TOL:
        raise SceneError(f"{where}: probabilities sum to {total:.6g} > 1")
    return out


def _attribute(value: Any, where: str, kind: str, vocab: Vocabulary) -> Attribute:
    def canon(word: str) -> str | None:
        name = vocab.canonical_adjective(word)
        if name is None or vocab.adjective(name).kind != kind:
            return None
        return name

    if value is None:
        return None
    if isinstance(value, str):
        name = canon(value)
        if name is None:
            raise SceneError(f"{where}: unknown {kind} word {value!r}")
        return name
    return _probabilities(value, where, canon, f"{kind} word")


def parse_scene(doc: Any, vocab: Vocabulary | None = None) -> Scene:
    """Validate a decoded scene document (CONTRACT.md) and build a :class:`Scene`."""
    vocab = vocab or vocabulary()
    if not isinstance(doc, dict):
        raise SceneError("scene: expected a JSON object with an 'anchors' list")
    # "truth" is what `reground perceive --with-truth` adds for evaluation: read past, not kept
    unknown = set(doc) - {"workspace", "held", "anchors", "truth"}
    if unknown:
        raise SceneError(f"scene: unknown field {sorted(unknown)[0]!r}")
    workspace = DEFAULT_WORKSPACE
    if "workspace" in doc:
        ws = doc["workspace"]
        if not isinstance(ws, dict) or set(ws) != {"x", "y", "z"}:
            raise SceneError("workspace: expected {'x': [lo, hi], 'y': [lo, hi], 'z': [lo, hi]}")
        bounds = {}
        for axis in "xyz":
            pair = ws[axis]
            if not isinstance(pair, list) or len(pair) != 2:
                raise SceneError(f"workspace.{axis}: expected [lo, hi]")
            lo, hi = (_number(v, f"workspace.{axis}") for v in pair)
            if not lo < hi:
                raise SceneError(f"workspace.{axis}: lo {lo} must be below hi {hi}")
            bounds[axis] = (lo, hi)
        workspace = Workspace(**bounds)
    if "anchors" not in doc:
        raise SceneError("scene: missing field 'anchors'")
    if not isinstance(doc["anchors"], list):
        raise SceneError("anchors: expected a list")
    anchors = []
    for n, a in enumerate(doc["anchors"]):
        where = f"anchors[{n}]"
        if not isinstance(a, dict):
            raise SceneError(f"{where}: expected an object")
        extra = set(a) - {"id", "position", "labels", *ATTRIBUTES}
        if extra:
            raise SceneError(f"{where}: unknown field {sorted(extra)[0]!r}")
        for key in ("id", "position", "labels"):
            if key not in a:
                raise SceneError(f"{where}: missing field {key!r}")
        if not isinstance(a["id"], str) or not a["id"].strip():
            raise SceneError(f"{where}.id: expected a non-empty string")
        where = f"anchor {a['id']!r}"
        pos = a["position"]
        if not isinstance(pos, list) or len(pos) != 3:
            raise SceneError(f"{where}.position: expected [x, y, z]")
        position = tuple(_number(v, f"{where}.position") for v in pos)
        if not workspace.contains(position):
            raise SceneError(f"{where}.position: {list(position)} is outside the workspace")
        labels = _probabilities(a["labels"], f"{where}.labels", vocab_category(vocab), "category")
        attrs = {key: _attribute(a.get(key), f"{where}.{key}", kind, vocab) for key, kind in ATTRIBUTES.items()}
        anchors.append(Anchor(a["id"], position, labels, **attrs))  # type: ignore[arg-type]
    held = doc.get("held")
    if held is not None and not isinstance(held, str):
        raise SceneError("held: expected an anchor id (a string)")
    return Scene(tuple(anchors), workspace, held, workspace_given="workspace" in doc)


def vocab_category(vocab: Vocabulary):
    cats = set(vocab.categories)

    def canon(word: str) -> str | None:
        name = vocab.canonical_noun(word)
        return name if name in cats else None

    return canon


def load_scene(source: str, vocab: Vocabulary | None = None) -> Scene:
    """Read a scene from a file path, or ``-`` for standard input."""
    try:
        if source == "-":
            text = sys.stdin.read()
        else:
            with open(source, encoding="utf-8") as f:
                text = f.read()
    except OSError as exc:
        raise SceneError(f"scene file {source!r}: {exc.strerror or exc}") from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise SceneError(f"scene file {source!r} is not JSON: {exc.msg} (line {exc.lineno})") from None
    return parse_scene(doc, vocab)


def _reject_constant(name: str):
    raise SceneError(f"scene: {name} is not a valid number")


def save_scene(scene: Scene, path: str) -> None:
    """Write a scene atomically (a temporary file renamed into place: nothing half-written)."""
    atomic_write(path, json.dumps(scene.to_json(), indent=2) + "\n")
