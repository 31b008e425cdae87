"""``reground train [--scenarios 1-6] [--out models/grounder.pt] [--seed N]``: the curriculum
(paper §5.2), the likelihood's calibration, and the weights written atomically with their sha256."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ..errors import WeightsError
from ..files import check_writable
from ..resources import fresh_dir

HELP = "train the module grounder on the synthetic curriculum (scenarios 1-6), or the perception's classifier / matcher"

MODELS = {  # --model → its file name; by default written into a fresh folder train-<model>-N/
    "grounder": "grounder.pt",
    "classifier": "classifier.safetensors",
    "matcher": "matcher.json",
    "libero-classifier": "libero_classifier.safetensors",
    "forms": "forms.safetensors",
}

__all__ = ["HELP", "add_arguments", "run", "scenario_range"]


def scenario_range(text: str) -> tuple[int, ...]:
    """``"1-6"``, ``"3"``, ``"1,2,5"`` or ``"2-4,6"`` → scenarios in 1..6 (argparse type)."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a scenario range such as 1-6 or 1,3") from None
    if not out or any(s < 1 or s > 6 for s in out):
        raise argparse.ArgumentTypeError(f"{text!r}: scenarios are 1 to 6")
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: a scenario is listed twice")
    return tuple(out)


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be at least 1")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--model", choices=sorted(MODELS), default="grounder",
                   help="what to train: the grounder (default), the object classifier, the anchoring matcher, the "
                        "LIBERO classifier (renders of generated LIBERO scenes) or the forms' modules (between, not, "
                        "superlatives, places of the table, parts of a whole, the inside of a container; on the frozen "
                        "base grounder)")
    p.add_argument("--scenarios", type=scenario_range, default=(1, 2, 3, 4, 5, 6), metavar="RANGE",
                   help="curriculum scenarios, in order (default 1-6)")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="weights file; the checksum goes beside it (default: a fresh folder "
                        "train-<model>-N/ holding grounder.pt, classifier.safetensors or matcher.json — "
                        "never the shipped models/; use the new weights with REGROUND_MODELS=DIR)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of weights, constraints and data (default 0)")
    p.add_argument("--max-steps", type=_positive, default=None, metavar="N",
                   help="cap every scenario at N steps (smoke runs; default: the curriculum's caps)")
    p.add_argument("--results", default=None, metavar="DIR",
                   help="where the learning curve PNG and the training record go (default: beside --out)")
    p.add_argument("--weights", default=None, metavar="PATH",
                   help="--model forms: the base grounder the forms' modules are trained on (default: the shipped one)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar: one log line per evaluation on stderr (also the default when stderr "
                        "is not a terminal)")


