"""Psychophysical model shape, sheet tokens, CLI wiring and the report figures (SIMULATED data)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from pipeline.io.ratings import parse_rating
from pipeline.simulate import psychophysics as psy


def test_sensitivity_shapes_follow_the_thesis_findings():
    p = psy.load_params()
    f = np.arange(1.0, 15.01, 0.25)
    heave = psy.sensitivity("heave", f, p)
    assert 4.0 <= f[np.argmax(heave)] <= 6.0                       # heave most sensitive near 5 Hz
    pitch = psy.sensitivity("pitch", f, p)
    assert pitch[f <= 5].min() > pitch[f >= 8].max()               # pitch high below 5-6 Hz
    roll = psy.sensitivity("roll", f, p)
    assert roll[f <= 4].min() > roll[f >= 6].max()                 # roll highest below 4 Hz


def test_stevens_law_person_variation_and_noise_free_monotonic():
    p = psy.load_params()
    rng = np.random.default_rng(0)
    folk = [psy.person_parameters(f"X{i}", rng, p) for i in range(50)]
    ks, ns = np.array([q["k"] for q in folk]), np.array([q["n"] for q in folk])
    assert ks.std() > 0 and ns.std() > 0
    a = np.array([0.1, 0.25, 0.4, 0.63, 1.0])
    psi = [psy.expected_rating(folk[0], "heave", 5.0, x, p) for x in a]
    assert np.all(np.diff(psi) > 0)
    # Stevens: log psi is linear in log a with slope n
    slope = np.polyfit(np.log(a), np.log(psi), 1)[0]
    assert slope == pytest.approx(folk[0]["n"], rel=1e-9)


def test_every_token_is_valid_on_the_sheet_contract():
    p = psy.load_params()
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(3000):
        r = float(rng.choice(np.arange(0.5, 5.51, 0.5)))
        tok = psy.token(r, rng, p)
        seen.add(tok)
        v = parse_rating(tok)
        assert v is None and tok in ("", "NR", "-") or v == r, (r, tok, v)
    assert {"3+", "4-", "3.5", "NR"} <= seen


def test_cli_registers_simulate_study_and_refuses_existing_exports(tmp_path, capsys):
    from pipeline.errors import InputError
    from pipeline.simulate.cli import add_subcommands
    from pipeline.simulate.study import write_study

    write_study(tmp_path / "raw", participants=1, characterisation_hz=(3.0,), characterisation_modes=("heave",),
                exposure_frequencies={"heave": (5.0,)}, levels=(1,))
    parser = argparse.ArgumentParser()
    add_subcommands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["simulate-study", "--raw", str(tmp_path / "raw"), "--participants", "6", "--seed", "2"])
    assert args.participants == 6 and args.seed == 2
    with pytest.raises(InputError, match="immutable"):
        args.func(args)
    bad = parser.parse_args(["simulate-study", "--raw", str(tmp_path / "new"), "--participants", "25"])
    with pytest.raises(InputError):
        bad.func(bad)
