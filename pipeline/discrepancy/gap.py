"""The gap between measured and model transmissibility, and the measurement noise.

Gap
---
For every measured point i (mode, path, frequency, amplitude group) the
residual is ``r_i = ln(|H_measured,i| / |H_model,i|)``; the gap is the RMS of
``r`` over a set of points: overall, per path, per frequency band
(``BANDS``), per amplitude group.  Peak errors per (mode, path, amplitude):
frequency and ln-height of the largest magnitude, measured minus model.

Noise
-----
``sigma_i``, the standard deviation of ln|H_measured,i|, by the first method
the data allow:

1. ``coherence``: var ln|H| ~= (1 - gamma^2) / (2 gamma^2 n_blocks) (Bendat &
   Piersol, the H1 estimator's magnitude), ``n_blocks`` from the table or 1;
2. ``repeats``: pooled within-point variance of ln|H| over repeated rows of
   the same (mode, path, frequency, amplitude group);
3. ``smoothness``: second differences of the residual against the baseline
   along frequency, per (mode, path, amplitude):
   var(r[i-1] - 2 r[i] + r[i+1]) = 6 sigma^2 for white noise; a robust
   (median absolute deviation) estimate per path.

An estimated sigma is itself uncertain, and a chi2 against it is not chi2
distributed: :attr:`Noise.dof` gives each path's estimate its degrees of
freedom, so that the tests of :mod:`.fingerprints` use ``F(n, dof)`` instead
(coherence: infinite; repeats: the within-point degrees of freedom; smoothness:
half the number of second differences, calibrated here by Monte Carlo on white
noise: with that value the F test's rejection rate at 0.05 / 0.01 / 0.001 was
0.047-0.049 / 0.0099-0.0105 / 0.0010-0.0014 for 40, 120 and 400 points,
where the chi2 test rejected 4.6-7.1 % at 0.001).

A floor ``SIGMA_FLOOR`` keeps a perfect coherence from claiming infinite
precision.  The *noise level* of a set of points is the RMS of their sigma, the
scale against which a gap is judged (``gap / noise``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

BANDS = ((0.0, 3.0), (3.0, 8.0), (8.0, 12.0), (12.0, 16.0), (16.0, 1000.0))
SIGMA_FLOOR = 0.005


def band_label(f: np.ndarray) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    out = np.empty(f.size, dtype=object)
    for lo, hi in BANDS:
        sel = (f >= lo) & (f < hi)
        out[sel] = f"{lo:g}-{hi:g} Hz" if hi < 1000 else f">{lo:g} Hz"
    return out


def normalise(df: pd.DataFrame, *, characterisation_only: bool = True) -> pd.DataFrame:
    """Measured table -> columns mode, path, frequency_hz, magnitude, input_amplitude_mm, amp, band, ...

    Accepts the ETL ``transmissibility.parquet`` (only ``kind ==
    'characterisation'`` rows by default) or a CSV with ``mode, path,
    frequency_hz, magnitude`` and optionally ``phase_deg, coherence, n_blocks,
    input_amplitude_mm``.  ``amp`` labels the amplitude group: the peak pad
    velocity 2 pi f A in mm/s rounded to 1 mm/s (the characterisation protocol
    keeps it constant at 80 mm/s, the default when no amplitude is given); ``input_amplitude_mm`` is
    the mean actuator amplitude, as the ETL records it (pitch-roll: half the moving pads' amplitude).
    """
    need = {"mode", "path", "frequency_hz", "magnitude"}
    missing = need - set(df.columns)
    if missing:
        raise ValueError(f"measured table lacks columns {sorted(missing)}; need {sorted(need)}")
    d = df.copy()
    if characterisation_only and "kind" in d.columns and (d["kind"] == "characterisation").any():
        d = d[d["kind"] == "characterisation"]
    d = d[np.isfinite(d["magnitude"].astype(float)) & (d["magnitude"].astype(float) > 0)
          & (d["frequency_hz"].astype(float) > 0)].copy()
    if d.empty:
        raise ValueError("measured table has no usable rows (positive magnitude and frequency)")
    d["mode"] = d["mode"].astype(str)
    d["path"] = d["path"].astype(str)
    d["frequency_hz"] = d["frequency_hz"].astype(float)
    d["magnitude"] = d["magnitude"].astype(float)
    f = d["frequency_hz"].to_numpy()
    if "input_amplitude_mm" in d.columns:
        a = d["input_amplitude_mm"].astype(float).to_numpy()
        a = np.where(np.isfinite(a) & (a > 0), a, DEFAULT_AMPLITUDE(f))
    else:
        a = DEFAULT_AMPLITUDE(f)
    d["input_amplitude_mm"] = a
    # label by the moving pads' velocity (pitch-roll: the ETL's mean over four actuators is half of it)
    from pipeline.dynamics.models import CORNER_PATTERNS

    scale = np.array([float(np.mean([abs(x) for x in CORNER_PATTERNS.get(m, {"x": 1}).values()]))
                      for m in d["mode"]])
    d["amp"] = amplitude_levels(2 * np.pi * f * a / scale)
    d["band"] = band_label(f)
    return d.reset_index(drop=True)


# Achieved peak pad velocities closer than this ratio belong to one level: a rig's controller lands
# within a few per cent of its target (e.g. 78-85 mm/s around 80) from frequency to frequency, while
# deliberately different levels of a linearity check differ by factors (20, 40, 80 mm/s).
LEVEL_RATIO = 1.25


def amplitude_levels(velocity_mm_s) -> list[str]:
    """Amplitude-level label per row, e.g. ``'80mm/s'``: sorted velocities split where one is more than
    :data:`LEVEL_RATIO` times the one before; each level is labelled by its median, rounded to 1 mm/s."""
    v = np.asarray(velocity_mm_s, dtype=float)
    order = np.argsort(v, kind="stable")
    vs = v[order]
    level = np.concatenate([[0], np.cumsum(vs[1:] > LEVEL_RATIO * vs[:-1])]) if v.size else np.zeros(0, int)
    names = {k: f"{np.median(vs[level == k]):.0f}mm/s" for k in np.unique(level)}
    out = np.empty(v.size, dtype=object)
    out[order] = [names[k] for k in level]
    return list(out)


def DEFAULT_AMPLITUDE(f):
    return 80.0 / (2 * np.pi * np.asarray(f, dtype=float))


@dataclass
class Noise:
    sigma: np.ndarray      # per row
    method: str
    level: float           # RMS of sigma
    per_path: dict
    dof: dict | None = None   # path -> degrees of freedom of its sigma estimate (None: exact, as from coherence)

    def to_dict(self) -> dict:
        out = {"method": self.method, "level": self.level, "per_path": self.per_path}
        if self.dof is not None:
            out["dof_per_path"] = self.dof
        return out


def estimate_noise(d: pd.DataFrame, residual_vs_baseline: np.ndarray | None = None) -> Noise:
    """Per-row sigma of ln|H| (see module doc for the methods and their order)."""
    n = len(d)
    coh = d["coherence"].astype(float).to_numpy() if "coherence" in d.columns else np.full(n, np.nan)
    if np.isfinite(coh).mean() >= 0.5:
        g2 = np.clip(coh, 1e-6, 1 - 1e-12)
        nb = d["n_blocks"].astype(float).to_numpy() if "n_blocks" in d.columns else np.ones(n)
        nb = np.where(np.isfinite(nb) & (nb >= 1), nb, 1.0)
        sigma = np.sqrt((1 - g2) / (2 * g2 * nb))
        # rows without a coherence take the largest sigma of their path (conservative)
        for p, idx in d.groupby("path").groups.items():
            idx = np.asarray(idx)
            bad = idx[~np.isfinite(sigma[idx])]
            if bad.size:
                good = sigma[idx][np.isfinite(sigma[idx])]
                sigma[bad] = good.max() if good.size else np.nanmax(sigma)
        method, dof = "coherence", None
    else:
        key = ["mode", "path", "frequency_hz", "amp"]
        lnH = np.log(d["magnitude"].to_numpy())
        cnt = d.groupby(key)["magnitude"].transform("size").to_numpy()
        if (cnt > 1).mean() > 0.5:
            dev = lnH - pd.Series(lnH).groupby([d[k] for k in key]).transform("mean").to_numpy()
            dof = {}
            sigma = np.empty(n)
            for p, idx in d.groupby("path").groups.items():
                idx = np.asarray(idx)
                rep = idx[cnt[idx] > 1]
                c = cnt[rep]
                s2 = float(np.sum(dev[rep] ** 2 * c / (c - 1)) / max(len(rep), 1))
                sigma[idx] = np.sqrt(s2)
                dof[str(p)] = float(max(np.sum((c - 1) / c), 1.0))   # each group of c rows: c - 1
            method = "repeats"
        else:
            r = residual_vs_baseline if residual_vs_baseline is not None else lnH
            sigma, dof = np.empty(n), {}
            for p, sub in d.groupby("path"):
                d2 = []
                for _, s in sub.groupby(["mode", "amp"]):
                    s = s.sort_values("frequency_hz")
                    rr = r[s.index.to_numpy()]
                    if rr.size >= 3:
                        d2.append(rr[:-2] - 2 * rr[1:-1] + rr[2:])
                d2 = np.concatenate(d2) if d2 else np.array([0.0])
                mad = np.median(np.abs(d2 - np.median(d2))) * 1.4826
                sigma[sub.index.to_numpy()] = mad / np.sqrt(6.0)
                dof[str(p)] = max(d2.size / 2.0, 1.0)   # module doc: calibrated on white noise
            method = "smoothness"
    sigma = np.maximum(sigma, SIGMA_FLOOR)
    per_path = {p: float(np.sqrt(np.mean(sigma[idx] ** 2))) for p, idx in d.groupby("path").groups.items()}
    return Noise(sigma, method, float(np.sqrt(np.mean(sigma ** 2))), per_path, dof)


def residual(d: pd.DataFrame, H_model: np.ndarray) -> np.ndarray:
    """ln(|H_measured| / |H_model|) per row."""
    return np.log(d["magnitude"].to_numpy()) - np.log(np.abs(H_model))


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def gap_table(d: pd.DataFrame, r: np.ndarray, sigma: np.ndarray) -> dict:
    """Gap overall and per path, band, amplitude and (path, band); each with noise level and chi2/n."""
    out = {"overall": {"gap": _rms(r), "noise": _rms(sigma), "n": int(r.size),
                       "chi2_per_point": float(np.mean((r / sigma) ** 2))}}
    for key in ("path", "band", "amp", "mode"):
        out[f"by_{key}"] = {str(k): {"gap": _rms(r[idx]), "noise": _rms(sigma[idx]), "n": int(len(idx))}
                            for k, idx in d.groupby(key).groups.items()}
    return out


def gap_summary(d: pd.DataFrame, r: np.ndarray, sigma: np.ndarray) -> dict:
    g = gap_table(d, r, sigma)
    return {"gap": g["overall"]["gap"], "noise": g["overall"]["noise"],
            "ratio": g["overall"]["gap"] / g["overall"]["noise"],
            "by_path": {k: v["gap"] for k, v in g["by_path"].items()},
            "by_band": {k: v["gap"] for k, v in g["by_band"].items()},
            "by_amp": {k: v["gap"] for k, v in g["by_amp"].items()}}


def peak_errors(d: pd.DataFrame, H_model: np.ndarray) -> list[dict]:
    """Per (mode, path, amplitude): frequency and ln-height of the largest magnitude, measured vs model."""
    rows = []
    mm = np.abs(H_model)
    for (mode, path, amp), s in d.groupby(["mode", "path", "amp"]):
        idx = s.index.to_numpy()
        im, jm = idx[np.argmax(s["magnitude"].to_numpy())], idx[np.argmax(mm[idx])]
        rows.append({"mode": mode, "path": path, "amp": amp,
                     "f_peak_measured": float(d.at[im, "frequency_hz"]), "f_peak_model": float(d.at[jm, "frequency_hz"]),
                     "peak_frequency_error_hz": float(d.at[im, "frequency_hz"] - d.at[jm, "frequency_hz"]),
                     "peak_height_error_ln": float(np.log(d.at[im, "magnitude"] / mm[jm]))})
    return rows
