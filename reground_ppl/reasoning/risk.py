r"""Asking with a stated risk: the act/ask threshold calibrated so that acting on a wrong referent
happens at most at the rate the user sets (risk-controlling calibration; KnowNo, Ren et al., CoRL 2023).

The answer acts when it is sure of the referent: the smallest top referent share over the
instruction's expressions, :math:`s = \min_r \max_a P(\text{ref}_r = a \mid g, i)`
(:attr:`~.answer.Decision.referent_probability`), exceeds a threshold :math:`t`; else it asks.
Acting on scene :math:`i` with threshold :math:`t` costs the loss

.. math:: L_i(t) = \mathbb{1}[\text{the answer acts on scene } i,\ s_i > t,\ \text{its referent is wrong}],

non-increasing in :math:`t` and bounded by 1; its risk :math:`R(t) = \mathbb{E}[L(t)]` is the rate
of wrong actions on fresh scenes. On :math:`n` calibration scenes exchangeable with the fresh ones,
:math:`k(t) = n \hat R_n(t)` of them are wrong actions at threshold :math:`t`.

**A risk-controlling threshold** (Bates, Angelopoulos, Lei, Malik, Jordan 2021, "Distribution-free,
risk-controlling prediction sets", with the exact binomial bound of a 0/1 loss): the upper
confidence bound :math:`R^+(t) = \sup\{R : P(\mathrm{Bin}(n, R) \le k(t)) \ge \delta\}` and

.. math:: \hat t(\varepsilon) = \inf\{ t : R^+(t') \le \varepsilon \ \forall t' \ge t \}
          \quad\Longrightarrow\quad P\big(R(\hat t) \le \varepsilon\big) \ge 1 - \delta

over the draw of the calibration scenes (:data:`DELTA`): with probability at least :math:`1 - \delta`
the rate of wrong actions on fresh scenes is at most :math:`\varepsilon` — a bound on the rate
itself, not only on its expectation. :math:`R^+(t) \le \varepsilon` exactly when
:math:`F_{n,\varepsilon}(k(t)) \le \delta` (:math:`F` the binomial distribution function), so with
the top shares of the calibration scenes the answer got wrong, :math:`w_1 \ge w_2 \ge \dots \ge w_W`,
and :math:`K = \max\{k : F_{n,\varepsilon}(k) \le \delta\}` wrong actions allowed,
:math:`\hat t = w_{K+1}` (act iff :math:`s > w_{K+1}`), or :math:`-\infty` when :math:`K \ge W`.
The bound needs :math:`K \ge 0`, :math:`(1 - \varepsilon)^n \le \delta`:
:math:`\varepsilon \ge 1 - \delta^{1/n}`, the calibrated range's lower end (:data:`EPS_MAX` its upper one).

A calibration file without ``delta`` holds **conformal risk control** (Angelopoulos, Bates, Fisch,
Lei, Schuster 2022, Thm 1): :math:`\hat t = \inf\{t : \frac{n}{n+1}\hat R_n(t) + \frac{1}{n+1} \le \varepsilon\}`,
:math:`K = \lfloor \varepsilon (n + 1) \rfloor - 1`, range from :math:`1/(n+1)`; its bound
:math:`\mathbb{E}[L_{n+1}(\hat t)] \le \varepsilon` holds in expectation over calibration and test
draws only, so a measured rate lies above :math:`\varepsilon` about as often as below it.

**Per class** (Mondrian, as in conformal prediction: the same bound within each class of scenes, by
calibrating on that class alone; Vovk, Gammerman, Shafer 2005, §4.5): a scene is *contested*
(:func:`scene_class`) when two or more anchors fit a named noun by perception, each with a
probability in :data:`CONTESTED` — both labels uncertain — and *clear* otherwise. The class is read
off the scene and the instruction (never the truth), so each class has its own :math:`\hat t`, and
the rate of wrong actions is at most :math:`\varepsilon` among contested scenes and among clear
ones alike — not only over their mixture, where the many clear scenes would hide the contested
ones. The range's lower end is set by the smaller class.

**A floor.** The shares the rule acts on are never below the fixed share 2/3 (:data:`FLOOR`): the
generator's clear scenes hold almost no near-ambiguity (two wrong actions in the 490 calibration
scenes of ``models/risk.json``, both at a tie's share 0.5), so their calibrated threshold falls to
0.5 or below — yet a relation that two alike objects both satisfy
(``tests/test_relabel_answers.py``'s two lemons, 0.65 / 0.35) is a real question the generator
does not draw. Raising a threshold only lowers the loss, so the bound still holds; the price is
that above the default risk the rule asks as the fixed share did.

The calibration file (``models/risk.json``, checksum ``models/risk.sha256``, card ``models/risk.md``)
holds :math:`n`, the :math:`w_j`, the calibration and test seeds of the independent evaluation
generator (:mod:`.evalscenes`) and the coverage check on the test seeds; ``reground calibrate``
rebuilds it (:func:`calibrate`). The guarantee is marginal over that generator's scenes.

**The closed loop** has its own calibration (``models/risk_loop.json``, :func:`loop_calibration`,
``reground calibrate --loop``; :mod:`reground_ppl.loop.calibration`): its contested class is
calibrated on the loop's own perceived tables where two objects fit the named noun (seeds apart
from the dialogue benchmark's), where a threshold calibrated on the generator's contested scenes
acts wrongly more often than the risk stated; its clear class is the generator's. ``reground
run``, :class:`~reground_ppl.loop.loop.ClosedLoop` and ``reground bench dialogue`` use it
(:func:`loop_threshold`); ``reground relabel`` uses ``models/risk.json``. Each file's default risk
is the smallest of :data:`EPS_GRID` whose thresholds do not exceed the fixed share (so by default
each acts and asks as the fixed share did, now with a stated bound).

After a reply the step is decided with the clear class's share: the person has said which one is
meant (:func:`~.answer.decide`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable

from ..errors import Errors, InferenceError, WeightsError
from ..files import read_verified

__all__ = ["EPS_MAX", "FIXED_SHARE", "CONTESTED", "CLASSES", "scene_class", "RiskRule", "RiskCalibration",
           "load_calibration", "default_eps", "default_threshold", "threshold_for", "case_row", "calibration_rows",
           "curve", "calibrate", "document", "FLOOR", "EPS_GRID", "decision_row", "LOOP_FILE", "loop_calibration",
           "loop_threshold", "loop_document", "DELTA", "allowed_wrong", "binomial_cdf",
           "upper_bound"]

EPS_MAX = 0.5  # a stated risk above one wrong action in two is no risk a person states
FIXED_SHARE = 2 / 3  # the hand-set rule this replaces (answer.CLARIFY_THRESHOLD), for comparison
CONTESTED = (0.2, 0.8)  # perception's probability of a named noun on each of two anchors: contested
CLASSES = ("clear", "contested")
FLOOR = FIXED_SHARE  # the stated risk never acts where the fixed share would ask (module docstring)
LOOP_FILE = "risk_loop.json"  # the closed loop's calibration (module docstring, "The closed loop")
MAX_CALIBRATION_BYTES = 16 << 20  # the shipped files are a few kB; this bounds what loading may hold
DELTA = 0.1  # δ: the calibration's chance of a threshold whose true wrong-action rate exceeds EPS


def binomial_cdf(k: int, n: int, p: float) -> float:
    r""":math:`P(\mathrm{Bin}(n, p) \le k)`, summed in log space (exact to float rounding for the
    :math:`n` of a calibration)."""
    if k < 0:
        return 0.0
    if k >= n or p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0
    lp, lq = math.log(p), math.log1p(-p)
    terms = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp + (n - j) * lq
             for j in range(k + 1)]
    top = max(terms)
    return min(1.0, math.exp(top) * sum(math.exp(t - top) for t in terms))


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    r"""The one-sided Clopper–Pearson upper confidence bound of a rate from ``k`` events in ``n``
    trials: the :math:`R` with :math:`P(\mathrm{Bin}(n, R) \le k) = 1 - \text{confidence}` (1 when
    :math:`k = n`), by bisection."""
    if k >= n:
        return 1.0
    lo, hi = k / n, 1.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if binomial_cdf(k, n, mid) > 1.0 - confidence else (lo, mid)
    return hi


def allowed_wrong(n: int, eps: float, delta: float | None = DELTA) -> int:
    r""":math:`K`: how many wrong actions above the threshold ``n`` calibration scenes allow
    (module docstring): :math:`\max\{k : F_{n,\varepsilon}(k) \le \delta\}` (−1 when none), or with
    ``delta=None`` conformal risk control's :math:`\lfloor \varepsilon (n + 1) \rfloor - 1`."""
    if delta is None:
        return math.floor(eps * (n + 1) + 1e-9) - 1
    if eps >= 1.0:
        return n
    lp, lq, base = math.log(eps), math.log1p(-eps), math.lgamma(n + 1)
    cdf, k = 0.0, -1
    while k + 1 <= n:  # F(k + 1) = F(k) + P(Bin = k + 1), the terms in log space
        j = k + 1
        cdf += math.exp(base - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp + (n - j) * lq)
        if cdf > delta * (1 + 1e-12):
            break
        k = j
    return k


