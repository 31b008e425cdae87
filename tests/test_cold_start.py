"""Cold start: what the trimmed spaCy start-up leaves equal (language/lexicon.py), in a fresh
process. Timings are not tested here (no timed unit tests): scripts/cold_start.py measures them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TEXTS = [
    "pick up the apple to the right of the black mug",
    "I'd like you to put it on the plate :) don't drop it!",
    "can't you grab the U.S. cup, e.g. the red one? 3pm 10kg (the can)",
    "put the cherries in the bowl--now", "let's move the knife next to the fork; then pick up the spoon",
    "Could you please place the small white bowl behind the tea pot... thanks",
    "pick up the thing that's left of the banana", "  drop\tit\n in front of the mug  ",
]

SCRIPT = r"""
import json, sys
from reground_ppl.language.lexicon import SPACY_MODEL, nlp
texts = json.loads(sys.argv[1])
fast = nlp()
cli_stand_in_left = "spacy.cli" in sys.modules
import spacy
import spacy.cli  # the real package after the stand-in
real_cli = hasattr(spacy.cli, "download") and callable(spacy.info)
default = spacy.load(SPACY_MODEL, exclude=["ner", "parser", "senter"])  # spaCy's own tokenizer build
from reground_ppl.vocabulary import vocabulary
v = vocabulary()
phrases = [*v.noun_phrases(), *v.adjective_phrases(), *v.preposition_phrases(), *(p for _, ps in v.verbs for p in ps)]
def read(model):
    return [[(t.text, t.lemma_, t.tag_, t.pos_, t.whitespace_) for t in model(x)] for x in texts]
def toks(model):
    return [[t.text for t in model.tokenizer(x)] for x in phrases]
print(json.dumps({"same": read(fast) == read(default) and toks(fast) == toks(default) and len(phrases) > 200, "pipes": fast.pipe_names == default.pipe_names,
                  "torch": "torch" in sys.modules, "stand_in_left": cli_stand_in_left, "real_cli": real_cli}))
"""


def _encodable(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def test_trimmed_spacy_start_reads_the_same_tokens_tags_and_lemmas():
    corpus = json.loads((ROOT / "tests" / "data" / "fuzz_corpus.json").read_text())["instructions"]
    texts = TEXTS + [t for t in corpus if isinstance(t, str) and _encodable(t)]  # spaCy refuses lone surrogates
    out = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(texts)], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc == {"same": True, "pipes": True, "torch": False, "stand_in_left": False, "real_cli": True}, doc
