"""The workflow on 40 draws from the independent reference car (tests/discrepancy/refcar).

The reference car is written without the candidate library: its own matrices, several structural
variants per effect class, Coulomb friction integrated in the time domain.  The confusion matrix by
class and by variant is printed.  What must hold now: no draw errors, ``none`` on at least 95 % of
nulls, no negative control (a sensor artefact) named.  The naming targets of issue 10 (the exact set
named in 90 % of effect cases, the truth named or among the stated alternatives in 97 %, the gap
within 1.5 x noise in 90 % of the exact answers) are not reached yet: that test is a strict xfail,
so that it fails the day they are reached and the mark has to go.
"""

from __future__ import annotations

import os

import pytest

from . import refcar
from .suite import TARGETS, rates, report_text, run_suite

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def suite():
    results = run_suite(refcar.draw_suite(40, seed=2026), jobs=min(2, os.cpu_count() or 1), n_bootstrap=3)
    return results, rates(results), report_text(results)


def test_no_errors_nulls_answered_none_and_artefacts_never_named(suite, capsys):
    results, rt, text = suite
    with capsys.disabled():
        print("\n" + text)
    assert rt["errors"] == 0, text
    assert rt["null_none_rate"] >= TARGETS["null_none_rate"], text
    assert rt["negative_unnamed_rate"] == 1.0, text


@pytest.mark.xfail(strict=True, reason="issue 10 open: the naming targets on the independent reference car are "
                                       "not reached yet (see the printed confusion matrix)")
def test_naming_targets_of_issue_10(suite):
    results, rt, text = suite
    for k in ("exact_rate", "truth_or_alternative_rate", "gap_within_1p5_rate"):
        assert rt[k] >= TARGETS[k], f"{k} = {rt[k]:.1%} (target {TARGETS[k]:.0%})\n{text}"
