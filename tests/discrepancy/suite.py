"""The workflow on draws from the independent reference car, scored (test and bench support).

A draw (:func:`refcar.draw_suite`) hides one or two effects of the reference car's classes, in one
of several structural variants, or none (nulls), or a sensor artefact (negative controls).  The
judge maps each reference-car class to the candidate names that are that class (:data:`FAMILIES`);
the workflow's answer is

- ``exact`` when every hidden effect is named (one name of its family at least) and nothing else is;
- ``alternative`` when not exact, but one reading of the verdict is the exact set: each step's effect
  or one of the alternatives it states as indistinguishable ("seat + powertrain or tyre damping" reads
  as seat + powertrain or seat + tyre damping), or one of the whole explanations the answer states as
  indistinguishable (``alternative_explanations``);
- ``wrong`` when something else is named, ``missed`` when nothing is named for a hidden effect and
  the residual is called noise, ``unexplained`` when nothing is named but a discrepancy is said to remain.

Nulls must get ``none``; negative controls must get no name of the vehicle: ``none``, ``unexplained``,
or ``artefact`` when what is named is only the case's own sensor artefact as a calibration candidate
(:func:`artefact_names`: ``reference_gain:<mode>``, ``path_gain:<mode>:<path>``), which is the right
answer for a channel's gain and not a vehicle effect; another artefact's name counts as ``named``, and
on an effect draw or a null a calibration gain is a wrong name like any other.  The confusion
matrix is printed by class and by variant.
"""

from __future__ import annotations

import itertools
import math
import time
from functools import partial

import numpy as np
import pandas as pd

from pipeline.discrepancy.candidates import REDUCED_FORMS, family_of
from pipeline.discrepancy.select import Settings, run
from pipeline.parallel import map_items

from . import refcar

STRUCTURAL = {"seat": {"seat_cushion_mode"}, "powertrain": {"powertrain_mode"}, "tyre_damping": {"tyre_damping"},
              "top_mount": {"top_mount_stiffness", "strut_top_mount"}, "friction": {"suspension_friction"}}
# a drift of a nominal parameter: the candidate names that scale it (both axles, one axle, or the
# calibration's scale and front/rear balance)
DRIFTS = {
    "damping": {"parameter:damping", "parameter:damping_front_rear", "parameter:front_damping",
                "parameter:rear_damping"},
    "suspension_stiffness": {"parameter:front_suspension_stiffness", "parameter:rear_suspension_stiffness",
                             "parameter:suspension_stiffness"},
    "tyre_stiffness": {"parameter:tyre_stiffness", "parameter:tyre_stiffness_front_rear",
                       "parameter:front_tyre_stiffness", "parameter:rear_tyre_stiffness"},
    "unsprung_mass": {"parameter:front_unsprung_mass", "parameter:rear_unsprung_mass"},
    "pitch_inertia": {"parameter:pitch_inertia"},
    "roll_inertia": {"parameter:roll_inertia"},
    "sprung_mass": {"parameter:sprung_mass"},
    "rear_roll_stiffness": {"parameter:rear_roll_stiffness"},
}


def family(hidden) -> set[str]:
    """The candidate names that are this hidden effect."""
    if hidden.cls == "drift":
        return set(DRIFTS[hidden.variant])
    # a full form's reduced forms name it as well (candidates.REDUCED_FORMS)
    return {n for n in set(STRUCTURAL[hidden.cls]) | set(REDUCED_FORMS) if family_of(n) in STRUCTURAL[hidden.cls]}


def truth_label(hidden) -> str:
    return f"{hidden.cls}/{hidden.variant}"


