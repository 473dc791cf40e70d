"""Score the candidate effects and choose (or refuse to choose) the explanation of the discrepancy.

The candidates (:func:`.candidates.candidate_library`) are structural effects (a seat frame, a
powertrain, tyre damping, friction, top mounts), drifts of nominal parameters (``parameter:<name>``,
the baseline's uncertain ones included: tyre stiffness, strut damping, the seat) and the measurement's
calibration gains (a rig mode's reference, ``reference_gain:<mode>``, or one path,
``path_gain:<mode>:<path>``: :func:`.candidates.calibration_candidates`, an artefact, reported as
one, not as the vehicle); they compete on the same footing.

1. **Criterion**: BIC = chi2 + k ln N, chi2 the noise-weighted log-magnitude residual
   ``sum ((ln|H_meas| - ln|H_model|)/sigma)^2`` and k every free parameter of the explanation, so a
   one-parameter tyre damper beats four parameter shifts that fit as well.
2. **Forward selection with a beam** (:func:`_search`): from each of the ``beam`` (3) best partial
   explanations of a depth, every candidate compatible with its residual's fingerprint
   (:func:`.fingerprints.compatible`) is screened (bounded multi-start least squares,
   ``scipy.optimize.least_squares`` 'trf', the model so far held), the ``joint_top`` best refitted
   jointly with the model so far, and kept when it passes the cheap checks (:func:`_plausible`):
   dBIC > 0; improvement above the chi2_k quantile at ``ALPHA_EFFECT / n_candidates`` (Bonferroni);
   its strength's 95 % interval excludes "absent", or holding the strength there (the rest of the
   form free) costs more than the interval's chi2 quantile (:func:`strength_shown`); not at the far bound; the form fits (its
   strength did not run to "absent", no parameter ends on a bound the data demand: :func:`_bent`, :func:`bound_demanded`);
   a drift (or calibration gain) is larger than its tolerance (:data:`DRIFT_TOLERANCE`, also checked at confirmation);
   at least ``MIN_EXPLAINED`` of the excess chi2 of a flagged (path, band) cell removed.  The baseline's
   residual consistent with noise (:func:`.fingerprints.null_check`) ends the search (the answer is
   ``none``); a partial explanation's is still extended, every candidate screened and judged by the
   nested tests alone, since no cell is flagged (the omnibus test gates, the per-candidate tests,
   with their few parameters, have the power: a second effect can hide below the omnibus threshold).
   The seat's and the powertrain's resonance forms, among the ``joint_top`` added to the baseline, are
   refitted from every start point (:data:`FULL_STARTS_K`).
   The explanation of least BIC over every depth wins, then **backward elimination** drops any effect
   whose removal (the rest refitted) does not raise the BIC, and **swaps** replace one effect, or two
   of an explanation of at most three, by another candidate where that lowers the BIC (:func:`_swaps`,
   :func:`_pair_swaps`); a structural effect is also "swapped" for itself, fitted afresh from its own
   starts, which takes it out of a poor basin it was first fitted in.
3. **Confirmation** (:func:`_confirm`): each effect of the winner, the others kept: its removal costs
   more than ``max(analytic, bootstrap)`` (the bootstrap: the largest improvement the effect achieves
   on ``n_bootstrap`` parametric replicates of the model without it plus noise, which calibrates for a
   strength on its boundary and nuisance parameters undefined when it is absent), the held-out
   part's chi2 falls with it (each amplitude level in turn, else even/odd frequencies), and its
   strength has not run to "absent" at the explanation's fit (:func:`_switched_off`); a front and a
   rear drift of one parameter that do not differ by more than the analytic threshold are merged into
   the one drift of both (:func:`_merge_split_drifts`).  The replicates stop early once the decision
   cannot be in doubt: as soon as one replicate's improvement reaches the effect's own (it fails), or
   after ``BOOTSTRAP_FIRST`` replicates when its removal costs more than ``BOOTSTRAP_DECISIVE`` times
   both the analytic threshold and every replicate so far (a noise-only improvement that large would
   be a chi2_k tail beyond 1e-20); ``effects.json`` records how many ran and why they stopped.
   **Friction in the time domain**: the describing function behind ``suspension_friction`` assumes a
   sinusoidal strut extension, and a strut that sticks for part of each cycle is off that (against the
   reference car's rigid struts: 2.3 % rms and 10.5 % at worst on |H|), more than a good rig's noise,
   which the search would otherwise fill with drifts.  When friction first enters the beam, the time
   domain's transmissibility over the describing function's at that fit
   (:func:`.evaluate.friction_defect`: steady sine runs of the model with Jenkins elements, their first
   harmonic) multiplies every later model with friction (a defect correction); at the chosen explanation
   it is recomputed and the explanation refitted until the correction settles, and the confirmation
   runs under the settled one (``effects.json``: ``friction_time_domain``).
4. **How sure**: per parameter whether it is identified (its interval against its plausible range);
   per effect the alternatives within ``AMBIGUITY_DBIC`` (indistinguishable on the data) with the
   measurement that would separate them (:func:`separating_measurement`); whole explanations of the
   search within the same margin that are not the answer with one effect swapped, added or taken away
   (:func:`_alternative_explanations`: one effect against two drifts, say); a step after which the gap
   stays above ``PARTIAL_RATIO`` x noise is partial, with where it remains.  The answer is ``none``
   when the baseline's residual is consistent with noise.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.optimize import least_squares
from scipy.stats import chi2 as chi2_dist

from . import fingerprints as fpmod
from .candidates import (ARTEFACT_NOTE, Context, Effect, calibration_candidates, candidate_library, kind,
                         merged_drift)
from .evaluate import (FrictionStarts, calibration_rows, friction_defect, make_groups, predict, realise,
                       reference_factor)
from .gap import estimate_noise, gap_summary, normalise, peak_errors, residual

ALPHA_EFFECT = 0.001
MIN_EXPLAINED = 0.5   # an accepted effect removes at least half the excess chi2 of some flagged cell
Z95 = 1.959964
# A parameter is identified when its 95 % interval spans at most half of its plausible range (in the
# fit's coordinates: log for scale-type parameters); wider, the data say little about its value.
IDENTIFIED_WIDTH = 0.5
# Alternatives whose BIC is within this of the chosen effect's are indistinguishable on the data
# (a BIC difference below 6 is not "strong" evidence: Kass & Raftery 1995, J. Am. Stat. Assoc. 90, 773).
AMBIGUITY_DBIC = 6.0
SCREEN_STARTS = 2   # a screen runs least squares from the 2 best of a candidate's start points
# ... but a candidate of this many parameters or more (a seat's or a powertrain's resonance: one local
# minimum of chi2 per placement of the resonance against the data's peaks) added to the baseline is
# refitted from every start point when it is among the joint_top: from the 2 best by their first chi2,
# a seat's fit can end 60 in chi2 above its best, and the explanation built on it 80 above the truth's.
# Deeper in the search the joint refit starts at the screen, as for every candidate: there a lower chi2
# at one node can lead the search into a worse explanation (the small simulated study's test).
FULL_STARTS_K = 4
MAX_ALTERNATIVE_REFITS = 4   # per step: the closest screened candidates refitted to test them as alternatives
MAX_ALTERNATIVE_EXPLANATIONS = 3   # whole explanations within AMBIGUITY_DBIC stated besides the chosen one
MAX_PAIR_SWAP_EFFECTS = 3   # two-for-one swaps tried for explanations of at most this many effects
MAX_SWAP_ROUNDS = 2   # swaps taken after backward elimination (each followed by more forward search)
PARTIAL_RATIO = 2.0   # an explanation after which the gap stays above this many times the noise is partial
AT_BOUND_Z = 0.005    # a parameter this close to a bound (fit coordinates, 0..1) ends on it
CONSTRAINED_SE_Z = 0.25  # ... and the data push it there when its standard error (same coordinates) is below this
BOOTSTRAP_FIRST = 3       # replicates always run before the bootstrap may stop as decided ...
BOOTSTRAP_DECISIVE = 20.0  # ... when the effect's removal costs this many times the largest threshold so far
# The fit's forward-difference step, absolute in fit coordinates (0..1).  least_squares' own diff_step
# is relative to |z|: near a lower bound (z ~ 1e-13, where the trust region leaves a parameter driven
# there) its step falls below the model's round-off and the Jacobian column comes out 0, so a
# parameter on its bound read as known exactly (standard error 0: "identified", "pushed there").
JAC_STEP = 1e-4
FIT_TOL = 1e-6            # least squares' relative ftol (xtol stays 1e-8): chi2 to 1e-6 (0.01 at chi2 1e4), far
#                           below the criterion's margins (BIC differences of 6, thresholds of 10 and more)
HELDOUT_NFEV = 20         # the held-out refits start at the full fit's values, a few steps from their optimum
FRICTION = "suspension_friction"
# A drift of a nominal parameter smaller than this (|scale - 1|) is within the tolerance the nominal value
# has anyway (spring rates +-5 % as manufactured, dampers +-10 %, corner weights +-1 %), so it is not
# named as a missing effect however significant: with 1 % noise on 1,000 points a 0.3 % mass change is
# "significant", and it is then the model's own small error, not physics.  The same holds for a
# reference channel's calibration gain (a back-to-back accelerometer calibration, ISO 16063-21, is good
# to about 1 %; the rig's amplitude reference to a few per cent).
DRIFT_TOLERANCE = 0.03
VEHICLE_CACHE = 8         # the last few vehicle models' predictions kept (a fit's Jacobian steps revisit them)
DEFECT_ROUNDS = 3         # the friction's time-domain correction recomputed at the chosen explanation, at most
DEFECT_SETTLED = 0.2      # ... until it moves ln|H| by less than this many times the smallest noise sigma
REST_RANK_TOL = 1e-8      # a held effect's Jacobian direction below this (relative singular value) moves nothing


# --------------------------------------------------------------------------- parameter coordinates

def _to_z(eff: Effect, vals) -> np.ndarray:
    """Physical values -> fit coordinates in [0, 1] (log, square root or linear between the bounds)."""
    z = []
    for v, (lo, hi), lg in zip(vals, eff.bounds, eff.log):
        if lg == "sqrt":
            z.append(math.sqrt(max(v - lo, 0.0) / (hi - lo)))
        elif lg:
            z.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)))
        else:
            z.append((v - lo) / (hi - lo))
    return np.clip(np.array(z, dtype=float), 0.0, 1.0)


def _from_z(eff: Effect, z) -> tuple[float, ...]:
    out = []
    for zi, (lo, hi), lg in zip(z, eff.bounds, eff.log):
        zi = float(min(max(zi, 0.0), 1.0))
        if lg == "sqrt":
            out.append(lo + zi * zi * (hi - lo))
        elif lg:
            out.append(math.exp(math.log(lo) + zi * (math.log(hi) - math.log(lo))))
        else:
            out.append(lo + zi * (hi - lo))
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
        self.swap_cache: dict = {}
        self.lnm = np.log(self.d["magnitude"].to_numpy())
        self.N = len(self.d)
        self.H_base = predict(base, self.groups, self.N, self.friction_starts)
        if not np.all(np.isfinite(self.H_base)):
            raise ValueError("baseline model undefined at some measured points")
        self.noise = noise or estimate_noise(self.d, residual(self.d, self.H_base))
        self.sigma = self.noise.sigma
        self.defect = None      # the friction's time-domain correction (see set_defect), None until friction is fitted
        self.defect_at: list = []
        self.defect_failed: list[str] = []   # where the time domain failed (then the describing function alone)
        self.modes, self.paths, self.over_pads = calibration_rows(self.d)
        self._vehicle_cache: dict = {}

    def H(self, steps) -> np.ndarray:
        """The model's transmissibility at every row: the vehicle's (its effects realised and solved,
        friction corrected by the time domain) times the measurement's calibration gains."""
        vehicle = [(e, v) for e, v in steps if e.sensor is None]
        key = tuple((e.name, tuple(float(x) for x in v)) for e, v in vehicle)
        H = self._vehicle_cache.get(key)
        if H is None:   # a fit of a calibration gain alone re-solves nothing: the vehicle is the same
            H = predict(realise(self.ctx, vehicle), self.groups, self.N, self.friction_starts)
            if self.defect is not None and any(e.name == FRICTION for e, _ in vehicle):
                H = H * self.defect
            if len(self._vehicle_cache) >= VEHICLE_CACHE:
                self._vehicle_cache.pop(next(iter(self._vehicle_cache)))
            self._vehicle_cache[key] = H
        g = reference_factor(steps, self.modes, self.paths, self.over_pads)
        return H.copy() if g is None else H * g

    def set_defect(self, steps) -> float:
        """Compute the describing function's error at the model ``steps`` (:func:`.evaluate.friction_defect`:
        time domain over describing function, per row) and multiply it onto every model with friction
        from now on; returns the largest change of ln|H| against the previous correction.  If the time
        domain fails there (its force iteration does not converge: ``RuntimeError``), the correction is
        left as it was, the failure kept in ``defect_failed`` for the result to state, and 0 returned."""
        try:
            new = friction_defect(realise(self.ctx, steps), self.groups, self.N, self.friction_starts)
        except RuntimeError as err:
            at = " + ".join(f"{e.name}({', '.join(f'{x:.4g}' for x in v)})" for e, v in steps)
            self.defect_failed.append(f"at {at}: {err}")
            return 0.0
        old = self.defect if self.defect is not None else np.ones_like(new)
        self.defect, self.defect_at = new, [(e.name, [float(x) for x in v]) for e, v in steps]
        self.swap_cache.clear()   # the swaps were fitted under the old correction
        self._vehicle_cache.clear()
        return float(np.max(np.abs(np.log(np.abs(new / old)))))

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
    screen_chi2: float | None = None   # a screen's chi2 with the held effects free to first order (rest_basis)

    def values(self, name) -> tuple:
        for e, v in self.effects:
            if e.name == name:
                return v
        raise KeyError(name)


