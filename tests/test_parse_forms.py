"""The parser's forms past the paper's grammar (issue 19), each compared with ``==`` to the program
it means; random mixtures of them parse or raise ParseError (never another exception), and every
program survives its JSON (what the command line's parse cache stores)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reground_ppl.errors import ParseError
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import IT, Operate, Pick, Place, Program, Ref, Relation, Selector


def R(noun, *parts, selector=None, part_of=None, count=None) -> Ref:
    adjs = [p for p in parts if isinstance(p, str)]
    rels = [p if isinstance(p, Relation) else Relation(p[0], p[1]) for p in parts if isinstance(p, (tuple, Relation))]
    return Ref.make(noun, adjs, rels, selector=selector, part_of=part_of, count=count)


def S(word, rank=1, reference=None) -> Selector:
    return Selector(word, rank, reference)


def P(*steps) -> Program:
    return Program(tuple(steps))


TABLE_MIDDLE = R("table", selector=S("middle"))

CASES = [
    # between, negation
    ("pick up the bowl between the plate and the ramekin",
     P(Pick(R("bowl", Relation("between", R("plate"), second=R("ramekin")))))),
    ("grab the bowl that is not next to the plate", P(Pick(R("bowl", Relation("next to", R("plate"), negated=True))))),
    ("grab the black bowl not between the plate and the ramekin",
     P(Pick(R("bowl", "black", Relation("between", R("plate"), True, R("ramekin")))))),
    # superlatives, ordinals, middle
    ("pick up the leftmost mug", P(Pick(R("mug", selector=S("leftmost"))))),
    ("pick up the left-most red mug", P(Pick(R("mug", "red", selector=S("leftmost"))))),
    ("pick up the mug on the far left", P(Pick(R("mug", selector=S("leftmost"))))),
    ("pick up the mug furthest to the left", P(Pick(R("mug", selector=S("leftmost"))))),
    ("pick up the mug on the very right", P(Pick(R("mug", selector=S("rightmost"))))),
    ("pick up the one closest to you", P(Pick(R("object", selector=S("frontmost"))))),
    ("pick up the front-most can", P(Pick(R("can", selector=S("frontmost"))))),
    ("pick up the mug farthest from you", P(Pick(R("mug", selector=S("backmost"))))),
    ("pick up the mug closest to the plate", P(Pick(R("mug", selector=S("closest", 1, R("plate")))))),
    ("pick up the nearest bowl to the plate", P(Pick(R("bowl", selector=S("closest", 1, R("plate")))))),
    ("pick up the bowl farthest from the plate", P(Pick(R("bowl", selector=S("farthest", 1, R("plate")))))),
    ("pick up the biggest bowl", P(Pick(R("bowl", selector=S("biggest"))))),
    ("pick up the smallest bowl", P(Pick(R("bowl", selector=S("smallest"))))),
    ("pick up the bigger bowl", P(Pick(R("bowl", selector=S("biggest"))))),  # of two: the comparative
    ("pick up the smaller red bowl", P(Pick(R("bowl", "red", selector=S("smallest"))))),
    ("pick up the second mug from the left", P(Pick(R("mug", selector=S("leftmost", 2))))),
    ("pick up the mug second from the left", P(Pick(R("mug", selector=S("leftmost", 2))))),  # after the noun
    ("pick up the red mug that is last from the front", P(Pick(R("mug", "red", selector=S("backmost"))))),
    ("pick up the first can from the front", P(Pick(R("can", selector=S("frontmost"))))),
    ("pick up the last can from the front", P(Pick(R("can", selector=S("backmost"))))),
    ("pick up the middle mug", P(Pick(R("mug", selector=S("middle"))))),
    # "near" / "far" before the noun select (nearest / farthest from the person), after it they relate
    ("pick up the near mug", P(Pick(R("mug", selector=S("closest"))))),
    ("pick up the far mug", P(Pick(R("mug", selector=S("farthest"))))),
    ("pick up the near red mug", P(Pick(R("mug", "red", selector=S("closest"))))),
    ("pick up the mug near the plate", P(Pick(R("mug", ("near", R("plate")))))),
    ("pick up the mug near you", P(Pick(R("mug", selector=S("frontmost"))))),  # the person: front edge
    ("pick up the one near me", P(Pick(R("object", selector=S("frontmost"))))),
    ("pick up the mug far from you", P(Pick(R("mug", selector=S("backmost"))))),
    ("put the mug near you", P(Place(R("mug"), "on", R("table", selector=S("frontmost"))))),
    # places of the table
    ("pick the bowl from table center", P(Pick(R("bowl", ("on", TABLE_MIDDLE))))),
    ("put the bowl in the middle of the table", P(Place(R("bowl"), "on", TABLE_MIDDLE))),
    ("put the bowl on the left side of the table", P(Place(R("bowl"), "on", R("table", selector=S("leftmost"))))),
    ("put the bowl at the back of the table", P(Place(R("bowl"), "on", R("table", selector=S("backmost"))))),
    ("put the mug on the right", P(Place(R("mug"), "on", R("table", selector=S("rightmost"))))),
    # "at" a place of the table is on it, as a destination and as a reference
    ("put the mug at the table center", P(Place(R("mug"), "on", TABLE_MIDDLE))),
    ("place the bowl at the center of the table", P(Place(R("bowl"), "on", TABLE_MIDDLE))),
    ("put it at the left side of the table", P(Place(IT, "on", R("table", selector=S("leftmost"))))),
    ("pick up the bowl at the table center", P(Pick(R("bowl", ("on", TABLE_MIDDLE))))),
    ("pick up the mug not at the middle of the table",
     P(Pick(R("mug", Relation("on", TABLE_MIDDLE, negated=True))))),
    # stacking, sources, containers, parts
    ("pick up the bowl on the box", P(Pick(R("bowl", ("on", R("box")))))),
    ("lift the bowl from the box", P(Pick(R("bowl", ("on", R("box")))))),
    ("take the milk from the basket", P(Pick(R("milk", ("in", R("basket")))))),
    ("pick up the bowl from the top of the cabinet", P(Pick(R("bowl", ("on top of", R("cabinet")))))),
    ("take the bowl off the top of the box", P(Pick(R("bowl", ("on top of", R("box")))))),
    ("lift the bowl from on top of the box and put it on the plate",
     P(Pick(R("bowl", ("on top of", R("box")))), Place(IT, "on", R("plate")))),
    ("put the soup and the ketchup in the basket",
     P(Place(R("alphabet_soup"), "in", R("basket")), Place(R("ketchup"), "in", R("basket")))),
    # a part said without its whole: the one category that has it (the vocabulary's "parts")
    ("take the bowl out of the top drawer",
     P(Pick(R("bowl", ("in", R("drawer", selector=S("topmost"), part_of=R("cabinet"))))))),
    ("put the ketchup into the basket", P(Place(R("ketchup"), "in", R("basket")))),
    ("put the bowl in the top drawer of the wooden cabinet",
     P(Place(R("bowl"), "in", R("drawer", selector=S("topmost"), part_of=R("cabinet"))))),
    ("open the cabinet's middle drawer", P(Operate("open", R("drawer", selector=S("middle"), part_of=R("cabinet"))))),
    # paraphrases: no particle, no article, object left out, beside, coordination
    ("take black bowl next to ramekin and place on plate",
     P(Pick(R("bowl", "black", ("next to", R("ramekin")))), Place(IT, "on", R("plate")))),
    ("grab the bowl beside the plate and set it on the box",
     P(Pick(R("bowl", ("beside", R("plate")))), Place(IT, "on", R("box")))),
    ("put both the alphabet soup and the tomato sauce in the basket",
     P(Place(R("alphabet_soup"), "in", R("basket")), Place(R("tomato_sauce"), "in", R("basket")))),
    ("put both moka pots on the stove", P(Place(R("moka_pot", selector=S("leftmost", 1), count=2), "on", R("stove")),
                                          Place(R("moka_pot", selector=S("leftmost", 2), count=2), "on", R("stove")))),
    ("put the yellow and white mug on the right plate",
     P(Place(R("mug", "white", "yellow"), "on", R("plate", selector=S("rightmost"))))),
    # other verbs
    ("open the top drawer", P(Operate("open", R("drawer", selector=S("topmost"), part_of=R("cabinet"))))),
    ("close the microwave", P(Operate("close", R("microwave")))),
    ("switch the stove on", P(Operate("turn_on", R("stove")))),
    ("turn off the stove", P(Operate("turn_off", R("stove")))),
    ("push the plate to the front of the stove", P(Operate("push", R("plate"), "in front of", R("stove")))),
    ("turn on the stove and put the frying pan on it",
     P(Operate("turn_on", R("stove")), Place(R("frying_pan"), "on", R("stove")))),
    ("put the bowl in the microwave and close it", P(Place(R("bowl"), "in", R("microwave")), Operate("close", R("microwave")))),
]


@pytest.mark.parametrize("text,expected", CASES, ids=[c[0][:50] for c in CASES])
def test_form(text, expected):
    program = parse_instruction(text)
    assert program == expected
    assert Program.from_json(program.to_json()) == program


def test_paper_programs_print_as_before():
    """No new field appears in the JSON of a program of the paper's grammar (CONTRACT.md)."""
    doc = parse_instruction("pick up the apple to the right of the black mug").to_json()
    assert doc == [{"action": "pick", "object": {"noun": "apple", "adjectives": [], "relations": [
        {"preposition": "right of", "object": {"noun": "mug", "adjectives": ["black"], "relations": []}}]}}]


