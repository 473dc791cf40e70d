"""Candidate effects: named augmentations of the baseline ride model, and a fast evaluator.

Each :class:`Effect` has a few physical parameters with plausible bounds, an
"absent" value (the parameters at which the augmented model *is* the
baseline), a ``strength`` parameter (the one whose distance from absent says
whether the effect is there), multi-start points for the fit, and the
fingerprint it can produce (:mod:`.fingerprints`).

Candidates (``candidate_library``):

- ``seat_cushion_mode``: a seat frame of mass ``m_seat`` (kg, 0..40, absent 0)
  with pitch and roll radii of gyration ``rho_pitch``, ``rho_roll`` (m,
  0.05..1.2; effective values: frame plus the occupant's rotary inertia about
  the seat, the occupant or ballast being a point mass) on four mounts at
  (+-SEAT_MOUNT_HALF_X, +-SEAT_MOUNT_HALF_Y) m about the seat reference point,
  between the floor and the cushion; the occupant's (ballast's) connection to
  the floor now ends on the frame.  Total mount stiffness ``k_m = k5 / r``
  with the compliance ratio ``r`` (0..3, absent 0: rigid mounts); total mount
  damping ``c_m = d * c5 k_m / k5`` (same time constant as the cushion times
  ``d``, 0.2..5).  The frame's pitch and roll are the model's ``seat_pitch``
  and ``seat_roll`` (the cushion triangle's angles); without the frame those
  paths read the floor's angles.  Fingerprint: a resonance of the
  seat-referenced paths (seat/floor, seat/pad, seat_pitch/..), not of floor/pad.
- ``powertrain_mode``: a mass ``m_pt`` (kg, 0..300, absent 0) on vertical
  mounts at ``x_pt`` (m, 0.2..1.6, y = 0) of the body, mount frequency
  ``f_pt`` (Hz, 5..20) and damping ratio ``zeta_pt`` (0.02..0.5):
  a body resonance seen on every body path.
- ``tyre_damping``: a viscous damper ``c_tyre`` (N s/m, 0..2000, absent 0)
  parallel to each tyre: the height of the wheel-hop (hub) resonance.
- ``suspension_friction``: Coulomb friction ``F_front``, ``F_rear`` (N, 0..400,
  absent 0) in the struts.  In the frequency domain it is linearised per
  frequency and input amplitude by harmonic balance,
  ``c_eq = 4 F_c / (pi omega X_rel)`` added to the strut damper, with X_rel the
  strut's relative displacement amplitude, iterated to a fixed point
  (Newton's method, at most ``FRICTION_ITERATIONS`` steps), capped at
  ``c_stick`` (N s/m, 1e3..2e5, log; start 2e4): when a strut sticks, what
  still moves and dissipates is the strut's rubber mounting, so the
  equivalent damping of a sticking strut is that of its mounts, not infinite.
  Amplitude dependent: the fingerprint of a change between input amplitudes.
- ``top_mount_stiffness``: a series stiffness ``k_tm = c / tau`` between the
  damper and the body (``tau`` s, 0..0.03, absent 0: rigid mount), exactly
  eliminated in the frequency domain: the damper branch has the impedance
  ``i w c / (1 + i w tau)`` (damping falls off above 1/(2 pi tau)).
- ``parameter:<name>``: a nominal mass, stiffness, damping or inertia scaled by
  ``s`` (log scale, absent 1; plausible bounds ``PARAMETER_BOUNDS``: masses and
  inertias 0.75..1.33, stiffness 0.4..2.5, damping 1/3..3).  ``parameter:damping`` scales the
  front and rear strut damping together, ``parameter:tyre_stiffness`` all four
  tyres (the hub-mode frequency).

The evaluator (:func:`predict`) solves ``(K - w^2 M + i w C + sum_j dZ_j(w) g_j g_j^T) X = (B_k + i w B_c) u``
for all frequencies of one (mode, amplitude) group in one batched solve,
``dZ_j`` being the strut's extra impedance (top mount, friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from pipeline.dynamics import Angle, Body, Connection, Junction, ModelSpec, Point, assemble, build_model
from pipeline.dynamics.paths import resolve_path
from pipeline.dynamics.assembly import _gradients, pad_kinematics
from pipeline.dynamics.models import CORNER_PATTERNS

CORNERS = ("FL", "FR", "RL", "RR")
FRICTION_ITERATIONS = 30
FRICTION_CAP = 20000.0  # N s/m: default c_stick (a sticking strut is held by its mounts, not a rigid link)
DEFAULT_VELOCITY_MM_S = 80.0  # characterisation protocol: 80 mm/s peak pad velocity


# --------------------------------------------------------------------------- effect description

@dataclass(frozen=True)
class Effect:
    """A named candidate augmentation of the baseline model.

    ``params``: parameter names; ``bounds``: (lo, hi) per parameter in physical
    units; ``absent``: the values at which the model is the baseline;
    ``log``: per parameter, whether the fit works in log space; ``strength``:
    indices of the parameters whose distance from absent is the effect's size
    (the interval of at least one must exclude absent); ``starts``: multi-start
    points (physical units) besides absent; ``fingerprint``: what it can produce
    (``scope``: 'seat' | 'body' | 'any'; ``kinds``: a subset of
    {'missing_resonance', 'shifted_resonance', 'level', 'amplitude_dependence'};
    ``band``: (lo, hi) Hz where it acts).
    """

    name: str
    params: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    absent: tuple[float, ...]
    units: tuple[str, ...]
    strength: tuple[int, ...]
    log: tuple[bool, ...]
    starts: tuple[tuple[float, ...], ...] = ()
    fingerprint: Mapping = field(default_factory=dict)
    description: str = ""
    apply: Callable | None = None       # (spec, values, ctx) -> spec (structural change)
    overrides: Callable | None = None   # (values, ctx) -> {connection/body edits} (parameter scale)
    strut: Callable | None = None       # (values, ctx) -> {'tau': .., 'friction': {corner: F}}

    @property
    def k(self) -> int:
        return len(self.params)

    def clip(self, values) -> tuple[float, ...]:
        return tuple(float(min(max(v, lo), hi)) for v, (lo, hi) in zip(values, self.bounds))


@dataclass
class Context:
    """The baseline model: name, occupant, the built spec and a few nominal values."""

    occupant: str
    model: str = "integrated_10dof"
    overrides: Mapping | None = None
    spec: ModelSpec | None = None

    def __post_init__(self):
        if self.spec is None:
            self.spec = build_model(self.model, occupant=self.occupant, overrides=self.overrides)
        sp = self.spec
        self.seat_point = (float(sp.parameters["seat_x"]), float(sp.parameters["seat_y"]))
        cons = {c.name: c for c in sp.connections}
        self.k5 = float(sp.parameters.get("k5", 200000.0))
        self.c5 = float(sp.parameters.get("c5", 875.6))
        self.strut_damping = {c: cons[f"suspension_{c}"].c for c in CORNERS if f"suspension_{c}" in cons}


# --------------------------------------------------------------------------- structural augmentations

def _is_floor(pt: Point, ctx: Context) -> bool:
    return (pt.body == "body" and pt.source is None
            and abs(pt.x - ctx.seat_point[0]) < 1e-9 and abs(pt.y - ctx.seat_point[1]) < 1e-9)


SEAT_MOUNT_HALF_X = 0.20  # m: seat rails ~0.4 m apart, fore-aft and across (a typical car seat)
SEAT_MOUNT_HALF_Y = 0.20


def _seat_frame(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
    m_s, r, d, rho_p, rho_r = v
    if m_s <= 0 and r <= 0:
        return spec
    sx, sy = ctx.seat_point
    frame = Point("seat_frame", sx, sy)
    k_m = ctx.k5 / max(r, 1e-6)
    c_m = d * ctx.c5 * k_m / ctx.k5
    occupant_bodies = {"ballast", "lower_torso"}
    cons = []
    for c in spec.connections:
        if _is_floor(c.a, ctx) and c.b.body in occupant_bodies:
            c = replace(c, a=frame)
        elif _is_floor(c.b, ctx) and c.a.body in occupant_bodies:
            c = replace(c, b=frame)
        cons.append(c)
    outs = dict(spec.outputs)
    rotates = m_s >= 0.01  # a massless frame (no inertia allowed) only translates: it turns with the floor
    if rotates:
        hx, hy = SEAT_MOUNT_HALF_X, SEAT_MOUNT_HALF_Y
        for i, (dx, dy) in enumerate(((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))):
            cons.append(Connection(f"seat_mount_{i + 1}", Point("body", sx + dx, sy + dy),
                                   Point("seat_frame", sx + dx, sy + dy), k_m / 4, c_m / 4))
        body = Body("seat_frame", m_s, m_s * rho_p ** 2, m_s * rho_r ** 2, x=sx, y=sy,
                    labels={"z": "seat frame", "theta": "seat frame pitch", "phi": "seat frame roll"})
        outs["seat_pitch"] = Angle("seat_frame", "theta")
        outs["seat_roll"] = Angle("seat_frame", "phi")
    else:
        cons.append(Connection("seat_mounts", Point("body", sx, sy), frame, k_m, c_m))
        body = Body("seat_frame", 0.0, x=sx, y=sy, labels={"z": "seat frame"})
    seat = outs.get("seat")
    if isinstance(seat, Junction) and _is_floor(seat.b, ctx):
        outs["seat"] = replace(seat, b=frame)
    elif isinstance(seat, Point) and _is_floor(seat, ctx):
        outs["seat"] = frame
    outs["seat_frame"] = frame
    return replace(spec, bodies=list(spec.bodies) + [body], connections=cons, outputs=outs)


def _powertrain(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
    m, f, zeta, x = v
    if m < 0.01:  # below 10 g the mounts' stiffness would fall under the assembly's conditioning check
        return spec
    k = m * (2 * np.pi * f) ** 2
    c = 2 * zeta * math.sqrt(k * m)
    bodies = list(spec.bodies) + [Body("powertrain", m, x=x, y=0.0, labels={"z": "powertrain"})]
    cons = list(spec.connections) + [Connection("powertrain_mounts", Point("body", x, 0.0),
                                                Point("powertrain", x, 0.0), k, c)]
    return replace(spec, bodies=bodies, connections=cons)


def _tyre_damping(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
    (ct,) = v
    if ct <= 0:
        return spec
    cons = [replace(c, c=c.c + ct) if c.name.startswith("tyre_") else c for c in spec.connections]
    return replace(spec, connections=cons)


# parameter:<name> -> how to scale it in the spec: ('con', prefix list, 'k'|'c') or ('body', names, attr)
PARAMETERS: dict[str, tuple] = {
    "sprung_mass": ("body", ("body",), "mass"),
    "pitch_inertia": ("body", ("body",), "inertia_pitch"),
    "roll_inertia": ("body", ("body",), "inertia_roll"),
    "front_unsprung_mass": ("body", ("wheel_FL", "wheel_FR"), "mass"),
    "rear_unsprung_mass": ("body", ("wheel_RL", "wheel_RR"), "mass"),
    "front_suspension_stiffness": ("con", ("suspension_FL", "suspension_FR"), "k"),
    "rear_suspension_stiffness": ("con", ("suspension_RL", "suspension_RR"), "k"),
    "front_damping": ("con", ("suspension_FL", "suspension_FR"), "c"),
    "rear_damping": ("con", ("suspension_RL", "suspension_RR"), "c"),
    "damping": ("con", ("suspension_FL", "suspension_FR", "suspension_RL", "suspension_RR"), "c"),
    "front_tyre_stiffness": ("con", ("tyre_FL", "tyre_FR"), "k"),
    "rear_tyre_stiffness": ("con", ("tyre_RL", "tyre_RR"), "k"),
    "tyre_stiffness": ("con", ("tyre_FL", "tyre_FR", "tyre_RL", "tyre_RR"), "k"),
    "rear_roll_stiffness": ("con", ("rear_roll_coupling",), "k"),
    "cushion_stiffness": ("con", ("cushion",), "k"),       # ballast occupant (k5)
    "cushion_damping": ("con", ("cushion",), "c"),          # ballast occupant (c5)
    "lower_torso_stiffness": ("con", ("seat_lower_torso",), "k"),  # human occupant (k4 k5 / (k4 + k5))
    "lower_torso_damping": ("con", ("seat_lower_torso",), "c"),
}
# plausible scale bounds by kind: masses and inertias are weighed or computed (+-33 %); stiffness and
# damping of rubber, tyres and dampers are uncertain by factors (the thesis: "damping values may not be
# accurate enough"; realistic tyres are ~0.45-0.5 of the printed tyre stiffness)
PARAMETER_BOUNDS = {"mass": (0.75, 4 / 3), "inertia_pitch": (0.75, 4 / 3), "inertia_roll": (0.75, 4 / 3),
                    "k": (0.4, 2.5), "c": (1 / 3, 3.0)}
SEAT_PARAMETERS = {"cushion_stiffness", "cushion_damping", "lower_torso_stiffness", "lower_torso_damping"}


def _scale_parameter(name: str):
    kind, targets, attr = PARAMETERS[name]

    def apply(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
        (s,) = v
        if s == 1.0:
            return spec
        if kind == "body":
            bodies = [replace(b, **{attr: getattr(b, attr) * s}) if b.name in targets else b for b in spec.bodies]
            return replace(spec, bodies=bodies)
        cons = [replace(c, **{attr: getattr(c, attr) * s}) if c.name in targets else c for c in spec.connections]
        return replace(spec, connections=cons)

    return apply


def parameter_available(name: str, spec: ModelSpec) -> bool:
    kind, targets, attr = PARAMETERS[name]
    names = {b.name for b in spec.bodies} if kind == "body" else {c.name for c in spec.connections}
    if not all(t in names for t in targets):
        return False
    if kind == "body":
        return all(getattr(b, attr) is not None for b in spec.bodies if b.name in targets)
    return any(getattr(c, attr) > 0 for c in spec.connections if c.name in targets)


# The baseline's uncertain parameters (issue 6, step 4: every candidate is refitted with them):
# tyre stiffness (the printed 433/410 kN/m are stiff for radial tyres), strut damping (the thesis:
# "the damping values may not be accurate enough") and the seat (cushion or buttocks) stiffness and
# damping.  Front-rear pairs are a common scale and a front/rear balance (front x s b, rear x s / b),
# so that "all dampers 40 % stronger" is one parameter.  name -> (targets, attribute, bounds); pairs:
# name -> (front targets, rear targets, attribute, scale bounds, balance bounds).
UNCERTAIN_PAIRS = {
    "tyre_stiffness": (("tyre_FL", "tyre_FR"), ("tyre_RL", "tyre_RR"), "k", (0.4, 2.5), (2 / 3, 1.5)),
    "damping": (("suspension_FL", "suspension_FR"), ("suspension_RL", "suspension_RR"), "c", (1 / 3, 3.0),
                (0.5, 2.0)),
}
UNCERTAIN_SEAT = {   # the first of each list the baseline has
    "stiffness": ("cushion_stiffness", "lower_torso_stiffness"),
    "damping": ("cushion_damping", "lower_torso_damping"),
}
CALIBRATION = "calibration"


def uncertain_names(ctx: Context) -> tuple[str, ...]:
    """The calibration's parameter names for this baseline: ``parameter:<name>`` when reported."""
    names = []
    for pair in UNCERTAIN_PAIRS:
        names += [pair, f"{pair}_front_rear"]
    for options in UNCERTAIN_SEAT.values():
        names += [n for n in options if parameter_available(n, ctx.spec)][:1]
    return tuple(names)


