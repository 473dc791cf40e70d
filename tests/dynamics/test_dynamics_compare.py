"""The thesis's numbers as tests, with the issue's tolerances, and the report files."""

import pandas as pd
import pytest

from pipeline import reference
from pipeline.dynamics.compare import compare_with_measurements, compare_with_thesis, load_reference, write_report

# Typed from the thesis: Table 3.3 (7-DOF undamped natural frequencies, Hz) and section 3.4.1 (4-DOF).
TABLE_3_3 = {"pitch": 1.76, "roll": 2.41, "heave": 2.19, "front_left_hub": 19.21, "front_right_hub": 19.22,
             "rear_left_hub": 17.69, "rear_right_hub": 17.67}
SECTION_3_4_1 = {"pitch": 1.87, "heave": 2.21, "front_left_hub": 19.22, "rear_left_hub": 17.65}
# Measured peaks quoted in the text of section 3.5 (Figures 3.15 and 3.18): (frequency Hz, transmissibility).
FIGURE_3_15 = [(9.0, 2.74), (11.0, 3.24)]
FIGURE_3_18 = [(2.0, 1.57), (13.0, 0.55)]


@pytest.fixture(scope="module")
def table():
    return compare_with_thesis()


def _rows(df, model, quantity=None):
    d = df[df["model"] == model]
    return d if quantity is None else d[d["quantity"] == quantity]


def test_every_thesis_row_is_compared(table):
    ref = load_reference()["natural_frequencies"]
    got = set(zip(table["model"], table["mode"]))
    assert set(zip(ref["model"], ref["mode"])) <= got
    assert table["ours"].notna().all()


def test_full_car_body_modes_within_5_percent(table):
    body = _rows(table, "full_car_7dof").query("mode in ['heave', 'pitch', 'roll']")
    assert len(body) == 3
    assert (body["rel_diff"].abs() <= 0.05).all(), body[["mode", "thesis", "ours", "rel_diff"]]


def test_full_car_wheel_hops_within_3_percent(table):
    hubs = _rows(table, "full_car_7dof")[lambda d: d["mode"].str.endswith("_hub")]
    assert len(hubs) == 4
    assert (hubs["rel_diff"].abs() <= 0.03).all(), hubs[["mode", "thesis", "ours", "rel_diff"]]


def test_thesis_heave_pitch_labels_disagree_with_shapes(table):
    """Thesis 'pitch' (lower) is heave by shape; measured body bounce 1.75 Hz agrees with ours."""
    fc = _rows(table, "full_car_7dof").set_index("mode")
    assert fc.loc["pitch", "our_label"] == "heave" and not fc.loc["pitch", "label_agrees"]
    assert fc.loc["heave", "our_label"] == "pitch" and not fc.loc["heave", "label_agrees"]
    assert fc.loc["roll", "label_agrees"]
    assert "swapped" in fc.loc["pitch", "explanation"]


@pytest.mark.parametrize("model", ["human_sdof", "human_3dof"])
def test_sdof_and_3dof_peaks_within_3_percent(table, model):
    rows = _rows(table, model)
    assert len(rows) == (2 if model == "human_sdof" else 6)
    for _, r in rows.iterrows():
        if (model, r["mode"], r["quantity"]) == ("human_3dof", "lower_torso", "peak transmissibility"):
            # documented, unresolved: Table 6.4 as printed gives 2.80 (+3.7 %), the thesis quotes 2.7
            assert abs(r["rel_diff"]) < 0.04 and r["explanation"].startswith("Unresolved")
            continue
        assert abs(r["rel_diff"]) <= 0.03, (r["mode"], r["quantity"], r["thesis"], r["ours"])


def test_half_car_and_integrated_frequencies(table):
    hc = _rows(table, "half_car_4dof")
    assert (hc["rel_diff"].abs() <= 0.03).all()
    nat = _rows(table, "integrated_7dof", "natural frequency")
    assert (nat["rel_diff"].abs() <= 0.01).all()


def test_every_large_difference_is_explained(table):
    big = table[(table["rel_diff"].abs() > 0.05) | ~table["within_tolerance"]]
    assert not big.empty
    assert (big["explanation"].str.len() > 40).all()
    assert not (table["explanation"] == "UNEXPLAINED").any()


def test_packaged_reference_holds_the_thesis_numbers(tmp_path):
    ref = load_reference()
    nat = ref["natural_frequencies"]
    assert len(nat) == 17 and list(nat.columns[:4]) == ["model", "mode", "frequency_hz", "source"]
    for model, printed in (("full_car_7dof", TABLE_3_3), ("half_car_4dof", SECTION_3_4_1)):
        ours = nat[nat["model"] == model].set_index("mode")["frequency_hz"].to_dict()
        assert ours == printed, model
    assert (nat.loc[nat["model"] == "full_car_7dof", "source"] == "Table 3.3").all()
    meas = ref["measured_resonances"]
    assert len(meas) == 20
    for quantity, mode, peaks in (("seat_re_floor", "heave", FIGURE_3_15),
                                  ("floor_angular_re_pad_angular", "pitch", FIGURE_3_18)):
        rows = meas[(meas["quantity"] == quantity) & (meas["mode"] == mode)]
        assert list(zip(rows["frequency_hz"], rows["transmissibility"])) == peaks
    # pipeline.reference reads the same, single copy
    pd.testing.assert_frame_equal(reference.natural_frequencies(), nat)
    pd.testing.assert_frame_equal(reference.measured_resonances(), meas)
    # a CSV with the table's columns replaces the packaged natural frequencies and gives the same comparison
    csv = tmp_path / "natural_frequencies.csv"
    nat.to_csv(csv, index=False)
    pd.testing.assert_frame_equal(compare_with_thesis(csv), compare_with_thesis())


def test_measured_body_bounce_near_model_heave():
    m = compare_with_measurements()
    bounce = m.query("quantity == 'floor_re_pad' and measured_hz < 5").iloc[0]
    assert bounce["ours_peak_hz"] == pytest.approx(bounce["measured_hz"], rel=0.05)


def test_write_report(tmp_path):
    paths = write_report(tmp_path)
    assert [p.name for p in paths] == ["model_vs_thesis.csv", "model_vs_thesis.md", "model_vs_measured.csv"]
    md = paths[1].read_text()
    assert "full_car_7dof" in md and "Body-mode shapes" in md and "roll_inertia" in md
    assert len(pd.read_csv(paths[0])) == len(compare_with_thesis())
