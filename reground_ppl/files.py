"""Writing outputs so that nothing is ever half-written, checking them before any work, and checksums.

Three guarantees every command relies on (CONTRACT.md: "bad input … nothing written"):

* :func:`check_writable` — called on ``--out`` *before* any work: the nearest existing ancestor of
  the target must be a directory in which a probe file can really be created (``os.access`` says
  yes to root even on a read-only mount or ``/proc``), and an existing target must be of the
  requested kind. Faults raise :class:`~reground_ppl.errors.OutputError` naming the path.
* :func:`atomic_path` / :func:`atomic_write` — one file: written beside its target under a
  temporary name, renamed onto it on success (``os.replace`` is atomic on one file system),
  removed on any error, ``KeyboardInterrupt`` or ``SystemExit`` (the CLI turns SIGTERM into one).
* :func:`output_dir` — a set of files (``perceive --out DIR``: rgb, depth, anchors …): all are
  written into a temporary sibling directory, which becomes ``DIR`` in one rename when the body
  finishes; if the body fails, the temporary directory is removed and ``DIR`` is untouched, so the
  files appear together or not at all. Parents of ``DIR`` are created only at that moment, so a
  failed command leaves no empty folders either. :func:`output_files` is the same for several
  files that go to different places.

Usage in a command::

    from ..files import check_writable, output_dir

    def run(args):
        check_writable(args.out, kind="dir")       # before loading, simulating, training …
        result = compute(...)
        with output_dir(args.out) as tmp:          # tmp: a Path to write into
            (tmp / "rgb.png").write_bytes(...)
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import Errors, OutputError, WeightsError

__all__ = ["atomic_path", "atomic_write", "check_writable", "output_dir", "output_files", "sha256_file", "sha256_line",
           "read_verified"]


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe(directory: Path, shown: str, option: str = "--out") -> None:
    """Create and remove a file in ``directory``: the only reliable test of writability."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".reground-probe-")
    except OSError as exc:
        raise OutputError(Errors.F001.format(option=option, path=shown, directory=str(directory),
                                              reason=exc.strerror or exc)) from None
    os.close(fd)
    os.unlink(tmp)


def check_writable(path: str | os.PathLike, kind: str = "file", option: str = "--out") -> Path:
    """Check, without writing anything that stays, that ``path`` can be written as ``kind``.

    :param kind: ``"file"`` (the target must not be an existing directory) or ``"dir"`` (it must
        not be an existing non-directory); either way the nearest existing ancestor must be a
        directory that accepts a new file.
    :param option: the option's name for the message.
    :returns: the path.
    :raises OutputError: naming the path and the fault (under a file, a directory where a file
        goes, a read-only or pseudo file system, no permission, an empty name).
    """
    if kind not in ("file", "dir"):
        raise ValueError(f"kind must be 'file' or 'dir', got {kind!r}")
    shown = os.fspath(path)
    if not shown:
        raise OutputError(Errors.F002.format(option=option))
    if "\x00" in shown:
        raise OutputError(Errors.F003.format(option=option, path=shown))
    try:
        shown.encode("utf-8", "surrogateescape")
        os.fsencode(shown)
    except UnicodeError:
        raise OutputError(Errors.F004.format(option=option, path=shown)) from None
    target = Path(shown)
    try:
        if target.exists():
            if kind == "file" and target.is_dir():
                raise OutputError(Errors.F005.format(option=option, path=shown))
            if kind == "dir" and not target.is_dir():
                raise OutputError(Errors.F006.format(option=option, path=shown))
            _probe(target if kind == "dir" else target.parent, shown, option)
            if kind == "file":
                try:  # opening for append changes nothing but proves the file itself is writable
                    with open(target, "ab"):
                        pass
                except OSError as exc:
                    raise OutputError(Errors.F007.format(option=option, path=shown, reason=exc.strerror or exc)) from None
            return target
        base = _nearest_existing(target.parent if target.parent != target else target)
        if not base.is_dir():
            raise OutputError(Errors.F008.format(option=option, path=shown, base=str(base)))
        _probe(base, shown, option)
    except OSError as exc:  # e.g. a path component too long, a loop of links
        raise OutputError(Errors.F007.format(option=option, path=shown, reason=exc.strerror or exc)) from None
    return target


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path`` (atomic on
    one file system), on any error it is removed — a reader sees the old file or the new, never half."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}-", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    finally:  # also on KeyboardInterrupt / SystemExit
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(raw)


