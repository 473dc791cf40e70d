"""Time-domain sine runs of the reference car with Coulomb friction in the struts.

Friction law
------------
Each strut carries a Coulomb force of magnitude ``F`` (N) against its extension rate ``v``
(m/s), regularised as ``-F tanh(v / v0)`` with ``v0 = 0.05 mm/s`` (:data:`FRICTION_V0`).  It acts
in parallel with the strut's damper, so its generalised force is ``g (-F tanh(g.q' / v0))``,
``g`` the strut's extension gradient.  Cars with a massless DOF (the top-mount variants) are not
integrated: there the friction would act on the rate of a massless node, an implicit constraint
this integrator does not take, so the top-mount class is never paired with friction.

The regularisation is numerics, not physics: while a strut "sticks" the law lets it creep as a
damper of ``F / v0`` in parallel with its own, and ``v0`` must be small enough for that creep not
to show.  Measured (ballast, 219 / 82 N front / rear, 0.5-20 Hz, against ``v0`` = 0.01 mm/s at a
quarter of the step): with ``v0`` = 1 mm/s (this module's first value) the body's heave in pitch
runs at 20 mm/s was 16 % off the Coulomb limit (0.157 in ln), and 2.7 % in heave runs; at 0.1 mm/s,
2.0 % and 0.3 %; at 0.05 mm/s with the 0.5 ms step, 0.9 % and 0.14 % (and 0.5 %, 0.1 % at 80 mm/s).
At 1 mm/s the creep's extra dissipation was a form the workflow's Jenkins friction (an elastic
stick) cannot take, and a small tyre damper or damping drift took it instead (bench draw 32 of
seed 2026: the truth's set left chi2 1,961 for 1,680 points, 1,638 at 0.1 mm/s).

Integrator
----------
First-order form ``y = (q, q')``, ``y' = A y + b(t) + G_f phi(v)``, ``v = G_v^T y`` (the four
strut rates).  Trapezoidal rule (for the linear part the same as Newmark's average-acceleration
method: A-stable, second order, no numerical damping) with a fixed step ``h`` (0.5 ms; at 1 ms
the sharper law's stick-slip switch cost 3 % in pitch runs at 80 mm/s):
``y1 = P y0 + (h/2) S (b0 + b1) + (h/2) S G_f (phi0 + phi1)``, ``S = (I - h A/2)^-1``,
``P = S (I + h A/2)``.  The implicit friction ``phi1`` enters only through the four strut rates,
so each step solves ``v1 = v_pred + W phi(v1)``, ``W = G_v^T (h/2) S G_f`` (4 x 4), by Newton's
method with the diagonal of the Jacobian (the struts' coupling through the body over one step is
a few per cent of their own terms, so the iteration contracts fast): one update from the linearly
extrapolated rate, then updates of the rows whose residual exceeds 1e-3 v0 (the
friction force is then right to 1e-3 F).  An iterate that would cross v = 0 is set to 0 (from
there Newton converges monotonically on this monotone residual with its one inflection at 0).
All runs of a batch (modes, levels, frequencies) advance together as rows of one array.

Prewarping: for a linear system the trapezoidal rule is the bilinear transform, so its steady
state under a sampled sine of frequency ``wd`` is the continuous response at
``w = (2/h) tan(wd h / 2)``.  Each run is driven at ``wd = (2/h) arctan(w h / 2)`` (and the pad
rate that drives the tyre dampers uses ``w`` in place of ``wd``), which makes the linear part's
steady state exact at the nominal ``w``; the friction part keeps the rule's second-order error
(measured on the body's heave, human occupant, 120 N per strut, 40 mm/s, heave and pitch runs over
0.5-20 Hz: quartering h changes it by < 0.2 %, halving v0 by < 0.14 %).

Signal processing
-----------------
Input of each run: ``u = a p r(t) sin(wd t)`` (pattern ``p``, amplitude ``a`` m) with a
raised-cosine fade-in ``r`` over ``ramp_s`` (1 s); then a settling time (at least ``settle_s``,
3 s, and 5 time constants of the slowest mode of the linear car); then a window of an integer
number of periods (at least 2 and at least ``window_s``, 2 s) ending at the common last step.
The complex amplitude of harmonic ``m`` of every DOF and of the input is
``(2 / T_w) int y(t) exp(-i m wd t) dt`` over the window (trapezoidal quadrature; the window's
partial first step interpolated linearly), so a steady ``Re(Y exp(i wd t))`` gives ``Y``: the
convention of the frequency response.

Cost (2-core machine): a set of runs over 0.5-20 Hz takes 16,000 steps; a friction table took
3.4 s for 160 runs (four modes, one level) and 6.3 s for 480 (four modes, three levels).  Tables
without friction come from the frequency response (:mod:`.tables`), not from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .car import Model

FRICTION_V0 = 5e-5      # m/s, tanh regularisation velocity of the Coulomb friction (see the module doc)
STEP_S = 5e-4           # s, integration step
NEWTON_TOL = 1e-3 * FRICTION_V0   # m/s, residual of the strut rates
NEWTON_MAX = 50
BLOCK = 256             # steps per block of the Fourier accumulation


@dataclass(frozen=True)
class SineRuns:
    """Harmonic amplitudes of a batch of B sine runs.

    ``X`` (B, n, H): complex amplitude (m or rad) of each DOF at each harmonic of ``harmonics``;
    ``U`` (B, 4, H): the pads' (m).  ``step_s``, ``duration_s``, ``steps``: integration step
    (s), length (s) and number of steps; ``newton_iterations``: Newton updates summed over runs.
    """

    X: np.ndarray
    U: np.ndarray
    harmonics: tuple[int, ...]
    step_s: float
    duration_s: float
    steps: int
    newton_iterations: int

    def at(self, harmonic: int) -> tuple[np.ndarray, np.ndarray]:
        """(X (B, n), U (B, 4)) at one harmonic."""
        i = self.harmonics.index(harmonic)
        return self.X[:, :, i], self.U[:, :, i]


def _state_matrix(model: Model) -> np.ndarray:
    if model.massless.any():
        raise ValueError("time-domain runs need a mass on every DOF (the top-mount variants have a "
                         "massless strut node); use the frequency response")
    n = model.n
    Minv = np.linalg.inv(model.M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ model.K
    A[n:, n:] = -Minv @ model.C
    return A


def slowest_time_constant(model: Model) -> float:
    """1 / (smallest decay rate) of the linear car's free vibration, s (friction ignored)."""
    decay = -np.linalg.eigvals(_state_matrix(model)).real
    return float(1.0 / decay[decay > 1e-9].min())


