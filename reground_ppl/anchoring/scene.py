"""Scenes: the anchors the anchoring system hands to the language grounder (CONTRACT.md, "Scene").

A :class:`Scene` is a snapshot of anchors in the table frame. Every anchor carries the
perception's label distribution ``labels`` (possibly only its top candidates; the remainder is mass
on unlisted categories) and optional colour / size / shape attributes, each a vocabulary word or a
distribution over words. Loading validates everything CONTRACT.md lists and raises
:class:`~reground_ppl.errors.SceneError` naming the field at fault; aliases ("grey", "spatual")
are canonicalised, so saving writes canonical words and a canonical scene round-trips exactly.

Robustness (README, "Robustness and cold start"; fuzzed by ``tests/test_fuzz_scene.py``): a file
that is not UTF-8, larger than :data:`MAX_SCENE_BYTES`, nested deeper than :data:`MAX_DEPTH`, or
holding an integer too large for a float (or over Python's 4,300-digit conversion limit) is a
``SceneError`` naming the file and the place; so are ids that would not survive being saved and
read back or printed — a lone surrogate (JSON would recombine two of them into another
character), control characters, line separators, bidirectional overrides, unassigned or
private-use code points — and ids over :data:`MAX_ID_LENGTH` characters. Every other unicode id
round-trips exactly (tested). Values quoted in messages are shortened (:func:`_show`).
"""

from __future__ import annotations

import json
import math
import reprlib
import sys
import unicodedata
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from ..errors import Errors, SceneError
from ..files import atomic_write
from ..frame import DEFAULT_WORKSPACE, Workspace
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["Anchor", "Scene", "parse_scene", "load_scene", "save_scene", "PROB_TOL", "MAX_SCENE_BYTES",
           "MAX_DEPTH", "MAX_ID_LENGTH", "MAX_ANCHORS", "check_id"]

PROB_TOL = 1e-6
MAX_SCENE_BYTES = 64 << 20  # 64 MiB: ~300,000 anchors; the file is read whole, so this bounds memory
MAX_DEPTH = 32  # a scene document is 5 deep; JSON's parser recurses, so this is checked first
MAX_ID_LENGTH = 256
MAX_ANCHORS = 100_000
MAX_COORD = 1e6  # metres: a workspace bound beyond this is no table (and its grid would overflow)
# the bidirectional controls: they reorder how an id prints (a "Trojan source" id)
_BIDI = set("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")
_short = reprlib.Repr()
_short.maxstring, _short.maxother, _short.maxlevel, _short.maxlist, _short.maxdict = 60, 60, 3, 6, 6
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
        """The most likely label."""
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
        """A copy of the anchor with the label distribution ``labels``."""
        return replace(self, labels=dict(labels))

    def to_json(self) -> dict[str, Any]:
        """The anchor as in the scene document: id, position, labels and the attributes it has."""
        doc: dict[str, Any] = {"id": self.id, "position": list(self.position), "labels": dict(self.labels)}
        for key in ATTRIBUTES:
            value = getattr(self, key)
            if value is not None:
                doc[key] = value if isinstance(value, str) else dict(value)
        return doc


