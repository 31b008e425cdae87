"""The trained modules of the forms past the paper's grammar (between, not, superlatives, ordinals,
places of the table: ``grounding/forms.py``), end to end: parser → program → modules → executor →
likelihood → relabelling.

* the executor on sparse and dense grids, and the likelihood's fast path against its plain
  reference (one grid and executor pass per configuration), on every form scenario — untrained
  (random) modules too, so the comparison does not lean on trained weights;
* the shipped modules (``models/forms.safetensors``) on scenes written here by hand, never
  generated and never trained on: edge cells, rows of three, spacings of 5–30 cm, stacks two high —
  the grounder's answer against the oracle's (:func:`~reground_ppl.grounding.data.resolve`);
* bad inputs: one reference for "between", an ordinal past the row, "not on the table" when every
  bowl is, a tampered weights file — a clear answer, never a traceback;
* relabelling through the forms: "the mug between the plate and the bowl" turns a pot / mug anchor
  into a mug."""

from __future__ import annotations

import copy
import json
import random

import pytest
import torch

from reground_ppl.anchoring.scene import Anchor, Scene
from reground_ppl.cli import main
from reground_ppl.errors import ProgramError, WeightsError
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import GridBuilder, Obj, World, resolve
from reground_ppl.grounding.forms import Forms
from reground_ppl.grounding.grid import grids
from reground_ppl.grounding.likelihood import log_q_dense
from reground_ppl.grounding.forms_data import FORM_SCENARIOS, generate_form_batch, render_form, runnable_scenarios
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import program_refs, unsupported

SPEC = GridSpec()


@pytest.fixture(scope="module")
def base():
    from reground_ppl.grounding.weights import load_grounder

    try:
        return load_grounder()
    except WeightsError as exc:
        pytest.skip(f"no shipped grounder weights: {exc}")


@pytest.fixture(scope="module")
def grounder(base):
    try:
        base.forms  # noqa: B018 - the shipped forms' modules load on first use
    except WeightsError as exc:
        pytest.skip(f"no shipped forms weights: {exc}")
    return base


@pytest.fixture(scope="module")
def untrained(base):
    g = copy.copy(base)  # a shallow copy: the same base weights, its own (random) forms
    return g.use_forms(Forms(base.vocab, base.shape, seed=5))


# --- fast vs plain, sparse vs dense --------------------------------------------------------------


@pytest.mark.parametrize("name", FORM_SCENARIOS)
@pytest.mark.parametrize("which", ["untrained", "shipped"])
def test_fast_likelihood_equals_the_plain_reference(name, which, request, untrained):
    from reground_ppl.grounding.likelihood import GroundingLikelihood

    g = untrained if which == "untrained" else request.getfixturevalue("grounder")
    if name not in runnable_scenarios(g.forms):
        pytest.skip("the shipped forms weights predate the part module (tests/test_grounding_parts.py trains one)")
    for k, smp in enumerate(generate_form_batch(name, 3, 40 + FORM_SCENARIOS.index(name), None, 0.3)):
        scene = smp.world.to_scene(seed=k)
        lik = GroundingLikelihood(g, scene, smp.program, dtype=torch.float64)
        gen = torch.Generator().manual_seed(k)
        truth = [g.vocab.noun_channel(a.top_label) for a in scene.anchors]
        cfg = torch.tensor([truth] * 8)
        for b in range(1, 8):  # the true labels, then some relabelled anchors
            for j in torch.randperm(len(truth), generator=gen)[: b % 3 + 1].tolist():
                cfg[b, j] = int(torch.randint(0, len(g.vocab.nouns), (1,), generator=gen))
        fast, plain = lik.log_prob(cfg), lik.log_prob_plain(cfg)
        assert torch.allclose(fast, plain, atol=1e-6), (smp.program.layout(), fast, plain)
        # the unfloored per-expression log q, against the executor on full grids
        x = grids(lik.enc, cfg).double()
        g64 = copy.deepcopy(g).double()
        g64.use_forms(copy.deepcopy(g.forms).double())
        with torch.no_grad():
            logits = [lg for tree in g64.execute(smp.program, x, lik.enc.alone()) for lg in tree]
        ref = torch.stack([log_q_dense(lg) if ok else torch.zeros(len(cfg), dtype=torch.float64)
                           for lg, ok in zip(logits, lik.counted)], 1)
        assert torch.allclose(lik.log_q(cfg), ref, atol=1e-8), smp.program.layout()


