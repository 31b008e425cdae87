"""Curriculum training of the module grounder (paper §5.2) and the likelihood's calibration.

Scenario 1 → 6 in turn, each on a stream of *constrained* samples (:class:`~.data.Constraints`)
with Adam (lr 0.001, betas 0.9 / 0.999, the paper's settings). Every ``eval_every`` steps the model
is tested on fresh *unconstrained* samples of the current scenario; training moves on when the
moving average of that test error over the last ``window`` evaluations falls to ``threshold``
(the paper used 1e-5 with its own period; here the window of evaluations is what makes a small
threshold measurable), or after ``max_steps`` steps.

The loss is the cross-entropy of every Locate of every expression tree — the target, the place
reference and each nested reference — against the oracle's answer (:func:`~.data.resolve`): the
one cell, the null class when nothing fits (absent variants) or an even split over the matching
cells (ambiguous variants; a share ``negative_rate`` of the stream). Supervising the nested
Locates too (the paper supervises the action's output) makes each expression's Locate an
estimate of whether *it* resolved, which the likelihood needs.

Two terms keep the modules indifferent to what does not decide the answer. Ties (the ambiguous
variants) keep what the expression says and draw the unsaid attributes afresh
(``TrainConfig.tie_rate``), so a noun's Detect learns that an unstated size or colour is no
evidence. And :func:`kernel_invariance` (weight ``TrainConfig.invariance``) pulls each Shift
kernel's entries inside its relation's region towards their mean: whether a relation holds is the
same anywhere in the region, and the few ties that fall on any one offset cannot teach that alone.

After the curriculum, Platt scaling ``σ(a z + b)`` of the resolution feature ``z`` (see
:mod:`.likelihood`) is fitted, by the Brier score (:func:`fit_platt`), on fresh constrained
positive / absent / ambiguous worlds.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import torch
import torch.nn.functional as F

from ..vocabulary import vocabulary
from .data import Constraints, GridBuilder, Sample, generate_batch
from .executor import Grounder, batch_refs, structure
from .forms import scored
from .likelihood import log_q_dense, resolution_feature
from .semantics import region

__all__ = ["TrainConfig", "train", "collate", "tree_logits", "batch_loss", "accuracy", "predictions", "fit_platt",
           "calibration_features", "relation_regions", "kernel_invariance", "filter_groups", "filter_invariance"]


@dataclass
class TrainConfig:
    """The curriculum's settings: the scenarios in order, the seed, batch size, Adam's learning rate and
    betas, and when a scenario counts as learned (the moving error over fresh worlds below ``threshold``)."""
    scenarios: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    seed: int = 0
    batch: int = 64
    lr: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.999)
    eval_every: int = 20
    eval_samples: int = 200
    window: int = 10  # evaluations: the moving error is over 2,000 fresh worlds
    threshold: float = 1e-3
    # the last scenario keeps training past the threshold: it sharpens the Locates the likelihood reads
    min_steps: dict[int, int] = field(default_factory=lambda: {1: 300, 2: 300, 3: 1000, 4: 1000, 5: 1000, 6: 3000})
    max_steps: dict[int, int] = field(default_factory=lambda: {1: 2000, 2: 2000, 3: 12000, 4: 8000, 5: 8000, 6: 8000})
    negative_rate: float = 0.15
    # share of direction / distance relations drawn with a uniform target–reference distance, so that
    # the far offsets of the Shift kernels are trained as well as the near ones (data.generate)
    far_rate: float = 0.5
    # share of unmentioned attributes left out of training objects (data.generate). 0 for the shipped
    # weights: grid.py reads a left-out attribute as uniform over its words, which already keeps the
    # noun's score (issue 8's front-edge case: p(g) 0.02 → 0.91); > 0 trains on such scenes too
    missing_rate: float = 0.0
    # share of ambiguous negatives whose second referent has the unsaid attributes drawn afresh
    # (data.generate): a tie between a big and a small "yellow lemon" is still an even split, so the
    # noun's Detect learns to ignore attributes the instruction does not state
    tie_rate: float = 1.0
    # weight of the Shift kernels' invariance term (:func:`kernel_invariance`): a relation holds or not
    # anywhere in its region, so no offset inside it is better evidence than another
    invariance: float = 1.0
    # weight of the Detect filters' invariance term (:func:`filter_invariance`): a noun says nothing of
    # its colour, size or shape, an adjective nothing of the noun or of the other kinds of adjective
    filter_invariance: float = 1.0
    calibration_samples: int = 3000
    calibration_loss: str = "brier"  # Platt's fit (fit_platt): the Brier score, or "log" (logistic regression)
    threads: int = 1  # 1 beats 2 on shared cores: OpenMP threads spin when the other core is busy


# --- batches ---------------------------------------------------------------------------------------


def collate(samples: list[Sample], builder: GridBuilder, dense: bool = False) -> tuple:
    """Grids of the samples' worlds, and their expression trees grouped by structure."""
    worlds = [s.world for s in samples]
    x = builder(worlds) if dense else builder.sparse(worlds)
    groups: dict[tuple, dict] = {}
    for n, s in enumerate(samples):
        t = 0
        for step in s.program.steps:
            for ref in step.refs():
                g = groups.setdefault(structure(ref, builder.vocab), {"refs": [], "rows": [], "targets": [], "trees": []})
                g["refs"].append(ref)
                g["rows"].append(n)
                g["targets"].append(s.targets[t])
                g["trees"].append(t)
                t += 1
    return x, list(groups.values())


