"""Fast checks of the discrepancy workflow: gap, noise, effects, fingerprints, decision, CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pipeline.discrepancy import candidates as C
from pipeline.discrepancy import evaluate as V
from pipeline.discrepancy import fingerprints as FP
from pipeline.discrepancy.gap import estimate_noise, gap_table, normalise, residual
from pipeline.discrepancy.select import Problem, Settings, run
from pipeline.dynamics import Body, Connection, Point, assemble
from pipeline.dynamics.paths import resolve_path
from pipeline.dynamics.response import transmissibility

from . import refcar
from . import synthetic as S
from .refcar import car

FREQS = np.round(np.arange(1.0, 20.01, 0.5), 3)


@pytest.fixture(scope="module")
def ctx():
    return C.Context("ballast:51")


@pytest.fixture(scope="module")
def skeleton():
    return S.design(FREQS, (40.0, 120.0))


# --------------------------------------------------------------------------- gap and noise

def test_gap_is_zero_on_the_model_and_ln_of_a_gain(ctx, skeleton):
    clean = S.synthesise(ctx, [], skeleton, sigma=0.0)
    d = normalise(clean)
    prob = Problem(clean, "ballast:51")
    r = residual(d, prob.H_base)
    assert np.abs(r).max() < 1e-12
    g = gap_table(d, r + np.log(1.1), np.full(len(d), 0.03))
    assert g["overall"]["gap"] == pytest.approx(np.log(1.1))
    assert set(g["by_path"]) == set(d["path"])
    assert set(g["by_amp"]) == {"40mm/s", "120mm/s"}


def test_paths_resolve_to_model_outputs_and_references(ctx):
    outs = V.realise(ctx, []).asm.outputs
    assert resolve_path("floor/pad", "heave", outs) == ("floor", "pad_heave")
    assert resolve_path("floor/pad_pitch", "pitch", outs) == ("floor", "pad_pitch")
    assert resolve_path("seat_pitch/floor_pitch", "pitch", outs) == ("floor_pitch", "floor_pitch")
    assert resolve_path("floor_roll/pad", "roll", outs) == ("floor_roll", "pad_roll")
    with pytest.raises(ValueError):
        resolve_path("knee/pad", "heave", outs)
    # with a seat frame the cushion triangle's angles are the frame's
    seat = C.get_effect("seat_cushion_mode", ctx)
    framed = V.realise(ctx, [(seat, (14.0, 0.3, 1.0, 1.0, 0.6, 0.9, 0.0))]).asm.outputs
    assert resolve_path("seat_pitch/floor_pitch", "pitch", framed) == ("seat_pitch", "floor_pitch")
    assert resolve_path("seat_roll/pad_roll", "roll", framed) == ("seat_roll", "pad_roll")


def test_seat_frame_rotation_is_a_rotational_sdof_on_the_floor(ctx):
    """The frame's pitch (roll) over the floor's: K_r = k_m h^2 over the four mounts, I = m rho^2; the point-mass
    ballast on the frame's centre adds no moment, so theta_f / theta_b = (K_r + i w C_r) / (K_r - w^2 I + i w C_r)."""
    seat = C.get_effect("seat_cushion_mode", ctx)
    m, r, d, rho_p, rho_r = 14.0, 0.3, 2.0, 0.6, 0.9
    k_m = ctx.k5 / r
    c_m = d * ctx.c5 * k_m / ctx.k5
    f = np.linspace(1.0, 25.0, 49)
    sk = S.design(f, (80.0,), {"pitch": ("seat_pitch/floor_pitch",), "roll": ("seat_roll/floor_roll",)})
    got = S.synthesise(ctx, [(seat, (m, r, d, 1.0, rho_p, rho_r, 0.0))], sk, sigma=0.0)
    w = 2 * np.pi * f
    for mode, h, rho in (("pitch", C.SEAT_MOUNT_HALF_X, rho_p), ("roll", C.SEAT_MOUNT_HALF_Y, rho_r)):
        K, Cr, I = k_m * h * h, c_m * h * h, m * rho * rho
        want = np.abs((K + 1j * w * Cr) / (K - w * w * I + 1j * w * Cr))
        np.testing.assert_allclose(got.loc[got["mode"] == mode, "magnitude"].to_numpy(), want, rtol=1e-9)
    assert want.max() > 1.5   # a resonance, not a flat line


def test_model_paths_agree_with_dynamics_transmissibility(ctx, skeleton):
    clean = S.synthesise(ctx, [], skeleton, sigma=0.0)
    asm = assemble(ctx.spec)
    for mode, path, out, ref in [("heave", "seat/floor", "seat", "floor"), ("pitch", "floor/pad_pitch", "floor", "pad_pitch"),
                                 ("roll", "floor_roll/pad_roll", "floor_roll", "pad")]:
        s = clean[(clean["mode"] == mode) & (clean["path"] == path) & (clean["input_amplitude_mm"] * clean["frequency_hz"] * 2 * np.pi > 100)]
        H = np.abs(transmissibility(asm, s["frequency_hz"].to_numpy(), mode, out, ref))
        np.testing.assert_allclose(s["magnitude"].to_numpy(), H, rtol=1e-10)


def test_noise_from_coherence_from_smoothness_and_from_repeats(ctx, skeleton):
    noisy = S.synthesise(ctx, [], skeleton, sigma=0.04, seed=3)
    d = normalise(noisy)
    n = estimate_noise(d)
    assert n.method == "coherence" and n.level == pytest.approx(0.04, rel=1e-6)
    prob = Problem(noisy, "ballast:51")
    d2 = d.drop(columns=["coherence", "n_blocks"])
    n2 = estimate_noise(d2, residual(d2, prob.H_base))
    assert n2.method == "smoothness" and n2.level == pytest.approx(0.04, rel=0.15)
    rep = pd.concat([S.synthesise(ctx, [], skeleton, sigma=0.04, seed=s) for s in (1, 2, 3)]).drop(
        columns=["coherence", "n_blocks"])
    n3 = estimate_noise(normalise(rep))
    assert n3.method == "repeats" and n3.level == pytest.approx(0.04, rel=0.15)


# --------------------------------------------------------------------------- effects

def test_every_candidate_at_absent_is_the_baseline(ctx, skeleton):
    d = normalise(skeleton.assign(magnitude=1.0))
    base = V.realise(ctx, [])
    groups = V.make_groups(d, base.asm.outputs)
    H0 = V.predict(base, groups, len(d))
    lib = C.candidate_library(ctx)
    names = {e.name for e in lib}
    assert {"seat_cushion_mode", "seat_mass", "powertrain_mode", "powertrain_mass", "tyre_damping", "suspension_friction",
            "top_mount_stiffness", "parameter:sprung_mass", "parameter:front_suspension_stiffness"} <= names
    # the baseline's uncertain parameters are candidates like any other (one criterion for all)
    assert {"parameter:damping", "parameter:cushion_stiffness", "parameter:front_tyre_stiffness",
            "parameter:tyre_stiffness", "parameter:suspension_stiffness"} <= names
    for e in lib:
        H = V.predict(V.realise(ctx, [(e, e.absent)]), groups, len(d))
        assert np.abs(np.log(np.abs(H / H0))).max() < 1e-6, e.name
        Hs = V.predict(V.realise(ctx, [(e, e.starts[0] if e.starts else (1.3,))]), groups, len(d))
        assert np.abs(np.log(np.abs(Hs / H0))).max() > 1e-3, f"{e.name} changes nothing"