def test_sparse_and_dense_grids_give_the_same_locates(untrained):
    from reground_ppl.grounding.train import collate, tree_logits

    b = GridBuilder()
    data = [s for n in FORM_SCENARIOS for s in generate_form_batch(n, 4, 3, None, 0.2)]
    xs, groups = collate(data, b)
    xd, _ = collate(data, b, dense=True)
    for grp in groups:
        for ls, ld in zip(tree_logits(untrained, xs, grp), tree_logits(untrained, xd, grp)):
            assert torch.allclose(ls, ld, atol=1e-4)


# --- the shipped modules on the generated test worlds -------------------------------------------


@pytest.mark.parametrize("name", FORM_SCENARIOS)
def test_accuracy_on_fresh_unconstrained_worlds(name, grounder):
    from reground_ppl.grounding.train import accuracy

    if name not in runnable_scenarios(grounder.forms):
        pytest.skip("the shipped forms weights predate the part module (tests/test_grounding_parts.py trains one)")

    data = generate_form_batch(name, 150, 991 + FORM_SCENARIOS.index(name), None)
    assert accuracy(grounder, data, GridBuilder()) >= 0.95  # 2,000 worlds each: docs/benchmarks/language.md


def test_rendered_instructions_parse_back(grounder):
    rng = random.Random(4)
    for name in FORM_SCENARIOS:
        for smp in generate_form_batch(name, 20, 5, None):
            prog = parse_instruction(render_form(smp.program, rng))
            assert prog == smp.program or name == "distance"  # "closest to you" parses as frontmost


# --- scenes written by hand ---------------------------------------------------------------------------


def world(*objects) -> World:
    """Objects as (category, cell) or (category, cell, size)."""
    return World([Obj(o[0], "white", o[2] if len(o) > 2 else "small", "round", o[1]) for o in objects], SPEC)


ROW = world(("mug", (5, 3, 0)), ("mug", (5, 8, 0)), ("mug", (5, 13, 0)), ("plate", (12, 8, 0)))
EDGE = world(("can", (0, 0, 0)), ("can", (15, 15, 0)), ("can", (0, 15, 0)))
STACK = world(("box", (4, 4, 0)), ("bowl", (4, 4, 1)), ("bowl", (9, 9, 0)))
PLACES = world(("bowl", (8, 8, 0)), ("bowl", (8, 14, 0)), ("bowl", (1, 8, 0)))
NEXT = world(("bowl", (5, 5, 0)), ("plate", (5, 6, 0)), ("bowl", (12, 12, 0)))
SIZES = world(("bowl", (3, 3, 0), "big"), ("bowl", (9, 3, 0), "small"), ("cup", (12, 12, 0)))


