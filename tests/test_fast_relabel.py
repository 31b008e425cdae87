"""The torch-free relabel path (reasoning/fast.py, grounding/array_likelihood.py, grounding/arrays.py)
against the torch path: the same weights, likelihood, posterior, answer and CLI output."""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.errors import WeightsError
from reground_ppl.grounding.array_likelihood import ArrayLikelihood
from reground_ppl.grounding.arrays import PARAMS, arrays_path, load_arrays
from reground_ppl.grounding.executor import Grounder
from reground_ppl.grounding.likelihood import GroundingLikelihood
from reground_ppl.grounding.weights import DEFAULT_WEIGHTS, load_grounder, save_grounder
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.reasoning.fast import FAST_MAX, ArrayCandidates, fast_applicable, relabel_fast
from reground_ppl.reasoning.model import Candidates
from reground_ppl.reasoning.relabel import relabel

ROOT = Path(__file__).resolve().parents[1]
REGROUND = [sys.executable, "-m", "reground_ppl"]

NOUNS = ["mug", "pot", "cup", "bowl", "plate", "ball", "apple", "orange", "can", "pear", "banana", "spoon"]
COLOURS = ["red", "black", "white", "blue", "green", "yellow"]
SIZES = ["big", "small"]
PREPS = ["in front of", "behind", "left of", "right of", "next to", "on", "near", "far from"]


@pytest.fixture(scope="module")
def grounder():
    return load_grounder()


@pytest.fixture(scope="module")
def arrays():
    return load_arrays(DEFAULT_WEIGHTS, strict=True)


# --- the weights file ----------------------------------------------------------------------------


def test_shipped_arrays_equal_the_torch_weights(grounder, arrays):
    state = grounder.state_dict()
    got = {"nouns.weight": arrays.noun_w, "nouns.bias": arrays.noun_b, "adjectives.weight": arrays.adj_w,
           "adjectives.bias": arrays.adj_b, "shifts.kernel": arrays.kernel, "locate.log_scale": arrays.log_scale,
           "locate.null_logit": arrays.null_logit, "calibration": arrays.calibration}
    assert set(got) == set(PARAMS)
    for k in PARAMS:
        assert got[k].shape == tuple(state[k].shape), k
        assert np.array_equal(got[k], state[k].numpy()), k  # bit for bit
    assert arrays.meta["vocabulary"] == grounder.vocab.digest


def test_save_grounder_writes_the_arrays_beside_the_weights(tmp_path):
    g = Grounder(seed=3)
    out = tmp_path / "g.pt"
    save_grounder(g, out)
    arr = load_arrays(out, strict=True)
    assert arrays_path(out) == tmp_path / "g.arrays.safetensors" and (tmp_path / "g.arrays.sha256").exists()
    assert np.array_equal(arr.kernel, g.shifts.kernel.detach().numpy())
    assert np.array_equal(arr.noun_w, g.nouns.weight.detach().numpy())
    assert arr.log_scale.shape == () and float(arr.log_scale) == pytest.approx(float(g.locate.log_scale.detach()))
    first = (tmp_path / "g.arrays.safetensors").read_bytes()
    save_grounder(g, out)  # the same weights, the same bytes
    assert (tmp_path / "g.arrays.safetensors").read_bytes() == first


def _copy_models(tmp_path: Path) -> Path:
    for name in ("grounder.pt", "grounder.sha256", "grounder.arrays.safetensors", "grounder.arrays.sha256"):
        shutil.copy(DEFAULT_WEIGHTS.parent / name, tmp_path / name)
    return tmp_path / "grounder.pt"


def test_arrays_are_checked(tmp_path):
    pt = _copy_models(tmp_path)
    assert load_arrays(pt, strict=True) is not None
    st = arrays_path(pt)
    data = bytearray(st.read_bytes())
    data[-5] ^= 0xFF
    st.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="sha256 does not match"):
        load_arrays(pt)
    # altered and re-summed: the checksum holds, the content is then checked
    import hashlib

    st.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    (tmp_path / "grounder.arrays.sha256").write_text(hashlib.sha256(st.read_bytes()).hexdigest() + "  x\n")
    with pytest.raises(WeightsError, match="weights arrays"):
        load_arrays(pt)


def test_arrays_of_other_weights_are_not_used(tmp_path):
    pt = _copy_models(tmp_path)
    pt.write_bytes(pt.read_bytes() + b"\0")  # another weights file (its sidecar no longer matches)
    assert load_arrays(pt) is None
    with pytest.raises(WeightsError, match="does not match its checksum"):
        load_arrays(pt, strict=True)
    assert load_arrays(tmp_path / "absent.pt") is None


