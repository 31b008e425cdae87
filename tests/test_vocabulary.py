import json
from pathlib import Path

import pytest

from reground_ppl.errors import VocabularyError
from reground_ppl.vocabulary import load_vocabulary, vocabulary

REF = Path(__file__).parent / "data" / "categories-101.txt"  # copied from shared/reference
COLOURS = ["white", "gray", "black", "magenta", "pink", "red", "brown", "orange", "yellow", "green",
           "cyan", "blue", "violet", "purple"]
REQUIRED_PREPS = ["left of", "right of", "in front of", "behind", "next to", "near", "beside", "close to",
                  "on", "on top of", "above", "under", "below", "far from", "in"]


def _libero_nouns():
    doc = json.loads((Path(__file__).parents[1] / "reground_ppl" / "data" / "vocabulary.json").read_text())
    return [type("N", (), {"name": n["name"], "wordnet": n.get("wordnet")}) for n in doc["nouns"]
            if n.get("source") == "libero"]


def test_sizes_match_the_paper():
    """The paper's 101 categories, LIBERO's 26 objects and fixtures, the table (a place, not a label)
    and the generic noun, 26 adjectives and 27 prepositions, all on the grid: C = 129 + 26 = 155."""
    v = vocabulary()
    assert (len(v.nouns), len(v.adjectives), len(v.prepositions)) == (129, 26, 27)
    assert v.n_channels == 155
    assert len(v.categories) == 127
    assert v.extra_nouns == () and [n.name for n in v.nouns if n.place] == ["table"] and "table" not in v.categories
    assert v.canonical_noun("ketchup") == "ketchup" and v.noun("basket").container


def test_nouns_are_the_anchoring_categories():
    v = vocabulary()
    names = set(v.noun_names)
    if REF.exists():
        ref = [l.split()[1] for l in REF.read_text().splitlines() if l.strip() and not l.startswith("#")]
        libero = {n.name for n in _libero_nouns()}
        assert {("spatula" if r == "spatual" else r) for r in ref} | libero == set(v.categories)
        assert len(libero) == 26 and not libero & set(ref)
    assert "object" in names and v.canonical_noun("thing") == "object" and v.canonical_noun("item") == "object"
    assert v.canonical_noun("spatual") == "spatula"


def test_required_adjectives_and_prepositions():
    v = vocabulary()
    assert set(COLOURS) == set(v.words_of_kind("colour"))
    assert {"big", "small", "large", "little"} == set(v.words_of_kind("size"))
    assert len(v.words_of_kind("shape")) >= 4
    assert set(REQUIRED_PREPS) <= set(v.preposition_names)


@pytest.mark.parametrize("phrase,canonical", [
    ("to the left of", "left of"), ("on the left side of", "left of"), ("at the back of", "behind"),
    ("to the right of", "right of"), ("on top of", "on top of"), ("onto", "on"), ("close to", "close to"),
])
def test_preposition_synonyms(phrase, canonical):
    assert vocabulary().canonical_preposition(phrase) == canonical


@pytest.mark.parametrize("phrase,canonical", [
    ("remote control", "remote_control"), ("mobile phone", "mobile_phone"), ("mixing bowl", "mixing_bowl"),
    ("tape measure", "tape_measure"), ("garlic press", "garlic_press"), ("cell phone", "mobile_phone"),
    ("Remote   Control", "remote_control"),
])
def test_noun_synonyms(phrase, canonical):
    assert vocabulary().canonical_noun(phrase) == canonical


def test_directions_follow_the_frame():
    v = vocabulary()
    assert v.preposition("behind").direction == (1, 0, 0)
    assert v.preposition("in front of").direction == (-1, 0, 0)
    assert v.preposition("left of").direction == (0, 1, 0)
    assert v.preposition("right of").direction == (0, -1, 0)
    assert v.preposition("on").direction == (0, 0, 1)
    assert v.preposition("under").direction == (0, 0, -1)


def test_orange_is_noun_and_colour_with_distinct_channels():
    v = vocabulary()
    assert v.canonical_noun("orange") == "orange" and v.canonical_adjective("orange") == "orange"
    assert v.noun_channel("orange") != v.adjective_channel("orange")
    assert v.canonical_adjective("lime") == "green" and v.canonical_noun("lime") == "lime"


def test_size_groups():
    v = vocabulary()
    assert set(v.group_of("big")) == {"big", "large"}
    assert set(v.group_of("little")) == {"small", "little"}
    assert v.group_of("red") == ("red",)


def test_unknown_words_raise():
    v = vocabulary()
    with pytest.raises(VocabularyError, match="spaceship"):
        v.noun_index("spaceship")
    with pytest.raises(VocabularyError, match="glittery"):
        v.adjective_channel("glittery")


def test_bad_vocabulary_files(tmp_path):
    bad = tmp_path / "v.json"
    bad.write_text("{nope")
    with pytest.raises(VocabularyError, match="not JSON"):
        load_vocabulary(str(bad))
    doc = json.loads((Path(__file__).parents[1] / "reground_ppl/data/vocabulary.json").read_text())
    doc["prepositions"][1]["aliases"].append("to the left of")  # clash: left of vs right of
    bad.write_text(json.dumps(doc))
    with pytest.raises(VocabularyError, match="maps to both"):
        load_vocabulary(str(bad))


def test_digest_tracks_channels_not_aliases(tmp_path):
    base = json.loads((Path(__file__).parents[1] / "reground_ppl/data/vocabulary.json").read_text())
    p = tmp_path / "v.json"
    doc = json.loads(json.dumps(base))
    doc["nouns"][0]["aliases"].append("fishy")
    p.write_text(json.dumps(doc))
    assert load_vocabulary(str(p)).digest == vocabulary().digest
    doc = json.loads(json.dumps(base))
    doc["nouns"].append({"name": "teapot", "aliases": ["tea pot"]})
    p.write_text(json.dumps(doc))
    v = load_vocabulary(str(p))
    assert v.digest != vocabulary().digest and v.canonical_noun("tea pot") == "teapot"
