"""The package as a user installs it: the built wheel carries the shipped weights, cards, checksums
and the showcase scene, and the installed (non-editable) package finds them from any folder.

The wheel is built offline from a copy of the sources (nothing is written into the working tree)
and installed with ``--no-deps`` into a fresh venv that reuses ``.venv``'s dependencies through a
``.pth`` line (so no download, no torch install); the commands then run from an empty temp folder,
where neither the checkout nor its ``models/`` is on any path.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from reground_ppl import resources

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "reground_ppl", "models", "examples")


def _tracked(folder: str) -> list[str]:
    out = subprocess.run(["git", "ls-files", folder], cwd=ROOT, capture_output=True, text=True, check=True)
    return [line for line in out.stdout.splitlines() if line]


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("build")
    src = work / "src"
    src.mkdir()
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(p, src / name)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                           "--no-index", "-w", str(work / "dist"), str(src)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (whl,) = (work / "dist").glob("reground_ppl-*.whl")
    return whl


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """A fresh venv holding the wheel; returns its ``bin`` folder."""
    venv = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies (torch, pyro, spacy, pinocchio's cmeel prefix, …) come from .venv's paths;
    # the project itself does not: plain path lines do not run .venv's editable-install hook
    deps = [p for p in sys.path if p.startswith(sysconfig.get_paths()["purelib"]) and os.path.isdir(p)]
    (site / "_reground_deps.pth").write_text("\n".join(deps) + "\n")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q",
                           "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return venv / "bin"


def _run(bin_dir: Path, cwd: Path, *argv: str, env: dict | None = None, timeout: int = 600):
    e = {k: v for k, v in os.environ.items() if k not in (resources.MODELS_ENV, resources.EXAMPLES_ENV, "PYTHONPATH")}
    e.update(env or {})
    return subprocess.run([str(bin_dir / "reground"), *argv], cwd=cwd, env=e, capture_output=True, text=True,
                          timeout=timeout)


# --- the wheel's contents (fast) -------------------------------------------------------------------


def test_wheel_carries_every_shipped_file_byte_for_byte(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        for folder, packaged in (("models", "reground_ppl/_models"), ("examples", "reground_ppl/_examples")):
            files = _tracked(folder)
            assert files, folder
            for rel in files:
                inside = f"{packaged}/{Path(rel).name}"
                assert inside in names, f"{rel} is not in the wheel"
                assert _sha(z.read(inside)) == _sha((ROOT / rel).read_bytes()), rel
        assert "reground_ppl/data/vocabulary.json" in names
        assert "reground_ppl/resources.py" in names
        # no top-level 'models' / 'examples' packages polluting site-packages
        assert not any(n.split("/")[0] in ("models", "examples", "tests", "inference") for n in names)
        # every module of the checkout is in the wheel (setup.py discovers the subpackages; one
        # without an __init__.py would be left out, and the installed package would lack it)
        for rel in _tracked("reground_ppl"):
            if rel.endswith((".py", ".json")):
                assert rel in names, f"{rel} missing from the wheel (a subpackage without __init__.py?)"
        ep = next(n for n in names if n.endswith("entry_points.txt"))
        assert "reground = reground_ppl.cli:main" in z.read(ep).decode()


def test_shipped_checksums_hold():
    grounder = resources.grounder_weights()
    assert grounder.with_suffix(".sha256").read_text().split()[0] == _sha(grounder.read_bytes())
    matcher = resources.matcher_weights()
    assert matcher.with_suffix(".sha256").read_text().strip() == _sha(matcher.read_bytes())
    classifier = resources.classifier_weights()
    card = json.loads(classifier.with_suffix(".json").read_text())
    assert card["sha256"] == _sha(classifier.read_bytes())


def test_checkout_lookup_finds_the_repository_folders(monkeypatch):
    monkeypatch.delenv(resources.MODELS_ENV, raising=False)
    monkeypatch.delenv(resources.EXAMPLES_ENV, raising=False)
    assert resources.models_dir() == ROOT / "models"
    assert resources.showcase_example() == ROOT / "examples" / "showcase.json"
    for path in (resources.grounder_weights(), resources.classifier_weights(), resources.matcher_weights(),
                 resources.showcase_example()):
        assert path.is_file(), path


def test_environment_override_is_honoured(monkeypatch, tmp_path):
    monkeypatch.setenv(resources.MODELS_ENV, str(tmp_path / "m"))
    monkeypatch.setenv(resources.EXAMPLES_ENV, str(tmp_path / "e"))
    assert resources.grounder_weights() == tmp_path / "m" / "grounder.pt"
    assert resources.matcher_weights() == tmp_path / "m" / "matcher.json"
    assert resources.classifier_weights() == tmp_path / "m" / "classifier.safetensors"
    assert resources.showcase_example() == tmp_path / "e" / "showcase.json"
    assert resources.MODELS_ENV in resources.lookup_note()


def test_missing_classifier_names_the_file_and_the_readme_command(tmp_path):
    from reground_ppl.errors import WeightsError
    from reground_ppl.perception.classifier import load_classifier

    with pytest.raises(WeightsError) as exc:
        load_classifier(tmp_path / "classifier.safetensors")
    msg = str(exc.value)
    assert "classifier.safetensors" in msg and "reground train --model classifier" in msg
    assert resources.MODELS_ENV in msg and "\n" not in msg


def test_missing_matcher_names_the_readme_command(tmp_path):
    from reground_ppl.anchoring.matching import load_match_function
    from reground_ppl.errors import WeightsError

    with pytest.raises(WeightsError, match="reground train --model matcher"):
        load_match_function(tmp_path / "matcher.json")


# --- the installed package, from a temp folder ---------------------------------------------------------


def test_installed_package_relabels_from_any_folder(installed, tmp_path):
    """The grounder's weights are found inside the installed package (the bug: site-packages/models)."""
    scene = tmp_path / "scene.json"
    scene.write_bytes((ROOT / "examples" / "showcase.json").read_bytes())
    where = subprocess.run([str(installed / "python"), "-c",
                            "import reground_ppl, reground_ppl.resources as r; print(reground_ppl.__file__); "
                            "print(r.grounder_weights())"], cwd=tmp_path, capture_output=True, text=True, check=True)
    pkg, weights = where.stdout.split()
    assert not pkg.startswith(str(ROOT)) and "_models" in weights and Path(weights).is_file()
    proc = _run(installed, tmp_path, "relabel", "scene.json", "drop it in front of the mug", "--held", "ball-1", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert [a["id"] for a in doc["anchors"] if a["relabelled"]] == ["pot-1"]


# the rest start the installed commands again (each pays torch's and spaCy's import): -m slow
@pytest.mark.slow
def test_installed_package_override_pointing_nowhere_is_one_error_line(installed, tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_bytes((ROOT / "examples" / "showcase.json").read_bytes())
    proc = _run(installed, tmp_path, "ground", "scene.json", "pick up the ball in front of the can",
                env={resources.MODELS_ENV: str(tmp_path / "nowhere")})
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("error:") and "nowhere" in proc.stderr and proc.stderr.count("\n") == 1


@pytest.mark.slow
def test_installed_package_parses_grounds_and_perceives_from_a_temp_folder(installed, tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_bytes((ROOT / "examples" / "showcase.json").read_bytes())
    proc = _run(installed, tmp_path, "parse", "pick up the apple to the right of the black mug", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["steps"][0]["object"]["noun"] == "apple"
    proc = _run(installed, tmp_path, "ground", "scene.json", "pick up the ball in front of the can", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["steps"][0]["target"] == "ball-1"
    proc = _run(installed, tmp_path, "perceive", "--scene-seed", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["anchors"]) >= 1  # the classifier and the matcher were found
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.json"]  # nothing written here


@pytest.mark.slow
def test_installed_package_runs_the_demo_from_a_temp_folder(installed, tmp_path):
    proc = _run(installed, tmp_path, "demo", "--out", str(tmp_path / "demo"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "demo" / "demo.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]  # nothing else written here
