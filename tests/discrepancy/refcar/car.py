"""The reference car: its own mass, stiffness and damping matrices, frequency responses and paths.

Written from the physics, independently of ``pipeline.dynamics`` (whose integrated_10dof model it
reproduces exactly when nothing is hidden; the test suite checks that).

Coordinates and signs
---------------------
Origin at the sprung mass's centre of gravity, x forward, y left, z up (m).  Pitch ``theta`` is
about +y, roll ``phi`` about +x (rad).  A point (x, y) of a body whose centre is at (x0, y0) moves
vertically by ``z - (x - x0) theta + (y - y0) phi``: positive pitch is nose down, positive roll
is left side up.  Bodies that cannot rotate (wheels, point masses) have no theta/phi DOF.

Equations of motion
-------------------
Every element is a vertical spring ``k`` (N/m) parallel to a viscous damper ``c`` (N s/m) between
two points.  Its extension is ``e = g.q + h.u`` (q: DOFs, u: the four pad displacements FL, FR, RL,
RR in m).  The potential energy ``k e^2 / 2`` and Rayleigh's dissipation ``c e'^2 / 2`` in
Lagrange's equations give ``M q'' + C q' + K q = Bk u + Bc u'`` with ``K = sum k g g^T``,
``C = sum c g g^T``, ``Bk = -sum k g h^T``, ``Bc = -sum c g h^T``.  ``M`` is diagonal (mass,
pitch and roll inertia of each body) plus ``m g g^T`` for a mass fixed rigidly to a body point.
A massless node (a strut top-mount junction) has a zero row in ``M``; it is exact in the
frequency domain, where ``(K - w^2 M + i w C) X = (Bk + i w Bc) U`` is solved directly.

The baseline car (thesis Table 3.2 / 7.1; ``[vehicle.full_car]`` of the project's thesis.toml)
---------------------------------------------------------------------------------------------
Sprung body (heave, pitch, roll), four vertical wheels, a tyre spring from each pad to its wheel
(no tyre damping), a strut (spring + damper) from each wheel to the body above it, and a spring
``k_trr / 2`` between the two rear wheels (rear roll stiffness).  The driver's seat reference
point is on the floor at ``SEAT_XY``; ``floor`` is the body point there, ``floor_pitch`` and
``floor_roll`` the body angles.  Occupants:

- ``"ballast:<kg>"``: a rigid mass on the cushion (k5, c5 of thesis Table 6.3) on the floor
  point; ``seat`` = the ballast.
- ``"human"``: the 3-DOF occupant of thesis Table 6.4: lower torso on the floor point through
  (k1, c1), upper torso on the lower torso through (k2, c2), head on the upper torso through
  (k3, c3); ``seat`` = the massless junction of the buttocks (k4, c4) and the cushion (k5, c5),
  ``(Z4 z_lower_torso + Z5 z_floor) / (Z4 + Z5)`` with ``Z = k + i w c`` (an output only: it
  carries no mass and feeds nothing back).

Hidden effects (see :mod:`.variants` for their ranges) change the structure as documented in
:func:`build_model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

CORNERS = ("FL", "FR", "RL", "RR")
AXLE = {"FL": "front", "FR": "front", "RL": "rear", "RR": "rear"}

# ---------------------------------------------------------------- nominal values (SI units)
# [vehicle.full_car] of thesis.toml (thesis Table 3.2 = vehicle part of Table 7.1).
SPRUNG_MASS = 1068.0          # kg
PITCH_INERTIA = 1170.0        # kg m^2
ROLL_INERTIA = 339.12         # kg m^2 (not printed; chosen in thesis.toml for a 2.41 Hz roll mode)
CG_TO_FRONT = 0.871           # m
CG_TO_REAR = 1.596            # m
FRONT_TRACK = 1.455           # m
REAR_TRACK = 1.465            # m
UNSPRUNG_MASS = {"front": 33.0, "rear": 36.0}                 # kg per wheel
SUSPENSION_STIFFNESS = {"front": 48000.0, "rear": 32200.0}    # N/m per corner
SUSPENSION_DAMPING = {"front": 4500.0, "rear": 1660.0}        # N s/m per corner
TYRE_STIFFNESS = {"front": 433000.0, "rear": 410000.0}        # N/m per corner
REAR_ROLL_STIFFNESS = 19600.0  # N/m, k_trr: a spring k_trr / 2 between the rear wheels

CORNER_XY = {"FL": (CG_TO_FRONT, FRONT_TRACK / 2), "FR": (CG_TO_FRONT, -FRONT_TRACK / 2),
             "RL": (-CG_TO_REAR, REAR_TRACK / 2), "RR": (-CG_TO_REAR, -REAR_TRACK / 2)}

# [seat] of thesis.toml: driver's seat reference point (m) and thesis Table 6.3's seat elements.
SEAT_XY = (-0.10, -0.37)
CUSHION_STIFFNESS = 200000.0   # k5, N/m
CUSHION_DAMPING = 875.6        # c5, N s/m
BUTTOCKS_STIFFNESS = 90000.0   # k4, N/m
BUTTOCKS_DAMPING = 2064.0      # c4, N s/m

# [human.proposed_3dof] of thesis.toml (thesis Table 6.4): mass kg, stiffness N/m, damping N s/m.
HUMAN = {"lower_torso": (21.4, 62068.96, 614.79),    # on the seat point (k1, c1)
         "upper_torso": (28.49, 183000.0, 4750.0),   # on the lower torso (k2, c2)
         "head": (5.31, 310000.0, 400.0)}            # on the upper torso (k3, c3)
HUMAN_MASS = sum(v[0] for v in HUMAN.values())       # 55.2 kg

# Rig modes: unit displacement of each pad (FL, FR, RL, RR).
MODES = {"heave": (1.0, 1.0, 1.0, 1.0), "pitch": (1.0, 1.0, -1.0, -1.0),
         "roll": (1.0, -1.0, 1.0, -1.0), "pitch-roll": (1.0, 0.0, 0.0, -1.0)}

# Seat-frame mount layout of the frame_under_cushion variant: 4 mounts at (+-d, +-d) about the seat point.
FRAME_MOUNT_OFFSET = 0.2  # m

EFFECT_CLASSES = ("seat", "powertrain", "tyre_damping", "top_mount", "friction", "drift")


@dataclass(frozen=True)
class Hidden:
    """One hidden effect: class ``cls`` (:data:`EFFECT_CLASSES`, or 'artefact' for a negative
    control's sensor artefact), structural ``variant`` and its parameters (see :mod:`.variants`)."""

    cls: str
    variant: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RigidMass:
    """A mass (kg) with pitch/roll inertia (kg m^2) fixed rigidly to the sprung body at (x, y) m."""

    mass: float
    x: float
    y: float
    pitch_inertia: float = 0.0
    roll_inertia: float = 0.0


# ---------------------------------------------------------------- parameters and drift

@dataclass(frozen=True)
class CarParameters:
    """Vehicle parameters (SI units); per-axle values are dicts keyed 'front'/'rear'."""

    sprung_mass: float = SPRUNG_MASS
    pitch_inertia: float = PITCH_INERTIA
    roll_inertia: float = ROLL_INERTIA
    unsprung_mass: Mapping[str, float] = field(default_factory=lambda: dict(UNSPRUNG_MASS))
    suspension_stiffness: Mapping[str, float] = field(default_factory=lambda: dict(SUSPENSION_STIFFNESS))
    damping: Mapping[str, float] = field(default_factory=lambda: dict(SUSPENSION_DAMPING))
    tyre_stiffness: Mapping[str, float] = field(default_factory=lambda: dict(TYRE_STIFFNESS))
    tyre_damping: Mapping[str, float] = field(default_factory=lambda: {"front": 0.0, "rear": 0.0})
    rear_roll_stiffness: float = REAR_ROLL_STIFFNESS


PER_AXLE = ("unsprung_mass", "suspension_stiffness", "damping", "tyre_stiffness")
WHOLE_CAR = ("sprung_mass", "pitch_inertia", "roll_inertia", "rear_roll_stiffness")


def drifted(p: CarParameters, parameter: str, axle: str, factor: float) -> CarParameters:
    """``p`` with ``parameter`` multiplied by ``factor`` on ``axle`` ('both', 'front', 'rear').

    Per-axle parameters: ``PER_AXLE``; whole-car ones (``WHOLE_CAR``) ignore the axle
    (``rear_roll_stiffness`` acts on the rear axle by definition).
    """
    if parameter in WHOLE_CAR:
        return replace(p, **{parameter: getattr(p, parameter) * factor})
    if parameter not in PER_AXLE:
        raise ValueError(f"drift: unknown parameter {parameter!r}; use one of {PER_AXLE + WHOLE_CAR}")
    axles = ("front", "rear") if axle == "both" else (axle,)
    if any(a not in ("front", "rear") for a in axles):
        raise ValueError(f"drift: axle must be 'both', 'front' or 'rear', got {axle!r}")
    values = dict(getattr(p, parameter))
    for a in axles:
        values[a] *= factor
    return replace(p, **{parameter: values})


# ---------------------------------------------------------------- outputs

@dataclass(frozen=True)
class LinearOutput:
    """A displacement (m) or angle (rad) linear in the DOFs (coefficients ``a``) and pads (``b``)."""

    a: np.ndarray
    b: np.ndarray

    def motion(self, X: np.ndarray, U: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Complex amplitude for DOF amplitudes X (F, n), pad amplitudes U (F, 4), s = i w (F,)."""
        return X @ self.a + U @ self.b


@dataclass(frozen=True)
class SeriesJunction:
    """Massless node joined to ``upper`` through (k_u, c_u) and to ``lower`` through (k_l, c_l).

    Force balance on the node: it moves as ``(Z_u z_upper + Z_l z_lower) / (Z_u + Z_l)`` with
    ``Z = k + s c`` (N/m, N s/m).  Used for the seat surface under a 3-DOF occupant.
    """

    upper: LinearOutput
    lower: LinearOutput
    k_u: float
    c_u: float
    k_l: float
    c_l: float

    def motion(self, X: np.ndarray, U: np.ndarray, s: np.ndarray) -> np.ndarray:
        zu, zl = self.k_u + s * self.c_u, self.k_l + s * self.c_l
        return (zu * self.upper.motion(X, U, s) + zl * self.lower.motion(X, U, s)) / (zu + zl)


# ---------------------------------------------------------------- model

@dataclass(frozen=True)
class Model:
    """Assembled car: ``M q'' + C q' + K q = Bk u + Bc u'`` (SI units, u = pad displacements, m).

    ``outputs`` maps 'floor', 'floor_pitch', 'floor_roll', 'seat' (and 'seat_pitch', 'seat_roll'
    when a seat frame rotates on its own) to their output maps.  ``strut_extension`` (4, n) is
    the gradient of each strut's extension (body point minus wheel, order FL FR RL RR) over the
    DOFs; ``friction_n`` (4,) the Coulomb friction force of each strut in N (0: none).  Friction
    is nonlinear: :meth:`dof_response` ignores it (see :mod:`.timedomain`).
    """

    dofs: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Bk: np.ndarray
    Bc: np.ndarray
    outputs: dict
    strut_extension: np.ndarray
    friction_n: np.ndarray

    @property
    def n(self) -> int:
        return len(self.dofs)

    @property
    def has_friction(self) -> bool:
        return bool(np.any(self.friction_n > 0))

    @property
    def massless(self) -> np.ndarray:
        """Mask of massless DOFs (zero row of M)."""
        return ~np.any(self.M != 0.0, axis=1)

    def dof_response(self, f_hz, pattern) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X (F, n), U (F, 4), s (F,)): complex DOF amplitudes for pad amplitudes ``pattern`` (m)
        at frequencies ``f_hz`` (Hz), the linear car (friction ignored), one batched solve."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        s = 2j * np.pi * f
        u = np.asarray(pattern, dtype=complex)
        D = self.K[None] + s[:, None, None] * self.C[None] + (s * s)[:, None, None] * self.M[None]
        rhs = (self.Bk @ u)[None] + s[:, None] * (self.Bc @ u)[None]
        X = np.linalg.solve(D, rhs[..., None])[..., 0]
        return X, np.broadcast_to(u, (f.size, 4)), s


# ---------------------------------------------------------------- kinematics and assembly

@dataclass
class _Kin:
    """Linear kinematic expression: coefficients on DOF names and on pad names."""

    dof: dict
    pad: dict

    def __sub__(self, other: "_Kin") -> "_Kin":
        dof, pad = dict(self.dof), dict(self.pad)
        for k, v in other.dof.items():
            dof[k] = dof.get(k, 0.0) - v
        for k, v in other.pad.items():
            pad[k] = pad.get(k, 0.0) - v
        return _Kin(dof, pad)


class _Builder:
    """Collects bodies, elements, rigid masses and outputs, then assembles a :class:`Model`."""

    def __init__(self):
        self.dofs: list[str] = []
        self.inertias: list[float] = []
        self.bodies: dict[str, tuple[float, float, bool, bool]] = {}
        self.elements: list[tuple[_Kin, _Kin, float, float]] = []
        self.attached: list[tuple[_Kin, float]] = []
        self.outputs: dict = {}
        self.struts: dict[str, _Kin] = {}

    def body(self, name: str, mass: float, x: float = 0.0, y: float = 0.0,
             pitch_inertia: float | None = None, roll_inertia: float | None = None) -> None:
        """A body with centre (x, y) m: vertical DOF, plus pitch/roll DOFs when an inertia is given."""
        if name in self.bodies:
            raise ValueError(f"duplicate body {name!r}")
        self.bodies[name] = (x, y, pitch_inertia is not None, roll_inertia is not None)
        for dof, inertia in (("z", mass), ("theta", pitch_inertia), ("phi", roll_inertia)):
            if inertia is not None:
                self.dofs.append(f"{name}.{dof}")
                self.inertias.append(float(inertia))

    def at(self, name: str, x: float, y: float) -> _Kin:
        """Vertical displacement of the point (x, y) of body ``name``."""
        x0, y0, pitches, rolls = self.bodies[name]
        dof = {f"{name}.z": 1.0}
        if pitches:
            dof[f"{name}.theta"] = -(x - x0)
        if rolls:
            dof[f"{name}.phi"] = y - y0
        return _Kin(dof, {})

    @staticmethod
    def angle(name: str, axis: str) -> _Kin:
        return _Kin({f"{name}.{axis}": 1.0}, {})

    @staticmethod
    def pad(corner: str) -> _Kin:
        return _Kin({}, {corner: 1.0})

    def element(self, a: _Kin, b: _Kin, k: float, c: float = 0.0) -> None:
        """Spring k (N/m) parallel to damper c (N s/m) between points a and b."""
        self.elements.append((a, b, float(k), float(c)))

    def rigid(self, where: _Kin, inertia: float) -> None:
        """Inertia (kg, or kg m^2 for an angle) that moves rigidly with the expression ``where``."""
        self.attached.append((where, float(inertia)))

    def assemble(self, friction_n: np.ndarray) -> Model:
        n = len(self.dofs)
        index = {d: i for i, d in enumerate(self.dofs)}

        def vec(kin: _Kin) -> tuple[np.ndarray, np.ndarray]:
            g, h = np.zeros(n), np.zeros(4)
            for k, v in kin.dof.items():
                g[index[k]] += v
            for k, v in kin.pad.items():
                h[CORNERS.index(k)] += v
            return g, h

        M = np.diag(np.asarray(self.inertias))
        for where, m in self.attached:
            g, _ = vec(where)
            M += m * np.outer(g, g)
        K, C = np.zeros((n, n)), np.zeros((n, n))
        Bk, Bc = np.zeros((n, 4)), np.zeros((n, 4))
        for a, b, k, c in self.elements:
            g, h = vec(b - a)
            K += k * np.outer(g, g)
            C += c * np.outer(g, g)
            Bk -= k * np.outer(g, h)
            Bc -= c * np.outer(g, h)
        outputs = {}
        for name, out in self.outputs.items():
            if isinstance(out, _Kin):
                outputs[name] = LinearOutput(*vec(out))
            else:
                upper, lower, ku, cu, kl, cl = out
                outputs[name] = SeriesJunction(LinearOutput(*vec(upper)), LinearOutput(*vec(lower)),
                                               ku, cu, kl, cl)
        struts = (np.array([vec(self.struts[c])[0] for c in CORNERS]) if self.struts
                  else np.zeros((0, n)))
        w = np.linalg.eigvalsh(K)
        if w.min() <= 1e-12 * w.max():
            raise ValueError("reference car: stiffness matrix is singular (a DOF is unrestrained)")
        return Model(tuple(self.dofs), M, C, K, Bk, Bc, outputs, struts, np.asarray(friction_n, dtype=float))


# ---------------------------------------------------------------- the car and its variants

def occupant_mass(occupant: str) -> float:
    """Mass (kg) the occupant puts on the seat: the ballast's, or the 3-DOF human's 55.2 kg."""
    if occupant == "human":
        return HUMAN_MASS
    kind, _, kg = occupant.partition(":")
    if kind != "ballast" or not kg:
        raise ValueError(f"occupant must be 'human' or 'ballast:<kg>', got {occupant!r}")
    return float(kg)


def mount_elements(mass_kg: float, carried_kg: float, stiffness_x_k5: float,
                   damping_ratio: float) -> tuple[float, float]:
    """Total (k N/m, c N s/m) of a seat mount: k = stiffness_x_k5 * k5 and
    c = 2 zeta sqrt(k (m_seat + m_carried)), zeta defined on the seat mass plus what it carries."""
    k = stiffness_x_k5 * CUSHION_STIFFNESS
    return k, 2.0 * damping_ratio * math.sqrt(k * (mass_kg + carried_kg))


def powertrain_elements(mass_kg: float, bounce_hz: float, damping_ratio: float) -> tuple[float, float]:
    """Total (k N/m, c N s/m) of the powertrain mounts for a bounce frequency (Hz) and damping ratio
    on the powertrain mass alone (body held still): k = m (2 pi f)^2, c = 2 zeta sqrt(k m)."""
    k = mass_kg * (2.0 * math.pi * bounce_hz) ** 2
    return k, 2.0 * damping_ratio * math.sqrt(k * mass_kg)


def _occupant_on(b: _Builder, occupant: str, base: _Kin) -> None:
    """The occupant on ``base`` (the floor point or a seat frame), its 'seat' output, as in the baseline."""
    x, y = SEAT_XY
    if occupant == "human":
        below = base
        for part, (m, k, c) in HUMAN.items():
            b.body(part, m, x, y)
            b.element(below, b.at(part, x, y), k, c)
            below = b.at(part, x, y)
        b.outputs["seat"] = (b.at("lower_torso", x, y), base, BUTTOCKS_STIFFNESS, BUTTOCKS_DAMPING,
                             CUSHION_STIFFNESS, CUSHION_DAMPING)
    else:
        b.body("ballast", occupant_mass(occupant), x, y)
        b.element(base, b.at("ballast", x, y), CUSHION_STIFFNESS, CUSHION_DAMPING)
        b.outputs["seat"] = b.at("ballast", x, y)


def _seat(b: _Builder, occupant: str, effect: Hidden | None) -> None:
    """Seat and occupant.

    - none: the baseline (occupant on the floor point).
    - ``frame_under_cushion``: a frame (mass, pitch and roll inertia from its radii of gyration)
      centred on the seat point on 4 mounts (each k/4, c/4) at (+-0.2, +-0.2) m about it; the
      occupant sits on the frame as it did on the floor; 'seat_pitch'/'seat_roll' = frame angles.
    - ``suspension_seat``: a frame that moves vertically only on one soft mount (a seat
      suspension's linkage holds it parallel to the floor; its rotary inertia about its own
      centre, a few kg m^2 at most against the body's 339 and 1170 kg m^2, is neglected), the
      occupant on it as in the baseline.
    - ``mass_carries_buttocks``: a vertical seat mass on one mount that replaces the cushion; a
      ballast is rigid on it (one body), a human's lower torso sits on it through the buttocks
      (k4, c4); 'seat' = the seat mass.
    """
    x, y = SEAT_XY
    floor = b.at("body", x, y)
    if effect is None:
        _occupant_on(b, occupant, floor)
        return
    p, v = effect.params, effect.variant
    k, c = mount_elements(p["mass_kg"], occupant_mass(occupant), p["stiffness_x_k5"], p["damping_ratio"])
    if v == "frame_under_cushion":
        m = p["mass_kg"]
        b.body("seat_frame", m, x, y, m * p["gyration_pitch_m"] ** 2, m * p["gyration_roll_m"] ** 2)
        d = FRAME_MOUNT_OFFSET
        for dx, dy in ((d, d), (d, -d), (-d, d), (-d, -d)):
            b.element(b.at("body", x + dx, y + dy), b.at("seat_frame", x + dx, y + dy), k / 4, c / 4)
        b.outputs["seat_pitch"] = b.angle("seat_frame", "theta")
        b.outputs["seat_roll"] = b.angle("seat_frame", "phi")
        _occupant_on(b, occupant, b.at("seat_frame", x, y))
    elif v == "suspension_seat":
        b.body("seat_frame", p["mass_kg"], x, y)
        b.element(floor, b.at("seat_frame", x, y), k, c)
        _occupant_on(b, occupant, b.at("seat_frame", x, y))
    elif v == "mass_carries_buttocks":
        if occupant == "human":
            b.body("seat_mass", p["mass_kg"], x, y)
            b.element(floor, b.at("seat_mass", x, y), k, c)
            below = b.at("seat_mass", x, y)
            for part, (m, kp, cp) in HUMAN.items():
                b.body(part, m, x, y)
                kp, cp = (BUTTOCKS_STIFFNESS, BUTTOCKS_DAMPING) if part == "lower_torso" else (kp, cp)
                b.element(below, b.at(part, x, y), kp, cp)
                below = b.at(part, x, y)
        else:
            b.body("seat_mass", p["mass_kg"] + occupant_mass(occupant), x, y)
            b.element(floor, b.at("seat_mass", x, y), k, c)
        b.outputs["seat"] = b.at("seat_mass", x, y)
    else:
        raise ValueError(f"seat: unknown variant {v!r}")


def _powertrain(b: _Builder, effect: Hidden) -> None:
    """Powertrain on the centreline at (x, 0).

    - ``single_mount``: a vertical mass on one mount (k, c) at (x, 0).
    - ``pitching_mounts``: a mass with pitch inertia m r^2 on a front and a rear vertical mount
      (each k/2, c/2) at x +- half_spacing_m.
    """
    p, v = effect.params, effect.variant
    m, x = p["mass_kg"], p["x_m"]
    k, c = powertrain_elements(m, p["bounce_hz"], p["damping_ratio"])
    if v == "single_mount":
        b.body("powertrain", m, x, 0.0)
        b.element(b.at("body", x, 0.0), b.at("powertrain", x, 0.0), k, c)
    elif v == "pitching_mounts":
        b.body("powertrain", m, x, 0.0, pitch_inertia=m * p["gyration_m"] ** 2)
        for dx in (p["half_spacing_m"], -p["half_spacing_m"]):
            b.element(b.at("body", x + dx, 0.0), b.at("powertrain", x + dx, 0.0), k / 2, c / 2)
    else:
        raise ValueError(f"powertrain: unknown variant {v!r}")


def _strut(b: _Builder, corner: str, wheel: _Kin, top: _Kin, k: float, c: float,
           effect: Hidden | None) -> None:
    """Strut of one corner, wheel to body.

    - none: spring and damper side by side, wheel to body.
    - ``damper_bush``: the spring wheel to body; the damper wheel to a massless node, the node on
      a rubber bush (stiffness k_b) to the body (a Maxwell element in parallel with the spring).
    - ``strut_mount``: spring and damper wheel to a massless node, the node on one top mount k_b to
      the body (the whole strut in series with the mount).
    """
    if effect is None:
        b.element(wheel, top, k, c)
        b.struts[corner] = top - wheel
        return
    kb = effect.params[f"{AXLE[corner]}_n_m"]
    node = f"top_{corner}"
    b.body(node, 0.0)
    if effect.variant == "damper_bush":
        b.element(wheel, top, k, 0.0)
        b.element(wheel, b.at(node, 0, 0), 0.0, c)
    elif effect.variant == "strut_mount":
        b.element(wheel, b.at(node, 0, 0), k, c)
    else:
        raise ValueError(f"top_mount: unknown variant {effect.variant!r}")
    b.element(b.at(node, 0, 0), top, kb, 0.0)


def build_model(occupant: str = "ballast:51", effects: Sequence[Hidden] = (),
                rigid: Sequence[RigidMass] = ()) -> Model:
    """The reference car with ``occupant`` ('human' or 'ballast:<kg>') and hidden ``effects``.

    At most one effect per class (:data:`EFFECT_CLASSES`).  ``drift`` scales a nominal parameter
    (:func:`drifted`); ``tyre_damping`` adds a viscous damper parallel to each tyre; ``top_mount``
    and ``seat`` change the structure (:func:`_strut`, :func:`_seat`); ``powertrain`` adds a body
    (:func:`_powertrain`); ``friction`` sets the struts' Coulomb forces (nonlinear, time domain
    only; not with a top mount, whose massless node the time-domain integrator does not take).
    ``rigid`` adds masses fixed to the sprung body (for limit checks).
    """
    by_class: dict[str, Hidden] = {}
    for e in effects:
        if e.cls not in EFFECT_CLASSES:
            raise ValueError(f"unknown effect class {e.cls!r}; use one of {EFFECT_CLASSES}")
        if e.cls in by_class:
            raise ValueError(f"two effects of class {e.cls!r}")
        by_class[e.cls] = e
    if "friction" in by_class and "top_mount" in by_class:
        raise ValueError("friction with a top mount is not supported (massless strut node)")
    par = CarParameters()
    if "drift" in by_class:
        d = by_class["drift"].params
        par = drifted(par, d["parameter"], d["axle"], d["factor"])
    tyre = by_class.get("tyre_damping")
    if tyre is not None:
        par = replace(par, tyre_damping={"front": tyre.params["front_ns_m"], "rear": tyre.params["rear_ns_m"]})

    b = _Builder()
    b.body("body", par.sprung_mass, 0.0, 0.0, par.pitch_inertia, par.roll_inertia)
    for corner, (x, y) in CORNER_XY.items():
        a = AXLE[corner]
        wheel = f"wheel_{corner}"
        b.body(wheel, par.unsprung_mass[a], x, y)
        b.element(b.pad(corner), b.at(wheel, x, y), par.tyre_stiffness[a], par.tyre_damping[a])
        _strut(b, corner, b.at(wheel, x, y), b.at("body", x, y), par.suspension_stiffness[a],
               par.damping[a], by_class.get("top_mount"))
    b.element(b.at("wheel_RL", *CORNER_XY["RL"]), b.at("wheel_RR", *CORNER_XY["RR"]),
              par.rear_roll_stiffness / 2, 0.0)
    x, y = SEAT_XY
    b.outputs["floor"] = b.at("body", x, y)
    b.outputs["floor_pitch"] = b.angle("body", "theta")
    b.outputs["floor_roll"] = b.angle("body", "phi")
    _seat(b, occupant, by_class.get("seat"))
    if "powertrain" in by_class:
        _powertrain(b, by_class["powertrain"])
    for r in rigid:
        b.rigid(b.at("body", r.x, r.y), r.mass)
        b.rigid(b.angle("body", "theta"), r.pitch_inertia)
        b.rigid(b.angle("body", "phi"), r.roll_inertia)
    friction = np.zeros(4)
    if "friction" in by_class:
        f = by_class["friction"].params
        friction = np.array([f[f"{AXLE[c]}_n"] for c in CORNERS])
    return b.assemble(friction)


# ---------------------------------------------------------------- paths

def pad_quantity(U: np.ndarray, quantity: str) -> np.ndarray:
    """Pad heave (m), pitch or roll (rad) of pad amplitudes U (..., 4), order FL FR RL RR.

    heave = mean of the pads; pitch = -(mean front - mean rear) / (x_front - x_rear);
    roll = mean over the axles of (left - right) / (y_left - y_right).
    """
    U = np.asarray(U)
    fl, fr, rl, rr = U[..., 0], U[..., 1], U[..., 2], U[..., 3]
    if quantity == "heave":
        return U.mean(axis=-1)
    if quantity == "pitch":
        return -((fl + fr) / 2 - (rl + rr) / 2) / (CG_TO_FRONT + CG_TO_REAR)
    if quantity == "roll":
        return ((fl - fr) / FRONT_TRACK + (rl - rr) / REAR_TRACK) / 2
    raise ValueError(f"unknown pad quantity {quantity!r}")


def resolve_path(path: str, mode: str, outputs) -> tuple[str, str]:
    """(numerator output, reference) of a measured path 'num/den' in rig ``mode``.

    The reference is an output name or 'pad_heave' / 'pad_pitch' / 'pad_roll'.  'pad' alone is
    the pad pitch (roll) for a numerator ending in '_pitch' ('_roll'), else the mode's own pad
    quantity (no such quantity in 'pitch-roll': an error).  'seat_pitch'/'seat_roll' read the
    floor's angles when no seat mass rotates on its own.
    """
    num, sep, den = path.partition("/")
    if not sep:
        raise ValueError(f"path {path!r}: expected 'output/reference'")

    def own(name: str) -> str:
        for axis in ("pitch", "roll"):
            if name == f"seat_{axis}" and name not in outputs:
                return f"floor_{axis}"
        return name

    num, den = own(num), own(den)
    if num not in outputs:
        raise ValueError(f"path {path!r}: no output {num!r}")
    if den == "pad":
        if num.endswith("_pitch") or num.endswith("_roll"):
            den = "pad_" + num.rsplit("_", 1)[1]
        elif mode in ("heave", "pitch", "roll"):
            den = f"pad_{mode}"
        else:
            raise ValueError(f"path {path!r} in mode {mode!r}: the pad reference is ambiguous")
    elif not den.startswith("pad_") and den not in outputs:
        raise ValueError(f"path {path!r}: no reference {den!r}")
    return num, den


def paths_from_motion(model: Model, mode: str, paths: Sequence[str], X: np.ndarray, U: np.ndarray,
                      s: np.ndarray) -> dict[str, np.ndarray]:
    """Complex transmissibility of each path from DOF amplitudes X (F, n), pad amplitudes U (F, 4)
    and s = i w (F,): numerator motion over reference motion (equal to the acceleration ratio)."""
    out = {}
    for path in paths:
        num, den = resolve_path(path, mode, model.outputs)
        y = model.outputs[num].motion(X, U, s)
        r = pad_quantity(U, den[4:]) if den.startswith("pad_") else model.outputs[den].motion(X, U, s)
        out[path] = y / r
    return out


def frequency_response(model: Model, mode: str, paths: Sequence[str], f_hz) -> dict[str, np.ndarray]:
    """Complex transmissibility of each path at frequencies ``f_hz`` (Hz) in rig ``mode``, linear car."""
    X, U, s = model.dof_response(f_hz, MODES[mode])
    return paths_from_motion(model, mode, paths, X, U, s)
