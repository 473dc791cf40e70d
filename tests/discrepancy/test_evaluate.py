"""The evaluator's friction (describing function, Newton fixed point) against the time domain.

The truth here is the 10-DOF car with a Jenkins element (Coulomb slider in series with a spring) in
each strut, integrated in the time domain by :func:`pipeline.dynamics.jenkins_time_response` (an
exact stick/slip return mapping, itself checked against an independent event-driven integrator in
``tests/simulate/test_jenkins_reference.py``).  Its first harmonic is what a rig's H1 reads; the
frequency-domain describing function must agree with it where the struts slide, stick, or both
within a cycle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.discrepancy import candidates as C
from pipeline.discrepancy import evaluate as V
from pipeline.discrepancy.gap import normalise
from pipeline.dynamics import JenkinsElement, jenkins_time_response

from . import synthetic as S

FS = 1000.0


def first_harmonic(y, fs, f_hz, periods):
    n = int(round(periods / f_hz * fs))
    t = np.arange(y.shape[-1])[-n:] / fs
    return 2 / n * np.sum(y[..., -n:] * np.exp(-2j * np.pi * f_hz * t), axis=-1)


def time_domain(ctx, F_front, F_rear, k_mount, freqs, velocity_mm_s):
    """First harmonic of floor and seat over pad in heave, from the time-domain Jenkins car."""
    asm = V.realise(ctx, []).asm
    cons = {c.name: c for c in ctx.spec.connections}
    els = [JenkinsElement(f"friction_{c}", cons[f"suspension_{c}"].a, cons[f"suspension_{c}"].b,
                          F_front if c in ("FL", "FR") else F_rear, k_mount) for c in C.CORNERS]
    out = {}
    for f in freqs:
        amp = velocity_mm_s / 1000.0 / (2 * math.pi * f)
        periods = max(4, int(math.ceil(2.0 * f)))
        ramp = 2.0
        t = np.arange(int(round((ramp + 3.0 + periods / f) * FS))) / FS
        env = np.where(t < ramp, 0.5 * (1 - np.cos(np.pi * t / ramp)), 1.0)
        u = amp * env * np.sin(2 * math.pi * f * t)
        pads = np.repeat(u[:, None], len(asm.inputs), axis=1)
        res = jenkins_time_response(asm, pads, FS, els, ["floor", "seat"], kind="displacement")
        ref = first_harmonic(u, FS, f, periods)
        out[f] = {o: complex(first_harmonic(res.outputs[o], FS, f, periods) / ref) for o in ("floor", "seat")}
    return out


@pytest.mark.parametrize("velocity,forces", [(80.0, (120.0, 90.0)), (20.0, (120.0, 90.0)), (80.0, (300.0, 30.0))])
def test_friction_describing_function_matches_the_time_domain(velocity, forces):
    ctx = C.Context("ballast:51")
    k_mount = 6e5
    freqs = (1.0, 1.5, 2.0, 3.0, 5.0, 8.0)
    td = time_domain(ctx, *forces, k_mount, freqs, velocity)
    fr = C.get_effect("suspension_friction", ctx)
    sk = S.design(freqs, (velocity,), {"heave": ("floor/pad", "seat/pad")})
    d = normalise(sk.assign(magnitude=1.0))
    rm = V.realise(ctx, [(fr, (*forces, k_mount))])
    H = V.predict(rm, V.make_groups(d, rm.asm.outputs), len(d))
    H0 = V.predict(V.realise(ctx, []), V.make_groups(d, rm.asm.outputs), len(d))
    worst, moved = 0.0, 0.0
    for i, row in d.iterrows():
        truth = td[row["frequency_hz"]][row["path"].split("/")[0]]
        worst = max(worst, abs(abs(H[i]) / abs(truth) - 1))
        moved = max(moved, abs(abs(H0[i]) / abs(truth) - 1))
    assert moved > 0.10          # the friction matters at these amplitudes ...
    assert worst < 0.05, worst   # ... and the describing function follows the time domain's first harmonic
    # (measured: 1.6 %, 2.2 % and 3.3 % against 34 %, 63 % and 40 % without friction)


def test_friction_newton_converges_to_a_fixed_point():
    """At the returned response, each strut's extension amplitude reproduces the stiffness it was given."""
    ctx = C.Context("ballast:51")
    fr = C.get_effect("suspension_friction", ctx)
    sk = S.design(np.arange(0.5, 20.01, 0.5), (20.0, 80.0), {"heave": ("floor/pad",), "pitch": ("floor_pitch/pad_pitch",)})
    d = normalise(sk.assign(magnitude=1.0))
    rm = V.realise(ctx, [(fr, (150.0, 60.0, 6e5))])
    for grp in V.make_groups(d, rm.asm.outputs):
        X, s, u = V.solve_group(rm, grp, tol=1e-9)
        corners = [c for c in C.CORNERS if c in rm.strut_g]
        G = np.array([rm.strut_g[c] for c in corners])
        a = np.abs(X @ G.T) * grp.amplitude_m[:, None]
        Fc = np.array([rm.friction[c] for c in corners])[None]
        Z = V.describing_stiffness(a, Fc, rm.k_mount)
        A, s2, *_ = V._system(rm, grp.f)
        Af = A + np.einsum("fj,jn,jm->fnm", Z, G, G)
        X2 = np.linalg.solve(Af, V.input_forces(rm.asm, s, u)[..., None])[..., 0]
        assert np.max(np.abs(X2 - X)) < 1e-6 * np.max(np.abs(X))