def scene_class(scene, program) -> str:
    """``"contested"`` when two or more anchors list a noun the instruction names with perception's
    probability in :data:`CONTESTED`, else ``"clear"`` (module docstring)."""
    from .answer import program_nouns

    for noun in program_nouns(program):
        if sum(CONTESTED[0] <= a.labels.get(noun, 0.0) <= CONTESTED[1] for a in scene.anchors) >= 2:
            return "contested"
    return "clear"


@dataclass(frozen=True)
class RiskRule:
    """The act/ask shares for a stated risk, one per class; :func:`~.answer.decide` asks it for the
    scene's (:meth:`for_scene`): act iff the top referent share is at least that."""

    eps: float
    thresholds: dict

    def for_class(self, cls: str) -> float:
        """The share for class ``cls``."""
        return self.thresholds[cls]

    def for_scene(self, scene, program) -> float:
        """The share for the class of ``scene`` under ``program`` (:func:`scene_class`)."""
        return self.thresholds[scene_class(scene, program)]

    def to_json(self) -> dict:
        """``{"eps", "thresholds"}``."""
        return {"eps": self.eps, "thresholds": dict(self.thresholds)}


@dataclass(frozen=True)
class RiskCalibration:
    """Per class: ``n`` calibration scenes and the top shares of those the answer acted on wrongly."""

    n: dict  # class → calibration scenes
    wrong_shares: dict  # class → descending tuple
    doc: dict

    @property
    def delta(self) -> float | None:
        """δ of the risk-controlling bound, ``None`` for conformal risk control (module docstring)."""
        d = self.doc.get("delta")
        return None if d is None else float(d)

    @property
    def eps_range(self) -> tuple[float, float]:
        """The calibrated range of EPS: from :math:`1 - \\delta^{1/n}` (``1 / (n + 1)`` without δ) of the
        smaller class to :data:`EPS_MAX`."""
        n = min(self.n.values())
        d = self.delta
        # with δ: nudged up past the rounding of the root, so that the lower end itself allows K = 0
        lo = 1.0 / (n + 1) if d is None else -math.expm1(math.log(d) / n) * (1 + 1e-12)
        return lo, EPS_MAX

    @property
    def default_eps(self) -> float:
        """The default risk: the smallest of the calibration's grid whose thresholds do not exceed
        the fixed 2/3 share in any class on the calibration split (so the default asks no more than
        that rule did, now with a stated bound); recorded in the file."""
        return float(self.doc.get("default_eps", EPS_MAX))

    def threshold(self, eps: float, cls: str = "clear") -> float:
        r""":math:`\hat t(\varepsilon)` of class ``cls`` (module docstring): act iff the top share exceeds it.

        :raises InferenceError: ``eps`` outside the calibrated range."""
        lo, hi = self.eps_range
        if isinstance(eps, bool) or not isinstance(eps, (int, float)) or not math.isfinite(eps) or not lo <= eps <= hi:
            command = "reground calibrate --loop" if self.doc.get("domain") else "reground calibrate"
            raise InferenceError(Errors.I001.format(eps=eps, lo=lo, hi=hi, n=min(self.n.values()), command=command))
        n, wrong = self.n[cls], self.wrong_shares[cls]
        k = allowed_wrong(n, eps, self.delta)
        if k < 0:  # pragma: no cover - the range's lower end is the smaller class's
            raise InferenceError(Errors.I002.format(eps=eps, n=n, cls=cls))
        return -math.inf if k >= len(wrong) else float(wrong[k])

    def rule(self, eps: float) -> RiskRule:
        r"""The per-class ``>=`` shares for ``eps``: just above :math:`\hat t`, at least :data:`FLOOR`."""
        def share(t: float) -> float:
            return max(FLOOR, 0.0 if t == -math.inf else math.nextafter(t, math.inf))

        return RiskRule(float(eps), {c: share(self.threshold(eps, c)) for c in self.n})


