"""Psychophysics beyond the thesis: Stevens' power law and equal-discomfort contours.

Stevens' power law
------------------
psi = k phi^n (Stevens 1957, "On the psychophysical law", Psychol. Rev. 64),
with psi the rating and phi the seat RMS acceleration (m/s^2), fitted per
participant, mode and frequency by ordinary least squares on

    log10(rating) = log10(k) + n log10(phi)

over that person's recorded ratings (at least :data:`MIN_LEVELS` distinct
levels). ``k`` is the rating at 1 m/s^2; ``n`` is dimensionless. Rows with
``participant = "ALL"`` summarise the exponent over people per mode and
frequency: ``exponent_n`` their mean, ``exponent_sd`` the SD (ddof 1),
``n_participants`` how many; ``log10_k`` and ``r_squared`` the means,
``n_points`` the total. A category scale is not a ratio scale, so ``n`` is a
description of the curve's curvature in log-log terms, not a Stevens exponent
in the magnitude-estimation sense; it is comparable across frequencies.

Equal-discomfort contours
-------------------------
The seat acceleration that gives a mean rating R (2, 3, 4) at each
frequency: the **per-frequency mixed-model fixed line** inverted,

    log10 a_R = c + (R - b0) / b1,

with c the model's ``log10_accel_centre``, b0 its intercept and b1 its slope
(rating per decade); the interval is the delta method on (b0, b1) with their
REML covariance, taken on log10 a with the slope's t quantile (its ``df``)
and exponentiated (so it is asymmetric in a). Inverting the fitted line (rather than interpolating the mean curve)
uses every rating at that frequency and gives an interval; where R lies
outside the ratings the line predicts over the measured acceleration range,
the value is an extrapolation and ``extrapolated`` says so. A slope that is
not clearly positive (its 95 % interval reaching 0) gives NaN with a note.

The contour is drawn against the inverse of the ISO 2631-1 frequency
weighting (Annex A; Wk for heave, We for pitch and roll, as the issue asks,
although the contours are in rectilinear seat acceleration): an equal-
discomfort contour has the shape 1/|W(f)| if the weighting is right. Both
are normalised at the mode's reference frequency, the measured frequency
nearest ``reference_hz`` (default 4 Hz, the lower end of the 4-8 Hz band in
which Wk is flat at its maximum; the lower of two equally near):

    iso_inverse_normalised = |W(f_ref)| / |W(f)|,
    contour_normalised     = a_R(f) / a_R(f_ref).

Per frequency, ``departure_log10`` = log10(contour_normalised /
iso_inverse_normalised): how far the contour lies above (> 0: more
acceleration for the same rating, less sensitive than ISO says) or below the
inverse weighting there, in log10 units (0.1 is a factor 1.26).

Shape differences, per mode and rating level (columns repeated on its rows):

- ``shape_rms_log10``: RMS over frequencies of
  log10(contour_normalised / iso_inverse_normalised), the issue's number
  (0 at f_ref by construction, so it depends on the reference);
- ``shape_rms_log10_free``: the same after removing the best common factor
  (the SD, ddof 0, of log10(a_R |W|) over frequencies), independent of the
  reference. 0.1 is a factor 1.26, 0.3 a factor 2.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as sps

from pipeline.signal.weighting import analog_response
from pipeline.stats.curves import ACCEL, usable

MIN_LEVELS = 3
CONTOUR_RATINGS = (2.0, 3.0, 4.0)
REFERENCE_HZ = 4.0
ISO_WEIGHTING = {"heave": "Wk", "pitch": "We", "roll": "We"}

POWER_LAW_COLUMNS = ["participant", "mode", "frequency_hz", "exponent_n", "log10_k", "r_squared", "n_points",
                     "exponent_sd", "n_participants"]
CONTOUR_COLUMNS = [
    "mode", "frequency_hz", "rating_level", "seat_rms_ms2", "ci_low", "ci_high", "log10_accel", "log10_accel_se",
    "extrapolated", "note", "iso_weighting", "iso_abs_w", "reference_hz", "iso_inverse_normalised",
    "contour_normalised", "departure_log10", "shape_rms_log10", "shape_rms_log10_free",
]


def fit_power_law(accel: np.ndarray, rating: np.ndarray) -> dict:
    """OLS of log10(rating) on log10(accel): exponent n, log10 k, R^2, number of points.

    ``accel`` in m/s^2 (positive), ``rating`` positive. NaN results when fewer
    than two distinct accelerations.
    """
    x = np.log10(np.asarray(accel, dtype=float))
    y = np.log10(np.asarray(rating, dtype=float))
    n = len(x)
    out = {"exponent_n": np.nan, "log10_k": np.nan, "r_squared": np.nan, "n_points": n}
    if n < 2 or np.ptp(x) == 0:
        return out
    xm, ym = x.mean(), y.mean()
    sxx = np.sum((x - xm) ** 2)
    slope = np.sum((x - xm) * (y - ym)) / sxx
    icpt = ym - slope * xm
    ss_tot = np.sum((y - ym) ** 2)
    ss_res = np.sum((y - icpt - slope * x) ** 2)
    out.update(exponent_n=float(slope), log10_k=float(icpt),
               r_squared=float(1 - ss_res / ss_tot) if ss_tot > 0 else (1.0 if ss_res == 0 else np.nan))
    return out


def power_law(ratings: pd.DataFrame, min_levels: int = MIN_LEVELS, accel: str = ACCEL) -> pd.DataFrame:
    """Stevens' power law per participant, mode and frequency, plus ``participant = "ALL"`` summary rows.

    Uses recorded, positive ratings with a positive seat acceleration; a
    person with fewer than ``min_levels`` distinct levels at a frequency gets
    no row. Columns :data:`POWER_LAW_COLUMNS` (see the module notes).
    """
    use = usable(ratings, accel)
    use = use[use["rating"].astype(float) > 0]
    rows, summary = [], []
    if len(use):
        for (mode, f), g in use.groupby(["mode", "frequency_hz"], sort=True):
            fits = []
            for pid, p in g.groupby("participant", sort=True):
                if p["level"].nunique() < min_levels:
                    continue
                fit = fit_power_law(p[accel].to_numpy(dtype=float), p["rating"].to_numpy(dtype=float))
                row = {"participant": str(pid), "mode": mode, "frequency_hz": float(f), **fit,
                       "exponent_sd": np.nan, "n_participants": np.nan}
                rows.append(row)
                fits.append(row)
            ok = [r for r in fits if np.isfinite(r["exponent_n"])]
            if ok:
                e = np.array([r["exponent_n"] for r in ok])
                summary.append({"participant": "ALL", "mode": mode, "frequency_hz": float(f),
                                "exponent_n": float(e.mean()), "log10_k": float(np.mean([r["log10_k"] for r in ok])),
                                "r_squared": float(np.nanmean([r["r_squared"] for r in ok])),
                                "n_points": int(sum(r["n_points"] for r in ok)),
                                "exponent_sd": float(e.std(ddof=1)) if len(e) > 1 else np.nan,
                                "n_participants": float(len(e))})
    out = pd.DataFrame(rows + summary, columns=POWER_LAW_COLUMNS)
    return out.astype({"n_points": "int64", "n_participants": "Int64", "frequency_hz": float})


def invert_line(rating: float, b0: float, b1: float, var_b0: float, var_b1: float, cov_b01: float,
                centre: float) -> tuple[float, float]:
    """log10 acceleration at which the line rating = b0 + b1 (log10 a - centre) reaches ``rating``, and its delta-method SE."""
    g = (rating - b0) / b1
    j0, j1 = -1.0 / b1, -(rating - b0) / b1**2
    var = j0 * j0 * var_b0 + j1 * j1 * var_b1 + 2 * j0 * j1 * cov_b01
    return centre + g, float(np.sqrt(var)) if var >= 0 else np.nan


def iso_abs(mode: str, f_hz) -> np.ndarray:
    """|W(f)| of the mode's ISO 2631-1 weighting (Wk heave, We pitch/roll), dimensionless."""
    return np.abs(analog_response(ISO_WEIGHTING[mode], np.asarray(f_hz, dtype=float)))


