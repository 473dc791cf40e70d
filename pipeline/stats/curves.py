"""Discomfort curves: ratings against seat acceleration, per mode, frequency and level.

Pure functions over the ``ratings.parquet`` table (one row per rating; see
the README, "Output tables"). The thesis (Chapter 5) plots every mode's
ratings against the *rectilinear* seat RMS acceleration at the seat
reference point, ``seat_rms_ms2`` (m/s^2), also for pitch and roll; so do we.

- :func:`discomfort_curves`: per mode, frequency and magnitude level, the
  number of ratings and of missing ones, mean, SD, mean +-2 SD (thesis
  Figures 5.5 to 5.28), standard error and 95 % t-interval, median and
  quartiles, and the mean and SD of the achieved seat acceleration,
  unweighted and ISO 2631-1 Wk-weighted.
- :func:`dci_by_frequency`: the mean rating at fixed seat accelerations
  against frequency (thesis Figures 5.29 to 5.34), each person's ratings
  interpolated linearly in log10 acceleration *within that person's measured
  range only*.
- :func:`frequency_group`: the thesis's frequency groups for its mean-curve
  figures (Figures 5.10 to 5.12, 5.19 to 5.21, 5.26 to 5.28).

Ratings are on the contract's 1-5 scale with half steps; in-between answers
reach 0.5 and 5.5 (``docs/formats/rating-sheets.md``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as sps

ACCEL = "seat_rms_ms2"            # unweighted seat vertical RMS at the seat reference point, m/s^2
ACCEL_WK = "seat_wk_rms_ms2"      # the same, ISO 2631-1 Wk-weighted, m/s^2
SCALE_LOW, SCALE_HIGH = 1.0, 5.5  # mean +-2 SD outside these is flagged, never clipped
DCI_ACCELERATIONS = (0.1, 0.16, 0.25, 0.4, 0.63, 1.0)  # m/s^2, thesis Figures 5.29-5.34
MODES = ("heave", "pitch", "roll")

#: Thesis frequency groups of the mean-curve figures: heave 1-5, 6-10, 11-15 Hz
#: (Figures 5.10-5.12); pitch and roll 3-5, 6-10, 11-15 Hz (Figures 5.19-5.21,
#: 5.26-5.28). Pitch 1.75 Hz and roll 2 Hz, presented but not in those figures,
#: join the first group, which is therefore labelled "1-5 Hz" for every mode.
FREQUENCY_GROUPS = (("1-5 Hz", 0.0, 5.5), ("6-10 Hz", 5.5, 10.5), ("11-15 Hz", 10.5, np.inf))

CURVE_COLUMNS = [
    "mode", "frequency_hz", "frequency_group", "level", "n", "n_missing", "mean_rating", "sd_rating",
    "mean_minus_2sd", "mean_plus_2sd", "below_scale", "above_scale", "se_rating", "ci95_low", "ci95_high",
    "median_rating", "q1_rating", "q3_rating", "mean_seat_rms_ms2", "sd_seat_rms_ms2",
    "mean_seat_wk_rms_ms2", "sd_seat_wk_rms_ms2", "note",
]
DCI_COLUMNS = ["mode", "frequency_hz", "frequency_group", "seat_rms_ms2", "mean_rating", "sd_rating",
               "n_participants", "n_participants_total"]


def frequency_group(frequency_hz) -> np.ndarray:
    """Label(s) of the thesis frequency group of ``frequency_hz`` (Hz): ``"1-5 Hz"``, ``"6-10 Hz"``, ``"11-15 Hz"``."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    out = np.full(f.shape, "", dtype=object)
    for label, lo, hi in FREQUENCY_GROUPS:
        out[(f > lo) & (f <= hi)] = label
    return out


def usable(ratings: pd.DataFrame, accel: str = ACCEL) -> pd.DataFrame:
    """Recorded ratings with a finite, positive seat acceleration (those a model on log10 accel can use)."""
    if len(ratings) == 0:
        return ratings.copy()
    a = pd.to_numeric(ratings[accel], errors="coerce")
    r = pd.to_numeric(ratings["rating"], errors="coerce")
    return ratings[r.notna() & np.isfinite(a) & (a > 0)].copy()


