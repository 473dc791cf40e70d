"""Checks of the independent reference car (tests/discrepancy/refcar): baseline, time domain,
friction, limits of every variant, draws and noise."""

from __future__ import annotations

import ast
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import refcar  # noqa: E402
from refcar import car, timedomain  # noqa: E402

from pipeline.dynamics import assemble, build_model, transmissibility  # noqa: E402
from pipeline.dynamics.paths import resolve_path  # noqa: E402

F = np.asarray(refcar.FREQUENCIES)
OCCUPANTS = ("human", "ballast:51")
ALL_PATHS = {m: p + (("seat_pitch/pad_pitch",) if m == "pitch" else ()) for m, p in refcar.DEFAULT_PATHS.items()}


def responses(model, paths=ALL_PATHS, f=F):
    return {(m, p): h for m, ps in paths.items() for p, h in car.frequency_response(model, m, ps, f).items()}


def max_rel(a: dict, b: dict) -> float:
    return max(float(np.max(np.abs(a[k] / b[k] - 1))) for k in a)


# --------------------------------------------------------------------------- 1. baseline

@pytest.mark.parametrize("occupant", OCCUPANTS)
def test_null_car_equals_pipeline_dynamics_integrated_10dof(occupant):
    asm = assemble(build_model("integrated_10dof", occupant=occupant))
    ours = responses(car.build_model(occupant))
    for (mode, path), h in ours.items():
        num, den = resolve_path(path, mode, asm.outputs)
        theirs = transmissibility(asm, F, mode, num, den)
        assert np.max(np.abs(h / theirs - 1)) < 1e-8, (occupant, mode, path)


# --------------------------------------------------------------------------- 2. time domain, no friction

def _time_domain_paths(model, modes=refcar.ALL_MODES, f=F, velocity_mm_s=80.0):
    patterns = np.concatenate([np.tile(car.MODES[m], (f.size, 1)) for m in modes])
    ff = np.tile(f, len(modes))
    runs = timedomain.sine_runs(model, patterns, ff, refcar.pad_amplitude_m(ff, velocity_mm_s), harmonics=(1, 3))
    X, U = runs.at(1)
    out = {}
    for i, m in enumerate(modes):
        sl = slice(i * f.size, (i + 1) * f.size)
        H = car.paths_from_motion(model, m, refcar.DEFAULT_PATHS[m], X[sl], U[sl], 2j * np.pi * ff[sl])
        out.update({(m, p): h for p, h in H.items()})
    return out, runs


@pytest.mark.parametrize("occupant, effects", [
    ("ballast:51", []),
    ("human", []),
    ("human", [car.Hidden("seat", "frame_under_cushion", {"mass_kg": 15.0, "stiffness_x_k5": 2.0, "damping_ratio": 0.1,
                                                          "gyration_pitch_m": 0.3, "gyration_roll_m": 0.2}),
               car.Hidden("powertrain", "pitching_mounts", {"mass_kg": 150.0, "bounce_hz": 11.0, "damping_ratio": 0.1,
                                                            "x_m": 1.0, "half_spacing_m": 0.25, "gyration_m": 0.25}),
               car.Hidden("tyre_damping", "per_axle", {"front_ns_m": 500.0, "rear_ns_m": 1500.0})]),
])
def test_time_domain_without_friction_equals_frequency_response(occupant, effects):
    model = car.build_model(occupant, effects)
    td, _ = _time_domain_paths(model)
    fd = responses(model, refcar.DEFAULT_PATHS)
    for k in fd:
        assert np.max(np.abs(np.abs(td[k]) / np.abs(fd[k]) - 1)) < 0.005, k
        assert np.max(np.abs(np.angle(td[k] / fd[k], deg=True))) < 1.0, k


# --------------------------------------------------------------------------- 3. friction

