"""The workflow on draws from the independent reference car (tests/discrepancy/refcar).

The reference car is written without the candidate library: its own matrices, several structural
variants per effect class, Coulomb friction integrated in the time domain.  The confusion matrix by
class and by variant is printed.

Ten draws in ``make test`` (fixed seed, so the outcome is reproducible); forty, the number issue 10
asks for, in ``make test-reference`` (marker ``reference``): they took 9 min 50 s on this 2-core
machine with nothing else running (24.9 s per draw), which beside the rest of the slow suite and
``make all`` would take CI past its 30 minutes; ``bench/bench_discrepancy.py`` (``make bench``)
runs 150.  What must hold: no draw fails, no null is given a name (the workflow must not invent an
effect where none is), and every target of issue 10 that the draws define: the exact set named in
90 % of effect cases, the truth named or among the stated alternatives in 97 %, ``none`` on 95 % of
nulls, the final gap within 1.5 x noise in 90 % of exact answers.  The ten hold no negative control,
so "no artefact named" is undefined on them and said so; the negative controls are therefore also
run on their own: one of each sensor artefact the reference car has (a narrow bump on one path, one
path's calibration gain, one mode's reference gain), none of which may be named as the vehicle.
Every target is reached on the ten and the forty draws; a target short on them is recorded in
:data:`KNOWN_SHORT` (an expected failure while it is exactly that; the README has the bench's 150).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from . import refcar
from .suite import TARGETS, rates, report_text, run_suite

pytestmark = pytest.mark.slow
SEED = 2026


# ten draws in `make test` (CI); forty, the issue's number, in `make test-reference` (marker `reference`)
@pytest.fixture(scope="module", params=[10, pytest.param(40, marks=pytest.mark.reference)], ids=lambda n: f"{n}draws")
def suite(request):
    results = run_suite(refcar.draw_suite(request.param, seed=SEED), jobs=min(2, os.cpu_count() or 1), n_bootstrap=3)
    return results, rates(results), report_text(results)


def test_no_draw_fails_and_no_null_is_given_a_name(suite, capsys):
    results, rt, text = suite
    with capsys.disabled():
        print("\n" + text)
    assert rt["errors"] == 0, text
    assert not [r for r in results if r["kind"] == "null" and r["named"]], text


# Targets not yet reached on a suite, with the measurement: the test then xfails while exactly these are
# short, and fails when another one is or when one of these is reached (then take it out of here).
KNOWN_SHORT: dict[int, dict[str, str]] = {}


def test_targets_of_issue_10_on_these_draws(suite, capsys):
    """Every target of issue 10 that these draws define is met on them, but those :data:`KNOWN_SHORT`
    records as not yet reached (an expected failure, stated with its measurement); a rate they cannot
    define (no draw of its kind among them) is printed as such, not counted as met."""
    results, rt, text = suite
    undefined = [k for k in TARGETS if math.isnan(rt[k])]
    with capsys.disabled():
        print(f"\nnot defined on these {len(results)} draws (no draw of the kind): {', '.join(undefined) or 'none'}")
    assert "exact_rate" not in undefined and "null_none_rate" not in undefined, text   # these at least are measured
    short = {k: f"{k} = {rt[k]:.1%} (target {target:.0%})" for k, target in TARGETS.items()
             if k not in undefined and rt[k] < target}
    known = KNOWN_SHORT.get(len(results), {})
    assert set(short) <= set(known), "\n".join(v for k, v in short.items() if k not in known) + "\n" + text
    assert set(known) <= set(short), (f"reached now, take out of KNOWN_SHORT: {sorted(set(known) - set(short))}"
                                      f"\n{text}")
    if short:
        pytest.xfail("; ".join(f"{v}: {known[k]}" for k, v in short.items()))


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
