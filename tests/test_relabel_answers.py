"""What the relabelling answer makes of the posterior (issue 12, "labels changed without grounds";
issue 8's four reproduced cases): no referent → nothing revised; a confident referent is not
relabelled away to make "the" unique; an ambiguous referent gets a question whose options are told
apart and are material; nothing held is said; the referent posterior agrees with brute force."""

from __future__ import annotations

import importlib
import json
import math
import os
import subprocess
import sys

import pytest
import torch

from reground_ppl.anchoring.scene import load_scene, parse_scene
from reground_ppl.grounding.likelihood import GroundingLikelihood
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language import parse_instruction
from reground_ppl.reasoning.model import Candidates
from reground_ppl.reasoning.relabel import describe, referent_shares, relabel, revise

relabel_mod = importlib.import_module("reground_ppl.reasoning.relabel")  # the module, not the function

DATA = os.path.join(os.path.dirname(__file__), "data")


@pytest.fixture(scope="module")
def grounder():
    torch.set_num_threads(1)
    return load_grounder()


def _run(grounder, scene, text, **kw):
    return relabel(scene, parse_instruction(text), grounder=grounder, instruction=text, **kw)


def _anchor(aid, pos, labels, color=None):
    return {"id": aid, "position": list(pos), "labels": labels, **({"color": color} if color else {})}


NO_MUG = {"anchors": [
    _anchor("can-1", (0.30, 0.10, 0.05), {"can": 0.544, "cup": 0.40}, "red"),
    _anchor("ball-1", (0.50, -0.20, 0.04), {"ball": 0.8, "orange": 0.15}, "orange"),
    _anchor("plate-1", (0.60, 0.20, 0.02), {"plate": 0.9, "bowl": 0.08}, "white"),
    _anchor("book-1", (0.20, -0.25, 0.03), {"book": 0.7, "box": 0.25}, "blue"),
    _anchor("apple-1", (0.40, 0.30, 0.04), {"apple": 0.6, "tomato": 0.35}, "red")]}


# --- issue 12: labels changed without grounds ------------------------------------------------------


def test_no_referent_revises_nothing(grounder):
    scene = parse_scene(NO_MUG)
    r = _run(grounder, scene, "pick up the mug")
    doc = r.to_json()
    assert doc["outcome"] == "no referent" and "mug" in doc["reason"]
    assert not r.relabelled and all(not a["relabelled"] for a in doc["anchors"])
    assert doc["referent_probability"] == 0.0
    assert doc["grounding"]["grounded"] is False and doc["clarification"] is None
    assert revise(scene, r) == scene


def test_no_referent_cli_writes_the_scene_unrevised(tmp_path):
    src = tmp_path / "scene.json"
    src.write_text(json.dumps(NO_MUG))
    out = tmp_path / "out.json"
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", str(src), "pick up the mug", "--json",
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["outcome"] == "no referent" and not any(a["relabelled"] for a in doc["anchors"])
    assert load_scene(str(out)) == load_scene(str(src))


def test_a_real_referent_is_not_relabelled_away_to_make_the_unique(grounder):
    # reground perceive --scene-seed 15 --objects 12 --json > p15.json
    scene = load_scene(os.path.join(DATA, "perceived_seed15_objects12.json"))
    r = _run(grounder, scene, "put the egg next to the lemon")
    after = r.map_configuration
    assert after["ball-1"] == "egg"  # the simulator's truth: an egg
    assert after["lemon-1"] == "lemon"  # a real lemon (prior 0.81): not flipped to ball
    assert r.clarification is not None and r.clarification.count("lemon") == 2
    assert "lemon-1" in r.to_json()["withheld"]
    revised = revise(scene, r)
    assert revised.anchor("lemon-1").labels == scene.anchor("lemon-1").labels


def test_an_ambiguous_referent_gets_a_question(grounder):
    # reground perceive --scene-seed 5 --json; both yellow lemons are left of the apple
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    r = _run(grounder, scene, "pick up the yellow lemon to the left of the apple")
    q = r.clarification
    assert q is not None and q.startswith("Do you mean") and q.count("lemon") == 2
    shares = r.to_json()["referents"][0]
    assert set(list(shares)[:2]) == {"lemon-1", "lemon-2"}
    assert r.to_json()["outcome"] == "ambiguous"


def test_nothing_held_is_said(grounder):
    scene = parse_scene(NO_MUG)
    r = _run(grounder, scene, "drop it on the plate")
    doc = r.to_json()
    assert doc["outcome"] == "nothing held" and "nothing is held" in doc["reason"]
    assert not r.relabelled and revise(scene, r) == scene


