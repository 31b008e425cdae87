"""Training the :class:`~.forms.Forms` modules on the form scenarios (:mod:`.forms_data`).

The base grounder (Detect / Shift / Locate and its calibration) is loaded and frozen; only the
forms' parameters learn. First the Select module is pre-trained on candidate maps — the soft
ranks are slow to find end to end (:func:`pretrain_select`). Then each step draws a batch from every form scenario (constrained worlds,
a share ``negative_rate`` absent), and the loss is the cross-entropy of every Locate of every
expression tree against the oracle's answer (as :func:`~.train.batch_loss`: the one cell, the null
class, or an even split over tied cells), plus the binary cross-entropy of each place's region map
against :func:`~.semantics.table_place` over the table's columns and of each part's kernel (a whole
of attention 1 seen through it, :func:`part_loss`) against :func:`~.semantics.part_region`. Adam with a cosine decay of
the learning rate; every ``eval_every`` steps
the accuracy on fresh *unconstrained* worlds of each scenario is recorded, and training stops when
every scenario's moving accuracy reaches ``target`` (after ``min_steps``) or at ``max_steps``.
Last, the likelihood's Platt scaling for programs with forms is fitted on fresh constrained form
worlds, half of them absent (:func:`~.train.fit_platt`).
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
from .forms import PART_WORDS, PLACE_WORDS, Forms
from .forms_data import FORM_SCENARIOS, generate_form_batch
from .semantics import part_region, select, table_place
from .train import accuracy, batch_loss, calibration_features, collate, fit_platt

__all__ = ["FormsConfig", "train_forms", "region_targets", "part_targets", "part_loss", "pretrain_parts",
           "pretrain_select"]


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
    """``(len(PART_WORDS), 3, 3, 2L − 1)``: 1 at the offsets ``d`` (index ``d + (1, 1, L − 1)``) that
    lie in each part of a whole (:func:`~.semantics.part_region`)."""
    out = torch.zeros(len(PART_WORDS), 3, 3, 2 * layers - 1)
    for k, w in enumerate(PART_WORDS):
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in range(-layers + 1, layers):
                    out[k, dx + 1, dy + 1, dz + layers - 1] = float(part_region(w, (dx, dy, dz)))
    return out


def part_loss(forms: Forms, targets: torch.Tensor) -> torch.Tensor:
    """The part module's region loss: the binary cross-entropy of a whole of attention 1 seen
    through each part's kernel, ``σ(b_w + 10 K_w[d])``, against ``targets`` (:func:`part_targets`),
    plus that of the offsets outside the kernel (``σ(b_w)``, never a part)."""
    logits = forms.part_bias.view(-1, 1, 1, 1) + 10.0 * forms.part_kernels
    inside = F.binary_cross_entropy_with_logits(logits, targets)
    outside = F.binary_cross_entropy_with_logits(forms.part_bias, torch.zeros_like(forms.part_bias))
    return inside + outside


def pretrain_parts(forms: Forms, steps: int, lr: float = 5e-2) -> list[float]:
    """Fit the part kernels to :func:`part_loss` alone (the end-to-end steps keep the term)."""
    targets = part_targets(forms.shape[2])
    opt = torch.optim.Adam([forms.part_kernels, forms.part_bias], lr=lr)
    losses = []
    for _ in range(steps):
        loss = part_loss(forms, targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses


def _select_batch(rng: random.Random, B: int, shape, vocab, words) -> tuple:
    """Candidate maps for :func:`pretrain_select`: 2–5 candidates (amplitude 0.9–1.4, as Detect
    gives a match) and weak cells (≤ 0.35), a superlative, a rank, a reference map, a ``big`` map;
    the target is :func:`~.semantics.select`'s one cell (drawn again until there is one)."""
    W, H, L = shape
    n = W * H * L
    flat = lambda c: (c[0] * H + c[1]) * L + c[2]  # noqa: E731 - GridSpec.flat_index
    a, ref, big = torch.zeros(B, n), torch.zeros(B, n), torch.zeros(B, n)
    word, rank, kinds, tgt, has_ref = [], [], [], torch.zeros(B, n + 1), []
    for b in range(B):
        while True:
            w = rng.choice(words)
            kind = vocab.superlative(w).kind
            k = rng.randint(2, 5) if kind != "size" else rng.randint(2, 3)
            cells: set = set()
            while len(cells) < k:
                z = rng.choice((0, 0, 0, 1)) if w in ("topmost", "bottommost") else 0
                cells.add((rng.randrange(W), rng.randrange(H), z))
            r = rng.choice([1, 1, 2] + list(range(1, k + 1))) if kind in ("axis", "distance") else 1
            rc = (rng.randrange(W), rng.randrange(H), 0) if kind == "distance" and rng.random() < 0.8 else None
            if rc in cells:
                continue
            bigs = set(rng.sample(sorted(cells), rng.randint(1, k - 1))) if kind == "size" else set()
            picked = select(w, r, cells, vocab, rc, bigs)
            if len(picked) == 1:
                break
        for c in cells:
            a[b, flat(c)] = rng.uniform(0.9, 1.4)
            big[b, flat(c)] = rng.uniform(0.8, 1.2) if c in bigs else rng.uniform(0.0, 0.2)
        for _ in range(rng.randint(0, 3)):
            a[b, rng.randrange(n)] += rng.uniform(0.0, 0.35)
        if rc is not None:
            ref[b, flat(rc)] = rng.uniform(1.5, 2.0)
        word.append(vocab.superlative_names.index(w))
        rank.append(r)
        kinds.append(kind)
        has_ref.append(rc is not None)
        tgt[b, flat(next(iter(picked)))] = 1.0
    return a, ref, big, torch.tensor(word), torch.tensor(rank), kinds, has_ref, tgt