def test_friction_makes_harmonics_and_amplitude_dependence():
    f = np.array([1.0, 1.5, 2.0, 2.5, 3.0])
    levels = (40.0, 80.0, 120.0)
    floor = car.build_model("ballast:51").outputs["floor"].a
    results = {}
    for force in (0.0, 120.0):
        model = car.build_model("ballast:51", [car.Hidden("friction", "coulomb", {"front_n": force, "rear_n": force})])
        ff = np.tile(f, len(levels))
        v = np.repeat(levels, f.size)
        runs = timedomain.sine_runs(model, np.tile(car.MODES["heave"], (ff.size, 1)), ff,
                                    refcar.pad_amplitude_m(ff, v), harmonics=(1, 3))
        (X1, U1), (X3, _) = runs.at(1), runs.at(3)
        z1, z3 = (X1 @ floor).reshape(len(levels), f.size), (X3 @ floor).reshape(len(levels), f.size)
        results[force] = (9 * np.abs(z3 / z1), z1 / U1[:, 0].reshape(len(levels), f.size))
    third_0, H_0 = results[0.0]
    third, H = results[120.0]
    assert np.all(third_0 < 1e-6)                      # numerical floor without friction
    assert np.all((third[1] > 0.01) & (third[1] < 0.3)), third[1]   # 80 mm/s: a few per cent
    # amplitude dependence beyond 3 x the largest noise (5 %), and none without friction
    assert np.max(np.abs(np.log(np.abs(H[0] / H[2])))) > 0.15
    assert np.max(np.abs(H_0[0] / H_0[2] - 1)) < 1e-6


def test_friction_converges_in_the_step():
    model = car.build_model("human", [car.Hidden("friction", "coulomb", {"front_n": 120.0, "rear_n": 60.0})])
    f = np.array([1.0, 2.5, 6.0, 12.0, 18.0])
    amp = refcar.pad_amplitude_m(f, 40.0)
    pattern = np.tile(car.MODES["heave"], (f.size, 1))
    coarse = timedomain.sine_runs(model, pattern, f, amp).at(1)[0]
    fine = timedomain.sine_runs(model, pattern, f, amp, step_s=timedomain.STEP_S / 2).at(1)[0]
    i = model.dofs.index("body.z")
    assert np.max(np.abs(coarse[:, i] / fine[:, i] - 1)) < 0.005


def test_friction_is_converged_to_coulomb_in_the_regularisation():
    """The tanh law's v0 is numerics: halving it moves the floor's heave (a measured response) by < 0.5 %
    where the creep it allows shows most, pitch runs at the lowest level, 20 mm/s (measured: 0.18 %;
    at the first v0 of 1 mm/s, 3.1 %)."""
    model = car.build_model("ballast:51", [car.Hidden("friction", "coulomb", {"front_n": 219.0, "rear_n": 82.0})])
    f = np.array([1.0, 3.0, 6.0, 10.0, 15.0, 20.0])
    amp = refcar.pad_amplitude_m(f, 20.0)
    pattern = np.tile(car.MODES["pitch"], (f.size, 1))
    X = timedomain.sine_runs(model, pattern, f, amp).at(1)[0]
    X_half = timedomain.sine_runs(model, pattern, f, amp, v0=timedomain.FRICTION_V0 / 2).at(1)[0]
    floor = model.outputs["floor"].a
    assert np.max(np.abs(np.log(np.abs((X @ floor) / (X_half @ floor))))) < 0.005


