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

from pipeline.config import StudyConfig
from pipeline.parallel import map_items
from pipeline.signal.metrics import steady_slice
from pipeline.signal.transfer import h1_at_frequency, line_amplitudes
from pipeline.stages.common import derived_channels, levels_digest, load_run, summary, update_rejected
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


def transmissibility_for_run(task: tuple[str, tuple[float, float], float]) -> list[dict]:
    """Worker: rows for one run's paths (empty when the run's mode defines none)."""
    signals_file, seat_reference, min_block_s = task
    run, channels, signals = load_run(Path(signals_file))
    fs, f = run["sample_rate_hz"], run["frequency_hz"]
    derived = derived_channels(channels, signals, seat_reference)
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


def run(out_dir: Path, config: StudyConfig, *, jobs=None, executor="process", scheduler=None,
        force=False, min_block_s: float = 1.0) -> dict:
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
    tasks = [(str(out_dir / f), seat_reference, min_block_s) for f in sine["signals_file"]]
    rows = [r for res in map_items(transmissibility_for_run, tasks, jobs=jobs, executor=executor,
                                   scheduler=scheduler, desc=STAGE) for r in res]
    cols = ["trial_id", "kind", "mode", "frequency_hz", "level", "participant", "input_amplitude_mm"]
    df = pd.DataFrame(rows, columns=["trial_id", "path", "output_channel", "input_channel", "magnitude",
                                     "phase_deg", "coherence", "n_blocks", "line_fraction", "unit",
                                     *PATTERN_COLUMNS])
    df = runs[cols].merge(df, on="trial_id", how="inner")
    # rejected.parquet first: once the table carries its cache key a rerun skips the stage, so a run
    # killed between the two writes must not leave the stage current with its old rejected rows
    update_rejected(out_dir, STAGE, [])
    write_table(df, out_dir / OUTPUT, provenance(STAGE, "transmissibility", sources, params))
    skipped = len(runs) - len(sine)
    summary(STAGE, runs_read=len(runs), analysed=len(sine), skipped_no_stimulus_line=skipped,
            rejected=0, rows=len(df), tables_written=OUTPUT)
    return {"rows": len(df)}
