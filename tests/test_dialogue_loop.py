"""The closed loop hears the answer (issue 22): a question on two alike mugs, the reply "the left
one" picks the left mug; a reply with no question pending is a ReplyError; a new instruction
(one it cannot do yet too) drops the pending question; ``run --answer``."""

from __future__ import annotations

import json

import pytest

from reground_ppl.errors import ReplyError
from test_loop import _loop, twin_mugs


@pytest.fixture(scope="module")
def resources():
    import torch

    from reground_ppl.grounding.weights import load_grounder
    from reground_ppl.perception.pipeline import Perceiver

    torch.set_num_threads(1)
    return Perceiver(), load_grounder()


def test_the_reply_settles_the_question_and_the_arm_acts(resources):
    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        with pytest.raises(ReplyError, match="no question is pending"):
            loop.tell(reply="the one to the left")
        r = loop.tell("pick up the mug")
        assert r.clarification is not None and loop.question == r.clarification and r.actions == []
        options = r.relabel["options"]
        left = max(options, key=lambda i: loop.perceived_scene().anchor(i).position[1])
        r = loop.tell(reply="the one to the left")
        assert loop.question is None and r.clarification is None
        assert [a["anchor"] for a in r.actions if a["action"] == "pick"] == [left] and loop.held == left
        (e,) = r.dialogue
        assert e["answer"] == "the one to the left" and e["posterior_after"][left] > 0.9
        json.dumps(r.to_json(), allow_nan=False)


def test_a_new_instruction_drops_the_pending_question(resources):
    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        question = loop.tell("pick up the mug").clarification
        assert question is not None and loop.question == question
        with pytest.raises(ReplyError, match="empty reply"):
            loop.tell(reply="  ")
        assert loop.question == question  # a bad reply changes nothing
        r = loop.tell("push the mug")  # parsed, but past what the grounder executes
        assert r.answer.startswith("I cannot do that yet") and r.actions == []
        assert loop.question is None
        with pytest.raises(ReplyError, match="no question is pending"):
            loop.tell(reply="the one to the left")
        assert loop.held is None


@pytest.mark.parametrize("args, message", [
    (["--answer", ""], "error: --answer 1: empty reply"),
    (["--answer", "the blue one", "--answer", "\x00"], "error: --answer 2: reply: invalid character U+0000"),
    (["--risk", "0.9"], "error: risk: 0.9 is outside the calibrated range"),
    # within relabel's range (models/risk.json, from 0.00469), below the closed loop's own
    (["--risk", "0.005"], "error: risk: 0.005 is outside the calibrated range [0.007472, 0.5] (307 calibration "
                          "scenes in the smallest class; reground calibrate --loop rebuilds it)"),
    (["--risk", "nan"], "error: risk: nan is outside the calibrated range"),
])
def test_run_refuses_bad_answers_and_risks_before_building(capsys, args, message):
    from reground_ppl.cli import main

    assert main(["run", "--scene-seed", "0", "pick up the ball", *args]) == 2
    out, err = capsys.readouterr()
    assert err.startswith(message) and out == ""


def test_a_session_asks_through_the_prompt(resources):
    """``run`` on a terminal passes :func:`run_session` a prompt: a reply that fits no option is
    said so and the question put again; no reply leaves it, and nothing moves. ``--answer`` replies
    come first, in order (the prompt is not used while they last; the rest are ``unused_answers``);
    the step's document lists each exchange (question, reply, posterior before / after)."""
    from reground_ppl.loop.session import run_session

    loop = _loop(twin_mugs(), 3, resources)
    with loop:
        asked, said = [], iter(["the purple one"])  # both mugs are black; then no reply
        doc = run_session(loop, ["pick up the mug"], ask=lambda q: asked.append(q) or next(said, None)).doc
        (step,) = doc["steps"]
        (e,) = step["dialogue"]
        assert e["answer"] == "the purple one" and not e["understood"] and e["question"] == asked[0]
        assert asked == [asked[0], f"'the purple one' fits none of them. {asked[0]}"] == [asked[0], step["clarification"]]
        assert step["actions"] == [] and loop.held is None
        left = max(step["relabel"]["options"], key=lambda i: loop.perceived_scene().anchor(i).position[1])

        def prompt(question):
            raise AssertionError("the prompt is asked while --answer replies last")

        doc = run_session(loop, ["pick up the mug"], answers=["the one to the left", "spare"], ask=prompt).doc
        (step,) = doc["steps"]
        (e,) = step["dialogue"]
        assert e["answer"] == "the one to the left" and e["understood"]
        assert e["posterior_after"][left] > 0.9 > e["posterior_before"][left]
        assert step["clarification"] is None and loop.held == left and doc["unused_answers"] == ["spare"]
        json.dumps(doc, allow_nan=False)


