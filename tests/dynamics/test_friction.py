"""Jenkins friction elements in the time domain (pipeline.dynamics.friction), against truths of their own.

- no slip force: the linear time response exactly;
- a slip force never reached: the linear model with the element's spring added;
- a rate-independent element: the steady loop is the elastic-perfectly-plastic parallelogram with
  the area 4 F (a - F/k), and the force never exceeds F;
- the describing stiffness against the first harmonic of that loop computed here by hand;
- the step: halving it leaves the friction's third harmonic where it was;
- steady sine runs' fundamentals: without friction the frequency response solved by hand, with it the
  whole-period Fourier coefficient of the same run.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline.dynamics import Body, Connection, ModelSpec, Point, assemble, time_response
from pipeline.dynamics.friction import (JenkinsElement, describing_stiffness, describing_stiffness_slope, element_gradients,
                                        jenkins_sine_response, jenkins_time_response)


def quarter_car(tyre_damping: float = 0.0):
    """A quarter car on one pad: wheel (35 kg) on a tyre (200 kN/m), body (300 kg) on a strut
    (25 kN/m, 1200 N s/m).  Outputs: body and wheel points."""
    bodies = [Body("body", 300.0), Body("wheel", 35.0)]
    cons = [Connection("tyre", Point.input("pad"), Point("wheel"), 200000.0, tyre_damping),
            Connection("strut", Point("wheel"), Point("body"), 25000.0, 1200.0)]
    spec = ModelSpec("quarter_car", bodies, cons, ("pad",), {"body": Point("body"), "wheel": Point("wheel")}, {},
                     "test quarter car", {}, {}, [])
    return assemble(spec)


def strut(F: float, k: float = 400000.0) -> JenkinsElement:
    return JenkinsElement("friction", Point("body"), Point("wheel"), F, k)


def sine(f_hz: float, amplitude_m: float, duration_s: float, fs: float, ramp_s: float = 1.0):
    t = np.arange(int(round(duration_s * fs)) + 1) / fs
    env = np.where(t < ramp_s, 0.5 * (1 - np.cos(np.pi * np.minimum(t, ramp_s) / ramp_s)), 1.0)
    return t, (amplitude_m * env * np.sin(2 * np.pi * f_hz * t))[:, None]


def harmonic(y: np.ndarray, t: np.ndarray, f_hz: float, m: int, periods: int) -> complex:
    """Complex amplitude of harmonic m over the last ``periods`` whole periods (rectangle rule on a
    uniform grid holding an integer number of periods)."""
    n = int(round(periods / f_hz * (1 / (t[1] - t[0]))))
    tt, yy = t[-n:], y[-n:]
    return complex(2 / n * np.sum(yy * np.exp(-2j * np.pi * m * f_hz * tt)))


def test_no_slip_force_is_the_linear_response():
    asm = quarter_car()
    t, u = sine(3.0, 0.005, 6.0, 1000.0)
    lin = time_response(asm, u, 1000.0, ["body", "wheel"], hold="cubic")
    res = jenkins_time_response(asm, u, 1000.0, [strut(0.0)], ["body", "wheel"])
    for o in ("body", "wheel"):   # two exact discretisations of the same spline input
        assert np.abs(res.outputs[o] - lin[o]).max() < 1e-9 * np.abs(lin[o]).max()
    assert not res.forces.any()


def test_a_slip_force_never_reached_is_the_spring_in_series_added():
    asm = quarter_car()
    k = 400000.0
    t, u = sine(4.0, 0.004, 5.0, 1000.0)
    res = jenkins_time_response(asm, u, 1000.0, [strut(1e9, k)], ["body", "wheel"])
    g = element_gradients(asm, [strut(1e9, k)])
    stiff = replace(asm, K=asm.K + k * g.T @ g)
    ref = time_response(stiff, u, 1000.0, ["body", "wheel"], hold="cubic")
    scale = np.abs(ref["body"]).max()
    assert np.abs(res.outputs["body"] - ref["body"]).max() < 2e-4 * scale
    # and it is not the model without the spring
    plain = time_response(asm, u, 1000.0, ["body"], hold="cubic")
    assert np.abs(plain["body"] - ref["body"]).max() > 0.05 * scale


@pytest.mark.parametrize("F, k", [(60.0, 400000.0), (150.0, 150000.0)])
def test_steady_loop_is_elastic_perfectly_plastic(F, k):
    asm = quarter_car()
    f_hz = 2.0
    t, u = sine(f_hz, 0.01, 8.0, 1000.0)
    res = jenkins_time_response(asm, u, 1000.0, [strut(F, k)], ["body"], kind="displacement")
    e, f = res.extensions[:, 0], res.forces[:, 0]
    assert np.abs(f).max() <= F * (1 + 1e-12)
    assert np.abs(f).max() == pytest.approx(F)          # it does slide
    last = t >= t[-1] - 1 / f_hz                         # one steady period
    a = (e[last].max() - e[last].min()) / 2
    assert a > 2 * F / k
    area = abs(np.sum(0.5 * (f[last][1:] + f[last][:-1]) * np.diff(e[last])))
    assert area == pytest.approx(4 * F * (a - F / k), rel=0.02)
    # while it sticks the force follows the extension with the spring's rate
    stick = (np.abs(f[1:]) < 0.95 * F) & (np.abs(f[:-1]) < 0.95 * F)
    rate = np.diff(f)[stick] / np.diff(e)[stick]
    assert np.median(rate) == pytest.approx(k, rel=1e-6)


def loop_first_harmonic(a: float, F: float, k: float, steps: int = 200000) -> complex:
    """First harmonic of the steady force for an extension a cos(theta), computed by hand: two
    cycles of the stick/slip rule on a fine grid, coefficient from the second."""
    th = np.linspace(0.0, 4 * np.pi, 2 * steps + 1)
    e = a * np.cos(th)
    f = np.empty_like(e)
    slip = 0.0
    for i, ei in enumerate(e):
        trial = k * (ei - slip)
        if trial > F:
            slip = ei - F / k
        elif trial < -F:
            slip = ei + F / k
        f[i] = k * (ei - slip)
    th2, f2 = th[steps:-1], f[steps:-1]
    c = 2 / steps * np.sum(f2 * np.exp(-1j * th2))       # f = Re(D a e^{i theta}) gives c = D a
    return complex(c) / a


@pytest.mark.parametrize("ratio", [0.5, 1.0, 1.3, 3.0, 20.0])
def test_describing_stiffness_is_the_loops_first_harmonic(ratio):
    F, k = 100.0, 500000.0
    a = ratio * F / k
    assert complex(describing_stiffness(a, F, k)) == pytest.approx(loop_first_harmonic(a, F, k), rel=2e-3, abs=1.0)


@pytest.mark.parametrize("ratio", [1.3, 3.0, 20.0])
def test_describing_stiffness_slope_is_the_loops_derivative_in_ln_a(ratio):
    # a dZ/da against a central difference in ln a of the first harmonic of loops computed by hand
    F, k, h = 100.0, 500000.0, 0.02
    a = ratio * F / k
    fd = (loop_first_harmonic(a * math.exp(h), F, k) - loop_first_harmonic(a * math.exp(-h), F, k)) / (2 * h)
    got = complex(describing_stiffness_slope(a, F, k))
    assert abs(got - fd) < 0.01 * abs(complex(describing_stiffness(a, F, k))) + 2.0


def test_describing_stiffness_slope_is_zero_while_sticking():
    assert describing_stiffness_slope(0.5 * 100.0 / 500000.0, 100.0, 500000.0) == 0
    assert describing_stiffness_slope(1e-3, 0.0, 500000.0) == 0


def test_describing_stiffness_limits():
    F, k = 100.0, 500000.0
    assert describing_stiffness(0.5 * F / k, F, k) == pytest.approx(k)
    big = 1000 * F / k
    d = complex(describing_stiffness(big, F, k))
    assert d.imag == pytest.approx(4 * F / (math.pi * big), rel=2e-3)   # pure Coulomb: 4 F / (pi a)
    assert d.real < 0.01 * k
    assert describing_stiffness(1e-3, 0.0, k) == 0


def test_halving_the_step_keeps_the_third_harmonic():
    asm = quarter_car(tyre_damping=50.0)
    f_hz, out = 2.0, {}
    for fs in (1000.0, 2000.0):
        t, u = sine(f_hz, 0.006, 8.0, fs)
        y = jenkins_time_response(asm, u, fs, [strut(120.0, 600000.0)], ["body"]).outputs["body"]
        out[fs] = abs(harmonic(y, t, f_hz, 3, 4)) / abs(harmonic(y, t, f_hz, 1, 4))
    assert out[1000.0] > 0.01
    assert out[1000.0] == pytest.approx(out[2000.0], rel=0.02)


def test_batch_equals_runs_one_by_one_and_bad_input_is_refused():
    asm = quarter_car()
    t, u1 = sine(2.0, 0.006, 4.0, 1000.0)
    _, u2 = sine(5.0, 0.002, 4.0, 1000.0)
    el = [strut(80.0)]
    both = jenkins_time_response(asm, np.stack([u1, u2]), 1000.0, el, ["body"])
    one = jenkins_time_response(asm, u2, 1000.0, el, ["body"])
    # the same up to the per-step force iteration's tolerance (a batch iterates until every run converged)
    scale = np.abs(one.outputs["body"]).max()
    assert np.abs(both.outputs["body"][1] - one.outputs["body"]).max() < 1e-8 * scale
    with pytest.raises(ValueError, match="pad displacements"):
        jenkins_time_response(asm, u1[:, 0], 1000.0, el, ["body"])
    with pytest.raises(ValueError, match="spring in series"):
        JenkinsElement("x", Point("body"), Point("wheel"), 10.0, 0.0)
    with pytest.raises(ValueError, match="on bodies"):
        element_gradients(asm, [JenkinsElement("x", Point("body"), Point.input("pad"), 10.0, 1e5)])


def quarter_car_frf(f_hz: float, tyre_damping: float = 0.0) -> dict:
    """The quarter car's displacement transmissibility (body, wheel over pad), solved here by hand."""
    w = 2 * math.pi * f_hz
    mb, mw, kt, ct, ks, cs = 300.0, 35.0, 200000.0, tyre_damping, 25000.0, 1200.0
    zs, zt = ks + 1j * w * cs, kt + 1j * w * ct
    A = np.array([[-w * w * mb + zs, -zs], [-zs, -w * w * mw + zs + zt]])
    xb, xw = np.linalg.solve(A, np.array([0.0, zt]))
    return {"body": xb, "wheel": xw}