def test_friction_table_comes_from_the_time_domain():
    effect = car.Hidden("friction", "coulomb", {"front_n": 150.0, "rear_n": 150.0})
    case = refcar.Case(effects=[effect], kind="effect", occupant="ballast:51", modes=("heave",),
                       paths={"heave": ("floor/pad", "seat/floor")}, noise=0.0, with_phase=True, with_coherence=False,
                       velocity_levels_mm_s=(40.0, 120.0), jitter=False, frequencies=(2.0, 5.0), seed=3)
    table = refcar.measured_table(case)
    for level in case.velocity_levels_mm_s:
        truth = refcar.truth_frequency_response(case, "heave", velocity_mm_s=level)
        rows = table[np.isclose(table.input_amplitude_mm, refcar.input_amplitude_mm("heave", table.frequency_hz, level))]
        for p in case.paths["heave"]:
            got = rows[rows.path == p].sort_values("frequency_hz")
            assert np.allclose(got.magnitude, np.abs(truth[p]), rtol=1e-9)
            assert np.allclose(got.phase_deg, np.angle(truth[p], deg=True), atol=1e-7)
    a, b = (refcar.truth_frequency_response(case, "heave", velocity_mm_s=v)["floor/pad"] for v in (40.0, 120.0))
    assert np.max(np.abs(np.log(np.abs(a / b)))) > 0.1


# --------------------------------------------------------------------------- 4. limits of the variants

@pytest.mark.parametrize("occupant", OCCUPANTS)
def test_limits_that_reduce_to_the_null_car(occupant):
    null = responses(car.build_model(occupant))
    zero_tyre = car.Hidden("tyre_damping", "equal", {"front_ns_m": 0.0, "rear_ns_m": 0.0})
    assert max_rel(responses(car.build_model(occupant, [zero_tyre])), null) < 1e-12
    for variant in refcar.VARIANTS["top_mount"]:
        stiff = car.Hidden("top_mount", variant, {"front_n_m": 1e13, "rear_n_m": 1e13})
        assert max_rel(responses(car.build_model(occupant, [stiff])), null) < 1e-5, variant
    for parameter in list(refcar.DRIFT_AXLES) + ["rear_roll_stiffness"]:
        for axle in ("both", "front", "rear"):
            one = car.Hidden("drift", parameter, {"parameter": parameter, "axle": axle, "factor": 1.0})
            assert max_rel(responses(car.build_model(occupant, [one])), null) < 1e-12, (parameter, axle)


@pytest.mark.parametrize("occupant", OCCUPANTS)
def test_stiff_seat_frame_is_a_rigid_mass_on_the_floor(occupant):
    m, rp, rr = 20.0, 0.3, 0.2
    frame = car.Hidden("seat", "frame_under_cushion", {"mass_kg": m, "stiffness_x_k5": 1e4, "damping_ratio": 0.2,
                                                       "gyration_pitch_m": rp, "gyration_roll_m": rr})
    rigid = car.RigidMass(m, *car.SEAT_XY, pitch_inertia=m * rp ** 2, roll_inertia=m * rr ** 2)
    assert max_rel(responses(car.build_model(occupant, [frame])), responses(car.build_model(occupant, rigid=[rigid]))) < 1e-3
    suspension = car.Hidden("seat", "suspension_seat", {"mass_kg": m, "stiffness_x_k5": 1e4, "damping_ratio": 0.1})
    point = car.RigidMass(m, *car.SEAT_XY)
    assert max_rel(responses(car.build_model(occupant, [suspension])),
                   responses(car.build_model(occupant, rigid=[point]))) < 1e-3


def test_massless_seat_mass_on_the_cushion_is_the_null_ballast_car():
    m = 1e-6
    zeta = car.CUSHION_DAMPING / (2 * math.sqrt(car.CUSHION_STIFFNESS * (m + 51.0)))
    seat = car.Hidden("seat", "mass_carries_buttocks", {"mass_kg": m, "stiffness_x_k5": 1.0, "damping_ratio": zeta})
    assert max_rel(responses(car.build_model("ballast:51", [seat])), responses(car.build_model("ballast:51"))) < 1e-6


