"""Reasoning: Bayesian revision of perception labels from what an instruction implies (paper §4).

* :mod:`.model` — the label model in Pyro: perception priors × the grounding likelihood.
* :mod:`.exact` — exact inference: a fast streaming enumeration and Pyro's parallel enumeration.
* :mod:`.importance` — vectorised self-normalised importance sampling, three proposals, ESS, k̂.
* :mod:`.paper` — the paper's Eq. 13, literally, for comparison.
* :mod:`.brute` — the naive per-configuration reference.
* :mod:`.factors` — hand-written likelihoods (a seeded random table, a rule-based grounder).
* :mod:`.relabel` — scene + instruction → relabelled anchors, belief revision, clarification.
* :mod:`.answer` — what follows inference, shared by both backends (torch-free): the decision, the
  question, revision, the result types; :mod:`.result` — the posterior type.
* :mod:`.fast` — exact relabelling of small scenes in numpy, without torch or Pyro (the CLI's cold
  start): :func:`relabel_fast`.
"""

__all__ = [
    "Candidates", "label_model", "Posterior",
    "exact_posterior", "pyro_posterior", "DEFAULT_BUDGET",
    "importance_posterior", "prior_proposal", "instruction_proposal", "vocabulary_proposal", "make_proposal",
    "program_nouns", "PROPOSALS",
    "eq13",
    "relabel", "revise", "clarification", "BeliefState", "RelabelResult", "METHODS",
    "relabel_fast", "fast_applicable",
]

import sys
import types

# Loaded on first use (PEP 562): importing the package for its torch-free ``limits`` (the CLI's
# --help and argument checks) must not import torch and Pyro.
_LAZY = {"DEFAULT_BUDGET": ".limits", "PROPOSALS": ".limits", "METHODS": ".limits",
         "exact_posterior": ".exact", "pyro_posterior": ".exact",
         "importance_posterior": ".importance", "prior_proposal": ".importance",
         "instruction_proposal": ".importance", "vocabulary_proposal": ".importance",
         "make_proposal": ".importance", "program_nouns": ".importance",
         "Candidates": ".model", "label_model": ".model", "eq13": ".paper", "Posterior": ".posterior",
         "relabel": ".relabel", "revise": ".relabel", "clarification": ".relabel",
         "BeliefState": ".relabel", "RelabelResult": ".relabel",
         "relabel_fast": ".fast", "fast_applicable": ".fast"}


class _Package(types.ModuleType):
    """The package object. The import system binds each imported submodule as an attribute of its
    package; for ``relabel`` the public name is the function (as it was before the lazy imports),
    so importing :mod:`.relabel` must not rebind it to the module."""

    def __setattr__(self, name: str, value) -> None:
        if name == "relabel" and isinstance(value, types.ModuleType):
            value = value.relabel
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