def test_sine_response_without_friction_is_the_frequency_response():
    asm = quarter_car(tyre_damping=300.0)
    f = np.array([0.7, 1.3, 4.0, 11.0, 19.0])
    amp = 0.002 * np.exp(1j * np.linspace(0, 2, f.size))     # any complex amplitude per run
    Y = jenkins_sine_response(asm, [strut(0.0)], amp[:, None], f, ["body", "wheel"], fs=1000.0)
    for i, fi in enumerate(f):
        H = quarter_car_frf(fi, tyre_damping=300.0)
        for o in ("body", "wheel"):
            # to the transient the 3 s of settling leave (the body mode, zeta 0.22 at 1.3 Hz: 3e-4)
            assert abs(Y[o][i] / amp[i] / H[o] - 1) < 1e-3, (fi, o)


def test_sine_response_is_the_runs_first_harmonic_with_friction():
    """With friction sticking and slipping, the least-squares fundamental equals the whole-period
    Fourier coefficient of the same run, for each run of a batch."""
    asm = quarter_car()
    f = np.array([1.0, 2.5, 8.0])
    a = 0.004
    Y = jenkins_sine_response(asm, [strut(150.0)], np.full((f.size, 1), a + 0j), f, ["body"], fs=1000.0,
                              ramp_s=1.0, settle_s=3.0, window_s=2.0)
    lin = jenkins_sine_response(asm, [strut(0.0)], np.full((f.size, 1), a + 0j), f, ["body"], fs=1000.0)
    for i, fi in enumerate(f):
        n = int(round((1.0 + 3.0 + max(2.0, 2 / f.min())) * 1000.0)) + 1
        t = np.arange(n) / 1000.0
        env = np.where(t < 1.0, 0.5 * (1 - np.cos(np.pi * t)), 1.0)
        u = (a * env * np.cos(2 * np.pi * fi * t))[:, None]
        res = jenkins_time_response(asm, u, 1000.0, [strut(150.0)], ["body"], kind="displacement")
        ref = harmonic(res.outputs["body"], t, fi, 1, periods=int(2 * fi))
        assert abs(Y["body"][i] / ref - 1) < 1e-3, (fi, Y["body"][i], ref)
        assert abs(Y["body"][i] / lin["body"][i] - 1) > 0.02   # and the friction changed it


