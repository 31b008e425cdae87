"""The instruction parser (paper §2.2 "Parser"): English → module Program, compared with ``==``."""

from __future__ import annotations

import random

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from reground_ppl.errors import ParseError
from reground_ppl.language import parse_instruction as parse_from_package
from reground_ppl.language.parse import MAX_LENGTH, parse_instruction
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.language.render import render_instruction, renderable
from reground_ppl.vocabulary import vocabulary

V = vocabulary()


def R(noun: str, *parts) -> Ref:
    """R("apple", ("right of", R("mug", "black"))): strings are adjectives, pairs are relations."""
    adjs = [p for p in parts if isinstance(p, str)]
    rels = [Relation(p[0], p[1]) for p in parts if isinstance(p, tuple)]
    return Ref.make(noun, adjs, rels)


def P(*steps) -> Program:
    return Program(tuple(steps))


# --- instructions as people say them ------------------------------------------------------------
CASES = [
    # the paper's example (CONTRACT.md) and plain picks
    ("pick up the apple to the right of the black mug", P(Pick(R("apple", ("right of", R("mug", "black")))))),
    ("pick up the red mug", P(Pick(R("mug", "red")))),
    ("grab the ball", P(Pick(R("ball")))),
    ("Could you please hand me the small blue bowl?", P(Pick(R("bowl", "blue", "small")))),
    ("take the remote control next to the keyboard", P(Pick(R("remote_control", ("next to", R("keyboard")))))),
    ("get me the cell phone that is on the book", P(Pick(R("mobile_phone", ("on", R("book")))))),
    ("fetch the mixing bowl behind the pot", P(Pick(R("mixing_bowl", ("behind", R("pot")))))),
    ("lift the tape measure, please", P(Pick(R("tape_measure")))),
    ("please grab the garlic press in front of the grater", P(Pick(R("garlic_press", ("in front of", R("grater")))))),
    ("PICK UP THE GREEN APPLE!!!", P(Pick(R("apple", "green")))),
    ("   pick   up    the    cup   ", P(Pick(R("cup")))),
    ("would you mind picking up the scissors?", P(Pick(R("scissors")))),
    ("pick the banana up", P(Pick(R("banana")))),
    ("bring me the coffee mug", P(Pick(R("mug")))),
    ("hey robot, could you pick up the black pot?", P(Pick(R("pot", "black")))),
    ("I want you to pick up the small yellow lemon under the sieve", P(Pick(R("lemon", "yellow", "small", ("under", R("sieve")))))),
    ("could you grab the grey mouse next to the keyboard", P(Pick(R("mouse", "gray", ("next to", R("keyboard")))))),
    ("pick up the big red round ball", P(Pick(R("ball", "red", "big", "round")))),
    ("collect the tiny turquoise cube", P(Pick(R("block", "cyan", "small")))),
    ("retrieve the very large spherical melon", P(Pick(R("melon", "large", "spherical")))),
    # chains, relative clauses, several relations
    ("pick up the mug left of the pot behind the bowl",
     P(Pick(R("mug", ("left of", R("pot", ("behind", R("bowl")))))))),
    ("pick up the cup left of the plate and behind the bowl",
     P(Pick(R("cup", ("left of", R("plate")), ("behind", R("bowl")))))),
    ("grab the cup that is next to the plate", P(Pick(R("cup", ("next to", R("plate")))))),
    ("take the mug which is behind the bowl", P(Pick(R("mug", ("behind", R("bowl")))))),
    ("pick up the mug located behind the bowl", P(Pick(R("mug", ("behind", R("bowl")))))),
    ("pick up the cup that's to the left of the plate that is behind the bowl",
     P(Pick(R("cup", ("left of", R("plate", ("behind", R("bowl")))))))),
    ("pick up the mug that is black", P(Pick(R("mug", "black")))),
    ("pick up the cup that is red and next to the plate", P(Pick(R("cup", "red", ("next to", R("plate")))))),
    ("grab the fish which is on the plate", P(Pick(R("fish", ("on", R("plate")))))),
    ("pick up the cup in front and to the left of the plate", P(Pick(R("cup", ("front left of", R("plate")))))),
    ("hand me the item on the left side of the box", P(Pick(R("object", ("left of", R("box")))))),
    ("grab the salt shaker next to the pepper", P(Pick(R("shaker", ("next to", R("pepper")))))),
    ("pick up the little green thing near the big bottle",
     P(Pick(R("object", "green", "little", ("near", R("bottle", "big")))))),
    ("give me the pen that is sitting at the back of the notebook",
     P(Pick(R("pen", ("behind", R("notebook")))))),
    ("could you get the spoon, which is inside the mug?", P(Pick(R("spoon", ("inside", R("mug")))))),
    ("grab the knife on the right hand side of the bread",
     P(Pick(R("knife", ("right of", R("bread")))))),
    ("fetch the key close to the watch and far from the phone",
     P(Pick(R("key", ("close to", R("watch")), ("far from", R("telephone")))))),
    # colour or noun: orange, lime
    ("pick up the orange ball", P(Pick(R("ball", "orange")))),
    ("pick up the orange", P(Pick(R("orange")))),
    ("pick up the big orange", P(Pick(R("orange", "big")))),
    ("pick up the lime cup", P(Pick(R("cup", "green")))),
    ("grab the lime", P(Pick(R("lime")))),
    ("grab the orange one", P(Pick(R("object", "orange")))),
    ("take the orange orange", P(Pick(R("orange", "orange")))),
    ("pick up the orange-coloured bag", P(Pick(R("bag", "orange")))),
    # names that are also verbs, modals, plurals
    ("give me the glasses", P(Pick(R("glasses")))),
    ("take the glass", P(Pick(R("glass")))),
    ("pick up the apples", P(Pick(R("apple")))),
    ("take the pepper", P(Pick(R("pepper")))),
    ("can you pick up the can?", P(Pick(R("can")))),
    ("pick up the squash beside the case", P(Pick(R("squash", ("beside", R("case")))))),
    ("grab the tape in front of the speaker", P(Pick(R("tape", ("in front of", R("speaker")))))),
    ("pick up the timer far from the opener", P(Pick(R("timer", ("far from", R("opener")))))),
    ("get the bean near the bulb", P(Pick(R("bean", ("near", R("bulb")))))),
    ("take the skin under the block", P(Pick(R("skin", ("under", R("block")))))),
    ("pick up the toy in the bag", P(Pick(R("toy", ("in", R("bag")))))),
    ("pick up the smartphone near the charger", P(Pick(R("mobile_phone", ("near", R("charger")))))),
    ("take the monitor", P(Pick(R("screen")))),
    ("get the headphones", P(Pick(R("earphone")))),
    ("pick up the light bulb", P(Pick(R("bulb")))),
    ("take the flower pot", P(Pick(R("flowerpot")))),
    ("pick up the remote", P(Pick(R("remote_control")))),
    ("grab the bottle opener next to the bottle", P(Pick(R("opener", ("next to", R("bottle")))))),
    ("pick up the spatual", P(Pick(R("spatula")))),
    # place verbs
    ("put the ball in front of the mug", P(Place(R("ball"), "in front of", R("mug")))),
    ("put the ball that is next to the cup on the plate",
     P(Place(R("ball", ("next to", R("cup"))), "on", R("plate")))),
    ("move the can to the left of the bowl", P(Place(R("can"), "left of", R("bowl")))),
    ("move the apple onto the plate", P(Place(R("apple"), "on", R("plate")))),
    ("put the spoon into the mug", P(Place(R("spoon"), "in", R("mug")))),
    ("could you put the knife to the right of the fork, please", P(Place(R("knife"), "right of", R("fork")))),
    ("can you place the book at the back of the box", P(Place(R("book"), "behind", R("box")))),
    ("put the pen close to the notebook", P(Place(R("pen"), "close to", R("notebook")))),
    ("set the cup down on the plate", P(Place(R("cup"), "on", R("plate")))),
    ("lay the spatula next to the pan", P(Place(R("spatula"), "next to", R("pan")))),
    ("put the eggplant above the pot", P(Place(R("eggplant"), "above", R("pot")))),
    ("place the bottle opener inside the box", P(Place(R("opener"), "inside", R("box")))),
    ("put the red block on top of the blue block", P(Place(R("block", "red"), "on top of", R("block", "blue")))),
    ("put the lime in front of the orange cup", P(Place(R("lime"), "in front of", R("cup", "orange")))),
    ("put the lemon on the left of the orange", P(Place(R("lemon"), "left of", R("orange")))),
    ("put the ball down in front of the can", P(Place(R("ball"), "in front of", R("can")))),
    ("place the pencil alongside the ruler", P(Place(R("pencil"), "next to", R("ruler")))),
    ("put the cheese away from the bread", P(Place(R("cheese"), "away from", R("bread")))),
    ("put the earphones in the case", P(Place(R("earphone"), "in", R("case")))),
    ("put the apple that is left of the mug into the bowl that is next to the plate",
     P(Place(R("apple", ("left of", R("mug"))), "in", R("bowl", ("next to", R("plate")))))),
    ("I'd like you to move the white egg which is by the jar to the back right of the pan",
     P(Place(R("egg", "white", ("by", R("jar"))), "back right of", R("pan")))),
    # "it" and two steps
    ("put it next to the cup", P(Place(IT, "next to", R("cup")))),
    ("drop that in the bowl", P(Place(IT, "in", R("bowl")))),
    ("place this one on top of the book", P(Place(IT, "on top of", R("book")))),
    ("set that one down beside the candle", P(Place(IT, "beside", R("candle")))),
    ("Leave it far from the knife.", P(Place(IT, "far from", R("knife")))),
    ("move it closer to the mug", P(Place(IT, "close to", R("mug")))),
    ("put it to the front right of the bowl", P(Place(IT, "front right of", R("bowl")))),
    ("put it on the plate next to the cup", P(Place(IT, "on", R("plate", ("next to", R("cup")))))),
    ("pick up the ball and put it on the plate", P(Pick(R("ball")), Place(IT, "on", R("plate")))),
    ("grab the mug, then drop it behind the bowl", P(Pick(R("mug")), Place(IT, "behind", R("bowl")))),
    ("grab the can, and then put it behind the bottle", P(Pick(R("can")), Place(IT, "behind", R("bottle")))),
    ("Take the tomato. Then put it in the bowl.", P(Pick(R("tomato")), Place(IT, "in", R("bowl")))),
    ("move the watch onto the book and then pick up the pen",
     P(Place(R("watch"), "on", R("book")), Pick(R("pen")))),
    ("put the cherry in the mixing bowl and then pick up the knife",
     P(Place(R("cherry"), "in", R("mixing_bowl")), Pick(R("knife")))),
    ("first take the purple plum that is near the peach, then place it under the lettuce",
     P(Pick(R("plum", "purple", ("near", R("peach")))), Place(IT, "under", R("lettuce")))),
    ("please get the brown potato and drop this one in front of the onion!",
     P(Pick(R("potato", "brown")), Place(IT, "in front of", R("onion")))),
    ("pick up the cucumber beside the carrot; after that, put it onto the flat plate",
     P(Pick(R("cucumber", ("beside", R("carrot")))), Place(IT, "on", R("plate", "flat")))),
]


