"""The error catalogue (:class:`reground_ppl.errors.Errors`) is whole and is what the modules raise.

Read from the source, not run: every code is well formed and defined once, no two templates are
the same text, every template formats with its fields into one line, every code is raised
somewhere (no dead entry) with exactly its fields and by its family's exception, and the
catalogued modules (:data:`CATALOGUED`) hand no inline message (an f-string, a literal, a
concatenation) to an exception any more. errors.py's table of families and docs/guide/limits.md's
list :data:`FAMILIES`, the same rows.
"""

from __future__ import annotations

import ast
import re
import string
from pathlib import Path

import pytest

from reground_ppl import errors
from reground_ppl.errors import CODE, FAMILIES, Errors, RegroundError, catalogue, fields

PKG = Path(__file__).resolve().parents[1] / "reground_ppl"
SOURCES = sorted(PKG.rglob("*.py"))
# the modules whose messages all come from the catalogue
CATALOGUED = ["anchoring/scene.py", "files.py", "frame.py", "vocabulary.py", "grounding/weights.py", "grounding/arrays.py",
              "grounding/forms_weights.py", "reasoning/risk.py", "perception/classifier.py",
              "reasoning/model.py", "reasoning/importance.py", "reasoning/limits.py", "viz/benchmark.py", "viz/common.py",
              "viz/frames.py", "viz/inference.py", "viz/notebook.py", "viz/posterior.py", "viz/queries.py", "viz/table.py",
              "reasoning/paper.py", "reasoning/brute.py", "reasoning/exact.py", "perception/requests.py",
              "cli/perceive.py", "cli/__init__.py", "cli/ground.py", "cli/relabel.py", "cli/bench_action.py",
              "reasoning/relabel.py", "language/parse.py", "language/program.py",
              "grounding/executor.py", "grounding/likelihood.py"]
EXCEPTIONS = {name for name in errors.__all__
              if isinstance(getattr(errors, name), type) and issubclass(getattr(errors, name), RegroundError)}


def _tree(path: Path) -> ast.AST:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def _code_of(node: ast.AST) -> str | None:
    """``X`` where ``node`` is ``Errors.X``."""
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "Errors":
        return node.attr
    return None


def _formatted_code(node: ast.AST) -> str | None:
    """``X`` where ``node`` is ``Errors.X.format(...)``."""
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "format":
        return _code_of(node.func.value)
    return None


def _exception_of(call: ast.Call) -> str | None:
    """The exception class a call builds (``SceneError(...)``, ``errors.SceneError(...)``), if any."""
    f = call.func
    name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
    return name if name in EXCEPTIONS else None


def _sample(spec: str):
    """A value the format spec accepts: an integer for d/x/X/,; a float for e/f/g/%; else text."""
    if spec and spec[-1] in "eEfFgG%":
        return 0.25
    if spec and (spec[-1] in "bcdoxXn" or spec.endswith(",")):
        return 4096
    return "x"


def test_codes_are_well_formed_defined_once_and_distinct():
    tree = _tree(PKG / "errors.py")
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Errors")
    names = [t.id for n in cls.body if isinstance(n, ast.Assign) for t in n.targets]
    assert names, "no codes"
    assert len(names) == len(set(names)), f"defined twice: {sorted({n for n in names if names.count(n) > 1})}"
    bad = [n for n in names if not CODE.match(n) or n[0] not in FAMILIES]
    assert not bad, f"codes not a family letter and three digits: {bad}"
    assert names == list(catalogue()), "catalogue() lists the codes in the order they are defined"
    assert all(isinstance(t, str) for t in catalogue().values())
    by_text: dict[str, str] = {}
    for code, template in catalogue().items():
        assert template not in by_text, f"{code} repeats {by_text.get(template)}: share one code"
        by_text[template] = code
    for letter in FAMILIES:  # each family's codes are numbered in order, without gaps
        numbers = [int(n[1:]) for n in names if n[0] == letter]
        assert numbers == list(range(1, len(numbers) + 1)), f"family {letter}: {numbers}"


@pytest.mark.parametrize("code", list(catalogue()))
def test_every_template_formats_with_its_fields(code):
    template = getattr(Errors, code)
    declared = fields(template)
    for _, name, spec, _ in string.Formatter().parse(template):
        if name is not None:
            assert name.isidentifier(), f"{code}: field {name!r} is not a plain name (no {{}}, {{0}}, {{a.b}})"
            assert "{" not in (spec or ""), f"{code}: nested field in a format spec"
    values = {name: _sample(spec or "") for _, name, spec, _ in string.Formatter().parse(template) if name}
    assert set(values) == set(declared)
    text = template.format(**values)
    assert text.strip() == text and text, f"{code}: blank or padded message"
    assert "\n" not in text and "\r" not in text, f"{code}: CONTRACT.md's messages are one line"
    with pytest.raises(KeyError):
        if declared:
            template.format(**{k: v for k, v in values.items() if k != declared[0]})
        else:
            raise KeyError("no fields")


