"""Measure the command line's cold start: each command N times in fresh processes, wall clock.

    .venv/bin/python scripts/cold_start.py [--runs 5] [--json] [--only parse,relabel] [--tree DIR] [--against DIR]

``--tree DIR`` runs another checkout of the package with the same interpreter (``PYTHONPATH=DIR``,
the editable install's finder comes after it), e.g. the state before the cold-start work:
``mkdir /tmp/before && git archive 4f4ad85 | tar -x -C /tmp/before`` then ``--tree /tmp/before``.

``--against DIR`` compares: every command alternately in this tree (or ``--tree``) and ``DIR``, the
order flipped each run, then each tree's own phases (where its copy of this script has them) —
before and after on the same machine minute, which on this VM matters more than anything else
(e.g. ``git worktree add /tmp/base cac5705`` then ``--against /tmp/base --only help,parse,relabel
--runs 7``).

Prints min / median wall seconds (and the median CPU seconds of the child) per command, then the
breakdown: the phases of a first parse (interpreter + CLI, ``import spacy``, ``spacy.load``, the
lexicon, the parse itself) and the ``timings`` that ``relabel --json`` reports for both backends.
The parse cache lives in a temporary folder (``REGROUND_CACHE_DIR``): "cold" runs set
``REGROUND_CACHE=0`` (spaCy is imported and loaded every time), "cached" runs find the sentence.
A first parse still finds the start-up caches (compiled regular expressions, the vocabulary's
tokens: language/cache.py ``start_up``; nothing about the sentence), written by the warm-up run;
"no start-up cache either" adds ``REGROUND_START_CACHE=0`` (a first command after installing).
The header says whether the tree's modules have bytecode: with ``PYTHONDONTWRITEBYTECODE=1`` and no
``__pycache__`` they are compiled from source in every process (≈ 0.1 s of a first parse here);
``python -m compileall -q --invalidation-mode checked-hash reground_ppl`` writes it once (a
checked-hash ``.pyc`` is used only while its source's hash matches).
Not part of the test suite (no timed tests); README "Robustness and cold start" records its output.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
SENTENCE = "pick up the apple to the right of the black mug"
RELABEL = ["relabel", "examples/showcase.json", "drop it in front of the mug", "--held", "ball-1"]

PHASES = r"""
import json, time
t = [time.perf_counter()]
out = {}
def lap(name):
    now = time.perf_counter(); out[name] = round(now - t[0], 4); t[0] = now
import reground_ppl.cli; lap("cli import")
from reground_ppl.language import lexicon as L
from reground_ppl.language.cache import start_up
from reground_ppl.language.parse import parse_instruction
from reground_ppl.vocabulary import vocabulary
lap("language modules")
with start_up():  # as the CLI's parse on a cache miss
    L._import_spacy(); lap("import spacy")
    L.nlp(); lap("spacy.load")
    L.lexicon(vocabulary()); lap("lexicon")
