"""Parts of a whole ("the top drawer of the cabinet", "the back compartment of the caddy"):
grid semantics (``semantics.part_region``), the trained part module (``Forms.part``) on a small
quick-trained instance, the executor, the likelihood's fast path, placement into a part, and the
answers when a part cannot be grounded.

The quick-trained instance is the shipped forms' modules with the part kernels fitted to their
regions alone (:func:`~reground_ppl.grounding.forms_train.pretrain_parts`, a few seconds); the
scenes are written here by hand (edge columns, wholes at every layer), never generated."""

from __future__ import annotations

import copy
import json

import pytest
import torch

from reground_ppl.anchoring.scene import Anchor, Scene
from reground_ppl.cli import main
from reground_ppl.errors import ProgramError, WeightsError
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import GridBuilder, Obj, World, resolve
from reground_ppl.grounding.forms import PART_TENSORS, Forms
from reground_ppl.grounding.forms_data import generate_form_batch
from reground_ppl.grounding.semantics import PART_WORDS, part_region
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import program_refs, unsupported

SPEC = GridSpec()


@pytest.fixture(scope="module")
def grounder():
    from reground_ppl.grounding.forms_train import pretrain_parts
    from reground_ppl.grounding.forms_weights import load_forms
    from reground_ppl.grounding.weights import load_grounder

    try:
        base = load_grounder()
        shipped = load_forms()
    except WeightsError as exc:
        pytest.skip(f"no shipped weights: {exc}")
    forms = Forms(base.vocab, base.shape, seed=0)
    forms.load_state_dict(shipped.state_dict(), strict=False)
    if not shipped.has_parts:
        losses = pretrain_parts(forms, 300)
        assert losses[-1] < 0.05 < losses[0]
    forms.eval()
    for p in forms.parameters():
        p.requires_grad_(False)
    g = copy.copy(base)
    return g.use_forms(forms)


# --- grid semantics ---------------------------------------------------------------------------------


def test_part_regions_on_the_grid():
    assert part_region("topmost", (0, 1, 2)) and not part_region("topmost", (0, 0, 0))
    assert part_region("bottommost", (1, 1, -1)) and not part_region("bottommost", (0, 0, 1))
    assert part_region("middle", (-1, 0, 0)) and not part_region("middle", (0, 0, 1))
    assert part_region("backmost", (1, 0, 0)) and not part_region("backmost", (0, 0, 0))
    assert part_region("frontmost", (-1, 1, 1)) and not part_region("frontmost", (-1, 0, 2))
    assert part_region("leftmost", (0, 1, 0)) and part_region("rightmost", (1, -1, -1))
    assert part_region(None, (1, 1, 1)) and not part_region(None, (2, 0, 0)) and not part_region(None, (0, 0, 2))
    for w in PART_WORDS:
        assert not part_region(w, (0, 2, 0))  # outside the whole's footprint
    with pytest.raises(ValueError, match="names no part"):
        part_region("closest", (0, 0, 0))


def world(*objects) -> World:
    return World([Obj(o[0], "white", "small", "round", o[1]) for o in objects], SPEC)


CABINET = world(("cabinet", (8, 8, 1)), ("bowl", (8, 8, 3)), ("bowl", (8, 9, 0)), ("bowl", (3, 3, 0)),
                ("plate", (12, 3, 0)))
CADDY = world(("caddy", (4, 4, 0)), ("mug", (5, 4, 0)), ("mug", (3, 4, 0)), ("mug", (4, 3, 1)), ("mug", (10, 10, 0)))
EDGE = world(("caddy", (0, 15, 0)), ("book", (0, 14, 0)), ("book", (1, 15, 0)))  # a corner: no front, no left


def _oracle(w: World, text: str) -> frozenset:
    return resolve(w, parse_instruction(text).steps[0].refs()[0])[0]


