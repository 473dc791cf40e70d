"""Stage ``ratings``: rating sheets + participant table -> ratings.parquet.

Reads every sheet (``pipeline.io.ratings``) and the participant table
(``pipeline.io.participants``), makes the contract's cross-checks against the
extracted runs, and joins each kept rating to its run's seat metrics: the seat
vertical acceleration at the seat reference point, unweighted and Wk-weighted
(the thesis plots every mode's ratings against this rectilinear seat RMS), its
VDV and MTVV, the floor's, the seat's vibration total value (ISO 2631-1 6.5,
``seat_total_value_ms2``), and for pitch and roll runs the seat's angular
acceleration unweighted and We-weighted and its rectilinear equivalent
(``seat_iso_equivalent_ms2``: the We value times r_y 0.40 or r_x 0.63 m/rad,
ISO 2631-1 8.2.2). ``[statistics] angular_measure`` chooses which of these the
pitch and roll statistics are read against.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import InputError
from pipeline.io.layout import EXPECTED_LAYOUT, RawLayout, require_inputs
from pipeline.io.participants import read_participants
from pipeline.io.ratings import RATING_REJECTED, UNRATED_EXPORT, check_participants, cross_check, read_ratings_dir
from pipeline.stages.common import read_rejected, rejection_rows, stage_rejections, summary, update_rejected
from pipeline.tables import cache_key, is_current, provenance, read_provenance, sha256_bytes, sha256_file, write_table

STAGE = "ratings"
OUTPUT = "ratings.parquet"

# (output column, metrics channel, weighting, metric)
SEAT_METRICS = [
    ("seat_rms_ms2", "seat_z", "none", "rms"),
    ("seat_wk_rms_ms2", "seat_z", "Wk", "weighted_rms"),
    ("seat_wk_vdv_ms175", "seat_z", "Wk", "vdv"),
    ("seat_wk_mtvv_ms2", "seat_z", "Wk", "mtvv"),
    ("floor_rms_ms2", "floor_z", "none", "rms"),
    ("floor_wk_rms_ms2", "floor_z", "Wk", "weighted_rms"),
    ("seat_total_value_ms2", "seat_total_value", "Wk+We", "weighted_rms"),
]
# (output column, metrics channel with {axis} = pitch or roll, weighting, metric): for pitch and roll runs
ANGULAR_METRICS = [
    ("seat_angular_rms_rads2", "seat_{axis}", "none", "rms"),
    ("seat_angular_we_rms_rads2", "seat_{axis}", "We", "weighted_rms"),
    ("seat_iso_equivalent_ms2", "seat_{axis}_equivalent", "We", "weighted_rms"),
]


def seat_metrics(metrics: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """One row per run: the seat metrics ratings are read against (NaN where not computed)."""
    out = runs[["trial_id", "mode", "clipped"]].set_index("trial_id")
    idx = metrics.set_index(["trial_id", "channel", "weighting"]) if len(metrics) else None
    for col, channel, weighting, metric in SEAT_METRICS:
        out[col] = _pick(idx, out.index, channel, weighting, metric)
    for col, channel, weighting, metric in ANGULAR_METRICS:
        vals = np.full(len(out), np.nan)
        for axis in ("pitch", "roll"):
            sel = (out["mode"] == axis).to_numpy()
            vals[sel] = _pick(idx, out.index[sel], channel.format(axis=axis), weighting, metric)
        out[col] = vals
    return out.drop(columns=["mode"]).rename(columns={"clipped": "run_clipped"}).reset_index()


def _pick(idx, trial_ids, channel, weighting, metric) -> np.ndarray:
    if idx is None or len(trial_ids) == 0:
        return np.full(len(trial_ids), np.nan)
    keys = pd.MultiIndex.from_arrays([trial_ids, [channel] * len(trial_ids), [weighting] * len(trial_ids)])
    return idx[metric].reindex(keys).to_numpy(dtype=float)


def run(layout: RawLayout, out_dir: Path, *, force: bool = False) -> dict:
    out_dir = Path(out_dir)
    metrics_path = out_dir / "trial_metrics.parquet"
    runs = pd.read_parquet(out_dir / "runs.parquet")
    _require_sheets(layout, runs)
    sources = [{"path": layout.relative(p), "sha256": sha256_file(p)} for p in layout.rating_sheets]
    if layout.participants is not None:
        sources.append({"path": layout.relative(layout.participants), "sha256": sha256_file(layout.participants)})
    upstream = {name: (read_provenance(out_dir / name) or {}).get("cache_key")
                for name in ("runs.parquet", "trial_metrics.parquet")}
    earlier = rejected_runs(out_dir)  # their reasons are in this stage's messages, so they are an input too
    params = {"upstream": upstream, "rejected_runs_sha256": sha256_bytes(json.dumps(earlier, sort_keys=True).encode())}
    if not force and is_current([out_dir / OUTPUT], cache_key(STAGE, params, sources)):
        n = stage_rejections(out_dir, STAGE)
        summary(STAGE, sheets_read=len(layout.rating_sheets), rejected=n["rejected"], reported=n["reported"],
                status="up to date, not recomputed")
        return {"skipped": True}
    metrics = pd.read_parquet(metrics_path) if metrics_path.exists() else pd.DataFrame()
    rejected: list[dict] = []

    ratings, errors = read_ratings_dir(list(layout.rating_sheets), name=layout.relative)
    n_rows_read = len(ratings) + len({(e.source, e.location.split(",")[0]) for e in errors})
    rejected += rejection_rows(errors, STAGE)
    # why a run's rating row was left out before the cross-checks, for the export's own report
    unused_rows: dict[str, str | None] = {}
    for e in errors:
        if e.trial_id:
            unused_rows.setdefault(e.trial_id, f"its rating row ({e.source} {e.location.split(',')[0]}) was "
                                               f"rejected: {e.reason}")
    participants = pd.DataFrame(columns=["participant"])
    if layout.participants is not None:
        participants, perr = read_participants(layout.participants, layout.relative(layout.participants))
        rejected += rejection_rows(perr, STAGE)
        before = ratings
        ratings, prej = check_participants(ratings, participants)
        rejected += rejection_rows(prej, STAGE)
        # said once per participant and sheet, not again for each of their exports
        unused_rows.update({str(t): None for t in set(before["trial_id"]) - set(ratings["trial_id"])})
    kept, issues = cross_check(ratings, runs, earlier, unused_rows)
    reported_only = [r for r in issues if r.reason.startswith((UNRATED_EXPORT, RATING_REJECTED))]
    rejected += rejection_rows([r for r in issues if r not in reported_only], STAGE)
    rejected += rejection_rows(reported_only, STAGE, severity="reported")

    table = kept.merge(seat_metrics(metrics, runs), on="trial_id", how="left")
    extra = [c for c in ("sex", "weight_kg", "height_m", "age_years") if c in participants.columns]
    if extra:
        table = table.merge(participants[["participant", *extra]], on="participant", how="left")
    update_rejected(out_dir, STAGE, rejected)  # first: the table's cache key makes the stage current
    write_table(table, out_dir / OUTPUT, provenance(STAGE, "ratings", sources, params))
    n_missing = int((~table["recorded"]).sum()) if len(table) else 0
    n_rej = sum(r["severity"] == "rejected" for r in rejected)
    summary(STAGE, sheets_read=len(layout.rating_sheets), rows_read=n_rows_read, ratings_kept=len(table),
            not_recorded=n_missing, rejected=n_rej, reported=len(rejected) - n_rej, tables_written=OUTPUT)
    return {"rows": len(table), "rejected": n_rej}


def _require_sheets(layout: RawLayout, runs: pd.DataFrame) -> None:
    """An InputError when the sheets cannot be read as this study's (``pipeline.io.layout.sheets_problem``),
    or when exports with an occupant have no sheets at all: never an empty ratings table in silence."""
    require_inputs(layout, sheets=True)
    occupied = runs[runs["participant"].notna() & (runs["participant"].astype(str) != "")]
    if len(occupied) and not layout.rating_sheets:
        people = sorted(set(occupied["participant"].astype(str)))
        raise InputError(str(layout.root), "ratings/",
                         f"{len(occupied)} export(s) have an occupant ({', '.join(people[:5])}"
                         f"{' ...' if len(people) > 5 else ''}) but there are no rating sheets\n{EXPECTED_LAYOUT}")


def rejected_runs(out_dir: Path) -> dict[str, str]:
    """trial_id -> why its run is not in the outputs, from the rows earlier stages left in ``rejected.parquet``."""
    table = read_rejected(out_dir)
    table = table[table["stage"].isin(RUN_STAGES) & (table["severity"] == "rejected") & (table["trial_id"] != "")]
    out: dict[str, str] = {}
    for r in table.itertuples():
        where = f" at {r.location}" if r.location else ""
        out.setdefault(str(r.trial_id), f"its export {r.source} was rejected ({r.stage}{where}): {r.reason}")
    return out


RUN_STAGES = ("extract", "metrics")  # a run rejected here has no seat metrics for its rating