def covered_by_calibration(name: str) -> bool:
    """Is ``parameter:<name>`` one of the calibration's parameters (or a front/rear part of one)?"""
    pairs = {p for p in UNCERTAIN_PAIRS} | {f"{e}_{p}" for p in UNCERTAIN_PAIRS for e in ("front", "rear")}
    return name in pairs or any(name in opts for opts in UNCERTAIN_SEAT.values())


def _calibrate(names: Sequence[str]):
    def apply(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
        scale: dict[tuple[str, str], float] = {}
        vals = dict(zip(names, v))
        for pair, (front, rear, attr, _, _) in UNCERTAIN_PAIRS.items():
            s_, b = vals.get(pair, 1.0), vals.get(f"{pair}_front_rear", 1.0)
            for t in front:
                scale[(t, attr)] = s_ * b
            for t in rear:
                scale[(t, attr)] = s_ / b
        for n in names:
            if n in PARAMETERS and n not in UNCERTAIN_PAIRS:
                _, targets, attr = PARAMETERS[n]
                for t in targets:
                    scale[(t, attr)] = vals[n]
        cons = []
        for c in spec.connections:
            for attr in ("k", "c"):
                f = scale.get((c.name, attr), 1.0)
                if f != 1.0:
                    c = replace(c, **{attr: getattr(c, attr) * f})
            cons.append(c)
        return replace(spec, connections=cons)

    return apply


def calibration_effect(ctx: Context, fixed: Sequence[str] = ()) -> Effect:
    """The baseline's uncertain parameters as one always-refitted effect (absent = nominal).

    ``fixed``: names held at nominal (the likelihood-ratio test of one parameter).
    Not a candidate: it is in every fit (:mod:`.select`); a parameter whose
    interval excludes nominal and whose fixing at nominal costs more than the
    significance threshold is reported as ``parameter:<name>``.
    """
    names = [n for n in uncertain_names(ctx) if n not in set(fixed)]
    bounds = []
    for n in names:
        if n in UNCERTAIN_PAIRS:
            bounds.append(UNCERTAIN_PAIRS[n][3])
        elif n.endswith("_front_rear"):
            bounds.append(UNCERTAIN_PAIRS[n[:-len("_front_rear")]][4])
        else:
            bounds.append(PARAMETER_BOUNDS[PARAMETERS[n][2]])
    k = len(names)
    start_tyre = tuple(0.5 if n == "tyre_stiffness" else 1.0 for n in names)
    return Effect(CALIBRATION, tuple(names), tuple(bounds), (1.0,) * k, ("x nominal",) * k, tuple(range(k)),
                  (True,) * k, starts=(start_tyre,), fingerprint={"scope": "any", "kinds": set(), "band": (0, 1e9)},
                  description="the baseline's uncertain parameters (tyre stiffness, strut damping, seat), refitted",
                  apply=_calibrate(tuple(names)))


def candidate_library(ctx: Context) -> list[Effect]:
    """All candidate effects applicable to the baseline model of ``ctx``."""
    lib = [
        Effect("seat_cushion_mode", ("m_seat", "compliance_ratio", "mount_damping_scale", "rho_pitch", "rho_roll"),
               ((0.0, 40.0), (0.0, 3.0), (0.2, 5.0), (0.05, 1.2), (0.05, 1.2)), (0.0, 0.0, 1.0, 0.3, 0.3),
               ("kg", "k5/k_mount", "x c5 k_m/k5", "m", "m"),
               (0,), (False, False, True, True, True),
               starts=((12.0, 0.5, 1.0, 0.3, 0.3), (12.0, 1.5, 1.0, 0.3, 0.3), (25.0, 1.0, 1.0, 0.3, 0.3),
                       (6.0, 0.3, 2.0, 0.3, 0.3), (15.0, 0.4, 3.0, 0.6, 0.9)),
               fingerprint={"scope": "seat", "kinds": {"missing_resonance", "shifted_resonance", "level"},
                            "band": (4.0, 25.0)},
               description="seat-frame mass on its own mounts between floor and cushion",
               apply=_seat_frame),
        Effect("powertrain_mode", ("m_pt", "f_pt", "zeta_pt", "x_pt"),
               ((0.0, 300.0), (5.0, 20.0), (0.02, 0.5), (0.2, 1.6)), (0.0, 12.0, 0.1, 1.0),
               ("kg", "Hz", "-", "m"), (0,), (False, False, True, False),
               starts=tuple((100.0, f, 0.1, 1.0) for f in (7.0, 9.5, 12.0, 14.5, 17.0)),
               fingerprint={"scope": "body", "kinds": {"missing_resonance", "shifted_resonance", "level"},
                            "band": (4.0, 25.0)},
               description="powertrain mass on vertical mounts on the body, at x_pt",
               apply=_powertrain),
        Effect("tyre_damping", ("c_tyre",), ((0.0, 2000.0),), (0.0,), ("N s/m",), (0,), (False,),
               starts=((300.0,), (700.0,), (1400.0,)),
               fingerprint={"scope": "body", "kinds": {"shifted_resonance", "level"}, "band": (8.0, 25.0)},
               description="viscous damping parallel to each tyre (hub-mode height)",
               apply=_tyre_damping),
        Effect("suspension_friction", ("F_front", "F_rear", "c_stick"), ((0.0, 400.0), (0.0, 400.0), (1e3, 2e5)),
               (0.0, 0.0, FRICTION_CAP), ("N", "N", "N s/m"), (0, 1), (False, False, True),
               starts=((100.0, 100.0, FRICTION_CAP), (200.0, 50.0, FRICTION_CAP), (100.0, 100.0, 5000.0)),
               fingerprint={"scope": "body", "kinds": {"amplitude_dependence", "shifted_resonance", "level"},
                            "band": (0.0, 25.0)},
               description="Coulomb friction in the struts (harmonic-balance equivalent damping per amplitude)",
               strut=lambda v, ctx: {"friction": {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]},
                                     "c_stick": v[2] if len(v) > 2 else FRICTION_CAP}),
        Effect("top_mount_stiffness", ("tau",), ((0.0, 0.03),), (0.0,), ("s (= c/k_tm)",), (0,), (False,),
               starts=((0.005,), (0.012,), (0.022,)),
               fingerprint={"scope": "body", "kinds": {"shifted_resonance", "level"}, "band": (3.0, 25.0)},
               description="series stiffness k_tm = c/tau in the damper mounting (damping falls off above 1/(2 pi tau))",
               strut=lambda v, ctx: {"tau": v[0]}),
    ]
    for name in PARAMETERS:
        if not parameter_available(name, ctx.spec) or covered_by_calibration(name):
            continue
        scope = "seat" if name in SEAT_PARAMETERS else "body"
        lib.append(Effect(f"parameter:{name}", ("scale",), (PARAMETER_BOUNDS[PARAMETERS[name][2]],), (1.0,),
                          ("x nominal",), (0,), (True,), starts=((0.8,), (1.25,)),
                          fingerprint={"scope": scope, "kinds": {"shifted_resonance", "level"}, "band": (0.0, 25.0)},
                          description=f"nominal {name.replace('_', ' ')} scaled",
                          apply=_scale_parameter(name)))
    return lib