lap("start-up caches recorded")
parse_instruction(%r); lap("parse")
print(json.dumps(out))
"""


def commands() -> dict[str, tuple[list[str], dict[str, str]]]:
    cli = [PY, "-m", "reground_ppl"]
    cold = {"REGROUND_CACHE": "0"}
    return {
        "reground --help": (cli + ["--help"], {}),
        "parse (first: no cache)": (cli + ["parse", SENTENCE], cold),
        "parse (no start-up cache either)": (cli + ["parse", SENTENCE], {**cold, "REGROUND_START_CACHE": "0"}),
        "parse (cached)": (cli + ["parse", SENTENCE], {}),
        "relabel auto (cached parse)": (cli + RELABEL, {}),
        "relabel auto (no cache)": (cli + RELABEL, cold),
        "relabel --method exact (torch)": (cli + RELABEL + ["--method", "exact"], {}),
        "python -c 'import numpy'": ([PY, "-c", "import numpy"], {}),
        "python -c 'import torch'": ([PY, "-c", "import torch"], {}),
        "python -c 'import pyro'": ([PY, "-c", "import pyro"], {}),
    }


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, cwd=env.get("PYTHONPATH", ROOT), env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"error: {' '.join(argv)} exited {out.returncode}: {out.stderr.strip()[-300:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.stdout


def _bytecode(tree: Path) -> str:
    sources = list((tree / "reground_ppl").rglob("*.py"))
    cached = [f for f in sources if (f.parent / "__pycache__" / f"{f.stem}.{sys.implementation.cache_tag}.pyc").exists()]
    return f"{len(cached)}/{len(sources)} modules with bytecode, PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r}"


def _phases_code(tree: Path) -> str | None:
    """The PHASES program of ``tree``'s own copy of this script (its functions), if it has one."""
    import importlib.util

    script = tree / "scripts" / "cold_start.py"
    if not script.exists():
        return None
    spec = importlib.util.spec_from_file_location(f"cold_start_{abs(hash(str(tree)))}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.PHASES % module.SENTENCE


def compare(args) -> int:
    """``--against DIR``: each command alternately in the two checkouts (the order flipped every
    run), so that both see the same machine; then each tree's own phases, interleaved too."""
    trees = {"after": Path(args.tree).resolve() if args.tree else ROOT, "before": Path(args.against).resolve()}
    envs = {k: {**os.environ, "REGROUND_CACHE_DIR": tempfile.mkdtemp(prefix=f"reground-cold-{k}-"), "PYTHONPATH": str(t)}
            for k, t in trees.items()}
    wanted = [w for w in args.only.split(",") if w]
    rows = {n: c for n, c in commands().items() if not wanted or any(w in n for w in wanted)}
    phases = {k: _phases_code(t) for k, t in trees.items()}
    for k in trees:  # warm the caches (and the OS file cache) once
        for argv, _ in rows.values():
            timed(argv, envs[k])
        if phases[k]:
            timed([PY, "-c", phases[k]], envs[k])
    got = {(n, k): ([], []) for n in rows for k in trees}
    steps = {k: [] for k in trees}
    for i in range(args.runs):
        order = list(trees) if i % 2 == 0 else list(trees)[::-1]
        for name, (argv, extra) in rows.items():
            for k in order:
                wall, cpu, _ = timed(argv, {**envs[k], **extra})
                got[(name, k)][0].append(wall)
                got[(name, k)][1].append(cpu)
        for k in order:
            if phases[k]:
                steps[k].append(json.loads(timed([PY, "-c", phases[k]], envs[k])[2]))
    load = os.getloadavg()[0]
    table = {name: {k: {"min": round(min(got[(name, k)][0]), 3), "median": round(statistics.median(got[(name, k)][0]), 3),
                        "cpu_median": round(statistics.median(got[(name, k)][1]), 3)} for k in trees} for name in rows}
    breakdown = {k: {p: round(statistics.median(r[p] for r in runs), 3) for p in runs[0]} for k, runs in steps.items() if runs}
    if args.json:
        print(json.dumps({"runs": args.runs, "load": load, "trees": {k: str(t) for k, t in trees.items()},
                          "bytecode": {k: _bytecode(t) for k, t in trees.items()}, "commands": table,
                          "first parse": breakdown}, indent=2))
        return 0
    print(f"{args.runs} fresh processes each, interleaved; 1-minute load average {load:.2f} at the end ({os.cpu_count()} CPUs)")
    for k, t in trees.items():
        print(f"  {k}: {t} ({_bytecode(t)})")
    print(f"{'command':<34} {'before: min / median wall, cpu':>32} {'after: min / median wall, cpu':>32}")
    for name, cells in table.items():
        b, a = cells["before"], cells["after"]
        print(f"{name:<34} {b['min']:>10.3f} / {b['median']:.3f}, {b['cpu_median']:.3f} {a['min']:>14.3f} / {a['median']:.3f}, {a['cpu_median']:.3f}")
    for k, parts in breakdown.items():
        print(f"\nfirst parse, {k} (median seconds): " + ", ".join(f"{p} {v}" for p, v in parts.items()))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--only", default="", help="comma-separated substrings of the command names to run")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--tree", default=None, help="another checkout to measure (PYTHONPATH=TREE, run in TREE)")
    ap.add_argument("--against", default=None, metavar="DIR",
                    help="interleave every command with the same in checkout DIR (before/after in one run)")
    args = ap.parse_args()
    if args.against:
        return compare(args)
    cache = tempfile.mkdtemp(prefix="reground-cold-")
    tree = str(Path(args.tree).resolve()) if args.tree else str(ROOT)
    base = {**os.environ, "REGROUND_CACHE_DIR": cache, "PYTHONPATH": tree}
    # warm the parse cache (and the OS file cache) once
    for argv in (["parse", SENTENCE], RELABEL):
        timed([PY, "-m", "reground_ppl", *argv], base)
    rows = {}
    wanted = [w for w in args.only.split(",") if w]
    for name, (argv, extra) in commands().items():
        if wanted and not any(w in name for w in wanted):
            continue
        walls, cpus = [], []
        for _ in range(args.runs):
            wall, cpu, _ = timed(argv, {**base, **extra})
            walls.append(wall)
            cpus.append(cpu)
        rows[name] = {"min": round(min(walls), 3), "median": round(statistics.median(walls), 3),
                      "cpu_median": round(statistics.median(cpus), 3)}
    breakdown = {}
    if not args.tree:  # the phases name this tree's functions
        phases = [json.loads(timed([PY, "-c", PHASES % SENTENCE], base)[2]) for _ in range(args.runs)]
        breakdown["first parse"] = {k: round(statistics.median(p[k] for p in phases), 3) for k in phases[0]}
    for label, extra in (("relabel auto", []), ("relabel --method exact (torch)", ["--method", "exact"])):
        docs = [json.loads(timed([PY, "-m", "reground_ppl", *RELABEL, *extra, "--json"], base)[2]) for _ in range(args.runs)]
        keys = list(docs[0]["timings"])
        breakdown[label] = {k: round(statistics.median(d["timings"].get(k, 0.0) for d in docs), 4) for k in keys}
        breakdown[label]["seconds_total"] = round(statistics.median(d["seconds_total"] for d in docs), 4)
        breakdown[label]["backend"] = docs[0].get("backend", "torch")
    load = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"runs": args.runs, "load": load, "bytecode": _bytecode(Path(tree)), "commands": rows,
                          "breakdown": breakdown}, indent=2))
        return 0
    print(f"{tree}: {args.runs} fresh processes each, 1-minute load average {load:.2f} at the end "
          f"({os.cpu_count()} CPUs); {_bytecode(Path(tree))}")
    print(f"{'command':<34} {'min s':>7} {'median s':>9} {'cpu s':>7}")
    for name, r in rows.items():
        print(f"{name:<34} {r['min']:>7.3f} {r['median']:>9.3f} {r['cpu_median']:>7.3f}")
    for label, parts in breakdown.items():
        print(f"\n{label} (median seconds): " + ", ".join(f"{k} {v}" for k, v in parts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
