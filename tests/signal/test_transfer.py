"""Stepped-sine H1 against sines of known gain and phase."""

import numpy as np
import pytest

from pipeline.signal.transfer import block_length, dominant_frequency, h1_at_frequency, line_amplitudes

FS = 200.0


def sine(f, amp, phase_deg, n, fs=FS):
    t = np.arange(n) / fs
    return amp * np.sin(2 * np.pi * f * t + np.radians(phase_deg))


@pytest.mark.parametrize("f", [0.25, 0.75, 1.75, 3.0, 7.3, 13.25, 20.0])
def test_gain_and_phase_of_a_clean_sine(f):
    n = int(6 * FS)
    x = sine(f, 2.0, 0.0, n)
    y = sine(f, 3.0, -40.0, n) + 0.7  # an offset must not bias the estimate
    h = h1_at_frequency(x, y, FS, f)
    assert h["magnitude"] == pytest.approx(1.5, rel=1e-9)
    assert h["phase_deg"] == pytest.approx(-40.0, abs=1e-7)


def test_coherence_one_when_noise_free_and_lower_with_noise():
    rng = np.random.default_rng(3)
    n = int(13 * FS)
    x = sine(4.0, 1.0, 0, n)
    clean = h1_at_frequency(x, 2 * x, FS, 4.0)
    assert clean["coherence"] == pytest.approx(1.0, abs=1e-12)
    assert clean["n_blocks"] == 13
    noisy = h1_at_frequency(x, 2 * x + rng.normal(0, 2.0, n), FS, 4.0)
    assert noisy["coherence"] < 0.999
    assert noisy["line_fraction"] < 0.5 < clean["line_fraction"]
    assert noisy["magnitude"] == pytest.approx(2.0, rel=0.1)


def test_single_block_has_undefined_coherence():
    n = int(6 * FS)  # 0.25 Hz: one 4 s period fits
    x = sine(0.25, 1.0, 0, n)
    h = h1_at_frequency(x, x, FS, 0.25)
    assert h["n_blocks"] == 1 and np.isnan(h["coherence"])
    assert h["magnitude"] == pytest.approx(1.0)


def test_other_frequencies_are_rejected_by_whole_period_blocks():
    n = int(10 * FS)
    x = sine(5.0, 1.0, 0, n)
    y = 0.5 * x + sine(7.0, 4.0, 10, n)  # a strong line elsewhere
    assert h1_at_frequency(x, y, FS, 5.0)["magnitude"] == pytest.approx(0.5, rel=1e-9)


def test_block_length_is_whole_periods_of_at_least_a_second():
    assert block_length(200, 4.0) == 200
    assert block_length(200, 0.5) == 400
    assert block_length(200, 1.5) == 267  # 2 periods = 1.333 s


def test_window_shorter_than_a_period():
    with pytest.raises(ValueError, match="shorter than one period"):
        line_amplitudes(np.zeros(100), FS, 0.25)


@pytest.mark.parametrize("f, fs, seconds", [(0.5, 200.0, 10.0), (1.3, 200.0, 6.0), (17.7, 200.0, 4.0), (2.0, 512.0, 3.0)])
def test_dominant_frequency_of_a_noisy_sine_between_bins(f, fs, seconds):
    rng = np.random.default_rng(3)
    t = np.arange(int(seconds * fs)) / fs
    x = 0.3 + np.sin(2 * np.pi * f * t + 0.7) + 0.05 * rng.standard_normal(t.size) + 0.2 * np.sin(2 * np.pi * 3 * f * t)
    # the raw bin spacing 1/seconds is up to 20 % of f here; the refined peak is within 0.1 % of it
    assert dominant_frequency(x, fs) == pytest.approx(f, rel=1e-3)


def test_dominant_frequency_ignores_below_f_min_and_refuses_a_constant():
    t = np.arange(2000) / 200.0
    x = 2.0 * np.sin(2 * np.pi * 0.02 * t) + np.sin(2 * np.pi * 4.0 * t)
    assert dominant_frequency(x, 200.0, f_min_hz=0.5) == pytest.approx(4.0, rel=1e-3)
    with pytest.raises(ValueError, match="constant"):
        dominant_frequency(np.ones(100), 200.0)
