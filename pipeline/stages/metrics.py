"""Stage ``metrics``: per run, channel and weighting, the ISO 2631-1 metrics.

For every acceleration channel of a run and every derived channel
(``pipeline.stages.common.derived_channels``): one ``weighting = "none"`` row
(unweighted) and one row per selected weighting, each with RMS over the steady
window ``[ramp, duration - ramp]``, weighted RMS, peak, crest factor, VDV over
the whole run, MTVV and the ISO 2631-1 ratio flags
(``pipeline.signal.metrics.combined_metrics``).

One pass per export: the extract worker, which has the run's signals in
memory, computes the run's metric rows for the study's metrics settings
(:func:`cache_run_metrics`) and stores them next to the signals as
``signals/<sha>.metrics-<key>.arrow``, keyed by the export's hash and a hash of the
metrics settings, the seat reference and the pipeline's code. This stage
then only gathers them; a run without rows for the current settings (other
``--weightings`` or ``study.toml``, changed code, or ``--force``) is
recomputed from its signals, with the same function and the same result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from pipeline.config import Metrics, StudyConfig
from pipeline.errors import InputError
from pipeline.parallel import map_items
from pipeline.signal.metrics import combined_metrics, rotational_equivalent, steady_slice, vibration_total_value
from pipeline.stages.common import (derived_channels, levels_digest, load_run, rejection_rows, rows_file,
                                    stage_rejections, store_rows, stored_rows, summary, update_rejected)
from pipeline.tables import StreamingTable, cache_key, is_current, pandas_schema, provenance

STAGE = "metrics"
OUTPUT = "trial_metrics.parquet"

_STR, _F64, _I64, _BOOL = pa.string(), pa.float64(), pa.int64(), pa.bool_()
SCHEMA = pa.schema([
    ("trial_id", _STR), ("kind", _STR), ("participant", _STR), ("mode", _STR), ("frequency_hz", _F64),
    ("level", _I64), ("channel", _STR), ("quantity", _STR), ("location", _STR), ("axis", _STR),
    ("weighting", _STR), ("rms", _F64), ("weighted_rms", _F64), ("peak", _F64), ("crest_factor", _F64),
    ("vdv", _F64), ("mtvv", _F64), ("mtvv_ratio", _F64), ("vdv_ratio", _F64), ("flag_mtvv_ratio", _BOOL),
    ("flag_vdv_ratio", _BOOL), ("flag_crest_factor", _BOOL), ("unit", _STR), ("vdv_unit", _STR),
    ("clipped_samples", _I64), ("derived_from", _STR), ("window_start_s", _F64), ("window_end_s", _F64),
])


# One run's rows: every column but the rating sheet's level, which runs.parquet carries.
RUN_SCHEMA = pa.schema([f for f in SCHEMA if f.name != "level"])
CACHE_GLOB = "*.metrics-*.arrow"  # signals/<sha>.metrics-<settings key>.arrow


def run_parameters(config: StudyConfig) -> dict:
    """What one run's metric rows depend on besides its export: the metrics settings and the seat point."""
    return {"metrics": config.as_dict()["metrics"],
            "seat_reference": [config.design.seat_reference_x_m, config.design.seat_reference_y_m]}


def run_parameters_key(config: StudyConfig) -> str:
    """Hash of :func:`run_parameters`, the pipeline version and its code (``pipeline.tables.cache_key``)."""
    return cache_key(STAGE + "-run", run_parameters(config), [])


def run_channels(run: dict, channels: list[dict], signals: dict, seat_reference, derived=None) -> dict[str, dict]:
    """All acceleration channels of a run, measured and derived, with their attributes.

    ``combination`` is None for a measured channel and, for a derived one,
    its coefficients on the measured channels (``derived_channels``; ``derived``:
    those already computed for these signals, as extract shares them with transmissibility).
    """
    out = {}
    for c in channels:
        if c["quantity"] != "acceleration":
            continue
        out[c["name"]] = {"data": signals[c["name"]], "quantity": "linear", "axis": c["axis"],
                          "location": c["location"], "unit": "m/s^2", "clipped_samples": c["clipped_samples"],
                          "from": c["name"], "combination": None}
    out.update(derived_channels(channels, signals, seat_reference) if derived is None else derived)
    return out