def test_at_least_sixty_distinct_cases():
    texts = [t for t, _ in CASES]
    assert len(set(texts)) == len(texts) >= 60


@pytest.mark.parametrize("text,expected", CASES, ids=[t[:60] for t, _ in CASES])
def test_instruction(text, expected):
    assert parse_instruction(text) == expected


def test_package_entry_point_and_validity():
    p = parse_from_package("pick up the apple to the right of the black mug")
    assert p == CASES[0][1]
    assert p.layout() == "Locate(And(Detect[apple], Shift[right of](Locate?(And(Detect[mug], Detect[black])))))"
    assert Program.from_json(p.to_json()) == p


# --- every word of the vocabulary -------------------------------------------------------------------
def _spellings(entries):
    return [(s, e.name) for e in entries for s in (e.name.replace("_", " "), *e.aliases)]


# nouns of objects: the table has a grid channel too but is a place, not an object ("on the table" is
# its surface, never "the table" as a referent; its forms: tests/test_parse_forms.py)
OBJECT_NOUNS = [n for n in V.nouns if not n.place]


PICK_VERBS = [v for v in V.verbs_of("pick")]
PLACE_VERBS = [v for v in V.verbs_of("place")]


@pytest.mark.parametrize("verb", PICK_VERBS)
def test_every_pick_verb(verb):
    assert parse_instruction(f"{verb} the red mug") == P(Pick(R("mug", "red")))
    assert parse_instruction(f"could you {verb} the cup left of the bowl?") == \
        P(Pick(R("cup", ("left of", R("bowl")))))


