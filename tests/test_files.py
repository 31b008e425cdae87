"""files.read_verified: the one reader of shipped files (weights, calibrations)."""

import hashlib

import pytest
from hypothesis import given, settings, strategies as st

from reground_ppl.errors import WeightsError
from reground_ppl.files import read_verified, sha256_line


def _ship(tmp_path, data: bytes, name: str = "m.bin"):
    path = tmp_path / name
    path.write_bytes(data)
    path.with_suffix(".sha256").write_text(f"{hashlib.sha256(data).hexdigest()}  {name}\n")
    return path


def test_a_verified_file_reads_whole(tmp_path):
    path = _ship(tmp_path, b"weights" * 100)
    assert read_verified(path, what="w", limit=1 << 20) == b"weights" * 100


def test_each_fault_is_named(tmp_path):
    path = _ship(tmp_path, b"x" * 2048)
    with pytest.raises(WeightsError, match="2,048 bytes, over the limit"):
        read_verified(path, what="w", limit=1024)
    with pytest.raises(WeightsError, match=r"^w .*missing.bin.*: No such file.*\(make it\)$"):
        read_verified(tmp_path / "missing.bin", what="w", limit=1 << 20, hint=" (make it)")
    path.with_suffix(".sha256").write_text("not a digest\n")
    with pytest.raises(WeightsError, match="not a sha256 line"):
        read_verified(path, what="w", limit=1 << 20)
    assert read_verified(path, what="w", limit=1 << 20, verify=False) == b"x" * 2048
    path.with_suffix(".sha256").unlink()
    with pytest.raises(WeightsError, match="no checksum file"):
        read_verified(path, what="w", limit=1 << 20)


def test_sidecar_may_be_named(tmp_path):
    path = _ship(tmp_path, b"abc")
    other = tmp_path / "other.sha256"
    path.with_suffix(".sha256").rename(other)
    assert read_verified(path, what="w", limit=1 << 20, sidecar=other) == b"abc"


@settings(max_examples=50, deadline=None)
@given(data=st.binary(min_size=1, max_size=256), at=st.integers(min_value=0), bit=st.integers(0, 7))
def test_any_flipped_bit_is_refused(tmp_path_factory, data, at, bit):
    tmp = tmp_path_factory.mktemp("flip")
    path = _ship(tmp, data)
    changed = bytearray(data)
    changed[at % len(data)] ^= 1 << bit
    path.write_bytes(bytes(changed))
    with pytest.raises(WeightsError, match="sha256 does not match"):
        read_verified(path, what="w", limit=1 << 20)


def test_sha256_line_reads_sha256sum_output(tmp_path):
    side = tmp_path / "a.sha256"
    side.write_text("A" * 64 + "  a.bin\n")
    assert sha256_line(side) == "a" * 64
    side.write_bytes(b"\xff\xfe")
    assert sha256_line(side) is None
    assert sha256_line(tmp_path / "none.sha256") is None
