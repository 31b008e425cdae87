"""Every instruction the synthetic data generator produces parses back to its ground-truth program.

This ties the grounder's data (issue 3) to the parser (issue 2): the program type is canonical, so the
check is plain equality.
"""

import random

import pytest
from hypothesis import given, settings, strategies as st

from reground_ppl.grounding.data import Constraints, generate, render
from reground_ppl.language.parse import parse_instruction

CONSTRAINTS = Constraints.draw(0)


@settings(max_examples=150)
@given(scenario=st.integers(1, 6), seed=st.integers(0, 2**31 - 1), constrained=st.booleans(),
       variant=st.sampled_from(["positive", "absent", "ambiguous"]))
def test_generated_instruction_parses_to_its_program(scenario, seed, constrained, variant):
    rng = random.Random(seed)
    sample = generate(scenario, rng, CONSTRAINTS if constrained else None, variant)
    text = render(sample.program, rng)
    assert parse_instruction(text) == sample.program, text


@pytest.mark.parametrize("scenario", range(1, 7))
def test_many_per_scenario(scenario):
    rng = random.Random(1000 + scenario)
    for _ in range(60):
        sample = generate(scenario, rng, None)
        text = render(sample.program, rng)
        assert parse_instruction(text) == sample.program, text