def tree_logits(grounder: Grounder, x: torch.Tensor, group: dict) -> list[torch.Tensor]:
    """Locate logits of every node of a group's trees (walk order), each ``(n, cells + 1)``."""
    rb = batch_refs(group["refs"], grounder.vocab)
    rows = torch.tensor(group["rows"])
    return grounder.resolve(rb, x.rows(rows) if hasattr(x, "rows") else x[rows])


def relation_regions(vocab, shape: tuple[int, int, int]) -> torch.Tensor:
    """Each preposition's region (:func:`~.semantics.region`) as a float mask shaped like its Shift
    kernel: ``(n_prepositions, 2W+1, 2H+1, 2L+1)``."""
    return torch.stack([region(name, shape, vocab) for name in vocab.preposition_names]).float()


def kernel_invariance(kernel: torch.Tensor, regions: torch.Tensor) -> torch.Tensor:
    r"""The Shift kernels' spread inside their relations' regions,

    .. math:: \sum_p \sum_{d \in R_p} \big(w_p[d] - \bar w_p\big)^2, \qquad
              \bar w_p = \frac{1}{|R_p|} \sum_{d \in R_p} w_p[d],

    with :math:`R_p` the offsets where preposition :math:`p` holds (``regions``, from
    :func:`relation_regions`). The oracle's answer depends only on whether an offset lies in the
    region, so every offset inside it should pass the same attention; the data pin that down only
    where ties fall (two referents at two offsets, an even split) — a handful per kernel entry — and
    the entries a positive sample no longer moves keep the noise of the path that trained them,
    which the Locate's scale turns into a confident choice between two equally good referents.
    Entries outside the region are left to the data."""
    n = regions.sum(dim=(1, 2, 3)).clamp(min=1)
    mean = (kernel * regions).sum(dim=(1, 2, 3)) / n
    dev = (kernel - mean.view(-1, 1, 1, 1)) * regions
    return (dev * dev).sum()


