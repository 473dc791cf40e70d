"""Predicted discomfort index (thesis 7.3.1): hand-checked interpolation, extrapolation flags, model response."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import reference
from pipeline.stats import predicted as P


def _curves(mode="heave", f=4.0, accels=(0.1, 0.16, 0.25, 0.4, 0.63), ratings=None):
    """A curve linear in log10 a: rating = 3 + 2 log10(a / 0.25) unless ``ratings`` are given."""
    accels = np.asarray(accels, float)
    r = 3 + 2 * np.log10(accels / 0.25) if ratings is None else np.asarray(ratings, float)
    return pd.DataFrame({"mode": mode, "frequency_hz": f, "level": np.arange(1, len(accels) + 1),
                         "mean_rating": r, "mean_seat_rms_ms2": accels})


def test_read_curve_interpolates_linearly_in_log10_acceleration():
    # points (0.1, 1), (1.0, 3): at 0.316 m/s^2 (log10 = -0.5), half way: 2.0
    out = P.read_curve([0.1, 1.0], [1.0, 3.0], 10 ** -0.5)
    assert out["dci"] == pytest.approx(2.0)
    assert out["extrapolated"] is False and out["n_levels"] == 2
    # three points, target between the 2nd and 3rd: (0.2, 2), (0.4, 4): at 0.2*sqrt(2) -> 3
    out = P.read_curve([0.1, 0.2, 0.4], [1.0, 2.0, 4.0], 0.2 * np.sqrt(2))
    assert out["dci"] == pytest.approx(3.0)
    # order of the points does not matter, bad points dropped
    out = P.read_curve([0.4, np.nan, 0.1, 0.2, -1], [4.0, 5.0, 1.0, 2.0, 9.0], 0.2 * np.sqrt(2))
    assert out["dci"] == pytest.approx(3.0) and out["n_levels"] == 3


def test_extrapolation_is_flagged_and_can_be_refused():
    # above: from (0.2, 2), (0.4, 4): slope 2/log10(2) per decade; at 0.8 -> 6
    out = P.read_curve([0.1, 0.2, 0.4], [1.0, 2.0, 4.0], 0.8)
    assert out["extrapolated"] is True
    assert out["dci"] == pytest.approx(6.0)
    assert out["extrapolation_log10"] == pytest.approx(np.log10(2))
    assert "extrapolated above" in out["note"]
    # below: from (0.1, 1), (0.2, 2): at 0.05 -> 0
    out = P.read_curve([0.1, 0.2, 0.4], [1.0, 2.0, 4.0], 0.05)
    assert out["extrapolated"] is True and out["dci"] == pytest.approx(0.0) and "below" in out["note"]
    out = P.read_curve([0.1, 0.2, 0.4], [1.0, 2.0, 4.0], 0.05, extrapolate=False)
    assert out["extrapolated"] is True and np.isnan(out["dci"]) and "not extrapolated" in out["note"]
    # at the ends exactly: not extrapolated
    assert P.read_curve([0.1, 0.4], [1.0, 4.0], 0.4)["extrapolated"] is False


def test_too_few_levels_gives_no_dci():
    out = P.read_curve([0.25], [3.0], 0.25)
    assert np.isnan(out["dci"]) and "1 usable level" in out["note"]


def test_predicted_table_by_hand_with_a_known_response():
    curves = pd.concat([_curves("heave", 4.0), _curves("pitch", 3.0)], ignore_index=True)
    thesis = pd.DataFrame({"mode": ["heave", "pitch", "pitch"], "frequency_hz": [4.0, 3.0, 9.0],
                           "seat_rms_ms2": [0.8, 0.2, 0.1], "dci": [4.4, 2.4, 1.3]})
    seen = []

    def response(f, mode, u):  # seat RMS = 0.4 x road input, whatever the frequency
        seen.append((mode, tuple(f), u))
        return 0.4 * u * np.ones(len(f))

    t = P.predicted_dci(curves, thesis, response=response)
    assert list(t.columns) == P.PREDICTED_COLUMNS
    assert ("heave", (4.0,), 1.0) in seen and ("pitch", (3.0, 9.0), 0.63) in seen
    h = t[t["mode"] == "heave"].iloc[0]
    assert h["road_input_ms2"] == 1.0 and h["predicted_seat_rms_ms2"] == pytest.approx(0.4)
    assert h["predicted_dci"] == pytest.approx(3 + 2 * np.log10(0.4 / 0.25))  # on the line, by hand: 3.408
    assert not h["extrapolated"]
    assert h["thesis_dci"] == 4.4 and h["diff"] == pytest.approx(h["predicted_dci"] - 4.4)
    assert h["diff_seat_rms_ms2"] == pytest.approx(0.4 - 0.8)
    p3 = t[(t["mode"] == "pitch") & (t["frequency_hz"] == 3.0)].iloc[0]
    assert p3["predicted_seat_rms_ms2"] == pytest.approx(0.252)
    assert p3["predicted_dci"] == pytest.approx(3 + 2 * np.log10(0.252 / 0.25))
    p9 = t[(t["mode"] == "pitch") & (t["frequency_hz"] == 9.0)].iloc[0]  # thesis only: no curve
    assert np.isnan(p9["predicted_dci"]) and p9["thesis_dci"] == 1.3 and "no measured curve" in p9["note"]
    assert not p9["extrapolated"]


def test_predicted_flags_extrapolation_in_the_table():
    curves = _curves("roll", 5.0, accels=(0.1, 0.25, 0.63))
    t = P.predicted_dci(curves, None, response=lambda f, m, u: np.full(len(f), 2.0))
    r = t.iloc[0]
    assert r["extrapolated"] and r["extrapolation_log10"] == pytest.approx(np.log10(2.0 / 0.63))
    assert r["predicted_dci"] == pytest.approx(3 + 2 * np.log10(2.0 / 0.25))  # the line goes on
    assert np.isnan(r["thesis_dci"]) and np.isnan(r["diff"])
    t2 = P.predicted_dci(curves, None, response=lambda f, m, u: np.full(len(f), 2.0), extrapolate=False)
    assert t2.iloc[0]["extrapolated"] and np.isnan(t2.iloc[0]["predicted_dci"])


def test_seat_response_is_the_model_transmissibility_times_the_road_input():
    from pipeline.dynamics import assemble, build_model
    from pipeline.dynamics.response import transmissibility

    asm = assemble(build_model("integrated_10dof", occupant="human"))
    f = np.array([1.0, 2.0, 5.0, 10.0])
    heave = P.seat_response(f, "heave", asm=asm)
    # heave: every pad moves the same, so the seat over the mean pad motion is the seat/pad transmissibility
    np.testing.assert_allclose(heave, np.abs(transmissibility(asm, f, "heave", "seat", reference="pad_heave")))
    np.testing.assert_allclose(P.seat_response(f, "heave", 2.0, asm=asm), 2 * heave)
    # pitch: front pads +0.63, rear -0.63 m/s^2 RMS: linear in the input
    pitch = P.seat_response(f, "pitch", asm=asm)
    np.testing.assert_allclose(pitch, 0.63 * P.seat_response(f, "pitch", 1.0, asm=asm))
    # the thesis's heave values at 1-5 Hz (Table 7.2) are reproduced to about their rounding (+-0.3)
    th = np.array([1.2, 1.5, 0.6])
    assert np.all(np.abs(heave[[0, 1, 2]] - th) < 0.3)
    assert np.all(np.isfinite(pitch)) and np.all(pitch > 0)


def test_thesis_table_is_read():
    """Tables 7.2-7.4 are package data: always there."""
    th = P.read_thesis()
    assert th is not None and P.THESIS_CSV == reference.path(P.THESIS_FILE)
    assert set(th["mode"]) == {"heave", "pitch", "roll"}
    assert len(th) == 15 + 13 + 13
    # a few cells typed from the thesis: Table 7.2 heave 1 Hz, Table 7.3 pitch 8 Hz, Table 7.4 roll 3 Hz
    cells = th.set_index(["mode", "frequency_hz"])[["seat_rms_ms2", "dci"]]
    assert cells.loc[("heave", 1)].tolist() == [1.2, 3.8]
    assert cells.loc[("pitch", 8)].tolist() == [0.1, 0.6]
    assert cells.loc[("roll", 3)].tolist() == [0.4, 4.3]


def test_stage_uses_the_packaged_thesis_table(tmp_path):
    """Stage ``predicted`` fills the thesis columns from package data and records its package-relative name."""
    from pipeline.stages import predicted as stage
    from pipeline.tables import read_provenance

    pd.concat([_curves("heave", 4.0), _curves("roll", 5.0)], ignore_index=True).to_parquet(
        tmp_path / "discomfort_curves.parquet")
    stage.run(tmp_path)
    t = pd.read_parquet(tmp_path / "predicted_dci.parquet").set_index(["mode", "frequency_hz"])
    assert t.loc[("heave", 4.0), ["thesis_seat_rms_ms2", "thesis_dci"]].tolist() == [0.8, 4.4]  # Table 7.2
    assert t.loc[("roll", 5.0), ["thesis_seat_rms_ms2", "thesis_dci"]].tolist() == [0.2, 2.1]  # Table 7.4
    paths = [s["path"] for s in read_provenance(tmp_path / "predicted_dci.parquet")["sources"]]
    assert paths == ["discomfort_curves.parquet", "pipeline/reference/thesis_tables_7_2_to_7_4_predicted_dci.csv"]
