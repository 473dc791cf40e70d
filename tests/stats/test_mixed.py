"""Mixed-effects models: statsmodels called directly, known truth, coverage, boundaries and bad input."""

from __future__ import annotations

import types
import warnings

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from scipy import stats as sps

from pipeline.stats import mixed
from pipeline.stats.mixed import Fit, boundary_components, fit_mixedlm, mixed_models


def _direct(data, formula, re_formula, vc=None, reml=True, method="lbfgs"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = smf.mixedlm(formula, data, groups=data["participant"], re_formula=re_formula, vc_formula=vc)
        return model.fit(reml=reml, method=[method])


def test_per_frequency_model_is_statsmodels_on_the_same_data(sim):
    d = sim(1, participants=14)
    m = mixed_models(d, pooled=False)
    fit = m["fits"].iloc[0]
    assert fit["status"] == "ok" and fit["converged"] and fit["re_structure"] == "intercept+slope"
    assert fit["optimiser"] == "lbfgs" and not fit["boundary"] and fit["n_obs"] == 14 * 6 and fit["n_groups"] == 14
    x = np.log10(d["seat_rms_ms2"].to_numpy())
    assert fit["log10_accel_centre"] == pytest.approx(x.mean(), abs=1e-12)
    data = d.assign(x=x - x.mean())
    res = _direct(data, "rating ~ x", "~x")
    assert res.converged
    fx = m["fixed"].set_index("term")
    assert list(fx.index) == ["Intercept", "log10_accel"]
    q = sps.t.ppf(0.975, 13)                   # 14 participants: t with 13 degrees of freedom
    for ours, theirs in (("Intercept", "Intercept"), ("log10_accel", "x")):
        est, se = res.fe_params[theirs], res.bse_fe[theirs]
        assert fx.loc[ours, "estimate"] == pytest.approx(est, rel=1e-7)
        assert fx.loc[ours, "std_error"] == pytest.approx(se, rel=1e-6)
        assert fx.loc[ours, "df"] == 13
        assert fx.loc[ours, "ci_low"] == pytest.approx(est - q * se, rel=1e-6)
        assert fx.loc[ours, "ci_high"] == pytest.approx(est + q * se, rel=1e-6)
        assert fx.loc[ours, "p_value"] == pytest.approx(2 * sps.t.sf(abs(est / se), 13), rel=1e-5, abs=1e-300)
    assert fx.loc["log10_accel", "cov_intercept"] == pytest.approx(res.cov_params().loc["x", "Intercept"], rel=1e-5)
    v = m["variance"].set_index("component")
    cov = res.cov_re.to_numpy()
    assert v.loc["participant_intercept", "variance"] == pytest.approx(cov[0, 0], rel=1e-6)
    assert v.loc["participant_log10_accel", "variance"] == pytest.approx(cov[1, 1], rel=1e-6)
    assert v.loc["participant_intercept:log10_accel", "variance"] == pytest.approx(cov[0, 1], rel=1e-5)
    assert v.loc["participant_intercept:log10_accel", "correlation"] == pytest.approx(
        cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]), rel=1e-5)
    assert v.loc["residual", "variance"] == pytest.approx(res.scale, rel=1e-6)
    # ML refits: AIC of the reported structure and the random-slope LRT with its boundary mixture
    ml_full = _direct(data, "rating ~ x", "~x", reml=False)
    # statsmodels' L-BFGS steps onto a zero intercept variance here and reports convergence at llf = inf;
    # the code under test discards that attempt and takes Powell's, so the direct call uses Powell
    ml_int = _direct(data, "rating ~ x", "1", reml=False, method="powell")
    assert np.isfinite(ml_int.llf) and ml_int.converged
    assert fit["aic"] == pytest.approx(ml_full.aic, rel=1e-6) and fit["log_likelihood"] == pytest.approx(res.llf)
    stat = 2 * (ml_full.llf - ml_int.llf)
    assert fit["lrt_stat"] == pytest.approx(stat, rel=1e-5)
    assert fit["lrt_p"] == pytest.approx(0.5 * sps.chi2.sf(stat, 1) + 0.5 * sps.chi2.sf(stat, 2), rel=1e-4)


