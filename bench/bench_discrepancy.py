"""Benchmark of the discrepancy workflow on draws from the independent reference car.

    python bench/bench_discrepancy.py [--draws 150] [--seed 2026] [--bootstrap 5] [--jobs 2]

The reference car (``tests/discrepancy/refcar``: its own matrices, several structural variants per
effect class, Coulomb friction integrated in the time domain, written without the candidate
library) hides one or two effects per draw, or none (nulls), or a sensor artefact (negative
controls), with random occupants, modes, paths, phase/coherence, noise 1-5 % and amplitude levels
(``refcar.draw_suite``; the seed is fixed for the record, ``--seed`` draws fresh ones).  Prints the
confusion matrix by class and by variant, the headline rates against the issue's targets, and the
time per draw.  Then the workflow's time on the default simulated study's characterisation
(``data/processed/transmissibility.parquet``, when ``make all`` has run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.discrepancy.report import verdict_text  # noqa: E402
from pipeline.discrepancy.select import Settings, run  # noqa: E402
from tests.discrepancy import refcar  # noqa: E402
from tests.discrepancy.suite import rates, report_text, run_suite  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=150)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--bootstrap", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", type=Path, help="also write every draw's result here")
    a = ap.parse_args(argv)
    cases = refcar.draw_suite(a.draws, a.seed)
    print(f"bench_discrepancy: {a.draws} draws from the independent reference car (seed {a.seed}), "
          f"bootstrap {a.bootstrap}, {a.jobs} jobs; load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    t0 = time.perf_counter()
    results = run_suite(cases, jobs=a.jobs, n_bootstrap=a.bootstrap)
    print(report_text(results))
    print(f"suite: {len(cases)} draws in {time.perf_counter() - t0:.0f} s")
    if a.json:
        a.json.write_text(json.dumps({"rates": rates(results), "results": results}, indent=1, default=str))
    study = ROOT / "data" / "processed" / "transmissibility.parquet"
    if study.exists():   # the default simulated study's characterisation (make all)
        import pandas as pd

        from pipeline.discrepancy.gap import normalise

        d = normalise(pd.read_parquet(study), characterisation_only=True)
        t0 = time.perf_counter()
        res = run(d, "ballast:51", Settings(n_bootstrap=19, seed=0), normalised=True)
        print(f"\n{study} ({len(d)} characterisation points):")
        print(verdict_text(res))
        print(f"one study's characterisation: {time.perf_counter() - t0:.1f} s (bootstrap 19 replicates)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
