"""Cumulative-logit mixed models (pipeline.stats.ordinal): against statsmodels, direct integration, and
ratings simulated here from latent logistic variables (independent of the module's probability code)."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import integrate

from pipeline.stats import ordinal
from pipeline.stats.mixed import SLOPE, prepare
from pipeline.stats.ordinal import FITS_COLUMNS, FIXED_COLUMNS, THRESHOLD_COLUMNS, fit_clm, fit_clmm, ordinal_models

LEVELS = (0.1, 0.16, 0.25, 0.4, 0.63, 1.0)  # m/s^2


def latent_sample(rng, x, groups, beta, cuts, sd_intercept=0.0, sd_slope=0.0, corr=0.0):
    """Category codes from y* = x'beta + b0_i + b1_i x_0 + e, e standard logistic, cut at ``cuts``.

    The code is the number of cuts below y*: P(code <= k) = P(y* < cut_k) = F(cut_k - x'beta - b),
    the model's convention, written without any of the module's code.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float).T).T
    labels, g = np.unique(groups, return_inverse=True)
    cov = np.array([[sd_intercept ** 2, corr * sd_intercept * sd_slope],
                    [corr * sd_intercept * sd_slope, sd_slope ** 2]])
    b = rng.multivariate_normal([0.0, 0.0], cov, size=len(labels)) if (sd_intercept or sd_slope) else \
        np.zeros((len(labels), 2))
    ystar = x @ np.asarray(beta, dtype=float) + b[g, 0] + b[g, 1] * x[:, 0] + rng.logistic(size=len(g))
    return np.searchsorted(np.asarray(cuts, dtype=float), ystar)


def recode(codes):
    """Codes of the categories that occur, 0..K-1 (as the module requires)."""
    return np.unique(codes, return_inverse=True)[1]


def design(participants, levels=LEVELS, reps=1):
    """x = centred log10 acceleration, every participant at every level ``reps`` times."""
    x1 = np.log10(np.asarray(levels, dtype=float))
    x1 = x1 - x1.mean()
    x = np.tile(np.repeat(x1, reps), participants)
    g = np.repeat([f"P{i:02d}" for i in range(participants)], len(x1) * reps)
    return x, g


def ratings_table(rng, *, participants=12, frequencies=(4.0,), slope=4.0, sd=1.0, mode="heave",
                  cuts=np.arange(-3.5, 3.6, 1.0), shift=None, levels=LEVELS):
    """A ratings table (the stage's columns) with ratings 1..5 in half steps from the latent model."""
    rows = []
    x_all = np.log10(np.asarray(levels))
    c = x_all.mean()
    b = rng.normal(0, sd, participants)
    for p in range(participants):
        for f in frequencies:
            s = 0.0 if shift is None else shift(f)
            for lev, a in enumerate(levels, 1):
                ystar = slope * (np.log10(a) - c) + s + b[p] + rng.logistic()
                rows.append({"participant": f"P{p:02d}", "mode": mode, "frequency_hz": float(f), "level": lev,
                             "rating": 1.0 + 0.5 * int(np.searchsorted(cuts, ystar)), "seat_rms_ms2": a})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------------------------
# the fixed model against statsmodels OrderedModel