def test_top_mount_elimination_equals_a_massless_node_model(ctx):
    tau = 0.01
    spec = ctx.spec
    bodies, cons = list(spec.bodies), []
    for c in spec.connections:
        if c.name.startswith("suspension_"):
            corner = c.name.split("_")[1]
            node = f"mount_{corner}"
            bodies.append(Body(node, 0.0, x=c.b.x, y=c.b.y))
            cons += [Connection(f"spring_{corner}", c.a, c.b, c.k, 0.0),
                     Connection(f"damper_{corner}", c.a, Point(node, c.b.x, c.b.y), 0.0, c.c),
                     Connection(f"mount_{corner}", Point(node, c.b.x, c.b.y), c.b, c.c / tau, 0.0)]
        else:
            cons.append(c)
    asm = assemble(replace(spec, bodies=bodies, connections=cons))
    tm = C.get_effect("top_mount_stiffness", ctx)
    sk = S.design(FREQS, (80.0,), {"heave": ("floor/pad", "seat/floor"), "pitch": ("floor_pitch/pad_pitch",)})
    got = S.synthesise(ctx, [(tm, (tau, tau))], sk, sigma=0.0)
    for (mode, path), s in got.groupby(["mode", "path"]):
        out, ref = resolve_path(path, mode, asm.outputs)
        H = np.abs(transmissibility(asm, s["frequency_hz"].to_numpy(), mode, out, "pad" if ref.startswith("pad") else ref))
        np.testing.assert_allclose(s["magnitude"].to_numpy(), H, rtol=1e-8)


def test_friction_is_amplitude_dependent(ctx):
    """Small inputs stick: the struts carry their mounts' stiffness, so the body mode moves up; large
    inputs slide: the friction damps the body mode below the car without friction."""
    fr = C.get_effect("suspension_friction", ctx)
    sk = S.design(FREQS, (20.0, 200.0), {"heave": ("floor/pad",)})
    H = S.synthesise(ctx, [(fr, (150.0, 100.0, 5e5))], sk, sigma=0.0)
    H0 = S.synthesise(ctx, [], sk, sigma=0.0)
    lo, hi = (H["input_amplitude_mm"] * H["frequency_hz"] < 10), (H["input_amplitude_mm"] * H["frequency_hz"] > 10)
    peak_f = lambda t, m: t.loc[t.loc[m, "magnitude"].idxmax(), "frequency_hz"]
    assert peak_f(H, lo) > 1.5 * peak_f(H, hi)
    assert H.loc[hi, "magnitude"].max() < 0.95 * H0.loc[hi, "magnitude"].max()


def test_a_failed_time_domain_check_of_the_friction_is_stated_not_fatal(ctx, monkeypatch):
    """If the time-domain integration of the friction fails (its force iteration does not converge), the
    workflow goes on with the describing function alone and says so: in effects.json's
    ``friction_time_domain``, in the verdict and in the printed summary."""
    from pipeline.discrepancy import select
    from pipeline.discrepancy.report import verdict_text

    def fails(*args, **kwargs):
        raise RuntimeError("car: friction force iteration did not converge at t = 1.2340 s (change 3.2 N)")

    monkeypatch.setattr(select, "friction_defect", fails)
    fr = C.get_effect("suspension_friction", ctx)
    sk = S.design((1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0), (20.0, 80.0), {"heave": ("floor/pad", "seat/pad")})
    tab = S.synthesise(ctx, [(fr, (150.0, 100.0, 5e5))], sk, sigma=0.01, seed=3)
    res = run(tab, "ballast:51", Settings(n_bootstrap=0, candidates=["suspension_friction"]))
    assert res["effects"] == ["suspension_friction"], res["verdict"]
    td = res["friction_time_domain"]
    # tried at the search's first friction fit and again at the answer, each failure with its model
    assert td["largest_correction_ln"] is None and len(td["failed"]) == 2
    assert all("did not converge at t = 1.2340 s" in w and "suspension_friction(" in w for w in td["failed"])
    assert "time-domain check failed (its describing function alone is fitted)" in res["verdict"]
    assert "models with friction use the describing function alone" in verdict_text(res)


def test_fingerprints_seat_scope_and_amplitude_dependence(ctx, skeleton):
    seat = C.get_effect("seat_cushion_mode", ctx)
    tab = normalise(S.synthesise(ctx, [(seat, (15.0, 0.8, 1.0, 1.0, 0.3, 0.3, 0.0))], skeleton, sigma=0.03, seed=1))
    prob = Problem(tab, "ballast:51", normalised=True)
    fp = FP.fingerprint(prob.d, prob.r([]), prob.sigma, prob.H_base)
    # the frame + ballast react on the floor too, so body paths may be flagged; seat/floor must be
    assert fp["scope"] in ("seat", "both") and not fp["consistent_with_noise"]
    assert any(f.startswith("seat/floor") for f in fp["flagged"])
    seat_only = {"scope": "seat", "kinds": ["missing_resonance", "level"]}
    assert not FP.compatible(C.get_effect("powertrain_mode", ctx), seat_only)[0]
    assert FP.compatible(C.get_effect("seat_cushion_mode", ctx), seat_only)[0]
    assert not FP.compatible(C.get_effect("seat_cushion_mode", ctx), {"scope": "body", "kinds": ["level"]})[0]
    # ... unless no seat path was measured: the seat's mass reacts on the floor; likewise a body effect
    # with no body path measured
    body_only = {"scope": "body", "kinds": ["level"], "measured": ["body"]}
    assert FP.compatible(C.get_effect("seat_cushion_mode", ctx), body_only)[0]
    assert not FP.compatible(C.get_effect("seat_cushion_mode", ctx), {**body_only, "measured": ["body", "seat"]})[0]
    assert FP.compatible(C.get_effect("powertrain_mode", ctx), {**seat_only, "measured": ["seat"]})[0]
    assert fp["measured"] == ["body", "seat"]
    fr = C.get_effect("suspension_friction", ctx)
    tab = normalise(S.synthesise(ctx, [(fr, (150.0, 100.0, 5e5))], skeleton, sigma=0.03, seed=1))
    prob = Problem(tab, "ballast:51", normalised=True)
    fp = FP.fingerprint(prob.d, prob.r([]), prob.sigma, prob.H_base)
    assert "amplitude_dependence" in fp["kinds"]
    null = normalise(S.synthesise(ctx, [], skeleton, sigma=0.03, seed=2))
    prob = Problem(null, "ballast:51", normalised=True)
    assert FP.fingerprint(prob.d, prob.r([]), prob.sigma, prob.H_base)["consistent_with_noise"]


# --------------------------------------------------------------------------- the decision

def test_achieved_levels_near_one_nominal_are_one_amplitude_group(ctx):
    """A rig lands within a few per cent of its target: 78-85 mm/s around 80 is one level, and a linear
    car measured so shows no amplitude dependence; deliberately different levels stay apart."""
    f = np.arange(1.0, 20.01, 1.0)
    rng = np.random.default_rng(5)
    sk = S.design(f, (80.0,), {"heave": ("floor/pad", "seat/pad")})
    sk["input_amplitude_mm"] *= rng.uniform(78, 85, len(sk)) / 80.0
    tab = S.synthesise(ctx, [], sk, sigma=0.02, seed=1)
    d = normalise(tab)
    assert d["amp"].nunique() == 1 and d["amp"].iloc[0] in {"80mm/s", "81mm/s", "82mm/s"}
    fp = FP.fingerprint(d, residual(d, V.predict(V.realise(ctx, []), V.make_groups(d, V.realise(ctx, []).asm.outputs),
                                                  len(d))), estimate_noise(d).sigma, np.ones(len(d)))
    assert not fp["amplitude"]["tested"]
    two = normalise(S.synthesise(ctx, [], S.design(f, (20.0, 40.0, 80.0), {"heave": ("floor/pad",)}), sigma=0.0))
    assert sorted(two["amp"].unique()) == ["20mm/s", "40mm/s", "80mm/s"]


