"""Grounding: the grid preprocessor and the neural module grounder (paper §2.2, §5)."""
