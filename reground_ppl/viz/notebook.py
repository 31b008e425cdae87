"""Executing the project's notebooks and checking that their committed outputs are not stale.

:func:`execute` runs a notebook top to bottom with a real Jupyter kernel (nbclient) in a chosen
working directory; :func:`figures` counts its PNG outputs and :func:`keys` reads the ``[key] name ::
value`` lines that :func:`~.common.key` printed — the figures a re-execution must reproduce.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

from ..errors import Errors, PlotError
from .common import KEY_PREFIX, KEY_SEP, project_path

__all__ = ["notebooks", "execute", "figures", "keys", "errors", "stream_text"]

_KEY = re.compile(r"^" + re.escape(KEY_PREFIX) + r"(?P<name>.+?)" + re.escape(KEY_SEP) + r"(?P<value>.*)$", re.M)


def notebooks() -> list[Path]:
    """The project's notebooks (``notebooks/*.ipynb``), sorted by name."""
    return sorted(project_path("notebooks").glob("*.ipynb"))


def execute(path: str | Path, cwd: str | Path, timeout: int = 300):
    """``(executed notebook, seconds)``: ``path`` run top to bottom by a ``python3`` kernel whose
    working directory is ``cwd``. Cell errors are left in the outputs (see :func:`errors`)."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(str(path), as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                            allow_errors=False, resources={"metadata": {"path": str(cwd)}})
    start = time.perf_counter()
    try:
        client.execute()
    except CellExecutionError:
        pass  # the error is in the cell's outputs
    return nb, time.perf_counter() - start


def _outputs(nb):
    for cell in nb.cells:
        if cell.cell_type == "code":
            yield from cell.get("outputs", [])


def figures(nb) -> int:
    """The number of PNG images among the notebook's outputs."""
    return sum(1 for o in _outputs(nb) if "image/png" in o.get("data", {}))


def stream_text(nb) -> str:
    """Everything the notebook printed (stdout streams and text results), in order."""
    parts = []
    for o in _outputs(nb):
        if o.get("output_type") == "stream" and o.get("name") == "stdout":
            parts.append(o.get("text", ""))
    return "".join(parts)


def keys(nb) -> dict[str, str]:
    """The ``[key] name :: value`` figures the notebook printed (a repeated name: :class:`PlotError`)."""
    out: dict[str, str] = {}
    for m in _KEY.finditer(stream_text(nb)):
        name = m.group("name").strip()
        if name in out:
            raise PlotError(Errors.P013.format(name=name))
        out[name] = m.group("value").strip()
    return out


def errors(nb) -> list[str]:
    """``"ename: evalue"`` of every error output."""
    return [f"{o.get('ename')}: {o.get('evalue')}" for o in _outputs(nb) if o.get("output_type") == "error"]
