"""Fuzzing the instruction parser: every input is a program or a ParseError, never another exception.

The quick run (default suite) draws 250 instructions through the Python API and 30 through the
CLI in-process; ``-m slow`` draws 10,000 through the API (counts in README, "Robustness and cold
start"). The seeded corpus (tests/data/fuzz_corpus.json) runs in full every time.
"""

from __future__ import annotations

import json
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings

from _fuzz import CORPUS, form_template, instructions
from reground_ppl.cli import main
from reground_ppl.errors import ParseError, RegroundError
from reground_ppl.language.parse import parse_instruction
from reground_ppl.language.program import Program


def outcome(text: str) -> str:
    """Parse; a program must also lay out and serialise to JSON that encodes as UTF-8."""
    try:
        program = parse_instruction(text)
    except ParseError as exc:
        assert str(exc)  # the CLI prints it as one line (cli._one_line)
        str(exc).encode("utf-8", "backslashreplace")
        return "error"
    assert isinstance(program, Program)
    json.dumps({"steps": program.to_json(), "program": program.layout()}).encode("utf-8")
    return "program"


def _run(n: int) -> Counter:
    counts: Counter = Counter()

    @settings(max_examples=n, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
    @given(instructions)
    def check(text):
        counts[outcome(text)] += 1

    check()
    return counts


def test_corpus_instructions():
    counts = Counter(outcome(t) for t in CORPUS["instructions"])
    assert sum(counts.values()) == len(CORPUS["instructions"]) >= 40
    assert counts["error"] >= 30 and counts["program"] >= 3  # both outcomes are exercised


def test_lone_surrogate_is_a_parse_error_naming_it():
    with pytest.raises(ParseError, match="U\\+D83D.*surrogate"):
        parse_instruction("put it on the \ud83d plate")


def test_fuzz_instructions_quick():
    counts = _run(250)
    assert sum(counts.values()) >= 250, counts


@pytest.mark.slow
def test_fuzz_instructions_long(capsys):
    counts = _run(10_000)
    total = sum(counts.values())
    with capsys.disabled():
        print(f"\nfuzz instructions (API): {total} inputs, {dict(counts)}")
    assert total >= 10_000


def test_fuzz_instructions_through_the_cli(capsys, monkeypatch, tmp_path):
    """A sample through `reground parse` (argparse, the error line, exit codes) in-process."""
    monkeypatch.setenv("REGROUND_CACHE_DIR", str(tmp_path))  # the CLI's parse cache, kept out of $HOME
    codes: Counter = Counter()

    @settings(max_examples=30, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(instructions)
    def check(text):
        capsys.readouterr()
        code = main(["parse", "--json", "--", text])
        out, err = capsys.readouterr()
        assert code in (0, 2), (code, err)
        if code == 0:
            assert json.loads(out)["program"] and err == ""
        else:
            assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
        codes[code] += 1

    check()
    assert sum(codes.values()) >= 30


def test_fuzz_forms_through_ground(capsys, monkeypatch, tmp_path):
    """Instructions with the new forms (:func:`_fuzz.form_template`) through `reground ground` and
    `reground relabel` on a scene with a cabinet, a caddy, a basket with a can in it and two mugs:
    exit 0 and one JSON document (grounded or not), or one `error:` line and exit 2 — never a
    traceback (the executor's forms, the container module and the posterior over labellings
    included)."""
    from reground_ppl.errors import WeightsError
    from reground_ppl.grounding.weights import load_grounder

    try:
        load_grounder()
    except WeightsError as exc:
        pytest.skip(f"no shipped grounder weights: {exc}")
    monkeypatch.setenv("REGROUND_CACHE_DIR", str(tmp_path))
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"anchors": [
        {"id": "cabinet-1", "position": [0.45, 0.0, 0.11], "labels": {"cabinet": 1.0}},
        {"id": "caddy-1", "position": [0.2, -0.25, 0.04], "labels": {"caddy": 1.0}},
        {"id": "mug-1", "position": [0.3, 0.2, 0.04], "labels": {"mug": 0.7, "cup": 0.3}},
        {"id": "mug-2", "position": [0.6, -0.2, 0.04], "labels": {"mug": 1.0}, "color": "red"},
        {"id": "basket-1", "position": [0.3, -0.05, 0.03], "labels": {"basket": 0.8, "bowl": 0.2}},
        {"id": "can-1", "position": [0.32, -0.03, 0.05], "labels": {"can": 0.6, "cup": 0.4}}]}))
    codes: Counter = Counter()

    @settings(max_examples=40, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(form_template())
    def check(text):
        for command in ("ground", "relabel"):
            capsys.readouterr()
            code = main([command, str(scene), "--json", "--", text])
            out, err = capsys.readouterr()
            assert code in (0, 2), (command, code, text, err)
            if code == 0:
                doc = json.loads(out)
                assert isinstance((doc if command == "ground" else doc["grounding"] or {"grounded": False})["grounded"],
                                  bool) and err == "", (command, text, err)
            else:
                assert out == "" and err.startswith("error: ") and err.count("\n") == 1, (command, text, err)
            codes[command, code] += 1

    check()
    assert sum(codes.values()) >= 80 and codes["ground", 0] >= 1 and codes["relabel", 0] >= 1, codes
