"""Tests of the reference Jenkins-element integrator (jenkins_reference.py) against analytic truths.

Truths, all derived here independently of the integrator:

* F = 0: the steady-state response to sines is the linear frequency response (K - w^2 M + i w C) X = (Bk + i w Bc) U;
* F never reached: the linear response with the element springs added, K + G^T diag(k) G;
* one element under a prescribed sine extension: the elastic-perfectly-plastic parallelogram in closed form, its
  dissipation 4 F (a - F/k) per cycle and its Fourier harmonics in closed form;
* a mass on a spring and a Jenkins element under a constant force: the piecewise (stick / slip) closed-form
  trigonometric solution, switch times included;
* an element sliding through zero-rate tangencies and brief turn-backs of its extension: f = F - k (running
  max of e - e);
* a friction-damped oscillator: a nonzero third harmonic, converged in the tolerance, and the regularised
  (viscoplastic) slider converging to it linearly in its viscosity;
* a 12-DOF car with four elements: f is the play (stop) operator of e = G x, |f| <= F, and the energy balance
  input = stored + viscous + friction dissipation closes.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import jenkins_reference as jr  # noqa: E402


# ---------------------------------------------------------------------------------------------------------------
# inputs and systems


def ramp_sines(amp, freq, phase=None, t_ramp=0.5):
    """u_j(t) = g(t) amp_j sin(w_j t + phase_j) with g = sin^2(pi t / (2 t_ramp)) until t_ramp, then 1.

    u(0) = u'(0) = 0 (the integrator starts at rest). Returns (u, du)."""
    amp = np.asarray(amp, float)
    w = 2 * np.pi * np.asarray(freq, float)
    ph = np.zeros_like(amp) if phase is None else np.asarray(phase, float)

    def env(t):
        if t >= t_ramp:
            return 1.0, 0.0
        q = np.pi * t / (2 * t_ramp)
        return np.sin(q) ** 2, np.pi / t_ramp * np.sin(q) * np.cos(q)

    def u(t):
        return env(t)[0] * amp * np.sin(w * t + ph)

    def du(t):
        g, dg = env(t)
        return dg * amp * np.sin(w * t + ph) + g * amp * w * np.cos(w * t + ph)

    return u, du


def chain3():
    """3-DOF chain on a ground input (pad) and a second input on the top mass; two element slots (G rows)."""
    M = np.diag([40.0, 300.0, 80.0])
    k1, k2, k3, kt = 2.5e4, 6.0e4, 2.0e5, 2.0e5
    K = np.array([[kt + k1, -k1, 0.0], [-k1, k1 + k2, -k2], [0.0, -k2, k2 + k3]])
    C = 6.0 * M + 2e-3 * K            # Rayleigh: every mode decays at >= 3 1/s
    Bk = np.array([[kt, 0.0], [0.0, 0.0], [0.0, k3]])
    Bc = np.array([[2e-3 * kt, 0.0], [0.0, 0.0], [0.0, 2e-3 * k3]])
    G = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
    k = np.array([3e5, 1e5])
    return M, C, K, Bk, Bc, G, k


