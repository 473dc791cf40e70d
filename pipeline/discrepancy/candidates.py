"""Candidate effects: named augmentations of the baseline ride model (the library the workflow fits).

Each :class:`Effect` has a few physical parameters with plausible bounds, an
"absent" value (the parameters at which the augmented model *is* the
baseline), a ``strength`` parameter (the one whose distance from absent says
whether the effect is there), multi-start points for the fit, and the
fingerprint it can produce (:mod:`.fingerprints`).

Candidates (``candidate_library``):

- ``seat_cushion_mode``: a seat frame of mass ``m_seat`` (kg, 0..40, absent 0)
  with pitch and roll radii of gyration ``rho_pitch``, ``rho_roll`` (m,
  0.01..1.2; effective values: frame plus the occupant's rotary inertia about
  the seat, the occupant or ballast being a point mass) on four mounts at
  (+-SEAT_MOUNT_HALF_X, +-SEAT_MOUNT_HALF_Y) m about the seat reference point,
  between the floor and the cushion; the occupant's (ballast's) connection to
  the floor now ends on the frame, the cushion's stiffness and damping scaled
  by ``above`` (0.2..1000, log, absent 1; for the 3-DOF human the cushion is
  in series with the buttocks, so the connection tends to the buttocks' own
  k4, c4 and the seat surface to the frame as ``above`` grows; at 1000, its
  bound, the cushion is rigid: a seat mass that carries the occupant
  directly).  Total mount stiffness ``k_m = k5 / r``
  with the compliance ratio ``r`` (0..20, absent 0: rigid mounts; fitted in
  square-root coordinates, fine near 0); total mount damping
  ``c_m = d * c5 k_m / k5`` (the cushion's time constant times ``d``,
  0.05..20, log).  So the compliance can sit above the mass (a frame under
  the cushion: r small), below it (a seat mass carrying the occupant, the
  cushion's compliance in its mount: ``above`` large, r near 1), or in a soft
  suspension-like mount (r up to 20, a mount 0.05 x k5).  Radii at their lower
  bound are a frame that turns with the floor (a seat mass held parallel to
  it); that and a rigid cushion are limits the form may end on.  The frame's centre
  of gravity may lie ``cg_offset_x`` (m, -0.3..0.3, absent 0; negative:
  towards the backrest) fore or aft of the seat reference point, around which
  the cushion and the mounts stay, so its heave and pitch couple, as in a seat
  whose backrest and recliner carry mass behind the cushion.  Its strength is
  the frame's mass and its mounts' compliance: a seat is there when either is
  shown (a soft suspension seat seen on the floor alone shows its mount, not
  its 7 kg); with both at 0 what is left is the cushion scaled, a drift, as
  long as ``above`` stays within a drift's range of a stiffness
  (``PARAMETER_BOUNDS["k"]``, its ``absent_range``); beyond it the cushion has
  been replaced (the occupant on a rigid pan: on ``floor/pad`` alone a seat
  mass carrying the buttocks on a mount 11 x k5 shows as exactly that, its
  mass and mount unseen), which is a seat, not a drift.  The frame's pitch and roll are the model's ``seat_pitch``
  and ``seat_roll`` (the cushion triangle's angles); without the frame those
  paths read the floor's angles.  Fingerprint: a resonance of the
  seat-referenced paths (seat/floor, seat/pad, seat_pitch/..), not of floor/pad.
- ``powertrain_mode``: a mass ``m_pt`` (kg, 0..300, absent 0) with its CG at
  ``x_pt`` (m, 0.2..1.6, y = 0) of the body, on a front and a rear vertical
  mount (each half of the total, ``PT_MOUNT_HALF_X`` = 0.25 m either side of
  their elastic centre, which lies ``e_pt`` (m, -0.2..0.2, absent 0) ahead of
  the CG): bounce frequency ``f_pt`` (Hz, 5..20) and damping ratio
  ``zeta_pt`` (0.02..0.5) with the body held still, and the pitch frequency
  on the mounts ``f_pitch_pt`` (Hz, 3..60, log; its pitch inertia is
  ``k d^2 / (2 pi f_pitch)^2``).  An offset ``e_pt`` couples bounce and pitch;
  ``f_pitch_pt`` at its upper bound is a mass that does not pitch in the band
  (a vertical mass on one mount, a form allowed to end there).  A body
  resonance seen on every body path.
- Reduced forms (:func:`reduced_form`: the same physics, some parameters
  held, so fewer for the information criterion to count; an explanation
  holds one form of an effect): ``seat_mass``, the seat form with its radii
  at their lower bound and its CG at the seat point (a mass held parallel to
  the floor: a suspension seat, or a pan carrying the occupant; 4
  parameters), and ``powertrain_mass``, the powertrain with ``f_pitch_pt``
  at its upper bound and ``e_pt`` 0 (a vertical mass on its mounts; 4
  parameters).  On heave paths the full forms' radii, offsets and pitch
  frequency are barely moved by the data yet cost ln N each.
- ``tyre_damping``: a viscous damper parallel to each tyre, ``c_tyre_front``
  and ``c_tyre_rear`` (N s/m, 0..2000, absent 0): the height of the wheel-hop
  (hub) resonance of each axle.
- ``suspension_friction``: Coulomb friction ``F_front``, ``F_rear`` (N, 0..400,
  absent 0) in each strut, in series with the stiffness ``k_mount`` (N/m,
  2e4..3e8, log) of what holds the sliding parts (top-mount rubber, the
  seal's and guide's own compliance): a Jenkins element beside the strut's
  spring and damper, so a sticking strut is held by that stiffness, not made
  rigid (at 3e8, the upper bound, sticking is as good as rigid: pure
  Coulomb.  Against the reference car's rigid struts, a mount of 2e7 still
  leaves its pitch transmissibility at 10-20 Hz 2.8 % off (rms), 1e8 1.3 %,
  3e8 0.8 %, 1e9 0.6 %; 3e8 keeps the time domain's force iteration at
  4 kHz contracting by 0.3).  In the frequency
  domain it is linearised per frequency and input amplitude by its describing
  function (Caughey's bilinear hysteresis,
  :func:`pipeline.dynamics.describing_stiffness`) at the element's extension
  amplitude, the strut's relative displacement amplitude, iterated to a fixed
  point (Newton's method in ln amplitude, at most ``FRICTION_ITERATIONS``
  steps).  That assumes a sinusoidal extension, which a strut that sticks for
  part of each cycle does not have (against the reference car's rigid struts:
  2.3 % rms and 10.5 % at worst on |H|): once friction is fitted, the search
  corrects every model with friction by the time domain's difference at its
  fit (:func:`.evaluate.friction_defect`, in
  :mod:`.select`).  Amplitude dependent: the fingerprint of a change between
  input amplitudes.
- ``strut_top_mount``: a top mount ``k_b = c / tau`` (``tau_front``,
  ``tau_rear`` s, 0..0.03, absent 0) under the whole strut, spring and damper
  together (a MacPherson strut's top mount): the strut's impedance
  ``z = k + i w c`` becomes ``z k_b / (z + k_b)``, exactly, in the frequency
  domain.
- ``top_mount_stiffness``: a series stiffness ``k_tm = c / tau`` between the
  damper and the body (``tau_front``, ``tau_rear`` s, 0..0.03, absent 0: rigid
  mount; front and rear mounts and dampers differ), exactly
  eliminated in the frequency domain: the damper branch has the impedance
  ``i w c / (1 + i w tau)`` (damping falls off above 1/(2 pi tau)).
- ``parameter:<name>``: a nominal mass, stiffness, damping or inertia scaled by
  ``s`` (log scale, absent 1; plausible bounds ``PARAMETER_BOUNDS``: masses and
  inertias 0.67..1.5, stiffness 0.4..2.5, damping 1/3..3), for both axles
  (``parameter:damping``, ``parameter:tyre_stiffness`` (the hub-mode frequency),
  ``parameter:suspension_stiffness``) or one (``parameter:front_damping``, ...).
  The baseline's uncertain parameters (tyre stiffness: the printed 433/410 kN/m
  are stiff for radial tyres; strut damping: the thesis says "the damping values
  may not be accurate enough"; the seat) are candidates like any other: a
  drift must earn its parameter under the same criterion as a structural effect.
- Measurement artefacts, not vehicle physics (:func:`calibration_candidates`,
  from the measured paths): ``reference_gain:<mode>``, one per rig mode with
  paths over the pads (``pad``, ``pad_pitch``, ``pad_roll``: all computed from
  the same pad transducers and the mode's one drive): the mode's reference
  reads ``gain`` (x true, 0.7..1.43, log, absent 1) times the pads' motion,
  so every path of the mode over the pads reads ``|H| / gain``; and
  ``path_gain:<mode>:<path>``, one per measured path, except the one path
  over the pads of a mode that has only it (that is the reference's gain):
  that path alone reads ``gain x |H|`` (one channel's or one processing
  step's gain; a response sensor's own gain, which would scale every path of
  that signal, is not a candidate).  No vehicle effect produces either: a
  transmissibility tends to its rigid-body value (1 between like signals) as
  the frequency falls, a gain does not, and a vehicle always has
  ``|seat/pad| = |seat/floor| |floor/pad|``, which one path's gain breaks.
  They compete like drifts, are reported as artefacts (:func:`kind`), and
  are not named within a calibration's tolerance (a back-to-back
  accelerometer calibration is good to about 1 %, ISO 16063-21; the
  selection's ``DRIFT_TOLERANCE``).

An effect changes the prediction in one of three ways: ``apply`` edits the
model's description (bodies, connections: :mod:`pipeline.dynamics.assembly`);
``strut`` adds an impedance to the struts (top mount, friction) that
:mod:`.evaluate` eliminates exactly or solves for in the frequency domain;
``sensor`` (``(mode, "pad")``: the mode's reference, or ``(mode, path)``)
marks a calibration gain on the rows of that mode over the pads (or of that
path), which :mod:`.evaluate` multiplies onto the prediction
(:func:`.evaluate.reference_factor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from pipeline.dynamics import Angle, Body, Connection, Junction, ModelSpec, Point, build_model

CORNERS = ("FL", "FR", "RL", "RR")
FRICTION_MOUNT = 5e5  # N/m: start of k_mount, a strut top mount's rubber (of the order of 0.5-1 MN/m)


# --------------------------------------------------------------------------- effect description

@dataclass(frozen=True)
class Effect:
    """A named candidate augmentation of the baseline model.

    ``params``: parameter names; ``bounds``: (lo, hi) per parameter in physical
    units; ``absent``: the values at which the model is the baseline;
    ``log``: per parameter, the fit's coordinate: True = log, False = linear, ``"sqrt"`` = square root
    (a range from 0 over several decades, resolved near 0); ``strength``:
    indices of the parameters whose distance from absent is the effect's size
    (the interval of at least one must exclude absent); ``starts``: multi-start
    points (physical units) besides absent; ``fingerprint``: what it can produce
    (``scope``: 'seat' | 'body' | 'any'; ``kinds``: a subset of
    {'missing_resonance', 'shifted_resonance', 'level', 'amplitude_dependence'};
    ``band``: (lo, hi) Hz where it acts); ``bound_ok``: indices of parameters that may end on a bound
    without meaning "this form does not fit" (a cap, such as friction's sticking damping).
    """

    name: str
    params: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    absent: tuple[float, ...]
    units: tuple[str, ...]
    strength: tuple[int, ...]
    log: tuple[bool | str, ...]
    starts: tuple[tuple[float, ...], ...] = ()
    fingerprint: Mapping = field(default_factory=dict)
    description: str = ""
    apply: Callable | None = None       # (spec, values, ctx) -> spec (structural change)
    overrides: Callable | None = None   # (values, ctx) -> {connection/body edits} (parameter scale)
    strut: Callable | None = None       # (values, ctx) -> {'tau'|'tau_strut': {corner: s}, 'friction': {corner: F}, 'k_mount': N/m}
    bound_ok: tuple[int, ...] = ()
    sensor: tuple[str, str] | None = None   # (mode, 'pad' or a path) whose calibration gain this is
    form_of: str | None = None   # the effect whose reduced form this is (:func:`reduced_form`)
    # {j: (lo, hi)}: with the strength at "absent", parameter j within this range is still no effect
    # (a cushion scaled as far as a drift of it may go); beyond it, it is one (a cushion made rigid)
    absent_range: Mapping[int, tuple[float, float]] = field(default_factory=dict)

    @property
    def k(self) -> int:
        return len(self.params)

    @property
    def family(self) -> str:
        """The effect this is a form of: an explanation holds one form of each effect."""
        return self.form_of or self.name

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
    m_s, r, d, above, rho_p, rho_r, off = v
    if m_s <= 0 and r <= 0 and above == 1.0:
        return spec
    sx, sy = ctx.seat_point
    frame = Point("seat_frame", sx, sy)
    k_m = ctx.k5 / max(r, 1e-6)
    c_m = d * ctx.c5 * k_m / ctx.k5
    seat = spec.outputs.get("seat")
    if isinstance(seat, Junction):
        # a 3-DOF occupant: its seat connection is the buttocks (k4, c4) in series with the cushion
        # (k5, c5), the junction between them the seat surface; ``above`` scales the cushion only
        series = lambda p, q: p * q / (p + q)
        k_scale = series(seat.k_a, above * seat.k_b) / series(seat.k_a, seat.k_b)
        c_scale = series(seat.c_a, above * seat.c_b) / series(seat.c_a, seat.c_b)
    else:
        k_scale = c_scale = above   # a ballast: its connection is the cushion
    occupant_bodies = {"ballast", "lower_torso"}
    cons = []
    for c in spec.connections:
        if _is_floor(c.a, ctx) and c.b.body in occupant_bodies:
            c = replace(c, a=frame, k=c.k * k_scale, c=c.c * c_scale)
        elif _is_floor(c.b, ctx) and c.a.body in occupant_bodies:
            c = replace(c, b=frame, k=c.k * k_scale, c=c.c * c_scale)
        cons.append(c)
    outs = dict(spec.outputs)
    rotates = m_s >= 0.01  # a massless frame (no inertia allowed) only translates: it turns with the floor
    if rotates:
        hx, hy = SEAT_MOUNT_HALF_X, SEAT_MOUNT_HALF_Y
        for i, (dx, dy) in enumerate(((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))):
            cons.append(Connection(f"seat_mount_{i + 1}", Point("body", sx + dx, sy + dy),
                                   Point("seat_frame", sx + dx, sy + dy), k_m / 4, c_m / 4))
        body = Body("seat_frame", m_s, m_s * rho_p ** 2, m_s * rho_r ** 2, x=sx + off, y=sy,
                    labels={"z": "seat frame", "theta": "seat frame pitch", "phi": "seat frame roll"})
        outs["seat_pitch"] = Angle("seat_frame", "theta")
        outs["seat_roll"] = Angle("seat_frame", "phi")
    else:
        cons.append(Connection("seat_mounts", Point("body", sx, sy), frame, k_m, c_m))
        body = Body("seat_frame", 0.0, x=sx, y=sy, labels={"z": "seat frame"})
    if isinstance(seat, Junction) and _is_floor(seat.b, ctx):
        outs["seat"] = replace(seat, b=frame, k_b=seat.k_b * above, c_b=seat.c_b * above)
    elif isinstance(seat, Point) and _is_floor(seat, ctx):
        outs["seat"] = frame
    outs["seat_frame"] = frame
    return replace(spec, bodies=list(spec.bodies) + [body], connections=cons, outputs=outs)


PT_MOUNT_HALF_X = 0.25  # m: half the fore-aft spacing of an engine-gearbox unit's front and rear mounts


def _powertrain(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
    m, f, zeta, x, f_pitch, e = v
    if m < 0.01:  # below 10 g the mounts' stiffness would fall under the assembly's conditioning check
        return spec
    k = m * (2 * np.pi * f) ** 2
    c = 2 * zeta * math.sqrt(k * m)
    d = PT_MOUNT_HALF_X
    inertia = k * d * d / (2 * np.pi * f_pitch) ** 2   # pitch on its mounts at f_pitch (elastic centre fixed)
    bodies = list(spec.bodies) + [Body("powertrain", m, inertia, x=x, y=0.0,
                                       labels={"z": "powertrain", "theta": "powertrain pitch"})]
    cons = list(spec.connections) + [
        Connection(f"powertrain_mount_{i + 1}", Point("body", x + e + dx, 0.0), Point("powertrain", x + e + dx, 0.0),
                   k / 2, c / 2) for i, dx in enumerate((d, -d))]
    return replace(spec, bodies=bodies, connections=cons)


def _tyre_damping(spec: ModelSpec, v, ctx: Context) -> ModelSpec:
    front, rear = v
    if front <= 0 and rear <= 0:
        return spec
    added = {"FL": front, "FR": front, "RL": rear, "RR": rear}
    cons = [replace(c, c=c.c + added[c.name[5:]]) if c.name[5:] in added and c.name.startswith("tyre_") else c
            for c in spec.connections]
    return replace(spec, connections=cons)


# parameter:<name> -> how to scale it in the spec: ('con', prefix list, 'k'|'c') or ('body', names, attr)
PARAMETERS: dict[str, tuple] = {
    "sprung_mass": ("body", ("body",), "mass"),
    "pitch_inertia": ("body", ("body",), "inertia_pitch"),
    "roll_inertia": ("body", ("body",), "inertia_roll"),
    "front_unsprung_mass": ("body", ("wheel_FL", "wheel_FR"), "mass"),
    "rear_unsprung_mass": ("body", ("wheel_RL", "wheel_RR"), "mass"),
    "suspension_stiffness": ("con", ("suspension_FL", "suspension_FR", "suspension_RL", "suspension_RR"), "k"),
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
# plausible scale bounds by kind: masses and inertias are weighed or computed, x 2/3..3/2 (a full payload
# of four occupants and luggage, ~400 kg, is a third of a small car's sprung mass, and an inertia estimated
# from the body's shape can be off by more; the range must hold the true value with room, since a fit that
# ends on a bound is taken as "this form does not fit": at 0.75..1.33 a pitch inertia 34 % high went
# unnamed); stiffness and damping of rubber, tyres and dampers are uncertain by factors (the thesis:
# "damping values may not be accurate enough"; realistic tyres are ~0.45-0.5 of the printed tyre stiffness)
PARAMETER_BOUNDS = {"mass": (2 / 3, 1.5), "inertia_pitch": (2 / 3, 1.5), "inertia_roll": (2 / 3, 1.5),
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


# name: (the full form, its parameters held, description) of each reduced form in the library
REDUCED_FORMS = {
    # a seat mass held parallel to the floor (its radii at their lower bound: it turns with the floor),
    # its CG at the seat point: a suspension seat, or a seat pan carrying the occupant
    "seat_mass": ("seat_cushion_mode", {"rho_pitch": 0.01, "rho_roll": 0.01, "cg_offset_x": 0.0},
                  "seat mass held parallel to the floor on its own mounts between floor and cushion "
                  "(no pitch or roll of its own, CG at the seat point)"),
    # a powertrain that does not pitch in the band, on mounts centred on its CG: a vertical mass
    "powertrain_mass": ("powertrain_mode", {"f_pitch_pt": 60.0, "e_pt": 0.0},
                        "powertrain mass moving vertically on its mounts on the body, CG at x_pt"),
}


def family_of(name: str) -> str:
    """The effect whose form the candidate ``name`` is (``seat_mass``: ``seat_cushion_mode``); a full
    form, a drift or an artefact is its own."""
    return REDUCED_FORMS[name][0] if name in REDUCED_FORMS else name


def reduced_form(e: Effect, name: str, held: Mapping[str, float], description: str) -> Effect:
    """Effect ``e`` with the parameters ``held`` (name: value, physical units) fixed: a nested form with
    fewer free parameters, the same physics.  The information criterion counts every free parameter,
    so a form whose extra parameters the data do not move (a seat's pitch radius and fore-aft offset on
    heave paths) pays for them in full; offered its reduced form beside it, the criterion compares the
    two as it compares any two explanations."""
    free = [j for j, p in enumerate(e.params) if p not in held]
    unknown = set(held) - set(e.params)
    if unknown or not free:
        raise ValueError(f"{name}: cannot hold {sorted(unknown) or 'every parameter'} of {e.name}")
    index = {j: i for i, j in enumerate(free)}

    def full(v) -> tuple[float, ...]:
        v = list(v)
        return tuple(float(held[p]) if p in held else v[index[j]] for j, p in enumerate(e.params))

    def pick(seq):
        return tuple(seq[j] for j in free)

    return replace(e, name=name, params=pick(e.params), bounds=pick(e.bounds), absent=pick(e.absent),
                   units=pick(e.units), log=pick(e.log), description=description, form_of=e.name,
                   strength=tuple(index[j] for j in e.strength if j in index),
                   bound_ok=tuple(index[j] for j in e.bound_ok if j in index),
                   absent_range={index[j]: r for j, r in e.absent_range.items() if j in index},
                   starts=tuple(dict.fromkeys(pick(full_start) for full_start in
                                              (tuple(held.get(p, x) for p, x in zip(e.params, st))
                                               for st in e.starts))),
                   apply=None if e.apply is None else (lambda spec, v, ctx: e.apply(spec, full(v), ctx)),
                   overrides=None if e.overrides is None else (lambda v, ctx: e.overrides(full(v), ctx)),
                   strut=None if e.strut is None else (lambda v, ctx: e.strut(full(v), ctx)))


def candidate_library(ctx: Context) -> list[Effect]:
    """All candidate effects applicable to the baseline model of ``ctx``."""
    lib = [
        Effect("seat_cushion_mode", ("m_seat", "compliance_ratio", "mount_damping_scale", "above_scale",
                                     "rho_pitch", "rho_roll", "cg_offset_x"),
               ((0.0, 40.0), (0.0, 20.0), (0.05, 20.0), (0.2, 1000.0), (0.01, 1.2), (0.01, 1.2), (-0.3, 0.3)),
               (0.0, 0.0, 1.0, 1.0, 0.3, 0.3, 0.0),
               ("kg", "k5/k_mount", "x c5 k_m/k5", "x occupant's connection", "m", "m", "m"),
               (0, 1), (False, "sqrt", True, True, True, True, False),
               starts=((12.0, 0.5, 1.0, 1.0, 0.3, 0.3, 0.0), (12.0, 1.5, 1.0, 1.0, 0.3, 0.3, 0.0),
                       (25.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.0), (6.0, 0.3, 2.0, 1.0, 0.3, 0.3, 0.0),
                       (15.0, 0.4, 3.0, 1.0, 0.6, 0.9, 0.0), (20.0, 1.0, 1.0, 10.0, 0.3, 0.3, 0.0),
                       (15.0, 8.0, 3.0, 1.0, 0.3, 0.3, 0.0), (15.0, 0.4, 1.0, 1.0, 0.6, 0.9, -0.1),
                       (20.0, 0.7, 1.0, 1000.0, 0.02, 0.02, 0.0), (20.0, 10.0, 1.0, 1.0, 0.02, 0.02, 0.0)),   # seat mass, suspension
               fingerprint={"scope": "seat", "kinds": {"missing_resonance", "shifted_resonance", "level"},
                            "band": (4.0, 25.0)},
               description="seat-frame mass on its own mounts between floor and cushion",
               apply=_seat_frame, bound_ok=(3, 4, 5), absent_range={3: PARAMETER_BOUNDS["k"]}),
        Effect("powertrain_mode", ("m_pt", "f_pt", "zeta_pt", "x_pt", "f_pitch_pt", "e_pt"),
               ((0.0, 300.0), (5.0, 20.0), (0.02, 0.5), (0.2, 1.6), (3.0, 60.0), (-0.2, 0.2)),
               (0.0, 12.0, 0.1, 1.0, 60.0, 0.0),
               ("kg", "Hz", "-", "m", "Hz", "m"), (0,), (False, False, True, False, True, False),
               starts=tuple((100.0, f, 0.1, 1.0, 60.0, 0.0) for f in (7.0, 9.5, 12.0, 14.5, 17.0))
               + ((150.0, 12.0, 0.1, 1.0, 9.0, 0.05), (150.0, 9.0, 0.1, 1.0, 13.0, -0.05)),
               fingerprint={"scope": "body", "kinds": {"missing_resonance", "shifted_resonance", "level"},
                            "band": (4.0, 25.0)},
               description="powertrain mass on a front and a rear mount on the body (bounce and pitch), CG at x_pt",
               apply=_powertrain, bound_ok=(4,)),
        Effect("tyre_damping", ("c_tyre_front", "c_tyre_rear"), ((0.0, 2000.0), (0.0, 2000.0)), (0.0, 0.0),
               ("N s/m", "N s/m"), (0, 1), (False, False),
               starts=((300.0, 300.0), (700.0, 700.0), (1400.0, 1400.0), (1000.0, 200.0), (200.0, 1000.0)),
               fingerprint={"scope": "body", "kinds": {"shifted_resonance", "level"}, "band": (8.0, 25.0)},
               description="viscous damping parallel to each tyre, front and rear (hub-mode height)",
               apply=_tyre_damping),
        Effect("suspension_friction", ("F_front", "F_rear", "k_mount"), ((0.0, 400.0), (0.0, 400.0), (2e4, 3e8)),
               (0.0, 0.0, FRICTION_MOUNT), ("N", "N", "N/m"), (0, 1), (False, False, True),
               starts=((100.0, 100.0, FRICTION_MOUNT), (200.0, 50.0, FRICTION_MOUNT), (100.0, 100.0, 5e6),
                       (100.0, 100.0, 1e5), (150.0, 100.0, 5e7)),
               fingerprint={"scope": "body", "kinds": {"amplitude_dependence", "shifted_resonance", "level"},
                            "band": (0.0, 25.0), "needs_when_testable": "amplitude_dependence"},
               description="Coulomb friction in the struts through a mount stiffness (Jenkins element; "
                           "describing function per amplitude)",
               strut=lambda v, ctx: {"friction": {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]},
                                     "k_mount": v[2]},
               bound_ok=(2,)),
        Effect("top_mount_stiffness", ("tau_front", "tau_rear"), ((0.0, 0.03), (0.0, 0.03)), (0.0, 0.0),
               ("s (= c/k_tm)", "s (= c/k_tm)"), (0, 1), (False, False),
               starts=((0.005, 0.005), (0.012, 0.012), (0.022, 0.022), (0.01, 0.003), (0.003, 0.01)),
               fingerprint={"scope": "body", "kinds": {"shifted_resonance", "level"}, "band": (3.0, 25.0)},
               description="series stiffness k_tm = c/tau in the damper mountings, front and rear (damping falls "
                           "off above 1/(2 pi tau))",
               strut=lambda v, ctx: {"tau": {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]}}),
        Effect("strut_top_mount", ("tau_front", "tau_rear"), ((0.0, 0.03), (0.0, 0.03)), (0.0, 0.0),
               ("s (= c/k_b)", "s (= c/k_b)"), (0, 1), (False, False),
               starts=((0.002, 0.002), (0.005, 0.005), (0.012, 0.012), (0.005, 0.001), (0.001, 0.005)),
               fingerprint={"scope": "body", "kinds": {"shifted_resonance", "level"}, "band": (3.0, 25.0)},
               description="series stiffness k_b = c/tau under the whole strut (spring and damper), front and rear",
               strut=lambda v, ctx: {"tau_strut": {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]}}),
    ]
    by_name = {e.name: e for e in lib}
    lib += [reduced_form(by_name[full], name, held, description)
            for name, (full, held, description) in REDUCED_FORMS.items()]
    for name in PARAMETERS:
        if not parameter_available(name, ctx.spec):
            continue
        scope = "seat" if name in SEAT_PARAMETERS else "body"
        lib.append(Effect(f"parameter:{name}", ("scale",), (PARAMETER_BOUNDS[PARAMETERS[name][2]],), (1.0,),
                          ("x nominal",), (0,), (True,), starts=((0.5,), (0.8,), (1.25,), (2.0,)),
                          fingerprint={"scope": scope, "kinds": {"shifted_resonance", "level"}, "band": (0.0, 25.0)},
                          description=f"nominal {name.replace('_', ' ')} scaled",
                          apply=_scale_parameter(name)))
    return lib


def merged_drift(a: str, b: str) -> str | None:
    """The drift of a nominal parameter that scales together what drifts ``a`` and ``b`` (effect names,
    ``parameter:<name>``) scale apart, None if there is none: ``parameter:damping`` for
    ``parameter:front_damping`` and ``parameter:rear_damping`` (the same attribute of the two disjoint
    sets of parts it covers, :data:`PARAMETERS`).  The pair nests it (both scales equal), so whether
    front and rear differ is a one-parameter nested test."""
    if not (a.startswith("parameter:") and b.startswith("parameter:")):
        return None
    pa, pb = PARAMETERS.get(a[len("parameter:"):]), PARAMETERS.get(b[len("parameter:"):])
    if pa is None or pb is None or pa[0] != pb[0] or pa[2] != pb[2] or set(pa[1]) & set(pb[1]):
        return None
    union = set(pa[1]) | set(pb[1])
    for name, (where, parts, attr) in PARAMETERS.items():
        if where == pa[0] and attr == pa[2] and set(parts) == union:
            return f"parameter:{name}"
    return None


REFERENCE_GAIN_BOUNDS = (0.7, 1 / 0.7)   # x true: a gross mis-calibration still inside


ARTEFACT_NOTE = " [a measurement artefact, not the vehicle]"   # after an artefact's name wherever it is printed


def kind(e: Effect) -> str:
    """'structural' (a missing part of the vehicle), 'drift' (a nominal parameter off) or 'artefact'
    (a measurement's calibration, not the vehicle: :func:`calibration_candidates`)."""
    if e.sensor is not None:
        return "artefact"
    return "drift" if e.name.startswith("parameter:") else "structural"


def calibration_candidates(modes, paths) -> list[Effect]:
    """The measurement's calibration gains for the measured rows (``modes``, ``paths``: equal-length
    sequences, one per row; a path is ``response/reference``): ``reference_gain:<mode>`` per mode with
    paths over the pads, ``path_gain:<mode>:<path>`` per path but a mode's only path over the pads
    (see the module doc; :func:`.evaluate.reference_factor` applies them)."""
    pairs = sorted({(str(m), str(p)) for m, p in zip(modes, paths) if "/" in str(p)})
    over_pads = {}
    for m, p in pairs:
        if is_over_pads(p):
            over_pads.setdefault(m, []).append(p)
    common = dict(bounds=(REFERENCE_GAIN_BOUNDS,), absent=(1.0,), units=("x true",), strength=(0,), log=(True,),
                  starts=((0.9,), (1.1,)),
                  fingerprint={"scope": "any", "kinds": {"level", "shifted_resonance"}, "band": (0.0, 25.0)})
    out = [Effect(f"reference_gain:{m}", ("gain",), **common, sensor=(m, "pad"),
                  description=f"calibration gain of the pad reference in {m} (a measurement artefact, not the "
                              f"vehicle: every {m} path over the pads reads |H| / gain)")
           for m in sorted(over_pads)]
    out += [Effect(f"path_gain:{m}:{p}", ("gain",), **common, sensor=(m, p),
                   description=f"calibration gain of the {p} path in {m} (a measurement artefact, not the "
                               f"vehicle: that path alone reads gain x |H|)")
            for m, p in pairs if not (is_over_pads(p) and len(over_pads[m]) == 1)]
    return out


def is_over_pads(path: str) -> bool:
    """Is the path's reference the pads' motion (``pad``, ``pad_pitch``, ``pad_roll``)?"""
    return str(path).split("/", 1)[-1].startswith("pad")


def get_effect(name: str, ctx: Context) -> Effect:
    for e in candidate_library(ctx):
        if e.name == name:
            return e
    raise ValueError(f"unknown effect {name!r}; candidates are: {', '.join(e.name for e in candidate_library(ctx))}")
