"""`make all RAW=...` never writes into a user's raw folder: a SHA-256 manifest of every file and folder
is taken before and after, for the mistakes that once got a SIMULATED study written over a user's data."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.simulate.toy import write_toy_study

REPO = Path(__file__).resolve().parents[1]


def manifest(root: Path) -> dict[str, str]:
    """path -> SHA-256 for every file, path -> 'dir' for every folder (symlinks not followed)."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for d in dirs:
            out[os.path.relpath(os.path.join(folder, d), root)] = "dir"
        for f in files:
            p = os.path.join(folder, f)
            out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


def make_all(raw: Path, tmp: Path) -> subprocess.CompletedProcess:
    venv = Path(sys.prefix)
    assert (venv / "bin" / "python").exists(), f"tests must run from a venv (sys.prefix {venv})"
    # the venv running the tests is the Makefile's: never reinstalled or recreated from here
    return subprocess.run(["make", "-C", str(REPO), "all", f"RAW={raw}", f"OUT={tmp / 'out'}",
                           f"REPORTS={tmp / 'reports'}", f"P20={tmp / 'p20'}", f"VENV={venv}",
                           f"--assume-old={venv}/.installed",
                           "JOBS=1"], capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def hand_made(tmp_path_factory) -> Path:
    """A small study as a lab would have it: no SIMULATED marker, exports named .XML."""
    raw = tmp_path_factory.mktemp("lab") / "study"
    write_toy_study(raw, participants=3, seed=11, frequencies={"heave": (2.0, 6.0), "pitch": (3.0,), "roll": (4.0,)},
                    characterisation_hz=(2.0, 5.0))
    for name in ("SIMULATED.txt", "simulation_truth.json"):
        (raw / name).unlink()
    return raw


def test_upper_case_exports_are_read_and_left_alone(hand_made, tmp_path):
    raw = tmp_path / "study"
    shutil.copytree(hand_made, raw)
    for x in list((raw / "dynosoft").rglob("*.xml")):
        x.rename(x.with_suffix(".XML"))
    before = manifest(raw)
    res = make_all(raw, tmp_path)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "SIMULATED" not in res.stdout.split("extract:")[0]
    assert f"extract: {sum(v != 'dir' and k.endswith('.XML') for k, v in before.items())} files read" in res.stdout
    assert manifest(raw) == before


def test_exports_outside_dynosoft(hand_made, tmp_path):
    raw = tmp_path / "study"
    shutil.copytree(hand_made, raw)
    shutil.move(raw / "dynosoft", raw / "xml")
    before = manifest(raw)
    res = make_all(raw, tmp_path)
    assert res.returncode != 0
    assert "no Dynosoft exports found under dynosoft/" in res.stderr and "xml/" in res.stderr
    assert manifest(raw) == before


def test_mistyped_path_is_not_created(hand_made, tmp_path):
    typo = tmp_path / "stduy"
    res = make_all(typo, tmp_path)
    assert res.returncode != 0 and "does not exist" in res.stderr
    assert not typo.exists()


def test_folder_with_only_participants(hand_made, tmp_path):
    raw = tmp_path / "study"
    raw.mkdir()
    shutil.copy(hand_made / "participants.csv", raw / "participants.csv")
    before = manifest(raw)
    res = make_all(raw, tmp_path)
    assert res.returncode != 0 and "no Dynosoft exports found" in res.stderr
    assert manifest(raw) == before


def test_simulate_study_refuses_any_file(tmp_path):
    raw = tmp_path / "raw"
    (raw / "deep" / "er").mkdir(parents=True)
    (raw / "deep" / "er" / ".hidden").write_text("x")
    before = manifest(raw)
    res = subprocess.run([sys.executable, "-m", "pipeline", "simulate-study", "--toy", "--raw", str(raw)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "is not empty (1 file(s): deep/er/.hidden)" in res.stderr
    assert manifest(raw) == before
