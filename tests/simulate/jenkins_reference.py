"""Independent reference integrator: a linear multi-DOF system with Jenkins friction elements.

Only numpy and scipy; nothing from ``pipeline`` (this module is the test truth the production integrator is
checked against, so it shares no code or idea-by-copy with it).

The system
----------
    M x'' + C x' + K x = Bk u(t) + Bc u'(t) - G^T f(t)

M, C, K are (n, n) (M symmetric positive definite), Bk, Bc are (n, m), u(t) and u'(t) are the m input
displacements (m) and their rates, G is (p, n): the extensions of the p elements are e = G x (m), and f (p,)
are the element forces (N, tension positive).

Element i is a Jenkins element: a spring k_i in series with a Coulomb slider of limit F_i,

    f_i = k_i (e_i - s_i),   |f_i| <= F_i,
    s_i' = 0                           while |f_i| < F_i   (stick),
    s_i' = e_i', sign(s_i') = sign(f_i)  while |f_i| = F_i   (slip),

with s_i the slider's slip. F_i = 0 means no element (f_i = 0); F_i = inf means a slider that never slips
(a plain spring k_i). Initial state: x = x' = 0, s = 0.

Method (default, ``law="exact"``): event-driven, exact stick/slip switching
-------------------------------------------------------------------------
There is no regularisation. The element is massless, so its force is a function of the state and each element
is in exactly one of three modes, in each of which the equations of motion are a *linear* ODE:

* stick:  f_i = k_i (G_i x - s_i), s_i' = 0;
* slip with sign sigma_i = +-1:  f_i = sigma_i F_i (a constant force), s_i' = G_i x';
* free (F_i = 0):  f_i = 0.

The state y = [x, x', s] is integrated with ``scipy.integrate.solve_ivp`` (default 'DOP853', an explicit
8th-order Runge-Kutta with 7th-order dense output; 'Radau' with the analytic, mode-wise constant Jacobian is
available for stiff systems) between switching events, located by solve_ivp's root finder on the dense output:

* stick -> slip when f_i reaches +-F_i (event f_i -+ F_i crossing zero outwards);
* slip -> stick when the extension rate e_i' = G_i x' crosses zero against the slip direction (after that
  the spring unloads, |f_i| < F_i: in a Jenkins element with a massless slider there is no chatter).

At each event the state is re-integrated from the last accepted step onto the event time (so that a restart
uses a step end, not an interpolant: a precaution for Radau's low-order dense output; with DOP853 it changes
the results by ~1 % of their error), the slip is reset so that f_i = +-F_i exactly (which keeps f
continuous and |f_i| <= F_i up to round-off), and every element is re-checked for consistency (several may
switch at the same instant). Between events the Jenkins law is satisfied exactly; the only errors are the ODE
solver's (controlled by rtol/atol) and the event times' (root finding to ~4 eps on the interpolant).

Cross-check (``law="viscoplastic"``): a regularised slider
---------------------------------------------------------
    s_i' = max(|f_i| - F_i, 0) sign(f_i) / eta

(a Perzyna / Bingham viscoplastic slider of viscosity eta, N s/m) integrated by 'Radau' with the analytic
Jacobian. While sliding at rate s' the force exceeds the limit by eta |s'| (so |f| <= F + eta max|e'|), and
the slider relaxes onto the yield surface with the time constant eta / k_i; as eta -> 0 the overshoot and the
relaxation lag vanish linearly in eta and the solution tends to the Jenkins (rate-independent, perfectly
plastic) one. It is a second, independent algorithm for the same truth: the tests check that it converges to
the event-driven solution.

Measured convergence and timing
-------------------------------
System: the tests' ``car_system`` (12 DOFs: body heave/pitch/roll, four unsprung masses, engine heave/pitch,
seat, subframe, steering column; modes 1.1-23 Hz with the sliders free, 2.4-29 Hz stuck), four elements
F = 100, 110, 90, 120 N with k = 1e5, 3e5, 1e6, 5e5 N/m, four pad inputs (tyres) ramped into sines of
1.3, 2.1, 2.8, 1.0 Hz at 13, 10, 8, 5 mm; 10 s, 5001 output times; max |x| 15 mm, max |acc| 4.7 m/s^2;
336 stick/slip switches. Differences (max over all DOFs/elements and times) to a run at rtol = 1e-11,
atol = 1e-15; time on an otherwise idle 2-core Xeon at 2.6 GHz (one core used):

    law / solver            rtol    wall   |dx| (m)   |dv| (m/s)  |dacc| (m/s^2)  |df| (N)   max(|f|-F) (N)
    exact, DOP853           1e-6    0.9 s  7.3e-8     1.3e-5      1.0e-3          7.9e-3     0
    exact, DOP853 (default) 1e-7    1.1 s  7.0e-9     8.8e-7      1.1e-4          8.0e-4     0
    exact, DOP853           1e-8    1.2 s  6.2e-10    1.2e-7      1.1e-5          1.3e-4     0
    exact, DOP853           1e-9    1.6 s  6.6e-11    1.4e-8      8.8e-7          3.6e-5     0
    exact, Radau            1e-7    4.9 s  2.0e-10    1.5e-8      4.2e-6          1.4e-4     0
    viscoplastic eta = 1    1e-8    16 s   5.5e-6     7.1e-5      8.4e-3          0.35       0.24
    viscoplastic eta = 0.1  1e-8    25 s   5.5e-7     7.1e-6      8.4e-4          0.035      0.024
    viscoplastic eta = 0.01 1e-8    24 s   7.3e-7     6.2e-5      1.4e-2          0.57       0.0024
    viscoplastic eta = 0.01 1e-10   56 s   5.5e-8     7.1e-7      8.4e-5          0.0035     0.0024

(eta in N s/m.) The exact law converges linearly in rtol (the error is ~0.07 rtol m in x, ~1e4 rtol N in f)
with the same 336 switches at every tolerance; the viscoplastic law converges to it at first order in eta
(exactly tenfold per decade, once its own tolerance is tight enough: the eta = 0.01, rtol = 1e-8 row is
tolerance-limited), an independent confirmation of the exact solution, and is 15-50 times slower because the
yield kinks and the k/eta relaxation force tiny steps. Hence the exact law is the default; the viscoplastic
one is there as a cross-check (the tests use it on a single DOF).

Limitations: the number of solver restarts is the number of switches (cost grows with frequency x duration x
elements); u and u' should be smooth (a kink costs steps, not accuracy). A tangency (e' touching zero while
sliding, without changing sign) either goes unseen (correctly: the slider keeps sliding) or, if e' dips below
zero numerically, gives a stick phase that ends as soon as f is back on the limit (f is left 1e-12 F inside
the limit on sticking, so that this re-slip event is always detected); a sticking element found beyond its
limit at an output time raises RuntimeError instead of returning a wrong answer.

The tests in ``test_jenkins_reference.py`` check, against analytic truths: the linear frequency response
(all F = 0), the stuck system (F large: K + G^T diag(k) G), the elastic-perfectly-plastic parallelogram of a
single element under a sine extension (dissipation 4 F (a - F/k) per cycle, closed-form harmonics), the
closed-form stick/slip phases of a mass on a spring and an element under a constant force, sliding through
zero-rate tangencies, the play-operator consistency of f with e = G x on the 12-DOF system, its energy balance,
and the convergence of the viscoplastic slider and of the tolerances.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

STICK, FREE = 0, 2  # modes; slip modes are +1 and -1 (the sign of the force)

__all__ = ["integrate"]


def _as2d(a, rows, cols, name):
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return np.zeros((rows, cols))
    a = a.reshape(rows, cols) if a.ndim < 2 else a
    if a.shape != (rows, cols):
        raise ValueError(f"{name} has shape {a.shape}, expected {(rows, cols)}")
    return a


def integrate(M, C, K, Bk, Bc, G, F, k, u, du, t_end, t_eval, rtol=1e-7, atol=None, *,
              law="exact", eta=None, method=None, max_step=np.inf):
    """Integrate ``M x'' + C x' + K x = Bk u + Bc u' - G^T f`` with Jenkins elements from rest.

    Parameters
    ----------
    M, C, K : (n, n) arrays. M symmetric positive definite.
    Bk, Bc : (n, m) arrays (input matrices of u and u').
    G : (p, n) array, element extensions e = G x.
    F : (p,) slider limits (N); 0 = no element, inf = never slips.
    k : (p,) element spring stiffnesses (N/m).
    u, du : callables t -> (m,) arrays, the inputs and their time derivatives.
    t_end : end time (s); the integration runs on [0, t_end].
    t_eval : times (within [0, t_end]) at which results are returned.
    rtol, atol : solver tolerances; atol defaults to rtol * 1e-3 (i.e. relative to 1 mm, 1 mm/s).
    law : "exact" (event-driven stick/slip, default) or "viscoplastic" (regularised slider, needs ``eta``).
    eta : slider viscosity (N s/m) for ``law="viscoplastic"``.
    method : solve_ivp method; default 'DOP853' for "exact", 'Radau' for "viscoplastic".
    max_step : solve_ivp max_step.

    Returns
    -------
    dict with ``t`` (N,), ``x``, ``v``, ``acc`` (N, n) (acc from the equation of motion), ``f``, ``s``, ``e``
    (N, p), ``mode`` (N, p) ints (0 stick, +-1 slip, 2 free; the viscoplastic law reports +-1 where
    |f| > F), ``switches`` (list of (t, element, new mode)), ``nfev`` (right-hand-side calls).
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    n = M.shape[0]
    C = _as2d(C, n, n, "C")
    K = _as2d(K, n, n, "K")
    G = np.atleast_2d(np.asarray(G, dtype=float))
    p = G.shape[0] if G.size else 0
    G = G.reshape(p, n)
    F = np.broadcast_to(np.asarray(F, dtype=float), (p,)).copy()
    k = np.broadcast_to(np.asarray(k, dtype=float), (p,)).copy()
    u0 = np.atleast_1d(np.asarray(u(0.0), dtype=float))
    m = u0.size
    Bk = _as2d(Bk, n, m, "Bk")
    Bc = _as2d(Bc, n, m, "Bc")
    if np.any(F < 0) or np.any(k[F > 0] <= 0):
        raise ValueError("need F >= 0 and k > 0 where F > 0")
    t_eval = np.asarray(t_eval, dtype=float)
    if np.any(np.diff(t_eval) < 0) or t_eval[0] < 0 or t_eval[-1] > t_end:
        raise ValueError("t_eval must be sorted within [0, t_end]")
    if atol is None:
        atol = rtol * 1e-3

    Minv = np.linalg.inv(M)
    MiK, MiC, MiGT = Minv @ K, Minv @ C, Minv @ G.T
    MiBk, MiBc = Minv @ Bk, Minv @ Bc
    free = F == 0
    active = ~free
    ix, iv, is_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + p)

    def forcing(t):
        return MiBk @ np.asarray(u(t), dtype=float) + MiBc @ np.asarray(du(t), dtype=float)

    out = {key: np.empty((t_eval.size, w)) for key, w in (("x", n), ("v", n), ("acc", n), ("f", p),
                                                         ("s", p), ("e", p))}
    out["mode"] = np.empty((t_eval.size, p), dtype=int)

    def record(idx, ts, Y, Fo, modes):
        """Fill result rows ``idx`` from states Y (2n+p, len(idx)) at times ts, forces Fo (p, len(idx))."""
        X, V = Y[ix], Y[iv]
        b = np.stack([forcing(t) for t in ts], axis=1)
        out["x"][idx], out["v"][idx], out["s"][idx], out["f"][idx] = X.T, V.T, Y[is_].T, Fo.T
        out["e"][idx] = (G @ X).T
        out["acc"][idx] = (b - MiK @ X - MiC @ V - MiGT @ Fo).T
        out["mode"][idx] = modes.T

    if law == "viscoplastic":
        if not eta or eta <= 0:
            raise ValueError("law='viscoplastic' needs eta > 0")
        res = _viscoplastic(n, p, G, F, k, active, MiK, MiC, MiGT, forcing, t_end, t_eval, rtol, atol, eta,
                            method or "Radau", max_step, record)
    elif law == "exact":
        res = _exact(n, p, G, F, k, free, MiK, MiC, MiGT, forcing, t_end, t_eval, rtol, atol,
                     method or "DOP853", max_step, record)
    else:
        raise ValueError(f"unknown law {law!r}")
    out.update(res)
    out["t"] = t_eval
    return out


