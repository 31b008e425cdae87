"""Round-trip accuracy of the instruction parser on random programs rendered into English.

    .venv/bin/python scripts/parse_roundtrip.py --n 2000 --seed 0

Draws random programs over the whole vocabulary (every noun, adjective and preposition equally
likely; chains, several relations, relative clauses, "it", two-step instructions), renders each
with :func:`reground_ppl.language.render.render_instruction` and counts how many
:func:`~reground_ppl.language.parse.parse_instruction` reads back to the same program (``==``).
Prints the pass rate, the parse time per instruction, and the first failures.

    .venv/bin/python scripts/parse_roundtrip.py --spacy-attachment 1000 --seed 0

measures instead how often spaCy's own dependency tree attaches a prepositional phrase where it
belongs, on three simple templates (why the parser decides attachment itself).
"""

from __future__ import annotations

import argparse
import random
import time

from reground_ppl.errors import ParseError
from reground_ppl.language.parse import MAX_LENGTH, parse_instruction
from reground_ppl.language.program import IT, Pick, Place, Program, Ref, Relation
from reground_ppl.language.render import render_instruction
from reground_ppl.vocabulary import vocabulary


def random_ref(rng: random.Random, depth: int, vocab) -> Ref:
    """A random referring expression; only the last relation may carry a chain (see render.renderable)."""
    noun = rng.choice(vocab.noun_names)
    adjs = rng.sample(vocab.adjective_names, rng.choice((0, 0, 1, 1, 2, 3)))
    n_rel = 0 if depth <= 1 else rng.choice((0, 1, 1, 2))
    rels = []
    for k in range(n_rel):
        last = k == n_rel - 1
        rels.append(Relation(rng.choice(vocab.preposition_names), random_ref(rng, depth - 1 if last else 1, vocab)))
    return Ref.make(noun, adjs, rels, vocab)


def random_program(rng: random.Random, vocab=None) -> Program:
    vocab = vocab or vocabulary()
    steps = []
    for n in range(rng.choice((1, 1, 2))):
        if rng.random() < 0.5:
            steps.append(Pick(random_ref(rng, 3, vocab)))
        else:
            obj = IT if (n or rng.random() < 0.3) and rng.random() < 0.7 else random_ref(rng, 2, vocab)
            steps.append(Place(obj, rng.choice(vocab.preposition_names), random_ref(rng, 2, vocab)))
    return Program(tuple(steps))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--show", type=int, default=15, help="failures to print")
    ap.add_argument("--spacy-attachment", type=int, default=0, metavar="N",
                    help="instead: spaCy's attachment accuracy on N sentences per template")
    args = ap.parse_args()
    vocab = vocabulary()
    rng = random.Random(args.seed)
    if args.spacy_attachment:
        return spacy_attachment(args.spacy_attachment, rng, vocab)
    parse_instruction("pick up the cup")  # load spaCy outside the timing
    ok, failures, seconds, n = 0, [], 0.0, 0
    while n < args.n:
        program = random_program(rng, vocab)
        text = render_instruction(program, rng, vocab)
        if len(text) > MAX_LENGTH:  # refused by design; draw another
            continue
        n += 1
        t0 = time.perf_counter()
        try:
            got = parse_instruction(text, vocab)
        except ParseError as exc:
            got = exc
        seconds += time.perf_counter() - t0
        if got == program:
            ok += 1
        else:
            failures.append((text, program, got))
    print(f"round trip: {ok}/{args.n} = {ok / args.n:.4f} parsed back to their program "
          f"(seed {args.seed}); {1e3 * seconds / args.n:.2f} ms per instruction")
    for text, program, got in failures[: args.show]:
        print(f"- {text!r}\n    want {program.layout()}\n    got  {got.layout() if isinstance(got, Program) else 'ParseError: ' + str(got)}")
    return 0 if not failures else 1


def spacy_attachment(n: int, rng: random.Random, vocab) -> int:
    """Fraction of sentences where spaCy's head of a preposition's first word is the right token.

    * ``pick``: "VERB the NOUN PREP the NOUN2" — PREP modifies NOUN;
    * ``chain``: "pick up the X P1 the Y P2 the Z" — P2 modifies Y;
    * ``place``: "put the X that is P1 the Y P2 the Z" — P2 (the destination) hangs on the verb.
    """
    from reground_ppl.language.lexicon import nlp

    def spell(entries):
        e = rng.choice(entries)
        return rng.choice((e.name.replace("_", " "),) + e.aliases)

    def noun():
        return spell([x for x in vocab.nouns])

    def prep():
        return spell(vocab.prepositions)

    counts = {}
    for template in ("pick", "chain", "place"):
        good = 0
        for _ in range(n):
            # (text pieces, index of the piece whose first token is the preposition, index of the head piece)
            if template == "pick":
                pieces = [rng.choice(vocab.verbs_of("pick")), "the", noun(), prep(), "the", noun()]
                p_at, head_at = 3, 2
            elif template == "chain":
                pieces = ["pick up", "the", noun(), prep(), "the", noun(), prep(), "the", noun()]
                p_at, head_at = 6, 5
            else:
                pieces = ["put", "the", noun(), "that is", prep(), "the", noun(), prep(), "the", noun()]
                p_at, head_at = 7, 0
            starts, pos = [], 0
            for piece in pieces:
                starts.append(pos)
                pos += len(piece) + 1
            doc = nlp(parser=True)(" ".join(pieces))
            tok = {t.idx: t for t in doc}
            p_tok = tok[starts[p_at]]
            # the head piece's last token (a multi-word noun's head) or, for the verb, its first
            end = starts[head_at] + len(pieces[head_at])
            head_toks = [t for t in doc if starts[head_at] <= t.idx < end]
            want = head_toks[0] if template == "place" else head_toks[-1]
            good += p_tok.head.i == want.i
        counts[template] = good
        print(f"spaCy attaches the phrase correctly: {template:5s} {good}/{n} = {good / n:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