def fit(prob: Problem, accepted: Sequence[tuple[Effect, Sequence[float]]], cand: Effect | None,
        rows: np.ndarray | None = None, lnm: np.ndarray | None = None, extra_starts=(), max_nfev: int = 60,
        starts: Sequence | None = None, joint: bool = True, _fixed: Sequence = (), prescreen: int | None = None,
        project: np.ndarray | None = None) -> Fit:
    """Multi-start bounded fit of the accepted effects' and the candidate's parameters.

    ``joint=False`` keeps the accepted effects at their values (screening); ``prescreen``: start the
    least-squares runs only from the best few start points by their chi2 (one evaluation each);
    ``project``: the noise-weighted residual's directions to project out while fitting (the held
    effects' own, :func:`rest_basis`), every row; the Fit's ``chi2`` is then the held model's own and
    ``screen_chi2`` the projected one."""
    if not joint and accepted and cand is not None:
        f = fit(prob, [], cand, rows=rows, lnm=lnm, extra_starts=extra_starts, max_nfev=max_nfev,
                starts=starts, joint=True, _fixed=list(accepted), prescreen=prescreen, project=project)
        return f
    if project is not None and rows is not None:
        raise ValueError("a projected fit uses every row")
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

    def fun(z, projected=project is not None):
        H = prob.H(list(_fixed) + unpack(z))
        rr = (lnm_ - np.log(np.abs(H))) / prob.sigma
        if projected:
            rr = rr - project @ (project.T @ rr)
        return rr[sel]

    def jac(z):
        # forward differences of JAC_STEP, backward where that would leave the unit box; fun(z) itself
        # is the last evaluation least_squares made (the vehicle's prediction is cached)
        f0 = fun(z)
        J = np.empty((f0.size, z.size))
        for j in range(z.size):
            h = JAC_STEP if z[j] + JAC_STEP <= 1.0 else -JAC_STEP
            zj = z.copy()
            zj[j] += h
            J[:, j] = (fun(zj) - f0) / h
        return J

    best = None
    nfev = 0
    seen, z0s = set(), []
    for st in cand_starts:
        z0 = np.concatenate([z_acc, _to_z(cand, st)]) if cand is not None else z_acc
        key = tuple(np.round(z0, 6))
        if key not in seen:
            seen.add(key)
            z0s.append(z0)
    if prescreen is not None and len(z0s) > prescreen:
        c0 = [float(np.sum(fun(z) ** 2)) for z in z0s]
        nfev += len(z0s)
        z0s = [z0s[i] for i in np.argsort(c0, kind="stable")[:prescreen]]
    for z0 in z0s:
        try:
            res = least_squares(fun, z0, jac=jac, bounds=(0.0, 1.0), method="trf", max_nfev=max_nfev,
                                x_scale=1.0, ftol=FIT_TOL)
        except (np.linalg.LinAlgError, ValueError):
            continue
        nfev += res.nfev
        c2 = float(2 * res.cost)
        if best is None or c2 < best[0]:
            best = (c2, res)
    if best is None:
        raise RuntimeError("no fit converged")
    c2, res = best
    held = c2 if project is None else float(np.sum(fun(res.x, projected=False) ** 2))
    return Fit(list(_fixed) + unpack(res.x), held, res.x, res.jac, nfev, len(_fixed), screen_chi2=c2)


