"""Stage ``transmissibility``: each sine run's transfer functions at its stimulus frequency.

Paths are named ``output/input`` after the derived channels
(``pipeline.stages.common.derived_channels``): ``floor`` and ``seat`` are the
floor and seat-cushion vertical acceleration at the seat reference point, ``pad``
the mean vertical pad acceleration; ``*_pitch`` and ``*_roll`` the angular
accelerations. Which paths a run gives depends on what it excites:

- heave: ``floor/pad``, ``seat/pad``, ``seat/floor``;
- pitch (and roll likewise, both for pitch-roll): ``floor_pitch/pad_pitch``,
  ``seat_pitch/pad_pitch``, ``seat_pitch/floor_pitch`` (angular over angular)
  and ``floor/pad_pitch``, ``seat/floor_pitch`` (linear at the seat point over
  angular, m/rad: the thesis's Figures 3.17, 3.20, 3.21).

Warp twists the body rather than tilting a plane, so none of these is defined
for it; non-sine runs have no stimulus line. Both are skipped and counted.
H1, coherence and the stimulus-line share: ``pipeline.signal.transfer``.

Each row also carries the run's measured pad pattern: the complex amplitude
of each corner's pad acceleration at the stimulus frequency
(``pad_accel_re_FL_ms2``, ``pad_accel_im_FL_ms2``, ...; phase from the start
of the steady window, block average), so that a model can be driven with what
the pads did rather than the nominal pattern (servo gain and phase errors per
corner).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from pipeline.config import StudyConfig
from pipeline.parallel import map_items
from pipeline.signal.metrics import steady_slice
from pipeline.signal.transfer import h1_at_frequency, line_amplitudes
from pipeline.stages.common import (derived_channels, levels_digest, load_run, rows_file, store_rows, stored_rows,
                                    summary, update_rejected)
from pipeline.tables import cache_key, is_current, provenance, write_table

STAGE = "transmissibility"
OUTPUT = "transmissibility.parquet"

VERTICAL = [("floor_z", "pad_z"), ("seat_z", "pad_z"), ("seat_z", "floor_z")]
CORNERS = ("FL", "FR", "RL", "RR")
PATTERN_COLUMNS = [f"pad_accel_{part}_{c}_ms2" for c in CORNERS for part in ("re", "im")]


def angular_paths(axis: str) -> list[tuple[str, str]]:
    return [(f"floor_{axis}", f"pad_{axis}"), (f"seat_{axis}", f"pad_{axis}"),
            (f"seat_{axis}", f"floor_{axis}"), ("floor_z", f"pad_{axis}"), ("seat_z", f"floor_{axis}")]


PATHS = {"heave": VERTICAL, "pitch": angular_paths("pitch"), "roll": angular_paths("roll"),
         "pitch-roll": angular_paths("pitch") + angular_paths("roll"), "warp": []}


def path_name(out: str, inp: str) -> str:
    short = lambda c: c[:-2] if c.endswith("_z") else c  # noqa: E731 - 'floor_z' -> 'floor'
    return f"{short(out)}/{short(inp)}"


def path_unit(out: str, inp: str) -> str:
    lin = lambda c: c.endswith("_z")  # noqa: E731
    if lin(out) == lin(inp):
        return "1"
    return "m/rad" if lin(out) else "rad/m"


ROW_COLUMNS = ["trial_id", "path", "output_channel", "input_channel", "magnitude", "phase_deg", "coherence",
               "n_blocks", "line_fraction", "unit", *PATTERN_COLUMNS]
_S, _F, _I = pa.string(), pa.float64(), pa.int64()
ROW_SCHEMA = pa.schema([(c, _S if c in ("trial_id", "path", "output_channel", "input_channel", "unit")
                         else _I if c == "n_blocks" else _F) for c in ROW_COLUMNS])
MIN_BLOCK_S = 1.0  # the stage's default block length (s)


def analysed(run: dict) -> bool:
    """Whether the stage analyses this run (a sine whose mode defines paths)."""
    return run.get("wave_type") == "sine" and bool(PATHS.get(run.get("mode"), []))


def run_rows(run: dict, channels: list[dict], signals: dict, seat_reference: tuple[float, float],
             min_block_s: float, derived=None) -> list[dict]:
    """One run's rows (empty when the run's mode defines none), from its signals as ``load_run`` gives them
    (``derived``: their ``derived_channels``, when the caller has them already)."""
    fs, f = run["sample_rate_hz"], run["frequency_hz"]
    derived = derived_channels(channels, signals, seat_reference) if derived is None else derived
    steady = steady_slice(run["n_samples"], fs, run["duration_s"], run["ramp_s"])
    pads = {c["corner"]: c["name"] for c in channels
            if c.get("location") == "pad" and c.get("quantity") == "acceleration" and c.get("corner")}
    pattern = {}
    for corner in CORNERS:
        a = (complex(np.mean(line_amplitudes(signals[pads[corner]][steady], fs, f, min_block_s)))
             if corner in pads else complex(np.nan, np.nan))
        pattern[f"pad_accel_re_{corner}_ms2"], pattern[f"pad_accel_im_{corner}_ms2"] = a.real, a.imag
    rows = []
    for out, inp in PATHS[run["mode"]]:
        if out not in derived or inp not in derived:
            continue
        h = h1_at_frequency(derived[inp]["data"][steady], derived[out]["data"][steady], fs, f, min_block_s)
        rows.append({"trial_id": run["trial_id"], "path": path_name(out, inp), "output_channel": out,
                     "input_channel": inp, "magnitude": h["magnitude"], "phase_deg": h["phase_deg"],
                     "coherence": h["coherence"], "n_blocks": h["n_blocks"], "line_fraction": h["line_fraction"],
                     "unit": path_unit(out, inp), **pattern})
    return rows


def transmissibility_for_run(task: tuple[str, tuple[float, float], float]) -> list[dict]:
    """Worker: rows for one run's paths (empty when the run's mode defines none)."""
    signals_file, seat_reference, min_block_s = task
    run, channels, signals = load_run(Path(signals_file))
    return run_rows(run, channels, signals, seat_reference, min_block_s)


# --- the per-run rows stored by extract (same pass as the metric rows) -------------

def run_parameters_key(seat_reference: tuple[float, float], min_block_s: float = MIN_BLOCK_S) -> str:
    """Hash of what one run's rows depend on besides its export, the pipeline version and its code."""
    return cache_key(STAGE + "-run", {"seat_reference": [float(v) for v in seat_reference],
                                      "min_block_s": float(min_block_s)}, [])


