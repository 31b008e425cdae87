"""`reground parse "INSTRUCTION" [--json]` exactly as CONTRACT.md says."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from reground_ppl.cli import main
from reground_ppl.language.program import Program

CONTRACT_EXAMPLE = {
    "instruction": "pick up the apple to the right of the black mug",
    "steps": [
        {"action": "pick",
         "object": {"noun": "apple", "adjectives": [],
                    "relations": [{"preposition": "right of",
                                   "object": {"noun": "mug", "adjectives": ["black"], "relations": []}}]}}
    ],
    "program": "Locate(And(Detect[apple], Shift[right of](Locate?(And(Detect[mug], Detect[black])))))",
}


def test_json_matches_the_contract_example(capsys):
    assert main(["parse", CONTRACT_EXAMPLE["instruction"], "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out) == CONTRACT_EXAMPLE
    assert out.err == ""


def test_json_place_step_with_it(capsys):
    text = "Grab the mug, then drop it behind the bowl that is next to the remote control!"
    assert main(["parse", text, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"instruction", "steps", "program"} and doc["instruction"] == text
    assert [s["action"] for s in doc["steps"]] == ["pick", "place"]
    place = doc["steps"][1]
    assert place["object"] == "it" and place["relation"] == "behind"
    assert place["reference"]["noun"] == "bowl"
    assert place["reference"]["relations"][0] == {
        "preposition": "next to", "object": {"noun": "remote_control", "adjectives": [], "relations": []}}
    assert Program.from_json(doc["steps"]).layout() == doc["program"]


def test_readable_output(capsys):
    assert main(["parse", "put the ball that is next to the cup in front of the big orange"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("program: Position[in front of](Locate(And(Detect[ball], Shift[next to](Locate?(Detect[cup])))), "
                        "Locate(And(Detect[orange], Detect[big])))")
    assert lines[1] == "step 1: place the ball [next to the cup] in front of the big orange"
    assert len(lines) == 2


BAD = [
    ["parse", "pick up the spaceship"],
    ["parse", "the red mug"],
    ["parse", "put the ball"],
    ["parse", ""],
    ["parse", "   "],
    ["parse", "pick up " + "the red mug " * 50],
    ["parse", "pick up the ball left of"],
    ["parse", "pick up the ball left of", "--json"],
    ["parse", "move the ball to the", "--json"],
    ["parse", "pick up the bowl between the plate", "--json"],
    ["parse"],  # no instruction: a usage error, also exit 2
]


def _exit_code(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse usage errors
        return int(exc.code)


@pytest.mark.parametrize("argv", BAD, ids=[" ".join(a)[:40] for a in BAD])
def test_bad_input_exits_2(argv, capsys):
    assert _exit_code(argv) == 2
    out = capsys.readouterr()
    assert out.out == ""
    assert out.err.startswith("error:") and out.err.count("\n") == 1


def test_messages_name_the_fault(capsys):
    for argv, needle in ((["parse", "pick up the spaceship"], "spaceship"),
                         (["parse", "pick up the ball left of"], "left of"),
                         (["parse", "the red mug"], "no action verb"),
                         (["parse", "put the ball"], "destination")):
        assert main(argv) == 2
        assert needle in capsys.readouterr().err


def test_console_entry_point_end_to_end():
    ok = subprocess.run([sys.executable, "-m", "reground_ppl", "parse", "pick up the lime cup", "--json"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["steps"][0]["object"]["adjectives"] == ["green"]
    bad = subprocess.run([sys.executable, "-m", "reground_ppl", "parse", "pick up the spaceship"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stdout == "" and bad.stderr.startswith("error:") and "spaceship" in bad.stderr
