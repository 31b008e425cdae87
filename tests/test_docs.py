"""The documentation site builds without a warning, and shows what it promises: every module's API
page, every benchmark page (found by glob), the four notebooks with their committed figures.

The build is the one ``make docs`` runs (``-W --keep-going``), its output in a temporary folder (the
generated sources ``docs/api/`` and ``docs/notebooks/``, ignored by git, are rewritten); about
30 s of CPU (autodoc imports every module), 1.5–2.5 min wall on the loaded 2-core machine.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html")
    doctrees = tmp_path_factory.mktemp("doctrees")
    build = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-d",
                            str(doctrees), str(DOCS), str(out)], cwd=ROOT, capture_output=True, text=True,
                           timeout=900)
    assert build.returncode == 0, build.stderr[-4000:]
    assert "WARNING" not in build.stderr and "ERROR" not in build.stderr, build.stderr[-4000:]
    return out


def test_make_docs_is_the_same_build():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^docs: \$\(STAMP\)\n\t\$\(BIN\)/python -m sphinx -W --keep-going -q -b html docs docs/_build/html$",
                     makefile, re.M)
    assert "docs/_build/" in (ROOT / ".gitignore").read_text(encoding="utf-8")


def test_every_module_has_an_api_page(site):
    import reground_ppl

    names = ["reground_ppl"] + [m.name for m in pkgutil.walk_packages(reground_ppl.__path__, "reground_ppl.")
                                if m.name != "reground_ppl.__main__" and not m.name.rsplit(".", 1)[-1].startswith("_")]
    for name in names:
        page = site / "api" / f"{name}.html"
        assert page.exists(), name
        html = page.read_text(encoding="utf-8")
        for public in getattr(importlib.import_module(name), "__all__", []):
            assert f">{public}<" in html or f'{public}</span>' in html, (name, public)


def test_reasoning_page_documents_the_posterior_api(site):
    html = (site / "api" / "reground_ppl.reasoning.relabel.html").read_text(encoding="utf-8")
    for anchor in ('id="reground_ppl.reasoning.relabel.relabel"', 'id="reground_ppl.reasoning.relabel.BeliefState"',
                   'id="reground_ppl.reasoning.relabel.BeliefState.tell"'):
        assert anchor in html
    assert "Revise" in html and ":param" not in html  # reST fields rendered, not shown raw


def test_benchmark_pages_appear_by_glob(site):
    index = (site / "benchmarks.html").read_text(encoding="utf-8")
    for page in sorted((DOCS / "benchmarks").glob("*.md")):
        assert (site / "benchmarks" / f"{page.stem}.html").exists(), page.name
        assert f'href="benchmarks/{page.stem}.html"' in index, page.name
    for figure in ("grounder-learning-curve", "success", "anchoring", "exact_scaling"):
        assert any(figure in p.name for p in (site / "_images").iterdir()), figure


def test_notebooks_rendered_with_their_committed_outputs(site):
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        html = (site / "notebooks" / f"{nb.stem}.html").read_text(encoding="utf-8")
        committed = nb.read_text(encoding="utf-8").count('"image/png"')
        assert committed > 0 and html.count("<img") >= committed, nb.name


def test_pages_name_only_documented_objects(site):
    """A page's reference to a class, function or module resolves to its API entry (a rename in
    the code fails here instead of leaving a dead name on a page)."""
    xref = re.compile(r'(<a [^>]*>)?<code class="xref py[^"]*"[^>]*>(.*?)</code>', re.S)
    pages = [site / "index.html", site / "api.html"] + sorted((site / "guide").glob("*.html")) \
        + sorted((site / "benchmarks").glob("*.html"))
    dead = {}
    for page in pages:
        names = [re.sub("<[^>]+>", "", m.group(2)) for m in xref.finditer(page.read_text(encoding="utf-8"))
                 if not m.group(1)]
        if names:
            dead[page.name] = names
    assert not dead, dead