def cache_file(signals_file: Path, parameters_key: str) -> Path:
    """``signals/<sha>.parquet`` -> ``signals/<sha>.transmissibility-<key>.arrow`` (``common.rows_file``)."""
    return rows_file(signals_file, "transmissibility", parameters_key)


def rows_table(rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=ROW_SCHEMA) if rows else ROW_SCHEMA.empty_table()


def cache_run_rows(signals_file: Path, run: dict, channels: list[dict], signals: dict,
                   seat_reference: tuple[float, float], parameters_key: str,
                   min_block_s: float = MIN_BLOCK_S, derived=None) -> bool:
    """Store one analysed run's rows next to its signals (``signals`` as ``load_run`` gives them, so the
    rows are exactly those the stage would compute); False (nothing stored) if it is not analysed or fails."""
    if not analysed(run):
        return False
    try:
        rows = run_rows(run, channels, signals, seat_reference, min_block_s, derived)
    except Exception:  # noqa: BLE001 - the stage recomputes the run and says what is wrong
        return False
    store_rows(cache_file(signals_file, parameters_key), rows_table(rows), run["source_sha256"], parameters_key)
    return True


def cached_rows(signals_file: Path, source_sha256: str, parameters_key: str) -> list[dict] | None:
    """The rows extract stored for this export and these settings, or None."""
    table = stored_rows(cache_file(signals_file, parameters_key), source_sha256, parameters_key)
    return None if table is None else table.to_pylist()


def run(out_dir: Path, config: StudyConfig, *, jobs=None, executor="process", scheduler=None,
        force=False, min_block_s: float = MIN_BLOCK_S) -> dict:
    out_dir = Path(out_dir)
    runs = pd.read_parquet(out_dir / "runs.parquet")
    sine = runs[(runs["wave_type"] == "sine") & runs["mode"].isin([m for m, p in PATHS.items() if p])]
    seat_reference = (config.design.seat_reference_x_m, config.design.seat_reference_y_m)
    params = {"seat_reference": list(seat_reference), "min_block_s": min_block_s,
              "levels_sha256": levels_digest(sine)}
    sources = [{"path": f, "sha256": s} for f, s in zip(sine["signals_file"], sine["source_sha256"])]
    key = cache_key(STAGE, params, sources)
    if not force and is_current([out_dir / OUTPUT], key):
        summary(STAGE, runs=len(sine), status="up to date, not recomputed")
        return {"skipped": True}
    # the rows extract stored in the same pass as the signals; a run without them is recomputed
    run_key = run_parameters_key(seat_reference, min_block_s)
    files = [out_dir / f for f in sine["signals_file"]]
    stored = [None if force else cached_rows(f, sha, run_key) for f, sha in zip(files, sine["source_sha256"])]
    computed = map_items(transmissibility_for_run, [(str(f), seat_reference, min_block_s)
                                                    for f, hit in zip(files, stored) if hit is None],
                         jobs=jobs, executor=executor, scheduler=scheduler, desc=STAGE)
    rows = [r for hit in stored for r in (next(computed) if hit is None else hit)]
    gathered = sum(hit is not None for hit in stored)
    cols = ["trial_id", "kind", "mode", "frequency_hz", "level", "participant", "input_amplitude_mm"]
    df = pd.DataFrame(rows, columns=ROW_COLUMNS)
    df = runs[cols].merge(df, on="trial_id", how="inner")
    # rejected.parquet first: once the table carries its cache key a rerun skips the stage, so a run
    # killed between the two writes must not leave the stage current with its old rejected rows
    update_rejected(out_dir, STAGE, [])
    write_table(df, out_dir / OUTPUT, provenance(STAGE, "transmissibility", sources, params))
    skipped = len(runs) - len(sine)
    summary(STAGE, runs_read=len(runs), analysed=len(sine), skipped_no_stimulus_line=skipped,
            gathered_from_extract=gathered, rejected=0, rows=len(df), tables_written=OUTPUT)
    return {"rows": len(df)}