def get_effect(name: str, ctx: Context) -> Effect:
    for e in candidate_library(ctx):
        if e.name == name:
            return e
    raise ValueError(f"unknown effect {name!r}; candidates are: {', '.join(e.name for e in candidate_library(ctx))}")


# --------------------------------------------------------------------------- realising a model

@dataclass
class Realised:
    """An assembled augmented model plus its strut impedance modifications."""

    asm: object
    strut_g: dict            # corner -> gradient over the DOFs of the strut's relative displacement
    strut_c: dict            # corner -> damper c of the strut (N s/m)
    tau: float = 0.0
    friction: dict = field(default_factory=dict)
    c_stick: float = FRICTION_CAP   # N s/m, the cap of the friction's equivalent damping


def realise(ctx: Context, steps: Sequence[tuple[Effect, Sequence[float]]]) -> Realised:
    """Apply the (effect, values) steps to the baseline spec (parameter scales first) and assemble."""
    spec = ctx.spec
    ordered = sorted(steps, key=lambda s: 0 if s[0].name.startswith("parameter:") else 1)
    tau, friction, c_stick = 0.0, {}, FRICTION_CAP
    for eff, vals in ordered:
        if eff.apply is not None:
            spec = eff.apply(spec, tuple(vals), ctx)
        if eff.strut is not None:
            st = eff.strut(tuple(vals), ctx)
            tau += st.get("tau", 0.0)
            for c, F in st.get("friction", {}).items():
                friction[c] = friction.get(c, 0.0) + F
            c_stick = st.get("c_stick", c_stick)
    asm = assemble(spec)
    bodies = {b.name: b for b in spec.bodies}
    index = {d: i for i, d in enumerate(asm.dofs)}
    g, cs = {}, {}
    for con in spec.connections:
        if con.name.startswith("suspension_"):
            c = con.name.split("_", 1)[1]
            ga, _ = _gradients(con.a, bodies, index, spec.inputs, asm.n, con.name)
            gb, _ = _gradients(con.b, bodies, index, spec.inputs, asm.n, con.name)
            g[c], cs[c] = gb - ga, con.c
    return Realised(asm, g, cs, tau, {k: v for k, v in friction.items() if v > 0}, c_stick)