def filter_groups(vocab) -> tuple[torch.Tensor, torch.Tensor]:
    """The channel groups a Detect filter must weigh alike: ``(G, C)`` masks — every noun channel,
    then the channels of each adjective kind (colour, size, shape) — and ``(n_adjectives, G)``: which
    of them an adjective's filter is held to (all but its own kind's). A noun's filter is held to
    the adjective kinds (:func:`filter_invariance`)."""
    C, n = vocab.n_channels, len(vocab.nouns)
    kinds = sorted({a.kind for a in vocab.adjectives})
    masks = torch.zeros(1 + len(kinds), C)
    masks[0, :n] = 1.0
    for g, kind in enumerate(kinds, start=1):
        for a in vocab.words_of_kind(kind):
            masks[g, vocab.adjective_channel(a)] = 1.0
    held = torch.ones(len(vocab.adjectives), len(masks))
    for i, a in enumerate(vocab.adjectives):
        held[i, 1 + kinds.index(a.kind)] = 0.0
    return masks, held


def filter_invariance(nouns: torch.Tensor, adjectives: torch.Tensor, masks: torch.Tensor,
                      held: torch.Tensor) -> torch.Tensor:
    r"""The Detect filters' spread over channels whose values the oracle never reads,

    .. math:: \sum_{n} \sum_{k} \sum_{c \in G_k} (w_n[c] - \bar w_{n,k})^2
              + \sum_{a} \sum_{g \ne \kappa(a)} \sum_{c \in G_g} (w_a[c] - \bar w_{a,g})^2,

    for noun filters ``w_n`` over each adjective kind's channels ``G_k`` (colour, size, shape) and
    adjective filters ``w_a`` over the noun channels and the other kinds' (``masks``, ``held``:
    :func:`filter_groups`). "The lemon" is a lemon whatever its size, so a big and a small one
    are an even tie; the ties of the data teach that only statistically, and a filter that weighs
    "big" 0.04 above "small" already turns a tie into 0.6 / 0.4 through the Locate's scale."""
    def spread(w: torch.Tensor, use: torch.Tensor) -> torch.Tensor:  # w (F, C), use (F, G)
        n = masks.sum(1).clamp(min=1)  # (G,)
        mean = w @ masks.T / n  # (F, G)
        dev2 = (w * w) @ masks.T - n * mean * mean  # Σ_c∈G (w − mean)²
        return (dev2 * use).sum()

    noun_use = torch.ones(nouns.shape[0], masks.shape[0], dtype=nouns.dtype)
    noun_use[:, 0] = 0.0
    return spread(nouns, noun_use) + spread(adjectives, held.to(adjectives.dtype))


def _target_dist(sets: list[frozenset[int]], n_classes: int) -> torch.Tensor:
    t = torch.zeros(len(sets), n_classes)
    for i, s in enumerate(sets):
        if not s:
            t[i, -1] = 1.0
        else:
            for c in s:
                t[i, c] = 1.0 / len(s)
    return t


def batch_loss(grounder: Grounder, x: torch.Tensor, groups: list[dict]) -> torch.Tensor:
    """The cross-entropy of every Locate of a batch's programs against its target distribution over the cells
    and the null class, summed over the groups of one layout and averaged per node."""
    total, n = 0.0, 0
    for g in groups:
        logits = tree_logits(grounder, x, g)
        counted = scored(g["refs"][0], grounder.vocab)  # a place of the table is a region, not a referent
        for node, lg in enumerate(logits):
            if not counted[node]:
                continue
            t = _target_dist([tg[node] for tg in g["targets"]], lg.shape[1])
            total = total + -(t * F.log_softmax(lg, dim=1)).sum()
        n += len(g["refs"])
    return total / max(n, 1)


@torch.no_grad()
def predictions(grounder: Grounder, samples: list[Sample], builder: GridBuilder, chunk: int = 256):
    """Per sample, per top-level tree: (the predicted cell — the outermost Locate's most probable
    *cell*, as the paper predicts; the null class is the likelihood's business —, the expected cell
    set, ``log q`` of every node)."""
    out: list[list] = [[None] * len(s.targets) for s in samples]
    for start in range(0, len(samples), chunk):
        part = samples[start:start + chunk]
        x, groups = collate(part, builder)
        for g in groups:
            logits = tree_logits(grounder, x, g)
            pred = logits[0][:, :-1].argmax(dim=1)
            counted = scored(g["refs"][0], grounder.vocab)
            log_q = torch.stack([log_q_dense(lg) if ok else torch.zeros(lg.shape[0])
                                 for lg, ok in zip(logits, counted)], dim=1)
            for k, (row, tree) in enumerate(zip(g["rows"], g["trees"])):
                out[start + row][tree] = (int(pred[k]), g["targets"][k][0], log_q[k])
    return out