def rest_basis(prob: Problem, rest) -> np.ndarray | None:
    """An orthonormal basis (N x m) of the directions in which the effects ``rest`` move the
    noise-weighted log-magnitude residual: their Jacobian at their values (fit coordinates), its
    numerically null directions left out.  A screen that projects these out fits each candidate with
    ``rest`` held, yet free to first order (a Gauss-Newton step of ``rest``: variable projection,
    Golub & Pereyra 1973, SIAM J. Numer. Anal. 10, 413): the model so far, held, can hide a candidate
    that it would make room for when refitted.  On a friction + sprung-mass draw of the reference car,
    the sprung mass swapped for a tyre-stiffness drift screened 299 behind in BIC with friction held
    and 10 behind projected; fitted jointly it is 0.8 ahead.  None when ``rest`` is empty."""
    if not rest:
        return None
    J = _as_fit(prob, list(rest)).jac
    U, sv, _ = np.linalg.svd(J, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0:
        return None
    return U[:, sv > REST_RANK_TOL * sv[0]]


def intervals(fitres: Fit, dof: int, chi2_per_dof: float | None = None) -> list[dict]:
    """95 % intervals from the Jacobian covariance, per parameter of every effect in the fit.

    Each row also says whether the parameter is ``identified`` (its interval spans at most
    :data:`IDENTIFIED_WIDTH` of its plausible range, ``interval_fraction``) and ends ``at_bound``.
    """
    J = fitres.jac
    k = J.shape[1]
    # From J's singular values, a direction the data do not move (below REST_RANK_TOL of the largest)
    # given the variance of that floor, not pinv(J^T J)'s zero: with pinv a seat's radii and centre of
    # gravity, with no seat mass to move, read as identified to the digit.
    try:
        _, sv, Vt = np.linalg.svd(J)
        s = np.zeros(k)
        s[:sv.size] = sv
        floor = REST_RANK_TOL * (s[0] if s[0] > 0 else 1.0)
        cov = (Vt.T / np.maximum(s, floor) ** 2) @ Vt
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
                        "absent": e.absent[j], "z": float(z), "se_z": float(se[i]), "strength": j in e.strength,
                        "interval_fraction": float(hi_z - lo_z), "identified": bool(hi_z - lo_z <= IDENTIFIED_WIDTH),
                        "at_bound": bool(z <= AT_BOUND_Z or z >= 1 - AT_BOUND_Z), "bound_ok": j in e.bound_ok})
            i += 1
    return out


# --------------------------------------------------------------------------- decision

@dataclass
class Settings:
    max_effects: int = 6                      # effects in an explanation (structural, drifts, artefacts alike)
    n_bootstrap: int = 19
    seed: int = 0
    candidates: Sequence[str] | None = None   # restrict the library (names); None = all
    max_nfev: int = 60
    joint_top: int = 3                        # candidates per partial explanation refitted jointly
    beam: int = 3                             # partial explanations carried to the next depth


def _explained(prob: Problem, flagged_cells: pd.DataFrame, f: Fit) -> dict:
    """Fraction of the excess chi2 (chi2 - n) of each flagged (path, band) cell the fit removes."""
    if flagged_cells.empty:
        return {"best": 0.0, "cells": {}}
    after = fpmod.cells(prob.d, prob.r(f.effects), prob.sigma, prob.noise.dof).set_index(["path", "band"])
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
        f0 = fit(prob, accepted, None, rows=train, max_nfev=HELDOUT_NFEV)
        f = fit(prob, accepted, cand, rows=train, starts=[full.values(cand.name)], max_nfev=HELDOUT_NFEV)
        r0, r = prob.r(f0.effects) / prob.sigma, prob.r(f.effects) / prob.sigma
        b, a = float(r0[held] @ r0[held]), float(r[held] @ r[held])
        folds.append({"held_out": label, "chi2_before": b, "chi2_after": a, "n": int(held.sum())})
        total_before += b
        total_after += a
    return {"passed": bool(total_after < total_before), "chi2_before": total_before, "chi2_after": total_after,
            "folds": folds}


def _bootstrap(prob: Problem, accepted, cand: Effect, settings: Settings, rng, fitted=None,
               d_chi2: float | None = None, analytic: float = 0.0) -> dict:
    """Improvements the candidate makes on parametric replicates of the model without it plus noise.

    With ``d_chi2`` (the effect's own improvement) the replicates stop once the decision is made
    (module doc, point 3): ``stopped`` says why ('all'; 'reached': a replicate reached ``d_chi2``;
    'decisive': ``d_chi2`` above ``BOOTSTRAP_DECISIVE`` x max(analytic, replicates so far); none run
    when ``d_chi2`` is not above ``analytic``)."""
    if d_chi2 is not None and d_chi2 <= analytic:   # fails the analytic threshold: no replicate can save it
        return {"n": 0, "of": settings.n_bootstrap, "stopped": "below the analytic threshold", "max": 0.0,
                "q95": 0.0, "improvements": []}
    H0 = prob.H(accepted)
    ln0 = np.log(np.abs(H0))
    imp, stopped = [], "all"
    # In each replicate only the candidate is fitted, the model so far (the other effects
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
        if d_chi2 is not None and imp[-1] >= d_chi2:
            stopped = "reached"
            break
        if d_chi2 is not None and len(imp) >= BOOTSTRAP_FIRST and \
                d_chi2 > BOOTSTRAP_DECISIVE * max(analytic, max(imp)) and len(imp) < settings.n_bootstrap:
            stopped = "decisive"
            break
    imp = np.array(imp)
    return {"n": int(imp.size), "of": settings.n_bootstrap, "stopped": stopped,
            "max": float(imp.max()) if imp.size else 0.0,
            "q95": float(np.quantile(imp, 0.95)) if imp.size else 0.0, "improvements": imp.round(3).tolist()}


def _strength_established(mine: list[dict]) -> bool:
    """Whether the 95 % interval of at least one strength parameter excludes "absent"."""
    return any(p["strength"] and not (p["low"] <= p["absent"] <= p["high"]) for p in mine)


def _pinned(e: Effect, j: int, value: float) -> tuple[float, float]:
    """Bounds holding parameter ``j`` of effect ``e`` at ``value``: a width of 1e-9 of its plausible
    range, so the fit's coordinates stay defined."""
    lo, hi = e.bounds[j]
    return (value, value + 1e-9 * (hi - lo))


def _lr_threshold(prob: Problem, f: Fit, dof: int) -> float:
    """The rise in chi2 above the fit ``f`` that shows ``dof`` held parameters matter: the chi2 quantile
    at 95 % for ``dof`` degrees of freedom, scaled as the intervals are (by chi2 per degree of freedom
    of ``f`` when above 1)."""
    scale = max(1.0, f.chi2 / max(prob.N - len(f.z), 1))
    return float(chi2_dist.isf(0.05, dof)) * scale


def _held_absent(e: Effect) -> Effect | None:
    """Effect ``e`` with its strength parameters held at "absent" and the rest of its form free (its
    starts so pinned), or None when that is the baseline by construction: no other parameter, or a
    strength whose "absent" is not the lower bound of a linear or square-root coordinate."""
    if e.k == len(e.strength) or any(e.log[j] is True or e.absent[j] != e.bounds[j][0] for j in e.strength):
        return None
    bounds = list(e.bounds)
    for j in e.strength:
        bounds[j] = _pinned(e, j, e.bounds[j][0])
    for j, (lo, hi) in e.absent_range.items():
        bounds[j] = (max(lo, bounds[j][0]), min(hi, bounds[j][1]))
    held = replace(e, bounds=tuple(bounds))
    return replace(held, starts=tuple(dict.fromkeys(_absent_start(e, held, s) for s in e.starts)))


def _absent_start(e: Effect, held: Effect, values) -> tuple[float, ...]:
    """Effect ``e``'s ``values`` as a start of its form held absent (:func:`_held_absent`): the strength
    at "absent", the rest inside the held bounds."""
    return held.clip(tuple(e.absent[j] if j in e.strength else x for j, x in enumerate(values)))


