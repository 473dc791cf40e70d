"""One assembly mechanism for linear lumped-parameter ride models.

A model is a list of rigid bodies, a list of vertical spring-damper
connections between points, a tuple of named displacement inputs (the rig
pads, or the floor under a seated person) and named output points.  ``M``,
``C``, ``K`` and the input matrices are assembled from that description; no
matrix is typed by hand.  The thesis's printed matrices (Eq. 3.3-3.7, 3.14-3.16,
6.9, 7.3) are OCR-garbled and partly inconsistent, so the topology comes from
its equations of motion (Eq. 3.2, 3.13, 6.6, 6.8, 7.2 and Appendices D, E) and
the signs from the coordinate convention below.

Coordinates and signs (fixed for the whole pipeline)
----------------------------------------------------
Vehicle coordinates as in ``formats/dynosoft-xml.md``: origin at the sprung
mass centre of gravity, x forward, y left, z up, metres.  Rotations follow the
right-hand rule: pitch ``theta`` about +y, roll ``phi`` about +x (radians).  The
vertical displacement of a point at (x, y) of a body whose reference is at
(x0, y0) is therefore::

    z_point = z - (x - x0) * theta + (y - y0) * phi

so positive pitch is nose down and positive roll is left side up.  The thesis
writes the same relation as y'_2 = y - l_f theta + d alpha (Eq. 3.12, 7.1, E.2).
The same formula defines the angles of the pad pattern (see
:func:`pad_kinematics`): theta_pad = -(mean front - mean rear) / wheelbase,
phi_pad = mean over the two axles of (left - right) / track.  Angular outputs
(``floor_pitch``, ``floor_roll``) are the body angles theta and phi with these
signs.

Degrees of freedom
------------------
Each :class:`Body` contributes ``<name>.z`` and, when it has the inertia,
``<name>.theta`` (pitch, needs ``inertia_pitch``) and ``<name>.phi`` (roll,
needs ``inertia_roll``).  A lever arm about an axis the body cannot rotate
about is ignored (the DOF is constrained).  A body of mass 0 is a massless
junction (for example the seat-cushion/buttocks interface when the seat mass
is neglected, Table 6.3): its row of ``M`` is zero, and the analyses in
:mod:`pipeline.dynamics.response` treat it exactly (static condensation for the
undamped modes, a first-order state in the time domain).

Connections
-----------
A :class:`Connection` is a linear spring ``k`` (N/m) in parallel with a
viscous damper ``c`` (N s/m) acting vertically between point ``a`` and point
``b``.  With the relative displacement ``delta = z_b - z_a = g . x + h . u``
(``g``: gradient over the DOFs, ``h``: gradient over the inputs) the
connection's potential energy is k delta^2 / 2 and its dissipation function
c delta'^2 / 2, so::

    K += k g g^T,   C += c g g^T,   B_k += -k g h^T,   B_c += -c g h^T

and the equations of motion are ``M x'' + C x' + K x = B_k u + B_c u'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

CORNERS = ("FL", "FR", "RL", "RR")


def _finite(name: str, value: float, *, minimum: float | None = 0.0, strict: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    if minimum is not None and (v < minimum or (strict and v == minimum)):
        rel = ">" if strict else ">="
        raise ValueError(f"{name}: must be {rel} {minimum}, got {v}")
    return v


@dataclass(frozen=True)
class Body:
    """A rigid body: mass in kg, pitch/roll inertia in kg m^2 about its reference.

    ``x, y, z`` (m, vehicle coordinates) locate the body's reference point (its
    centre of gravity); the vehicle body sits at the origin, an occupant at the
    seat reference point.  ``labels`` maps each DOF ('z', 'theta', 'phi') to the
    name of the motion it represents, used to label modes (for the car body:
    'heave', 'pitch', 'roll'; for a wheel: 'wheel hop FL').  ``mass == 0`` makes
    a massless junction (no inertia allowed).
    """

    name: str
    mass: float
    inertia_pitch: float | None = None
    inertia_roll: float | None = None
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    labels: Mapping[str, str] | None = None

    def __post_init__(self):
        if not self.name or "." in self.name:
            raise ValueError(f"body name {self.name!r}: must be non-empty and contain no '.'")
        _finite(f"body {self.name!r} mass", self.mass)
        for attr in ("inertia_pitch", "inertia_roll"):
            v = getattr(self, attr)
            if v is not None:
                _finite(f"body {self.name!r} {attr}", v, strict=True)
                if self.mass == 0:
                    raise ValueError(f"body {self.name!r}: a massless junction cannot have {attr}")

    @property
    def dofs(self) -> list[str]:
        out = ["z"]
        if self.inertia_pitch is not None:
            out.append("theta")
        if self.inertia_roll is not None:
            out.append("phi")
        return out

    def inertia(self, dof: str) -> float:
        return {"z": self.mass, "theta": self.inertia_pitch, "phi": self.inertia_roll}[dof]

    def label(self, dof: str) -> str:
        if self.labels and dof in self.labels:
            return self.labels[dof]
        return self.name if dof == "z" else f"{self.name} {'pitch' if dof == 'theta' else 'roll'}"


@dataclass(frozen=True)
class Point:
    """A point where a connection attaches or an output is read.

    ``body`` names a :class:`Body` (``x, y`` are then vehicle coordinates in m),
    ``None`` with ``source=None`` is the fixed ground, and ``Point.input('FL')``
    is the named displacement input (a rig pad, or the floor under a seated
    person in the stand-alone human models).
    """

    body: str | None = None
    x: float = 0.0
    y: float = 0.0
    source: str | None = None

    @classmethod
    def input(cls, name: str) -> "Point":
        return cls(None, 0.0, 0.0, source=name)

    @classmethod
    def ground(cls) -> "Point":
        return cls(None)

    def describe(self) -> str:
        if self.source is not None:
            return f"input {self.source}"
        if self.body is None:
            return "ground"
        return f"{self.body}@({self.x:+.3f}, {self.y:+.3f})"


@dataclass(frozen=True)
class Angle:
    """Angular output: the pitch ('theta') or roll ('phi') angle of a body, rad."""

    body: str
    dof: str  # 'theta' | 'phi'

    def __post_init__(self):
        if self.dof not in ("theta", "phi"):
            raise ValueError(f"Angle dof must be 'theta' or 'phi', got {self.dof!r}")


@dataclass(frozen=True)
class Junction:
    """Massless junction output between two series spring-dampers.

    Point ``a`` connects to the junction through (k_a, c_a), the junction to
    point ``b`` through (k_b, c_b).  With Z = k + i w c the junction moves as
    ``(Z_a z_a + Z_b z_b) / (Z_a + Z_b)`` (force balance on a massless node).
    Used for the seat surface under a 3-DOF occupant: a = lower torso through
    the buttocks (k4, c4), b = floor through the cushion (k5, c5), Table 6.3.
    """

    a: Point
    b: Point
    k_a: float
    c_a: float
    k_b: float
    c_b: float


@dataclass(frozen=True)
class Connection:
    """Vertical spring ``k`` (N/m) parallel to a damper ``c`` (N s/m) between points a and b."""

    name: str
    a: Point
    b: Point
    k: float
    c: float = 0.0

    def __post_init__(self):
        _finite(f"connection {self.name!r} stiffness k", self.k)
        _finite(f"connection {self.name!r} damping c", self.c)


Output = Point | Angle | Junction


@dataclass
class ModelSpec:
    """Description of one model: bodies, connections, named inputs and outputs.

    ``parameters`` records the values used (for reports), ``notes`` says where
    they come from and every choice made where the thesis is silent.
    ``geometry`` holds the pad positions (x, y) in m for corner inputs, used to
    turn a pad pattern into pad heave/pitch/roll (see :func:`pad_kinematics`);
    ``patterns`` the named input patterns the model supports (input name to
    complex unit amplitude); ``sections`` the parameter-file sections used.
    """

    name: str
    bodies: Sequence[Body]
    connections: Sequence[Connection]
    inputs: tuple[str, ...]
    outputs: dict[str, Output]
    parameters: dict = field(default_factory=dict)
    notes: str = ""
    geometry: dict[str, tuple[float, float]] = field(default_factory=dict)
    patterns: dict[str, dict[str, complex]] = field(default_factory=dict)
    sections: list[str] = field(default_factory=list)


@dataclass
class OutputMap:
    """Linear map from (DOF displacements X, input displacements U) to one output.

    In the Laplace domain ``y(s) = ((nx0 + s nx1) . X + (nu0 + s nu1) . U) / (d0 + s d1)``.
    A point or an angle has nx1 = nu1 = 0, d0 = 1, d1 = 0; a :class:`Junction`
    has the series-impedance weights.  ``kind`` is 'linear' (m) or 'angular'
    (rad); ``axis`` is 'theta' or 'phi' for angular outputs.
    """

    name: str
    kind: str
    nx0: np.ndarray
    nx1: np.ndarray
    nu0: np.ndarray
    nu1: np.ndarray
    d0: float = 1.0
    d1: float = 0.0
    axis: str | None = None

    def evaluate(self, s: np.ndarray, X: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Output for complex frequencies ``s`` (F,), DOF responses X (F, n), input amplitudes u (m,) or (F, m)."""
        if self.d1 == 0.0:   # a point or an angle: no velocity terms (nx1 = nu1 = 0, d0 = 1)
            return (X @ self.nx0 + u @ self.nu0) / self.d0
        num = X @ self.nx0 + s * (X @ self.nx1) + (u @ self.nu0) + s * (u @ self.nu1)
        return num / (self.d0 + s * self.d1)