@dataclass(frozen=True)
class Scene:
    """The scene document (CONTRACT.md "Scene"): the anchors, the workspace and the id of the anchor the robot
    holds (what "it" means). Read with :func:`load_scene` / :func:`parse_scene`, which validate every
    field; written with :func:`save_scene`."""
    anchors: tuple[Anchor, ...]
    workspace: Workspace = field(default_factory=lambda: DEFAULT_WORKSPACE)
    held: str | None = None
    workspace_given: bool = False  # so that saving writes back exactly what was read

    def __post_init__(self) -> None:
        ids = [a.id for a in self.anchors]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise SceneError(Errors.S001.format(id=dup))
        if self.held is not None and self.held not in ids:
            raise SceneError(Errors.S002.format(held=self.held))

    @property
    def ids(self) -> tuple[str, ...]:
        """The anchors' ids, in order."""
        return tuple(a.id for a in self.anchors)

    def __len__(self) -> int:
        return len(self.anchors)

    def anchor(self, anchor_id: str) -> Anchor:
        """The anchor with id ``anchor_id``; a :class:`~reground_ppl.errors.SceneError` if there is none."""
        for a in self.anchors:
            if a.id == anchor_id:
                return a
        raise SceneError(Errors.S003.format(id=anchor_id))

    def index(self, anchor_id: str) -> int:
        """The position of anchor ``anchor_id`` in :attr:`anchors`."""
        return self.ids.index(self.anchor(anchor_id).id)

    def with_labels(self, labels: Mapping[str, Mapping[str, float]]) -> "Scene":
        """A copy with the given anchors' label distributions replaced (belief revision)."""
        anchors = tuple(a.with_labels(labels[a.id]) if a.id in labels else a for a in self.anchors)
        return replace(self, anchors=anchors)

    def with_held(self, held: str | None) -> "Scene":
        """A copy of the scene holding ``held`` (an anchor id, or None for nothing)."""
        return replace(self, held=held)

    def to_json(self) -> dict[str, Any]:
        """The scene document (the workspace only where it is not the default)."""
        doc: dict[str, Any] = {}
        if self.workspace_given or self.workspace != DEFAULT_WORKSPACE:
            doc["workspace"] = self.workspace.to_json()
        if self.held is not None:
            doc["held"] = self.held
        doc["anchors"] = [a.to_json() for a in self.anchors]
        return doc


# --- validation ---------------------------------------------------------------------------------


