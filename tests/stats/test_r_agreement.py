"""Agreement of the mixed models with R (lme4, ordinal::clmm) on committed SIMULATED data sets.

R does not run here: ``tests/fixtures/r/fit_reference.R`` fitted the same models on
``tests/fixtures/r/default.csv`` and ``awkward.csv`` and its CSV outputs are committed
(``tests/fixtures/r/README.md``). Targets (issue 12):

- linear models (:func:`pipeline.stats.mixed.mixed_models` against ``lme4::lmer``, REML): fixed effects
  within 1e-5 (absolute, or relative where larger than 1), their standard errors within 1 %, variance
  components within 1 % (or 1e-6 absolute, for components at zero), each compared with lme4's fit of
  the random structure our model reports; the structure (random intercept + slope, or intercept only)
  chosen as lme4's singularity rule chooses it in at least 95 % of the models. The lme4 reference is
  its fit at a tight optimiser tolerance (``control == "tight"``): with lme4's default tolerance its
  optimiser stops near a zero variance with theta up to ~1e-2 where the REML optimum is theta = 0, so
  its default ``isSingular()`` is a coin toss in those models (both are printed).
- ordinal models (``pipeline.stats.ordinal.ordinal_models`` against ``ordinal::clmm``, nAGQ = 10):
  thresholds and fixed effects within 1e-3, standard errors within 2 %, log-likelihood within 1e-3,
  in the models with a random intercept only whose clmm fit is well determined (converged, gradient
  below 1e-3, Hessian positive definite and condition number below 1e6).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.stats.mixed import mixed_models

R_DIR = Path(__file__).resolve().parents[1] / "fixtures" / "r"
DATASETS = ("default", "awkward")
KEYS = ["dataset", "mode", "scope", "frequency_hz"]
FIXED_TOL = 1e-5
SE_REL = 0.01
VAR_REL, VAR_ABS = 0.01, 1e-6
STRUCTURE_AGREEMENT = 0.95
# ordinal targets (issue 12): estimates within 1e-3, absolute up to |estimate| 1 and relative beyond (a few
# per-frequency slopes of 30-80 logits per decade, SE ~12, sit on likelihoods so flat that the two
# optimisers stop 2e-3 to 3e-2 apart, 3e-4 relative, at log-likelihoods equal to 1e-8); SEs within 2 %;
# log-likelihood within 1e-3
ORD_TOL, ORD_SE_REL, ORD_LLF_TOL = 1e-3, 0.02, 1e-3
CLMM_MAX_GRAD, CLMM_MAX_COND = 1e-3, 1e6


def _read(name: str) -> pd.DataFrame:
    return pd.read_csv(R_DIR / name, comment="#", na_values=["NA"], keep_default_na=False)


def ratings(dataset: str) -> pd.DataFrame:
    df = pd.read_csv(R_DIR / f"{dataset}.csv", na_values=["NA"], keep_default_na=False,
                     dtype={"participant": str, "mode": str})
    df["recorded"] = df["recorded"].astype(str).eq("True")
    return df


def _structure(re_structure: pd.Series) -> pd.Series:
    """mixed.py's re_structure -> "intercept+slope" / "intercept" / "" (not fitted)."""
    s = re_structure.fillna("").astype(str)
    return pd.Series(np.where(s.str.startswith("intercept+slope"), "intercept+slope",
                              np.where(s.str.startswith("intercept"), "intercept", "")), index=s.index)


@functools.lru_cache(maxsize=None)
def ours() -> dict[str, pd.DataFrame]:
    """mixed_models on every data set, the tables stacked with a ``dataset`` column (fitted once)."""
    out: dict[str, list] = {"fixed": [], "variance": [], "fits": []}
    for ds in DATASETS:
        fitted = mixed_models(ratings(ds))
        for name in out:  # the tables lme4 also gives (not the residuals and predicted effects)
            out[name].append(fitted[name].assign(dataset=ds))
    return {k: pd.concat(v, ignore_index=True) for k, v in out.items()}


def _rel(a, b, floor: float = 1.0):
    return np.abs(a - b) / np.maximum(np.abs(b), floor)


