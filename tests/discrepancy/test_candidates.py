"""The candidate forms against the independent reference car (tests/discrepancy/refcar).

Where a reference-car variant lies inside a candidate's family, the candidate at the matching
values must give the reference car's transmissibility on every path: the candidate can represent
the physics, not only its own template.  The reference car is written with its own matrices and
imports nothing from the pipeline.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from refcar import car  # noqa: E402

from pipeline.discrepancy import candidates as C  # noqa: E402
from pipeline.discrepancy import evaluate as V  # noqa: E402
from pipeline.discrepancy.gap import normalise  # noqa: E402

from . import synthetic as S  # noqa: E402

FREQS = np.round(np.arange(0.5, 20.01, 0.5), 3)
PATHS = {"heave": ("floor/pad", "seat/pad", "seat/floor"),
         "pitch": ("floor_pitch/pad_pitch", "floor/pad_pitch", "seat/floor_pitch"),
         "roll": ("floor_roll/pad_roll", "floor/pad_roll", "seat/floor_roll")}


def candidate_response(occupant, steps):
    ctx = C.Context(occupant)
    d = normalise(S.design(FREQS, (80.0,), PATHS).assign(magnitude=1.0))
    rm = V.realise(ctx, [(C.get_effect(name, ctx), vals) for name, vals in steps])
    return d, V.predict(rm, V.make_groups(d, rm.asm.outputs), len(d))


def worst(occupant, steps, hidden):
    """Largest |H_candidate / H_reference - 1| over every path, mode and frequency (complex)."""
    d, H = candidate_response(occupant, steps)
    model = car.build_model(occupant, hidden)
    out = 0.0
    for (mode, path), sub in d.groupby(["mode", "path"]):
        ref = car.frequency_response(model, mode, [path], sub["frequency_hz"].to_numpy())[path]
        out = max(out, float(np.max(np.abs(H[sub.index] / ref - 1))))
    return out


def seat_values(occupant, m, stiffness_x_k5, zeta, above, rho_pitch, rho_roll):
    """The seat candidate's values for the reference car's seat mount (total k = stiffness_x_k5 * k5, c from
    the damping ratio on the seat mass plus the occupant's, :func:`refcar.car.mount_elements`)."""
    k, c = car.mount_elements(m, car.occupant_mass(occupant), stiffness_x_k5, zeta)
    ctx = C.Context(occupant)
    return (m, ctx.k5 / k, c / (ctx.c5 * k / ctx.k5), above, rho_pitch, rho_roll, 0.0)


@pytest.mark.parametrize("occupant", ["ballast:51", "human"])
def test_pitching_powertrain_is_the_reference_cars_pitching_mounts(occupant):
    m, f, zeta, x, rho = 150.0, 11.0, 0.1, 1.1, 0.3
    hidden = [car.Hidden("powertrain", "pitching_mounts", {"mass_kg": m, "bounce_hz": f, "damping_ratio": zeta,
                                                           "x_m": x, "half_spacing_m": C.PT_MOUNT_HALF_X,
                                                           "gyration_m": rho})]
    f_pitch = f * C.PT_MOUNT_HALF_X / rho            # k d^2 / (m rho^2) = (2 pi f d / rho)^2
    assert worst(occupant, [("powertrain_mode", (m, f, zeta, x, f_pitch, 0.0))], hidden) < 1e-6
    # and the change it makes is large: the comparison can fail
    assert worst(occupant, [], hidden) > 0.1


def test_powertrain_that_does_not_pitch_is_the_single_mount():
    m, f, zeta, x = 120.0, 13.0, 0.15, 0.9
    hidden = [car.Hidden("powertrain", "single_mount", {"mass_kg": m, "bounce_hz": f, "damping_ratio": zeta, "x_m": x})]
    assert worst("ballast:51", [("powertrain_mode", (m, f, zeta, x, 60.0, 0.0))], hidden) < 0.01
    assert worst("ballast:51", [("powertrain_mode", (m, f, zeta, x, 9.0, 0.0))], hidden) > 0.02
    # the reduced form, a vertical mass, is the single mount with four parameters
    assert worst("ballast:51", [("powertrain_mass", (m, f, zeta, x))], hidden) < 0.01


@pytest.mark.parametrize("occupant", ["ballast:51", "human"])
def test_seat_frame_is_the_reference_cars_frame_under_cushion(occupant):
    m, kx, zeta, rp, rr = 14.0, 3.0, 0.2, 0.35, 0.5
    hidden = [car.Hidden("seat", "frame_under_cushion", {"mass_kg": m, "stiffness_x_k5": kx, "damping_ratio": zeta,
                                                         "gyration_pitch_m": rp, "gyration_roll_m": rr})]
    assert C.SEAT_MOUNT_HALF_X == C.SEAT_MOUNT_HALF_Y == car.FRAME_MOUNT_OFFSET
    vals = seat_values(occupant, m, kx, zeta, 1.0, rp, rr)
    assert worst(occupant, [("seat_cushion_mode", vals)], hidden) < 1e-6
    assert worst(occupant, [], hidden) > 0.1


@pytest.mark.parametrize("variant,candidate", [("damper_bush", "top_mount_stiffness"), ("strut_mount", "strut_top_mount")])
def test_top_mounts_are_the_reference_cars_mounts(variant, candidate):
    kf, kr = 0.4e6, 1.5e6
    hidden = [car.Hidden("top_mount", variant, {"front_n_m": kf, "rear_n_m": kr})]
    ctx = C.Context("human")
    vals = (ctx.strut_damping["FL"] / kf, ctx.strut_damping["RL"] / kr)
    assert worst("human", [(candidate, vals)], hidden) < 1e-6
    other = "strut_top_mount" if candidate == "top_mount_stiffness" else "top_mount_stiffness"
    assert worst("human", [(other, vals)], hidden) > 0.01   # the two forms differ


def test_tyre_damping_per_axle_is_the_reference_cars():
    hidden = [car.Hidden("tyre_damping", "per_axle", {"front_ns_m": 1500.0, "rear_ns_m": 200.0})]
    assert worst("ballast:51", [("tyre_damping", (1500.0, 200.0))], hidden) < 1e-6
    assert worst("ballast:51", [("tyre_damping", (850.0, 850.0))], hidden) > 0.01


@pytest.mark.parametrize("occupant", ["ballast:51", "human"])
def test_seat_mass_that_carries_the_occupant_is_the_frame_under_a_rigid_cushion(occupant):
    """The reference car's seat mass carrying the occupant (the cushion's compliance in its mount, the
    human's lower torso on it through the buttocks): the frame with ``above`` at its bound (1000) and
    radii at theirs (the mass turns with the floor)."""
    m, kx, zeta = 12.0, 0.5, 0.15
    hidden = [car.Hidden("seat", "mass_carries_buttocks", {"mass_kg": m, "stiffness_x_k5": kx, "damping_ratio": zeta})]
    vals = seat_values(occupant, m, kx, zeta, 1000.0, 0.01, 0.01)
    assert worst(occupant, [("seat_cushion_mode", vals)], hidden) < 0.01
    assert worst(occupant, [("seat_mass", vals[:4])], hidden) < 0.01   # the reduced form: 4 parameters
    assert worst(occupant, [], hidden) > 0.1


@pytest.mark.parametrize("occupant", ["ballast:51", "human"])
def test_suspension_seat_is_a_frame_on_soft_mounts_that_turns_with_the_floor(occupant):
    """The reference car's suspension seat (one soft mount, a linkage holding it parallel to the floor):
    the frame on mounts 0.1 x k5 with radii at their lower bound (its rotation follows the floor's)."""
    m, kx, zeta = 20.0, 0.1, 0.1
    hidden = [car.Hidden("seat", "suspension_seat", {"mass_kg": m, "stiffness_x_k5": kx, "damping_ratio": zeta})]
    vals = seat_values(occupant, m, kx, zeta, 1.0, 0.01, 0.01)
    assert worst(occupant, [("seat_cushion_mode", vals)], hidden) < 0.01
    assert worst(occupant, [("seat_mass", vals[:4])], hidden) < 0.01
    assert worst(occupant, [], hidden) > 0.1


def test_a_reduced_form_holds_its_parameters_and_keeps_the_rest_of_the_form():
    """:func:`candidates.reduced_form`: the held parameters gone from the free ones, strength, bounds,
    ranges and starts following the kept ones, the same family; and a frame that pitches is not the
    reduced form (so the comparison above can fail)."""
    ctx = C.Context("human")
    full, red = C.get_effect("seat_cushion_mode", ctx), C.get_effect("seat_mass", ctx)
    assert red.params == ("m_seat", "compliance_ratio", "mount_damping_scale", "above_scale")
    assert red.family == full.family == "seat_cushion_mode" and red.form_of == "seat_cushion_mode"
    assert [red.params[j] for j in red.strength] == ["m_seat", "compliance_ratio"]
    assert [red.params[j] for j in red.bound_ok] == ["above_scale"]
    assert {red.params[j]: r for j, r in red.absent_range.items()} == {"above_scale": C.PARAMETER_BOUNDS["k"]}
    assert red.bounds == full.bounds[:4] and red.absent == full.absent[:4] and red.k == 4
    assert len(red.starts) == len(set(red.starts)) and all(len(st) == 4 for st in red.starts)
    pt = C.get_effect("powertrain_mass", ctx)
    assert pt.params == ("m_pt", "f_pt", "zeta_pt", "x_pt") and pt.family == "powertrain_mode"
    with pytest.raises(ValueError, match="cannot hold"):
        C.reduced_form(full, "x", {"no_such": 1.0}, "")
    hidden = [car.Hidden("seat", "frame_under_cushion", {"mass_kg": 14.0, "stiffness_x_k5": 3.0, "damping_ratio": 0.2,
                                                         "gyration_pitch_m": 0.35, "gyration_roll_m": 0.5})]
    vals = seat_values("human", 14.0, 3.0, 0.2, 1.0, 0.35, 0.5)
    assert worst("human", [("seat_mass", vals[:4])], hidden) > 0.01


def test_merged_drift_is_the_one_drift_covering_a_front_and_a_rear_half():
    assert C.merged_drift("parameter:front_damping", "parameter:rear_damping") == "parameter:damping"
    assert C.merged_drift("parameter:rear_tyre_stiffness", "parameter:front_tyre_stiffness") == "parameter:tyre_stiffness"
    assert C.merged_drift("parameter:front_suspension_stiffness", "parameter:rear_suspension_stiffness") == \
        "parameter:suspension_stiffness"
    # different attributes, overlapping parts, no parameter of both, or not drifts: nothing to merge into
    assert C.merged_drift("parameter:front_damping", "parameter:rear_suspension_stiffness") is None
    assert C.merged_drift("parameter:damping", "parameter:front_damping") is None
    assert C.merged_drift("parameter:front_unsprung_mass", "parameter:rear_unsprung_mass") is None
    assert C.merged_drift("tyre_damping", "parameter:damping") is None
