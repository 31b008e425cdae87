"""Grid semantics of the forms past the paper's grammar (issue 19), on scenes written here by hand
— never generated, never trained on: edge cells, rows of three, spacings of 5–30 cm (1–6 cells of
5 cm), stacks two high. Each instruction is parsed (spaCy) and its referring expression resolved by
the synthetic data's oracle (:func:`~reground_ppl.grounding.data.resolve`), whose relation and
selector meanings are :mod:`reground_ppl.grounding.semantics`."""

from __future__ import annotations

import pytest

from reground_ppl.errors import ProgramError
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import Obj, World, resolve
from reground_ppl.grounding.semantics import between, select, table_place
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import program_refs, unsupported

SPEC = GridSpec()


def world(*objects) -> World:
    """Objects as (category, cell) or (category, cell, colour, size)."""
    objs = []
    for o in objects:
        cat, cell = o[0], o[1]
        colour = o[2] if len(o) > 2 else "white"
        size = o[3] if len(o) > 3 else "small"
        objs.append(Obj(cat, colour, size, "round", cell))
    return World(objs, SPEC)


def target(w: World, instruction: str) -> set[tuple[int, int, int]]:
    """The cells the instruction's first expression picks out."""
    step = parse_instruction(instruction).steps[0]
    ref = step.refs()[0]
    return {SPEC.unflat(c) for c in resolve(w, ref)[0]}


ROW = world(("mug", (5, 3, 0)), ("mug", (5, 8, 0)), ("mug", (5, 13, 0)), ("plate", (12, 8, 0)))  # +y is left


@pytest.mark.parametrize("text,cell", [
    ("pick up the leftmost mug", (5, 13, 0)),
    ("pick up the mug on the far left", (5, 13, 0)),
    ("pick up the left mug", (5, 13, 0)),
    ("pick up the rightmost mug", (5, 3, 0)),
    ("pick up the middle mug", (5, 8, 0)),
    ("pick up the mug in the middle", (5, 8, 0)),
    ("pick up the second mug from the left", (5, 8, 0)),
    ("pick up the third mug from the left", (5, 3, 0)),
    ("pick up the last mug from the left", (5, 3, 0)),
    ("pick up the first mug from the right", (5, 3, 0)),
    ("pick up the mug closest to the plate", (5, 8, 0)),
])
def test_row_of_three(text, cell):
    assert target(ROW, text) == {cell}


def test_row_of_two_has_no_middle_and_no_third():
    w = world(("mug", (5, 3, 0)), ("mug", (5, 8, 0)))
    assert target(w, "pick up the middle mug") == set()
    assert target(w, "pick up the third mug from the left") == set()
    assert target(w, "pick up the second mug from the left") == {(5, 3, 0)}


def test_edge_cells():
    w = world(("can", (0, 0, 0)), ("can", (15, 15, 0)), ("can", (0, 15, 0)))
    assert target(w, "grab the can closest to you") == {(0, 0, 0), (0, 15, 0)}  # a tie: no one referent
    assert target(w, "grab the rightmost can") == {(0, 0, 0)}
    assert target(w, "grab the can farthest from you") == {(15, 15, 0)}
    assert target(w, "grab the first can from the front") == {(0, 0, 0), (0, 15, 0)}
    assert target(w, "grab the last can from the front") == {(15, 15, 0)}


