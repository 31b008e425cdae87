"""Importance sampling to a stated accuracy: on 20 seeded scenes of 50 anchors × top-5 labels,
`relabel --method auto`'s sampler (instruction proposal, rounds until the largest marginal's
Monte Carlo standard error is ≤ 0.005, or ``--target-error``) against a reference of 10^6 samples. Reports, per scene,
the samples it drew, the error it claimed, the max |marginal error| it made and its time; the
targets are max error ≤ 0.02 on every scene and ≤ 1 s median. Writes ``importance_target.csv``.

    python inference/importance_target.py --out my-study
    python inference/importance_target.py --quick
"""

from __future__ import annotations

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import machine, parser, setup, table  # noqa: E402

import torch  # noqa: E402

from reground_ppl.reasoning.bench import _likelihood, _study_program, random_scene, write_csv  # noqa: E402
from reground_ppl.reasoning.importance import importance_posterior, make_proposal  # noqa: E402
from reground_ppl.reasoning.limits import TARGET_ERROR  # noqa: E402
from reground_ppl.reasoning.model import Candidates  # noqa: E402

MAX_ERROR = 0.02  # the target on every scene
MAX_MEDIAN_SECONDS = 1.0


def study(grounder, scenes: int = 20, n: int = 50, k: int = 5, reference_samples: int = 1_000_000,
          target_error: float = TARGET_ERROR, seed: int = 0, reference: bool = True) -> list[dict]:
    rows = []
    for s in range(scenes):
        scene = random_scene(n, k, seed=1000 + s)
        program = _study_program(scene, seed=2000 + s)
        lik = _likelihood(grounder, scene, program)
        cands = Candidates.from_scene(scene, k)
        q = make_proposal("instruction", scene, program, k, cands)
        lik.log_prob(cands.to_nouns(cands.decode(torch.arange(1))))  # warm the likelihood's caches
        ref = importance_posterior(q, lik.log_prob, reference_samples, seed=seed + 12345 + s, chunk=1 << 16) \
            if reference else None
        t, c = time.perf_counter(), time.process_time()
        post = importance_posterior(q, lik.log_prob, None, seed=seed + s, target_error=target_error)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        err = (post.marginals - ref.marginals).abs() if ref is not None else torch.full((1,), float("nan"))
        rows.append({"scene": s, "n": n, "k": k, "target_error": target_error, "samples": post.samples, "rounds": post.extra["rounds"],
                     "claimed_error": post.extra["mc_error"], "max_abs_error": float(err.max()),
                     "seconds": dt, "cpu_seconds": dc, "ess": post.ess,
                     "reference_samples": reference_samples if ref is not None else None,
                     "reference_mc_error": _reference_error(ref) if ref is not None else None})
    return rows


def _reference_error(ref) -> float | None:
    return ref.extra.get("mc_error")


def main(argv=None) -> list[dict]:
    p = parser(__doc__, __file__)
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--reference-samples", type=int, default=1_000_000)
    p.add_argument("--target-error", type=float, default=TARGET_ERROR,
                   help=f"the standard error to stop at (default: auto's, {TARGET_ERROR})")
    p.add_argument("--no-reference", action="store_true",
                   help="time the sampler only (no 10^6-sample references, no errors): minutes less")
    args = p.parse_args(argv)
    grounder = setup(args)
    if args.quick:
        rows = study(grounder, scenes=2, n=20, k=3, reference_samples=100_000)
    else:
        rows = study(grounder, scenes=args.scenes, reference_samples=args.reference_samples,
                     target_error=args.target_error, reference=not args.no_reference)
    name = "importance_target_quick" if args.quick else "importance_target" + ("_timing" if args.no_reference else "")
    write_csv(rows, os.path.join(args.out, f"{name}.csv"))
    print(f"# importance sampling to a target error of {rows[0]['target_error']} ({machine()})")
    table(rows, ["scene", "samples", "rounds", "claimed_error", "max_abs_error", "seconds", "cpu_seconds", "ess"])
    worst = max(r["max_abs_error"] for r in rows)
    median = statistics.median(r["seconds"] for r in rows)
    cpu = statistics.median(r["cpu_seconds"] for r in rows)
    print(f"max |marginal error| over {len(rows)} scenes: {worst:.4f} (target <= {MAX_ERROR}: "
          f"{'met' if worst <= MAX_ERROR else 'missed'}); median time {median:.3f} s (target <= "
          f"{MAX_MEDIAN_SECONDS} s: {'met' if median <= MAX_MEDIAN_SECONDS else 'missed'}; CPU {cpu:.3f} s); samples "
          f"{min(r['samples'] for r in rows):,}-{max(r['samples'] for r in rows):,}")
    return rows


if __name__ == "__main__":
    main()