def sine_runs(model: Model, patterns, f_hz, amplitude_m, harmonics: Sequence[int] = (1,),
              ramp_s: float = 1.0, settle_s: float = 3.0, window_s: float = 2.0,
              step_s: float = STEP_S, v0: float = FRICTION_V0) -> SineRuns:
    """Integrate a batch of B sine runs and return their harmonic amplitudes.

    ``patterns`` (B, 4): pad pattern of each run (displacement per pad per unit amplitude);
    ``f_hz`` (B,): frequency (Hz); ``amplitude_m`` (B,) or scalar: amplitude (m) scaling the
    pattern.  Friction forces come from ``model.friction_n`` (N per strut); ``v0`` (m/s) is
    the regularisation velocity; times in s.
    """
    patterns = np.atleast_2d(np.asarray(patterns, dtype=float))
    f = np.asarray(f_hz, dtype=float).reshape(-1)
    amp = np.broadcast_to(np.asarray(amplitude_m, dtype=float), f.shape)
    harmonics = tuple(int(m) for m in harmonics)
    n, B, h = model.n, f.size, float(step_s)
    A = _state_matrix(model)
    Minv = np.linalg.inv(model.M)
    I = np.eye(2 * n)
    S = np.linalg.inv(I - (h / 2) * A)
    PT = (S @ (I + (h / 2) * A)).T
    w = 2 * np.pi * f
    wd = (2 / h) * np.arctan(w * h / 2)
    drive = np.zeros((B, 2 * n))
    rate = np.zeros((B, 2 * n))
    drive[:, n:] = (patterns @ (Minv @ model.Bk).T) * amp[:, None]
    rate[:, n:] = (patterns @ (Minv @ model.Bc).T) * amp[:, None]
    SK, SC = (h / 2) * drive @ S.T, (h / 2) * rate @ S.T

    F = model.friction_n
    nonlinear = bool(np.any(F > 0))
    if nonlinear:
        Gv = np.zeros((2 * n, 4))
        Gf = np.zeros((2 * n, 4))
        Gv[n:] = model.strut_extension.T
        Gf[n:] = Minv @ model.strut_extension.T
        SGT = ((h / 2) * S @ Gf).T          # (4, 2n)
        W = Gv.T @ SGT.T                    # (4, 4)
        FW = F[:, None] * W.T               # R = v - v_pred + tanh(v / v0) @ FW
        slope = np.diag(W) * F / v0         # diagonal of the Jacobian is 1 + slope sech^2

    periods = np.maximum(2, np.ceil(window_s * wd / (2 * np.pi) - 1e-9))
    T_w = periods * 2 * np.pi / wd
    settle = max(settle_s, 5.0 * slowest_time_constant(model))
    steps = int(math.ceil((ramp_s + settle + T_w.max()) / h))
    t_start = steps * h - T_w
    first = np.ceil(t_start / h - 1e-12).astype(int)   # first sample inside the window
    delta = first * h - t_start                          # length of the partial step, [0, h)
    alpha = 1.0 - delta / h
    begin = int(first.min()) - 1
    m = np.asarray(harmonics, dtype=float)

    acc = np.zeros((B, n, len(harmonics)), dtype=complex)
    accS = np.zeros((B, len(harmonics)), dtype=complex)
    buf = np.empty((BLOCK, B, n))
    y = np.zeros((B, 2 * n))
    s0 = sd0 = np.zeros(B)
    th = np.zeros((B, 4))
    v = v_old = np.zeros((B, 4))
    iterations = 0
    for k0 in range(1, steps + 1, BLOCK):
        ks = np.arange(k0, min(k0 + BLOCK, steps + 1))
        t = ks * h
        ramp = np.where(t < ramp_s, 0.5 * (1 - np.cos(np.pi * np.minimum(t, ramp_s) / ramp_s)), 1.0)
        dramp = np.where(t < ramp_s, 0.5 * np.pi / ramp_s * np.sin(np.pi * np.minimum(t, ramp_s) / ramp_s), 0.0)
        phase = np.outer(t, wd)
        sn = np.sin(phase)
        sig = ramp[:, None] * sn                                          # (K, B)
        dsig = dramp[:, None] * sn + ramp[:, None] * w[None] * np.cos(phase)
        for j in range(ks.size):
            s1, sd1 = sig[j], dsig[j]
            y_lin = y @ PT + (s0 + s1)[:, None] * SK + (sd0 + sd1)[:, None] * SC
            if nonlinear:
                y_lin -= (F * th) @ SGT
                v_pred = y_lin @ Gv
                v_ext, v_old = 2 * v - v_old, v
                th = np.tanh(v_ext / v0)
                v = _newton_update(v_ext, th, v_ext - v_pred + th @ FW, slope)
                iterations += B
                th = np.tanh(v / v0)
                R = v - v_pred + th @ FW
                active = np.flatnonzero(np.abs(R).max(axis=1) >= NEWTON_TOL)
                for _ in range(NEWTON_MAX):
                    if active.size == 0:
                        break
                    va = _newton_update(v[active], th[active], R[active], slope)
                    tha = np.tanh(va / v0)
                    Ra = va - v_pred[active] + tha @ FW
                    v[active], th[active], R[active] = va, tha, Ra
                    iterations += active.size
                    active = active[np.abs(Ra).max(axis=1) >= NEWTON_TOL]
                else:
                    raise RuntimeError(f"friction Newton iteration did not converge at t = {t[j]:.4f} s")
                y = y_lin - (F * th) @ SGT
            else:
                y = y_lin
            s0, sd0 = s1, sd1
            buf[j] = y[:, :n]
        if ks[-1] < begin:
            continue
        K = ks[:, None]
        wk = np.where(K > first, h, 0.0)
        wk = np.where(K == first, h / 2 + delta / 2 * (1 + alpha), wk)
        wk = np.where(K == first - 1, delta / 2 * (1 - alpha), wk)
        wk[K[:, 0] == steps] = h / 2
        we = wk[:, :, None] * np.exp(-1j * phase[:, :, None] * m)          # (K, B, H)
        Y = buf[:ks.size].transpose(1, 2, 0)                                # (B, n, K)
        WE = we.transpose(1, 0, 2)                                          # (B, K, H)
        acc += Y @ WE.real + 1j * (Y @ WE.imag)
        accS += np.einsum("kb,kbh->bh", sig, we)
    scale = 2.0 / T_w
    X = acc * scale[:, None, None]
    U = (accS * scale[:, None])[:, None, :] * (patterns * amp[:, None])[:, :, None]
    return SineRuns(X, U, harmonics, h, steps * h, steps, iterations)


