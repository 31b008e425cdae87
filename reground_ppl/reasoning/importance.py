r"""Approximate inference: self-normalised importance sampling, vectorised.

Where :math:`N_c = \prod_j K_j` is beyond enumeration (many anchors, large K, or the whole
vocabulary), draw :math:`S` configurations from a proposal :math:`q(c) = \prod_j q_j(l_j)` —
independent per anchor, so sampling is one ``torch.multinomial`` per chunk — evaluate the batched
likelihood on all of them at once (in chunks), and weight

.. math::

    \log w_s = \log p(g \mid c_s, i) + \log p(c_s) - \log q(c_s), \qquad
    \tilde w_s = w_s / \textstyle\sum_t w_t .

Estimates: :math:`\hat p(l_a = l \mid g, i) = \sum_s \tilde w_s [c_{s,a} = l]`;
:math:`\log \hat p(g \mid i) = \operatorname{logsumexp}_s \log w_s - \log S` (unbiased for
:math:`p(g \mid i)` itself); the MAP estimate is the sample of highest log joint. Diagnostics: the
effective sample size :math:`\mathrm{ESS} = (\sum_s w_s)^2 / \sum_s w_s^2` and the Pareto
:math:`\hat k` of the weights' upper tail (PSIS; Vehtari et al.): :math:`\hat k > 0.7` means the
estimates are unreliable. A ``warning`` is set when ESS < :data:`ESS_WARN` or :math:`\hat k > 0.7`.

Proposals (all put mass wherever the target does, so the estimator is consistent):

(a) :func:`prior_proposal` — :math:`q_j = p_j`, the perception; the weights are the likelihood.

(b) :func:`instruction_proposal` — raises the candidates the instruction names. For each noun
    :math:`n` named in the program, a mass :math:`\alpha` is moved onto :math:`n`, shared among the
    anchors that have it as a candidate in proportion to their prior :math:`p_j(n)`:
    :math:`q_j = (1-\alpha_j)\,\tilde p_j + \sum_n \alpha\,\frac{p_j(n)}{\sum_i p_i(n)}\,\delta_n`,
    :math:`\alpha_j` the sum of anchor :math:`j`'s shares, :math:`\tilde p_j = p_j^{1/T}/Z` the
    (optionally tempered) prior. Sharing :math:`\alpha` keeps the expected number of anchors
    labelled :math:`n` near what uniqueness wants (about one), and anchors naming nothing keep
    their prior (the likelihood barely depends on them).

(c) :func:`vocabulary_proposal` — labels beyond the top-K: the target becomes the full-vocabulary
    model (:meth:`Candidates.full_vocabulary`: every one of the 127 categories, the scene's
    remainder mass :math:`1 - \sum_\text{listed}` spread over the unlisted ones) and
    :math:`q_j = (1-\varepsilon_j)\,p_j^{\text{top-}K} + \varepsilon_j\,u_j` — the top-K prior
    mixed with :math:`u_j`, the target's own distribution beyond the top-K, at
    :math:`\varepsilon_j = \max(\varepsilon, p_j(\text{beyond top-}K))` (so the prior part of the
    weights stays near 1: a fixed uniform :math:`\varepsilon` makes the per-anchor weight ratios
    multiply up over :math:`N` anchors and the ESS collapse) — then the named nouns raised as in
    (b), which is what finds a named label that no anchor lists.

**Bounded memory.** Nothing per sample is kept: the weights go into running sums in log space —
:math:`\sum_s w_s`, :math:`\sum_s w_s^2` and, per (anchor, candidate), :math:`\sum_s w_s [c_{s,a}=l]`
and :math:`\sum_s w_s^2 [c_{s,a}=l]` — and the :math:`\hat k` fit keeps only the largest
:math:`\lceil 3\sqrt{S}\rceil + 1` log-weights. Memory is one chunk plus :math:`O(NK + \sqrt S)`,
whatever :math:`S` (tested equal to the all-samples computation). Requests beyond
:data:`~.limits.MAX_SAMPLES` are refused before any work; long runs show a progress bar on a
terminal (:mod:`tqdm`, stderr).

**A stated accuracy** (``target_error``). The Monte Carlo standard error of a self-normalised
marginal :math:`\hat p_{al} = \sum_s \tilde w_s I_s`, :math:`I_s = [c_{s,a} = l]`, is by the delta
method

.. math::

    \widehat{\mathrm{se}}(\hat p_{al})^2 = \sum_s \tilde w_s^2 (I_s - \hat p_{al})^2
        = \frac{(1 - 2\hat p_{al}) \sum_s w_s^2 I_s + \hat p_{al}^2 \sum_s w_s^2}{(\sum_s w_s)^2},

computed from the running sums. With a target :math:`\varepsilon`, samples are drawn in rounds
(:data:`FIRST_ROUND`, then doubling the total) until :math:`\max_{a,l} \widehat{\mathrm{se}} \le
\varepsilon` (and ESS ≥ :data:`ESS_WARN`, so the error estimate itself is trusted) or the sample
budget is spent; the achieved error is reported (``Posterior.extra["mc_error"]``) and a warning set
when the target was not reached.

Everything is seeded (a ``torch.Generator``); the same seed, sizes and chunk give the same numbers.
:func:`pyro_importance` computes the same weights through Pyro's
``pyro.infer.importance.vectorized_importance_weights`` (with a guide that samples the proposal),
as a cross-check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pyro
import pyro.distributions as dist
import torch
from pyro.infer.importance import vectorized_importance_weights
from pyro.ops.stats import fit_generalized_pareto

from ..anchoring.scene import Scene
from ..errors import Errors, InferenceError
from ..language.program import Program
from .limits import (DEFAULT_SAMPLES, MAX_SAMPLES, MAX_SEED, PROPOSALS, TARGET_MAX_SAMPLES, check_int,
                     progress_bar, threads)
from .answer import program_nouns  # noqa: F401 (re-exported; torch-free)
from .model import DEFAULT_CHUNK, Candidates, LogLikelihood, chunked, label_model, site_name
from .posterior import Posterior, ReferentPattern, WeightedSum

__all__ = [
    "Proposal",
    "prior_proposal",
    "instruction_proposal",
    "vocabulary_proposal",
    "make_proposal",
    "program_nouns",
    "importance_posterior",
    "pyro_importance",
    "pareto_k",
    "effective_sample_size",
    "PROPOSALS",
    "DEFAULT_SAMPLES",
    "ESS_WARN",
    "MAX_SAMPLES",
    "FIRST_ROUND",
    "marginal_errors",
    "pareto_k_of_tail",
    "check_target_error",
]

FIRST_ROUND = 4096  # a target-accuracy run's first round of samples
ESS_WARN = 100.0  # below this the marginals' standard error can exceed 0.05
K_HAT_WARN = 0.7


@dataclass(frozen=True)
class Proposal:
    """A product proposal over ``target``'s candidates: ``log_q[j, k]`` = log q_j(k)."""

    name: str
    target: Candidates
    log_q: torch.Tensor  # (N, K_max) float64, -inf at the padding

    def log_q_of(self, idx: torch.Tensor) -> torch.Tensor:
        """The proposal's log-probability of each configuration of ``idx`` ``(S, N)``."""
        return self.log_q.reshape(-1)[self.target.flat(idx)].sum(1)