def test_the_oracle_reads_parts_as_regions():
    flat = SPEC.flat_index
    assert _oracle(CABINET, "pick up the bowl in the top drawer of the cabinet") == {flat((8, 8, 3))}
    assert _oracle(CABINET, "pick up the bowl in the bottom drawer of the cabinet") == {flat((8, 9, 0))}
    assert _oracle(CABINET, "pick up the bowl not in the cabinet's top drawer") == {flat((8, 9, 0)), flat((3, 3, 0))}
    assert _oracle(CADDY, "pick up the mug in the back compartment of the caddy") == {flat((5, 4, 0))}
    assert _oracle(CADDY, "pick up the mug in the right compartment of the caddy") == {flat((4, 3, 1))}
    assert _oracle(EDGE, "pick up the book in the back compartment of the caddy") == {flat((1, 15, 0))}
    assert _oracle(EDGE, "pick up the book in the left compartment of the caddy") == frozenset()  # off the grid


# --- the trained module, end to end ------------------------------------------------------------------------


def _ground(g, w: World, text: str, seed: int = 0) -> dict:
    from reground_ppl.grounding.ground import ground

    return ground(g, w.to_scene(seed=seed), parse_instruction(text))


@pytest.mark.parametrize("w, text, cell", [
    (CABINET, "pick up the bowl in the top drawer of the cabinet", (8, 8, 3)),
    (CABINET, "pick up the bowl in the bottom drawer of the cabinet", (8, 9, 0)),
    (CABINET, "take the bowl from the top drawer of the cabinet", (8, 8, 3)),
    (CABINET, "pick the bowl in the bottom layer of the wooden cabinet", (8, 9, 0)),
    (CADDY, "pick up the mug in the back compartment of the caddy", (5, 4, 0)),
    (CADDY, "pick up the mug that is in the front compartment of the caddy", (3, 4, 0)),
    (CADDY, "grab the mug inside the right compartment of the caddy", (4, 3, 1)),
    (EDGE, "pick up the book in the back compartment of the caddy", (1, 15, 0)),
    (EDGE, "pick up the book in the right compartment of the caddy", (0, 14, 0)),
])
def test_parts_ground_on_hand_written_scenes(grounder, w, text, cell):
    assert _oracle(w, text) == {SPEC.flat_index(cell)}
    doc = _ground(grounder, w, text)
    target = doc["steps"][0]["target"]
    scene = w.to_scene(seed=0)
    assert doc["grounded"] and SPEC.cell_of(scene.anchor(target).position) == cell, doc
    assert doc["log_likelihood"] > -0.7


@pytest.mark.parametrize("w, text", [
    (EDGE, "pick up the book in the left compartment of the caddy"),  # off the grid
    (CABINET, "pick up the bowl in the middle drawer of the cabinet"),  # an empty drawer
    (CADDY, "pick up the mug in the top drawer of the cabinet"),  # no cabinet
])
def test_a_part_that_holds_nothing_has_no_referent(grounder, w, text):
    assert len(_oracle(w, text)) != 1
    doc = _ground(grounder, w, text)
    assert doc["log_likelihood"] < -0.7, doc  # relabelling asks or refuses rather than acts


def test_putting_into_a_part(grounder):
    scene = CADDY.to_scene(seed=3)
    from reground_ppl.grounding.ground import ground

    caddy = scene.anchor("caddy-1").position
    for text, axis, sign in [("put the mug on the far right in the back compartment of the caddy", 0, 1),
                             ("put the mug on the far right in the front compartment of the caddy", 0, -1),
                             ("put the mug on the far right in the left compartment of the caddy", 1, 1)]:
        doc = ground(grounder, scene, parse_instruction(text))
        step = doc["steps"][0]
        assert step["reference"] == "caddy-1" and step["part"]["noun"] == "compartment", doc
        moved = [step["position"][a] - caddy[a] for a in range(3)]
        assert sign * moved[axis] > 0.03 and abs(moved[1 - axis]) < 0.02 and abs(moved[2]) < 1e-3, (text, moved)
    doc = ground(grounder, CABINET.to_scene(seed=1), parse_instruction("put the plate in the top drawer of the cabinet"))
    step = doc["steps"][0]
    assert step["reference"] == "cabinet-1" and step["part"] == {"noun": "drawer", "selector": "topmost"}
    assert step["position"][2] > CABINET.to_scene(seed=1).anchor("cabinet-1").position[2] + 0.05  # up


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_likelihood_equals_the_plain_reference_on_parts(grounder, seed):
    from reground_ppl.grounding.likelihood import GroundingLikelihood

    for k, smp in enumerate(generate_form_batch("part", 4, 70 + seed, None, 0.3)):
        scene = smp.world.to_scene(seed=k)
        lik = GroundingLikelihood(grounder, scene, smp.program, dtype=torch.float64)
        truth = [grounder.vocab.noun_channel(a.top_label) for a in scene.anchors]
        cfg = torch.tensor([truth] * 4)
        cfg[1:, 0] = torch.tensor([grounder.vocab.noun_channel(n) for n in ("cabinet", "mug", "caddy")])
        assert torch.allclose(lik.log_prob(cfg), lik.log_prob_plain(cfg), atol=1e-6), smp.program.layout()