@pytest.mark.parametrize("variant", ["single_mount", "pitching_mounts"])
def test_stiff_powertrain_mounts_make_a_rigid_mass_on_the_body(variant):
    params = {"mass_kg": 150.0, "bounce_hz": 1e4, "damping_ratio": 0.1, "x_m": 1.1, "half_spacing_m": 0.25,
              "gyration_m": 0.3}
    rigid = car.RigidMass(150.0, 1.1, 0.0, pitch_inertia=150.0 * 0.3 ** 2 if variant == "pitching_mounts" else 0.0)
    for occupant in OCCUPANTS:
        got = responses(car.build_model(occupant, [car.Hidden("powertrain", variant, params)]))
        assert max_rel(got, responses(car.build_model(occupant, rigid=[rigid]))) < 1e-4


def test_effects_change_the_car():
    null = responses(car.build_model("human"))
    for cls, variants in refcar.RANGES.items():
        for variant, ranges in variants.items():
            if cls == "friction":
                continue
            params = {k: r.bands[-1][1] for k, r in ranges.items()}
            if cls == "drift":
                params.update(parameter=variant, axle=refcar.DRIFT_AXLES[variant][0][0])
            got = responses(car.build_model("human", [car.Hidden(cls, variant, params)]))
            assert max_rel(got, null) > 0.05, (cls, variant)


# --------------------------------------------------------------------------- 5. draws and independence

def _check_in_ranges(case):
    assert 0.01 <= case.noise <= 0.05
    for e in case.effects:
        ranges = refcar.RANGES[e.cls][e.variant]
        for name, r in ranges.items():
            assert r.contains(e.params[name]), (e, name)
        if e.cls == "drift":
            assert e.params["parameter"] == e.variant
            assert e.params["axle"] in refcar.DRIFT_AXLES[e.variant][0]
        if (e.cls, e.variant) == ("tyre_damping", "equal"):
            assert e.params["front_ns_m"] == e.params["rear_ns_m"]
    for a in case.artefacts:
        for name, r in refcar.ARTEFACT_RANGES[a.variant].items():
            assert r.contains(a.params[name]), (a, name)
    sizes = refcar.effect_sizes(case)
    assert all(s >= refcar.VISIBLE_X_NOISE * case.noise for s in sizes.values()), (case.label, sizes)
    assert len(sizes) == len(case.effects) + len(case.artefacts)


def test_draws_respect_the_documented_ranges():
    rng = np.random.default_rng(11)
    for cls, variants in refcar.VARIANTS.items():
        for variant in variants:
            for _ in range(3):
                case = refcar.draw_case(rng, cls=cls, variant=variant)
                assert [(e.cls, e.variant) for e in case.effects] == [(cls, variant)]
                _check_in_ranges(case)
    for _ in range(30):
        case = refcar.draw_case(rng)
        _check_in_ranges(case)
        assert len({e.cls for e in case.effects}) == len(case.effects)
        assert {"friction", "top_mount"} - {e.cls for e in case.effects}
    for a in refcar.ARTEFACTS:
        _check_in_ranges(refcar.draw_case(rng, "negative_control", variant=a))


def test_suite_covers_every_class_and_variant_and_is_deterministic():
    suite = refcar.draw_suite(40, seed=2026)
    assert len(suite) == 40
    seen = {(e.cls, e.variant) for c in suite for e in c.effects}
    assert seen == {(c, v) for c, vs in refcar.VARIANTS.items() for v in vs}
    kinds = [c.kind for c in suite]
    assert kinds.count("null") >= 5 and kinds.count("negative_control") >= 2
    assert {a.variant for c in suite for a in c.artefacts} == set(refcar.ARTEFACTS)
    assert sum(len(c.effects) == 2 for c in suite) >= 5
    again = refcar.draw_suite(40, seed=2026)
    assert json.dumps([refcar.describe(c) for c in suite]) == json.dumps([refcar.describe(c) for c in again])
    linear = next(c for c in suite if c.kind == "null")
    assert refcar.measured_table(linear).equals(refcar.measured_table(linear))


def test_the_package_imports_nothing_from_pipeline():
    files = sorted((HERE / "refcar").glob("*.py"))
    assert files
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] if node.level == 0 else []
            else:
                continue
            assert not any(n == "pipeline" or n.startswith("pipeline.") for n in names), (path.name, names)


