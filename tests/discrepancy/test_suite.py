"""The suite's judge (tests/discrepancy/suite.py): a negative control counts as not named only when
what is named is that case's own sensor artefact, derived from the hidden truth."""

from __future__ import annotations

from . import refcar
from .refcar import car
from .suite import artefact_names, judge


def _negative(artefact: car.Hidden, paths: dict) -> refcar.Case:
    return refcar.Case(effects=[], kind="negative_control", occupant="ballast:51", modes=tuple(paths), paths=paths,
                       noise=0.02, with_phase=False, with_coherence=False, velocity_levels_mm_s=(80.0,), jitter=False,
                       frequencies=refcar.FREQUENCIES, seed=1, artefacts=[artefact])


def test_a_negative_control_is_judged_by_its_own_artefact():
    heave3 = {"heave": ("floor/pad", "seat/pad", "seat/floor")}
    gain = _negative(car.Hidden("artefact", "path_gain", {"mode": "heave", "path": "seat/pad", "gain": 1.08,
                                                          "up": False}), heave3)
    assert artefact_names(gain) == {"path_gain:heave:seat/pad"}
    assert judge(gain, ["path_gain:heave:seat/pad"], [], True) == "artefact"
    assert judge(gain, ["reference_gain:heave"], [], True) == "named"      # another artefact's name
    assert judge(gain, ["seat_cushion_mode"], [], True) == "named"
    assert judge(gain, [], [], False) == "unexplained"
    lone = _negative(car.Hidden("artefact", "path_gain", {"mode": "heave", "path": "floor/pad", "gain": 1.08,
                                                          "up": True}), {"heave": ("floor/pad",)})
    assert artefact_names(lone) == {"path_gain:heave:floor/pad", "reference_gain:heave"}
    assert judge(lone, ["reference_gain:heave"], [], True) == "artefact"
    ref = _negative(car.Hidden("artefact", "reference_gain", {"mode": "pitch", "gain": 1.1, "up": True}),
                    {m: refcar.DEFAULT_PATHS[m] for m in ("heave", "pitch")})
    assert judge(ref, ["reference_gain:pitch"], [], True) == "artefact"
    assert judge(ref, ["reference_gain:heave"], [], True) == "named"
    bump = _negative(car.Hidden("artefact", "bump", {"mode": "heave", "path": "seat/pad", "height": 0.25,
                                                     "centre_hz": 5.0, "width_hz": 0.4}), heave3)
    assert artefact_names(bump) == set() and judge(bump, ["path_gain:heave:seat/pad"], [], True) == "named"


def test_an_effect_draw_is_an_alternative_when_a_stated_whole_explanation_is_its_truth():
    pt = car.Hidden("powertrain", "single_mount", {"mass_kg": 80.0, "bounce_hz": 16.0, "damping_ratio": 0.25,
                                                  "x_m": 0.85})
    case = refcar.Case(effects=[pt], kind="effect", occupant="ballast:51", modes=("heave",),
                       paths={"heave": ("floor/pad",)}, noise=0.03, with_phase=False, with_coherence=False,
                       velocity_levels_mm_s=(80.0,), jitter=False, frequencies=refcar.FREQUENCIES, seed=1)
    drifts = ["parameter:sprung_mass", "parameter:rear_tyre_stiffness"]
    assert judge(case, drifts, [], True) == "wrong"
    assert judge(case, drifts, [], True, (["powertrain_mode"],)) == "alternative"
    # a stated explanation that is not the exact set (the truth and more) does not count
    assert judge(case, drifts, [], True, (["powertrain_mode", "parameter:sprung_mass"],)) == "wrong"
    assert judge(case, ["powertrain_mode"], [], True, (drifts,)) == "exact"


def test_an_effect_draw_is_an_alternative_when_one_reading_of_the_steps_is_its_truth():
    """"A + B or C" reads as A + B or A + C: the truth A + C is among the stated readings; "A or C"
    is not A + C, and a name outside every reading's truth stays wrong."""
    pt = car.Hidden("powertrain", "single_mount", {"mass_kg": 80.0, "bounce_hz": 16.0, "damping_ratio": 0.25,
                                                  "x_m": 0.85})
    mass = car.Hidden("drift", "sprung_mass", {"parameter": "sprung_mass", "axle": "both", "factor": 0.85})
    case = refcar.Case(effects=[pt, mass], kind="effect", occupant="ballast:51", modes=("heave",),
                       paths={"heave": ("floor/pad",)}, noise=0.03, with_phase=False, with_coherence=False,
                       velocity_levels_mm_s=(80.0,), jitter=False, frequencies=refcar.FREQUENCIES, seed=1)
    named = ["powertrain_mode", "parameter:rear_tyre_stiffness"]
    assert judge(case, named, [[], []], True) == "wrong"
    assert judge(case, named, [[], ["parameter:tyre_stiffness", "parameter:sprung_mass"]], True) == "alternative"
    assert judge(case, named, [["parameter:sprung_mass"], []], True) == "wrong"       # a swap of the wrong step
    assert judge(case, ["powertrain_mode"], [["parameter:sprung_mass"]], True) == "wrong"   # "A or C" is not A + C
    assert judge(case, ["powertrain_mode", "parameter:sprung_mass"], [["seat_cushion_mode"], []], True) == "exact"
