"""Grounding: the grid preprocessor and the neural module grounder (paper §2.2, §5)."""

__all__: list[str] = []  # the stage's names live in its modules
