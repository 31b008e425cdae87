"""Hearing the answer (issue 22): replies parsed as evidence about the offered options, the update
against a brute-force Bayes over labellings and referents, the step after the reply, bad replies."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys

import pytest
import torch

from reground_ppl.anchoring.scene import load_scene, parse_scene
from reground_ppl.errors import ReplyError
from reground_ppl.grounding.likelihood import GroundingLikelihood
from reground_ppl.grounding.weights import load_grounder
from reground_ppl.language import parse_instruction
from reground_ppl.language.reply import parse_reply
from reground_ppl.reasoning.dialogue import (MISUNDERSTANDING, NONE, AnsweredLikelihood, AnswerEvidence, Dialogue, compatibility,
                                             referent_matrix, reply_likelihood)
from reground_ppl.reasoning.model import Candidates
from reground_ppl.reasoning.relabel import relabel, revise

DATA = os.path.join(os.path.dirname(__file__), "data")
LEMONS = "pick up the yellow lemon to the left of the apple"  # seed 5: two yellow lemons left of the apple


@pytest.fixture(scope="module")
def grounder():
    torch.set_num_threads(1)
    return load_grounder()


def _dialogue(grounder, scene, text, threshold=None):
    program = parse_instruction(text)
    lik = GroundingLikelihood(grounder, scene, program, held=scene.held)
    run = lambda l: relabel(scene, program, l, grounder=grounder, instruction=text,  # noqa: E731
                            clarify_threshold=threshold)
    return Dialogue(run(lik), lik, run), lik


@pytest.mark.parametrize("text, kind, field, value", [
    ("the blue one", "select", "adjectives", ("blue",)),
    ("I meant the small green one", "select", "adjectives", ("small", "green")),
    ("The second.", "select", "ordinal", 2),
    ("the last one", "select", "ordinal", -1),
    ("the one left of the bowl", "select", "relation", ("left of", "bowl", ())),
    ("the one to the left of the red cup", "select", "relation", ("left of", "cup", ("red",))),
    ("the one on the right", "select", "side", "right"),
    ("the leftmost", "select", "side", "left"),
    ("the black mug", "select", "noun", "mug"),
    ("not the red one", "select", "negated", True),
    ("yeah, that is the one", "yes", "kind", "yes"),
    ("nope, that is wrong", "no", "kind", "no"),
    ("neither of them", "none", "kind", "none"),
    ("none", "none", "kind", "none"),
    ("not one of these", "none", "kind", "none"),
    ("no, not either", "none", "kind", "none"),
    ("near, please", "select", "side", "front"),
    ("the near mug", "select", "side", "front"),
    ("the near mug", "select", "relation", None),
    ("the one near the mug", "select", "relation", ("near", "mug", ())),
    ("hmm xyz", "unknown", "unknown_words", ("xyz",)),
])
def test_reply_parse(text, kind, field, value):
    r = parse_reply(text)
    assert r.kind == kind and getattr(r, field) == value


@pytest.mark.parametrize("text", ["", "   ", "?!", "a" * 201, "the \x00 one", "\ud83d"])
def test_bad_reply_is_a_reply_error(text):
    with pytest.raises(ReplyError):
        parse_reply(text)


def test_single_configuration_update_is_bayes_over_the_options(grounder):
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    d, _ = _dialogue(grounder, scene, LEMONS)
    assert d.pending and d.result.extra["options"] == ["lemon-2", "lemon-1"]
    d.reply("the second one")
    e = d.exchanges[0]
    before, lik = e.posterior_before, e.likelihood
    assert lik["lemon-1"] == pytest.approx(1.0) and lik["lemon-2"] == pytest.approx(MISUNDERSTANDING)
    z = sum(before[h] * lik[h] for h in before if h in lik)
    assert e.posterior_after["lemon-1"] == pytest.approx(before["lemon-1"] * lik["lemon-1"] / z, abs=1e-6)
    assert d.pending is None and d.result.grounding["steps"][0]["target"] == "lemon-1"


def _brute(lik, cands, expression, L):
    """P(ref = a | g, y) by enumerating labellings c and referents a: p(c) p(g|c) π_c(a) p(y|a)."""
    ids = [a.id for a in lik.scene.anchors]
    num = {i: 0.0 for i in ids}
    for idx in itertools.product(*[range(s) for s in cands.sizes]):
        idx_t = torch.tensor([idx])
        configs = cands.to_nouns(idx_t)
        w = math.exp(float(lik.log_prob(configs)[0]) + float(cands.log_prior_of(idx_t)[0]))
        pi = referent_matrix(lik, configs, expression)[0]
        for j, i in enumerate(ids):
            num[i] += w * pi[j] * L.get(i, L[NONE])
    z = sum(num.values())
    return {i: v / z for i, v in num.items()}


def test_update_with_uncertain_labels_matches_brute_force(grounder):
    def a(aid, pos, labels, colour):
        return {"id": aid, "position": list(pos), "labels": labels, "color": colour}
    scene = parse_scene({"anchors": [
        a("pot-1", (0.35, 0.15, 0.05), {"pot": 0.55, "mug": 0.45}, "black"),
        a("pot-2", (0.45, -0.15, 0.05), {"pot": 0.5, "mug": 0.5}, "blue"),
        a("bowl-1", (0.6, 0.0, 0.03), {"bowl": 0.7, "plate": 0.3}, "white"),
        a("book-1", (0.2, -0.3, 0.02), {"book": 0.9}, "red")]})
    text = "pick up the mug"
    program = parse_instruction(text)
    base = GroundingLikelihood(grounder, scene, program, held=None)
    reply = parse_reply("the blue one")
    c = compatibility(scene, reply, ["pot-1", "pot-2"], "mug")
    assert c["pot-2"] > 0.9 > 0.1 > c["pot-1"]
    L = reply_likelihood(c)
    wrapped = AnsweredLikelihood(base, [AnswerEvidence(0, "mug", L)])
    result = relabel(scene, program, wrapped, grounder=grounder, method="exact", instruction=text)
    brute = _brute(base, Candidates.from_scene(scene, 2), 0, L)
    for i, p in result.extra["referents"][0].items():
        assert p == pytest.approx(brute[i], abs=1e-4)
    assert result.clarification is None and result.grounding["steps"][0]["target"] == "pot-2"
    assert result.map_configuration["pot-2"] == "mug"  # the answer relabels
    assert revise(scene, result).anchor("pot-2").labels["mug"] > 0.5


def test_ordinal_side_and_unknown_replies(grounder):
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    left = max(("lemon-1", "lemon-2"), key=lambda i: scene.anchor(i).position[1])
    d, _ = _dialogue(grounder, scene, LEMONS)
    r = d.reply("hmm xyz")
    assert r.clarification.startswith("I did not understand 'hmm xyz'.") and not d.exchanges[0].understood
    r = d.reply("the one to the left")
    assert r.clarification is None and r.grounding["steps"][0]["target"] == left
    with pytest.raises(ReplyError, match="no question is pending"):
        d.reply("the first of them")


def test_neither_with_nothing_else_cannot_tell(grounder):
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    d, _ = _dialogue(grounder, scene, LEMONS)
    r = d.reply("neither")
    assert r.extra["outcome"] == "cannot tell" and r.grounding is None and r.clarification is None
    assert revise(scene, r) == scene


def test_questions_end_after_three(grounder):
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    d, _ = _dialogue(grounder, scene, LEMONS)
    for text in ("xyz", "yes", "blah"):
        r = d.reply(text)
    assert r.extra["outcome"] == "cannot tell" and "after 3 questions" in r.extra["reason"]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", *args], capture_output=True, text=True,
                          timeout=300)


def test_cli_answer_settles_the_referent():
    proc = _cli(os.path.join(DATA, "perceived_seed5.json"), LEMONS, "--answer", "the second one", "--answer", "extra",
                "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["clarification"] is None and doc["grounding"]["steps"][0]["target"] == "lemon-1"
    (e,) = doc["dialogue"]
    assert e["question"].startswith("Do you mean") and e["answer"] == "the second one"
    assert e["posterior_after"]["lemon-1"] > 0.9 > e["posterior_before"]["lemon-1"]
    assert doc["unused_answers"] == ["extra"]


def test_cli_answer_without_question_is_unused_and_empty_is_an_error(tmp_path):
    proc = _cli(os.path.join(DATA, "perceived_seed5.json"), "pick up the apple", "--answer", "the blue one", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["dialogue"] == [] and doc["unused_answers"] == ["the blue one"]
    proc = _cli(os.path.join(DATA, "perceived_seed5.json"), LEMONS, "--answer", " ")
    assert proc.returncode == 2 and proc.stderr.startswith("error: --answer 1: empty reply") and not proc.stdout


def test_cli_answer_that_fits_no_option_asks_again():
    """A reply that matches none of the offered ("the purple one": both lemons are yellow) is said
    so, the question is asked again, nothing is grounded, and the exchange is in the JSON."""
    proc = _cli(os.path.join(DATA, "perceived_seed5.json"), LEMONS, "--answer", "the purple one", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    (e,) = doc["dialogue"]
    assert not e["understood"] and doc["clarification"] == f"'the purple one' fits none of them. {e['question']}"
    assert e["posterior_after"] == e["posterior_before"]


def test_reply_ordinals_and_sides_are_the_vocabularys():
    from reground_ppl.vocabulary import vocabulary

    v = vocabulary()
    for o in v.ordinals:
        for spelling in (o.name, *o.aliases):
            assert parse_reply(f"the {spelling} one").ordinal == o.rank, spelling
    sides = {(0, 1, 0): "left", (0, -1, 0): "right", (-1, 0, 0): "front", (1, 0, 0): "back"}
    for sup in v.superlatives:
        side = "middle" if sup.kind == "middle" else sides.get(sup.direction) if sup.kind == "axis" else None
        if side is None:
            continue
        for spelling in (sup.name, *sup.aliases):
            r = parse_reply(f"the {spelling} one")
            assert r.kind == "select" and r.side == side, spelling


def _pair_scene():
    """Two anchors that fit 'mug' by perception, the one perceived more a mug on the right: the
    left one is meant (as a pair table of the dialogue benchmark, seed 29)."""
    def a(aid, pos, labels, colour):
        return {"id": aid, "position": list(pos), "labels": labels, "color": colour}
    return parse_scene({"anchors": [
        a("pot-1", (0.64, -0.27, 0.04), {"mug": 0.69, "pot": 0.31}, "green"),
        a("mug-1", (0.65, 0.19, 0.04), {"pot": 0.54, "mug": 0.46}, "green"),
        a("bowl-1", (0.60, -0.05, 0.03), {"bowl": 1.0}, "pink"),
        a("lemon-1", (0.41, -0.05, 0.04), {"lemon": 1.0}, "yellow")]})


def test_one_answer_is_not_withheld_by_the_uniqueness_rule(grounder):
    # the anchor perceived as a mug (0.69) is relabelled away by the answer: that is what the
    # answer says, so the referent shares are the full posterior's (brute force), not pinned
    scene = _pair_scene()
    d, lik = _dialogue(grounder, scene, "pick up the mug", threshold=0.9)  # a low stated risk asks
    assert d.pending is not None and set(d.result.extra["options"]) == {"pot-1", "mug-1"}
    r = d.reply("the one that is on the left")
    (e,) = d.exchanges
    brute = _brute(lik, Candidates.from_scene(scene, 2), 0, e.likelihood)
    for i, p in r.extra["referents"][0].items():
        assert p == pytest.approx(brute[i], abs=1e-4)
    assert e.posterior_after["mug-1"] > 0.95 and r.clarification is None
    assert r.grounding["steps"][0]["target"] == "mug-1"


@pytest.mark.parametrize("text", ["the fourth one", "the purple one"])
def test_a_reply_that_fits_no_option_asks_again(grounder, text):
    scene = _pair_scene()
    d, _ = _dialogue(grounder, scene, "pick up the mug", threshold=0.9)
    question = d.pending
    r = d.reply(text)
    assert r.clarification == f"{text!r} fits none of them. {question}" and not d.exchanges[0].understood
    # a second reply that fits none: the question is put again once, not after each earlier preamble
    r = d.reply("the purple one")
    assert r.clarification == f"'the purple one' fits none of them. {question}"
    assert [e.question for e in d.exchanges] == [question, f"{text!r} fits none of them. {question}"]
    assert d.reply("the one that is on the left").clarification is None  # the third question, answered


def _can_cup_scene(colours):
    """Two anchors that both may be the can (perception unsure of the labels and of one colour)."""
    return parse_scene({"anchors": [
        {"id": "cup-1", "position": [0.55, 0.10, 0.05], "labels": {"can": 0.79, "cup": 0.21}, "color": colours[0]},
        {"id": "can-1", "position": [0.30, 0.10, 0.05], "labels": {"cup": 0.70, "can": 0.30}, "color": colours[1]},
        {"id": "toy-1", "position": [0.50, -0.20, 0.04], "labels": {"toy": 1.0}, "color": "blue"},
        {"id": "book-1", "position": [0.25, -0.10, 0.02], "labels": {"book": 1.0}, "color": "yellow"}]})


def test_a_colour_the_question_gave_one_option_is_read_as_that_option(grounder):
    """"Do you mean the black can or the white cup?" — "the white one there": the person re-uses the
    question's word, so the white cup is meant although perception gives the black can's colour as
    white at 0.15 (the prior share 0.89 for the black can); by perception alone the reply would
    leave the black can ahead (0.15 × 0.89 > 0.74 × 0.11)."""
    scene = _can_cup_scene([{"black": 0.35, "gray": 0.15, "white": 0.15, "brown": 0.2, "red": 0.15},
                         {"white": 0.74, "gray": 0.09, "blue": 0.17}])
    from reground_ppl.reasoning.risk import RiskRule

    d, _ = _dialogue(grounder, scene, "pick up the can", threshold=RiskRule(0.01, {"clear": 2 / 3, "contested": 0.95}))
    assert d.pending == "Do you mean the black can or the white cup?"
    r = d.reply("the white one there")
    assert r.clarification is None and r.grounding["steps"][0]["target"] == "can-1"
    c = compatibility(scene, parse_reply("white"), ["cup-1", "can-1"], "can")
    assert c["cup-1"] > 0.15 * c["can-1"]  # without the question: perception's colours only


def test_a_colour_the_question_did_not_use_is_read_by_perception(grounder):
    """A word the question gave no option (or every option) is read by perception's colours."""
    from reground_ppl.reasoning.answer import describe

    scene = _can_cup_scene([{"black": 0.6, "white": 0.4}, {"white": 0.55, "gray": 0.45}])
    names = describe(scene, ["cup-1", "can-1"])
    plain = compatibility(scene, parse_reply("the gray one"), ["cup-1", "can-1"], "can")
    assert compatibility(scene, parse_reply("the gray one"), ["cup-1", "can-1"], "can", names) == plain
    both = ["the white can", "the white cup"]
    assert compatibility(scene, parse_reply("white"), ["cup-1", "can-1"], "can", both) == \
        compatibility(scene, parse_reply("white"), ["cup-1", "can-1"], "can")


