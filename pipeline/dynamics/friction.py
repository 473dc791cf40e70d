"""Time response of a model with Coulomb friction: Jenkins elements integrated in the time domain.

A Jenkins element is a Coulomb slider (slip force ``F``, N) in series with a linear spring
(stiffness ``k``, N/m) between two points; it is the elastic-perfectly-plastic hysteresis
element (Jenkins 1962; Iwan 1966).  In a car it is a strut's seal and guide friction, acting
through the rubber of the strut's top mount: while the slider sticks the strut carries the extra
stiffness ``k``; once the force reaches ``F`` it slides and transmits ``F``.  The slider is exact
Coulomb (no smoothing of the sign function); the spring in series is physics, not
regularisation, and it is what keeps a sticking strut from becoming a rigid link.

Element force (tension positive, N) with the element's extension ``e = g . x`` (m; ``g`` over the
DOFs from :meth:`Assembled.point_gradient`, end ``a`` minus end ``b``): ``f = k (e - s)``,
``|f| <= F``, the slip ``s`` changes only while ``|f| = F``, in the direction of ``f``.  Its
generalised force on the model is ``-g f``: ``M x'' + C x' + K x = B_k u + B_c u' - G^T f``.

Integration (:func:`jenkins_time_response`)
--------------------------------------------
The system is linear in the pads and in the element forces: one state-space model with both as
inputs (the model's own, :mod:`pipeline.dynamics.response`), discretised exactly (matrix
exponential) for pads on a cubic over each step (the spline through their samples, as
:func:`pipeline.dynamics.time_response` with ``hold='cubic'``; for :func:`jenkins_sine_response`'s
sines, the Hermite cubic of their closed form) and forces linear over each step
(first-order hold), advanced step by step for a batch of runs at once.  At each step the return mapping of
elastoplasticity gives the new force from the extension increment,
``f1 = clip(f0 + k (e1 - e0), -F, F)``; ``e1`` itself depends on ``f1`` through the force
response over the step (``e1 = e_pred + W f1``, ``W`` (p, p)), solved by fixed-point iteration
(it contracts by ``|k W|``, about ``k h^2 / (2 m)``: below 1 % at 1 ms with a 30 kg wheel and a
0.6 MN/m spring).  The one approximation is the linear hold of the force inside a step in which
the element switches between sticking and sliding (first order in the step there, exact
elsewhere); the step is the sample interval, so pass inputs at a fine rate (the simulated study
integrates at 1 kHz and keeps every fifth sample).  Checked in the tests against the linear
responses at ``F = 0`` (the pads alone) and ``F -> infinity`` (the springs added), against the
analytic hysteresis loop, and against an independent stiff-ODE integration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from scipy.interpolate import CubicSpline

from .assembly import Assembled, Point
from .response import _discretise, _output_system, _state_space

BLOCK = 256  # steps whose pad terms and outputs are computed in one product


@dataclass(frozen=True)
class JenkinsElement:
    """A Coulomb slider (``slip_force_n``, N) in series with a spring (``stiffness_n_per_m``, N/m)
    between points ``a`` and ``b`` of the model's bodies (vertical extension: ``a`` minus ``b``)."""

    name: str
    a: Point
    b: Point
    slip_force_n: float
    stiffness_n_per_m: float

    def __post_init__(self):
        for label, v in (("slip_force_n", self.slip_force_n), ("stiffness_n_per_m", self.stiffness_n_per_m)):
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise ValueError(f"Jenkins element {self.name!r}: {label} must be finite and >= 0, got {v}")
        if self.slip_force_n > 0 and self.stiffness_n_per_m <= 0:
            raise ValueError(f"Jenkins element {self.name!r}: a slider needs a spring in series "
                             "(stiffness_n_per_m > 0)")


def element_gradients(asm: Assembled, elements: Sequence[JenkinsElement]) -> np.ndarray:
    """(p, n) gradients over the DOFs of each element's extension (end ``a`` minus end ``b``).

    The elements join bodies of the model; an end on a pad (an input) is refused, since the
    forces would then act on the rig rather than on the model's DOFs.
    """
    rows = []
    for el in elements:
        ga, ha = asm.point_gradient(el.a)
        gb, hb = asm.point_gradient(el.b)
        if np.any(ha) or np.any(hb):
            raise ValueError(f"Jenkins element {el.name!r}: both ends must be on bodies of the model, not on inputs")
        rows.append(ga - gb)
    return np.array(rows, dtype=float).reshape(len(rows), asm.n)


