"""The vocabulary: nouns, adjectives, prepositions and verbs, loaded from ``data/vocabulary.json``.

That data file is the single source of truth; nothing else lists words. Its order fixes the grid's
channels: the 102 nouns first, then the 26 adjectives (``C = 128``). To add a word, add an entry (or
an alias) to the file; the parser, the grid and the synthetic data pick it up, and the grounder's
weights (keyed by :attr:`Vocabulary.digest`) must be retrained.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources

from .errors import VocabularyError

__all__ = ["Noun", "Adjective", "Preposition", "Vocabulary", "load_vocabulary", "vocabulary"]


@dataclass(frozen=True)
class Noun:
    """A category noun: its canonical name, aliases and WordNet id; ``generic`` for ``object``, true of every
    anchor."""
    name: str
    aliases: tuple[str, ...] = ()
    wordnet: str | None = None
    generic: bool = False  # "object": true of every anchor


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
        """The labels a perception may give an anchor: every noun but the generic one."""
        return tuple(n.name for n in self.nouns if not n.generic)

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
            raise VocabularyError(f"unknown adjective {name!r}: not in the vocabulary") from None

    def verbs_of(self, action: str) -> tuple[str, ...]:
        """The verbs of ``action`` (``pick`` or ``place``)."""
        return dict(self.verbs)[action]

    def noun_index(self, name: str) -> int:
        """The channel of the noun ``name``; a :class:`~reground_ppl.errors.VocabularyError` for an unknown
        one."""
        try:
            return self.noun_names.index(name)
        except ValueError:
            raise VocabularyError(f"unknown category {name!r}: not a noun of the vocabulary") from None

    def adjective(self, name: str) -> Adjective:
        """The adjective entry ``name``."""
        for a in self.adjectives:
            if a.name == name:
                return a
        raise VocabularyError(f"unknown adjective {name!r}")

    def preposition(self, name: str) -> Preposition:
        """The preposition entry ``name``."""
        for p in self.prepositions:
            if p.name == name:
                return p
        raise VocabularyError(f"unknown preposition {name!r}")

    def words_of_kind(self, kind: str) -> tuple[str, ...]:
        """The adjectives of one ``kind`` (``colour``, ``size`` or ``shape``)."""
        return tuple(a.name for a in self.adjectives if a.kind == kind)

    def group_of(self, adjective: str) -> tuple[str, ...]:
        """The adjective and its near-synonyms (same ``group``)."""
        a = self.adjective(adjective)
        if a.group is None:
            return (a.name,)
        return tuple(b.name for b in self.adjectives if b.group == a.group)

    # --- canonical forms ----------------------------------------------------------------------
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


def _norm(text: str) -> str:
    return " ".join(text.lower().replace("_", " ").split())


@lru_cache(maxsize=8)
def _lookup(v: Vocabulary) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {"noun": {}, "adjective": {}, "preposition": {}}
    for kind, entries in (("noun", v.nouns), ("adjective", v.adjectives), ("preposition", v.prepositions)):
        table = out[kind]
        for e in entries:
            for spelling in (e.name, *e.aliases):
                key = _norm(spelling)
                if key in table and table[key] != e.name:
                    raise VocabularyError(f"vocabulary: {kind} spelling {spelling!r} maps to both {table[key]!r} and {e.name!r}")
                table[key] = e.name
    return out


def _parse(doc: dict, digest: str) -> Vocabulary:
    try:
        nouns = tuple(
            Noun(n["name"], tuple(n.get("aliases", ())), n.get("wordnet"), bool(n.get("generic", False)))
            for n in doc["nouns"]
        )
        adjectives = tuple(
            Adjective(a["name"], a["kind"], tuple(a.get("aliases", ())), a.get("group")) for a in doc["adjectives"]
        )
        prepositions = tuple(
            Preposition(p["name"], p["kind"], tuple(int(d) for d in p["direction"]), tuple(p.get("aliases", ())))
            for p in doc["prepositions"]
        )
        verbs = tuple((k, tuple(v)) for k, v in doc["verbs"].items())
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise VocabularyError(f"malformed ({type(exc).__name__}: {str(exc)[:60]})") from None
    words = [w for e in (*nouns, *adjectives, *prepositions) for w in (e.name, *e.aliases)]
    words += [k for k, _ in verbs] + [w for _, v in verbs for w in v]
    if not all(isinstance(w, str) and w.strip() for w in words):
        raise VocabularyError("every name, alias and verb must be a non-empty string")
    for kind, names in (("noun", [n.name for n in nouns]), ("adjective", [a.name for a in adjectives]),
                        ("preposition", [p.name for p in prepositions])):
        if len(set(names)) != len(names):
            raise VocabularyError(f"vocabulary: a {kind} is listed twice")
    for a in adjectives:
        if a.kind not in ADJECTIVE_KINDS:
            raise VocabularyError(f"vocabulary: adjective {a.name!r} has unknown kind {a.kind!r}")
    for p in prepositions:
        if p.kind not in PREPOSITION_KINDS:
            raise VocabularyError(f"vocabulary: preposition {p.name!r} has unknown kind {p.kind!r}")
    v = Vocabulary(nouns, adjectives, prepositions, verbs, digest)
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
        raise VocabularyError(f"vocabulary file {shown!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise VocabularyError(f"vocabulary file {shown!r} is not UTF-8 (byte offset {exc.start})") from None
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise VocabularyError(f"vocabulary file {shown!r} is not JSON: {str(exc)[:80]}") from None
    try:
        vocab = _parse(doc, "")
    except VocabularyError as exc:
        raise VocabularyError(f"vocabulary file {shown!r}: {exc}") from None
    return replace(vocab, digest=_digest(vocab))


def _digest(v: Vocabulary) -> str:
    """Hash of what trained weights depend on: the channel order (nouns, adjectives and their size
    groups) and the prepositions with their meaning. Aliases and verbs only touch the parser."""
    key = {
        "nouns": [[n.name, n.generic] for n in v.nouns],
        "adjectives": [[a.name, a.kind, a.group] for a in v.adjectives],
        "prepositions": [[p.name, p.kind, list(p.direction)] for p in v.prepositions],
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=1)
def vocabulary() -> Vocabulary:
    """The packaged vocabulary (cached)."""
    return load_vocabulary()
