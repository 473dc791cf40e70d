"""Report figures: each function writes a non-empty PNG that matplotlib reads back at the expected size."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.report import figures as F


def _read_png(path):
    import matplotlib.image as mpimg

    assert path.exists() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return mpimg.imread(path)


def _check(path, width_in, height_in):
    img = _read_png(path)
    assert img.shape[:2] == (round(height_in * F.DPI), round(width_in * F.DPI))
    # not blank: some pixels are dark (axes, lines, text)
    assert (img[..., :3].mean(axis=2) < 0.5).mean() > 0.002
    return img


def test_choose_frequencies():
    assert F.choose_frequencies([1, 2, 3, 4, 5, 6, 15]) == [1, 5, 15]
    assert F.choose_frequencies([3.0, 4.0, 6.0, 12.0]) == [3.0, 4.0, 12.0]  # 4 and 6 tie at 1 Hz: the lower
    assert F.choose_frequencies([2.0, 8.0]) == [2.0, 8.0]
    assert F.choose_frequencies([4.0]) == [4.0]
    assert F.choose_frequencies([]) == []


@pytest.mark.parametrize("simulated", [False, True])
def test_ratings_vs_seat(synthetic_ratings, synthetic_tables, tmp_path, simulated):
    p = F.plot_ratings_vs_seat(synthetic_ratings, synthetic_tables["discomfort_curves"], "heave", [1.0, 5.0, 12.0],
                               tmp_path / "figures" / "r.png", simulated=simulated)
    _check(p, 4.3 * 3, 4.0)


def test_simulated_watermark_changes_the_figure(synthetic_ratings, synthetic_tables, tmp_path):
    args = (synthetic_ratings, synthetic_tables["discomfort_curves"], "pitch", [3.0, 8.0])
    a = _read_png(F.plot_ratings_vs_seat(*args, tmp_path / "a.png", simulated=False))
    b = _read_png(F.plot_ratings_vs_seat(*args, tmp_path / "b.png", simulated=True))
    red = lambda img: ((img[..., 0] > 0.9) & (img[..., 1] < 0.93) & (img[..., 2] < 0.93)).mean()
    assert red(b) > red(a) + 0.01  # the pale red diagonal "SIMULATED DATA"


def test_statistics_figures(synthetic_tables, tmp_path):
    t = synthetic_tables
    for mode in F.MODES:
        _check(F.plot_mean_curves(t["discomfort_curves"], mode, tmp_path / f"m_{mode}.png"), 13, 4.0)
    _check(F.plot_dci_by_frequency(t["dci_by_frequency"], tmp_path / "dci.png"), 13, 4.0)
    _check(F.plot_fixed_effects(t["mixed_effects_fixed"], tmp_path / "fixed.png"), 13, 4.0)
    _check(F.plot_variance_components(t["mixed_effects_variance"], tmp_path / "var.png"), 13, 4.0)
    _check(F.plot_residual_check(t["mixed_effects_residuals"], tmp_path / "resid.png"), 13, 7.0)
    n_effects = t["mixed_effects_random"]["effect"].nunique()
    _check(F.plot_caterpillar(t["mixed_effects_random"], tmp_path / "cat.png"), 13, 3.2 * n_effects + 0.8)
    assert len(t["mixed_effects_residuals"]) == t["mixed_effects_fits"].query("scope == 'pooled'")["n_obs"].sum()
    _check(F.plot_contours(t["contours"], tmp_path / "cont.png", simulated=True), 13, 4.0)


def test_empty_tables_still_draw(synthetic_tables, tmp_path):
    t = {k: v.iloc[0:0] for k, v in synthetic_tables.items() if isinstance(v, pd.DataFrame)}
    _read_png(F.plot_dci_by_frequency(t["dci_by_frequency"], tmp_path / "dci.png"))
    _read_png(F.plot_fixed_effects(t["mixed_effects_fixed"], tmp_path / "fixed.png"))
    _read_png(F.plot_contours(t["contours"], tmp_path / "cont.png"))
    _read_png(F.plot_residual_check(t["mixed_effects_residuals"], tmp_path / "resid.png"))
    _read_png(F.plot_caterpillar(t["mixed_effects_random"], tmp_path / "cat.png"))
    _read_png(F.plot_ratings_vs_seat(t["discomfort_curves"].assign(participant=[], rating=[], seat_rms_ms2=[]),
                                     t["discomfort_curves"], "heave", [], tmp_path / "r.png"))


def test_predicted_figure(tmp_path):
    from pipeline.stats.predicted import PREDICTED_COLUMNS

    rows = []
    for mode, u in (("heave", 1.0), ("pitch", 0.63), ("roll", 0.63)):
        for f in (3.0, 5.0, 9.0):
            rows.append({"mode": mode, "frequency_hz": f, "road_input_ms2": u, "predicted_seat_rms_ms2": 0.3 / f * 3,
                         "predicted_dci": 3.0 - f / 10, "extrapolated": f == 9.0, "thesis_seat_rms_ms2": 0.25,
                         "thesis_dci": 2.5, "diff": 0.5 - f / 10})
    df = pd.DataFrame(rows).reindex(columns=PREDICTED_COLUMNS)
    _check(F.plot_predicted_dci(df, tmp_path / "pred.png", simulated=True), 13, 7.0)


def test_transmissibility_figure_with_the_model(tmp_path):
    rows = []
    for mode, path, unit in (("heave", "floor/pad", "1"), ("heave", "seat/floor", "1"),
                             ("pitch", "floor_pitch/pad_pitch", "1"), ("pitch", "seat/floor_pitch", "m/rad"),
                             ("roll", "floor_roll/pad_roll", "1")):
        for f in (1.0, 2.0, 4.0, 8.0):
            rows.append({"kind": "characterisation", "mode": mode, "path": path, "frequency_hz": f,
                         "magnitude": 1.0 / f, "unit": unit})
    t = pd.DataFrame(rows)
    model = F.model_transmissibility(np.linspace(0.05, 20, 60))
    assert set(model["path"]) >= {"floor/pad", "seat/pad", "seat/floor", "floor_pitch/pad_pitch", "floor_roll/pad_roll"}
    assert np.all(np.isfinite(model["magnitude"])) and (model["magnitude"] > 0).all()
    # the model's heave floor/pad is 1 at low frequency
    fp = model[model["path"] == "floor/pad"].sort_values("frequency_hz")
    assert fp["magnitude"].iloc[0] == pytest.approx(1.0, abs=0.01)
    p = F.plot_transmissibility(t, tmp_path / "tr.png", model)
    img = _read_png(p)
    assert img.shape[0] == round(9.0 * F.DPI)
    # no characterisation rows: still a figure
    _read_png(F.plot_transmissibility(t.assign(kind="exposure"), tmp_path / "tr2.png", None))


def test_category_probabilities_of_a_cumulative_logit_model():
    """P(Y = k) from the thresholds and slope: by hand for two cuts, and against the latent logistic
    variable it describes (y* = beta x + e, e standard logistic, cut at the thresholds)."""
    from pipeline.report.figures import category_probabilities

    theta, beta, x = np.array([-1.0, 0.5]), 2.0, np.array([0.0, 0.3])
    p = category_probabilities(theta, beta, x)
    lo = 1 / (1 + np.exp(-(theta[0] - beta * x)))
    hi = 1 / (1 + np.exp(-(theta[1] - beta * x)))
    assert p == pytest.approx(np.column_stack([lo, hi - lo, 1 - hi]))
    rng = np.random.default_rng(3)
    latent = beta * 0.3 + rng.logistic(size=400_000)
    counts = np.bincount(np.searchsorted(theta, latent), minlength=3) / latent.size
    assert counts == pytest.approx(p[1], abs=3e-3)
