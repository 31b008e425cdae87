"""A disk cache of parsed instructions, for the command line's cold start.

Loading spaCy costs seconds (importing it and its model: ~3 s of CPU on the shared machine, most
of ``reground parse``); the parse itself takes ~5 ms. :func:`parse_cached` looks the instruction
up first, keyed by the exact text and a digest of everything the answer depends on — the
vocabulary's full file, the parser's source (``parse.py``, ``lexicon.py``, ``program.py``) and the
spaCy model's version — so a change to any of them misses. A hit is rebuilt with
:meth:`Program.from_json`, which validates it against the vocabulary like any program. Only
successful parses are stored (an error is recomputed, so its message is always current).

On a miss spaCy starts inside :func:`start_up`, with two *start-up* caches beside this one that
hold nothing about any instruction: the compiled regular expressions (:mod:`.regex_cache`) and the
vocabulary's phrases as tokens (``tokens-<digest>.json``, the digest above; a file with any entry
that is not a list of strings is not used). ``REGROUND_CACHE=0`` turns off the cache of answers
only (every instruction is parsed, as a first parse); ``REGROUND_START_CACHE=0`` the start-up ones.

The file is ``$REGROUND_CACHE_DIR`` or ``$XDG_CACHE_HOME/reground-ppl`` (default
``~/.cache/reground-ppl``) ``/parse-<digest>.json``, at most :data:`MAX_ENTRIES` entries (the
oldest dropped), written atomically; ``REGROUND_CACHE=0`` turns it off. A cache that cannot be
read or written is ignored: it only ever saves time. The library's
:func:`~.parse.parse_instruction` does not use it; the CLI's ``parse`` and ``relabel`` do.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from contextlib import contextmanager
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from .program import Program

__all__ = ["parse_cached", "start_up", "start_caches_on", "cache_path", "cache_dir", "tokens_path", "MAX_ENTRIES"]

MAX_ENTRIES = 2000
_SOURCES = ("parse.py", "lexicon.py", "program.py")


@lru_cache(maxsize=1)
def _digest() -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    h.update((here.parent / "data" / "vocabulary.json").read_bytes())
    from .lexicon import SPACY_MODEL

    try:
        h.update(metadata.version(SPACY_MODEL.replace("_", "-")).encode())
        h.update(metadata.version("spacy").encode())
    except metadata.PackageNotFoundError:  # pragma: no cover - then parsing fails anyway
        pass
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The folder of the project's caches (``$REGROUND_CACHE_DIR``, else ``$XDG_CACHE_HOME`` or
    ``~/.cache``, then ``reground-ppl``)."""
    base = os.environ.get("REGROUND_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "reground-ppl")
    return Path(base)


def cache_path() -> Path | None:
    """Where the cache lives, or ``None`` when it is turned off."""
    if os.environ.get("REGROUND_CACHE", "1").strip() == "0":
        return None
    return cache_dir() / f"parse-{_digest()}.json"


def _read(path: Path) -> dict:
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}
    return doc if isinstance(doc, dict) else {}


@contextmanager
def start_up():
    """spaCy's start-up with the start-up caches: before the body (importing and loading spaCy,
    building the lexicon — never parsing an instruction, so that nothing of one is stored), the
    stored engine code of the regular expressions (:mod:`.regex_cache`) and the vocabulary's
    tokenizations (:data:`.lexicon.KNOWN_TOKENS`) are given; after it — also when the body raised
    the project's error — what was missing is stored. ``REGROUND_START_CACHE=0`` turns both off.
    Does nothing when spaCy is already imported."""
    if "spacy" in sys.modules:
        yield
        return
    from ..errors import RegroundError
    from . import regex_cache

    patterns = regex_cache.regex_cache_path()
    seeded = regex_cache.seed(patterns)
    tokens = tokens_path()
    _read_tokens(tokens)
    try:
        yield
    except RegroundError:
        _after_start(patterns, seeded, tokens)
        raise
    _after_start(patterns, seeded, tokens)


def start_caches_on() -> bool:
    """Whether the start-up caches are in use (``REGROUND_START_CACHE=0`` turns them off)."""
    return os.environ.get("REGROUND_START_CACHE", "1").strip() != "0"


def tokens_path() -> Path | None:
    """The start-up cache of the vocabulary's tokenizations (:data:`.lexicon.KNOWN_TOKENS`), or
    ``None`` when start-up caches are off (``REGROUND_START_CACHE=0``)."""
    if not start_caches_on():
        return None
    return cache_dir() / f"tokens-{_digest()}.json"


def _read_tokens(path: Path | None) -> None:
    from . import lexicon

    doc = _read(path) if path is not None else {}
    known = {k: tuple(v) for k, v in doc.items()
             if isinstance(k, str) and isinstance(v, list) and v and all(isinstance(t, str) and t for t in v)}
    if len(known) == len(doc):  # an altered file is not used at all
        lexicon.KNOWN_TOKENS.update(known)


def _after_start(path: Path | None, seeded: set, tokens: Path | None) -> None:
    from . import lexicon, regex_cache

    regex_cache.record(path, seeded)
    if tokens is not None and lexicon.MADE_TOKENS:
        try:
            from ..files import atomic_write

            tokens.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(tokens, json.dumps({**lexicon.KNOWN_TOKENS, **lexicon.MADE_TOKENS}, ensure_ascii=True))
        except OSError:
            pass


def parse_cached(text: str) -> Program:
    """:func:`~.parse.parse_instruction` through the disk cache (module docs)."""
    path = cache_path() if isinstance(text, str) else None
    entries = _read(path) if path is not None else {}
    hit = entries.get(text)
    if hit is not None:
        try:
            return Program.from_json(hit)
        except (ValueError, TypeError, AttributeError, RecursionError):  # an altered entry: parse again
            pass
    from .parse import parse_instruction

    if "spacy" not in sys.modules:
        from ..vocabulary import vocabulary
        from .lexicon import lexicon, nlp

        with start_up():  # spaCy and the lexicon only: nothing of the instruction reaches these caches
            nlp()
            lexicon(vocabulary())
    program = parse_instruction(text)
    if path is not None:
        entries.pop(text, None)
        entries[text] = program.to_json()
        while len(entries) > MAX_ENTRIES:
            entries.pop(next(iter(entries)))
        try:
            from ..files import atomic_write

            atomic_write(path, json.dumps(entries, ensure_ascii=True))
        except OSError:
            pass
    return program
