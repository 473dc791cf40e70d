"""The SIMULATED "truth" car: the thesis's 10-DOF model plus physics it lacks.

The measured car is not the textbook model (the thesis's measured resonances,
``measured_resonances`` in ``pipeline/dynamics/params/thesis_reference.toml``).  The truth car is the
``integrated_10dof`` model of :mod:`pipeline.dynamics` (same occupant models:
``'ballast:51'`` for the characterisation, a weight-scaled 3-DOF human for
the exposures) with these documented changes, parameters in
``params/truth.toml`` (numbers for the default parameters, 51 kg ballast;
undamped modes from :func:`mode_table`):

1. **Seat frame** (14 kg, effective pitch/roll inertia 5 / 12 kg m^2) on four
   mounts between the floor and the cushion: the occupant's or ballast's
   connection to the floor now ends on the frame.  Seat heave mode with the
   ballast 8.85 Hz (10-DOF model: 10.3 Hz; Figure 3.15: 9.0 Hz), seat-frame
   roll 7.2 Hz and pitch 11.0 Hz, so the cushion triangle (A4-A6) sees
   rotations (cushion surface at a sensor = seat vertical + the frame's
   rotation at the sensor's offset from the seat reference point).
2. **Powertrain** (150 kg at x = 1.05 m, y = 0, vertical on its mounts):
   a body-mounted resonance (coupled mode about 12.2 Hz) that gives the
   floor/pad bump of Figure 3.13 in 12-14 Hz, which the 10-DOF model lacks.
3. **Hub**: realistic tyre stiffness (190 / 215 kN/m instead of 433 / 410)
   and a little tyre damping move the wheel hop from 17.6-19.2 Hz to
   13.2-13.7 Hz (the thesis's measured hub mode, 13-14 Hz); with the softer
   tyres and the added masses the body modes drop (heave 1.78 -> 1.51 Hz,
   pitch 2.20 -> 2.07 Hz, roll 2.39 -> 2.23 Hz with the ballast; measured body
   bounce 1.75 Hz, Figure 3.13: the truth car is a little low there).
4. **Strut damping** 3500 / 1700 N s/m (thesis: 4500 / 1660; "the damping
   values may not be accurate enough").
5. **Coulomb friction** F_c (120 N front, 90 N rear) in each strut, linearised
   per run by harmonic balance: ``c_eq = 4 F_c / (pi omega X_rel)`` added to
   the strut's damper, X_rel the strut's relative displacement amplitude in
   that run, iterated to a fixed point (geometric relaxation), capped at
   ``max_equivalent_damping`` (the top mount in series keeps a sticking
   strut from acting as a rigid link).  Small inputs therefore see a more
   damped suspension than large ones (section 4.4.1).

Also: the pads' actual motion is the commanded motion through a 2nd-order
servo response (40 Hz, damping ratio 0.7) with a per-corner gain error; the
pad sensors measure the actual motion.  Noise and the sensor range are
applied by :mod:`pipeline.simulate.study`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from importlib import resources
from typing import Mapping

import numpy as np

from pipeline.dynamics import Angle, Body, Connection, Junction, ModelSpec, Point, assemble, build_model
from pipeline.dynamics.models import CORNER_PATTERNS
from pipeline.dynamics.response import frf

CORNERS = ("FL", "FR", "RL", "RR")
SEAT_SENSORS = ("A4", "A5", "A6")


def load_truth_params(path=None) -> dict:
    """The truth car's parameters (``params/truth.toml`` by default) as a dict."""
    if path is None:
        text = resources.files("pipeline.simulate").joinpath("params/truth.toml").read_text()
    else:
        text = open(path).read()
    return tomllib.loads(text)


def occupant_masses(weight_kg: float, params: Mapping) -> dict:
    """Overrides of the 3-DOF masses for a person of ``weight_kg`` (scaled by weight / reference)."""
    from pipeline.dynamics.models import load_params

    p = load_params()
    scale = float(weight_kg) / float(params["occupant"]["reference_weight_kg"])
    h = "human.proposed_3dof"
    return {f"{h}.{k}": p.mass(f"{h}.{k}") * scale for k in ("head_mass", "upper_torso_mass", "lower_torso_mass")}