def _yield_state(amplitude_m, slip_force_n, stiffness_n_per_m):
    """Broadcast (a, F, k), which elements have friction (``active``), which slide (``a > x_y``), and
    for those the amplitude ``aa``, the yield extension ``xs = F / k`` and ``cos(beta) = 1 - 2 xs / aa``
    (1 elsewhere, so every branch stays finite)."""
    a, F, k = np.broadcast_arrays(np.abs(np.asarray(amplitude_m, dtype=float)),
                                  np.asarray(slip_force_n, dtype=float), np.asarray(stiffness_n_per_m, dtype=float))
    active = (F > 0) & (k > 0)
    xy = np.where(active, F / np.where(active, k, 1.0), np.inf)
    slide = active & (a > xy)
    aa = np.where(slide, a, 1.0)
    xs = np.where(slide, xy, 0.0)
    return F, k, active, slide, aa, xs, 1.0 - 2.0 * xs / aa


def describing_stiffness(amplitude_m, slip_force_n, stiffness_n_per_m) -> np.ndarray:
    """Complex describing-function stiffness (N/m) of a Jenkins element for a sine extension.

    First harmonic of the steady force for an extension ``a cos(w t)`` (elastic-perfectly-plastic
    element; Caughey 1960's bilinear hysteresis with zero post-yield stiffness): with the yield
    extension ``x_y = F / k``, for ``a <= x_y`` the element sticks (``k``); for ``a > x_y``, with
    ``cos(beta) = 1 - 2 x_y / a``, the storage part is ``(k / pi) (beta - sin(2 beta) / 2)`` and the
    loss part ``4 F (a - x_y) / (pi a^2)`` (the loop's area ``4 F (a - x_y)`` over ``pi a^2``).
    Independent of frequency (rate-independent hysteresis).  The arguments broadcast (one
    value per element); an element without slip force (``F = 0``) or spring gives 0.
    """
    F, k, active, slide, aa, xs, cos_b = _yield_state(amplitude_m, slip_force_n, stiffness_n_per_m)
    beta = np.arccos(cos_b)
    sliding = k / math.pi * (beta - 0.5 * np.sin(2 * beta)) + 1j * 4 * F * (aa - xs) / (math.pi * aa * aa)
    return np.where(slide, sliding, np.where(active, k + 0j, 0j))


def describing_stiffness_slope(amplitude_m, slip_force_n, stiffness_n_per_m) -> np.ndarray:
    """``a dZ/da`` (N/m) of :func:`describing_stiffness` ``Z(a)``: its derivative in ``ln a``.

    Differentiating the sliding branch with ``cos(beta) = 1 - 2 x_y / a``
    (``d beta / da = -2 x_y / (a^2 sin beta)``): the storage part gives
    ``-(4 F / (pi a)) sin(beta)`` and the loss part ``(4 F / pi) (2 x_y / a^2 - 1 / a)``.
    Zero while the element sticks (``a <= x_y``: ``Z = k``).  For Newton's method on the
    harmonic-balance fixed point in the extension amplitude (:mod:`pipeline.discrepancy.evaluate`).
    """
    F, k, active, slide, aa, xs, cos_b = _yield_state(amplitude_m, slip_force_n, stiffness_n_per_m)
    sin_b = np.sqrt(np.maximum(1.0 - cos_b * cos_b, 0.0))
    slope = -4 * F * sin_b / (math.pi * aa) + 1j * 4 * F / math.pi * (2 * xs / (aa * aa) - 1 / aa)
    return np.where(slide, slope, 0j)


@dataclass(frozen=True)
class FrictionResponse:
    """Outputs (name -> (B, n) arrays, of ``kind``) and element forces ``forces`` (B, n, p), N,
    and element extensions ``extensions`` (B, n, p), m, at the samples; ``iterations``: the most
    fixed-point iterations any step needed."""

    outputs: dict
    forces: np.ndarray
    extensions: np.ndarray
    iterations: int