@pytest.mark.parametrize("verb", PLACE_VERBS)
def test_every_place_verb(verb):
    assert parse_instruction(f"{verb} the ball on the plate") == P(Place(R("ball"), "on", R("plate")))
    assert parse_instruction(f"pick up the cup and {verb} it next to the bowl") == \
        P(Pick(R("cup")), Place(IT, "next to", R("bowl")))


@pytest.mark.parametrize("spelling,name", _spellings(V.prepositions))
def test_every_preposition_spelling(spelling, name):
    assert parse_instruction(f"pick up the cup {spelling} the plate") == P(Pick(R("cup", (name, R("plate")))))
    assert parse_instruction(f"grab the cup that is {spelling} the red box") == \
        P(Pick(R("cup", (name, R("box", "red")))))
    assert parse_instruction(f"put the ball {spelling} the box") == P(Place(R("ball"), name, R("box")))
    assert parse_instruction(f"put it {spelling} the mug that is {spelling} the pot") == \
        P(Place(IT, name, R("mug", (name, R("pot")))))


@pytest.mark.parametrize("spelling,name", _spellings(OBJECT_NOUNS))
def test_every_noun_spelling(spelling, name):
    assert parse_instruction(f"pick up the {spelling}") == P(Pick(R(name)))
    assert parse_instruction(f"pick up the big {spelling} left of the {spelling}") == \
        P(Pick(R(name, "big", ("left of", R(name)))))
    assert parse_instruction(f"put the red {spelling} that is behind the cup on the {spelling}") == \
        P(Place(R(name, "red", ("behind", R("cup"))), "on", R(name)))
    assert parse_instruction(f"grab the {spelling} and drop it next to the small {spelling}") == \
        P(Pick(R(name)), Place(IT, "next to", R(name, "small")))