def between_world(gap: int) -> World:
    return world(("plate", (6, 4, 0)), ("cup", (6, 4 + gap, 0)), ("bowl", (6, 4 + gap // 2, 0)),
                 ("bowl", (12, 4 + gap // 2, 0)))


CASES = [(ROW, t) for t in ("pick up the leftmost mug", "pick up the mug on the far left", "pick up the rightmost mug",
                            "pick up the middle mug", "pick up the second mug from the left",
                            "pick up the third mug from the left", "pick up the last mug from the left",
                            "pick up the first mug from the right", "pick up the mug closest to the plate")]
CASES += [(EDGE, t) for t in ("grab the rightmost can", "grab the can farthest from you", "grab the last can from the front")]
CORNERS = world(("can", (0, 0, 0)), ("can", (15, 14, 0)), ("can", (1, 15, 0)), ("bowl", (15, 0, 0)))
CASES += [(CORNERS, t) for t in ("grab the leftmost can", "grab the second can from the left", "grab the frontmost can",
                                 "grab the can closest to the bowl", "grab the second closest can to the bowl",
                                 "grab the can farthest from the bowl")]
CASES += [(between_world(g), t) for g in (2, 3, 4, 5, 6)
          for t in ("pick up the bowl between the plate and the cup", "pick up the bowl between the cup and the plate",
                    "pick up the bowl not between the plate and the cup")]
CASES += [(NEXT, "pick up the bowl that is not next to the plate"), (NEXT, "pick up the bowl not near the plate"),
          (STACK, "pick up the bowl on the table"), (STACK, "pick up the bowl not on the table"),
          (STACK, "pick up the topmost bowl"), (SIZES, "pick up the biggest bowl"), (SIZES, "pick up the smallest bowl"),
          (PLACES, "pick the bowl from table center"), (PLACES, "pick up the bowl in the middle of the table"),
          (PLACES, "pick up the bowl on the left side of the table"), (PLACES, "pick up the bowl at the front of the table")]


def grounded_cell(grounder, w: World, text: str):
    from reground_ppl.grounding.ground import ground

    scene = w.to_scene(seed=3)
    doc = ground(grounder, scene, parse_instruction(text))
    step = doc["steps"][0]
    if not doc["grounded"] or step["target"] is None:
        return None, doc
    return SPEC.cell_of(scene.anchor(step["target"]).position), doc


@pytest.mark.parametrize("w,text", CASES, ids=[t for _, t in CASES])
def test_hand_written_scenes(w, text, grounder):
    expect = resolve(w, parse_instruction(text).steps[0].refs()[0])[0]
    assert len(expect) == 1, "a hand-written case has one referent"
    cell, doc = grounded_cell(grounder, w, text)
    assert cell == SPEC.unflat(next(iter(expect))), doc


@pytest.mark.parametrize("w,text", [
    (world(("mug", (5, 3, 0)), ("mug", (5, 8, 0))), "pick up the third mug from the left"),  # two mugs
    (world(("mug", (5, 3, 0)), ("mug", (5, 8, 0))), "pick up the middle mug"),
    (EDGE, "grab the can closest to you"),  # a tie: two cans in the front row
    (NEXT, "pick up the bowl not on the table"),  # every bowl is on the table
    (world(("plate", (6, 4, 0)), ("cup", (6, 5, 0)), ("bowl", (7, 4, 0)), ("bowl", (12, 9, 0))),
     "pick up the bowl between the plate and the cup"),  # 5 cm apart: nothing between
], ids=["third-of-two", "middle-of-two", "tie", "not-on-the-table", "nothing-between"])
def test_no_referent_is_said_not_guessed(w, text, grounder):
    """No referent, or two: the likelihood stays below one half, so relabelling asks rather than acts."""
    found = resolve(w, parse_instruction(text).steps[0].refs()[0])[0]
    assert len(found) != 1
    _, doc = grounded_cell(grounder, w, text)
    assert doc["log_likelihood"] < -0.7, doc


def test_between_needs_two_references(capsys, tmp_path):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"anchors": [{"id": "mug-1", "position": [0.1, 0.0, 0.04], "labels": {"mug": 1.0}},
                                             {"id": "plate-1", "position": [0.3, 0.0, 0.01], "labels": {"plate": 1.0}}]}))
    assert main(["relabel", str(scene), "pick up the mug between the plate"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: 'between' needs two objects") and "Traceback" not in err


def test_not_on_the_table_when_every_bowl_is(capsys, tmp_path):
    """Every bowl rests on the table: "the bowl not on the table" has no referent — said so, naming
    the bowl (a place of the table is a region, not the missing referent), exit 0, no traceback;
    "the bowl on the table" fits both bowls, so the robot asks which."""
    scene = tmp_path / "bowls.json"
    bowl = {"labels": {"bowl": 0.95}, "size": "small", "shape": "round"}
    scene.write_text(json.dumps({"anchors": [
        {"id": "bowl-1", "position": [0.30, 0.10, 0.03], "color": "black", **bowl},
        {"id": "bowl-2", "position": [0.50, -0.20, 0.03], "color": "white", **bowl},
        {"id": "plate-1", "position": [0.45, 0.20, 0.01], "labels": {"plate": 0.95}, "color": "white"}]}))
    assert main(["relabel", str(scene), "pick up the bowl not on the table"]) == 0
    out, err = capsys.readouterr()
    assert "no object fits 'the bowl'" in out and "would do nothing" in out and "Traceback" not in out + err
    assert main(["ground", str(scene), "pick up the bowl not on the table", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grounded"] is False and doc["steps"][0]["target"] is None
    assert main(["relabel", str(scene), "pick up the bowl on the table"]) == 0
    out = capsys.readouterr().out
    assert "Do you mean" in out and "bowl-1" in out and "bowl-2" in out


def test_what_still_cannot_execute():
    for text, said in [("open the top drawer of the cabinet", "open"), ("pick up both moka pots", "at once"),
                       ("pick up the table", "the table as a referent")]:
        program = parse_instruction(text)
        assert said in unsupported(program)
        with pytest.raises(ProgramError, match="cannot execute"):
            program_refs(program)
    for text in ("pick up the bowl between the plate and the cup", "pick up the leftmost mug",
                 "pick up the bowl that is not next to the plate", "put the mug on the left side of the table",
                 "pick the bowl from table center", "pick up the second mug from the left"):
        assert unsupported(parse_instruction(text)) is None, text


# --- destinations, relabelling, weights ----------------------------------------------------------------


def test_a_place_of_the_table_as_destination(grounder):
    from reground_ppl.grounding.ground import ground

    scene = ROW.to_scene(seed=1)
    doc = ground(grounder, scene, parse_instruction("put the leftmost mug on the right side of the table"))
    step = doc["steps"][0]
    assert doc["grounded"] and step["object"] == "mug-3" and step["reference"] == "table" and step["fits"]
    i, j, _ = SPEC.cell_of(tuple(step["position"]))
    assert j < SPEC.shape[1] // 3  # the right third of the table (+y is left)


def test_relabelling_through_between(grounder):
    from reground_ppl.reasoning.relabel import relabel

    ws = SPEC.workspace
    def at(i, j, z=0.04):
        return (ws.x[0] + (i + 0.5) * SPEC.cell_size[0], ws.y[0] + (j + 0.5) * SPEC.cell_size[1], ws.z[0] + z)
    scene = Scene((Anchor("plate-1", at(6, 4, 0.01), {"plate": 1.0}), Anchor("bowl-1", at(6, 10), {"bowl": 1.0}),
                   Anchor("pot-1", at(6, 7), {"pot": 0.62, "mug": 0.38}), Anchor("mug-1", at(12, 12), {"mug": 1.0})),
                  ws, None)
    result = relabel(scene, parse_instruction("pick up the mug between the plate and the bowl"), grounder=grounder)
    after = result.map_configuration
    assert after["pot-1"] == "mug" and after["mug-1"] == "mug"
    assert result.relabelled == {"pot-1": ("pot", "mug")}


def test_tampered_forms_weights_are_refused(tmp_path):
    from reground_ppl.grounding.forms_weights import load_forms
    from reground_ppl.resources import forms_weights

    src = forms_weights()
    if not src.exists():
        pytest.skip("no shipped forms weights")
    bad = tmp_path / "forms.safetensors"
    data = bytearray(src.read_bytes())
    data[-3] ^= 0xFF
    bad.write_bytes(bytes(data))
    (tmp_path / "forms.sha256").write_text((src.with_suffix(".sha256")).read_text())
    with pytest.raises(WeightsError, match="sha256 does not match"):
        load_forms(bad)
    with pytest.raises(WeightsError, match="train them with"):
        load_forms(tmp_path / "missing.safetensors")


def test_eval_reports_every_form_scenario(grounder, capsys):
    assert main(["eval", "--only-forms", "--samples", "4", "--no-parser", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenarios"] == {} and set(doc["forms"]["scenarios"]) == set(runnable_scenarios(grounder.forms))
    assert set(doc["forms"]["scenarios"]) | set(doc["forms"].get("not_run", {})) == set(FORM_SCENARIOS)
    assert all(r["samples"] == 4 and 0.0 <= r["accuracy"] <= 1.0 for r in doc["forms"]["scenarios"].values())


def test_the_card_states_the_shipped_checksum_and_semantics():
    """models/forms.md names the sha256 in models/forms.sha256 and the grid semantics' digest that
    the shipped file records (a retrained file updates its card)."""
    from pathlib import Path

    from safetensors import safe_open

    from reground_ppl.resources import forms_weights

    src = forms_weights()
    card = Path(__file__).resolve().parents[1] / "models" / "forms.md"
    if not src.exists() or not card.exists():
        pytest.skip("no shipped forms weights")
    digest = src.with_suffix(".sha256").read_text().split()[0]
    with safe_open(str(src), "pt") as f:
        meta = json.loads(next(iter(f.metadata().values())))
    text = card.read_text()
    assert digest in text, "models/forms.md states another checksum"
    assert meta["semantics"] in text, "models/forms.md states another semantics digest"