def test_sine_pads_in_closed_form_equal_the_spline_through_their_samples():
    """The sine response's pads (value, slope and curvature at each sample, the cubic over each step, in
    closed form) against the not-a-knot spline through the same motion sampled at 1 kHz, on the
    raised-cosine ramp and after it, at 0.7-19 Hz: equal to the spline's own error, which for the q-th
    derivative is of order ``(w h)^(4 - q)`` of the amplitude times ``w^q``.  Not within 0.1 s of the
    ramp's end, where the envelope's curvature jumps and the spline, which cannot know, smooths it
    (12 % of the curvature at 0.7 Hz there: the closed form is the better one)."""
    from pipeline.dynamics.friction import _SinePads, _SplinePads
    fs, ramp = 1000.0, 1.0
    f = np.array([0.7, 4.0, 19.0])
    P = np.array([[0.003, -0.003j], [0.002 + 0.001j, 0.002], [0.0005, -0.0005]])
    t = np.arange(int(2.5 * fs) + 1) / fs
    env = np.where(t < ramp, 0.5 * (1 - np.cos(np.pi * t / ramp)), 1.0)
    u = np.real(P[:, None, :] * np.exp(2j * np.pi * f[:, None, None] * t[None, :, None])) * env[None, :, None]
    sine, spline = _SinePads(P, 2 * np.pi * f, 1 / fs, ramp), _SplinePads(u, 1 / fs)
    wh = 2 * np.pi * f / fs

    def scaled(d, q):   # a derivative of order q over the amplitude times w^q
        return np.abs(d) / (np.abs(P).max(axis=1) * (2 * np.pi * f) ** q)[None, :, None]

    for rows in (slice(5, 900), slice(1100, 1400), slice(2000, t.size)):
        for q, (a, b) in enumerate(zip(sine.samples(rows), spline.samples(rows))):
            assert np.all(scaled(a - b, q).max(axis=(0, 2)) < 3 * wh ** (4 - q) + 1e-9), (rows, q)
        stop = min(rows.stop, t.size - 1)
        a, b = sine.steps(rows.start, stop), spline.steps(rows.start, stop)
        for q in range(4):   # the cubic's value, slope, curvature and third derivative at each step's start
            d = a[..., 2 * q:2 * q + 2] - b[..., 2 * q:2 * q + 2]
            assert np.all(scaled(d, q).max(axis=(0, 2)) < 3 * wh ** (4 - q) + 1e-9), (rows, q)
