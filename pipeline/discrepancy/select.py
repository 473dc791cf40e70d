"""Score the candidate effects and choose (or refuse to choose) the missing one.

0. **Calibration**: the baseline's uncertain parameters (tyre stiffness and its
   front/rear balance, strut damping and its balance, the seat's stiffness and
   damping: :func:`.candidates.calibration_effect`) are fitted first and stay free
   in every later fit, so each candidate is judged against the best the
   baseline can do.  At the end each of them is tested (held at nominal,
   everything else refitted: a likelihood-ratio test at ``ALPHA_EFFECT / n``,
   scaled by chi2/dof when a discrepancy remains) and reported as
   ``parameter:<name>`` when off nominal.

For each candidate whose fingerprint fits (:func:`.fingerprints.compatible`):

1. **Fit**: bounded multi-start least squares (``scipy.optimize.least_squares``,
   'trf') of the noise-weighted log-magnitude residual ``(ln|H_meas| -
   ln|H_model|)/sigma``: screened with the model so far held (at the current
   and at the nominal calibration), then the best ``joint_top`` refitted jointly
   with the calibration and the effects already accepted (warm-started at their
   values); the candidate starts at "absent" and at its own start points.
   Parameters are fitted in [0, 1] coordinates (log for scale-type parameters).
2. **Criteria**, all required:
   - improvement ``d_chi2 = chi2_before - chi2_after`` above the significance
     threshold ``max(analytic, bootstrap)``: analytic = the chi2_k quantile at
     ``ALPHA_EFFECT / n_candidates`` (Bonferroni); bootstrap = the largest
     improvement the candidate achieves on ``n_bootstrap`` parametric
     replicates of the current model plus noise (sigma per point), which
     calibrates for the strength parameter on its boundary and for nuisance
     parameters that are undefined when the effect is absent;
   - information criterion: ``dBIC = d_chi2 - k ln N > 0``;
   - held-out gap: the current model and the model with the candidate both
     refitted without a held-out part (each amplitude group in turn when there
     are two or more, else even/odd frequencies); the candidate's chi2 on the
     held-out part must be the lower;
   - plausible values: the strength parameter not at its far bound, and its
     95 % interval (Jacobian covariance) excludes "absent";
   - it explains the located discrepancy: at least ``MIN_EXPLAINED`` (half)
     of the excess chi2 (chi2 - n) of at least one flagged (path, band) cell
     is removed (a small improvement spread thinly is not a name).
   Candidates are tried in order of dBIC; the first that passes everything is
   accepted.  None passing: the answer is ``none`` when the residual is
   consistent with noise, else "unexplained discrepancy at <cells>".
3. **Iterate** greedily, at most ``max_effects`` (3) structural effects,
   re-checking the null (:func:`.fingerprints.null_check`) before each step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.optimize import least_squares
from scipy.stats import chi2 as chi2_dist

from . import fingerprints as fpmod
from .candidates import CALIBRATION, Context, Effect, calibration_effect, candidate_library
from .evaluate import FrictionStarts, make_groups, predict, realise
from .gap import estimate_noise, gap_summary, normalise, peak_errors, residual

ALPHA_EFFECT = 0.001
# A nominal value is "wrong" (parameter:<name>) only when it is off by more than this as well as
# significantly: nominal stiffness and damping are not known better than about +-10 %, and a few per
# cent of drift is what an uncertain parameter does when it soaks up an imperfect model elsewhere.
MIN_PARAMETER_CHANGE = 0.10
MIN_EXPLAINED = 0.5   # an accepted effect removes at least half the excess chi2 of some flagged cell
Z95 = 1.959964


# --------------------------------------------------------------------------- parameter coordinates

def _to_z(eff: Effect, vals) -> np.ndarray:
    z = []
    for v, (lo, hi), lg in zip(vals, eff.bounds, eff.log):
        z.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) if lg else (v - lo) / (hi - lo))
    return np.clip(np.array(z, dtype=float), 0.0, 1.0)


def _from_z(eff: Effect, z) -> tuple[float, ...]:
    out = []
    for zi, (lo, hi), lg in zip(z, eff.bounds, eff.log):
        zi = float(min(max(zi, 0.0), 1.0))
        out.append(math.exp(math.log(lo) + zi * (math.log(hi) - math.log(lo))) if lg else lo + zi * (hi - lo))
    return tuple(out)


class Problem:
    """Measured data, its grouping for the model, the noise and the baseline context."""

    def __init__(self, data: pd.DataFrame, occupant: str, *, noise=None, ctx: Context | None = None,
                 normalised: bool = False):
        self.ctx = ctx or Context(occupant)
        self.d = data if normalised else normalise(data)
        base = realise(self.ctx, [])
        self.groups = make_groups(self.d, base.asm.outputs)
        self.friction_starts = FrictionStarts()   # the friction solver's warm starts: this problem's only
        self.lnm = np.log(self.d["magnitude"].to_numpy())
        self.N = len(self.d)
        self.H_base = predict(base, self.groups, self.N, self.friction_starts)
        if not np.all(np.isfinite(self.H_base)):
            raise ValueError("baseline model undefined at some measured points")
        self.noise = noise or estimate_noise(self.d, residual(self.d, self.H_base))
        self.sigma = self.noise.sigma

    def H(self, steps) -> np.ndarray:
        return predict(realise(self.ctx, steps), self.groups, self.N, self.friction_starts)

    def r(self, steps, lnm=None) -> np.ndarray:
        return (self.lnm if lnm is None else lnm) - np.log(np.abs(self.H(steps)))


@dataclass
class Fit:
    effects: list          # [(Effect, values)] all effects in the model (accepted + candidate)
    chi2: float
    z: np.ndarray
    jac: np.ndarray | None
    nfev: int
    n_fixed: int = 0       # leading effects held at their values (not in z)

    def values(self, name) -> tuple:
        for e, v in self.effects:
            if e.name == name:
                return v
        raise KeyError(name)


def fit(prob: Problem, accepted: Sequence[tuple[Effect, Sequence[float]]], cand: Effect | None,
        rows: np.ndarray | None = None, lnm: np.ndarray | None = None, extra_starts=(), max_nfev: int = 60,
        starts: Sequence | None = None, joint: bool = True, _fixed: Sequence = ()) -> Fit:
    """Multi-start bounded fit of the accepted effects' and the candidate's parameters.

    ``joint=False`` keeps the accepted effects at their values (screening)."""
    if not joint and accepted and cand is not None:
        f = fit(prob, [], cand, rows=rows, lnm=lnm, extra_starts=extra_starts, max_nfev=max_nfev,
                starts=starts, joint=True, _fixed=list(accepted))
        return f
    effs = [e for e, _ in accepted] + ([cand] if cand is not None else [])
    if not effs:
        r = prob.r(list(_fixed), lnm) / prob.sigma
        r = r if rows is None else r[rows]
        return Fit([], float(r @ r), np.zeros(0), None, 1)
    sizes = [e.k for e in effs]
    z_acc = np.concatenate([_to_z(e, v) for e, v in accepted]) if accepted else np.zeros(0)
    cand_starts = []
    if cand is not None:
        cand_starts = [cand.absent] + list(cand.starts if starts is None else starts) + list(extra_starts)
    else:
        cand_starts = [()]
    sel = slice(None) if rows is None else rows
    lnm_ = prob.lnm if lnm is None else lnm

    def unpack(z):
        out, i = [], 0
        for e, k in zip(effs, sizes):
            out.append((e, _from_z(e, z[i:i + k])))
            i += k
        return out

    def fun(z):
        H = prob.H(list(_fixed) + unpack(z))
        rr = (lnm_ - np.log(np.abs(H))) / prob.sigma
        return rr[sel]

    best = None
    nfev = 0
    seen = set()
    for st in cand_starts:
        z0 = np.concatenate([z_acc, _to_z(cand, st)]) if cand is not None else z_acc
        key = tuple(np.round(z0, 6))
        if key in seen:
            continue
        seen.add(key)
        try:
            res = least_squares(fun, z0, bounds=(0.0, 1.0), method="trf", diff_step=1e-4, max_nfev=max_nfev,
                                x_scale=1.0)
        except (np.linalg.LinAlgError, ValueError):
            continue
        nfev += res.nfev
        c2 = float(2 * res.cost)
        if best is None or c2 < best[0]:
            best = (c2, res)
    if best is None:
        raise RuntimeError("no fit converged")
    c2, res = best
    return Fit(list(_fixed) + unpack(res.x), c2, res.x, res.jac, nfev, len(_fixed))


def intervals(fitres: Fit, dof: int, chi2_per_dof: float | None = None) -> list[dict]:
    """95 % intervals from the Jacobian covariance, per parameter of every effect in the fit."""
    J = fitres.jac
    k = J.shape[1]
    try:
        cov = np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((k, k), np.inf)
    scale = max(1.0, chi2_per_dof if chi2_per_dof is not None else fitres.chi2 / max(dof, 1))
    se = np.sqrt(np.clip(np.diag(cov), 0, None) * scale)
    out, i = [], 0
    for e, v in fitres.effects[fitres.n_fixed:]:
        for j, name in enumerate(e.params):
            z = fitres.z[i]
            lo_z, hi_z = max(z - Z95 * se[i], 0.0), min(z + Z95 * se[i], 1.0)
            zz = np.array(fitres.z[i - j:i - j + e.k])
            lo = zz.copy(); lo[j] = lo_z
            hi = zz.copy(); hi[j] = hi_z
            out.append({"effect": e.name, "name": name, "value": v[j], "unit": e.units[j],
                        "low": _from_z(e, lo)[j], "high": _from_z(e, hi)[j], "bounds": list(e.bounds[j]),
                        "absent": e.absent[j], "z": float(z), "se_z": float(se[i]), "strength": j in e.strength})
            i += 1
    return out


# --------------------------------------------------------------------------- decision

@dataclass
class Settings:
    max_effects: int = 3
    n_bootstrap: int = 19
    seed: int = 0
    candidates: Sequence[str] | None = None   # restrict the library (names); None = all
    max_nfev: int = 60
    joint_top: int = 3                        # candidates refitted jointly with the accepted effects
    calibrate: bool = True                    # refit the baseline's uncertain parameters in every fit


def _explained(prob: Problem, flagged_cells: pd.DataFrame, f: Fit) -> dict:
    """Fraction of the excess chi2 (chi2 - n) of each flagged (path, band) cell the fit removes."""
    if flagged_cells.empty:
        return {"best": 0.0, "cells": {}}
    after = fpmod.cells(prob.d, prob.r(f.effects), prob.sigma).set_index(["path", "band"])
    out = {}
    for row in flagged_cells.itertuples():
        ex = row.chi2 - row.n
        a = after.loc[(row.path, row.band)]
        out[f"{row.path} {row.band}"] = float(1 - (a["chi2"] - row.n) / ex) if ex > 0 else 0.0
    return {"best": max(out.values()), "cells": out}


def _heldout_folds(d: pd.DataFrame) -> list[tuple[str, np.ndarray]]:
    amps = sorted(d["amp"].unique())
    combos = [set(map(tuple, d.loc[d["amp"] == a, ["mode", "path"]].drop_duplicates().to_numpy())) for a in amps]
    if len(amps) >= 2 and all(c == combos[0] for c in combos):   # the same paths at another amplitude
        return [(f"amplitude {a}", (d["amp"] == a).to_numpy()) for a in amps]
    f = d["frequency_hz"].to_numpy()
    fu = np.unique(f)
    odd = np.isin(f, fu[1::2])
    return [("odd frequencies", odd), ("even frequencies", ~odd)]


def _heldout(prob: Problem, accepted, cand: Effect, full: Fit) -> dict:
    """Both the current model and the model with the candidate refitted without a held-out part."""
    total_before, total_after, folds = 0.0, 0.0, []
    for label, held in _heldout_folds(prob.d):
        train = np.where(~held)[0]
        f0 = fit(prob, accepted, None, rows=train, max_nfev=40)
        f = fit(prob, accepted, cand, rows=train, starts=[full.values(cand.name)], max_nfev=40)
        r0, r = prob.r(f0.effects) / prob.sigma, prob.r(f.effects) / prob.sigma
        b, a = float(r0[held] @ r0[held]), float(r[held] @ r[held])
        folds.append({"held_out": label, "chi2_before": b, "chi2_after": a, "n": int(held.sum())})
        total_before += b
        total_after += a
    return {"passed": bool(total_after < total_before), "chi2_before": total_before, "chi2_after": total_after,
            "folds": folds}


def _bootstrap(prob: Problem, accepted, cand: Effect, settings: Settings, rng, fitted=None) -> dict:
    H0 = prob.H(accepted)
    ln0 = np.log(np.abs(H0))
    imp = []
    # In each replicate only the candidate is fitted, the model so far (calibration and accepted
    # effects) held at its values: the improvement a candidate with parameters on their boundary can
    # make out of noise alone.  (Refitting everything in every replicate as well costs 10-20x the time
    # for a threshold that is dominated by the candidate's own freedom.)
    for _ in range(settings.n_bootstrap):
        lnm = ln0 + prob.sigma * rng.standard_normal(prob.N)
        c_before = float(np.sum(((lnm - ln0) / prob.sigma) ** 2))
        # starts: absent and the candidate's fit to the real data (where noise would have to lead it)
        after = fit(prob, [], cand, lnm=lnm, max_nfev=settings.max_nfev, _fixed=list(accepted),
                    starts=[fitted] if fitted is not None else None)
        imp.append(max(c_before - after.chi2, 0.0))
    imp = np.array(imp)
    return {"n": int(imp.size), "max": float(imp.max()) if imp.size else 0.0,
            "q95": float(np.quantile(imp, 0.95)) if imp.size else 0.0, "improvements": imp.round(3).tolist()}


def _as_fit(prob: Problem, accepted) -> Fit:
    """A Fit at the given values (z, Jacobian), for intervals of the final model."""
    return fit(prob, accepted, None, max_nfev=1)


def _calibration_tests(prob: Problem, accepted, settings: Settings, full: Fit) -> dict:
    """Which of the baseline's uncertain parameters are off nominal: a likelihood-ratio test per parameter.

    Each parameter is held at nominal and everything else refitted; the rise in
    chi2 (divided by chi2/dof when that is above 1) must exceed the chi2_1
    quantile at ``ALPHA_EFFECT / n`` (Bonferroni; the parameter is interior, so
    the analytic threshold holds), the 95 % interval must exclude nominal and
    the value be off nominal by at least ``MIN_PARAMETER_CHANGE``.  Those are
    reported as ``parameter:<name>``.
    """
    cal_vals = dict(zip(accepted[0][0].params, accepted[0][1]))
    chi2_full = full.chi2   # ``full``: the final model as a Fit (:func:`_as_fit`)
    dof = prob.N - len(full.z)
    iv = [p for p in intervals(full, dof) if p["effect"] == CALIBRATION]
    # a residual above noise (an unexplained discrepancy) inflates every chi2 difference: scale by
    # chi2/dof (quasi-likelihood), as the intervals do
    over = max(1.0, chi2_full / max(dof, 1))
    thr = float(chi2_dist.isf(ALPHA_EFFECT / max(len(iv), 1), 1))
    tests, significant = [], []
    for p in iv:
        excl = not (p["low"] <= 1.0 <= p["high"])
        big = abs(math.log(p["value"])) >= math.log(1 + MIN_PARAMETER_CHANGE)
        d = float("nan")
        if big and excl:   # the refit with the parameter at nominal only where it could matter
            held = calibration_effect(prob.ctx, fixed=[p["name"]])
            acc = [(held, tuple(cal_vals[n] for n in held.params))] + list(accepted[1:])
            d = fit(prob, acc, None, max_nfev=settings.max_nfev).chi2 - chi2_full
        ok = big and excl and d / over > thr
        tests.append({**p, "d_chi2_if_nominal": d, "overdispersion": over, "threshold": thr,
                      "significant": bool(ok)})
        if ok:
            significant.append(f"parameter:{p['name']}")
    return {"parameters": tests, "significant": significant, "threshold": thr}


def run(data: pd.DataFrame, occupant: str, settings: Settings | None = None, *, normalised: bool = False,
        noise=None, log=None) -> dict:
    """The whole workflow on one measured table: returns the result dict written to effects.json."""
    settings = settings or Settings()
    t0 = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    prob = Problem(data, occupant, normalised=normalised, noise=noise)
    lib = candidate_library(prob.ctx)
    if settings.candidates is not None:
        lib = [e for e in lib if e.name in set(settings.candidates)]
    accepted: list[tuple[Effect, tuple]] = []
    steps, rejected = [], []
    r0 = prob.r([])
    baseline_gap = gap_summary(prob.d, r0, prob.sigma)
    # The baseline's uncertain parameters are refitted first and stay free in every later fit, so a
    # candidate is judged against the best the baseline can do, not against its nominal values.
    cal = calibration_effect(prob.ctx) if settings.calibrate else None
    calibration = None
    if cal is not None:
        fc = fit(prob, [], cal, max_nfev=settings.max_nfev)
        accepted = [(cal, fc.values(CALIBRATION))]
        calibration = {"gap_before": baseline_gap, "gap_after": gap_summary(prob.d, prob.r(accepted), prob.sigma)}
    chi2_cur = float(np.sum((prob.r(accepted) / prob.sigma) ** 2))
    verdict = None
    fps = []
    lnN = math.log(prob.N)
    for step in range(settings.max_effects):
        r = prob.r(accepted)
        fp = fpmod.fingerprint(prob.d, r, prob.sigma, prob.H(accepted))
        fp_cells = fp["cells"][fp["cells"]["flagged"]]
        fps.append({k: v for k, v in fp.items() if k != "cells"})
        if fp["consistent_with_noise"]:
            break
        pool = [e for e in lib if e.name not in {a.name for a, _ in accepted}]
        # the calibration alone may have bent the uncertain parameters towards a candidate's signature:
        # each candidate is also screened against the nominal values, and the better screen kept
        nominal = [(a, a.absent) if a.name == CALIBRATION else (a, v) for a, v in accepted]
        scored = []
        for e in pool:
            ok, why = fpmod.compatible(e, fp)
            if not ok:
                rejected.append({"step": step + 1, "effect": e.name, "reason": why})
                continue
            f = fit(prob, accepted, e, max_nfev=settings.max_nfev, joint=False)
            if cal is not None:
                fn = fit(prob, nominal, e, max_nfev=settings.max_nfev, joint=False)
                if fn.chi2 < f.chi2:
                    f = fn
            d_chi2 = chi2_cur - f.chi2
            scored.append((d_chi2 - e.k * lnN, d_chi2, e, f))
            if log:
                log(f"  step {step + 1}: {e.name}: d_chi2 = {d_chi2:.1f}")
        scored.sort(key=lambda s: -s[0])
        n_cand = max(len(scored), 1)
        if accepted:  # joint refit (accepted effects free, warm-started) of the best screened candidates
            top = []
            for dbic, d_chi2, e, f in scored[:settings.joint_top]:
                # from the screened candidate with the model it was screened against (current or nominal
                # calibration), and from the current model
                fj = fit(prob, f.effects[:-1], e, max_nfev=settings.max_nfev, starts=[f.values(e.name)])
                if any(not np.allclose(v, v2) for (_, v), (_, v2) in zip(f.effects[:-1], accepted)):
                    fj2 = fit(prob, accepted, e, max_nfev=settings.max_nfev, starts=[f.values(e.name)])
                    fj = fj2 if fj2.chi2 < fj.chi2 else fj
                if fj.chi2 > f.chi2:
                    fj = f
                dc = chi2_cur - fj.chi2
                top.append((dc - e.k * lnN, dc, e, fj))
            scored = sorted(top, key=lambda s: -s[0]) + scored[settings.joint_top:]
        chosen = None
        for dbic, d_chi2, e, f in scored:
            analytic = float(chi2_dist.isf(ALPHA_EFFECT / n_cand, e.k))
            ev = {"d_chi2": d_chi2, "d_bic": dbic, "analytic_threshold": analytic, "fingerprint": fp["kinds"],
                  "scope": fp["scope"], "flagged": fp["flagged"]}
            reasons = []
            if dbic <= 0:
                reasons.append(f"information criterion: dBIC = {dbic:.1f} <= 0")
            if d_chi2 <= analytic:
                reasons.append(f"improvement d_chi2 = {d_chi2:.1f} below analytic threshold {analytic:.1f}")
            iv = intervals(f, prob.N - len(f.z))
            mine = [p for p in iv if p["effect"] == e.name]
            strong = [p for p in mine if p["strength"]]
            excl = [p for p in strong if not (p["low"] <= p["absent"] <= p["high"])]
            if not excl:
                reasons.append("95% interval of the strength parameter includes 'absent'")
            at_far = [p for p in strong if p["absent"] != p["bounds"][1] and p["z"] > 0.995
                      or p["absent"] == p["bounds"][1] and p["z"] < 0.005]
            if e.log[0] and strong and (strong[0]["z"] > 0.995 or strong[0]["z"] < 0.005):
                at_far = strong
            if at_far:
                reasons.append("implausible: strength parameter at its far bound " +
                               ", ".join(f"{p['name']}={p['value']:.4g}" for p in at_far))
            expl = _explained(prob, fp_cells, f)
            ev["explained_fraction"] = expl
            if expl["best"] < MIN_EXPLAINED:
                reasons.append(f"explains at most {expl['best']:.0%} of the excess chi2 of any flagged cell "
                               f"(needs {MIN_EXPLAINED:.0%})")
            if reasons:
                rejected.append({"step": step + 1, "effect": e.name, "reason": "; ".join(reasons), "evidence": ev})
                continue
            ho = _heldout(prob, accepted, e, f)
            ev["held_out"] = ho
            if not ho["passed"]:
                rejected.append({"step": step + 1, "effect": e.name, "reason": "held-out gap did not fall",
                                 "evidence": ev})
                continue
            bs = (_bootstrap(prob, accepted, e, settings, rng, fitted=f.values(e.name)) if settings.n_bootstrap > 0
                  else {"max": 0.0})
            ev["bootstrap"] = bs
            thr = max(analytic, bs["max"])
            ev["significance_threshold"] = thr
            if d_chi2 <= thr:
                rejected.append({"step": step + 1, "effect": e.name,
                                 "reason": f"d_chi2 = {d_chi2:.1f} below bootstrap-calibrated threshold {thr:.1f}",
                                 "evidence": ev})
                continue
            chosen = (e, f, iv, ev)
            break
        if chosen is None:
            break
        e, f, iv, ev = chosen
        tried = {r["effect"] for r in rejected if r["step"] == step + 1}
        for dbic, d_chi2, e2, _ in scored:
            if e2 is not e and e2.name not in tried:
                rejected.append({"step": step + 1, "effect": e2.name,
                                 "reason": f"not chosen: {e.name} explains more (dBIC {dbic:.1f} vs "
                                           f"{ev['d_bic']:.1f})", "evidence": {"d_chi2": d_chi2, "d_bic": dbic}})
        gb = gap_summary(prob.d, prob.r(accepted), prob.sigma)
        accepted = [(ee, vv) for ee, vv in f.effects]
        ra = prob.r(accepted)
        chi2_cur = float(np.sum((ra / prob.sigma) ** 2))
        steps.append({"effect": e.name, "description": e.description,
                      "parameters": [p for p in iv if p["effect"] == e.name],
                      "all_parameters": iv, "gap_before": gb, "gap_after": gap_summary(prob.d, ra, prob.sigma),
                      "evidence": ev})
        if log:
            log(f"accepted {e.name}")
    if cal is not None:   # the final model refitted (all free), then each uncertain parameter tested
        ff = fit(prob, accepted, None, max_nfev=settings.max_nfev)
        if ff.chi2 < float(np.sum((prob.r(accepted) / prob.sigma) ** 2)):
            accepted = ff.effects
    final_fit = _as_fit(prob, accepted) if accepted else None   # values, Jacobian: intervals of the final model
    if cal is not None:
        calibration.update(_calibration_tests(prob, accepted, settings, final_fit))
    r_fin = prob.r(accepted)
    final_fp = fpmod.fingerprint(prob.d, r_fin, prob.sigma, prob.H(accepted))
    named = [s["effect"] for s in steps] + (calibration["significant"] if calibration else [])
    if final_fp["consistent_with_noise"]:
        verdict = " + ".join(named) if named else "none"
    else:
        where = ", ".join(final_fp["flagged"][:6])
        verdict = (" + ".join(named) + "; " if named else "") + f"unexplained discrepancy at {where}"
    return {"verdict": verdict, "effects": named, "structural_effects": [s["effect"] for s in steps],
            "calibration": calibration,
            "baseline_gap": baseline_gap, "steps": steps, "rejected": rejected,
            "final_gap": gap_summary(prob.d, r_fin, prob.sigma), "noise": prob.noise.to_dict(),
            "final_parameters": intervals(final_fit, prob.N) if final_fit is not None else [],
            "final_fingerprint": {k: v for k, v in final_fp.items() if k != "cells"},
            "fingerprints": fps, "peaks_baseline": peak_errors(prob.d, prob.H([])),
            "peaks_final": peak_errors(prob.d, prob.H(accepted)),
            "occupant": occupant, "n_points": prob.N, "runtime_s": time.perf_counter() - t0,
            "_problem": prob, "_accepted": accepted}
