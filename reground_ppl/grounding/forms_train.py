"""Training the :class:`~.forms.Forms` modules on the form scenarios (:mod:`.forms_data`).

The base grounder (Detect / Shift / Locate and its calibration) is loaded and frozen; only the
forms' parameters learn. First the Select module is pre-trained on candidate maps — the soft
ranks are slow to find end to end (:func:`pretrain_select`) — and the Between module on reference
pairs (:func:`pretrain_between`: the sharp edges of the segment's band). Then each step draws a batch from every form scenario (constrained worlds,
a share ``negative_rate`` absent), and the loss is the cross-entropy of every Locate of every
expression tree against the oracle's answer (as :func:`~.train.batch_loss`: the one cell, the null
class, or an even split over tied cells), plus the binary cross-entropy of each place's region map
against :func:`~.semantics.table_place` over the table's columns, of each part's kernel (a whole
of attention 1 seen through it, :func:`part_loss`) against :func:`~.semantics.part_region` and of
each container kernel (:func:`contain_loss`) against :func:`~.semantics.contains`. Adam with a cosine decay of
the learning rate; every ``eval_every`` steps
the accuracy on fresh *unconstrained* worlds of each scenario is recorded, and training stops when
every scenario's moving accuracy reaches ``target`` (after ``min_steps``) or at ``max_steps``.
Last, the likelihood's Platt scaling for programs with forms is fitted per family of forms (not,
between, select, place: their resolutions differ in scale) on fresh constrained form worlds, half
of them absent (:func:`~.train.fit_platt`).
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import asdict, dataclass
from typing import Callable

import torch
import torch.nn.functional as F

from .data import GridBuilder
from .executor import Grounder
from .forms import FAMILIES, PART_WORDS, PLACE_WORDS, Forms, family
from .forms_data import FORM_SCENARIOS, generate_form_batch
from .semantics import PART_REACH, between, contains, part_region, select, table_place
from .train import accuracy, batch_loss, calibration_features, collate, fit_platt

__all__ = ["FormsConfig", "train_forms", "region_targets", "part_targets", "part_loss", "pretrain_parts",
           "contain_targets", "contain_loss",
           "pretrain_select", "pretrain_between"]

NO_SIZE_RATE = 0.25  # Select pre-training: size maps whose candidates are all of one size (the answer: none)
TIE_RATE = 0.4  # Select pre-training: axis maps with two candidates level along the axis (a tie: no unique referent)
MIDDLE_SHARE = 0.3  # Select pre-training: the share of rows for "the middle" (its gate is an MLP, the others two numbers)


@dataclass
class FormsConfig:
    """The training's settings."""

    seed: int = 0
    batch: int = 16  # per scenario and step
    lr: float = 5e-3
    max_steps: int = 600
    min_steps: int = 300
    eval_every: int = 50
    eval_samples: int = 50
    window: int = 4
    target: float = 0.995
    negative_rate: float = 0.15
    calibration_samples: int = 300  # per scenario
    pretrain_steps: int = 600  # Select on candidate maps, before the end-to-end steps
    part_pretrain_steps: int = 300  # the part kernels on their regions (a fraction of a second)
    pretrain_between_steps: int = 1500  # Between on reference pairs, before the end-to-end steps
    threads: int = 1


def region_targets(shape: tuple[int, int, int], vocab=None) -> torch.Tensor:
    """``(len(PLACE_WORDS) + 1, W, H)``: 1 on the columns of each place of the table (the whole
    table: all)."""
    W, H, L = shape
    out = torch.ones(len(PLACE_WORDS) + 1, W, H)
    for k, w in enumerate(PLACE_WORDS):
        for i in range(W):
            for j in range(H):
                out[k, i, j] = float(table_place(w, (i, j, 0), shape, vocab))
    return out


def part_targets(layers: int) -> torch.Tensor:
    """``(len(PART_WORDS) · R, 2R + 1, 2R + 1, 2L − 1)`` (``R = PART_REACH``): 1 at the offsets ``d``
    (index ``d + (R, R, L − 1)``) that lie in each part of a whole of each reach ``ρ = 1..R``
    (:func:`~.semantics.part_region`), in :func:`~.form_words.part_index` order."""
    R = PART_REACH
    out = torch.zeros(len(PART_WORDS) * R, 2 * R + 1, 2 * R + 1, 2 * layers - 1)
    for k, w in enumerate(PART_WORDS):
        for reach in range(1, R + 1):
            for dx in range(-R, R + 1):
                for dy in range(-R, R + 1):
                    for dz in range(-layers + 1, layers):
                        out[k * R + reach - 1, dx + R, dy + R, dz + layers - 1] = float(
                            part_region(w, (dx, dy, dz), reach))
    return out


