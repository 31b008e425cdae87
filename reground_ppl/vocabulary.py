"""The vocabulary: nouns, adjectives, prepositions and verbs, loaded from ``data/vocabulary.json``.

That data file is the single source of truth; nothing else lists words. Its order fixes the grid's
channels: the 129 nouns first (the 101 categories of the anchoring system, the 26 objects and
fixtures LIBERO's instructions name, the table and the generic "object"), then the 26 adjectives
(``C = 155``). A noun marked ``"grid": false`` would have no channel (:attr:`Vocabulary.extra_nouns`,
empty in the packaged file): the parser reads it, the grounder says it cannot ground it. Descriptors (makers, materials),
superlatives and ordinals only reach the parser. To add a word, add an entry (or
an alias) to the file; the parser, the grid and the synthetic data pick it up, and the grounder's
weights (keyed by :attr:`Vocabulary.digest`) must be retrained.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources

from .errors import Errors, VocabularyError

__all__ = ["Noun", "Adjective", "Preposition", "Descriptor", "Superlative", "Ordinal", "Vocabulary", "load_vocabulary", "vocabulary"]


@dataclass(frozen=True)
class Noun:
    """A category noun: its canonical name, aliases and WordNet id; ``generic`` for ``object``, true of every
    anchor."""
    name: str
    aliases: tuple[str, ...] = ()
    wordnet: str | None = None
    generic: bool = False  # "object": true of every anchor
    container: bool = False  # "from X" reads as "in X" (else "on X")
    place: bool = False  # names the table (the workspace) itself, never an anchor's label
    grid: bool = True  # has a grid channel (False: the parser reads it, the grounder is not trained for it)
    half_width: float | None = None  # metres: how far a whole's parts and a container's inside reach (grounding/semantics)
    parts: tuple[str, ...] = ()  # the parts a whole of this category has ("the top drawer" alone: of a cabinet)


@dataclass(frozen=True)
class Adjective:
    """An adjective: its canonical name, its kind (colour, size or shape), aliases and the group of
    near-synonyms an anchor's size sets together."""
    name: str
    kind: str  # "colour" | "size" | "shape"
    aliases: tuple[str, ...] = ()
    group: str | None = None  # near-synonyms ("big", "large") that an anchor's size sets together


@dataclass(frozen=True)
class Preposition:
    """A spatial relation and its meaning in the table frame.

    ``kind`` is one of ``direction`` (``direction`` is the unit step in x, y, z), ``adjacent``,
    ``proximity``, ``distance`` (far), ``support`` (on top), ``vertical`` (above/below, ±z) and
    ``containment`` (in).
    """

    name: str
    kind: str
    direction: tuple[int, int, int]
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True)
class Descriptor:
    """A maker or material word of an object's name ("akita", "wooden"): accepted in a noun
    phrase, no grid channel (perception does not observe it), never part of a program."""

    name: str
    aliases: tuple[str, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class Superlative:
    """A selector word: which of an expression's referents is meant. ``kind``: ``axis`` (the
    extreme along ``direction`` in the table frame: leftmost +y, frontmost −x, topmost +z),
    ``middle`` (the median of a row), ``distance`` (to a reference, ``direction[2]`` −1 closest,
    +1 farthest) or ``size`` (+1 biggest, −1 smallest)."""

    name: str
    kind: str
    direction: tuple[int, int, int]
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True)
class Ordinal:
    """An ordinal word and its rank (``last`` = −1: the first from the other end)."""

    name: str
    rank: int
    aliases: tuple[str, ...] = ()


SUPERLATIVE_KINDS = ("axis", "middle", "distance", "size")
PREPOSITION_KINDS = ("direction", "adjacent", "proximity", "distance", "support", "vertical", "containment")
ADJECTIVE_KINDS = ("colour", "size", "shape")