def jenkins_time_response(asm: Assembled, pad_displacements, fs: float, elements: Sequence[JenkinsElement],
                          outputs: Sequence[str], kind: str = "acceleration", tol_n: float = 1e-4,
                          max_iterations: int = 100) -> FrictionResponse:
    """Response of ``asm`` with Jenkins friction elements to sampled pad displacement histories.

    ``pad_displacements``: (n, m) or a batch (B, n, m) in m (columns in the order of
    ``asm.inputs``), sampled at ``fs`` (Hz), which is also the integration step ``1 / fs``: pass
    a fine rate (1 kHz for a rig's 0-20 Hz).  Between samples the pads follow the not-a-knot
    cubic spline through them (as :func:`time_response` with ``hold='cubic'``; at 1 kHz its
    error is below 1e-6 up to 15 Hz).  Every run starts at rest, in static equilibrium with
    its first sample, with the elements unstressed.  ``outputs``: names in ``asm.outputs``;
    ``kind``: 'displacement', 'velocity' or 'acceleration' (SI units).  ``tol_n``: convergence
    of the per-step force iteration (N).  Returns a :class:`FrictionResponse`; with every slip
    force zero it is the linear :func:`time_response`.  Raises ``RuntimeError`` if a step's
    iteration does not converge.
    """
    u = np.asarray(pad_displacements, dtype=float)
    single = u.ndim == 2
    if single:
        u = u[None]
    m = len(asm.inputs)
    if u.ndim != 3 or u.shape[2] != m or u.shape[1] < 4:
        raise ValueError(f"pad displacements must be (n, {m}) or (B, n, {m}) with n >= 4, "
                         f"got shape {np.shape(pad_displacements)}")
    if not np.all(np.isfinite(u)):
        raise ValueError("pad displacements contain NaN or infinite values")
    B, n, _ = u.shape
    res = _integrate(asm, _SplinePads(u, 1.0 / float(fs)), B, n, fs, elements, outputs, kind, tol_n, max_iterations)
    return _unbatch(res) if single else res


class _SplinePads:
    """The pads' terms for :func:`_integrate` from samples (B, n, m): on each step the not-a-knot
    cubic spline through them, and at each sample the spline's value, slope and curvature."""

    def __init__(self, u: np.ndarray, h: float):
        n = u.shape[1]
        self.u_t = u.transpose(1, 0, 2)               # (n, B, m)
        c = CubicSpline(np.arange(n) * h, self.u_t, axis=0).c   # (4, n-1, B, m): c0 tau^3 + c1 tau^2 + c2 tau + c3
        self.c = c
        self.d1 = np.concatenate([c[2], c[2][-1:] + 2 * c[1][-1:] * h + 3 * c[0][-1:] * h * h])
        self.d2 = np.concatenate([2 * c[1], 2 * c[1][-1:] + 6 * c[0][-1:] * h])

    def steps(self, j0: int, j1: int) -> np.ndarray:
        """(j1 - j0, B, 4m): the pads' value and first three derivatives at the start of steps j0..j1-1,
        the cubic they follow over each step."""
        c = self.c
        return np.concatenate([c[3][j0:j1], c[2][j0:j1], 2 * c[1][j0:j1], 6 * c[0][j0:j1]], axis=2)

    def samples(self, rows: slice) -> tuple:
        """The pads' displacement, velocity and acceleration (each (len, B, m)) at the samples ``rows``."""
        return self.u_t[rows], self.d1[rows], self.d2[rows]


class _SinePads:
    """The pads' terms for :func:`_integrate` for steady sines faded in: run ``b`` drives the pads with
    ``env(t) Re(P[b] exp(i w[b] t))``, ``env`` a raised cosine over ``ramp_s`` then 1.  Known in closed
    form, so on each step the pads follow the cubic Hermite interpolant of their exact values and slopes
    at its ends (error ``h^4 max|d4u/dt4| / 384``: 7e-7 of the amplitude at 20 Hz and 1 kHz, below the
    spline's through the samples), and at each sample their exact velocity and acceleration; the
    samples are computed a block at a time, never all held."""

    def __init__(self, P: np.ndarray, w: np.ndarray, h: float, ramp_s: float):
        self.P, self.w, self.h, self.ramp = P, w, h, ramp_s

    def _derivatives(self, j0: int, j1: int, order: int) -> list:
        """[u, u', .., u^(order)] (each (j1 - j0, B, m), order <= 2) at samples j0..j1-1 (Leibniz on
        env x sine)."""
        t = np.arange(j0, j1) * self.h
        e = np.exp(1j * self.w[None, :] * t[:, None])[:, :, None] * self.P[None]      # (n, B, m)
        sines = [np.real(e * (1j * self.w[None, :, None]) ** q) for q in range(order + 1)]
        a = math.pi / self.ramp
        on = t < self.ramp
        x = a * np.minimum(t, self.ramp)
        env = [np.where(on, 0.5 * (1 - np.cos(x)), 1.0), np.where(on, 0.5 * a * np.sin(x), 0.0),
               np.where(on, 0.5 * a * a * np.cos(x), 0.0)][:order + 1]
        binom = ((1,), (1, 1), (1, 2, 1))
        return [sum(binom[q][i] * env[i][:, None, None] * sines[q - i] for i in range(q + 1)) for q in range(order + 1)]

    def steps(self, j0: int, j1: int) -> np.ndarray:
        u, v = self._derivatives(j0, j1 + 1, 1)
        u0, u1, v0, v1 = u[:-1], u[1:], v[:-1], v[1:]
        h = self.h
        c1 = (3 * (u1 - u0) / h - 2 * v0 - v1) / h       # the Hermite cubic u0 + v0 tau + c1 tau^2 + c0 tau^3
        c0 = (v0 + v1 - 2 * (u1 - u0) / h) / (h * h)
        return np.concatenate([u0, v0, 2 * c1, 6 * c0], axis=2)

    def samples(self, rows: slice) -> tuple:
        return tuple(self._derivatives(rows.start, rows.stop, 2))


