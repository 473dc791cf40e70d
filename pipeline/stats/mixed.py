"""Linear mixed-effects models of the ratings on log10 seat acceleration (statsmodels MixedLM).

The ratings are repeated measures: every participant rates every level of
every frequency, so each person gets a random intercept and a random slope on
log acceleration (Laird and Ware 1982; the random-slope structure is what the
thesis's person-dependent spread, Chapter 5, calls for). Two families:

- **per frequency** (mode, frequency): ``rating ~ log10_accel [+ covariates]``,
  random intercept and slope per participant;
- **pooled per mode**: ``rating ~ C(frequency, Sum) * log10_accel [+ covariates]``,
  random intercept and slope per participant, plus a participant-by-frequency
  variance component (``vc_formula = {"participant_frequency": "0 + C(frequency)"}``:
  a person's level at one frequency departs from their level overall).
  Frequency is *sum* (deviation) coded, so ``Intercept`` is the mean over
  frequencies of the rating at the centre acceleration and ``log10_accel`` is
  the **mean over frequencies of the slope**: the pooled slope of the summary;
  ``frequency[S.f]`` and ``frequency[S.f]:log10_accel`` are frequency f's
  departures from those means (the last frequency's is minus their sum).

``log10_accel`` is log10 of the unweighted seat RMS acceleration (m/s^2)
minus a centre, the mean of log10 acceleration over the model's rows
(recorded in ``log10_accel_centre``): the intercept is the rating at
acceleration ``10**centre`` m/s^2, and the slope is in rating points per
decade of acceleration (a tenfold increase). Optional participant covariates
(``[statistics] covariates`` in study.toml: ``weight_kg``, ``height_m``,
``age_years``, ``sex``) enter as fixed effects, centred on their mean over
participants (a categorical one as centred indicators of its non-reference
levels, e.g. ``sex_M``), so intercept and slope stay those of the average
participant.

Estimation and diagnostics
--------------------------
- Estimates come from the **REML** fit (statsmodels'), standard errors from
  sigma^2 (X' V^-1 X)^-1 at its estimates (:func:`fixed_effects_cov`, as
  lme4). Intervals and p-values use Student's t with containment-style
  degrees of freedom (:func:`term_df`, column ``df``): the slope's is
  ``n_groups - 1``. statsmodels reports normal (z) intervals, which with the
  study's 24 participants, let alone a 6-person pilot, are too narrow: on
  simulated studies of 15 people they cover the true slope in about 90 % of
  repeats, the t intervals in about 95 % (``tests/stats/test_mixed.py``).
- ``cov_intercept``: the REML covariance of each estimate with the
  intercept's (for the delta method of the contours).
- Each fit tries the optimisers :data:`OPTIMISERS` in turn (L-BFGS, then
  Powell, then Nelder-Mead, each from statsmodels' default start) and
  records the one used (``optimiser``): the first that reports convergence
  with a finite log-likelihood and a positive-definite Hessian (or a variance
  on the boundary), else the converged attempt with the highest
  log-likelihood, else (``converged = False``, ``status = "not converged"``,
  estimates still reported) the best attempt (:func:`fit_mixedlm`). Every
  warning raised by any attempt of any fit of the model (REML and ML) is
  kept (``warnings``, prefixed by the fit and the optimiser).
- **Random structure, as lme4 chooses it** (:func:`singular_components`):
  the fit is singular when an element of the diagonal of theta, the lower
  Cholesky factor of the random-effects covariance relative to the residual
  variance (statsmodels' ``cov_re_unscaled``; lme4's relative covariance
  factor), is below :data:`SINGULAR_TOL` = 1e-4 (``lme4::isSingular``): a zero
  intercept or slope variance, or a correlation of +-1. statsmodels' optimisers
  often stop short of such a boundary (theta up to ~0.35, the REML
  log-likelihood up to 0.03 below lme4's), so an element below
  :data:`INTERIOR_THETA` = 0.5 is also singular when the REML fit holding it at
  the tolerance reaches a log-likelihood at least as high as the fit's, up to
  :data:`SINGULAR_LLF_TOL` = 1e-4 (the two optimisers' precision: a tie decided
  by rounding would flip with the CPU's linear-algebra kernels). Where the intercept-and-slope block is singular the
  model is refitted with a random intercept only and ``re_structure`` says so
  and why. A participant-by-frequency variance found singular in a pooled
  model is not removed: the model is refitted with it held at the tolerance
  where that is at least as good (the REML optimum statsmodels stopped short
  of; ``optimiser`` gets ``+boundary``), and it is flagged.
  ``tests/stats/test_r_agreement.py`` compares the choice with lme4's.
- **Boundary** flags (``boundary``, ``boundary_components``, of the reported
  model): a variance component whose contribution to the rating variance is
  below :data:`BOUNDARY_REL_TOL` of the residual variance (for the slope: its
  variance times the mean square of ``log10_accel``), a random-effects
  correlation with |r| >= 1 - :data:`BOUNDARY_REL_TOL` (``singular cov_re``),
  or a participant-by-frequency variance singular by the rule above.
- **ML refits** (same fixed effects) give the likelihood-ratio test of the
  random slope, ``lrt_stat = 2 (llf_ML(intercept + slope) - llf_ML(intercept))``
  with the boundary-corrected p-value ``0.5 P(chi2_1 > s) + 0.5 P(chi2_2 > s)``
  (Self and Liang 1987; Stram and Lee 1994), the AIC of the reported random
  structure, and, with covariates, their LRT (chi-square, df = number of
  covariate columns).
- The pooled model leaves out frequencies with a single acceleration (no
  slope; the interaction would make the design singular) and says so in
  ``reason``.
- A model with fewer than ``min_participants`` participants (default 3) or
  fewer than two distinct accelerations, or whose every fit raises, gets a
  fits row with ``status`` ``skipped`` or ``failed`` and the ``reason``; no
  fixed or variance rows. Nothing raises.

Reference: statsmodels ``MixedLM`` (Lindstrom and Bates 1988 profile
likelihood); thesis Chapter 5 for the data layout.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sps

from pipeline.stats.curves import ACCEL, usable

OPTIMISERS = ("lbfgs", "powell", "nm")
BOUNDARY_REL_TOL = 1e-3
SINGULAR_TOL = 1e-4  # lme4::isSingular's tol on the relative covariance factor theta
# A theta element at least this large is taken as interior without the boundary refit: statsmodels was seen
# to stop short of a zero variance at up to 0.35 (tests/stats/test_r_agreement.py), half the models sit above 1
INTERIOR_THETA = 0.5
# The boundary fit "reaches" the fit's REML log-likelihood when it is at most this far below it.  Where the
# likelihood is flat towards zero the two differ by rounding (seen: -5e-8 to +7e-7, and the sign moved with
# the CPU's BLAS kernels, flipping the random structure); a variance the data support is at least 4e-3 ahead
# on the default study.  An LRT statistic of 2e-4 (p = 0.99) cannot tell a variance from zero.
SINGULAR_LLF_TOL = 1e-4


def _reaches(llf: float, of: float) -> bool:
    """A REML log-likelihood ``llf`` at least as high as ``of`` up to :data:`SINGULAR_LLF_TOL`."""
    return bool(np.isfinite(llf)) and llf >= of - SINGULAR_LLF_TOL
COVARIATES = ("weight_kg", "height_m", "age_years", "sex")
SLOPE = "log10_accel"
SERIAL_BELOW = 500  # ratings: smaller studies are fitted in this process whatever ``jobs`` says

FIXED_COLUMNS = ["mode", "scope", "frequency_hz", "term", "estimate", "std_error", "df", "ci_low", "ci_high",
                 "p_value", "cov_intercept"]
VARIANCE_COLUMNS = ["mode", "scope", "frequency_hz", "component", "variance", "std_dev", "correlation"]
#: the pooled model's rows: each rating's fitted value and residual (conditional on the participant's
#: predicted effects), and each participant's predicted random effects with their conditional SDs
RESIDUAL_COLUMNS = ["mode", "participant", "frequency_hz", "level", "rating", "fitted", "residual"]
RANDOM_COLUMNS = ["mode", "participant", "effect", "estimate", "conditional_sd"]
FITS_COLUMNS = [
    "mode", "scope", "frequency_hz", "status", "reason", "n_obs", "n_groups", "n_frequencies", "method",
    "log_likelihood", "ml_log_likelihood", "aic", "converged", "boundary", "boundary_components", "optimiser",
    "re_structure", "warnings", "log10_accel_centre", "lrt_stat", "lrt_p", "covariates", "covariates_lrt_stat",
    "covariates_lrt_df", "covariates_lrt_p",
]


@dataclass
class Fit:
    """One MixedLM fit with its honest diagnostics."""
    result: object | None
    converged: bool
    optimiser: str
    warnings: list[str] = field(default_factory=list)
    error: str | None = None


def fit_mixedlm(model, reml: bool = True, optimisers=OPTIMISERS) -> Fit:
    """Fit a statsmodels ``MixedLM`` trying ``optimisers`` in turn; never raises.

    An attempt is accepted at once when it reports convergence with a finite
    log-likelihood and either a positive-definite Hessian or a variance on the
    boundary (where the Hessian is not expected to be positive definite). One
    that converges elsewhere with a Hessian that is not positive definite
    (L-BFGS sometimes stops on a ridge next to a zero variance) is kept as a
    candidate and the next optimisers are tried; the converged candidate with
    the highest log-likelihood wins.
    If none converges, the attempt with the highest finite log-likelihood is
    returned with ``converged = False``; ``result`` is None and ``error``
    says why when every attempt raised or had an infinite log-likelihood.
    """
    msgs: list[str] = []
    candidates: list[Fit] = []
    for meth in optimisers:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                res = model.fit(reml=reml, method=[meth])
            except Exception as err:  # statsmodels raises assorted linear-algebra and value errors
                msgs.append(f"{meth}: {type(err).__name__}: {err}")
                continue
        texts = [f"{meth}: {w.category.__name__}: {w.message}" for w in caught]
        msgs += [t for t in texts if t not in msgs]
        if not np.isfinite(res.llf):
            # L-BFGS can step onto a singular random-effects covariance and report convergence there.
            msgs.append(f"{meth}: log-likelihood not finite ({res.llf}): attempt discarded")
            continue
        fit = Fit(res, bool(res.converged), meth)
        if fit.converged and (not any("not positive definite" in t for t in texts) or _at_boundary(res)):
            fit.warnings = msgs
            return fit
        candidates.append(fit)
    if not candidates:
        return Fit(None, False, "", msgs, error="; ".join(msgs) or "no optimiser ran")
    converged = [c for c in candidates if c.converged]
    best = max(converged or candidates, key=lambda c: c.result.llf)
    best.warnings = msgs
    return best


def _at_boundary(result, tol: float = BOUNDARY_REL_TOL) -> bool:
    """True when any variance component of ``result`` is on the boundary (see :func:`boundary_components`)."""
    try:
        k_re = np.atleast_2d(np.asarray(result.cov_re)).shape[0]
        names = [f"re{i}" for i in range(k_re)]
        vc = [f"vc{j}" for j in range(len(np.atleast_1d(np.asarray(result.vcomp))))]
        return bool(boundary_components(result, result.model.exog_re, names, vc, tol))
    except (AttributeError, ValueError, IndexError):
        return False


def boundary_components(result, exog_re: np.ndarray, re_names: list[str], vc_names: list[str],
                        tol: float = BOUNDARY_REL_TOL) -> list[str]:
    """Names of the variance components at (numerically) zero, and ``singular cov_re``; see the module notes."""
    out = []
    scale = float(result.scale)
    cov = np.atleast_2d(np.asarray(result.cov_re, dtype=float))
    ms = np.mean(np.asarray(exog_re, dtype=float) ** 2, axis=0) if len(cov) else np.array([])
    for i, name in enumerate(re_names):
        if not np.isfinite(cov[i, i]) or cov[i, i] * ms[i] < tol * scale:
            out.append(name)
    if len(cov) > 1 and not out:
        d = np.sqrt(np.diag(cov))
        corr = cov / np.outer(d, d)
        if np.max(np.abs(corr[np.triu_indices(len(cov), 1)])) >= 1 - tol:
            out.append("singular cov_re")
    for j, name in enumerate(vc_names):
        v = float(np.atleast_1d(np.asarray(result.vcomp))[j])
        if not np.isfinite(v) or v < tol * scale:
            out.append(name)
    return out


def _theta(result) -> tuple[np.ndarray, np.ndarray]:
    """lme4's theta of a fit: the lower Cholesky factor of ``cov_re / scale`` (statsmodels'
    ``cov_re_unscaled``; ``cov_re`` itself is in rating units) and the relative SDs ``sqrt(vcomp / scale)``."""
    cu = np.atleast_2d(np.asarray(result.cov_re_unscaled, dtype=float))
    k = len(cu)
    w, v = np.linalg.eigh((cu + cu.T) / 2) if k else (np.zeros(0), np.zeros((0, 0)))
    cu = (v * np.clip(w, 0, None)) @ v.T
    low = np.zeros((k, k))
    for j in range(k):  # Cholesky that tolerates a singular (positive semi-definite) matrix
        d = cu[j, j] - low[j, :j] @ low[j, :j]
        low[j, j] = np.sqrt(max(d, 0.0))
        for i in range(j + 1, k):
            low[i, j] = (cu[i, j] - low[i, :j] @ low[j, :j]) / low[j, j] if low[j, j] > 0 else 0.0
    vc = np.sqrt(np.clip(np.atleast_1d(np.asarray(result.vcomp, dtype=float)) / float(result.scale), 0, None))
    return low, vc


def _boundary_fit(model, result, fixed: list[int]) -> tuple[float, np.ndarray]:
    """REML fit of ``model`` with the packed theta elements ``fixed`` held at :data:`SINGULAR_TOL`.

    The parameters are statsmodels' packed square-root ones (the lower triangle of theta by rows, then
    the variance components' relative SDs), started from ``result``. The boundary itself (theta = 0)
    cannot be evaluated (statsmodels inverts ``cov_re``), so it is approached at lme4's tolerance, where
    the log-likelihood differs from the boundary's by far less than the optimisers' precision.
    Returns (REML log-likelihood, packed parameters); -inf when the fit fails.
    """
    from scipy import optimize
    low, vc = _theta(result)
    p0 = np.concatenate([low[np.tril_indices(len(low))], vc])
    p0[fixed] = SINGULAR_TOL
    free = [i for i in range(len(p0)) if i not in fixed]

    def full(q):
        p = p0.copy()
        p[free] = q
        return p

    model.reml = True
    best = (-np.inf, p0)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        for method in ("L-BFGS-B", "Nelder-Mead"):
            try:
                if method == "L-BFGS-B":
                    r = optimize.minimize(lambda q: -model.loglike(full(q), profile_fe=True), p0[free],
                                          jac=lambda q: -np.asarray(model.score(full(q), profile_fe=True))[free],
                                          method=method, options={"ftol": 1e-12, "gtol": 1e-7, "maxiter": 500})
                else:
                    r = optimize.minimize(lambda q: -model.loglike(full(q), profile_fe=True), best[1][free],
                                          method=method, options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 2000})
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                continue
            if np.isfinite(r.fun) and -r.fun > best[0]:
                best = (float(-r.fun), full(r.x))
                break  # Nelder-Mead only where L-BFGS-B fails
    return best


def singular_components(result, re_names: list[str], vc_names: list[str]) -> list[str]:
    """Components whose theta element (see :func:`_theta`) is below :data:`SINGULAR_TOL` (lme4's
    ``isSingular``): at the fit, or at the REML optimum when holding that element at the tolerance
    gives a log-likelihood at least as high as the fit's, up to :data:`SINGULAR_LLF_TOL` (statsmodels'
    optimisers often stop short of a zero variance or a correlation of +-1, with theta up to ~0.1;
    lme4 reaches it).

    For the random intercept and slope these are the Cholesky diagonal (``re_names[1]`` is the slope's
    variance given the intercept: zero for a zero slope variance and for a correlation of +-1).
    """
    low, vc = _theta(result)
    k = len(low)
    diag_pos = [i * (i + 1) // 2 + i for i in range(k)]  # packed index of theta[i, i]
    items = [(n, low[i, i], diag_pos[i]) for i, n in enumerate(re_names[:k])]
    items += [(n, vc[j], k * (k + 1) // 2 + j) for j, n in enumerate(vc_names)]
    out = []
    for name, at, pos in items:
        if not np.isfinite(at) or at < SINGULAR_TOL:
            out.append(name)
            continue
        if at >= INTERIOR_THETA:  # far from the boundary: no refit (the costly part of a model's fit)
            continue
        llf, _ = _boundary_fit(result.model, result, [pos])
        if _reaches(llf, result.llf):
            out.append(name)
    return out


def _refit_vc_at_boundary(result, vc_names: list[str], singular: list[str]):
    """The REML fit with the singular variance components held at the tolerance, if it is at least
    as good as ``result`` up to :data:`SINGULAR_LLF_TOL` (else None): the estimates at the optimum
    statsmodels stopped short of."""
    from statsmodels.regression.mixed_linear_model import MixedLMParams
    model = result.model
    k = np.atleast_2d(np.asarray(result.cov_re)).shape[0]
    pos = [k * (k + 1) // 2 + j for j, n in enumerate(vc_names) if n in singular]
    if not pos:
        return None
    llf, packed = _boundary_fit(model, result, pos)
    mask = MixedLMParams.from_components(fe_params=np.ones(model.k_fe), cov_re=np.ones((k, k)),
                                         vcomp=np.array([0.0 if n in singular else 1.0 for n in vc_names]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = model.fit(reml=True, start_params=packed, free=mask, method=["lbfgs"])
        except Exception:  # statsmodels raises assorted linear-algebra and value errors
            return None
    return res if _reaches(res.llf, result.llf) else None


def _term_name(name: str) -> str:
    """``C(frequency, Sum)[S.4]`` -> ``frequency[S.4]``."""
    return re.sub(r"C\((\w+)(?:,\s*\w+)?\)", r"\1", name)


def _freq_label(f: float) -> str:
    return f"{f:g}"


def _covariate_columns(data: pd.DataFrame, covariates, notes: list[str]) -> tuple[pd.DataFrame, list[str]]:
    """Add centred covariate columns (one value per participant); drop constant or absent ones with a note."""
    cols = []
    people = data.drop_duplicates("participant").set_index("participant")
    for cov in covariates:
        if cov not in data.columns:
            notes.append(f"covariate {cov} not in the ratings table: left out")
            continue
        vals = people[cov]
        if pd.api.types.is_numeric_dtype(vals):
            v = pd.to_numeric(vals, errors="coerce")
            if v.nunique() < 2:
                notes.append(f"covariate {cov} constant over participants: left out")
                continue
            data[cov] = data["participant"].map(v - v.mean()).astype(float)
            cols.append(cov)
        else:
            levels = sorted(vals.astype(str).unique())
            if len(levels) < 2:
                notes.append(f"covariate {cov} has one level ({levels[0] if levels else 'none'}): left out")
                continue
            for lev in levels[1:]:
                ind = (vals.astype(str) == lev).astype(float)
                name = re.sub(r"\W", "_", f"{cov}_{lev}")
                data[name] = data["participant"].map(ind - ind.mean()).astype(float)
                cols.append(name)
    return data, cols


def prepare(ratings: pd.DataFrame, covariates=(), accel: str = ACCEL) -> tuple[pd.DataFrame, float, list[str], list[str]]:
    """Model rows: usable ratings with ``log10_accel`` centred on its mean, covariates centred.

    Returns (data, centre, covariate columns, notes). Rows missing a selected
    covariate are dropped (noted), so that every fit of a model uses the same rows.
    """
    notes: list[str] = []
    data = usable(ratings, accel).reset_index(drop=True)
    present = [c for c in covariates if c in data.columns]
    if present:
        miss = data[present].isna().any(axis=1)
        if miss.any():
            notes.append(f"{int(miss.sum())} ratings without covariates {', '.join(present)}: dropped")
            data = data[~miss].reset_index(drop=True)
    x = np.log10(data[accel].to_numpy(dtype=float))
    centre = float(x.mean()) if len(x) else np.nan
    data[SLOPE] = x - centre
    data["rating"] = data["rating"].astype(float)
    data["participant"] = data["participant"].astype(str)
    data["frequency"] = [_freq_label(f) for f in data["frequency_hz"]]
    data, cov_cols = _covariate_columns(data, covariates, notes) if len(data) else (data, [])
    return data, centre, cov_cols, notes


def _model(data, formula, re_formula, vc):
    import statsmodels.formula.api as smf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return smf.mixedlm(formula, data, groups=data["participant"], re_formula=re_formula, vc_formula=vc)


def term_df(names: list[str], *, n_obs: int, n_groups: int, n_frequencies: int, random_slope: bool,
            participant_frequency: bool, covariates: list[str]) -> list[float]:
    """Containment-style denominator degrees of freedom of each fixed-effect term.

    - ``Intercept`` and participant covariates vary between participants:
      ``n_groups - 1 - len(covariates)``;
    - ``log10_accel`` with a random slope: ``n_groups - 1`` (for a balanced
      design the REML slope is the mean of the people's own slopes and its
      t statistic has exactly this many degrees of freedom);
    - pooled frequency terms with the participant-by-frequency component:
      ``(n_groups - 1)(n_frequencies - 1)``;
    - every other term: the residual ``n_obs - len(names) - (random-effect levels)``.

    All at least 1.
    """
    between = n_groups - 1 - len(covariates)
    levels = n_groups * (2 if random_slope else 1) + (n_groups * n_frequencies if participant_frequency else 0)
    resid = n_obs - len(names) - levels
    out = []
    for name in names:
        if name == "Intercept" or name in covariates:
            df = between
        elif name == SLOPE:
            df = n_groups - 1 if random_slope else resid
        elif name.startswith("C(frequency") and ":" not in name and participant_frequency:
            df = (n_groups - 1) * (n_frequencies - 1)
        else:
            df = resid
        out.append(float(max(df, 1)))
    return out


def fixed_effects_cov(res) -> np.ndarray:
    """Covariance of the fixed effects, sigma^2 (X' V^-1 X)^-1 with V = I + Z Psi Z' + sum_j s_j M_j M_j'
    the marginal covariance relative to the residual variance, at the REML estimates (Laird and Ware 1982;
    what lme4's ``vcov`` reports). statsmodels' ``cov_params`` inverts the whole REML Hessian instead, whose
    fixed-by-variance cross terms made its standard errors up to 8 % larger than lme4's on the study's
    models (tests/stats/test_r_agreement.py)."""
    model = res.model
    scale = float(res.scale)
    psi = np.atleast_2d(np.asarray(res.cov_re_unscaled, dtype=float)) if model.k_re else np.zeros((0, 0))
    vcomp = np.atleast_1d(np.asarray(res.vcomp, dtype=float)) / scale
    mats = model.exog_vc.mats if vcomp.size else []
    xtx = np.zeros((model.k_fe, model.k_fe))
    for g in range(len(model.group_labels)):
        X = model.exog_li[g]
        V = np.eye(len(X))
        if model.k_re:
            Z = model.exog_re_li[g]
            V += Z @ psi @ Z.T
        for j, per_group in enumerate(mats):
            M = per_group[g]
            V += vcomp[j] * (M @ M.T)
        xtx += X.T @ np.linalg.solve(V, X)
    return scale * np.linalg.inv(xtx)


def _fixed_rows(res, base: dict, dfs: list[float]) -> list[dict]:
    names = list(res.model.exog_names)
    k = len(names)
    fe = np.asarray(res.fe_params, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cov = fixed_effects_cov(res)  # a singular X' V^-1 X raises: the model is reported failed, with why
        se = np.sqrt(np.where(np.diag(cov) >= 0, np.diag(cov), np.nan))
    i0 = names.index("Intercept") if "Intercept" in names else None
    rows = []
    for i, name in enumerate(names):
        q = sps.t.ppf(0.975, dfs[i])
        p = 2 * sps.t.sf(abs(fe[i] / se[i]), dfs[i]) if se[i] > 0 else np.nan
        rows.append({**base, "term": _term_name(name), "estimate": fe[i], "std_error": se[i], "df": dfs[i],
                     "ci_low": fe[i] - q * se[i], "ci_high": fe[i] + q * se[i], "p_value": p,
                     "cov_intercept": cov[i, i0] if i0 is not None else np.nan})
    return rows


def _variance_rows(res, base: dict, re_names: list[str], vc_names: list[str]) -> list[dict]:
    cov = np.atleast_2d(np.asarray(res.cov_re, dtype=float))
    label = {"Group": "participant_intercept", SLOPE: f"participant_{SLOPE}"}
    rows = []
    for i, n in enumerate(re_names):
        v = cov[i, i]
        rows.append({**base, "component": label.get(n, f"participant_{n}"), "variance": v,
                     "std_dev": float(np.sqrt(v)) if v >= 0 else np.nan, "correlation": np.nan})
    if len(re_names) == 2:
        c = cov[0, 1]
        d = np.sqrt(cov[0, 0] * cov[1, 1])
        rows.append({**base, "component": f"participant_intercept:{SLOPE}", "variance": c, "std_dev": np.nan,
                     "correlation": c / d if d > 0 else np.nan})
    for j, n in enumerate(vc_names):
        v = float(np.asarray(res.vcomp)[j])
        rows.append({**base, "component": n, "variance": v, "std_dev": float(np.sqrt(v)) if v >= 0 else np.nan,
                     "correlation": np.nan})
    rows.append({**base, "component": "residual", "variance": float(res.scale),
                 "std_dev": float(np.sqrt(res.scale)), "correlation": np.nan})
    return rows


def lrt_mixture_p(stat: float) -> float:
    """P-value of the random-slope LRT: 50:50 mixture of chi2(1) and chi2(2) (Self and Liang 1987)."""
    if not np.isfinite(stat):
        return np.nan
    s = max(stat, 0.0)
    return float(0.5 * sps.chi2.sf(s, 1) + 0.5 * sps.chi2.sf(s, 2))


MIN_LEVELS = 3  # magnitude levels a frequency needs for a slope on log acceleration


def _levels(data: pd.DataFrame) -> int:
    """Distinct magnitude levels in the rows, and no more than distinct seat accelerations."""
    n_accel = int(data[SLOPE].round(12).nunique())
    return min(int(data["level"].nunique()), n_accel) if "level" in data.columns else n_accel


# The causes a model is not fitted for, as fit_model words them (pattern of its reason -> plain words)
_NOT_FITTED = (
    (re.compile(r"^no recorded ratings"), "no recorded rating with a seat acceleration"),
    (re.compile(r"^\d+ participant\(s\) < (\d+)"), "fewer than {0} participants"),
    (re.compile(r"^fewer than two distinct seat accelerations"), "fewer than two distinct seat accelerations"),
    (re.compile(r"^\d+ magnitude level\(s\) < (\d+)"), "fewer than {0} magnitude levels"),
    (re.compile(r"^every frequency has fewer than (\d+) magnitude levels"), "fewer than {0} magnitude levels"),
)


def fit_counts(fits: pd.DataFrame) -> dict:
    """The counts every place that reports on a fits table gives (stage line, report): models fitted,
    of those not converged and with a variance on the boundary, models not fitted and why in words."""
    fitted = fits[fits["status"].isin(["ok", "not converged"])]
    causes = not_fitted_causes(fits)
    return {"fitted": len(fitted), "not_converged": int((~fitted["converged"].astype(bool)).sum()),
            "on_boundary": int(fitted["boundary"].astype(bool).sum()), "not_fitted": len(fits) - len(fitted),
            "why_not_fitted": ", ".join(f"{n} with {c}" if not c.startswith("failed") else f"{n} {c}"
                                        for c, n in causes.items())}


def not_fitted_causes(fits: pd.DataFrame) -> dict[str, int]:
    """How many models of a fits table were not fitted, by cause in words (``failed`` models as one cause).

    E.g. ``{"fewer than 3 magnitude levels": 42, "fewer than 3 participants": 3}``; the reasons
    themselves, per model, are in the table's ``reason`` column.
    """
    out: dict[str, int] = {}
    for status, reason in zip(fits["status"], fits["reason"].astype(str)):
        if status in ("ok", "not converged"):
            continue
        cause = "failed (see the reason column)" if status == "failed" else "other"
        for pattern, words in _NOT_FITTED:
            if status == "skipped" and (m := pattern.match(reason)):
                cause = words.format(*m.groups())
                break
        out[cause] = out.get(cause, 0) + 1
    return out


def design_problem(data: pd.DataFrame, n_groups: int, min_participants: int, pooled: bool) -> str | None:
    """Why a model of these rows has no random effects or no slope worth fitting (None: it has both)."""
    if n_groups < min_participants:
        return f"{n_groups} participant(s) < {min_participants}: too few groups for random effects"
    if data[SLOPE].round(12).nunique() < 2:
        return "fewer than two distinct seat accelerations: no slope"
    if not pooled and _levels(data) < MIN_LEVELS:
        return (f"{_levels(data)} magnitude level(s) < {MIN_LEVELS}: the slope would rest on "
                "between-person differences at one magnitude")
    return None


def without_flat_frequencies(data: pd.DataFrame, freqs: list[float], notes: list[str]):
    """A pooled model's rows without its frequencies of fewer than :data:`MIN_LEVELS` magnitude levels
    (said in ``notes``): ``(rows, frequencies kept, frequencies left out)``."""
    flat = [f for f, g in data.groupby("frequency_hz") if _levels(g) < MIN_LEVELS]
    if not flat:
        return data, freqs, flat
    notes.append(f"left out of the pooled model, fewer than {MIN_LEVELS} magnitude levels: "
                 + ", ".join(f"{f:g} Hz" for f in flat))
    return (data[~data["frequency_hz"].isin(flat)].reset_index(drop=True), [f for f in freqs if f not in flat],
            flat)


def fit_model(data: pd.DataFrame, *, mode: str, scope: str, frequency_hz: float, centre: float,
              covariates: list[str], notes: list[str], min_participants: int = 3,
              optimisers=OPTIMISERS, ml_refits: bool = True) -> dict:
    """Fit one model (per-frequency or pooled) on prepared rows; returns {"fixed", "variance", "fits"} row lists.
    ``ml_refits=False``: the REML fit only (no LRT, ML log-likelihood or AIC; said in ``reason``)."""
    base = {"mode": mode, "scope": scope, "frequency_hz": frequency_hz}
    n_groups = int(data["participant"].nunique()) if len(data) else 0
    freqs = sorted(data["frequency_hz"].unique()) if len(data) else []
    fit_row = {**base, "status": "ok", "reason": "; ".join(notes), "n_obs": int(len(data)), "n_groups": n_groups,
               "n_frequencies": len(freqs), "method": "REML", "log_likelihood": np.nan, "ml_log_likelihood": np.nan,
               "aic": np.nan, "converged": False, "boundary": False, "boundary_components": "", "optimiser": "",
               "re_structure": "", "warnings": "", "log10_accel_centre": centre, "lrt_stat": np.nan,
               "lrt_p": np.nan, "covariates": ",".join(covariates), "covariates_lrt_stat": np.nan,
               "covariates_lrt_df": 0, "covariates_lrt_p": np.nan}
    out = {"fixed": [], "variance": [], "fits": [fit_row], "residuals": [], "random": []}

    def skip(reason):
        fit_row.update(status="skipped", reason="; ".join([reason, *notes]))
        return out

    pooled = scope == "pooled"
    if pooled:
        # A frequency with fewer than MIN_LEVELS magnitude levels has no slope worth the name: its slope
        # would rest on between-person scatter of one level (and with one acceleration X is singular).
        data, freqs, flat = without_flat_frequencies(data, freqs, notes)
        if flat:
            n_groups = int(data["participant"].nunique()) if len(data) else 0
            fit_row.update(n_obs=int(len(data)), n_groups=n_groups, n_frequencies=len(freqs))
            if len(data) == 0:
                return skip(f"every frequency has fewer than {MIN_LEVELS} magnitude levels")
    if len(data) == 0:
        return skip("no recorded ratings with a seat acceleration")
    why = design_problem(data, n_groups, min_participants, pooled)
    if why:
        return skip(why)

    try:
        return _fit(data, out, fit_row, base, scope=scope, freqs=freqs, n_groups=n_groups, covariates=covariates,
                    notes=notes, optimisers=optimisers, ml_refits=ml_refits)
    except Exception as err:  # a design statsmodels or patsy cannot build: said so, never raised
        fit_row.update(status="failed", reason="; ".join([f"{type(err).__name__}: {err}", *notes]))
        out["fixed"], out["variance"], out["residuals"], out["random"] = [], [], [], []
        return out


def _fit(data, out, fit_row, base, *, scope, freqs, n_groups, covariates, notes, optimisers,
         ml_refits: bool = True) -> dict:
    pooled = scope == "pooled"
    many = pooled and len(freqs) > 1
    rhs = "C(frequency, Sum) * " + SLOPE if many else SLOPE
    formula = "rating ~ " + " + ".join([rhs, *covariates])
    formula_nocov = "rating ~ " + rhs
    vc = {"participant_frequency": "0 + C(frequency)"} if many else None
    vc_names = list(vc) if vc else []
    if pooled and not many:
        notes.append("one frequency: pooled model without frequency terms or participant-by-frequency component")

    warn_all: list[str] = []
    models: dict[str, object] = {}

    def model(re_formula: str, covs: bool = True):  # built once, fitted by REML and ML
        key = re_formula + ("+cov" if covs else "")
        if key not in models:
            models[key] = _model(data, formula if covs else formula_nocov, re_formula, vc)
        return models[key]

    # REML, random intercept and slope.
    full = fit_mixedlm(model("~" + SLOPE), True, optimisers)
    warn_all += [f"REML intercept+slope {w}" for w in full.warnings]
    chosen, re_formula, structure = full, "~" + SLOPE, "intercept+slope"
    bnd: list[str] = []
    singular: list[str] = []
    if full.result is not None:
        exog_re = full.result.model.exog_re
        bnd = boundary_components(full.result, exog_re, ["Group", SLOPE], vc_names)
        singular = singular_components(full.result, ["Group", SLOPE], [])
    if full.result is None or singular:
        why = ("random slope fit failed" if full.result is None else
               "random slope variance on the boundary" if SLOPE in bnd else "random-effects covariance singular")
        red = fit_mixedlm(model("1"), True, optimisers)
        warn_all += [f"REML intercept {w}" for w in red.warnings]
        if red.result is not None:
            chosen, re_formula, structure = red, "1", f"intercept ({why}: refitted with random intercept only)"
            bnd = boundary_components(red.result, red.result.model.exog_re, ["Group"], vc_names)
    if chosen.result is None:
        fit_row.update(status="failed", reason="; ".join(["every optimiser failed: " + (chosen.error or ""), *notes]),
                       warnings=" | ".join(warn_all))
        return out
    if vc_names:
        structure += " + participant:frequency"
        singular_vc = singular_components(chosen.result, [], vc_names)
        if singular_vc:
            better = _refit_vc_at_boundary(chosen.result, vc_names, singular_vc)
            if better is not None:
                chosen = Fit(better, bool(better.converged), chosen.optimiser + "+boundary", chosen.warnings)
                warn_all.append("REML: " + ", ".join(singular_vc) + " at zero: refitted with it held at the "
                                f"boundary (relative SD {SINGULAR_TOL:g})")
        bnd = sorted(set(bnd) | set(singular_vc), key=[*bnd, *singular_vc].index)
    res = chosen.result
    re_names = ["Group", SLOPE] if re_formula != "1" else ["Group"]

    # ML refits: LRT of the random slope, AIC of the reported structure, covariates' LRT.
    if not ml_refits:  # the REML estimates only (e.g. the angular-measure comparison): said in the reason
        notes.append("ML refits not done: no LRT or AIC")
        ml_full = ml_red = Fit(None, False, "", error="not done")
    else:
        ml_full = fit_mixedlm(model("~" + SLOPE), False, optimisers)
        ml_red = fit_mixedlm(model("1"), False, optimisers)
    for tag, f in (("ML intercept+slope", ml_full), ("ML intercept", ml_red)) if ml_refits else ():
        warn_all += [f"{tag} {w}" for w in f.warnings]
        if f.result is None or not f.converged:
            warn_all.append(f"{tag} refit {'failed' if f.result is None else 'not converged'}")
    lrt = np.nan
    if ml_full.result is not None and ml_red.result is not None:
        lrt = max(0.0, 2.0 * (ml_full.result.llf - ml_red.result.llf))
    ml_chosen = ml_full if re_formula != "1" else ml_red
    cov_stat, cov_p, cov_df = np.nan, np.nan, 0
    if covariates and ml_chosen.result is not None:
        ml_nocov = fit_mixedlm(model(re_formula, covs=False), False, optimisers)
        warn_all += [f"ML without covariates {w}" for w in ml_nocov.warnings]
        if ml_nocov.result is None or not ml_nocov.converged:
            warn_all.append("ML refit without covariates " + ("failed" if ml_nocov.result is None else "not converged"))
        if ml_nocov.result is not None:
            cov_df = len(ml_chosen.result.model.exog_names) - len(ml_nocov.result.model.exog_names)
            cov_stat = max(0.0, 2.0 * (ml_chosen.result.llf - ml_nocov.result.llf))
            cov_p = float(sps.chi2.sf(cov_stat, cov_df)) if cov_df > 0 else np.nan

    fit_row.update(
        reason="; ".join(notes), log_likelihood=float(res.llf),
        ml_log_likelihood=float(ml_chosen.result.llf) if ml_chosen.result is not None else np.nan,
        aic=float(ml_chosen.result.aic) if ml_chosen.result is not None else np.nan,
        converged=bool(chosen.converged), boundary=bool(bnd), boundary_components=",".join(
            {"Group": "participant_intercept", SLOPE: f"participant_{SLOPE}"}.get(b, b) for b in bnd),
        optimiser=chosen.optimiser, re_structure=structure, warnings=" | ".join(warn_all),
        lrt_stat=lrt, lrt_p=lrt_mixture_p(lrt), covariates_lrt_stat=cov_stat, covariates_lrt_df=int(cov_df),
        covariates_lrt_p=cov_p)
    if not chosen.converged:
        fit_row["status"] = "not converged"
    names = list(res.model.exog_names)
    dfs = term_df(names, n_obs=len(data), n_groups=n_groups, n_frequencies=len(freqs), random_slope=re_formula != "1",
                  participant_frequency=bool(vc_names), covariates=covariates)
    out["fixed"] = _fixed_rows(res, base, dfs)
    out["variance"] = _variance_rows(res, base, re_names, vc_names)
    if pooled:
        out["residuals"], out["random"] = _residual_rows(res, data, base["mode"]), _random_rows(res, base["mode"])
    return out


def _residual_rows(res, data: pd.DataFrame, mode: str) -> list[dict]:
    """Each rating's fitted value (fixed part plus its participant's predicted effects) and residual."""
    fitted = np.asarray(res.fittedvalues, dtype=float)
    rating = data["rating"].to_numpy(dtype=float)
    return [{"mode": mode, "participant": p, "frequency_hz": float(f), "level": int(lv), "rating": float(r),
             "fitted": float(fv), "residual": float(r - fv)}
            for p, f, lv, r, fv in zip(data["participant"], data["frequency_hz"], data["level"], rating, fitted)]


def _random_rows(res, mode: str) -> list[dict]:
    """Each participant's predicted (conditional mode) intercept and slope effects with their conditional
    SDs (statsmodels ``random_effects`` and ``random_effects_cov``); the participant-by-frequency
    components are left out (one per frequency, for the caterpillar plot too many)."""
    names = {"Group": "participant_intercept", SLOPE: f"participant_{SLOPE}"}
    rows = []
    covs = res.random_effects_cov
    for participant, effects in res.random_effects.items():
        cov = covs.get(participant)
        for key, label in names.items():
            if key not in effects.index:
                continue
            var = float(cov.loc[key, key]) if cov is not None and key in cov.index else np.nan
            rows.append({"mode": mode, "participant": str(participant), "effect": label,
                         "estimate": float(effects[key]), "conditional_sd": float(np.sqrt(max(var, 0.0)))})
    return rows


def model_tasks(ratings: pd.DataFrame, keep: list[str], per_frequency: bool, pooled: bool, extra: tuple) -> list:
    """One task per model: ``(mode, scope, frequency_hz, rows, *extra)``, per mode its frequencies in
    order (``per_frequency``) and then its pooled model (``pooled``; frequency NaN)."""
    tasks = []
    for mode in (sorted(ratings["mode"].unique()) if len(ratings) else []):
        r_mode = ratings.loc[ratings["mode"] == mode, keep]
        if per_frequency:
            for f in sorted(r_mode["frequency_hz"].unique()):
                tasks.append((mode, "per_frequency", float(f), r_mode[r_mode["frequency_hz"] == f], *extra))
        if pooled:
            tasks.append((mode, "pooled", np.nan, r_mode, *extra))
    return tasks


def fit_all(fit_task, tasks: list, keys: tuple[str, ...], *, jobs: int, desc: str) -> dict[str, list]:
    """``fit_task`` over ``tasks`` (:func:`pipeline.parallel.map_items`), each returning row lists under
    ``keys``; the lists concatenated in the tasks' order. The largest fits go first (longest-processing-
    time order), so that no worker is left with a pooled model at the end while the other idles."""
    from pipeline.parallel import map_items

    order = sorted(range(len(tasks)), key=lambda i: -len(tasks[i][3]))
    done = dict(zip(order, map_items(fit_task, [tasks[i] for i in order], jobs=jobs, desc=desc)))
    out: dict[str, list] = {k: [] for k in keys}
    for i in range(len(tasks)):
        for k in keys:
            out[k] += done[i][k]
    return out


def frame(rows, columns, dtypes=None) -> pd.DataFrame:
    """A fits/fixed/variance table from row dicts: ``columns`` in order, ``frequency_hz`` float, ``dtypes``."""
    df = pd.DataFrame(rows, columns=columns)
    df["frequency_hz"] = df["frequency_hz"].astype(float)
    return df.astype(dtypes or {})


def _fit_task(task: tuple) -> dict:
    """Worker: prepare and fit one model (module level, so that a process pool can run it)."""
    mode, scope, f, rows, covariates, min_participants, optimisers, accel, ml_refits = task
    data, centre, cov_cols, notes = prepare(rows, covariates, accel)
    return fit_model(data, mode=mode, scope=scope, frequency_hz=f, centre=centre, covariates=cov_cols, notes=notes,
                     min_participants=min_participants, optimisers=optimisers, ml_refits=ml_refits)


def mixed_models(ratings: pd.DataFrame, covariates=(), min_participants: int = 3, per_frequency: bool = True,
                 pooled: bool = True, optimisers=OPTIMISERS, accel: str = ACCEL, jobs: int = 1,
                 ml_refits: bool = True) -> dict[str, pd.DataFrame]:
    """Every per-frequency and pooled model of every mode in ``ratings``.

    Returns ``{"fixed": ..., "variance": ..., "fits": ..., "residuals": ..., "random": ...}`` (the tables
    ``mixed_effects_fixed``, ``mixed_effects_variance``, ``mixed_effects_fits``, and of the pooled models
    ``mixed_effects_residuals``, ``mixed_effects_random``; columns :data:`FIXED_COLUMNS`,
    :data:`VARIANCE_COLUMNS`, :data:`FITS_COLUMNS`, :data:`RESIDUAL_COLUMNS`, :data:`RANDOM_COLUMNS`;
    ``frequency_hz`` is NaN for pooled rows). Every (mode, frequency) present
    in ``ratings`` gets a fits row, also one whose every rating is missing.
    ``jobs`` > 1 fits the models in that many processes
    (:func:`pipeline.parallel.map_items`); the tables are the same.
    ``ml_refits=False``: REML fits only, about half the time (no LRT, ML log-likelihood or AIC).
    """
    covariates = list(covariates)
    unknown = [c for c in covariates if c not in COVARIATES]
    if unknown:
        raise ValueError(f"unknown covariate(s) {unknown}; valid: {', '.join(COVARIATES)}")
    keep = [c for c in ("participant", "mode", "frequency_hz", "level", "rating", accel, *COVARIATES)
            if c in ratings.columns]
    tasks = model_tasks(ratings, keep, per_frequency, pooled,
                        (covariates, min_participants, optimisers, accel, ml_refits))
    if len(ratings) < SERIAL_BELOW:
        jobs = 1  # starting worker processes (each imports statsmodels, ~1 s) costs more than these fits
    rows = fit_all(_fit_task, tasks, ("fixed", "variance", "fits", "residuals", "random"), jobs=jobs,
                   desc="mixed models")
    fixed, variance, fits = rows["fixed"], rows["variance"], rows["fits"]
    return {
        "residuals": pd.DataFrame(rows["residuals"], columns=RESIDUAL_COLUMNS),
        "random": pd.DataFrame(rows["random"], columns=RANDOM_COLUMNS),
        "fixed": frame(fixed, FIXED_COLUMNS),
        "variance": frame(variance, VARIANCE_COLUMNS),
        "fits": frame(fits, FITS_COLUMNS, {"n_obs": "int64", "n_groups": "int64", "n_frequencies": "int64",
                                            "converged": bool, "boundary": bool, "covariates_lrt_df": "int64"}),
    }