@dataclass(frozen=True)
class Vocabulary:
    """The words (nouns, adjectives, prepositions, verbs) read from ``data/vocabulary.json``, with the digest
    that keys trained weights to this vocabulary. Use :func:`vocabulary` for the shipped one."""
    nouns: tuple[Noun, ...]
    adjectives: tuple[Adjective, ...]
    prepositions: tuple[Preposition, ...]
    verbs: tuple[tuple[str, tuple[str, ...]], ...]  # (action, verb phrases)
    digest: str  # sha256 of the channel layout and prepositions: keys trained weights to this vocabulary
    descriptors: tuple[Descriptor, ...] = ()
    extra_nouns: tuple[Noun, ...] = ()  # nouns without a grid channel (``grid: false``)
    superlatives: tuple[Superlative, ...] = ()
    ordinals: tuple[Ordinal, ...] = ()

    # --- indices -------------------------------------------------------------------------
    @property
    def noun_names(self) -> tuple[str, ...]:
        """The nouns' canonical names, in channel order."""
        return tuple(n.name for n in self.nouns)

    @property
    def adjective_names(self) -> tuple[str, ...]:
        """The adjectives' canonical names, in channel order."""
        return tuple(a.name for a in self.adjectives)

    @property
    def preposition_names(self) -> tuple[str, ...]:
        """The prepositions' canonical names."""
        return tuple(p.name for p in self.prepositions)

    @property
    def categories(self) -> tuple[str, ...]:
        """The labels a perception may give an anchor: every noun but the generic one and the table."""
        return tuple(n.name for n in self.nouns if not n.generic and not n.place)

    @property
    def all_nouns(self) -> tuple[Noun, ...]:
        """The grid's nouns, then those without a channel (what the parser reads)."""
        return self.nouns + self.extra_nouns

    def noun(self, name: str) -> Noun:
        """The entry of a canonical noun (with or without a grid channel)."""
        for n in self.all_nouns:
            if n.name == name:
                return n
        raise VocabularyError(Errors.V001.format(name=name))

    @property
    def n_channels(self) -> int:
        """The grid's channels: nouns, then adjectives."""
        return len(self.nouns) + len(self.adjectives)

    def noun_channel(self, name: str) -> int:
        """Grid channel of a canonical noun (channels ``0 … len(nouns) − 1``)."""
        return self.noun_index(name)

    def adjective_channel(self, name: str) -> int:
        """Grid channel of a canonical adjective (after the nouns: "orange" has two channels)."""
        try:
            return len(self.nouns) + self.adjective_names.index(name)
        except ValueError:
            raise VocabularyError(Errors.V002.format(name=name)) from None

    def verbs_of(self, action: str) -> tuple[str, ...]:
        """The verbs of ``action`` (``pick`` or ``place``)."""
        return dict(self.verbs)[action]

    def noun_index(self, name: str) -> int:
        """The channel of the noun ``name``; a :class:`~reground_ppl.errors.VocabularyError` for an unknown
        one."""
        try:
            return self.noun_names.index(name)
        except ValueError:
            raise VocabularyError(Errors.V003.format(name=name)) from None

    def adjective(self, name: str) -> Adjective:
        """The adjective entry ``name``."""
        for a in self.adjectives:
            if a.name == name:
                return a
        raise VocabularyError(Errors.V004.format(kind="adjective", name=name))

    def preposition(self, name: str) -> Preposition:
        """The preposition entry ``name``."""
        for p in self.prepositions:
            if p.name == name:
                return p
        raise VocabularyError(Errors.V004.format(kind="preposition", name=name))

    def words_of_kind(self, kind: str) -> tuple[str, ...]:
        """The adjectives of one ``kind`` (``colour``, ``size`` or ``shape``)."""
        return tuple(a.name for a in self.adjectives if a.kind == kind)

    def group_of(self, adjective: str) -> tuple[str, ...]:
        """The adjective and its near-synonyms (same ``group``)."""
        a = self.adjective(adjective)
        if a.group is None:
            return (a.name,)
        return tuple(b.name for b in self.adjectives if b.group == a.group)

    def without_extents(self) -> "Vocabulary":
        """This vocabulary with no noun's ``half_width``: every container is its cell column, as in
        the paper's grammar (the base grounder's curriculum, :func:`~.grounding.train.train`, runs on
        it; a container's extent is a form past that grammar, :func:`~.grounding.semantics.contains`).
        The digest is unchanged: the extents decide no channel."""
        return replace(self, nouns=tuple(replace(n, half_width=None) for n in self.nouns),
                       extra_nouns=tuple(replace(n, half_width=None) for n in self.extra_nouns))

    # --- canonical forms ----------------------------------------------------------------------
    def wholes_of(self, part: str) -> tuple[str, ...]:
        """The categories whose wholes have the part ``part`` (a canonical noun: "drawer" → cabinet)."""
        return tuple(n.name for n in self.all_nouns if part in n.parts)

    def canonical_noun(self, text: str) -> str | None:
        """The canonical noun a spelling or alias ``text`` names, or None."""
        return _lookup(self)["noun"].get(_norm(text))

    def canonical_adjective(self, text: str) -> str | None:
        """The canonical adjective a spelling or alias ``text`` names, or None."""
        return _lookup(self)["adjective"].get(_norm(text))

    def canonical_preposition(self, text: str) -> str | None:
        """The canonical preposition a spelling ``text`` names, or None."""
        return _lookup(self)["preposition"].get(_norm(text))

    def preposition_phrases(self) -> dict[str, str]:
        """Every spelling (canonical and alias, lower case, single spaces) → canonical name."""
        return dict(_lookup(self)["preposition"])

    def noun_phrases(self) -> dict[str, str]:
        """Every accepted noun spelling → its canonical noun."""
        return dict(_lookup(self)["noun"])

    def adjective_phrases(self) -> dict[str, str]:
        """Every accepted adjective spelling → its canonical adjective."""
        return dict(_lookup(self)["adjective"])

    def descriptor_phrases(self) -> dict[str, str]:
        """Every spelling of a descriptor (maker, material) → its canonical name."""
        return dict(_lookup(self)["descriptor"])

    def superlative_phrases(self) -> dict[str, str]:
        """Every spelling of a superlative ("far left", "closest to you") → its canonical name."""
        return dict(_lookup(self)["superlative"])

    def ordinal_phrases(self) -> dict[str, str]:
        """Every spelling of an ordinal ("2nd") → its canonical name."""
        return dict(_lookup(self)["ordinal"])

    @property
    def superlative_names(self) -> tuple[str, ...]:
        """The canonical superlatives, in file order."""
        return tuple(s.name for s in self.superlatives)

    def superlative(self, name: str) -> Superlative:
        """The entry of a canonical superlative."""
        for s in self.superlatives:
            if s.name == name:
                return s
        raise VocabularyError(Errors.V004.format(kind="superlative", name=name))

    def ordinal(self, name: str) -> Ordinal:
        """The entry of a canonical ordinal."""
        for o in self.ordinals:
            if o.name == name:
                return o
        raise VocabularyError(Errors.V004.format(kind="ordinal", name=name))


