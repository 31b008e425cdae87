"""Chunks of a benchmark run and their merge: one run split into result folders (``--first K``)
joined into the rows and summary of the whole (``--merge``), for ``bench loop`` and ``bench soak``.

A chunk's folder holds ``rows.json`` (a list of row objects) and ``summary.json`` (the run's
settings and wall seconds). :func:`merge_chunks` reads them, checks that every row has the
fields of its benchmark, that the chunks agree on the settings that make them one run, and that no
row stands in two chunks; it returns the rows in order and one record per chunk.
"""

from __future__ import annotations

import json
import os
from typing import Callable, Hashable, Iterable, Mapping

from ..errors import SimulationError

__all__ = ["read_chunk", "merge_chunks", "merge_into"]


def read_chunk(d: str, what: str) -> tuple[object, object]:
    """A chunk's result folder ``d``: its ``rows.json`` and ``summary.json`` as read; a folder
    without them, or not JSON, is a :class:`SimulationError` naming it (``what``: the command)."""
    try:
        with open(os.path.join(d, "rows.json"), encoding="utf-8") as f:
            part = json.load(f)
        with open(os.path.join(d, "summary.json"), encoding="utf-8") as f:
            info = json.load(f)
    except (OSError, ValueError) as exc:
        raise SimulationError(f"merge: {d}: not a {what} result folder ({exc.__class__.__name__})") from None
    return part, info


def merge_chunks(dirs: Iterable[str], what: str, rows_name: str, fields: Iterable[str], keys: Iterable[str],
                 same: Mapping[str, str], row_key: Callable[[dict], Hashable], name_key: Callable[[Hashable], str],
                 order: Callable[[dict], object]) -> tuple[list[dict], list[dict]]:
    """The rows of the chunks in ``dirs`` (sorted by ``order``) and one record per chunk: its
    folder's name and the summary's ``keys`` (``first`` 0 when absent, the others ``None``).

    :param what: the command, for a folder that is not a result folder.
    :param rows_name: what a row is ("soak rows"), for a ``rows.json`` that is not a list of them.
    :param fields: the keys every row has.
    :param same: the settings every chunk must share, each with its message (``{values}``: the
        values found, sorted).
    :param row_key: a row's identity; two rows of one identity are an overlap, named by
        ``name_key`` (the smallest such identity).
    :raises SimulationError: on any of these faults, before anything is written.
    """
    fields = set(fields)
    keys = tuple(keys)
    rows: list[dict] = []
    chunks: list[dict] = []
    for d in dirs:
        part, info = read_chunk(d, what)
        if not isinstance(part, list) or not isinstance(info, dict) or \
                any(not isinstance(r, dict) or fields - set(r) for r in part):
            raise SimulationError(f"merge: {d}/rows.json: not a list of {rows_name}")
        chunks.append({"dir": os.path.basename(os.path.normpath(d)),
                       **{k: info.get(k, 0 if k == "first" else None) for k in keys}})
        rows.extend(part)
    for key, message in same.items():
        values = {str(c[key]) for c in chunks}
        if len(values) > 1:
            raise SimulationError("merge: " + message.format(values=sorted(values)))
    count: dict[Hashable, int] = {}
    for r in rows:
        k = row_key(r)
        count[k] = count.get(k, 0) + 1
    twice = sorted(k for k, n in count.items() if n > 1)
    if twice:
        raise SimulationError(f"merge: {name_key(twice[0])} is in two chunks")
    rows.sort(key=order)
    return rows, chunks


def merge_into(dirs: list[str], out: str | None, merge: Callable[[list[str]], tuple[list[dict], dict]],
               write: Callable[[str, list[dict], dict], object]) -> dict:
    """``--merge``: the chunks in ``dirs`` merged by ``merge`` and written by ``write`` into
    ``out`` (required); returns the merged summary."""
    if out is None:
        raise SimulationError("merge: --out is required (where the merged results go)")
    rows, summary = merge(dirs)
    write(out, rows, summary)
    return summary