# --------------------------------------------------------------------------- prediction

@dataclass
class Group:
    """Rows of the measured table sharing a mode and an amplitude group: one batched solve."""

    mode: str
    amp: str
    f: np.ndarray                # unique frequencies (Hz)
    amplitude_m: np.ndarray      # pad corner displacement amplitude per frequency (m)
    rows: list                   # (row indices, frequency indices, path)
    u: np.ndarray | None = None  # (F, 4) measured pad pattern per frequency, FL FR RL RR, per amplitude_m
    _kin: dict | None = field(default=None, repr=False)   # pad kinematics of u per frequency (cached)
    _nominal: tuple | None = field(default=None, repr=False)  # (key, nominal pattern per frequency) (cached)


def make_groups(data, outputs) -> list[Group]:
    """Group the rows of a normalised measured table (see :func:`pipeline.discrepancy.gap.normalise`)."""
    groups = []
    for (mode, amp), sub in data.groupby(["mode", "amp"], sort=True):
        f, inv = np.unique(sub["frequency_hz"].to_numpy(float), return_inverse=True)
        amp_mm = np.zeros(f.size)
        np.maximum.at(amp_mm, inv, sub["input_amplitude_mm"].to_numpy(float))
        rows = []
        for path, ps in sub.groupby("path", sort=True):
            resolve_path(path, mode, outputs)   # fail early on a path the model cannot read
            pos = np.searchsorted(f, ps["frequency_hz"].to_numpy(float))
            rows.append((ps.index.to_numpy(), pos, str(path)))
        # input_amplitude_mm is the mean actuator amplitude (ETL); the pattern's corner amplitude is
        # that over the mean |pattern| (1 for heave/pitch/roll, 1/2 for pitch-roll: two pads still)
        pat = CORNER_PATTERNS.get(str(mode), {"x": 1})
        scale = float(np.mean([abs(v) for v in pat.values()]))
        amplitude_m = amp_mm / 1000.0 / scale
        groups.append(Group(str(mode), str(amp), f, amplitude_m, rows, _measured_pattern(sub, inv, f, amplitude_m)))
    return groups