def _describe(ratings: np.ndarray) -> dict:
    """Descriptive statistics of one cell's recorded ratings (NaN already removed)."""
    n = len(ratings)
    out = {"n": n, "mean_rating": np.nan, "sd_rating": np.nan, "se_rating": np.nan, "ci95_low": np.nan,
           "ci95_high": np.nan, "median_rating": np.nan, "q1_rating": np.nan, "q3_rating": np.nan, "note": ""}
    if n == 0:
        out["note"] = "no recorded ratings"
        return out
    mean = float(np.mean(ratings))
    # Quartiles: linear interpolation between order statistics (numpy's default, Hyndman-Fan type 7).
    q1, med, q3 = (float(v) for v in np.percentile(ratings, [25, 50, 75]))
    out.update(mean_rating=mean, median_rating=med, q1_rating=q1, q3_rating=q3)
    if n == 1:
        out["note"] = "n=1: no standard deviation, interval or scale check"
        return out
    sd = float(np.std(ratings, ddof=1))
    se = sd / np.sqrt(n)
    half = float(sps.t.ppf(0.975, n - 1)) * se
    out.update(sd_rating=sd, se_rating=se, ci95_low=mean - half, ci95_high=mean + half)
    return out


def _mean_sd(values: pd.Series) -> tuple[float, float]:
    v = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return np.nan, np.nan
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else np.nan)


def discomfort_curves(ratings: pd.DataFrame) -> pd.DataFrame:
    """Discomfort curve table: one row per mode, frequency and level present in ``ratings``.

    Parameters
    ----------
    ratings : DataFrame
        ``ratings.parquet`` rows: ``mode, frequency_hz, level, rating`` (NaN =
        not recorded), ``seat_rms_ms2`` and ``seat_wk_rms_ms2`` (m/s^2).

    Returns
    -------
    DataFrame with :data:`CURVE_COLUMNS`:

    - ``n``: recorded ratings; ``n_missing``: rows whose rating was not recorded;
    - ``mean_rating``, ``sd_rating`` (sample SD, ddof 1), ``mean_minus_2sd``,
      ``mean_plus_2sd`` (the thesis's mean +-2 sigma band, Figures 5.5-5.28),
      ``below_scale`` (mean - 2 SD < 1) and ``above_scale`` (mean + 2 SD > 5.5):
      the band is reported as computed, never clipped to the scale;
    - ``se_rating`` = SD / sqrt(n), ``ci95_low/high`` = mean -+ t(0.975, n-1) SE;
    - ``median_rating``, ``q1_rating``, ``q3_rating`` (numpy linear quantiles);
    - ``mean/sd_seat_rms_ms2``, ``mean/sd_seat_wk_rms_ms2``: the achieved seat
      acceleration (m/s^2) over the runs whose rating was recorded, so that
      (mean acceleration, mean rating) describe the same runs;
    - ``note``: why a statistic is missing (``n=1: ...``; ``no recorded ratings``
      for a cell whose every rating is missing: the row is kept with ``n = 0``).
      With n = 1 the SD is NaN and both scale flags are False.
    """
    rows = []
    if len(ratings):
        for (mode, f, level), g in ratings.groupby(["mode", "frequency_hz", "level"], sort=True):
            rec = g[pd.to_numeric(g["rating"], errors="coerce").notna()]
            d = _describe(rec["rating"].to_numpy(dtype=float))
            sd = d["sd_rating"]
            lo, hi = d["mean_rating"] - 2 * sd, d["mean_rating"] + 2 * sd
            a_mean, a_sd = _mean_sd(rec[ACCEL]) if ACCEL in rec else (np.nan, np.nan)
            w_mean, w_sd = _mean_sd(rec[ACCEL_WK]) if ACCEL_WK in rec else (np.nan, np.nan)
            rows.append({
                "mode": mode, "frequency_hz": float(f), "frequency_group": frequency_group(f)[0],
                "level": int(level), "n": d["n"], "n_missing": int(len(g) - len(rec)),
                "mean_rating": d["mean_rating"], "sd_rating": sd, "mean_minus_2sd": lo, "mean_plus_2sd": hi,
                "below_scale": bool(lo < SCALE_LOW) if np.isfinite(lo) else False,
                "above_scale": bool(hi > SCALE_HIGH) if np.isfinite(hi) else False,
                "se_rating": d["se_rating"], "ci95_low": d["ci95_low"], "ci95_high": d["ci95_high"],
                "median_rating": d["median_rating"], "q1_rating": d["q1_rating"], "q3_rating": d["q3_rating"],
                "mean_seat_rms_ms2": a_mean, "sd_seat_rms_ms2": a_sd,
                "mean_seat_wk_rms_ms2": w_mean, "sd_seat_wk_rms_ms2": w_sd, "note": d["note"],
            })
    out = pd.DataFrame(rows, columns=CURVE_COLUMNS)
    return out.astype({"n": "int64", "n_missing": "int64", "level": "int64", "below_scale": bool,
                       "above_scale": bool, "frequency_hz": float})