@pytest.mark.parametrize("spelling,name", _spellings(V.adjectives))
def test_every_adjective_spelling(spelling, name):
    assert parse_instruction(f"pick up the {spelling} cup") == P(Pick(R("cup", name)))
    assert parse_instruction(f"pick up the big {spelling} thing") == P(Pick(R("object", "big", name)))
    assert parse_instruction(f"grab the mug that is {spelling}") == P(Pick(R("mug", name)))
    assert parse_instruction(f"put the ball on the {spelling} one") == P(Place(R("ball"), "on", R("object", name)))


@pytest.mark.parametrize("noun", ["apple", "cherry", "knife", "box", "tomato", "peach", "pepper shaker", "glove"])
def test_plurals_read_as_the_noun(noun):
    plural = {"cherry": "cherries", "knife": "knives", "box": "boxes", "tomato": "tomatoes",
              "peach": "peaches", "pepper shaker": "pepper shakers"}.get(noun, noun + "s")
    assert parse_instruction(f"pick up the {plural}") == P(Pick(R(V.canonical_noun(noun))))


def test_glasses_is_not_glass():
    assert parse_instruction("pick up the glasses") != parse_instruction("pick up the glass")


# --- bad input --------------------------------------------------------------------------------------
BAD = [
    ("pick up the spaceship", "spaceship"),
    ("the red mug", "no action verb"),
    ("put the ball", "destination"),
    ("", "empty"),
    ("   \t\n ", "empty"),
    ("pick up " + "the red mug " * 50, "500"),
    ("pick up the ball left of", "left of"),
    ("pick up the shiny ball", "shiny"),
    ("throw the ball", "throw"),
    ("pick it up", "'it'"),
    ("move the ball to the", "destination"),
    ("pick up the ball and", "dangling 'and'"),
    ("put the ball on the spaceship", "spaceship"),
    ("pick up the bowl between the plate", "between"),
    ("pick up the bowl between the plate and", "between"),
    ("pick up the second mug", "count from"),
    ("pick up the second mug from the plate", "a side to count from"),
    ("put both the soup on the plate", "both"),
    ("switch the stove", "'on' or 'off'"),
    ("put the bowl between the plate and the cup", "not supported yet"),
    ("pick up the ball near the", "near"),
    ("put the ball on the plate and next to the cup", "destination"),
    ("please", "no action verb"),
    ("pick up the cup that is", "that is"),
]