PAD_PATTERN_COLUMNS = tuple(f"pad_accel_{part}_{c}_ms2" for c in CORNERS for part in ("re", "im"))


def _measured_pattern(sub, inv, f, amplitude_m) -> np.ndarray | None:
    """The pads' measured displacement phasors (ETL pad_accel_* columns) per frequency, per amplitude_m.

    None (the nominal pattern is used) unless every row of the group has all four corners.
    """
    if not all(c in sub.columns for c in PAD_PATTERN_COLUMNS):
        return None
    a = sub[list(PAD_PATTERN_COLUMNS)].to_numpy(float)
    if not np.all(np.isfinite(a)):
        return None
    acc = np.zeros((f.size, len(CORNERS)), dtype=complex)
    acc[inv] = a[:, 0::2] + 1j * a[:, 1::2]            # every row of a run carries the same pattern
    w = 2 * np.pi * f
    disp = acc / (-(w * w))[:, None]                    # displacement phasor, m
    return disp / amplitude_m[:, None]


def group_pattern(asm, grp: Group) -> np.ndarray:
    """(F, m) input pattern per frequency over ``asm.inputs``: measured where known, else the nominal one.

    The same array object for the same inputs and pattern (its kinematics are cached on it)."""
    if grp.u is not None and tuple(asm.inputs) == CORNERS:
        return grp.u
    nominal = _pattern(asm, grp.mode)
    key = (tuple(asm.inputs), nominal.tobytes())
    if grp._nominal is None or grp._nominal[0] != key:
        grp._nominal = (key, np.repeat(nominal[None], grp.f.size, axis=0))
    return grp._nominal[1]


def _group_kinematics(asm, grp: Group, U: np.ndarray) -> dict:
    """Pad heave (m), pitch and roll (rad) of each frequency's pattern (cached on the group)."""
    if grp._kin is None or grp._kin["U"] is not U:
        geo = asm.spec.geometry or {}
        per = [pad_kinematics(geo, dict(zip(asm.inputs, row))) for row in U]
        grp._kin = {"U": U, **{k: np.array([p[k] for p in per]) for k in ("heave", "pitch", "roll", "warp")}}
    return grp._kin


def _pattern(asm, mode: str) -> np.ndarray:
    pat = asm.spec.patterns[mode]
    return np.array([complex(pat.get(k, 0.0)) for k in asm.inputs])


def _system(rm: Realised, f: np.ndarray):
    """A(f) (F, n, n) with the strut modifications except friction; s; strut gradients."""
    asm = rm.asm
    s = 2j * np.pi * f
    A = asm.K[None] + s[:, None, None] * asm.C[None] + (s * s)[:, None, None] * asm.M[None]
    corners = [c for c in CORNERS if c in rm.strut_g]
    G = np.array([rm.strut_g[c] for c in corners])            # (j, n)
    GG = np.einsum("ji,jk->jik", G, G)                         # (j, n, n)
    if rm.tau > 0:
        cj = np.array([rm.strut_c[c] for c in corners])
        dZ = s[:, None] * cj[None] / (1 + s[:, None] * rm.tau) - s[:, None] * cj[None]   # (F, j)
        A = A + np.tensordot(dZ, GG, axes=(1, 0))
    return A, s, corners, G, GG


