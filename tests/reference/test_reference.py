"""pipeline.reference: the thesis's numbers as package data, each file cited, one copy of each number."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

from pipeline import reference

PACKAGE = Path(str(resources.files("pipeline")))
HERE = PACKAGE / "reference"


def _data_files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file() and p.suffix in (".csv", ".toml")} - {"SOURCES.toml"}


def test_every_file_has_a_source_entry_and_every_entry_a_file():
    src = reference.sources()
    assert _data_files(HERE) == {k for k, v in src.items() if "package" not in v}
    for name, entry in src.items():
        assert reference.path(name).is_file(), name
        assert any(w in entry["source"] for w in ("Table", "section", "Figure")), name
        assert entry["title"] and entry["used_by"], name


def test_shipped_as_package_data():
    """pyproject's package-data globs cover every reference file (a wheel carries them)."""
    pyproject = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    globs = pyproject["tool"]["setuptools"]["package-data"]["pipeline"]
    suffixes = {g.rsplit("*", 1)[-1] for g in globs if g.startswith("**/*")}
    assert all(p.suffix in suffixes for p in HERE.iterdir() if p.is_file() and p.suffix != ".py")


def test_one_copy_of_each_number():
    """Natural frequencies and measured resonances live in dynamics' thesis_reference.toml only; the
    participants in pipeline/simulate/participants.csv only."""
    everywhere = [p.name for p in PACKAGE.rglob("*") if p.is_file()]
    assert "thesis_natural_frequencies.csv" not in everywhere and "thesis_measured_resonances.csv" not in everywhere
    assert everywhere.count("participants.csv") == 1
    assert reference.path("participants.csv") == PACKAGE / "simulate" / "participants.csv"
    assert reference.name("thesis_reference.toml") == "pipeline/dynamics/params/thesis_reference.toml"
    assert reference.name("thesis_table_5_1_P20.csv") == "pipeline/reference/thesis_table_5_1_P20.csv"


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(KeyError, match="thesis_table_5_1_P20.csv"):
        reference.path("nope.csv")


def test_table_5_1_as_printed():
    t = reference.read_csv("thesis_table_5_1_P20.csv")
    assert list(t.columns) == ["participant", "mode", "frequency_hz", "level", "seat_rms_ms2", "rating"]
    assert len(t) == 3 * 3 * 5 and set(t["participant"]) == {"P20"}
    # typed from the thesis's Table 5.1: heave 5 Hz, roll 4 Hz level 1, pitch 6 Hz level 5
    h5 = t[(t["mode"] == "heave") & (t["frequency_hz"] == 5)].sort_values("level")
    assert h5["seat_rms_ms2"].tolist() == [0.1000, 0.2706, 0.4171, 0.6843, 1.0823]
    assert h5["rating"].tolist() == [2, 4, 4.5, 5, 5]
    cell = t.set_index(["mode", "frequency_hz", "level"])
    assert cell.loc[("roll", 4, 1)].tolist()[1:] == [0.0928, 3]
    assert cell.loc[("pitch", 6, 5)].tolist()[1:] == [0.6921, 5.5]


def test_table_4_2_as_printed():
    t = reference.read_csv("thesis_table_4_2_heave_1hz.csv")
    assert t["input_amplitude_mm"].tolist() == [0.05, 0.25, 0.5, 1.5, 2.5, 5, 10, 15, 20, 25]
    assert t["seat_rms_ms2"].iloc[[0, 5, -1]].tolist() == [0.0061, 0.2074, 1.2702]


def test_table_4_5_and_parameters():
    p = reference.read_csv("participants.csv")
    assert len(p) == 24 and p.set_index("participant").loc["P20"].tolist() == ["M", 75, 1.72, 36]
    params = reference.read_toml("thesis_parameters.toml")
    assert params["vehicle"]["bmw_mini_half_car"]["pitch_inertia"] == 1170.0  # Table 3.1 as printed
    assert params["human"]["sdof_equivalent"] == {"mass": 56.8, "stiffness": 36392.0, "damping": 326.63}  # Table 6.2


def test_dynamics_reference_through_this_package():
    nat = reference.natural_frequencies()
    assert nat.query("model == 'full_car_7dof' and mode == 'roll'")["frequency_hz"].item() == 2.41  # Table 3.3
    res = reference.measured_resonances()
    assert res.query("quantity == 'floor_re_pad' and frequency_hz < 5")["transmissibility"].item() == 1.5  # Fig. 3.13
