"""Benchmarks of the grounder's fast paths against their references, measured in one run.

``python -m reground_ppl.grounding.bench [--shift] [--likelihood] [--weights PATH] [--json]``

* ``--shift``: one Shift forward + backward on 64 grids of 16×16×4 — ``conv3d`` (the direct
  evaluation), FFT (what the dense executor uses) and the sparse form the training uses (synthetic
  worlds: ≤ 10 occupied cells);
* ``--likelihood``: configurations per second of :meth:`GroundingLikelihood.log_prob` (fast path)
  against :meth:`~GroundingLikelihood.log_prob_plain` (one full grid pass per configuration) on
  the same scene, program and configurations, their largest difference, and the time of all
  1,024 top-2 configurations of a 10-anchor scene and of 1,048,576 of a 20-anchor scene, with the
  peak resident memory.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import sys
import time

import torch

__all__ = ["bench_shift", "bench_likelihood", "main"]


def _time(fn, reps: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def bench_shift(reps: int = 5) -> dict:
    """Time the Shift module's forward and backward pass on 64 grids: conv3d against the FFT and the sparse
    forms (milliseconds, best of ``reps``)."""
    from .data import GridBuilder, generate_batch
    from .modules import Shift

    torch.manual_seed(0)
    shift = Shift(27, (16, 16, 4))
    a = torch.rand(64, 16, 16, 4)
    words = torch.randint(0, 27, (64,))

    def run(impl):
        def f():
            shift.zero_grad()
            shift(a, words, impl).sum().backward()
        return f

    x = GridBuilder().sparse([s.world for s in generate_batch(3, 64, 0, None)])
    p = torch.rand(64, 1024)
    p = p * (x.cells.new_zeros(64, 1025).scatter(1, x.cells, 1)[:, :-1]) + 0.01  # constant off the objects

    def sparse():
        shift.zero_grad()
        shift.sparse(p, x.cells, x.empty, words, occupied_only=True).sum().backward()

    out = {"grids": 64, "shape": [16, 16, 4], "threads": torch.get_num_threads()}
    out["conv3d_ms"] = round(1e3 * _time(run("conv3d"), reps), 2)
    out["fft_ms"] = round(1e3 * _time(run("fft"), reps), 2)
    out["sparse_ms"] = round(1e3 * _time(sparse, reps), 2)
    out["fft_speedup"] = round(out["conv3d_ms"] / out["fft_ms"], 1)
    out["sparse_speedup"] = round(out["conv3d_ms"] / out["sparse_ms"], 1)
    return out


def _scene(n: int, seed: int):
    """A scene of ``n`` anchors with two candidate labels each (a synthetic world's objects)."""
    from ..anchoring.scene import Anchor, Scene
    from ..vocabulary import vocabulary
    from .data import World, generate

    cats = list(vocabulary().categories)
    rng = random.Random(seed)
    objs, taken = [], set()
    while len(objs) < n:  # objects of several worlds, one to a cell
        for o in generate(6, rng, None).world.objects:
            if o.cell not in taken and len(objs) < n:
                taken.add(o.cell)
                objs.append(o)
    world_scene = World(objs).to_scene(seed)
    anchors = []
    for a in world_scene.anchors:
        top = next(iter(a.labels))
        other = rng.choice([c for c in cats if c != top])
        p = round(rng.uniform(0.5, 0.9), 3)
        anchors.append(Anchor(a.id, a.position, {top: p, other: round(1 - p, 3)}, a.color, a.size, a.shape))
    return Scene(tuple(anchors))


def _top2(scene) -> torch.Tensor:
    from ..vocabulary import vocabulary

    v = vocabulary()
    cand = torch.tensor([[v.noun_index(l) for l, _ in a.top_labels(2)] for a in scene.anchors])
    n = len(scene)
    k = torch.arange(2 ** n).view(-1, 1)
    bits = (k >> torch.arange(n).view(1, -1)) & 1
    return cand[torch.arange(n).view(1, -1), bits]


def bench_likelihood(grounder, plain_configs: int = 256) -> dict:
    """Time the grounding likelihood over every top-2 configuration of 10- and 20-anchor scenes: the fast path
    against one grid pass per configuration (``plain_configs`` of them), with their largest difference."""
    from ..language.program import Pick, Place, IT, Program, Ref, Relation
    from .likelihood import GroundingLikelihood

    out: dict = {"threads": torch.get_num_threads()}
    for n in (10, 20):
        scene = _scene(n, n)
        a, b = scene.anchors[0], scene.anchors[1]
        program = Program((Pick(Ref.make(a.top_label, [], [Relation("left of", Ref.make(b.top_label))])),
                           Place(IT, "in front of", Ref.make(scene.anchors[2].top_label))))
        t0 = time.perf_counter()
        lk = GroundingLikelihood(grounder, scene, program)
        compile_s = time.perf_counter() - t0
        configs = _top2(scene) if n == 10 else None
        if n == 10:
            fast_s = _time(lambda: lk.log_prob(configs), 5)
            sub = configs[:plain_configs]
            t = time.perf_counter()
            plain = lk.log_prob_plain(sub)
            plain_s = time.perf_counter() - t
            diff = float((lk.log_prob(sub) - plain).abs().max())
            out["n10"] = {"anchors": n, "configurations": int(configs.shape[0]),
                          "compile_ms": round(1e3 * compile_s, 2), "all_top2_ms": round(1e3 * fast_s, 2),
                          "fast_configs_per_s": round(configs.shape[0] / fast_s),
                          "plain_configs_per_s": round(len(sub) / plain_s),
                          "speedup": round((configs.shape[0] / fast_s) / (len(sub) / plain_s), 1),
                          "max_abs_diff_fast_vs_plain": diff}
        else:
            total = 2 ** n
            rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            full = _top2(scene)
            t = time.perf_counter()
            for s in range(0, total, 65536):
                lk.log_prob(full[s:s + 65536])
            fast_s = time.perf_counter() - t
            rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            sub = full[torch.randperm(total, generator=torch.Generator().manual_seed(0))[:plain_configs]]
            t = time.perf_counter()
            plain = lk.log_prob_plain(sub)
            plain_s = time.perf_counter() - t
            out["n20"] = {"anchors": n, "configurations": total, "compile_ms": round(1e3 * compile_s, 2),
                          "all_top2_s": round(fast_s, 3), "fast_configs_per_s": round(total / fast_s),
                          "plain_configs_per_s": round(len(sub) / plain_s),
                          "speedup": round((total / fast_s) / (len(sub) / plain_s), 1),
                          "max_abs_diff_fast_vs_plain": float((lk.log_prob(sub) - plain).abs().max()),
                          "peak_rss_increase_mb": round((rss1 - rss0) / 1024, 1)}
    return out


def main(argv=None) -> int:
    """``python -m reground_ppl.grounding.bench``: print the benchmarks as one JSON document (or text)."""
    p = argparse.ArgumentParser(prog="python -m reground_ppl.grounding.bench",
                                description=__doc__.split("\n\n")[0].replace("\n", " "))
    p.add_argument("--shift", action="store_true", help="only the Shift module: conv3d vs FFT vs sparse")
    p.add_argument("--likelihood", action="store_true", help="only the likelihood: fast path vs one grid pass per configuration")
    p.add_argument("--weights", default=None, help="grounder weights (default: the shipped ones)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    both = not (args.shift or args.likelihood)
    doc: dict = {}
    if args.shift or both:
        doc["shift"] = bench_shift()
    if args.likelihood or both:
        from .weights import load_grounder

        doc["likelihood"] = bench_likelihood(load_grounder(args.weights))
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print("\n".join(_text(doc)))
    return 0


def _figure(v) -> str:
    """A number as a person reads it: ``1,048,576``, ``0.92``, ``3.8e-06`` (not 16 digits)."""
    if isinstance(v, bool) or v is None:
        return str(v).lower()
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:,.0f}" if abs(v) >= 1e4 else f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return " × ".join(_figure(x) for x in v)
    return str(v)


def _text(doc: dict, depth: int = 0):
    """The benchmark document as indented ``name: figure`` lines."""
    for k, v in doc.items():
        name = "  " * depth + str(k).replace("_", " ")
        if isinstance(v, dict):
            yield f"{name}:"
            yield from _text(v, depth + 1)
        else:
            yield f"{name}: {_figure(v)}"


if __name__ == "__main__":
    raise SystemExit(main())