def car_system():
    """12 DOFs: 0 heave, 1 pitch, 2 roll, 3-6 unsprung FL FR RL RR, 7 engine heave, 8 engine pitch, 9 seat,
    10 subframe heave, 11 steering column. Four pad inputs (tyres). Four Jenkins elements: strut seal friction in
    series with the top mount, across each body corner and its wheel. Modes 1.1-23 Hz (elements sliding
    freely) and 2.4-29 Hz (stuck)."""
    n = 12
    M = np.diag([1300.0, 2000.0, 500.0, 40.0, 40.0, 40.0, 40.0, 180.0, 15.0, 80.0, 30.0, 8.0])
    K, C = np.zeros((n, n)), np.zeros((n, n))

    def unit(i):
        r = np.zeros(n)
        r[i] = 1.0
        return r

    def body(xp, yp):  # vertical displacement of the body point (x forward, y left)
        r = np.zeros(n)
        r[:3] = 1.0, -xp, yp
        return r

    def link(a, b, kk, cc):
        d = a - b
        K[:] += kk * np.outer(d, d)
        C[:] += cc * np.outer(d, d)

    corners = [(1.2, 0.78), (1.2, -0.78), (-1.5, 0.78), (-1.5, -0.78)]
    G = np.zeros((4, n))
    for j, (xp, yp) in enumerate(corners):
        link(body(xp, yp), unit(3 + j), (2.4e4, 2.4e4, 2.8e4, 2.8e4)[j], (2.0e3, 2.0e3, 1.8e3, 1.8e3)[j])
        G[j] = body(xp, yp) - unit(3 + j)
    link(unit(7) + 0.3 * unit(8), body(0.9, 0.0), 1.5e5, 1.0e3)
    link(unit(7) - 0.3 * unit(8), body(0.5, 0.0), 1.5e5, 1.0e3)
    link(unit(9), body(-0.2, 0.35), 6.0e4, 4.0e2)
    link(unit(10), body(1.0, 0.3), 3.0e5, 6.0e2)
    link(unit(10), body(1.0, -0.3), 3.0e5, 6.0e2)
    link(unit(11), body(0.6, 0.35), 5.0e4, 30.0)
    link(unit(11), unit(10), 2.0e4, 20.0)
    kt, ct = 2.2e5, 150.0
    Bk, Bc = np.zeros((n, 4)), np.zeros((n, 4))
    for j in range(4):
        K[3 + j, 3 + j] += kt
        C[3 + j, 3 + j] += ct
        Bk[3 + j, j], Bc[3 + j, j] = kt, ct
    F = np.array([100.0, 110.0, 90.0, 120.0])
    k = np.array([1e5, 3e5, 1e6, 5e5])
    return M, C, K, Bk, Bc, G, F, k


CAR_INPUT = dict(amp=[0.013, 0.010, 0.008, 0.005], freq=[1.3, 2.1, 2.8, 1.0], phase=[0.0, 1.0, 2.0, 3.0])


def frf_response(M, C, K, Bk, Bc, amp, freq, phase, t):
    """Steady state of the linear system to u_j = amp_j sin(w_j t + phase_j): x, v, acc at times t."""
    x = np.zeros((t.size, M.shape[0]), dtype=complex)
    v, a = np.zeros_like(x), np.zeros_like(x)
    for j in range(len(amp)):
        w = 2 * np.pi * freq[j]
        U = np.zeros(Bk.shape[1], dtype=complex)
        U[j] = amp[j] * np.exp(1j * phase[j])  # u_j = Im(U e^{iwt})
        X = np.linalg.solve(K - w**2 * M + 1j * w * C, (Bk + 1j * w * Bc) @ U)
        ph = np.exp(1j * w * t)[:, None]
        x += X[None, :] * ph
        v += 1j * w * X[None, :] * ph
        a += -(w**2) * X[None, :] * ph
    return x.imag, v.imag, a.imag


# ---------------------------------------------------------------------------------------------------------------
# linear limits


def test_all_F_zero_is_the_linear_frequency_response():
    M, C, K, Bk, Bc, G, k = chain3()
    amp, freq, phase = [0.010, 0.004], [1.7, 2.9], [0.0, 0.6]
    u, du = ramp_sines(amp, freq, phase)
    t = np.linspace(0.0, 9.0, 9001)
    r = jr.integrate(M, C, K, Bk, Bc, G, [0.0, 0.0], k, u, du, 9.0, t, rtol=1e-9)
    late = t >= 8.0
    x, v, a = frf_response(M, C, K, Bk, Bc, amp, freq, phase, t[late])
    assert np.abs(x).max() > 1e-3  # a real response
    assert np.abs(r["x"][late] - x).max() < 1e-6 * np.abs(x).max()
    assert np.abs(r["v"][late] - v).max() < 1e-6 * np.abs(v).max()
    assert np.abs(r["acc"][late] - a).max() < 1e-6 * np.abs(a).max()
    assert np.all(r["f"] == 0.0) and not r["switches"]