def solve_group(rm: Realised, grp: Group, tol: float = 1e-6):
    """Complex DOF responses X (F, n) per unit pattern, s (F,), pattern u (friction: at the group's amplitudes)."""
    asm = rm.asm
    u = group_pattern(asm, grp)                                 # (F, m)
    A, s, corners, G, GG = _system(rm, grp.f)
    rhs = u @ asm.B_k.T + s[:, None] * (u @ asm.B_c.T)
    X = np.linalg.solve(A, rhs[..., None])[..., 0]
    if not rm.friction:
        return X, s, u
    Fc = np.array([rm.friction.get(c, 0.0) for c in corners])
    w = np.abs(s)
    amp = grp.amplitude_m
    cap = math.log(rm.c_stick)

    def target(X):  # log of the harmonic-balance damping for the current response
        xrel = np.abs(X @ G.T) * amp[:, None]
        return np.clip(np.log(4 * np.maximum(Fc[None], 1e-9) / (np.pi * w[:, None] * np.maximum(xrel, 1e-12))),
                       -14.0, cap)

    # warm start from the last fixed point of this group (the fit's evaluations differ by small steps,
    # so Newton needs one or two iterations instead of five or six); the answer is the same to tol
    key = (grp.mode, grp.amp, grp.f.tobytes(), tuple(corners))
    l = target(X)
    last = _FRICTION_START.get(key)
    if last is not None and last.shape == l.shape:
        l = last
    # fixed point l = L(l) in l = ln c_eq (per frequency and strut) by Newton's method: with
    # Af X = rhs, dX/dl_j = -Af^-1 g_j (s c_j g_j . X), so dL_i/dl_j = -Re(conj(x_i) dx_i/dl_j)/|x_i|^2,
    # x_i = g_i . X, from one extra solve with the strut gradients as right-hand sides
    nj = len(corners)
    eye = np.eye(nj)[None]
    for _ in range(FRICTION_ITERATIONS):
        c = np.exp(l)
        Af = A + np.tensordot(s[:, None] * c, GG, axes=(1, 0))
        sol = np.linalg.solve(Af, np.concatenate([rhs[..., None], np.repeat(G.T[None], len(s), 0)], axis=2))
        X, Y = sol[..., 0], sol[..., 1:]                          # (F, n), (F, n, j)
        x = X @ G.T                                                # (F, j)
        L = target(X)
        g = L - l
        if np.max(np.abs(g)) < tol:
            break
        GY = np.einsum("in,fnj->fij", G, Y)                        # g_i . Af^-1 g_j
        dx = -GY * (s[:, None] * c * x)[:, None, :]                # dx_i/dl_j
        dL = -np.real(np.conj(x)[:, :, None] * dx) / np.maximum(np.abs(x) ** 2, 1e-300)[:, :, None]
        free = (L > -14.0 + 1e-9) & (L < cap - 1e-9)
        dL = dL * free[:, :, None]
        step = np.linalg.solve(eye - dL, g[..., None])[..., 0]
        l = np.minimum(l + np.clip(step, -2.0, 2.0), cap)
    if len(_FRICTION_START) > 256:
        _FRICTION_START.clear()
    _FRICTION_START[key] = l
    return X, s, u


_FRICTION_START: dict = {}   # (mode, amplitude group, frequencies, struts) -> last ln c_eq (warm start)


def reset_friction_starts() -> None:
    """Forget the friction solver's warm starts (results then depend on this run's calls only)."""
    _FRICTION_START.clear()


def _linear_solves(rm: Realised, groups: Sequence[Group]) -> dict:
    """Linear model: one batched solve over every distinct frequency, each group's pattern a column.

    Returns (mode, amp) -> (X (F, n), s (F,), pattern (F, m)) for each group.
    """
    asm = rm.asm
    fu = np.unique(np.concatenate([g.f for g in groups]))
    A, s, *_ = _system(rm, fu)
    pats = [group_pattern(asm, g) for g in groups]
    rhs = np.zeros((fu.size, asm.n, len(groups)), dtype=complex)
    for j, (g, U) in enumerate(zip(groups, pats)):
        pos = np.searchsorted(fu, g.f)
        rhs[pos, :, j] = U @ asm.B_k.T + s[pos, None] * (U @ asm.B_c.T)
    X = np.linalg.solve(A, rhs)                                 # (F, n, groups)
    return {(g.mode, g.amp): (X[np.searchsorted(fu, g.f), :, j], s[np.searchsorted(fu, g.f)], U)
            for j, (g, U) in enumerate(zip(groups, pats))}


def predict(rm: Realised, groups: Sequence[Group], n_rows: int) -> np.ndarray:
    """Complex model transmissibility at each row of the measured table (row order)."""
    out = np.full(n_rows, np.nan + 0j)
    asm = rm.asm
    lin = _linear_solves(rm, groups) if not rm.friction else None
    for grp in groups:
        X, s, u = lin[(grp.mode, grp.amp)] if lin is not None else solve_group(rm, grp)
        kin = _group_kinematics(asm, grp, u)
        cache = {}

        def ev(name):
            if name not in cache:
                if name.startswith("pad_"):
                    cache[name] = kin[name[4:]]
                else:
                    cache[name] = asm.outputs[name].evaluate(s, X, u)
            return cache[name]

        for idx, pos, path in grp.rows:
            o, r = resolve_path(path, grp.mode, asm.outputs)   # an effect may add outputs (seat_pitch)
            out[idx] = (ev(o) / ev(r))[pos]
    return out


# --------------------------------------------------------------------------- synthetic "measured" tables

DEFAULT_PATHS = {   # the ETL's characterisation paths (pipeline.stages.transmissibility), per mode
    "heave": ("floor/pad", "seat/pad", "seat/floor"),
    "pitch": ("floor_pitch/pad_pitch", "floor/pad_pitch", "seat/floor_pitch", "seat_pitch/floor_pitch"),
    "roll": ("floor_roll/pad_roll", "floor/pad_roll", "seat/floor_roll", "seat_roll/floor_roll"),
}


def design(freqs, velocities_mm_s=(DEFAULT_VELOCITY_MM_S,), paths: Mapping | None = None):
    """A measured-table skeleton: every mode x path x frequency x peak pad velocity."""
    import pandas as pd

    rows = []
    for mode, ps in (paths or DEFAULT_PATHS).items():
        mean_pat = float(np.mean([abs(x) for x in CORNER_PATTERNS[mode].values()]))
        for p in ps:
            for v in velocities_mm_s:
                for f in freqs:   # mean actuator amplitude, as the ETL records it
                    rows.append({"mode": mode, "path": p, "frequency_hz": float(f),
                                 "input_amplitude_mm": v / (2 * np.pi * f) * mean_pat})
    return pd.DataFrame(rows)


