"""Model catalogue, parameter files and bad input."""

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pipeline import reference
from pipeline.dynamics import MODELS, assemble, build_model, natural_modes, solve_roll_inertia
from pipeline.dynamics.models import default_params_path, model_catalogue


def _write_params(tmp_path: Path, edit) -> Path:
    text = default_params_path().read_text()
    path = tmp_path / "params.toml"
    path.write_text(edit(text))
    return path


def test_all_models_build_with_expected_dofs():
    expected = {"human_sdof": 2, "human_sdof_equivalent": 1, "human_3dof": 3, "human_6dof_on_seat": 5,
                "half_car_4dof": 4, "full_car_7dof": 7, "integrated_7dof": 7, "integrated_10dof": 10}
    assert set(MODELS) == set(expected)
    for name, n in expected.items():
        assert assemble(build_model(name)).n == n, name
    assert assemble(build_model("integrated_10dof", occupant="ballast:51")).n == 8
    assert assemble(build_model("integrated_10dof", occupant="none")).n == 7


def test_unknown_model_suggests_close_match():
    with pytest.raises(ValueError, match=r"unknown model 'full_car_7of'.*did you mean 'full_car_7dof'"):
        build_model("full_car_7of")
    with pytest.raises(ValueError, match="integrated_10dof"):
        build_model("nonsense")


def test_missing_mass_names_parameter_and_file(tmp_path):
    path = _write_params(tmp_path, lambda t: re.sub(r"\[vehicle.full_car\]([^\[]*?)sprung_mass = 1068.0\n",
                                                   r"[vehicle.full_car]\1", t, count=1, flags=re.S))
    with pytest.raises(ValueError, match=r"params.toml: vehicle.full_car.sprung_mass: parameter is missing"):
        build_model("full_car_7dof", params_file=path)


def test_negative_mass_names_parameter_and_file(tmp_path):
    path = _write_params(tmp_path, lambda t: t.replace("head_mass = 5.31", "head_mass = -5.31"))
    with pytest.raises(ValueError, match=r"params.toml: human.proposed_3dof.head_mass: mass must be positive"):
        build_model("integrated_10dof", params_file=path)
    path = _write_params(tmp_path, lambda t: t.replace("masses = [5.31, 28.49", "masses = [5.31, -28.49"))
    with pytest.raises(ValueError, match=r"boileau_rakheja_6dof.masses\[1\]: mass must be positive"):
        build_model("human_6dof_on_seat", params_file=path)


def test_bad_parameter_values(tmp_path):
    with pytest.raises(ValueError, match="pitch_inertia: inertia must be positive"):
        build_model("full_car_7dof", overrides={"vehicle.full_car.pitch_inertia": 0})
    with pytest.raises(ValueError, match="front_damping: value must be a number"):
        build_model("full_car_7dof", overrides={"vehicle.full_car.front_damping": "lots"})
    with pytest.raises(ValueError, match="wheelbase"):
        build_model("full_car_7dof", overrides={"vehicle.full_car.wheelbase": 3.0})
    with pytest.raises(ValueError, match="parameter file not found"):
        build_model("full_car_7dof", params_file=tmp_path / "nope.toml")
    path = tmp_path / "broken.toml"
    path.write_text("[vehicle\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        build_model("full_car_7dof", params_file=path)


def test_occupants():
    with pytest.raises(ValueError, match="unknown occupant"):
        build_model("integrated_10dof", occupant="dog")
    with pytest.raises(ValueError, match="ballast mass must be positive"):
        build_model("integrated_10dof", occupant="ballast:-3")
    with pytest.raises(ValueError, match="takes no occupant"):
        build_model("human_3dof", occupant="ballast:51")
    spec = build_model("full_car_7dof", occupant="ballast")
    assert spec.parameters["ballast_mass"] == 51.0
    # the ballast on the cushion: a seat mode near sqrt(k5/m)/2pi (about 10 Hz)
    modes = natural_modes(assemble(spec))
    seat = modes.loc[modes["label"] == "seat/ballast", "frequency_hz"].iloc[0]
    assert seat == pytest.approx(np.sqrt(200000.0 / 51.0) / (2 * np.pi), rel=0.05)


def test_seat_position_and_integrated_models():
    p10 = build_model("integrated_10dof").parameters
    assert (p10["seat_x"], p10["seat_y"]) == (-0.10, -0.37)
    p7 = build_model("integrated_7dof").parameters
    assert p7["seat_x"] == -0.10 and p7["pitch_inertia"] == 585.0 and p7["sprung_mass"] == 534.0


def test_roll_inertia_is_the_documented_solution():
    """[chosen] roll inertia reproduces Table 3.3's 2.41 Hz roll mode; the stored value is the brentq root."""
    stored = tomllib.loads(default_params_path().read_text())["vehicle"]["full_car"]["roll_inertia"]
    assert solve_roll_inertia(2.41) == pytest.approx(stored, abs=0.01)
    modes = natural_modes(assemble(build_model("full_car_7dof")))
    assert modes.loc[modes["label"] == "roll", "frequency_hz"].iloc[0] == pytest.approx(2.41, abs=5e-5)


def test_parameter_file_documents_choices_and_deviations():
    data = tomllib.loads(default_params_path().read_text())
    assert "vehicle.full_car.roll_inertia" in data["chosen"]
    assert "vehicle.half_car.pitch_inertia" in data["deviations"]
    assert data["printed"]["vehicle.half_car.pitch_inertia"] == 1170.0
    # every printed value we keep equals the thesis's, as transcribed in the package's reference copy
    thesis = reference.read_toml("thesis_parameters.toml")
    assert thesis["vehicle"]["bmw_mini_full_car"]["sprung_mass"] == data["vehicle"]["full_car"]["sprung_mass"]
    assert thesis["human"]["proposed_3dof"] == data["human"]["proposed_3dof"]
    assert thesis["human"]["boileau_rakheja_6dof"] == data["human"]["boileau_rakheja_6dof"]
    half = dict(thesis["vehicle"]["bmw_mini_half_car"])
    assert half.pop("pitch_inertia") == data["printed"]["vehicle.half_car.pitch_inertia"]
    assert all(data["vehicle"]["half_car"][k] == v for k, v in half.items())
    full = {k: v for k, v in thesis["vehicle"]["bmw_mini_full_car"].items() if k != "roll_inertia"}
    assert all(data["vehicle"]["full_car"][k] == v for k, v in full.items())


def test_catalogue_lists_sources():
    rows = model_catalogue()
    assert [r["model"] for r in rows] == list(MODELS)
    assert all("thesis.toml" in r["parameters"] for r in rows)
