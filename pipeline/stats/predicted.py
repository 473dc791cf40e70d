"""Predicted discomfort index (thesis Section 7.3.1, Tables 7.2 to 7.4).

The thesis predicts the discomfort of a car on the road by sending a constant
"road input" through the integrated 10-DOF vehicle-seat-human model
(``integrated_10dof``, occupant ``human``; Table 7.1) and reading the model's
seat acceleration through the measured discomfort curves (Chapter 5). Its
steps (p. 7.3.1):

- heave: "1 m/s^2 road input on the wheel", 1-15 Hz;
- pitch and roll: "0.63 m/s^2 road input on the wheel", 3-15 Hz, "phase
  managed to have either pitch or roll motion input";
- the seat RMS acceleration is matched to the discomfort index of that
  frequency.

Decisions taken here (the thesis leaves them open):

- **Road input** = the vertical acceleration RMS at *each* tyre contact (the
  rig's pad), in m/s^2: all four pads in phase for heave; the rig's pitch
  pattern (front pads +, rear pads -) and roll pattern (left +, right -) for
  pitch and roll, every pad at the same RMS (:data:`ROAD_INPUT_MS2`). It is
  *not* a pad angle: the thesis gives it in m/s^2 and the pitch/roll values
  (0.63) equal the rig's highest pitch/roll exposure level in the
  same unit. Eq. 7.4 of the thesis (``r = (2 pi)^2 / w^2``) is dimensionally
  inconsistent with "1 m/s^2" and is not used; the model is linear, so the
  seat response is the magnitude of the pad-to-seat transmissibility times
  the road input. RMS in, RMS out (a sine): the value at 1 Hz, 1.34 m/s^2
  against the thesis's 1.2, supports RMS rather than amplitude (0.95).
- **Seat response** = the model's ``seat`` output: vertical acceleration at
  the seat reference point (m/s^2), also in pitch and roll, because the
  measured curves are on the rectilinear seat RMS (``seat_rms_ms2``; see
  :mod:`pipeline.stats.curves`).
- **Reading the curve**: at each mode and frequency, the measured mean curve
  is the mean rating against the mean achieved seat RMS of each of the (five)
  levels (``discomfort_curves.parquet``), interpolated linearly in
  log10 acceleration. A response outside the measured range is
  **extrapolated** linearly from the nearest end segment and flagged
  (``extrapolated`` True, with the distance in log10 units in
  ``extrapolation_log10``); ``extrapolate=False`` leaves those NaN instead.
  A frequency with fewer than two usable levels has no curve (NaN, ``note``).
- **Frequencies**: every frequency of the measured curves; the thesis's
  frequencies of the same mode are added (model response and thesis values,
  no DCI where no curve was measured), so that the table lines up with
  Tables 7.2-7.4.

Our predicted DCI differs from the thesis's even where the model response is
the same, because the curves it is read through come from *our* data (by
default a SIMULATED study), not from the thesis's 24 participants.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import reference

ROAD_INPUT_MS2 = {"heave": 1.0, "pitch": 0.63, "roll": 0.63}  # RMS vertical acceleration at each pad, m/s^2
MODEL = "integrated_10dof"
OCCUPANT = "human"
OUTPUT = "seat"
THESIS_FILE = "thesis_tables_7_2_to_7_4_predicted_dci.csv"  # package data, pipeline/reference/ (Tables 7.2-7.4)
THESIS_CSV = reference.path(THESIS_FILE)

PREDICTED_COLUMNS = [
    "mode", "frequency_hz", "road_input_ms2", "predicted_seat_rms_ms2", "predicted_dci", "extrapolated",
    "thesis_seat_rms_ms2", "thesis_dci", "diff", "diff_seat_rms_ms2", "curve_min_seat_rms_ms2",
    "curve_max_seat_rms_ms2", "n_levels", "extrapolation_log10", "note",
]


def seat_response(frequencies_hz, mode: str, road_input_ms2: float | None = None, *, model: str = MODEL,
                  occupant: str = OCCUPANT, output: str = OUTPUT, asm=None) -> np.ndarray:
    """Seat RMS acceleration (m/s^2) of the model for a road input of ``road_input_ms2`` RMS at each pad.

    ``mode``: 'heave', 'pitch' or 'roll' (the model's input pattern: every pad
    moves with unit magnitude, signs as on the rig). The output displacement
    per unit pad displacement equals the output acceleration per unit pad
    acceleration at the same frequency, so the response is
    ``|H(f)| * road_input``. ``asm``: an assembled model to reuse.
    """
    from pipeline.dynamics import assemble, build_model
    from pipeline.dynamics.response import frf

    if road_input_ms2 is None:
        road_input_ms2 = ROAD_INPUT_MS2[mode]
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    if asm is None:
        asm = assemble(build_model(model, occupant=occupant))
    pattern = asm.spec.patterns[mode]
    if any(abs(abs(complex(v)) - 1.0) > 1e-12 for v in pattern.values()):
        raise ValueError(f"pattern {mode!r} of {asm.name!r} does not move every pad with unit magnitude: {pattern}")
    h = np.abs(frf(asm, f, mode, output, kind="displacement"))
    return h * float(road_input_ms2)


def read_curve(seat_rms_ms2, mean_rating, target_ms2: float, *, extrapolate: bool = True) -> dict:
    """Rating at ``target_ms2`` on a curve (points seat RMS, mean rating), linear in log10 acceleration.

    Returns ``{"dci", "extrapolated", "extrapolation_log10", "n_levels", "min", "max", "note"}``.
    Points with a non-positive or missing acceleration or rating are dropped;
    equal accelerations are averaged. Fewer than two points: NaN.
    """
    a = np.asarray(seat_rms_ms2, dtype=float)
    r = np.asarray(mean_rating, dtype=float)
    ok = np.isfinite(a) & (a > 0) & np.isfinite(r)
    a, r = a[ok], r[ok]
    out = {"dci": np.nan, "extrapolated": False, "extrapolation_log10": 0.0, "n_levels": int(a.size),
           "min": float(a.min()) if a.size else np.nan, "max": float(a.max()) if a.size else np.nan, "note": ""}
    if not (np.isfinite(target_ms2) and target_ms2 > 0):
        out["note"] = "no model response"
        return out
    x = np.log10(a)
    if x.size:
        ux, inv = np.unique(np.round(x, 12), return_inverse=True)
        r = np.bincount(inv, weights=r) / np.bincount(inv)
        x = ux
    if x.size < 2:
        out["note"] = f"curve has {x.size} usable level(s): no DCI"
        return out
    t = np.log10(target_ms2)
    if x[0] <= t <= x[-1]:
        out["dci"] = float(np.interp(t, x, r))
        return out
    out["extrapolated"] = True
    lo = t < x[0]
    i, j = (0, 1) if lo else (-2, -1)
    out["extrapolation_log10"] = float(x[0] - t if lo else t - x[-1])
    side = "below" if lo else "above"
    if extrapolate:
        out["dci"] = float(r[i] + (r[j] - r[i]) * (t - x[i]) / (x[j] - x[i]))
        out["note"] = (f"extrapolated {side} the measured range "
                       f"({10 ** x[0]:.3g}-{10 ** x[-1]:.3g} m/s^2) by {out['extrapolation_log10']:.2f} decades")
    else:
        out["note"] = f"{side} the measured range ({10 ** x[0]:.3g}-{10 ** x[-1]:.3g} m/s^2): not extrapolated"
    return out


def predicted_dci(curves: pd.DataFrame, thesis: pd.DataFrame | None = None, *, road_input=None,
                  response=None, extrapolate: bool = True, model: str = MODEL, occupant: str = OCCUPANT) -> pd.DataFrame:
    """The predicted-DCI table (:data:`PREDICTED_COLUMNS`), one row per mode and frequency.

    ``curves``: ``discomfort_curves.parquet`` (``mode, frequency_hz, level,
    mean_rating, mean_seat_rms_ms2``). ``thesis``: Tables 7.2-7.4 (``mode,
    frequency_hz, seat_rms_ms2, dci``) or None. ``road_input``: mode -> m/s^2
    (default :data:`ROAD_INPUT_MS2`). ``response``: a function ``(f_hz array,
    mode, road_input) -> seat RMS array`` replacing the model (tests);
    default :func:`seat_response` of ``model`` with ``occupant``.
    """
    road_input = {**ROAD_INPUT_MS2, **(road_input or {})}
    if response is None:
        asms = {}

        def response(f, mode, u):
            if "asm" not in asms:
                from pipeline.dynamics import assemble, build_model
                asms["asm"] = assemble(build_model(model, occupant=occupant))
            return seat_response(f, mode, u, asm=asms["asm"])

    th = thesis if thesis is not None else pd.DataFrame(columns=["mode", "frequency_hz", "seat_rms_ms2", "dci"])
    rows = []
    modes = [m for m in ("heave", "pitch", "roll") if m in set(curves["mode"]) | set(th["mode"])]
    modes += sorted(set(curves["mode"]) - set(modes))
    for mode in modes:
        cm = curves[curves["mode"] == mode]
        tm = th[th["mode"] == mode]
        freqs = sorted(set(cm["frequency_hz"].astype(float)) | set(tm["frequency_hz"].astype(float)))
        if not freqs or mode not in road_input:
            continue
        u = float(road_input[mode])
        seat = np.asarray(response(np.array(freqs), mode, u), dtype=float)
        for f, s in zip(freqs, seat):
            g = cm[np.isclose(cm["frequency_hz"].astype(float), f)]
            t = tm[np.isclose(tm["frequency_hz"].astype(float), f)]
            if len(g):
                rd = read_curve(g["mean_seat_rms_ms2"], g["mean_rating"], s, extrapolate=extrapolate)
            else:
                rd = {"dci": np.nan, "extrapolated": False, "extrapolation_log10": 0.0, "n_levels": 0,
                      "min": np.nan, "max": np.nan, "note": "no measured curve at this frequency"}
            ts = float(t["seat_rms_ms2"].iloc[0]) if len(t) else np.nan
            td = float(t["dci"].iloc[0]) if len(t) else np.nan
            rows.append({"mode": mode, "frequency_hz": f, "road_input_ms2": u, "predicted_seat_rms_ms2": float(s),
                         "predicted_dci": rd["dci"], "extrapolated": bool(rd["extrapolated"]),
                         "thesis_seat_rms_ms2": ts, "thesis_dci": td, "diff": rd["dci"] - td,
                         "diff_seat_rms_ms2": float(s) - ts, "curve_min_seat_rms_ms2": rd["min"],
                         "curve_max_seat_rms_ms2": rd["max"], "n_levels": int(rd["n_levels"]),
                         "extrapolation_log10": rd["extrapolation_log10"], "note": rd["note"]})
    out = pd.DataFrame(rows, columns=PREDICTED_COLUMNS)
    return out.astype({"mode": "string", "note": "string", "extrapolated": bool, "n_levels": "int64"})


def read_thesis(path: str | Path = THESIS_CSV) -> pd.DataFrame | None:
    """Thesis Tables 7.2-7.4 or None when the file is absent."""
    path = Path(path)
    return pd.read_csv(path) if path.exists() else None
