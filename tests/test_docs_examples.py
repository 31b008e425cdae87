"""The README's and the documentation pages' commands and Python examples do what the text says.

* the README's quick start: `make demo` and `make test` come first and run what they say;
* every `reground …` line in a code block of the README is run, and its output checked against
  what the README says it prints;
* every Python block of the README and of the guide pages is executed (the blocks of one page in
  order, sharing one namespace) and its standard output compared with the ``text`` block that
  follows it, where there is one; a block preceded by a ``% test: slow`` line runs under ``-m slow``;
* every concrete `reground …` line or inline command of a page parses with the command line's own
  argument parser (options and sub-commands exist), and every command of the README's table
  answers ``--help``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = sorted((ROOT / "docs").glob("guide/*.md")) + sorted((ROOT / "docs").glob("benchmarks/*.md"))
FENCE = re.compile(r"^```([a-z]*)\n(.*?)^```\n", re.S | re.M)


@dataclass
class Block:
    """One fenced code block: its language, its text, the fenced block after it and its marker."""

    lang: str
    code: str
    expected: str | None
    slow: bool


def blocks(path: Path) -> list[Block]:
    """The code blocks of a Markdown file, each with the ``text`` block that directly follows it."""
    text = path.read_text(encoding="utf-8")
    found = list(FENCE.finditer(text))
    out = []
    for i, m in enumerate(found):
        nxt = found[i + 1] if i + 1 < len(found) else None
        between = text[m.end():nxt.start()] if nxt else ""
        expected = nxt.group(2) if nxt and nxt.group(1) == "text" and between.strip() == "" else None
        before = text[:m.start()].rstrip().splitlines()
        slow = bool(before) and before[-1].startswith("% test: slow")
        out.append(Block(m.group(1), m.group(2), expected, slow))
    return out


def reground_lines(path: Path) -> list[str]:
    """Lines starting with ``reground`` in the file's code blocks (trailing ``# …`` comments cut)."""
    lines = []
    for b in blocks(path):
        if b.lang in ("", "console", "bash", "sh"):
            for line in b.code.splitlines():
                line = line.split("  #")[0].strip()
                if line.startswith("reground "):
                    lines.append(line)
    return lines


def run_python(code: str, namespace: dict) -> str:
    """Execute ``code`` in ``namespace`` from the repository root; its standard output."""
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "<docs>", "exec"), namespace)  # noqa: S102 - the docs' own examples
    finally:
        os.chdir(cwd)
    return out.getvalue()


def reground(*args: str) -> subprocess.CompletedProcess:
    """The installed command line, as the README's reader runs it."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "reground_ppl", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


# --- the README -------------------------------------------------------------------------------

def test_quick_start_shows_make_demo_and_make_test_first():
    first = blocks(README)[0]
    assert first.code.split() == ["make", "demo", "make", "test"]
    dry = subprocess.run(["make", "-n", "-W", "pyproject.toml", "demo", "test"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    assert "pip install -q torch==2.13.0" in dry and "requirements-lock.txt" in dry  # creates .venv
    assert ".venv/bin/reground demo" in dry and ".venv/bin/python -m pytest" in dry


def test_readme_reground_lines_do_what_it_says():
    lines = reground_lines(README)
    assert len(lines) == 3, lines
    parse, ground, relabel = (shlex.split(line)[1:] for line in lines)
    assert parse[0] == "parse" and ground[0] == "ground" and relabel[0] == "relabel"

    doc = json.loads(reground(*parse).stdout)
    assert doc["steps"][0]["action"] == "pick" and doc["steps"][0]["object"]["noun"] == "apple"
    rel = doc["steps"][0]["object"]["relations"][0]
    assert rel["preposition"] == "right of" and rel["object"] == {"noun": "mug", "adjectives": ["black"], "relations": []}

    doc = json.loads(reground(*ground).stdout)
    assert doc["grounded"] is True and doc["steps"][0]["target"] == "ball-1"

    text = README.read_text(encoding="utf-8")
    said = "`pot-1  mug  [pot 0.000, mug 1.000]  RELABELLED\npot -> mug`"
    assert said in text
    out = reground(*relabel)
    assert out.returncode == 0
    assert re.search(r"pot-1\s+mug\s+\[pot 0\.000, mug 1\.000\]\s+RELABELLED pot -> mug", out.stdout), out.stdout


def test_readme_python_blocks_print_what_it_shows():
    python = [b for b in blocks(README) if b.lang == "python"]
    assert python, "the README shows a Python example"
    namespace: dict = {"__name__": "__readme__"}
    for b in python:
        out = run_python(b.code, namespace)
        if b.expected is not None:
            assert out.rstrip() == b.expected.rstrip()
    assert all(len(b.code.strip().splitlines()) <= 20 for b in python)


def test_readme_command_table_names_real_commands():
    text = README.read_text(encoding="utf-8")
    table = text[text.index("## The commands"):text.index("## Headline figures")]
    named = sorted(set(re.findall(r"^\| `reground (\w+)", table, re.M)) | set(re.findall(r"`(?:reground )?bench (\w+)`", table)))
    assert {"parse", "ground", "relabel", "perceive", "run", "demo", "train", "eval", "bench"} <= set(named)
    for word in named:
        argv = ["bench", word, "--help"] if word in ("action", "loop", "dialogue", "soak") else [word, "--help"]
        assert reground(*argv).returncode == 0, word


def test_readme_is_short_and_links_resolve():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


# --- the documentation pages ------------------------------------------------------------------

def _page_cases(slow: bool):
    for page in PAGES:
        python = [b for b in blocks(page) if b.lang == "python"]
        if python and any(b.slow == slow for b in python):
            yield pytest.param(page, id=page.relative_to(ROOT / "docs").as_posix(),
                               marks=[pytest.mark.slow] if slow else [])


def _run_page(page: Path, slow: bool) -> None:
    namespace: dict = {"__name__": "__docs__"}
    for b in (b for b in blocks(page) if b.lang == "python"):
        if b.slow and not slow:
            break  # later blocks may build on it
        out = run_python(b.code, namespace)
        if b.expected is not None:
            assert out.rstrip() == b.expected.rstrip(), b.code


@pytest.mark.parametrize("page", list(_page_cases(slow=False)))
def test_page_python_examples(page):
    _run_page(page, slow=False)


@pytest.mark.parametrize("page", list(_page_cases(slow=True)))
def test_page_python_examples_slow(page):
    _run_page(page, slow=True)


PLACEHOLDER = re.compile(r"\[|…|\.\.\.|\$|\b[A-Z][A-Z_0-9]*\b")


def test_page_reground_lines_parse():
    from reground_ppl.cli import build_parser

    checked = 0
    for page in [README, *PAGES]:
        inline = re.findall(r"`(reground [^`]+)`", page.read_text(encoding="utf-8"))
        for line in reground_lines(page) + [" ".join(x.split()) for x in inline]:
            if PLACEHOLDER.search(re.sub(r'"[^"]*"', "", line)):
                continue  # a synopsis with placeholders (N, DIR, […]), not a command to type
            words = shlex.split(line)[1:]
            try:
                build_parser(words).parse_args(words)
            except SystemExit as e:  # argparse's usage fault (or --help, which exits 0)
                if e.code == 0:
                    continue
                raise AssertionError(f"{page.name}: {line!r} does not parse") from e
            checked += 1
    assert checked >= 20