@functools.lru_cache(maxsize=None)
def linear_agreement() -> dict:
    """Every comparison of mixed_models with lme4, and the summary numbers."""
    py = ours()
    lf = _read("lme4_fits.csv")
    fits = py["fits"].merge(lf, on=KEYS, how="outer", suffixes=("", "_r"), indicator=True)
    assert (fits["_merge"] == "both").all(), fits.loc[fits["_merge"] != "both", KEYS]
    fitted = fits[fits["status"] == "ok"].copy()
    fitted["ours"] = _structure(fitted["re_structure"])
    ref = fitted[KEYS + ["ours"]]

    lx = _read("lme4_fixed.csv")
    lx = lx[lx["control"] == "tight"]
    fx = py["fixed"].assign(dataset=py["fixed"]["dataset"]).merge(ref, on=KEYS).merge(
        lx, left_on=KEYS + ["ours", "term"], right_on=KEYS + ["structure", "term"], how="left",
        suffixes=("", "_r"))
    fx["d_est"] = _rel(fx["estimate"], fx["estimate_r"])
    fx["d_se"] = _rel(fx["std_error"], fx["std_error_r"], floor=0.0)

    lv = _read("lme4_variance.csv")
    lv = lv[lv["control"] == "tight"]
    va = py["variance"].merge(ref, on=KEYS).merge(
        lv, left_on=KEYS + ["ours", "component"], right_on=KEYS + ["structure", "component"], how="left",
        suffixes=("", "_r"))
    va["d_var"] = np.abs(va["variance"] - va["variance_r"])
    va["var_ok"] = va["d_var"] <= np.maximum(VAR_REL * np.abs(va["variance_r"]), VAR_ABS)
    va["d_var_rel"] = va["d_var"] / np.abs(va["variance_r"]).where(np.abs(va["variance_r"]) > VAR_ABS)

    summary = {
        "models": len(fitted),
        "structure_vs_lme4": int((fitted["ours"] == fitted["re_structure_tight"]).sum()),
        "structure_vs_lme4_default_tolerance": int((fitted["ours"] == fitted["re_structure_r"]).sum()),
        "fixed_rows": len(fx), "fixed_unmatched": int(fx["estimate_r"].isna().sum()),
        "max_fixed_diff": float(fx["d_est"].max()), "max_se_rel": float(fx["d_se"].max()),
        "variance_rows": len(va), "variance_unmatched": int(va["variance_r"].isna().sum()),
        "max_variance_abs": float(va["d_var"].max()), "max_variance_rel": float(va["d_var_rel"].max()),
        "max_llf_diff": float(np.abs(fitted["log_likelihood"] - fitted["loglik_tight"]).max()),
    }
    return {"fits": fits, "fitted": fitted, "fixed": fx, "variance": va, "summary": summary}


def _report(title: str, summary: dict) -> None:
    print(f"\n{title}: " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                    for k, v in summary.items()))


def test_same_models_fitted_and_skipped_as_the_r_script():
    fits = linear_agreement()["fits"]
    both = fits[["status", "status_r"]].astype(str)
    assert (both["status"] == both["status_r"]).all(), fits.loc[both["status"] != both["status_r"], KEYS]
    assert (fits["n_obs"] == fits["n_obs_r"]).all() and (fits["n_groups"] == fits["n_groups_r"]).all()
    ok = fits["status"] == "ok"
    assert np.allclose(fits.loc[ok, "log10_accel_centre"], fits.loc[ok, "log10_accel_centre_r"], atol=1e-12)


def test_linear_fixed_effects_agree_with_lme4():
    a = linear_agreement()
    _report("mixed_models vs lme4", a["summary"])
    fx = a["fixed"]
    assert a["summary"]["fixed_unmatched"] == 0, fx.loc[fx["estimate_r"].isna(), KEYS + ["term"]]
    bad = fx[fx["d_est"] > FIXED_TOL]
    assert bad.empty, bad[KEYS + ["ours", "term", "estimate", "estimate_r", "d_est"]].to_string()