def _show(value: Any) -> str:
    """A short, one-line, printable rendering of any decoded JSON value for a message."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        return f"an integer of {value.bit_length()} bits"
    try:
        return _short.repr(value)
    except (ValueError, RecursionError):  # pragma: no cover - reprlib bounds depth and size
        return f"a {type(value).__name__}"


def check_id(value: Any, where: str) -> str:
    """An anchor id that survives saving, reading back and printing exactly (module docs)."""
    if not isinstance(value, str) or not value.strip():
        raise SceneError(Errors.S004.format(where=where, got=_show(value)))
    if len(value) > MAX_ID_LENGTH:
        raise SceneError(Errors.S005.format(where=where, length=len(value), limit=MAX_ID_LENGTH))
    for i, ch in enumerate(value):
        cat = unicodedata.category(ch)
        if cat == "Cs":
            raise SceneError(Errors.S006.format(where=where, code=ord(ch), index=i))
        if cat in ("Cc", "Cn", "Co", "Zl", "Zp") or ch in _BIDI:
            raise SceneError(Errors.S007.format(where=where, code=ord(ch), index=i))
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(Errors.S008.format(where=where, got=_show(value)))
    if isinstance(value, int) and value.bit_length() > 1023:  # float() would overflow
        raise SceneError(Errors.S009.format(where=where, got=_show(value)))
    if not math.isfinite(value):
        raise SceneError(Errors.S010.format(where=where, value=value))
    return float(value)


def _probabilities(value: Any, where: str, canon, what: str) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise SceneError(Errors.S011.format(where=where, what=what, got=_show(value)))
    out: dict[str, float] = {}
    for word, p in value.items():
        name = canon(word) if isinstance(word, str) else None
        if name is None:
            raise SceneError(Errors.S012.format(where=where, what=what, got=_show(word)))
        if name in out:
            raise SceneError(Errors.S013.format(where=where, what=what, got=_show(word)))
        q = _number(p, f"{where}.{name}")
        if not 0.0 <= q <= 1.0:
            raise SceneError(Errors.S014.format(where=f"{where}.{name}", p=q))
        out[name] = q
    total = sum(out.values())
    if total > 1.0 + PROB_TOL:
        raise SceneError(Errors.S015.format(where=where, total=total))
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
            raise SceneError(Errors.S016.format(where=where, kind=kind, got=_show(value)))
        return name
    return _probabilities(value, where, canon, f"{kind} word")


def parse_scene(doc: Any, vocab: Vocabulary | None = None) -> Scene:
    """Validate a decoded scene document (CONTRACT.md) and build a :class:`Scene`."""
    vocab = vocab or vocabulary()
    if not isinstance(doc, dict):
        raise SceneError(Errors.S017.format())
    # "truth" is what `reground perceive --with-truth` adds for evaluation: read past, not kept
    unknown = set(doc) - {"workspace", "held", "anchors", "truth"}
    if unknown:
        raise SceneError(Errors.S018.format(where="scene", got=_show(sorted(unknown, key=repr)[0])))
    workspace = DEFAULT_WORKSPACE
    if "workspace" in doc:
        ws = doc["workspace"]
        if not isinstance(ws, dict) or set(ws) != {"x", "y", "z"}:
            raise SceneError(Errors.S019.format())
        bounds = {}
        for axis in "xyz":
            pair = ws[axis]
            if not isinstance(pair, list) or len(pair) != 2:
                raise SceneError(Errors.S020.format(where=f"workspace.{axis}", got=_show(pair)))
            lo, hi = (_number(v, f"workspace.{axis}") for v in pair)
            if not lo < hi:
                raise SceneError(Errors.S021.format(where=f"workspace.{axis}", lo=lo, hi=hi))
            if max(abs(lo), abs(hi)) > MAX_COORD or hi - lo < 1e-6:
                raise SceneError(Errors.S022.format(where=f"workspace.{axis}", lo=lo, hi=hi, limit=MAX_COORD))
            bounds[axis] = (lo, hi)
        workspace = Workspace(**bounds)
    if "anchors" not in doc:
        raise SceneError(Errors.S023.format(where="scene", field="anchors"))
    if not isinstance(doc["anchors"], list):
        raise SceneError(Errors.S024.format(where="anchors", got=_show(doc['anchors'])))
    if len(doc["anchors"]) > MAX_ANCHORS:
        raise SceneError(Errors.S025.format(where="anchors", count=len(doc['anchors']), limit=MAX_ANCHORS))
    anchors = []
    for n, a in enumerate(doc["anchors"]):
        where = f"anchors[{n}]"
        if not isinstance(a, dict):
            raise SceneError(Errors.S026.format(where=where, got=_show(a)))
        extra = set(a) - {"id", "position", "labels", *ATTRIBUTES}
        if extra:
            raise SceneError(Errors.S018.format(where=where, got=_show(sorted(extra, key=repr)[0])))
        for key in ("id", "position", "labels"):
            if key not in a:
                raise SceneError(Errors.S023.format(where=where, field=key))
        check_id(a["id"], f"{where}.id")
        where = f"anchor {a['id']!r}"
        pos = a["position"]
        if not isinstance(pos, list) or len(pos) != 3:
            raise SceneError(Errors.S027.format(where=f"{where}.position", got=_show(pos)))
        position = tuple(_number(v, f"{where}.position") for v in pos)
        if not workspace.contains(position):
            raise SceneError(Errors.S028.format(where=f"{where}.position", position=list(position)))
        labels = _probabilities(a["labels"], f"{where}.labels", vocab_category(vocab), "category")
        attrs = {key: _attribute(a.get(key), f"{where}.{key}", kind, vocab) for key, kind in ATTRIBUTES.items()}
        anchors.append(Anchor(a["id"], position, labels, **attrs))  # type: ignore[arg-type]
    held = doc.get("held")
    if held is not None and not isinstance(held, str):
        raise SceneError(Errors.S029.format(got=_show(held)))
    return Scene(tuple(anchors), workspace, held, workspace_given="workspace" in doc)


def vocab_category(vocab: Vocabulary):
    cats = set(vocab.categories)

    def canon(word: str) -> str | None:
        name = vocab.canonical_noun(word)
        return name if name in cats else None

    return canon


def load_scene(source: str, vocab: Vocabulary | None = None) -> Scene:
    """Read a scene from a file path, or ``-`` for standard input.

    :raises SceneError: naming the file and the fault — unreadable, over :data:`MAX_SCENE_BYTES`,
        not UTF-8 (with the byte offset), not JSON, nested deeper than :data:`MAX_DEPTH`, a number
        beyond Python's integer conversion limit, or any fault of :func:`parse_scene`."""
    shown = "standard input" if source == "-" else f"scene file {source!r}"
    try:
        if source == "-":
            stream = getattr(sys.stdin, "buffer", None)
            raw = stream.read(MAX_SCENE_BYTES + 1) if stream is not None else sys.stdin.read(MAX_SCENE_BYTES + 1)
        else:
            with open(source, "rb") as f:
                raw = f.read(MAX_SCENE_BYTES + 1)
    except OSError as exc:
        raise SceneError(Errors.S030.format(source=shown, reason=exc.strerror or exc)) from None
    except ValueError as exc:  # e.g. a path holding a NUL character
        raise SceneError(Errors.S030.format(source=shown, reason=exc)) from None
    if len(raw) > MAX_SCENE_BYTES:
        raise SceneError(Errors.S031.format(source=shown, limit_mib=MAX_SCENE_BYTES >> 20))
    try:
        text = raw.decode("utf-8") if isinstance(raw, bytes) else raw
    except UnicodeDecodeError as exc:
        raise SceneError(Errors.S032.format(source=shown, byte=raw[exc.start], offset=exc.start)) from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise SceneError(Errors.S033.format(source=shown, reason=exc.msg, line=exc.lineno, column=exc.colno)) from None
    except SceneError as exc:
        raise SceneError(Errors.S030.format(source=shown, reason=exc)) from None
    except ValueError as exc:  # an integer over Python's 4,300-digit conversion limit
        raise SceneError(Errors.S034.format(source=shown)) from None
    except RecursionError:  # JSON's decoder recurses per bracket: thousands deep exhaust the stack
        raise SceneError(Errors.S035.format(source=shown, limit=MAX_DEPTH)) from None
    if _depth(doc) > MAX_DEPTH:
        raise SceneError(Errors.S036.format(source=shown, limit=MAX_DEPTH))
    try:
        return parse_scene(doc, vocab)
    except SceneError as exc:
        raise SceneError(Errors.S030.format(source=shown, reason=exc)) from None