@pytest.mark.parametrize("gap", [1, 2, 3, 4, 5, 6])  # 5–30 cm between plate and ramekin
def test_between_at_every_spacing(gap):
    w = world(("plate", (6, 4, 0)), ("ramekin", (6, 4 + gap, 0)), ("bowl", (6, 4 + gap // 2, 0)),
              ("bowl", (12, 4 + gap // 2, 0)))
    expect = {(6, 4 + gap // 2, 0)} if gap >= 2 else set()  # 5 cm apart: no cell between them
    assert target(w, "pick up the bowl between the plate and the ramekin") == expect
    assert target(w, "pick up the bowl between the ramekin and the plate") == expect  # either order
    if gap >= 2:
        assert target(w, "pick up the bowl not between the plate and the ramekin") == {(12, 4 + gap // 2, 0)}


def test_negation_and_the_table():
    w = world(("bowl", (5, 5, 0)), ("plate", (5, 6, 0)), ("bowl", (12, 12, 0)))
    assert target(w, "pick up the bowl that is not next to the plate") == {(12, 12, 0)}
    assert target(w, "pick up the bowl next to the plate") == {(5, 5, 0)}
    assert target(w, "pick up the bowl not on the table") == set()  # every bowl is: no referent


def test_stacks_two_high():
    w = world(("box", (4, 4, 0)), ("bowl", (4, 4, 1)), ("bowl", (9, 9, 0)))
    assert target(w, "pick up the bowl on the box") == {(4, 4, 1)}
    assert target(w, "lift the bowl from the box") == {(4, 4, 1)}
    assert target(w, "pick up the bowl on the table") == {(9, 9, 0)}
    assert target(w, "pick up the bowl not on the table") == {(4, 4, 1)}
    assert target(w, "pick up the topmost bowl") == {(4, 4, 1)}


def test_places_of_the_table():
    w = world(("bowl", (8, 8, 0)), ("bowl", (8, 14, 0)), ("bowl", (1, 8, 0)))
    assert target(w, "pick the bowl from table center") == {(8, 8, 0)}
    assert target(w, "pick up the bowl in the middle of the table") == {(8, 8, 0)}
    assert target(w, "pick up the bowl on the left side of the table") == {(8, 14, 0)}
    assert target(w, "pick up the bowl at the front of the table") == {(1, 8, 0)}


def test_biggest_and_containers():
    w = world(("bowl", (3, 3, 0), "red", "big"), ("bowl", (9, 3, 0), "red", "small"), ("basket", (12, 12, 0)),
              ("milk", (12, 12, 0)))
    assert target(w, "pick up the biggest bowl") == {(3, 3, 0)}
    assert target(w, "pick up the smallest bowl") == {(9, 3, 0)}
    assert target(w, "take the milk from the basket") == {(12, 12, 0)}  # a container: "from" = in


def test_semantics_functions_directly():
    assert between((5, 5, 0), (5, 2, 0), (5, 8, 0)) and not between((5, 9, 0), (5, 2, 0), (5, 8, 0))
    assert between((6, 5, 0), (5, 2, 0), (5, 8, 0)) and not between((7, 5, 0), (5, 2, 0), (5, 8, 0))
    assert table_place("leftmost", (0, 15, 0), (16, 16, 4)) and not table_place("leftmost", (0, 5, 0), (16, 16, 4))
    assert select("middle", 1, [(0, 1, 0), (0, 5, 0), (0, 9, 0)]) == {(0, 5, 0)}


def test_the_grounder_says_what_it_cannot_do_yet(tmp_path):
    for text, said in [("open the top drawer of the cabinet", "open"),
                       ("pick up the top drawer of the cabinet", "a part"),
                       ("pick up both moka pots", "at once")]:
        program = parse_instruction(text)
        assert said in unsupported(program)
        with pytest.raises(ProgramError, match="cannot execute"):
            program_refs(program)
    for text in ("pick up the bowl between the plate and the cup", "pick up the leftmost mug",
                 "pick up the bowl that is not next to the plate", "pick up the red mug and put it in the bowl"):
        assert unsupported(parse_instruction(text)) is None  # the forms' modules execute them
    # LIBERO's nouns are on the grid; a vocabulary that marks one "grid": false (parse-only) gets the
    # grounder's "no grid channel" answer for it
    ketchup = parse_instruction("pick up the ketchup and put it in the basket")
    assert unsupported(ketchup) is None
    assert "'ketchup' (no grid channel" in unsupported(ketchup, _parse_only("ketchup", tmp_path))


def _parse_only(noun: str, folder):
    import json
    from importlib import resources

    from reground_ppl.vocabulary import load_vocabulary
    doc = json.loads(resources.files("reground_ppl").joinpath("data/vocabulary.json").read_text())
    next(n for n in doc["nouns"] if n["name"] == noun)["grid"] = False
    path = folder / "vocabulary.json"
    path.write_text(json.dumps(doc))
    return load_vocabulary(str(path))


def test_the_loop_answers_what_it_cannot_do_yet():
    from reground_ppl.loop.loop import _cannot_yet

    assert _cannot_yet(parse_instruction("turn on the stove")) == \
        "I cannot do that yet: the grounder does not execute the action 'turn_on'."
    assert _cannot_yet(parse_instruction("pick up the red mug and put it in the bowl")) is None
