"""The study's headline numbers (``summary.json``) and their comparison with an expected summary.

:func:`summary` gathers, per mode:

- ``most_sensitive``: the frequency with the **highest mean rating at the
  fixed seat acceleration** ``sensitive_accel_ms2`` (default 0.4 m/s^2, a
  level every mode's design reaches: heave 0.1-1.0, pitch and roll
  0.1-0.63 m/s^2), read from ``dci_by_frequency`` (thesis Figures 5.29-5.34:
  each person interpolated within their own range, no extrapolation); ties
  go to the lower frequency. ``most_sensitive_contour`` is the cross-check:
  the frequency whose rating-3 equal-discomfort contour needs the lowest
  acceleration (``contours``).
- ``contour_vs_iso``: how that rating-3 contour departs from the inverse ISO
  2631-1 weighting (both normalised at the reference frequency): its shape RMS
  and the frequency of the largest departure with its log10 ratio
  (``contours.departure_log10``; > 0: the contour needs more acceleration than
  the weighting says, people are less sensitive there).
- ``stevens_exponent``: the power-law exponent n (``power_law``, thesis Eq.
  5.1) per person averaged over frequencies, its mean, SD, min and max over
  people.
- ``mean_rating_by_level``: the mean of every recorded rating at each level,
  over frequencies and participants, with its count;
- ``pooled_slope``: the pooled mixed model's ``log10_accel`` term (the mean
  over frequencies of the slope, rating points per decade of seat RMS) with
  its Wald 95 % interval and the fit's diagnostics; ``slope_by_frequency``
  the per-frequency models' slopes;
- ``variance_components``: the pooled model's variances (rating^2; the slope
  variance in rating^2 per decade^2), the intercept-slope covariance;
- ``counts``: participants, ratings, recorded, missing, frequencies.

and, for the study, ``counts`` (participants, ratings, recorded, missing and
the ``rejected.parquet`` rows: ``rejected`` not used, ``reported`` used but
flagged). Missing numbers are ``null``; keys of frequencies and levels are
strings (``"2"``, ``"1.75"``).

:func:`compare_summaries` compares two such dicts: strings, booleans and
integers exactly (counts must match), floats within a tolerance, by default
relative 1e-6 or absolute 1e-9 (whichever is looser): a committed expected
summary is reproduced by the same code and data up to floating-point noise,
so any real change in the results is seen and has to be accepted on purpose.
Per-key tolerances: a mapping from a dotted key pattern (``fnmatch``, e.g.
``"modes.*.pooled_slope.*"``) to ``{"rel": r, "abs": a}`` or a number (an
absolute tolerance); the first matching pattern wins. An expected file may
state its own under the top-level key ``"tolerances"`` (used after those
passed in). Top-level ``"provenance"`` and ``"tolerances"`` are not compared.
"""

from __future__ import annotations

import fnmatch
import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

SCHEMA = "pipeline.stats.summary/1"
DEFAULT_TOLERANCE = {"rel": 1e-6, "abs": 1e-9}
NOT_COMPARED = ("provenance", "tolerances")


def _num(v) -> float | None:
    """A JSON-safe float: NaN and infinities become None."""
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _key(f: float) -> str:
    return f"{float(f):g}"


def counts_from(ratings: pd.DataFrame, rejected: pd.DataFrame | None = None) -> dict:
    """Counts for :func:`summary`: ``{"overall": {...}, "modes": {mode: {...}}}``."""
    def block(r: pd.DataFrame) -> dict:
        rec = pd.to_numeric(r["rating"], errors="coerce").notna() if len(r) else pd.Series([], dtype=bool)
        return {"participants": int(r["participant"].nunique()) if len(r) else 0, "ratings": int(len(r)),
                "recorded": int(rec.sum()), "missing": int((~rec).sum()),
                "frequencies": int(r["frequency_hz"].nunique()) if len(r) else 0}
    overall = block(ratings)
    overall.pop("frequencies")
    rej = rejected if rejected is not None else pd.DataFrame(columns=["stage", "severity"])
    overall["rejected"] = int((rej["severity"] == "rejected").sum()) if len(rej) else 0
    overall["reported"] = int((rej["severity"] == "reported").sum()) if len(rej) else 0
    by_stage = {}
    if len(rej):
        for (stage, sev), n in rej.groupby(["stage", "severity"]).size().items():
            by_stage.setdefault(str(stage), {})[str(sev)] = int(n)
    overall["rejected_by_stage"] = by_stage
    modes = {m: block(ratings[ratings["mode"] == m]) for m in sorted(ratings["mode"].unique())} if len(ratings) else {}
    return {"overall": overall, "modes": modes}


