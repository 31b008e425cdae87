"""Training the :class:`~.forms.Forms` modules on the form scenarios (:mod:`.forms_data`).

The base grounder (Detect / Shift / Locate and its calibration) is loaded and frozen; only the
forms' parameters learn. First the Select module is pre-trained on candidate maps — the soft
ranks are slow to find end to end (:func:`pretrain_select`). Then each step draws a batch from every form scenario (constrained worlds,
a share ``negative_rate`` absent), and the loss is the cross-entropy of every Locate of every
expression tree against the oracle's answer (as :func:`~.train.batch_loss`: the one cell, the null
class, or an even split over tied cells), plus the binary cross-entropy of each place's region map
against :func:`~.semantics.table_place` over the table's columns. Adam with a cosine decay of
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
from .forms import PLACE_WORDS, Forms
from .forms_data import FORM_SCENARIOS, generate_form_batch
from .semantics import select, table_place
from .train import accuracy, batch_loss, calibration_features, collate, fit_platt

__all__ = ["FormsConfig", "train_forms", "region_targets", "pretrain_select"]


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
    t0 = time.perf_counter()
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
    step = 0
    for step in range(1, config.max_steps + 1):
        forms.train()
        loss = 0.0
        for name in FORM_SCENARIOS:
            data = generate_form_batch(name, config.batch, seeds.getrandbits(62), constraints, config.negative_rate)
            x, groups = collate(data, builder)
            loss = loss + batch_loss(grounder, x, groups)
        loss = loss / len(FORM_SCENARIOS) + F.binary_cross_entropy_with_logits(forms.regions, regions)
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