@pytest.mark.parametrize("F", [1e6, np.inf])
def test_never_sliding_is_the_linear_system_with_the_element_springs(F):
    M, C, K, Bk, Bc, G, k = chain3()
    amp, freq, phase = [0.010, 0.004], [1.7, 2.9], [0.0, 0.6]
    u, du = ramp_sines(amp, freq, phase)
    t = np.linspace(0.0, 9.0, 9001)
    r = jr.integrate(M, C, K, Bk, Bc, G, [F, F], k, u, du, 9.0, t, rtol=1e-9)
    late = t >= 8.0
    Ks = K + G.T @ np.diag(k) @ G
    x, v, a = frf_response(M, C, Ks, Bk, Bc, amp, freq, phase, t[late])
    assert np.abs(r["x"][late] - x).max() < 1e-6 * np.abs(x).max()
    assert np.abs(r["acc"][late] - a).max() < 1e-6 * np.abs(a).max()
    # the element forces are the springs' k G x, and differ from the free system's response (the springs matter)
    assert np.abs(r["f"][late] - (x @ G.T) * k).max() < 1e-6 * np.abs(r["f"][late]).max()
    x_free = frf_response(M, C, K, Bk, Bc, amp, freq, phase, t[late])[0]
    assert np.abs(x_free - x).max() > 0.05 * np.abs(x).max()
    assert not r["switches"] and np.all(r["mode"] == 0)


# ---------------------------------------------------------------------------------------------------------------
# one element under a prescribed sine extension: the parallelogram


def parallelogram(theta, a, F, k):
    """Steady force of a Jenkins element under e = a cos(theta) (+ const): closed form, theta = w t."""
    th = np.mod(theta, 2 * np.pi)
    c1 = 1 - 2 * F / (k * a)                       # cos(theta1): the unloading from +F reaches -F
    th1 = np.arccos(c1)
    half = th >= np.pi
    ph = np.where(half, th - np.pi, th)
    f = np.where(ph < th1, F - k * a * (1 - np.cos(ph)), -F)
    return np.where(half, -f, f)


def parallelogram_harmonic(n, a, F, k):
    """Fourier coefficients (A_n, B_n) of parallelogram(): f = sum A_n cos(n theta) + B_n sin(n theta), n odd.

    A_n = 2/pi int_0^pi f cos(n th), B_n = 2/pi int_0^pi f sin(n th) (half-wave symmetry), worked out by hand."""
    ka = k * a
    c1 = 1 - 2 * F / ka
    t1 = np.arccos(c1)
    if n == 1:
        ic = (F - ka) * np.sin(t1) + ka * (t1 / 2 + np.sin(2 * t1) / 4) + F * np.sin(t1)
        is_ = (F - ka) * (1 - c1) + ka * np.sin(t1) ** 2 / 2 - F * (c1 + 1)
    else:
        ic = ((F - ka) * np.sin(n * t1) / n
              + ka / 2 * (np.sin((n - 1) * t1) / (n - 1) + np.sin((n + 1) * t1) / (n + 1))
              + F * np.sin(n * t1) / n)
        is_ = ((F - ka) * (1 - np.cos(n * t1)) / n
               + ka / 2 * ((1 - np.cos((n + 1) * t1)) / (n + 1) + (1 - np.cos((n - 1) * t1)) / (n - 1))
               - F * (np.cos(n * t1) + 1) / n)
    return 2 / np.pi * ic, 2 / np.pi * is_