@contextmanager
def output_files(*paths: str | os.PathLike) -> Iterator[tuple[str, ...]]:
    """Several files that appear together or not at all: yields one temporary path per target
    (beside it); when the body succeeds all are renamed into place, one after the other (the
    renames take microseconds; nothing is computed between them); on any error none is."""
    targets = [Path(p) for p in paths]
    tmps: list[str] = []
    made: list[Path] = []
    try:
        for t in targets:
            if not t.parent.exists():
                t.parent.mkdir(parents=True, exist_ok=True)
                made.append(t.parent)
            fd, tmp = tempfile.mkstemp(dir=t.parent, prefix=f".{t.name}-", suffix=".tmp")
            os.close(fd)
            tmps.append(tmp)
        yield tuple(tmps)
        for tmp, t in zip(tmps, targets):
            os.chmod(tmp, 0o644)
        for tmp, t in zip(tmps, targets):
            os.replace(tmp, t)
        made.clear()
    finally:
        for tmp in tmps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        for d in reversed(made):  # folders created for a failed set
            try:
                d.rmdir()
            except OSError:
                pass


@contextmanager
def output_dir(path: str | os.PathLike) -> Iterator[Path]:
    """A directory of outputs that appears complete or not at all (see the module docs).

    Yields a fresh temporary directory beside ``path``. On success: if ``path`` does not exist (or
    is an empty directory) the temporary directory is renamed onto it; if it holds files, the new
    files are moved into it one by one (each rename atomic; files of the same name replaced).
    On any error, ``KeyboardInterrupt`` or ``SystemExit`` the temporary directory is removed."""
    target = Path(path)
    parent = target.parent
    missing: list[Path] = []
    p = parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name or 'out'}-", suffix=".tmp"))
    done = False
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        if target.is_dir() and not any(target.iterdir()):
            target.rmdir()
        if not target.exists():
            os.replace(tmp, target)
        else:
            for item in sorted(tmp.iterdir()):
                dest = target / item.name
                if dest.is_dir() and not item.is_dir():
                    raise OutputError(Errors.F009.format(option="--out", path=str(target), name=item.name))
                if dest.is_dir():
                    shutil.rmtree(dest)
                os.replace(item, dest)
            tmp.rmdir()
        done = True
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            for d in missing:  # folders created only for this output
                try:
                    d.rmdir()
                except OSError:
                    pass


def sha256_file(path: str | os.PathLike) -> str:
    """The sha256 hex digest of the file at ``path``, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_line(path: str | os.PathLike) -> str | None:
    """The digest of a checksum file (``<64 hex digits>  <name>``, as ``sha256sum`` writes it), lower
    case, or ``None`` when the file is missing, unreadable or not such a line."""
    try:
        words = Path(path).read_bytes().decode("ascii").split()
    except (OSError, UnicodeDecodeError):
        return None
    if not words or len(words[0]) != 64 or any(c not in "0123456789abcdef" for c in words[0].lower()):
        return None
    return words[0].lower()


def read_verified(path: str | os.PathLike, *, what: str, limit: int, verify: bool = True,
                  sidecar: str | os.PathLike | None = None, hint: str = "") -> bytes:
    """The bytes of a shipped file (weights, a calibration), whole, bounded and checked.

    The size is checked *before* reading (``limit`` bytes bounds what loading may hold), then, when
    ``verify``, the sha256 of the bytes against the checksum file ``sidecar`` (default: the file with
    the suffix ``.sha256``). Every loader of a shipped file reads through here, so they refuse
    alike and say alike what is wrong.

    :param what: the kind of file, for the message (``"weights file"``, ``"forms weights"`` …).
    :param hint: appended to the message of a missing file (how to make it).
    :raises WeightsError: missing or unreadable, over ``limit``, no readable checksum file, or a
        checksum that does not match (corrupt or altered).
    """
    p = Path(path)
    shown = str(p)
    try:
        size = p.stat().st_size
        if size > limit:
            raise WeightsError(Errors.W001.format(what=what, path=shown, size=size, limit_mib=limit >> 20))
        data = p.read_bytes()
    except OSError as exc:
        raise WeightsError(Errors.W002.format(what=what, path=shown, reason=exc.strerror or exc, hint=hint)) from None
    if verify:
        side = Path(sidecar) if sidecar is not None else p.with_suffix(".sha256")
        try:
            side.stat()
        except OSError as exc:
            raise WeightsError(Errors.W003.format(what=what, path=shown, checksum=str(side),
                                                reason=exc.strerror or exc)) from None
        want = sha256_line(side)
        if want is None:
            raise WeightsError(Errors.W004.format(checksum=str(side), name=p.name))
        if hashlib.sha256(data).hexdigest() != want:
            raise WeightsError(Errors.W005.format(what=what, path=shown, checksum=str(side)))
    return data