def test_null_data_gives_none(ctx, skeleton):
    for seed in (11, 12, 13):
        res = run(S.synthesise(ctx, [], skeleton, sigma=0.03, seed=seed), "ballast:51", Settings(n_bootstrap=2))
        assert res["verdict"] == "none" and res["steps"] == []


def test_hidden_powertrain_is_named_and_the_gap_shrinks(ctx, skeleton):
    pt = C.get_effect("powertrain_mode", ctx)
    tab = S.synthesise(ctx, [(pt, (140.0, 13.0, 0.1, 1.0, 60.0, 0.0))], skeleton, sigma=0.03, seed=5)
    res = run(tab, "ballast:51", Settings(n_bootstrap=3))
    assert [C.family_of(n) for n in res["effects"]] == ["powertrain_mode"], res["verdict"]
    step = res["steps"][0]
    m = {p["name"]: p for p in step["parameters"]}
    assert m["m_pt"]["low"] <= 140.0 <= m["m_pt"]["high"] or abs(m["m_pt"]["value"] - 140) < 10
    assert abs(m["f_pt"]["value"] - 13.0) < 0.3
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]
    ev = step["evidence"]
    assert ev["d_chi2_removed"] > ev["significance_threshold"] and ev["held_out"]["passed"]


def test_human_occupant_baseline_and_seat_mode(skeleton):
    ctx = C.Context("human")
    seat = C.get_effect("seat_cushion_mode", ctx)
    H0 = S.synthesise(ctx, [], skeleton, sigma=0.0)
    Ha = S.synthesise(ctx, [(seat, seat.absent)], skeleton, sigma=0.0)
    assert np.abs(np.log(H0["magnitude"] / Ha["magnitude"])).max() < 1e-6
    Hs = S.synthesise(ctx, [(seat, (15.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.0))], skeleton, sigma=0.0)
    sel = H0["path"] == "seat/floor"
    assert np.abs(np.log(Hs["magnitude"] / H0["magnitude"]))[sel].max() > 0.05


def test_cli_writes_effects_json_tables_and_figures(ctx, tmp_path):
    from pipeline.__main__ import main

    sk = S.design(FREQS, (80.0,))
    tyre = C.get_effect("tyre_damping", ctx)
    tab = S.synthesise(ctx, [(tyre, (600.0, 600.0))], sk, sigma=0.03, seed=2)
    f = tmp_path / "measured.csv"
    tab.to_csv(f, index=False)
    assert main(["discrepancy-table", "--measured", str(f), "--occupant", "ballast:51", "--reports",
                 str(tmp_path / "out"), "--seed", "1", "--bootstrap", "2"]) == 0
    doc = json.loads((tmp_path / "out" / "effects.json").read_text())
    for k in ("baseline_gap", "steps", "rejected", "final_gap", "noise", "verdict"):
        assert k in doc
    assert [s["effect"] for s in doc["steps"]] == ["tyre_damping"], doc["verdict"]
    for k in ("effect", "parameters", "gap_before", "gap_after", "evidence"):
        assert k in doc["steps"][0]
    assert doc["final_gap"]["gap"] < doc["baseline_gap"]["gap"]
    assert (tmp_path / "out" / "residuals.csv").exists()
    assert list((tmp_path / "out" / "figures").glob("*.png"))
    assert main(["discrepancy-table", "--measured", str(tmp_path / "nope.csv"), "--reports", str(tmp_path / "o2")]) == 2


def test_a_drifted_nominal_parameter_is_named_alone(ctx, skeleton):
    """All strut dampers 40 % stronger: named parameter:damping alone (no structural effect invented),
    its interval covering the truth, and the gap to noise."""
    step = S.truth_step("parameter:damping", (1.4,), ctx)
    tab = S.synthesise(ctx, [step], skeleton, sigma=0.03, seed=4)
    res = run(tab, "ballast:51", Settings(n_bootstrap=2))
    assert res["effects"] == ["parameter:damping"], res["verdict"]
    assert res["structural_effects"] == []
    p = res["steps"][0]["parameters"][0]
    assert p["low"] <= 1.4 <= p["high"] or abs(p["value"] - 1.4) < 0.02
    assert p["identified"]
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]


def test_a_drift_within_the_nominal_values_tolerance_is_not_named(ctx, skeleton):
    """Sprung mass 2 % heavy, measured at 0.1 % noise: significant many times over, but within what a
    nominal mass is known to, so nothing is named and the verdict says a discrepancy remains; 6 % heavy
    at the same noise is named."""
    from pipeline.discrepancy.select import DRIFT_TOLERANCE
    names = ["parameter:sprung_mass", "tyre_damping"]
    small = S.synthesise(ctx, [S.truth_step("parameter:sprung_mass", (1.02,), ctx)], skeleton, sigma=0.001, seed=7)
    res = run(small, "ballast:51", Settings(n_bootstrap=2, candidates=names))
    assert res["baseline_gap"]["ratio"] > 2
    assert res["effects"] == [] and "unexplained" in res["verdict"], res["verdict"]
    assert any("within the nominal value's tolerance" in r["reason"] for r in res["rejected"]
               if r["effect"] == "parameter:sprung_mass")
    assert DRIFT_TOLERANCE < 0.06
    large = S.synthesise(ctx, [S.truth_step("parameter:sprung_mass", (1.06,), ctx)], skeleton, sigma=0.001, seed=7)
    assert run(large, "ballast:51", Settings(n_bootstrap=2, candidates=names))["effects"] == ["parameter:sprung_mass"]


def test_measured_pad_pattern_drives_the_model(ctx):
    """With the ETL's per-corner pad accelerations the model is driven by what the pads did: its
    transmissibility equals the dynamics FRF of that pattern (output over the pattern's own pad pitch)."""
    from pipeline.dynamics import frf
    from pipeline.dynamics.assembly import pad_kinematics

    f = np.array([1.5, 4.0, 9.0, 13.0])
    sk = S.design(f, (80.0,), {"pitch": ("floor/pad_pitch", "floor_pitch/pad_pitch")})
    pads = {"FL": 1.02, "FR": 0.99 * np.exp(0.02j), "RL": -1.0, "RR": -0.97}
    w = 2 * np.pi * sk["frequency_hz"].to_numpy()
    amp = sk["input_amplitude_mm"].to_numpy() / 1000.0
    for c, v in pads.items():   # measured pad acceleration phasors, as the transmissibility stage writes them
        a = -(w * w) * amp * v
        sk[f"pad_accel_re_{c}_ms2"], sk[f"pad_accel_im_{c}_ms2"] = a.real, a.imag
    prob = Problem(sk.assign(magnitude=1.0), "ballast:51")
    asm = assemble(ctx.spec)
    theta = pad_kinematics(asm.spec.geometry, pads)["pitch"] * -(2 * np.pi * f) ** 2
    want = {"floor/pad_pitch": frf(asm, f, pads, "floor") / theta,
            "floor_pitch/pad_pitch": frf(asm, f, pads, "floor_pitch") / theta}
    d = prob.d
    for path, H in want.items():
        sel = (d["path"] == path).to_numpy()
        np.testing.assert_allclose(prob.H_base[sel], H, rtol=1e-9)
    # the nominal pattern gives a visibly different floor/pad_pitch (the floor is near a node in pitch)
    nominal = Problem(sk.drop(columns=[c for c in sk.columns if c.startswith("pad_accel")]).assign(magnitude=1.0),
                      "ballast:51")
    sel = (d["path"] == "floor/pad_pitch").to_numpy()
    assert np.abs(np.log(np.abs(prob.H_base[sel] / nominal.H_base[sel]))).max() > 0.01


