"""A small SIMULATED study (truth car), written once per session, and its ETL outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.__main__ import main
from pipeline.simulate.study import write_study

CHAR_HEAVE = (1.0, 2.0, 5.0, 7.0, 8.0, 8.5, 9.0, 9.5, 10.0, 11.0, 11.5, 12.0, 12.5, 13.0, 13.5, 14.0, 15.0, 16.0)
SMALL = dict(participants=20, select=["P20"], seed=3,
             characterisation_hz=CHAR_HEAVE, characterisation_modes=("heave", "pitch", "roll", "pitch-roll"),
             exposure_frequencies={"heave": (2.0, 4.0, 5.0, 6.0, 12.0), "pitch": (4.0, 5.0, 6.0),
                                   "roll": (2.0, 4.0, 5.0, 6.0)})

DISCREPANCY_TOML = "[discrepancy]\nbootstrap = 0\nmax_effects = 4\n"


@pytest.fixture(scope="session")
def small_study(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("simstudy")
    raw, out = root / "raw", root / "out"
    done = write_study(raw, jobs=2, **SMALL)
    # `all` runs the discrepancy workflow on the characterisation; the analytic threshold alone (no bootstrap
    # replicates) and at most four effects keep it quick (six took 249 s): what is tested here is that `all`
    # runs it and finds the truth car's effects
    (raw / "study.toml").write_text(DISCREPANCY_TOML)
    rc = main(["all", "--raw", str(raw), "--out", str(out), "--jobs", "2", "--strict",
               "--reports", str(root / "reports")])
    manifest = json.loads((raw / "simulation_truth.json").read_text())
    return {"raw": raw, "out": out, "rc": rc, "done": done, "manifest": manifest, "root": root}