def strength_shown(prob: Problem, e: Effect, f: Fit, mine: list[dict], max_nfev: int = 60) -> tuple[bool, dict | None]:
    """Whether the data show effect ``e``'s strength at the fit ``f`` (its parameters ``mine``): the 95 %
    interval from the Jacobian (:func:`intervals`) excludes "absent", or, where it does not, the
    likelihood ratio does.  A linearised interval is a poor guide when the strength's direction is
    correlated with the form's other parameters or meets a bound (a seat mass on one path: the interval
    spans 0-40 kg while holding the mass at 0, the rest refitted, costs chi2 8.3).  So the form is
    refitted with its strength held at "absent" and the rest of it, and the other effects of ``f``,
    free (:func:`_held_absent`); the strength is shown when that costs more than the chi2 quantile at
    95 % for the strength's parameters, scaled as the intervals are (by chi2 per degree of freedom
    when above 1).  Returns (shown, the likelihood-ratio evidence or None when the interval decided)."""
    if _strength_established(mine):
        return True, None
    held = _held_absent(e)
    if held is None:
        return False, None
    others = [x for x in f.effects if x[0].name != e.name]
    mine_v = f.values(e.name)
    starts = [_absent_start(e, held, mine_v)] + list(held.starts)
    try:
        f0 = fit(prob, others, held, max_nfev=max_nfev, starts=starts, prescreen=SCREEN_STARTS)
    except RuntimeError:
        return False, None
    need = _lr_threshold(prob, f, len(e.strength) + len(e.absent_range))
    ev = {"chi2_strength_absent": f0.chi2, "d_chi2": f0.chi2 - f.chi2, "threshold": need}
    return f0.chi2 - f.chi2 > need, ev


def _switched_off(e: Effect, mine: list[dict]) -> bool:
    """Whether every strength parameter of effect ``e`` (its parameters ``mine`` at a fit) is within 0.01
    of "absent" in fit coordinates: the data have switched the form off."""
    z_absent = _to_z(e, e.absent)
    strong = [(j, p) for j, p in enumerate(mine) if p["strength"]]
    within = all(lo <= mine[j]["value"] <= hi for j, (lo, hi) in e.absent_range.items())
    return bool(strong) and within and all(abs(p["z"] - z_absent[j]) < 0.01 for j, p in strong)


def bound_demanded(prob: Problem, e: Effect, f: Fit, j: int, max_nfev: int = 60) -> tuple[bool, dict | None]:
    """Whether the data push parameter ``j`` of effect ``e`` onto the bound it ends on at the fit ``f``:
    held :data:`CONSTRAINED_SE_Z` inside it (fit coordinates), the rest of the form and the other
    effects of ``f`` refitted from ``f``'s values, the chi2 rises by more than the chi2 quantile at 95 %
    for one parameter, scaled as the intervals are (by chi2 per degree of freedom when above 1).  The
    linearised standard error alone does not say it: it scales with the noise, so a parameter the data
    barely move (a seat's fore-aft offset on one heave path, standard error 0.23 of its range at the
    true noise, 0.32 at an estimate 1.5 x too high) read as pushed onto its bound at the one noise and
    not at the other, and the true seat was called a bent form.  Returns (demanded, the evidence, or
    None when the refit failed: then the bound counts as demanded, as before this test)."""
    z = _to_z(e, f.values(e.name))
    zj = z[j] - CONSTRAINED_SE_Z if z[j] > 0.5 else z[j] + CONSTRAINED_SE_Z
    v = _from_z(e, [zj if i == j else zi for i, zi in enumerate(z)])
    bounds = list(e.bounds)
    bounds[j] = _pinned(e, j, v[j])
    held = replace(e, bounds=tuple(bounds), starts=())
    others = [x for x in f.effects if x[0].name != e.name]
    try:
        f1 = fit(prob, others, held, max_nfev=max_nfev, starts=[held.clip(v)])
    except RuntimeError:
        return True, None
    need = _lr_threshold(prob, f, 1)
    ev = {"parameter": e.params[j], "held_at": float(v[j]), "d_chi2": f1.chi2 - f.chi2, "threshold": need}
    return f1.chi2 - f.chi2 > need, ev


def _bent(e: Effect, mine: list[dict], prob: Problem, f: Fit) -> list[str]:
    """Why effect ``e``'s form does not fit at the fit ``f`` of ``prob`` (its parameters ``mine``),
    empty if it fits: its strength ran to "absent", or to the bound far from it, or a parameter the
    data constrain ended on a bound of its plausible range where the data demand that bound
    (:func:`bound_demanded`): the form is being bent to fit something else."""
    z_absent = _to_z(e, e.absent)
    out = []
    strong = [(j, p) for j, p in enumerate(mine) if p["strength"]]
    if _switched_off(e, mine):
        out.append("its strength ran to 'absent' (" + ", ".join(f"{p['name']}={p['value']:.4g}" for _, p in strong) + ")")
    bent = [p for j, p in enumerate(mine) if p["at_bound"] and not p["bound_ok"] and not p["strength"]
            and p["se_z"] < CONSTRAINED_SE_Z and abs(p["z"] - z_absent[j]) >= 0.01
            and bound_demanded(prob, e, f, j)[0]]
    if bent:
        out.append(", ".join(f"{p['name']} ends on its bound ({p['value']:.4g} of {p['bounds'][0]:.4g}-"
                             f"{p['bounds'][1]:.4g})" for p in bent))
    # a strength at its far bound is the form bent only where the data push it there (its standard
    # error small, as for the other parameters): an unidentified seat mass on one path lands anywhere
    # along its valley, 40 kg as well as 7
    strong = [p for _, p in strong if p["se_z"] < CONSTRAINED_SE_Z]
    at_far = [p for p in strong if p["absent"] != p["bounds"][1] and p["z"] > 1 - AT_BOUND_Z
              or p["absent"] == p["bounds"][1] and p["z"] < AT_BOUND_Z]
    if e.log[0] is True and strong and (strong[0]["z"] > 1 - AT_BOUND_Z or strong[0]["z"] < AT_BOUND_Z):
        at_far = strong
    if at_far:
        out.append("strength parameter at its far bound " + ", ".join(f"{p['name']}={p['value']:.4g}" for p in at_far))
    return out


def separating_measurement(ctx: Context, model_a, model_b, velocities_mm_s: Sequence[float] = (80.0,)) -> dict:
    """Where two explanations predict the most different response: the (mode, path, band) of the rig's
    measured paths (:data:`pipeline.dynamics.paths.MEASURED_PATHS`, 0.5-20 Hz) with the largest RMS of
    ``ln|H_a| - ln|H_b|``, and the frequency of the largest difference there (ln units)."""
    from pipeline.dynamics.models import CORNER_PATTERNS
    from pipeline.dynamics.paths import MEASURED_PATHS

    f = np.round(np.arange(0.5, 20.001, 0.25), 3)
    rows = []
    for mode, paths in MEASURED_PATHS.items():
        mean_pat = float(np.mean([abs(x) for x in CORNER_PATTERNS[mode].values()]))
        for path in paths:
            for v in velocities_mm_s:
                rows += [{"mode": mode, "path": path, "frequency_hz": fi, "magnitude": 1.0,
                          "input_amplitude_mm": v / (2 * np.pi * fi) * mean_pat} for fi in f]
    d = normalise(pd.DataFrame(rows))
    groups = make_groups(d, realise(ctx, []).asm.outputs)
    starts = FrictionStarts()
    rows = calibration_rows(d)

    def H(model):   # realise() leaves the calibration gains out; reference_factor applies them
        g = reference_factor(model, *rows)
        H = predict(realise(ctx, model), groups, len(d), starts)
        return H if g is None else H * g

    diff = np.log(np.abs(H(list(model_a))) / np.abs(H(list(model_b))))
    d = d.assign(diff=diff)
    cell = d.groupby(["mode", "path", "band"])["diff"].apply(lambda x: float(np.sqrt(np.mean(x ** 2))))
    mode, path, band = cell.idxmax()
    sub = d[(d["mode"] == mode) & (d["path"] == path) & (d["band"] == band)]
    i = sub["diff"].abs().idxmax()
    return {"mode": mode, "path": path, "band": band, "rms_difference_ln": float(cell.max()),
            "frequency_hz": float(d.at[i, "frequency_hz"]), "difference_ln": float(d.at[i, "diff"])}


def _as_fit(prob: Problem, accepted) -> Fit:
    """A Fit at the given values (z, Jacobian), for intervals of the final model."""
    return fit(prob, accepted, None, max_nfev=1)


def separation_phrase(sep: dict) -> str:
    """Where two explanations differ most (:func:`separating_measurement`), as the verdict says it."""
    return f"{sep['path']} in {sep['mode']} near {sep['frequency_hz']:.4g} Hz would separate them"