def prior_proposal(target: Candidates) -> Proposal:
    """Proposal (a), the prior itself: :math:`q = p(c)`."""
    return Proposal("prior", target, target.log_prior.clone())


def _boost(target: Candidates, base: torch.Tensor, nouns: set[str], weight: float) -> torch.Tensor:
    """``base`` with mass ``weight`` per named noun moved onto it, shared across the anchors in
    proportion to their prior probability of that noun."""
    prior = target.prior
    named = target.named_mask(nouns) & (prior > 0)
    share = {n: sum(float(prior[j, k]) for j, row in enumerate(target.labels) for k, name in enumerate(row)
                    if name == n and bool(named[j, k])) for n in nouns}
    q = base.clone()
    for j, row in enumerate(target.labels):
        boost = torch.zeros(target.k_max, dtype=torch.float64)
        for k, name in enumerate(row):
            if bool(named[j, k]):
                boost[k] = weight * float(prior[j, k]) / share[name]
        alpha = float(boost.sum())
        if alpha == 0.0:
            continue
        if alpha > weight:  # several named candidates on one anchor: keep the base's share
            boost *= weight / alpha
            alpha = weight
        q[j] = (1.0 - alpha) * base[j] + boost
    return q


def instruction_proposal(target: Candidates, nouns: set[str], weight: float = 0.5,
                         temperature: float = 1.0) -> Proposal:
    r"""Proposal (b): the prior with the candidates named in the instruction raised (see the module docs).

    :param weight: :math:`\alpha \in [0, 1)`, the mass moved to the candidates of one named noun.
    :param temperature: :math:`T \ge 1` flattens the prior part of the anchors that get a boost."""
    if not 0.0 <= weight < 1.0 or temperature <= 0:
        raise InferenceError(Errors.I009.format())
    prior = target.prior
    base = prior.clone()
    if temperature != 1.0:
        named = (target.named_mask(nouns) & (prior > 0)).any(1)
        tempered = prior ** (1.0 / temperature)
        tempered = tempered / tempered.sum(1, keepdim=True)
        base[named] = tempered[named]
    return Proposal("instruction", target, _boost(target, base, nouns, weight).log())


