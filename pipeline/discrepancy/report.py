"""Write the workflow's result: ``effects.json``, residual tables, figures, a printed verdict.

``write(result, out_dir)`` writes

- ``effects.json``: ``verdict``, ``baseline_gap``, ``steps`` (effect, its
  ``kind``: 'structural', 'drift' or 'artefact' (a measurement's calibration,
  not the vehicle), parameters with 95 % intervals, gap_before, gap_after,
  evidence), ``effects``, ``structural_effects``, ``artefacts``,
  ``rejected`` (candidate, step, reason), ``final_gap``, ``noise``,
  fingerprints and peak errors;
- ``residuals.csv`` and ``residuals.parquet``: one row per measured point with
  measured, baseline and final model magnitude, both ln-residuals and sigma;
- ``cells.csv``: chi2 per (path, band) before and after;
- ``figures/<mode>_<path>.png``: measured, baseline and final model per path
  and amplitude, with the residuals below (matplotlib, Agg backend).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from . import fingerprints as fpmod
from .candidates import ARTEFACT_NOTE
from .select import separation_phrase


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items() if not str(k).startswith("_")}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (set, frozenset)):
        return sorted(_clean(v) for v in o)
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, pd.DataFrame):
        return _clean(o.to_dict(orient="records"))
    return o


def to_json(result: dict) -> dict:
    return _clean(result)


def residual_table(result: dict) -> pd.DataFrame:
    prob = result["_problem"]
    Hb, Hf = prob.H([]), prob.H(result["_accepted"])
    d = prob.d
    t = d[[c for c in ("mode", "path", "frequency_hz", "amp", "band", "input_amplitude_mm", "magnitude")
           if c in d.columns]].copy()
    t["baseline"] = np.abs(Hb)
    t["final"] = np.abs(Hf)
    t["residual_baseline"] = np.log(t["magnitude"] / t["baseline"])
    t["residual_final"] = np.log(t["magnitude"] / t["final"])
    t["sigma"] = prob.sigma
    return t


SIMULATED_FOOTER = "SIMULATED DATA - not measurements of any car"


def gap_figure(result: dict, out_png, simulated: bool = False) -> Path:
    """The gap per path (RMS ln-residual) of the baseline, after each accepted effect, and of the final model."""
    from pipeline.report.figures import pyplot, save, watermark

    plt = pyplot()
    bars = [("baseline (nominal)", result["baseline_gap"])]
    bars += [(f"+ {s['effect']}", s["gap_after"]) for s in result["steps"]]
    paths = sorted(result["baseline_gap"]["by_path"])
    fig, ax = plt.subplots(figsize=(11, 4.2))
    w = 0.8 / len(bars)
    x = np.arange(len(paths))
    for i, (label, g) in enumerate(bars):
        ax.bar(x + i * w, [g["by_path"].get(p, np.nan) for p in paths], w, label=f"{label}: {g['gap']:.3f}")
    ax.axhline(result["noise"]["level"], color="k", ls="--", lw=1, label=f"noise {result['noise']['level']:.4f}")
    ax.set_yscale("log")
    ax.set_xticks(x + 0.4 - w / 2, paths, rotation=40, ha="right", fontsize=7)
    ax.set_ylabel("gap: RMS ln(|H_meas| / |H_model|)")
    ax.set_title("discrepancy workflow: the gap per path after each step", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))   # beside the bars, not over them
    fig.tight_layout(rect=(0, 0.03 if simulated else 0, 0.80, 1))
    if simulated:
        watermark(fig, SIMULATED_FOOTER)
    return save(fig, out_png, dpi=90)


def figures(result: dict, out_dir: Path, table: pd.DataFrame | None = None, simulated: bool = False) -> list[str]:
    """``figures/gap_by_path.png`` and one figure per (mode, path): measured, baseline, final, residuals.

    ``simulated``: the measured data is simulated; every figure says so."""
    from pipeline.report.figures import pyplot, save, watermark

    plt = pyplot()
    t = residual_table(result) if table is None else table
    fig_dir = Path(out_dir) / "figures"
    written = [str(gap_figure(result, fig_dir / "gap_by_path.png", simulated))]
    for (mode, path), s in t.groupby(["mode", "path"]):
        fig, (ax, axr) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
        for i, (amp, a) in enumerate(s.groupby("amp")):
            a = a.sort_values("frequency_hz")
            col = f"C{i}"
            ax.semilogy(a["frequency_hz"], a["magnitude"], "o", ms=3, color=col, label=f"measured {amp}")
            ax.semilogy(a["frequency_hz"], a["baseline"], "--", color=col, lw=1, label=f"baseline {amp}")
            ax.semilogy(a["frequency_hz"], a["final"], "-", color=col, lw=1.5, label=f"final {amp}")
            axr.plot(a["frequency_hz"], a["residual_baseline"], "--", color=col, lw=1)
            axr.plot(a["frequency_hz"], a["residual_final"], "-", color=col, lw=1.5)
            axr.fill_between(a["frequency_hz"], -2 * a["sigma"], 2 * a["sigma"], color="0.85", lw=0)
        axr.axhline(0, color="k", lw=0.5)
        ax.set_ylabel("|H|")
        ax.set_title(f"{mode}: {path}  ({result.get('verdict', '')[:60]})", fontsize=9)
        ax.legend(fontsize=6, ncol=2)
        axr.set_ylabel("ln(meas/model)")
        axr.set_xlabel("frequency (Hz)")
        fig.tight_layout(rect=(0, 0.03 if simulated else 0, 1, 1))
        if simulated:
            watermark(fig, SIMULATED_FOOTER)
        written.append(str(save(fig, fig_dir / f"{mode}_{path.replace('/', '_re_')}.png", dpi=90)))
    return written


def write(result: dict, out_dir, *, with_figures: bool = True, stage: str = "discrepancy", sources=(),
          parameters=None, key: str | None = None, simulated: bool = False) -> dict:
    """Write effects.json, the residual tables and the figures; every file atomically.

    ``sources`` (path, sha256) and ``parameters`` go into the provenance of
    residuals.parquet and of effects.json (``provenance``), with ``key`` (a
    cache key, :func:`pipeline.tables.cache_key`) when the caller has one.
    """
    from pipeline.tables import atomic_write_bytes, provenance, write_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = dict(parameters or {}, occupant=result.get("occupant"))
    prov = provenance(stage, "discrepancy_residuals", list(sources), params)
    if key is not None:
        prov["cache_key"] = key
    t = residual_table(result)
    atomic_write_bytes(out / "residuals.csv", t.to_csv(index=False).encode())
    write_table(t, out / "residuals.parquet", prov)
    prob = result["_problem"]
    cb = fpmod.cells(prob.d, t["residual_baseline"].to_numpy(), prob.sigma, prob.noise.dof).assign(model="baseline")
    cf = fpmod.cells(prob.d, t["residual_final"].to_numpy(), prob.sigma, prob.noise.dof).assign(model="final")
    atomic_write_bytes(out / "cells.csv", pd.concat([cb, cf]).to_csv(index=False).encode())
    doc = to_json(result)
    files = ["effects.json", "residuals.csv", "residuals.parquet", "cells.csv"]
    if with_figures:
        figs = figures(result, out, t, simulated)
        files += [str(Path(f).relative_to(out)) for f in figs]
    doc["files"] = files
    doc["simulated"] = bool(simulated)
    if simulated:
        doc["SIMULATED"] = SIMULATED_FOOTER
    doc["provenance"] = _clean(dict(prov, table="effects"))
    atomic_write_bytes(out / "effects.json", json.dumps(doc, indent=2).encode())
    return doc


def parameter_text(p: dict) -> str:
    """One fitted parameter as the verdict and the HTML report print it: value [95 % interval] unit."""
    return (f"{p['name']} = {p['value']:.4g} [{p['low']:.4g}, {p['high']:.4g}] {p['unit']}"
            f"{'' if p.get('identified', True) else ' (not identified)'}")


def alternative_text(a: dict) -> str:
    """An indistinguishable alternative: its BIC behind, its gap, and the measurement that separates it."""
    art = ARTEFACT_NOTE if a.get("kind") == "artefact" else ""
    return f"{a['effect']}{art}: dBIC +{a['d_bic_behind']:.1f}, gap {a['gap']:.2f} x noise; {_separated(a)}"


def explanation_text(a: dict) -> str:
    """An alternative whole explanation (``alternative_explanations``): its effects, BIC, gap, separation."""
    return f"{' + '.join(a['effects'])}: dBIC {a['d_bic_behind']:+.1f}, gap {a['gap']:.2f} x noise; {_separated(a)}"


def _separated(a: dict) -> str:
    """The measurement that separates an alternative from the answer, and by how much they differ there."""
    sep = a["separated_by"]
    return f"{separation_phrase(sep)} (they differ by {sep['difference_ln']:+.3f} in ln|H| there)"


def verdict_text(result: dict) -> str:
    bg, fg = result["baseline_gap"], result["final_gap"]
    lines = [f"discrepancy: {result['verdict']}",
             f"  noise ({result['noise']['method']}): {result['noise']['level']:.4f} (ln units)",
             f"  gap baseline {bg['gap']:.4f} ({bg['ratio']:.2f} x noise) -> final {fg['gap']:.4f} "
             f"({fg['ratio']:.2f} x noise)"]
    for i, s in enumerate(result["steps"], 1):
        ps = ", ".join(parameter_text(p) for p in s["parameters"])
        art = ARTEFACT_NOTE if s.get("kind") == "artefact" else ""
        lines.append(f"  step {i}: {s['effect']}{art} ({ps}); gap {s['gap_before']['gap']:.4f} -> "
                     f"{s['gap_after']['gap']:.4f}{' (partial)' if s.get('partial') else ''}")
        lines += [f"    or {alternative_text(a)}" for a in s.get("alternatives", [])]
    lines += [f"  or the explanation {explanation_text(a)}" for a in result.get("alternative_explanations", [])]
    td = result.get("friction_time_domain")
    if td and td.get("largest_correction_ln") is not None:
        lines.append(f"  friction: models corrected by the time domain's first harmonic (largest correction "
                     f"{td['largest_correction_ln']:.3f} in |ln|H|| over the describing function)")
    for why in (td or {}).get("failed", []):
        lines.append(f"  friction: the time domain failed {why}; "
                     + ("the correction of an earlier model kept" if td.get("largest_correction_ln") is not None
                        else "models with friction use the describing function alone"))
    crit = result.get("criterion")
    if crit:
        lines.append(f"  BIC {crit['bic_baseline']:.1f} -> {crit['bic_final']:.1f} ({crit['free_parameters']} free "
                     f"parameters, beam {crit['beam']})")
    lines.append(f"  {len(result['rejected'])} candidate evaluations rejected; runtime {result['runtime_s']:.1f} s")
    return "\n".join(lines)
