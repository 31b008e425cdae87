r"""The neural modules of the program executor (paper §2.2, "Program Executor", Eqs. 1–3).

Every module works on a batch: a leading dimension ``B`` of grids ``x`` of shape ``(B, W, H, L, C)``
or attention maps ``a`` of shape ``(B, W, H, L)``. A module *bank* holds one filter per word; each
sample of a batch names its word by index, so one call serves programs that differ only in words.

* :class:`Detect` — Eq. (1), ``Detect(w, b, x) = relu(w ⊗ x + b)`` with ``w`` of size ``(1, 1, 1, C)``:
  one filter per noun and one per adjective.
* :func:`and_` — Eq. (2), ``And(a1, a2) = a1 ⊙ a2``.
* :class:`Shift` — Eq. (3), ``Shift(w, a) = relu(w ⊗ a)`` with ``w`` of size ``(2W+1, 2H+1, 2L+1, 1)``
  and padding equal to the input size, so the output has the input's size. Convention (used by the
  fast likelihood too): ``Shift(w, a)[i] = relu(Σ_j w[i − j + (W, H, L)] · a[j])`` — the kernel is
  indexed by the offset ``d = i − j`` from a source cell ``j`` to an output cell ``i``. The big
  convolution is evaluated exactly by FFT (a linear convolution of size ``3W × 3H × 3L``), which is
  several times faster than ``conv3d`` here (``python -m reground_ppl.grounding.bench --shift``);
  ``impl="conv3d"`` keeps the direct evaluation as the reference.
* :class:`Locate` — a softmax over the ``W·H·L`` cells *plus one "no referent" (null) logit*: logits
  ``(α · a, β)`` with a learned scale ``α > 0`` and null logit ``β``. The null class makes absence
  expressible; two equally good cells split the mass, which expresses ambiguity (the definite
  article's presupposition fails).
* :func:`distinct_gate` — no object stands in a relation to itself. A cell ``c`` that holds exactly
  one anchor (mask ``e_c = 1``) is that anchor's only witness; the reference is that anchor with
  the probability ``π_c`` of the reference's own Locate, :math:`π = \mathrm{softmax}(α a_r, β)`
  over the cells. A relation from the reference ``r`` holds at ``c`` only where the reference is
  some *other* object, so every relation map — a Shift, a Between (one factor per reference), a
  negation (after the Not module, which reads the relation map as trained), and the candidates of
  closest / farthest from ``r`` — is multiplied by

  .. math:: D_r(c) = 1 − e_c\, π_c ,

  the probability, under the reference's distribution with the candidate's own anchor taken out,
  that the candidate is not its reference: "the pot left of the violet pot" is never the violet
  pot, whatever the kernel learned at offset 0 (the base grounder was trained without the gate:
  its kernels reach about 0.5 there). A cell of several anchors keeps ``D = 1``: a bowl resting on
  a flat plate shares the plate's cell, and the grid's union cannot tell them apart. Without a
  mask (``e = 0``) every module is the paper's.

Placement (the paper's *Position* module) is pure geometry: :mod:`.position`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["Detect", "Shift", "Locate", "and_", "shift_conv", "kernel_box_sums", "distinct_gate"]


class Detect(nn.Module):
    """A bank of ``n_words`` Detect filters over ``n_channels`` grid channels (paper Eq. 1).

    :param init_weight: initial value of every filter entry. A small positive value makes every
        occupied cell respond at first (so no filter starts dead under the relu); empty cells give
        ``relu(b)``, with ``b`` initialised to 0.
    """

    def __init__(self, n_words: int, n_channels: int, init_weight: float = 0.25, generator: torch.Generator | None = None):
        super().__init__()
        noise = 0.01 * torch.randn(n_words, n_channels, generator=generator)
        self.weight = nn.Parameter(torch.full((n_words, n_channels), init_weight) + noise)
        self.bias = nn.Parameter(torch.zeros(n_words))

    @property
    def n_words(self) -> int:
        """The number of words (filters)."""
        return self.weight.shape[0]

    def forward(self, x: torch.Tensor, words: torch.Tensor) -> torch.Tensor:
        """``x``: ``(B, W, H, L, C)``; ``words``: ``(B,)`` word indices → ``(B, W, H, L)``."""
        w = self.weight[words]  # (B, C)
        b = self.bias[words]
        return torch.relu(torch.einsum("bwhlc,bc->bwhl", x, w) + b.view(-1, 1, 1, 1))

    def sparse(self, vectors: torch.Tensor, cells: torch.Tensor, n_cells: int, words: torch.Tensor):
        """The same map from the occupied cells only: ``vectors`` ``(B, M, C)`` at flat ``cells``
        ``(B, M)`` (padding: index ``n_cells``); every other cell holds 0, so it gets ``relu(b)``.
        Returns the flat map ``(B, n_cells)`` and ``relu(b)`` ``(B,)``."""
        w = self.weight[words]
        b = self.bias[words]
        occ = torch.relu(torch.einsum("bmc,bc->bm", vectors, w) + b.unsqueeze(1))
        bg = torch.relu(b)
        full = bg.unsqueeze(1).expand(-1, n_cells + 1).scatter(1, cells, occ)
        return full[:, :n_cells], bg


def and_(*maps: torch.Tensor) -> torch.Tensor:
    """Paper Eq. (2): the element-wise product (conjunction) of attention maps."""
    out = maps[0]
    for m in maps[1:]:
        out = out * m
    return out


def shift_conv(a: torch.Tensor, kernels: torch.Tensor, impl: str = "fft") -> torch.Tensor:
    """The linear part of Shift: ``y[b, i] = Σ_j kernels[b, i − j + P] · a[b, j]``, ``P = (W, H, L)``.

    ``a``: ``(B, W, H, L)``; ``kernels``: ``(B, 2W+1, 2H+1, 2L+1)`` (one per sample) or
    ``(2W+1, 2H+1, 2L+1)`` (shared). ``impl``: ``"fft"`` (exact linear convolution through
    ``torch.fft.rfftn`` of size ``3W × 3H × 3L``) or ``"conv3d"`` (the direct reference).
    """
    B, W, H, L = a.shape
    if kernels.dim() == 3:
        kernels = kernels.expand(B, *kernels.shape)
    if impl == "fft":
        size = (3 * W, 3 * H, 3 * L)  # ≥ W + (2W+1) − 1: circular = linear convolution
        fa = torch.fft.rfftn(a, s=size, dim=(1, 2, 3))
        fk = torch.fft.rfftn(kernels, s=size, dim=(1, 2, 3))
        y = torch.fft.irfftn(fa * fk, s=size, dim=(1, 2, 3))
        return y[:, W:2 * W, H:2 * H, L:2 * L]
    if impl == "conv3d":
        # conv3d is a cross-correlation: weight[k] multiplies a[i + k − P], so flip the kernel
        weight = kernels.flip(1, 2, 3).unsqueeze(1)  # (B, 1, kW, kH, kL)
        y = F.conv3d(a.unsqueeze(0), weight, padding=(W, H, L), groups=B)
        return y[0]
    raise ValueError(f"unknown Shift implementation {impl!r}")


def distinct_gate(reference: torch.Tensor, scale: float, null: float, alone: torch.Tensor | None) -> torch.Tensor | None:
    r"""``D(c) = 1 − e_c π_c`` (module docstring): the probability that a lone anchor at cell ``c``
    is *not* the reference whose attention map is ``reference`` ``(B, n)``, with ``π`` its Locate
    softmax over the cells and the null logit (``scale`` ``α``, ``null`` ``β``). ``alone`` ``(B, n)``
    or ``(n,)``: the mask ``e``; None: no gate (None is returned)."""
    if alone is None:
        return None
    r = reference.double()  # in float64 whatever the map's precision: every path gives one number
    logits = torch.cat([scale * r, torch.full_like(r[:, :1], null)], dim=1)
    pi = torch.softmax(logits, dim=1)[:, :-1]
    return (1.0 - alone.double() * pi).to(reference.dtype)


def kernel_box_sums(kernels: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
    """``Σ_{j ∈ grid} K[i − j + P]`` for every cell ``i``: the Shift of an all-ones map, before the
    relu — ``(n_kernels, W·H·L)``, by summed-area tables (in the kernels' precision)."""
    W, H, L = shape
    k = F.pad(kernels, (1, 0, 1, 0, 1, 0)).cumsum(1).cumsum(2).cumsum(3)
    # window [i+1, i+W] of kernel indices per axis → S[i+W+1] − S[i+1]
    def ax(t, dim, n):
        return t.narrow(dim, n + 1, n) - t.narrow(dim, 1, n)
    out = ax(ax(ax(k, 1, W), 2, H), 3, L)
    return out.reshape(kernels.shape[0], -1)


class Shift(nn.Module):
    """A bank of ``n_words`` Shift kernels of size ``(2W+1, 2H+1, 2L+1)`` (paper Eq. 3).

    :param init_value: initial value of every kernel entry. A small positive constant means an
        offset never seen in training still passes a little attention (relu stays alive), less than
        any trained offset does.
    """

    def __init__(self, n_words: int, shape: tuple[int, int, int], init_value: float = 0.1,
                 generator: torch.Generator | None = None):
        super().__init__()
        W, H, L = shape
        self.shape = tuple(shape)
        noise = 0.001 * torch.randn(n_words, 2 * W + 1, 2 * H + 1, 2 * L + 1, generator=generator)
        self.kernel = nn.Parameter(torch.full((n_words, 2 * W + 1, 2 * H + 1, 2 * L + 1), init_value) + noise)

    @property
    def n_words(self) -> int:
        """The number of prepositions (kernels)."""
        return self.kernel.shape[0]

    def forward(self, a: torch.Tensor, words: torch.Tensor, impl: str = "fft") -> torch.Tensor:
        """``a``: ``(B, W, H, L)``; ``words``: ``(B,)`` → ``relu(kernel[words] ⊗ a)``, ``(B, W, H, L)``."""
        if impl == "fft":
            # transform each distinct kernel of the batch once
            W, H, L = self.shape
            size = (3 * W, 3 * H, 3 * L)
            uniq, inverse = torch.unique(words, return_inverse=True)
            fk = torch.fft.rfftn(self.kernel[uniq], s=size, dim=(1, 2, 3))[inverse]
            fa = torch.fft.rfftn(a, s=size, dim=(1, 2, 3))
            y = torch.fft.irfftn(fa * fk, s=size, dim=(1, 2, 3))[:, W:2 * W, H:2 * H, L:2 * L]
        else:
            y = shift_conv(a, self.kernel[words], impl)
        return torch.relu(y)

    def sparse(self, p: torch.Tensor, cells: torch.Tensor, empty: torch.Tensor, words: torch.Tensor,
               occupied_only: bool = False) -> torch.Tensor:
        """The same Shift for a flat map ``p`` ``(B, n)`` that is constant off the occupied ``cells``
        ``(B, M)`` (padding ``n``); ``empty`` ``(B,)`` is one unoccupied cell of each grid::

            (K ⊗ p)(i) = p_0 Σ_j K[i − j + P] + Σ_m (p(c_m) − p_0) K[i − c_m + P]

        — exact, and far cheaper than a full convolution. Returns ``relu`` of it at every cell
        ``(B, n)``, or with ``occupied_only`` at the occupied cells ``(B, M)`` (padding rows: 0)."""
        B, n = p.shape
        W, H, L = self.shape
        uniq, inverse = torch.unique(words, return_inverse=True)
        sums = kernel_box_sums(self.kernel[uniq], self.shape)[inverse]  # (B, n)
        valid = cells < n
        safe = torch.where(valid, cells, torch.zeros_like(cells))
        p0 = p.gather(1, empty.view(B, 1))
        coef = (p.gather(1, safe) - p0) * valid  # (B, M)
        # the flat kernel index of an offset is linear in the two cells' flat coordinates
        lin = _linear_coords(self.shape).to(cells.device)
        src = lin[safe]  # (B, M)
        dst = src if occupied_only else lin.view(1, -1).expand(B, -1)  # (B, n_out)
        centre = (W * (2 * H + 1) + H) * (2 * L + 1) + L
        idx = dst.unsqueeze(1) - src.unsqueeze(2) + centre  # (B, M, n_out): K[c_out − c_m + P]
        flat = self.kernel.reshape(self.kernel.shape[0], -1)
        ksel = flat[words.view(B, 1, 1), idx]
        base = sums.gather(1, safe) if occupied_only else sums
        y = p0 * base + torch.einsum("bm,bmo->bo", coef, ksel)
        y = torch.relu(y)
        return y * valid if occupied_only else y


@lru_cache(maxsize=4)
def _linear_coords(shape: tuple[int, int, int]) -> torch.Tensor:
    """Per flat cell ``(x, y, z)``: ``x (2H+1)(2L+1) + y (2L+1) + z`` (offsets then add up)."""
    W, H, L = shape
    xyz = torch.stack(torch.meshgrid(torch.arange(W), torch.arange(H), torch.arange(L), indexing="ij"), -1).view(-1, 3)
    return xyz[:, 0] * (2 * H + 1) * (2 * L + 1) + xyz[:, 1] * (2 * L + 1) + xyz[:, 2]


class Locate(nn.Module):
    """Softmax over cells plus a learned null ("no referent") logit.

    ``forward(a)`` returns the logits ``(B, W·H·L + 1)``: ``α · a`` flattened in
    :meth:`~reground_ppl.frame.GridSpec.flat_index` order, then ``β``. ``p = softmax(logits)``;
    the last entry is the probability that the expression refers to nothing.
    """

    def __init__(self, scale: float = 5.0, null_logit: float = 0.0):
        super().__init__()
        self.log_scale = nn.Parameter(torch.tensor(math.log(scale)))
        self.null_logit = nn.Parameter(torch.tensor(float(null_logit)))

    @property
    def scale(self) -> torch.Tensor:
        """The learned softmax scale ``α`` (kept positive as the exponential of a parameter)."""
        return self.log_scale.exp()

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        """Locate's logits over the cells plus the learned *no referent* logit, ``(B, cells + 1)``, for the
        attention maps ``a``."""
        B = a.shape[0]
        cells = self.scale * a.reshape(B, -1)
        return torch.cat([cells, self.null_logit.expand(B, 1)], dim=1)

    @staticmethod
    def cells(logits: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
        """The cell probabilities (null excluded) as a map ``(B, W, H, L)`` — the input a Shift gets."""
        p = torch.softmax(logits, dim=1)[:, :-1]
        return p.reshape(logits.shape[0], *shape)