def _exact(n, p, G, F, k, free, MiK, MiC, MiGT, forcing, t_end, t_eval, rtol, atol, method, max_step,
           record):
    ix, iv, is_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + p)
    N = 2 * n + p
    mode = np.where(free, FREE, STICK)
    y = np.zeros(N)
    t = 0.0
    filled = 0  # t_eval[:filled] are done
    switches = []
    nfev = 0
    Ff = np.where(np.isfinite(F), F, 0.0)  # for products with a mode (a never-slipping element never slides)
    tol_f = 1e-9 * np.where(np.isfinite(F), F, 1.0)  # simultaneous-switch tolerance on |f| - F (N)
    stuck_at_zero = 0

    def force(Y, mode):
        """Element forces for states Y (2n+p, N) in the given modes: (p, N)."""
        st = (mode == STICK)[:, None]
        sl = ((mode == 1) | (mode == -1))[:, None]
        return np.where(st, k[:, None] * (G @ Y[ix] - Y[is_]), np.where(sl, (mode * Ff)[:, None], 0.0))

    while True:
        st = mode == STICK
        sl = (mode == 1) | (mode == -1)
        kst = np.where(st, k, 0.0)
        fslip = np.where(sl, mode * Ff, 0.0)
        A_xx = MiK + MiGT @ (kst[:, None] * G)   # stick springs act on x ...
        A_xs = MiGT * kst[None, :]                 # ... and on s (with the opposite sign)
        const_f = MiGT @ fslip
        Gsl = G * sl[:, None]                      # s' = G x' on sliding elements

        # the mode's linear ODE  y' = J y + [0, b(t) - const_f, 0]; J is also the exact Jacobian
        J = np.zeros((N, N))
        J[ix, iv] = np.eye(n)
        J[iv, ix] = -A_xx
        J[iv, iv] = -MiC
        J[iv, is_] = A_xs
        J[is_, iv] = Gsl

        def rhs(t, y, J=J, const_f=const_f):
            dy = J @ y
            dy[iv] += forcing(t) - const_f
            return dy

        events, ev_info = [], []
        for i in range(p):
            if mode[i] == STICK and np.isfinite(F[i]):
                for sgn in (1, -1):
                    def ev(t, y, i=i, sgn=sgn):
                        return sgn * k[i] * (G[i] @ y[ix] - y[2 * n + i]) - F[i]
                    ev.terminal, ev.direction = True, 1
                    events.append(ev)
                    ev_info.append((i, sgn))
            elif mode[i] in (1, -1):
                def ev(t, y, i=i):
                    return G[i] @ y[iv]
                ev.terminal, ev.direction = True, -float(mode[i])
                events.append(ev)
                ev_info.append((i, STICK))

        kw = dict(method=method, rtol=rtol, atol=atol, max_step=max_step, dense_output=True)
        if method in ("Radau", "BDF", "LSODA"):
            kw["jac"] = J
        sol = solve_ivp(rhs, (t, t_end), y, events=events or None, **kw)
        nfev += sol.nfev
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at t={t}: {sol.message}")
        t_new = sol.t[-1]
        if sol.status == 1:
            # restart from a step end: integrate the last accepted step's start onto the event time
            t_prev, y_prev = sol.t[-2], sol.y[:, -2]
            if t_new > t_prev:
                kw2 = dict(kw, dense_output=False)
                sol2 = solve_ivp(rhs, (t_prev, t_new), y_prev, **kw2)
                nfev += sol2.nfev
                y_new = sol2.y[:, -1]
            else:
                y_new = y_prev
        else:
            y_new = sol.y[:, -1]

        # results inside this segment [t, t_new]
        hi = np.searchsorted(t_eval, t_new, side="right") if sol.status == 1 else t_eval.size
        if hi > filled:
            idx = np.arange(filled, hi)
            Y = sol.sol(t_eval[idx]) if t_new > t else np.repeat(y[:, None], idx.size, axis=1)
            Fo = force(Y, mode)
            st = mode == STICK
            if np.any(np.abs(Fo[st]) > F[st, None] * (1 + 1e-6)):  # cannot happen unless an event was missed
                raise RuntimeError(f"a sticking element exceeds its limit in [{t}, {t_new}]")
            record(idx, t_eval[idx], Y, Fo, np.repeat(mode[:, None], idx.size, axis=1))
            filled = hi
        if sol.status != 1 or t_new >= t_end:
            break

        stuck_at_zero = stuck_at_zero + 1 if t_new <= t else 0
        if stuck_at_zero > 20:
            raise RuntimeError(f"no progress at t={t}: switching loop")
        t, y = t_new, y_new.copy()

        # switch the element(s) whose event fired ...
        old = mode.copy()
        fired = np.zeros(p, dtype=bool)
        for j, te in enumerate(sol.t_events):
            if te.size:
                i, new = ev_info[j]
                mode[i], fired[i] = new, True
        # ... and any other element that is at a switching point at this same instant (within round-off)
        e, edot = G @ y[ix], G @ y[iv]
        for i in np.flatnonzero(~fired):
            if old[i] == STICK and np.isfinite(F[i]):
                f = k[i] * (e[i] - y[2 * n + i])
                sg = 1 if f > 0 else -1
                if abs(f) >= F[i] - tol_f[i] and sg * edot[i] > 0:
                    mode[i] = sg
            elif old[i] in (1, -1) and old[i] * edot[i] <= 0:
                mode[i] = STICK
        for i in range(p):
            if mode[i] != old[i]:
                switches.append((t, i, int(mode[i])))
            # on the limit: f = sigma F at entering, during (no drift) and leaving a slip. Leaving, put f a
            # hair (1e-12 F) inside the limit, so that the new stick phase's event function starts strictly
            # negative and a re-slip straight away (e' touching zero without changing sign) is detected
            sg = old[i] if old[i] in (1, -1) else (mode[i] if mode[i] in (1, -1) else 0)
            if sg:
                inside = 1e-12 if mode[i] == STICK else 0.0
                y[2 * n + i] = e[i] - sg * (1 - inside) * F[i] / k[i]
    return {"switches": switches, "nfev": nfev}