@dataclass
class Assembled:
    """Assembled model: ``M x'' + C x' + K x = B_k u + B_c u'``.

    M, C, K: (n, n) in SI units (kg, kg m^2; N s/m, N m s/rad; N/m, N m/rad);
    B_k, B_c: (n, m) map input displacements (m) and velocities (m/s) to
    generalised forces.  ``dofs`` names each coordinate ('body.z',
    'body.theta', 'body.phi'); ``dof_labels`` the motion it stands for;
    ``inputs`` the input names; ``outputs`` the :class:`OutputMap` of each named
    output; ``spec`` the description it came from.
    """

    name: str
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B_k: np.ndarray
    B_c: np.ndarray
    dofs: list[str]
    dof_labels: list[str]
    inputs: tuple[str, ...]
    outputs: dict[str, OutputMap]
    spec: ModelSpec

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @property
    def massless(self) -> np.ndarray:
        """Boolean mask of massless-junction DOFs (zero row of M)."""
        return np.diag(self.M) == 0.0

    def point_gradient(self, point: Point) -> tuple[np.ndarray, np.ndarray]:
        """(g over the DOFs, h over the inputs): the point's vertical displacement is ``g . x + h . u``
        (a body point: z - (x - x_b) theta + (y - y_b) phi; an input point: that input)."""
        bodies = {b.name: b for b in self.spec.bodies}
        index = {d: i for i, d in enumerate(self.dofs)}
        return _gradients(point, bodies, index, self.inputs, self.n, repr(point))


