"""ISO 2631-1:1997 frequency weightings (Annex A), applied to sampled signals.

Each weighting is the analogue cascade of ISO 2631-1:1997 Annex A (the
same cascade as ISO 8041-1:2017 formulae (1) to (5), parameters in its
Table 3),

    H(s) = Hh(s) Hl(s) Ht(s) Hs(s),        s = j 2 pi f,

    Hh = s^2 / (s^2 + w1 s / Q1 + w1^2)                  band limiting, high pass
    Hl = w2^2 / (s^2 + w2 s / Q1 + w2^2)                 band limiting, low pass
    Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)         a-v transition
    Hs = (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2) upward step
                                                           (DC gain (f5/f6)^2)

with w_i = 2 pi f_i and Q1 = 1/sqrt(2). A frequency of ``inf`` removes its
term (Wf has no a-v zero, Wj no a-v transition, Wd/We/Wc no upward step).
The parameters were checked against ISO 8041-1:2017 Table 3 (the current
master definition; identical for these six weightings, gain K = 1 for all)
and against three independent open implementations. They are:

    name  f1    f2    f3    f4    Q4    f5      Q5    f6    Q6    use
    Wk    0.4   100   12.5  12.5  0.63  2.37    0.91  3.35  0.91  z, seat / feet
    Wd    0.4   100   2.0   2.0   0.63  -       -     -     -     x, y
    We    0.4   100   1.0   1.0   0.63  -       -     -     -     rotation (rad/s^2)
    Wc    0.4   100   8.0   8.0   0.63  -       -     -     -     x, backrest
    Wj    0.4   100   -     -     -     3.75    0.91  5.32  0.91  head, recumbent
    Wf    0.08  0.63  inf   0.25  0.86  0.0625  0.80  0.10  0.80  z, motion sickness

How the weighting is applied, and why
-------------------------------------
At the rig's 200 samples/s the 100 Hz band-limiting pole sits at the
Nyquist frequency. A bilinear-transform IIR squeezes the whole analogue
frequency axis into 0..Nyquist (f_analogue = fs/pi tan(pi f/fs): digital
40 Hz shows the analogue response at 46 Hz, and 100 Hz lands at 64 Hz), so
where the weighting falls with frequency, as Wk, Wd, We and Wc do above
their a-v transition, it reads 11 % low at 35 Hz, 15 % at 40 Hz and 25 % at
50 Hz; pre-warping corrects one frequency only. :func:`weight`
therefore multiplies the spectrum of the padded record by the exact
analogue response at every FFT bin: magnitude and phase are exact at every
frequency up to Nyquist, for any sample rate. The padding is longer than the
weighting's impulse response (30 time constants of its slowest pole), so the
circular convolution equals the linear one: the record is filtered from rest,
as an analogue filter switched on at the first sample would be, and nothing
from the end wraps onto the start. The result is the analogue output band
limited to Nyquist, as an ideal anti-aliased measurement of it would be.
The price is that band-limited responses are not strictly causal: a shock
with energy up to Nyquist rings faintly *before* its peak, decaying as 1/k
over k samples. At 200 samples/s, for a shock 4 samples (20 ms) long, that
pre-ringing is 0.2 % of the weighted peak for Wk (2 % for Wj, which is
flat up to the 100 Hz band limit); for a single-sample spike it is 3 % (Wk)
and 25 % (Wj) one sample before the spike. Steady and slowly varying
signals are unaffected.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

WEIGHTINGS = ("Wk", "Wd", "We", "Wc", "Wj", "Wf")

_INF = math.inf
_Q1 = 1.0 / math.sqrt(2.0)  # Butterworth band limiting (ISO 2631-1 Annex A)

# Padding, in time constants of the slowest pole: exp(-30) ~ 1e-13, so
# the impulse response has died out (even with near-double poles, whose
# t*exp(-t/T) tail is still ~1e-11) before the circular convolution wraps.
_TAIL_TIME_CONSTANTS = 30.0


@dataclass(frozen=True)
class WeightingParameters:
    """ISO 2631-1:1997 Annex A parameters of one weighting (frequencies in Hz).

    ``inf`` for a frequency removes the term it belongs to. ``k`` is the gain
    (ISO 8041-1:2017 Table 3; 1 for all six weightings here).
    """

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    q1: float = _Q1
    k: float = 1.0


PARAMETERS: dict[str, WeightingParameters] = {
    "Wk": WeightingParameters(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wd": WeightingParameters(0.4, 100.0, 2.0, 2.0, 0.63, _INF, 1.0, _INF, 1.0),
    "We": WeightingParameters(0.4, 100.0, 1.0, 1.0, 0.63, _INF, 1.0, _INF, 1.0),
    "Wc": WeightingParameters(0.4, 100.0, 8.0, 8.0, 0.63, _INF, 1.0, _INF, 1.0),
    "Wj": WeightingParameters(0.4, 100.0, _INF, _INF, 1.0, 3.75, 0.91, 5.32, 0.91),
    "Wf": WeightingParameters(0.08, 0.63, _INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80),
}


def parameters(name: str) -> WeightingParameters:
    """Annex A parameters of weighting ``name``; ValueError naming the valid ones."""
    try:
        return PARAMETERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown weighting {name!r}; valid: {', '.join(WEIGHTINGS)}") from None


def analog_response(name: str, f_hz) -> np.ndarray:
    """Complex analogue response H(j 2 pi f) of an ISO 2631-1 weighting.

    Parameters
    ----------
    name : str
        One of :data:`WEIGHTINGS`.
    f_hz : array_like
        Frequencies in Hz (any shape; negative frequencies give the complex
        conjugate, f = 0 gives 0).

    Returns
    -------
    ndarray of complex
        H(j 2 pi f), dimensionless (output in the input's units: m/s^2 in,
        m/s^2 out; rad/s^2 for We), same shape as ``f_hz``. Phase convention:
        a steady input cos(2 pi f t) gives |H| cos(2 pi f t + angle(H)).

    Notes
    -----
    ISO 2631-1:1997 Annex A (the same cascade as ISO 8041-1:2017
    formulae (1)-(5) with its Table 3 parameters), band limiting included.
    Written in polynomial form so that f = 0 is not a division by zero.
    """
    p = parameters(name)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w = {key: 2 * np.pi * getattr(p, key) for key in ("f1", "f2", "f3", "f4", "f5", "f6")}
    h = p.k * s**2 / (s**2 + w["f1"] * s / p.q1 + w["f1"] ** 2)
    h = h * w["f2"] ** 2 / (s**2 + w["f2"] * s / p.q1 + w["f2"] ** 2)
    if math.isfinite(p.f3):
        h = h * (1 + s / w["f3"])
    if math.isfinite(p.f4):
        h = h / (1 + s / (p.q4 * w["f4"]) + (s / w["f4"]) ** 2)
    if math.isfinite(p.f5) and math.isfinite(p.f6):
        h = h * (s**2 + w["f5"] * s / p.q5 + w["f5"] ** 2) / (s**2 + w["f6"] * s / p.q6 + w["f6"] ** 2)
    return h


def _slowest_decay_rate(p: WeightingParameters) -> float:
    """Smallest |Re(pole)| of the cascade, in 1/s (it sets how long h(t) rings)."""
    sections = [(p.f1, p.q1), (p.f2, p.q1), (p.f4, p.q4), (p.f6, p.q6)]
    rates = []
    for f, q in sections:
        if math.isfinite(f):
            wn = 2 * math.pi * f
            # Poles of s^2 + wn s/q + wn^2: complex pair (q >= 1/2) decays at
            # wn/(2q); two real poles otherwise, the slower one given here.
            rates.append(wn / (2 * q) * (1 - math.sqrt(max(0.0, 1 - 4 * q * q))))
    return min(rates)


def _check_fs(fs) -> float:
    fs = float(fs)
    if not math.isfinite(fs) or fs <= 0:
        raise ValueError(f"sample rate must be positive and finite, got fs={fs}")
    return fs


def weight(x, fs: float, name: str, axis: int = -1) -> np.ndarray:
    """Frequency-weighted time signal (ISO 2631-1:1997 Annex A).

    Parameters
    ----------
    x : array_like
        Acceleration time history, in m/s^2 (rad/s^2 for We), sampled at
        ``fs``; 1-D, or N-D with time along ``axis``.
    fs : float
        Sample rate in Hz (> 0).
    name : str
        One of :data:`WEIGHTINGS`.
    axis : int, optional
        Time axis (default: last).

    Returns
    -------
    ndarray of float
        The weighted signal a_w, same shape and units as ``x``.

    Raises
    ------
    ValueError
        Unknown weighting name, fs <= 0, no samples, or non-finite samples.

    Notes
    -----
    Exact analogue response applied per FFT bin to the padded record
    (see the module docstring for why not a bilinear IIR): on a steady sine
    of frequency f the output is |H(f)| times the amplitude, shifted by
    angle(H(f)), at every f below Nyquist. The record starts from rest, so
    the first few seconds (the 0.4 Hz high pass rings for ~3 s; Wf's 0.08 Hz
    for ~15 s) carry the switch-on transient: weight the whole run and
    evaluate the steady part. NaN is refused rather than propagated, because
    in the frequency domain one NaN would spread to every output sample.
    """
    return weight_bank(x, fs, (name,), axis)[name]


def weight_bank(x, fs: float, names, axis: int = -1) -> dict[str, np.ndarray]:
    """Several weightings of the same signal(s) from one forward FFT.

    Same method and result as :func:`weight` for each name in ``names``; the
    padding is long enough for the slowest of them. ``x`` may be (channels, n)
    to weight several channels at once.
    """
    names = tuple(dict.fromkeys(names))
    for name in names:
        parameters(name)
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[axis] == 0:
        raise ValueError("cannot weight an empty signal")
    check_finite(x)
    if not names:
        return {}
    x = np.moveaxis(x, axis, -1)
    n = x.shape[-1]
    nfft = padded_length(n, fs, names)
    spectrum = padded_spectrum(x, nfft)
    return {name: np.moveaxis(from_spectrum(spectrum, fs, name, nfft, n), -1, axis) for name in names}


def check_finite(x: np.ndarray) -> None:
    """ValueError for NaN or infinite samples (in the frequency domain one would spread everywhere)."""
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or infinite samples")


def padded_length(n: int, fs: float, names) -> int:
    """FFT length for weighting an ``n``-sample record with each of ``names``.

    The padding is longer than the slowest weighting's impulse response (30
    time constants of its slowest pole), so the circular convolution equals
    the linear one; the length is the next fast (5-smooth) one.
    """
    params = [parameters(name) for name in names]
    fs = _check_fs(fs)
    tail = int(math.ceil(_TAIL_TIME_CONSTANTS / min(_slowest_decay_rate(p) for p in params) * fs))
    return scipy.fft.next_fast_len(n + tail, real=True)


def padded_spectrum(x: np.ndarray, nfft: int) -> np.ndarray:
    """rfft of the record(s) ``x`` (time along the last axis) padded to ``nfft`` samples.

    The padding after the record starts at the last sample and falls to zero
    along a raised cosine over its first third. Dropping straight to zero
    would be a step, and the band-limited response to a step rings before it
    as well as after: a 9.81 m/s^2 offset would leave 0.06 m/s^2 in the last
    samples. What follows the record cannot otherwise reach inside it (the
    weighting is causal), and the remaining two thirds (20 time constants)
    let the taper's own response die before the buffer wraps round to the
    start, where the record starts from rest. The padded record is linear in
    ``x``, so the spectrum of a linear combination of records is the same
    combination of their spectra.
    """
    n = x.shape[-1]
    ramp = (nfft - n) // 3
    buf = np.zeros(x.shape[:-1] + (nfft,))
    buf[..., :n] = x
    buf[..., n:n + ramp] = x[..., -1:] * (0.5 + 0.5 * np.cos(np.pi * np.arange(1, ramp + 1) / ramp))
    return scipy.fft.rfft(buf, axis=-1)


def from_spectrum(spectrum: np.ndarray, fs: float, name: str, nfft: int, n: int) -> np.ndarray:
    """The weighted record(s): first ``n`` samples of irfft(spectrum * H) (see :func:`padded_spectrum`)."""
    # At the Nyquist bin (even nfft) irfft keeps only the real part of the
    # product: a real signal cannot carry a phase there.
    return scipy.fft.irfft(spectrum * _grid_response(name, nfft, float(fs)), n=nfft, axis=-1)[..., :n]


def from_spectra(spectra, fs: float, names, nfft: int, n: int) -> np.ndarray:
    """:func:`from_spectrum` of each spectrum in ``spectra`` (1-D each) with its own weighting ``names[k]``.

    One inverse transform for them all; returns (len(spectra), n).
    """
    spectra, names = list(spectra), list(names)
    product = np.empty((len(spectra), nfft // 2 + 1), dtype=complex)
    for k, (spectrum, name) in enumerate(zip(spectra, names)):
        np.multiply(spectrum, _grid_response(name, nfft, float(fs)), out=product[k])
    return scipy.fft.irfft(product, n=nfft, axis=-1)[..., :n]


@functools.lru_cache(maxsize=64)
def _grid_response(name: str, nfft: int, fs: float) -> np.ndarray:
    """analog_response on the rfft grid of an nfft-point transform (cached: runs share lengths)."""
    h = analog_response(name, scipy.fft.rfftfreq(nfft, d=1.0 / fs))
    h.setflags(write=False)
    return h