def vocabulary_proposal(scene: Scene, k: int, nouns: set[str] = frozenset(), epsilon: float = 0.05,
                        weight: float = 0.5) -> Proposal:
    """Proposal (c), over the full vocabulary (see the module docs): the top-K prior mixed with the
    target's own distribution beyond the top-K, then the named nouns raised as in (b)."""
    if not 0.0 <= epsilon < 1.0 or not 0.0 <= weight < 1.0:
        raise InferenceError(Errors.I010.format())
    target = Candidates.full_vocabulary(scene)
    top = Candidates.from_scene(scene, k)
    prior = target.prior
    base = torch.zeros_like(prior)
    position = {name: i for i, name in enumerate(target.labels[0])} if target.n_anchors else {}
    for j, row in enumerate(top.labels):
        in_top = torch.zeros(target.k_max, dtype=torch.bool)
        for kk, name in enumerate(row):
            base[j, position[name]] = float(top.prior[j, kk])
            in_top[position[name]] = True
        beyond = prior[j].masked_fill(in_top, 0.0)
        mass = float(beyond.sum())
        if mass > 0:
            eps = max(epsilon, mass)
            base[j] = (1.0 - eps) * base[j] + eps * beyond / mass
    return Proposal("vocabulary", target, _boost(target, base, set(nouns), weight).log())


def make_proposal(name: str, scene: Scene, program: Program | None, k: int, cands: Candidates | None = None,
                  **options) -> Proposal:
    """The proposal called ``name`` (one of :data:`PROPOSALS`) for ``scene`` at top-``k``."""
    if name not in PROPOSALS:
        raise InferenceError(Errors.I011.format(choices=', '.join(PROPOSALS), name=name))
    if name == "vocabulary":
        return vocabulary_proposal(scene, k, program_nouns(program) if program is not None else set(), **options)
    cands = cands if cands is not None else Candidates.from_scene(scene, k)
    if name == "prior":
        return prior_proposal(cands)
    return instruction_proposal(cands, program_nouns(program) if program is not None else set(), **options)


def effective_sample_size(log_w: torch.Tensor) -> float:
    """:math:`(\\sum w)^2 / \\sum w^2`, computed in log space."""
    finite = log_w[log_w > -math.inf]
    if finite.numel() == 0:
        return 0.0
    return float(torch.exp(2 * torch.logsumexp(finite, 0) - torch.logsumexp(2 * finite, 0)))


def pareto_k(log_w: torch.Tensor) -> float | None:
    """PSIS :math:`\\hat k`: a generalized Pareto fit (``pyro.ops.stats.fit_generalized_pareto``)
    to the weights above the :math:`M = \\lceil\\min(0.2 S, 3\\sqrt S)\\rceil`-th largest. ``None``
    when the tail is not continuous enough for the fit: fewer than 10 distinct values, or (values
    within 1 % of each other taken as one) fewer than 10 groups or a group holding over a tenth
    of the tail. In a finite configuration space with a concentrated posterior the tail is made of
    the same few configurations drawn again, and the fit then returns nonsense (k ≫ 1 at a healthy
    ESS); the ESS is the diagnostic there."""
    s = log_w.numel()
    m = _tail_size(s)
    if m < 10 or s <= m:
        return None
    return pareto_k_of_tail(torch.topk(log_w.to(torch.float64), m + 1).values, s)


