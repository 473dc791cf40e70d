"""What every stage shares: the rejected-runs table, run signals, summaries.

A stage is thin: read its input tables, call pure science functions, write
its outputs atomically with provenance (``pipeline.tables``), and put every
input it could not use into ``rejected.parquet`` with its reason. Each stage
owns its own rows of that table (column ``stage``) and replaces them when it
reruns, so reruns never duplicate rejections.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from pipeline.errors import InputError, Rejection
from pipeline.signal.kinematics import pad_motion_operator, plane_motion_operator
from pipeline.tables import provenance, read_provenance, write_table

REJECTED = "rejected.parquet"
REJECTED_COLUMNS = ["source", "location", "stage", "reason", "severity"]


def rejection_rows(items: Iterable[Rejection | InputError], stage: str, severity: str = "rejected",
                   relative: Callable[[str], str] = str) -> list[dict]:
    """Rows for ``rejected.parquet``; ``severity`` is ``rejected`` (not used) or ``reported`` (used, but flagged).

    ``relative`` maps a source path to the form stored in the tables (relative to the raw folder).
    """
    rows = []
    for it in items:
        rej = Rejection.from_error(it, stage) if isinstance(it, InputError) else it
        rows.append({**asdict(rej), "source": relative(rej.source), "severity": severity})
    return rows


def update_rejected(out_dir: Path, stage: str, rows: list[dict]) -> pd.DataFrame:
    """Replace this stage's rows in ``rejected.parquet`` (atomically)."""
    path = Path(out_dir) / REJECTED
    old = pd.read_parquet(path) if path.exists() else pd.DataFrame(columns=REJECTED_COLUMNS)
    old = old[old["stage"] != stage]
    new = pd.DataFrame(rows, columns=REJECTED_COLUMNS)
    table = pd.concat([old, new], ignore_index=True) if len(old) else new
    table = table.astype({c: "string" for c in REJECTED_COLUMNS}).sort_values(
        ["stage", "source", "location"], kind="stable").reset_index(drop=True)
    write_table(table, path, provenance("rejected", "rejected", [], {"last_stage": stage}))
    return table


def summary(stage: str, **counts) -> str:
    """The one line every stage ends with."""
    parts = ", ".join(f"{k.replace('_', ' ')}: {v}" if isinstance(v, str) else f"{v} {k.replace('_', ' ')}"
                      for k, v in counts.items())
    line = f"{stage}: {parts}"
    print(line, file=sys.stdout, flush=True)
    return line


def levels_digest(runs: pd.DataFrame) -> str:
    """Hash of the runs' level labels: they come from the rating sheets, so a changed
    sheet must redo a stage that copies them even when no export changed."""
    from pipeline.tables import sha256_bytes
    return sha256_bytes(str(list(zip(runs["trial_id"], runs["level"].astype(str)))).encode())


# --- run signals -------------------------------------------------------------

def load_run(signals_file: Path) -> tuple[dict, list[dict], dict[str, np.ndarray]]:
    """A run's metadata, its channels' metadata and its SI signals (float64)."""
    table = pq.read_table(signals_file)
    prov = read_provenance(signals_file) or {}
    signals = {name: table.column(name).to_numpy().astype(np.float64) for name in table.column_names}
    return prov["run"], prov["channels"], signals


def _triangle(channels: list[dict], location: str) -> list[dict]:
    return [c for c in channels if c["location"] == location and c["quantity"] == "acceleration" and c["axis"] == "z"]


def derived_channels(channels: list[dict], signals: dict[str, np.ndarray],
                     seat_reference: tuple[float, float]) -> dict[str, dict]:
    """Derived rigid-body channels of a run (see ``pipeline.signal.kinematics``).

    - ``floor_z``, ``floor_pitch``, ``floor_roll``: from the seat-base triangle
      (the floor), vertical at ``seat_reference`` (m/s^2) and angles (rad/s^2);
    - ``seat_z``, ``seat_pitch``, ``seat_roll``: from the seat-cushion triangle;
    - ``pad_z``, ``pad_pitch``, ``pad_roll``: from the four pad accelerometers.

    Returns name -> {"data", "quantity" ('linear'|'angular'), "axis", "location",
    "unit", "clipped_samples", "from", "combination"}; "combination" maps each
    member channel's name to its coefficient (``data`` is that linear
    combination of the members' signals). A group with too few or collinear
    sensors is left out (its absence is visible in the tables).
    """
    groups = {
        "floor": _triangle(channels, "seat_base") or _triangle(channels, "floor"),
        "seat": _triangle(channels, "seat_surface"),
        "pad": [c for c in _triangle(channels, "pad") if c.get("corner")],
    }
    out: dict[str, dict] = {}
    for prefix, members in groups.items():
        if len(members) < 3 or (prefix == "pad" and len({c["corner"] for c in members}) < 4):
            continue
        acc = np.vstack([signals[c["name"]] for c in members])
        xy = np.array([[c["x"], c["y"]] for c in members])
        try:
            rows = pad_motion_operator(xy) if prefix == "pad" else plane_motion_operator(xy, seat_reference)
        except ValueError:
            continue
        # pad_motion / plane_motion from one fit per group; elementwise (a matrix product starts BLAS threads)
        motion = {part: sum(c * a for c, a in zip(row, acc)) for part, row in rows.items()}
        clipped = int(sum(c["clipped_samples"] for c in members))
        names = ",".join(c["name"] for c in members)
        for part, data in motion.items():
            angular = part != "z"
            out[f"{prefix}_{part}"] = {
                "data": data, "quantity": "angular" if angular else "linear",
                "axis": {"z": "z", "pitch": "ry", "roll": "rx"}[part], "location": prefix,
                "unit": "rad/s^2" if angular else "m/s^2", "clipped_samples": clipped, "from": names,
                "combination": {c["name"]: float(k) for c, k in zip(members, rows[part])},
            }
    return out


def json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    raise TypeError(type(obj))


def dumps(obj) -> str:
    return json.dumps(obj, default=json_default, sort_keys=True)
