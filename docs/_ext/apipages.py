"""Sphinx extension: the API reference, one page per module of :mod:`reground_ppl`, written at
build time from the package itself.

Every module found by :func:`pkgutil.walk_packages` gets a page under ``docs/api/`` (so a module
added later appears without editing the docs): its docstring, a summary table of its ``__all__``
and each public name documented by autodoc. A name re-exported from another module (a package's
``__init__`` listing its submodules' names) is linked to the page that documents it rather than
documented twice. ``docs/api/`` is generated: it is rewritten on every build and ignored by git.

Why not ``autosummary :recursive:``: it resolves ``reground_ppl.reasoning.relabel`` as the
*function* the package exports under that name and never documents the module of the same name.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ModuleInfo", "collect", "write_pages", "setup"]

PACKAGE = "reground_ppl"
SKIP = {f"{PACKAGE}.__main__"}  # runs the CLI when imported


@dataclass
class ModuleInfo:
    """One module's public names, sorted into what its page documents and what it links to."""

    name: str
    is_package: bool
    documented: list[tuple[str, str]] = field(default_factory=list)  # (name, autodoc directive)
    linked: list[tuple[str, str]] = field(default_factory=list)  # (name, target's full name)
    submodules: list[str] = field(default_factory=list)


def _kind(obj) -> str:
    if inspect.isclass(obj):
        return "autoclass"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj) or inspect.ismethod(obj):
        return "autofunction"
    return "autodata"


def _home(obj) -> tuple[str, str] | None:
    """The module and qualified name a class or function was defined under."""
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return obj.__module__, obj.__qualname__
    return None


def collect() -> list[ModuleInfo]:
    """Import every module of the package and decide where each public name is documented."""
    package = importlib.import_module(PACKAGE)
    names = [PACKAGE] + [m.name for m in pkgutil.walk_packages(package.__path__, PACKAGE + ".")
                         if m.name not in SKIP and not m.name.split(".")[-1].startswith("_")]
    modules = {n: importlib.import_module(n) for n in names}
    exported = {n: list(getattr(m, "__all__", [])) for n, m in modules.items()}
    # where a class or function is documented: its defining module if that lists it, else the
    # deepest module listing it (a name listed only by a package's __init__ is documented there)
    where: dict[int, str] = {}
    for n in sorted(names, key=lambda s: -s.count(".")):
        for name in exported[n]:
            obj = getattr(modules[n], name)
            home = _home(obj)
            if home is None:
                continue
            if home[0] in exported and home[1] in exported[home[0]]:
                where[id(obj)] = f"{home[0]}.{home[1]}"
            else:
                where.setdefault(id(obj), f"{n}.{name}")
    infos = []
    for n in names:
        mod = modules[n]
        info = ModuleInfo(n, hasattr(mod, "__path__"))
        for name in exported[n]:
            obj = getattr(mod, name)
            target = where.get(id(obj))
            if target is not None and target != f"{n}.{name}":
                info.linked.append((name, target))
            elif info.is_package and _kind(obj) == "autodata" and _data_elsewhere(n, name, obj, modules, exported):
                info.linked.append((name, _data_elsewhere(n, name, obj, modules, exported)))
            else:
                info.documented.append((name, _kind(obj)))
        info.submodules = [s for s in names if s != n and s.rsplit(".", 1)[0] == n]
        infos.append(info)
    return infos


def _data_elsewhere(pkg, name, obj, modules, exported) -> str | None:
    """A package's constant that one of its submodules also exports (the same object)."""
    for n, names in exported.items():
        if n != pkg and n.startswith(pkg + ".") and name in names and getattr(modules[n], name) is obj:
            return f"{n}.{name}"
    return None


def _summary(doc: str | None) -> str:
    """A module docstring's first paragraph on one line, its cross-references shown as literals
    (they are written relative to their own module, which the package page is not)."""
    first = inspect.cleandoc(doc or "").split("\n\n")[0]
    first = re.sub(r":[a-z]+:`~?\.?([^`]+)`", lambda m: f"``{m.group(1)}``", first)
    return " ".join(first.split())


def _short_value(obj) -> bool:
    """Whether a constant's value is worth showing: a scalar or a small tuple of them."""
    simple = (int, float, str, bool, type(None))
    if isinstance(obj, (tuple, frozenset)):
        return all(isinstance(x, simple) for x in obj) and len(repr(obj)) <= 120
    return isinstance(obj, simple) and len(repr(obj)) <= 80


def _page(info: ModuleInfo) -> str:
    title = f"``{info.name}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {info.name}", "   :no-members:", "",
             # the tables name every entry in full: no current module to prefix them with
             ".. currentmodule:: None", ""]
    if info.submodules:
        # not autosummary: it would summarise reground_ppl.reasoning.relabel by the function of
        # that name, and cut "Eq. 13" at its full stop
        lines += ["**Modules**", "", ".. list-table::", "   :widths: 35 65", ""]
        for sub in info.submodules:
            lines += [f"   * - :mod:`{sub}`", f"     - {_summary(importlib.import_module(sub).__doc__)}"]
        lines += ["", ".. toctree::", "   :hidden:", ""]
        lines += [f"   {s}" for s in info.submodules]
        lines += [""]
    if info.documented or info.linked:
        lines += ["**Public names** (``__all__``)", "", ".. autosummary::", "   :nosignatures:", ""]
        lines += [f"   ~{info.name}.{name}" for name, _ in info.documented]
        lines += [f"   ~{target}" for _, target in info.linked]
        lines += [""]
    lines += [f".. currentmodule:: {info.name}", ""]
    mod = importlib.import_module(info.name)
    for name, directive in info.documented:
        lines += [f".. {directive}:: {info.name}.{name}"]
        if directive == "autoclass":
            lines += ["   :members:"]
            if getattr(mod, name).__bases__ != (object,):  # "Bases: object" says nothing
                lines += ["   :show-inheritance:"]
        elif directive == "autodata" and not _short_value(getattr(mod, name)):
            lines += ["   :no-value:"]
        lines += [""]
    return "\n".join(lines)


def write_pages(out: Path) -> list[str]:
    """Write one ``.rst`` page per module into ``out`` (emptied first); returns the module names."""
    infos = collect()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for info in infos:
        (out / f"{info.name}.rst").write_text(_page(info), encoding="utf-8")
    return [i.name for i in infos]


def _generate(app) -> None:
    write_pages(Path(app.srcdir) / "api")


def _no_type_docstring(app, what, name, obj, options, lines) -> None:
    """A constant has no docstring of its own; autodoc would show its type's (``dict``'s, an
    array's): drop that."""
    if what in ("data", "attribute") and not (inspect.isclass(obj) or inspect.isroutine(obj)):
        doc = inspect.getdoc(type(obj)) or ""
        if lines and "\n".join(lines).strip() == doc.strip():
            lines.clear()


def setup(app):
    """Register the page writer to run before Sphinx reads the sources."""
    app.connect("builder-inited", _generate)
    app.connect("autodoc-process-docstring", _no_type_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
