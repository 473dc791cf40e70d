"""Benchmark: each stage's wall time on a full run, and the no-change rebuild against it.

Runs ``python -m pipeline all`` into an empty processed folder, timing each
stage by the moment its summary line is printed (the first stage includes the
interpreter's start), then runs it again with nothing changed and prints that
rebuild's wall time as a percentage of the full run. The total "after
generation except the discrepancy stage" is printed beside the discrepancy
stage (the issue's targets: at most 45 s on 24 participants, the rebuild at
most 5 % of the full run).

Usage: python bench/bench_stages.py [--raw DIR] [--participants N] [--jobs N] [--keep DIR]
(default: the 6-participant SIMULATED study generated into a temporary folder; ``--raw DIR``
times an existing study, e.g. one of 24 participants).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.stages.registry import STAGES


def timed_all(raw: Path, out: Path, reports: Path, jobs: int) -> tuple[float, list[tuple[str, float, str]]]:
    """Wall time of ``pipeline all`` and, per stage summary line, (stage, seconds since the previous one, line)."""
    cmd = [sys.executable, "-u", "-m", "pipeline", "all", "--raw", str(raw), "--out", str(out),
           "--reports", str(reports), "--jobs", str(jobs), "--keep-going"]
    names = {s.name for s in STAGES}
    t0 = time.perf_counter()
    last, stages = t0, []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as proc:
        for line in proc.stdout:
            name = line.split(":", 1)[0]
            if name in names:
                now = time.perf_counter()
                if stages and stages[-1][0] == name:  # a stage's second line (discrepancy prints two)
                    stages[-1] = (name, stages[-1][1] + now - last, line.strip())
                else:
                    stages.append((name, now - last, line.strip()))
                last = now
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"bench_stages: `{' '.join(cmd)}` exited with {proc.returncode}")
    return wall, stages


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--raw", type=Path, help="an existing raw study (default: simulate one)")
    ap.add_argument("--participants", type=int, default=6, help="participants of the simulated study (default 6)")
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                    else (os.cpu_count() or 1))
    ap.add_argument("--keep", type=Path, help="write the processed tables and reports here (default: temporary)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        raw = args.raw
        if raw is None:
            raw = tmp / "raw"
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pipeline", "simulate-study", "--raw", str(raw), "--participants",
                            str(args.participants), "--jobs", str(args.jobs)], check=True, stdout=subprocess.DEVNULL)
            print(f"bench_stages: simulated {args.participants} participants in {time.perf_counter() - t0:.1f} s "
                  "(not timed below)")
        work = args.keep or tmp
        out, reports = work / "processed", work / "reports"
        for d in (out, reports):
            if d.exists() and any(d.iterdir()):
                raise SystemExit(f"bench_stages: {d} is not empty (a full run needs empty folders)")
        n = sum(1 for _ in (raw / "dynosoft").rglob("*.xml")) if (raw / "dynosoft").exists() else 0
        full, stages = timed_all(raw, out, reports, args.jobs)
        print(f"bench_stages: {raw} ({n} exports), --jobs {args.jobs}: full run {full:.1f} s")
        for name, sec, _line in stages:
            print(f"  {name:<17} {sec:7.1f} s")
        rest = sum(sec for name, sec, _ in stages if name != "discrepancy")
        disc = sum(sec for name, sec, _ in stages if name == "discrepancy")
        print(f"  every stage but discrepancy: {rest:.1f} s; discrepancy: {disc:.1f} s")
        again, stages2 = timed_all(raw, out, reports, args.jobs)
        print(f"bench_stages: no-change rebuild {again:.1f} s = {100 * again / full:.1f} % of the full run")
        for name, sec, line in stages2:
            print(f"  {name:<17} {sec:7.1f} s  {line.split(':', 1)[1].strip()[:90]}")


if __name__ == "__main__":
    main()