def most_sensitive(dci: pd.DataFrame | None, mode: str, accel: float) -> dict:
    out = {"frequency_hz": None, "mean_rating": None, "n_participants": 0, "seat_rms_ms2": float(accel),
           "definition": f"highest mean rating at {accel:g} m/s^2 seat RMS (dci_by_frequency)"}
    if dci is None or not len(dci):
        return out
    d = dci[(dci["mode"] == mode) & np.isclose(dci["seat_rms_ms2"], accel) & dci["mean_rating"].notna()]
    if not len(d):
        return out
    d = d.sort_values(["mean_rating", "frequency_hz"], ascending=[False, True], kind="stable")
    top = d.iloc[0]
    out.update(frequency_hz=float(top["frequency_hz"]), mean_rating=_num(top["mean_rating"]),
               n_participants=int(top["n_participants"]))
    return out


def most_sensitive_contour(contours: pd.DataFrame | None, mode: str, level: float = 3.0) -> dict:
    out = {"frequency_hz": None, "seat_rms_ms2": None, "rating_level": level,
           "definition": f"lowest seat RMS giving mean rating {level:g} (contours)"}
    if contours is None or not len(contours):
        return out
    c = contours[(contours["mode"] == mode) & np.isclose(contours["rating_level"], level)
                 & contours["seat_rms_ms2"].notna()]
    if not len(c):
        return out
    c = c.sort_values(["seat_rms_ms2", "frequency_hz"], kind="stable")
    out.update(frequency_hz=float(c.iloc[0]["frequency_hz"]), seat_rms_ms2=_num(c.iloc[0]["seat_rms_ms2"]))
    return out


def stevens_exponent(power: pd.DataFrame | None, mode: str) -> dict:
    """Stevens' exponent of a mode over people (power_law): each person's exponent n (log10 rating on
    log10 seat RMS, thesis Eq. 5.1) averaged over their frequencies, then the mean, SD (ddof 1), lowest
    and highest over people."""
    out = {"definition": "per person the mean over frequencies of the power-law exponent n (power_law); "
                         "mean, SD (ddof 1), min and max over people", "mean": None, "sd": None, "min": None,
           "max": None, "n_participants": 0}
    if power is None or not len(power):
        return out
    p = power[(power["mode"] == mode) & (power["participant"] != "ALL")]
    per_person = p.groupby("participant")["exponent_n"].mean().dropna()
    if not len(per_person):
        return out
    out.update(mean=_num(per_person.mean()), sd=_num(per_person.std(ddof=1)) if len(per_person) > 1 else None,
               min=_num(per_person.min()), max=_num(per_person.max()), n_participants=int(len(per_person)))
    return out


def contour_vs_iso(contours: pd.DataFrame | None, mode: str, level: float = 3.0) -> dict:
    """How the mode's equal-discomfort contour at ``level`` departs from the inverse ISO 2631-1 weighting
    (contours): its shape RMS (log10) and the frequency where the departure is largest."""
    out = {"definition": f"contour of mean rating {level:g} against the inverse ISO weighting, both normalised "
                         "at the reference frequency (contours: departure_log10 = log10 of their ratio)",
           "rating_level": level, "iso_weighting": None, "reference_hz": None, "shape_rms_log10": None,
           "largest_departure_hz": None, "largest_departure_log10": None}
    if contours is None or not len(contours) or "departure_log10" not in contours:
        return out
    c = contours[(contours["mode"] == mode) & (contours["rating_level"] == level)]
    d = c.dropna(subset=["departure_log10"])
    if not len(c):
        return out
    out.update(iso_weighting=str(c["iso_weighting"].iloc[0]), reference_hz=_num(c["reference_hz"].iloc[0]),
               shape_rms_log10=_num(c["shape_rms_log10"].iloc[0]))
    if len(d):
        row = d.loc[d["departure_log10"].abs().idxmax()]
        out.update(largest_departure_hz=_num(row["frequency_hz"]), largest_departure_log10=_num(row["departure_log10"]))
    return out