def test_closed_form_harmonics_match_quadrature_of_the_closed_form_loop():
    # the hand-derived coefficients against a brute-force quadrature of the loop (guards the test's own algebra)
    a, F, k = 0.01, 100.0, 1e5
    th = np.linspace(0, 2 * np.pi, 400001)[:-1]
    f = parallelogram(th, a, F, k)
    for n in (1, 3, 5, 7):
        A, B = parallelogram_harmonic(n, a, F, k)
        assert abs(A - 2 * np.mean(f * np.cos(n * th))) < 1e-3
        assert abs(B - 2 * np.mean(f * np.sin(n * th))) < 1e-3
    # B_1 gives the dissipation: -pi a B_1 = 4 F (a - F/k)
    assert np.isclose(-np.pi * a * parallelogram_harmonic(1, a, F, k)[1], 4 * F * (a - F / k), rtol=1e-12)


@pytest.fixture(scope="module")
def prescribed():
    """A heavy mass (1e12 kg) on no spring, accelerated so that x = e = a (1 - cos w t) to ~1e-10 m whatever f
    is: a single Jenkins element (k = 1e5 N/m, F = 100 N) under a prescribed sine extension."""
    m, a, hz, F, k = 1e12, 0.01, 2.0, 100.0, 1e5
    w = 2 * np.pi * hz
    # m x'' = Bk u with u = a cos(w t) and Bk = m w^2: x'' = a w^2 cos(w t), x(0) = x'(0) = 0
    u = lambda t: np.array([a * np.cos(w * t)])  # noqa: E731
    du = lambda t: np.array([-a * w * np.sin(w * t)])  # noqa: E731
    per = 1 / hz
    t = np.linspace(0, 3 * per, 3 * 4000 + 1)
    r = jr.integrate([[m]], [[0.0]], [[0.0]], [[m * w**2]], [[0.0]], [[1.0]], [F], [k], u, du, t[-1], t,
                     rtol=1e-10, atol=1e-14)
    return dict(r=r, t=t, a=a, w=w, F=F, k=k, per=per)


def test_prescribed_extension_is_a_sine(prescribed):
    P = prescribed
    e = P["r"]["e"][:, 0]
    assert np.abs(e - P["a"] * (1 - np.cos(P["w"] * P["t"]))).max() < 1e-7 * P["a"]


def test_single_element_force_is_the_parallelogram(prescribed):
    P = prescribed
    r, t, a, F, k = P["r"], P["t"], P["a"], P["F"], P["k"]
    f = r["f"][:, 0]
    assert np.abs(f).max() <= F * (1 + 1e-12)
    steady = t >= P["per"] / 2  # after the first maximum of e the loop is periodic
    # e - a = a cos(w t - pi): the closed form's theta is w t - pi
    truth = parallelogram(P["w"] * t[steady] - np.pi, a, F, k)
    assert np.abs(f[steady] - truth).max() < 1e-6 * F
    # first loading from rest: f = k e until e = F/k, then F
    first = t < P["per"] / 2
    assert np.abs(f[first] - np.minimum(k * r["e"][first, 0], F)).max() < 1e-6 * F
    # the switches at the closed-form instants: first slip at k e = F, then sticking at each extremum of e
    # (every half period per/2) and sliding the other way once the spring has unloaded by 2 F
    sw = np.array([s[0] for s in r["switches"] if s[0] < t[-1] - 1e-6])
    w = P["w"]
    truth = [np.arccos(1 - F / (k * a)) / w]
    for j in range(1, 6):
        truth += [j * P["per"] / 2, j * P["per"] / 2 + np.arccos(1 - 2 * F / (k * a)) / w]
    assert sw.size == len(truth)
    assert np.abs(sw - truth).max() < 1e-9
    assert [s[2] for s in r["switches"]][:5] == [1, 0, -1, 0, 1]