def default_eps() -> float:
    """The shipped calibration's default risk (:attr:`RiskCalibration.default_eps`)."""
    return load_calibration().default_eps


def default_threshold() -> RiskRule:
    """The act/ask rule at the default risk (what :func:`~.answer.decide` uses unless told)."""
    return threshold_for(default_eps())


def threshold_for(eps: float, calibration: RiskCalibration | None = None) -> RiskRule:
    """The rule for ``eps`` (:meth:`RiskCalibration.rule`) of the shipped calibration or ``calibration``."""
    return (calibration or load_calibration()).rule(eps)


def _path(name: str = "risk.json") -> Path:
    from ..resources import models_dir

    return models_dir() / name


def loop_calibration() -> RiskCalibration:
    """The closed loop's calibration (``models/risk_loop.json``, module docstring), verified."""
    return load_calibration(str(_path(LOOP_FILE)))


def loop_threshold(eps: float | None = None) -> RiskRule:
    """The closed loop's act/ask rule for ``eps`` (default: its calibration's default risk)."""
    cal = loop_calibration()
    return cal.rule(cal.default_eps if eps is None else eps)


@lru_cache(maxsize=4)
def load_calibration(path: str | None = None) -> RiskCalibration:
    """The shipped calibration (``models/risk.json``), verified against ``risk.sha256``.

    :raises WeightsError: missing, altered (checksum) or malformed."""
    p = Path(path) if path else _path()
    raw = read_verified(p, what="risk calibration", limit=MAX_CALIBRATION_BYTES, hint=" (reground calibrate writes it)")
    try:
        doc = json.loads(raw.decode("utf-8"))
        classes = doc["classes"]
        n = {c: int(classes[c]["n"]) for c in CLASSES}
        wrong = {c: tuple(sorted((float(w) for w in classes[c]["wrong_shares"]), reverse=True)) for c in CLASSES}
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, AttributeError) as exc:
        raise WeightsError(Errors.W025.format(path=str(p), kind=type(exc).__name__)) from None
    for c in CLASSES:
        if n[c] < 1 or len(wrong[c]) > n[c]:
            raise WeightsError(Errors.W026.format(path=str(p), cls=c, wrong=len(wrong[c]), n=n[c]))
    return RiskCalibration(n, wrong, doc)