def artefact_names(case) -> set[str]:
    """The calibration candidates that are the case's sensor artefacts: a mode's reference gain is
    ``reference_gain:<mode>``; one path's gain is ``path_gain:<mode>:<path>``, or the mode's reference
    gain when that path is the mode's only path over the pads; a bump is no gain at all."""
    out = set()
    for a in case.artefacts:
        p = a.params
        if a.variant == "reference_gain":
            out.add(f"reference_gain:{p['mode']}")
        elif a.variant == "path_gain":
            out.add(f"path_gain:{p['mode']}:{p['path']}")
            over_pads = [q for q in case.paths[p["mode"]] if q.split("/", 1)[1].startswith("pad")]
            if over_pads == [p["path"]]:
                out.add(f"reference_gain:{p['mode']}")
    return out


def _exact(case, names) -> bool:
    """Every hidden effect of the (effect) draw named, one name of its family at least, and nothing else."""
    fams = [family(h) for h in case.effects]
    names = set(names)
    return all(f & names for f in fams) and not names - set().union(*fams)


def judge(case, named: list[str], alternatives: list[list[str]], consistent: bool,
          explanations: tuple[list[str], ...] = ()) -> str:
    """``exact`` | ``alternative`` | ``wrong`` | ``missed`` | ``unexplained`` (see the module doc);
    ``alternatives[i]``: the alternatives stated for ``named[i]`` (missing: none);
    nulls and negative controls: ``none`` | ``unexplained`` | ``named``, and for negative controls
    ``artefact`` when every name is one of the case's own artefacts (:func:`artefact_names`, derived
    from the hidden truth, not from the workflow's answer)."""
    named_set = set(named)
    if not case.effects:
        if case.kind == "negative_control" and named_set and named_set <= artefact_names(case):
            return "artefact"
        return "named" if named_set else ("none" if consistent else "unexplained")
    if _exact(case, named):
        return "exact"
    readings = itertools.product(*([n] + list(alternatives[i] if i < len(alternatives) else ())
                                   for i, n in enumerate(named)))
    if any(_exact(case, x) for x in itertools.chain(readings, explanations)):
        return "alternative"
    if named_set:
        return "wrong"
    return "missed" if consistent else "unexplained"


def stated(res: dict) -> tuple[list[list[str]], list[list[str]]]:
    """What the workflow's result ``res`` (``select.run``'s dict) states besides its effects: each step's
    alternatives (in the order of ``effects``) and the whole explanations stated as good."""
    return ([[a["effect"] for a in s.get("alternatives", [])] for s in res["steps"]],
            [list(a["effects"]) for a in res["alternative_explanations"]])


def judge_answer(case, res: dict) -> str:
    """:func:`judge` of the workflow's result ``res``: its effects, what it :func:`stated`, and whether
    its residual is noise."""
    alts, expl = stated(res)
    return judge(case, res["effects"], alts, bool(res["final_fingerprint"]["consistent_with_noise"]), tuple(expl))


def run_case(case, n_bootstrap: int = 5) -> dict:
    """Draw's table, the workflow on it, the judged answer, gaps and runtime."""
    t0 = time.perf_counter()
    table = refcar.measured_table(case)
    t1 = time.perf_counter()
    out = {"label": case.label, "kind": case.kind, "truth": [truth_label(h) for h in case.effects],
           "classes": sorted({h.cls for h in case.effects}), "n_points": len(table), "generate_s": t1 - t0}
    try:
        res = run(table, case.occupant, Settings(n_bootstrap=n_bootstrap, seed=case.seed % 1000))
    except Exception as e:  # counted, never hidden: the matrix has an 'error' column
        return {**out, "outcome": "error", "named": [], "alternatives": [], "explanations": [],
                "verdict": f"error: {e!r}",
                "baseline_ratio": math.nan, "final_ratio": math.nan, "not_identified": 0, "form_does_not_fit": 0,
                "run_s": time.perf_counter() - t1}
    alts, expl = stated(res)
    return {**out, "outcome": judge_answer(case, res), "named": list(res["effects"]),
            "alternatives": alts, "explanations": expl, "verdict": res["verdict"], "baseline_ratio": res["baseline_gap"]["ratio"],
            "final_ratio": res["final_gap"]["ratio"],
            "not_identified": sum(bool(s.get("not_identified")) for s in res["steps"]),
            "form_does_not_fit": sum(bool(s.get("form_does_not_fit")) for s in res["steps"]),
            "run_s": time.perf_counter() - t1}