def run_table(run: dict, channels: list[dict], signals: dict, metrics_cfg: Metrics,
              seat_reference: tuple[float, float], derived=None) -> pa.Table:
    """One run's metric rows (``RUN_SCHEMA``): every channel, unweighted and with each of its weightings.

    ``InputError`` for a run whose fades leave no steady part; anything else
    that goes wrong is an exception too (the caller makes it the run's rejection).
    """
    fs = run["sample_rate_hz"]
    try:
        steady = steady_slice(run["n_samples"], fs, run["duration_s"], run["ramp_s"])
    except ValueError as err:
        raise InputError(run["source_file"], "Wave@ramp", str(err), run["trial_id"]) from None
    chans = run_channels(run, channels, signals, seat_reference, derived)
    names = list(chans)
    index = {n: i for i, n in enumerate(names)}
    combos = []
    for ch in chans.values():
        combo = ch["combination"]
        combos.append({index[m]: k for m, k in combo.items()} if combo and set(combo) <= set(index) else None)
    wanted = [("none", *metrics_cfg.for_channel(n, ch["quantity"], ch["axis"])) for n, ch in chans.items()]
    data = np.vstack([ch["data"] for ch in chans.values()])
    rows, weightings, m = combined_metrics(data, combos, wanted, fs, steady, metrics_cfg.mtvv_tau_s,
                                           metrics_cfg.mtvv_method)
    k = len(rows)
    attr = lambda key: [chans[names[i]][key] for i in rows]  # noqa: E731
    units = attr("unit")
    columns = {
        "trial_id": [run["trial_id"]] * k, "kind": [run["kind"]] * k, "participant": [run["participant"]] * k,
        "mode": [run["mode"]] * k, "frequency_hz": [run["frequency_hz"]] * k, "channel": [names[i] for i in rows],
        "quantity": attr("quantity"), "location": attr("location"), "axis": attr("axis"), "weighting": weightings,
        **m, "unit": units, "vdv_unit": [u.replace("s^2", "s^1.75") for u in units],
        "clipped_samples": attr("clipped_samples"), "derived_from": attr("from"),
        "window_start_s": [steady.start / fs] * k, "window_end_s": [steady.stop / fs] * k,
    }
    return pa.table(add_seat_measures(columns), schema=RUN_SCHEMA)


# The seat's rectilinear measures of rotation (ISO 2631-1:1997 clause 8.2.2) and its vibration
# total value (clause 6.5, eq. 9), as rows of their own: what the statistics' angular_measure reads.
SEAT_EQUIVALENTS = {"seat_pitch": "seat_pitch_equivalent", "seat_roll": "seat_roll_equivalent"}
SEAT_TOTAL_VALUE = "seat_total_value"
_SCALED = ("rms", "weighted_rms", "peak", "vdv", "mtvv")  # scale with the factor; the ratios do not


def add_seat_measures(columns: dict[str, list]) -> dict[str, list]:
    """One run's metric columns with the seat's measures appended (when their inputs are there):

    - ``seat_pitch_equivalent`` / ``seat_roll_equivalent``: the We row of ``seat_pitch`` /
      ``seat_roll`` times r_y = 0.40 / r_x = 0.63 m/rad (every level metric scales by r; crest
      factor and ratios are unchanged), m/s^2;
    - ``seat_total_value`` (weighting ``Wk+We``): sqrt(a_wz^2 + (r_y a_w,pitch)^2 + (r_x a_w,roll)^2)
      of the seat's Wk vertical and We angular weighted RMS, m/s^2, in ``weighted_rms`` only
      (a total of RMS values: the standard gives no total peak, MTVV or crest factor).
    """
    col = {key: list(values) for key, values in columns.items()}
    at = {(c, w): i for i, (c, w) in enumerate(zip(col["channel"], col["weighting"]))}
    new: list[dict] = []
    for source, name in SEAT_EQUIVALENTS.items():
        i = at.get((source, "We"))
        if i is None:
            continue
        row = {key: values[i] for key, values in col.items()}
        r = rotational_equivalent(1.0, row["axis"])
        row.update({key: r * row[key] for key in _SCALED}, channel=name, quantity="linear", unit="m/s^2",
                   vdv_unit="m/s^1.75", derived_from=f"{source} We x {r:g} m/rad (ISO 2631-1 8.2.2)")
        new.append(row)
    z = at.get(("seat_z", "Wk"))
    if z is not None and new:
        row = {key: values[z] for key, values in col.items()}
        total = vibration_total_value([col["weighted_rms"][z], *(e["weighted_rms"] for e in new)])
        row.update({key: np.nan for key in ("rms", "peak", "crest_factor", "vdv", "mtvv", "mtvv_ratio", "vdv_ratio")},
                   weighted_rms=total, channel=SEAT_TOTAL_VALUE, weighting="Wk+We", axis="total",
                   flag_mtvv_ratio=False, flag_vdv_ratio=False, flag_crest_factor=False,
                   derived_from="seat_z Wk, " + ", ".join(e["channel"] for e in new) + " (ISO 2631-1 6.5 eq. 9)",
                   clipped_samples=int(row["clipped_samples"]) + sum(int(e["clipped_samples"]) for e in new))
        new.append(row)
    for row in new:
        for key in col:
            col[key].append(row[key])
    return col


# --- the per-run rows stored by extract ------------------------------------------

def cache_file(signals_file: Path, parameters_key: str) -> Path:
    """``signals/<sha>.parquet`` -> ``signals/<sha>.metrics-<key>.arrow`` (``common.rows_file``)."""
    return rows_file(signals_file, "metrics", parameters_key)