def _depth(doc: Any) -> int:
    """The nesting depth of a decoded JSON value (iterative; stops once past :data:`MAX_DEPTH`)."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        value, d = stack.pop()
        if isinstance(value, (dict, list)):
            deepest = max(deepest, d)
            if deepest > MAX_DEPTH:
                return deepest
            stack.extend((v, d + 1) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


def _reject_constant(name: str):
    raise SceneError(Errors.S037.format(name=name))


def save_scene(scene: Scene, path: str) -> None:
    """Write a scene atomically (a temporary file renamed into place: nothing half-written).

    Positions are written to the micrometre and probabilities to 6 decimals (a file says 0.81, not
    0.8100000094759902); a distribution is never rounded past a sum of 1."""
    doc = scene.to_json()
    for a in doc["anchors"]:
        a["position"] = [round(float(v), 6) for v in a["position"]]
        for key in ("labels", *ATTRIBUTES):
            if isinstance(a.get(key), dict):
                a[key] = _rounded_distribution(a[key])
    atomic_write(path, json.dumps(doc, indent=2) + "\n")


def _rounded_distribution(dist: dict[str, float], places: int = 6) -> dict[str, float]:
    out = {k: round(float(v), places) for k, v in dist.items()}
    if sum(out.values()) > max(1.0, sum(dist.values())):  # rounding up must not push it over 1: round down
        scale = 10 ** places
        out = {k: math.floor(float(v) * scale + 1e-9) / scale for k, v in dist.items()}
    return out