def interpolate_person(log10_accel: np.ndarray, rating: np.ndarray, targets_log10: np.ndarray) -> np.ndarray:
    """One person's rating at ``targets_log10`` (log10 m/s^2), linear in log10 acceleration.

    Points at the same acceleration are averaged first. A target outside the
    person's measured range ``[min, max]`` gives NaN: no extrapolation.
    """
    x = np.asarray(log10_accel, dtype=float)
    y = np.asarray(rating, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    t = np.asarray(targets_log10, dtype=float)
    if len(x) == 0:
        return np.full(t.shape, np.nan)
    ux, inv = np.unique(x, return_inverse=True)
    uy = np.bincount(inv, weights=y) / np.bincount(inv)
    out = np.interp(t, ux, uy)
    out[(t < ux[0]) | (t > ux[-1])] = np.nan
    return out


def dci_by_frequency(ratings: pd.DataFrame, accels=DCI_ACCELERATIONS, accel: str = ACCEL) -> pd.DataFrame:
    """Mean discomfort rating at fixed seat accelerations, per mode and frequency (thesis Figures 5.29-5.34).

    For each participant, mode and frequency the recorded ratings are
    interpolated linearly against log10 of the achieved seat acceleration
    (``accel``, m/s^2) at each of ``accels`` (m/s^2), within that person's
    measured range only; the mean and SD (ddof 1) are over the persons who
    reach that acceleration (``n_participants``), out of
    ``n_participants_total`` persons with any usable rating at that mode and
    frequency. A row with no contributor is kept with NaN mean.
    """
    targets = np.log10(np.asarray(accels, dtype=float))
    rows = []
    use = usable(ratings, accel)
    if len(use):
        use["_x"] = np.log10(use[accel].to_numpy(dtype=float))
        for (mode, f), g in use.groupby(["mode", "frequency_hz"], sort=True):
            per_person = np.vstack([interpolate_person(p["_x"].to_numpy(), p["rating"].to_numpy(dtype=float), targets)
                                    for _, p in g.groupby("participant", sort=True)])
            for j, a in enumerate(accels):
                v = per_person[:, j]
                v = v[np.isfinite(v)]
                rows.append({"mode": mode, "frequency_hz": float(f), "frequency_group": frequency_group(f)[0],
                             "seat_rms_ms2": float(a), "mean_rating": float(v.mean()) if len(v) else np.nan,
                             "sd_rating": float(v.std(ddof=1)) if len(v) > 1 else np.nan,
                             "n_participants": int(len(v)), "n_participants_total": int(per_person.shape[0])})
    return pd.DataFrame(rows, columns=DCI_COLUMNS).astype({"n_participants": "int64",
                                                          "n_participants_total": "int64"})