def _check_writable(path: Path) -> None:
    """``--out``'s folder must exist already; then a probe file proves it writable
    (:func:`~reground_ppl.files.check_writable` — ``os.access`` says yes to root on ``/proc``)."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise WeightsError(f"--out {str(path)!r}: directory {str(parent)!r} does not exist")
    check_writable(path, kind="file")


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    out = Path(args.out) if args.out else fresh_dir(f"train-{args.model}") / MODELS[args.model]
    # fail before half an hour of training, not after (a fresh folder is created when written)
    if args.out:
        _check_writable(out)
    else:
        check_writable(out.parent, kind="dir")
    if args.results:
        check_writable(args.results, kind="dir", option="--results")
    if args.model == "forms":
        return _train_forms(args, out)
    if args.model != "grounder":
        return _train_perception(args, out)
    results = Path(args.results) if args.results else out.parent
    if results.exists() and not results.is_dir():
        raise WeightsError(f"--results {str(results)!r} is not a directory")
    from ..grounding.train import TrainConfig, train
    from ..grounding.weights import save_grounder
    from ..grounding.plots import plot_learning_curve

    config = TrainConfig(scenarios=args.scenarios, seed=args.seed)
    if args.max_steps is not None:
        config.max_steps = {s: args.max_steps for s in range(1, 7)}
        config.min_steps = {s: min(v, args.max_steps) for s, v in config.min_steps.items()}
        config.calibration_samples = min(config.calibration_samples, 50 * args.max_steps)
    t0 = time.perf_counter()
    bar = not args.quiet and sys.stderr.isatty()  # a pipe or a log file gets log lines, not bar frames
    grounder, record = train(config, progress=bar, log=None if bar else (lambda m: print(m, file=sys.stderr)))
    # the weights hold only what decides them (same command → same bytes, wherever --out points);
    # wall time and the exact invocation go to the training record
    meta = {"seed": args.seed, "scenarios": list(args.scenarios), "command": _canonical_command(args),
            "steps": {k: v["steps"] for k, v in record["scenarios"].items()}}
    train_seconds = round(time.perf_counter() - t0, 1)
    record["train_seconds"] = train_seconds
    record["invocation"] = "reground " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["train"] else "reground train"
    digest = save_grounder(grounder, out, grounder.constraints, meta)
    results.mkdir(parents=True, exist_ok=True)
    stem = out.stem
    plot_learning_curve(record, results / f"{stem}-learning-curve.png")
    tmp = results / f".{stem}-record.json.tmp"
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    os.replace(tmp, results / f"{stem}-record.json")
    print(f"wrote {out} (sha256 {digest[:16]}…) in {train_seconds} s; "
          f"learning curve {results / f'{stem}-learning-curve.png'}")
    return 0


def _canonical_command(args: argparse.Namespace) -> str:
    """The command that reproduces these weights, without where they were written."""
    parts = ["reground train", f"--seed {args.seed}"]
    if tuple(args.scenarios) != (1, 2, 3, 4, 5, 6):
        parts.append("--scenarios " + ",".join(str(s) for s in args.scenarios))
    if args.max_steps is not None:
        parts.append(f"--max-steps {args.max_steps}")
    return " ".join(parts)


def _train_forms(args: argparse.Namespace, out: Path) -> int:
    """The modules of between, not, the superlatives and the places of the table, on top of the
    frozen base grounder (``--weights``, default the shipped one)."""
    from ..grounding.forms_train import FormsConfig, train_forms
    from ..grounding.forms_weights import save_forms
    from ..grounding.weights import load_grounder, sha256_of
    from ..resources import grounder_weights

    base = Path(args.weights) if getattr(args, "weights", None) else grounder_weights()
    grounder = load_grounder(base)
    config = FormsConfig(seed=args.seed)
    if args.max_steps is not None:
        config.max_steps = args.max_steps
        config.min_steps = min(config.min_steps, args.max_steps)
        config.calibration_samples = min(config.calibration_samples, 20 * args.max_steps)
    bar = not args.quiet and sys.stderr.isatty()
    t0 = time.perf_counter()
    forms, record = train_forms(grounder, config, log=lambda m: print(m, file=sys.stderr))
    command = f"reground train --model forms --seed {args.seed}" + (
        f" --max-steps {args.max_steps}" if args.max_steps is not None else "")
    meta = {"seed": args.seed, "command": command, "steps": record["steps"],
            "base_grounder_sha256": sha256_of(base.read_bytes())}
    digest = save_forms(forms, out, meta)
    del bar
    results = Path(args.results) if args.results else out.parent
    results.mkdir(parents=True, exist_ok=True)
    record["train_seconds"] = round(time.perf_counter() - t0, 1)
    tmp = results / f".{out.stem}-record.json.tmp"
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    os.replace(tmp, results / f"{out.stem}-record.json")
    print(f"wrote {out} (sha256 {digest[:16]}…) in {record['train_seconds']} s")
    return 0


def _train_perception(args: argparse.Namespace, out: Path) -> int:
    """The perception's learned parts: the CNN classifiers (pybullet's, LIBERO's) and the anchoring match function."""
    if args.model in ("classifier", "libero-classifier"):
        if args.model == "classifier":
            from ..perception.classifier import train_classifier
        else:  # renders of generated LIBERO scenes (perception/libero_train.py)
            from ..perception.libero_train import train_libero_classifier as train_classifier

        metrics = train_classifier(out, seed=args.seed)
        print(f"wrote {out}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items() if isinstance(v, float)))
    else:
        from ..anchoring.learn import train_matcher

        train_matcher(out, seed=args.seed)
        print(f"wrote {out}")
    return 0
