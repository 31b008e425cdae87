"""A start-up cache of compiled regular expressions, for the command line's cold start.

Starting spaCy compiles about 130 regular expressions; three of them are the model tokenizer's
prefix, suffix and infix rules (2,796, 12,443 and 15,520 characters of Unicode character classes)
and one is spaCy's URL matcher. Python compiles a pattern in two steps — parse the text, then emit
the byte code of its matching engine (``_sre``) — and keeps the result only in memory
(``re._cache``), so every process pays again: ≈ 0.2–0.35 s of the ≈ 2 s that a first ``reground
parse`` takes. Like the ``.pyc`` files of the interpreter, the engine code depends only on the
pattern, its flags and the interpreter build, so it is kept on disk:

* :func:`record` (after a start-up, for the patterns compiled during it): each pattern is compiled
  again from its text by ``re``'s own compiler, the code is turned into a pattern object with
  ``_sre.compile`` and stored **only if that object equals** the one ``re.compile`` returned
  (pattern objects compare equal exactly when text, flags and engine code are equal);
* :func:`seed` (before the next start-up): the stored code becomes pattern objects again and
  enters ``re``'s own cache under the key ``re.compile`` looks up, so spaCy's unchanged
  ``re.compile(...)`` calls find them.

The file is keyed by the interpreter (``sys.version``, ``_sre.MAGIC``, ``_sre.CODESIZE``): another
build never reads it. Any fault — missing, unreadable, another layout, code the engine's validator
refuses, an ``re`` module without these internals — means "not cached": the pattern is compiled as
usual (the cache can only save time, never change a match). It lives beside the parse cache
(:mod:`.cache`: ``$REGROUND_CACHE_DIR``, default ``~/.cache/reground-ppl``) as
``regex-<interpreter digest>.json``, at most :data:`MAX_PATTERNS` patterns (a file over
:data:`MAX_BYTES` is not read), written atomically; it is trusted as the interpreter trusts its
``.pyc`` files in the same kind of user-owned place;
``REGROUND_START_CACHE=0`` turns it off (``REGROUND_CACHE=0`` turns off the cache of *answers*,
:mod:`.cache`; this one holds no answers).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path

__all__ = ["MAX_PATTERNS", "MAX_BYTES", "LAST_SEEDED", "regex_cache_path", "seed", "record"]

MAX_PATTERNS = 400
MAX_BYTES = 8 << 20  # a file larger than this is not read (this one is ≈ 140 kB)
_LAYOUT = 1
LAST_SEEDED: frozenset = frozenset()  # the keys the last :func:`seed` put into ``re``'s cache


def _build() -> str:
    import _sre

    return f"{sys.version}|{sys.implementation.cache_tag}|{_sre.MAGIC}|{_sre.CODESIZE}|{_LAYOUT}"


def regex_cache_path() -> Path | None:
    """Where the cache lives, or ``None`` when it is turned off."""
    from .cache import cache_dir, start_caches_on

    if not start_caches_on():
        return None

    digest = hashlib.sha256(_build().encode()).hexdigest()[:16]
    return cache_dir() / f"regex-{digest}.json"


def _pattern(entry) -> tuple[tuple, re.Pattern]:
    """A stored entry → (``re._cache`` key, pattern object); raises on any malformed field."""
    import _sre

    text, key_flags, flags, code, groups, groupindex, indexgroup = entry
    if not (isinstance(text, str) and type(key_flags) is int and type(flags) is int and isinstance(code, list)
            and type(groups) is int and isinstance(groupindex, dict) and isinstance(indexgroup, list)):
        raise ValueError("malformed entry")
    compiled = _sre.compile(text, flags, code, groups, groupindex, tuple(indexgroup))
    return (str, text, key_flags), compiled


def seed(path: Path | None) -> set:
    """Put the stored patterns into ``re``'s cache; returns the keys it then holds (the ones
    :func:`record` leaves out: seeded, or compiled before the start-up)."""
    cache = getattr(re, "_cache", None)
    before = set(cache) if isinstance(cache, dict) else set()
    if path is None:
        return before
    try:
        if path.stat().st_size > MAX_BYTES:
            return before
        doc = json.loads(path.read_bytes())
        if not (isinstance(doc, dict) and doc.get("build") == _build() and isinstance(doc.get("patterns"), list)):
            return before
        made = dict(_pattern(e) for e in doc["patterns"])
    except (OSError, ValueError, TypeError, RuntimeError, OverflowError, RecursionError, ImportError):
        return before  # no file, another layout or code the engine refuses: compile as usual
    if not isinstance(cache, dict):
        return before
    global LAST_SEEDED
    LAST_SEEDED = frozenset(k for k, compiled in made.items() if cache.setdefault(k, compiled) is compiled)
    return set(cache)


def _entry(key, compiled: re.Pattern):
    """``re``'s compiler run again on ``key``'s text; the entry only if it rebuilds ``compiled``."""
    import _sre
    from re import _compiler, _parser  # type: ignore[attr-defined]

    kind, text, key_flags = key
    if kind is not str or not isinstance(compiled, re.Pattern) or key_flags & re.DEBUG:
        return None
    parsed = _parser.parse(text, key_flags)
    code = _compiler._code(parsed, key_flags)
    groupindex = dict(parsed.state.groupdict)
    indexgroup = [None] * parsed.state.groups
    for name, i in groupindex.items():
        indexgroup[i] = name
    flags = key_flags | parsed.state.flags
    groups = parsed.state.groups - 1
    if _sre.compile(text, flags, code, groups, groupindex, tuple(indexgroup)) != compiled:
        return None  # the compiler is not the one that made this object: store nothing
    return [text, key_flags, flags, list(code), groups, groupindex, indexgroup]


def record(path: Path | None, seeded: set) -> int:
    """Store the patterns in ``re``'s cache that were not seeded (with the seeded ones kept);
    returns how many new ones were stored (0 when nothing new or on any fault)."""
    cache = getattr(re, "_cache", None)
    if path is None or not isinstance(cache, dict):
        return 0
    fresh = [(k, v) for k, v in list(cache.items())
             if k not in seeded and isinstance(k, tuple) and len(k) == 3 and k[0] is str]  # text patterns only
    if not fresh:
        return 0
    try:
        old = json.loads(path.read_bytes()) if path.exists() else {}
        kept = old.get("patterns", []) if isinstance(old, dict) and old.get("build") == _build() else []
        entries = [e for e in (_entry(k, v) for k, v in fresh) if e is not None]
        known = {(e[0], e[1]) for e in entries}
        merged = [e for e in kept if isinstance(e, list) and len(e) == 7 and (e[0], e[1]) not in known] + entries
        from ..files import atomic_write

        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps({"build": _build(), "patterns": merged[-MAX_PATTERNS:]}, separators=(",", ":")))
    except (OSError, ValueError, TypeError, AttributeError, ImportError, RecursionError):
        return 0  # the cache only ever saves time
    return len(entries)