def _integrate(asm: Assembled, pads, B: int, n: int, fs: float, elements: Sequence[JenkinsElement],
               outputs: Sequence[str], kind: str, tol_n: float, max_iterations: int) -> FrictionResponse:
    """The integration of :func:`jenkins_time_response` (see the module doc) for ``B`` runs of ``n``
    samples, the pads' terms from ``pads`` (:class:`_SplinePads` or :class:`_SinePads`)."""
    names = list(outputs)
    m = len(asm.inputs)
    p = len(elements)
    G = element_gradients(asm, elements)
    F = np.array([float(e.slip_force_n) for e in elements])
    k = np.array([float(e.stiffness_n_per_m) if e.slip_force_n > 0 else 0.0 for e in elements])
    h = 1.0 / float(fs)

    # One state space for the pads and the element forces (-G^T f) as inputs: the pads on a cubic
    # over each step (its value and derivatives at the step's start), the forces on a linear hold.
    zero_f = np.zeros(p)
    both = {o: replace(om, nu0=np.concatenate([om.nu0, zero_f]), nu1=np.concatenate([om.nu1, zero_f]))
            for o, om in asm.outputs.items() if o in names}
    asm_c = replace(asm, B_k=np.hstack([asm.B_k, -G.T]), B_c=np.hstack([asm.B_c, np.zeros((asm.n, p))]),
                    inputs=tuple(asm.inputs) + tuple(e.name for e in elements), outputs=both)
    osys = _output_system(asm_c, names, kind)
    if np.any(osys["Dv"][:, m:]) or np.any(osys["Dw"][:, m:]):
        raise ValueError(f"outputs {names} of {asm.name!r} depend on the rate of the friction forces "
                         "(a massless junction on an element); not supported")
    ss = _state_space(asm_c)
    Ne, N = osys["Ne"], ss["N"]
    Ex = np.zeros((p, Ne))
    Ex[:, :N] = G @ ss["PX"]
    Phi, Gj = _discretise(osys["A"], osys["Bu"], osys["Bv"], h, 3)
    Gpad = np.vstack([g[:, :m].T for g in Gj])       # (4m, Ne): the pads' u and 3 derivatives at a step's start
    G0, G1 = Gj[0][:, m:], Gj[1][:, m:]
    T0T, T1T = (G0 - G1 / h).T, (G1 / h).T           # s1 = Phi s0 + pads + T0 f0 + T1 f1
    PhiT, ExT, CyT = Phi.T, Ex.T, osys["Cy"].T
    W = Ex @ (G1 / h)                                 # e1 = e_pred + W f1
    WT = W.T
    kW = (k[:, None] * W).T                           # (f @ kW)[i] = k_i (W f)_i
    DuT, DvT, DwT, DfT = (osys["Du"][:, :m].T, osys["Dv"][:, :m].T, osys["Dw"][:, :m].T,
                          osys["Du"][:, m:].T)

    s = np.zeros((B, Ne))
    u0 = pads.samples(slice(0, 1))[0][0]              # (B, m)
    if np.any(u0):                                    # static equilibrium with the first sample
        s = np.linalg.lstsq(osys["A"], -(osys["Bu"][:, :m] @ u0.T), rcond=None)[0].T
    Y = np.empty((n, B, len(names)))
    Fo = np.zeros((n, B, p))
    E = np.zeros((n, B, p))
    f = np.zeros((B, p))
    E[0] = s @ ExT
    lo, hi = -F, F
    friction = bool(np.any(F > 0))
    worst = 0
    block = np.empty((BLOCK + 1, B, Ne))
    block[0] = s
    start = 0
    for j0 in range(0, n - 1, BLOCK):
        j1 = min(j0 + BLOCK, n - 1)
        drive = pads.steps(j0, j1) @ Gpad             # the pads' share of the steps j -> j + 1, (steps, B, Ne)
        for j in range(j0, j1):
            pred = s @ PhiT + drive[j - j0]
            if friction:
                pred += f @ T0T
                e_pred = pred @ ExT
                base = f + k * (e_pred - E[j])
                f1 = np.minimum(np.maximum(base + f @ kW, lo), hi)
                for it in range(1, max_iterations + 1):
                    f2 = np.minimum(np.maximum(base + f1 @ kW, lo), hi)
                    change = np.abs(f2 - f1).max()
                    f1 = f2
                    if change <= tol_n:
                        break
                else:
                    raise RuntimeError(f"{asm.name}: friction force iteration did not converge at "
                                       f"t = {(j + 1) * h:.4f} s (change {change:.3g} N)")
                worst = max(worst, it)
                s = pred + f1 @ T1T
                E[j + 1] = e_pred + f1 @ WT
                f = f1
                Fo[j + 1] = f
            else:
                s = pred
                E[j + 1] = s @ ExT
            block[j + 1 - start] = s
        # outputs of the samples start .. j1 from their states and the inputs there
        rows = slice(start, j1 + 1)
        uu, vv, aa = pads.samples(rows)
        Y[rows] = block[:j1 + 1 - start] @ CyT + uu @ DuT + vv @ DvT + aa @ DwT + Fo[rows] @ DfT
        block[0] = s
        start = j1
    # transposed views, not copies: copying these (n, B, p) arrays took a fifth of a sine batch's time
    out = {o: Y[:, :, i].T for i, o in enumerate(names)}
    return FrictionResponse(out, Fo.transpose(1, 0, 2), E.transpose(1, 0, 2), worst)