def run_suite(cases, jobs: int = 2, n_bootstrap: int = 5) -> list[dict]:
    return list(map_items(partial(run_case, n_bootstrap=n_bootstrap), cases, jobs=jobs, desc="reference-car draws"))


def _row(r: dict, by: str) -> str:
    if r["kind"] != "effect":
        return r["kind"]
    if by == "class":
        return " + ".join(r["classes"])
    return " + ".join(r["truth"])


def confusion(results: list[dict], by: str = "class") -> pd.DataFrame:
    """Counts of outcomes (columns) per hidden truth (rows: class, or class/variant with ``by='variant'``)."""
    cols = ["exact", "alternative", "wrong", "missed", "unexplained", "none", "artefact", "named", "error"]
    M = pd.DataFrame(0, index=sorted({_row(r, by) for r in results}), columns=cols)
    for r in results:
        M.loc[_row(r, by), r["outcome"]] += 1
    return M.loc[:, (M != 0).any() | M.columns.isin(["exact", "none"])]


def rates(results: list[dict]) -> dict:
    """The issue's headline rates on the suite."""
    eff = [r for r in results if r["kind"] == "effect"]
    nul = [r for r in results if r["kind"] == "null"]
    neg = [r for r in results if r["kind"] == "negative_control"]
    exact = [r for r in eff if r["outcome"] == "exact"]
    frac = lambda xs, n: len(xs) / len(n) if n else math.nan  # noqa: E731
    return {"n": len(results), "effect_cases": len(eff), "nulls": len(nul), "negative_controls": len(neg),
            "exact_rate": frac(exact, eff),
            "truth_or_alternative_rate": frac([r for r in eff if r["outcome"] in ("exact", "alternative")], eff),
            "null_none_rate": frac([r for r in nul if r["outcome"] == "none"], nul),
            "negative_unnamed_rate": frac([r for r in neg if r["outcome"] != "named"], neg),
            "gap_within_1p5_rate": frac([r for r in exact if r["final_ratio"] <= 1.5], exact),
            "errors": sum(r["outcome"] == "error" for r in results),
            # named effects whose form the answer's fit bent (stated in the verdict), in exact answers
            "exact_with_bent_form": sum(r.get("form_does_not_fit", 0) > 0 for r in exact),
            "run_s_mean": float(np.mean([r["run_s"] for r in results])) if results else math.nan,
            "run_s_max": float(np.max([r["run_s"] for r in results])) if results else math.nan}


TARGETS = {"exact_rate": 0.90, "truth_or_alternative_rate": 0.97, "null_none_rate": 0.95,
           "negative_unnamed_rate": 1.0, "gap_within_1p5_rate": 0.90}


def report_text(results: list[dict]) -> str:
    rt = rates(results)
    lines = [f"{rt['n']} draws from the independent reference car: {rt['effect_cases']} with hidden effects, "
             f"{rt['nulls']} nulls, {rt['negative_controls']} negative controls; workflow "
             f"{rt['run_s_mean']:.1f} s per draw (max {rt['run_s_max']:.1f} s)",
             "by class:", confusion(results, "class").to_string(), "by variant:", confusion(results, "variant").to_string()]
    for k, target in TARGETS.items():
        lines.append(f"{k}: {rt[k]:.1%} (target >= {target:.0%})")
    lines.append(f"errors: {rt['errors']}")
    lines.append(f"exact answers with a named form bent at the answer's fit (stated in the verdict): "
                 f"{rt['exact_with_bent_form']}")
    for r in results:
        if r["outcome"] not in ("exact", "none"):
            lines.append(f"  {r['outcome']}: {r['label']} -> {r['verdict'][:300]}")
    return "\n".join(lines)