def step_phrase(step: dict) -> str:
    """One step as the verdict says it: the effect, or "A or B (indistinguishable ...)" with the measurement
    that would separate them, the parameters the data do not pin down, a form the answer's joint fit bent
    (a parameter on a bound: read the effect as where the gap is, not its values), and "partial" with
    where the gap stays."""
    text = step["effect"]
    if step.get("kind") == "artefact":
        text += ARTEFACT_NOTE
    alts = step.get("alternatives") or []
    if alts:
        sep = alts[0]["separated_by"]
        mark = lambda a: a["effect"] + (" [a measurement artefact]" if a.get("kind") == "artefact" else "")  # noqa: E731
        text = (" or ".join([text] + [mark(a) for a in alts]) +
                f" (indistinguishable on these data, dBIC <= {AMBIGUITY_DBIC:g}; {separation_phrase(sep)})")
    if step.get("not_identified"):
        text += " [not identified: " + ", ".join(
            f"{p['name']} {p['low']:.3g}-{p['high']:.3g} of {p['bounds'][0]:.3g}-{p['bounds'][1]:.3g} {p['unit']}"
            for p in step["parameters"] if p["name"] in step["not_identified"]) + "]"
    if step.get("form_does_not_fit"):
        text += " [its form does not fit at the answer's fit: " + "; ".join(step["form_does_not_fit"]) + "]"
    if step.get("partial"):
        text += (f" (partial: gap {step['gap_after']['ratio']:.1f} x noise remains" +
                 (f" at {', '.join(step['remaining'][:4])})" if step["remaining"] else ")"))
    return text


@dataclass
class Node:
    """A partial explanation: the effects in the model (fitted jointly), its chi2, and how it was reached."""

    effects: list                 # [(Effect, values)]
    chi2: float
    fit: Fit | None = None
    parent: "Node | None" = None
    added: Effect | None = None
    evidence: dict = field(default_factory=dict)
    screened: list = field(default_factory=list)   # (bic, Effect, Fit) of every candidate screened from here

    @property
    def names(self) -> frozenset:
        return frozenset(e.name for e, _ in self.effects)

    @property
    def k(self) -> int:
        return sum(e.k for e, _ in self.effects)

    def bic(self, lnN: float) -> float:
        """chi2 + (every free parameter) ln N: drifts and structural effects on the same footing."""
        return self.chi2 + self.k * lnN


def _holds_form(effects, e: Effect) -> bool:
    """Whether the model ``effects`` ([(Effect, values)]) already holds a form of effect ``e`` (itself,
    or another form of the same effect, :func:`.candidates.reduced_form`): one form of each at most."""
    return e.family in {x.family for x, _ in effects}


def _within_tolerance(e: Effect, values) -> str | None:
    """The reason a parameter drift or a calibration gain is too small to name (:data:`DRIFT_TOLERANCE`),
    or None."""
    k = kind(e)
    if k == "structural" or abs(float(values[0]) - 1.0) >= DRIFT_TOLERANCE:
        return None
    what, whose = ("drift", "nominal value's") if k == "drift" else ("gain error", "calibration's")
    return (f"a {what} of {100 * (float(values[0]) - 1):+.1f} % is within the {whose} tolerance "
            f"(+-{100 * DRIFT_TOLERANCE:.0f} %)")


def _analytic_threshold(n_pool: int, dof: int) -> float:
    """The chi2 improvement that ``dof`` more free parameters must exceed: the chi2_dof quantile at
    :data:`ALPHA_EFFECT` Bonferroni-corrected for ``n_pool`` candidates tried."""
    return float(chi2_dist.isf(ALPHA_EFFECT / max(n_pool, 1), dof))


def _plausible(prob: Problem, parent: Node, e: Effect, f: Fit, fp: dict, n_pool: int,
               max_nfev: int = 60) -> tuple[list[str], dict]:
    """The cheap checks of one candidate added to ``parent`` (reasons it fails, and the evidence)."""
    lnN = math.log(prob.N)
    d_chi2 = parent.chi2 - f.chi2
    analytic = _analytic_threshold(n_pool, e.k)
    ev = {"d_chi2": d_chi2, "d_bic": d_chi2 - e.k * lnN, "analytic_threshold": analytic,
          "fingerprint": fp["kinds"], "scope": fp["scope"], "flagged": fp["flagged"]}
    reasons = []
    if ev["d_bic"] <= 0:
        reasons.append(f"information criterion: dBIC = {ev['d_bic']:.1f} <= 0")
    if d_chi2 <= analytic:
        reasons.append(f"improvement d_chi2 = {d_chi2:.1f} below analytic threshold {analytic:.1f}")
    mine = [p for p in intervals(f, prob.N - len(f.z)) if p["effect"] == e.name]
    reasons += [f"this form does not fit: {why}" for why in _bent(e, mine, prob, f)]
    small = _within_tolerance(e, f.values(e.name))
    if small:
        reasons.append(small)
    expl = _explained(prob, fp["cells"][fp["cells"]["flagged"]], f)
    ev["explained_fraction"] = expl
    if fp["flagged"] and expl["best"] < MIN_EXPLAINED:   # no cell flagged: the nested tests alone decide
        reasons.append(f"explains at most {expl['best']:.0%} of the excess chi2 of any flagged cell "
                       f"(needs {MIN_EXPLAINED:.0%})")
    # The strength last: where its interval cannot tell, the likelihood ratio costs a refit of the form
    # (with friction, of the time domain's corrected model too), which a candidate already rejected
    # for another reason does not need: the decision is the same, only this reason is not measured.
    if reasons and not _strength_established(mine):
        reasons.append("95% interval of the strength parameter includes 'absent' (likelihood ratio not "
                       "tried: rejected for the reasons before)")
        return reasons, ev
    shown, lr = strength_shown(prob, e, f, mine, max_nfev)
    if lr is not None:
        ev["strength_likelihood_ratio"] = lr
    if not shown:
        reasons.append("95% interval of the strength parameter includes 'absent'" +
                       (f" and holding it there costs only d_chi2 = {lr['d_chi2']:.1f} "
                        f"(needs {lr['threshold']:.1f})" if lr is not None else ""))
    return reasons, ev


def _expand(prob: Problem, node: Node, lib: list, settings: Settings, depth: int, rejected: list, log) -> list:
    """Children of a partial explanation: every compatible candidate screened (the model so far held at
    its values), the best ``joint_top`` by BIC refitted jointly, and those passing the cheap checks.
    (Not free to first order, as the swaps are, :func:`rest_basis`: with it here the default simulated
    study's search ended in a worse explanation, BIC 81,055 against 8,613, its powertrain at 12.3 Hz.)"""
    lnN = math.log(prob.N)
    r = prob.r(node.effects)
    fp = fpmod.fingerprint(prob.d, r, prob.sigma, prob.H(node.effects), prob.noise.dof)
    node.evidence.setdefault("fingerprint_after", {k: v for k, v in fp.items() if k != "cells"})
    # The omnibus test gates the search: no discrepancy at the baseline, nothing to explain.  Once one is
    # established, a residual the omnibus test calls noise may still hold an effect a nested test of
    # one candidate (its own few parameters, Bonferroni over the pool) detects with far more power;
    # then no cell is flagged, so no fingerprint says which candidates fit and every one is screened
    # (as when only the overall chi2, no single cell, is above noise).
    if fp["consistent_with_noise"] and not node.effects:
        return []
    open_pool = not fp["flagged"]
    pool = []
    for e in lib:
        if _holds_form(node.effects, e):
            continue
        ok, why = (True, "") if open_pool else fpmod.compatible(e, fp)
        if ok:
            pool.append(e)
        else:
            rejected.append({"step": depth, "after": sorted(node.names), "effect": e.name, "reason": why})
    for e in pool:
        try:
            f = fit(prob, node.effects, e, max_nfev=settings.max_nfev, joint=False, prescreen=SCREEN_STARTS)
        except RuntimeError as err:   # no start converged: this candidate gives no fit here, said, not fatal
            rejected.append({"step": depth, "after": sorted(node.names), "effect": e.name, "reason": str(err)})
            continue
        node.screened.append((f.chi2 + (node.k + e.k) * lnN, e, f))
        if log:
            log(f"  depth {depth}: {sorted(node.names)} + {e.name}: chi2 {f.chi2:.1f}")
    node.screened.sort(key=lambda t: t[0])
    children = []
    for _, e, f in node.screened[:settings.joint_top]:
        if node.effects:   # jointly: the model so far free, warm-started (kept at the screen if that was better)
            fj = fit(prob, node.effects, e, max_nfev=settings.max_nfev, starts=[f.values(e.name)])
            f = fj if fj.chi2 <= f.chi2 else _as_fit(prob, f.effects)
        elif e.k >= FULL_STARTS_K:   # a resonance form on its own: from every one of its start points
            fj = fit(prob, [], e, max_nfev=settings.max_nfev)
            f = fj if fj.chi2 <= f.chi2 else f
        reasons, ev = _plausible(prob, node, e, f, fp, len(pool), settings.max_nfev)
        if reasons:
            rejected.append({"step": depth, "after": sorted(node.names), "effect": e.name,
                             "reason": "; ".join(reasons), "evidence": ev})
            continue
        children.append(Node(list(f.effects), f.chi2, f, node, e, ev))
    with_friction = [c for c in children if FRICTION in c.names]
    if prob.defect is None and with_friction and not prob.defect_failed:
        # the describing function's error at the first friction fit, kept for every later model with
        # friction (refreshed at the chosen explanation: _search); these children refitted under it
        prob.set_defect(min(with_friction, key=lambda c: c.chi2).effects)
        children = [_refit(prob, c.effects, settings, like=c) if FRICTION in c.names else c for c in children]
    return children


