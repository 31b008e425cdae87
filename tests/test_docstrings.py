"""Every public module, class and function has a docstring the API reference shows.

Walks every module of the package: each has a module docstring and an ``__all__``; every class and
function it lists has a docstring of its own (not the signature a dataclass writes), and so does
every public method and property a listed class defines itself.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil

import reground_ppl

SKIP = {"reground_ppl.__main__"}  # importing it runs the command line


def _modules():
    yield reground_ppl
    for m in pkgutil.walk_packages(reground_ppl.__path__, "reground_ppl."):
        if m.name not in SKIP and not m.name.rsplit(".", 1)[-1].startswith("_"):
            yield importlib.import_module(m.name)


def _documented(obj) -> bool:
    doc = (inspect.getdoc(obj) or "").strip()
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and doc.startswith(f"{obj.__name__}("):
        return False  # the signature dataclasses write when a class has no docstring of its own
    return bool(doc)


def _own_members(cls):
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, property):
            yield name, value.fget
        elif isinstance(value, (staticmethod, classmethod)):
            yield name, value.__func__
        elif inspect.isfunction(value):
            yield name, value


def test_every_module_has_a_docstring_and_all():
    missing = [m.__name__ for m in _modules() if not (m.__doc__ or "").strip()]
    assert not missing, f"modules without a docstring: {missing}"
    no_all = [m.__name__ for m in _modules() if not hasattr(m, "__all__")]
    assert not no_all, f"modules without __all__: {no_all}"


def test_every_public_class_and_function_has_a_docstring():
    missing = []
    for mod in _modules():
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and not _documented(obj):
                missing.append(f"{mod.__name__}.{name}")
    assert not missing, f"public names without a docstring: {missing}"


def test_every_public_method_has_a_docstring():
    missing = []
    for mod in _modules():
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if inspect.isclass(obj) and obj.__module__ == mod.__name__:
                missing += [f"{mod.__name__}.{name}.{m}" for m, fn in _own_members(obj)
                            if fn is not None and not (fn.__doc__ or "").strip()]
    assert not missing, f"{len(missing)} public methods without a docstring: {missing}"
