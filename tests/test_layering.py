"""The package's one-way flow (paper Fig. 2): a stage imports only from stages before it."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "reground_ppl"
BASE = {"errors", "frame", "vocabulary", "files", "data", "resources"}
ORDER = ["perception", "anchoring", "language", "grounding", "reasoning", "action", "loop", "viz", "cli"]


def stage_of(module: str) -> str | None:
    """'reground_ppl.grounding.grid' → 'grounding'; base modules → 'base'."""
    parts = module.split(".")
    if parts[0] != "reground_ppl" or len(parts) < 2:
        return None
    return "base" if parts[1] in BASE else parts[1]


def imports(path: Path) -> set[str]:
    rel = path.relative_to(PKG.parent).with_suffix("")
    package = list(rel.parts[:-1]) if rel.name != "__init__" else list(rel.parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                out.add(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                out.add(node.module)
    return out


FILES = sorted(p for p in PKG.rglob("*.py") if p.parent != PKG or p.stem not in ("__main__", "__init__"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_flow_one_way(path):
    own = stage_of(".".join(path.relative_to(PKG.parent).with_suffix("").parts))
    if own in (None, "cli"):
        return
    allowed = {"base"} if own == "base" else {"base", *ORDER[: ORDER.index(own) + 1]}
    for module in imports(path):
        stage = stage_of(module)
        if stage is not None:
            assert stage in allowed, f"{path.relative_to(PKG)} ({own}) imports {module} ({stage})"
