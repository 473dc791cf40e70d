"""pipeline.stages.metrics.add_seat_measures: the seat's rectilinear equivalents and total value rows."""

import math

import numpy as np
import pytest

from pipeline.stages.metrics import add_seat_measures


def _columns(rows):
    keys = ["trial_id", "channel", "axis", "weighting", "quantity", "unit", "vdv_unit", "rms", "weighted_rms", "peak",
            "crest_factor", "vdv", "mtvv", "mtvv_ratio", "vdv_ratio", "flag_mtvv_ratio", "flag_vdv_ratio",
            "flag_crest_factor", "clipped_samples", "derived_from"]
    return {k: [r.get(k, 0.0) for r in rows] for k in keys}


def _row(channel, axis, weighting, wrms, quantity="angular", **kw):
    return {"trial_id": "T", "channel": channel, "axis": axis, "weighting": weighting, "quantity": quantity,
            "unit": "rad/s^2" if quantity == "angular" else "m/s^2", "vdv_unit": "", "rms": 2 * wrms,
            "weighted_rms": wrms, "peak": 3 * wrms, "crest_factor": 1.5, "vdv": 4 * wrms, "mtvv": 1.2 * wrms,
            "mtvv_ratio": 1.2, "vdv_ratio": 1.3, "flag_mtvv_ratio": False, "flag_vdv_ratio": False,
            "flag_crest_factor": False, "clipped_samples": 1, "derived_from": "A4,A5,A6", **kw}


def test_equivalents_scale_every_level_metric_and_the_total_is_their_rss():
    rows = [_row("seat_z", "z", "Wk", 0.30, quantity="linear"), _row("seat_pitch", "ry", "We", 0.50),
            _row("seat_roll", "rx", "We", 0.20), _row("seat_pitch", "ry", "none", 0.50)]
    out = add_seat_measures(_columns(rows))
    got = {(c, w): i for i, (c, w) in enumerate(zip(out["channel"], out["weighting"]))}
    p, r, t = got["seat_pitch_equivalent", "We"], got["seat_roll_equivalent", "We"], got["seat_total_value", "Wk+We"]
    assert out["weighted_rms"][p] == pytest.approx(0.40 * 0.50) and out["vdv"][p] == pytest.approx(0.40 * 2.0)
    assert out["mtvv"][r] == pytest.approx(0.63 * 0.24) and out["crest_factor"][r] == 1.5  # ratios unchanged
    assert out["unit"][p] == "m/s^2" and out["quantity"][p] == "linear"
    assert out["weighted_rms"][t] == pytest.approx(math.sqrt(0.30 ** 2 + 0.20 ** 2 + 0.126 ** 2))
    assert np.isnan(out["vdv"][t]) and np.isnan(out["mtvv"][t])  # the standard gives no total of these
    assert out["clipped_samples"][t] == 3
    assert len(out["channel"]) == len(rows) + 3


def test_no_we_rows_no_measures():
    rows = [_row("seat_z", "z", "Wk", 0.30, quantity="linear"), _row("seat_pitch", "ry", "none", 0.5)]
    assert add_seat_measures(_columns(rows))["channel"] == ["seat_z", "seat_pitch"]
