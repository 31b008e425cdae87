"""reground-ppl: probabilistic reasoning over perception labels with what an instruction implies.

Stages, each importing only from those before it (paper Fig. 2):
perception → anchoring → language → grounding → reasoning → action.
"""

__version__ = "0.1.0"