# --- the calibration and test rows ------------------------------------------------------------------


def _true_referent(case, noun: str) -> str | None:
    if case.expect is not None:
        return case.expect
    fits = [i for i, t in case.truth.items() if t == noun]
    return fits[0] if fits else None


def decision_row(grounder, scene, instruction: str, truth: str | None, seed: int = 0) -> dict:
    """One scene and instruction through :func:`~.relabel.relabel` at threshold 0 (so the answer
    acts wherever it may): its class, top share ``s``, whether it ``acts`` at all (an answer with
    no referent, nothing held, or a question to keep "the N" unique does not, whatever the
    threshold), the referent acted on and whether it is ``wrong`` (not ``truth``)."""
    from ..language import parse_instruction
    from .relabel import relabel

    program = parse_instruction(instruction)
    result = relabel(scene, program, grounder=grounder, seed=seed, instruction=instruction,
                     clarify_threshold=0.0)
    s = result.extra.get("referent_probability")
    steps = (result.grounding or {}).get("steps") or [{}]
    step = steps[0]
    acted = step.get("target") if step.get("action") == "pick" else step.get("reference")
    acts = result.clarification is None and result.extra.get("outcome") == "grounded" and acted is not None \
        and bool((result.grounding or {}).get("grounded"))
    return {"class": scene_class(scene, program), "s": float(s) if s is not None else 0.0,
            "acts": acts, "acted": acted, "truth": truth, "wrong": bool(acts and acted != truth),
            "forced_question": result.clarification is not None}


