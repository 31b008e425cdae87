"""The independent test scenes for the new forms (``grounding/forms_independent.py``, ``reground
bench forms``) and the command line's answers to bad or unanswerable instructions with the forms:
one ``error:`` line and exit 2 for a fault of the instruction, exit 0 and an answer (no referent,
or a question) for an instruction that describes nothing in the scene — never a traceback."""

from __future__ import annotations

import inspect
import json

import pytest

from reground_ppl.anchoring.scene import parse_scene
from reground_ppl.cli import main
from reground_ppl.errors import WeightsError
from reground_ppl.grounding import forms_independent
from reground_ppl.grounding.forms_independent import FORMS, NONE, independent_scenes
from reground_ppl.language.parse import parse_instruction


@pytest.mark.parametrize("form", FORMS)
def test_every_case_is_a_valid_scene_with_its_answer(form):
    cases = independent_scenes(form, 12, 3)
    assert len(cases) == 12 and cases == independent_scenes(form, 12, 3)  # seeded
    for case in cases:
        scene = parse_scene(case.scene)
        program = parse_instruction(case.instruction)
        if form == "into":  # a put in a container: the answer is where the place step puts it
            _, container, reach = case.expected.split(":")
            assert program.steps[-1].action == "place" and program.steps[-1].reference.noun == container.split("-")[0]
            assert container in scene.ids and int(reach) >= 1
            continue
        assert program.steps[0].action == "pick"
        if form == "none":
            assert case.expected == NONE
            continue
        assert case.expected in scene.ids
        assert program.steps[0].object.noun == case.expected.rsplit("-", 1)[0]


def test_wide_wholes_keep_their_parts_on_the_table():
    """A caddy's compartments reach 15 cm out: its centre stays that far from the table's edge, and
    the parts' contents lie 4–14.5 cm out (compartments) or up to 7 cm off centre (drawers)."""
    cases = independent_scenes("part", 200, 0)
    offsets = []
    for case in cases:
        scene = parse_scene(case.scene)  # every position inside the workspace
        whole = next(a for a in scene.anchors if a.top_label in ("caddy", "cabinet"))
        target = scene.anchor(case.expected)
        offsets.append((whole.top_label, max(abs(target.position[0] - whole.position[0]),
                                             abs(target.position[1] - whole.position[1]))))
    assert max(d for w, d in offsets if w == "caddy") > 0.12  # LIBERO's side compartments, 14.5 cm out
    assert max(d for w, d in offsets if w == "cabinet") > 0.05  # a drawer's content off the cabinet's centre


def test_containers_have_things_at_the_rim_just_outside_and_stacked():
    """Baskets, trays and bowls (reaches 2, 3, 1) with the target at the centre, over the footprint,
    at the rim or on a box inside; the other one a cell past the rim, on a box outside or away."""
    from reground_ppl.grounding.semantics import container_reach, contains
    from reground_ppl.frame import GridSpec

    spec = GridSpec()
    cases = independent_scenes("contain", 120, 0)
    seen = set()
    for case in cases:
        scene = parse_scene(case.scene)
        box = next(a for a in scene.anchors if a.top_label in ("basket", "tray", "bowl"))
        c, reach = spec.cell_of(box.position), container_reach(box.top_label)
        target = spec.cell_of(scene.anchor(case.expected).position)
        inside = contains(tuple(p - q for p, q in zip(target, c)), reach)
        assert inside != ("not" in case.instruction), case
        seen.add((box.top_label, case.note.split(", ")[1], case.note.split(", ")[2]))
    assert {w for w, _, _ in seen} == {"basket", "tray", "bowl"}
    assert {k for _, k, _ in seen} == {"centre", "footprint", "rim", "stacked"}
    assert {o for _, _, o in seen} == {"the other just outside", "the other stacked outside", "the other elsewhere"}


def test_the_generator_does_not_use_the_training_worlds():
    src = inspect.getsource(forms_independent)
    assert "forms_data" not in src.split('"""', 2)[2] and "_Builder" not in src


def test_layouts_cover_edges_spacings_and_stacks():
    rows = independent_scenes("ordinal", 60, 0)
    xs = [a["position"][0] for c in rows for a in c.scene["anchors"]]
    ys = [a["position"][1] for c in rows for a in c.scene["anchors"]]
    assert min(xs) < 0.05 and max(xs) > 0.75 and min(ys) < -0.35 and max(ys) > 0.35  # the table's edges
    notes = {c.note for c in rows}
    assert {"row along x 0.05 m", "row along y 0.30 m"} <= notes  # 5 cm and 30 cm spacings
    stacks = independent_scenes("stack", 10, 0)
    assert all(any(a["position"][2] > 0.075 for a in c.scene["anchors"]) for c in stacks)  # two high


def _grounder():
    from reground_ppl.grounding.weights import load_grounder

    try:
        g = load_grounder()
        g.forms  # noqa: B018
    except WeightsError as exc:
        pytest.skip(f"no shipped weights: {exc}")
    return g