def test_bootstrap_stops_only_when_the_decision_is_made(ctx, skeleton):
    """The replicates stop early for a decisive effect and for a hopeless one, and the decision is the one
    all replicates would give."""
    from pipeline.discrepancy.select import BOOTSTRAP_DECISIVE, BOOTSTRAP_FIRST, _bootstrap

    tyre = C.get_effect("tyre_damping", ctx)
    tab = S.synthesise(ctx, [], skeleton, sigma=0.03, seed=4)
    prob = Problem(tab, "ballast:51")
    settings = Settings(n_bootstrap=12)
    full = _bootstrap(prob, [], tyre, settings, np.random.default_rng(0))
    assert full["n"] == 12 and full["stopped"] == "all"
    big = 10 * BOOTSTRAP_DECISIVE * max(full["max"], 30.0)
    fast = _bootstrap(prob, [], tyre, settings, np.random.default_rng(0), d_chi2=big, analytic=30.0)
    assert fast["stopped"] == "decisive" and fast["n"] == BOOTSTRAP_FIRST
    assert big > max(30.0, full["max"])                       # the full bootstrap agrees: it passes
    low = _bootstrap(prob, [], tyre, settings, np.random.default_rng(0), d_chi2=5.0, analytic=10.0)
    assert low["n"] == 0                                      # fails the analytic threshold already
    tiny = full["improvements"][0] / 2
    reached = _bootstrap(prob, [], tyre, settings, np.random.default_rng(0), d_chi2=tiny, analytic=0.0)
    assert reached["stopped"] == "reached" and reached["n"] == 1 and tiny <= full["max"]   # fails, as in full


def test_noise_from_smoothness_is_tested_with_its_own_uncertainty():
    """White noise on one path, sigma estimated from its smoothness: the global test at 5 % rejects about
    5 % of the tables with the estimate's degrees of freedom (F), where a chi2 that takes the estimate as
    exact rejects far more (measured here: about 0.05 against 0.2 at n = 40)."""
    rng = np.random.default_rng(7)
    f = np.arange(0.5, 20.01, 0.5)
    d = normalise(pd.DataFrame({"mode": "heave", "path": "floor/pad", "frequency_hz": f, "magnitude": 1.0}))
    with_f, as_exact = [], []
    for _ in range(1000):
        r = 0.03 * rng.standard_normal(f.size)
        n = estimate_noise(d, r)
        assert n.method == "smoothness" and n.dof == {"floor/pad": (f.size - 2) / 2}
        tot = float(np.sum((r / n.sigma) ** 2))
        with_f.append(FP.p_value(tot, f.size, FP.effective_dof(d, n.dof)) < 0.05)
        as_exact.append(FP.p_value(tot, f.size) < 0.05)
    assert 0.03 < np.mean(with_f) < 0.075
    assert np.mean(as_exact) > 2 * np.mean(with_f)


# --------------------------------------------------------------------------- measurement artefacts

def test_calibration_gains_of_references_and_paths_scale_only_their_rows(ctx):
    """A reference gain per mode with paths over the pads (pitch-roll's pad_pitch and pad_roll paths
    sharing it); a path gain per path, but not for a mode's only path over the pads (that is the
    reference's gain). A reference gain g divides |H| of exactly its mode's rows over the pads, a path
    gain multiplies exactly its path's rows, the rest untouched, on top of any vehicle effect (the
    vehicle's prediction as predict() gives it; a cached prediction is not handed out to be changed)."""
    paths = {"heave": ("floor/pad", "seat/pad", "seat/floor"), "pitch": ("floor_pitch/pad_pitch",),
             "pitch-roll": ("floor_pitch/pad_pitch", "floor_roll/pad_roll")}
    tab = S.synthesise(ctx, [], S.design(FREQS, (80.0,), paths), sigma=0.0)
    lib = {e.name: e for e in C.calibration_candidates(tab["mode"], tab["path"])}
    assert set(lib) == {"reference_gain:heave", "reference_gain:pitch", "reference_gain:pitch-roll",
                        "path_gain:heave:floor/pad", "path_gain:heave:seat/pad", "path_gain:heave:seat/floor",
                        "path_gain:pitch-roll:floor_pitch/pad_pitch", "path_gain:pitch-roll:floor_roll/pad_roll"}, \
        sorted(lib)
    assert all(C.kind(e) == "artefact" for e in lib.values())
    assert C.kind(C.get_effect("tyre_damping", ctx)) == "structural"
    assert C.kind(C.get_effect("parameter:damping", ctx)) == "drift"
    prob = Problem(tab, "ballast:51")
    mode, path = prob.d["mode"].to_numpy(), prob.d["path"].to_numpy()
    tyre = (C.get_effect("tyre_damping", ctx), (500.0, 300.0))
    H_tyre = V.predict(V.realise(ctx, [tyre]), prob.groups, prob.N)
    for name, g, hit, factor in [("reference_gain:heave", 1.1, (mode == "heave") & (path != "seat/floor"), 1 / 1.1),
                                 ("reference_gain:pitch-roll", 0.9, mode == "pitch-roll", 1 / 0.9),
                                 ("path_gain:heave:seat/floor", 1.07, (mode == "heave") & (path == "seat/floor"), 1.07),
                                 ("path_gain:pitch-roll:floor_roll/pad_roll", 0.95,
                                  (mode == "pitch-roll") & (path == "floor_roll/pad_roll"), 0.95)]:
        ratio = prob.H([(lib[name], (g,))]) / prob.H([])
        assert hit.any() and (~hit).any()
        assert np.allclose(ratio[hit], factor, rtol=1e-12), name
        assert np.allclose(ratio[~hit], 1.0, rtol=1e-12), name
        with_tyre = prob.H([tyre, (lib[name], (g,))])
        assert np.allclose(with_tyre, H_tyre * np.where(hit, factor, 1.0), rtol=1e-9), name
    first = prob.H([tyre])
    first *= 2.0
    assert np.allclose(prob.H([tyre]), H_tyre, rtol=1e-9)


def test_a_mis_calibrated_reference_is_named_a_measurement_artefact_not_the_vehicle():
    """The independent reference car measured with its pitch reference reading 8 % low (every pitch
    path over pad_pitch 8 % high, the negative control of tests/discrepancy/refcar): no vehicle effect
    is named; the pitch reference's gain is, as an artefact, with its value (0.926) inside its interval."""
    case = refcar.Case(effects=[], kind="negative_control", occupant="ballast:51", modes=("heave", "pitch"),
                       paths={m: refcar.DEFAULT_PATHS[m] for m in ("heave", "pitch")}, noise=0.02,
                       with_phase=False, with_coherence=False, velocity_levels_mm_s=(40.0, 80.0), jitter=True,
                       frequencies=refcar.FREQUENCIES, seed=11,
                       artefacts=[car.Hidden("artefact", "reference_gain", {"mode": "pitch", "gain": 1.08, "up": True})])
    res = run(refcar.measured_table(case), "ballast:51", Settings(n_bootstrap=3))
    assert res["effects"] == ["reference_gain:pitch"] == res["artefacts"], res["verdict"]
    assert res["structural_effects"] == [] and "measurement artefact" in res["verdict"]
    (p,) = res["steps"][0]["parameters"]
    assert p["low"] <= 1 / 1.08 <= p["high"], p
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]


