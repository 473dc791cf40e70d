"""The SIMULATED "truth" car: the thesis's 10-DOF model plus physics it lacks.

The measured car is not the textbook model (the thesis's measured resonances,
``measured_resonances`` in ``pipeline/dynamics/params/thesis_reference.toml``).  The truth car is the
``integrated_10dof`` model of :mod:`pipeline.dynamics` (same occupant models:
``'ballast:51'`` for the characterisation, a weight-scaled 3-DOF human for
the exposures) with these documented changes, parameters in
``params/truth.toml`` (numbers for the default parameters, 51 kg ballast;
undamped modes from :func:`mode_table`):

1. **Seat frame** (14 kg, effective pitch/roll inertia 5 / 12 kg m^2) on four
   runner mounts between the floor and the cushion: the occupant's or ballast's
   connection to the floor now ends on the frame.  As in a real seat its centre
   of gravity lies behind the cushion's reference point (``cg_offset_x``,
   -0.12 m, towards the backrest), while the cushion and the runner mounts stay
   around that point, so the frame's heave and pitch couple.  Seat heave mode
   with the ballast 8.84 Hz (10-DOF model: 10.3 Hz; Figure 3.15: 9.0 Hz),
   seat-frame roll 7.2 Hz and pitch 10.8 Hz, so the cushion triangle (A4-A6)
   sees rotations (cushion surface at a sensor = seat vertical + the frame's
   rotation at the sensor's offset from the seat reference point).
2. **Powertrain** (150 kg, pitch inertia 8 kg m^2, CG at x = 1.05 m, y = 0)
   on a front and a rear mount (0.25 m ahead of and 0.20 m behind its CG,
   380 / 300 kN/m): its bounce and pitch on the mounts couple (coupled modes
   on the car 9.8 Hz, mostly pitch, and 12.9 Hz, mostly bounce), which gives
   the floor/pad bump of Figure 3.13 in 12-14 Hz that the 10-DOF model lacks.
3. **Hub**: realistic tyre stiffness (190 / 215 kN/m instead of 433 / 410)
   and a little tyre damping move the wheel hop from 17.6-19.2 Hz to
   13.2-13.7 Hz (the thesis's measured hub mode, 13-14 Hz); with the softer
   tyres and the added masses the body modes drop (heave 1.78 -> 1.51 Hz,
   pitch 2.20 -> 2.06 Hz, roll 2.39 -> 2.23 Hz with the ballast and sliding
   struts; measured body bounce 1.75 Hz, Figure 3.13: the truth car is a
   little low there).
4. **Strut damping** 3500 / 1700 N s/m (thesis: 4500 / 1660; "the damping
   values may not be accurate enough").
5. **Coulomb friction** (120 N front, 90 N rear) in each strut, through the
   strut's top mount (600 / 500 kN/m): a Jenkins element, a Coulomb slider in
   series with a spring (:mod:`pipeline.dynamics.friction`), integrated in the
   time domain through every run, so the signals carry its harmonics and its
   amplitude dependence (small inputs stick and see a stiffer, less damped
   suspension than large ones, thesis section 4.4.1).  :func:`linearise`
   gives its describing-function approximation, which the simulated operator
   calibrates the exposures with; no analysis stage sees any of this.

The modes quoted are the undamped modes with the struts sliding freely
(:func:`mode_table`); a sticking strut adds its top mount's stiffness.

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
from pipeline.dynamics.friction import JenkinsElement, describing_stiffness, element_gradients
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
        # the frame's CG behind the cushion's reference point; cushion and runner mounts stay
        # where they are on the car, so the frame's heave and pitch couple
        fx = sx + float(sf.get("cg_offset_x", 0.0))
        bodies.append(Body("seat_frame", sf["mass"], sf["inertia_pitch"], sf["inertia_roll"], x=fx, y=sy,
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
            bodies.append(Body("powertrain", pt["mass"], pt["inertia_pitch"], x=px, y=py,
                               labels={"z": "powertrain", "theta": "powertrain pitch"}))
            # a front and a rear mount (bounce and pitch on its mounts); no roll: the mounts sit
            # on the car's centre line, so the powertrain takes no part in roll
            for end in ("front", "rear"):
                mx = px + float(pt[f"{end}_mount_dx"])
                cons.append(Connection(f"powertrain_mount_{end}", Point("body", mx, py), Point("powertrain", mx, py),
                                       pt[f"{end}_mount_stiffness"], pt[f"{end}_mount_damping"]))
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


def strut_friction(params: Mapping, spec: ModelSpec, friction: bool = True) -> list[JenkinsElement]:
    """The struts' Coulomb friction as Jenkins elements (slider in series with the top mount), FL FR RL RR.

    Each joins the body above a corner (``strut_top_<corner>``) and that corner's wheel; slip
    force and top-mount stiffness from ``[friction]``.  ``friction=False`` gives slip forces 0.
    """
    fr = params["friction"]
    out = []
    for c in CORNERS:
        axle = "front" if c[0] == "F" else "rear"
        out.append(JenkinsElement(f"strut_friction_{c}", spec.outputs[f"strut_top_{c}"], spec.outputs[f"wheel_{c}"],
                                  float(fr[f"{axle}_coulomb_n"]) if friction else 0.0,
                                  float(fr[f"{axle}_top_mount_stiffness"])))
    return out


def linearise(params: Mapping, f_hz: float, pads: Mapping[str, complex], occupant: str = "ballast:51",
              weight_kg: float | None = None, friction: bool = True, extras: bool = True, base=None):
    """Describing-function linearisation of the strut friction for one steady sine.

    The truth car's friction is integrated in the time domain (:mod:`pipeline.dynamics.friction`);
    this first-harmonic approximation is what the simulated rig operator calibrates with (the
    exposure amplitudes) and what the tests compare the time domain with.  Each strut's Jenkins
    element becomes its describing stiffness ``k_d(a)`` (complex, N/m:
    :func:`~pipeline.dynamics.friction.describing_stiffness`) at its extension amplitude ``a``,
    added to the assembled matrices as ``Re(k_d) g g^T`` (K) and ``Im(k_d) / omega g g^T`` (C); ``a``
    is iterated to a fixed point (geometric mean of successive amplitudes, at most
    ``[friction] iterations`` steps, to 1e-6 relative).  Returns (assembled model, describing
    stiffness per corner as complex N/m).  ``pads``: complex pad displacement amplitudes (m)
    per corner; ``base`` may pass the friction-free assembled truth car to reuse.
    """
    w = 2 * math.pi * f_hz
    asm = base if base is not None else assemble(truth_spec(params, occupant, weight_kg, extras=extras))
    if not friction:
        return asm, {c: 0j for c in CORNERS}
    elements = strut_friction(params, asm.spec)
    G = element_gradients(asm, elements)
    d, _ = describing_fixed_point(asm, elements, G, f_hz, pads, int(params["friction"]["iterations"]))
    return with_describing(asm, G, d, f_hz), dict(zip(CORNERS, (complex(v) for v in d)))


def with_describing(asm, G: np.ndarray, d: np.ndarray, f_hz: float):
    """``asm`` with each element's describing stiffness ``d`` (complex N/m) added at ``f_hz``:
    ``Re(d) g g^T`` to K and ``Im(d) / omega g g^T`` to C (``G``: the elements' gradients, (p, n))."""
    w = 2 * math.pi * f_hz
    return replace(asm, K=asm.K + (G.T * d.real) @ G, C=asm.C + (G.T * (d.imag / w)) @ G,
                   name=asm.name + "_linearised")


def describing_fixed_point(asm, elements, G: np.ndarray, f_hz: float, pads: Mapping[str, complex], iterations: int,
                           start: np.ndarray | None = None, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(describing stiffness per element, N/m complex; extension amplitude per element, m) at the fixed
    point of :func:`linearise`'s iteration, to ``tol`` relative in the amplitudes.  ``G``: the elements'
    gradients (:func:`~pipeline.dynamics.friction.element_gradients`, computed once by the caller);
    ``start``: amplitudes to start from (a warm start)."""
    w = 2 * math.pi * f_hz
    F = np.array([e.slip_force_n for e in elements])
    k = np.array([e.stiffness_n_per_m for e in elements])
    u = np.array([complex(pads.get(name, 0.0)) for name in asm.inputs])
    s = 1j * w
    A0 = asm.K + s * asm.C - w * w * asm.M
    rhs = (asm.B_k + s * asm.B_c) @ u
    amp = None if start is None else np.asarray(start, dtype=float)
    d = np.zeros(len(elements), dtype=complex) if amp is None else describing_stiffness(amp, F, k)
    for _ in range(iterations):
        X = np.linalg.solve(A0 + (G.T * d) @ G, rhs)
        new = np.maximum(np.abs(G @ X), 1e-12)
        amp_next = new if amp is None else np.sqrt(amp * new)
        done = amp is not None and np.all(np.abs(amp_next - amp) <= tol * amp_next)
        amp = amp_next
        d = describing_stiffness(amp, F, k)
        if done:
            break
    return d, amp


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
