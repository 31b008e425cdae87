"""The ``reground`` command line (CONTRACT.md): one module a command, one registry.

Each command module in this package defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. A :class:`~reground_ppl.errors.RegroundError` anywhere becomes one
``error: …`` line on stderr and exit code 2; any other exception is a bug (exit 1, traceback).

**Cold start.** Only the module of the command asked for is imported; ``reground --help`` reads
each command's ``HELP`` line from its source (:func:`_help_of`) and imports none of them, and the
command modules import torch, Pyro and spaCy inside ``run`` — so ``--help`` needs nothing heavy and
``parse`` needs no torch (README, "Robustness and cold start").

**Threads.** torch's intra-op thread count is set before torch is first imported, through
``OMP_NUM_THREADS`` (torch reads it when it starts): ``REGROUND_THREADS`` if set, else 1. The
batched calls here are small, and on 2 shared cores a second thread made them 10–300× slower
(grounder and reasoning benchmarks); a user's own ``OMP_NUM_THREADS`` is kept.

**Signals and streams.** SIGTERM is turned into ``SystemExit`` so every ``finally`` runs and no
output is left half-written (:mod:`reground_ppl.files`); Ctrl-C prints ``error: interrupted`` and
exits 130. Standard output that cannot be written (``> /dev/full``) is ``error: standard output: …``
exit 2; a closed pipe (``| head``) ends quietly with 0.

**Exit.** Run as the program (no ``argv`` given), ``main`` freezes the garbage collector's objects
when the command is done, so that the interpreter's exit does not traverse them
(:func:`_freeze_for_exit`).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import json
import os
import signal
import sys
from typing import Any, Sequence

from ..errors import Errors, OutputError, RegroundError

__all__ = ["main", "COMMANDS", "print_json", "build_parser", "THREADS_ENV"]

# The registry, in CONTRACT.md's order. A command whose module is absent is simply not offered.
COMMANDS = ("parse", "ground", "relabel", "train", "calibrate", "eval", "perceive", "run", "demo", "bench")
THREADS_ENV = "REGROUND_THREADS"


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage faults as one ``error:`` line, exit 2 (as CONTRACT.md asks)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _available() -> list[str]:
    return [c for c in COMMANDS if importlib.util.find_spec(f"{__name__}.{c}") is not None]


def _help_of(name: str) -> str:
    """A command's ``HELP`` line, read from its source without importing the module (importing
    would pull in what the command needs); falls back to importing when it is not a literal."""
    spec = importlib.util.find_spec(f"{__name__}.{name}")
    try:
        with open(spec.origin, encoding="utf-8") as f:  # type: ignore[union-attr, arg-type]
            tree = ast.parse(f.read())
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "HELP" for t in node.targets):
                value = ast.literal_eval(node.value)
                if isinstance(value, str):
                    return value
    except (OSError, SyntaxError, ValueError, TypeError):
        pass
    return str(importlib.import_module(f"{__name__}.{name}").HELP)


def _command_in(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names (its first word that is not an option), if any."""
    for word in argv:
        if not word.startswith("-"):
            return word
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser. Only the command named in ``argv`` gets its module imported and its arguments
    added; the others are listed with their help line (default: every command fully, as before)."""
    parser = _Parser(prog="reground", description="Learning from what instructions imply (Can et al., 2019).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    wanted = None if argv is None else _command_in(argv)
    for name in _available():
        if argv is None or name == wanted:
            mod = importlib.import_module(f"{__name__}.{name}")
            p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
        else:
            help_line = _help_of(name)
            sub.add_parser(name, help=help_line, description=help_line)
    return parser


def print_json(doc: Any) -> None:
    """Exactly one JSON document on stdout."""
    sys.stdout.write(json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _thread_default() -> None:
    """Before torch is imported: its intra-op thread count (see the module docs)."""
    if "torch" in sys.modules or "OMP_NUM_THREADS" in os.environ:
        if "torch" in sys.modules and os.environ.get(THREADS_ENV):
            sys.modules["torch"].set_num_threads(_threads_from_env())
        return
    os.environ["OMP_NUM_THREADS"] = str(_threads_from_env())


def _threads_from_env() -> int:
    raw = os.environ.get(THREADS_ENV, "") or "1"
    try:
        n = int(raw)
    except ValueError:
        raise RegroundError(Errors.E001.format(name=THREADS_ENV, raw=raw)) from None
    if not 1 <= n <= 1024:
        raise RegroundError(Errors.E002.format(name=THREADS_ENV, n=n))
    return n


class _Stdout:
    """Standard output whose write faults (a full disk, ``/dev/full``, an I/O error) are the
    user's environment, not a bug: they become :class:`OutputError`. A closed pipe stays
    ``BrokenPipeError`` (handled quietly)."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def _guard(self, fn, *a):
        try:
            return fn(*a)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise OutputError(Errors.F010.format(reason=exc.strerror or exc)) from None

    def write(self, text: str) -> int:
        return self._guard(self._stream.write, text)

    def flush(self) -> None:
        self._guard(self._stream.flush)

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _silence_stdout() -> None:
    """After a stdout fault: point fd 1 at /dev/null so the interpreter's final flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno())
        os.close(devnull)
    except (OSError, AttributeError, ValueError):
        pass


def _on_sigterm(signum, frame) -> None:  # noqa: ARG001
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``reground`` console script: parse ``argv`` (default: the process's arguments), run the command,
    return its exit code (0 done, 2 bad input, 1 a bug)."""
    argv_is_the_process = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (e.g. called from a worker): leave signals alone
        pass
    real_stdout = sys.stdout
    sys.stdout = _Stdout(real_stdout)
    try:
        try:
            _thread_default()
            parser = build_parser(argv)
            args = parser.parse_args(argv)
            code = int(args._run(args) or 0)
            sys.stdout.flush()
            return code
        except RegroundError as exc:
            if isinstance(exc, OutputError) and str(exc).startswith("standard output"):
                _silence_stdout()
            sys.stderr.write(f"error: {_one_line(str(exc))}\n")
            return 2
        except BrokenPipeError:  # `reground … | head`
            _silence_stdout()
            return 0
        except KeyboardInterrupt:
            sys.stderr.write("error: interrupted\n")
            return 130
    finally:
        sys.stdout = real_stdout
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if argv_is_the_process:
            _freeze_for_exit()


def _freeze_for_exit() -> None:
    """The process ends right after the command (the console script, ``python -m reground_ppl``):
    the interpreter's exit then runs full garbage collections over every object the command made —
    spaCy's model and tables, torch's modules: ~70,000 objects, 0.15 s of a 1.2–1.6 s first
    ``parse`` — only to free memory the operating system takes back anyway. ``gc.freeze`` moves
    them out of those collections; objects are still freed by reference count, ``atexit`` and
    ``weakref.finalize`` handlers still run, and every file a command writes is closed before it
    returns (reground_ppl.files). Not done when ``main`` is called with ``argv`` (tests, scripts)."""
    import gc

    gc.freeze()


def _one_line(text: str) -> str:
    """The message as one line (a message quoting user text must not break CONTRACT.md's one line)."""
    return " ".join(text.splitlines()) if "\n" in text or "\r" in text else text
