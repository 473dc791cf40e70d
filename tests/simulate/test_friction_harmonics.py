"""The simulated study's friction is simulated, not linearised: the harmonics it puts in the exports.

The exports of characterisation heave runs at 1-3 Hz (80 mm/s, the thesis's protocol) are read back
with the reader, and the third harmonic of the seat-base acceleration (the A1-A3 triangle's mean) is
compared with an independent integration of the same documented car: ``jenkins_reference`` (event-driven
exact stick/slip with an explicit Runge-Kutta solver; written without seeing
``pipeline.dynamics.friction``), driven by the pad motion rebuilt here from the manifest (commanded
pattern, servo response, corner gains, raised-cosine fades).  The car's matrices are the documented
truth car's (``pipeline.simulate.truth.truth_spec``); what is checked is the friction and its
integration.  With the friction off the third harmonic is at the noise floor.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.dynamics import Point, assemble
from pipeline.io.dynosoft import read_export
from pipeline.simulate import study as st
from pipeline.simulate.truth import truth_spec

sys.path.insert(0, str(Path(__file__).parent))
import jenkins_reference as jr  # noqa: E402

FREQS = (1.0, 1.5, 2.0, 2.5, 3.0)
CORNERS = ("FL", "FR", "RL", "RR")
WINDOW_S = (4.0, 8.0)       # steady: after the 2 s fade-in and 2 s of settling, before the fade-out


def write(root: Path, friction: bool) -> Path:
    raw = root / ("friction" if friction else "no_friction")
    st.write_study(raw, participants=1, seed=1, characterisation_hz=FREQS, characterisation_modes=("heave",),
                   exposure_frequencies={}, friction=friction, jobs=1)
    return raw


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    root = tmp_path_factory.mktemp("harmonics")
    return {True: write(root, True), False: write(root, False)}


def harmonics(y: np.ndarray, fs: float, f_hz: float, orders) -> dict[int, complex]:
    """Complex amplitude of each harmonic order over the window (an integer number of periods)."""
    i0, i1 = (int(round(t * fs)) for t in WINDOW_S)
    t = np.arange(i0, i1) / fs
    return {m: complex(2 / t.size * np.sum(y[i0:i1] * np.exp(-2j * np.pi * m * f_hz * t))) for m in orders}


def seat_base(raw: Path, f_hz: float) -> tuple[np.ndarray, float]:
    e = read_export(raw / "dynosoft" / "characterisation" / f"{st.char_id('heave', f_hz)}.xml")
    return sum(e.channel(a).data for a in ("A1", "A2", "A3")) / 3, e.sample_rate_hz


def reference_seat_base(manifest: dict, f_hz: float) -> np.ndarray:
    """Seat-base acceleration (m/s^2) at 200 Hz of the documented car, integrated by jenkins_reference."""
    params, gains = manifest["truth_car_parameters"], manifest["actuator_gains"]
    asm = assemble(truth_spec(params, "ballast:51"))
    geo = asm.spec.geometry
    G = np.array([asm.point_gradient(Point("body", *geo[c]))[0] - asm.point_gradient(Point(f"wheel_{c}", *geo[c]))[0]
                  for c in CORNERS])
    axle = {c: "front" if c[0] == "F" else "rear" for c in CORNERS}
    fr = params["friction"]
    F = np.array([fr[f"{axle[c]}_coulomb_n"] for c in CORNERS])
    k = np.array([fr[f"{axle[c]}_top_mount_stiffness"] for c in CORNERS])
    # the pads: heave pattern (all +1) x amplitude x servo (2nd order) x corner gain, raised-cosine fades
    a = params["actuator"]
    r = f_hz / a["bandwidth_hz"]
    servo = 1 / (1 - r * r + 2j * a["damping_ratio"] * r)
    amp_m = min(80.0 / (2 * math.pi * f_hz), 75.0) * 1e-3
    P = np.array([amp_m * servo * gains[c] for c in asm.inputs])
    w, ramp, dur = 2 * math.pi * f_hz, 2.0, 10.0

    def env(t):
        if t < ramp:
            return 0.5 * (1 - math.cos(math.pi * t / ramp)), 0.5 * math.pi / ramp * math.sin(math.pi * t / ramp)
        if t > dur - ramp:
            tau = dur - t
            return 0.5 * (1 - math.cos(math.pi * tau / ramp)), -0.5 * math.pi / ramp * math.sin(math.pi * tau / ramp)
        return 1.0, 0.0

    def u(t):
        e, _ = env(t)
        return np.real(P * e * np.exp(1j * w * t))

    def du(t):
        e, de = env(t)
        return np.real(P * (de + 1j * w * e) * np.exp(1j * w * t))

    t_eval = np.arange(int(round(WINDOW_S[1] * 200.0)) + 1) / 200.0
    res = jr.integrate(asm.M, asm.C, asm.K, asm.B_k, asm.B_c, G, F, k, u, du, t_end=t_eval[-1], t_eval=t_eval)
    g_floor = asm.point_gradient(Point("body", *st.SEAT_REFERENCE))[0]   # the triangle's centroid
    return res["acc"] @ g_floor


@pytest.mark.parametrize("f_hz", FREQS)
def test_third_harmonic_agrees_with_an_independent_integration(studies, f_hz):
    manifest = json.loads((studies[True] / "simulation_truth.json").read_text())
    y, fs = seat_base(studies[True], f_hz)
    sim = harmonics(y, fs, f_hz, (1, 3))
    ref = harmonics(reference_seat_base(manifest, f_hz), 200.0, f_hz, (1, 3))
    ratio_sim, ratio_ref = abs(sim[3]) / abs(sim[1]), abs(ref[3]) / abs(ref[1])
    assert ratio_sim > 0.02, (f_hz, ratio_sim)
    assert ratio_sim == pytest.approx(ratio_ref, rel=0.20), (f_hz, ratio_sim, ratio_ref)
    # and the fundamental itself
    assert abs(sim[1]) == pytest.approx(abs(ref[1]), rel=0.02)


@pytest.mark.parametrize("f_hz", FREQS)
def test_third_harmonic_at_the_noise_floor_without_friction(studies, f_hz):
    y, fs = seat_base(studies[False], f_hz)
    T = WINDOW_S[1] - WINDOW_S[0]
    # neighbouring lines that are no harmonic of f: what the sensor noise alone gives there
    near = [(3 * f_hz * T + d) / (f_hz * T) for d in (-3, -2, -1, 1, 2, 3)]
    lines = harmonics(y, fs, f_hz, (1, 3, *near))
    noise = math.sqrt(np.mean([abs(lines[m]) ** 2 for m in near]))
    assert abs(lines[3]) < 4 * noise, (f_hz, abs(lines[3]), noise)
    assert abs(lines[3]) / abs(lines[1]) < 0.005


def transmissibility_table(raw: Path, out: Path):
    import pandas as pd

    from pipeline.__main__ import main

    for stage in ("extract", "transmissibility"):
        assert main([stage, "--raw", str(raw), "--out", str(out), "--strict", "--jobs", "1"]) == 0, stage
    t = pd.read_parquet(out / "transmissibility.parquet")
    return t[(t["kind"] == "characterisation") & (t["path"] == "floor/pad")].set_index("frequency_hz")


def test_the_etl_line_fraction_sees_the_harmonics(studies, tmp_path):
    """The transmissibility stage's line fraction (share of the output's power at the stimulus line) is
    below 1 by the harmonics' share with friction, and about 1 without."""
    with_f = transmissibility_table(studies[True], tmp_path / "with")
    without = transmissibility_table(studies[False], tmp_path / "without")
    y, fs = seat_base(studies[True], 1.0)
    h = harmonics(y, fs, 1.0, (1, 3))
    share = abs(h[1]) ** 2 / (abs(h[1]) ** 2 + abs(h[3]) ** 2)      # the first line against the third
    assert with_f.loc[1.0, "line_fraction"] < 0.99
    assert with_f.loc[1.0, "line_fraction"] <= share + 0.005
    assert (without["line_fraction"] > 0.995).all(), without["line_fraction"]
    assert (with_f["coherence"] > 0.999).all()       # the harmonics are other lines: H1 at the stimulus stays clean