def synthesise(ctx: Context, steps, skeleton, sigma: float = 0.03, seed: int = 0, n_blocks: int = 8):
    """Model magnitudes with effects ``steps`` times exp(sigma N(0,1)); coherence consistent with sigma."""
    from .gap import normalise

    d = normalise(skeleton.assign(magnitude=1.0))
    rm = realise(ctx, steps)
    H = predict(rm, make_groups(d, rm.asm.outputs), len(d))
    rng = np.random.default_rng(seed)
    g2 = 1.0 / (1.0 + 2 * n_blocks * sigma ** 2)
    out = skeleton.copy()
    out["magnitude"] = np.abs(H) * np.exp(sigma * rng.standard_normal(len(d)))
    out["phase_deg"] = np.degrees(np.angle(H))
    out["coherence"] = g2
    out["n_blocks"] = n_blocks
    return out


# --------------------------------------------------------------------------- nonlinear (time-domain) truth

def time_domain_friction(ctx: Context, steps, skeleton, friction: Mapping[str, float], *, fs: float = 1000.0,
                         v0: float = 1e-3, settle_s: float = 2.5, periods: int = 4, min_window_s: float = 2.0,
                         newton: int = 2, ramp_s: float = 1.0):
    """Measured magnitudes of a car with TRUE Coulomb friction in the struts, by time-domain simulation.

    Not the fit's harmonic-balance approximation: the nonlinear model
    ``M x'' + C x' + K x + sum_j g_j F_j tanh(g_j . x' / v0) = B_k u + B_c u'``
    (``v0`` = 1 mm/s regularises the sign function) is integrated with the
    implicit average-acceleration Newmark scheme (unconditionally stable,
    no numerical damping, period error (w dt)^2/12 = 3e-4 at 20 Hz and 2 kHz)
    with ``newton`` Newton iterations per step on the friction force, all
    frequencies of one (mode, amplitude) group at once.  The input is the sine
    of the row's amplitude, faded in over ``ramp_s``; after ``settle_s`` the
    fundamental Fourier component over an integer number of periods (at least
    ``periods`` and ``min_window_s``) of each output's and reference's
    acceleration gives the transmissibility.  Only models without massless
    DOFs (ballast or no occupant; the 3-DOF human is fine too).
    ``steps``: other (linear) effects in the truth car, applied first.
    Returns ``skeleton`` with ``magnitude`` and ``phase_deg`` columns.
    """
    from .gap import normalise

    d = normalise(skeleton.assign(magnitude=1.0))
    rm = realise(ctx, steps)
    asm = rm.asm
    if np.any(np.diag(asm.M) == 0):
        raise ValueError("time_domain_friction needs a model without massless DOFs")
    if rm.tau > 0:
        raise ValueError("time_domain_friction does not model the top mount")
    corners = [c for c in CORNERS if c in rm.strut_g]
    G = np.array([rm.strut_g[c] for c in corners])
    Fc = np.array([float(friction.get(c, 0.0)) for c in corners])
    M, C, K = asm.M, asm.C, asm.K
    dt = 1.0 / fs
    groups = make_groups(d, asm.outputs)
    # one batch over every (mode, amplitude, frequency) channel
    pats = np.vstack([np.repeat(_pattern(asm, g.mode).real[None], g.f.size, axis=0) for g in groups])
    f = np.concatenate([g.f for g in groups])
    A = np.concatenate([g.amplitude_m for g in groups])
    offs = np.cumsum([0] + [g.f.size for g in groups])
    w = 2 * np.pi * f
    T_win = np.maximum(np.ceil(np.maximum(periods / f, min_window_s) * f - 1e-9) / f, 1.0 / f)
    nst = int(np.ceil((settle_s + T_win.max()) * fs)) + 1
    Fn, n = f.size, asm.n
    bk, bc = pats @ asm.B_k.T, pats @ asm.B_c.T          # (F, n)
    x = np.zeros((Fn, n)); v = np.zeros((Fn, n)); a = np.zeros((Fn, n))
    Keff0 = M + dt / 2 * C + dt * dt / 4 * K
    GG = np.einsum("ji,jk->jik", G, G)
    SX = np.zeros((Fn, n), dtype=complex)
    SU = np.zeros(Fn, dtype=complex)
    for k in range(1, nst):
        tk = k * dt
        if tk < ramp_s:
            ph = np.pi * tk / ramp_s
            env, denv, d2env = 0.5 - 0.5 * np.cos(ph), 0.5 * np.pi / ramp_s * np.sin(ph), \
                0.5 * (np.pi / ramp_s) ** 2 * np.cos(ph)
        else:
            env, denv, d2env = 1.0, 0.0, 0.0
        sn, cs = np.sin(w * tk), np.cos(w * tk)
        q = A * env * sn
        dq = A * (denv * sn + env * w * cs)
        fext = q[:, None] * bk + dq[:, None] * bc
        base_x = x + dt * v + dt * dt / 4 * a
        base_v = v + dt / 2 * a
        a_new = a
        for _ in range(newton):
            xn = base_x + dt * dt / 4 * a_new
            vn = base_v + dt / 2 * a_new
            th = np.tanh((vn @ G.T) / v0)
            R = a_new @ M.T + vn @ C.T + xn @ K.T + (Fc[None] * th) @ G - fext
            ct = Fc[None] / v0 * (1 - th * th)
            J = Keff0[None] + (dt / 2) * np.tensordot(ct, GG, axes=(1, 0))
            a_new = a_new - np.linalg.solve(J, R[..., None])[..., 0]
        x = base_x + dt * dt / 4 * a_new
        v = base_v + dt / 2 * a_new
        a = a_new
        if tk >= settle_s:
            inwin = tk < settle_s + T_win - 1e-12
            d2q = A * (d2env * sn + 2 * denv * w * cs - env * w * w * sn)
            e = np.exp(-1j * w * tk) * inwin
            SX += e[:, None] * a
            SU += e * d2q
    out_mag = np.full(len(d), np.nan)
    out_ph = np.full(len(d), np.nan)
    for gi, grp in enumerate(groups):
        sl = slice(offs[gi], offs[gi + 1])
        u_pat = pats[offs[gi]]
        kin = pad_kinematics(asm.spec.geometry or {}, dict(zip(asm.inputs, u_pat.astype(complex))))
        for idx, pos, path in grp.rows:
            o, r = resolve_path(path, grp.mode, asm.outputs)

            def amp(name):
                if name.startswith("pad_"):
                    return SU[sl] * kin[name[4:]]
                om = asm.outputs[name]
                return SX[sl] @ om.nx0 + SU[sl] * (om.nu0 @ u_pat)
            H = (amp(o) / amp(r))[pos]
            out_mag[idx], out_ph[idx] = np.abs(H), np.degrees(np.angle(H))
    res = skeleton.copy().reset_index(drop=True)
    res["magnitude"], res["phase_deg"] = out_mag, out_ph
    return res


