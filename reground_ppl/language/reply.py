r"""The person's reply to a clarifying question, parsed into what it says about the offered options.

A question offers two or three objects ("Do you mean the black pot or the white mug?") or one
("Do you mean the mug next to the plate?"). The reply is read as *evidence about the options*, not
as a new instruction, so the grammar is small: spaCy (the parser's pipeline,
:func:`~.lexicon.nlp`) gives the tokens and lemmas, the vocabulary's phrase tables
(:func:`~.lexicon.lexicon`, read-only) the words — colours, sizes, shapes, nouns, prepositions,
the ordinals and the sides (its superlatives of the table plane) — and the phrases of this module
the rest: yes / no / neither, and the few ordinals and sides only a reply says ("the latter", "the
nearer one").

:class:`Reply` ``kind``:

* ``"select"`` — a description of one option: colour, size or shape words ("the blue one", "the
  big one"), a noun ("the mug"), a neighbour through a preposition of the vocabulary ("the one
  left of the bowl", "the one next to the plate"), a side among the options ("the left one", "the
  one on the right", "the rightmost", "the one in the middle", "the near mug" — a side word
  between an article and a noun is the side, not a preposition), an ordinal over the options in the
  order the question named them ("the second", "the first one", "the last one", "the latter").
  ``negated`` when it says which it is *not* ("not the red one").
* ``"yes"`` / ``"no"`` — to a single offer ("yes", "yeah, that one", "no", "nope").
* ``"none"`` — the referent is none of the offered ("neither", "none of them").
* ``"unknown"`` — nothing of the above was said (the words the reply's grammar does not know are
  in ``unknown_words``): the reply matches no option, and the question stands.

:func:`parse_reply` raises :class:`~reground_ppl.errors.ReplyError` for what is no reply at all:
an empty text, more than :data:`MAX_REPLY` characters, characters that are not text.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass

from ..errors import ReplyError
from ..vocabulary import Vocabulary, vocabulary

__all__ = ["Reply", "parse_reply", "check_reply", "MAX_REPLY", "SIDES", "KINDS"]

MAX_REPLY = 200  # characters: a reply is a phrase, not a paragraph
KINDS = ("select", "yes", "no", "none", "unknown")

# phrase (token tuples) → meaning; longest match first
_YES = ("yes", "yeah", "yep", "yup", "ya", "aye", "correct", "exactly", "indeed", "sure", "of course",
        "that is it", "that 's it", "that is the one", "that 's the one", "that 's right", "that is right",
        "yes please", "affirmative", "ok", "okay")  # not "right one": "the right one" is a side
_NO = ("no", "nope", "nah", "not that one", "not this one", "wrong", "incorrect", "no way", "negative")
_NONE = ("neither", "neither one", "neither of them", "neither of those", "none", "none of them",
         "none of those", "none of these", "not any of them", "not any of those", "something else",
         "another one", "a different one", "some other one", "neither of the two", "not one of them",
         "not one of those", "not one of these", "not either of them", "not either of those", "not either one",
         "not either")
# Ordinals and sides are the vocabulary's (data/vocabulary.json: its ordinals, and its superlatives
# of the table plane — leftmost … backmost, middle); these add only what a reply about the offered
# options says and an instruction does not (the question's order, comparatives, the person's near/far)
_REPLY_ORDINALS = {"former": 1, "latter": -1, "final": -1, "number one": 1, "number two": 2, "number three": 3,
                   "option one": 1, "option two": 2, "option three": 3, "option 1": 1, "option 2": 2,
                   "option 3": 3, "number 1": 1, "number 2": 2, "number 3": 3}
# a side among the options: the table frame's axes (left +y, behind +x), as the questions use them
SIDES = {"left": (0.0, 1.0), "right": (0.0, -1.0), "front": (-1.0, 0.0), "back": (1.0, 0.0), "middle": None}
_AXIS_SIDES = {(0, 1, 0): "left", (0, -1, 0): "right", (-1, 0, 0): "front", (1, 0, 0): "back"}
_REPLY_SIDES = {"left hand": "left", "right hand": "right", "near": "front", "nearer": "front", "nearest": "front",
                "closer": "front", "closest": "front", "far": "back", "farther": "back", "farthest": "back",
                "further": "back", "furthest": "back"}
_NEGATIONS = ("not", "n't", "never")
_ARTICLES = ("the", "a", "an", "that", "this")
_FILLER = ("the", "a", "an", "one", "ones", "i", "mean", "meant", "i mean", "i meant", "it", "is", "it 's",
           "'s", "please", "thanks", "thank you", "that", "this", "on", "at", "to", "in", "of", "side",
           "object", "thing", "item", "you", "was", "want", "do", "oh", "um", "uh", "well", "hmm", "and",
           "but", "rather", "instead", "actually", "sorry", "there", "here", "is", "are", "pick", "from",
           "take", "grab", "get", "which", "who", "for", "me", "my", "your", "with", "color", "colour",
           "coloured", "colored", "very", "really", "quite", "more", "most", "end", "hand", "placed",
           "located", "sitting", "standing", "lying", "obviously", "definitely", "just", "only", "so", "over")
_PUNCT = set(",.;:!?()[]{}\"'-–—…")


@dataclass(frozen=True)
class Reply:
    """What a reply says about the offered options (module docstring)."""

    text: str
    kind: str
    adjectives: tuple[str, ...] = ()
    noun: str | None = None
    ordinal: int | None = None  # 1-based over the options as the question named them; -1 the last
    side: str | None = None  # a key of SIDES
    relation: tuple[str, str, tuple[str, ...]] | None = None  # (preposition, landmark noun, its adjectives)
    negated: bool = False
    unknown_words: tuple[str, ...] = ()

    @property
    def describes(self) -> bool:
        """Whether the reply describes an option (a ``select`` reply)."""
        return self.kind == "select"

    def to_json(self) -> dict:
        """The parsed reply as a JSON object: its kind and the words it gave."""
        return {"kind": self.kind, "adjectives": list(self.adjectives), "noun": self.noun, "ordinal": self.ordinal,
                "side": self.side, "relation": list(self.relation[:2]) + [list(self.relation[2])]
                if self.relation else None, "negated": self.negated, "unknown_words": list(self.unknown_words)}


def check_reply(text) -> str:
    """The reply normalised (lower case, single spaces), without loading spaCy.

    :raises ReplyError: not a string, over-long, a character that is not text, or empty."""
    if not isinstance(text, str):
        raise ReplyError(f"reply must be a string, got {type(text).__name__}")
    if len(text) > MAX_REPLY:
        raise ReplyError(f"reply is {len(text)} characters long; the limit is {MAX_REPLY}")
    for i, ch in enumerate(text):
        cat = unicodedata.category(ch)
        if cat == "Cs" or (cat == "Cc" and not ch.isspace()) or cat == "Cn":
            raise ReplyError(f"reply: invalid character U+{ord(ch):04X} at position {i}")
    norm = " ".join(text.replace("\u2019", "'").replace("\u2018", "'").replace("-", " ").lower().split())
    if not norm.strip("".join(_PUNCT) + " "):
        raise ReplyError("empty reply: say which one, e.g. 'the blue one', 'the second' or 'neither'")
    return norm


def _tables(vocab: Vocabulary):
    from .lexicon import _toks, lexicon

    lex = lexicon(vocab)

    def table(phrases):
        return {_toks(p): p for p in phrases}

    ordinals = {key: vocab.ordinal(name).rank for key, name in lex.ordinals.items()}
    ordinals.update({_toks(p): v for p, v in _REPLY_ORDINALS.items()})
    sides = {}
    for key, name in lex.superlatives.items():
        sup = vocab.superlative(name)
        side = "middle" if sup.kind == "middle" else _AXIS_SIDES.get(sup.direction) if sup.kind == "axis" else None
        if side is not None:
            sides[key] = side
    sides.update({_toks(p): v for p, v in _REPLY_SIDES.items()})
    return lex, {"yes": table(_YES), "no": table(_NO), "none": table(_NONE), "ordinal": ordinals, "side": sides,
                 "filler": {_toks(p) for p in _FILLER}}


def _match(table, words: list[str], lemmas: list[str], i: int, maxlen: int = 8):
    """The longest phrase of ``table`` at ``i`` (surface words first, then lemmas): (value, length)."""
    for n in range(min(maxlen, len(words) - i), 0, -1):
        for seq in (tuple(words[i:i + n]), tuple(lemmas[i:i + n])):
            if seq in table:
                return (table[seq] if isinstance(table, dict) else seq), n
    return None, 0


def parse_reply(text: str, vocab: Vocabulary | None = None) -> Reply:
    """Parse a reply to a clarifying question (module docstring).

    :raises ReplyError: empty, over-long (> :data:`MAX_REPLY` characters), or not text."""
    norm = check_reply(text)
    vocab = vocab or vocabulary()
    from .lexicon import nlp

    lex, t = _tables(vocab)
    doc = nlp()(norm)
    words = [tok.text for tok in doc if tok.text not in _PUNCT]
    lemmas = [tok.lemma_.lower() for tok in doc if tok.text not in _PUNCT]
    adjectives: list[str] = []
    noun = ordinal = side = relation = None
    said = {"yes": False, "no": False, "none": False}
    negated, unknown = False, []
    i = 0
    while i < len(words):
        # a neighbour: PREPOSITION [the] ADJ* NOUN ("left of the bowl", "next to the red cup")
        prep, n = _match(lex.prepositions, words, lemmas, i)
        # "the near mug": a side of the options said before a noun, not "near the mug" — a
        # preposition that is also a reply's side, after an article and with none after it
        side_word = n == 1 and (words[i],) in t["side"] and i > 0 and words[i - 1] in _ARTICLES \
            and i + 1 < len(words) and words[i + 1] not in _ARTICLES
        if prep is not None and not side_word:
            j = i + n
            while j < len(words) and words[j] in _ARTICLES:
                j += 1
            adjs = []
            while True:
                adj, m = _match(lex.adjectives, words, lemmas, j)
                if adj is None:
                    break
                adjs.append(adj)
                j += m
            landmark, m = _match(lex.nouns, words, lemmas, j)
            if landmark is not None:
                relation = (prep, landmark, tuple(adjs))
                i = j + m
                continue
        for kind in ("none", "no", "yes"):
            hit, n = _match(t[kind], words, lemmas, i)
            if hit is not None:
                said[kind] = True
                i += n
                break
        else:
            value, n = _match(t["ordinal"], words, lemmas, i)
            if value is not None:
                ordinal, i = value, i + n
                continue
            value, n = _match(t["side"], words, lemmas, i)
            if value is not None:
                side, i = value, i + n
                continue
            adj, n = _match(lex.adjectives, words, lemmas, i)
            if adj is not None and not (_match(lex.nouns, words, lemmas, i)[1] > n and i + n >= len(words)):
                adjectives.append(adj)
                i += n
                continue
            name, n = _match(lex.nouns, words, lemmas, i)
            if name is not None and name != lex.generic:
                noun, i = name, i + n
                continue
            if words[i] in _NEGATIONS or lemmas[i] in _NEGATIONS:
                negated, i = True, i + 1
                continue
            if (words[i],) in t["filler"] or (lemmas[i],) in t["filler"] or name == lex.generic:
                i += max(n, 1)
                continue
            unknown.append(words[i])
            i += 1
    selects = bool(adjectives or noun or ordinal is not None or side or relation)
    if selects:
        kind = "select"
        negated = negated or (said["no"] and not said["yes"] and _negation_first(words))
    elif said["none"] or (said["no"] and negated):
        kind = "none"
    elif said["yes"] and not said["no"]:
        kind = "yes"
    elif said["no"]:
        kind = "no"
    else:
        kind = "unknown"
    return Reply(text, kind, tuple(dict.fromkeys(adjectives)), noun, ordinal, side, relation,
                 negated if kind == "select" else False, tuple(unknown))


def _negation_first(words: list[str]) -> bool:
    """"not the red one" negates the description; "no, the red one" corrects to it."""
    return bool(words) and words[0] in _NEGATIONS
