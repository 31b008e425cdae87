"""The grounder's weights as plain arrays, without torch: ``<name>.arrays.safetensors``.

The shipped weights (``models/grounder.pt``) are a torch archive, which only torch can read; the
torch-free relabel path (:mod:`reground_ppl.reasoning.fast`) needs the same numbers without
paying torch's import (≈ 4 s of the command's start on the project's machine). So every
:func:`~.weights.save_grounder` — every ``reground train`` run — also writes the very same
tensors to a safetensors file beside it (``grounder.pt`` → ``grounder.arrays.safetensors``, read
with ``safetensors.numpy``: no code, no pickle) and its sha256 sidecar
(``grounder.arrays.sha256``). The file records the sha256 of the ``.pt`` it was exported from:
arrays that do not belong to the weights file in use are not used (:func:`load_arrays` returns
``None`` — the caller takes the torch path — or, with ``strict``, raises).

Checked at load, like the torch file: the sidecar's checksum, the format, the vocabulary's
digest and the grid shape, every tensor's name, shape and finiteness.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Errors, WeightsError
from ..files import atomic_write, read_verified, sha256_line
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["ARRAYS_FORMAT", "PARAMS", "GrounderArrays", "arrays_path", "save_arrays", "load_arrays"]

ARRAYS_FORMAT = "reground-grounder-arrays/1"
# the grounder's parameters (weights.py writes the same names into the torch archive)
PARAMS = ("nouns.weight", "nouns.bias", "adjectives.weight", "adjectives.bias", "shifts.kernel",
          "locate.log_scale", "locate.null_logit", "calibration")
MAX_ARRAYS_BYTES = 512 << 20


def arrays_path(weights: str | os.PathLike) -> Path:
    """``models/grounder.pt`` → ``models/grounder.arrays.safetensors`` (sidecar ``grounder.arrays.sha256``)."""
    p = Path(weights)
    return p.with_name(p.stem + ".arrays.safetensors")


def _sidecar(path: Path) -> Path:
    return path.with_suffix(".sha256")


@dataclass(frozen=True)
class GrounderArrays:
    """The grounder's parameters as float32 arrays (names as in :data:`PARAMS`) and its metadata.

    ``noun_w`` ``(129, C)``, ``noun_b`` ``(129,)``, ``adj_w`` ``(26, C)``, ``adj_b`` ``(26,)``,
    ``kernel`` ``(27, 2W+1, 2H+1, 2L+1)``, ``log_scale``, ``null_logit`` scalars, ``calibration``
    ``(2,)`` (Platt ``a, b``); ``vocab`` the vocabulary they were checked against; ``meta`` the
    torch file's metadata (grid, command, seed)."""

    noun_w: np.ndarray
    noun_b: np.ndarray
    adj_w: np.ndarray
    adj_b: np.ndarray
    kernel: np.ndarray
    log_scale: np.ndarray
    null_logit: np.ndarray
    calibration: np.ndarray
    vocab: Vocabulary
    meta: dict
    source_sha256: str

    @property
    def shape(self) -> tuple[int, int, int]:
        """The grid shape the weights were trained for."""
        return tuple(int(s) for s in self.meta["grid"]["shape"])

    def bank(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``"nouns"`` or ``"adjectives"`` → (weights, biases)."""
        return (self.noun_w, self.noun_b) if name == "nouns" else (self.adj_w, self.adj_b)


def save_arrays(tensors: dict[str, np.ndarray], meta: dict[str, Any], source_sha256: str,
                weights: str | os.PathLike) -> Path:
    """Write ``tensors`` (the :data:`PARAMS`, as numpy arrays) beside ``weights`` with their sidecar,
    each atomically. ``meta``: the torch file's metadata; ``source_sha256``: the torch file's sha256."""
    from safetensors.numpy import save

    doc = {k: np.array(tensors[k], dtype=np.float32, order="C") for k in PARAMS}  # 0-d stays 0-d
    # one metadata entry, its JSON sorted: the same weights give the same bytes
    info = json.dumps({"format": ARRAYS_FORMAT, "source_sha256": source_sha256, "meta": meta}, sort_keys=True)
    data = save(doc, metadata={"reground": info})
    path = arrays_path(weights)
    atomic_write(path, data)
    atomic_write(_sidecar(path), f"{hashlib.sha256(data).hexdigest()}  {path.name}\n".encode())
    return path


def load_arrays(weights: str | os.PathLike, vocab: Vocabulary | None = None, shape: tuple[int, int, int] = (16, 16, 4),
                strict: bool = False) -> GrounderArrays | None:
    """The arrays exported beside ``weights`` (a ``.pt``), checked, or ``None`` when there are none
    or they do not belong to it: the ``.pt``'s sha256 (of its bytes, and in its sidecar) differs
    from the one they were exported from.

    :param strict: raise :class:`~reground_ppl.errors.WeightsError` instead of returning ``None``.
    :raises WeightsError: an arrays file that is there, belongs to ``weights`` and is damaged
        (checksum, format, vocabulary, grid, a tensor) — always, like the torch file's loader."""
    weights = Path(weights)
    path = arrays_path(weights)
    shown = str(path)

    def missing(message: str):  # a catalogued message, raised only when strict
        if strict:
            raise WeightsError(message)
        return None

    # the arrays stand for the weights file only while it is the very file they were exported from,
    # and only while it checks against its own sidecar (else the torch loader says what is wrong)
    try:
        if weights.stat().st_size > MAX_ARRAYS_BYTES:
            return missing(Errors.W019.format(path=shown, weights=str(weights)))
        pt_sha = hashlib.sha256(weights.read_bytes()).hexdigest()
    except OSError as exc:
        return missing(Errors.W020.format(path=shown, weights=str(weights), reason=exc.strerror or exc))
    if sha256_line(weights.with_suffix(".sha256")) != pt_sha:
        return missing(Errors.W021.format(path=shown, weights=str(weights)))
    try:
        path.stat()
    except OSError as exc:  # no arrays beside the weights: the torch path serves
        return missing(Errors.W002.format(what="weights arrays", path=shown, reason=exc.strerror or str(exc), hint=""))
    data = read_verified(path, what="weights arrays", limit=MAX_ARRAYS_BYTES, sidecar=_sidecar(path))
    from safetensors import SafetensorError
    from safetensors.numpy import load

    try:
        doc = load(data)
        header_len = int.from_bytes(data[:8], "little")
        header = json.loads(data[8:8 + header_len])
        info = json.loads(header.get("__metadata__", {}).get("reground", ""))
    except (SafetensorError, ValueError, TypeError, AttributeError, RecursionError):
        raise WeightsError(Errors.W022.format(path=shown)) from None
    if not isinstance(info, dict) or info.get("format") != ARRAYS_FORMAT or not isinstance(info.get("meta"), dict):
        raise WeightsError(Errors.W011.format(what="weights arrays", path=shown, expected=ARRAYS_FORMAT,
                                                found=info.get('format') if isinstance(info, dict) else None))
    if info.get("source_sha256") != pt_sha:
        return missing(Errors.W023.format(path=shown, weights=str(weights)))
    vocab = vocab or vocabulary()
    meta = info["meta"]
    if meta.get("vocabulary") != vocab.digest:
        raise WeightsError(Errors.W013.format(what="weights arrays", path=shown, theirs=meta.get('vocabulary'),
                                                ours=vocab.digest, command="reground train"))
    grid = meta.get("grid") if isinstance(meta.get("grid"), dict) else {}
    if tuple(grid.get("shape", ())) != tuple(shape):
        raise WeightsError(Errors.W015.format(what="weights arrays", path=shown, theirs=tuple(grid.get('shape', ())),
                                                ours=tuple(shape)))
    W, H, L = shape
    C = vocab.n_channels
    want_shapes = {"nouns.weight": (len(vocab.nouns), C), "nouns.bias": (len(vocab.nouns),),
                   "adjectives.weight": (len(vocab.adjectives), C), "adjectives.bias": (len(vocab.adjectives),),
                   "shifts.kernel": (len(vocab.prepositions), 2 * W + 1, 2 * H + 1, 2 * L + 1),
                   "locate.log_scale": (), "locate.null_logit": (), "calibration": (2,)}
    for k, s in want_shapes.items():
        t = doc.get(k)
        if t is None or t.shape != s or t.dtype != np.float32 or not np.isfinite(t).all():
            raise WeightsError(Errors.W017.format(what="weights arrays", path=shown, key=k))
    return GrounderArrays(doc["nouns.weight"], doc["nouns.bias"], doc["adjectives.weight"], doc["adjectives.bias"],
                          doc["shifts.kernel"], doc["locate.log_scale"], doc["locate.null_logit"], doc["calibration"],
                          vocab, meta, pt_sha)