def _viscoplastic(n, p, G, F, k, active, MiK, MiC, MiGT, forcing, t_end, t_eval, rtol, atol, eta, method,
                  max_step, record):
    ix, iv, is_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + p)
    N = 2 * n + p
    ka = np.where(active, k, 0.0)
    Fa = np.where(active, F, np.inf)
    A_xx = MiK + MiGT @ (ka[:, None] * G)
    A_xs = MiGT * ka[None, :]

    def force(y):
        return ka * (G @ y[ix] - y[is_])

    def rhs(t, y):
        f = force(y)
        dy = np.empty_like(y)
        dy[ix] = y[iv]
        dy[iv] = forcing(t) - A_xx @ y[ix] - MiC @ y[iv] + A_xs @ y[is_]
        dy[is_] = np.maximum(np.abs(f) - Fa, 0.0) * np.sign(f) / eta
        return dy

    J0 = np.zeros((N, N))
    J0[ix, iv] = np.eye(n)
    J0[iv, ix] = -A_xx
    J0[iv, iv] = -MiC
    J0[iv, is_] = A_xs

    def jac(t, y):
        J = J0.copy()
        yl = np.abs(force(y)) > Fa
        for i in np.flatnonzero(yl):
            J[2 * n + i, ix] = ka[i] * G[i] / eta
            J[2 * n + i, 2 * n + i] = -ka[i] / eta
        return J

    kw = dict(method=method, rtol=rtol, atol=atol, max_step=max_step, t_eval=t_eval)
    if method in ("Radau", "BDF", "LSODA"):
        kw["jac"] = jac
    sol = solve_ivp(rhs, (0.0, t_end), np.zeros(N), **kw)
    if not sol.success:
        raise RuntimeError(sol.message)
    Fo = ka[:, None] * (G @ sol.y[ix] - sol.y[is_])
    modes = np.where(~active[:, None], FREE, np.where(np.abs(Fo) > Fa[:, None], np.sign(Fo), STICK))
    record(np.arange(t_eval.size), t_eval, sol.y, Fo, modes.astype(int))
    return {"switches": [], "nfev": sol.nfev}