def accuracy(grounder: Grounder, samples: list[Sample], builder: GridBuilder) -> float:
    """Share of samples whose every top-level expression (target; for a place also the reference)
    is located in its one expected cell."""
    preds = predictions(grounder, samples, builder)
    ok = sum(all(len(exp) == 1 and p == next(iter(exp)) for p, exp, _ in trees) for trees in preds)
    return ok / max(len(samples), 1)


# --- calibration ------------------------------------------------------------------------------------


def calibration_features(grounder: Grounder, samples: list[Sample], builder: GridBuilder) -> tuple[torch.Tensor, torch.Tensor]:
    """``z`` (the likelihood's resolution feature) and the label *grounded* of each sample."""
    preds = predictions(grounder, samples, builder)
    z = torch.stack([resolution_feature(torch.cat([lq for _, _, lq in trees]).unsqueeze(0))[0] for trees in preds])
    y = torch.tensor([float(s.grounded) for s in samples])
    return z, y


def fit_platt(z: torch.Tensor, y: torch.Tensor, iters: int = 200, loss: str = "brier") -> tuple[float, float]:
    r"""Platt scaling :math:`p = \sigma(a z + b)` of ``y`` on ``z`` (two parameters), by L-BFGS; ``z``
    clipped to ±40.

    :param loss: ``"brier"`` (default) — the mean squared error :math:`\frac1n \sum (p_i - y_i)^2`, a
        proper scoring rule bounded per world — or ``"log"`` (logistic regression). The log loss is
        unbounded on a grounded world with a weakly resolved expression (small ``z``), so a few of
        them flatten the fitted slope: the ties (``z ≈ 0``) are then scored too high and the
        middle bins too low (on the shipped modules: ECE 0.021 with the log loss, 0.013 with
        the Brier score, 4,000 held-out worlds)."""
    if loss not in ("brier", "log"):
        raise ValueError(f"loss must be 'brier' or 'log', got {loss!r}")
    z = z.double().clamp(-40, 40)
    y = y.double()
    ab = torch.tensor([1.0, 0.0], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([ab], max_iter=iters, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        t = ab[0] * z + ab[1]
        if loss == "brier":
            out = ((torch.sigmoid(t) - y) ** 2).mean()
        else:  # a little weight decay keeps separable data finite
            out = F.binary_cross_entropy_with_logits(t, y) + 1e-4 * (ab ** 2).sum()
        out.backward()
        return out

    opt.step(closure)
    ab = ab.detach()
    return float(ab[0]), float(ab[1])


# --- the curriculum ------------------------------------------------------------------------------------


def train(config: TrainConfig, progress: bool = True, log: Callable[[str], None] | None = None) -> tuple[Grounder, dict]:
    """Run the curriculum; returns the trained grounder and the training record (learning curves,
    steps, seconds, calibration)."""
    from tqdm import tqdm

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    # the paper's grammar: a container is its cell column (its extent is a form past it, trained with
    # the forms' modules); the digest, and so the weights file, are those of the shipped vocabulary
    vocab = vocabulary().without_extents()
    grounder = Grounder(vocab, seed=config.seed)
    constraints = Constraints.draw(config.seed)
    builder = GridBuilder(grounder.spec, vocab)
    regions = relation_regions(vocab, grounder.spec.shape)
    masks, held = filter_groups(vocab)
    opt = torch.optim.Adam(grounder.parameters(), lr=config.lr, betas=config.betas)
    seeds = random.Random(config.seed)
    record: dict = {"config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
                    "scenarios": {}}
    total_steps = sum(config.max_steps.get(s, 2000) for s in config.scenarios)
    bar = tqdm(total=total_steps, disable=not progress, unit="step", dynamic_ncols=True)
    t0 = time.perf_counter()
    grounder.train()
    for scenario in config.scenarios:
        curve: list[tuple[int, float]] = []
        errors: list[float] = []
        ts = time.perf_counter()
        max_steps = config.max_steps.get(scenario, 2000)
        bar.set_description(f"scenario {scenario}")
        step = 0
        while step < max_steps:
            step += 1
            samples = generate_batch(scenario, config.batch, seeds.getrandbits(62), constraints,
                                     negative_rate=config.negative_rate, far_rate=config.far_rate,
                                     missing_rate=config.missing_rate, tie_rate=config.tie_rate, vocab=vocab)
            x, groups = collate(samples, builder)
            loss = batch_loss(grounder, x, groups)
            opt.zero_grad()
            total = loss
            if config.invariance:
                total = total + config.invariance * kernel_invariance(grounder.shifts.kernel, regions)
            if config.filter_invariance:
                total = total + config.filter_invariance * filter_invariance(
                    grounder.nouns.weight, grounder.adjectives.weight, masks, held)
            total.backward()
            opt.step()
            bar.update(1)
            if step % config.eval_every == 0:
                grounder.eval()
                test = generate_batch(scenario, config.eval_samples, seeds.getrandbits(62), None, vocab=vocab)
                err = 1.0 - accuracy(grounder, test, builder)
                grounder.train()
                errors.append(err)
                curve.append((step * config.batch, err))
                avg = sum(errors[-config.window:]) / len(errors[-config.window:])
                lv = float(loss.detach())
                bar.set_postfix(scenario=scenario, loss=f"{lv:.3f}", err=f"{err:.3f}", avg=f"{avg:.4f}")
                if log:
                    log(f"scenario {scenario} step {step} loss {lv:.4f} test error {err:.4f} moving {avg:.4f}")
                if len(errors) >= config.window and avg <= config.threshold and step >= config.min_steps.get(scenario, 0):
                    break
        # early stopping: drop the steps not run from the total, so the bar counts the steps actually
        # run and its ETA covers only the scenarios still to come (an upper bound: they may stop early)
        bar.total -= max_steps - step
        bar.refresh()
        record["scenarios"][str(scenario)] = {"steps": step, "samples": step * config.batch,
                                              "seconds": round(time.perf_counter() - ts, 1), "curve": curve,
                                              "final_moving_error": sum(errors[-config.window:]) / max(len(errors[-config.window:]), 1)}
    bar.close()
    grounder.eval()
    # Platt scaling on fresh constrained worlds: half positive, a quarter absent, a quarter ambiguous
    tc = time.perf_counter()
    cal = generate_batch(6, config.calibration_samples, seeds.getrandbits(62), constraints, negative_rate=0.5,
                         missing_rate=config.missing_rate, vocab=vocab)
    z, y = calibration_features(grounder, cal, builder)
    a, b = fit_platt(z, y, loss=config.calibration_loss)
    grounder.calibration.copy_(torch.tensor([a, b]))
    grounder.vocab = vocabulary()  # trained: it reads instructions with the shipped vocabulary
    record["calibration"] = {"a": a, "b": b, "samples": len(cal), "seconds": round(time.perf_counter() - tc, 1)}
    record["seconds"] = round(time.perf_counter() - t0, 1)
    grounder.constraints = constraints  # type: ignore[attr-defined]
    if log:
        log(f"done in {record['seconds']} s; Platt a={a:.4f} b={b:.4f}")
    return grounder, record


def mean(xs) -> float:
    xs = list(xs)
    return sum(xs) / len(xs) if xs else math.nan