def test_a_seat_seen_on_the_floor_alone_can_still_be_named_the_seat():
    """With no seat path measured (heave ``floor/pad`` only, like a table printed in a report), a
    discrepancy on the body paths cannot rule out the seat: its frame and occupant react on the floor.
    The independent reference car with a 30 kg seat frame under the cushion (on mounts 0.5 x k5) and the
    51 kg ballast: the seat is named, not a powertrain and drifts (as it was when the body-only scope
    ruled the seat out), and the gap falls to noise."""
    seat = car.Hidden("seat", "frame_under_cushion", {"mass_kg": 30.0, "stiffness_x_k5": 0.5, "damping_ratio": 0.1,
                                                      "gyration_pitch_m": 0.35, "gyration_roll_m": 0.4})
    case = refcar.Case(effects=[seat], kind="effect", occupant="ballast:51", modes=("heave",),
                       paths={"heave": ["floor/pad"]}, noise=0.03, with_phase=False, with_coherence=False,
                       velocity_levels_mm_s=(40.0, 120.0), jitter=True, frequencies=refcar.FREQUENCIES, seed=5)
    table = refcar.measured_table(case)
    assert set(table["path"]) == {"floor/pad"}
    res = run(table, "ballast:51", Settings(n_bootstrap=3))
    assert [C.family_of(n) for n in res["effects"]] == ["seat_cushion_mode"], res["verdict"]
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]


def _suspension_seat_on_the_floor(noise: float, seed: int) -> refcar.Case:
    """The 40-draw suite's suspension seat (7.2 kg on mounts 0.097 x k5, damping ratio 0.065) under the
    human, seen on heave ``floor/pad`` alone at 80 mm/s."""
    seat = car.Hidden("seat", "suspension_seat", {"mass_kg": 7.2, "stiffness_x_k5": 0.0966, "damping_ratio": 0.065})
    return refcar.Case(effects=[seat], kind="effect", occupant="human", modes=("heave",),
                       paths={"heave": ("floor/pad",)}, noise=noise, with_phase=False, with_coherence=False,
                       velocity_levels_mm_s=(80.0,), jitter=True, frequencies=refcar.FREQUENCIES, seed=seed)


def test_a_strength_the_interval_cannot_pin_is_shown_by_the_likelihood_ratio():
    """On one path the seat's strength (its mass and its mounts' compliance) is correlated with its
    other parameters: the intervals from the Jacobian span the whole 0-40 kg and 0-20 x, yet holding
    both at 0 (the rest refitted: the cushion scaled) costs chi2 191, so the strength is shown.  On the
    same path with no seat in the car the intervals span as much, holding the strength at 0 costs less
    than the threshold, and the strength is not shown."""
    from pipeline.discrepancy import select as SEL

    for case, shown in ((_suspension_seat_on_the_floor(0.049, 1), True),
                        (replace(_suspension_seat_on_the_floor(0.049, 14), effects=[], kind="null"), False)):
        prob = Problem(refcar.measured_table(case), "human")
        seat = C.get_effect("seat_cushion_mode", prob.ctx)
        f = SEL.fit(prob, [], seat)
        mine = [p for p in SEL.intervals(f, prob.N - len(f.z)) if p["effect"] == seat.name]
        assert not SEL._strength_established(mine), mine[:2]   # the intervals alone cannot decide
        ok, lr = SEL.strength_shown(prob, seat, f, mine)
        assert lr is not None and ok is shown, (case.label, lr)
        assert (lr["d_chi2"] > lr["threshold"]) is shown


def test_a_candidate_rejected_for_another_reason_is_not_refitted_for_its_strength(monkeypatch):
    """The likelihood ratio of a strength the interval cannot pin costs a refit of the form; a candidate
    the cheap checks already reject (here: no chi2 gained over its parent) is rejected without it, and
    says so.  The decision is the one the likelihood ratio gives too: on this null it does not show the
    strength (the test above)."""
    from pipeline.discrepancy import select as SEL

    case = replace(_suspension_seat_on_the_floor(0.049, 14), effects=[], kind="null")
    prob = Problem(refcar.measured_table(case), "human")
    seat = C.get_effect("seat_cushion_mode", prob.ctx)
    f = SEL.fit(prob, [], seat)
    fp = FP.fingerprint(prob.d, prob.r([]), prob.sigma, prob.H([]), prob.noise.dof)
    parent = SEL.Node([], f.chi2)   # a parent as good as the candidate: its dBIC is negative

    def refit(*args, **kwargs):
        raise AssertionError("strength_shown refitted a candidate already rejected")

    monkeypatch.setattr(SEL, "strength_shown", refit)
    reasons, ev = SEL._plausible(prob, parent, seat, f, fp, 30)
    assert any(r.startswith("information criterion") for r in reasons), reasons
    assert reasons[-1].startswith("95% interval of the strength parameter includes 'absent' (likelihood ratio "
                                  "not tried"), reasons
    assert "strength_likelihood_ratio" not in ev


def test_a_parameter_the_data_do_not_move_is_not_identified():
    """Intervals from a Jacobian with one column the data do not move (a seat's radius with no seat
    mass to turn): that parameter is not identified and its interval is its whole range (with the
    pseudo-inverse of J^T J its variance was 0, so it read as identified to the digit); a column of
    norm 40 in fit coordinates, orthogonal to the rest, has the analytic standard error 1/40."""
    from pipeline.discrepancy import select as SEL

    e = C.Effect("two", ("a", "b"), ((0.0, 10.0), (0.0, 10.0)), (0.0, 0.0), ("-", "-"), (0,), (False, False))
    J = np.zeros((50, 2))
    J[:, 0] = 40.0 / np.sqrt(50.0)
    f = SEL.Fit([(e, (5.0, 5.0))], 40.0, np.array([0.5, 0.5]), J, 1)
    a, b = SEL.intervals(f, dof=48)
    assert a["se_z"] == pytest.approx(1 / 40) and a["identified"]
    assert not b["identified"] and (b["low"], b["high"]) == (0.0, 10.0) and b["se_z"] > 1e3


def test_a_seat_on_one_path_with_its_parameters_unidentified_is_named_and_says_so():
    """The suspension seat on ``floor/pad`` alone at 4.9 % noise: the seat is named (it was left
    "unexplained" at a gap of 3.0 x noise while its strength was its mass alone, judged by its interval
    alone, and an unidentified mass that landed on its bound was taken for a bent form), the gap falls
    to noise, and the verdict says that its mass is not identified.  Five noise draws."""
    for seed in (1479175366, 1, 2, 3, 4):
        res = run(refcar.measured_table(_suspension_seat_on_the_floor(0.049, seed)), "human", Settings(n_bootstrap=3))
        assert [C.family_of(n) for n in res["effects"]] == ["seat_cushion_mode"], (seed, res["verdict"])
        assert "m_seat" in res["steps"][0]["not_identified"] and "not identified: m_seat" in res["verdict"]
        assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"], seed


