"""Execute the notebooks top to bottom (a real kernel, from a scratch working directory) and
write them back with their outputs; prints each one's wall and CPU time, figures and key figures, and
saves the first figure of the cell tagged ``readme`` as ``notebooks/figures/<name>.png`` (the
README's picture of that notebook).

    .venv/bin/python notebooks/execute.py                 # all of them
    .venv/bin/python notebooks/execute.py notebooks/1_posterior_queries.ipynb
"""

from __future__ import annotations

import base64
import resource
import sys
import tempfile
from pathlib import Path

import nbformat

from reground_ppl.files import atomic_write
from reground_ppl.viz.notebook import errors, execute, figures, keys, notebooks


def readme_figure(nb) -> bytes | None:
    """The first PNG output of the first code cell tagged ``readme``."""
    for cell in nb.cells:
        if cell.cell_type == "code" and "readme" in cell.metadata.get("tags", []):
            for o in cell.get("outputs", []):
                if "image/png" in o.get("data", {}):
                    return base64.b64decode(o["data"]["image/png"])
    return None


def main(argv: list[str]) -> int:
    paths = [Path(a) for a in argv] or notebooks()
    status = 0
    for path in paths:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        with tempfile.TemporaryDirectory() as cwd:
            nb, seconds = execute(path, cwd)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the kernel, shut down and reaped
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        bad = errors(nb)
        print(f"{path.name}: {seconds:.1f} s wall, {cpu:.1f} s CPU (kernel), {figures(nb)} figures, {len(keys(nb))} keys"
              + (f", ERRORS: {bad}" if bad else ""))
        if bad:
            status = 1
            continue
        nbformat.write(nb, str(path))
        picture = readme_figure(nb)
        if picture is not None:
            out = path.parent / "figures" / f"{path.stem}.png"
            out.parent.mkdir(exist_ok=True)
            atomic_write(str(out), picture)
    return status


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
