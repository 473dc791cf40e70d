"""The dynamics subcommands, through the one command line."""

import json

import pandas as pd

from pipeline.__main__ import main as main_for_tests


def test_models(capsys):
    assert main_for_tests(["models"]) == 0
    out = capsys.readouterr().out
    assert "integrated_10dof" in out and "thesis.toml" in out


def test_modes_json_and_parquet(capsys, tmp_path):
    out_file = tmp_path / "modes.parquet"
    assert main_for_tests(["modes", "--model", "full_car_7dof", "--json", "--table", str(out_file)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["model"] == "full_car_7dof" and len(data["rows"]) == 7
    assert [r["label"] for r in data["rows"]][:3] == ["heave", "pitch", "roll"]
    df = pd.read_parquet(out_file)
    assert len(df) == 7 and "shape_body.theta" in df


def test_damped_modes_table(capsys):
    assert main_for_tests(["modes", "--model", "integrated_10dof", "--occupant", "ballast:51", "--damped"]) == 0
    assert "damping_ratio" in capsys.readouterr().out


def test_frf_json(capsys, tmp_path):
    args = ["frf", "--model", "integrated_10dof", "--input", "heave", "--output", "seat", "--freq", "0.25:20:0.25",
            "--json", "--table", str(tmp_path / "f.parquet")]
    assert main_for_tests(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["rows"]) == 80 and data["reference"] == "pad"
    assert abs(data["rows"][0]["magnitude"] - 1) < 0.05  # 0.25 Hz: just above the static limit 1
    assert set(pd.read_parquet(tmp_path / "f.parquet").columns) == {"frequency_hz", "magnitude", "phase_deg",
                                                                    "real", "imag"}


def test_frf_reference_output_and_none(capsys):
    assert main_for_tests(["frf", "--model", "full_car_7dof", "--occupant", "ballast", "--input", "heave",
                           "--output", "seat", "--reference", "floor", "--freq", "9,10"]) == 0
    assert main_for_tests(["frf", "--model", "human_3dof", "--input", "heave", "--output", "head",
                           "--reference", "none", "--freq", "1:2:1"]) == 0


def test_errors_exit_2_with_message(capsys):
    assert main_for_tests(["frf", "--model", "full_car_7dof", "--input", "heave", "--output", "floor",
                           "--freq", "5:1:1"]) == 2
    assert "empty frequency range" in capsys.readouterr().err
    assert main_for_tests(["modes", "--model", "ful_car_7dof"]) == 2
    assert "did you mean 'full_car_7dof'" in capsys.readouterr().err
    assert main_for_tests(["frf", "--model", "half_car_4dof", "--input", "roll", "--output", "floor",
                           "--freq", "1:2:1"]) == 2
    assert "no input pattern 'roll'" in capsys.readouterr().err


def test_model_report(capsys, tmp_path):
    assert main_for_tests(["model-report", "--reports", str(tmp_path)]) == 0
    assert (tmp_path / "model_vs_thesis.md").exists() and (tmp_path / "model_vs_thesis.csv").exists()