def _refit(prob: Problem, effects, settings: Settings, like: Node | None = None) -> Node:
    """The effects refitted jointly from their values (``like``: keep that node's place in the search)."""
    if not effects:
        return Node([], float(np.sum((prob.r([]) / prob.sigma) ** 2)))
    f = fit(prob, effects, None, max_nfev=settings.max_nfev)
    if like is not None:
        return Node(list(f.effects), f.chi2, f, like.parent, like.added, like.evidence)
    return Node(list(f.effects), f.chi2, f)


def _settle_defect(prob: Problem, best: Node, settings: Settings, log=None) -> Node:
    """Recompute the friction's time-domain correction at the chosen explanation and refit it, until the
    correction settles (:data:`DEFECT_ROUNDS`, :data:`DEFECT_SETTLED`): the search's models were
    corrected at its first friction fit, the answer is fitted under its own.  An effect that was needed
    only for the old correction fails its confirmation (:func:`_confirm`, under the settled one)."""
    for i in range(DEFECT_ROUNDS):
        if FRICTION not in best.names:
            break
        change = prob.set_defect(best.effects)
        best = _refit(prob, best.effects, settings)
        if log:
            log(f"  friction time-domain correction {i + 1}: moved ln|H| by at most {change:.4f}")
        if change < DEFECT_SETTLED * float(np.min(prob.sigma)):
            break
    return best


def _forward(prob: Problem, lib: list, settings: Settings, rejected: list, log, start: list) -> tuple[Node, list]:
    """Forward selection from the partial explanations ``start`` with a beam of ``settings.beam`` per depth:
    the explanation of least BIC, and every node kept."""
    lnN = math.log(prob.N)
    beam = list(start)
    best = min(beam, key=lambda n: n.bic(lnN))
    kept = list(beam)
    for depth in range(1, settings.max_effects + 1):
        children = {}
        for node in beam:
            if len(node.effects) >= settings.max_effects:
                continue
            for c in _expand(prob, node, lib, settings, depth, rejected, log):
                if c.names not in children or c.chi2 < children[c.names].chi2:
                    children[c.names] = c
        better = sorted((c for c in children.values() if c.bic(lnN) < c.parent.bic(lnN)), key=lambda c: c.bic(lnN))
        if not better:
            break
        beam = better[:settings.beam]
        kept += beam
        if beam[0].bic(lnN) < best.bic(lnN):
            best = beam[0]
        elif best.evidence.get("fingerprint_after", {}).get("consistent_with_noise"):
            break   # the best explains all but noise and a whole depth more did not beat it
    return best, kept


def _backward(prob: Problem, best: Node, settings: Settings, rejected: list) -> Node:
    """Drop any effect whose removal (the rest refitted) does not raise the BIC, one at a time."""
    lnN = math.log(prob.N)
    while len(best.effects) > 1:
        trials = [_refit(prob, [x for x in best.effects if x[0] is not e], settings) for e, _ in best.effects]
        trial = min(trials, key=lambda n: n.bic(lnN))
        if trial.bic(lnN) > best.bic(lnN):
            break
        dropped = sorted(best.names - trial.names)
        rejected.append({"step": "backward", "effect": dropped[0],
                         "reason": f"backward elimination: the model without it has the lower or equal BIC "
                                   f"({trial.bic(lnN):.1f} vs {best.bic(lnN):.1f})"})
        best = trial
    return best


def _search(prob: Problem, lib: list, settings: Settings, rejected: list, log) -> tuple[Node, list]:
    """The explanation of least BIC (see the module doc), and every partial explanation kept, best first.

    The drifts of nominal parameters and the calibration gains are searched on their own first and
    their best explanation joins the empty model as a start of the full search: a baseline far off in
    a nominal value (the printed tyre stiffness of a radial tyre is about twice too stiff), or data
    read against a mis-calibrated reference, hides every structural effect from a screen against it.
    After backward elimination (and the friction's correction settled at the explanation:
    :func:`_settle_defect`, before the swaps, whose fits the report's alternatives reuse) each effect,
    and each two of a small explanation (:func:`_pair_swaps`), is tried swapped for every other candidate
    (:func:`_swaps`, screened with the rest of the explanation free to first order); a swap that lowers
    the BIC is taken and the search goes on from it."""
    lnN = math.log(prob.N)
    root = _refit(prob, [], settings)
    drifts = [e for e in lib if kind(e) != "structural"]   # drifts and calibration gains
    d_best, kept = _forward(prob, drifts, settings, rejected, log, [root]) if drifts else (root, [root])
    start = [root] + ([d_best] if d_best is not root else [])
    best, more = _forward(prob, lib, settings, rejected, log, start)
    kept += more
    best = _settle_defect(prob, _backward(prob, best, settings, rejected), settings, log)
    if FRICTION in best.names and prob.defect is not None:
        # The search read its fingerprints (the cells it flagged, the gate of MIN_EXPLAINED) under the
        # correction of its first friction fit, which can be far from the settled one (bench: ln|H| moved
        # by 0.25): a second effect beside the friction can have been screened out against cells that
        # were the old correction's error.  So the search goes on from the settled explanation.
        more_best, more = _forward(prob, lib, settings, rejected, log, [best])
        kept += more
        if more_best is not best:
            best = _settle_defect(prob, _backward(prob, more_best, settings, rejected), settings, log)
    for _ in range(MAX_SWAP_ROUNDS):
        swaps = [(b, (e,), node) for e, _ in best.effects for b, a, node in _swaps(prob, best, (e,), settings, lib)]
        swaps += [(b, pair, node) for b, pair, a, node in _pair_swaps(prob, best, settings, lib)]
        swaps = [t for t in swaps if t[0] < -1.0]
        if not swaps:
            break
        behind, drop, node = min(swaps, key=lambda t: t[0])
        for e in drop:   # one entry per effect taken out (two for a two-for-one swap)
            together = "".join(f" with {x.name}" for x in drop if x is not e)
            how = ("re-seated: fitted afresh from its own starts beside the rest" if node.added.name == e.name
                   else f"swapped{together} for {node.added.name}")
            rejected.append({"step": "swap", "effect": e.name, "reason": f"{how}: BIC lower by {-behind:.1f}"})
        best, more = _forward(prob, lib, settings, rejected, log, [node])
        kept += more
        best = _settle_defect(prob, _backward(prob, best, settings, rejected), settings, log)
    return best, sorted(kept, key=lambda n: n.bic(lnN))