# --- random scenes and programs -------------------------------------------------------------------


def _anchor(rng: random.Random, j: int, cells: list) -> dict:
    if cells and rng.random() < 0.15:  # share a cell with an earlier anchor (the multi-hot union)
        x, y = rng.choice(cells)
        pos = [x + rng.uniform(-0.005, 0.005), y + rng.uniform(-0.005, 0.005), 0.04]
    else:
        pos = [round(rng.uniform(0.05, 0.75), 3), round(rng.uniform(-0.35, 0.35), 3), round(rng.uniform(0.01, 0.12), 3)]
    cells.append((pos[0], pos[1]))
    a, b = rng.sample(NOUNS, 2)
    p = rng.uniform(0.4, 0.95)
    labels = {a: round(p, 4)} if rng.random() < 0.1 else {a: round(p, 4), b: round((1 - p) * rng.uniform(0.5, 1.0), 4)}
    doc = {"id": f"{a}-{j}", "position": pos, "labels": labels}
    r = rng.random()
    if r < 0.5:
        doc["color"] = rng.choice(COLOURS)
    elif r < 0.75:
        c1, c2 = rng.sample(COLOURS, 2)
        q = rng.uniform(0.5, 0.9)
        doc["color"] = {c1: round(q, 3), c2: round(1 - q, 3)}
    if rng.random() < 0.6:  # else unknown: spread over the words
        doc["size"] = rng.choice(SIZES)
    return doc


def _ref(rng: random.Random, nouns: list[str], depth: int) -> Ref:
    noun = rng.choice(nouns + ["object"]) if rng.random() < 0.85 else rng.choice(NOUNS)  # maybe absent
    adjs = (rng.choice(COLOURS),) if rng.random() < 0.3 else ()
    if rng.random() < 0.1:
        adjs += (rng.choice(SIZES),)
    rels = ()
    if depth > 0 and rng.random() < 0.45:
        rels = (Relation(rng.choice(PREPS), _ref(rng, nouns, depth - 1)),)
    return Ref.make(noun, adjs, rels)


def _case(seed: int):
    rng = random.Random(seed)
    n = rng.randint(1, 9)
    cells: list = []
    doc = {"workspace": {"x": [0.0, 0.8], "y": [-0.4, 0.4], "z": [0.0, 0.3]},
           "anchors": [_anchor(rng, j, cells) for j in range(n)]}
    scene = parse_scene(doc)
    nouns = [n for a in scene.anchors for n in a.labels]
    kind = rng.random()
    if kind < 0.4:
        steps = (Pick(_ref(rng, nouns, 2)),)
    elif kind < 0.75:
        steps = (Place(IT, rng.choice(PREPS), _ref(rng, nouns, 1)),)
    elif kind < 0.9:
        steps = (Place(_ref(rng, nouns, 1), rng.choice(PREPS), _ref(rng, nouns, 1)),)
    else:
        steps = (Pick(_ref(rng, nouns, 1)), Place(IT, rng.choice(PREPS), _ref(rng, nouns, 0)))
    held = rng.choice([None, None] + [a.id for a in scene.anchors])
    return scene.with_held(held), Program(steps)


N_CASES = 200


