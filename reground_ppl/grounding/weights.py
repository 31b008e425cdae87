"""Saving and loading the grounder's weights, safely.

A weights file is a ``torch.save`` of plain tensors and strings, read back with
``torch.load(..., weights_only=True)`` (no pickled code), and a sidecar ``<name>.sha256`` holding
its SHA-256: a file whose checksum does not match is refused. The file records the vocabulary's
digest and the grid shape it was trained for; either differing from this build's →
:class:`~reground_ppl.errors.WeightsError` naming what differs. It also holds the constrained
generator's masks (:class:`~reground_ppl.grounding.data.Constraints`), the calibration, the seed,
the command and the training record. Beside it, the same tensors in a torch-free safetensors file
(:mod:`.arrays`, ``grounder.arrays.safetensors`` + ``grounder.arrays.sha256``), written by the same
:func:`save_grounder`.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch

from ..files import atomic_write, read_verified
from .arrays import PARAMS, save_arrays
from ..errors import Errors, WeightsError
from ..frame import GridSpec, Workspace
from ..resources import grounder_weights
from ..vocabulary import Vocabulary, vocabulary
from .data import Constraints
from .executor import Grounder
from .semantics import LEGACY_RELATIONS_DIGEST, semantics_digest

__all__ = ["FORMAT", "DEFAULT_WEIGHTS", "save_grounder", "export_arrays", "load_grounder", "checksum_path", "sha256_of"]

FORMAT = "reground-grounder/1"
DEFAULT_WEIGHTS = grounder_weights()  # the shipped file; lookup and override: reground_ppl/resources.py
_PARAMS = PARAMS  # arrays.py names them (one list for both files)


def checksum_path(path: str | os.PathLike) -> Path:
    """``models/grounder.pt`` → ``models/grounder.sha256``."""
    return Path(path).with_suffix(".sha256")


def sha256_of(data: bytes) -> str:
    """The sha256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def save_grounder(grounder: Grounder, path: str | os.PathLike, constraints: Constraints | None = None,
                  meta: dict[str, Any] | None = None) -> str:
    """Write the weights and their checksum (each atomically: nothing half-written). Returns the sha256."""
    state = grounder.state_dict()
    doc: dict[str, Any] = {k: state[k].detach().clone().contiguous() for k in _PARAMS}
    if constraints is not None:
        doc.update({k: v.to(torch.uint8) for k, v in constraints.tensors().items()})
    info = {"format": FORMAT, "vocabulary": grounder.vocab.digest, "grid": grounder.spec.to_json(),
            "constraints_seed": None if constraints is None else constraints.seed, **(meta or {})}
    relations = semantics_digest("relations", grounder.vocab, grounder.spec.shape)
    if relations != LEGACY_RELATIONS_DIGEST:  # a file without it was trained on the legacy semantics
        info["semantics"] = relations
    doc["meta"] = json.dumps(info, sort_keys=True)
    buf = io.BytesIO()
    torch.save(doc, buf)
    data = buf.getvalue()
    digest = sha256_of(data)
    path = Path(path)
    atomic_write(path, data)
    atomic_write(checksum_path(path), f"{digest}  {path.name}\n".encode())
    # the same tensors for the torch-free relabel path (arrays.py), tied to this file's sha256
    save_arrays({k: doc[k].numpy() for k in _PARAMS}, info, digest, path)
    load_grounder.cache_clear()
    return digest


def export_arrays(path: str | os.PathLike | None = None) -> Path:
    """Write the arrays file (:mod:`.arrays`) of an existing weights file (default: the shipped one)
    — what :func:`save_grounder` does for every new one. Returns the arrays file's path."""
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    g = load_grounder(path)
    state = g.state_dict()
    digest = sha256_of(path.read_bytes())
    return save_arrays({k: state[k].detach().contiguous().numpy() for k in _PARAMS}, g.meta, digest, path)


_ZIP_MAGIC = b"PK\x03\x04"  # torch.save's archive format; anything else (a bare pickle) is refused unread
MAX_WEIGHTS_BYTES = 512 << 20  # the shipped file is ~1 MB; this bounds what loading may hold
# What a malformed file makes torch.load raise: the archive reader (RuntimeError), the restricted
# unpickler refusing a global (UnpicklingError), a truncated stream (EOFError), bad values. Not
# MemoryError or anything else: those are faults of the machine or a bug, not of the file.
_BAD_FILE = (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, UnicodeDecodeError)