def test_pooled_model_is_statsmodels_with_a_participant_by_frequency_component(sim):
    shift = {2.0: 0.4, 4.0: 0.0, 8.0: -0.4}
    d = sim(2, participants=12, frequencies=(2.0, 4.0, 8.0), frequency_shift=shift.get, sd_participant_frequency=0.3)
    m = mixed_models(d, per_frequency=False)
    fit = m["fits"].iloc[0]
    assert fit["scope"] == "pooled" and np.isnan(fit["frequency_hz"]) and fit["n_frequencies"] == 3
    assert fit["re_structure"] == "intercept+slope + participant:frequency", fit["reason"]
    x = np.log10(d["seat_rms_ms2"].to_numpy())
    data = d.assign(x=x - x.mean(), frequency=[f"{f:g}" for f in d["frequency_hz"]])
    res = _direct(data, "rating ~ C(frequency, Sum) * x", "~x", {"participant_frequency": "0 + C(frequency)"})
    fx = m["fixed"].set_index("term")
    assert list(fx.index) == ["Intercept", "frequency[S.2]", "frequency[S.4]", "log10_accel",
                              "frequency[S.2]:log10_accel", "frequency[S.4]:log10_accel"]
    np.testing.assert_allclose(fx["estimate"].to_numpy(), res.fe_params.to_numpy(), rtol=1e-6)
    np.testing.assert_allclose(fx["std_error"].to_numpy(), res.bse_fe.to_numpy(), rtol=1e-5)
    # containment degrees of freedom: between people 11, frequency within the participant-by-frequency
    # component (12 - 1)(3 - 1) = 22, the rest residual: 216 rows - 6 terms - (24 + 36) random-effect levels
    assert list(fx["df"]) == [11, 22, 22, 11, 150, 150]
    v = m["variance"].set_index("component")
    assert v.loc["participant_frequency", "variance"] == pytest.approx(float(res.vcomp[0]), rel=1e-5)
    # sum coding: the frequency terms are departures from the mean over frequencies (truth +0.4, 0)
    assert fx.loc["frequency[S.2]", "ci_low"] < 0.4 < fx.loc["frequency[S.2]", "ci_high"]
    assert fx.loc["log10_accel", "ci_low"] < 2.0 < fx.loc["log10_accel", "ci_high"]
    assert v.loc["participant_frequency", "std_dev"] == pytest.approx(0.3, rel=0.5)


def test_known_truth_is_recovered(sim):
    d = sim(5, participants=30, sd_intercept=0.4, sd_slope=0.5, sd_noise=0.3)
    m = mixed_models(d, pooled=False)
    fx = m["fixed"].set_index("term")
    for term, truth in (("Intercept", 3.0), ("log10_accel", 2.0)):
        assert fx.loc[term, "ci_low"] < truth < fx.loc[term, "ci_high"], term
    v = m["variance"].set_index("component")["std_dev"]
    assert v["participant_intercept"] == pytest.approx(0.4, rel=0.35)
    assert v["participant_log10_accel"] == pytest.approx(0.5, rel=0.35)
    assert v["residual"] == pytest.approx(0.3, rel=0.15)


@pytest.mark.slow
def test_slope_interval_coverage_over_repeated_simulations(sim):
    n_sim, covered = 100, 0
    for seed in range(1000, 1000 + n_sim):
        m = mixed_models(sim(seed, participants=15), pooled=False)
        s = m["fixed"].set_index("term").loc["log10_accel"]
        covered += bool(s["ci_low"] <= 2.0 <= s["ci_high"])
    rate = covered / n_sim
    print(f"coverage of the 95% slope interval: {covered}/{n_sim} = {rate:.2f}")
    # t intervals (14 degrees of freedom): about 95 %; z intervals give about 90 % here, and too wide
    # an interval would show as ~100 %
    assert 0.91 <= rate <= 0.99, rate


def test_zero_slope_variance_is_a_boundary_and_refits_intercept_only(sim):
    # every participant has the same slope and the same residuals: the slope variance estimate is 0
    d = sim(3, participants=10, sd_slope=0.0, common_noise=True)
    m = mixed_models(d, pooled=False)
    fit = m["fits"].iloc[0]
    assert fit["re_structure"].startswith("intercept (random slope variance on the boundary"), fit["re_structure"]
    assert fit["status"] == "ok"
    comps = set(m["variance"]["component"])
    assert "participant_log10_accel" not in comps and {"participant_intercept", "residual"} <= comps
    assert fit["lrt_stat"] == pytest.approx(0.0, abs=1e-3) and fit["lrt_p"] > 0.9
    assert m["fixed"].set_index("term").loc["log10_accel", "estimate"] == pytest.approx(2.0, abs=0.3)


