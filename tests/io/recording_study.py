"""Test support: a study of XML exports rewritten as a lab's recordings, with its channel map and run sheet.

:func:`convert` copies a raw study folder and replaces the exports of chosen
runs by recordings written with each format's own writer
(``recording_files``: asammdf, npTDMS, an RPC III writer of the documented
layout), under logger channel names (``LOG_A1`` ...), with a ``channels.toml``
and a ``runs.csv`` that say what the XML said. Several runs may go into one
long recording (a session), cut again by the run sheet's ``start_s``/``end_s``.
The exports are read with the XML reader only to learn what to write.
"""

from __future__ import annotations

import csv
import shutil
import sys
from datetime import datetime
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import recording_files as rf  # noqa: E402

from pipeline.io.dynosoft import read_export  # noqa: E402

SUFFIX = {"mdf4": ".mf4", "tdms": ".tdms", "rpc3": ".rsp", "rpc3-int16": ".rsp", "rpc3-library": ".tim"}
LOGGER = "LOG_{}"  # the logger's name for a contract channel
GAP_S = 1.5  # rest between the runs of one session recording


def channel_map_text(names) -> str:
    """A channels.toml for the logger names of the contract channels ``names``: volt channels with
    their sensitivity, positions as the exports give them."""
    lines = ["# what each logger channel is (docs/formats/channel-map.md)", "version = 1", ""]
    for name, spec in names.items():
        lines += ["[[channel]]", f'name = "{LOGGER.format(name)}"', f'role = "{name}"']
        if spec["units"] == "V":
            lines += [f"sensitivity_v_per_g = {spec['sensitivity']!r}", f"offset_v = {spec['offset']!r}"]
        lines += [f"x = {spec['x']!r}", f"y = {spec['y']!r}", f"z = {spec['z']!r}", ""]
    return "\n".join(lines)


def _channels(export) -> dict:
    return {LOGGER.format(c.name): (c.file_values(), c.units) for c in export.channels}


def _write(fmt: str, path: Path, channels: dict, rate: float, started: datetime) -> None:
    if fmt == "mdf4":
        rf.write_mdf4(path, channels, rate, start_time=started)
    elif fmt == "tdms":
        rf.write_tdms(path, channels, rate, start_time=started)
    elif fmt == "rpc3":
        rf.write_rpc3(path, channels, rate, data_type="FLOATING_POINT", pts_per_frame=128, frames_per_group=2)
    elif fmt == "rpc3-int16":
        rf.write_rpc3(path, channels, rate, data_type="SHORT_INTEGER", pts_per_frame=256)
    elif fmt == "rpc3-library":
        rf.write_rpc3_library(path, channels, rate)
    else:
        raise ValueError(fmt)


def convert(src: Path, dst: Path, plan: dict[str, str], sessions: dict[str, tuple[str, list[str]]] | None = None,
            *, give_amplitudes: bool = True) -> dict[str, str]:
    """Copy the raw study ``src`` to ``dst`` with the runs of ``plan`` (trial_id -> format) each in a
    recording of its own, and the runs of each ``sessions`` entry (name -> (format, trial_ids)) in
    one recording. Returns trial_id -> the recording's path relative to ``recordings/``."""
    shutil.copytree(src, dst)
    exports = {}
    for p in sorted((dst / "dynosoft").rglob("*.xml")):
        e = read_export(p)
        exports[e.test_id] = (p, e)
    wanted = dict(plan)
    for fmt, ids in (sessions or {}).values():
        wanted.update(dict.fromkeys(ids, fmt))
    missing = set(wanted) - set(exports)
    if missing:
        raise KeyError(f"no export for {sorted(missing)}")
    rec = dst / "recordings"
    rec.mkdir()
    rows, where, specs = [], {}, {}
    for c in exports[next(iter(wanted))][1].channels:
        specs[c.name] = {"units": c.units, "sensitivity": c.sensitivity_v_per_g, "offset": c.offset_v,
                         "x": c.x, "y": c.y, "z": c.z}

    def row(e, file, start=None, end=None, started=None):
        r = {"file": file, "trial_id": e.test_id, "mode": e.mode, "wave_type": e.wave_type,
             "frequency_hz": repr(e.frequency_hz), "ramp_s": repr(e.ramp_s), "duration_s": repr(e.duration_s),
             "start_s": "" if start is None else repr(start), "end_s": "" if end is None else repr(end),
             "started": started or e.started, "participant": e.occupant_id or "",
             "ballast_kg": "" if e.ballast_kg is None else repr(e.ballast_kg)}
        for a in e.actuators:
            r[f"amplitude_mm_{a.corner}"] = repr(a.amplitude_mm) if give_amplitudes else ""
            r[f"phase_deg_{a.corner}"] = repr(a.phase_deg) if give_amplitudes else ""
        return r

    for tid, fmt in plan.items():
        path, e = exports[tid]
        name = f"{tid}{SUFFIX[fmt]}"
        _write(fmt, rec / name, _channels(e), e.sample_rate_hz, datetime.fromisoformat(e.started).astimezone())
        rows.append(row(e, name))
        where[tid] = name
        path.unlink()
    for session, (fmt, ids) in (sessions or {}).items():
        parts, t, rate = [], 0.0, exports[ids[0]][1].sample_rate_hz
        name = f"{session}{SUFFIX[fmt]}"
        for tid in ids:
            path, e = exports[tid]
            gap = int(round(GAP_S * rate))
            chans = _channels(e)
            parts.append({k: np.concatenate([np.zeros(gap), v]) for k, (v, _u) in chans.items()})
            start = t + gap / rate
            rows.append(row(e, name, start, start + e.n_samples / rate))
            t = start + e.n_samples / rate
            where[tid] = name
            path.unlink()
        units = {k: u for k, (_v, u) in _channels(exports[ids[0]][1]).items()}
        joined = {k: (np.concatenate([p[k] for p in parts]), units[k]) for k in units}
        _write(fmt, rec / name, joined, rate, datetime.fromisoformat(exports[ids[0]][1].started).astimezone())
    (dst / "channels.toml").write_text(channel_map_text(specs), encoding="utf-8")
    with open(dst / "runs.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return where