def contain_targets(layers: int) -> torch.Tensor:
    """``(R, 2R + 1, 2R + 1, 2L − 1)`` (``R = PART_REACH``): 1 at the offsets ``d`` (index
    ``d + (R, R, L − 1)``) inside a container of each reach ``ρ = 1..R``
    (:func:`~.semantics.contains`)."""
    R = PART_REACH
    out = torch.zeros(R, 2 * R + 1, 2 * R + 1, 2 * layers - 1)
    for reach in range(1, R + 1):
        for dx in range(-R, R + 1):
            for dy in range(-R, R + 1):
                for dz in range(-layers + 1, layers):
                    out[reach - 1, dx + R, dy + R, dz + layers - 1] = float(contains((dx, dy, dz), reach))
    return out


def _kernel_loss(kernels: torch.Tensor, bias: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    logits = bias.view(-1, 1, 1, 1) + 10.0 * kernels
    inside = F.binary_cross_entropy_with_logits(logits, targets)
    outside = F.binary_cross_entropy_with_logits(bias, torch.zeros_like(bias))
    return inside + outside


def part_loss(forms: Forms, targets: torch.Tensor) -> torch.Tensor:
    """The part module's region loss: the binary cross-entropy of a whole of attention 1 seen
    through each part's kernel, ``σ(b_w + 10 K_w[d])``, against ``targets`` (:func:`part_targets`),
    plus that of the offsets outside the kernel (``σ(b_w)``, never a part)."""
    return _kernel_loss(forms.part_kernels, forms.part_bias, targets)


def contain_loss(forms: Forms, targets: torch.Tensor) -> torch.Tensor:
    """The container module's region loss, as :func:`part_loss`: a container of attention 1 seen
    through each reach's kernel against ``targets`` (:func:`contain_targets`)."""
    return _kernel_loss(forms.contain_kernels, forms.contain_bias, targets)


def pretrain_parts(forms: Forms, steps: int, lr: float = 5e-2) -> list[float]:
    """Fit the part and the container kernels to :func:`part_loss` + :func:`contain_loss` alone (the
    end-to-end steps keep both terms)."""
    targets = part_targets(forms.shape[2])
    inside = contain_targets(forms.shape[2])
    opt = torch.optim.Adam([forms.part_kernels, forms.part_bias, forms.contain_kernels, forms.contain_bias], lr=lr)
    losses = []
    for _ in range(steps):
        loss = part_loss(forms, targets) + contain_loss(forms, inside)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses


def _row(rng: random.Random, W: int, H: int) -> set | None:
    """3 or 5 cells in a row along one table axis, 1–6 (for 5: 1–3) cells apart, each 0 or ±1
    cell off the row's line (:func:`~.forms_data.generate_form`'s middle worlds); None when it does
    not fit."""
    k = rng.choice((3, 5))
    along = rng.randint(0, 1)
    step = rng.randint(1, 6 if k <= 3 else 3)
    jitter = 0 if rng.random() < 0.6 else 1
    n_along, n_across = (W, H) if along == 0 else (H, W)
    if step * (k - 1) >= n_along:
        return None
    start = rng.randint(0, n_along - 1 - step * (k - 1))
    across = rng.randint(jitter, n_across - 1 - jitter)
    out = set()
    for i in range(k):
        off = rng.randint(-jitter, jitter)
        out.add((start + i * step, across + off, 0) if along == 0 else (across + off, start + i * step, 0))
    return out


def _select_batch(rng: random.Random, B: int, shape, vocab, words) -> tuple:
    """Candidate maps for :func:`pretrain_select`: 2–5 candidates (amplitude 0.9–1.4, as Detect
    gives a match) and weak cells (≤ 0.35), a superlative, a rank, a reference map, a ``big`` map;
    the target is :func:`~.semantics.select`'s one cell (drawn again until there is one) — or, for
    a share :data:`NO_SIZE_RATE` of the size maps, whose candidates are all of one size, the null
    class; and a share :data:`TIE_RATE` of the axis maps holds two alike candidates level along the
    axis, an even split when they tie at the asked rank (ties share a rank: no unique referent)."""
    W, H, L = shape
    n = W * H * L
    flat = lambda c: (c[0] * H + c[1]) * L + c[2]  # noqa: E731 - GridSpec.flat_index
    a, ref, big = torch.zeros(B, n), torch.zeros(B, n), torch.zeros(B, n)
    word, rank, kinds, tgt, has_ref = [], [], [], torch.zeros(B, n + 1), []
    for b in range(B):
        while True:
            w = "middle" if "middle" in words and rng.random() < MIDDLE_SHARE else rng.choice(words)
            kind = vocab.superlative(w).kind
            k = rng.randint(2, 5) if kind != "size" else rng.randint(2, 3)
            cells: set = set()
            if kind == "middle":  # a row of 3 or 5 along one axis, as the middle scenario's
                cells = _row(rng, W, H)
                if cells is None:
                    continue
                k = len(cells)
            while len(cells) < k:
                z = rng.choice((0, 0, 0, 1)) if w in ("topmost", "bottommost") else 0
                cells.add((rng.randrange(W), rng.randrange(H), z))
            r = rng.choice([1, 1, 2] + list(range(1, k + 1))) if kind in ("axis", "distance") else 1
            rc = (rng.randrange(W), rng.randrange(H), 0) if kind == "distance" and rng.random() < 0.8 else None
            if rc in cells:
                continue
            bigs = set(rng.sample(sorted(cells), rng.randint(1, k - 1))) if kind == "size" else set()
            nothing = kind == "size" and rng.random() < NO_SIZE_RATE  # one size only: no biggest / smallest
            if nothing:
                cells = set(rng.sample(sorted(cells), rng.randint(1, k)))
                bigs = set(cells) if rng.random() < 0.5 else set()
            twin = None
            if kind == "axis" and rng.random() < TIE_RATE:  # a candidate level with another along the axis
                axis = max(range(3), key=lambda d: abs(vocab.superlative(w).direction[d]))
                c0 = rng.choice(sorted(cells))
                across = rng.choice([d for d in (0, 1) if d != axis])
                twin = tuple(rng.randrange((W, H)[across]) if d == across else c0[d] for d in range(3))
                if twin in cells:
                    continue
                cells.add(twin)
            picked = select(w, r, cells, vocab, rc, bigs)
            if len(picked) == 1 or (nothing and not picked) or (twin is not None and len(picked) == 2):
                break
        level = {}  # a tie's two candidates look alike: the same amplitude
        if twin is not None:
            level[twin] = next(c for c in cells if c != twin and c[axis] == twin[axis])
        amp = {}
        for c in sorted(cells, key=lambda c: c in level):
            amp[c] = amp[level[c]] if c in level else rng.uniform(0.9, 1.4)
        for c in cells:
            a[b, flat(c)] = amp[c]
            big[b, flat(c)] = rng.uniform(0.8, 1.2) if c in bigs else rng.uniform(0.0, 0.2)
        for _ in range(rng.randint(0, 3)):
            a[b, rng.randrange(n)] += rng.uniform(0.0, 0.35)
        if rc is not None:
            ref[b, flat(rc)] = rng.uniform(1.5, 2.0)
        word.append(vocab.superlative_names.index(w))
        rank.append(r)
        kinds.append(kind)
        has_ref.append(rc is not None)
        for c in picked:  # one cell; two tied ones share evenly; none: the last column, the null class
            tgt[b, flat(c)] = 1.0 / len(picked)
        if not picked:
            tgt[b, n] = 1.0
    return a, ref, big, torch.tensor(word), torch.tensor(rank), kinds, has_ref, tgt


def pretrain_select(forms: Forms, steps: int, seed: int, locate_scale: float, null_logit: float,
                    batch: int = 64, lr: float = 5e-3) -> list[float]:
    """Pre-train :meth:`~.forms.Forms.select` (axes, ordinals, closest / farthest, biggest /
    smallest) on candidate maps (:func:`_select_batch`), read through a Locate with the base
    grounder's scale and null logit; returns the loss per step. The end-to-end training follows."""
    rng = random.Random(seed)
    words = list(forms.vocab.superlative_names)
    params = [forms.cand, forms.directions, forms.metric, forms.key_scale, forms.rank_gate, forms.size_gate,
              forms.middle_dirs, *forms.middle_gate.parameters()]
    opt = torch.optim.Adam(params, lr=lr)
    losses = []
    for _ in range(steps):
        a, ref, big, word, rank, kinds, has_ref, tgt = _select_batch(rng, batch, forms.shape, forms.vocab, words)
        total = 0.0
        for kind in sorted(set(kinds)):
            for with_ref in (False, True):
                rows = [i for i, (k, h) in enumerate(zip(kinds, has_ref)) if k == kind and h == with_ref]
                if not rows:
                    continue
                idx = torch.tensor(rows)
                out = forms.select(a[idx], kind, word[idx], rank[idx], ref[idx] if with_ref else None, big[idx],
                                   locate_scale)
                logits = torch.cat([locate_scale * out, torch.full((len(rows), 1), null_logit)], 1)
                total = total - (tgt[idx] * torch.log_softmax(logits, 1)).sum()
        loss = total / batch
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses


def _between_batch(rng: random.Random, B: int, shape, m: int = 48) -> tuple[torch.Tensor, ...]:
    """Reference pairs for :func:`pretrain_between`: two cells on the table 1–8 cells apart
    (Chebyshev) and ``m`` cells where the loss is read — three quarters in the pair's bounding box
    grown by 2 cells (layers 0–1), the rest anywhere — with :func:`~.semantics.between`'s answer:
    ``(B, 3)``, ``(B, 3)``, ``(B, m, 3)``, ``(B, m)``."""
    W, H, L = shape
    refs_a, refs_b, cells, labels = [], [], [], []
    for _ in range(B):
        while True:
            a = (rng.randrange(W), rng.randrange(H), 0)
            b = (rng.randrange(W), rng.randrange(H), 0)
            if 1 <= max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= 8:
                break
        lo = [max(min(a[d], b[d]) - 2, 0) for d in (0, 1)]
        hi = [min(max(a[d], b[d]) + 2, n - 1) for d, n in ((0, W), (1, H))]
        ts = [(rng.randint(lo[0], hi[0]), rng.randint(lo[1], hi[1]), rng.choice((0, 0, 1))) for _ in range(3 * m // 4)]
        ts += [(rng.randrange(W), rng.randrange(H), rng.randrange(L)) for _ in range(m - len(ts))]
        refs_a.append(a)
        refs_b.append(b)
        cells.append(ts)
        labels.append([float(between(t, a, b)) for t in ts])
    return (torch.tensor(refs_a, dtype=torch.float32), torch.tensor(refs_b, dtype=torch.float32),
            torch.tensor(cells, dtype=torch.float32), torch.tensor(labels))


def pretrain_between(forms: Forms, steps: int, seed: int, batch: int = 64, lr: float = 5e-3) -> list[float]:
    """Pre-train the Between network (:meth:`~.forms.Forms.between_at`) on reference pairs
    (:func:`_between_batch`): the binary cross-entropy of its answer against
    :func:`~.semantics.between` on cells around the pair (the sharp edges of the segment's band are
    slow to find end to end); returns the loss per step."""
    rng = random.Random(seed + 1)
    params = list(forms.between_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 * (1.0 + math.cos(math.pi * min(k, steps) / max(steps, 1))))
    losses = []
    for _ in range(steps):
        a, b, cells, y = _between_batch(rng, batch, forms.shape)
        p = forms.between_at(cells, a, b).clamp(1e-6, 1 - 1e-6)
        loss = F.binary_cross_entropy(p, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
    return losses


def train_forms(grounder: Grounder, config: FormsConfig, log: Callable[[str], None] | None = None) -> tuple[Forms, dict]:
    """Train the forms on top of the frozen ``grounder``; returns the modules and the record."""
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    forms = Forms(grounder.vocab, grounder.shape, seed=config.seed)
    grounder.use_forms(forms)
    for p in grounder.parameters():
        p.requires_grad_(False)
    constraints = getattr(grounder, "constraints", None)
    builder = GridBuilder(grounder.spec, grounder.vocab, alone=True)  # no object in relation to itself, as grounding runs
    regions = region_targets(grounder.shape, grounder.vocab)
    parts = part_targets(grounder.shape[2])
    inside = contain_targets(grounder.shape[2])
    t0 = time.perf_counter()
    pre_parts = pretrain_parts(forms, config.part_pretrain_steps)
    if log and pre_parts:
        log(f"part pre-training: {len(pre_parts)} steps, loss {pre_parts[0]:.3f} -> {pre_parts[-1]:.4f}")
    pre = pretrain_select(forms, config.pretrain_steps, config.seed, float(grounder.locate.scale),
                          float(grounder.locate.null_logit))
    if log and pre:
        log(f"select pre-training: {len(pre)} steps, loss {pre[0]:.3f} -> {sum(pre[-20:]) / len(pre[-20:]):.4f}")
    pre_b = pretrain_between(forms, config.pretrain_between_steps, config.seed)
    if log and pre_b:
        log(f"between pre-training: {len(pre_b)} steps, loss {pre_b[0]:.3f} -> {sum(pre_b[-20:]) / len(pre_b[-20:]):.4f}")
    opt = torch.optim.Adam(forms.parameters(), lr=config.lr)
    # cosine decay to 0 over max_steps: the sharp cell boundaries of between / middle settle late
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 * (1.0 + math.cos(math.pi * min(k, config.max_steps)
                                                                                 / config.max_steps)))
    seeds = random.Random(config.seed)
    record: dict = {"config": asdict(config), "curve": [], "scenarios": list(FORM_SCENARIOS)}
    history: dict[str, list[float]] = {s: [] for s in FORM_SCENARIOS}
    record["pretrain_select"] = {"steps": len(pre), "first_loss": pre[0] if pre else None,
                                 "final_loss": sum(pre[-20:]) / len(pre[-20:]) if pre else None}
    record["pretrain_parts"] = {"steps": len(pre_parts), "final_loss": pre_parts[-1] if pre_parts else None}
    record["pretrain_between"] = {"steps": len(pre_b), "first_loss": pre_b[0] if pre_b else None,
                                  "final_loss": sum(pre_b[-20:]) / len(pre_b[-20:]) if pre_b else None}
    step = 0
    for step in range(1, config.max_steps + 1):
        forms.train()
        loss = 0.0
        for name in FORM_SCENARIOS:
            data = generate_form_batch(name, config.batch, seeds.getrandbits(62), constraints, config.negative_rate)
            x, groups = collate(data, builder)
            loss = loss + batch_loss(grounder, x, groups)
        loss = loss / len(FORM_SCENARIOS) + F.binary_cross_entropy_with_logits(forms.regions, regions) \
            + part_loss(forms, parts) + contain_loss(forms, inside)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % config.eval_every == 0:
            forms.eval()
            accs = {}
            for name in FORM_SCENARIOS:
                test = generate_form_batch(name, config.eval_samples, seeds.getrandbits(62), None)
                accs[name] = round(accuracy(grounder, test, builder), 4)
                history[name].append(accs[name])
            record["curve"].append({"step": step, "loss": round(float(loss.detach()), 5), "accuracy": accs})
            if log:
                log(f"step {step} loss {float(loss.detach()):.4f} " + " ".join(f"{k} {v:.3f}" for k, v in accs.items()))
            moving = {k: sum(v[-config.window:]) / len(v[-config.window:]) for k, v in history.items()}
            if step >= config.min_steps and len(history[FORM_SCENARIOS[0]]) >= config.window \
                    and all(m >= config.target for m in moving.values()):
                break
    forms.eval()
    for p in forms.parameters():
        p.requires_grad_(False)
    # Platt scaling of programs with forms, per family, on fresh constrained worlds: half positive, half absent
    cal = [s for name in FORM_SCENARIOS
           for s in generate_form_batch(name, config.calibration_samples, seeds.getrandbits(62), constraints, 0.5)]
    z, y = calibration_features(grounder, cal, builder)
    fams = [family([r for st in s.program.steps for r in st.refs()], grounder.vocab) for s in cal]
    fam = torch.tensor([-1 if k is None else k for k in fams])  # a container without an extent: the base path's own
    record["calibration"] = {}
    for k, name in enumerate(FAMILIES):
        rows = fam == k
        a, b = fit_platt(z[rows], y[rows]) if bool(rows.any()) else (1.0, 0.0)
        forms.calibration[k].copy_(torch.tensor([a, b]))
        record["calibration"][name] = {"a": a, "b": b, "samples": int(rows.sum())}
    record["steps"] = step
    record["seconds"] = round(time.perf_counter() - t0, 1)
    return forms, record
