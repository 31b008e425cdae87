"""The notebooks run top to bottom with a real kernel (nbclient), from a scratch working directory,
and their committed outputs are current: the re-executed notebook draws as many figures and prints
the same ``[key]`` figures as the committed one (``notebooks/execute.py`` re-executes and rewrites them)."""

from __future__ import annotations

import math

import nbformat
import pytest

from reground_ppl.viz.notebook import errors, execute, figures, keys, notebooks

NOTEBOOKS = notebooks()


def test_there_are_the_four_notebooks():
    names = [p.name for p in NOTEBOOKS]
    assert len(names) >= 4 and [n[0] for n in names[:4]] == ["1", "2", "3", "4"], names


def _same(a: str, b: str) -> bool:
    """Equal, or both numbers equal to the printed precision (BLAS may move the last digit)."""
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return False
    return math.isclose(x, y, rel_tol=2e-3, abs_tol=1e-9)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_and_is_not_stale(path, tmp_path):
    committed = nbformat.read(str(path), as_version=4)
    assert not errors(committed), "the committed notebook holds an error"
    nb, seconds = execute(path, tmp_path)  # any working directory: a fresh empty one
    assert not errors(nb), errors(nb)
    assert figures(committed) > 0, "the committed notebook was saved without its outputs"
    assert figures(nb) == figures(committed), "stale outputs: rerun notebooks/execute.py"
    now, then = keys(nb), keys(committed)
    assert then, "the committed notebook prints no [key] figures"
    assert set(now) == set(then), "stale outputs: rerun notebooks/execute.py"
    stale = {k: (then[k], now[k]) for k in now if not _same(now[k], then[k])}
    assert not stale, f"stale outputs (committed, now): {stale}; rerun notebooks/execute.py"
    assert not list(tmp_path.iterdir()), "a notebook wrote into its working directory"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_finds_files_through_the_package(path):
    """No paths relative to the notebook's folder: they break when it runs from elsewhere."""
    nb = nbformat.read(str(path), as_version=4)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    for bad in ("../", "examples/", "inference/results/", "models/", "os.chdir", "__file__"):
        assert bad not in code, f"{path.name} uses {bad!r}: find files through reground_ppl.resources / viz"
    assert "viz.setup(seed=" in code, f"{path.name} is not seeded through viz.setup"
