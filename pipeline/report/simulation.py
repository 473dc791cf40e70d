"""Figures of the SIMULATED study next to the thesis (matplotlib, Agg).

- :func:`plot_p20_vs_thesis`: the simulated P20's ratings against seat RMS
  next to Table 5.1 (package data ``pipeline/reference/thesis_table_5_1_P20.csv``), per mode and
  frequency (4, 5, 6 Hz).
- :func:`plot_transmissibility_vs_model`: the measured (simulated)
  characterisation transmissibilities from ``transmissibility.parquet`` -
  floor/pad and seat/floor in heave, floor pitch/pad pitch and floor roll/pad
  roll - next to the thesis's 10-DOF model (``integrated_10dof`` with the
  51 kg ballast) computed by :mod:`pipeline.dynamics`, with the thesis's
  measured resonances (``pipeline/dynamics/params/thesis_reference.toml``) marked, so that a
  reader sees at once where model and "measurement" disagree.

Both figures are labelled SIMULATED.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import reference
from pipeline.report.figures import pyplot, save

TABLE_5_1 = reference.path("thesis_table_5_1_P20.csv")  # package data (Table 5.1)
RESONANCES = None  # None: the thesis's measured resonances, pipeline.reference.measured_resonances()



def plot_p20_vs_thesis(ratings_parquet, out_png, table_csv=TABLE_5_1, participant: str = "P20") -> Path:
    """Simulated P20 ratings (ratings.parquet) next to Table 5.1, rating against seat RMS."""
    plt = pyplot()
    r = pd.read_parquet(ratings_parquet)
    r = r[r["participant"] == participant]
    t = pd.read_csv(table_csv)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    colours = {4.0: "tab:blue", 5.0: "tab:orange", 6.0: "tab:green"}
    mad = []
    for ax, mode in zip(axes, ("heave", "pitch", "roll")):
        for f, col in colours.items():
            th = t[(t["mode"] == mode) & (t["frequency_hz"] == f)].sort_values("level")
            sim = r[(r["mode"] == mode) & (r["frequency_hz"] == f)].sort_values("level")
            ax.plot(th["seat_rms_ms2"], th["rating"], "o--", color=col, mfc="none", label=f"Table 5.1, {f:g} Hz")
            ax.plot(sim["seat_rms_ms2"], sim["rating"], "s-", color=col, label=f"simulated, {f:g} Hz")
            j = th.merge(sim, on="level", suffixes=("_t", "_s")).dropna(subset=["rating_s"])
            mad += list((j["rating_t"] - j["rating_s"]).abs())
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(plt.matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(plt.matplotlib.ticker.NullFormatter())
        ax.set_xticks([0.1, 0.2, 0.3, 0.5, 0.7, 1.0])
        ax.set_title(mode)
        ax.set_xlabel("seat RMS acceleration (m/s$^2$)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("discomfort rating (1-5)")
    axes[0].legend(fontsize=7, ncol=2)
    m = float(np.mean(mad)) if mad else float("nan")
    fig.suptitle(f"SIMULATED participant {participant} vs thesis Table 5.1 (open: thesis; filled: simulated); "
                 f"mean |difference| = {m:.2f} over {len(mad)} cells; absent cells: beyond the rig limits or not recorded",
                 fontsize=9)
    fig.tight_layout()
    return save(fig, out_png, dpi=110)


PANELS = [  # (mode, path in transmissibility.parquet, title); the model's side: pipeline.dynamics.paths
    ("heave", "floor/pad", "heave: floor / pad"),
    ("heave", "seat/floor", "heave: seat / floor"),
    ("pitch", "floor_pitch/pad_pitch", "pitch: floor pitch / pad pitch"),
    ("roll", "floor_roll/pad_roll", "roll: floor roll / pad roll"),
]
_THESIS_KEYS = {("heave", "floor/pad"): ("floor_re_pad", "heave"), ("heave", "seat/floor"): ("seat_re_floor", "heave"),
                ("pitch", "floor_pitch/pad_pitch"): ("floor_angular_re_pad_angular", "pitch"),
                ("roll", "floor_roll/pad_roll"): ("floor_angular_re_pad_angular", "roll")}


def plot_transmissibility_vs_model(transmissibility_parquet, out_png, occupant: str = "ballast:51",
                                   resonances_csv=RESONANCES) -> Path:
    """Characterisation transmissibility (simulated measurement) vs the thesis 10-DOF model."""
    from pipeline.dynamics import assemble, build_model, transmissibility
    from pipeline.dynamics.paths import resolve_path

    plt = pyplot()
    t = pd.read_parquet(transmissibility_parquet)
    t = t[t["kind"] == "characterisation"]
    asm = assemble(build_model("integrated_10dof", occupant=occupant))
    f = np.arange(0.25, 20.001, 0.05)
    if resonances_csv is None:
        res = reference.measured_resonances()
    else:
        res = pd.read_csv(resonances_csv) if Path(resonances_csv).exists() else pd.DataFrame()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for ax, (mode, path, title) in zip(axes.flat, PANELS):
        out, ref = resolve_path(path, mode, asm.outputs)
        meas = t[(t["mode"] == mode) & (t["path"] == path)].sort_values("frequency_hz")
        model = np.abs(transmissibility(asm, f, mode, out, reference=ref))
        ax.plot(f, model, "-", color="k", lw=1.5, label=f"thesis 10-DOF model ({occupant})")
        ax.plot(meas["frequency_hz"], meas["magnitude"], "o-", color="tab:red", ms=3, lw=1,
                label="SIMULATED measurement (truth car, 80 mm/s)")
        if len(res):
            q, m = _THESIS_KEYS[(mode, path)]
            pts = res[(res["quantity"] == q) & (res["mode"] == m)]
            ax.plot(pts["frequency_hz"], pts["transmissibility"], "^", color="tab:blue", ms=8,
                    label="thesis measured peaks (Ch. 3)")
        ax.set_title(title)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("|transmissibility|")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 20)
        ax.legend(fontsize=7)
    fig.suptitle("SIMULATED characterisation (empty car, 51 kg ballast) vs the thesis's 10-DOF model\n"
                 "the truth car adds a seat-frame resonance near 9 Hz, a powertrain/hub region at 12-14 Hz, "
                 "other strut damping and strut friction", fontsize=9)
    fig.tight_layout()
    return save(fig, out_png, dpi=110)