def _norm(text: str) -> str:
    return " ".join(text.lower().replace("_", " ").split())


@lru_cache(maxsize=8)
def _lookup(v: Vocabulary) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {k: {} for k in ("noun", "adjective", "preposition", "descriptor",
                                                      "superlative", "ordinal")}
    for kind, entries in (("noun", v.all_nouns), ("adjective", v.adjectives), ("preposition", v.prepositions),
                          ("descriptor", v.descriptors), ("superlative", v.superlatives), ("ordinal", v.ordinals)):
        table = out[kind]
        for e in entries:
            for spelling in (e.name, *e.aliases):
                key = _norm(spelling)
                if key in table and table[key] != e.name:
                    raise VocabularyError(Errors.V005.format(kind=kind, spelling=spelling, first=table[key], second=e.name))
                table[key] = e.name
    return out


def _parse(doc: dict, digest: str) -> Vocabulary:
    try:
        every = tuple(
            Noun(n["name"], tuple(n.get("aliases", ())), n.get("wordnet"), bool(n.get("generic", False)),
                 bool(n.get("container", False)), bool(n.get("place", False)), bool(n.get("grid", True)),
                 None if n.get("half_width") is None else float(n["half_width"]), tuple(n.get("parts", ())))
            for n in doc["nouns"]
        )
        nouns = tuple(n for n in every if n.grid)
        extra_nouns = tuple(n for n in every if not n.grid)
        descriptors = tuple(Descriptor(e["name"], tuple(e.get("aliases", ())), str(e.get("note", "")))
                            for e in doc.get("descriptors", ()))
        superlatives = tuple(Superlative(e["name"], e["kind"], tuple(int(x) for x in e["direction"]),
                                         tuple(e.get("aliases", ()))) for e in doc.get("superlatives", ()))
        ordinals = tuple(Ordinal(e["name"], int(e["rank"]), tuple(e.get("aliases", ()))) for e in doc.get("ordinals", ()))
        adjectives = tuple(
            Adjective(a["name"], a["kind"], tuple(a.get("aliases", ())), a.get("group")) for a in doc["adjectives"]
        )
        prepositions = tuple(
            Preposition(p["name"], p["kind"], tuple(int(d) for d in p["direction"]), tuple(p.get("aliases", ())))
            for p in doc["prepositions"]
        )
        verbs = tuple((k, tuple(v)) for k, v in doc["verbs"].items())
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise VocabularyError(Errors.V006.format(kind=type(exc).__name__, detail=str(exc)[:60])) from None
    words = [w for e in (*nouns, *extra_nouns, *adjectives, *prepositions, *descriptors, *superlatives, *ordinals)
             for w in (e.name, *e.aliases)]
    words += [k for k, _ in verbs] + [w for _, v in verbs for w in v]
    if not all(isinstance(w, str) and w.strip() for w in words):
        raise VocabularyError(Errors.V007.format())
    for kind, names in (("noun", [n.name for n in (*nouns, *extra_nouns)]), ("adjective", [a.name for a in adjectives]),
                        ("preposition", [p.name for p in prepositions])):
        if len(set(names)) != len(names):
            raise VocabularyError(Errors.V008.format(kind=kind))
    for a in adjectives:
        if a.kind not in ADJECTIVE_KINDS:
            raise VocabularyError(Errors.V009.format(kind="adjective", name=a.name, value=a.kind))
    for e in superlatives:
        if e.kind not in SUPERLATIVE_KINDS:
            raise VocabularyError(Errors.V009.format(kind="superlative", name=e.name, value=e.kind))
    for p in prepositions:
        if p.kind not in PREPOSITION_KINDS:
            raise VocabularyError(Errors.V009.format(kind="preposition", name=p.name, value=p.kind))
    v = Vocabulary(nouns, adjectives, prepositions, verbs, digest, descriptors, extra_nouns, superlatives, ordinals)
    _lookup(v)  # fail early on clashing aliases
    return v