def test_the_terminal_prompt(monkeypatch, capsys):
    """``run``'s prompt: the question on stderr (``--json`` stays one document on stdout); an empty
    line or the end of input is no reply."""
    import io

    from reground_ppl.cli.run import _prompt

    monkeypatch.setattr("sys.stdin", io.StringIO("the blue one\n  \n"))
    assert _prompt("Do you mean the blue cup or the red cup?") == "the blue one"
    assert _prompt("Do you mean the blue cup or the red cup?") is None
    assert _prompt("Do you mean the blue cup or the red cup?") is None  # end of input
    out, err = capsys.readouterr()
    assert out == "" and err.count("robot: Do you mean the blue cup or the red cup?\nyou: ") == 3


def test_run_on_a_terminal_asks(monkeypatch, capsys):
    """``reground run`` with standard input a terminal asks the question there (stderr) and hears
    the typed reply: two yellow lemons on table seed 5, "pick up the lemon", "the one to the left"."""
    import io

    from reground_ppl.cli import main

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stdin", Terminal("the one to the left\n"))
    assert main(["run", "--scene-seed", "5", "pick up the lemon", "--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    (step,) = doc["steps"]
    (e,) = step["dialogue"]
    assert err == f"robot: {e['question']}\nyou: " and e["question"].startswith("Do you mean")
    assert e["answer"] == "the one to the left" and e["understood"] and step["clarification"] is None
    y = {a["id"]: a["position"][1] for a in doc["initial_anchors"]}
    left = max(e["posterior_before"].keys() - {"none"}, key=y.get)
    assert [(a["action"], a["anchor"]) for a in step["actions"]] == [("pick", left)] and doc["held"] == left


def test_run_says_each_exchange_and_the_unused_answers(monkeypatch, capsys):
    """``reground run`` without ``--json`` prints each exchange as ``relabel`` does (the reply,
    understood or not, the referent shares before -> after) and says an ``--answer`` that no question
    took (a reply with no question pending is answered, not dropped in silence)."""
    import io
    import re

    from reground_ppl.cli import main

    monkeypatch.setattr("sys.stdin", io.StringIO(""))  # not a terminal: no prompt
    assert main(["run", "--scene-seed", "5", "pick up the lemon", "--answer", "the one to the left",
                 "--answer", "and the apple too"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    m = re.search(r"  reply: 'the one to the left' \(understood; referent (lemon-\d) ([\d.]+), (lemon-\d) ([\d.]+), "
                  r"none [\d.]+ -> (lemon-\d) ([\d.]+), (lemon-\d) ([\d.]+), none [\d.]+\)\n  acts: pick (lemon-\d) — done", out)
    assert m, out
    after = dict(zip(m.group(5, 7), map(float, m.group(6, 8))))
    assert after[m.group(9)] > 0.9
    assert out.rstrip().endswith("unused answer (no question pending): 'and the apple too'")


def test_the_answer_relabels_the_loops_belief():
    """The belief state keeps what the answer implied: on pair table 0 of ``bench dialogue`` the
    meant can's anchor is perceived as a cup (0.70, can 0.30) beside a real cup (cup 0.78); "pick up
    the can" asks, "the one on the right" picks the can, and the anchor is now a can (≥ 0.9), after
    the arm has moved and the table been seen again."""
    import torch

    from reground_ppl.loop.dialogue_bench import pair_table

    torch.set_num_threads(1)
    loop, task, person = pair_table(0)
    with loop:
        meant = person.meant_anchor
        before = loop.scene().anchor(meant).labels
        assert max(before, key=before.get) == "cup" and before["can"] < 0.5
        r = loop.tell(task.instructions[0])
        assert r.clarification is not None and meant in r.relabel["options"]
        r = loop.tell(reply="the one on the right")
        assert r.clarification is None and loop.held == meant
        assert r.revised[meant]["before"] == "cup" and r.revised[meant]["after"] == "can"
        assert loop.scene().anchor(meant).labels["can"] > 0.9