def test_boundary_components_rules():
    res = types.SimpleNamespace(scale=1.0, cov_re=np.array([[0.5, 0.0], [0.0, 1e-9]]), vcomp=np.array([]))
    exog = np.column_stack([np.ones(4), [-0.5, -0.2, 0.2, 0.5]])
    assert boundary_components(res, exog, ["Group", "log10_accel"], []) == ["log10_accel"]
    res.cov_re = np.array([[0.5, 0.5 * 0.99999], [0.5 * 0.99999, 0.5]])     # correlation 0.99999
    assert boundary_components(res, exog, ["Group", "log10_accel"], []) == ["singular cov_re"]
    res.cov_re, res.vcomp = np.array([[0.5, 0.1], [0.1, 0.5]]), np.array([1e-8])
    assert boundary_components(res, exog, ["Group", "log10_accel"], ["participant_frequency"]) == ["participant_frequency"]
    res.vcomp = np.array([0.2])
    assert boundary_components(res, exog, ["Group", "log10_accel"], ["participant_frequency"]) == []


@pytest.mark.parametrize("behind,singular", [(-1e-3, False), (-2e-5, True), (-5e-8, True), (0.0, True),
                                             (7e-7, True)])
def test_a_variance_is_singular_when_the_boundary_fit_ties_it_within_the_optimisers_precision(
        monkeypatch, behind, singular):
    """theta of the slope (1.2e-4, as at the default study's heave 6 Hz) is above lme4's 1e-4 but not far
    from it: the REML fit holding it at the tolerance decides.  A tie up to SINGULAR_LLF_TOL (1e-4) is
    singular: there the two optimisers' log-likelihoods differed by -5e-8 to +7e-7, with the sign moved by
    the CPU's BLAS kernels (the random structure and the 8 Hz pitch slope flipped with the machine);
    a boundary fit 1e-3 behind leaves the variance interior."""
    res = types.SimpleNamespace(cov_re_unscaled=np.array([[1.0, 0.0], [0.0, 1.2e-4 ** 2]]), vcomp=np.array([]),
                                scale=1.0, llf=-10.0, model=None)
    monkeypatch.setattr(mixed, "_boundary_fit", lambda model, result, fixed: (result.llf + behind, None))
    got = mixed.singular_components(res, ["Group", "log10_accel"], [])
    assert got == (["log10_accel"] if singular else []), got


@pytest.mark.parametrize("behind,taken", [(-1e-3, False), (-5e-5, True), (0.0, True), (1e-3, True)])
def test_a_pooled_variance_held_at_the_boundary_is_taken_when_as_good_within_the_same_tolerance(
        monkeypatch, behind, taken):
    """The pooled model's participant-by-frequency variance found singular is refitted held at the
    boundary; that refit replaces the fit when its REML log-likelihood is at least as high up to
    SINGULAR_LLF_TOL, the tolerance that found it singular (roll's pooled model on the default study:
    taken now, where a difference in the last digits had left it interior)."""
    result = types.SimpleNamespace(llf=-100.0, cov_re=np.eye(2), model=None)
    refit = types.SimpleNamespace(llf=result.llf + behind)

    class Model:
        k_fe = 3

        def fit(self, **kw):
            assert kw["free"].vcomp.tolist() == [0.0]      # the singular component held, the rest free
            return refit

    result.model = Model()
    monkeypatch.setattr(mixed, "_boundary_fit", lambda model, res, fixed: (res.llf + behind, np.zeros(4)))
    got = mixed._refit_vc_at_boundary(result, ["participant_frequency"], ["participant_frequency"])
    assert (got is refit) == taken


def test_a_frequency_with_fewer_than_three_levels_has_no_slope(sim):
    """One or two magnitudes per person: a slope would be between-person scatter, so it is not fitted."""
    d = sim(11, participants=6, frequencies=(4.0, 14.0))
    d = d[(d["frequency_hz"] == 4.0) | d["level"].isin([1, 2])]
    m = mixed_models(d)
    f = m["fits"].set_index(["mode", "scope"])
    per = m["fits"][m["fits"]["scope"] == "per_frequency"].set_index("frequency_hz")
    assert per.loc[4.0, "status"] == "ok" and per.loc[14.0, "status"] == "skipped"
    assert "2 magnitude level(s) < 3" in per.loc[14.0, "reason"]
    pooled = f.loc[("heave", "pooled")]
    assert pooled["n_frequencies"] == 1 and "fewer than 3 magnitude levels: 14 Hz" in pooled["reason"]