def _library_without(table: pd.DataFrame, occupant: str, *names: str) -> list[str]:
    """Every candidate's name for ``table`` (the vehicle's and the calibration's) but ``names``."""
    lib = C.candidate_library(C.Context(occupant)) + C.calibration_candidates(table["mode"], table["path"])
    return [e.name for e in lib if e.name not in names]


def test_a_bound_the_data_do_not_demand_does_not_bend_the_form():
    """The same seat, noise draw 3, with coherence (the noise known: 4.9 %), the full seat form alone
    (the library without its reduced form ``seat_mass``, which has no offset): the seat's fore-aft offset
    ends on its bound 0.3 m with a standard error 0.23 of its range, under the 0.25 that read as "the
    data push it there", and the true seat was rejected as a bent form ("unexplained", gap 2.75 x
    noise); with the 0.25 estimated from smoothness (1.5 x too high) the same fit passed.  Held a
    quarter of its range inside, the rest refitted, the offset costs less than chi2's 95 % quantile for
    one parameter, so the seat is named; at the same fit a parameter its linearised interval calls
    identified (the cushion above the seat mass, ``above_scale``) moved as far, the seat's
    other parameters refitted, costs as little (they compensate), while the sprung mass, which the
    body's resonance pins, held as far from nominal costs far more than its threshold."""
    from pipeline.discrepancy import select as SEL

    table = refcar.measured_table(replace(_suspension_seat_on_the_floor(0.049, 3), with_coherence=True))
    res = run(table, "human", Settings(n_bootstrap=3, candidates=_library_without(table, "human", "seat_mass")))
    assert res["noise"]["method"] == "coherence"
    assert res["effects"] == ["seat_cushion_mode"], res["verdict"]
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]
    prob = res["_problem"]
    f = SEL._as_fit(prob, res["_accepted"])
    seat = res["_accepted"][0][0]
    by_name = {p["name"]: p for p in SEL.intervals(f, prob.N - len(f.z))}
    x, above = by_name["cg_offset_x"], by_name["above_scale"]
    assert x["at_bound"] and x["se_z"] < SEL.CONSTRAINED_SE_Z
    demanded, ev = SEL.bound_demanded(prob, seat, f, seat.params.index("cg_offset_x"))
    assert not demanded and ev["d_chi2"] < ev["threshold"], ev
    assert above["identified"]
    demanded, ev = SEL.bound_demanded(prob, seat, f, seat.params.index("above_scale"))
    assert not demanded, ev
    drift = next(e for e in C.candidate_library(prob.ctx) if e.name == "parameter:sprung_mass")
    at_nominal = SEL._as_fit(prob, [(drift, (1.0,))])
    demanded, ev = SEL.bound_demanded(prob, drift, at_nominal, 0)
    assert demanded and ev["d_chi2"] > 10 * ev["threshold"], ev


def test_a_cushion_replaced_by_a_stiff_seat_mount_is_a_seat_not_a_drift():
    """Draw 14 of the 40-draw suite (seed 2026): the sprung mass 0.76 x nominal and a seat mass of 10.9 kg carrying
    the buttocks on a mount 11 x k5 stiff (damping ratio 0.37), heave ``floor/pad`` magnitude alone,
    2.3 % noise, 40 and 120 mm/s.  The data see the occupant on a support far stiffer than the cushion, not the seat's
    mass (its profile is flat from 0 to 35 kg): holding the seat's mass and mount compliance at 0 with
    the cushion free to go rigid cost chi2 0.2, so the seat was "not shown" and the answer was the
    drift with a lower-torso damping at its bound, the seat 9.1 behind in BIC.  A cushion beyond a
    stiffness drift's range is no drift (``absent_range``): holding it within that range costs far
    more than the threshold, and the reduced form ``seat_mass`` (4 parameters, not 7) is named beside
    the drift, its parameters stated as not identified."""
    from pipeline.discrepancy import select as SEL

    effects = [car.Hidden("drift", "sprung_mass", {"parameter": "sprung_mass", "axle": "both", "factor": 0.7612239663831333}),
               car.Hidden("seat", "mass_carries_buttocks", {"mass_kg": 10.924616714459937,
                                                            "stiffness_x_k5": 10.968143070101148,
                                                            "damping_ratio": 0.36728628486012455})]
    case = refcar.Case(effects=effects, kind="effect", occupant="human", modes=("heave",),
                       paths={"heave": ("floor/pad",)}, noise=0.02265914241074147, with_phase=False,
                       with_coherence=False, velocity_levels_mm_s=(40.0, 120.0), jitter=False,
                       frequencies=refcar.FREQUENCIES, seed=1196445187)
    res = run(refcar.measured_table(case), "human", Settings(n_bootstrap=3))
    assert sorted(C.family_of(n) for n in res["effects"]) == ["parameter:sprung_mass", "seat_cushion_mode"], \
        res["verdict"]
    assert res["final_gap"]["ratio"] < 1.5 < res["baseline_gap"]["ratio"]
    seat_step = next(s for s in res["steps"] if s["kind"] == "structural")
    assert "m_seat" in seat_step["not_identified"] and "not identified" in res["verdict"]
    prob = res["_problem"]
    f = SEL._as_fit(prob, res["_accepted"])
    seat = next(e for e, _ in res["_accepted"] if e.family == "seat_cushion_mode")
    mine = [p for p in SEL.intervals(f, prob.N - len(f.z)) if p["effect"] == seat.name]
    shown, ev = SEL.strength_shown(prob, seat, f, mine)
    assert shown and ev["d_chi2"] > 3 * ev["threshold"], ev
    # without the range, "absent" lets the cushion go rigid and the seat is not shown
    loose = replace(seat, absent_range={})
    shown, ev = SEL.strength_shown(prob, loose, f, mine)
    assert not shown, ev


def test_an_explanation_holds_one_form_of_an_effect():
    """The seat's reduced form is not screened beside the full seat (nor the full beside the reduced);
    another effect is."""
    from pipeline.discrepancy import select as SEL

    ctx = C.Context("human")
    full, red, pt = (C.get_effect(n, ctx) for n in ("seat_cushion_mode", "seat_mass", "powertrain_mass"))
    assert SEL._holds_form([(full, full.absent)], red) and SEL._holds_form([(red, red.absent)], full)
    assert SEL._holds_form([(red, red.absent)], red)
    assert not SEL._holds_form([(red, red.absent)], pt)


def test_a_second_effect_below_the_omnibus_threshold_is_still_found():
    """The independent reference car with a suspension seat (12 kg on mounts 0.12 x k5) and its rear
    unsprung masses 12 % light, heave on three paths: the seat alone leaves a residual the omnibus test
    calls noise, yet the nested test of the unsprung-mass drift (one parameter) sees it, so the search
    goes on past that node and names both."""
    effects = [car.Hidden("seat", "suspension_seat", {"mass_kg": 12.0, "stiffness_x_k5": 0.12, "damping_ratio": 0.15}),
               car.Hidden("drift", "unsprung_mass", {"parameter": "unsprung_mass", "axle": "rear", "factor": 0.88})]
    case = refcar.Case(effects=effects, kind="effect", occupant="human", modes=("heave",),
                       paths={"heave": refcar.DEFAULT_PATHS["heave"]}, noise=0.02, with_phase=False,
                       with_coherence=False, velocity_levels_mm_s=(80.0,), jitter=True,
                       frequencies=refcar.FREQUENCIES, seed=23)
    table = refcar.measured_table(case)
    seat_only = run(table, "human", Settings(n_bootstrap=3, candidates=["seat_cushion_mode"]))
    assert seat_only["effects"] == ["seat_cushion_mode"] and seat_only["final_fingerprint"]["consistent_with_noise"]
    res = run(table, "human", Settings(n_bootstrap=3))
    assert sorted(C.family_of(n) for n in res["effects"]) == ["parameter:rear_unsprung_mass", "seat_cushion_mode"], \
        res["verdict"]