def test_bench_forms_reports_each_form(capsys):
    _grounder()
    assert main(["bench", "forms", "--scenes", "3", "--forms", "between,middle,part", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["forms"]) | set(doc.get("not_run", {})) == {"between", "middle", "part"}
    assert all(r["scenes"] == 3 and 0.0 <= r["accuracy"] <= 1.0 for r in doc["forms"].values())
    assert doc["forms_weights_sha256"] and len(doc["forms_weights_sha256"]) == 64


def test_bench_forms_bad_arguments(capsys):
    assert main(["bench", "forms", "--forms", "between,sideways"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --forms: unknown form 'sideways'")


# --- bad and unanswerable instructions through the command line ----------------------------------


def _scene(tmp_path, *anchors) -> str:
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({"anchors": [{"id": i, "position": p, "labels": {i.rsplit("-", 1)[0]: 1.0}}
                                            for i, p in anchors]}))
    return str(path)


TWO_MUGS = (("mug-1", [0.30, 0.10, 0.04]), ("mug-2", [0.30, -0.10, 0.04]), ("plate-1", [0.60, 0.0, 0.01]))


@pytest.mark.parametrize("command", ["ground", "relabel"])
@pytest.mark.parametrize("text, fault", [
    ("pick up the mug between the plate", "'between' needs two objects"),
    ("pick up the second mug", "say where to count from"),
    ("pick up the mug between", "'between' has no objects"),
    ("pick up the top drawer of the plate", "as the object to move"),
])
def test_a_fault_of_the_instruction_is_one_error_line(tmp_path, capsys, command, text, fault):
    _grounder()
    assert main([command, _scene(tmp_path, *TWO_MUGS), text]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("error: ") and fault in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("text", ["pick up the third mug from the left", "pick up the middle mug",
                                  "pick up the mug in the top drawer of the cabinet"])
def test_an_instruction_that_describes_nothing_is_an_answer(tmp_path, capsys, text):
    if "drawer" in text and not getattr(_grounder().forms, "has_parts", True):
        pytest.skip("the shipped forms weights predate the part module")
    scene = _scene(tmp_path, *TWO_MUGS)
    assert main(["ground", scene, text, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grounded"] is False or doc["log_likelihood"] < -0.7, doc
    assert main(["relabel", scene, text, "--json"]) == 0
    rel = json.loads(capsys.readouterr().out)
    assert rel["clarification"] is not None or rel["grounding"]["grounded"] is False or \
        rel["grounding"]["log_likelihood"] < -0.7, rel


def test_not_on_the_table_when_every_bowl_is(tmp_path, capsys):
    _grounder()
    scene = _scene(tmp_path, ("bowl-1", [0.30, 0.10, 0.03]), ("bowl-2", [0.30, -0.15, 0.03]),
                   ("plate-1", [0.60, 0.0, 0.01]))
    assert main(["relabel", scene, "pick up the bowl not on the table", "--json"]) == 0
    rel = json.loads(capsys.readouterr().out)
    assert rel["clarification"] is not None or rel["grounding"]["log_likelihood"] < -0.7, rel


# --- "near" / "far" before a noun, and ties of a superlative or an ordinal --------------------------


def test_the_near_mug_is_the_one_nearest_the_person(tmp_path, capsys):
    """"the near mug" selects (closest to the person at the front edge, low x); "the far mug" the
    backmost one; the person's side decides, not the plate."""
    _grounder()
    scene = _scene(tmp_path, ("mug-1", [0.20, 0.15, 0.04]), ("mug-2", [0.55, -0.10, 0.04]),
                   ("plate-1", [0.60, 0.20, 0.01]))
    for text, want in (("pick up the near mug", "mug-1"), ("pick up the far mug", "mug-2")):
        assert main(["ground", scene, text, "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["grounded"] and doc["steps"][0]["target"] == want, (text, doc)


TIED = (("mug-1", [0.30, 0.20, 0.04]), ("mug-2", [0.20, 0.00, 0.04]), ("mug-3", [0.50, 0.00, 0.04]),
        ("plate-1", [0.65, 0.25, 0.01]))  # mug-2 and mug-3 level across the table, mug-1 left of both


@pytest.mark.parametrize("scene_anchors, text", [
    (TWO_MUGS, "pick up the near mug"),  # both mugs level along the depth: no nearest
    (TWO_MUGS, "pick up the mug closest to you"),
    (TIED, "pick up the second mug from the left"),  # two share the second rank
    (TIED, "pick up the rightmost mug"),  # two share the first from the right
], ids=["near-level", "closest-to-you-level", "second-tied", "rightmost-tied"])
def test_a_tie_of_a_superlative_or_ordinal_is_a_question_or_no_referent(tmp_path, capsys, scene_anchors, text):
    """Objects level along a superlative's axis share its rank (``semantics.select``): no one
    referent, so grounding does not pick one with confidence and relabelling asks which (or says
    nothing fits) — exit 0, never a traceback, never a confident pick."""
    _grounder()
    scene = _scene(tmp_path, *scene_anchors)
    assert main(["ground", scene, text, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grounded"] is False or doc["log_likelihood"] < -0.7, doc
    assert main(["relabel", scene, text]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert "Do you mean" in out or "no object fits" in out, out