def truth_spec(params: Mapping, occupant: str = "ballast:51", weight_kg: float | None = None,
               strut_damping: Mapping[str, float] | None = None, friction: bool = True,
               extras: bool = True) -> ModelSpec:
    """ModelSpec of the truth car.

    ``strut_damping``: extra (friction-equivalent) damping per corner, N s/m,
    added to each strut's damper.  ``extras=False`` gives the plain 10-DOF
    model with the same outputs (for comparisons).  ``weight_kg`` scales the
    3-DOF human's masses.
    """
    overrides = {}
    if occupant == "human" and weight_kg is not None:
        overrides.update(occupant_masses(weight_kg, params))
    if extras:
        overrides["vehicle.full_car.front_tyre_stiffness"] = params["hub"]["front_tyre_stiffness"]
        overrides["vehicle.full_car.rear_tyre_stiffness"] = params["hub"]["rear_tyre_stiffness"]
        overrides["vehicle.full_car.front_damping"] = params["damping"]["front_damping"]
        overrides["vehicle.full_car.rear_damping"] = params["damping"]["rear_damping"]
    base = build_model(params["base"]["model"], occupant=occupant, overrides=overrides or None)
    sx, sy = base.parameters["seat_x"], base.parameters["seat_y"]
    floor = Point("body", sx, sy)
    bodies = list(base.bodies)
    cons = []
    extra = dict(strut_damping or {}) if friction else {}
    for c in base.connections:
        if c.name.startswith("suspension_"):
            corner = c.name.split("_")[1]
            c = replace(c, c=c.c + float(extra.get(corner, 0.0)))
        if extras and c.name.startswith("tyre_"):
            c = replace(c, c=float(params["hub"]["tyre_damping"]))
        cons.append(c)
    outputs = dict(base.outputs)
    geo = base.geometry
    for corner, (x, y) in geo.items():
        outputs[f"strut_top_{corner}"] = Point("body", x, y)
    if extras:
        sf = params["seat_frame"]
        bodies.append(Body("seat_frame", sf["mass"], sf["inertia_pitch"], sf["inertia_roll"], x=sx, y=sy,
                           labels={"z": "seat frame", "theta": "seat frame pitch", "phi": "seat frame roll"}))
        frame = Point("seat_frame", sx, sy)
        new = []
        for c in cons:
            if c.name in ("cushion", "seat_lower_torso") and c.a == floor:
                c = replace(c, a=frame)
            new.append(c)
        cons = new
        hx, hy = sf["mount_half_x"], sf["mount_half_y"]
        for i, (dx, dy) in enumerate(((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))):
            cons.append(Connection(f"seat_mount_{i + 1}", Point("body", sx + dx, sy + dy),
                                   Point("seat_frame", sx + dx, sy + dy), sf["mount_stiffness"], sf["mount_damping"]))
        seat = outputs["seat"]
        if isinstance(seat, Junction) and seat.b == floor:
            outputs["seat"] = replace(seat, b=frame)
        elif isinstance(seat, Point) and seat == floor:  # empty seat: surface on the frame
            outputs["seat"] = frame
        pt = params["powertrain"]
        if pt["mass"] > 0:
            px, py = pt["x"], pt["y"]
            bodies.append(Body("powertrain", pt["mass"], x=px, y=py, labels={"z": "powertrain"}))
            # vertical only: the mounts act as one resultant at the powertrain's centre of
            # gravity (a z-only body with offset mounts would be held against rotation)
            cons.append(Connection("powertrain_mounts", Point("body", px, py), Point("powertrain", px, py),
                                   pt["mount_stiffness"], pt["mount_damping"]))
        outputs["seat_frame_pitch"] = Angle("seat_frame", "theta")
        outputs["seat_frame_roll"] = Angle("seat_frame", "phi")
    params_out = dict(base.parameters, truth_extras=extras, strut_damping_extra=dict(extra))
    return ModelSpec(f"truth_car{'' if extras else '_plain'}", bodies, cons, base.inputs, outputs, params_out,
                     base.notes + "; truth car: see pipeline.simulate.truth", dict(geo), dict(base.patterns),
                     list(base.sections))


def actuator_response(f_hz: float, params: Mapping, gains: Mapping[str, float]) -> dict[str, complex]:
    """Actual pad displacement per unit commanded displacement, per corner."""
    a = params["actuator"]
    r = f_hz / a["bandwidth_hz"]
    h = 1.0 / (1 - r * r + 2j * a["damping_ratio"] * r)
    return {c: complex(h * gains[c]) for c in CORNERS}


