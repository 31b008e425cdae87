"""Sphinx configuration of the reground-ppl documentation (``make docs``).

Markdown pages are MyST; the notebooks are rendered from their committed outputs (never executed
at build time); the API reference is generated from the package's docstrings by ``_ext/apipages.py``.
The build runs with warnings as errors (``-W --keep-going``).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
# one torch thread, as the CLI runs: importing every module for autodoc must stay light
os.environ.setdefault("OMP_NUM_THREADS", "1")

project = "reground-ppl"
author = "the reground-ppl developers"
copyright = "2026, the reground-ppl developers"
try:
    from reground_ppl import __version__ as release
except ImportError:  # pragma: no cover - the package is importable from ROOT
    release = "0.1.0"
version = release

extensions = [
    "myst_nb",  # MyST markdown and notebooks (it loads myst_parser itself)
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served from the site itself: the pages read offline too
    "apipages",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "README.md", "**/.ipynb_checkpoints", "showcase_figure.py"]
root_doc = "index"

# notebooks: shown exactly as committed (tests/test_notebooks.py re-executes them)
nb_execution_mode = "off"
nb_output_stderr = "remove"  # pybullet prints its build time on stderr
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autosummary_generate = False  # summary tables only; the pages are written by apipages
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"exclude-members": "__init__, __new__"}
add_module_names = False
# a dataclass field documented by its class and by the generated __init__ signature is fine
suppress_warnings = ["myst.header"]

html_theme = "furo"
html_title = "reground-ppl"
html_static_path = ["_static"]
html_show_sourcelink = False
html_theme_options = {"navigation_with_keys": True}


def _copy_notebooks(app) -> None:
    """Copy ``notebooks/*.ipynb`` (and their pictures) into the source tree: the site renders the
    committed files; ``docs/notebooks/*.ipynb`` is a build copy, ignored by git."""
    target = Path(app.srcdir) / "notebooks"
    target.mkdir(exist_ok=True)
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copyfile(nb, target / nb.name)


def setup(app):
    app.connect("builder-inited", _copy_notebooks)
