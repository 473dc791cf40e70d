"""ISO 2631-1 clause 6 metrics against analytic results.

Expected values come from closed forms (sine, rectangular burst, step of a^2)
worked out here, never from running the code.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.signal.metrics import (
    channel_metrics,
    crest_factor,
    mtvv,
    rms,
    running_rms,
    steady_slice,
    vdv,
)

FS = 200.0


def sine(amplitude, f_hz, duration_s, fs=FS):
    """A sin(2 pi f t) at t = k/fs; with fs/f an integer, whole periods sample it exactly."""
    return amplitude * np.sin(2 * np.pi * f_hz * np.arange(int(round(duration_s * fs))) / fs)


# Accelerations of physical size: zero, or 1e-6..1e3 m/s^2 either sign (far
# from where x^4 under- or overflows in float64).
finite = st.one_of(st.just(0.0), st.floats(1e-6, 1e3), st.floats(-1e3, -1e-6))
signals = arrays(np.float64, st.integers(1, 400), elements=finite)
gains = st.one_of(st.just(0.0), st.floats(1e-3, 50), st.floats(-50, -1e-3))


# --------------------------------------------------------------------------
# steady_slice
# --------------------------------------------------------------------------

def test_steady_slice_thesis_window():
    # 10 s run, 2 s fades, 200/s: t in [2, 8) s, 6 s exactly.
    assert steady_slice(2000, 200.0, 10.0, 2.0) == slice(400, 1600)


def test_steady_slice_edges():
    assert steady_slice(2000, 200.0, 10.0, 0.0) == slice(0, 2000)  # no fades: the whole run
    assert steady_slice(1500, 200.0, 10.0, 2.0) == slice(400, 1500)  # short recording: clipped
    assert steady_slice(2000, 200.0, 10.0, 2.0025) == slice(401, 1600)  # 400.5 -> first sample at or after
    assert steady_slice(300, 30.0, 10.0, 0.1) == slice(3, 297)  # 0.1*30 = 3.0000000000000004
    assert steady_slice(2000, 200.0, 10.0, 4.995) == slice(999, 1001)


@pytest.mark.parametrize("args", [
    (2000, 200.0, 10.0, 5.0),    # fades meet in the middle
    (2000, 200.0, 10.0, 6.0),    # fades overlap
    (300, 200.0, 10.0, 2.0),     # recording ends inside the fade-in
    (2000, 0.0, 10.0, 2.0),      # no sample rate
    (2000, 200.0, 10.0, -1.0),   # negative fade
    (2000, 200.0, float("nan"), 2.0),
])
def test_steady_slice_rejects(args):
    with pytest.raises(ValueError):
        steady_slice(*args)


# --------------------------------------------------------------------------
# rms, vdv, crest factor
# --------------------------------------------------------------------------

@pytest.mark.parametrize("amplitude", [0.3, 1.0, 7.5])
def test_rms_of_sine(amplitude):
    assert rms(sine(amplitude, 5.0, 10.0)) == pytest.approx(amplitude / math.sqrt(2), rel=1e-12)


@pytest.mark.parametrize("amplitude, duration_s", [(1.0, 10.0), (2.5, 17.0), (0.2, 1.0)])
def test_vdv_of_sine(amplitude, duration_s):
    # integral of A^4 sin^4 over whole periods = A^4 * 3T/8
    expected = amplitude * (3 * duration_s / 8) ** 0.25
    assert vdv(sine(amplitude, 5.0, duration_s), FS) == pytest.approx(expected, rel=1e-12)


def test_vdv_of_constant_and_units():
    # a_w = 2 m/s^2 for 16 s: (2^4 * 16)^(1/4) = 4 m/s^1.75
    assert vdv(np.full(int(16 * FS), 2.0), FS) == pytest.approx(4.0, rel=1e-12)


def test_crest_factor_of_sine_and_spike():
    assert crest_factor(sine(3.0, 5.0, 10.0)) == pytest.approx(math.sqrt(2), rel=1e-12)
    x = np.zeros(400)
    x[123] = -5.0
    assert crest_factor(x) == pytest.approx(math.sqrt(400), rel=1e-12)  # A / (A / sqrt(N))


def test_crest_factor_of_zero_signal_is_nan():
    assert math.isnan(crest_factor(np.zeros(10)))


@pytest.mark.parametrize("fn", [rms, crest_factor, lambda x: vdv(x, FS), lambda x: mtvv(x, FS)])
def test_empty_signal_rejected(fn):
    with pytest.raises(ValueError):
        fn(np.array([]))


@given(signals, gains)
def test_rms_sign_invariant_and_homogeneous(x, c):
    assert rms(-x) == rms(x)
    assert rms(c * x) == pytest.approx(abs(c) * rms(x), rel=1e-9, abs=1e-300)


@given(signals, gains)
def test_vdv_scales_linearly_with_amplitude(x, c):
    assert vdv(c * x, FS) == pytest.approx(abs(c) * vdv(x, FS), rel=1e-9, abs=1e-300)


@given(signals, signals)
def test_vdv_doses_add(x, y):
    # VDV^4 is an integral, so the dose of two exposures in a row is the sum.
    total = vdv(np.concatenate([x, y]), FS) ** 4
    assert total == pytest.approx(vdv(x, FS) ** 4 + vdv(y, FS) ** 4, rel=1e-9, abs=1e-300)


# --------------------------------------------------------------------------
# running RMS and MTVV
# --------------------------------------------------------------------------

def test_linear_running_rms_window_convention():
    # a^2 = 4 from sample 300 on; the window ending at t0 = (j + m)/fs holds
    # min(m, j + m - 300) such samples.
    a = np.zeros(1000)
    a[300:] = 2.0
    r = running_rms(a, FS, 1.0)
    m = 200
    assert r.shape == (1000 - m + 1,)
    j = np.arange(r.size)
    expected = np.sqrt(4.0 * np.clip(j + m - 300, 0, m) / m)
    np.testing.assert_allclose(r, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("tau_s", [1.0, 0.5, 2.0])
def test_linear_mtvv_of_steady_sine(tau_s):
    # tau holds a whole number of 5 Hz periods: every window's mean square is A^2/2.
    x = sine(1.7, 5.0, 12.0)
    r = running_rms(x, FS, tau_s)
    np.testing.assert_allclose(r, 1.7 / math.sqrt(2), rtol=1e-10)
    assert mtvv(x, FS, tau_s) == pytest.approx(1.7 / math.sqrt(2), rel=1e-10)


@given(st.integers(1, 600), st.floats(0.01, 100))
@settings(max_examples=60, deadline=None)
def test_linear_mtvv_of_rectangular_burst(n_burst, amplitude):
    # Burst of length L: MTVV = A if L >= tau, else A sqrt(L / tau).
    a = np.zeros(1000)
    a[200:200 + n_burst] = amplitude
    length_s, tau_s = n_burst / FS, 1.0
    expected = amplitude if length_s >= tau_s else amplitude * math.sqrt(length_s / tau_s)
    assert mtvv(a, FS, tau_s) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("tau_s", [1.0, 0.125, 8.0])
def test_exponential_running_rms_of_step(tau_s):
    # a^2 = c from t = 0: a_w(t0) = sqrt(c (1 - exp(-t0/tau))), t0 = (k + 1)/fs.
    c = 2.25
    a = np.full(int(20 * FS), math.sqrt(c))
    t0 = (np.arange(a.size) + 1) / FS
    np.testing.assert_allclose(running_rms(a, FS, tau_s, "exponential"),
                               np.sqrt(c * (1 - np.exp(-t0 / tau_s))), rtol=1e-10)


def test_exponential_running_rms_of_burst():
    # a^2 = c for 0 <= t < L, then 0: z rises as c(1 - e^{-t/tau}) and then
    # decays as z(L) e^{-(t - L)/tau}.
    c, tau_s, n_burst = 4.0, 1.0, 300
    length_s = n_burst / FS
    a = np.zeros(1200)
    a[:n_burst] = math.sqrt(c)
    t0 = (np.arange(a.size) + 1) / FS
    peak = c * (1 - math.exp(-length_s / tau_s))
    z = np.where(t0 <= length_s, c * (1 - np.exp(-t0 / tau_s)), peak * np.exp(-(t0 - length_s) / tau_s))
    np.testing.assert_allclose(running_rms(a, FS, tau_s, "exponential"), np.sqrt(z), rtol=1e-10)
    assert mtvv(a, FS, tau_s, "exponential") == pytest.approx(math.sqrt(peak), rel=1e-10)


def test_exponential_mtvv_of_long_sine_approaches_rms():
    # For tau >> period the exponential average of a^2 settles at A^2/2
    # (ripple of relative size 1/(2 omega tau) = 1.6 % at 5 Hz, tau = 1 s).
    x = sine(1.0, 5.0, 30.0)
    assert mtvv(x, FS, 1.0, "exponential") == pytest.approx(1 / math.sqrt(2), rel=0.02)


def test_linear_running_rms_survives_a_huge_shock():
    # A 1e6 m/s^2 sample then a 1e-3 m/s^2 sine: windows after the shock hold
    # ~1e-4 (m/s^2)^2 s, below the 2e-4 rounding error of one global
    # cumulative sum of the shock's 1e12. Reference: direct window sums.
    x = sine(1e-3, 5.0, 30.0)
    x[10] = 1e6
    m = int(FS)
    direct = np.sqrt(np.convolve(x**2, np.ones(m), "valid") / m)
    r = running_rms(x, FS, 1.0)
    late = slice(5000, None)  # windows well clear of the shock
    np.testing.assert_allclose(r[late], direct[late], rtol=1e-9)
    np.testing.assert_allclose(r[late], 1e-3 / math.sqrt(2), rtol=1e-9)
    c = np.concatenate([[0.0], np.cumsum(x**2)])
    naive = np.sqrt(np.maximum(c[m:] - c[:-m], 0) / m)
    assert np.max(np.abs(naive[late] / direct[late] - 1)) > 0.1  # what the test guards against


@given(arrays(np.float64, st.integers(1, 8).map(lambda k: 50 * k), elements=finite))
@settings(max_examples=60, deadline=None)
def test_mtvv_bounds(x):
    # The record is a whole number of tau-windows: the overall mean square is
    # the mean of those windows' mean squares, so max >= it; no running value
    # exceeds the peak.
    fs, tau_s = 100.0, 0.5
    peak = np.max(np.abs(x))
    assert mtvv(x, fs, tau_s) >= rms(x) * (1 - 1e-12)
    assert mtvv(x, fs, tau_s) <= peak * (1 + 1e-12)
    assert mtvv(x, fs, tau_s, "exponential") <= peak * (1 + 1e-12)


def test_mtvv_shorter_than_tau_rejected():
    with pytest.raises(ValueError, match="shorter"):
        mtvv(np.ones(199), FS, 1.0)
    assert mtvv(np.ones(199), FS, 1.0, "exponential") < 1.0  # exponential has no minimum length


@pytest.mark.parametrize("kwargs", [{"method": "peak"}, {"tau_s": 0.0}, {"tau_s": -1.0}])
def test_running_rms_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        running_rms(np.ones(400), FS, **kwargs)


# --------------------------------------------------------------------------
# channel_metrics
# --------------------------------------------------------------------------

KEYS = {"rms", "weighted_rms", "peak", "crest_factor", "vdv", "mtvv", "mtvv_ratio", "vdv_ratio",
        "flag_mtvv_ratio", "flag_vdv_ratio", "flag_crest_factor"}


def faded_sine(amplitude, f_hz, duration_s, ramp_s):
    """A rig-like run: raised-cosine fade in and out over ramp_s at each end."""
    x = sine(amplitude, f_hz, duration_s)
    t = np.arange(x.size) / FS
    fade = np.clip(np.minimum(t, duration_s - t) / ramp_s, 0, 1)
    return x * (0.5 - 0.5 * np.cos(np.pi * fade))


def test_unweighted_sine_closed_forms():
    a = sine(2.0, 5.0, 10.0)
    m = channel_metrics(a, FS, slice(0, a.size), None)
    assert set(m) == KEYS
    rms_expected = 2.0 / math.sqrt(2)
    assert m["rms"] == m["weighted_rms"] == pytest.approx(rms_expected, rel=1e-12)
    assert m["peak"] == pytest.approx(2.0, rel=1e-12)
    assert m["crest_factor"] == pytest.approx(math.sqrt(2), rel=1e-12)
    assert m["vdv"] == pytest.approx(2.0 * (3 * 10.0 / 8) ** 0.25, rel=1e-12)
    assert m["mtvv"] == pytest.approx(rms_expected, rel=1e-10)
    assert m["mtvv_ratio"] == pytest.approx(1.0, rel=1e-10)
    assert m["vdv_ratio"] == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2), rel=1e-12)
    assert not (m["flag_mtvv_ratio"] or m["flag_vdv_ratio"] or m["flag_crest_factor"])
    assert m == channel_metrics(a, FS, slice(0, a.size), "none")


def test_weighted_sine_in_a_faded_run_raises_no_flag():
    # 8 Hz: Wk = 1.036 (ISO 2631-1 Table 3). The whole run is weighted first,
    # so the steady part [2, 8) s holds only the steady-state response.
    a = faded_sine(1.0, 8.0, 10.0, 2.0)
    m = channel_metrics(a, FS, steady_slice(a.size, FS, 10.0, 2.0), "Wk")
    assert m["rms"] == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert m["weighted_rms"] == pytest.approx(1.036 / math.sqrt(2), abs=0.0006 / math.sqrt(2))
    assert m["peak"] == pytest.approx(1.036, abs=0.001)
    assert m["mtvv_ratio"] == pytest.approx(1.0, abs=1e-3)
    assert m["vdv_ratio"] < 1.1067  # the fades carry less dose than a full sine
    assert not (m["flag_mtvv_ratio"] or m["flag_vdv_ratio"] or m["flag_crest_factor"])


def test_shock_trips_the_flags():
    # Unit sine (5 Hz, 10 s, 2000 samples) with one 30 m/s^2 sample where the
    # sine is zero, no fades. Then the run's mean square is 1/2 + 900/2000,
    # the 1 s window holding the shock 1/2 + 900/200, and VDV^4 = 3T/8 + 30^4/fs.
    a = sine(1.0, 5.0, 10.0)
    a[1000] = 30.0  # t = 5 s: 25 whole periods
    n, T = a.size, 10.0
    ms = 0.5 + 900 / n
    m = channel_metrics(a, FS, slice(0, n), None)
    assert m["rms"] == m["weighted_rms"] == pytest.approx(math.sqrt(ms), rel=1e-9)
    assert m["peak"] == 30.0
    assert m["crest_factor"] == pytest.approx(30 / math.sqrt(ms), rel=1e-9)  # 30.8
    assert m["mtvv"] == pytest.approx(math.sqrt(0.5 + 900 / 200), rel=1e-9)
    assert m["mtvv_ratio"] == pytest.approx(math.sqrt(5 / ms), rel=1e-9)  # 2.29
    assert m["vdv"] == pytest.approx((3 * T / 8 + 30**4 / FS) ** 0.25, rel=1e-9)
    assert m["vdv_ratio"] == pytest.approx((3 * T / 8 + 30**4 / FS) ** 0.25 / (math.sqrt(ms) * T**0.25),
                                           rel=1e-9)  # 4.6
    assert m["flag_crest_factor"] and m["flag_mtvv_ratio"] and m["flag_vdv_ratio"]
    # Through Wk the shock still dominates the crest factor.
    mw = channel_metrics(a, FS, slice(0, n), "Wk")
    assert mw["crest_factor"] > 9 and mw["flag_crest_factor"]


def test_zero_signal_gives_nan_ratios_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = channel_metrics(np.zeros(2000), FS, slice(400, 1600), "Wk")
    assert m["weighted_rms"] == 0.0 and m["vdv"] == 0.0 and m["mtvv"] == 0.0
    assert all(math.isnan(m[k]) for k in ("crest_factor", "mtvv_ratio", "vdv_ratio"))
    assert not (m["flag_mtvv_ratio"] or m["flag_vdv_ratio"] or m["flag_crest_factor"])


def test_channel_metrics_rejects_bad_input():
    a = sine(1.0, 5.0, 10.0)
    with pytest.raises(ValueError, match="valid"):
        channel_metrics(a, FS, slice(400, 1600), "Wz")
    with pytest.raises(ValueError):
        channel_metrics(a, FS, slice(3000, 4000), "Wk")  # steady part past the end
    with pytest.raises(ValueError):
        channel_metrics(a[:150], FS, slice(0, 150), None)  # shorter than the 1 s MTVV window


def test_batch_metrics_rows_are_independent_channels():
    """Several channels at once give each channel's own metrics (no mixing across rows)."""
    from pipeline.signal.metrics import batch_metrics
    from pipeline.signal.weighting import weight, weight_bank

    fs = 200.0
    t = np.arange(int(8 * fs)) / fs
    rng = np.random.default_rng(0)
    a = np.vstack([np.sin(2 * np.pi * 4 * t), 0.2 * np.sin(2 * np.pi * 9 * t) + rng.normal(0, 0.05, t.size),
                   np.zeros(t.size)])
    steady = slice(200, 1400)
    bank = weight_bank(a, fs, ("Wk", "We"))
    for name in ("Wk", "We"):
        np.testing.assert_allclose(bank[name], weight(a, fs, name), atol=1e-12)
    together = batch_metrics(a, bank["Wk"], fs, steady)
    for i in range(a.shape[0]):
        alone = batch_metrics(a[i:i + 1], weight(a[i], fs, "Wk")[None], fs, steady)
        for key, value in together.items():
            np.testing.assert_allclose(value[i], alone[key][0], rtol=1e-12, atol=1e-15, equal_nan=True)
    assert together["rms"][0] == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert np.isnan(together["crest_factor"][2]) and not together["flag_crest_factor"][2]


