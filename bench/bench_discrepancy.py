"""Benchmark of the discrepancy workflow on one study's characterisation data.

    python bench/bench_discrepancy.py [--bootstrap 19] [--suite] [--jobs 2]

Data: the characterisation protocol (4 modes: heave, pitch, roll, pitch-roll;
0.25-20 Hz in 0.25 Hz steps = 80 frequencies; 80 mm/s peak pad velocity;
3-4 paths per mode = 1040 points), generated from the 10-DOF model with
51 kg ballast plus hidden effects (a powertrain mode, a seat-frame mode,
tyre damping) and 3 % log-magnitude noise (coherence column consistent with
it).  Prints the time of a full run (fit, held-out checks, parametric
bootstrap with the given number of replicates), the verdict and the gap.
Then the same on the default simulated study's characterisation
(``data/processed/transmissibility.parquet``, when ``make all`` has run).
``--suite`` also runs a small hidden-effect suite and prints its confusion
matrix.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.discrepancy import candidates as C  # noqa: E402
from pipeline.discrepancy.report import verdict_text  # noqa: E402
from pipeline.discrepancy.select import Settings, run  # noqa: E402
from tests.discrepancy import synthetic as S  # noqa: E402
from tests.discrepancy.suite import confusion_text, run_suite  # noqa: E402

PATHS = {
    "heave": ("floor/pad", "seat/pad", "seat/floor"),
    "pitch": ("floor_pitch/pad_pitch", "seat_pitch/pad_pitch", "floor/pad_pitch", "seat/floor_pitch"),
    "roll": ("floor_roll/pad_roll", "floor/pad_roll", "seat/floor"),
    "pitch-roll": ("floor_pitch/pad_pitch", "floor_roll/pad_roll", "seat/floor"),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bootstrap", type=int, default=19)
    ap.add_argument("--suite", action="store_true", help="also run a small hidden-effect suite")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--per-effect", type=int, default=2, help="suite: cases per candidate effect")
    ap.add_argument("--nulls", type=int, default=6, help="suite: null cases")
    ap.add_argument("--negatives", type=int, default=2, help="suite: negative controls")
    a = ap.parse_args(argv)
    ctx = C.Context("ballast:51")
    freqs = np.round(np.arange(0.25, 20.001, 0.25), 3)
    sk = S.design(freqs, (80.0,), PATHS)
    hidden = [(C.get_effect("powertrain_mode", ctx), (150.0, 12.2, 0.12, 1.05)),
              (C.get_effect("seat_cushion_mode", ctx), (14.0, 0.9, 1.0, 0.6, 0.9)),
              (C.get_effect("tyre_damping", ctx), (500.0,))]
    tab = S.synthesise(ctx, hidden, sk, sigma=0.03, seed=7)
    print(f"bench_discrepancy: {len(tab)} points ({len(PATHS)} modes x {freqs.size} frequencies x paths), "
          f"hidden: {', '.join(e.name for e, _ in hidden)}; cores busy: load {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    t0 = time.perf_counter()
    res = run(tab, "ballast:51", Settings(n_bootstrap=a.bootstrap, seed=1))
    dt = time.perf_counter() - t0
    print(verdict_text(res))
    print(f"full run: {dt:.1f} s (bootstrap {a.bootstrap} replicates)")
    study = Path(__file__).resolve().parents[1] / "data" / "processed" / "transmissibility.parquet"
    if study.exists():   # the default simulated study's characterisation (make all)
        import pandas as pd

        from pipeline.discrepancy.gap import normalise

        d = normalise(pd.read_parquet(study), characterisation_only=True)
        t0 = time.perf_counter()
        res = run(d, "ballast:51", Settings(n_bootstrap=a.bootstrap, seed=0), normalised=True)
        print(f"\n{study} ({len(d)} characterisation points):")
        print(verdict_text(res))
        print(f"full run on the study: {time.perf_counter() - t0:.1f} s (bootstrap {a.bootstrap} replicates)")
    if a.suite:
        cases = S.hidden_effect_cases(n_per_effect=a.per_effect, n_null=a.nulls, n_negative=a.negatives, seed=11)
        t0 = time.perf_counter()
        results = run_suite(cases, jobs=a.jobs, n_bootstrap=5)
        print(confusion_text(results))
        print(f"suite: {len(cases)} cases in {time.perf_counter() - t0:.1f} s with {a.jobs} jobs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
