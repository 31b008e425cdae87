"""Language: the instruction parser (spaCy) and the module programs it produces (paper §2.2)."""

from .program import IT, Pick, Place, Program, Ref, Relation

__all__ = ["IT", "Pick", "Place", "Program", "Ref", "Relation", "parse_instruction"]


def parse_instruction(text: str, **kwargs):
    """Parse an English instruction into a :class:`Program` (see :mod:`~reground_ppl.language.parse`)."""
    from .parse import parse_instruction as _parse

    return _parse(text, **kwargs)