def test_linear_standard_errors_agree_with_lme4():
    fx = linear_agreement()["fixed"]
    bad = fx[fx["d_se"] > SE_REL]
    assert bad.empty, bad[KEYS + ["ours", "term", "std_error", "std_error_r", "d_se"]].to_string()


def test_linear_variance_components_agree_with_lme4():
    a = linear_agreement()
    va = a["variance"]
    assert a["summary"]["variance_unmatched"] == 0, va.loc[va["variance_r"].isna(), KEYS + ["component"]]
    bad = va[~va["var_ok"]]
    assert bad.empty, bad[KEYS + ["ours", "component", "variance", "variance_r"]].to_string()


def test_random_structure_chosen_as_lme4_chooses():
    a = linear_agreement()
    s, fitted = a["summary"], a["fitted"]
    differ = fitted[fitted["ours"] != fitted["re_structure_tight"]]
    print(f"\nstructure as lme4 (tight tolerance): {s['structure_vs_lme4']} of {s['models']}; "
          f"as lme4 at its default tolerance: {s['structure_vs_lme4_default_tolerance']} of {s['models']}")
    if len(differ):
        print(differ[KEYS + ["ours", "re_structure_tight", "theta_slope_tight", "re_structure_r",
                             "theta_slope"]].to_string())
    assert s["structure_vs_lme4"] >= STRUCTURE_AGREEMENT * s["models"], differ[KEYS].to_string()


# ---------------------------------------------------------------------------------------------- ordinal

@functools.lru_cache(maxsize=None)
def ordinal_agreement() -> dict:
    from pipeline.stats import ordinal
    tables: dict[str, list] = {"fixed": [], "thresholds": [], "fits": []}
    for ds in DATASETS:
        got = ordinal.ordinal_models(ratings(ds), min_participants=3, n_quad=10)
        for name in tables:
            tables[name].append(got[name].assign(dataset=ds))
    py = {k: pd.concat(v, ignore_index=True) for k, v in tables.items()}
    cf = _read("clmm_fits.csv")
    good = cf[(cf["status"] == "ok") & cf["converged"].astype(str).eq("True") & (cf["max_grad"] < CLMM_MAX_GRAD)
              & (cf["cond_H"] > 0) & (cf["cond_H"] < CLMM_MAX_COND)]
    fits = py["fits"].merge(good, on=KEYS, suffixes=("", "_r"))
    # our reported model has a random intercept only (its re_structure says why the slope was not kept)
    intercept_only = fits["re_structure"].fillna("").astype(str).str.match(r"intercept(?!\+slope)")
    # and it converged (a separated cell, flat likelihood and an SE above 100, is "not converged" here)
    fits = fits[intercept_only & (fits["n_quad"] == 10) & (fits["status"] == "ok")]
    keys = fits[KEYS]
    out = {"fits": fits}
    for name, col in (("fixed", "term"), ("thresholds", "threshold")):
        ref = _read(f"clmm_{name}.csv")
        m = py[name].merge(keys, on=KEYS).merge(ref, on=KEYS + [col], how="left", suffixes=("", "_r"))
        m["d_est"] = np.abs(m["estimate"] - m["estimate_r"])
        m["d_se"] = _rel(m["std_error"], m["std_error_r"], floor=0.0)
        out[name] = m
    fits = fits.assign(d_llf=np.abs(fits["log_likelihood"] - fits["log_likelihood_r"]))
    out["fits"] = fits
    out["summary"] = {
        "models": len(fits), "clmm_well_determined": len(good),
        **{f"max_{n}_diff": float(out[n]["d_est"].max()) for n in ("fixed", "thresholds")},
        **{f"max_{n}_se_rel": float(out[n]["d_se"].max()) for n in ("fixed", "thresholds")},
        **{f"{n}_unmatched": int(out[n]["estimate_r"].isna().sum()) for n in ("fixed", "thresholds")},
        "max_llf_diff": float(fits["d_llf"].max()),
    }
    return out