def test_the_benchmarks_phrasings_are_not_the_parser_tests():
    """The simulated person of ``bench dialogue`` speaks in phrasings written apart from the reply
    parser's tests (issue 22): no phrasing of two words or more (formatted with every colour, side
    and ordinal it may take) is a string of these tests (single words are the vocabulary itself)."""
    import ast
    import glob

    from reground_ppl.loop.dialogue_bench import ORDINAL_WORDS, PHRASES
    from reground_ppl.vocabulary import vocabulary

    colours = [a.name for a in vocabulary().adjectives if a.kind == "colour"]
    bank = {p.format(c=c, s=s, o=o).lower() for b in PHRASES.values() for p in b for c in colours
            for s in ("left", "right", "front", "back") for o in ORDINAL_WORDS}
    bank = {p for p in bank if len(p.split()) >= 2}
    here = os.path.dirname(__file__)
    strings = set()
    for f in ["test_dialogue.py", "test_dialogue_loop.py", "test_fuzz_reply.py", "_fuzz.py"]:
        tree = ast.parse(open(os.path.join(here, f), encoding="utf-8").read())
        strings |= {n.value.lower() for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert len(bank) > 100 and not bank & strings, sorted(bank & strings)


def _pair_variant(labels=None, colours=None, sizes=None):
    """:func:`_pair_scene` with other labels, colours or perceived sizes on some anchors."""
    labels, colours, sizes = labels or {}, colours or {}, sizes or {}
    return parse_scene({"anchors": [{"id": a.id, "position": list(a.position), "labels": labels.get(a.id, dict(a.labels)),
                                     "color": colours.get(a.id, a.attribute("color")),
                                     **({"size": sizes[a.id]} if a.id in sizes else {})}
                                    for a in _pair_scene().anchors]})


@pytest.mark.parametrize("reply, scene, settles", [
    ("the one to the left of the bowl", _pair_scene, True),   # a named neighbour: mug-1 lies left of bowl-1
    ("it is the one right of that bowl", _pair_scene, True),  # the other side: pot-1
    ("the small one, I think", lambda: _pair_variant(sizes={"pot-1": {"big": 0.9, "small": 0.1}, "mug-1": {"small": 0.85, "big": 0.15}}), False),
])
def test_a_size_or_neighbour_reply_is_bayes_over_labellings_and_referents(grounder, reply, scene, settles):
    """A neighbour ("the one left of the bowl") and a size word ("the small one") enter as the
    likelihood ``(1 − μ) c + μ``: the referent shares after the reply are brute-force Bayes over
    labellings × referents (to 1e-4); the neighbour settles it (and relabels the anchor perceived as
    a pot), the size word — perception 0.85 / 0.1 small — moves the share and asks again."""
    scene = scene()
    d, lik = _dialogue(grounder, scene, "pick up the mug", threshold=0.9)
    assert set(d.result.extra["options"]) == {"pot-1", "mug-1"}
    r = d.reply(reply)
    (e,) = d.exchanges
    meant = "pot-1" if "right" in reply else "mug-1"
    assert e.understood and e.likelihood[meant] == pytest.approx(max(e.likelihood.values()))
    brute = _brute(lik, Candidates.from_scene(scene, 2), 0, e.likelihood)
    for i, p in r.extra["referents"][0].items():
        assert p == pytest.approx(brute[i], abs=1e-4)
    assert e.posterior_after[meant] > e.posterior_before[meant]
    if settles:
        assert r.clarification is None and r.grounding["steps"][0]["target"] == meant
        assert r.map_configuration[meant] == "mug" and revise(scene, r).anchor(meant).top_label == "mug"
    else:
        assert r.clarification is not None and 0.5 < e.posterior_after[meant] < 0.9


def _single_offer_scene():
    return _pair_variant(labels={"pot-1": {"mug": 0.8, "pot": 0.2}, "mug-1": {"pot": 0.9, "mug": 0.1}},
                         colours={"mug-1": "blue"})


def test_yes_and_no_to_a_single_offer(grounder):
    """One option below the stated risk's share is a yes/no question ("Do you mean the green
    mug?"): "yes" settles it; "no" is Bayes with the misunderstanding μ (the offer keeps
    0.97 · μ against the rival's 0.03) and the rival is asked about, relabelled as the mug; a
    "yes" to a question of two options is answered "Which one?"."""
    scene = _single_offer_scene()
    d, _ = _dialogue(grounder, scene, "pick up the mug", threshold=0.99)
    assert d.pending == "Do you mean the green mug?" and d.result.extra["options"] == ["pot-1"]
    r = d.reply("yes, I do")
    assert r.clarification is None and r.grounding["steps"][0]["target"] == "pot-1"
    assert d.exchanges[0].likelihood == {"pot-1": pytest.approx(1.0), NONE: pytest.approx(MISUNDERSTANDING)}

    d, lik = _dialogue(grounder, scene, "pick up the mug", threshold=0.99)
    r = d.reply("no, I do not")
    (e,) = d.exchanges
    assert e.likelihood == {"pot-1": pytest.approx(MISUNDERSTANDING), NONE: pytest.approx(1.0)}
    brute = _brute(lik, Candidates.from_scene(scene, 2), 0, e.likelihood)
    for i, p in r.extra["referents"][0].items():
        assert p == pytest.approx(brute[i], abs=1e-4)
    assert brute["mug-1"] > 0.5 > brute["pot-1"] > 0.1 and r.map_configuration["mug-1"] == "mug"
    assert r.clarification is not None and set(r.extra["options"]) == {"pot-1", "mug-1"}
    r = d.reply("yes")
    assert r.clarification.startswith("Which one? Do you mean")