# --------------------------------------------------------------------------- 6. the measured table and its noise

def test_noise_and_coherence_follow_the_case():
    sigma = 0.03
    case = refcar.Case(effects=[], kind="null", occupant="human", modes=refcar.ALL_MODES, paths=dict(refcar.DEFAULT_PATHS),
                       noise=sigma, with_phase=True, with_coherence=True, velocity_levels_mm_s=(20.0, 40.0, 80.0),
                       jitter=True, frequencies=refcar.FREQUENCIES, seed=5)
    table = refcar.measured_table(case)
    assert list(table.columns) == ["mode", "path", "frequency_hz", "magnitude", "phase_deg", "coherence", "n_blocks",
                                   "input_amplitude_mm"]
    assert len(table) == sum(len(p) for p in case.paths.values()) * F.size * 3
    truth = {(m, p): h for m in case.modes for p, h in refcar.truth_frequency_response(case, m).items()}
    H = np.array([truth[(r.mode, r.path)][int(round(r.frequency_hz / 0.5)) - 1] for r in table.itertuples()])
    ln_err = np.log(table.magnitude.to_numpy() / np.abs(H))
    ph_err = np.angle(np.exp(1j * (np.radians(table.phase_deg.to_numpy()) - np.angle(H))))
    assert abs(ln_err.std() / sigma - 1) < 0.1 and abs(ln_err.mean()) < 0.2 * sigma
    assert abs(ph_err.std() / sigma - 1) < 0.1
    assert np.allclose(table.coherence, 1 / (1 + 2 * 8 * sigma ** 2)) and (table.n_blocks == 8).all()
    # protocol: constant peak velocity, achieved level 78-85 mm/s per 80 nominal, mean |pattern| per mode
    for mode, rows in table.groupby("mode"):
        v = rows.input_amplitude_mm / (1e3 * refcar.pad_amplitude_m(rows.frequency_hz, 1.0) * np.mean(np.abs(car.MODES[mode])))
        level = np.tile([20.0, 40.0, 80.0], len(rows) // 3)
        assert np.all((v / level > 78 / 80 - 1e-9) & (v / level < 85 / 80 + 1e-9))


def test_columns_artefacts_and_single_path_tables():
    rng = np.random.default_rng(4)
    case = refcar.draw_case(rng, "negative_control", variant="path_gain")
    case.noise, case.with_phase, case.with_coherence = 0.0, False, False
    table = refcar.measured_table(case)
    assert list(table.columns) == ["mode", "path", "frequency_hz", "magnitude", "input_amplitude_mm"]
    a = case.artefacts[0].params
    for (mode, path), rows in table.groupby(["mode", "path"]):
        truth = np.abs(refcar.truth_frequency_response(case, mode, [path], rows.frequency_hz.to_numpy())[path])
        expected = (a["gain"] if a["up"] else 1 / a["gain"]) if (mode, path) == (a["mode"], a["path"]) else 1.0
        assert np.allclose(rows.magnitude / truth, expected, rtol=1e-12)
    bump = refcar.Case(effects=[], kind="negative_control", occupant="ballast:51", modes=("heave",),
                       paths={"heave": ("floor/pad",)}, noise=0.0, with_phase=False, with_coherence=False,
                       velocity_levels_mm_s=(80.0,), jitter=False, frequencies=refcar.FREQUENCIES, seed=1,
                       artefacts=[car.Hidden("artefact", "bump", {"mode": "heave", "path": "floor/pad", "height": 0.25,
                                                                  "centre_hz": 5.0, "width_hz": 0.4})])
    t = refcar.measured_table(bump)
    ratio = np.log(t.magnitude.to_numpy() / np.abs(refcar.truth_frequency_response(bump, "heave")["floor/pad"]))
    assert ratio.max() == pytest.approx(0.25) and t.frequency_hz[ratio.argmax()] == 5.0 and ratio[0] < 1e-12
