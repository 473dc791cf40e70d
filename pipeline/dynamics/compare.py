"""Our model numbers next to the thesis's, with every difference over 5 % explained.

:func:`compare_with_thesis` takes every row of the thesis's model numbers
(``params/thesis_reference.toml``: Table 3.3 and the natural frequencies of
sections 3.4.1 and 6.2-6.3, transcribed from the thesis, plus the peak heights
quoted with them) and computes ours:

- vehicle models (Tables 3.1-3.3): undamped natural frequencies.  Modes are
  paired with the thesis's within a family (body modes, front wheels, rear
  wheels) by frequency (optimal assignment on |log f_ours/f_thesis|), and the
  label of ours comes from its shape, so a thesis label that disagrees with
  the shape shows as ``label_agrees = False`` with the shapes in the
  explanation and the by-label difference alongside;
- seated-human models (sections 6.2.1, 6.2.2): frequency and height of the
  transmissibility peak re floor;
- integrated 7-DOF (section 6.3.1): the response peak the thesis quotes and
  the undamped natural frequency.

Tolerances (issue 3): full-car body modes 5 %, wheel hops 3 %, SDOF and
3-DOF transmissibility peaks 3 %, everything else 5 %.  Every row outside 5 %
or outside its tolerance carries an explanation; a row without one says
``UNEXPLAINED`` (the tests fail on it).  :func:`compare_with_measurements`
puts the car's measured resonances (Chapter 3, Figures 7.2, 7.3) next to the
model's response.  :func:`write_report` writes both to ``reports/``.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from .assembly import assemble
from .models import build_model, load_params
from .response import damped_modes, find_peak, frf, natural_modes, transmissibility

REFERENCE = "params/thesis_reference.toml"
BODY_MODES = ("heave", "pitch", "roll")
CORNER_OF = {"front_left_hub": "FL", "front_right_hub": "FR", "rear_left_hub": "RL", "rear_right_hub": "RR"}
# The thesis's section 6.2.1 numbers come from its equivalent SDOF (Table 6.2, Eq. 6.3, Fig. 6.4).
OUR_MODEL = {"human_sdof": "human_sdof_equivalent"}
PEAK_OUTPUT = {"body": "body", "head": "head", "upper_torso": "upper_torso", "lower_torso": "lower_torso"}


def load_reference(path: str | Path | None = None) -> dict:
    """The thesis reference numbers: ``natural_frequencies``, ``peak_heights``, ``measured_resonances``.

    ``path`` may be a CSV with the columns of thesis_natural_frequencies.csv
    to replace the packaged copy of that table.
    """
    ref = tomllib.loads(resources.files("pipeline.dynamics").joinpath(REFERENCE).read_text())
    out = {k: pd.DataFrame(v) for k, v in ref.items()}
    if path is not None:
        df = pd.read_csv(path)
        missing = {"model", "mode", "frequency_hz", "source"} - set(df.columns)
        if missing:
            raise ValueError(f"{path}: missing columns {sorted(missing)}")
        out["natural_frequencies"] = df
    return out


def _family(label: str) -> str:
    if label in BODY_MODES:
        return "body"
    if label.startswith("wheel hop"):
        return "front wheels" if "F" in label.split()[-1][:1] else "rear wheels"
    return "occupant"


def _thesis_family(mode: str) -> str:
    if mode in BODY_MODES:
        return "body"
    if mode in CORNER_OF:
        return "front wheels" if CORNER_OF[mode][0] == "F" else "rear wheels"
    return "occupant"


def _label_agrees(thesis_mode: str, label: str) -> bool:
    if thesis_mode in CORNER_OF:
        return CORNER_OF[thesis_mode] in label
    return thesis_mode == label


def _shape_text(row: pd.Series, dofs: list[str]) -> str:
    shares = {c[3:]: row[c] for c in row.index if c.startswith("ke_") and row[c] >= 0.05}
    sh = ", ".join(f"{k} {v:.0%}" for k, v in sorted(shares.items(), key=lambda kv: -kv[1]))
    comps = [d for d in dofs if d.startswith("body.")]
    vec = ", ".join(f"{d.split('.')[1]} {row['shape_' + d]:+.3f}" for d in comps)
    unit = "z in m, angles in rad, dominant DOF = +1"
    return f"kinetic energy {sh}; shape {vec} ({unit})"


def _printed_overrides(params_file=None) -> dict:
    return dict(load_params(params_file).table("printed"))


def _pair(thesis: pd.DataFrame, modes: pd.DataFrame) -> dict[int, int]:
    """Thesis row index -> our mode row index, by family and optimal frequency assignment."""
    pairs = {}
    fam_ours = modes["label"].map(_family)
    for fam in ("body", "front wheels", "rear wheels"):
        t = thesis[thesis["mode"].map(_thesis_family) == fam]
        o = modes[fam_ours == fam]
        if t.empty or o.empty:
            continue
        cost = np.abs(np.log(t["frequency_hz"].to_numpy()[:, None] / o["frequency_hz"].to_numpy()[None, :]))
        ri, ci = linear_sum_assignment(cost)
        pairs.update({t.index[i]: o.index[j] for i, j in zip(ri, ci)})
    return pairs


def _row(model, mode, quantity, thesis, ours, unit, tol, source, **kw) -> dict:
    rel = (ours - thesis) / thesis if thesis else math.nan
    return {"model": model, "mode": mode, "quantity": quantity, "thesis": thesis, "ours": ours,
            "unit": unit, "rel_diff": rel, "tolerance": tol,
            "within_tolerance": bool(abs(rel) <= tol + 1e-12), "source": source, **kw}


def _vehicle_rows(model: str, thesis: pd.DataFrame, measured: pd.DataFrame, params_file=None) -> list[dict]:
    asm = assemble(build_model(model, params_file=params_file))
    modes = natural_modes(asm)
    pairs = _pair(thesis, modes)
    printed = {k: v for k, v in _printed_overrides(params_file).items() if k.startswith(
        "vehicle.half_car" if model == "half_car_4dof" else "vehicle.full_car")}
    modes_p = natural_modes(assemble(build_model(model, overrides=printed, params_file=params_file))) if printed else None
    pairs_p = _pair(thesis, modes_p) if printed else {}
    bounce = measured.query("quantity == 'floor_re_pad' and mode == 'heave'")["frequency_hz"].min()
    pitch_meas = measured.query("quantity == 'floor_angular_re_pad_angular' and mode == 'pitch'")["frequency_hz"].min()
    rows = []
    for i, t in thesis.iterrows():
        fam = _thesis_family(t["mode"])
        wheel = fam != "body"
        tol = 0.03 if (wheel and model == "full_car_7dof") else 0.05
        o = modes.loc[pairs[i]]
        agrees = _label_agrees(t["mode"], o["label"])
        same = modes[[_label_agrees(t["mode"], lab) for lab in modes["label"]]]
        f_same = float(same["frequency_hz"].iloc[0]) if len(same) else math.nan
        notes = []
        if not agrees and not wheel:
            notes.append(
                f"Label: the thesis calls {t['frequency_hz']:g} Hz '{t['mode']}'; the nearest of our body modes, "
                f"{o['frequency_hz']:.3f} Hz, is {o['label']} by its shape ({_shape_text(o, asm.dofs)}). "
                f"Compared by label, our {t['mode']} mode is {f_same:.3f} Hz "
                f"({(f_same - t['frequency_hz']) / t['frequency_hz']:+.1%}). The measured body bounce in heave "
                f"(floor re pad, Fig. 3.13) is {bounce:g} Hz and the body pitch (Fig. 3.18) {pitch_meas:g} Hz: "
                "the lower body mode is heave, as our shapes say, so the thesis's heave and pitch labels are swapped.")
        if wheel:
            notes.append(
                f"Our mode is '{o['label']}': the car is symmetric, so the wheels of an axle hop as an in-phase "
                "(+) and an anti-phase (-) pair, not one at a time; the thesis's left/right hub modes are paired "
                "with these by frequency.")
            if "RL-RR" in o["label"]:
                notes.append("The anti-phase rear pair is stiffened by the rear coupling k_trr/2 between the rear "
                             "wheels (Eq. 3.13).")
            if model == "half_car_4dof":
                notes.clear()
        if t["mode"] == "roll":
            notes.append("The roll inertia is not given by the thesis; it was chosen (brentq) so that this mode "
                         "is 2.41 Hz, so the agreement is by construction.")
        if printed and not wheel:
            keys = ", ".join(f"{k} = {v:g}" for k, v in printed.items())
            body_p = modes_p[modes_p["label"].isin(BODY_MODES)]
            listing = ", ".join(f"{r.label} {r.frequency_hz:.2f} Hz" for r in body_p.itertuples())
            notes.append(f"Printed parameters ({keys}, Table 3.1) give {listing}; ours use 585 kg m^2 "
                         "(see [deviations] in params/thesis.toml).")
        row = _row(model, t["mode"], "natural frequency", float(t["frequency_hz"]), float(o["frequency_hz"]),
                   "Hz", tol, t["source"], our_model=model, our_label=o["label"], label_agrees=agrees,
                   ours_same_label=f_same,
                   ours_printed_params=float(modes_p.loc[pairs_p[i], "frequency_hz"]) if printed else math.nan,
                   explanation=" ".join(notes))
        rows.append(row)
    return rows


def _peak_rows(model: str, thesis: pd.DataFrame, heights: pd.DataFrame, params_file=None) -> list[dict]:
    ours_model = OUR_MODEL.get(model, model)
    asm = assemble(build_model(ours_model, params_file=params_file))
    rows = []
    for _, t in thesis.iterrows():
        out = PEAK_OUTPUT[t["mode"]]
        fun = lambda f, a=asm, o=out: np.abs(transmissibility(a, f, "heave", o))
        fp, tp = find_peak(fun, 0.5, 20.0)
        h = heights.query("model == @model and mode == @t['mode']")
        notes = ""
        if model == "human_sdof":
            k_sum = build_model("human_sdof", params_file=params_file).parameters
            kser = k_sum["hip_stiffness"] * k_sum["seat_stiffness"] / (k_sum["hip_stiffness"] + k_sum["seat_stiffness"])
            a2 = assemble(build_model("human_sdof_equivalent", overrides={"human.sdof_equivalent.stiffness": kser},
                                      params_file=params_file))
            f2, t2 = find_peak(lambda f: np.abs(transmissibility(a2, f, "heave", "body")), 0.5, 20.0)
            a3 = assemble(build_model("human_sdof", params_file=params_file))
            f3, t3 = find_peak(lambda f: np.abs(transmissibility(a3, f, "heave", "body")), 0.5, 20.0)
            notes = (f"Ours: human_sdof_equivalent (Table 6.2), the model of Eq. 6.3 and Fig. 6.4. The printed "
                     f"k1 = 36392 N/m reads as a transposition of k_v k_sv/(k_v + k_sv) = {kser:.0f} N/m (the "
                     f"'36932 N/m' of Fig. 6.6's caption); with it the peak is {t2:.3f} at {f2:.2f} Hz. The exact "
                     f"series of Table 6.1's two spring-damper units (model human_sdof, massless seat node) peaks "
                     f"at {t3:.2f} at {f3:.2f} Hz: Table 6.2 puts springs and dampers in series separately, which "
                     "is not the series impedance Z1 Z2/(Z1 + Z2).")
        rows.append(_row(model, t["mode"], "peak frequency", float(t["frequency_hz"]), fp, "Hz", 0.03,
                         t["source"], our_model=ours_model, our_label=f"{out} re floor", explanation=notes))
        if len(h):
            hv = float(h["value"].iloc[0])
            note_h = notes
            if model == "human_3dof" and t["mode"] == "lower_torso" and abs(tp - hv) / hv > 0.03:
                note_h = (f"Unresolved: Table 6.4 as printed gives a lower-torso peak of {tp:.2f} at {fp:.2f} Hz "
                          f"against the thesis's {hv:g} at {t['frequency_hz']:g} Hz. Head and upper torso agree to "
                          "1 % with the same parameters, so the model is the thesis's; the printed 2.7 cannot be "
                          "reached with the printed values (it is probably read off Fig. 6.10 to 0.1).")
            rows.append(_row(model, t["mode"], "peak transmissibility", hv, tp, "1", 0.03, h["source"].iloc[0],
                             our_model=ours_model, our_label=f"{out} re floor", explanation=note_h))
    return rows


def _integrated_rows(thesis: pd.DataFrame, heights: pd.DataFrame, params_file=None) -> list[dict]:
    model = "integrated_7dof"
    asm = assemble(build_model(model, params_file=params_file))
    modes = natural_modes(asm)
    dm = damped_modes(asm)
    rows = []
    for _, t in thesis.iterrows():
        mode = t["mode"]
        h = heights.query("model == @model and mode == @mode")
        nat = float(modes.loc[modes["label"] == mode, "frequency_hz"].iloc[0])
        zeta = float(dm.loc[dm["label"] == mode, "damping_ratio"].iloc[0])
        if mode == "heave":
            fun = lambda f: np.abs(transmissibility(asm, f, "heave", "body_cg"))
            unit, what = "1", "sprung mass (body_cg) re pad, heave"
        else:
            fun = lambda f: np.abs(frf(asm, f, "pitch", "floor_pitch", kind="displacement"))
            unit, what = "rad/m", "body pitch per m of road input in pitch (front +1 m, rear -1 m)"
        fp, tp = find_peak(fun, 0.5, 5.0)
        note_f = ""
        if abs(fp - t["frequency_hz"]) / t["frequency_hz"] > 0.05:
            note_f = (f"Our {mode} response peaks at {fp:.2f} Hz, below the undamped {mode} mode ({nat:.3f} Hz, "
                      f"{(nat - t['frequency_hz']) / t['frequency_hz']:+.1%}) because the mode is heavily damped "
                      f"(damping ratio {zeta:.2f}); the thesis's {t['frequency_hz']:g} Hz matches the undamped "
                      "frequency.")
        rows.append(_row(model, mode, "peak frequency", float(t["frequency_hz"]), fp, "Hz", 0.05, t["source"],
                         our_model=model, our_label=what, explanation=note_f))
        rows.append(_row(model, mode, "natural frequency", float(t["frequency_hz"]), nat, "Hz", 0.05, t["source"],
                         our_model=model, our_label=mode, explanation="Undamped natural frequency of our "
                         f"{mode} mode, for comparison with the quoted response peak."))
        if len(h):
            hv = float(h["value"].iloc[0])
            note = ""
            if mode == "heave" and abs(tp - hv) / hv > 0.05:
                S = "vehicle.integrated_7dof."
                p = build_model(model, params_file=params_file).parameters
                scale = 1.2
                a2 = assemble(build_model(model, params_file=params_file, overrides={
                    S + "front_damping": p["front_damping"] * scale, S + "rear_damping": p["rear_damping"] * scale}))
                _, t2 = find_peak(lambda f: np.abs(transmissibility(a2, f, "heave", "body_cg")), 0.5, 5.0)
                b = assemble(build_model("integrated_10dof", params_file=params_file))
                _, tf = find_peak(lambda f: np.abs(transmissibility(b, f, "heave", "floor")), 0.5, 5.0)
                _, ts = find_peak(lambda f: np.abs(transmissibility(b, f, "heave", "seat")), 0.5, 5.0)
                note = (f"Unresolved: with Table 6.5 as printed the sprung-mass transmissibility peaks at {tp:.2f}; "
                        f"{hv:g} would need about {scale - 1:.0%} more suspension damping ({t2:.2f} with "
                        f"{scale:g} x c_s, a hypothesis, not a printed value). The 10-DOF model is high in the same "
                        f"way: our floor and seat re road peak at {tf:.2f} and {ts:.2f}, the thesis's model at 1.6 "
                        "and 1.7 (Figs. 7.3, 7.2), and the thesis itself says its damping values may not be "
                        "accurate.")
            if mode == "pitch" and abs(tp - hv) / hv > 0.05:
                pitch_static = float(np.abs(frf(asm, [0.0], "pitch", "floor_pitch", kind="displacement"))[0])
                _, ta = find_peak(lambda f: np.abs(transmissibility(asm, f, "pitch", "floor_pitch")), 0.5, 5.0)
                note = (f"Not comparable as printed: our body pitch per metre of anti-phase road input is "
                        f"{pitch_static:.2f} rad/m at 0 Hz (= 2/wheelbase, the body follows the pads) and peaks at "
                        f"{tp:.2f} rad/m; the thesis's {hv:g} rad/m is below even the static value, so its input "
                        f"normalisation (not stated) differs. As angular transmissibility (rad/rad) ours peaks "
                        f"at {ta:.2f}.")
            rows.append(_row(model, mode, "peak transmissibility", hv, tp, unit, 0.05, h["source"].iloc[0],
                             our_model=model, our_label=what, explanation=note))
    return rows


def compare_with_thesis(reference_csv: str | Path | None = None, params_file: str | Path | None = None) -> pd.DataFrame:
    """Every thesis model number next to ours (see module doc). One row per quantity.

    Columns: model, mode, quantity, thesis, ours, unit, rel_diff ((ours -
    thesis)/thesis), tolerance, within_tolerance, source, our_model, our_label,
    label_agrees, ours_same_label, ours_printed_params, explanation.
    """
    ref = load_reference(reference_csv)
    nat, heights, measured = ref["natural_frequencies"], ref["peak_heights"], ref["measured_resonances"]
    rows: list[dict] = []
    for model, group in nat.groupby("model", sort=False):
        if model in ("half_car_4dof", "full_car_7dof"):
            rows += _vehicle_rows(model, group, measured, params_file)
        elif model in ("human_sdof", "human_3dof"):
            rows += _peak_rows(model, group, heights, params_file)
        elif model == "integrated_7dof":
            rows += _integrated_rows(group, heights, params_file)
        else:
            raise ValueError(f"thesis reference: no comparison defined for model {model!r}")
    df = pd.DataFrame(rows)
    for col in ("label_agrees",):
        df[col] = df[col].astype("boolean")
    need = (df["rel_diff"].abs() > 0.05) | ~df["within_tolerance"]
    df.loc[need & (df["explanation"].fillna("") == ""), "explanation"] = "UNEXPLAINED"
    return df


# measured quantity -> (output, reference) on the characterisation car (51 kg ballast)
MEASURED_PATHS = {
    "floor_re_pad": ("floor", "pad"),
    "seat_re_pad": ("seat", "pad"),
    "seat_re_floor": ("seat", "floor"),
    "floor_angular_re_pad_angular": ("floor_{ang}", "pad"),
    "floor_linear_re_pad_angular": ("floor", "pad"),
    "seat_linear_re_floor_angular": ("seat", "floor_{ang}"),
    "seat_re_road_model_vs_measured": ("seat", "pad"),
    "floor_re_road_model_vs_measured": ("floor", "pad"),
}


def compare_with_measurements(params_file: str | Path | None = None) -> pd.DataFrame:
    """The car's measured resonances next to the model's response.

    Chapter 3 rows use ``integrated_10dof`` with the 51 kg ballast of the
    characterisation runs; the Figure 7.2/7.3 rows the 10-DOF model with the
    3-DOF occupant.  For each row: our |transmissibility| at the measured
    frequency and our largest response peak within +-30 % of it (NaN when the
    response has no peak there), with a note where the model lacks the
    measured feature (hub modes at 13-14 Hz, the backrest, seat rotation).
    """
    ref = load_reference()["measured_resonances"]
    ballast = assemble(build_model("integrated_10dof", occupant="ballast", params_file=params_file))
    human = assemble(build_model("integrated_10dof", occupant="human", params_file=params_file))
    rows = []
    for _, r in ref.iterrows():
        q, mode, f0 = r["quantity"], r["mode"], float(r["frequency_hz"])
        asm = human if "model_vs_measured" in q else ballast
        row = {"quantity": q, "mode": mode, "measured_hz": f0, "measured": float(r["transmissibility"]),
               "source": r["source"], "model": f"{asm.name} ({asm.spec.parameters['occupant']})"}
        if q not in MEASURED_PATHS:
            rows.append({**row, "ours_at_measured_hz": math.nan, "ours_peak_hz": math.nan, "ours_peak": math.nan,
                         "note": "not modelled: the models' seat has no rotation DOF"})
            continue
        ang = "pitch" if mode == "pitch" else "roll"
        out, refname = (s.format(ang=ang) for s in MEASURED_PATHS[q])
        fun = lambda f: np.abs(transmissibility(asm, f, mode, out, reference=refname))
        at = float(fun(np.array([f0]))[0])
        lo, hi = 0.7 * f0, 1.3 * f0
        fp, tp = find_peak(fun, lo, hi, step=0.005)
        edge = min(fp - lo, hi - fp) < 0.01
        note = ""
        if edge:
            fp, tp = math.nan, math.nan
            note = "no model resonance within +-30 %"
        src = r["source"].lower()
        if "hub" in src:
            wheels = natural_modes(asm).query("label.str.startswith('wheel hop')", engine="python")["frequency_hz"]
            note = (note + "; " if note else "") + (
                f"the model's wheel hop modes are at {wheels.min():.1f}-{wheels.max():.1f} Hz (undamped): "
                "it does not place the measured hub mode here")
        if "backrest" in src:
            note = (note + "; " if note else "") + "the models have no backrest"
        if "Figure 7" in r["source"]:
            note = (note + "; " if note else "") + r["source"].split("(")[-1].rstrip(")") + " in the thesis"
        rows.append({**row, "ours_at_measured_hz": at, "ours_peak_hz": fp, "ours_peak": tp, "note": note})
    return pd.DataFrame(rows)


def _md_table(df: pd.DataFrame, floats: dict[str, str]) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, float) and math.isnan(v):
                cells.append("")
            elif c in floats and isinstance(v, (float, np.floating)):
                cells.append(format(v, floats[c]))
            else:
                cells.append(str(v).replace("|", "/"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def shapes_table(model: str, overrides: dict | None = None, params_file=None) -> pd.DataFrame:
    """Body-mode shapes of a car model: frequency, label, energy shares, z/theta/phi of the body."""
    asm = assemble(build_model(model, overrides=overrides, params_file=params_file))
    m = natural_modes(asm)
    m = m[m["label"].isin(BODY_MODES)]
    cols = ["frequency_hz", "label"] + [c for c in ("ke_heave", "ke_pitch", "ke_roll") if c in m] + \
        [c for c in m.columns if c.startswith("shape_body.")]
    return m[cols].reset_index(drop=True)


README_START = "<!-- model-vs-thesis:start (make model-report; checked by tests/dynamics/test_readme_table.py) -->"
README_END = "<!-- model-vs-thesis:end -->"


def summary_markdown(cmp_: pd.DataFrame) -> str:
    """The compact comparison table shown in the README (full table: reports/model_vs_thesis.md)."""
    cols = ["model", "mode", "quantity", "thesis", "ours", "unit", "rel_diff", "within_tolerance", "our_label"]
    return _md_table(cmp_[cols], {"thesis": ".4g", "ours": ".4g", "rel_diff": "+.1%"})


def write_report(reports_dir: str | Path = "reports", params_file: str | Path | None = None) -> list[Path]:
    """Write model_vs_thesis.csv/.md and model_vs_measured.csv to ``reports_dir``; return the paths."""
    from .models import choices

    d = Path(reports_dir)
    d.mkdir(parents=True, exist_ok=True)
    cmp_ = compare_with_thesis(params_file=params_file)
    meas = compare_with_measurements(params_file=params_file)
    paths = [d / "model_vs_thesis.csv", d / "model_vs_thesis.md", d / "model_vs_measured.csv"]
    from pipeline.tables import atomic_write_bytes

    atomic_write_bytes(paths[0], cmp_.to_csv(index=False).encode())  # a full disk keeps the old file
    atomic_write_bytes(paths[2], meas.to_csv(index=False).encode())
    f3 = {"thesis": ".4g", "ours": ".4g", "rel_diff": "+.1%", "ours_same_label": ".3f", "ours_printed_params": ".3f",
          "measured_hz": ".4g", "measured": ".4g", "ours_at_measured_hz": ".3f", "ours_peak_hz": ".3f",
          "ours_peak": ".3f", "frequency_hz": ".3f", "ke_heave": ".2f", "ke_pitch": ".2f", "ke_roll": ".2f",
          "shape_body.z": "+.3f", "shape_body.theta": "+.3f", "shape_body.phi": "+.3f"}
    main = cmp_[["model", "mode", "quantity", "thesis", "ours", "unit", "rel_diff", "within_tolerance", "our_label",
                 "explanation"]]
    printed = _printed_overrides(params_file)
    md = ["# Models vs thesis", "",
          "Generated by `pipeline.dynamics.compare.write_report` from `pipeline/dynamics/params/thesis.toml`; "
          "the thesis numbers are `pipeline/dynamics/params/thesis_reference.toml` (Table 3.3 and sections "
          "3.4.1, 6.2-6.3, transcribed from the thesis, with the peak heights quoted there). rel_diff = (ours - thesis)/thesis. Labels of our modes come from "
          "their shapes (kinetic-energy shares), not from the thesis.", "",
          _md_table(main, f3), "",
          "## Body-mode shapes", "",
          "Shapes are scaled so the dominant DOF is +1; z in m, angles in rad (pitch theta positive nose down, "
          "roll phi positive left side up). `heave` = mostly body.z, `pitch` = mostly body.theta.", "",
          "### full_car_7dof (Table 3.2)", "", _md_table(shapes_table("full_car_7dof", params_file=params_file), f3), "",
          "### half_car_4dof, ours (pitch inertia 585 kg m^2)", "",
          _md_table(shapes_table("half_car_4dof", params_file=params_file), f3), "",
          "### half_car_4dof, printed Table 3.1 (pitch inertia 1170 kg m^2)", "",
          _md_table(shapes_table("half_car_4dof", overrides={k: v for k, v in printed.items()
                                                              if k.startswith("vehicle.half_car")},
                                 params_file=params_file), f3), "",
          "## Chosen values and deviations from printed values", ""]
    md += [f"- **{k}**: {v}" for k, v in choices(params_file).items()]
    roll0 = abs(transmissibility(assemble(build_model("full_car_7dof", params_file=params_file)), [0.0], "roll",
                                 "floor_roll")[0])
    md += ["", "## Model notes", "",
           "- Topology from the equations of motion (Eq. 3.2, 3.13, 6.6, 6.8, 7.2, Appendices D and E), signs from "
           "z_point = z - x theta + y phi (vehicle coordinates; `pipeline/dynamics/assembly.py`).",
           f"- The rear coupling k_trr acts between the two rear wheels (k_trr/2 (y1 - y3) in Eq. 3.13, E.17, E.19, "
           f"with no reaction on the body), not as an anti-roll bar on the body: a static roll of the pads stretches "
           f"it, so the body's static roll transmissibility is {roll0:.3f}, not 1; it hardly changes the body roll "
           "mode and raises the anti-phase rear wheel hop to 18.0 Hz.",
           "- 'seat': the ballast mass (ballast occupant); the massless buttocks/cushion junction "
           "(Z4 z_lower_torso + Z5 z_floor)/(Z4 + Z5) with k4, c4, k5, c5 of Table 6.3 (3-DOF occupant); the floor "
           "(empty seat); the massless seat node (human_sdof, human_6dof_on_seat).",
           "- The models have no seat mass of their own, no backrest and no seat rotation, so the measured seat "
           "and backrest modes at 9-12.5 Hz and the seat roll of Figure 3.23 have no counterpart; the wheel hops "
           "sit at 17.6-19.2 Hz, above the measured 13-14 Hz hub mode."]
    md += ["", "## Measured resonances (Chapter 3, Figures 7.2, 7.3) vs the model", "",
           "Chapter 3 rows: integrated_10dof with the 51 kg ballast on the seat cushion; Figure 7 rows: "
           "integrated_10dof with the 3-DOF occupant.", "", _md_table(meas, f3), ""]
    atomic_write_bytes(paths[1], "\n".join(md).encode())
    return paths