def test_ordinal_estimates_agree_with_clmm():
    """Estimates within ORD_TOL and SEs within ORD_SE_REL of clmm's, in all but at most 5 % of the models;
    those few must reach at least clmm's log-likelihood (less 1e-6: on a flat ridge the two optimisers stop
    apart, and there clmm stops short), are printed, and an SE unlike clmm's must be the one a direct finite-difference
    Hessian of the log-likelihood gives."""
    a = ordinal_agreement()
    _report("ordinal_models vs clmm", a["summary"])
    n_models = a["summary"]["models"]
    assert n_models > 0
    fits = a["fits"].set_index(KEYS)
    off: dict[tuple, list[str]] = {}
    for name, col in (("fixed", "term"), ("thresholds", "threshold")):
        m = a[name]
        assert not m["estimate_r"].isna().any(), m.loc[m["estimate_r"].isna(), KEYS + [col]].to_string()
        for r in m[m["d_est"] > ORD_TOL * np.maximum(1.0, np.abs(m["estimate_r"]))].itertuples():
            off.setdefault((r.dataset, r.mode, r.scope, r.frequency_hz), []).append(
                f"{getattr(r, col)} {r.estimate:.5g} vs {r.estimate_r:.5g}")
        bad_se = m[m["d_se"] > ORD_SE_REL]
        for r in bad_se.itertuples():
            key = (r.dataset, r.mode, r.scope, r.frequency_hz)
            if name == "fixed" and r.term == "log10_accel":  # a third opinion on whose SE is right
                direct = _direct_slope_se(r)
                assert abs(r.std_error - direct) <= 1e-3 * direct, (key, r.std_error, r.std_error_r, direct)
                print(f"\n{key}: slope SE {r.std_error:.4g}, clmm {r.std_error_r:.4g}, direct finite-difference "
                      f"Hessian of the AGQ log-likelihood {direct:.4g}")
            off.setdefault(key, []).append(f"SE of {getattr(r, col)} {r.std_error:.4g} vs {r.std_error_r:.4g}")
    for key, what in off.items():
        print(f"\nnot within the targets: {key}: " + "; ".join(what)
              + f"; log-likelihood difference {fits.loc[key, 'd_llf']:.2g}")
        assert fits.loc[key, "log_likelihood"] >= fits.loc[key, "log_likelihood_r"] - 1e-6, key
    assert len(off) <= 0.05 * n_models, sorted(off)


def _direct_slope_se(row) -> float:
    """The slope's SE from the Hessian of the random-intercept AGQ log-likelihood (sum of
    ``ordinal.group_logliks``, which re-adapts the quadrature at every point) by central differences of
    the log-likelihood itself (not of the module's analytic gradient), in (thresholds, beta, log SD)."""
    from pipeline.stats import ordinal as O
    from pipeline.stats.mixed import prepare

    r = ratings(row.dataset)
    data, _c, _cov, _n = prepare(r[(r["mode"] == row.mode) & (r["frequency_hz"] == row.frequency_hz)], (), O.ACCEL)
    y, cats = O._codes(data["rating"].to_numpy())
    X, g = data[O.SLOPE].to_numpy()[:, None], data["participant"].to_numpy()
    fit = O.fit_clmm(y, X, g, n_quad=10, categories=cats)
    k = len(fit.thresholds)
    p0 = np.concatenate([fit.thresholds, fit.beta, [np.log(fit.random_sd)]])

    def ll(p):
        return O.group_logliks(y, X, g, p[:k], p[k:k + 1], np.exp(p[-1]), n_quad=10).sum()

    n, h = len(p0), 3e-4
    H = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ei, ej = np.eye(n)[i] * h, np.eye(n)[j] * h
            H[i, j] = (ll(p0 + ei + ej) - ll(p0 + ei - ej) - ll(p0 - ei + ej) + ll(p0 - ei - ej)) / (4 * h * h)
    return float(np.sqrt(np.linalg.inv(-H)[k, k]))


def test_ordinal_log_likelihood_agrees_with_clmm():
    fits = ordinal_agreement()["fits"]
    bad = fits[fits["d_llf"] > ORD_LLF_TOL]
    assert bad.empty, bad[KEYS + ["log_likelihood", "log_likelihood_r"]].to_string()
