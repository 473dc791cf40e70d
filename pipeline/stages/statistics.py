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
``power_law.parquet``           Stevens' power law per participant, mode, frequency (+ ``ALL``)
``contours.parquet``            equal-discomfort contours against 1/|W(f)| (ISO 2631-1)
``summary.json``                headline numbers (:mod:`pipeline.stats.summary`)
==============================  =============================================================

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

from pipeline.config import StudyConfig
from pipeline.errors import InputError
from pipeline.stages.common import read_rejected, summary as summary_line, update_rejected
from pipeline.stats.curves import ACCEL, dci_by_frequency, discomfort_curves
from pipeline.stats.mixed import fit_counts, mixed_models
from pipeline.stats.psychophysics import contours, power_law
from pipeline.stats.summary import compare_summaries, counts_from, read_summary, summary, to_json
from pipeline.tables import (atomic_write_bytes, cache_key, is_current, provenance, sha256_bytes, sha256_file,
                             write_table)

STAGE = "statistics"
INPUT = "ratings.parquet"
TABLES = ("discomfort_curves", "dci_by_frequency", "mixed_effects_fixed", "mixed_effects_variance",
          "mixed_effects_fits", "power_law", "contours")
SUMMARY = "summary.json"


def compute(ratings: pd.DataFrame, rejected: pd.DataFrame | None, config: StudyConfig, jobs: int | None = 1) -> dict:
    """Every table (DataFrames keyed as :data:`TABLES`) and the summary dict ``"summary"``; no I/O.

    ``jobs``: processes for the mixed models (None: every core); the results do not depend on it.
    """
    st = config.statistics
    curves = discomfort_curves(ratings)
    dci = dci_by_frequency(ratings, st.dci_accelerations_ms2)
    mixed = mixed_models(ratings, covariates=st.covariates, min_participants=st.min_participants, jobs=jobs)
    power = power_law(ratings)
    cont = contours(mixed["fixed"], mixed["fits"], ratings, levels=st.contour_ratings,
                    reference_hz=st.contour_reference_hz)
    summ = summary(curves, mixed["fixed"], mixed["variance"], mixed["fits"], counts_from(ratings, rejected),
                   dci=dci, contours=cont, sensitive_accel_ms2=st.sensitive_accel_ms2)
    return {"discomfort_curves": curves, "dci_by_frequency": dci, "mixed_effects_fixed": mixed["fixed"],
            "mixed_effects_variance": mixed["variance"], "mixed_effects_fits": mixed["fits"], "power_law": power,
            "contours": cont, "summary": summ}


def unusable_rows(ratings: pd.DataFrame) -> list[dict]:
    """``reported`` rows for recorded ratings whose run has no positive seat acceleration."""
    if not len(ratings):
        return []
    a = pd.to_numeric(ratings[ACCEL], errors="coerce")
    bad = ratings[pd.to_numeric(ratings["rating"], errors="coerce").notna() & ~(np.isfinite(a) & (a > 0))]
    return [{"source": str(r.get("source_file", "")), "location": f"row {r['source_row']}" if "source_row" in r else "",
             "stage": STAGE, "severity": "reported",
             "reason": f"rating of {r['trial_id']} has no usable seat acceleration ({ACCEL} = {r[ACCEL]}): "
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
    reported = unusable_rows(ratings)
    update_rejected(out_dir, STAGE, reported)  # first: the tables' cache keys make the stage current
    for t in TABLES:
        write_table(res[t], out_dir / f"{t}.parquet", provenance(STAGE, t, sources, params))
    summ = dict(res["summary"])
    summ["provenance"] = provenance(STAGE, "summary", sources, params)
    atomic_write_bytes(out_dir / SUMMARY, to_json(summ))

    fc = fit_counts(res["mixed_effects_fits"])
    summary_line(STAGE, ratings_read=len(ratings),
                 participants=int(ratings["participant"].nunique()) if len(ratings) else 0,
                 not_recorded=int(pd.to_numeric(ratings["rating"], errors="coerce").isna().sum()) if len(ratings) else 0,
                 models_fitted=fc["fitted"], not_converged=fc["not_converged"], on_boundary=fc["on_boundary"],
                 models_not_fitted=f"{fc['not_fitted']} ({fc['why_not_fitted']})" if fc["not_fitted"] else 0,
                 reported=len(reported), tables_written=" ".join([*(f"{t}.parquet" for t in TABLES), SUMMARY]))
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
