"""Every row of issue 13's table: the input, and the one `error:` line with exit 2 it must give
(or the exact round-trip). Run in-process through ``reground_ppl.cli.main`` unless the process
itself matters (argv bytes, warnings on stderr)."""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from reground_ppl.cli import main
from reground_ppl.errors import WeightsError

ROOT = Path(__file__).resolve().parents[1]
SHOWCASE = str(ROOT / "examples" / "showcase.json")
MODELS = ROOT / "models"


def run(argv, capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def one_error(code, out, err, *needles):
    assert code == 2, (code, err)
    assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
    for n in needles:
        assert n in err, (n, err)


def scene_file(tmp_path, text: str | bytes) -> str:
    p = tmp_path / "s.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    return str(p)


def test_row_lone_surrogate_instruction(capsys):
    one_error(*run(["parse", "put it on the \ud83d plate"], capsys), "surrogate")
    one_error(*run(["relabel", SHOWCASE, "put it on the \ud83d plate", "--held", "ball-1"], capsys), "surrogate")


def test_row_lone_surrogate_from_argv_bytes():
    """A broken pipe's bytes on the command line reach Python as lone surrogates (surrogateescape)."""
    proc = subprocess.run([sys.executable.encode(), b"-m", b"reground_ppl", b"parse", b"put it on the \xed\xa0\xbd plate"],
                          capture_output=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == b""
    assert proc.stderr.startswith(b"error: ") and proc.stderr.count(b"\n") == 1 and b"surrogate" in proc.stderr


def test_row_scene_nested_10000_deep(capsys, tmp_path):
    path = scene_file(tmp_path, '{"anchors": [' + '{"a":' * 10000 + "1" + "}" * 10000 + "]}")
    one_error(*run(["relabel", path, "pick up the mug"], capsys), "nested", "s.json")


def test_row_huge_seed(capsys):
    one_error(*run(["relabel", SHOWCASE, "pick up the mug", "--method", "importance", "--seed",
                    "99999999999999999999999"], capsys), "seed", "18,446,744,073,709,551,615")


def test_row_samples_past_the_cap(capsys):
    one_error(*run(["relabel", SHOWCASE, "pick up the mug", "--method", "importance", "--samples", "100000000"],
                   capsys), "samples", "10,000,000")


@pytest.mark.parametrize("fault", ["sidecar not JSON", "sidecar not text", "corrupted and re-summed", "truncated and re-summed"])
def test_row_grounder_weights_faults(fault, capsys, tmp_path):
    w, side = tmp_path / "g.pt", tmp_path / "g.sha256"
    data = bytearray((MODELS / "grounder.pt").read_bytes())
    if fault == "sidecar not JSON":
        side.write_text("{not json")
    elif fault == "sidecar not text":
        side.write_bytes(b"\xff\xfe\x00")
    else:
        if fault.startswith("corrupted"):
            for i in range(200, len(data), 997):
                data[i] ^= 0x5A
        else:
            data = data[: len(data) // 3]
        side.write_text(hashlib.sha256(bytes(data)).hexdigest() + "  g.pt\n")
    w.write_bytes(bytes(data))
    one_error(*run(["relabel", SHOWCASE, "pick up the mug", "--weights", str(w)], capsys), "g.")


@pytest.mark.parametrize("fault", ["card not JSON", "card not UTF-8", "card without sha256", "weights corrupted and re-summed"])
def test_row_classifier_card_and_weights_faults(fault, tmp_path):
    from reground_ppl.perception.classifier import load_classifier

    w, card = tmp_path / "c.safetensors", tmp_path / "c.json"
    src = next(MODELS.glob("classifier*.safetensors"))
    data = bytearray(src.read_bytes())
    doc = json.loads(src.with_suffix(".json").read_text())
    if fault == "card not JSON":
        card.write_text("{oops")
    elif fault == "card not UTF-8":
        card.write_bytes(b"\xff{}")
    elif fault == "card without sha256":
        card.write_text("[]")
    else:
        for i in range(64, len(data), 1009):
            data[i] ^= 0xA5
        data[:8] = (10 ** 12).to_bytes(8, "little")  # a header length beyond the file
        card.write_text(json.dumps({**doc, "sha256": hashlib.sha256(bytes(data)).hexdigest()}))
    w.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match=r"c\.(json|safetensors)"):
        load_classifier(w)


@pytest.mark.parametrize("fault", ["not JSON", "not UTF-8", "fields missing"])
def test_row_matcher_faults(fault, tmp_path):
    from reground_ppl.anchoring.matching import load_match_function

    path = tmp_path / "m.json"
    raw = {"not JSON": b"{x", "not UTF-8": b"\xff\xff", "fields missing": b"{}"}[fault]
    path.write_bytes(raw)
    (tmp_path / "m.sha256").write_text(hashlib.sha256(raw).hexdigest() if fault != "not UTF-8" else "00")
    with pytest.raises(WeightsError, match="m.json"):
        load_match_function(path)


def test_row_unusual_unicode_ids_round_trip_or_are_refused(capsys, tmp_path):
    """Accepted ids come back exactly from `relabel --out`; ids that cannot are refused (see also
    tests/test_fuzz_scene.py, which does this for generated ids)."""
    doc = json.loads(Path(SHOWCASE).read_text())
    doc["anchors"][0]["id"] = "pot\u0301-1-中文-😀"
    out = tmp_path / "out.json"
    code, _, err = run(["relabel", scene_file(tmp_path, json.dumps(doc)), "pick up the mug", "--out", str(out)], capsys)
    assert code == 0, err
    assert json.loads(out.read_text())["anchors"][0]["id"] == "pot\u0301-1-中文-😀"
    doc["anchors"][0]["id"] = "pot\u202e1"
    one_error(*run(["relabel", scene_file(tmp_path, json.dumps(doc)), "pick up the mug"], capsys), "id")


@pytest.mark.parametrize("content,needle", [
    (b"\xff", "not UTF-8"),
    ('{"anchors": [{"id": "x", "position": [' + "9" * 401 + ', 0, 0], "labels": {"mug": 1}}]}', "position"),
    ('{"anchors": [{"id": "x", "position": [' + "9" * 4301 + ', 0, 0], "labels": {"mug": 1}}]}', "4,300 digits"),
    ('{"anchors": [{"id": "x", "position": [0.1, 0, 0], "labels": {"mug": ' + "9" * 401 + '}}]}', "labels.mug"),
    ('{"anchors": [{"id": "x", "position": [NaN, 0, 0], "labels": {"mug": 1}}]}', "NaN"),
    ('{"anchors": [{"id": "x", "position": [1e999, 0, 0], "labels": {"mug": 1}}]}', "finite"),
])
def test_row_not_utf8_and_huge_numbers(content, needle, capsys, tmp_path):
    one_error(*run(["relabel", scene_file(tmp_path, content), "pick up the mug"], capsys), "s.json", needle)


def test_row_lone_surrogate_anchor_id(capsys, tmp_path):
    path = scene_file(tmp_path, '{"anchors": [{"id": "\\ud83d", "position": [0.1, 0, 0], "labels": {"mug": 1}}]}')
    one_error(*run(["relabel", path, "pick up the mug"], capsys), "surrogate", "anchors[0].id")


def test_row_exact_budget_past_the_cap_on_25_anchors(capsys, tmp_path):
    doc = {"anchors": [{"id": f"o{j}", "position": [0.05 + 0.03 * (j % 20), -0.3 + 0.2 * (j // 20), 0.02],
                        "labels": {"mug": 0.4, "pot": 0.35, "cup": 0.25}} for j in range(25)]}
    one_error(*run(["relabel", scene_file(tmp_path, json.dumps(doc)), "pick up the mug", "--method", "exact",
                    "--top-k", "3", "--budget", "1000000000000"], capsys), "budget", "16,777,216")
    one_error(*run(["relabel", scene_file(tmp_path, json.dumps(doc)), "pick up the mug", "--method", "exact",
                    "--top-k", "3", "--budget", str(1 << 24)], capsys), "exceed the budget")


@pytest.mark.parametrize("out", ["/proc/x", "{file}/x.json", "{dir}"])
def test_row_out_unwritable_before_any_work(out, capsys, tmp_path):
    (tmp_path / "f").write_text("")
    path = out.format(file=tmp_path / "f", dir=tmp_path)
    one_error(*run(["relabel", str(tmp_path / "absent.json"), "pick up the mug", "--out", path], capsys), "--out")


@pytest.mark.parametrize("argv,needle", [
    (["--out", "/proc/g.pt"], "cannot write in '/proc'"),  # os.access says yes here, as root
    (["--out", "{file}/g.pt"], "is not a directory"),
    (["--out", "{dir}"], "is a directory"),
    (["--out", "{dir}/absent/g.pt"], "does not exist"),
    (["--out", "{dir}/g.pt", "--results", "/proc/r"], "--results"),
    (["--model", "classifier", "--out", "/proc/c.safetensors"], "cannot write"),
])
def test_row_train_out_unwritable_before_any_work(argv, needle, capsys, tmp_path):
    (tmp_path / "f").write_text("")
    argv = [a.format(file=tmp_path / "f", dir=tmp_path) for a in argv]
    one_error(*run(["train", *argv], capsys), needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # nothing written, no training started


def test_row_pickle_payload_with_a_matching_checksum_is_one_line(tmp_path):
    class Payload:
        def __reduce__(self):
            return (print, ("pickle code ran",))

    evil = pickle.dumps(Payload())
    (tmp_path / "g.pt").write_bytes(evil)
    (tmp_path / "g.sha256").write_text(hashlib.sha256(evil).hexdigest() + "  g.pt\n")
    # also a torch archive whose pickle names a global: weights_only's unpickler refuses it
    import torch

    torch.save({"meta": "{}", "x": Payload()}, tmp_path / "h.pt")
    (tmp_path / "h.sha256").write_text(hashlib.sha256((tmp_path / "h.pt").read_bytes()).hexdigest() + "  h.pt\n")
    proc = subprocess.run([sys.executable, "-m", "reground_ppl", "relabel", SHOWCASE, "pick up the mug",
                           "--weights", str(tmp_path / "g.pt")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == "" and "pickle code ran" not in proc.stdout + proc.stderr
    assert proc.stderr.startswith("error: weights file") and proc.stderr.count("\n") == 1, proc.stderr
    script = ("import sys\nfrom reground_ppl.errors import WeightsError\n"
              "from reground_ppl.grounding.weights import load_grounder\n"
              f"try:\n    load_grounder({str(tmp_path / 'h.pt')!r})\n"
              "except WeightsError as exc:\n    sys.stderr.write(f'error: {exc}\\n')\n")
    proc = subprocess.run([sys.executable, "-W", "always", "-c", script], capture_output=True, text=True, timeout=300)
    assert "pickle code ran" not in proc.stdout + proc.stderr
    assert proc.stderr.startswith("error: weights file") and proc.stderr.count("\n") == 1, proc.stderr


def test_row_weights_loader_catches_only_bad_input(monkeypatch, tmp_path):
    """A MemoryError (or any non-file fault) inside torch.load is not bad input: it escapes."""
    import torch

    from reground_ppl.grounding import weights

    shutil.copy(MODELS / "grounder.pt", tmp_path / "g.pt")
    shutil.copy(MODELS / "grounder.sha256", tmp_path / "g.sha256")

    def out_of_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(torch, "load", out_of_memory)
    weights.load_grounder.cache_clear()
    with pytest.raises(MemoryError):
        weights.load_grounder(tmp_path / "g.pt")
