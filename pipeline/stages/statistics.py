"""Stage ``statistics``: ratings.parquet -> the study's discomfort statistics and summary.json.

Reads ``ratings.parquet`` (and ``rejected.parquet`` for the counts), calls the
pure functions of :mod:`pipeline.stats` and writes, atomically and with
provenance (``pipeline.tables``):

==============================  =============================================================
``discomfort_curves.parquet``   per mode, frequency, level: mean, SD, +-2 SD, t-interval, quartiles
``dci_by_frequency.parquet``    mean rating at fixed seat accelerations (thesis Figs 5.29-5.34)
``mixed_effects_fixed.parquet`` fixed effects of the per-frequency and pooled mixed models
``mixed_effects_variance...``   their variance components
``mixed_effects_fits.parquet``  one row of diagnostics per model
``mixed_effects_residuals...``  the pooled models' fitted value and residual of each rating
``mixed_effects_random...``     the pooled models' predicted participant effects, conditional SDs
``power_law.parquet``           Stevens' power law per participant, mode, frequency (+ ``ALL``)
``contours.parquet``            equal-discomfort contours against 1/|W(f)| (ISO 2631-1)
``measure_comparison.parquet``  per mode and angular measure: most sensitive frequency, contour, slope
``ordinal_fixed.parquet``       slopes (logits/decade) of the cumulative-logit mixed models
``ordinal_thresholds.parquet``  their thresholds on the rating scale's steps
``ordinal_fits.parquet``        one row of diagnostics per ordinal model (:mod:`pipeline.stats.ordinal`)
``summary.json``                headline numbers (:mod:`pipeline.stats.summary`)
==============================  =============================================================

Pitch and roll are read against ``[statistics] angular_measure`` (``seat_z``,
``iso_equivalent`` or ``total_value``; see :func:`measure_ratings`); every
table records it in an ``angular_measure`` column.

Settings come from ``[statistics]`` in study.toml. The stage is skipped when
its outputs carry the cache key of the same ratings, rejected rows and
settings. Ratings recorded without a usable seat acceleration are reported
in ``rejected.parquet`` (severity ``reported``: counted in the rating
statistics, left out of everything on log acceleration).

:func:`check` compares a run's summary with an expected one
(``python -m pipeline check --expected FILE``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import ANGULAR_MEASURES, StudyConfig
from pipeline.errors import InputError
from pipeline.stages.common import read_rejected, summary as summary_line, update_rejected
from pipeline.stats.curves import ACCEL, dci_by_frequency, discomfort_curves, usable
from pipeline.stats.mixed import fit_counts, mixed_models
from pipeline.stats.ordinal import ordinal_models
from pipeline.stats.psychophysics import contours, power_law
from pipeline.stats.summary import (compare_summaries, counts_from, most_sensitive, most_sensitive_contour,
                                    read_summary, summary, to_json)
from pipeline.tables import (atomic_write_bytes, cache_key, is_current, provenance, sha256_bytes, sha256_file,
                             write_table)

STAGE = "statistics"
INPUT = "ratings.parquet"
TABLES = ("discomfort_curves", "dci_by_frequency", "mixed_effects_fixed", "mixed_effects_variance",
          "mixed_effects_fits", "mixed_effects_residuals", "mixed_effects_random", "power_law", "contours", "measure_comparison", "ordinal_fixed", "ordinal_thresholds",
          "ordinal_fits")
SUMMARY = "summary.json"


X = "analysis_accel_ms2"  # the acceleration every analysis on log acceleration reads (measure_ratings)
ANGULAR_MODES = ("pitch", "roll")


def accel_column(mode: str, measure: str) -> str:
    """The ratings.parquet column :data:`X` is read from in ``mode`` under ``measure`` (see :func:`measure_ratings`)."""
    return ANGULAR_MEASURES[measure] if mode in ANGULAR_MODES else ACCEL


def measure_ratings(ratings: pd.DataFrame, measure: str) -> pd.DataFrame:
    """``ratings`` with the column :data:`X` (m/s^2): ``seat_rms_ms2`` for heave (and any mode that is not
    a rotation), the ``[statistics] angular_measure`` column for pitch and roll (``config.ANGULAR_MEASURES``:
    ``seat_z`` -> ``seat_rms_ms2``, ``iso_equivalent`` -> ``seat_iso_equivalent_ms2``, ``total_value`` ->
    ``seat_total_value_ms2``; NaN where ratings.parquet lacks the column, e.g. without the We weighting)."""
    out = ratings.copy()
    column = ANGULAR_MEASURES[measure]
    x = pd.to_numeric(out[ACCEL], errors="coerce").to_numpy(dtype=float, copy=True) if len(out) else np.array([])
    if len(out):
        angular = out["mode"].isin(ANGULAR_MODES).to_numpy()
        alt = (pd.to_numeric(out[column], errors="coerce").to_numpy(dtype=float) if column in out.columns
               else np.full(len(out), np.nan))
        x[angular] = alt[angular]
    out[X] = x
    return out


def _analyses(rx: pd.DataFrame, st, jobs, ml_refits: bool = True) -> dict:
    """The analyses on log acceleration of measure-ready ratings ``rx``: dci, mixed models, power law, contours
    (``ml_refits=False``: the mixed models' REML fits only, which is all the comparison reads)."""
    dci = dci_by_frequency(rx, st.dci_accelerations_ms2, accel=X)
    mixed = mixed_models(rx, covariates=st.covariates, min_participants=st.min_participants, jobs=jobs, accel=X,
                         ml_refits=ml_refits)
    power = power_law(rx, accel=X)
    cont = contours(mixed["fixed"], mixed["fits"], rx, levels=st.contour_ratings,
                    reference_hz=st.contour_reference_hz, accel=X)
    return {"dci": dci, "mixed": mixed, "power": power, "contours": cont}


COMPARISON_COLUMNS = ["angular_measure", "mode", "accel_column", "n_ratings_used", "most_sensitive_hz",
                      "most_sensitive_mean_rating", "sensitive_accel_ms2", "contour_most_sensitive_hz",
                      "contour_accel_ms2", "contour_rating", "contour_shape_rms_log10", "pooled_slope",
                      "pooled_slope_ci_low", "pooled_slope_ci_high", "pooled_status"]


def comparison_rows(measure: str, a: dict, rx: pd.DataFrame, st, modes) -> list[dict]:
    """One row per mode of ``modes``: the findings that depend on the measure (``measure_comparison``):
    the most sensitive frequency at ``sensitive_accel_ms2`` (dci_by_frequency), the most sensitive one by
    the contour at rating 3 (or the nearest contour rating) and that contour's shape departure from the
    inverse ISO weighting (log10 RMS), and the pooled slope with its 95 % interval (rating points/decade)."""
    level = min(st.contour_ratings, key=lambda r: abs(r - 3.0))
    fixed, fits = a["mixed"]["fixed"], a["mixed"]["fits"]
    rows = []
    for mode in modes:
        ms = most_sensitive(a["dci"], mode, st.sensitive_accel_ms2)
        mc = most_sensitive_contour(a["contours"], mode, level)
        c = a["contours"]
        shape = c[(c["mode"] == mode) & np.isclose(c["rating_level"], level)]["shape_rms_log10"] if len(c) else []
        slope = fixed[(fixed["mode"] == mode) & (fixed["scope"] == "pooled") & (fixed["term"] == "log10_accel")]
        fit = fits[(fits["mode"] == mode) & (fits["scope"] == "pooled")]
        used = usable(rx[rx["mode"] == mode], X) if len(rx) else rx
        rows.append({
            "angular_measure": measure, "mode": mode,
            "accel_column": accel_column(mode, measure),
            "n_ratings_used": int(len(used)), "most_sensitive_hz": ms["frequency_hz"],
            "most_sensitive_mean_rating": ms["mean_rating"], "sensitive_accel_ms2": st.sensitive_accel_ms2,
            "contour_most_sensitive_hz": mc["frequency_hz"], "contour_accel_ms2": mc["seat_rms_ms2"],
            "contour_rating": float(level),
            "contour_shape_rms_log10": float(shape.iloc[0]) if len(shape) else np.nan,
            "pooled_slope": float(slope["estimate"].iloc[0]) if len(slope) else np.nan,
            "pooled_slope_ci_low": float(slope["ci_low"].iloc[0]) if len(slope) else np.nan,
            "pooled_slope_ci_high": float(slope["ci_high"].iloc[0]) if len(slope) else np.nan,
            "pooled_status": str(fit["status"].iloc[0]) if len(fit) else "no model",
        })
    return rows


def ordinal_pooled_slope(ordinal: dict, mode: str) -> dict:
    """The pooled cumulative-logit model's slope of one mode for summary.json (logits per decade)."""
    fx, fits = ordinal["fixed"], ordinal["fits"]
    row = fx[(fx["mode"] == mode) & (fx["scope"] == "pooled") & (fx["term"] == "log10_accel")]
    fit = fits[(fits["mode"] == mode) & (fits["scope"] == "pooled")]
    out = {k: (float(row[k].iloc[0]) if len(row) else None) for k in ("estimate", "std_error", "ci_low", "ci_high")}
    out.update(status=str(fit["status"].iloc[0]) if len(fit) else "no model",
               re_structure=str(fit["re_structure"].iloc[0]) if len(fit) else "",
               unit="logits per decade of seat acceleration")
    return out


def compute(ratings: pd.DataFrame, rejected: pd.DataFrame | None, config: StudyConfig, jobs: int | None = 1) -> dict:
    """Every table (DataFrames keyed as :data:`TABLES`), the summary dict ``"summary"`` and the ``"reported"``
    rows of :func:`unusable_rows`; no I/O.

    The analyses on log acceleration read pitch and roll against ``[statistics] angular_measure``
    (:func:`measure_ratings`); ``measure_comparison`` repeats them for pitch and roll under every
    other measure, so that a reader sees how much the findings depend on the choice (heave is the
    same under all). Every table records the measure in an ``angular_measure`` column.
    ``jobs``: processes for the mixed models (None: every core); the results do not depend on it.
    """
    st = config.statistics
    measure = st.angular_measure
    rx = measure_ratings(ratings, measure)
    curves = discomfort_curves(ratings)
    a = _analyses(rx, st, jobs)
    mixed = a["mixed"]
    summ = summary(curves, mixed["fixed"], mixed["variance"], mixed["fits"], counts_from(ratings, rejected),
                   dci=a["dci"], contours=a["contours"], power=a["power"], sensitive_accel_ms2=st.sensitive_accel_ms2)
    summ["angular_measure"] = measure
    ordinal = ordinal_models(rx, min_participants=st.min_participants, n_quad=st.ordinal_quadrature_points,
                             accel=X, jobs=jobs)
    for mode, block in summ["modes"].items():
        block["ordinal_pooled_slope"] = ordinal_pooled_slope(ordinal, mode)
    modes = sorted(ratings["mode"].unique()) if len(ratings) else []
    compared = comparison_rows(measure, a, rx, st, modes)
    angular = ratings[ratings["mode"].isin(ANGULAR_MODES)] if len(ratings) else ratings
    for other in ANGULAR_MEASURES:
        if other == measure or not len(angular):
            continue
        ro = measure_ratings(angular, other)
        compared += comparison_rows(other, _analyses(ro, st, jobs, ml_refits=False), ro, st,
                                    sorted(angular["mode"].unique()))
    tables = {"discomfort_curves": curves, "dci_by_frequency": a["dci"], "mixed_effects_fixed": mixed["fixed"],
              "mixed_effects_variance": mixed["variance"], "mixed_effects_fits": mixed["fits"],
              "mixed_effects_residuals": mixed["residuals"], "mixed_effects_random": mixed["random"],
              "power_law": a["power"], "contours": a["contours"],
              "measure_comparison": pd.DataFrame(compared, columns=COMPARISON_COLUMNS),
              "ordinal_fixed": ordinal["fixed"], "ordinal_thresholds": ordinal["thresholds"],
              "ordinal_fits": ordinal["fits"]}
    for name, table in tables.items():
        if "angular_measure" not in table.columns:
            tables[name] = table.assign(angular_measure=measure)
    return {**tables, "summary": summ, "reported": unusable_rows(rx, measure)}


def unusable_rows(rx: pd.DataFrame, measure: str) -> list[dict]:
    """``reported`` rows for recorded ratings whose run has no positive seat acceleration under ``measure``
    (``rx``: ratings prepared by :func:`measure_ratings` for that measure)."""
    if not len(rx):
        return []
    a = pd.to_numeric(rx[X], errors="coerce")
    bad = rx[pd.to_numeric(rx["rating"], errors="coerce").notna() & ~(np.isfinite(a) & (a > 0))]
    return [{"source": str(r.get("source_file", "")), "location": f"row {r['source_row']}" if "source_row" in r else "",
             "stage": STAGE, "severity": "reported",
             "reason": f"rating of {r['trial_id']} has no usable seat acceleration ({accel_column(r['mode'], measure)} = {r[X]}): "
                       "counted in the rating statistics, left out of the models, interpolation and power law"}
            for _, r in bad.iterrows()]


def _rejected_others(out_dir: Path) -> pd.DataFrame:
    rej = read_rejected(out_dir)
    return rej[rej["stage"] != STAGE].reset_index(drop=True)


def _summary_current(path: Path, key: str) -> bool:
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("provenance", {}).get("cache_key") == key
    except (OSError, ValueError, AttributeError):
        return False


def run(out_dir: Path, config: StudyConfig, *, force: bool = False, jobs: int | None = None) -> dict:
    """Compute and write every statistics table and ``summary.json`` in ``out_dir``; one summary line.

    ``jobs``: worker processes for the mixed models (default: every core; the
    tables do not depend on it, so it is not part of the cache key).
    """
    out_dir = Path(out_dir)
    src = out_dir / INPUT
    if not src.exists():
        raise InputError(str(src), "", "not found: run `python -m pipeline ratings` first")
    ratings = pd.read_parquet(src)
    rejected = _rejected_others(out_dir)
    rej_digest = sha256_bytes(rejected.sort_values(list(rejected.columns), kind="stable")
                              .to_csv(index=False).encode()) if len(rejected) else sha256_bytes(b"")
    params = {"statistics": config.as_dict()["statistics"], "rejected_sha256": rej_digest}
    sources = [{"path": INPUT, "sha256": sha256_file(src)}]
    key = cache_key(STAGE, params, sources)
    outputs = [out_dir / f"{t}.parquet" for t in TABLES]
    if not force and is_current(outputs, key) and _summary_current(out_dir / SUMMARY, key):
        summary_line(STAGE, ratings=len(ratings), status="up to date, not recomputed")
        return {"skipped": True}

    res = compute(ratings, rejected, config, jobs=jobs)
    reported = res["reported"]
    update_rejected(out_dir, STAGE, reported)  # first: the tables' cache keys make the stage current
    for t in TABLES:
        write_table(res[t], out_dir / f"{t}.parquet", provenance(STAGE, t, sources, params))
    summ = dict(res["summary"])
    summ["provenance"] = provenance(STAGE, "summary", sources, params)
    atomic_write_bytes(out_dir / SUMMARY, to_json(summ))

    fc, oc = fit_counts(res["mixed_effects_fits"]), fit_counts(res["ordinal_fits"])
    summary_line(STAGE, ratings_read=len(ratings),
                 participants=int(ratings["participant"].nunique()) if len(ratings) else 0,
                 not_recorded=int(pd.to_numeric(ratings["rating"], errors="coerce").isna().sum()) if len(ratings) else 0,
                 models_fitted=fc["fitted"], not_converged=fc["not_converged"], on_boundary=fc["on_boundary"],
                 models_not_fitted=f"{fc['not_fitted']} ({fc['why_not_fitted']})" if fc["not_fitted"] else 0,
                 ordinal_models_fitted=oc["fitted"], ordinal_not_converged=oc["not_converged"],
                 ordinal_not_fitted=f"{oc['not_fitted']} ({oc['why_not_fitted']})" if oc["not_fitted"] else 0,
                 angular_measure=config.statistics.angular_measure, reported=len(reported), tables_written=" ".join([*(f"{t}.parquet" for t in TABLES), SUMMARY]))
    return {"tables": len(TABLES) + 1, "models": len(res["mixed_effects_fits"]), "fitted": fc["fitted"],
            "reported": len(reported)}


def check(summary_path: str | Path, expected_path: str | Path, tolerances=None) -> int:
    """Compare ``summary_path`` with ``expected_path``: 0 if equal within tolerances, 1 otherwise.

    Prints each difference on its own line, then one verdict line.
    """
    actual, expected = read_summary(summary_path), read_summary(expected_path)
    diffs = compare_summaries(actual, expected, tolerances)
    for d in diffs:
        print(d)
    if diffs:
        print(f"check: {len(diffs)} difference(s) between {summary_path} and {expected_path}")
        return 1
    print(f"check: {summary_path} matches {expected_path}")
    return 0