def test_single_element_dissipation_per_cycle_is_4F_a_minus_F_over_k(prescribed):
    P = prescribed
    r, t, a, F, k = P["r"], P["t"], P["a"], P["F"], P["k"]
    cyc = (t >= P["per"]) & (t <= 2 * P["per"])
    e, f = r["e"][cyc, 0], r["f"][cyc, 0]
    W = np.trapezoid(f, e)                # loop integral of f de over one steady cycle
    assert W == pytest.approx(4 * F * (a - F / k), rel=1e-5)
    # the same energy is F times the slip travelled in the cycle
    s = r["s"][cyc, 0]
    assert F * np.abs(np.diff(s)).sum() == pytest.approx(4 * F * (a - F / k), rel=1e-9)


def test_single_element_harmonics_match_the_closed_form(prescribed):
    P = prescribed
    r, t, a, F, k = P["r"], P["t"], P["a"], P["F"], P["k"]
    N = 4000
    cyc = slice(4000, 8000)  # one steady period [per, 2 per), N uniform samples
    f = r["f"][cyc, 0]
    theta = P["w"] * t[cyc] - np.pi
    for n in (1, 3, 5):
        A, B = parallelogram_harmonic(n, a, F, k)
        An = 2 / N * np.sum(f * np.cos(n * theta))
        Bn = 2 / N * np.sum(f * np.sin(n * theta))
        assert abs(An - A) < 1e-5 * F and abs(Bn - B) < 1e-5 * F
    A3, B3 = parallelogram_harmonic(3, a, F, k)
    assert np.hypot(A3, B3) > 0.05 * F   # a real third harmonic
    for n in (2, 4):                     # half-wave symmetry: no even harmonics
        assert abs(2 / N * np.sum(f * np.exp(1j * n * theta))) < 1e-6 * F


@pytest.mark.parametrize("dip", [0.0, 2e-4])
def test_sliding_through_zero_rate_tangencies(dip):
    # e' = V (1 - cos w t) - dip (1 - cos(w t / 4)) (heavy-mass trick as above). With dip = 0, e' touches zero
    # every period without changing sign: after the first loading the element slides for good, f = min(k e, F).
    # With a small dip, e turns back for ~0.5 ms near t = 0.5, 1, 1.5 s (by ~1e-7 m): the element sticks,
    # unloads by k times the turn-back, and slides again once e regains its previous maximum:
    # f = F - k (running max of e - e).
    m, V, hz, F, k = 1e12, 0.02, 2.0, 100.0, 1e5
    w = 2 * np.pi * hz
    t = np.linspace(0, 2.0, 20001)
    ex = lambda t: V * (t - np.sin(w * t) / w) - dip * (t - 4 * np.sin(w * t / 4) / w)  # noqa: E731
    Bk = [[m * V * w, -m * dip * w / 4]]  # m x'' = m e''
    r = jr.integrate([[m]], [[0.0]], [[0.0]], Bk, [[0.0, 0.0]], [[1.0]], [F], [k],
                     lambda t: np.array([np.sin(w * t), np.sin(w * t / 4)]),
                     lambda t: np.array([w * np.cos(w * t), w / 4 * np.cos(w * t / 4)]), 2.0, t,
                     rtol=1e-10, atol=1e-14)
    e = r["e"][:, 0]
    assert np.abs(e - ex(t)).max() < 1e-9
    fine = np.linspace(0, 2.0, 2_000_001)
    ef = ex(fine)
    loaded = np.maximum.accumulate(k * ef) >= F
    top = np.maximum.accumulate(np.where(loaded, ef, -np.inf))
    f_fine = np.where(loaded, F - k * (top - ef), k * ef)
    truth = f_fine[::100]
    assert np.abs(r["f"][:, 0] - truth).max() < 1e-6 * F
    assert np.abs(r["f"]).max() <= F * (1 + 1e-12)
    n_stick = sum(1 for s in r["switches"] if s[2] == 0 and s[0] < 1.9)
    if dip:
        assert (F - truth).max() > 1e-3    # the turn-backs are resolved ...
        assert n_stick == 3                # ... as three brief sticks
    else:
        assert n_stick == 0