def test_descriptions_tell_options_apart():
    anchors = [_anchor(f"obj-{i}", (0.2 + 0.1 * i, 0.3 - 0.15 * i, 0.03), {"banana": 0.9}, "yellow") for i in range(3)]
    anchors.append(_anchor("plate-1", (0.2, 0.35, 0.02), {"plate": 0.9}, "white"))
    scene = parse_scene({"anchors": anchors})
    names = describe(scene, ["obj-0", "obj-1", "obj-2"])
    assert len(set(names)) == 3 and all("banana" in n for n in names)
    assert all("obj-" not in n for n in names)
    two = describe(scene, ["obj-0", "obj-2"])
    assert len(set(two)) == 2


def test_question_offers_the_grounded_target_and_no_contradicting_adjective(grounder):
    scene = parse_scene({"anchors": [
        _anchor("bag-1", (0.3, 0.2, 0.03), {"bag": 0.55, "whisk": 0.40}, "red"),
        _anchor("box-1", (0.5, -0.2, 0.03), {"box": 0.55, "whisk": 0.40}, "red"),
        _anchor("pen-1", (0.6, 0.1, 0.03), {"pen": 0.6, "whisk": 0.38}, "blue"),
        _anchor("cup-1", (0.2, -0.3, 0.03), {"cup": 0.9}, "white")]})
    r = _run(grounder, scene, "fetch the red whisk")
    assert r.clarification is not None
    assert "blue" not in r.clarification  # the pen contradicts "red"
    target = r.grounding["steps"][0]["target"]
    assert target in ("bag-1", "box-1")
    assert ("bag" in r.clarification) and ("box" in r.clarification)


# --- issue 8's four reproduced cases ---------------------------------------------------------------


