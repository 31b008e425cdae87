"""reground-ppl: probabilistic reasoning over perception labels with what an instruction implies.

Stages, each importing only from those before it (paper Fig. 2):
perception → anchoring → language → grounding → reasoning → action → loop.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