# ---------------------------------------------------------------------------------------------------------------
# coupled stick/slip in closed form


def constant_force_truth(m, K0, k, F, P, t_end):
    """x(t) of m x'' + K0 x + f = P from rest, f a Jenkins element on x, by its closed-form stick / slip phases.

    Stick phases start at rest (a slip ends when x' = 0); there m x'' + (K0 + k) x = P + k s. Slip phases with
    force sigma F: m x'' + K0 x = P - sigma F. Returns (list of phases (t0, kind, params), switch times)."""
    w1, w0 = np.sqrt((K0 + k) / m), np.sqrt(K0 / m)
    t0, x0, v0, s, mode = 0.0, 0.0, 0.0, 0.0, 0
    phases, switches = [], []
    while t0 < t_end:
        if mode == 0:   # stick from rest at x0: x = xe + (x0 - xe) cos(w1 tau)
            xe = (P + k * s) / (K0 + k)
            A = x0 - xe
            fb = k * (2 * xe - x0 - s)  # force at the far turning point
            phases.append((t0, "stick", (xe, A, w1)))
            if abs(fb) < F or A == 0:
                break
            sg = np.sign(fb)
            tau = np.arccos((s + sg * F / k - xe) / A) / w1
            t0, x0, v0, mode = t0 + tau, s + sg * F / k, -A * w1 * np.sin(w1 * tau), sg
        else:           # slip: x = xe + R cos(w0 tau - phi); x' = 0 again at w0 tau = phi (+pi if needed)
            xe = (P - mode * F) / K0
            A, B = x0 - xe, v0 / w0
            R, phi = np.hypot(A, B), np.arctan2(B, A)
            tau = np.mod(phi, np.pi) / w0
            if tau <= 0:
                tau = np.pi / w0
            phases.append((t0, "slip", (xe, R, phi, w0)))
            x_end = xe + R * np.cos(w0 * tau - phi)
            t0, x0, v0, s, mode = t0 + tau, x_end, 0.0, x_end - mode * F / k, 0
        switches.append(t0)
    return phases, [ts for ts in switches if ts < t_end]


def eval_phases(phases, t):
    x = np.empty_like(t)
    starts = np.array([p[0] for p in phases])
    j = np.searchsorted(starts, t, side="right") - 1
    for i, (t0, kind, par) in enumerate(phases):
        sel = j == i
        tau = t[sel] - t0
        if kind == "stick":
            xe, A, w1 = par
            x[sel] = xe + A * np.cos(w1 * tau)
        else:
            xe, R, phi, w0 = par
            x[sel] = xe + R * np.cos(w0 * tau - phi)
    return x


def test_constant_force_stick_slip_matches_the_piecewise_closed_form():
    m, K0, k, F, P = 1.0, 100.0, 400.0, 1.0, 3.0
    t_end = 3.0
    phases, sw_truth = constant_force_truth(m, K0, k, F, P, t_end)
    assert len(sw_truth) == 4  # slip +, stick, slip -, stick for good (no damping: it oscillates stuck)
    t = np.linspace(0, t_end, 6001)
    # the constant force as a (constant) input: u = 1, Bk = P
    r = jr.integrate([[m]], [[0.0]], [[K0]], [[P]], [[0.0]], [[1.0]], [F], [k],
                     lambda t: np.array([1.0]), lambda t: np.array([0.0]), t_end, t, rtol=1e-10, atol=1e-14)
    x = eval_phases(phases, t)
    assert np.abs(r["x"][:, 0] - x).max() < 1e-8 * np.abs(x).max()
    sw = [s[0] for s in r["switches"]]
    assert len(sw) == len(sw_truth)
    assert np.abs(np.array(sw) - np.array(sw_truth)).max() < 1e-8
    assert np.abs(r["f"]).max() <= F * (1 + 1e-12)


# ---------------------------------------------------------------------------------------------------------------
# friction-damped oscillator: third harmonic and convergence