def test_generated_part_worlds(grounder):
    from reground_ppl.grounding.train import accuracy

    data = generate_form_batch("part", 120, 17, None)
    assert accuracy(grounder, data, GridBuilder()) >= 0.95


# --- what cannot be grounded is said -------------------------------------------------------------------------


def test_a_part_as_the_object_to_move_is_refused_precisely():
    for text in ("pick up the top drawer of the cabinet", "put the back compartment of the caddy on the plate"):
        why = unsupported(parse_instruction(text))
        assert why.startswith("a part (") and "region of its whole" in why
        with pytest.raises(ProgramError, match="cannot execute a part"):
            program_refs(parse_instruction(text))
    why = unsupported(parse_instruction("put the mug in the second drawer from the top of the cabinet"))
    assert why is not None and "the part" in why
    for text in ("put the bowl in the top drawer of the cabinet", "pick up the book in the back compartment of the caddy",
                 "pick the akita black bowl in the top layer of the wooden cabinet and place it on the plate"):
        assert unsupported(parse_instruction(text)) is None, text


def _scene_file(tmp_path, anchors) -> str:
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({"anchors": anchors}))
    return str(path)


def test_cli_answers_for_parts(tmp_path, capsys):
    scene = _scene_file(tmp_path, [{"id": "cabinet-1", "position": [0.42, 0.02, 0.11], "labels": {"cabinet": 1.0}},
                                   {"id": "bowl-1", "position": [0.42, 0.02, 0.26], "labels": {"bowl": 1.0}}])
    assert main(["ground", scene, "pick up the top drawer of the cabinet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "a part ('drawer' of 'cabinet') as the object" in err[0]


def test_weights_without_the_part_module_say_so(tmp_path, grounder):
    from safetensors.torch import load, save

    from reground_ppl.grounding.forms_weights import load_forms, save_forms

    path = tmp_path / "forms.safetensors"
    save_forms(grounder.forms, path)
    data = path.read_bytes()
    header = json.loads(data[8:8 + int.from_bytes(data[:8], "little")])
    tensors = {k: v for k, v in load(data).items() if k not in PART_TENSORS}
    old = tmp_path / "old.safetensors"
    old.write_bytes(save(tensors, metadata=header["__metadata__"]))
    from reground_ppl.grounding.weights import sha256_of

    (tmp_path / "old.sha256").write_text(f"{sha256_of(old.read_bytes())}  old.safetensors\n")
    forms = load_forms(old)
    assert not forms.has_parts and load_forms(path).has_parts
    g = copy.copy(grounder).use_forms(forms)
    with pytest.raises(ProgramError, match="no trained part module"):
        _ground(g, CABINET, "pick up the bowl in the top drawer of the cabinet")
    assert _ground(g, CABINET, "pick up the leftmost bowl")["grounded"]  # the other forms still run


def test_forms_training_includes_the_part_module(grounder):
    """Two end-to-end steps of ``reground train --model forms``' loop: every scenario (the part one
    too) goes through the executor, and the part kernels start from their pre-training."""
    from reground_ppl.grounding.forms_train import FormsConfig, part_loss, part_targets, train_forms

    g = copy.copy(grounder)
    cfg = FormsConfig(seed=3, batch=2, max_steps=2, min_steps=1, eval_every=2, eval_samples=3, pretrain_steps=2,
                      part_pretrain_steps=150, calibration_samples=3)
    forms, record = train_forms(g, cfg)
    assert record["steps"] == 2 and "part" in record["curve"][-1]["accuracy"]
    assert forms.has_parts and float(part_loss(forms, part_targets(forms.shape[2]))) < 0.1
    assert record["pretrain_parts"]["steps"] == 150


def test_relabelling_through_a_part(grounder):
    """"put it in the back compartment of the caddy" with a box-or-caddy anchor: the part's whole is
    a referent, so the anchor is relabelled caddy and the book goes behind its centre."""
    from reground_ppl.reasoning.relabel import relabel

    scene = Scene((Anchor("box-1", (0.225, -0.225, 0.04), {"box": 0.6, "caddy": 0.4}),
                   Anchor("book-1", (0.5, 0.2, 0.03), {"book": 1.0}), Anchor("box-2", (0.6, 0.0, 0.04), {"box": 1.0})))
    result = relabel(scene, parse_instruction("pick up the book and put it in the back compartment of the caddy"),
                     grounder=grounder)
    doc = result.to_json()
    assert doc["map_configuration"]["box-1"] == "caddy" and doc["clarification"] is None
    assert max(doc["referents"][1], key=doc["referents"][1].get) == "box-1"  # the part's referent: its whole
    step = doc["grounding"]["steps"][1]
    assert step["reference"] == "box-1" and step["part"]["selector"] == "backmost" and step["position"][0] > 0.25


def test_a_region_destination_asks_no_question(grounder):
    """A place of the table is no anchor: "put it on the left side of the table" with things there
    is grounded, not answered with "do you mean the box or the book?"."""
    from reground_ppl.reasoning.relabel import relabel

    scene = Scene((Anchor("box-1", (0.225, 0.3, 0.04), {"box": 0.6, "caddy": 0.4}),
                   Anchor("book-1", (0.5, 0.2, 0.03), {"book": 1.0}), Anchor("box-2", (0.6, 0.35, 0.04), {"box": 1.0})))
    doc = relabel(scene, parse_instruction("pick up the book and put it on the left side of the table"),
                  grounder=grounder).to_json()
    assert doc["clarification"] is None and doc["outcome"] == "grounded", doc["reason"]
    assert doc["grounding"]["steps"][1]["reference"] == "table"


def test_the_loop_says_so_when_the_weights_lack_the_part_module(grounder):
    from reground_ppl.loop.loop import _cannot_yet

    program = parse_instruction("pick up the book and put it in the back compartment of the caddy")
    assert _cannot_yet(program, grounder) is None
    old = copy.copy(grounder).use_forms(Forms(grounder.vocab, grounder.shape))
    old.forms.has_parts = False
    assert "predate the part module" in _cannot_yet(program, old)
    assert _cannot_yet(parse_instruction("pick up the leftmost book"), old) is None


# --- the whole's extent: how far its parts reach --------------------------------------------------------


def test_a_whole_s_parts_reach_as_far_as_its_extent():
    from reground_ppl.grounding.semantics import part_reach

    assert (part_reach("caddy"), part_reach("cabinet"), part_reach("bowl"), part_reach(None)) == (3, 2, 1, 1)
    assert part_region("leftmost", (0, 3, 0), 3) and not part_region("leftmost", (0, 3, 0), 1)
    assert part_region("topmost", (2, -2, 1), 2) and not part_region("topmost", (3, 0, 1), 2)
    assert part_region("backmost", (2, 1, 0), 3) and not part_region("backmost", (0, 1, 0), 3)
    for w in PART_WORDS:
        assert not part_region(w, (0, 4, 0), 3)  # outside the largest footprint


WIDE = world(("caddy", (8, 8, 0)), ("mug", (8, 11, 0)), ("mug", (8, 5, 0)), ("mug", (13, 1, 0)))  # 15 cm out
DRAWER = world(("cabinet", (8, 8, 1)), ("bowl", (10, 8, 3)), ("bowl", (3, 12, 0)))  # 10 cm off its centre
SMALL = world(("box", (8, 8, 0)), ("mug", (8, 11, 0)), ("mug", (8, 5, 0)))


@pytest.mark.parametrize("w, text, cell", [
    (WIDE, "pick up the mug in the left compartment of the caddy", (8, 11, 0)),  # LIBERO's side compartment
    (WIDE, "pick up the mug in the right compartment of the caddy", (8, 5, 0)),
    (DRAWER, "pick up the bowl in the top drawer of the cabinet", (10, 8, 3)),  # LIBERO's drawer, 2 cells off
])
def test_parts_of_a_wide_whole_ground(grounder, w, text, cell):
    assert _oracle(w, text) == {SPEC.flat_index(cell)}
    doc = _ground(grounder, w, text)
    scene = w.to_scene(seed=0)
    assert doc["grounded"] and SPEC.cell_of(scene.anchor(doc["steps"][0]["target"]).position) == cell, doc


def test_a_small_whole_s_parts_stay_within_a_cell(grounder):
    text = "pick up the mug in the left compartment of the box"
    assert _oracle(SMALL, text) == frozenset()
    assert _ground(grounder, SMALL, text)["log_likelihood"] < -0.7


# --- a part said without its whole ---------------------------------------------------------------------


def test_a_part_without_its_whole_is_the_part_of_the_one_whole_that_has_it(grounder):
    from reground_ppl.reasoning.relabel import relabel

    text = "take the bowl from the top drawer"
    rel = parse_instruction(text).steps[0].refs()[0].relations[0]
    assert rel.object.part_of is not None and rel.object.part_of.noun == "cabinet"
    assert _oracle(CABINET, text) == {SPEC.flat_index((8, 8, 3))}
    doc = _ground(grounder, CABINET, text)
    assert doc["grounded"] and SPEC.cell_of(CABINET.to_scene(seed=0).anchor(doc["steps"][0]["target"]).position) == (8, 8, 3)
    two = world(("cabinet", (8, 8, 1)), ("bowl", (8, 8, 3)), ("cabinet", (3, 12, 1)), ("bowl", (3, 12, 3)))
    result = relabel(two.to_scene(seed=0), parse_instruction(text), grounder=grounder)
    assert result.clarification is not None or result.grounding["steps"][0]["target"] is None
    none = world(("bowl", (8, 8, 0)), ("plate", (3, 3, 0)))
    assert _ground(grounder, none, text)["grounded"] is False


def test_a_part_noun_without_side_or_whole_names_an_anchor(grounder, tmp_path, capsys):
    """"the drawer" alone (no side, no whole) stays a category: LIBERO writes "on the top of the
    drawer" for the cabinet itself, so it is not read as a part of the cabinet. With no anchor
    perceived as a drawer the answer is that nothing fits — exit 0, no traceback; with a side
    ("the top drawer") it is the cabinet's drawer."""
    assert parse_instruction("take the bowl from the drawer").steps[0].refs()[0].relations[0].object.part_of is None
    assert parse_instruction("put the wine bottle on the top of the drawer").steps[0].reference.noun == "drawer"
    scene = tmp_path / "cabinet.json"
    scene.write_text(json.dumps({"anchors": [
        {"id": "cabinet-1", "position": [0.45, 0.10, 0.11], "labels": {"cabinet": 0.9, "box": 0.1}},
        {"id": "bowl-1", "position": [0.45, 0.10, 0.17], "labels": {"bowl": 0.9}},
        {"id": "bowl-2", "position": [0.30, -0.20, 0.03], "labels": {"bowl": 0.9}}]}))
    assert main(["relabel", str(scene), "take the bowl from the drawer"]) == 0
    out, err = capsys.readouterr()
    assert "no object fits 'the drawer' (for a part of a cabinet, say 'the drawer of the cabinet')" in out
    assert "Traceback" not in out + err
    assert main(["ground", str(scene), "take the bowl from the drawer of the cabinet", "--json"]) == 0  # as hinted
    doc = json.loads(capsys.readouterr().out)
    assert doc["grounded"] and doc["steps"][0]["target"] == "bowl-1", doc
    assert main(["relabel", str(scene), "pick up the drawer"]) == 0  # the object to move: no hint of a part
    out = capsys.readouterr().out
    assert "no object fits 'the drawer' under any labelling" in out, out
    assert main(["ground", str(scene), "take the bowl from the top drawer", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grounded"] and doc["steps"][0]["target"] == "bowl-1", doc