def _gradients(point: Point, bodies: dict[str, Body], index: dict[str, int],
               inputs: tuple[str, ...], n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    g = np.zeros(n)
    h = np.zeros(len(inputs))
    if point.source is not None:
        if point.source not in inputs:
            raise ValueError(f"{what}: unknown input {point.source!r}; inputs are {list(inputs)}")
        h[inputs.index(point.source)] = 1.0
        return g, h
    if point.body is None:
        return g, h
    body = bodies.get(point.body)
    if body is None:
        raise ValueError(f"{what}: unknown body {point.body!r}; bodies are {list(bodies)}")
    g[index[f"{body.name}.z"]] = 1.0
    if body.inertia_pitch is not None:
        g[index[f"{body.name}.theta"]] = -(point.x - body.x)
    if body.inertia_roll is not None:
        g[index[f"{body.name}.phi"]] = point.y - body.y
    return g, h


def assemble(spec: ModelSpec) -> Assembled:
    """Assemble M, C, K, B_k, B_c and the output maps from a :class:`ModelSpec`."""
    bodies: dict[str, Body] = {}
    for b in spec.bodies:
        if b.name in bodies:
            raise ValueError(f"model {spec.name!r}: duplicate body {b.name!r}")
        bodies[b.name] = b
    if not bodies:
        raise ValueError(f"model {spec.name!r}: no bodies")
    if len(set(spec.inputs)) != len(spec.inputs):
        raise ValueError(f"model {spec.name!r}: duplicate input names {spec.inputs}")
    dofs, labels, masses = [], [], []
    for b in bodies.values():
        for d in b.dofs:
            dofs.append(f"{b.name}.{d}")
            labels.append(b.label(d))
            masses.append(b.inertia(d))
    index = {d: i for i, d in enumerate(dofs)}
    n, m = len(dofs), len(spec.inputs)
    M = np.diag(np.asarray(masses, dtype=float))
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    B_k = np.zeros((n, m))
    B_c = np.zeros((n, m))
    names = set()
    grads: dict[Point, tuple[np.ndarray, np.ndarray]] = {}   # a point shared by connections: one gradient
    G, Hs, ks, cs = [], [], [], []
    for con in spec.connections:
        if con.name in names:
            raise ValueError(f"model {spec.name!r}: duplicate connection {con.name!r}")
        names.add(con.name)
        what = f"model {spec.name!r} connection {con.name!r}"
        for pt in (con.a, con.b):
            if pt not in grads:
                grads[pt] = _gradients(pt, bodies, index, spec.inputs, n, what)
        (ga, ha), (gb, hb) = grads[con.a], grads[con.b]
        G.append(gb - ga)
        Hs.append(hb - ha)
        ks.append(con.k)
        cs.append(con.c)
    if G:   # sum over connections of k g g^T (and c g g^T, -k g h^T, -c g h^T) as matrix products
        G, Hs, ks, cs = np.array(G), np.array(Hs), np.array(ks), np.array(cs)
        K, C = G.T @ (ks[:, None] * G), G.T @ (cs[:, None] * G)
        B_k, B_c = -G.T @ (ks[:, None] * Hs), -G.T @ (cs[:, None] * Hs)

    outputs: dict[str, OutputMap] = {}
    for name, out in spec.outputs.items():
        what = f"model {spec.name!r} output {name!r}"
        if isinstance(out, Point):
            g, h = _gradients(out, bodies, index, spec.inputs, n, what)
            outputs[name] = OutputMap(name, "linear", g, np.zeros(n), h, np.zeros(m))
        elif isinstance(out, Angle):
            key = f"{out.body}.{out.dof}"
            if key not in index:
                raise ValueError(f"{what}: body {out.body!r} has no {out.dof} DOF")
            g = np.zeros(n)
            g[index[key]] = 1.0
            outputs[name] = OutputMap(name, "angular", g, np.zeros(n), np.zeros(m), np.zeros(m),
                                      axis=out.dof)
        elif isinstance(out, Junction):
            ga, ha = _gradients(out.a, bodies, index, spec.inputs, n, what)
            gb, hb = _gradients(out.b, bodies, index, spec.inputs, n, what)
            for nm in ("k_a", "c_a", "k_b", "c_b"):
                _finite(f"{what} {nm}", getattr(out, nm))
            d0, d1 = out.k_a + out.k_b, out.c_a + out.c_b
            if d0 <= 0:
                raise ValueError(f"{what}: junction needs positive total stiffness")
            outputs[name] = OutputMap(
                name, "linear",
                out.k_a * ga + out.k_b * gb, out.c_a * ga + out.c_b * gb,
                out.k_a * ha + out.k_b * hb, out.c_a * ha + out.c_b * hb, d0, d1)
        else:
            raise ValueError(f"{what}: unsupported output type {type(out).__name__}")

    asm = Assembled(spec.name, M, C, K, B_k, B_c, dofs, labels, tuple(spec.inputs), outputs, spec)
    _check_constrained(asm)
    return asm


def _check_constrained(asm: Assembled) -> None:
    """Every DOF must be held by some stiffness (K positive definite), else no statics."""
    w = np.linalg.eigvalsh(asm.K)
    if w.min() <= 1e-9 * max(w.max(), 1.0):
        free = np.where(np.abs(asm.K).sum(axis=1) == 0)[0]
        which = ", ".join(asm.dofs[i] for i in free) or "a rigid-body combination of DOFs"
        raise ValueError(f"model {asm.name!r}: stiffness matrix is singular ({which} unrestrained)")


def pad_kinematics(geometry: Mapping[str, tuple[float, float]], pattern: Mapping[str, complex]) -> dict:
    """Heave (m), pitch and roll (rad) and warp (m) of a pad displacement pattern.

    ``geometry`` maps each input (pad corner) to its (x, y) in m; ``pattern``
    maps inputs to (complex) displacements.  With z = z0 - x theta + y phi:

    - heave   = mean over the pads;
    - pitch   theta_pad = -(mean front - mean rear) / (x_front - x_rear);
    - roll    phi_pad = mean over the axles of (left - right) / (y_left - y_right);
    - warp    = (FL - FR - RL + RR) / 4.

    A quantity the pads cannot define (pitch with a single axle or no
    geometry, as for the floor input of the stand-alone human models; roll on
    the half car whose pads lie on one line) is NaN.
    """
    vals = {k: complex(v) for k, v in pattern.items()}
    heave = complex(np.mean(list(vals.values()))) if vals else 0j
    out = {"heave": heave, "pitch": complex(np.nan), "roll": complex(np.nan), "warp": complex(np.nan)}
    pads = [k for k in vals if k in geometry]
    axles: dict[float, list[str]] = {}
    for k in pads:
        axles.setdefault(round(float(geometry[k][0]), 9), []).append(k)
    if len(axles) == 2:
        (xr, rear), (xf, front) = sorted(axles.items())
        mean = lambda ks: sum(vals[k] for k in ks) / len(ks)
        out["pitch"] = -(mean(front) - mean(rear)) / (xf - xr)
        rolls = []
        for ks in (front, rear):
            if len(ks) == 2 and geometry[ks[0]][1] != geometry[ks[1]][1]:
                l, r = sorted(ks, key=lambda k: -geometry[k][1])
                rolls.append((vals[l] - vals[r]) / (geometry[l][1] - geometry[r][1]))
        if len(rolls) == 2:
            out["roll"] = (rolls[0] + rolls[1]) / 2
    if all(c in vals for c in CORNERS):
        out["warp"] = (vals["FL"] - vals["FR"] - vals["RL"] + vals["RR"]) / 4
    return out
