"""Stage ``predicted``: discomfort_curves.parquet -> predicted_dci.parquet (thesis 7.3.1, Tables 7.2-7.4).

Reads the measured discomfort curves (stage ``statistics``) and the thesis's
Tables 7.2-7.4 (package data ``pipeline/reference/thesis_tables_7_2_to_7_4_predicted_dci.csv``;
another file may be given), computes :func:`pipeline.stats.predicted.predicted_dci` (the
integrated 10-DOF model's seat response to the thesis's road input, read
through our curves) and writes ``predicted_dci.parquet`` with provenance. Skipped
when the table carries the cache key of the same inputs and settings.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline import reference
from pipeline.errors import InputError
from pipeline.stages.common import summary as summary_line
from pipeline.stats import predicted as pred
from pipeline.tables import cache_key, is_current, provenance, sha256_file, write_table

STAGE = "predicted"
INPUT = "discomfort_curves.parquet"
TABLE = "predicted_dci"


def run(out_dir: Path, *, force: bool = False, thesis_csv: Path | None = None, extrapolate: bool = True) -> dict:
    """Write ``out_dir/predicted_dci.parquet``; one summary line. Returns counts.

    The road inputs and the model are the thesis's (:mod:`pipeline.stats.predicted`): no study setting.
    """
    out_dir = Path(out_dir)
    src = out_dir / INPUT
    if not src.exists():
        raise InputError(str(src), "", "not found: run `python -m pipeline statistics` first")
    thesis_csv = Path(thesis_csv) if thesis_csv is not None else pred.THESIS_CSV
    sources = [{"path": INPUT, "sha256": sha256_file(src)}]
    if thesis_csv.exists():
        packaged = thesis_csv.resolve() == pred.THESIS_CSV.resolve()
        sources.append({"path": reference.name(pred.THESIS_FILE) if packaged else str(thesis_csv),
                        "sha256": sha256_file(thesis_csv)})
    params = {"model": pred.MODEL, "occupant": pred.OCCUPANT, "output": pred.OUTPUT,
              "road_input_ms2": dict(pred.ROAD_INPUT_MS2),
              "road_input_definition": "RMS vertical acceleration at each pad, rig pattern of the mode",
              "interpolation": "linear in log10 seat RMS through the mean curve (mean rating vs mean seat RMS "
                               "per level)", "extrapolate": bool(extrapolate)}
    key = cache_key(STAGE, params, sources)
    out = out_dir / f"{TABLE}.parquet"
    if not force and is_current([out], key):
        summary_line(STAGE, status="up to date, not recomputed")
        return {"skipped": True, "path": out}
    curves = pd.read_parquet(src)
    thesis = pred.read_thesis(thesis_csv)
    table = pred.predicted_dci(curves, thesis, extrapolate=extrapolate)
    write_table(table, out, provenance(STAGE, TABLE, sources, params))
    with_dci = int(table["predicted_dci"].notna().sum())
    summary_line(STAGE, rows=len(table), with_dci=with_dci, extrapolated=int(table["extrapolated"].sum()),
                 thesis_rows_matched=int((table["predicted_dci"].notna() & table["thesis_dci"].notna()).sum()),
                 tables_written=f"{TABLE}.parquet")
    return {"skipped": False, "rows": len(table), "with_dci": with_dci, "path": out}
