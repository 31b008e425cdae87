r"""The grounding likelihood ``log p(g | c, i)`` in numpy — the torch-free twin of
:class:`~.likelihood.GroundingLikelihood`'s fast path, for the command line's cold start.

Same model, same weights (:mod:`.arrays`: the very tensors of ``grounder.pt``), same arithmetic
(paper Eqs. 1–3 and the calibrated resolution of :mod:`.likelihood`): per expression ``r`` the
Locate softmax over the cells and the null logit, :math:`q_r = \max_\text{cells}`,
:math:`z = \operatorname{logit}(\prod_r q_r)` and :math:`\log p(g \mid c, i) = \max(\log σ(a z + b),
\log 10^{-6})`. The scene is compiled once as in :mod:`.likelihood` (per Detect word the base
pre-activation of every occupied cell and a label table; per preposition the kernel at the
offsets between occupied cells), so a configuration costs table look-ups, an ``(M × M)`` product
per Shift, and — for an expression whose map is not zero off the occupied cells — a dense Shift by
FFT (``numpy.fft``, exact linear convolution of size ``3W × 3H × 3L``).

No object stands in a relation to itself: at an occupied cell that holds exactly one anchor
(``e_m = 1``) a Shift's map is multiplied by ``D_m = 1 − e_m π_m``, ``π`` the reference's Locate
softmax (:mod:`.likelihood`'s docstring has the formula).

What is not here: the training graph, the dense executor, the plain reference path. Equality with
the torch class (log-likelihoods, Locate referent shares, occupied mass) is tested on random
scenes and programs (``tests/test_fast_relabel.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..anchoring.scene import Scene
from ..errors import GridError, ProgramError
from ..frame import GridSpec
from ..language.program import Program, Ref, program_refs, referent_slots
from .arrays import GrounderArrays
from .form_words import uses_forms
from .encoding import anchor_cells, attribute_values

__all__ = ["ArrayLikelihood", "LOG_FLOOR", "log_q_dense", "resolution_feature", "calibrated_log_prob", "softplus"]

LOG_FLOOR = math.log(1e-6)


# --- the shared arithmetic (numpy forms of likelihood.py's) -------------------------------------


def softplus(x: np.ndarray) -> np.ndarray:
    """``log(1 + e^x)``; the identity beyond 20, like torch's ``softplus`` (threshold 20)."""
    with np.errstate(over="ignore"):
        return np.where(x > 20.0, x, np.log1p(np.exp(np.minimum(x, 20.0))))


def _lse(x: np.ndarray, axis: int = 1) -> np.ndarray:
    top = np.max(x, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - top), axis=axis)) + np.squeeze(top, axis)


def log_q_dense(logits: np.ndarray) -> np.ndarray:
    """``log max_cells softmax(logits)`` for ``(B, n_cells + 1)`` logits (last = null)."""
    arg = np.argmax(logits[:, :-1], axis=1)
    rows = np.arange(logits.shape[0])
    top = logits[rows, arg]
    others = logits.copy()
    others[rows, arg] = -np.inf
    return -softplus(_lse(others) - top)


def resolution_feature(log_q: np.ndarray) -> np.ndarray:
    """``z = logit(Π_r q_r)`` from ``(B, R)`` ``log q``."""
    s = np.minimum(log_q.sum(axis=1), 0.0)
    with np.errstate(divide="ignore"):
        return s - np.log(-np.expm1(s))


def calibrated_log_prob(z: np.ndarray, calibration: np.ndarray) -> np.ndarray:
    """Platt scaling ``log σ(a z + b)``, floored at ``log 1e-6``."""
    a, b = calibration[0].astype(z.dtype), calibration[1].astype(z.dtype)
    with np.errstate(invalid="ignore"):
        x = a * z + b
        out = -softplus(-x)
    return np.maximum(np.nan_to_num(out, nan=LOG_FLOOR), LOG_FLOOR).astype(z.dtype)


# --- maps -----------------------------------------------------------------------------------


@dataclass
class _Sparse:
    occ: np.ndarray  # (B, M)
    bg: np.ndarray  # (B,)


@dataclass
class _Dense:
    full: np.ndarray  # (B, n_cells)