def commanded_pattern(mode: str) -> dict[str, float]:
    """Unit commanded displacement per corner (pipeline.dynamics patterns; pitch-roll: FL +1, RR -1)."""
    return {c: float(np.real(CORNER_PATTERNS[mode][c])) for c in CORNERS}


def pad_amplitudes(mode: str, f_hz: float, amplitude_mm: float, params: Mapping,
                   gains: Mapping[str, float]) -> dict[str, complex]:
    """Complex actual pad displacement (m) per corner for a commanded corner amplitude (mm)."""
    h = actuator_response(f_hz, params, gains)
    pat = commanded_pattern(mode)
    return {c: pat[c] * amplitude_mm * 1e-3 * h[c] for c in CORNERS}


def linearise(params: Mapping, f_hz: float, pads: Mapping[str, complex], occupant: str = "ballast:51",
              weight_kg: float | None = None, friction: bool = True, extras: bool = True, base=None):
    """Harmonic-balance linearisation of the strut friction for one steady sine.

    Returns (assembled model, c_eq per corner in N s/m).  ``pads``: complex
    pad displacement amplitudes (m) per corner.  The iteration works on the
    assembled matrices (C = C_0 + sum c_eq g g^T over the struts, g the strut's
    relative-displacement gradient), one linear solve per step; ``base`` may
    pass the friction-free assembled truth car to reuse.
    """
    fr = params["friction"]
    cmax = float(fr["max_equivalent_damping"])
    fc = {c: float(fr["front_coulomb_n"] if c[0] == "F" else fr["rear_coulomb_n"]) for c in CORNERS}
    w = 2 * math.pi * f_hz
    asm = base if base is not None else assemble(truth_spec(params, occupant, weight_kg, extras=extras))
    ceq = {c: 0.0 for c in CORNERS}
    if not friction:
        return asm, ceq
    grads = _strut_gradients(asm)
    u = np.array([complex(pads.get(k, 0.0)) for k in asm.inputs])
    s = 1j * w
    A0 = asm.K + s * asm.C - w * w * asm.M
    rhs = (asm.B_k + s * asm.B_c) @ u
    G = np.stack([grads[c] for c in CORNERS])  # (4, n)
    first = True
    for _ in range(int(fr["iterations"])):
        A = A0 + s * (G.T * np.array([ceq[c] for c in CORNERS])) @ G
        X = np.linalg.solve(A, rhs)
        xr = np.abs(G @ X)
        new = {c: min(cmax, 4 * fc[c] / (math.pi * w * max(float(xr[i]), 1e-12))) for i, c in enumerate(CORNERS)}
        upd = new if first else {c: math.sqrt(max(ceq[c], 1e-9) * new[c]) for c in CORNERS}
        first = False
        done = all(abs(upd[c] - ceq[c]) <= 1e-5 * max(upd[c], 1.0) for c in CORNERS)
        ceq = upd
        if done:
            break
    C = asm.C + (G.T * np.array([ceq[c] for c in CORNERS])) @ G
    return replace(asm, C=C, name=asm.name + "_linearised"), ceq


def _strut_gradients(asm) -> dict[str, np.ndarray]:
    """Gradient over the DOFs of each strut's relative displacement (body top minus wheel)."""
    return {c: asm.outputs[f"strut_top_{c}"].nx0 - asm.outputs[f"wheel_{c}"].nx0 for c in CORNERS}


def seat_point_response(asm, f_hz: float, pads: Mapping[str, complex]) -> complex:
    """Complex seat vertical acceleration (m/s^2) at the seat reference point per the given pad amplitudes."""
    return complex(frf(asm, [f_hz], pads, "seat", "acceleration")[0])


def mode_table(params: Mapping, occupant: str = "ballast:51") -> list[dict]:
    """Undamped natural modes of the truth car (friction off) and of the plain 10-DOF model."""
    from pipeline.dynamics import natural_modes

    rows = []
    for extras in (True, False):
        asm = assemble(truth_spec(params, occupant, extras=extras))
        nm = natural_modes(asm)
        for _, r in nm.iterrows():
            rows.append({"model": "truth_car" if extras else "integrated_10dof", "occupant": occupant,
                         "mode": int(r["mode"]), "label": str(r.get("label", "")),
                         "frequency_hz": round(float(r["frequency_hz"]), 3)})
    return rows
