"""Packaging detail pyproject.toml cannot say alone: the top-level ``models/`` and ``examples/``
folders ship inside the wheel as ``reground_ppl/_models`` and ``reground_ppl/_examples`` (package
data the installed package finds through :mod:`reground_ppl.resources`), while every
``reground_ppl`` subpackage is still discovered automatically. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["reground_ppl", "reground_ppl.*"])
    + ["reground_ppl._models", "reground_ppl._examples"],
    package_dir={"reground_ppl._models": "models", "reground_ppl._examples": "examples"},
)
