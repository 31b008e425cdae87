"""Saving and loading the :class:`~.forms.Forms` modules: ``models/forms.safetensors``.

A safetensors file (plain tensors, no pickled code) with its metadata (format, the vocabulary's
digest, the grid shape, the seed and the command that reproduces it) and a sidecar
``forms.sha256``: a file whose checksum does not match is refused, as is one trained for another
vocabulary or grid shape (:class:`~reground_ppl.errors.WeightsError`, one line naming the fault).
A file written before the part module existed (no ``part_kernels`` / ``part_bias``) loads with
``has_parts = False``: the other forms run, and grounding a part says that these weights lack it;
likewise one without the container module (``contain_kernels`` / ``contain_bias``) loads with
``has_contain = False``.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch

from ..errors import Errors, WeightsError
from ..files import atomic_write, read_verified
from ..resources import forms_weights
from ..vocabulary import Vocabulary, vocabulary
from .forms import CONTAIN_TENSORS, PART_TENSORS, Forms
from .semantics import semantics_digest
from .weights import checksum_path, sha256_of

__all__ = ["FORMS_FORMAT", "save_forms", "load_forms"]

FORMS_FORMAT = "reground-forms/1"
MAX_BYTES = 20 << 20


def save_forms(forms: Forms, path: str | os.PathLike, meta: dict[str, Any] | None = None) -> str:
    """Write the modules and their checksum (each atomically). Returns the sha256."""
    from safetensors.torch import save

    tensors = {k: v.detach().float().contiguous().clone() for k, v in forms.state_dict().items()}
    info = {"format": FORMS_FORMAT, "vocabulary": forms.vocab.digest, "shape": list(forms.shape),
            "semantics": semantics_digest("forms", forms.vocab, forms.shape), **(meta or {})}
    data = save(tensors, metadata={"meta": json.dumps(info, sort_keys=True)})
    digest = sha256_of(data)
    path = Path(path)
    atomic_write(path, data)
    atomic_write(checksum_path(path), f"{digest}  {path.name}\n".encode())
    load_forms.cache_clear()
    return digest


def load_forms(path: str | os.PathLike | None = None, vocab: Vocabulary | None = None,
               shape: tuple[int, int, int] = (16, 16, 4), verify: bool = True) -> Forms:
    """Load the modules (default: the shipped ``models/forms.safetensors``), checked against this
    build; :class:`WeightsError` on a missing, altered or foreign file. Cached per (path, mtime)."""
    path = Path(path) if path is not None else forms_weights()
    try:
        mtime = path.stat().st_mtime_ns
    except OSError as exc:
        raise WeightsError(Errors.W002.format(what="forms weights", path=str(path), reason=exc.strerror or exc,
                                                hint=" (train them with `reground train --model forms`)")) from None
    return _load(str(path.resolve()), mtime, vocab or vocabulary(), tuple(shape), verify)


@lru_cache(maxsize=4)
def _load(path: str, mtime: int, vocab: Vocabulary, shape: tuple[int, int, int], verify: bool) -> Forms:
    from safetensors import SafetensorError
    from safetensors.torch import load

    data = read_verified(path, what="forms weights", limit=MAX_BYTES, verify=verify, sidecar=checksum_path(Path(path)))
    try:
        tensors = load(data)
        header_len = int.from_bytes(data[:8], "little")
        header = json.loads(data[8:8 + header_len])
        meta = json.loads(header.get("__metadata__", {}).get("meta", "{}"))
    except (SafetensorError, ValueError, KeyError, TypeError):
        raise WeightsError(Errors.W024.format(path=path)) from None
    if meta.get("format") != FORMS_FORMAT:
        raise WeightsError(Errors.W011.format(what="forms weights", path=path, found=meta.get('format'), expected=FORMS_FORMAT))
    if meta.get("vocabulary") != vocab.digest:
        raise WeightsError(Errors.W013.format(what="forms weights", path=path, theirs=meta.get('vocabulary'),
                                                ours=vocab.digest, command="reground train --model forms"))
    ours = semantics_digest("forms", vocab, shape)
    if meta.get("semantics", ours) != ours:  # a file without the digest predates it: read as it is
        raise WeightsError(Errors.W038.format(what="forms weights", path=path, theirs=meta.get("semantics"), ours=ours,
                                              command="reground train --model forms"))
    if tuple(meta.get("shape", ())) != tuple(shape):
        raise WeightsError(Errors.W015.format(what="forms weights", path=path, theirs=tuple(meta.get('shape', ())),
                                                ours=tuple(shape)))
    forms = Forms(vocab, shape)
    state = forms.state_dict()
    forms.has_parts = all(k in tensors for k in PART_TENSORS)
    forms.has_contain = all(k in tensors for k in CONTAIN_TENSORS)
    for k in state:
        t = tensors.get(k)
        if t is None and k in PART_TENSORS and not forms.has_parts:
            continue  # a file from before the part module: parts are not grounded with it
        if t is None and k in CONTAIN_TENSORS and not forms.has_contain:
            continue  # a file from before the container module: a container's extent is not grounded with it
        if k == "calibration" and t is not None and t.dim() == 2 and 0 < t.shape[0] < state[k].shape[0] \
                and tuple(t.shape[1:]) == tuple(state[k].shape[1:]):
            t = torch.cat([t, state[k][t.shape[0]:]])  # a file from before a family existed: that family unscaled
        if t is None or tuple(t.shape) != tuple(state[k].shape) or not bool(torch.isfinite(t).all()):
            raise WeightsError(Errors.W017.format(what="forms weights", path=path, key=k))
        state[k] = t.float()
    forms.load_state_dict(state)
    forms.eval()
    for prm in forms.parameters():
        prm.requires_grad_(False)
    forms.meta = meta  # type: ignore[attr-defined]
    return forms


load_forms.cache_clear = _load.cache_clear  # type: ignore[attr-defined]