def cache_run_metrics(signals_file: Path, run: dict, channels: list[dict], signals: dict,
                      metrics_cfg: Metrics, seat_reference: tuple[float, float], parameters_key: str,
                      derived=None) -> bool:
    """Store one run's rows (:func:`run_table`) next to its signals; False if the run cannot be analysed.

    ``signals`` must be what :func:`pipeline.stages.common.load_run` gives
    back from the signals file (float32 values as float64), so the stored
    rows are exactly those this stage would compute. A run that cannot be
    analysed is stored as nothing: the stage recomputes it and reports why.
    """
    try:
        table = run_table(run, channels, signals, metrics_cfg, seat_reference, derived)
    except Exception:  # noqa: BLE001 - the metrics stage rejects the run, with the reason
        return False
    store_rows(cache_file(signals_file, parameters_key), table, run["source_sha256"], parameters_key)
    return True


# --- the stage -------------------------------------------------------------------

def metrics_for_run(task: tuple[str, Metrics, tuple[float, float]]) -> dict:
    """Worker: one run's metric rows ``{"table"}`` from its signals, or ``{"rejected"}`` (never raises)."""
    signals_file, metrics_cfg, seat_reference = task
    run: dict = {}
    try:
        run, channels, signals = load_run(Path(signals_file))
        return {"table": run_table(run, channels, signals, metrics_cfg, seat_reference)}
    except InputError as err:
        err.trial_id = err.trial_id or run.get("trial_id")
        return {"rejected": rejection_rows([err], STAGE)[0]}
    except Exception as err:  # noqa: BLE001 - one run's fault must not stop the others
        where = run.get("source_file") or f"signals/{Path(signals_file).name}"
        return {"rejected": rejection_rows([InputError(where, "", f"{type(err).__name__}: {err}",
                                                       run.get("trial_id"))], STAGE)[0]}


def run(out_dir: Path, config: StudyConfig, *, weightings=None, jobs=None, executor="process",
        scheduler=None, force=False) -> dict:
    out_dir = Path(out_dir)
    runs = pd.read_parquet(out_dir / "runs.parquet")
    cfg = config.with_weightings(weightings) if weightings else config
    params = {"metrics": cfg.as_dict()["metrics"],
              "seat_reference": [cfg.design.seat_reference_x_m, cfg.design.seat_reference_y_m],
              "levels_sha256": levels_digest(runs)}
    sources = [{"path": f, "sha256": s} for f, s in zip(runs["signals_file"], runs["source_sha256"])]
    key = cache_key(STAGE, params, sources)
    if not force and is_current([out_dir / OUTPUT], key):
        summary(STAGE, runs=len(runs), rejected=stage_rejections(out_dir, STAGE)["rejected"],
                status="up to date, not recomputed")
        return {"skipped": True}
    seat_reference = (cfg.design.seat_reference_x_m, cfg.design.seat_reference_y_m)
    run_key = run_parameters_key(cfg)
    files = [out_dir / f for f in runs["signals_file"]]
    shas = list(runs["source_sha256"])
    stored = [not force and cache_file(f, run_key).exists() for f in files]
    computed = map_items(metrics_for_run, [(str(f), cfg.metrics, seat_reference)
                                           for f, hit in zip(files, stored) if not hit],
                         jobs=jobs, executor=executor, scheduler=scheduler, desc=STAGE)
    schema = pandas_schema(SCHEMA, nullable_int=["level"])  # pandas reads level as Int64, as it always has
    levels = [None if pd.isna(v) else int(v) for v in runs["level"]]  # the rating sheet's label, from runs.parquet
    rejected, batch, n_rows = [], [], 0
    with StreamingTable(out_dir / OUTPUT, provenance(STAGE, "trial_metrics", sources, params), SCHEMA) as table:
        for f, sha, hit, level in zip(files, shas, stored, levels):
            res = {"table": stored_rows(cache_file(f, run_key), sha, run_key)} if hit else next(computed)
            if hit and res["table"] is None:  # not for this export after all, or unreadable: recompute it here
                res = metrics_for_run((str(f), cfg.metrics, seat_reference))
            if "rejected" in res:
                rejected.append(res["rejected"])
                continue
            rows = res["table"]
            batch.append(rows.add_column(5, schema.field("level"), pa.array([level] * len(rows), _I64)))
            n_rows += len(rows)
            if n_rows >= 5_000:  # bounds the main process's memory, whatever the study's size
                table.write(pa.concat_tables(batch).cast(schema))
                batch, n_rows = [], 0
        if batch:
            table.write(pa.concat_tables(batch).cast(schema))
        n_rows = table.rows
        # rejected.parquet before the table appears with its cache key: a run killed between the two
        # must not leave the stage current with another run's rejections
        update_rejected(out_dir, STAGE, rejected)
    summary(STAGE, runs_read=len(runs), rejected=len(rejected), rows=n_rows, tables_written=OUTPUT)
    return {"rows": n_rows, "rejected": len(rejected)}