def test_fit_clm_equals_statsmodels_ordered_model():
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    rng = np.random.default_rng(11)
    n = 400
    X = np.column_stack([rng.normal(size=n), rng.binomial(1, 0.4, n)])
    y = recode(latent_sample(rng, X, np.zeros(n), [1.2, -0.7], [-1.5, -0.2, 0.6, 2.0, 3.0]))
    fit = fit_clm(y, X, names=["a", "b"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = OrderedModel(y, X, distr="logit").fit(method="newton", disp=False, maxiter=200)
    p = np.asarray(ref.params)
    k = X.shape[1]
    # OrderedModel: (beta, first threshold, log increments)
    ref_thresholds = np.cumsum(np.r_[p[k], np.exp(p[k + 1:])])
    assert fit.converged
    np.testing.assert_allclose(fit.beta, p[:k], atol=1e-6)
    np.testing.assert_allclose(fit.thresholds, ref_thresholds, atol=1e-6)
    assert fit.log_likelihood == pytest.approx(ref.llf, abs=1e-8)
    np.testing.assert_allclose(fit.beta_se, np.asarray(ref.bse)[:k], rtol=1e-4)
    # OrderedModel's SEs of the first threshold is in the natural scale too
    assert fit.threshold_se[0] == pytest.approx(np.asarray(ref.bse)[k], rel=1e-4)
    assert fit.aic == pytest.approx(-2 * ref.llf + 2 * len(p), abs=1e-6)


def test_positive_beta_moves_ratings_up():
    rng = np.random.default_rng(3)
    x = rng.normal(size=500)
    y = recode(latent_sample(rng, x, np.zeros(500), [1.5], [-1, 0, 1]))
    assert fit_clm(y, x[:, None]).beta[0] > 1.0  # higher x, higher category: positive beta (clmm's sign)


# ---------------------------------------------------------------------------------------------------------------
# the quadrature


def _direct_group_loglik(y, x, theta, beta, sd):
    """log int prod_j [F(th_y - x b - sd u) - F(th_{y-1} - x b - sd u)] phi(u) du, by scipy quad."""
    ext = np.r_[-np.inf, theta, np.inf]

    def integrand(u):
        eta = x * beta + sd * u
        with np.errstate(over="ignore", divide="ignore"):
            p = 1 / (1 + np.exp(-(ext[y + 1] - eta))) - 1 / (1 + np.exp(-(ext[y] - eta)))
            return np.exp(np.sum(np.log(p)) - 0.5 * u * u) / np.sqrt(2 * np.pi)

    # the integrand's mass sits near the mode; integrate over a wide range in pieces
    val, _ = integrate.quad(integrand, -12, 12, limit=400, epsabs=0, epsrel=1e-12)
    return np.log(val)


@pytest.mark.parametrize("codes", [
    [0, 1, 1, 2, 3, 3],            # mixed
    [3, 3, 3, 3, 3, 3],            # all in the top category: the mode is far out
    [0, 0, 0, 1, 0, 0],
])
@pytest.mark.parametrize("sd", [0.5, 1.5, 3.0])
def test_adaptive_quadrature_matches_direct_integration(codes, sd):
    theta = np.array([-1.0, 0.2, 1.1])
    beta = 2.0
    x = np.linspace(-0.5, 0.5, len(codes))
    y = np.asarray(codes)
    direct = _direct_group_loglik(y, x, theta, beta, sd)
    def agq(n):
        return ordinal.group_logliks(y, x[:, None], np.zeros(len(y)), theta, [beta], sd, n_quad=n)[0]

    # exact in the limit (a group all in the top category with a large SD has a far from Gaussian integrand:
    # 25 nodes are within 1e-7 of it, 100 within 1e-12)
    assert agq(100) == pytest.approx(direct, abs=1e-9)
    assert agq(25) == pytest.approx(direct, abs=1e-6)
    assert agq(10) == pytest.approx(direct, abs=1e-3)
    errors = [abs(agq(n) - direct) for n in (1, 5, 25)]
    assert errors[0] < 0.1 and errors[2] < errors[0]  # the Laplace approximation: close, not exact


def test_zero_sd_loglik_is_the_fixed_models():
    rng = np.random.default_rng(5)
    x, g = design(8)
    y = recode(latent_sample(rng, x, g, [3.0], [-1, 0, 1]))
    fit = fit_clm(y, x[:, None])
    ll = ordinal.group_logliks(y, x[:, None], g, fit.thresholds, fit.beta, 0.0).sum()
    assert ll == pytest.approx(fit.log_likelihood, abs=1e-10)
    tiny = ordinal.group_logliks(y, x[:, None], g, fit.thresholds, fit.beta, 1e-7, n_quad=5).sum()
    assert tiny == pytest.approx(fit.log_likelihood, abs=1e-9)


@pytest.mark.parametrize("n_quad", [1, 7])
def test_agq_gradient_is_the_exact_derivative(n_quad):
    """The analytic gradient (with the moving quadrature centre and scale) against central differences."""
    rng = np.random.default_rng(7)
    x, g = design(10)
    X = np.column_stack([x, rng.normal(size=len(x))])
    y = recode(latent_sample(rng, X, g, [3.0, 0.5], [-1.5, -0.5, 0.5, 1.5], sd_intercept=1.0))
    d, _ = ordinal._layout(y, X, g, None)
    nodes, weights = np.polynomial.hermite.hermgauss(n_quad)
    K = d.K

    def f(par):
        return ordinal._agq1(par[:K - 1], par[K - 1:K + 1], par[-1], d, nodes, weights, {})

    par = np.r_[np.linspace(-1.4, 1.6, K - 1), 2.5, 0.3, np.log(0.8)]
    _, grad = f(par)
    h = 1e-6
    num = np.array([(f(par + e)[0] - f(par - e)[0]) / (2 * h) for e in np.eye(len(par)) * h])
    np.testing.assert_allclose(grad, num, atol=2e-6 * (1 + np.abs(num)).max())


def test_laplace_2d_gradient_and_reduction_to_1d():
    rng = np.random.default_rng(8)
    x, g = design(10)
    X = x[:, None]
    y = recode(latent_sample(rng, X, g, [3.0], [-1.5, -0.5, 0.5, 1.5], sd_intercept=1.0, sd_slope=1.0))
    Z = np.column_stack([np.ones(len(x)), x])
    d2, _ = ordinal._layout(y, X, g, Z)
    K = d2.K

    def f(par):
        return ordinal._laplace2(par[:K - 1], par[K - 1:K], par[K:], d2, {})

    par = np.r_[np.linspace(-1.4, 1.6, K - 1), 2.5, np.log(0.8), 0.3, np.log(0.6)]
    _, grad = f(par)
    h = 1e-6
    num = np.array([(f(par + e)[0] - f(par - e)[0]) / (2 * h) for e in np.eye(len(par)) * h])
    np.testing.assert_allclose(grad, num, atol=2e-6 * (1 + np.abs(num)).max())
    # a vanishing slope SD: the 1-D Laplace likelihood
    flat = np.r_[par[:K], np.log(0.8), 0.0, np.log(1e-9)]
    d1, _ = ordinal._layout(y, X, g, None)
    one = ordinal._agq1(par[:K - 1], par[K - 1:K], np.log(0.8), d1, *np.polynomial.hermite.hermgauss(1), {})[0]
    assert f(flat)[0] == pytest.approx(one, abs=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# recovery and special cases of fit_clmm


def test_recovers_known_parameters():
    rng = np.random.default_rng(2024)
    cuts, beta, sd = np.array([-2.0, -0.8, 0.3, 1.4, 2.6]), 3.0, 1.2
    x, g = design(80, levels=np.geomspace(0.1, 1.0, 8))
    y = latent_sample(rng, x, g, [beta], cuts, sd_intercept=sd)
    assert len(np.unique(y)) == len(cuts) + 1
    fit = fit_clmm(y, x[:, None], g, n_quad=10)
    assert fit.converged and not fit.boundary
    assert abs(fit.beta[0] - beta) < 3 * fit.beta_se[0]
    assert np.all(np.abs(fit.thresholds - cuts) < 3 * fit.threshold_se)
    assert abs(fit.random_sd - sd) < 3 * fit.random_sd_se
    assert fit.beta_se[0] < 0.3 and fit.n_groups == 80 and fit.n_quad == 10
    assert len(fit.modes) == 80
    # the random effects' conditional modes track the simulated person levels' ranking loosely
    assert np.std(fit.modes) == pytest.approx(sd, rel=0.35)
    # AIC counts thresholds, beta and the SD
    assert fit.aic == pytest.approx(-2 * fit.log_likelihood + 2 * (len(cuts) + 1 + 1))


def test_no_between_person_variance_gives_the_fixed_model():
    """Every participant gives the same responses: the ML random-effect SD is 0 (a mixture of shifted
    likelihoods cannot beat the best shift), and the estimates are the fixed model's."""
    rng = np.random.default_rng(99)
    x1, _ = design(1, reps=4)
    y1 = latent_sample(rng, x1, np.zeros(len(x1)), [3.0], [-1.5, -0.5, 0.5, 1.5])
    x, g = design(24, reps=4)
    y = recode(np.tile(y1, 24))
    fixed = fit_clm(y, x[:, None])
    mixed = fit_clmm(y, x[:, None], g)
    assert mixed.random_sd < 1e-3
    assert mixed.boundary and mixed.converged
    np.testing.assert_allclose(mixed.beta, fixed.beta, atol=1e-5)
    np.testing.assert_allclose(mixed.thresholds, fixed.thresholds, atol=1e-5)
    assert mixed.log_likelihood == pytest.approx(fixed.log_likelihood, abs=1e-6)
    np.testing.assert_allclose(mixed.beta_se, fixed.beta_se, rtol=1e-3)
    np.testing.assert_allclose(mixed.threshold_se, fixed.threshold_se, rtol=1e-3)
    assert np.isnan(mixed.random_sd_se)


def test_sampling_zero_variance_estimate_is_the_fixed_model():
    """Simulated without person variance, this sample's ML SD is on the boundary (it is for most seeds)."""
    rng = np.random.default_rng(0)
    x, g = design(24)
    y = recode(latent_sample(rng, x, g, [3.0], [-2, -1, 0, 1, 2]))
    fixed, mixed = fit_clm(y, x[:, None]), fit_clmm(y, x[:, None], g)
    assert mixed.boundary and mixed.random_sd < 0.05
    np.testing.assert_allclose(mixed.beta, fixed.beta, atol=1e-4)
    np.testing.assert_allclose(mixed.thresholds, fixed.thresholds, atol=1e-4)


def test_shifting_x_changes_only_the_thresholds():
    rng = np.random.default_rng(13)
    x, g = design(16)
    y = recode(latent_sample(rng, x, g, [2.5], [-1.5, -0.5, 0.5, 1.5], sd_intercept=1.0))
    c = 0.7
    a, b = fit_clmm(y, x[:, None], g), fit_clmm(y, (x + c)[:, None], g)
    # F(theta' - beta (x + c)) = F(theta - beta x)  =>  theta' = theta + beta c
    assert b.beta[0] == pytest.approx(a.beta[0], abs=1e-5)
    assert b.beta_se[0] == pytest.approx(a.beta_se[0], rel=1e-4)
    assert b.random_sd == pytest.approx(a.random_sd, abs=1e-5)
    assert b.log_likelihood == pytest.approx(a.log_likelihood, abs=1e-7)
    np.testing.assert_allclose(b.thresholds, a.thresholds + a.beta[0] * c, atol=1e-5)
    fa, fb = fit_clm(y, x[:, None]), fit_clm(y, (x + c)[:, None])
    assert fb.beta[0] == pytest.approx(fa.beta[0], abs=1e-7)
    np.testing.assert_allclose(fb.thresholds, fa.thresholds + fa.beta[0] * c, atol=1e-6)


def test_more_quadrature_nodes_converge_and_match_clmm():
    rng = np.random.default_rng(21)
    x, g = design(12)
    y = recode(latent_sample(rng, x, g, [3.0], [-1.0, 0.0, 1.0], sd_intercept=2.0))
    fits = {q: fit_clmm(y, x[:, None], g, n_quad=q) for q in (1, 5, 10, 20, 40)}
    err = {q: abs(f.log_likelihood - fits[40].log_likelihood) for q, f in fits.items()}
    assert err[20] < 1e-5 and err[10] < 2e-3 < err[5] < err[1]
    assert fits[20].beta[0] == pytest.approx(fits[40].beta[0], abs=1e-6)
    # R 4.x, ordinal 2022.11.16, interactively on this very sample (written to CSV):
    # clmm(y ~ x + (1 | g), nAGQ = 10, control = clmm.control(gradTol = 1e-8))
    f = fits[10]
    assert f.log_likelihood == pytest.approx(-73.3420235353, abs=2e-7)
    np.testing.assert_allclose(f.thresholds, [-0.5883277673, 0.2174496832, 1.0887123883], atol=2e-5)
    assert f.beta[0] == pytest.approx(1.3844442220, abs=2e-5)
    assert f.random_sd == pytest.approx(2.5235726206, abs=2e-5)
    np.testing.assert_allclose(f.threshold_se, [0.8173656111, 0.8158459041, 0.8275126221], rtol=1e-3)
    assert f.beta_se[0] == pytest.approx(0.8093102681, rel=1e-3)
    # clmm's vcov is on log(SD) ("ST1"), ours too
    assert np.sqrt(f.vcov[-1, -1]) == pytest.approx(0.3450565217, rel=1e-3)


def test_random_slope_model_recovers_its_sds():
    rng = np.random.default_rng(31)
    x, g = design(60, levels=np.geomspace(0.03, 3.0, 9))  # two decades: a slope SD is estimable
    y = latent_sample(rng, x, g, [3.0], np.arange(-3.0, 3.1, 1.0), sd_intercept=1.0, sd_slope=1.5, corr=0.3)
    y = recode(y)
    Z = np.column_stack([np.ones(len(x)), x])
    fit = fit_clmm(y, x[:, None], g, Z=Z, n_quad=10)
    assert fit.n_quad == 1  # Laplace for two random effects
    assert fit.converged and not fit.boundary
    assert fit.random_sd == pytest.approx(1.0, abs=0.45)
    assert fit.random_slope_sd == pytest.approx(1.5, abs=0.6)
    assert -1 < fit.random_correlation < 1
    assert abs(fit.beta[0] - 3.0) < 3 * fit.beta_se[0]
    assert fit.aic == pytest.approx(-2 * fit.log_likelihood + 2 * (len(fit.thresholds) + 1 + 3))


def test_bad_input_to_fit_functions_raises_value_error():
    x, g = design(4)
    with pytest.raises(ValueError):
        fit_clmm(np.zeros(len(x), int), x[:, None], g)           # one category
    with pytest.raises(ValueError):
        fit_clmm(np.r_[np.zeros(len(x) - 1, int), 2], x[:, None], g)  # code 1 missing
    with pytest.raises(ValueError):
        fit_clm(np.full(len(x), 0.5), x[:, None])


# ---------------------------------------------------------------------------------------------------------------
# the tables


def test_tables_columns_and_structure():
    rng = np.random.default_rng(41)
    r = pd.concat([ratings_table(rng, participants=10, frequencies=(4.0, 8.0, 12.0), shift=lambda f: (f - 8) / 8),
                   ratings_table(rng, participants=10, frequencies=(5.0,), mode="pitch")], ignore_index=True)
    out = ordinal_models(r)
    assert list(out["fixed"].columns) == FIXED_COLUMNS
    assert list(out["thresholds"].columns) == THRESHOLD_COLUMNS
    assert list(out["fits"].columns) == FITS_COLUMNS
    fits = out["fits"].set_index(["mode", "scope", "frequency_hz"])
    assert len(fits) == 3 + 1 + 1 + 1
    assert (out["fits"]["status"] == "ok").all(), out["fits"][["status", "reason"]]
    centre = np.log10(r.loc[r["mode"] == "heave", "seat_rms_ms2"]).mean()
    assert out["fits"].loc[out["fits"]["mode"] == "heave", "log10_accel_centre"].to_numpy() == \
        pytest.approx(centre)
    pooled = out["fixed"][(out["fixed"]["mode"] == "heave") & (out["fixed"]["scope"] == "pooled")]
    assert pooled["frequency_hz"].isna().all()
    # sum coding, the last level left out in patsy's order of the labels as the linear pooled model has it
    # ("12" < "4" < "8"): the 4 Hz shift is below the mean, the 12 Hz one above
    assert list(pooled["term"]) == ["frequency[S.12]", "frequency[S.4]", SLOPE]
    s12, s4 = pooled["estimate"].iloc[:2]
    assert s4 < 0 < s12
    per = out["fixed"][out["fixed"]["scope"] == "per_frequency"]
    assert set(per["term"]) == {SLOPE}
    assert ((per["ci_low"] < per["estimate"]) & (per["estimate"] < per["ci_high"])).all()
    row = fits.loc[("heave", "per_frequency", 4.0)]
    th = out["thresholds"][(out["thresholds"]["mode"] == "heave") & (out["thresholds"]["frequency_hz"] == 4.0)]
    cats = row["categories"].split(",")
    assert row["n_categories"] == len(cats) == len(th) + 1
    assert list(th["threshold"]) == [f"{a}|{b}" for a, b in zip(cats[:-1], cats[1:])]
    assert np.all(np.diff(th["estimate"]) > 0)
    assert row["re_structure"].startswith("intercept")
    pooled_fit = out["fits"][(out["fits"]["mode"] == "heave") & (out["fits"]["scope"] == "pooled")].iloc[0]
    assert pooled_fit["re_structure"] == "intercept" and np.isnan(pooled_fit["frequency_hz"])


def test_per_frequency_model_equals_fit_clmm_on_prepared_rows():
    rng = np.random.default_rng(43)
    r = ratings_table(rng, participants=12)
    out = ordinal_models(r)
    data, centre, _, _ = prepare(r)
    y = recode(data["rating"].to_numpy())
    fit = fit_clmm(y, data[[SLOPE]].to_numpy(), data["participant"].to_numpy(), n_quad=10)
    row = out["fits"].iloc[0]
    if row["re_structure"].startswith("intercept ("):
        est = out["fixed"].query("scope == 'per_frequency'")["estimate"].iloc[0]
        assert est == pytest.approx(fit.beta[0], abs=1e-6)
        assert row["log_likelihood"] == pytest.approx(fit.log_likelihood, abs=1e-6)
        assert row["random_sd"] == pytest.approx(fit.random_sd, abs=1e-5)
        assert row["n_quad"] == 10
    assert row["log10_accel_centre"] == pytest.approx(centre)


def test_random_slope_kept_where_the_data_support_it():
    rng = np.random.default_rng(51)
    levels = np.geomspace(0.03, 3.0, 9)
    rows = []
    c = np.log10(levels).mean()
    for p in range(40):
        b, v = rng.normal(0, 1.0), rng.normal(0, 2.5)
        for lev, a in enumerate(levels, 1):
            ystar = (3.0 + v) * (np.log10(a) - c) + b + rng.logistic()
            rows.append({"participant": f"P{p}", "mode": "heave", "frequency_hz": 4.0, "level": lev,
                         "rating": 1.0 + 0.5 * int(np.searchsorted(np.arange(-3.5, 3.6, 1.0), ystar)),
                         "seat_rms_ms2": a})
    out = ordinal_models(pd.DataFrame(rows), pooled=False)
    row = out["fits"].iloc[0]
    assert row["re_structure"].startswith("intercept+slope"), row["re_structure"]
    assert row["n_quad"] == 1 and row["lrt_p"] < 0.05 and row["random_slope_sd"] > 1.0
    # and not where there is no person-to-person slope variance
    rng = np.random.default_rng(52)
    out = ordinal_models(ratings_table(rng, participants=12), pooled=False)
    row = out["fits"].iloc[0]
    assert row["re_structure"].startswith("intercept (")
    assert "boundary" in row["re_structure"] or "not supported" in row["re_structure"]


def test_models_that_cannot_be_fitted_are_skipped_with_the_reason():
    rng = np.random.default_rng(61)
    off = ratings_table(rng, participants=6, frequencies=(4.0, 8.0))
    off.loc[(off["frequency_hz"] == 4.0) & (off["level"] == 2), "rating"] = 7.0
    off.loc[(off["frequency_hz"] == 4.0) & (off["level"] == 3), "rating"] = 2.25
    one = ratings_table(rng, participants=6, frequencies=(5.0,), mode="roll")
    one["rating"] = 3.0
    few = ratings_table(rng, participants=2, frequencies=(6.0,), mode="pitch")
    missing = ratings_table(rng, participants=6, frequencies=(3.0,), mode="yaw")
    missing["rating"] = np.nan
    flat = ratings_table(rng, participants=6, frequencies=(7.0,), mode="surge")
    flat = flat[flat["level"] <= 2]
    r = pd.concat([off, one, few, missing, flat], ignore_index=True)
    out = ordinal_models(r, min_participants=3)
    fits = out["fits"].set_index(["mode", "scope", "frequency_hz"])
    assert len(fits) == 2 + 1 + 2 * 4  # every (mode, frequency) and every pooled model gets a row
    reason = fits["reason"]
    st = fits["status"]
    assert st[("heave", "per_frequency", 4.0)] == "skipped"
    assert "off the 0.5-5.5 scale" in reason[("heave", "per_frequency", 4.0)]
    assert "7" in reason[("heave", "per_frequency", 4.0)] and "2.25" in reason[("heave", "per_frequency", 4.0)]
    assert st[("heave", "per_frequency", 8.0)] == "ok"
    assert st[("roll", "per_frequency", 5.0)] == "skipped"
    assert "one rating category" in reason[("roll", "per_frequency", 5.0)]
    assert st[("pitch", "per_frequency", 6.0)] == "skipped"
    assert reason[("pitch", "per_frequency", 6.0)].startswith("2 participant(s) < 3")
    assert reason[("yaw", "per_frequency", 3.0)].startswith("no recorded ratings")
    assert "magnitude level" in reason[("surge", "per_frequency", 7.0)]
    assert set(out["fixed"]["mode"]) == {"heave"}
    assert set(out["thresholds"]["frequency_hz"].dropna()) == {8.0}
    # the reasons read as the linear models' do
    from pipeline.stats.mixed import not_fitted_causes
    causes = not_fitted_causes(out["fits"])
    assert causes.get("fewer than 3 participants") == 2


def test_separated_data_are_reported_not_converged():
    rng = np.random.default_rng(71)
    r = ratings_table(rng, participants=6)
    r["rating"] = np.where(r["level"] <= 3, 1.0, 5.0)
    out = ordinal_models(r)
    assert (out["fits"]["status"] == "not converged").all()
    assert out["fits"]["reason"].str.contains("separation").all()
    assert not out["fits"]["converged"].any()


def test_empty_ratings_give_empty_tables():
    out = ordinal_models(pd.DataFrame(columns=["participant", "mode", "frequency_hz", "level", "rating",
                                               "seat_rms_ms2"]))
    assert all(len(t) == 0 for t in out.values())
    assert list(out["fits"].columns) == FITS_COLUMNS


def test_jobs_give_the_same_tables(monkeypatch):
    from pipeline.stats import ordinal as ordinal_module

    rng = np.random.default_rng(81)
    r = ratings_table(rng, participants=6, frequencies=(4.0, 8.0))
    a = ordinal_models(r)
    monkeypatch.setattr(ordinal_module, "SERIAL_BELOW", 0)  # a study this small is otherwise fitted serially
    b = ordinal_models(r, jobs=2)
    for k in a:
        pd.testing.assert_frame_equal(a[k], b[k])