def _newton_update(v: np.ndarray, th: np.ndarray, R: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """One Newton update of the strut rates v (rows, 4) with the Jacobian's diagonal
    ``1 + slope (1 - th^2)``; a component that would cross 0 stops at 0."""
    v_new = v - R / (1 + slope * (1 - th * th))
    v_new[v * v_new < 0] = 0.0
    return v_new


def describing_function_response(model: Model, f_hz, pattern, amplitude_m,
                                 iterations: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, U, s) per unit amplitude, each strut's friction replaced by an equivalent viscous damper.

    First-harmonic (describing-function) approximation ``c_eq = 4 F / (pi V)`` for a strut rate
    amplitude ``V`` (m/s), capped at the regularised law's slope ``F / v0``; fixed-point
    iteration on the geometric mean of successive values.  Only used to judge whether a drawn
    friction is visible (:mod:`.variants`); measured tables come from :func:`sine_runs`.
    ``pattern`` (4,) is scaled by ``amplitude_m`` (m, scalar or one per frequency); frequencies
    ``f_hz`` in Hz.
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    s = 2j * np.pi * f
    amp = np.broadcast_to(np.asarray(amplitude_m, dtype=float), f.shape)
    u = np.outer(amp, np.asarray(pattern, dtype=float))       # (F, 4)
    G, F = model.strut_extension, model.friction_n
    cap = F / FRICTION_V0
    base = model.K[None] + (s * s)[:, None, None] * model.M[None]
    rhs = u @ model.Bk.T + s[:, None] * (u @ model.Bc.T)
    c_eq = np.zeros((f.size, 4))
    for i in range(iterations):
        C = model.C[None] + np.einsum("fi,ij,ik->fjk", c_eq, G, G)
        X = np.linalg.solve(base + s[:, None, None] * C, rhs[..., None])[..., 0]
        V = np.abs(s[:, None] * (X @ G.T))
        new = np.minimum(cap, 4 * F / (np.pi * np.maximum(V, 1e-300)))
        c_eq = new if i == 0 else np.sqrt(c_eq * new)
    return X / amp[:, None], u / amp[:, None], s