def test_bad_input_is_reported_not_raised(sim):
    d = sim(4, participants=5, frequencies=(4.0, 6.0))
    d.loc[d["frequency_hz"] == 6.0, "rating"] = np.nan                 # a frequency with every rating missing
    one = sim(6, participants=1, mode="roll", frequencies=(5.0,))         # a mode with one participant
    flat = sim(7, participants=4, frequencies=(9.0,))
    flat["seat_rms_ms2"] = 0.4                                            # a frequency with one acceleration
    m = mixed_models(pd.concat([d, one, flat], ignore_index=True))
    f = m["fits"].set_index(["mode", "scope", "frequency_hz"])
    assert f.loc[("heave", "per_frequency", 4.0), "status"] == "ok"
    assert f.loc[("heave", "per_frequency", 6.0), "status"] == "skipped"
    assert "no recorded ratings" in f.loc[("heave", "per_frequency", 6.0), "reason"]
    assert "fewer than two distinct" in f.loc[("heave", "per_frequency", 9.0), "reason"]
    roll = m["fits"][m["fits"]["mode"] == "roll"]
    assert len(roll) == 2 and set(roll["status"]) == {"skipped"}
    assert all("1 participant(s) < 3" in r for r in roll["reason"])
    assert not len(m["fixed"][m["fixed"]["mode"] == "roll"])
    assert set(m["fixed"]["frequency_hz"].dropna()) == {4.0}
    pooled = f.loc[("heave", "pooled", np.nan)] if ("heave", "pooled", np.nan) in f.index else \
        m["fits"][(m["fits"]["mode"] == "heave") & (m["fits"]["scope"] == "pooled")].iloc[0]
    assert pooled["status"] == "ok" and pooled["n_frequencies"] == 1, pooled["reason"]
    assert "fewer than 3 magnitude levels: 9 Hz" in pooled["reason"]


class _FakeModel:
    """A model whose optimisers raise, fail to converge, or report convergence at an infinite likelihood."""

    def __init__(self, outcomes):
        self.outcomes = outcomes

    def fit(self, reml, method):
        out = self.outcomes[method[0]]
        if isinstance(out, Exception):
            raise out
        warnings.warn(f"{method[0]} complains", RuntimeWarning)
        return types.SimpleNamespace(converged=out[0], llf=out[1])


def test_fit_mixedlm_falls_back_and_records_every_attempt():
    fit = fit_mixedlm(_FakeModel({"lbfgs": np.linalg.LinAlgError("Singular matrix"), "powell": (False, -10.0),
                                  "nm": (False, -5.0)}))
    assert not fit.converged and fit.optimiser == "nm" and fit.result.llf == -5.0
    assert fit.warnings[0] == "lbfgs: LinAlgError: Singular matrix"
    assert "powell: RuntimeWarning: powell complains" in fit.warnings
    fit = fit_mixedlm(_FakeModel({"lbfgs": (True, np.inf), "powell": (True, -3.0), "nm": (True, -1.0)}))
    assert fit.converged and fit.optimiser == "powell" and any("not finite" in w for w in fit.warnings)
    fit = fit_mixedlm(_FakeModel({m: ValueError("bad") for m in ("lbfgs", "powell", "nm")}))
    assert fit.result is None and "bad" in fit.error


def test_failed_and_non_converged_fits_are_said_so(sim, monkeypatch):
    d = sim(8, participants=6)
    monkeypatch.setattr(mixed, "fit_mixedlm", lambda *a, **k: Fit(None, False, "", ["lbfgs: LinAlgError: boom"],
                                                                  error="lbfgs: LinAlgError: boom"))
    m = mixed_models(d, pooled=False)
    assert m["fits"].iloc[0]["status"] == "failed" and "boom" in m["fits"].iloc[0]["reason"]
    assert m["fixed"].empty and m["variance"].empty

    real = fit_mixedlm

    def never_converges(*a, **k):
        f = real(*a, **k)
        f.converged = False
        return f
    monkeypatch.setattr(mixed, "fit_mixedlm", never_converges)
    m = mixed_models(d, pooled=False)
    row = m["fits"].iloc[0]
    assert row["status"] == "not converged" and not row["converged"] and "not converged" in row["warnings"]
    assert len(m["fixed"]) == 2        # estimates still reported, flagged


