"""Write this example: a SIMULATED characterisation session of an MTS four-post rig, logged as one MDF4 file.

The runs are the toy study's (``pipeline.simulate.toy``: closed-form SDOF physics, SIMULATED), three
heave sines with a 51 kg ballast on the seat, written one after another with 2 s of rest between
them into ``recordings/session-2024-03-01.mf4`` by asammdf, under the names a logger would give
them; ``channels.toml`` says what each is and ``runs.csv`` where each run starts and ends. The pad
drive is not in the run sheet: the pipeline measures it from the pad displacement channels.

    .venv/bin/python docs/formats/examples/mts-mdf4/make_example.py OUT

writes the whole example into ``OUT``, a folder that must not exist or be empty (raw data is never
overwritten: ``pipeline.io.layout.new_raw_folder``), with this folder's channels.toml, README.md,
SIMULATED.txt and this script beside what it generates; the committed example is such an ``OUT``.
"""

from __future__ import annotations

import csv
import shutil
import sys
import tempfile
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
from asammdf import MDF, Signal

from pipeline.errors import InputError
from pipeline.io.dynosoft import read_export
from pipeline.io.layout import new_raw_folder
from pipeline.simulate.toy import write_toy_study

HERE = Path(__file__).parent
LOGGER = {  # contract channel -> the logger's channel name
    **{f"{c}_PAD_ACC": f"MTS_{c}_Acc" for c in ("FL", "FR", "RL", "RR")},
    **{f"{c}_PAD_DISP": f"MTS_{c}_Disp" for c in ("FL", "FR", "RL", "RR")},
    **{f"A{i}": f"SeatBase_{i}" for i in (1, 2, 3)},
    **{f"A{i}": f"Cushion_{i - 3}" for i in (4, 5, 6)},
}
REST_S = 2.0
START = datetime(2024, 3, 1, 9, 30, tzinfo=timezone.utc)


def write(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw"
        write_toy_study(raw, participants=1, seed=11, frequencies={"heave": (2.0,)}, characterisation_hz=(1.0, 2.5, 5.0))
        runs = sorted((read_export(p) for p in (raw / "dynosoft").rglob("CHAR-heave-*.xml")), key=lambda e: e.frequency_hz)
    rate = runs[0].sample_rate_hz
    rest = int(REST_S * rate)
    pieces, rows, t = {name: [] for name in LOGGER.values()}, [], 0.0
    for k, e in enumerate(runs):
        for ch in e.channels:
            pieces[LOGGER[ch.name]] += [np.zeros(rest), ch.file_values()]  # at rest between runs
        start = t + REST_S
        rows.append({"file": "session-2024-03-01.mf4", "trial_id": f"CHAR-heave-{e.frequency_hz:g}Hz",
                     "mode": e.mode, "wave_type": e.wave_type, "frequency_hz": f"{e.frequency_hz:g}",
                     "ramp_s": f"{e.ramp_s:g}", "start_s": f"{start:g}", "end_s": f"{start + e.duration_s:g}",
                     "ballast_kg": f"{e.ballast_kg:g}", "notes": f"sweep point {k + 1} of {len(runs)}"})
        t = start + e.duration_s
    units = {LOGGER[ch.name]: ch.units for ch in runs[0].channels}
    n = len(np.concatenate(pieces[next(iter(pieces))]))
    time = np.arange(n) / rate
    mdf = MDF(version="4.10")
    mdf.header.start_time = START
    mdf.append([Signal(np.concatenate(v).astype(np.float32), time, name=name, unit=units[name])
                for name, v in pieces.items()])
    (out / "recordings").mkdir()
    mdf.save(out / "recordings" / "session-2024-03-01.mf4")
    mdf.close()
    for name in ("channels.toml", "README.md", "SIMULATED.txt", Path(__file__).name):
        shutil.copy(HERE / name, out / name)
    with open(out / "runs.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: make_example.py OUT (a folder that does not exist or is empty)")
    try:
        with new_raw_folder(argv[0]) as staging:
            write(staging)
    except InputError as err:
        raise SystemExit(f"error: {err}") from None


if __name__ == "__main__":
    main(sys.argv[1:])