def _confirm(prob: Problem, best: Node, settings: Settings, rng, rejected: list,
             lib: Sequence[Effect]) -> tuple[Node, dict]:
    """The expensive checks of each effect of the chosen explanation, the others held in the model: its
    removal (the rest refitted) costs more than the significance threshold (analytic Bonferroni and the
    parametric bootstrap), the held-out part's chi2 falls with it, and its strength has not run to
    "absent" at the explanation's own fit (a form the data have switched off is not a name, however
    much the rest refitted without it lose: the search kept it at another fit).  A failing effect is
    dropped (the weakest first) and the rest checked again.  When every effect passes, a front and a
    rear drift of one parameter (:func:`.candidates.merged_drift`) must also differ: merged into the
    one drift of both (the rest refitted), the chi2 rises by more than the analytic threshold of the one
    parameter the split adds, or the merged drift replaces them and the rest is checked again (each
    half's removal tests only whether that half differs from nominal; the search reaches a split and
    its equivalent "drift + one half" alike, and a noise realisation can put the split ahead in BIC).
    ``lib``: the candidates (their number is the Bonferroni pool).  Returns the confirmed node and each
    effect's evidence."""
    n_pool = len(lib)
    while True:
        evidence, failed = {}, []
        if not best.effects:   # every effect dropped
            return best, {}
        # the explanation's own fit (its Jacobian, no model solved: the rest of the workflow unchanged)
        at_fit = best.fit if best.fit is not None and best.fit.n_fixed == 0 else _as_fit(prob, best.effects)
        iv = intervals(at_fit, prob.N - len(at_fit.z))
        for e, v in best.effects:
            others = [x for x in best.effects if x[0] is not e]
            without = _refit(prob, others, settings)
            d_chi2 = without.chi2 - best.chi2
            analytic = _analytic_threshold(n_pool, e.k)
            ho = _heldout(prob, without.effects, e, best.fit)
            bs = (_bootstrap(prob, without.effects, e, settings, rng, fitted=tuple(v), d_chi2=d_chi2,
                             analytic=analytic) if settings.n_bootstrap > 0 else {"max": 0.0})
            thr = max(analytic, bs["max"])
            ev = {"d_chi2_removed": d_chi2, "analytic_threshold": analytic, "bootstrap": bs,
                  "significance_threshold": thr, "held_out": ho}
            why = []
            if d_chi2 <= thr:
                why.append(f"removing it costs d_chi2 = {d_chi2:.1f}, not above the threshold {thr:.1f}")
            if not ho["passed"]:
                why.append("held-out gap did not fall")
            mine = [p for p in iv if p["effect"] == e.name]
            if _switched_off(e, mine):
                why.append("its strength ran to 'absent' at the explanation's fit ("
                           + ", ".join(f"{p['name']}={p['value']:.4g}" for p in mine if p["strength"]) + ")")
            small = _within_tolerance(e, v)
            if small:
                why.append(small)
            evidence[e.name] = ev
            if why:
                failed.append((d_chi2, e, "; ".join(why)))
        if not failed:
            merged = _merge_split_drifts(prob, best, settings, lib, rejected)
            if merged is None:
                return best, evidence
            best = merged
            continue
        d_chi2, e, why = min(failed, key=lambda t: t[0])
        rejected.append({"step": "confirm", "effect": e.name, "reason": why, "evidence": evidence[e.name]})
        best = _refit(prob, [x for x in best.effects if x[0] is not e], settings)


def _merge_split_drifts(prob: Problem, best: Node, settings: Settings, lib: Sequence[Effect],
                        rejected: list) -> Node | None:
    """The explanation with its least significant front/rear split of a drift merged into the one drift
    of both (:func:`_confirm`), or None when every split present costs more than its threshold to merge."""
    by_name = {e.name: e for e in lib}
    trials = []
    for (a, va), (b, vb) in itertools.combinations(best.effects, 2):
        x = by_name.get(merged_drift(a.name, b.name) or "")
        if x is None or x.name in best.names:
            continue
        start = tuple(math.sqrt(p * q) for p, q in zip(va, vb))   # between the two scales
        rest = [t for t in best.effects if t[0] is not a and t[0] is not b]
        node = _refit(prob, rest + [(x, start)], settings)
        dof = a.k + b.k - x.k
        thr = _analytic_threshold(len(lib), dof)
        trials.append((node.chi2 - best.chi2, thr, a, b, x, node))
    weak = [t for t in trials if t[0] <= t[1]]
    if not weak:
        return None
    d_chi2, thr, a, b, x, node = min(weak, key=lambda t: t[0] - t[1])
    for e, other in ((a, b), (b, a)):
        rejected.append({"step": "confirm", "effect": e.name,
                         "reason": f"merged with {other.name} into {x.name}: front and rear differ by d_chi2 = "
                                   f"{d_chi2:.1f}, not above the threshold {thr:.1f}"})
    return node


def _swaps(prob: Problem, best: Node, drop: tuple, settings: Settings, lib: list) -> list[tuple]:
    """The effects ``drop`` (one, or two: :func:`_pair_swaps`) swapped for each other compatible candidate,
    and one structural effect for itself (re-seated), the rest of the explanation kept: every candidate
    screened with the rest held but free to first order (:func:`rest_basis`), the closest
    :data:`MAX_ALTERNATIVE_REFITS` refitted jointly.  A candidate is compatible when it can produce the
    fingerprint of the rest's residual at its values, or of the rest refitted without ``drop`` (the
    rest fitted beside an effect has absorbed part of what a replacement would explain: a seat form
    bent to a tyre-stiffness drift leaves a residual on the seat paths alone, which rules out a tyre
    damper, until it is refitted on its own).  Returns (BIC behind the explanation, candidate, its
    node), behind < 0 meaning the swap is better.  Cached on the problem (the search's last round and
    the report's alternatives ask the same)."""
    dropped = {x.name for x in drop}
    key = (tuple((x.name, tuple(np.round(v, 9))) for x, v in best.effects), tuple(sorted(dropped)))
    if key in prob.swap_cache:
        return prob.swap_cache[key]
    lnN = math.log(prob.N)
    others = [x for x in best.effects if x[0].name not in dropped]
    k_others = sum(x[0].k for x in others)
    fps = [fpmod.fingerprint(prob.d, prob.r(others), prob.sigma, prob.H(others), prob.noise.dof)]
    if others:
        alone = _refit(prob, others, settings).effects
        fps.append(fpmod.fingerprint(prob.d, prob.r(alone), prob.sigma, prob.H(alone), prob.noise.dof))
    screened, basis = [], rest_basis(prob, others)
    # as in the search (_expand): where the rest's residual flags no cell, every candidate is
    # screened, the nested comparison deciding
    open_pool = any(not fp["flagged"] for fp in fps)
    for a in lib:
        # an effect "swapped" for itself is re-seated: fitted afresh from its own starts beside the rest.
        # A form added to a node keeps the basin it was first fitted in as the search grows round it
        # (on the small study a powertrain first fitted beside the wrong drift sat at 17 Hz, its offset
        # on a bound, 39,000 in chi2 worse than at 10.5 Hz); structural forms only, whose several
        # parameters have several basins (a drift's one scale is refitted by every joint fit)
        reseat = len(drop) == 1 and a.name in dropped and kind(a) == "structural"
        if not reseat and (a.name in best.names or _holds_form(others, a)
                           or not (open_pool or any(fpmod.compatible(a, fp)[0] for fp in fps))):
            continue
        try:
            f = fit(prob, others, a, max_nfev=settings.max_nfev, joint=False, prescreen=SCREEN_STARTS,
                    project=basis)
        except RuntimeError:   # no start converged: no swap with this candidate
            continue
        screened.append((f.screen_chi2 + (k_others + a.k) * lnN, a, f))
    screened.sort(key=lambda t: t[0])
    out = []
    for bic_s, a, f in screened[:MAX_ALTERNATIVE_REFITS]:
        if bic_s - best.bic(lnN) > 4 * AMBIGUITY_DBIC:
            break
        fj = fit(prob, others, a, max_nfev=settings.max_nfev, starts=[f.values(a.name)]) if others else f
        if fj.chi2 > f.chi2:
            fj = _as_fit(prob, f.effects)
        node = Node(list(fj.effects), fj.chi2, fj, None, a)
        out.append((node.bic(lnN) - best.bic(lnN), a, node))
    prob.swap_cache[key] = out
    return out


def _pair_swaps(prob: Problem, best: Node, settings: Settings, lib: list) -> list[tuple]:
    """Every two effects of the explanation swapped for one other candidate (:func:`_swaps`): a tyre
    damper can do what two drifts do, and the search's one-for-one swaps and single-effect steps never
    compare them.  Tried when the explanation has at most :data:`MAX_PAIR_SWAP_EFFECTS` effects (the
    pairs grow as its square, each a screen of the library).  Returns (BIC behind, the two effects,
    candidate, its node)."""
    effs = [e for e, _ in best.effects]
    if not 2 <= len(effs) <= MAX_PAIR_SWAP_EFFECTS:
        return []
    return [(b, pair, a, node) for pair in itertools.combinations(effs, 2)
            for b, a, node in _swaps(prob, best, pair, settings, lib)]


def _stands(prob: Problem, node: Node, a: Effect) -> tuple[bool, list[dict]]:
    """Whether effect ``a`` at ``node``'s fit stands as an explanation's effect: its strength's interval
    excludes "absent", its form fits (no bound reached), it exceeds its tolerance.  With its parameters."""
    iv = [p for p in intervals(node.fit, prob.N - len(node.fit.z)) if p["effect"] == a.name]
    ok = (not _bent(a, iv, prob, node.fit) and not _within_tolerance(a, node.fit.values(a.name))
          and strength_shown(prob, a, node.fit, iv)[0])
    return ok, iv