def load_vocabulary(path: str | None = None) -> Vocabulary:
    """Load a vocabulary file (default: the packaged ``data/vocabulary.json``)."""
    shown = "reground_ppl/data/vocabulary.json" if path is None else str(path)
    try:
        if path is None:
            raw = resources.files("reground_ppl").joinpath("data/vocabulary.json").read_bytes()
        else:
            with open(path, "rb") as f:
                raw = f.read()
        doc = json.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise VocabularyError(Errors.V010.format(path=shown, reason=exc.strerror or exc)) from None
    except UnicodeDecodeError as exc:
        raise VocabularyError(Errors.V011.format(path=shown, offset=exc.start)) from None
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise VocabularyError(Errors.V012.format(path=shown, detail=str(exc)[:80])) from None
    try:
        vocab = _parse(doc, "")
    except VocabularyError as exc:
        raise VocabularyError(Errors.V010.format(path=shown, reason=exc)) from None
    return replace(vocab, digest=_digest(vocab))


def _digest(v: Vocabulary) -> str:
    """Hash of what trained weights depend on: the channel order (nouns, adjectives and their size
    groups) and the prepositions with their meaning. Aliases and verbs only touch the parser."""
    key = {
        "nouns": [[n.name, n.generic] + (["place"] if n.place else []) for n in v.nouns],
        "adjectives": [[a.name, a.kind, a.group] for a in v.adjectives],
        "prepositions": [[p.name, p.kind, list(p.direction)] for p in v.prepositions],
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=1)
def vocabulary() -> Vocabulary:
    """The packaged vocabulary (cached)."""
    return load_vocabulary()
