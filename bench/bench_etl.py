"""Benchmark: extract + metrics throughput against the floor of merely parsing.

Writes a few hundred realistic exports (17 s at 200/s, the study's 14 channels,
base64 float32; from the toy simulated study), then times, each in a fresh
process with the same number of workers:

  floor   : parse every export into arrays with the same parser (parse_export)
  extract : the extract stage (parse, validate, SI, write signals and tables,
            and, in the same pass, each run's metric rows: derived channels,
            weightings, RMS/VDV/MTVV for the default settings)
  metrics : the metrics stage on the fresh folder, as `make all` runs it
            (gathers those rows into trial_metrics.parquet; it would recompute
            from signals/ a run whose rows were made for other settings)

and prints MB/s, runs/s, the ratio to the floor, peak memory per process, and
the same for a study of a third of the size (memory must not grow with files).
With REPEATS > 1 each of the three is run that many times (each time in a
fresh process, extract into a fresh folder) and the fastest run is kept, for
the floor as for the stages: a shared machine's noise only ever adds time.
Usage: python bench/bench_etl.py [N_FILES] [JOBS] [REPEATS]
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
what, raw, out, jobs = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
t0 = time.perf_counter()
if what == "floor":
    from pipeline.io.dynosoft import parse_export
    from pipeline.parallel import map_items
    files = sorted((raw / "dynosoft").rglob("*.xml"))
    def parse(p):
        e = parse_export(Path(p).read_bytes(), str(p))
        return sum(c.data.size for c in e.channels)
    n = sum(map_items(parse, [str(f) for f in files], jobs=jobs))  # fork start: __main__.parse is there
else:
    from pipeline.config import StudyConfig
    from pipeline.io.layout import discover
    from pipeline.stages import extract, metrics
    if what == "extract":
        extract.run(discover(raw), out, jobs=jobs)
    else:
        metrics.run(out, StudyConfig(), jobs=jobs)  # a fresh folder, as `make all` on a new study
dt = time.perf_counter() - t0
me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
print("RESULT " + json.dumps({"seconds": dt, "self_mb": me.ru_maxrss / 1024, "worker_mb": kids.ru_maxrss / 1024,
                              "cores_busy": cpu / dt, "cpu_seconds": cpu}))
"""


def write_study(raw: Path, n_files: int, encoding: str = "base64-float32-le") -> int:
    from pipeline.io.dynosoft import make_export, write_export
    from pipeline.simulate.toy import amplitude_for_seat_rms, run_signals

    rng = np.random.default_rng(0)
    total = 0
    for i in range(n_files):
        mode = ("heave", "pitch", "roll")[i % 3]
        f = 1.0 + (i % 15)
        amp = amplitude_for_seat_rms(mode, f, 0.4)
        e = make_export(f"B{i:04d}", mode, f, 17.0, 2.0, run_signals(mode, f, amp, 17.0, 2.0, rng),
                        occupant_id="P1")
        path = raw / "dynosoft" / f"B{i:04d}.xml"
        write_export(e, path, encoding=encoding)
        total += path.stat().st_size
    return total


def child(what: str, raw: Path, out: Path, jobs: int) -> dict:
    res = subprocess.run([sys.executable, "-c", CHILD, what, str(raw), str(out), str(jobs)],
                         capture_output=True, text=True, check=True)
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[7:])


def fastest(runs: list[dict]) -> dict:
    return min(runs, key=lambda r: r["seconds"])


def bench(n_files: int, jobs: int, encoding: str, repeats: int = 1) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw"
        size = write_study(raw, n_files, encoding)
        floors, exts, mets = [], [], []
        for k in range(repeats):
            out = Path(tmp) / f"out{k}"
            floors.append(child("floor", raw, out, jobs))
            exts.append(child("extract", raw, out, jobs))
            mets.append(child("metrics", raw, out, jobs))
        floor, ext, met = fastest(floors), fastest(exts), fastest(mets)
    mb = size / 1e6
    etl = ext["seconds"] + met["seconds"]
    print(f"\n{n_files} exports ({encoding}), {mb:.1f} MB, jobs={jobs}")
    for name, r in (("parse floor", floor), ("extract", ext), ("metrics", met)):
        print(f"  {name:12s} {r['seconds']:7.2f} s  {mb / r['seconds']:7.1f} MB/s  {n_files / r['seconds']:7.1f} runs/s"
              f"  peak RSS main {r['self_mb']:6.0f} MB, largest worker {r['worker_mb']:6.0f} MB,"
              f" cores busy {r['cores_busy']:.2f}")
    print(f"  extract+metrics {etl:.2f} s = {etl / floor['seconds']:.2f} x the parse floor"
          f" (extract alone {ext['seconds'] / floor['seconds']:.2f} x; target 1.5 x)")
    return {"files": n_files, "mb": mb, "floor": floor["seconds"], "etl": etl,
            "floor_cpu": floor["cpu_seconds"], "etl_cpu": ext["cpu_seconds"] + met["cpu_seconds"],
            "peak_mb": max(ext["self_mb"], ext["worker_mb"], met["self_mb"], met["worker_mb"])}


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    jobs = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    for encoding in ("base64-float32-le", "text"):
        small = bench(max(10, n // 3), jobs, encoding, repeats)
        big = bench(n, jobs, encoding, repeats)
        # The difference between the two sizes removes the fixed start-up (imports, worker start).
        df = big["files"] - small["files"]
        floor_ms = (big["floor"] - small["floor"]) / df * 1e3
        etl_ms = (big["etl"] - small["etl"]) / df * 1e3
        print(f"\n[{encoding}] per additional export: parse floor {floor_ms:.2f} ms, extract+metrics {etl_ms:.2f} ms"
              f" = {etl_ms / floor_ms:.2f} x the floor (target 1.5 x); "
              f"{(big['mb'] - small['mb']) / (big['etl'] - small['etl']):.1f} MB/s, {1e3 / etl_ms:.0f} runs/s")
        # CPU time (all processes) per additional export: what the wall figures cost, less sensitive to a
        # shared machine's other work than wall time (with two workers busy, wall is about half of it).
        floor_cpu = (big["floor_cpu"] - small["floor_cpu"]) / df * 1e3
        etl_cpu = (big["etl_cpu"] - small["etl_cpu"]) / df * 1e3
        print(f"[{encoding}] CPU per additional export: parse floor {floor_cpu:.2f} ms, extract+metrics "
              f"{etl_cpu:.2f} ms = {etl_cpu / floor_cpu:.2f} x")
        print(f"[{encoding}] peak memory: {small['peak_mb']:.0f} MB for {small['files']} files, "
              f"{big['peak_mb']:.0f} MB for {big['files']} files (must not grow with the number of files)")