def _tail_size(s: int) -> int:
    return int(math.ceil(min(0.2 * s, 3.0 * math.sqrt(s))))


def pareto_k_of_tail(top: torch.Tensor, s: int) -> float | None:
    """:func:`pareto_k` from the ``M + 1`` largest of ``s`` log-weights (any order): all the fit
    needs, so a streaming run keeps only those."""
    m = _tail_size(s)
    if m < 10 or s <= m or top.numel() < m + 1:
        return None
    top = torch.sort(top.to(torch.float64), descending=True).values[: m + 1]
    lw = torch.flip(top - top[0], [0])  # ascending, the largest at 0
    cutoff = float(lw[0])
    if cutoff == -math.inf:
        cutoff = math.log(1e-300)
    exceed = torch.exp(lw[1:]) - math.exp(cutoff)
    if int((exceed > 1e-12).sum()) < 10 or torch.unique(exceed).numel() < 10:
        return None
    # a finite configuration space makes the tail a few repeated values (the same configurations
    # drawn again); fitted to such clumps the GPD returns nonsense (k >> 1 at a healthy ESS)
    _, counts = torch.unique(torch.round(torch.log(exceed.clamp_min(1e-300)) * 100), return_counts=True)
    if counts.numel() < 10 or int(counts.max()) > 0.1 * m:
        return None
    try:
        k, _ = fit_generalized_pareto(exceed)
    except (ZeroDivisionError, ValueError, RuntimeError):
        return None
    return float(k) if math.isfinite(k) else None


class _Moments:
    """Running sums of :math:`w`, :math:`w^2` overall and per (anchor, candidate), in log space
    with a running maximum (the same streaming log-sum-exp as :class:`~.posterior.WeightedSum`),
    and the largest log-weights for :math:`\\hat k`."""

    def __init__(self, target: Candidates, keep: int) -> None:
        self.target = target
        self.shift = -math.inf
        self.s1 = torch.zeros((), dtype=torch.float64)
        self.s2 = torch.zeros((), dtype=torch.float64)
        size = target.n_anchors * target.k_max
        self.per1 = torch.zeros(size, dtype=torch.float64)
        self.per2 = torch.zeros(size, dtype=torch.float64)
        self.keep = keep
        self.top = torch.empty(0, dtype=torch.float64)
        self.count = 0

    def add(self, idx: torch.Tensor, log_w: torch.Tensor) -> None:
        self.count += log_w.numel()
        both = torch.cat([self.top, log_w])
        self.top = torch.topk(both, min(self.keep, both.numel())).values if both.numel() > self.keep else both
        m = float(log_w.max()) if log_w.numel() else -math.inf
        if m == -math.inf:
            return
        new = max(self.shift, m)
        if self.shift != -math.inf and new > self.shift:
            a = math.exp(self.shift - new)
            self.s1 *= a
            self.per1 *= a
            self.s2 *= a * a
            self.per2 *= a * a
        self.shift = new
        w = torch.exp(log_w - new)
        w2 = w * w
        self.s1 += w.sum()
        self.s2 += w2.sum()
        n = self.target.n_anchors
        if n:
            flat = self.target.flat(idx).reshape(-1)
            self.per1.index_add_(0, flat, w.unsqueeze(1).expand(-1, n).reshape(-1))
            self.per2.index_add_(0, flat, w2.unsqueeze(1).expand(-1, n).reshape(-1))

    def ess(self) -> float:
        return float(self.s1 * self.s1 / self.s2) if float(self.s2) > 0 else 0.0

    def errors(self) -> torch.Tensor:
        """``(N, K_max)`` Monte Carlo standard errors of the marginals (module docs)."""
        return marginal_errors(self.per1, self.per2, self.s1, self.s2).reshape(self.target.n_anchors, self.target.k_max)