def _read(path: Path, verify: bool) -> dict[str, Any]:
    shown = str(path)
    data = read_verified(path, what="weights file", limit=MAX_WEIGHTS_BYTES, verify=verify, sidecar=checksum_path(path))
    if not data.startswith(_ZIP_MAGIC):
        raise WeightsError(Errors.W006.format(path=shown))
    try:
        with warnings.catch_warnings():  # one `error:` line, not a torch warning before it
            warnings.simplefilter("ignore")
            doc = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except _BAD_FILE as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:120]
        raise WeightsError(Errors.W007.format(path=shown, kind=type(exc).__name__, detail=first)) from None
    if not isinstance(doc, dict) or "meta" not in doc:
        raise WeightsError(Errors.W008.format(path=shown))
    return doc


def load_grounder(path: str | os.PathLike | None = None, vocab: Vocabulary | None = None,
                  spec: GridSpec | None = None, verify: bool = True) -> Grounder:
    """Load a grounder (default: the shipped ``models/grounder.pt``), checked against this build.

    Raises :class:`WeightsError` on a missing / altered file, another vocabulary or grid shape.
    Loaded grounders are cached per (path, modification time); treat them as read-only.
    """
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    try:
        mtime = path.stat().st_mtime_ns
    except OSError as exc:
        raise WeightsError(Errors.W002.format(what="weights file", path=str(path), reason=exc.strerror or exc,
                                                hint="")) from None
    vocab = vocab or vocabulary()
    spec = spec or GridSpec()
    return _load(str(path.resolve()), mtime, vocab, spec, verify)


@lru_cache(maxsize=4)
def _load(path: str, mtime: int, vocab: Vocabulary, spec: GridSpec, verify: bool) -> Grounder:
    doc = _read(Path(path), verify)
    try:
        meta = json.loads(doc["meta"])
    except (TypeError, ValueError, RecursionError):
        raise WeightsError(Errors.W009.format(path=path)) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("grid", {}), dict):
        raise WeightsError(Errors.W010.format(path=path))
    if meta.get("format") != FORMAT:
        raise WeightsError(Errors.W011.format(what="weights file", path=path, found=meta.get('format'), expected=FORMAT))
    if meta.get("vocabulary") != vocab.digest:
        raise WeightsError(Errors.W012.format(what="weights file", path=path, theirs=meta.get('vocabulary'),
                                                ours=vocab.digest, command="reground train"))
    shape = tuple(meta.get("grid", {}).get("shape", ()))
    if shape != tuple(spec.shape):
        raise WeightsError(Errors.W014.format(what="weights file", path=path, theirs=shape, ours=tuple(spec.shape)))
    ours = semantics_digest("relations", vocab, spec.shape)
    if meta.get("semantics", LEGACY_RELATIONS_DIGEST) != ours:
        raise WeightsError(Errors.W038.format(what="weights", path=path, theirs=meta.get("semantics", LEGACY_RELATIONS_DIGEST),
                                              ours=ours, command="reground train"))
    ws = meta["grid"].get("workspace", {})
    try:
        workspace = Workspace(**{k: tuple(float(x) for x in v) for k, v in ws.items()}) if ws else spec.workspace
    except (TypeError, ValueError, AttributeError):
        raise WeightsError(Errors.W016.format(path=path)) from None
    g = Grounder(vocab, GridSpec(spec.shape, workspace))
    state = g.state_dict()
    for k in _PARAMS:
        t = doc.get(k)
        if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(state[k].shape) \
                or not (t.is_floating_point() and bool(torch.isfinite(t).all())):
            raise WeightsError(Errors.W017.format(what="weights file", path=path, key=k))
        state[k] = t.float()
    g.load_state_dict(state)
    g.eval()
    for p in g.parameters():
        p.requires_grad_(False)
    g.meta = meta  # type: ignore[attr-defined]
    ckeys = [k for k in doc if k.startswith("constraints.")]
    if ckeys:
        try:
            g.constraints = Constraints.from_tensors(doc, int(meta.get("constraints_seed")))  # type: ignore[attr-defined]
        except (KeyError, TypeError, ValueError, AttributeError):
            raise WeightsError(Errors.W018.format(path=path)) from None
    else:
        g.constraints = None  # type: ignore[attr-defined]
    return g


load_grounder.cache_clear = _load.cache_clear  # type: ignore[attr-defined]
