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
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import InputError, Rejection
from pipeline.signal.kinematics import pad_motion_operator, plane_motion_operator
from pipeline.tables import META_KEY, atomic_write_bytes, provenance, read_provenance, write_error, write_table

REJECTED = "rejected.parquet"
REJECTED_COLUMNS = ["source", "location", "stage", "reason", "severity", "trial_id"]
SHOWN_REASONS = 5  # how many reasons a stage prints on the console; the rest are in rejected.parquet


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


def read_rejected(out_dir: Path) -> pd.DataFrame:
    """``rejected.parquet`` of ``out_dir`` (empty, with its columns, when there is none yet)."""
    path = Path(out_dir) / REJECTED
    table = pd.read_parquet(path) if path.exists() else pd.DataFrame(columns=REJECTED_COLUMNS)
    for c in REJECTED_COLUMNS:  # a table from before a column was added
        if c not in table.columns:
            table[c] = ""
    return table[REJECTED_COLUMNS]


def update_rejected(out_dir: Path, stage: str, rows: list[dict], announce: bool = True) -> pd.DataFrame:
    """Replace this stage's rows in ``rejected.parquet`` (atomically) and say the first reasons on the console."""
    path = Path(out_dir) / REJECTED
    old = read_rejected(out_dir)
    old = old[old["stage"] != stage]
    new = pd.DataFrame(rows, columns=REJECTED_COLUMNS).astype(object).fillna({"trial_id": ""})
    table = pd.concat([old, new], ignore_index=True) if len(old) else new
    table = table.astype({c: "string" for c in REJECTED_COLUMNS}).sort_values(
        ["stage", "source", "location"], kind="stable").reset_index(drop=True)
    write_table(table, path, provenance("rejected", "rejected", [], {}))
    if announce:
        say_reasons(stage, new, path)
    return table


def say_reasons(stage: str, rows: pd.DataFrame, path: Path, shown: int = SHOWN_REASONS) -> None:
    """Print a stage's first rejections and reports (file, where, why) and where the rest are, on stderr."""
    if not len(rows):
        return
    for severity in ("rejected", "reported"):
        sel = rows[rows["severity"] == severity]
        if not len(sel):
            continue
        print(f"{stage}: {len(sel)} {severity}" + (f" (the first {shown}):" if len(sel) > shown else ":"),
              file=sys.stderr)
        for r in sel.head(shown).itertuples():
            where = f"{r.source}: {r.location}" if r.location else f"{r.source}"
            print(f"  {where}: {r.reason}", file=sys.stderr)
    print(f"  every reason: {path} (and the report's Counts section, index.html#counts)", file=sys.stderr,
          flush=True)


def stage_rejections(out_dir: Path, stage: str) -> dict[str, int]:
    """How many rows of ``rejected.parquet`` a stage left, by severity (for a stage that is up to date)."""
    table = read_rejected(out_dir)
    sel = table[table["stage"] == stage]
    return {s: int((sel["severity"] == s).sum()) for s in ("rejected", "reported")}


@contextmanager
def writing(path: Path):
    """Turn an OSError while writing ``path`` (disk full, permission) into a
    :class:`~pipeline.tables.WriteError` naming it, with the system's own words."""
    try:
        yield
    except OSError as err:
        raise write_error(err, path) from err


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

def rows_file(signals_file: Path, kind: str, parameters_key: str) -> Path:
    """``signals/<sha>.parquet`` -> ``signals/<sha>.<kind>-<key>.arrow``: a run's stored rows of one kind
    (``metrics``, ``transmissibility``) for one settings key; whether they exist is one ``stat``, and the
    file's metadata holds the whole key and the export's hash."""
    signals_file = Path(signals_file)
    return signals_file.with_name(f"{signals_file.stem}.{kind}-{parameters_key[:16]}.arrow")


def _rows_meta(source_sha256: str, parameters_key: str) -> bytes:
    return json.dumps({"source_sha256": source_sha256, "parameters_key": parameters_key}, sort_keys=True).encode()


def store_rows(path: Path, table: pa.Table, source_sha256: str, parameters_key: str) -> None:
    """Write a run's rows (Arrow IPC) to ``path`` atomically, stamped with its export's hash and the key."""
    table = table.replace_schema_metadata({META_KEY: _rows_meta(source_sha256, parameters_key)})
    sink = pa.BufferOutputStream()
    with pa.ipc.new_file(sink, table.schema) as writer:
        writer.write_table(table)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def stored_rows(path: Path, source_sha256: str, parameters_key: str) -> pa.Table | None:
    """The rows :func:`store_rows` wrote for this export and key (without the stamp), or None."""
    try:
        with pa.memory_map(str(path)) as source:
            reader = pa.ipc.open_file(source)
            if (reader.schema.metadata or {}).get(META_KEY) != _rows_meta(source_sha256, parameters_key):
                return None
            return reader.read_all().replace_schema_metadata(None)
    except (OSError, pa.ArrowInvalid):
        return None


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