def marginal_errors(per1: torch.Tensor, per2: torch.Tensor, s1: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
    r"""Delta-method standard errors of self-normalised marginals from the four sums (module docs):
    :math:`\sqrt{((1 - 2\hat p)\sum w^2 I + \hat p^2 \sum w^2)} / \sum w`, :math:`\hat p = \sum w I / \sum w`."""
    if float(s1) <= 0:
        return torch.full_like(per1, math.nan)
    p = per1 / s1
    var = ((1.0 - 2.0 * p) * per2 + p * p * s2) / (s1 * s1)
    return var.clamp_min(0.0).sqrt()


def check_target_error(target_error: float | None) -> float | None:
    """``target_error`` as a float in (0, 0.5), or None; anything else is an
    :class:`~reground_ppl.errors.InferenceError`."""
    if target_error is None:
        return None
    if isinstance(target_error, bool) or not isinstance(target_error, (int, float)) \
            or not math.isfinite(target_error) or not 0.0 < target_error < 0.5:
        raise InferenceError(Errors.I012.format(value=target_error))
    return float(target_error)


def importance_posterior(proposal: Proposal, loglik: LogLikelihood, samples: int | None = DEFAULT_SAMPLES,
                         seed: int = 0, chunk: int = DEFAULT_CHUNK, nouns: set[str] | None = None,
                         target_error: float | None = None, progress: bool | None = None,
                         n_threads: int | None = None) -> Posterior:
    """Self-normalised importance sampling of the label posterior over ``proposal.target``.

    All ``samples`` configurations go through the batched likelihood, ``chunk`` at a time; only
    running sums are kept (module docs), so memory is bounded whatever ``samples``.

    :param samples: the number of samples (default :data:`~.limits.DEFAULT_SAMPLES`), or with
        ``target_error`` the most to draw (default :data:`~.limits.TARGET_MAX_SAMPLES`); at most
        :data:`~.limits.MAX_SAMPLES`.
    :param seed: any integer in :math:`[0, 2^{64} - 1]`.
    :param target_error: draw in rounds until the largest marginal's Monte Carlo standard error
        is at most this (module docs); ``None``: exactly ``samples``.
    :param progress: a progress bar on stderr (default: on a terminal, for ≥ 2²⁰ samples).
    :param n_threads: torch threads for the run (default :func:`~.limits.threads`' rule).
    :raises InferenceError: a size past its limit (before any work), or no sample with weight.
    """
    target_error = check_target_error(target_error)
    if samples is None:
        samples = TARGET_MAX_SAMPLES if target_error is not None else DEFAULT_SAMPLES
    samples = check_int("samples", samples, 1, MAX_SAMPLES)
    seed = check_int("seed", seed, 0, MAX_SEED)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InferenceError(Errors.I013.format(value=chunk))
    with threads(n_threads):
        return _importance(proposal, loglik, samples, seed, chunk, nouns, target_error, progress)


def _importance(proposal, loglik, samples, seed, chunk, nouns, target_error, progress) -> Posterior:
    target = proposal.target
    q = proposal.log_q.exp()
    gen = torch.Generator().manual_seed(int(seed))
    ll = chunked(loglik, chunk)
    acc = WeightedSum(target, ReferentPattern(target, nouns) if nouns else None)
    mom = _Moments(target, _tail_size(samples) + 1)
    if target_error is None:
        rounds = [samples]
    else:  # FIRST_ROUND, then double the total, until the budget
        rounds, total = [], 0
        while total < samples:
            r = min(samples - total, max(FIRST_ROUND, total))
            rounds.append(r)
            total += r
    bar = progress_bar(samples, progress, "samples")
    drawn = done = 0
    error = math.nan
    try:
        for size in rounds:
            for start in range(0, size, chunk):
                b = min(chunk, size - start)
                if target.n_anchors:
                    idx = torch.multinomial(q, b, replacement=True, generator=gen).T.contiguous()
                else:
                    idx = torch.zeros(b, 0, dtype=torch.long)
                log_joint = ll(target.to_nouns(idx)) + target.log_prior_of(idx)
                log_w = log_joint - proposal.log_q_of(idx)
                acc.add(idx, log_w, score=log_joint)
                mom.add(idx, log_w)
                if bar is not None:
                    bar.update(b)
            drawn += size
            done += 1
            if float(mom.s1) > 0 and target.n_anchors:
                error = float(torch.nan_to_num(mom.errors(), nan=0.0).max())
            elif float(mom.s1) > 0:
                error = 0.0
            if target_error is not None and error <= target_error and mom.ess() >= ESS_WARN:
                break
    finally:
        if bar is not None:
            bar.close()
    if acc.log_total == -math.inf:
        raise InferenceError(Errors.I014.format(drawn=drawn))
    log_z = acc.log_total - math.log(drawn)
    ess = mom.ess()
    k_hat = pareto_k_of_tail(mom.top, drawn)
    warnings = []
    if ess < ESS_WARN:
        warnings.append(f"low effective sample size {ess:.1f} of {drawn}")
    if k_hat is not None and k_hat > K_HAT_WARN:
        warnings.append(f"Pareto k-hat {k_hat:.2f} > {K_HAT_WARN}: weights heavy-tailed")
    if target_error is not None and not error <= target_error:
        warnings.append(f"Monte Carlo error {error:.4f} above the target {target_error} after {drawn:,} samples")
    marginals = acc.marginals()
    map_index, map_score = refine_map(target, ll, acc.best_index, acc.best_score, marginals)
    return Posterior(target, marginals, map_index, map_score, log_z, "importance",
                     samples=drawn, ess=ess, pareto_k=k_hat,
                     warning="; ".join(warnings) + "; increase --samples" if warnings else None,
                     referent_probability=acc.pattern_probability(map_index),
                     extra={"proposal": proposal.name, "mc_error": error, "target_error": target_error,
                            "rounds": done})


def refine_map(target, loglik: LogLikelihood, best_index: torch.Tensor, best_score: float,
               marginals: torch.Tensor, max_sweeps: int | None = None) -> tuple[torch.Tensor, float]:
    """The joint MAP estimate of an importance run: the better of the best sample and the
    marginal mode, improved by greedy single-anchor moves (iterated conditional modes).

    In a large scene the best *sample* is a poor MAP estimate — each of 200 unrelated anchors is
    drawn from its prior, so the best of 10⁴ samples still carries dozens of minority labels, each
    a spurious "relabelled". Every move here is scored exactly,
    ``log p(g | c, i) + log p(c)``, all single-label changes of the current configuration
    in one batched call; the result scores at least as well as the best sample."""
    n = target.n_anchors
    if n == 0:
        return best_index, best_score
    mode = torch.argmax(marginals, dim=1)
    starts = torch.stack([best_index, mode])
    scores = loglik(target.to_nouns(starts)) + target.log_prior_of(starts)
    current, score = (starts[1], float(scores[1])) if float(scores[1]) > best_score else (best_index, best_score)
    sizes = target.sizes
    moves = [(j, k) for j in range(n) for k in range(sizes[j])]
    for _ in range(max_sweeps or 2 * n):
        cand = current.repeat(len(moves), 1)
        for row, (j, k) in enumerate(moves):
            cand[row, j] = k
        s = loglik(target.to_nouns(cand)) + target.log_prior_of(cand)
        best = int(torch.argmax(s))
        if not float(s[best]) > score + 1e-9:
            break
        current, score = cand[best].clone(), float(s[best])
    return current, score


def pyro_importance(proposal: Proposal, loglik: LogLikelihood, samples: int,
                    seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Log importance weights through ``pyro.infer.importance.vectorized_importance_weights``.

    The guide samples the product proposal (one site per anchor with more than one candidate);
    the model is :func:`~.model.label_model` without enumeration, run under Pyro's vectorised
    particle plate. Returns ``(log_w (S,), idx (S, N))`` — the weights Pyro computed and the
    configurations it drew, so they can be checked against :meth:`Proposal.log_q_of` and the
    likelihood. (``normalized=True`` of that function fails in Pyro 1.9 — it calls ``logsumexp``
    without a dim — so self-normalise the result.)"""
    target = proposal.target
    q = proposal.log_q.exp()
    multi = [j for j, k in enumerate(target.sizes) if k > 1]

    def guide():
        for j in multi:
            pyro.sample(site_name(target.ids[j]), dist.Categorical(probs=q[j, : target.sizes[j]]))

    model = label_model(target, loglik, parallel=False)
    pyro.set_rng_seed(seed)
    with torch.no_grad():
        log_w, model_trace, _ = vectorized_importance_weights(model, guide, num_samples=samples, max_plate_nesting=0)
    cols = [model_trace.nodes[site_name(a)]["value"].expand(samples) if k > 1
            else torch.zeros(samples, dtype=torch.long) for a, k in zip(target.ids, target.sizes)]
    idx = torch.stack(cols, 1) if cols else torch.zeros(samples, 0, dtype=torch.long)
    return log_w.to(torch.float64), idx
