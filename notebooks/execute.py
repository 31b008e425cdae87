"""Execute the notebooks top to bottom (a real kernel, from a scratch working directory) and
write them back with their outputs; prints each one's wall time, figures and key figures.

    .venv/bin/python notebooks/execute.py                 # all of them
    .venv/bin/python notebooks/execute.py notebooks/1_posterior_queries.ipynb
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import nbformat

from reground_ppl.viz.notebook import errors, execute, figures, keys, notebooks


def main(argv: list[str]) -> int:
    paths = [Path(a) for a in argv] or notebooks()
    status = 0
    for path in paths:
        with tempfile.TemporaryDirectory() as cwd:
            nb, seconds = execute(path, cwd)
        bad = errors(nb)
        print(f"{path.name}: {seconds:.1f} s, {figures(nb)} figures, {len(keys(nb))} keys"
              + (f", ERRORS: {bad}" if bad else ""))
        if bad:
            status = 1
            continue
        nbformat.write(nb, str(path))
    return status


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