def _uses():
    """Every ``Errors.X`` in the package: (where, code, the ``Errors.X.format(...)`` call or None)."""
    for path in SOURCES:
        if path == PKG / "errors.py":
            continue
        tree = _tree(path)
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        for node in ast.walk(tree):
            code = _code_of(node)
            if code is None:
                continue
            attr = parents.get(node)
            call = parents.get(attr) if isinstance(attr, ast.Attribute) and attr.attr == "format" else None
            if not (isinstance(call, ast.Call) and call.func is attr):
                call = None
            yield f"{path.relative_to(PKG)}:{node.lineno}", code, call


def test_every_code_is_raised_with_exactly_its_fields():
    known = catalogue()
    used, faults = set(), []
    for where, code, call in _uses():
        if code not in known:
            faults.append(f"{where}: Errors.{code} is not in the catalogue")
            continue
        used.add(code)
        if call is None:
            faults.append(f"{where}: Errors.{code} is used without calling .format(...)")
        elif call.args or any(k.arg is None for k in call.keywords):
            faults.append(f"{where}: Errors.{code}.format takes its fields as keywords, each named")
        elif {k.arg for k in call.keywords} != set(fields(known[code])):
            faults.append(f"{where}: Errors.{code} has the fields {sorted(fields(known[code]))}, "
                          f"given {sorted(k.arg for k in call.keywords)}")
    assert not faults, "\n".join(faults)
    dead = [c for c in known if c not in used]
    assert not dead, f"catalogue entries raised nowhere (remove them): {dead}"


def test_each_code_is_raised_by_its_family_exception():
    faults = []
    for path in SOURCES:
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.Call) and _exception_of(node) and node.args:
                code = _formatted_code(node.args[0])
                if code and FAMILIES[code[0]].__name__ != _exception_of(node):
                    faults.append(f"{path.relative_to(PKG)}:{node.lineno}: {code} raised as {_exception_of(node)}, "
                                  f"its family is {FAMILIES[code[0]].__name__}")
    assert not faults, "\n".join(faults)


@pytest.mark.parametrize("module", CATALOGUED)
def test_catalogued_modules_pass_no_inline_message(module):
    """A message handed to an exception is ``Errors.X.format(...)`` — or a name holding one (a helper
    that raises what its caller formatted); never an f-string, a literal or text built in place."""
    path = PKG / module
    faults = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Call) and _exception_of(node):
            if not node.args:
                faults.append(f"{module}:{node.lineno}: {_exception_of(node)}() without a message")
                continue
            arg = node.args[0]
            if _formatted_code(arg) is None and not isinstance(arg, ast.Name):
                faults.append(f"{module}:{node.lineno}: {_exception_of(node)}({ast.unparse(arg)[:70]}) — "
                              f"catalogue it in reground_ppl/errors.py")
    assert not faults, "\n".join(faults)


def _docstring_families() -> dict[str, tuple[str, str]]:
    """errors.py's table: letter → (exception, what it covers)."""
    rows = re.findall(r"^``([A-Z])``\s+:class:`(\w+)`\s+(.+)$", errors.__doc__, re.M)
    return {letter: (exc, faults.strip()) for letter, exc, faults in rows}


def test_docstring_table_lists_every_family():
    table = _docstring_families()
    assert list(table) == list(FAMILIES), "errors.py's table lists the families of FAMILIES, in its order"
    assert {k: v[0] for k, v in table.items()} == {k: e.__name__ for k, e in FAMILIES.items()}


def test_user_docs_list_every_family_as_the_docstring_does():
    """docs/guide/limits.md's table of families is errors.py's: the same letters, exceptions and faults
    (reST ``x`` is Markdown `x`; the scene row links the scene format page)."""
    page = (PKG.parent / "docs" / "guide" / "limits.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([A-Z])` \| \{class\}`~reground_ppl\.errors\.(\w+)` \| (.+) \|$", page, re.M)
    docs = {letter: (exc, re.sub(r"\[([^]]+)\]\([^)]+\)", r"\1", faults)) for letter, exc, faults in rows}
    expected = {letter: (exc, faults.replace("``", "`").replace('CONTRACT.md "Scene"', "scene format"))
                for letter, (exc, faults) in _docstring_families().items()}
    assert docs == expected
