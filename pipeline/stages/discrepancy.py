"""Stage ``discrepancy``: measured transmissibility -> ``effects.json``, residual tables, figures (issue 6).

Runs :func:`pipeline.discrepancy.select.run` on a measured table (the ETL's
``transmissibility.parquet``, characterisation rows by default, or a CSV
``mode, path, frequency_hz, magnitude[, phase_deg, coherence,
input_amplitude_mm]``) and writes ``effects.json``, ``residuals.parquet`` /
``.csv``, ``cells.csv`` and the figures (:mod:`pipeline.discrepancy.report`).
``all`` runs it on ``data/processed/transmissibility.parquet`` into
``reports/discrepancy/`` with the characterisation protocol's 51 kg ballast;
``python -m pipeline discrepancy`` on any file.  Skipped when ``effects.json``
carries the cache key of the same input, settings and code (``force`` redoes
it); a table without characterisation runs gets a summary line saying so.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from pipeline.config import DEFAULT_CHARACTERISATION_OCCUPANT
from pipeline.errors import InputError
from pipeline.io.layout import is_simulated
from pipeline.stages.common import summary as summary_line
from pipeline.tables import cache_key, sha256_file

STAGE = "discrepancy"
INPUT = "transmissibility.parquet"
FOLDER = "discrepancy"


def read_measured(path) -> pd.DataFrame:
    """The measured table: Parquet (the ETL's) or CSV; a clear error naming the file otherwise."""
    p = Path(path)
    if not p.exists():
        raise InputError(str(p), "", "measured file not found")
    if p.suffix.lower() in (".parquet", ".pq"):
        return pd.read_parquet(p)
    if p.suffix.lower() == ".csv":
        return pd.read_csv(p)
    raise InputError(str(p), "", "expected a .parquet (ETL transmissibility table) or a .csv file")


def _current(effects: Path, key: str) -> bool:
    if not effects.exists():
        return False
    try:
        doc = json.loads(effects.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return doc.get("provenance", {}).get("cache_key") == key and all(
        (effects.parent / f).exists() for f in doc.get("files", []))


def run(measured: Path, dest: Path, *, occupant: str = DEFAULT_CHARACTERISATION_OCCUPANT, n_bootstrap: int = 19,
        seed: int = 0,
        max_effects: int = 3, all_rows: bool = False, figures: bool = True, force: bool = False,
        simulated: bool = False) -> dict:
    """Write ``dest/effects.json`` and the rest; print the verdict and one summary line.

    ``simulated``: the measurement is simulated (the raw folder's SIMULATED.txt): the figures and
    effects.json say so.

    Returns ``{"skipped", "verdict", "effects"}``.  Bad input raises
    :class:`pipeline.errors.InputError` naming the file and the reason.
    """
    from pipeline.discrepancy.gap import normalise
    from pipeline.discrepancy.report import verdict_text, write
    from pipeline.discrepancy.select import Settings, run as run_workflow

    measured, dest = Path(measured), Path(dest)
    params = {"occupant": occupant, "n_bootstrap": n_bootstrap, "seed": seed, "max_effects": max_effects,
              "all_rows": all_rows, "figures": figures, "simulated": simulated}
    table = read_measured(measured)
    sources = [{"path": measured.name, "sha256": sha256_file(measured)}]
    key = cache_key(STAGE, params, sources)
    if not force and _current(dest / "effects.json", key):
        doc = json.loads((dest / "effects.json").read_text(encoding="utf-8"))
        summary_line(STAGE, status="up to date, not recomputed", verdict=doc.get("verdict"))
        return {"skipped": True, "verdict": doc.get("verdict"), "effects": doc.get("effects")}
    if not all_rows and "kind" in table.columns and not (table["kind"] == "characterisation").any():
        summary_line(STAGE, status=f"skipped: no characterisation runs in {measured.name}")
        return {"skipped": True, "verdict": None, "effects": None}
    considered = table[table["kind"] == "characterisation"] if (not all_rows and "kind" in table.columns) else table
    try:
        data = normalise(table, characterisation_only=not all_rows)
        result = run_workflow(data, occupant, Settings(max_effects=max_effects, n_bootstrap=n_bootstrap, seed=seed),
                              normalised=True)
    except (ValueError, KeyError) as err:
        raise InputError(str(measured), "", str(err)) from err
    # nothing is lost: rows the workflow cannot use (no positive finite magnitude) are counted
    result["rows"] = {"read": int(len(table)), "considered": int(len(considered)), "used": int(len(data)),
                      "dropped_no_positive_magnitude": int(len(considered) - len(data))}
    doc = write(result, dest, with_figures=figures, stage=STAGE, sources=sources, parameters=params, key=key,
                simulated=simulated)
    print(verdict_text(result))
    summary_line(STAGE, rows_read=len(table), rows_used=len(data), rows_dropped=len(considered) - len(data),
                 effects_named=len(result["effects"]) - len(result["artefacts"]),
                 measurement_artefacts_named=len(result["artefacts"]),
                 gap=f"{result['baseline_gap']['gap']:.4f} -> {result['final_gap']['gap']:.4f}",
                 runtime_s=round(result["runtime_s"], 1), written=str(dest / "effects.json"))
    return {"skipped": False, "verdict": doc["verdict"], "effects": doc["effects"]}


def run_configured(measured: Path, dest: Path, config, *, force: bool = False, raw: Path | None = None,
                   **overrides) -> dict:
    """:func:`run` with the study's ``[discrepancy]`` settings (``pipeline.config``); ``overrides`` win.

    ``raw``: the raw study folder, if known (a SIMULATED.txt there marks the outputs as simulated)."""
    d = config.discrepancy
    if not d.enabled and not overrides.pop("ignore_disabled", False):
        summary_line(STAGE, status=f"disabled in {config.source or 'study.toml'} ([discrepancy] enabled = false)")
        return {"skipped": True, "verdict": None, "effects": None}
    settings = {"occupant": d.occupant, "n_bootstrap": d.bootstrap, "max_effects": d.max_effects,
                "simulated": is_simulated(raw)}
    settings.update({k: v for k, v in overrides.items() if v is not None})
    return run(measured, dest, force=force, **settings)
