"""ISO 2631-1:1997 clause 6 metrics of one acceleration channel.

Sampling convention: sample k of a record at rate fs stands for the interval
[k/fs, (k+1)/fs) (the rectangle rule), so an integral over the record is
``sum(...) / fs`` and a running value "at t0" includes every sample whose
interval ends by t0. All functions take SI signals (m/s^2, or rad/s^2 for
rotational channels) and return SI values; none does I/O.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.ndimage
import scipy.signal

from pipeline.signal import weighting
from pipeline.signal.weighting import weight

# ISO 2631-1:1997 6.2.1 (basic method adequate for crest factors up to 9) and
# 6.3.3, eqs. (6) and (7) (additional methods advised above these ratios).
CREST_FACTOR_LIMIT = 9.0
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75

# Running sums are formed in blocks of at least this many windows (see
# _window_sums); large enough that the Python loop costs nothing.
_BLOCK = 4096


def _samples(x, what: str = "signal", ndim: tuple[int, ...] = (1,)) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim not in ndim:
        raise ValueError(f"{what} must be {' or '.join(f'{d}-D' for d in ndim)}, got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{what} is empty")
    return x


def _positive(value, what: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{what} must be positive and finite, got {value}")
    return value


def _ratio(num: float, den: float) -> float:
    """num / den, NaN when den is zero (a zero-RMS channel has no ratios)."""
    return num / den if den > 0 else math.nan


def steady_slice(n_samples: int, fs: float, duration_s: float, ramp_s: float) -> slice:
    """Samples of the steady part of a run: t in [ramp, duration - ramp).

    Parameters
    ----------
    n_samples : int
        Samples in the recorded run (the slice never runs past them).
    fs : float
        Sample rate, Hz.
    duration_s, ramp_s : float
        Run length and the fade-in/fade-out time at each end, s.

    Returns
    -------
    slice
        Sample k is in the steady part if ramp <= k/fs < duration - ramp. The
        end is open so the part holds (duration - 2 ramp) fs samples: a 10 s
        run with 2 s fades at 200/s gives samples 400..1599, exactly 6 s, and a
        whole number of stimulus periods stays whole.

    Raises
    ------
    ValueError
        Bad arguments, or no sample is left (fades covering the run).
    """
    fs = _positive(fs, "sample rate")
    duration_s, ramp_s = float(duration_s), float(ramp_s)
    if not (math.isfinite(duration_s) and math.isfinite(ramp_s)) or ramp_s < 0 or n_samples < 0:
        raise ValueError(f"bad run timing: n_samples={n_samples}, duration={duration_s} s, ramp={ramp_s} s")
    # The 1e-9 absorbs float error in t*fs (e.g. 0.1 s * 30 Hz) so that a
    # boundary falling on a sample instant counts as on it, not past it.
    start = math.ceil(ramp_s * fs - 1e-9)
    stop = min(int(n_samples), math.ceil((duration_s - ramp_s) * fs - 1e-9))
    if stop <= start:
        raise ValueError(
            f"no steady part: ramps of {ramp_s} s leave nothing of a {duration_s} s run "
            f"({n_samples} samples at {fs} Hz)")
    return slice(start, stop)


def rms(x) -> float:
    """Root-mean-square value sqrt(mean(x^2)), in the units of ``x``.

    ISO 2631-1:1997 6.1, eq. (1) (for a weighted signal: a_w). ValueError if
    ``x`` is empty.
    """
    x = _samples(x)
    return float(np.sqrt(np.mean(np.square(x))))


def vdv(aw, fs: float) -> float:
    """Vibration dose value (integral of a_w^4 dt)^(1/4), in m/s^1.75.

    ISO 2631-1:1997 6.3.2, eq. (5), by the rectangle rule sum(aw^4)/fs over the
    whole record. ``aw`` is the frequency-weighted acceleration, m/s^2.
    """
    aw = _samples(aw)
    fs = _positive(fs, "sample rate")
    return float((np.sum(aw**4) / fs) ** 0.25)


def _window_sums(p: np.ndarray, m: int) -> np.ndarray:
    """Sums of every m consecutive values of p >= 0 along the last axis ('valid').

    A difference of one running cumulative sum loses everything below
    eps * (total so far): after a large shock, later quiet windows would come
    out as noise or negative. Restarting the cumulative sum every block keeps
    the error relative to the energy of that block alone, at O(n) cost.
    """
    n_out = p.shape[-1] - m + 1
    out = np.empty(p.shape[:-1] + (n_out,))
    step = max(m, _BLOCK)
    for start in range(0, n_out, step):
        stop = min(start + step, n_out)
        c = np.cumsum(p[..., start:stop + m - 1], axis=-1)
        c = np.concatenate((np.zeros(p.shape[:-1] + (1,)), c), axis=-1)
        out[..., start:stop] = c[..., m:m + stop - start] - c[..., :stop - start]
    return np.maximum(out, 0.0)  # rounding can leave -1e-17 for an all-zero window


def running_rms(aw, fs: float, tau_s: float = 1.0, method: str = "linear") -> np.ndarray:
    """Running RMS a_w(t0) of a weighted acceleration, in its units (m/s^2).

    Parameters
    ----------
    aw : array_like
        Frequency-weighted acceleration, m/s^2: 1-D, or (channels, n) for
        several channels at once (time along the last axis).
    fs : float
        Sample rate, Hz.
    tau_s : float
        Integration time tau, s (ISO 2631-1 recommends 1 s for MTVV).
    method : {"linear", "exponential"}
        ``"linear"``: ISO 2631-1:1997 6.3.1, eq. (2),
        a_w(t0) = sqrt((1/tau) integral_{t0-tau}^{t0} a_w^2 dt), evaluated only
        where the window is full (t0 >= tau). The window is round(tau fs)
        samples; element j is t0 = (j + m)/fs, one per sample, n - m + 1 in all.

        ``"exponential"``: eq. (3),
        a_w(t0) = sqrt((1/tau) integral_{-inf}^{t0} a_w^2 exp((t - t0)/tau) dt),
        with a_w = 0 before the record. Element k is t0 = (k + 1)/fs, n in all.

    Returns
    -------
    ndarray
        Running RMS values, m/s^2.

    Notes
    -----
    The exponential form is the first-order recursion
    z[k] = alpha z[k-1] + (1 - alpha) aw[k]^2, alpha = exp(-1/(fs tau)), run
    by ``scipy.signal.lfilter``. It is the exact solution of
    tau dz/dt = a_w^2 - z over each sample interval with a_w^2 held constant
    over it (the rectangle rule again), not an Euler step: a constant a_w^2 = c
    from t = 0 gives c (1 - exp(-t0/tau)) to rounding at every sample.
    """
    aw = _samples(aw, ndim=(1, 2))
    fs = _positive(fs, "sample rate")
    return np.sqrt(_running_mean_square(np.square(aw), aw.shape[-1], fs, tau_s, method))


def _running_mean_square(p: np.ndarray, n: int, fs: float, tau_s: float, method: str) -> np.ndarray:
    """The running mean square of :func:`running_rms`, from the squares ``p`` of its input."""
    tau_s = _positive(tau_s, "integration time tau")
    if method == "linear":
        m = max(1, int(round(tau_s * fs)))
        if n < m:
            raise ValueError(
                f"signal of {n / fs:g} s is shorter than the {tau_s:g} s running-RMS window")
        return _window_sums(p, m) / m
    if method == "exponential":
        alpha = math.exp(-1.0 / (fs * tau_s))
        return np.maximum(scipy.signal.lfilter([1.0 - alpha], [1.0, -alpha], p, axis=-1), 0.0)
    raise ValueError(f"unknown running-RMS method {method!r}; valid: 'linear', 'exponential'")


def _max_running_mean_square(p: np.ndarray, fs: float, tau_s: float, method: str) -> np.ndarray:
    """The largest value of :func:`_running_mean_square` along the last axis of ``p`` (squares).

    The linear one is a running mean over each block of windows (restarting
    per block as :func:`_window_sums` does, so the rounding stays relative to
    that block's energy), taken by ``scipy.ndimage.uniform_filter1d`` in one
    pass without the cumulative-sum arrays.
    """
    if method != "linear":
        return np.max(_running_mean_square(p, p.shape[-1], fs, tau_s, method), axis=-1)
    tau_s = _positive(tau_s, "integration time tau")
    m = max(1, int(round(tau_s * fs)))
    n = p.shape[-1]
    if n < m:
        raise ValueError(f"signal of {n / fs:g} s is shorter than the {tau_s:g} s running-RMS window")
    n_out, step = n - m + 1, max(m, _BLOCK)
    best = np.zeros(p.shape[:-1])
    for start in range(0, n_out, step):
        stop = min(start + step, n_out)
        # Output j of the filter is the mean of p[j:j + m] (origin shifts the window to start at j).
        means = scipy.ndimage.uniform_filter1d(p[..., start:stop + m - 1], size=m, axis=-1, mode="constant",
                                               origin=-(m // 2))[..., :stop - start]
        best = np.maximum(best, np.max(means, axis=-1))  # and >= 0: rounding can leave -1e-17
    return best


def mtvv(aw, fs: float, tau_s: float = 1.0, method: str = "linear") -> float:
    """Maximum transient vibration value max(a_w(t0)), m/s^2.

    ISO 2631-1:1997 6.3.1, eq. (4): the largest :func:`running_rms` of the
    record. ValueError if, for the linear method, the record is shorter than
    ``tau_s``.
    """
    return float(np.max(running_rms(aw, fs, tau_s, method)))


def crest_factor(aw) -> float:
    """Crest factor max|a_w| / a_w,rms (dimensionless), ISO 2631-1:1997 6.2.1.

    NaN for an all-zero signal.
    """
    aw = _samples(aw)
    return _ratio(float(np.max(np.abs(aw))), rms(aw))


def channel_metrics(a, fs: float, steady: slice, weighting: str | None, tau_s: float = 1.0,
                    mtvv_method: str = "linear") -> dict[str, float | bool]:
    """ISO 2631-1 metrics of one channel of one run.

    Parameters
    ----------
    a : array_like
        The whole run's signal, 1-D, SI (m/s^2; rad/s^2 for rotation).
    fs : float
        Sample rate, Hz.
    steady : slice
        The steady part (see :func:`steady_slice`).
    weighting : str or None
        A name from :data:`pipeline.signal.weighting.WEIGHTINGS`, or None /
        ``"none"`` for the unweighted signal.
    tau_s, mtvv_method
        Running-RMS integration time (s) and method for MTVV.

    Returns
    -------
    dict
        ``rms``: unweighted RMS over the steady part; ``weighted_rms`` (a_w):
        RMS of the weighted signal over the steady part; ``peak``: max |a_w|
        over the steady part; ``crest_factor`` = peak / a_w (6.2.1); ``vdv``
        (m/s^1.75) and ``mtvv`` over the whole run (6.3.2, 6.3.1);
        ``mtvv_ratio`` = MTVV / a_w and ``vdv_ratio`` = VDV / (a_w T^(1/4)),
        T the run length in s (6.3.3, eqs. (6) and (7)); flags
        ``flag_mtvv_ratio`` (> 1.5), ``flag_vdv_ratio`` (> 1.75) and
        ``flag_crest_factor`` (> 9). Ratios are NaN, and their flags False,
        when a_w is zero.

    Notes
    -----
    The whole run is weighted before anything is cut from it, so the
    weighting's switch-on transient falls in the fade-in rather than in the
    steady part; VDV and MTVV then use the whole run, as ISO 2631-1 integrates
    them over the exposure.
    """
    a = _samples(a)
    fs = _positive(fs, "sample rate")
    if weighting is None or (isinstance(weighting, str) and weighting.lower() == "none"):
        aw = a
    else:
        aw = weight(a, fs, weighting)
    return {k: (bool(v[0]) if v.dtype == bool else float(v[0]))
            for k, v in batch_metrics(a[None], aw[None], fs, steady, tau_s, mtvv_method).items()}


def batch_metrics(a, aw, fs: float, steady: slice, tau_s: float = 1.0,
                  mtvv_method: str = "linear") -> dict[str, np.ndarray]:
    """:func:`channel_metrics` for several channels at once.

    ``a`` and ``aw`` are (channels, n): the unweighted and the weighted whole
    runs (``aw is a`` for unweighted rows). Returns the same keys as
    :func:`channel_metrics`, each an array over channels. This is the one
    implementation; :func:`channel_metrics` calls it with one channel.
    """
    a = _samples(a, "signals", ndim=(2,))
    aw = _samples(aw, "weighted signals", ndim=(2,))
    fs = _positive(fs, "sample rate")
    _check_steady(aw, steady)
    return _weighted_metrics(aw, _steady_rms(a, steady), fs, steady, tau_s, mtvv_method)


def _check_steady(x: np.ndarray, steady) -> None:
    if not isinstance(steady, slice) or x[:, steady].shape[-1] == 0:
        raise ValueError(f"steady part {steady!r} holds no samples of a {x.shape[-1]}-sample run")


def _steady_rms(a: np.ndarray, steady: slice) -> np.ndarray:
    return np.sqrt(np.mean(np.square(a[:, steady]), axis=-1))


def _weighted_metrics(aw: np.ndarray, unweighted_rms: np.ndarray, fs: float, steady: slice, tau_s: float,
                      mtvv_method: str) -> dict[str, np.ndarray]:
    """The metrics of weighted whole runs ``aw`` (rows), given each row's unweighted steady RMS.

    Every quantity comes from the one array of squares: a_w^2 over the steady
    part (a_w, and the peak as the root of its largest value: sqrt(x^2) is
    |x| exactly in binary floating point), a_w^4 for VDV, and its running sums
    for MTVV (the root of the largest running mean square is the largest
    running RMS, root being monotonic).
    """
    sq = np.square(aw)
    sq_steady = sq[:, steady]
    weighted_rms = np.sqrt(np.mean(sq_steady, axis=-1))
    peak = np.sqrt(np.max(sq_steady, axis=-1))
    run_vdv = (np.einsum("ij,ij->i", sq, sq) / fs) ** 0.25  # ISO 2631-1 6.3.2: (sum a_w^4 / fs)^(1/4)
    run_mtvv = np.sqrt(_max_running_mean_square(sq, fs, tau_s, mtvv_method))
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = weighted_rms > 0
        crest = np.where(ok, peak / weighted_rms, np.nan)
        mtvv_ratio = np.where(ok, run_mtvv / weighted_rms, np.nan)
        vdv_ratio = np.where(ok, run_vdv / (weighted_rms * (aw.shape[-1] / fs) ** 0.25), np.nan)
    return {
        "rms": np.asarray(unweighted_rms, dtype=float),
        "weighted_rms": weighted_rms,
        "peak": peak,
        "crest_factor": crest,
        "vdv": run_vdv,
        "mtvv": run_mtvv,
        "mtvv_ratio": mtvv_ratio,
        "vdv_ratio": vdv_ratio,
        # NaN > limit is False: a silent channel raises no flag.
        "flag_mtvv_ratio": mtvv_ratio > MTVV_RATIO_LIMIT,
        "flag_vdv_ratio": vdv_ratio > VDV_RATIO_LIMIT,
        "flag_crest_factor": crest > CREST_FACTOR_LIMIT,
    }


def combined_metrics(signals, combos, wanted, fs: float, steady: slice, tau_s: float = 1.0,
                     mtvv_method: str = "linear") -> tuple[np.ndarray, list[str], dict[str, np.ndarray]]:
    """The metrics of a run's channels, every channel with each of its weightings.

    Parameters
    ----------
    signals : (channels, n) array
        The whole run of every channel, SI.
    combos : sequence of (dict or None), one per channel
        None for a measured channel; for a channel that is a fixed linear
        combination of measured ones (the derived rigid-body channels),
        ``{index of a measured channel: coefficient}`` with
        ``signals[i] == sum(c * signals[j])``.
    wanted : sequence of tuples of str, one per channel
        Its weightings: ``"none"`` (the unweighted signal) or names from
        :data:`pipeline.signal.weighting.WEIGHTINGS`.
    fs, steady, tau_s, mtvv_method
        As for :func:`channel_metrics`.

    Returns
    -------
    channel : (rows,) int array
        The channel index of each row.
    weighting : list of str
        The weighting of each row.
    metrics : dict
        The keys of :func:`channel_metrics`, arrays over rows.

    Rows come weighting by weighting, in the order each first appears in
    ``wanted``, channels in their order. Results are those of
    :func:`channel_metrics` on each channel alone, to rounding: the weighting
    is linear, so a combination's spectrum is the combination of the measured
    channels' spectra (one forward FFT per measured channel, whatever the
    number of weightings and derived channels), and where every member of a
    combination has the same weighting, its weighted signal is the same
    combination of theirs (no transform at all).
    """
    signals = _samples(signals, "signals", ndim=(2,))
    fs = _positive(fs, "sample rate")
    _check_steady(signals, steady)
    n = signals.shape[-1]
    order = list(dict.fromkeys(w for ws in wanted for w in ws))
    rows = [(i, w) for w in order for i, ws in enumerate(wanted) if w in ws]
    blocks = []  # (row positions, (rows, n) array of their weighted signals)
    none = [r for r, (_, w) in enumerate(rows) if w == "none"]
    if none:
        channels = [rows[r][0] for r in none]
        blocks.append((none, signals if channels == list(range(len(signals))) else signals[channels]))
    weighted = [r for r, (_, w) in enumerate(rows) if w != "none"]
    weighted_names = [w for w in order if w != "none"]
    if weighted:
        weighting.check_finite(signals)
        have = {rows[r] for r in weighted if combos[rows[r][0]] is None}
        # A combination whose members all have its weighting is that combination of their weighted signals.
        combined = [r for r in weighted if combos[rows[r][0]] is not None
                    and all((j, rows[r][1]) in have for j in combos[rows[r][0]])]
        transformed = [r for r in weighted if r not in set(combined)]
        measured = sorted({j for r in transformed for j in _members(rows[r][0], combos)})
        position = {j: k for k, j in enumerate(measured)}
        by_length: dict[int, list[int]] = {}
        lengths = {w: weighting.padded_length(n, fs, (w,)) for w in weighted_names}
        for r in transformed:
            by_length.setdefault(lengths[rows[r][1]], []).append(r)
        out: dict[tuple[int, str], np.ndarray] = {}
        for nfft, group in by_length.items():
            spec = weighting.padded_spectrum(signals[measured], nfft)
            mixed = [_combine({position[j]: c for j, c in _members(rows[r][0], combos).items()}, spec)
                     for r in group]
            y = weighting.from_spectra(mixed, fs, [rows[r][1] for r in group], nfft, n)
            blocks.append((group, y))
            out.update({rows[r]: y[g] for g, r in enumerate(group)})
        if combined:
            y = np.empty((len(combined), n))
            for g, r in enumerate(combined):
                i, w = rows[r]
                y[g] = _combine(combos[i], {j: out[j, w] for j in combos[i]})
            blocks.append((combined, y))
    channel = np.array([i for i, _ in rows], dtype=int)
    unweighted_rms = _steady_rms(signals, steady)
    result: dict[str, np.ndarray] = {}
    for positions, aw in blocks:
        m = _weighted_metrics(aw, unweighted_rms[channel[positions]], fs, steady, tau_s, mtvv_method)
        for key, values in m.items():
            result.setdefault(key, np.empty(len(rows), dtype=values.dtype))[positions] = values
    return channel, [w for _, w in rows], result


def _combine(coefficients: dict[int, float], rows) -> np.ndarray:
    """sum(c * rows[j]), elementwise: a matrix product would start BLAS threads in every worker."""
    if len(coefficients) == 1 and next(iter(coefficients.values())) == 1.0:
        return rows[next(iter(coefficients))]
    total = None
    for j, c in coefficients.items():
        total = c * rows[j] if total is None else total + c * rows[j]
    return total


def _members(i: int, combos) -> dict[int, float]:
    """Channel i as a combination of measured channels: itself, or its combination."""
    return {i: 1.0} if combos[i] is None else combos[i]


# --- rectilinear equivalents of rotation and the vibration total value (comfort) ---------------

# ISO 2631-1:1997 clause 8.2.2 (comfort, seated person, supporting seat surface): the
# multiplying factors of the rotational axes, in m/rad, which turn a We-weighted angular
# acceleration (rad/s^2) into a rectilinear equivalent (m/s^2); the translational axes of the
# seat surface have k_x = k_y = k_z = 1.
ROTATION_FACTORS_M_PER_RAD = {"rx": 0.63, "ry": 0.40, "rz": 0.20}  # roll, pitch, yaw
SEAT_TRANSLATION_FACTORS = {"x": 1.0, "y": 1.0, "z": 1.0}


def rotational_equivalent(aw_angular, axis: str):
    """The rectilinear equivalent r * a_w (m/s^2) of a We-weighted angular value ``aw_angular``
    (rad/s^2; an RMS, VDV or MTVV: each scales by the same factor) about ``axis`` ('rx' roll,
    'ry' pitch, 'rz' yaw), ISO 2631-1:1997 clause 8.2.2 (r_x 0.63, r_y 0.40, r_z 0.20 m/rad)."""
    try:
        r = ROTATION_FACTORS_M_PER_RAD[axis]
    except KeyError:
        raise ValueError(f"unknown rotational axis {axis!r}; valid: {', '.join(ROTATION_FACTORS_M_PER_RAD)}") from None
    return r * np.asarray(aw_angular, dtype=float) if np.ndim(aw_angular) else r * float(aw_angular)


def vibration_total_value(components) -> float:
    """The vibration total value a_v = sqrt(sum (k_j a_wj)^2), m/s^2, of already factored weighted
    RMS values ``components`` (m/s^2; ISO 2631-1:1997 clause 6.5, eq. (9), with the rotational
    axes of clause 8.2.2 included as their rectilinear equivalents). NaN when none is given or
    any is not finite: a total over fewer axes than asked for would not be that total."""
    values = np.asarray(list(components), dtype=float)
    if values.size == 0 or not np.all(np.isfinite(values)):
        return float("nan")
    return float(np.sqrt(np.sum(values ** 2)))
