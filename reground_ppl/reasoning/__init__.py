"""Reasoning: Bayesian revision of perception labels from what an instruction implies (paper §4).

* :mod:`.model` — the label model in Pyro: perception priors × the grounding likelihood.
* :mod:`.exact` — exact inference: a fast streaming enumeration and Pyro's parallel enumeration.
* :mod:`.importance` — vectorised self-normalised importance sampling, three proposals, ESS, k̂.
* :mod:`.paper` — the paper's Eq. 13, literally, for comparison.
* :mod:`.brute` — the naive per-configuration reference.
* :mod:`.factors` — hand-written likelihoods (a seeded random table, a rule-based grounder).
* :mod:`.relabel` — scene + instruction → relabelled anchors, belief revision, clarification.
"""

from .exact import DEFAULT_BUDGET, exact_posterior, pyro_posterior
from .importance import (PROPOSALS, importance_posterior, instruction_proposal, make_proposal, prior_proposal,
                         program_nouns, vocabulary_proposal)
from .model import Candidates, label_model
from .paper import eq13
from .posterior import Posterior
from .relabel import METHODS, BeliefState, RelabelResult, clarification, relabel, revise

__all__ = [
    "Candidates", "label_model", "Posterior",
    "exact_posterior", "pyro_posterior", "DEFAULT_BUDGET",
    "importance_posterior", "prior_proposal", "instruction_proposal", "vocabulary_proposal", "make_proposal",
    "program_nouns", "PROPOSALS",
    "eq13",
    "relabel", "revise", "clarification", "BeliefState", "RelabelResult", "METHODS",
]
