"""The workflow on draws from the independent reference car (tests/discrepancy/refcar).

The reference car is written without the candidate library: its own matrices, several structural
variants per effect class, Coulomb friction integrated in the time domain.  The confusion matrix by
class and by variant is printed.

Ten draws here (fixed seed, so the outcome is reproducible): forty take about 20 minutes on this
2-core machine, beyond what CI can spend; ``bench/bench_discrepancy.py`` (``make bench``) runs 150.
What must hold now: no draw fails, and no null is given a name (the workflow must not invent an
effect where none is).  The targets of issue 10 (the exact set named in 90 % of effect cases, the
truth named or among the stated alternatives in 97 %, ``none`` on 95 % of nulls, no artefact named)
are not all reached yet (on 40 draws: 80 %, 80 %, 100 %, 2 of 3): that test is a strict xfail, so
that it fails the day they are reached and the mark has to go.
"""

from __future__ import annotations

import os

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


@pytest.mark.xfail(strict=True, reason="issue 10 open: the targets on the independent reference car are not reached "
                                       "yet (see the printed confusion matrix)")
def test_targets_of_issue_10(suite):
    results, rt, text = suite
    for k, target in TARGETS.items():
        assert rt[k] >= target, f"{k} = {rt[k]:.1%} (target {target:.0%})\n{text}"