PIECES = ["pick up", "put", "open", "close", "switch", "turn on", "push", "the", "both", "and", "not", "between",
          "from", "of", "to", "on", "in", "the left", "left", "leftmost", "second", "last", "middle", "closest to",
          "table", "center", "bowl", "plate", "ramekin", "drawer", "cabinet", "it", "them", "'s", "on the right",
          "yellow", "white", "mug", "akita", "wooden", "inside", "next to", "top", "front", "side", "stove", "off"]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.sampled_from(PIECES), min_size=1, max_size=14))
def test_mixtures_parse_or_say_why(pieces):
    text = " ".join(pieces)
    try:
        program = parse_instruction(text)
    except ParseError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert Program.from_json(program.to_json()) == program


def test_the_grammar_page_lists_every_spelling_of_the_superlatives_and_ordinals():
    """docs/guide/grammar.md's tables name every superlative and ordinal of the vocabulary with all
    its spellings (a word added to the vocabulary is documented with its grid semantics)."""
    from pathlib import Path

    from reground_ppl.vocabulary import vocabulary

    page = (Path(__file__).resolve().parents[1] / "docs" / "guide" / "grammar.md").read_text()
    rows = {line.split("|")[1].strip().strip("`"): line for line in page.splitlines() if line.startswith("| `")}
    vocab = vocabulary()
    for entry in (*vocab.superlatives, *vocab.ordinals):
        assert entry.name in rows, entry.name
        cells = [c.strip() for c in rows[entry.name].split("|")[-2].split(",")]
        for alias in entry.aliases:
            assert any(c == alias or c.startswith(alias + " (") for c in cells), (entry.name, alias)