def case_row(grounder, case, seed: int = 0) -> dict:
    """One :class:`~.evalscenes.EvalCase` through :func:`decision_row` (the referent it means)."""
    from ..language import parse_instruction

    program = parse_instruction(case.instruction)
    noun = next((r.noun for st in program.steps for r in st.refs()), "")
    row = decision_row(grounder, case.scene, case.instruction, _true_referent(case, noun), seed)
    return {"kind": case.kind, "base": case.base, "seed": case.seed, **row}


def calibration_rows(grounder, kinds: Iterable[str], n_per_kind: int, seed: int, progress: bool = False) -> list[dict]:
    """:func:`case_row` for ``n_per_kind`` cases of each kind, seeds ``seed`` … ``seed + n_per_kind − 1``."""
    from tqdm import tqdm

    from .evalscenes import eval_case

    jobs = [(k, seed + i) for k in kinds for i in range(n_per_kind)]
    return [case_row(grounder, eval_case(k, s)) for k, s in tqdm(jobs, desc="risk", disable=not progress)]


def curve(rows: list[dict], rules: dict) -> list[dict]:
    """Per rule (name → a :class:`RiskRule` or a fixed ``>=`` share): the wrong-action rate (and its
    one-sided 95 % Clopper–Pearson upper bound, :func:`upper_bound`) and the question rate on ``rows`` (a question: the answer may act but its share is below the threshold,
    or it asks to keep "the N" unique), over all rows and per class."""
    out = []
    for name, rule in rules.items():
        def thr(cls):
            return rule.for_class(cls) if isinstance(rule, RiskRule) else rule

        row: dict[str, Any] = {"rule": name}
        for group in (None,) + CLASSES:
            sel = [r for r in rows if group is None or r["class"] == group]
            n = len(sel)
            wrong = sum(r["wrong"] for r in sel if r["acts"] and r["s"] >= thr(r["class"]))
            asked = sum(1 for r in sel if r["forced_question"] or (r["acts"] and r["s"] < thr(r["class"])))
            tag = "" if group is None else f"_{group}"
            if group is not None:
                row[f"threshold{tag}"] = thr(group)
            row.update({f"scenes{tag}": n, f"wrong_actions{tag}": wrong,
                        f"wrong_action_rate{tag}": wrong / n if n else None,
                        f"wrong_action_upper95{tag}": upper_bound(wrong, n) if n else None, f"questions{tag}": asked,
                        f"question_rate{tag}": asked / n if n else None})
        out.append(row)
    return out


