"""Stage ``statistics`` end to end on the toy study: every table with provenance, the summary, the check."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest

from pipeline import config as config_mod
from pipeline.__main__ import main
from pipeline.simulate.toy import write_toy_study
from pipeline.stages import statistics
from pipeline.tables import cache_key, read_provenance, sha256_file, write_table

TABLES = ["discomfort_curves", "dci_by_frequency", "mixed_effects_fixed", "mixed_effects_variance",
          "mixed_effects_fits", "power_law", "contours", "measure_comparison", "ordinal_fixed", "ordinal_thresholds",
          "ordinal_fits"]


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("stats_toy")
    raw, out = root / "raw", root / "processed"
    write_toy_study(raw, participants=4, seed=5, frequencies={"heave": (2.0, 6.0), "pitch": (3.0,), "roll": (4.0,)},
                    characterisation_hz=(2.0,))
    assert main(["all", "--raw", str(raw), "--out", str(out), "--reports", str(root / "reports"), "--jobs", "2"]) == 0
    return raw, out


@pytest.fixture(scope="module")
def computed(toy):
    raw, out = toy
    result = statistics.run(out, config_mod.load(raw), force=True)  # `all` ran it already: recompute to inspect
    return raw, out, result


def test_every_table_is_written_with_provenance(computed, capsys):
    raw, out, result = computed
    assert result["tables"] == 14 and result["models"] == 4 + 3  # 13 tables and summary.json
    assert (out / "mixed_effects_residuals.parquet").exists() and (out / "mixed_effects_random.parquet").exists()
    ratings_sha = sha256_file(out / "ratings.parquet")
    keys = set()
    for t in TABLES:
        prov = read_provenance(out / f"{t}.parquet")
        assert prov["stage"] == "statistics" and prov["table"] == t
        assert prov["sources"] == [{"path": "ratings.parquet", "sha256": ratings_sha}]
        assert prov["parameters"]["statistics"]["covariates"] == []
        keys.add(prov["cache_key"])
        assert len(pd.read_parquet(out / f"{t}.parquet")), t
    summ = json.loads((out / "summary.json").read_text())
    assert {summ["provenance"]["cache_key"]} == keys and len(keys) == 1
    prov = summ["provenance"]
    assert prov["cache_key"] == cache_key("statistics", prov["parameters"], prov["sources"])


def test_tables_describe_the_toy_study(computed):
    raw, out, _ = computed
    ratings = pd.read_parquet(out / "ratings.parquet")
    curves = pd.read_parquet(out / "discomfort_curves.parquet")
    assert len(curves) == ratings.groupby(["mode", "frequency_hz", "level"]).ngroups
    assert (curves["n"] + curves["n_missing"]).sum() == len(ratings)
    assert curves["n_missing"].sum() == int(ratings["rating"].isna().sum())
    fits = pd.read_parquet(out / "mixed_effects_fits.parquet")
    assert set(fits["status"]) <= {"ok", "not converged"} and (fits["n_groups"] == 4).all()
    assert fits["optimiser"].isin(["lbfgs", "powell", "nm"]).all()
    fixed = pd.read_parquet(out / "mixed_effects_fixed.parquet")
    assert fixed.loc[fixed["scope"] == "pooled", "frequency_hz"].isna().all()
    contours = pd.read_parquet(out / "contours.parquet")
    assert set(contours["rating_level"]) == {2.0, 3.0, 4.0}
    assert dict(contours.groupby("mode")["iso_weighting"].first()) == {"heave": "Wk", "pitch": "We", "roll": "We"}
    power = pd.read_parquet(out / "power_law.parquet")
    assert set(power["participant"]) == {"P1", "P2", "P3", "P4", "ALL"}

    # the toy's truth: rating = 3 + offset + slope log10(a / 0.3) per person (pipeline/simulate/toy.py)
    truth = json.loads((raw / "simulation_truth.json").read_text())["participants"]
    mean_slope = np.mean([p["slope_per_log10"] for p in truth.values()])
    summ = json.loads((out / "summary.json").read_text())
    for mode in ("heave", "pitch", "roll"):
        ps = summ["modes"][mode]["pooled_slope"]
        assert ps["ci_low"] < mean_slope < ps["ci_high"], (mode, ps, mean_slope)
    assert summ["counts"]["participants"] == 4 and summ["counts"]["ratings"] == len(ratings)


def test_rerun_is_skipped_and_force_recomputes(computed, capsys):
    raw, out, _ = computed
    before = (out / "summary.json").read_bytes()
    assert statistics.run(out, config_mod.load(raw)) == {"skipped": True}
    assert "up to date" in capsys.readouterr().out
    statistics.run(out, config_mod.load(raw), force=True)
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("statistics: ") and "models fitted" in line and "summary.json" in line
    assert (out / "summary.json").read_bytes() == before          # the same numbers, bit for bit


def test_check_against_expected(computed, tmp_path, capsys):
    raw, out, _ = computed
    summary = out / "summary.json"
    assert statistics.check(summary, summary) == 0
    assert "matches" in capsys.readouterr().out
    expected = json.loads(summary.read_text())
    expected["modes"]["heave"]["pooled_slope"]["estimate"] += 0.01
    expected["counts"]["ratings"] += 1
    path = tmp_path / "expected.json"
    path.write_text(json.dumps(expected))
    assert statistics.check(summary, path) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert any(ln.startswith("modes.heave.pooled_slope.estimate:") for ln in lines)
    assert any(ln.startswith("counts.ratings:") for ln in lines)
    assert lines[-1].startswith("check: 2 difference(s)")
    assert statistics.check(summary, path, {"modes.*": 0.1, "counts.*": 0}) == 1   # counts stay exact


def test_settings_and_unusable_ratings(computed, tmp_path, capsys):
    raw, out, _ = computed
    work = tmp_path / "processed"
    shutil.copytree(out, work)
    ratings = pd.read_parquet(work / "ratings.parquet")
    i = ratings.index[ratings["recorded"]][0]
    ratings.loc[i, "seat_rms_ms2"] = np.nan
    write_table(ratings, work / "ratings.parquet", read_provenance(out / "ratings.parquet"))
    cfg = config_mod.from_dict({"statistics": {"covariates": ["weight_kg", "age_years"],
                                               "contour_ratings": [3], "dci_accelerations_ms2": [0.25, 0.4]}})
    res = statistics.run(work, cfg)
    assert res["reported"] == 1
    rej = pd.read_parquet(work / "rejected.parquet")
    mine = rej[rej["stage"] == "statistics"]
    assert len(mine) == 1 and mine.iloc[0]["severity"] == "reported"
    assert ratings.loc[i, "trial_id"] in mine.iloc[0]["reason"]
    fits = pd.read_parquet(work / "mixed_effects_fits.parquet")
    assert (fits["covariates"] == "weight_kg,age_years").all() and (fits["covariates_lrt_df"] == 2).all()
    assert set(pd.read_parquet(work / "contours.parquet")["rating_level"]) == {3.0}
    assert set(pd.read_parquet(work / "dci_by_frequency.parquet")["seat_rms_ms2"]) == {0.25, 0.4}
    summ = json.loads((work / "summary.json").read_text())
    assert summ["provenance"]["parameters"]["statistics"]["covariates"] == ["weight_kg", "age_years"]
    # a rerun (other settings) replaces the stage's own rows, never duplicates them
    statistics.run(work, config_mod.StudyConfig())
    rej = pd.read_parquet(work / "rejected.parquet")
    assert (rej["stage"] == "statistics").sum() == 1
    assert read_provenance(work / "mixed_effects_fits.parquet")["parameters"]["statistics"]["covariates"] == []


def test_angular_measure_is_recorded_and_compared(computed, tmp_path):
    """Pitch and roll are read against the chosen measure (heave never changes), every table says
    which, and measure_comparison holds each mode under every measure."""
    raw, out, _ = computed
    ratings = pd.read_parquet(out / "ratings.parquet")
    base = statistics.compute(ratings, None, config_mod.StudyConfig())
    iso = statistics.compute(ratings, None, config_mod.from_dict({"statistics": {"angular_measure": "iso_equivalent"}}))
    for name in (t for t in TABLES if t != "measure_comparison"):  # that one holds every measure
        assert (iso[name]["angular_measure"] == "iso_equivalent").all(), name
        assert (base[name]["angular_measure"] == "seat_z").all(), name
    fits_b, fits_i = base["mixed_effects_fits"], iso["mixed_effects_fits"]
    heave_b, heave_i = fits_b[fits_b["mode"] == "heave"], fits_i[fits_i["mode"] == "heave"]
    pd.testing.assert_frame_equal(heave_b.drop(columns="angular_measure"), heave_i.drop(columns="angular_measure"))
    # the pitch model's centre is the mean log10 of the ISO equivalent over its usable rows, computed here
    rec = ratings[(ratings["mode"] == "pitch") & ratings["rating"].notna()]
    centre = np.log10(rec["seat_iso_equivalent_ms2"]).mean()
    got = fits_i[(fits_i["mode"] == "pitch") & (fits_i["scope"] == "pooled")]["log10_accel_centre"].iloc[0]
    assert got == pytest.approx(centre, rel=1e-12)
    assert got != pytest.approx(np.log10(rec["seat_rms_ms2"]).mean(), rel=1e-3)  # not the vertical one
    comp = iso["measure_comparison"]
    assert sorted(map(tuple, comp[["mode", "angular_measure"]].to_numpy())) == sorted(
        [("heave", "iso_equivalent")] + [(m, a) for m in ("pitch", "roll") for a in config_mod.ANGULAR_MEASURES])
    assert set(comp.loc[comp["mode"] == "pitch", "accel_column"]) == {"seat_rms_ms2", "seat_iso_equivalent_ms2",
                                                                      "seat_total_value_ms2"}
    # the comparison's rows under the chosen measure are the summary's numbers
    row = comp[(comp["mode"] == "roll") & (comp["angular_measure"] == "iso_equivalent")].iloc[0]
    assert row["pooled_slope"] == iso["summary"]["modes"]["roll"]["pooled_slope"]["estimate"]
    assert iso["summary"]["angular_measure"] == "iso_equivalent"


def test_seat_measures_in_trial_metrics_and_ratings(computed):
    """The rows the measures come from: r times the seat's We rotation, and the root-sum-of-squares
    total (ISO 2631-1 8.2.2 and 6.5), joined to each rating."""
    _raw, out, _ = computed
    m = pd.read_parquet(out / "trial_metrics.parquet").set_index(["trial_id", "channel", "weighting"])
    ratings = pd.read_parquet(out / "ratings.parquet")
    for r in ratings.itertuples():
        wk = m.at[(r.trial_id, "seat_z", "Wk"), "weighted_rms"]
        pitch = 0.40 * m.at[(r.trial_id, "seat_pitch", "We"), "weighted_rms"]
        roll = 0.63 * m.at[(r.trial_id, "seat_roll", "We"), "weighted_rms"]
        assert m.at[(r.trial_id, "seat_pitch_equivalent", "We"), "weighted_rms"] == pytest.approx(pitch, rel=1e-12)
        assert r.seat_total_value_ms2 == pytest.approx(math.sqrt(wk ** 2 + pitch ** 2 + roll ** 2), rel=1e-12)
        expected = {"pitch": pitch, "roll": roll}.get(r.mode, np.nan)
        assert r.seat_iso_equivalent_ms2 == pytest.approx(expected, rel=1e-12, nan_ok=True)


def test_missing_ratings_table_is_an_input_error(tmp_path):
    from pipeline.errors import InputError
    with pytest.raises(InputError, match="ratings"):
        statistics.run(tmp_path, config_mod.StudyConfig())