def sdof_run(**kw):
    """100 kg on a 4e4 N/m spring and damper (zeta 0.1) to a base sine of 10 mm at 2.5 Hz, with a Jenkins
    element to ground (k = 2e5 N/m, F = 100 N). Returns (t, x) of the last two periods (steady state)."""
    m, K0, F, k, hz = 100.0, 4e4, 100.0, 2e5, 2.5
    c = 2 * 0.1 * np.sqrt(K0 * m)
    u, du = ramp_sines([0.01], [hz])
    per = 1 / hz
    t_end = 6.0
    t = np.concatenate([np.linspace(0, t_end - 2 * per, 50, endpoint=False),
                        np.linspace(t_end - 2 * per, t_end, 2001)])
    r = jr.integrate([[m]], [[c]], [[K0]], [[K0]], [[c]], [[1.0]], [F], [k], u, du, t_end, t, **kw)
    last = t >= t_end - 2 * per - 1e-12
    return t[last], r["x"][last, 0], r


def harmonics(t, x, hz, nmax=5):
    """Complex amplitudes X_n (x = sum Re(X_n e^{i n w t})) over the last full period of uniform samples."""
    per = 1 / hz
    sel = t >= t[-1] - per - 1e-12
    tt, xx = t[sel][:-1], x[sel][:-1]
    w = 2 * np.pi * hz
    return np.array([2 * np.mean(xx * np.exp(-1j * n * w * tt)) for n in range(1, nmax + 1)])


@pytest.fixture(scope="module")
def sdof_exact():
    return sdof_run(rtol=1e-10, atol=1e-14)


def test_friction_oscillator_is_in_steady_state_and_has_a_third_harmonic(sdof_exact):
    t, x, r = sdof_exact
    half = (t.size - 1) // 2
    assert np.abs(x[half:] - x[: half + 1]).max() < 1e-4 * np.abs(x).max()   # periodic: transients gone
    H = harmonics(t, x, 2.5)
    assert abs(H[2]) > 1e-3 * abs(H[0])                  # a third harmonic the linear system cannot have
    assert abs(H[1]) < 1e-3 * abs(H[2])                  # odd symmetry: no second harmonic
    assert any(s[2] != 0 for s in r["switches"])         # and the element really slides


def test_friction_oscillator_converges_in_the_tolerance(sdof_exact):
    t, x, _ = sdof_exact
    H = harmonics(t, x, 2.5)
    t2, x2, _ = sdof_run(rtol=1e-6)
    H2 = harmonics(t2, x2, 2.5)
    assert abs(H2[2] - H[2]) < 1e-3 * abs(H[2])
    assert np.abs(x2 - x).max() < 1e-5 * np.abs(x).max()


def test_viscoplastic_slider_converges_linearly_to_the_exact_solution(sdof_exact):
    t, x, r = sdof_exact
    H = harmonics(t, x, 2.5)
    err_x, err_h3 = [], []
    for eta in (10.0, 1.0, 0.1):
        tv, xv, rv = sdof_run(law="viscoplastic", eta=eta, rtol=1e-7, atol=1e-11)
        Hv = harmonics(tv, xv, 2.5)
        err_x.append(np.abs(xv - x).max() / np.abs(x).max())
        err_h3.append(abs(Hv[2] - H[2]) / abs(H[2]))
        # the regularised force exceeds F by eta |s'|, bounded by eta max |e'|
        over = np.abs(rv["f"]).max() - 100.0
        assert 0 < over <= eta * np.abs(rv["v"]).max() * 1.01
    # first order in eta: each tenfold smaller eta gives about a tenfold smaller error
    for e in (err_x, err_h3):
        assert e[0] > e[1] > e[2]
        assert 5 < e[0] / e[1] < 20 and 5 < e[1] / e[2] < 20
    assert err_h3[2] < 1e-2 and err_x[2] < 1e-3