def test_characterisation_levels_give_two_amplitude_groups_that_differ(tmp_path):
    """`--characterisation-levels 40,80`: two runs per frequency, named apart, two amplitude groups for the
    discrepancy workflow, and the friction makes the small input transmit differently."""
    from pipeline.discrepancy.gap import normalise

    raw2 = tmp_path / "raw2"
    st.write_study(raw2, participants=1, seed=2, characterisation_hz=(1.5, 2.0), characterisation_modes=("heave",),
                   characterisation_levels=(40.0, 80.0), exposure_frequencies={}, jobs=1)
    names = sorted(p.name for p in (raw2 / "dynosoft" / "characterisation").iterdir())
    assert names == ["CHAR-heave-01.50Hz-V40.xml", "CHAR-heave-01.50Hz.xml", "CHAR-heave-02.00Hz-V40.xml",
                     "CHAR-heave-02.00Hz.xml"]
    t = transmissibility_table(raw2, tmp_path / "out").reset_index()
    groups = normalise(t)
    assert sorted(set(groups["amp"])) == ["40mm/s", "80mm/s"]
    mag = groups.pivot_table(index="frequency_hz", columns="amp", values="magnitude")
    assert (abs(mag["40mm/s"] / mag["80mm/s"] - 1) > 0.03).any(), mag


def test_characterisation_levels_option_is_checked(tmp_path, capsys):
    from pipeline.__main__ import main
    from pipeline.simulate.cli import parse_levels

    assert parse_levels("80, 40") == (40.0, 80.0)
    for bad, why in (("40,fast", "not a number"), ("40,-80", "positive"), ("40,40", "distinct"), ("", "number")):
        rc = main(["simulate-study", "--raw", str(tmp_path / "raw"), "--characterisation-levels", bad])
        err = capsys.readouterr().err
        assert rc != 0 and "--characterisation-levels" in err and why in err, (bad, err)
    assert not (tmp_path / "raw").exists()      # nothing written for a refused option