class ArrayLikelihood:
    """``log p(g | c, i)`` for batches of label configurations of one scene and one program.

    The interface of :class:`~.likelihood.GroundingLikelihood` that the reasoning layer reads:
    :meth:`log_prob`, :meth:`log_q`, :meth:`referent_probabilities`, :meth:`occupied_mass`,
    :attr:`refs`, :attr:`expressions`, :attr:`top_slots`, :attr:`cell_of_anchor`, :attr:`vocab`.
    ``configs`` are ``(B, N)`` integer arrays of noun indices.

    :param dtype: ``np.float32`` (the torch class's default precision) or ``np.float64``."""

    backend = "numpy"  # which referent-shares implementation reads it (reasoning/answer.py)

    def __init__(self, arrays: GrounderArrays, scene: Scene, program: Program, held: str | None = None,
                 dtype=np.float32, chunk: int = 65536):
        self.vocab = arrays.vocab
        program.validate(self.vocab)
        self.arrays = arrays
        self.scene = scene
        self.program = program
        self.held = held if held is not None else scene.held
        if self.held is not None:
            scene.anchor(self.held)
        self.dtype = np.dtype(dtype)
        self.chunk = int(chunk)
        self.spec = GridSpec(arrays.shape, scene.workspace)
        self.refs = program_refs(program)
        if any(uses_forms(r, self.vocab) for r in self.refs):
            raise ProgramError("the numpy likelihood does not execute between, not, superlatives, places of the "
                               "table, parts or containers with an extent: use GroundingLikelihood (torch)")
        self.n_nouns = len(self.vocab.nouns)
        cells, self.collisions = anchor_cells(scene, self.spec)
        self.cells = np.asarray(cells, dtype=np.int64)
        C = self.vocab.n_channels
        self.attributes = (np.asarray([attribute_values(a, self.vocab) for a in scene.anchors], dtype=np.float32)
                           if len(cells) else np.zeros((0, C), dtype=np.float32))
        self._compile()

    @property
    def expressions(self) -> list:
        """Every referring expression of the program, nested ones included, in walk order."""
        return [e for r in self.refs for e in r.walk()]

    @property
    def top_slots(self) -> list[int]:
        """The position of each step's top-level expression in :attr:`expressions` — of its
        referent (for a part of a whole, its whole)."""
        return referent_slots(self.refs)

    @property
    def n_anchors(self) -> int:
        """The number of anchors of the compiled scene."""
        return len(self.cells)

    # --- compilation ----------------------------------------------------------------------------
    def _compile(self) -> None:
        dt = self.dtype
        W, H, L = self.spec.shape
        self.n_cells = W * H * L
        uniq, inverse = np.unique(self.cells, return_inverse=True)
        inverse = inverse.reshape(-1)
        self.occupied = uniq
        self.cell_of_anchor = inverse
        M, N = len(uniq), len(self.cells)
        self.M = M
        self.n_empty = self.n_cells - M
        union = np.zeros((M, self.vocab.n_channels), dtype=np.float64)
        for j in range(N):
            np.maximum(union[inverse[j]], self.attributes[j].astype(np.float64), out=union[inverse[j]])
        self.union = union
        self.same_cell_pairs = [(i, j) for j in range(N) for i in range(j) if self.cells[i] == self.cells[j]]
        self.shared = bool(self.same_cell_pairs)
        self._cell_order = np.argsort(inverse, kind="stable")
        # e_m: the occupied cells of exactly one anchor (no object in a relation to itself)
        self.alone_occ = (np.bincount(inverse, minlength=M) == 1).astype(dt) if N else np.zeros(M, dt)
        self._onehot = np.zeros((N, M), dtype=dt)
        self._onehot[np.arange(N), inverse] = 1.0
        coords = np.stack(np.meshgrid(np.arange(W), np.arange(H), np.arange(L), indexing="ij"), -1).reshape(-1, 3)
        occ_xyz = coords[uniq]
        dims = np.array([2 * W + 1, 2 * H + 1, 2 * L + 1])
        pad = np.array([W, H, L])

        def kflat(d):
            k = d + pad
            return (k[..., 0] * dims[1] + k[..., 1]) * dims[2] + k[..., 2]

        self._idx_mm = kflat(occ_xyz[:, None, :] - occ_xyz[None, :, :])
        self._idx_m_all = kflat(occ_xyz[:, None, :] - coords[None, :, :])
        self._idx_all_m = kflat(coords[:, None, :] - occ_xyz[None, :, :])
        self._detect_cache: dict = {}
        self._shift_cache: dict = {}
        self.scale = math.exp(float(self.arrays.log_scale))
        self.null = float(self.arrays.null_logit)
        self.calibration = self.arrays.calibration.astype(dt)
        self._plan = [self._compile_ref(r) for r in self.refs]

    def _detect(self, bank: str, word: int):
        key = (bank, word)
        if key not in self._detect_cache:
            weight, bias = self.arrays.bank(bank)
            w = weight[word].astype(np.float64)
            b = float(bias[word])
            base = (self.union @ w + b).astype(self.dtype)
            table = (w[: self.n_nouns, None] * (1.0 - self.union[:, : self.n_nouns].T)).astype(self.dtype)
            self._detect_cache[key] = (base, table, max(b, 0.0))
        return key

    def _shift(self, prep: int) -> dict:
        if prep not in self._shift_cache:
            K = self.arrays.kernel[prep].astype(self.dtype)
            flat = K.reshape(-1)
            self._shift_cache[prep] = {"kernel": K, "mm": flat[self._idx_mm], "m_sum": flat[self._idx_m_all].sum(axis=1),
                                       "all_m": flat[self._idx_all_m], "all_sum": None}
        return self._shift_cache[prep]

    def _compile_ref(self, ref: Ref) -> dict:
        v = self.vocab
        words = [self._detect("nouns", v.noun_names.index(ref.noun))]
        words += [self._detect("adjectives", v.adjective_names.index(a)) for a in ref.adjectives]
        relations = [(v.preposition_names.index(r.preposition), self._compile_ref(r.object)) for r in ref.relations]
        for p, _ in relations:
            self._shift(p)
        bg = 1.0
        for key in words:
            bg *= self._detect_cache[key][2]
        return {"words": words, "relations": relations, "bg": bg, "sparse": bg == 0.0 or not relations}

    # --- evaluation -----------------------------------------------------------------------------
    def _check(self, configs) -> np.ndarray:
        configs = np.asarray(configs)
        if configs.ndim != 2 or configs.shape[1] != self.n_anchors:
            raise GridError(f"configurations must be a (B, {self.n_anchors}) array of noun indices, got {configs.shape}")
        if not np.issubdtype(configs.dtype, np.integer):
            raise GridError(f"configurations must hold integer noun indices, got {configs.dtype}")
        configs = configs.astype(np.int64)
        if configs.size and (configs.min() < 0 or configs.max() >= self.n_nouns):
            raise GridError(f"configurations: noun indices must lie in 0..{self.n_nouns - 1}")
        return configs

    def _chunks(self, configs):
        for s in range(0, configs.shape[0], self.chunk):
            yield configs[s:s + self.chunk]

    def log_prob(self, configs) -> np.ndarray:
        """``(B,)`` log p(g | c, i)."""
        configs = self._check(configs)
        out = [calibrated_log_prob(resolution_feature(self._run(part)[0]), self.calibration)
               for part in self._chunks(configs)]
        return np.concatenate(out) if out else np.zeros(0, dtype=self.dtype)

    def log_q(self, configs) -> np.ndarray:
        """``(B, R)`` uncalibrated ``log q_r`` of every expression (walk order)."""
        configs = self._check(configs)
        return np.concatenate([self._run(part)[0] for part in self._chunks(configs)])

    def maps(self, configs) -> list:
        """Every expression's map (walk order) for ``configs`` (one chunk): ``_Sparse`` / ``_Dense``."""
        return self._run(self._check(configs))[1]

    def referent_probabilities(self, configs) -> list[np.ndarray]:
        """Per expression (walk order), ``(B, M)``: the Locate softmax restricted to the occupied cells."""
        configs = self._check(configs)
        out: list[list[np.ndarray]] = []
        for part in self._chunks(configs):
            rows = []
            for m in self._run(part)[1]:
                x = self.scale * (m.occ if isinstance(m, _Sparse) else m.full[:, self.occupied]).astype(np.float64)
                x = np.exp(x - x.max(axis=1, keepdims=True)) if x.shape[1] else x
                rows.append(x / x.sum(axis=1, keepdims=True) if x.shape[1] else x)
            out.append(rows)
        return [np.concatenate([c[r] for c in out]) for r in range(len(out[0]))] if out else []

    def occupied_mass(self, configs) -> np.ndarray:
        """``(B, R)``: per expression, the Locate mass on occupied cells."""
        configs = self._check(configs)
        rows = []
        for part in self._chunks(configs):
            cols = []
            for m in self._run(part)[1]:
                null = np.full((part.shape[0], 1), self.null, dtype=self.dtype)
                if isinstance(m, _Dense):
                    logits = self.scale * m.full
                    occ = logits[:, self.occupied]
                    lse_all = _lse(np.concatenate([logits, null], axis=1))
                else:
                    occ = self.scale * m.occ
                    parts = [occ, null]
                    if self.n_empty:
                        parts.append((self.scale * m.bg + math.log(self.n_empty))[:, None].astype(self.dtype))
                    lse_all = _lse(np.concatenate(parts, axis=1))
                cols.append(np.exp(_lse(occ) - lse_all) if occ.shape[1] else np.zeros(part.shape[0], self.dtype))
            rows.append(np.stack(cols, axis=1))
        return np.concatenate(rows).astype(self.dtype)

    def _run(self, configs: np.ndarray) -> tuple[np.ndarray, list]:
        ctx = {"configs": configs, "keep": self._keep(configs), "B": configs.shape[0], "detect": {}, "maps": {}}
        log_qs: list = []
        for plan in self._plan:
            self._eval_ref(plan, ctx, log_qs)
        maps = [ctx["maps"][k] for k in sorted(ctx["maps"])]
        return (np.stack(log_qs, axis=1) if log_qs else np.zeros((configs.shape[0], 0), self.dtype)), maps

    def _keep(self, configs: np.ndarray):
        if not self.shared:
            return None
        keep = np.ones(configs.shape, dtype=self.dtype)
        for i, j in self.same_cell_pairs:
            keep[:, j] *= (configs[:, i] != configs[:, j]).astype(self.dtype)
        return keep

    def _detect_occ(self, key, ctx) -> np.ndarray:
        if key not in ctx["detect"]:
            base, table, _ = self._detect_cache[key]
            configs, B = ctx["configs"], ctx["B"]
            if self.n_anchors == 0:
                pre = np.broadcast_to(base, (B, 0))
            else:
                look = table[configs, self.cell_of_anchor[None, :]]  # (B, N)
                if ctx["keep"] is not None:
                    pre = base + (look * ctx["keep"]) @ self._onehot  # a label once per cell
                else:
                    pre = base + look[:, self._cell_order]
            ctx["detect"][key] = np.maximum(pre, 0.0).astype(self.dtype)
        return ctx["detect"][key]

    def _eval_ref(self, plan: dict, ctx: dict, log_qs: list):
        B = ctx["B"]
        occ = None
        for key in plan["words"]:
            d = self._detect_occ(key, ctx)
            occ = d if occ is None else occ * d
        bg = np.full(B, plan["bg"], dtype=self.dtype)
        slot = len(log_qs)
        log_qs.append(None)
        subs = [(prep, self._eval_ref(sub, ctx, log_qs)) for prep, sub in plan["relations"]]
        if plan["sparse"]:
            for prep, m in subs:
                occ = occ * self._shift_at_occupied(prep, m) * self._distinct_occ(m)
            if subs:
                bg = np.zeros(B, dtype=self.dtype)
            out = _Sparse(occ, bg)
        else:
            full = np.full((B, self.n_cells), plan["bg"], dtype=self.dtype)
            full[:, self.occupied] = occ
            for prep, m in subs:
                full = full * self._shift_full(prep, m)
                full[:, self.occupied] *= self._distinct_occ(m)
            out = _Dense(full)
        log_qs[slot] = self._log_q(out)
        ctx["maps"][slot] = out
        return out

    def _distinct_occ(self, m) -> np.ndarray:
        """``D_m = 1 − e_m π_m`` at the occupied cells ``(B, M)``: the reference (map ``m``) is not the
        candidate's own anchor."""
        B = m.occ.shape[0] if isinstance(m, _Sparse) else m.full.shape[0]
        null = np.full((B, 1), self.null, dtype=np.float64)
        if isinstance(m, _Dense):
            logits = self.scale * m.full.astype(np.float64)
            occ = logits[:, self.occupied]
            lse = _lse(np.concatenate([logits, null], axis=1))
        else:
            occ = self.scale * m.occ.astype(np.float64)
            parts = [occ, null]
            if self.n_empty:
                parts.append((self.scale * m.bg.astype(np.float64) + math.log(self.n_empty))[:, None])
            lse = _lse(np.concatenate(parts, axis=1))
        return (1.0 - self.alone_occ * np.exp(occ - lse[:, None])).astype(self.dtype)

    def _log_q(self, m) -> np.ndarray:
        a = self.scale
        if isinstance(m, _Dense):
            B = m.full.shape[0]
            return log_q_dense(np.concatenate([a * m.full, np.full((B, 1), self.null, self.dtype)], axis=1)).astype(self.dtype)
        B = m.occ.shape[0]
        null = np.full(B, self.null, dtype=self.dtype)
        occ = (a * m.occ).astype(self.dtype)
        bg = (a * m.bg).astype(self.dtype)
        neg = np.full(B, -np.inf, dtype=self.dtype)
        if self.M:
            arg = np.argmax(occ, axis=1)
            top_occ = occ[np.arange(B), arg]
        else:
            top_occ = neg
        bg_is_top = (bg > top_occ) if self.n_empty else np.zeros(B, dtype=bool)
        top = np.where(bg_is_top, bg, top_occ)
        if self.M:
            others = occ.copy()
            others[np.arange(B), arg] = -np.inf
            occ_part = np.where(bg_is_top, _lse(occ), _lse(others))
        else:
            occ_part = neg
        if self.n_empty:
            n_all = math.log(self.n_empty)
            n_wo = math.log(self.n_empty - 1) if self.n_empty > 1 else -math.inf
            empty_part = bg + np.where(bg_is_top, n_wo, n_all)
        else:
            empty_part = neg
        others = _lse(np.stack([occ_part, empty_part, null], axis=1).astype(self.dtype))
        return (-softplus(others - top)).astype(self.dtype)

    def _shift_at_occupied(self, prep: int, m) -> np.ndarray:
        S = self._shift_cache[prep]
        if isinstance(m, _Sparse):
            y = m.bg[:, None] * S["m_sum"] + (m.occ - m.bg[:, None]) @ S["mm"].T
        else:
            y = self._conv_dense(prep, m.full)[:, self.occupied]
        return np.maximum(y, 0.0).astype(self.dtype)

    def _shift_full(self, prep: int, m) -> np.ndarray:
        S = self._shift_cache[prep]
        if isinstance(m, _Sparse):
            if S["all_sum"] is None:
                S["all_sum"] = self._box_sums(S["kernel"])
            y = m.bg[:, None] * S["all_sum"] + (m.occ - m.bg[:, None]) @ S["all_m"].T
        else:
            y = self._conv_dense(prep, m.full)
        return np.maximum(y, 0.0).astype(self.dtype)

    def _box_sums(self, K: np.ndarray) -> np.ndarray:
        """``Σ_{c'} K[c − c' + P]`` for every cell ``c`` (the Shift of an all-ones map), by summed areas."""
        W, H, L = self.spec.shape
        k = np.pad(K.astype(np.float64), ((1, 0), (1, 0), (1, 0))).cumsum(0).cumsum(1).cumsum(2)

        def ax(t, axis, n):
            return np.take(t, np.arange(n + 1, 2 * n + 1), axis=axis) - np.take(t, np.arange(1, n + 1), axis=axis)

        return ax(ax(ax(k, 0, W), 1, H), 2, L).reshape(-1).astype(self.dtype)

    def _conv_dense(self, prep: int, p: np.ndarray) -> np.ndarray:
        W, H, L = self.spec.shape
        K = self._shift_cache[prep]["kernel"]
        size = (3 * W, 3 * H, 3 * L)
        fa = np.fft.rfftn(p.reshape(-1, W, H, L), s=size, axes=(1, 2, 3))
        fk = np.fft.rfftn(K, s=size, axes=(0, 1, 2))
        y = np.fft.irfftn(fa * fk[None], s=size, axes=(1, 2, 3))[:, W:2 * W, H:2 * H, L:2 * L]
        return y.reshape(p.shape[0], -1).astype(self.dtype)