def _heave_case(effects, occupant: str, noise: float, seed: int, modes=("heave",)) -> refcar.Case:
    """A reference-car draw chosen by hand: the default paths of ``modes``, 80 mm/s, no phase."""
    return refcar.Case(effects=effects, kind="effect", occupant=occupant, modes=modes,
                       paths={m: refcar.DEFAULT_PATHS[m] for m in modes}, noise=noise, with_phase=False,
                       with_coherence=False, velocity_levels_mm_s=(80.0,), jitter=True,
                       frequencies=refcar.FREQUENCIES, seed=seed)


def test_a_drift_beyond_a_third_of_a_mass_is_inside_the_candidates_range():
    """The reference car with its pitch inertia 35 % high (the top of the suite's mass and inertia range),
    all four modes: the drift's fit must end inside its plausible range to be named.  With the range at
    0.75-1.33 it ended on the bound, was taken for "this form does not fit", and six other effects were
    named instead."""
    case = _heave_case([car.Hidden("drift", "pitch_inertia", {"parameter": "pitch_inertia", "axle": "both",
                                                              "factor": 1.35})], "ballast:51", 0.02, 31,
                       modes=("heave", "pitch", "roll", "pitch-roll"))
    res = run(refcar.measured_table(case), "ballast:51", Settings(n_bootstrap=3))
    assert res["effects"] == ["parameter:pitch_inertia"], res["verdict"]
    assert res["final_parameters"][0]["value"] == pytest.approx(1.35, abs=0.03)


def test_a_resonance_added_to_the_baseline_is_fitted_from_every_start():
    """The rear tyres 60 % stiff and a 16 kg seat mass carrying the buttocks on soft mounts (0.28 x k5),
    heave on three paths at 20, 40 and 80 mm/s, 4.3 % noise.  With the seat fitted from the two best of
    its start points only (FULL_STARTS_K off), a front damper drift is named as well."""
    effects = [car.Hidden("drift", "tyre_stiffness", {"parameter": "tyre_stiffness", "axle": "rear", "factor": 1.6}),
               car.Hidden("seat", "mass_carries_buttocks", {"mass_kg": 16.0, "stiffness_x_k5": 0.28, "damping_ratio": 0.08})]
    case = replace(_heave_case(effects, "human", 0.043, 32), velocity_levels_mm_s=(20.0, 40.0, 80.0))
    res = run(refcar.measured_table(case), "human", Settings(n_bootstrap=3))
    assert sorted(C.family_of(n) for n in res["effects"]) == ["parameter:rear_tyre_stiffness", "seat_cushion_mode"], \
        res["verdict"]
    assert res["final_gap"]["ratio"] < 1.5


def test_a_whole_explanation_as_good_as_the_answer_is_stated_with_what_would_separate_them():
    """An 80 kg single-mount powertrain at 16 Hz, heave on three paths, 3 % noise: on one mode a drift of
    the sprung mass and a drift of the roll inertia fit it as well as the full powertrain form (6
    parameters), and the search's least BIC is theirs.
    The answer must then say that the powertrain alone is as good on these data (a whole explanation
    within the BIC margin), with its gap and the measurement that would separate the two; and never
    state as a whole-explanation alternative the answer with an effect added, taken away or swapped."""
    from pipeline.discrepancy.report import verdict_text
    from pipeline.discrepancy.select import AMBIGUITY_DBIC

    pt = car.Hidden("powertrain", "single_mount", {"mass_kg": 80.0, "bounce_hz": 16.0, "damping_ratio": 0.25, "x_m": 0.85})
    table = refcar.measured_table(_heave_case([pt], "ballast:51", 0.03, 43))
    # with the powertrain's reduced form (a vertical mass: 4 parameters, not 6) the powertrain alone
    # has the least BIC, the drifts no longer within the margin ...
    res = run(table, "ballast:51", Settings(n_bootstrap=3))
    assert res["effects"] == ["powertrain_mass"] and not res["alternative_explanations"], res["verdict"]
    # ... so the full form alone, as the library held before, is the case in point
    res = run(table, "ballast:51", Settings(n_bootstrap=3, candidates=_library_without(table, "ballast:51",
                                                                                       "powertrain_mass")))
    named = set(res["effects"])
    alts = res["alternative_explanations"]
    if named != {"powertrain_mode"}:
        assert ["powertrain_mode"] in [a["effects"] for a in alts], res["verdict"]
    assert alts, res["verdict"]
    for a in alts:
        other = set(a["effects"])
        assert abs(a["d_bic_behind"]) <= AMBIGUITY_DBIC
        assert not (other <= named or other >= named)
        assert not (len(other) == len(named) and len(other - named) == 1)
        # where they differ most, over every path of the rig (here a pitch test would tell them apart)
        assert a["gap"] > 0 and abs(a["separated_by"]["difference_ln"]) > 0
        assert " + ".join(a["effects"]) in res["verdict"] and " + ".join(a["effects"]) in verdict_text(res)


def test_a_swap_is_screened_with_the_rest_of_the_explanation_free_to_first_order():
    """A strut mount (2.9e6 / 3.2e5 N/m) hidden with a 171 kg powertrain on pitching mounts at 14.3 Hz,
    heave on three paths, 1.9 % noise (draw 52 of the bench's seed).  The answer's second step is a
    front-spring drift; the strut mount, swapped for it, fits within 6 in BIC.  Screened with the
    powertrain held at its values it came 61 behind and was never refitted, so nothing said that the
    strut mount explains the data as well; screened with the powertrain free to first order
    (:func:`rest_basis`) it comes second, is refitted, and the truth is named or stated."""
    from .suite import judge_answer

    effects = [car.Hidden("top_mount", "strut_mount", {"front_n_m": 2.8834e6, "rear_n_m": 3.2102e5}),
               car.Hidden("powertrain", "pitching_mounts", {"mass_kg": 171.17, "bounce_hz": 14.262,
                                                           "damping_ratio": 0.18612, "x_m": 0.77326,
                                                           "half_spacing_m": 0.20344, "gyration_m": 0.32703})]
    case = replace(_heave_case(effects, "ballast:51", 0.019347, 736855770), with_phase=True)
    res = run(refcar.measured_table(case), "ballast:51", Settings(n_bootstrap=3))
    assert judge_answer(case, res) in ("exact", "alternative"), res["verdict"]