def test_combined_metrics_equal_each_channel_alone():
    """Shared spectra, combined spectra and combined weighted signals give each channel's own metrics."""
    from pipeline.signal.metrics import combined_metrics

    fs = 200.0
    t = np.arange(int(12 * fs)) / fs
    rng = np.random.default_rng(1)
    measured = np.vstack([np.sin(2 * np.pi * 3 * t) + 9.81, 0.3 * np.sin(2 * np.pi * 7 * t + 1),
                          rng.normal(0, 0.2, t.size)])
    coef = {0: 0.5, 1: -1.25, 2: 2.0}
    derived = sum(c * measured[j] for j, c in coef.items())
    signals = np.vstack([measured, derived, derived])
    combos = [None, None, None, coef, coef]
    # Channel 3 shares its members' weighting (combined in time), channel 4 does not (combined spectra);
    # Wf pads longer than the others, and one measured channel is weighted by nothing at all.
    wanted = [("none", "Wk", "We"), ("none", "Wk", "Wf"), ("none", "Wk"), ("none", "Wk"), ("Wd", "Wf", "none")]
    steady = slice(400, 2000)
    channel, names, got = combined_metrics(signals, combos, wanted, fs, steady)
    expected_rows = [(i, w) for w in ("none", "Wk", "We", "Wf", "Wd") for i, ws in enumerate(wanted) if w in ws]
    assert list(zip(channel.tolist(), names)) == expected_rows
    for r, (i, w) in enumerate(expected_rows):
        alone = channel_metrics(signals[i], fs, steady, w)
        for key, value in alone.items():
            assert got[key][r] == pytest.approx(value, rel=1e-9, abs=1e-12), (i, w, key)


def test_rotational_equivalents_use_iso_2631_1_factors():
    from pipeline.signal.metrics import rotational_equivalent
    # ISO 2631-1:1997 8.2.2, seat surface, comfort: r_x 0.63, r_y 0.40, r_z 0.20 m/rad
    assert rotational_equivalent(1.0, "rx") == 0.63
    assert rotational_equivalent(2.5, "ry") == pytest.approx(1.0)
    assert rotational_equivalent(np.array([1.0, 3.0]), "rz") == pytest.approx([0.2, 0.6])
    with pytest.raises(ValueError, match="rotational axis"):
        rotational_equivalent(1.0, "z")


def test_vibration_total_value_is_the_root_sum_of_squares():
    from pipeline.signal.metrics import vibration_total_value
    assert vibration_total_value([0.3, 0.4]) == pytest.approx(0.5)          # ISO 2631-1 6.5 eq. (9)
    assert vibration_total_value([0.2, 0.0, 0.0]) == pytest.approx(0.2)
    assert np.isnan(vibration_total_value([]))
    assert np.isnan(vibration_total_value([0.1, np.nan]))                   # not a total over fewer axes