def reference_frequency(frequencies, reference_hz: float = REFERENCE_HZ) -> float:
    """The frequency in ``frequencies`` nearest ``reference_hz`` (the lower of two equally near)."""
    f = np.sort(np.asarray(list(frequencies), dtype=float))
    return float(f[np.argmin(np.abs(f - reference_hz))])


def contours(fixed: pd.DataFrame, fits: pd.DataFrame, ratings: pd.DataFrame | None = None,
             levels=CONTOUR_RATINGS, reference_hz: float = REFERENCE_HZ, accel: str = ACCEL) -> pd.DataFrame:
    """Equal-discomfort contours per mode from the per-frequency mixed-model fixed lines (module notes).

    Parameters
    ----------
    fixed, fits : DataFrame
        ``mixed_effects_fixed`` and ``mixed_effects_fits`` tables
        (:func:`pipeline.stats.mixed.mixed_models`); per-frequency rows are used.
    ratings : DataFrame, optional
        For the measured acceleration range per mode and frequency (the
        ``extrapolated`` flag); without it the flag is False.
    levels : ratings R for which contours are computed.
    reference_hz : Hz, the normalisation frequency sought (see module notes).

    Returns
    -------
    DataFrame with :data:`CONTOUR_COLUMNS`; accelerations in m/s^2.
    """
    pf = fixed[fixed["scope"] == "per_frequency"]
    ff = fits[(fits["scope"] == "per_frequency")].set_index(["mode", "frequency_hz"])
    ranges = {}
    if ratings is not None and len(ratings):
        use = usable(ratings, accel)
        for (mode, f), g in use.groupby(["mode", "frequency_hz"]):
            ranges[(mode, float(f))] = (float(g[accel].min()), float(g[accel].max()))
    rows = []
    for (mode, f), g in pf.groupby(["mode", "frequency_hz"], sort=True):
        t = g.set_index("term")
        if "Intercept" not in t.index or "log10_accel" not in t.index:
            continue
        b0, b1 = float(t.at["Intercept", "estimate"]), float(t.at["log10_accel", "estimate"])
        v0, v1 = float(t.at["Intercept", "std_error"]) ** 2, float(t.at["log10_accel", "std_error"]) ** 2
        c01 = float(t.at["log10_accel", "cov_intercept"])
        df = float(t.at["log10_accel", "df"]) if "df" in t.columns else np.inf
        q = float(sps.t.ppf(0.975, df)) if np.isfinite(df) else float(sps.norm.ppf(0.975))
        centre = float(ff.at[(mode, f), "log10_accel_centre"]) if (mode, f) in ff.index else np.nan
        lo_hi = ranges.get((mode, float(f)))
        for R in levels:
            row = {"mode": mode, "frequency_hz": float(f), "rating_level": float(R), "seat_rms_ms2": np.nan,
                   "ci_low": np.nan, "ci_high": np.nan, "log10_accel": np.nan, "log10_accel_se": np.nan,
                   "extrapolated": False, "note": ""}
            if not (np.isfinite(b1) and b1 - q * np.sqrt(v1) > 0):
                row["note"] = "slope not clearly positive: no contour"
            else:
                x, se = invert_line(R, b0, b1, v0, v1, c01, centre)
                row.update(seat_rms_ms2=10**x, log10_accel=x, log10_accel_se=se,
                           ci_low=10 ** (x - q * se) if np.isfinite(se) else np.nan,
                           ci_high=10 ** (x + q * se) if np.isfinite(se) else np.nan)
                if lo_hi is not None and not (lo_hi[0] <= 10**x <= lo_hi[1]):
                    row["extrapolated"] = True
                    row["note"] = "outside the measured acceleration range: extrapolated"
            rows.append(row)
    out = pd.DataFrame(rows, columns=CONTOUR_COLUMNS[:10])
    if not len(out):
        return pd.DataFrame(columns=CONTOUR_COLUMNS).astype({"extrapolated": bool})
    out["iso_weighting"] = out["mode"].map(ISO_WEIGHTING)
    out["iso_abs_w"] = [float(iso_abs(m, f)) for m, f in zip(out["mode"], out["frequency_hz"])]
    parts = []
    for mode, g in out.groupby("mode", sort=True):
        g = g.copy()
        fref = reference_frequency(g["frequency_hz"].unique(), reference_hz)
        g["reference_hz"] = fref
        g["iso_inverse_normalised"] = float(iso_abs(mode, fref)) / g["iso_abs_w"]
        for R, gl in g.groupby("rating_level"):
            at_ref = gl.loc[gl["frequency_hz"] == fref, "seat_rms_ms2"]
            a_ref = float(at_ref.iloc[0]) if len(at_ref) else np.nan
            norm = gl["seat_rms_ms2"] / a_ref
            d = np.log10(norm / gl["iso_inverse_normalised"]).to_numpy(dtype=float)
            e = np.log10(gl["seat_rms_ms2"] * gl["iso_abs_w"]).to_numpy(dtype=float)
            d, e = d[np.isfinite(d)], e[np.isfinite(e)]
            g.loc[gl.index, "contour_normalised"] = norm
            g.loc[gl.index, "departure_log10"] = np.log10(norm / gl["iso_inverse_normalised"])
            g.loc[gl.index, "shape_rms_log10"] = float(np.sqrt(np.mean(d**2))) if len(d) > 1 else np.nan
            g.loc[gl.index, "shape_rms_log10_free"] = float(np.std(e)) if len(e) > 1 else np.nan
        parts.append(g)
    out = pd.concat(parts, ignore_index=True)[CONTOUR_COLUMNS]
    return out.astype({"extrapolated": bool, "reference_hz": float, "contour_normalised": float,
                       "departure_log10": float, "shape_rms_log10": float, "shape_rms_log10_free": float})


def shape_differences(contour_table: pd.DataFrame) -> pd.DataFrame:
    """One row per mode and rating level: the two shape-difference numbers and how many frequencies gave them."""
    if not len(contour_table):
        return pd.DataFrame(columns=["mode", "rating_level", "shape_rms_log10", "shape_rms_log10_free",
                                     "n_frequencies", "reference_hz", "iso_weighting"])
    g = contour_table.groupby(["mode", "rating_level"], sort=True)
    return g.agg(shape_rms_log10=("shape_rms_log10", "first"), shape_rms_log10_free=("shape_rms_log10_free", "first"),
                 n_frequencies=("seat_rms_ms2", lambda s: int(np.isfinite(s).sum())),
                 reference_hz=("reference_hz", "first"), iso_weighting=("iso_weighting", "first")).reset_index()
