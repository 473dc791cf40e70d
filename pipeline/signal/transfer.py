"""Transmissibility at a known stimulus frequency (stepped-sine H1).

For a sinusoidal run the transfer function is wanted at one frequency only.
The steady window is cut into blocks of a whole number of stimulus periods
(at least ``min_block_s`` long), and in each block the complex amplitude of
each signal at the stimulus frequency is found by least squares on
``[cos(wt), sin(wt), 1]`` (exact for a sine even when the period is not a whole
number of samples; the constant absorbs any offset). Across blocks, with X the
input and Y the output amplitudes:

    H1 = sum(Y conj(X)) / sum(|X|^2)
    coherence = |sum(Y conj(X))|^2 / (sum(|X|^2) sum(|Y|^2))

the usual H1 estimator and ordinary coherence evaluated on the stimulus line
(Bendat & Piersol, Random Data, 4th ed., eqs. 9.64 and 9.66, with block
averages). With a single block the coherence is undefined and NaN is returned.
``line_fraction`` is the share of the output's variance that is at the
stimulus frequency: near 1 for a clean linear response, lower with noise,
harmonics or other modes excited.
"""

from __future__ import annotations

import numpy as np


def block_length(fs: float, f_hz: float, min_block_s: float = 1.0) -> int:
    """Samples in the shortest whole number of periods of ``f_hz`` lasting >= ``min_block_s``."""
    periods = max(1, int(np.ceil(min_block_s * f_hz)))
    return int(round(periods * fs / f_hz))


def line_amplitudes(x: np.ndarray, fs: float, f_hz: float, min_block_s: float = 1.0) -> np.ndarray:
    """Complex amplitudes of ``x`` at ``f_hz`` in consecutive whole-period blocks.

    ``x`` is (n_samples,) or (n_channels, n_samples). Amplitude convention:
    x(t) ~ Re(A exp(i w t)) within a block, time measured from the window start.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if fs <= 0 or f_hz <= 0:
        raise ValueError(f"sample rate and frequency must be positive, got fs={fs}, f={f_hz}")
    block = block_length(fs, f_hz, min_block_s)
    n_blocks = x.shape[1] // block if block > 0 else 0
    if n_blocks < 1:
        raise ValueError(f"window of {x.shape[1]} samples is shorter than one period of {f_hz} Hz at {fs} Hz")
    # One least-squares projection for every block: the design in block-local time is the same for
    # all blocks (its pseudo-inverse, as lstsq would solve it), and a block starting at t0 has the
    # global-time amplitude A = A_local exp(-i w t0).
    w = 2 * np.pi * f_hz
    t_local = np.arange(block) / fs
    design = np.column_stack([np.cos(w * t_local), np.sin(w * t_local), np.ones(block)])
    coef = x[:, : n_blocks * block].reshape(x.shape[0], n_blocks, block) @ np.linalg.pinv(design).T
    t0 = np.arange(n_blocks) * block / fs
    return (coef[..., 0] - 1j * coef[..., 1]) * np.exp(-1j * w * t0)  # a cos + b sin = Re((a - i b) e^{iwt})


def h1_at_frequency(x_in: np.ndarray, y_out: np.ndarray, fs: float, f_hz: float,
                    min_block_s: float = 1.0) -> dict[str, float | complex | int]:
    """H1 transmissibility ``y/x`` at ``f_hz`` with coherence (see module docstring).

    Returns ``{"h": complex, "magnitude", "phase_deg", "coherence", "n_blocks",
    "line_fraction"}``; phase is that of the output relative to the input.
    """
    amps = line_amplitudes(np.vstack([x_in, y_out]), fs, f_hz, min_block_s)
    X, Y = amps
    sxx = np.sum(np.abs(X) ** 2)
    syy = np.sum(np.abs(Y) ** 2)
    sxy = np.sum(Y * np.conj(X))
    h = sxy / sxx if sxx > 0 else complex("nan")
    coh = float(np.abs(sxy) ** 2 / (sxx * syy)) if len(X) > 1 and sxx > 0 and syy > 0 else float("nan")
    y = np.asarray(y_out, dtype=float)
    var = np.var(y[: amps.shape[1] * block_length(fs, f_hz, min_block_s)])
    line = float(np.mean(np.abs(Y) ** 2) / 2 / var) if var > 0 else float("nan")
    return {"h": complex(h), "magnitude": float(np.abs(h)), "phase_deg": float(np.degrees(np.angle(h))),
            "coherence": coh, "n_blocks": int(len(X)), "line_fraction": line}


def dominant_frequency(x: np.ndarray, fs: float, f_min_hz: float = 0.0) -> float:
    """The frequency (Hz) of the largest spectral line of ``x`` above ``f_min_hz``.

    The mean is removed, a Hann window applied and the spectrum zero-padded to at
    least 16 times the signal's length; the peak's position is refined by a parabola
    through the log magnitudes of its three bins (about 0.1 % of the bin spacing
    for a clean sine: the bin spacing of a 10 s run at 0.5 Hz is 1.2 % of it).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 8:
        raise ValueError(f"need a one-dimensional signal of at least 8 samples, got shape {x.shape}")
    if fs <= 0:
        raise ValueError(f"sample rate must be positive, got {fs}")
    nfft = 1 << int(np.ceil(np.log2(16 * x.size)))
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), nfft))
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    spec[freqs <= f_min_hz] = 0.0
    k = int(np.argmax(spec))
    if spec[k] <= 0:
        raise ValueError("no spectral line: the signal is constant")
    if 0 < k < spec.size - 1 and spec[k - 1] > 0 and spec[k + 1] > 0:
        a, b, c = np.log(spec[k - 1:k + 2])
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    return float(k * fs / nfft)
