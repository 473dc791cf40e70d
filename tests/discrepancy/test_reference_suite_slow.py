"""The workflow on draws from the independent reference car (tests/discrepancy/refcar).

The reference car is written without the candidate library: its own matrices, several structural
variants per effect class, Coulomb friction integrated in the time domain.  The confusion matrix by
class and by variant is printed.

Ten draws here (fixed seed, so the outcome is reproducible): forty would take about 14 minutes on this
2-core machine, which beside the rest of the slow suite would take CI past its 30 minutes;
``bench/bench_discrepancy.py`` (``make bench``) runs 150.  What must hold: no draw fails, no null is
given a name (the workflow must not invent an effect where none is), and every target of issue 10
that the ten draws define (the exact set named in 90 % of effect cases, the truth named or among the
stated alternatives in 97 %, ``none`` on 95 % of nulls, the final gap within 1.5 x noise in 90 % of
exact answers; these ten hold no negative control, so "no artefact named" is undefined here and said
so).  On 150 draws the targets are not all reached yet (see the README): ten draws cannot show that.
The negative controls are therefore run on their own: one of each sensor artefact the reference car
has (a narrow bump on one path, one path's calibration gain, one mode's reference gain), none of
which may be named as the vehicle.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from . import refcar
from .suite import TARGETS, rates, report_text, run_suite

pytestmark = pytest.mark.slow
N_DRAWS, SEED = 10, 2026


@pytest.fixture(scope="module")
def suite():
    results = run_suite(refcar.draw_suite(N_DRAWS, seed=SEED), jobs=min(2, os.cpu_count() or 1), n_bootstrap=3)
    return results, rates(results), report_text(results)


def test_no_draw_fails_and_no_null_is_given_a_name(suite, capsys):
    results, rt, text = suite
    with capsys.disabled():
        print("\n" + text)
    assert rt["errors"] == 0, text
    assert not [r for r in results if r["kind"] == "null" and r["named"]], text


def test_targets_of_issue_10_on_these_draws(suite, capsys):
    """Every target of issue 10 that these draws define is met on them; a rate they cannot define (no
    draw of its kind among the ten) is printed as such, not counted as met."""
    results, rt, text = suite
    undefined = [k for k in TARGETS if math.isnan(rt[k])]
    with capsys.disabled():
        print(f"\nnot defined on these {len(results)} draws (no draw of the kind): {', '.join(undefined) or 'none'}")
    assert "exact_rate" not in undefined and "null_none_rate" not in undefined, text   # these at least are measured
    for k, target in TARGETS.items():
        if k not in undefined:
            assert rt[k] >= target, f"{k} = {rt[k]:.1%} (target {target:.0%})\n{text}"


@pytest.fixture(scope="module")
def negative_controls():
    rng = np.random.default_rng(SEED)
    cases = [refcar.draw_case(rng, "negative_control", variant=v) for v in refcar.ARTEFACTS]
    results = run_suite(cases, jobs=min(2, os.cpu_count() or 1), n_bootstrap=3)
    return results, rates(results), report_text(results)


def test_no_sensor_artefact_is_named_as_the_vehicle(negative_controls, capsys):
    """One draw of each of the reference car's sensor artefacts: no vehicle effect named (``none``,
    ``unexplained``, or the measurement's own calibration gain: ``artefact``)."""
    results, rt, text = negative_controls
    with capsys.disabled():
        print("\n" + text)
    assert rt["errors"] == 0 and len(results) == len(refcar.ARTEFACTS), text
    assert rt["negative_unnamed_rate"] >= TARGETS["negative_unnamed_rate"], text