@pytest.mark.parametrize("text,needle", BAD, ids=[b[0][:40] or "empty" for b in BAD])
def test_bad_input_names_the_fault(text, needle):
    with pytest.raises(ParseError) as exc:
        parse_instruction(text)
    message = str(exc.value)
    assert needle in message and "\n" not in message


def test_length_limit_is_exact():
    ok = "pick up the cup" + " " * (MAX_LENGTH - len("pick up the cup"))
    assert parse_instruction(ok) == P(Pick(R("cup")))
    with pytest.raises(ParseError):
        parse_instruction(ok + " ")
    with pytest.raises(ParseError):
        parse_instruction(None)  # type: ignore[arg-type]


# --- random instructions from templates ---------------------------------------------------------
NOUN_SPELLINGS = _spellings(OBJECT_NOUNS)
ADJ_SPELLINGS = _spellings(V.adjectives)
PREP_SPELLINGS = _spellings(V.prepositions)


@st.composite
def noun_phrases(draw):
    """(text, Ref without relations): any adjectives (any spelling, any order) before any noun."""
    spelling, noun = draw(st.sampled_from(NOUN_SPELLINGS))
    adjs = draw(st.lists(st.sampled_from(ADJ_SPELLINGS), max_size=3, unique_by=lambda a: a[1]))
    det = draw(st.sampled_from(["the", "the", "a", "this", "that"]))
    words = " ".join([det, *(a for a, _ in adjs), spelling])
    return words, Ref.make(noun, [n for _, n in adjs])


preps = st.sampled_from(PREP_SPELLINGS)
rels = st.sampled_from(["that is ", "which is ", "that's ", "located ", "which is located "])


def _with(ref: Ref, *relations: tuple[str, Ref]) -> Ref:
    return Ref.make(ref.noun, ref.adjectives, [Relation(p, r) for p, r in relations])


@st.composite
def referring_expressions(draw):
    """One of the shapes people use: bare, one relation, relative clause, chain, two relations."""
    x, rx = draw(noun_phrases())
    shape = draw(st.sampled_from(["bare", "pp", "relative", "chain", "relative chain", "two", "relative two"]))
    if shape == "bare":
        return x, rx
    (p1, n1), (y, ry) = draw(preps), draw(noun_phrases())
    if shape == "pp":
        return f"{x} {p1} {y}", _with(rx, (n1, ry))
    if shape == "relative":
        return f"{x} {draw(rels)}{p1} {y}", _with(rx, (n1, ry))
    (p2, n2), (z, rz) = draw(preps), draw(noun_phrases())
    if shape == "chain":
        return f"{x} {p1} {y} {p2} {z}", _with(rx, (n1, _with(ry, (n2, rz))))
    if shape == "relative chain":
        return f"{x} {draw(rels)}{p1} {y} {draw(rels)}{p2} {z}", _with(rx, (n1, _with(ry, (n2, rz))))
    if shape == "two":
        return f"{x} {p1} {y} and {p2} {z}", _with(rx, (n1, ry), (n2, rz))
    return f"{x} {draw(rels)}{p1} {y} and {p2} {z}", _with(rx, (n1, ry), (n2, rz))