def calibrate(grounder, n_per_kind: int = 150, calibration_seed: int = 200_000, test_seed: int = 300_000,
              kinds: Iterable[str] | None = None, progress: bool = False) -> tuple[dict, list[dict], list[dict]]:
    """Calibrate on ``n_per_kind`` scenes of each kind from ``calibration_seed`` and check the
    coverage on as many from ``test_seed`` (distinct seeds); the calibration document (what
    ``models/risk.json`` holds), the test rows and the risk–questions curve on them."""
    from ..resources import grounder_weights
    from .evalscenes import DIALOGUE_KINDS, KINDS

    kinds = tuple(kinds) if kinds is not None else KINDS + DIALOGUE_KINDS
    cal = calibration_rows(grounder, kinds, n_per_kind, calibration_seed, progress)
    test = calibration_rows(grounder, kinds, n_per_kind, test_seed, progress)
    classes = {c: {"n": sum(r["class"] == c for r in cal),
                   "wrong_shares": [round(r["s"], 12) for r in sorted(cal, key=lambda r: -r["s"])
                                    if r["class"] == c and r["wrong"]]} for c in CLASSES}
    sums = Path(grounder_weights()).with_suffix(".sha256")
    meta = {"calibration": {"generator": "reground_ppl/reasoning/evalscenes.py", "kinds": list(kinds),
                            "per_kind": n_per_kind, "seeds": [calibration_seed, calibration_seed + n_per_kind - 1]},
            "test": {"seeds": [test_seed, test_seed + n_per_kind - 1], "scenes": len(test)},
            "grounder_sha256": sums.read_text(encoding="utf-8").split()[0] if sums.exists() else None}
    doc, rows = document(classes, test, meta)
    return doc, test, rows


def loop_document(base: RiskCalibration, calibration: list[dict], test: list[dict], meta: dict) -> tuple[dict, list[dict]]:
    """The closed loop's calibration document: the contested class calibrated on the loop's own
    ``calibration`` rows (:func:`decision_row` of perceived tables), the clear class copied from
    ``base`` (the generator's), the coverage check on the ``test`` rows (:func:`document`)."""
    contested = [r for r in calibration if r["class"] == "contested"]
    classes = {"clear": {"n": base.n["clear"], "wrong_shares": list(base.wrong_shares["clear"])},
               "contested": {"n": len(contested),
                             "wrong_shares": [round(r["s"], 12) for r in sorted(contested, key=lambda r: -r["s"])
                                              if r["wrong"]]}}
    return document(classes, test, meta)


EPS_GRID = (0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5)


def document(classes: dict, test: list[dict], meta: dict, delta: float = DELTA) -> tuple[dict, list[dict]]:
    """The calibration document from the per-class calibration (``n``, ``wrong_shares``) and the
    test rows, at level ``delta`` (:data:`DELTA`): the default risk, the coverage check (the curve on the test rows, beside the fixed
    share) — a pure function of its inputs, so the shipped file is rebuilt bit for bit."""
    doc: dict[str, Any] = {
        "method": "risk-controlling threshold (Bates et al. 2021, exact binomial upper confidence bound at level "
                  "delta: P(wrong-action rate on fresh scenes <= eps) >= 1 - delta) per class of scene (Mondrian) "
                  "on the loss 1[act, s > t, wrong referent]; act iff the smallest top referent share s exceeds "
                  "t(eps) and is at least the fixed share's floor",
        "delta": delta, "n": sum(v["n"] for v in classes.values()), "classes": classes, "contested": list(CONTESTED),
        "eps_max": EPS_MAX, "floor": FLOOR, **meta}
    table = RiskCalibration({c: v["n"] for c, v in classes.items()},
                            {c: tuple(v["wrong_shares"]) for c, v in classes.items()}, doc)
    grid = tuple(e for e in EPS_GRID if table.eps_range[0] <= e <= EPS_MAX)
    # the default: the smallest risk whose calibrated thresholds (before the floor) stay within the
    # fixed share in every class — so it asks no more than the fixed rule did
    doc["default_eps"] = next((e for e in grid if all(table.threshold(e, c) <= FIXED_SHARE for c in table.n)), EPS_MAX)
    rules: dict[str, Any] = {f"risk {e:g}": threshold_for(e, table) for e in grid}
    rules["fixed 2/3"] = FIXED_SHARE
    rows = curve(test, rules)
    for r in rows:
        if r["rule"].startswith("risk "):
            r["eps"] = float(r["rule"].split()[1])
    doc["coverage_check"] = [{k: (round(v, 6) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
    return doc, rows