def summary(curves: pd.DataFrame, fixed: pd.DataFrame, variance: pd.DataFrame, fits: pd.DataFrame,
            counts: Mapping, *, dci: pd.DataFrame | None = None, contours: pd.DataFrame | None = None,
            power: pd.DataFrame | None = None, sensitive_accel_ms2: float = 0.4) -> dict:
    """The headline numbers per mode (see the module notes); JSON-serialisable."""
    modes = sorted(set(curves["mode"]) | set(fits["mode"])) if len(curves) or len(fits) else []
    out: dict[str, Any] = {"schema": SCHEMA, "counts": dict(counts.get("overall", {})), "modes": {}}
    for mode in modes:
        cm = curves[curves["mode"] == mode]
        by_level = {}
        for level, g in cm.groupby("level", sort=True):
            n = int(g["n"].sum())
            total = float((g["mean_rating"].fillna(0) * g["n"]).sum())
            by_level[str(int(level))] = {"mean": _num(total / n) if n else None, "n": n}
        pooled_fixed = fixed[(fixed["mode"] == mode) & (fixed["scope"] == "pooled")]
        slope = pooled_fixed[pooled_fixed["term"] == "log10_accel"]
        pooled_fit = fits[(fits["mode"] == mode) & (fits["scope"] == "pooled")]
        fit = pooled_fit.iloc[0] if len(pooled_fit) else None
        ps = {"estimate": None, "std_error": None, "ci_low": None, "ci_high": None}
        if len(slope):
            s = slope.iloc[0]
            ps = {k: _num(s[k]) for k in ("estimate", "std_error", "ci_low", "ci_high")}
        if fit is not None:
            ps.update(status=str(fit["status"]), converged=bool(fit["converged"]), boundary=bool(fit["boundary"]),
                      re_structure=str(fit["re_structure"]), optimiser=str(fit["optimiser"]),
                      n_obs=int(fit["n_obs"]), n_groups=int(fit["n_groups"]),
                      log10_accel_centre=_num(fit["log10_accel_centre"]))
        pf = fixed[(fixed["mode"] == mode) & (fixed["scope"] == "per_frequency") & (fixed["term"] == "log10_accel")]
        slopes = {_key(f): _num(e) for f, e in zip(pf["frequency_hz"], pf["estimate"])}
        var = variance[(variance["mode"] == mode) & (variance["scope"] == "pooled")]
        comps = {str(c): _num(v) for c, v in zip(var["component"], var["variance"])}
        out["modes"][mode] = {
            "counts": dict(counts.get("modes", {}).get(mode, {})),
            "most_sensitive": most_sensitive(dci, mode, sensitive_accel_ms2),
            "most_sensitive_contour": most_sensitive_contour(contours, mode),
            "contour_vs_iso": contour_vs_iso(contours, mode),
            "stevens_exponent": stevens_exponent(power, mode),
            "mean_rating_by_level": by_level,
            "pooled_slope": ps,
            "slope_by_frequency": slopes,
            "variance_components": comps,
        }
    return out


def to_json(summary_dict: Mapping) -> bytes:
    """Deterministic, strict JSON bytes (sorted keys; NaN and infinities written as null)."""
    return (json.dumps(_clean(summary_dict), indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def _clean(obj):
    """A copy of ``obj`` with plain Python types only and non-finite floats as None."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    return obj


def _tolerance_for(path: str, tolerances: list[tuple[str, Any]]) -> dict:
    for pattern, tol in tolerances:
        if fnmatch.fnmatchcase(path, pattern):
            if isinstance(tol, Mapping):
                return {"rel": float(tol.get("rel", 0.0)), "abs": float(tol.get("abs", 0.0))}
            return {"rel": 0.0, "abs": float(tol)}
    return DEFAULT_TOLERANCE


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _compare(a, e, path: str, tols, out: list[str]) -> None:
    where = path or "(top level)"
    if isinstance(e, Mapping) and isinstance(a, Mapping):
        for k in e:
            if not path and k in NOT_COMPARED:
                continue
            sub = f"{path}.{k}" if path else str(k)
            if k not in a:
                out.append(f"{sub}: missing (expected {e[k]!r})")
            else:
                _compare(a[k], e[k], sub, tols, out)
        for k in a:
            if k not in e and not (not path and k in NOT_COMPARED):
                sub = f"{path}.{k}" if path else str(k)
                out.append(f"{sub}: not in the expected summary (got {a[k]!r})")
        return
    if isinstance(e, list) and isinstance(a, list):
        if len(a) != len(e):
            out.append(f"{where}: expected {len(e)} items, got {len(a)}")
            return
        for i, (x, y) in enumerate(zip(a, e)):
            _compare(x, y, f"{path}[{i}]", tols, out)
        return
    if _is_number(e) and _is_number(a):
        if isinstance(e, int) and isinstance(a, int):
            if a != e:
                out.append(f"{where}: expected {e}, got {a} (counts and integers must match exactly)")
            return
        tol = _tolerance_for(where, tols)
        if not math.isclose(float(a), float(e), rel_tol=tol["rel"], abs_tol=tol["abs"]):
            out.append(f"{where}: expected {e!r}, got {a!r} (difference {float(a) - float(e):.3g}; "
                       f"tolerance rel {tol['rel']:g}, abs {tol['abs']:g})")
        return
    if type(a) is not type(e) and not (a is None or e is None):
        out.append(f"{where}: expected {type(e).__name__} {e!r}, got {type(a).__name__} {a!r}")
        return
    if a != e:
        out.append(f"{where}: expected {e!r}, got {a!r}")


def compare_summaries(actual: Mapping, expected: Mapping, tolerances: Mapping | None = None) -> list[str]:
    """Differences between two summaries, one message per differing key (empty list: equal).

    See the module notes for the tolerances. Each message starts with the
    dotted key (e.g. ``modes.heave.pooled_slope.estimate``).
    """
    tols = list((tolerances or {}).items()) + list((expected.get("tolerances") or {}).items())
    out: list[str] = []
    _compare(actual, expected, "", tols, out)
    return out


def read_summary(path: str | Path) -> dict:
    """A summary JSON file (``InputError`` naming the file if it is not valid JSON)."""
    from pipeline.errors import InputError
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(str(path), "", f"not valid JSON: {err}") from None
