"""Fuzzing replies: every reply text is a parsed :class:`Reply` or a ReplyError, and a dialogue
answers every reply (a repeated question, a settled referent or "cannot tell"), never a traceback."""

from __future__ import annotations

import json
import os
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings

from _fuzz import replies
from reground_ppl.errors import ReplyError
from reground_ppl.language.reply import KINDS, parse_reply

DATA = os.path.join(os.path.dirname(__file__), "data")
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])


def test_fuzz_replies_parse():
    counts: Counter = Counter()

    @settings(max_examples=300, **SETTINGS)
    @given(replies)
    def check(text):
        try:
            r = parse_reply(text)
        except ReplyError as exc:
            assert str(exc) and "\n" not in str(exc)
            counts["error"] += 1
            return
        assert r.kind in KINDS
        json.dumps(r.to_json())
        counts[r.kind] += 1

    check()
    assert counts["error"] > 0 and counts["unknown"] > 0 and sum(counts.values()) == 300


def test_fuzz_replies_with_no_question_pending():
    from reground_ppl.loop.asking import Asking

    @settings(max_examples=100, **SETTINGS)
    @given(replies)
    def check(text):
        with pytest.raises(ReplyError) as info:
            Asking().hear(text)
        assert str(info.value) and "\n" not in str(info.value)

    check()


@pytest.fixture(scope="module")
def dialogue_factory():
    import torch

    torch.set_num_threads(1)
    from reground_ppl.anchoring.scene import load_scene
    from reground_ppl.grounding.likelihood import GroundingLikelihood
    from reground_ppl.grounding.weights import load_grounder
    from reground_ppl.language import parse_instruction
    from reground_ppl.reasoning.dialogue import Dialogue
    from reground_ppl.reasoning.relabel import relabel

    g = load_grounder()
    scene = load_scene(os.path.join(DATA, "perceived_seed5.json"))
    text = "pick up the yellow lemon to the left of the apple"
    program = parse_instruction(text)
    lik = GroundingLikelihood(g, scene, program, held=scene.held)
    run = lambda l: relabel(scene, program, l, grounder=g, instruction=text)  # noqa: E731
    first = run(lik)
    assert first.clarification is not None
    return lambda: Dialogue(first, lik, run)


def test_fuzz_replies_through_a_dialogue(dialogue_factory):
    """Up to three replies in a row: each is answered (a question again — put once, after at most
    one preamble about the last reply —, a settled referent, "cannot tell") or refused."""
    from hypothesis import strategies as st

    from reground_ppl.reasoning.dialogue import _not_understood

    outcomes: Counter = Counter()

    @settings(max_examples=40, **SETTINGS)
    @given(st.lists(replies, min_size=1, max_size=3))
    def check(texts):
        d = dialogue_factory()
        question = d.pending
        for text in texts:
            if d.pending is None:
                with pytest.raises(ReplyError, match="no question is pending"):
                    d.reply(text)
                break
            try:
                r = d.reply(text)
            except ReplyError:
                outcomes["error"] += 1
                continue
            assert r.clarification is not None or r.extra["outcome"] in ("grounded", "cannot tell", "no referent")
            e = d.exchanges[-1]
            if r.clarification is not None and not e.understood:
                options = len(r.extra.get("options") or ())
                assert r.clarification == f"{_not_understood(e.reply, options)} {question}"
            elif r.clarification is not None:
                question = r.clarification  # an answer that asks again asks afresh
            json.dumps(d.to_json(), allow_nan=False)
            outcomes["asked again" if r.clarification else r.extra["outcome"]] += 1

    check()
    assert outcomes["asked again"] > 0