def test_covariates_enter_centred_and_get_their_lrt(sim):
    d = sim(9, participants=16, frequencies=(4.0, 8.0))
    rng = np.random.default_rng(0)
    weight = {p: w for p, w in zip(sorted(d["participant"].unique()), rng.normal(75, 12, 16))}
    d["weight_kg"] = d["participant"].map(weight)
    d["sex"] = "M"
    d["rating"] = d["rating"] + 0.04 * (d["weight_kg"] - 75)
    m = mixed_models(d, covariates=["weight_kg", "sex"], per_frequency=False)
    fits = m["fits"]
    assert (fits["covariates"] == "weight_kg").all()
    assert all("covariate sex has one level (M)" in r for r in fits["reason"])
    pooled = fits[fits["scope"] == "pooled"].iloc[0]
    assert pooled["covariates_lrt_df"] == 1 and pooled["covariates_lrt_p"] < 1e-3
    w = m["fixed"][(m["fixed"]["scope"] == "pooled") & (m["fixed"]["term"] == "weight_kg")].iloc[0]
    assert w["ci_low"] < 0.04 < w["ci_high"]
    # centred covariates: the intercept is still the average participant's rating at the centre
    icpt = m["fixed"][(m["fixed"]["scope"] == "pooled") & (m["fixed"]["term"] == "Intercept")].iloc[0]
    mean_shift = 0.04 * (np.mean(list(weight.values())) - 75)
    assert icpt["ci_low"] < 3.0 + mean_shift < icpt["ci_high"]
    with pytest.raises(ValueError, match="unknown covariate"):
        mixed_models(d, covariates=["shoe_size"])


def test_reml_only_fits_have_the_same_estimates_and_say_what_is_missing(sim):
    d = sim(3, participants=10)
    full, reml = mixed_models(d), mixed_models(d, ml_refits=False)
    pd.testing.assert_frame_equal(full["fixed"], reml["fixed"])
    pd.testing.assert_frame_equal(full["variance"], reml["variance"])
    ok = reml["fits"]["status"] == "ok"
    assert ok.any() and reml["fits"].loc[ok, ["lrt_stat", "aic", "ml_log_likelihood"]].isna().all().all()
    assert reml["fits"].loc[ok, "reason"].str.contains("ML refits not done").all()
    assert full["fits"].loc[ok, "aic"].notna().all()


def test_pooled_residuals_and_participant_effects_are_the_random_intercept_blups(sim):
    """One frequency, a random intercept only (the slope variance is 0): each participant's predicted
    effect is the shrunken mean residual n s_u^2 / (n s_u^2 + s^2) (ybar_i - xbar_i' beta) and its
    conditional variance s_u^2 s^2 / (n s_u^2 + s^2), with the fit's own variance estimates (the
    textbook BLUP of the balanced one-way random-effects model); fitted + residual = rating."""
    d = sim(3, participants=10, sd_slope=0.0, common_noise=True)
    m = mixed_models(d, per_frequency=False, pooled=True)
    assert m["fits"].iloc[0]["re_structure"].startswith("intercept ("), m["fits"].iloc[0]["re_structure"]
    res, rnd = m["residuals"], m["random"]
    assert len(res) == len(d) and set(rnd["effect"]) == {"participant_intercept"} and len(rnd) == 10
    np.testing.assert_allclose(res["fitted"] + res["residual"], res["rating"], atol=1e-12)
    var = m["variance"].set_index("component")["variance"]
    su2, s2 = var["participant_intercept"], var["residual"]
    fx = m["fixed"].set_index("term")["estimate"]
    x = np.log10(d["seat_rms_ms2"]) - np.log10(d["seat_rms_ms2"]).mean()
    fixed_part = fx["Intercept"] + fx["log10_accel"] * x
    n = d.groupby("participant").size().iloc[0]
    shrink = n * su2 / (n * su2 + s2)
    blup = (d["rating"] - fixed_part).groupby(d["participant"]).mean() * shrink
    got = rnd.set_index("participant")["estimate"]
    np.testing.assert_allclose(got.loc[blup.index], blup, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(rnd["conditional_sd"], np.sqrt(su2 * s2 / (n * su2 + s2)), rtol=1e-4)
    # and the fitted values are the fixed part plus each person's effect
    np.testing.assert_allclose(res["fitted"], fixed_part + d["participant"].map(got), atol=1e-6)