def test_two_effects_swapped_for_one_are_stated_when_they_fit_as_well():
    """A tyre-stiffness drift of +54 % with tyre dampers of 1,129 / 749 N s/m, heave, ``floor/pad``
    magnitude alone, 4.5 % noise (draw 11 of the bench's seed).  The least BIC found is three drifts
    (both unsprung masses, the tyre stiffness); the truth, the tyre stiffness with a tyre damper, is
    1.8 behind, but it replaces two of the answer's effects by one, which no one-for-one swap and no
    step of the search compares.  The two-for-one swaps (:func:`select._pair_swaps`) must find it and
    the answer state it as an explanation as good on these data."""
    from pipeline.discrepancy.select import AMBIGUITY_DBIC

    from .suite import judge_answer

    effects = [car.Hidden("drift", "tyre_stiffness", {"parameter": "tyre_stiffness", "axle": "both",
                                                      "factor": 1.544158641555865}),
               car.Hidden("tyre_damping", "per_axle", {"front_ns_m": 1128.65708514204,
                                                       "rear_ns_m": 748.920755472694})]
    case = replace(_heave_case(effects, "ballast:51", 0.04537408083385845, 1897004125),
                   paths={"heave": ("floor/pad",)}, jitter=False)
    res = run(refcar.measured_table(case), "ballast:51", Settings(n_bootstrap=3))
    assert judge_answer(case, res) in ("exact", "alternative"), res["verdict"]
    if set(res["effects"]) != {"parameter:tyre_stiffness", "tyre_damping"}:
        alt = [a for a in res["alternative_explanations"]
               if set(a["effects"]) == {"parameter:tyre_stiffness", "tyre_damping"}]
        assert alt and abs(alt[0]["d_bic_behind"]) <= AMBIGUITY_DBIC, res["verdict"]
        assert "parameter:tyre_stiffness + tyre_damping" in res["verdict"]


def test_a_swap_asks_what_the_rest_leaves_when_refitted_without_the_effect():
    """A 35.5 kg seat frame on mounts 12x the cushion's stiffness with tyre dampers of 158 / 361 N s/m,
    human occupant, heave on three paths with phase, 3.2 % noise (draw 5 of the bench's seed).  The
    search ends at the seat with a front-tyre-stiffness drift, the seat's form bent (its centre on its
    bound).  Without the drift, the seat held at the values fitted beside it leaves a residual on the
    seat path alone, whose fingerprint rules out every body effect, the tyre damper included; the seat
    refitted without the drift leaves one on the body paths too.  A swap must screen what either
    residual admits: the tyre damper then replaces the drift (BIC lower by about 12) and the answer is
    the truth."""
    from .suite import judge_answer

    effects = [car.Hidden("seat", "frame_under_cushion", {"mass_kg": 35.53155385742758,
                                                          "stiffness_x_k5": 12.041193177345818,
                                                          "damping_ratio": 0.22325371363638447,
                                                          "gyration_pitch_m": 0.375963417905699,
                                                          "gyration_roll_m": 0.3907908297572815}),
               car.Hidden("tyre_damping", "per_axle", {"front_ns_m": 158.41367424404174,
                                                       "rear_ns_m": 361.2530466515112})]
    case = replace(_heave_case(effects, "human", 0.03150919923103248, 441193747), with_phase=True, jitter=False)
    res = run(refcar.measured_table(case), "human", Settings(n_bootstrap=3))
    assert judge_answer(case, res) == "exact", res["verdict"]


def test_an_effect_whose_strength_ran_to_absent_at_the_explanations_fit_fails_its_confirmation(ctx, skeleton):
    """A hidden 140 kg powertrain at 13 Hz, and an explanation holding it at its true values with a tyre
    damper at "absent" beside it.  The confirmation must drop the tyre damper and say that its strength
    ran to "absent" at the explanation's fit (on the bench, friction on 14 paths was answered with a
    powertrain of 2.4 kg and a top mount of tau 3e-12 s, both confirmed because the rest refitted
    without them lost more than the threshold), and keep the powertrain."""
    from pipeline.discrepancy import select as SEL

    pt, td = C.get_effect("powertrain_mode", ctx), C.get_effect("tyre_damping", ctx)
    truth = (pt, (140.0, 13.0, 0.1, 1.0, 60.0, 0.0))
    prob = SEL.Problem(S.synthesise(ctx, [truth], skeleton, sigma=0.03, seed=5), "ballast:51")
    effects = [truth, (td, tuple(td.absent))]
    f = SEL._as_fit(prob, effects)
    rejected = []
    best, evidence = SEL._confirm(prob, SEL.Node(effects, f.chi2, f), SEL.Settings(n_bootstrap=0),
                                  np.random.default_rng(0), rejected, C.candidate_library(ctx))
    assert [e.name for e, _ in best.effects] == ["powertrain_mode"]
    (why,) = [r["reason"] for r in rejected if r["effect"] == "tyre_damping"]
    assert "its strength ran to 'absent' at the explanation's fit" in why


@pytest.mark.parametrize("front, rear, merged", [(1.4, 1.4, True), (1.4, 1.0, False)])
def test_a_front_and_rear_drift_that_do_not_differ_are_merged_at_confirmation(ctx, skeleton, front, rear, merged):
    """All dampers 40 % stronger, offered as a front and a rear drift: each half's removal costs far
    more than the threshold, yet the two do not differ beyond noise, so the confirmation merges them
    into parameter:damping and says why; front dampers alone 40 % stronger stay split (merging them
    costs thousands in chi2)."""
    from pipeline.discrepancy import select as SEL

    fd, rd = C.get_effect("parameter:front_damping", ctx), C.get_effect("parameter:rear_damping", ctx)
    truth = [(fd, (front,)), (rd, (rear,))]
    prob = SEL.Problem(S.synthesise(ctx, truth, skeleton, sigma=0.03, seed=4), "ballast:51")
    f = SEL.fit(prob, truth, None)
    rejected = []
    best, _ = SEL._confirm(prob, SEL.Node(list(f.effects), f.chi2, f), SEL.Settings(n_bootstrap=0),
                           np.random.default_rng(0), rejected, C.candidate_library(ctx))
    names = sorted(e.name for e, _ in best.effects)
    if merged:
        assert names == ["parameter:damping"]
        assert best.effects[0][1][0] == pytest.approx(1.4, abs=0.02)
        why = [r["reason"] for r in rejected if r["effect"] == "parameter:front_damping"]
        assert why and "merged with parameter:rear_damping into parameter:damping" in why[0]
    else:
        assert names == ["parameter:front_damping"]   # the rear at nominal fails its own removal test
        assert not any("merged" in r["reason"] for r in rejected)


def test_an_effect_stuck_in_a_poor_basin_is_re_seated_by_the_swaps(ctx, skeleton):
    """A hidden 140 kg powertrain at 13 Hz, and an explanation holding a powertrain refitted from a start
    in the wrong basin (60 kg at 6 Hz: it stays near 17 Hz, its damping and offset on their bounds, chi2
    tens of times noise).  The swaps must offer the powertrain "swapped" for itself, fitted afresh from
    its own starts, far ahead in BIC and near the truth; the step's alternatives must not list it."""
    from pipeline.discrepancy import select as SEL

    pt = C.get_effect("powertrain_mode", ctx)
    truth = (pt, (140.0, 13.0, 0.1, 1.0, 60.0, 0.0))
    prob = SEL.Problem(S.synthesise(ctx, [truth], skeleton, sigma=0.03, seed=5), "ballast:51")
    settings = SEL.Settings(n_bootstrap=0)
    stuck = SEL._refit(prob, [(pt, (60.0, 6.0, 0.3, 0.5, 8.0, 0.1))], settings)
    assert stuck.chi2 > 10 * prob.N    # the premise: a poor basin, noise alone is chi2 ~ N
    lib = C.candidate_library(ctx)
    (behind, node), = [(b, n) for b, a, n in SEL._swaps(prob, stuck, (pt,), settings, lib) if a.name == pt.name]
    assert behind < -10 * prob.N
    m, f = node.fit.values("powertrain_mode")[:2]
    assert m == pytest.approx(140.0, rel=0.05) and f == pytest.approx(13.0, rel=0.02)
    assert "powertrain_mode" not in [a["effect"] for a in SEL._alternatives(prob, stuck, pt, settings, lib)]