def pretrain_select(forms: Forms, steps: int, seed: int, locate_scale: float, null_logit: float,
                    batch: int = 64, lr: float = 5e-3) -> list[float]:
    """Pre-train :meth:`~.forms.Forms.select` (axes, ordinals, closest / farthest, biggest /
    smallest) on candidate maps (:func:`_select_batch`), read through a Locate with the base
    grounder's scale and null logit; returns the loss per step. The end-to-end training follows."""
    rng = random.Random(seed)
    words = [w for w in forms.vocab.superlative_names if forms.vocab.superlative(w).kind != "middle"]
    params = [forms.cand, forms.directions, forms.metric, forms.key_scale, forms.rank_gate]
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


def train_forms(grounder: Grounder, config: FormsConfig, log: Callable[[str], None] | None = None) -> tuple[Forms, dict]:
    """Train the forms on top of the frozen ``grounder``; returns the modules and the record."""
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    forms = Forms(grounder.vocab, grounder.shape, seed=config.seed)
    grounder.use_forms(forms)
    for p in grounder.parameters():
        p.requires_grad_(False)
    constraints = getattr(grounder, "constraints", None)
    builder = GridBuilder(grounder.spec, grounder.vocab)
    regions = region_targets(grounder.shape, grounder.vocab)
    parts = part_targets(grounder.shape[2])
    t0 = time.perf_counter()
    pre_parts = pretrain_parts(forms, config.part_pretrain_steps)
    if log and pre_parts:
        log(f"part pre-training: {len(pre_parts)} steps, loss {pre_parts[0]:.3f} -> {pre_parts[-1]:.4f}")
    pre = pretrain_select(forms, config.pretrain_steps, config.seed, float(grounder.locate.scale),
                          float(grounder.locate.null_logit))
    if log and pre:
        log(f"select pre-training: {len(pre)} steps, loss {pre[0]:.3f} -> {sum(pre[-20:]) / len(pre[-20:]):.4f}")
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
    step = 0
    for step in range(1, config.max_steps + 1):
        forms.train()
        loss = 0.0
        for name in FORM_SCENARIOS:
            data = generate_form_batch(name, config.batch, seeds.getrandbits(62), constraints, config.negative_rate)
            x, groups = collate(data, builder)
            loss = loss + batch_loss(grounder, x, groups)
        loss = loss / len(FORM_SCENARIOS) + F.binary_cross_entropy_with_logits(forms.regions, regions) \
            + part_loss(forms, parts)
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
    # Platt scaling of programs with forms, on fresh constrained worlds: half positive, half absent
    cal = [s for name in FORM_SCENARIOS
           for s in generate_form_batch(name, config.calibration_samples, seeds.getrandbits(62), constraints, 0.5)]
    z, y = calibration_features(grounder, cal, builder)
    a, b = fit_platt(z, y)
    forms.calibration.copy_(torch.tensor([a, b]))
    record["calibration"] = {"a": a, "b": b, "samples": len(cal)}
    record["steps"] = step
    record["seconds"] = round(time.perf_counter() - t0, 1)
    return forms, record