def add_noise(table, sigma: float = 0.03, seed: int = 0, n_blocks: int = 8):
    """Multiply magnitudes by exp(sigma N(0,1)) and add the coherence that says so."""
    rng = np.random.default_rng(seed)
    out = table.copy()
    out["magnitude"] = out["magnitude"].to_numpy() * np.exp(sigma * rng.standard_normal(len(out)))
    out["coherence"] = 1.0 / (1.0 + 2 * n_blocks * sigma ** 2)
    out["n_blocks"] = n_blocks
    return out


# --------------------------------------------------------------------------- the hidden-effect suite

SUITE_FREQS = tuple(np.round(np.arange(1.0, 20.01, 0.5), 3))
SUITE_VELOCITIES = (40.0, 120.0)


def _draw(name: str, rng) -> tuple:
    u = rng.uniform
    if name == "seat_cushion_mode":
        return (u(8, 25), u(0.3, 1.5), math.exp(u(math.log(0.5), math.log(2.0))), u(0.2, 0.7), u(0.2, 0.9))
    if name == "powertrain_mode":
        return (u(60, 200), u(8, 16), u(0.05, 0.2), u(0.6, 1.3))
    if name == "tyre_damping":
        return (u(200, 800),)
    if name == "top_mount_stiffness":
        return (u(0.004, 0.02),)
    if name == "suspension_friction":
        return (u(60, 200), u(40, 150))
    if name == "parameter:damping":      # confusable with friction and with the top mount
        return (u(0.6, 0.8) if rng.random() < 0.5 else u(1.25, 1.6),)
    if name == "parameter:cushion_stiffness":   # confusable with the seat mode
        return (u(0.6, 0.85),)
    if name == "parameter:front_suspension_stiffness":
        return (u(0.7, 0.85) if rng.random() < 0.5 else u(1.2, 1.4),)
    raise ValueError(name)


SUITE_EFFECTS = ("seat_cushion_mode", "powertrain_mode", "tyre_damping", "top_mount_stiffness",
                 "suspension_friction", "parameter:damping", "parameter:cushion_stiffness")


def hidden_effect_cases(n_per_effect: int = 3, n_null: int = 10, n_negative: int = 2, seed: int = 0,
                        effects: Sequence[str] = SUITE_EFFECTS, sigma: float = 0.03) -> list[dict]:
    """Case descriptions (truth name, parameters, noise seed): effects at random strengths, nulls, controls."""
    rng = np.random.default_rng(seed)
    cases = []
    for name in effects:
        for i in range(n_per_effect):
            cases.append({"truth": name, "values": _draw(name, rng), "seed": int(rng.integers(1 << 30)),
                          "sigma": sigma})
    for i in range(n_null):
        cases.append({"truth": "none", "values": (), "seed": int(rng.integers(1 << 30)), "sigma": sigma})
    for i in range(n_negative):
        # negative controls: sensor artefacts no candidate can produce; even i: a narrow bump on one
        # path only (floor/pad, heave); odd i: a calibration gain error of one path only (seat/pad,
        # heave), inconsistent with seat/floor x floor/pad
        if i % 2 == 0:
            v = (float(rng.uniform(4, 7)), 0.25, 0.0)
        else:
            v = (0.0, float(rng.uniform(0.06, 0.12)), 1.0)
        cases.append({"truth": "negative_control", "values": v, "seed": int(rng.integers(1 << 30)),
                      "sigma": sigma})
    return cases


def case_table(case: dict, occupant: str = "ballast:51"):
    """The 'measured' table of a suite case (time-domain simulation for friction)."""
    ctx = Context(occupant)
    sk = design(SUITE_FREQS, SUITE_VELOCITIES)
    name, v = case["truth"], tuple(case["values"])
    if name == "suspension_friction":
        tab = time_domain_friction(ctx, [], sk, {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]})
        return add_noise(tab, case["sigma"], case["seed"])
    if name == "negative_control":
        tab = synthesise(ctx, [], sk, sigma=case["sigma"], seed=case["seed"])
        f0, h, kind = v
        if kind == 0.0:
            sel = (tab["path"] == "floor/pad") & (tab["mode"] == "heave")
            tab.loc[sel, "magnitude"] *= np.exp(h * np.exp(-0.5 * ((tab.loc[sel, "frequency_hz"] - f0) / 0.4) ** 2))
        else:
            sel = (tab["path"] == "seat/pad") & (tab["mode"] == "heave")
            tab.loc[sel, "magnitude"] *= np.exp(h)
        return tab
    steps = [] if name == "none" else [truth_step(name, v, ctx)]
    return synthesise(ctx, steps, sk, sigma=case["sigma"], seed=case["seed"])


def truth_step(name: str, values, ctx: Context) -> tuple[Effect, tuple]:
    """(effect, values) that puts ``name`` into a truth car: a candidate, or one calibration parameter."""
    pname = name.split(":", 1)[1] if name.startswith("parameter:") else None
    if pname is not None and pname in uncertain_names(ctx):
        cal = calibration_effect(ctx)
        return cal, tuple(float(values[0]) if n == pname else 1.0 for n in cal.params)
    return get_effect(name, ctx), tuple(values)
