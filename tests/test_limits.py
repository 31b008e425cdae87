"""Resource limits by design: caps stated and refused before any work, inference in bounded memory
(streaming sums equal the all-samples computation), importance sampling to a stated accuracy,
per-call thread counts, outputs that appear together or not at all, and the cold start."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from reground_ppl.cli import main
from reground_ppl.errors import InferenceError, OutputError, ParseError
from reground_ppl.files import check_writable, output_dir, output_files
from reground_ppl.reasoning.exact import exact_posterior
from reground_ppl.reasoning.factors import TableLikelihood
from reground_ppl.reasoning.importance import (effective_sample_size, importance_posterior, pareto_k, prior_proposal)
from reground_ppl.reasoning.limits import MAX_BUDGET, MAX_SAMPLES, MAX_SEED, TARGET_ERROR, threads
from reground_ppl.reasoning.model import Candidates

ROOT = Path(__file__).resolve().parents[1]
SHOWCASE = str(ROOT / "examples" / "showcase.json")
LABELS = ("mug", "pot", "cup", "bowl", "plate")


def cands(n: int, k: int = 2, seed: int = 0) -> Candidates:
    g = torch.Generator().manual_seed(seed)
    priors = torch.rand(n, k, generator=g, dtype=torch.float64) + 0.2
    priors = (priors / priors.sum(1, keepdim=True)).tolist()
    return Candidates.build([f"a{j}" for j in range(n)], [LABELS[:k]] * n, priors)


class Counting:
    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, configs):
        self.calls += 1
        return self.fn(configs)


# --- caps, refused before any work ---------------------------------------------------------------

def test_budget_past_its_cap_is_refused_before_any_likelihood_call():
    lik = Counting(TableLikelihood(3, seed=1))
    with pytest.raises(InferenceError, match="16,777,216"):
        exact_posterior(cands(3), lik, budget=MAX_BUDGET + 1)
    with pytest.raises(InferenceError, match="budget"):
        exact_posterior(cands(30), lik)  # 2^30 configurations > the default budget
    assert lik.calls == 0


@pytest.mark.parametrize("samples,seed,needle", [(MAX_SAMPLES + 1, 0, "10,000,000"), (0, 0, "samples"),
                                                 (10, MAX_SEED + 1, "seed"), (10, -1, "seed"), (10, 10 ** 400, "seed")])
def test_importance_limits_are_refused_before_any_likelihood_call(samples, seed, needle):
    lik = Counting(TableLikelihood(3, seed=1))
    with pytest.raises(InferenceError, match=needle):
        importance_posterior(prior_proposal(cands(3)), lik, samples, seed=seed)
    assert lik.calls == 0


def test_the_largest_seed_is_accepted():
    post = importance_posterior(prior_proposal(cands(3)), TableLikelihood(3, seed=1), 200, seed=MAX_SEED)
    assert post.samples == 200


@pytest.mark.parametrize("extra,needle", [
    (["--budget", str(10 ** 12)], "16,777,216"),
    (["--samples", str(10 ** 8)], "10,000,000"),
    (["--seed", "99999999999999999999999"], "seed"),
    (["--seed", "-3"], "seed"),
    (["--target-error", "0"], "target error"),
    (["--target-error", "0.01", "--method", "exact"], "target-error"),
])
def test_cli_limits_are_refused_before_the_scene_is_read(extra, needle, capsys, tmp_path):
    code = main(["relabel", str(tmp_path / "no-such-scene.json"), "pick up the mug", *extra])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert "no-such-scene" not in err  # refused before the scene was opened


def test_help_states_the_caps(capsys):
    with pytest.raises(SystemExit):
        main(["relabel", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "16,777,216" in text and "10,000,000" in text and "2^64 - 1" in text


# --- bounded memory: streaming equals the all-samples computation ---------------------------------

def _all_log_weights(q, lik, samples, seed, chunk):
    """The log-weights the sampler draws, recomputed and kept (what it no longer holds)."""
    target, probs = q.target, q.log_q.exp()
    gen = torch.Generator().manual_seed(seed)
    out, idxs = [], []
    for start in range(0, samples, chunk):
        b = min(chunk, samples - start)
        idx = torch.multinomial(probs, b, replacement=True, generator=gen).T.contiguous()
        out.append(lik(target.to_nouns(idx)) + target.log_prior_of(idx) - q.log_q_of(idx))
        idxs.append(idx)
    return torch.cat(out), torch.cat(idxs)


@pytest.mark.parametrize("n,k,samples,chunk", [(6, 2, 3000, 257), (10, 3, 20_000, 4096), (8, 5, 300, 1)])
def test_streaming_diagnostics_equal_the_all_samples_computation(n, k, samples, chunk):
    c, lik = cands(n, k, seed=n), TableLikelihood(n, seed=n)
    q = prior_proposal(c)
    post = importance_posterior(q, lik, samples, seed=5, chunk=chunk)
    log_w, idx = _all_log_weights(q, lik, samples, 5, chunk)
    assert post.ess == pytest.approx(effective_sample_size(log_w), rel=1e-9)
    assert post.pareto_k == (pareto_k(log_w) if post.pareto_k is None else pytest.approx(pareto_k(log_w), rel=1e-9))
    # the delta-method standard error, from all samples
    w = torch.exp(log_w - log_w.max())
    w = w / w.sum()
    worst = 0.0
    for j in range(n):
        for kk in range(c.sizes[j]):
            ind = (idx[:, j] == kk).to(torch.float64)
            p = float((w * ind).sum())
            worst = max(worst, float(torch.sqrt((w * w * (ind - p) ** 2).sum())))
    assert post.extra["mc_error"] == pytest.approx(worst, rel=1e-6, abs=1e-12)


def test_the_stated_error_matches_the_spread_over_seeds():
    """Correctness by comparison: the claimed standard error of the worst marginal against the
    standard deviation of that marginal over 60 independent runs (within 0.6×–1.6×)."""
    c, lik = cands(8, 2, seed=3), TableLikelihood(8, seed=3)
    q = prior_proposal(c)
    runs = [importance_posterior(q, lik, 400, seed=s) for s in range(60)]
    spread = torch.stack([r.marginals for r in runs]).std(0)
    claimed = sum(r.extra["mc_error"] for r in runs) / len(runs)
    assert 0.6 <= claimed / float(spread.max()) <= 1.6


def test_target_error_stops_when_met_and_reports_it():
    c, lik = cands(10, 2, seed=4), TableLikelihood(10, seed=4, scale=0.5)
    exact = exact_posterior(c, lik)
    post = importance_posterior(prior_proposal(c), lik, None, seed=0, target_error=0.01)
    assert post.extra["mc_error"] <= 0.01 and post.warning is None
    assert post.samples <= 65_536 and post.extra["rounds"] >= 1
    assert float((post.marginals - exact.marginals).abs().max()) <= 0.04  # 4 standard errors
    again = importance_posterior(prior_proposal(c), lik, None, seed=0, target_error=0.01)
    assert torch.equal(post.marginals, again.marginals) and post.samples == again.samples


def test_target_error_out_of_budget_says_so():
    c, lik = cands(10, 2, seed=4), TableLikelihood(10, seed=4, scale=0.5)
    post = importance_posterior(prior_proposal(c), lik, 5000, seed=0, target_error=1e-4)
    assert post.samples == 5000 and post.extra["mc_error"] > 1e-4
    assert "above the target" in post.warning


def test_auto_samples_to_the_target_error():
    from reground_ppl.language.program import Pick, Program, Ref
    from reground_ppl.reasoning.bench import random_scene
    from reground_ppl.reasoning.relabel import relabel

    scene = random_scene(24, 2, seed=3)
    lik = TableLikelihood(24, seed=2, scale=0.5)
    program = Program((Pick(Ref(scene.anchors[0].top_label)),))
    result = relabel(scene, program, lik, method="auto", budget=1 << 10)
    assert result.method == "importance"
    assert result.posterior.extra["target_error"] == TARGET_ERROR
    assert result.posterior.extra["mc_error"] <= TARGET_ERROR


@pytest.mark.slow
def test_memory_is_bounded_whatever_the_sample_count(tmp_path):
    """Peak RSS of 4·10^6 samples (the old code kept 32 MB of log-weights and sorted copies per 10^6)
    stays within 150 MB of a 10^4-sample run, and far below 1 GB."""
    script = (
        "import resource, torch\n"
        "from reground_ppl.reasoning.factors import TableLikelihood\n"
        "from reground_ppl.reasoning.importance import importance_posterior, prior_proposal\n"
        "from reground_ppl.reasoning.model import Candidates\n"
        "c = Candidates.build(['a', 'b'], [('mug', 'pot')] * 2, [[0.5, 0.5]] * 2)\n"
        "q, lik = prior_proposal(c), TableLikelihood(2)\n"
        "importance_posterior(q, lik, 10_000)\n"
        "small = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "importance_posterior(q, lik, 4_000_000)\n"
        "print(small, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, check=True)
    small, big = map(int, out.stdout.split())
    assert big - small < 150_000 and big < 1_000_000, (small, big)  # kilobytes


def test_progress_bar_only_when_asked_or_on_a_terminal(capsys):
    q, lik = prior_proposal(cands(3)), TableLikelihood(3, seed=1)
    importance_posterior(q, lik, 5000, progress=True)
    assert "samples" in capsys.readouterr().err
    importance_posterior(q, lik, 5000)  # stderr is not a terminal here: nothing
    exact_posterior(cands(3), lik)
    assert capsys.readouterr().err == ""
    exact_posterior(cands(3), lik, progress=True)
    assert "configurations" in capsys.readouterr().err


# --- threads ------------------------------------------------------------------------------------

def test_thread_count_is_set_for_the_call_and_restored(monkeypatch):
    before = torch.get_num_threads()
    with threads(None) as n:
        assert n == 1 and torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    monkeypatch.setenv("REGROUND_THREADS", "0")
    with threads(None) as n:
        assert torch.get_num_threads() == before == n
    monkeypatch.setenv("REGROUND_THREADS", "many")
    with pytest.raises(InferenceError, match="REGROUND_THREADS"):
        with threads(None):
            pass


# --- outputs: checked before work, all together or none -------------------------------------------

@pytest.mark.parametrize("target,kind,needle", [
    ("/proc/reground-x", "file", "cannot write"),
    ("/proc/reground-x", "dir", "cannot write"),
    ("{file}/under", "file", "not a directory"),
    ("{dir}", "file", "is a directory"),
    ("{file}", "dir", "not a directory"),
    ("", "file", "empty"),
])
def test_unwritable_outputs_are_refused(target, kind, needle, tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    path = target.format(file=f, dir=tmp_path)
    with pytest.raises(OutputError, match=needle):
        check_writable(path, kind=kind)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # no probe left behind


def test_writable_outputs_pass_and_leave_nothing(tmp_path):
    assert check_writable(tmp_path / "new" / "deeper" / "x.json") == tmp_path / "new" / "deeper" / "x.json"
    check_writable(tmp_path / "d", kind="dir")
    assert list(tmp_path.iterdir()) == []  # nothing created, not even the parents


def test_output_dir_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError):
        with output_dir(target) as tmp:
            (tmp / "rgb.png").write_bytes(b"1")
            raise RuntimeError("the computation failed half-way")
    assert list(tmp_path.iterdir()) == []  # no target, no temporary, no empty parent
    with output_dir(target) as tmp:
        (tmp / "rgb.png").write_bytes(b"1")
        (tmp / "anchors.json").write_text("{}")
    assert sorted(p.name for p in target.iterdir()) == ["anchors.json", "rgb.png"]
    with output_dir(target) as tmp:  # into an existing folder: files replaced, others kept
        (tmp / "rgb.png").write_bytes(b"2")
    assert (target / "rgb.png").read_bytes() == b"2" and (target / "anchors.json").exists()
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == ["out"]


def test_output_files_appear_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "sub" / "b.json"
    with pytest.raises(KeyboardInterrupt):
        with output_files(a, b) as (ta, tb):
            Path(ta).write_text("a")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with output_files(a, b) as (ta, tb):
        Path(ta).write_text("a")
        Path(tb).write_text("b")
    assert a.read_text() == "a" and b.read_text() == "b"


def test_sigterm_mid_output_leaves_nothing(tmp_path):
    target = tmp_path / "out"
    script = (
        "import signal, sys, time\n"
        "from reground_ppl.cli import _on_sigterm\n"
        "from reground_ppl.files import output_dir\n"
        "signal.signal(signal.SIGTERM, _on_sigterm)\n"
        f"with output_dir({str(target)!r}) as tmp:\n"
        "    (tmp / 'rgb.png').write_bytes(b'x')\n"
        "    print('ready', flush=True)\n"
        "    time.sleep(60)\n"
        "    (tmp / 'anchors.json').write_text('{}')\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


def test_relabel_out_is_checked_before_any_work(capsys, tmp_path):
    (tmp_path / "f").write_text("x")
    for bad in ("/proc/x/scene.json", str(tmp_path / "f" / "s.json"), str(tmp_path)):
        code = main(["relabel", str(tmp_path / "missing.json"), "pick up the mug", "--out", bad])
        out, err = capsys.readouterr()
        assert code == 2 and err.startswith("error: --out") and "missing.json" not in err, err


# --- the cold start and the streams ---------------------------------------------------------------

def _modules_after(argv: list[str], **env) -> set[str]:
    script = ("import sys, contextlib, io\nfrom reground_ppl.cli import main\n"
              f"with contextlib.redirect_stdout(io.StringIO()):\n"
              f"    try:\n        main({argv!r})\n    except SystemExit:\n        pass\n"
              "print(' '.join(m for m in ('torch', 'pyro', 'spacy', 'pybullet', 'cv2', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=True,
                         env={**os.environ, **env})
    return set(out.stdout.split())


def test_help_imports_nothing_heavy():
    assert _modules_after(["--help"]) == set()
    assert _modules_after(["relabel", "--help"]) == set()


def test_parse_imports_no_torch_and_a_cached_parse_no_spacy(tmp_path):
    env = {"REGROUND_CACHE_DIR": str(tmp_path)}
    assert _modules_after(["parse", "pick up the red mug"], **env) == {"spacy"}  # a miss: spaCy, no torch
    assert _modules_after(["parse", "pick up the red mug"], **env) == set()  # a hit: neither


def test_parse_cache_returns_what_the_parser_does(tmp_path, monkeypatch):
    from reground_ppl.language import cache
    from reground_ppl.language.parse import parse_instruction

    monkeypatch.setenv("REGROUND_CACHE_DIR", str(tmp_path))
    texts = ["pick up the apple to the right of the black mug", "drop it in front of the mug",
             "could you put the red cup that is next to the plate on the box, please"]
    first = [cache.parse_cached(t) for t in texts]
    path = cache.cache_path()
    assert path.exists() and set(json.loads(path.read_text())) == set(texts)
    assert [cache.parse_cached(t) for t in texts] == first == [parse_instruction(t) for t in texts]
    doc = json.loads(path.read_text())
    doc[texts[0]] = [{"action": "pick", "object": {"noun": "no-such-noun"}}]  # an altered entry
    path.write_text(json.dumps(doc))
    assert cache.parse_cached(texts[0]) == first[0]
    with pytest.raises(ParseError):
        cache.parse_cached("put it")
    assert "put it" not in json.loads(path.read_text())
    monkeypatch.setenv("REGROUND_CACHE", "0")
    assert cache.cache_path() is None and cache.parse_cached(texts[1]) == first[1]


def test_stdout_full_is_one_error_line():
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", "--help"], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: standard output") and proc.stderr.count("\n") == 1, proc.stderr