def _fillers(n, start=0):
    cats = ["book", "plate", "pen", "fork", "candle", "notebook", "bottle", "brush", "key"]
    return [_anchor(f"{c}-1", (0.08 + 0.09 * (i % 8), -0.35 + 0.1 * (i // 8) + 0.02 * (i % 3), 0.03), {c: 0.9},
                    "white") for i, c in enumerate(cats[start:start + n])]


def test_case1_no_question_offering_objects_that_contradict_the_adjective(grounder):
    scene = parse_scene({"anchors": [
        _anchor("tomato-1", (0.5, 0.3, 0.03), {"tomato": 0.90, "apple": 0.05}, "red"),
        _anchor("tomato-2", (0.6, 0.1, 0.03), {"tomato": 0.68, "pepper": 0.2}, "gray"),
        _anchor("timer-1", (0.4, 0.15, 0.03), {"timer": 0.67, "tomato": 0.28}, "gray")] + _fillers(6)})
    r = _run(grounder, scene, "fetch the red tomato")
    assert r.clarification is None and not r.relabelled
    assert r.grounding["steps"][0]["target"] == "tomato-1"


def test_case2_no_question_from_a_non_referent_label_uncertainty(grounder):
    scene = parse_scene({"anchors": [
        _anchor("glass-1", (0.5, 0.3, 0.03), {"glass": 0.95}, "white"),
        _anchor("glass-2", (0.3, -0.1, 0.03), {"glass": 0.685, "mug": 0.23}, "red")] + _fillers(5)})
    r = _run(grounder, scene, "pick up the white glass")
    assert r.clarification is None and not r.relabelled
    assert r.grounding["steps"][0]["target"] == "glass-1"


def test_case3_reference_at_the_front_edge(grounder):
    scene = parse_scene({"anchors": [
        _anchor("tomato-1", (0.031, -0.027, 0.03), {"tomato": 0.59, "apple": 0.3}, "red"),
        _anchor("tomato-2", (0.113, 0.182, 0.03), {"tomato": 0.94}, "red"),
        _anchor("wrench-1", (0.035, 0.080, 0.03), {"wrench": 0.39, "hammer": 0.27, "screwdriver": 0.21}, "gray"),
        _anchor("book-1", (0.5, -0.3, 0.03), {"book": 0.9}, "blue"),
        _anchor("plate-1", (0.6, 0.25, 0.02), {"plate": 0.9}, "white"),
        _anchor("cup-1", (0.4, 0.0, 0.03), {"cup": 0.9}, "green")]})
    r = _run(grounder, scene, "get the red tomato to the right of the hammer")
    assert r.map_configuration["wrench-1"] == "hammer"
    assert r.grounding["steps"][0]["target"] == "tomato-1" and r.clarification is None


def test_case4_a_lure_does_not_become_a_second_key(grounder):
    scene = parse_scene({"anchors": [
        _anchor("key-1", (0.30, 0.05, 0.02), {"key": 0.9}, "gray"),
        _anchor("beaker-1", (0.49, 0.05, 0.04), {"beaker": 0.85, "glass": 0.1}, "white"),
        _anchor("mixing_bowl-1", (0.45, -0.38, 0.04), {"mixing_bowl": 0.6, "key": 0.31}, "blue")] + _fillers(4)})
    r = _run(grounder, scene, "get the beaker behind the key")
    assert not r.relabelled and r.clarification is None
    assert r.grounding["steps"][0]["target"] == "beaker-1"


# --- the referent posterior, by comparison -------------------------------------------------------------


def _brute_shares(lik, post, ref_index=0):
    """Σ over *every* configuration of the full model (no anchor held at its MAP label)."""
    cands = post.candidates
    idx = cands.decode(torch.arange(cands.n_configurations))
    configs = cands.to_nouns(idx)
    w = torch.softmax(lik.log_prob(configs).double() + cands.log_prior_of(idx), 0)
    pi = lik.referent_probabilities(configs)[ref_index]
    noun = lik.grounder.vocab.noun_names.index(lik.refs[ref_index].noun)
    out = {}
    for j, a in enumerate(lik.scene.anchors):  # one anchor a cell in these scenes
        out[a.id] = float((w * pi[:, int(lik.cell_of_anchor[j])]).sum())
    return out


@pytest.mark.parametrize("text", ["fetch the whisk", "pick up the whisk left of the cup"])
def test_referent_shares_match_brute_force_and_sampling(grounder, monkeypatch, text):
    from reground_ppl.reasoning.exact import exact_posterior

    scene = parse_scene({"anchors": [
        _anchor("bag-1", (0.3, 0.2, 0.03), {"bag": 0.55, "whisk": 0.40}, "red"),
        _anchor("box-1", (0.5, -0.2, 0.03), {"box": 0.6, "whisk": 0.35}, "red"),
        _anchor("cup-1", (0.3, 0.05, 0.03), {"cup": 0.7, "pen": 0.25}, "white"),
        _anchor("pen-1", (0.6, 0.3, 0.03), {"pen": 0.8, "fork": 0.15}, "blue"),
        _anchor("fork-1", (0.1, -0.3, 0.03), {"fork": 0.6, "cup": 0.3}, "green")]})
    program = parse_instruction(text)
    lik = GroundingLikelihood(grounder, scene, program)
    post = exact_posterior(Candidates.from_scene(scene, 2), lik.log_prob)
    shares = referent_shares(lik, post, program)[0]
    brute = _brute_shares(lik, post)
    for aid, p in brute.items():
        assert abs(shares.get(aid, 0.0) - p) < 0.03, (aid, shares, brute)
    monkeypatch.setattr(relabel_mod, "REFERENT_ENUM", 1)  # force the sampled path
    sampled = referent_shares(lik, post, program, seed=3)[0]
    for aid, p in brute.items():
        assert abs(sampled.get(aid, 0.0) - p) < 0.05, (aid, sampled, brute)
    assert math.isclose(sum(shares.values()), 1.0, abs_tol=0.02)


def test_occupied_mass_tells_absence_from_ambiguity(grounder):
    scene = parse_scene({"anchors": [
        _anchor("cup-1", (0.3, 0.2, 0.03), {"cup": 0.9}, "red"),
        _anchor("cup-2", (0.5, -0.2, 0.03), {"cup": 0.9}, "red"),
        _anchor("pen-1", (0.6, 0.3, 0.03), {"pen": 0.9}, "blue")]})
    nouns = grounder.vocab.noun_names
    cfg = torch.tensor([[nouns.index("cup"), nouns.index("cup"), nouns.index("pen")]])
    two = GroundingLikelihood(grounder, scene, parse_instruction("fetch the cup")).occupied_mass(cfg)
    none = GroundingLikelihood(grounder, scene, parse_instruction("fetch the mug")).occupied_mass(cfg)
    assert float(two[0, 0]) > 0.5 > float(none[0, 0])


@pytest.mark.slow
@pytest.mark.parametrize("seed,objects,name", [(15, 12, "perceived_seed15_objects12.json"), (5, None, "perceived_seed5.json")])
def test_regression_scenes_are_what_perceive_writes(seed, objects, name):
    cmd = [sys.executable, "-m", "reground_ppl", "perceive", "--scene-seed", str(seed), "--json"]
    if objects:
        cmd += ["--objects", str(objects)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert parse_scene(json.loads(proc.stdout)) == load_scene(os.path.join(DATA, name))