def jenkins_sine_response(asm: Assembled, elements: Sequence[JenkinsElement], patterns, f_hz, outputs: Sequence[str],
                          fs: float = 1000.0, ramp_s: float = 1.0, settle_s: float = 3.0,
                          window_s: float = 2.0) -> dict:
    """First harmonics of ``outputs`` (displacement, m) under steady sine inputs, with Jenkins friction.

    Run ``b`` drives the pads with ``Re(patterns[b] exp(i 2 pi f_hz[b] t))`` (``patterns`` (B, m)
    complex, m; ``f_hz`` (B,) Hz) faded in over ``ramp_s`` (raised cosine), all runs in one batch
    integrated as :func:`jenkins_time_response` does at the step ``1 / fs``, the pads' motion taken
    in closed form rather than from samples.  After the ramp and ``settle_s`` the
    fundamental of each output is taken by least squares over the last ``max(window_s, 2 periods)``
    against an offset and harmonics 1, 3, 5, 7 (a friction loop is odd: its even harmonics
    vanish), which needs no whole number of samples per period.  Returns name -> (B,) complex
    amplitudes ``Y`` with ``y(t) ~ Re(Y exp(i w t))``: what a rig's H1 reads at the drive frequency.
    """
    P = np.asarray(patterns, dtype=complex)
    f = np.asarray(f_hz, dtype=float)
    if P.ndim != 2 or P.shape != (f.size, len(asm.inputs)):
        raise ValueError(f"patterns must be (B, {len(asm.inputs)}) with one frequency each, got {P.shape}, {f.shape}")
    windows = np.maximum(window_s, 2.0 / f)
    n = int(round((ramp_s + settle_s + windows.max()) * fs)) + 1
    t = np.arange(n) / fs
    pads = _SinePads(P, 2 * np.pi * f, 1.0 / fs, ramp_s)
    res = _integrate(asm, pads, f.size, n, fs, elements, outputs, "displacement", 1e-4, 100)
    out = {o: np.empty(f.size, dtype=complex) for o in outputs}
    # one least-squares design per distinct frequency, every run at it and every output solved together
    for fb in np.unique(f):
        runs = np.flatnonzero(f == fb)
        m = t >= t[-1] - max(window_s, 2.0 / fb)
        w = 2 * np.pi * fb * t[m]
        A = np.column_stack([np.ones(w.size)] + [g(h * w) for h in (1, 3, 5, 7) for g in (np.cos, np.sin)])
        rhs = np.stack([res.outputs[o][b, m] for b in runs for o in outputs], axis=1)
        coef = np.linalg.lstsq(A, rhs, rcond=None)[0].reshape(A.shape[1], runs.size, len(outputs))
        for i, o in enumerate(outputs):
            out[o][runs] = coef[1, :, i] - 1j * coef[2, :, i]   # c cos + s sin = Re((c - i s) exp(i w t))
    return out


def _unbatch(res: FrictionResponse) -> FrictionResponse:
    return FrictionResponse({o: v[0] for o, v in res.outputs.items()}, res.forces[0], res.extensions[0],
                            res.iterations)