# ---------------------------------------------------------------------------------------------------------------
# the 12-DOF car with four elements


@pytest.fixture(scope="module")
def car():
    M, C, K, Bk, Bc, G, F, k = car_system()
    u, du = ramp_sines(**CAR_INPUT)
    t = np.linspace(0.0, 10.0, 50001)
    t0 = time.perf_counter()
    r = jr.integrate(M, C, K, Bk, Bc, G, F, k, u, du, 10.0, t)
    elapsed = time.perf_counter() - t0
    return dict(r=r, t=t, sys=(M, C, K, Bk, Bc, G, F, k), u=u, du=du, elapsed=elapsed)


def test_car_runs_in_reasonable_time_and_slides(car):
    assert car["elapsed"] < 30.0   # ~2-4 s on a 2-core machine; generous for a loaded one
    r = car["r"]
    modes = r["mode"]
    for i in range(4):                  # every element sticks and slides both ways
        assert {0, 1, -1} <= set(np.unique(modes[:, i]))
    assert np.abs(r["x"][:, 3:7]).max() > 5e-3


def test_car_element_forces_are_the_play_operator_of_the_extensions(car):
    r = car["r"]
    F, k = car["sys"][6], car["sys"][7]
    e = r["e"]
    assert np.abs(r["f"]).max(axis=0).max() <= F.max() * (1 + 1e-12)
    assert np.all(np.abs(r["f"]) <= F * (1 + 1e-12))
    # stop operator on the sampled extension: f_{j+1} = clip(f_j + k (e_{j+1} - e_j), -F, F), exact for e monotone
    # between samples; the error where e turns back inside a sample step while sliding is ~ k e'' dt^2 / 8
    f = np.zeros_like(e)
    for j in range(1, len(e)):
        f[j] = np.clip(f[j - 1] + k * (e[j] - e[j - 1]), -F, F)
    assert np.abs(f - r["f"]).max() < 0.05
    # and the sliding elements saturate: their force reaches the limit
    assert np.all(np.abs(r["f"]).max(axis=0) > F * (1 - 1e-9))


def test_car_energy_balance(car):
    r, t = car["r"], car["t"]
    M, C, K, Bk, Bc, G, F, k = car["sys"]
    x, v, f, s = r["x"], r["v"], r["f"], r["s"]
    U = np.array([car["u"](ti) for ti in t])
    dU = np.array([car["du"](ti) for ti in t])
    p_in = np.einsum("ti,ti->t", v, U @ Bk.T + dU @ Bc.T)
    p_c = np.einsum("ti,ij,tj->t", v, C, v)
    W_in = np.trapezoid(p_in, t)
    D_c = np.trapezoid(p_c, t)
    D_f = np.sum(F * np.abs(np.diff(s, axis=0)).sum(axis=0))   # F times the slip travelled
    E = lambda j: 0.5 * v[j] @ M @ v[j] + 0.5 * x[j] @ K @ x[j] + np.sum(f[j] ** 2 / (2 * k))  # noqa: E731
    assert D_f > 0.05 * W_in                              # friction matters
    assert abs(E(-1) - E(0) - (W_in - D_c - D_f)) < 1e-5 * W_in


def test_car_agrees_with_a_tighter_tolerance(car):
    M, C, K, Bk, Bc, G, F, k = car["sys"]
    t = np.linspace(0.0, 4.0, 2001)
    r1 = jr.integrate(M, C, K, Bk, Bc, G, F, k, car["u"], car["du"], 4.0, t, rtol=1e-7)
    r2 = jr.integrate(M, C, K, Bk, Bc, G, F, k, car["u"], car["du"], 4.0, t, rtol=1e-10)
    assert np.abs(r1["x"] - r2["x"]).max() < 1e-7        # m (amplitudes ~1e-2 m)
    assert np.abs(r1["f"] - r2["f"]).max() < 1e-2        # N (of ~100 N)
