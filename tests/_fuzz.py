"""Hypothesis strategies and the seeded corpus shared by the fuzz suites (tests/test_fuzz_*.py).

Instructions: arbitrary unicode (lone surrogates, controls, other scripts, emoji included), word
salad over the vocabulary and the grammar's function words, templates of real instructions with
words dropped, doubled or swapped. Scene documents: valid scenes and mutations of every field —
ids of any unicode, numbers at the limits (huge integers, 1e308, -0.0, NaN/inf through the text),
unknown words, wrong types, deep nesting, raw text and bytes that are not JSON or not UTF-8.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hypothesis import strategies as st

from reground_ppl.language.lexicon import (BETWEEN_WORDS, DETERMINERS, NOT_WORDS, REL_PRONOUNS, SEPARATORS,
                                           SOURCE_WORDS, TO_WORDS, TRAILERS, WRAPPERS)
from reground_ppl.vocabulary import vocabulary

CORPUS = json.loads((Path(__file__).parent / "data" / "fuzz_corpus.json").read_text(encoding="utf-8"))

V = vocabulary()
NOUNS = sorted(V.noun_phrases())
ADJECTIVES = sorted(V.adjective_phrases())
PREPOSITIONS = sorted(V.preposition_phrases())
VERBS = sorted({p for _, phrases in V.verbs for p in phrases})
FUNCTION = sorted({*WRAPPERS, *TRAILERS, *SEPARATORS, *DETERMINERS, *REL_PRONOUNS, "it", "that is", "one"})
# the forms past the paper's grammar: superlatives, ordinals, makers and materials, between, not,
# sources, parts ("of", "'s"), counts, places of the table
FORM_WORDS = sorted({*V.superlative_phrases(), *V.ordinal_phrases(), *V.descriptor_phrases(), *BETWEEN_WORDS,
                     *NOT_WORDS, *SOURCE_WORDS, *TO_WORDS, "of", "'s", "both", "side", "table", "table center",
                     "drawer", "compartment", "layer", "from the left", "of the cabinet", "of the table"})
JUNK = ["", " ", "\t", "\n", "'", "\"", "-", "--", "...", "!?", "(", ")", "0", "42", "1e309", "é", "ß", "İ",
        "ﬁ", "\u200b", "\u202e", "\u2028", "\x00", "\x1b[31m", "\ud83d", "\udcff", "😀", "🏳️‍🌈", "中文", "мяч",
        "a" * 80, "the" * 30, "%s", "{}", "\\", "/", "&&", ";rm -rf", "NaN"]

any_char = st.characters(categories=["L", "M", "N", "P", "S", "Z", "C"])  # "C" includes Cs: lone surrogates
word = st.one_of(st.sampled_from(NOUNS), st.sampled_from(ADJECTIVES), st.sampled_from(PREPOSITIONS),
                 st.sampled_from(VERBS), st.sampled_from(FUNCTION), st.sampled_from(FORM_WORDS), st.sampled_from(JUNK),
                 st.text(any_char, max_size=8))


@st.composite
def template(draw) -> str:
    """A real instruction shape, then perturbed: words dropped, doubled, swapped or replaced."""
    np = lambda: " ".join(["the", *draw(st.lists(st.sampled_from(ADJECTIVES), max_size=3)), draw(st.sampled_from(NOUNS))])  # noqa: E731
    parts = [draw(st.sampled_from(VERBS)), np()]
    for _ in range(draw(st.integers(0, 4))):
        parts += [draw(st.sampled_from(["", "that is", "which is", "and"])), draw(st.sampled_from(PREPOSITIONS)), np()]
    words = " ".join(parts).split()
    for _ in range(draw(st.integers(0, 3))):
        if not words:
            break
        i = draw(st.integers(0, len(words) - 1))
        op = draw(st.sampled_from(["drop", "double", "swap", "replace"]))
        if op == "drop":
            words.pop(i)
        elif op == "double":
            words.insert(i, words[i])
        elif op == "swap" and i + 1 < len(words):
            words[i], words[i + 1] = words[i + 1], words[i]
        else:
            words[i] = draw(word)
    return draw(st.sampled_from(["", "please ", "could you ", "Hey robot, "])) + " ".join(words) + \
        draw(st.sampled_from(["", ".", "!", "?", " please", " then", ","]))


CONTAINERS = ("basket", "tray", "bowl", "microwave", "mug")  # with an extent (a footprint) and without


@st.composite
def form_template(draw) -> str:
    """An instruction with the new forms — between (one reference or two), not, a superlative or
    ordinal ("the near mug" included), a part of a whole, a source, a place of the table ("at the
    table center"), the inside of a container, a count or a coordination of two objects — then
    perturbed like :func:`template`."""
    noun = lambda: draw(st.sampled_from(NOUNS))  # noqa: E731
    head = draw(st.sampled_from([
        f"the {draw(st.sampled_from(['', 'near', 'far', *V.superlative_phrases(), *V.ordinal_phrases()]))} {noun()}",
        f"both {noun()}s", f"both the {noun()} and the {noun()}"]))
    mods = [
        f"between the {noun()}" + draw(st.sampled_from(["", f" and the {noun()}", " and"])),
        f"{draw(st.sampled_from(['not ', 'that is not ', '']))}{draw(st.sampled_from(PREPOSITIONS))} the {noun()}",
        f"{draw(st.sampled_from(['in', 'from', 'on', 'inside', 'next to']))} the "
        f"{draw(st.sampled_from(['top', 'bottom', 'middle', 'back', 'front', 'left', 'right', 'second', '']))} "
        f"{draw(st.sampled_from(['drawer', 'compartment', 'layer', 'shelf', 'door']))} of the {noun()}",
        f"from the {draw(st.sampled_from(['left', 'right', 'front', 'back']))}",
        f"{draw(st.sampled_from(['on', 'at', 'from']))} the {draw(st.sampled_from(['left side of the', 'front of the', 'middle of the', '']))} table",
        f"closest to the {noun()}",
        f"{draw(st.sampled_from(['in', 'into', 'inside', 'not in', 'from', 'out of']))} the "
        f"{draw(st.sampled_from(CONTAINERS))}",
        f"at the {draw(st.sampled_from(['table center', 'center of the table', 'left side of the table', noun()]))}",
    ]
    put = draw(st.sampled_from(["", f" and put it on the {noun()}", " and put it in the back compartment of the caddy",
                                f" and put it {draw(st.sampled_from(['in', 'into', 'inside']))} the "
                                f"{draw(st.sampled_from(CONTAINERS))}", " and place on the table center"]))
    words = (f"{draw(st.sampled_from(VERBS))} {head} " + " ".join(draw(st.lists(st.sampled_from(mods), max_size=2)))
             + put).split()
    for _ in range(draw(st.integers(0, 2))):
        if words:
            i = draw(st.integers(0, len(words) - 1))
            words[i] = draw(word) if draw(st.booleans()) else ""
    return " ".join(w for w in words if w)


instructions = st.one_of(
    st.text(any_char, max_size=60),
    st.lists(word, max_size=14).map(" ".join),
    template(),
    form_template(),
    st.sampled_from(CORPUS["instructions"]),
    st.text(any_char, min_size=495, max_size=505),  # around the length limit
)

# --- scene documents ------------------------------------------------------------------------------

CATEGORIES = sorted(V.categories)
COLOURS = sorted(V.words_of_kind("colour"))
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(0.0, 0.8),
    st.floats(-0.4, 0.4),
    st.integers(-3, 3),
    st.sampled_from([0, 1, -0.0, 1e-320, 1e308, -1e308, 2 ** 53 + 1, 10 ** 400, -(10 ** 400), 10 ** 30, True, False]),
)
junk_value = st.recursive(st.one_of(st.none(), st.booleans(), numbers, st.text(any_char, max_size=10)),
                          lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.text(any_char, max_size=5), c, max_size=3)),
                          max_leaves=8)
ids = st.one_of(st.text(any_char, min_size=0, max_size=12), st.text(min_size=1, max_size=12),
                st.sampled_from(["mug-1", "pot-1", "", " ", "a" * 300]))


label_keys = st.one_of(
    st.lists(st.sampled_from(CATEGORIES), min_size=1, max_size=4, unique=True),
    st.lists(st.sampled_from(CATEGORIES), min_size=1, max_size=4, unique=True),
    st.lists(st.one_of(st.sampled_from(CATEGORIES), st.sampled_from(["spatual", "Mug", "", "object"]),
                       st.text(any_char, max_size=6)), min_size=0, max_size=4, unique=True))
unit = st.floats(0.0, 1.0)
valid_position = st.tuples(st.floats(0.0, 0.8), st.floats(-0.4, 0.4), st.floats(0.0, 0.3)).map(list)
positions = st.one_of(valid_position, valid_position, st.lists(numbers, max_size=4), junk_value)
ATTRS = (("color", COLOURS), ("size", ["big", "small", "huge"]), ("shape", ["round", "cubic", "x"]))
attr_values = {key: st.one_of(st.sampled_from(pool), st.dictionaries(st.sampled_from(pool), unit, max_size=2), junk_value)
               for key, pool in ATTRS}
label_values = st.one_of(numbers, junk_value)
odd_key = st.text(any_char, max_size=5)
workspaces = st.one_of(st.just({"x": [0.0, 0.8], "y": [-0.4, 0.4], "z": [0.0, 0.3]}),
                       st.fixed_dictionaries({k: st.lists(numbers, min_size=2, max_size=2) for k in "xyz"}),
                       junk_value)


@st.composite
def labels(draw):
    keys = draw(label_keys)
    if draw(st.booleans()):  # a valid distribution, scaled to a total in [0, 1]
        ws = [draw(unit) for _ in keys]
        total, scale = sum(ws) or 1.0, draw(unit)
        return {k: w / total * scale for k, w in zip(keys, ws)}
    return {k: draw(label_values) for k in keys}


label_dists = st.one_of(labels(), labels(), labels(), labels(), junk_value)


@st.composite
def anchor(draw):
    a = {"id": draw(ids), "position": draw(positions), "labels": draw(label_dists)}
    for key, _ in ATTRS:
        if draw(st.integers(0, 3)) == 0:
            a[key] = draw(attr_values[key])
    if draw(st.integers(0, 19)) == 0:
        a[draw(odd_key)] = draw(junk_value)
    if draw(st.integers(0, 19)) == 0:
        a.pop(draw(st.sampled_from(["id", "position", "labels"])), None)
    return a


anchor_lists = st.one_of(st.lists(anchor(), max_size=5), st.lists(anchor(), max_size=5), junk_value)


@st.composite
def scene_doc(draw):
    doc: dict = {"anchors": draw(anchor_lists)}
    if draw(st.booleans()):
        doc["workspace"] = draw(workspaces)
    if draw(st.booleans()):
        anchors = doc["anchors"] if isinstance(doc["anchors"], list) else []
        pool = [a.get("id") for a in anchors if isinstance(a, dict) and "id" in a]
        doc["held"] = draw(st.sampled_from(pool)) if pool and draw(st.booleans()) else draw(junk_value)
    if draw(st.integers(0, 19)) == 0:
        doc[draw(odd_key)] = 1
    if draw(st.integers(0, 9)) == 0:
        return draw(junk_value)
    return doc


def dumps(doc) -> str:
    """JSON text of a generated document (NaN/inf as the tokens Python writes; they must be refused)."""
    return json.dumps(doc, allow_nan=True)


@st.composite
def scene_text(draw) -> str | bytes:
    """A scene file's content: a generated document's text, or that text mutated, nested deep,
    cut short, or not UTF-8."""
    text = dumps(draw(scene_doc()))
    kind = draw(st.sampled_from(["as is", "as is", "cut", "insert", "deep", "bytes", "corpus"]))
    if kind == "cut":
        return text[: draw(st.integers(0, len(text)))]
    if kind == "insert":
        i = draw(st.integers(0, len(text)))
        return text[:i] + draw(st.text(any_char, max_size=5)) + text[i:]
    if kind == "deep":
        d = draw(st.sampled_from([33, 200, 1000, 5000, 20000]))
        return '{"anchors": [' + '{"a":' * d + "1" + "}" * d + "]}"
    if kind == "bytes":
        raw = text.encode("utf-8", "surrogatepass")
        i = draw(st.integers(0, len(raw)))
        return raw[:i] + draw(st.binary(min_size=1, max_size=4)) + raw[i:]
    return draw(st.sampled_from(CORPUS["scene_texts"]))


def finite_json(doc) -> bool:
    """True when ``doc`` holds only finite numbers (what a saved scene may contain)."""
    if isinstance(doc, float):
        return math.isfinite(doc)
    if isinstance(doc, dict):
        return all(finite_json(v) for v in doc.values())
    if isinstance(doc, list):
        return all(finite_json(v) for v in doc)
    return True

# --- replies to a clarifying question -------------------------------------------------------------

REPLY_WORDS = ["yes", "no", "neither", "none", "of", "them", "the", "one", "first", "second", "third", "last",
               "left", "right", "front", "back", "middle", "not", "that", "i", "mean", "leftmost", "latter",
               "near", "nearer", "closer", "far", "farther", "further", "former", "option", "number"]  # reply-only words
REPLY_WORDS += sorted(V.ordinal_phrases()) + sorted(V.superlative_phrases())  # the vocabulary's, as replies read them
reply_word = st.one_of(st.sampled_from(REPLY_WORDS), st.sampled_from(sorted(V.words_of_kind("colour"))),
                       st.sampled_from(NOUNS), st.sampled_from(PREPOSITIONS), st.sampled_from(JUNK),
                       st.text(any_char, max_size=6))
replies = st.one_of(
    st.text(any_char, max_size=40),
    st.lists(reply_word, max_size=8).map(" ".join),
    st.text(any_char, min_size=195, max_size=205),  # around the length limit
)
