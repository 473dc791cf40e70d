"""The evaluator's friction (describing function, Newton fixed point) against the time domain.

The truth here is the 10-DOF car with a Jenkins element (Coulomb slider in series with a spring) in
each strut, integrated in the time domain by :func:`pipeline.dynamics.jenkins_time_response` (an
exact stick/slip return mapping, itself checked against an independent event-driven integrator in
``tests/simulate/test_jenkins_reference.py``).  Its first harmonic is what a rig's H1 reads; the
frequency-domain describing function must agree with it where the struts slide, stick, or both
within a cycle.

The reference car's friction (tests/discrepancy/refcar: rigid Coulomb, tanh-regularised, its own
trapezoidal integrator) checks the evaluator's time-domain prediction, which corrects the describing
function once friction is fitted.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.discrepancy import candidates as C
from pipeline.discrepancy import evaluate as V
from pipeline.discrepancy.gap import normalise
from pipeline.dynamics import JenkinsElement, jenkins_time_response

from . import synthetic as S

sys.path.insert(0, str(Path(__file__).parent))
import refcar  # noqa: E402
from refcar import car  # noqa: E402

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


def test_time_domain_prediction_matches_the_reference_cars_rigid_coulomb_friction():
    """The reference car's struts stick rigidly; at its friction forces (and a mount at the candidate's
    upper bound: as good as rigid) the time-domain prediction follows its truth where the describing
    function is off by a few per cent."""
    forces = (165.0, 111.0)
    hidden = car.Hidden("friction", "coulomb", {"front_n": forces[0], "rear_n": forces[1]})
    modes = ("heave", "pitch")
    case = refcar.Case(effects=[hidden], kind="effect", occupant="human", modes=modes,
                       paths={m: refcar.DEFAULT_PATHS[m] for m in modes}, noise=0.0, with_phase=False,
                       with_coherence=False, velocity_levels_mm_s=(80.0,), jitter=False,
                       frequencies=tuple(np.round(np.geomspace(0.8, 18.0, 14), 2)), seed=1)
    d = normalise(refcar.measured_table(case))
    ctx = C.Context("human")
    fr = C.get_effect("suspension_friction", ctx)
    rm = V.realise(ctx, [(fr, (*forces, fr.bounds[2][1]))])
    groups = V.make_groups(d, rm.asm.outputs)
    lnm = np.log(d["magnitude"].to_numpy())
    td = np.log(np.abs(V.predict_time_domain(rm, groups, len(d)))) - lnm
    df = np.log(np.abs(V.predict(rm, groups, len(d)))) - lnm
    lin = np.log(np.abs(V.predict(V.realise(ctx, []), groups, len(d)))) - lnm
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    assert rms(lin) > 0.10                           # the friction matters ...
    assert rms(td) < 0.007 and np.max(np.abs(td)) < 0.025, (rms(td), np.max(np.abs(td)))
    assert rms(df) > 3 * rms(td), (rms(df), rms(td))   # ... and the describing function is the worse of the two
    # (measured: time domain 0.35 % rms, 1.3 % worst; describing function 2.3 % and 10.5 %; no friction 31 % rms)


def test_friction_defect_is_one_without_friction_and_leaves_top_mounts_out():
    ctx = C.Context("ballast:51")
    sk = S.design((1.0, 2.0, 5.0, 12.0), (40.0,), {"heave": ("floor/pad", "seat/pad")})
    d = normalise(sk.assign(magnitude=1.0))
    tm = C.get_effect("strut_top_mount", ctx)
    plain = V.realise(ctx, [(tm, (0.004, 0.004))])
    groups = V.make_groups(d, plain.asm.outputs)
    assert np.all(V.friction_defect(plain, groups, len(d)) == 1)
    fr = C.get_effect("suspension_friction", ctx)
    both = V.realise(ctx, [(tm, (0.004, 0.004)), (fr, (150.0, 100.0, 6e5))])
    with pytest.raises(ValueError, match="top mount"):
        V.predict_time_domain(both, groups, len(d))
    only = V.realise(ctx, [(fr, (150.0, 100.0, 6e5))])
    D = V.friction_defect(both, groups, len(d))
    assert np.allclose(D, V.predict_time_domain(only, groups, len(d)) / V.predict(only, groups, len(d)))
    assert np.max(np.abs(np.log(np.abs(D)))) > 0.005   # a real correction, at 40 mm/s and 150 N