def _levels(prob: Problem) -> list[float]:
    """The table's amplitude levels (mm/s), at which the separating measurement is predicted."""
    return sorted({float(x[:-4]) for x in prob.d["amp"].unique()})


def _alternatives(prob: Problem, best: Node, e: Effect, settings: Settings, lib: list) -> list[dict]:
    """Other candidates that explain what ``e`` explains as well (:func:`_swaps` within
    :data:`AMBIGUITY_DBIC` of the explanation's BIC), their own strength established and their form
    fitting (:func:`_stands`); with each, its gap and the measurement that would separate it from ``e``."""
    out, levels = [], _levels(prob)
    for behind, a, node in _swaps(prob, best, (e,), settings, lib):
        if behind > AMBIGUITY_DBIC or a.name == e.name:   # e re-seated is e
            continue
        ok, iv = _stands(prob, node, a)
        if not ok:
            continue
        out.append({"effect": a.name, "kind": kind(a), "d_bic_behind": float(behind),
                    "gap": gap_summary(prob.d, prob.r(node.effects), prob.sigma)["ratio"], "parameters": iv,
                    "separated_by": separating_measurement(prob.ctx, best.effects, node.effects, levels)})
    return out


def _alternative_explanations(prob: Problem, best: Node, kept: list) -> list[dict]:
    """Whole explanations of the search (``kept``, with the two-for-one swaps) other than the chosen one whose BIC is within
    :data:`AMBIGUITY_DBIC` of its BIC, and that are not the chosen one with effects added or taken away,
    nor with one effect swapped (a step's alternatives say that): on one heave path a powertrain alone
    and a sprung-mass drift with a tyre-stiffness drift can predict the same.  Each of their effects
    stands at their fit (:func:`_stands`); each with its gap and the measurement that would separate
    it from the chosen one.  At most :data:`MAX_ALTERNATIVE_EXPLANATIONS`, closest first."""
    lnN, levels = math.log(prob.N), _levels(prob)
    out, seen = [], set()
    for n in sorted(kept, key=lambda n: abs(n.bic(lnN) - best.bic(lnN))):
        names = n.names
        d = n.bic(lnN) - best.bic(lnN)
        if abs(d) > AMBIGUITY_DBIC or len(out) >= MAX_ALTERNATIVE_EXPLANATIONS:
            break
        if (n.fit is None or not names or names in seen or names <= best.names or names >= best.names
                or (len(names) == len(best.names) and len(names - best.names) == 1)):
            continue
        seen.add(names)
        stands = [_stands(prob, n, e) for e, _ in n.effects]
        if not all(ok for ok, _ in stands):
            continue
        out.append({"effects": [e.name for e, _ in n.effects], "kinds": [kind(e) for e, _ in n.effects],
                    "d_bic_behind": float(d), "k": n.k,
                    "gap": gap_summary(prob.d, prob.r(n.effects), prob.sigma)["ratio"],
                    "parameters": [p for _, iv in stands for p in iv],
                    "separated_by": separating_measurement(prob.ctx, best.effects, n.effects, levels)})
    return out


def explanation_phrase(alt: dict) -> str:
    """An alternative explanation as the verdict says it."""
    sep = alt["separated_by"]
    return (f"or, as well on these data (dBIC {alt['d_bic_behind']:+.1f}): " + " + ".join(alt["effects"]) +
            f" ({separation_phrase(sep)})")


def run(data: pd.DataFrame, occupant: str, settings: Settings | None = None, *, normalised: bool = False,
        noise=None, log=None) -> dict:
    """The whole workflow on one measured table: returns the result dict written to effects.json."""
    settings = settings or Settings()
    t0 = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    prob = Problem(data, occupant, normalised=normalised, noise=noise)
    lib = candidate_library(prob.ctx) + calibration_candidates(prob.modes, prob.paths)
    if settings.candidates is not None:
        lib = [e for e in lib if e.name in set(settings.candidates)]
    rejected: list[dict] = []
    baseline_gap = gap_summary(prob.d, prob.r([]), prob.sigma)
    best, kept = _search(prob, lib, settings, rejected, log)
    best, confirm = _confirm(prob, best, settings, rng, rejected, lib) if best.effects else (best, {})
    lnN = math.log(prob.N)
    accepted = list(best.effects)
    final_fit = _as_fit(prob, accepted) if accepted else None
    iv = intervals(final_fit, prob.N - len(final_fit.z)) if final_fit is not None else []
    # the steps, largest contribution first: the gap as the explanation's effects are added in that order
    # (at their final values)
    order = sorted(accepted, key=lambda x: -confirm[x[0].name]["d_chi2_removed"])
    r_fin = prob.r(accepted)
    final_fp = fpmod.fingerprint(prob.d, r_fin, prob.sigma, prob.H(accepted), prob.noise.dof)
    final_gap = gap_summary(prob.d, r_fin, prob.sigma)
    # the explanation is partial when the gap stays above PARTIAL_RATIO x noise with all its effects in;
    # its last step (the smallest contribution) then says so, with where the gap remains
    partial = bool(accepted) and final_gap["ratio"] > PARTIAL_RATIO
    steps, so_far = [], []
    for i, (e, v) in enumerate(order):
        gb = gap_summary(prob.d, prob.r(so_far), prob.sigma)
        so_far = so_far + [(e, v)]
        ga = gap_summary(prob.d, prob.r(so_far), prob.sigma)
        mine = [p for p in iv if p["effect"] == e.name]
        last = i == len(order) - 1
        steps.append({"effect": e.name, "kind": kind(e), "description": e.description, "parameters": mine,
                      "not_identified": [p["name"] for p in mine if not p["identified"]],
                      # each form was checked when it was added; a later joint refit can still bend it
                      "form_does_not_fit": _bent(e, mine, prob, final_fit),
                      "alternatives": _alternatives(prob, best, e, settings, lib),
                      "partial": bool(partial and last),
                      "remaining": list(final_fp["flagged"]) if partial and last else [],
                      "gap_before": gb, "gap_after": ga, "evidence": confirm[e.name]})
        if log:
            log(f"accepted {e.name}")
    named = [s["effect"] for s in steps]
    said = [step_phrase(s) for s in steps]
    other = (_alternative_explanations(prob, best, kept + [n for *_, n in _pair_swaps(prob, best, settings, lib)])
             if accepted else [])
    said_all = " + ".join(said) + "".join("; " + explanation_phrase(a) for a in other)
    if final_fp["consistent_with_noise"]:
        verdict = said_all if said else "none"
    else:
        where = ", ".join(final_fp["flagged"][:6]) or "no single (path, band) cell: the overall chi2"
        verdict = (said_all + "; " if said else "") + f"unexplained discrepancy at {where}"
    if prob.defect_failed and FRICTION in best.names:
        verdict += ("; the friction's time-domain check failed (" +
                    ("its correction is from an earlier model" if prob.defect is not None else
                     "its describing function alone is fitted") + ")")
    explored = [{"effects": sorted(n.names), "chi2": n.chi2, "bic": n.bic(lnN), "k": n.k} for n in kept[:12]]
    return {"verdict": verdict, "effects": named,
            "structural_effects": [e.name for e, _ in order if kind(e) == "structural"],
            "artefacts": [e.name for e, _ in order if kind(e) == "artefact"],
            "baseline_gap": baseline_gap, "steps": steps, "alternative_explanations": other,
            "rejected": rejected, "explored": explored,
            "criterion": {"name": "BIC", "n_points": prob.N, "bic_final": best.bic(lnN),
                          "bic_baseline": _refit(prob, [], settings).bic(lnN),
                          "free_parameters": best.k, "beam": settings.beam},
            "final_gap": final_gap, "partial": partial, "noise": prob.noise.to_dict(),
            "final_parameters": iv,
            "friction_time_domain": ({"corrected_at": prob.defect_at or None,
                                      "largest_correction_ln": (float(np.max(np.abs(np.log(np.abs(prob.defect)))))
                                                                if prob.defect is not None else None),
                                      "failed": list(prob.defect_failed)}
                                     if prob.defect is not None or prob.defect_failed else None),
            "final_fingerprint": {k: v for k, v in final_fp.items() if k != "cells"},
            "peaks_baseline": peak_errors(prob.d, prob.H([])), "peaks_final": peak_errors(prob.d, prob.H(accepted)),
            "occupant": occupant, "n_points": prob.N, "runtime_s": time.perf_counter() - t0,
            "_problem": prob, "_accepted": accepted}