@st.composite
def instructions(draw):
    wrapper = draw(st.sampled_from(["", "please ", "could you ", "can you please ", "i'd like you to "]))
    trailer = draw(st.sampled_from(["", " please", "!", "?", "."]))
    pick = draw(st.sampled_from(PICK_VERBS))
    put = draw(st.sampled_from(PLACE_VERBS))
    template = draw(st.sampled_from(["pick", "place", "place relative", "pick then place", "place it chain"]))
    obj, robj = draw(referring_expressions())
    if template == "pick":
        return f"{wrapper}{pick} {obj}{trailer}", P(Pick(robj))
    (p, n) = draw(preps)
    y, ry = draw(noun_phrases())
    if template == "place":  # the object's own relations, then the destination
        return f"{wrapper}{put} {obj} {p} {y}{trailer}", P(Place(robj, n, ry))
    if template == "place relative":  # the reference described by a relative clause
        (q, m), (z, rz) = draw(preps), draw(noun_phrases())
        return f"{wrapper}{put} {obj} {p} {y} {draw(rels)}{q} {z}{trailer}", P(Place(robj, n, _with(ry, (m, rz))))
    if template == "pick then place":
        joiner = draw(st.sampled_from([" and ", ", then ", " and then ", ". "]))
        it = draw(st.sampled_from(["it", "that", "this one", "that one", "this"]))
        return f"{wrapper}{pick} {obj}{joiner}{put} {it} {p} {y}{trailer}", P(Pick(robj), Place(IT, n, ry))
    (q, m), (z, rz) = draw(preps), draw(noun_phrases())  # "put it on the Y next to the Z"
    return f"{wrapper}{put} it {p} {y} {q} {z}{trailer}", P(Place(IT, n, _with(ry, (m, rz))))


@settings(max_examples=300)
@given(instructions())
def test_template_instructions_parse_back(case):
    text, expected = case
    assert parse_instruction(text) == expected, text


def _random_program(rng: random.Random) -> Program:
    def ref(depth):
        n_rel = 0 if depth <= 1 else rng.choice((0, 1, 2))
        relations = [Relation(rng.choice(V.preposition_names), ref(depth - 1 if k == n_rel - 1 else 1))
                     for k in range(n_rel)]
        return Ref.make(rng.choice(V.noun_names), rng.sample(V.adjective_names, rng.choice((0, 1, 2))), relations)

    steps = [Pick(ref(3)) if rng.random() < 0.5 else Place(IT if rng.random() < 0.4 else ref(2),
                                                            rng.choice(V.preposition_names), ref(2))
             for _ in range(rng.choice((1, 2)))]
    return Program(tuple(steps))


@settings(max_examples=200)
@given(st.integers(0, 2**32 - 1))
def test_rendered_programs_parse_back(seed):
    rng = random.Random(seed)
    program = _random_program(rng)
    text = render_instruction(program, rng)
    assume(len(text) <= MAX_LENGTH)  # longer ones are refused by design
    assert parse_instruction(text) == program, text


def test_render_is_deterministic_and_refuses_ambiguous_programs():
    program = _random_program(random.Random(3))
    assert render_instruction(program, random.Random(9)) == render_instruction(program, random.Random(9))
    ambiguous = P(Pick(R("cup", ("left of", R("plate", ("near", R("box")))), ("behind", R("bowl")))))
    assert not renderable(ambiguous)
    with pytest.raises(ValueError):
        render_instruction(ambiguous, random.Random(0))
