"""Shipped weights: checksum, safe loading, vocabulary / grid checks, round trip."""

import dataclasses
import json
import shutil

import pytest
import torch

from reground_ppl.errors import WeightsError
from reground_ppl.frame import GridSpec
from reground_ppl.grounding.data import Constraints
from reground_ppl.grounding.executor import Grounder
from reground_ppl.grounding.weights import DEFAULT_WEIGHTS, checksum_path, load_grounder, save_grounder, sha256_of
from reground_ppl.vocabulary import vocabulary


def test_shipped_weights_load_and_are_small():
    assert DEFAULT_WEIGHTS.stat().st_size < 20 * 2 ** 20
    expected = checksum_path(DEFAULT_WEIGHTS).read_text().split()[0]
    assert sha256_of(DEFAULT_WEIGHTS.read_bytes()) == expected
    g = load_grounder()
    assert g.meta["vocabulary"] == vocabulary().digest and g.meta["grid"]["shape"] == [16, 16, 4]
    assert isinstance(g.constraints, Constraints) and g.constraints.seed == g.meta["seed"]
    assert not any(p.requires_grad for p in g.parameters())


def test_round_trip(tmp_path):
    g = Grounder(seed=3)
    with torch.no_grad():
        g.calibration.copy_(torch.tensor([1.5, -0.5]))
    cons = Constraints.draw(3)
    digest = save_grounder(g, tmp_path / "g.pt", cons, {"seed": 3})
    assert (tmp_path / "g.sha256").read_text().startswith(digest)
    h = load_grounder(tmp_path / "g.pt")
    for (k, a), (_, b) in zip(g.state_dict().items(), h.state_dict().items()):
        assert torch.equal(a, b), k
    assert torch.equal(h.constraints.columns, cons.columns)


def test_altered_file_is_refused(tmp_path):
    path = tmp_path / "g.pt"
    shutil.copy(DEFAULT_WEIGHTS, path)
    shutil.copy(checksum_path(DEFAULT_WEIGHTS), checksum_path(path))
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="sha256"):
        load_grounder(path)
    checksum_path(path).unlink()
    with pytest.raises(WeightsError, match="no checksum"):
        load_grounder(path)
    with pytest.raises(WeightsError, match="No such file|not exist"):
        load_grounder(tmp_path / "missing.pt")


def test_other_vocabulary_or_grid_is_refused(tmp_path):
    other = dataclasses.replace(vocabulary(), digest="0123456789abcdef")
    save_grounder(Grounder(vocab=other), tmp_path / "v.pt")
    with pytest.raises(WeightsError, match="vocabulary '0123456789abcdef'"):
        load_grounder(tmp_path / "v.pt")
    save_grounder(Grounder(spec=GridSpec((8, 8, 2))), tmp_path / "s.pt")
    with pytest.raises(WeightsError, match=r"\(8, 8, 2\) grid"):
        load_grounder(tmp_path / "s.pt")
    with pytest.raises(WeightsError, match="grid"):
        load_grounder(spec=GridSpec((8, 8, 2)))


class _Payload:  # anything but plain tensors must not load
    pass


def test_pickled_code_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"meta": json.dumps({"format": "reground-grounder/1"}), "x": _Payload()}, path)
    checksum_path(path).write_text(sha256_of(path.read_bytes()) + "  evil.pt\n")
    with pytest.raises(WeightsError, match="cannot be read"):
        load_grounder(path)


def test_weights_trained_on_other_semantics_are_refused(tmp_path):
    """The weights record a digest of grounding/semantics.py's truth tables; another one is refused
    (a file without it predates the digest and is read as trained on the semantics it had then)."""
    from reground_ppl.grounding.forms import Forms
    from reground_ppl.grounding.forms_weights import load_forms, save_forms
    from reground_ppl.grounding.semantics import LEGACY_RELATIONS_DIGEST, semantics_digest

    assert semantics_digest("relations") == LEGACY_RELATIONS_DIGEST  # the shipped grounder's semantics
    assert semantics_digest("forms") != semantics_digest("relations")
    save_forms(Forms(), tmp_path / "f.safetensors")
    assert load_forms(tmp_path / "f.safetensors").meta["semantics"] == semantics_digest("forms")
    save_forms(Forms(), tmp_path / "old.safetensors", meta={"semantics": "0123456789abcdef"})
    with pytest.raises(WeightsError, match="other grid semantics .*0123456789abcdef.*reground train --model forms"):
        load_forms(tmp_path / "old.safetensors")
    save_grounder(Grounder(), tmp_path / "g.pt", meta={"semantics": "fedcba9876543210"})
    with pytest.raises(WeightsError, match="other grid semantics .*fedcba9876543210"):
        load_grounder(tmp_path / "g.pt")
    save_grounder(Grounder(), tmp_path / "legacy.pt")
    load_grounder(tmp_path / "legacy.pt")  # no digest recorded: the legacy semantics, which are today's