def _close(a, b, path="") -> list[str]:
    """Differences between two JSON documents beyond 1e-5 on numbers (others: equal). A dict's keys
    must match in order, but for equal numbers (a tie's order is float noise)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b) and not (set(a) == set(b) and [a[k] for k in a] == [b[k] for k in b]):
            return [f"{path}: keys {list(a)} != {list(b)}"]
        return [d for k in a for d in _close(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _close(x, y, f"{path}[{i}]")]
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None or not math.isclose(a, b, rel_tol=1e-5, abs_tol=1e-5):
            return [f"{path}: {a} != {b}"]
        return []
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def test_numpy_path_equals_the_torch_path_on_random_scenes(grounder, arrays):
    """Per case: the likelihoods (every configuration), then the whole relabel result."""
    dense, compared = 0, 0
    outcomes: dict[str, int] = {}
    for seed in range(N_CASES):
        scene, program = _case(seed)
        cands = Candidates.from_scene(scene, 2)
        configs = cands.to_nouns(cands.decode(torch.arange(cands.n_configurations)))
        t = GroundingLikelihood(grounder, scene, program, held=scene.held)
        a = ArrayLikelihood(arrays, scene, program, held=scene.held)
        dense += sum(not p["sparse"] for p in a._plan)
        c = configs.numpy()
        lt, la = t.log_prob(configs).numpy(), a.log_prob(c)
        assert np.allclose(la, lt, atol=1e-5), seed
        assert np.allclose(a.log_q(c), t.log_q(configs).numpy(), atol=1e-5), seed
        assert np.allclose(a.occupied_mass(c), t.occupied_mass(configs).numpy(), atol=1e-5), seed
        for x, y in zip(a.referent_probabilities(c), t.referent_probabilities(configs)):
            assert np.allclose(x, y.numpy(), atol=1e-5), seed
        if seed % 4 == 0:  # the float64 twins agree far closer
            t64 = GroundingLikelihood(grounder, scene, program, held=scene.held, dtype=torch.float64)
            a64 = ArrayLikelihood(arrays, scene, program, held=scene.held, dtype=np.float64)
            assert np.allclose(a64.log_prob(c), t64.log_prob(configs).numpy(), atol=1e-9), seed

        want = relabel(scene, program, t, grounder=grounder, method="exact", seed=seed)
        got = relabel_fast(scene, program, arrays, seed=seed, likelihood=a)
        assert isinstance(got.posterior.marginals, np.ndarray)
        assert np.allclose(got.posterior.marginals, want.posterior.marginals.numpy(), atol=1e-5), seed
        assert got.posterior.log_evidence == pytest.approx(want.posterior.log_evidence, abs=1e-5)
        joint = np.sort(lt.astype(np.float64) + cands.log_prior_of(cands.decode(torch.arange(len(lt)))).numpy())[::-1]
        if len(joint) > 1 and joint[0] - joint[1] < 1e-4:
            continue  # a tie in float32: either configuration is a MAP (counted below)
        compared += 1
        assert list(got.posterior.map_index) == want.posterior.map_index.tolist(), seed
        da, db = got.to_json(), want.to_json()
        da.pop("seconds"), db.pop("seconds")
        assert not _close(da, db), (seed, _close(da, db))
        outcomes[db["outcome"]] = outcomes.get(db["outcome"], 0) + 1
        outcomes["relabelled"] = outcomes.get("relabelled", 0) + bool(want.relabelled)
        outcomes["question"] = outcomes.get("question", 0) + bool(want.clarification)
    print(f"\n{N_CASES} cases: {compared} compared in full (the rest float32 ties of the MAP), "
          f"{dense} dense expressions, outcomes {outcomes}")  # shown with -s
    assert dense > 0  # expressions off the sparse form (a generic "object" with a relation) were met
    assert compared >= 0.9 * N_CASES
    # the set covers every kind of answer
    assert outcomes.get("grounded", 0) and outcomes.get("no referent", 0) and outcomes.get("nothing held", 0)
    assert outcomes.get("ambiguous", 0) and outcomes["relabelled"] and outcomes["question"], outcomes


def test_candidates_match(arrays):
    for seed in range(20):
        scene, _ = _case(seed)
        c, a = Candidates.from_scene(scene, 2), ArrayCandidates.from_scene(scene, 2)
        assert a.labels == c.labels and np.array_equal(a.nouns, c.nouns.numpy())
        assert np.array_equal(a.log_prior, c.log_prior.numpy())
        lin = np.arange(c.n_configurations)
        assert np.array_equal(a.decode(lin), c.decode(torch.as_tensor(lin)).numpy())


def test_fast_applicable_rules():
    scene, _ = _case(0)
    big = parse_scene({"anchors": [{"id": f"a{j}", "position": [0.1 + 0.05 * (j % 10), -0.3 + 0.05 * (j // 10), 0.04],
                                    "labels": {"cup": 0.6, "mug": 0.4}} for j in range(11)]})
    # torch is imported in this process: never
    assert not fast_applicable(scene, 2)
    code = ("import sys; from reground_ppl.anchoring.scene import parse_scene; from reground_ppl.reasoning.fast import "
            "fast_applicable as f; s = parse_scene(%r); b = parse_scene(%r); "
            "print(f(s, 2), f(s, 2, method='exact'), f(b, 2), f(s, 2, budget=1), 'torch' in sys.modules)")
    doc = {"anchors": [{"id": "a", "position": [0.4, 0.0, 0.04], "labels": {"cup": 0.6, "mug": 0.4}}]}
    big_doc = {"anchors": [{"id": a.id, "position": list(a.position), "labels": dict(a.labels)} for a in big.anchors]}
    out = subprocess.run([sys.executable, "-c", code % (doc, big_doc)], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False", "False", "False", "False"]
    assert 2 ** 11 > FAST_MAX


def test_relabel_fast_refuses_a_large_scene(arrays):
    from reground_ppl.errors import InferenceError

    big = parse_scene({"anchors": [{"id": f"a{j}", "position": [0.1 + 0.05 * (j % 10), -0.3 + 0.05 * (j // 10), 0.04],
                                    "labels": {"cup": 0.6, "mug": 0.4}} for j in range(11)]})
    with pytest.raises(InferenceError, match="exceed"):
        relabel_fast(big, Program((Pick(Ref("cup")),)), arrays)


# --- the command line ----------------------------------------------------------------------------


def _cli(*args, env_extra=None) -> dict:
    env = {**os.environ, "REGROUND_CACHE_DIR": os.environ.get("REGROUND_CACHE_DIR", ""), **(env_extra or {})}
    out = subprocess.run([*REGROUND, "relabel", *args, "--json"], capture_output=True, text=True, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


CLI_CASES = [  # grounded with a relabel; no referent; (slow:) relational, ambiguous, nothing held, two steps
    ("examples/showcase.json", "drop it in front of the mug", ["--held", "ball-1"]),
    ("examples/showcase.json", "pick up the spoon", []),
    pytest.param("examples/showcase.json", "pick up the ball in front of the can", [], marks=pytest.mark.slow),
    pytest.param("examples/showcase.json", "pick up the ball", [], marks=pytest.mark.slow),
    pytest.param("examples/showcase.json", "drop it on the plate", [], marks=pytest.mark.slow),
    pytest.param("examples/showcase.json", "pick up the apple and put it to the left of the white bowl", [],
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("scene,text,extra", CLI_CASES)
def test_cli_fast_path_equals_exact(tmp_path, scene, text, extra):
    env = {"REGROUND_CACHE_DIR": str(tmp_path)}
    fast = _cli(scene, text, *extra, "--out", str(tmp_path / "fast.json"), env_extra=env)
    exact = _cli(scene, text, *extra, "--method", "exact", "--out", str(tmp_path / "exact.json"), env_extra=env)
    assert fast["backend"] == "numpy" and exact["backend"] == "torch"
    for doc in (fast, exact):
        for key in ("seconds", "seconds_total", "timings", "backend"):
            doc.pop(key)
    assert not _close(fast, exact), _close(fast, exact)
    a = json.loads((tmp_path / "fast.json").read_text())
    b = json.loads((tmp_path / "exact.json").read_text())
    assert not _close(a, b)  # the revised scenes written back


def test_cli_fast_path_never_imports_torch(tmp_path):
    code = ("import sys, runpy; sys.argv = ['reground', 'relabel', 'examples/showcase.json', 'drop it in front of the mug',"
            " '--held', 'ball-1']; import reground_ppl.cli as c\n"
            "try:\n    c.main()\nexcept SystemExit:\n    pass\n"
            "print('TORCH' if 'torch' in sys.modules else 'NOTORCH', 'PYRO' if 'pyro' in sys.modules else 'NOPYRO')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "REGROUND_CACHE_DIR": str(tmp_path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["NOTORCH", "NOPYRO"], out.stdout


@pytest.mark.slow  # a torch start-up (~10 s loaded); the branch is one `if`, the torch path is run above
def test_cli_without_arrays_takes_the_torch_path(tmp_path):
    pt = _copy_models(tmp_path)
    arrays_path(pt).unlink()
    doc = _cli("examples/showcase.json", "drop it in front of the mug", "--held", "ball-1", "--weights", str(pt),
               env_extra={"REGROUND_CACHE_DIR": str(tmp_path)})
    assert doc["backend"] == "torch" and doc["map_configuration"]["pot-1"] == "mug"


def test_cli_damaged_arrays_is_an_error(tmp_path):
    pt = _copy_models(tmp_path)
    st = arrays_path(pt)
    st.write_bytes(st.read_bytes()[:-3] + b"xyz")
    out = subprocess.run([*REGROUND, "relabel", "examples/showcase.json", "drop it in front of the mug", "--held", "ball-1",
                          "--weights", str(pt)], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "REGROUND_CACHE_DIR": str(tmp_path)})
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith("error: weights arrays") and len(out.stderr.strip().splitlines()) == 1