def test_the_grammar_page_lists_every_new_noun_descriptor_and_verb():
    """docs/guide/grammar.md's "New words" tables name every noun past the paper's 101 (LIBERO's
    objects and fixtures, the table) with its WordNet id, every spelling and what "from X" reads as
    (in a container, else on), every descriptor with its spellings, and every verb phrase."""
    import json
    from pathlib import Path

    from reground_ppl.vocabulary import vocabulary

    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "guide" / "grammar.md").read_text()
    rows = {line.split("|")[1].strip().strip("`"): [c.strip() for c in line.split("|")[2:-1]]
            for line in page.splitlines() if line.startswith("| `")}
    doc = json.loads((root / "reground_ppl" / "data" / "vocabulary.json").read_text())
    new = [e for e in doc["nouns"] if e.get("source") == "libero" or e.get("place")]
    assert len(new) == 27
    for e in new:
        wordnet, spellings, source = rows[e["name"]]
        assert wordnet == (e["wordnet"] or "—"), e["name"]
        assert [a.strip() for a in spellings.split(",")] == (e["aliases"] or ["—"]), e["name"]
        assert source == ("in" if e.get("container") else "on"), e["name"]
    for e in doc["descriptors"]:
        spellings = rows[e["name"]][0]
        assert [a.strip() for a in spellings.split(",")] == (e["aliases"] or ["—"]), e["name"]
    for action, phrases in vocabulary().verbs:
        assert [a.strip() for a in rows[action][0].split(",")] == list(phrases), action


@pytest.mark.parametrize("text", ["put the mug at the plate", "pick up the bowl at the plate and put it on the box",
                                  "put the mug at the", "pick up the bowl at"])
def test_at_anything_but_a_place_of_the_table_is_refused(text):
    """"at" is no relation of the vocabulary: only "at" a place of the table (on it) parses."""
    with pytest.raises(ParseError, match="unexpected 'at'"):
        parse_instruction(text)
