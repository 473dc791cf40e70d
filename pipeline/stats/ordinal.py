"""Cumulative-link (logit) mixed models of the ordinal ratings (adaptive Gauss-Hermite quadrature).

The ratings are on an ordinal category scale, 1 to 5 in half steps with the
contract's N- and N+ beyond its ends (0.5, 1, 1.5, ..., 5, 5.5;
``docs/formats/rating-sheets.md``). The linear mixed models of
:mod:`pipeline.stats.mixed` treat them as interval data; the models here only use their order (Agresti 2010, *Analysis
of Ordinal Categorical Data*, 2nd ed., ch. 3 and 10).

Model
-----
For observation j of participant (group) i with fixed-effect row x_j and
random-effect row z_j, among the K categories that occur (codes 0..K-1, in
increasing rating),

    P(Y_j <= k | b_i) = F(theta_k - x_j' beta - z_j' b_i),   k = 0..K-2,
    b_i ~ N(0, Sigma),

with F the logistic CDF, F(t) = 1 / (1 + exp(-t)). This is the sign
convention of R's ``ordinal::clm`` / ``clmm`` (Christensen 2022, package
*ordinal*) and of statsmodels ``OrderedModel``: *thresholds minus linear
predictor*, so a positive ``beta`` moves the ratings **up** the scale, and
``beta`` is a log cumulative odds ratio: exp(beta) is the factor on the
odds of a rating above any cut point per unit of x. There is no intercept in
X (it is absorbed by the thresholds). Only the categories that occur are
modelled (as clmm does with the levels of a factor); :attr:`ClmmFit.categories`
records which rating values they are, and threshold k is the cut between
categories k and k+1 (labelled ``"1|1.5"`` etc. in the tables).

- **Random intercept** (``Z`` None or one column): b_i = sigma u_i,
  u_i ~ N(0, 1). The marginal likelihood of each group,
  L_i = int prod_j P(y_j | sigma u) phi(u) du, is computed by **adaptive
  Gauss-Hermite quadrature** with ``n_quad`` nodes (Pinheiro and Bates 1995,
  *J. Comput. Graph. Stat.* 4, 12-35; clmm's ``nAGQ``): the nodes are centred
  at the group's conditional mode u_hat_i and scaled by its curvature
  s_i = (-h_i''(u_hat_i))^(-1/2) of h_i(u) = sum_j log P(y_j | sigma u) - u^2/2:
  L_i ~ s_i sum_q omega_q exp(h_i(u_hat_i + sqrt(2) s_i x_q)), omega_q = w_q exp(x_q^2) / sqrt(pi),
  with (x_q, w_q) the Gauss-Hermite nodes and weights (see :func:`_agq1`).
  ``n_quad = 1`` is the Laplace approximation, L_i ~ s_i exp(h_i(u_hat_i)).
- **Random intercept and slope** (``Z`` two columns, typically ``[1, x]``):
  b_i = L u_i, u_i ~ N(0, I_2), with L lower triangular parameterised by
  log-Cholesky (log L11, L21, log L22); the marginal likelihood uses the
  **Laplace** approximation only (as clmm, which allows ``nAGQ > 1`` only
  for a single scalar random effect); :attr:`ClmmFit.n_quad` is then 1.

Estimation
----------
Maximum (approximate marginal) likelihood. The thresholds are optimised as
(theta_0, log(theta_1 - theta_0), ...) so they stay increasing; the random
effect as log sigma (or log-Cholesky). The objective's gradient is analytic:
it includes the dependence of the quadrature's centre u_hat_i and scale s_i on
the parameters (implicit-function theorem, third derivatives of the
per-observation log-probability), so it is the exact gradient of the AGQ (or
Laplace) approximation that is maximised. scipy L-BFGS-B from the fixed-effects
fit (:func:`fit_clm`, the ``sigma = 0`` special case, itself started at the
logits of the cumulative proportions; thresholds and beta scaled by
sqrt(1 + 3 sigma0^2 / pi^2) for the start sigma0 = 1, the usual marginal-to-
conditional attenuation), then Newton polish
steps with the observed information. Standard errors: the inverse of the
observed information, the Hessian of the negative log-likelihood by central
finite differences of the analytic gradient, in the **natural
parameterisation** (the thresholds themselves, beta, log sigma); the SE of
sigma is sigma * SE(log sigma) (delta method). On the boundary (a random-effect
variance that is numerically zero, :data:`BOUNDARY_REL_TOL` of the logistic
residual variance pi^2/3) the random-effect rows are dropped from the
information, ``random_sd_se`` is NaN, and the thresholds' and beta's SEs are
those of the model with that variance fixed at its estimate.

Numerics: log P(Y = k) = log F(theta_k - eta) + log(1 - F(theta_{k-1} - eta))
+ log(1 - exp(-(theta_k - theta_{k-1}))), an exact identity computed with
``logaddexp`` and ``expm1`` (no cancellation when both cumulative
probabilities are close to 1 or 0); the derivatives use ratios of the same
terms. The per-group work is vectorised over groups and quadrature nodes.

Tables (:func:`ordinal_models`)
-------------------------------
Per mode and frequency, ``rating ~ log10_accel`` with a random participant
intercept (AGQ) and, where the data support it, a random slope: both are
fitted and the slope model is kept only when its slope SD is not on the
boundary and the likelihood-ratio test against the intercept model (both by
Laplace, the same approximation, 50:50 chi2(1):chi2(2) mixture p-value;
Self and Liang 1987) is below :data:`LRT_ALPHA`; ``re_structure`` says which
and why. Pooled per mode: thresholds, sum-coded frequency location shifts
(``frequency[S.f]``: frequency f's departure from the mean over frequencies on
the latent scale; the last frequency's is minus their sum), a common slope on
``log10_accel`` and a random participant intercept; frequencies with fewer
than :data:`~pipeline.stats.mixed.MIN_LEVELS` magnitude levels are left out
(as :mod:`pipeline.stats.mixed` does). ``log10_accel`` is centred exactly as
the linear models centre it (:func:`pipeline.stats.mixed.prepare`), so the
thresholds are cut points on the latent scale at acceleration
``10**log10_accel_centre`` m/s^2 and the slope is in logits per decade of
seat acceleration.

References: Agresti (2010); Christensen R.H.B. (2022) ordinal: regression
models for ordinal data, R package (``clmm``, ``clm``); Pinheiro and Bates
(1995) for adaptive Gauss-Hermite quadrature; Self and Liang (1987) for the
boundary LRT.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize
from scipy import stats as sps
from scipy.special import expit, logsumexp
from threadpoolctl import threadpool_limits

from pipeline.io.ratings import RATING_VALUES
from pipeline.stats.curves import ACCEL
from pipeline.stats.mixed import (BOUNDARY_REL_TOL, MIN_LEVELS, SLOPE, design_problem, fit_all, frame,
                                  SERIAL_BELOW, lrt_mixture_p, model_tasks, prepare,
                                  without_flat_frequencies)

SCALE = RATING_VALUES  # the rating scale: 0.5, 1, 1.5, ..., 5.5 (the rating-sheet contract)
LRT_ALPHA = 0.05
LOGISTIC_VAR = np.pi ** 2 / 3  # variance of the standard logistic latent error
LOG_SD_BOUNDS = (np.log(1e-4), np.log(50.0))  # bounds of log sigma (and log L11, log L22) in the optimiser
MAXITER = 500
MAX_SE = 100.0  # logits: a larger standard error means a flat likelihood (separation), reported as not converged

FIXED_COLUMNS = ["mode", "scope", "frequency_hz", "term", "estimate", "std_error", "ci_low", "ci_high", "p_value"]
THRESHOLD_COLUMNS = ["mode", "scope", "frequency_hz", "threshold", "estimate", "std_error"]
FITS_COLUMNS = [
    "mode", "scope", "frequency_hz", "status", "reason", "n_obs", "n_groups", "n_categories", "categories",
    "log_likelihood", "aic", "converged", "n_quad", "re_structure", "random_sd", "log10_accel_centre",
    "optimiser", "n_iter",
    # beyond the brief's list: the boundary flag, the random slope and the slope LRT
    "boundary", "random_slope_sd", "random_correlation", "lrt_stat", "lrt_p",
]


# ---------------------------------------------------------------------------------------------------------------
# per-observation log-probabilities and their derivatives


def _log1mexp(d):
    """log(1 - exp(-d)) for d > 0 (0 at d = inf), stable for small and large d."""
    d = np.asarray(d, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(d > np.log(2.0), np.log1p(-np.exp(-d)), np.log(-np.expm1(-d)))


def _obs_terms(up, lo, l1m, m, order: int) -> dict:
    # an optimiser's trial step far out can make m infinite: the objective is then NaN (rejected by
    # the line search), which is no warning for the console
    with np.errstate(invalid="ignore", over="ignore"):
        return _obs_terms_unguarded(up, lo, l1m, m, order)


def _obs_terms_unguarded(up, lo, l1m, m, order: int) -> dict:
    """log P(Y = k) and derivatives for upper/lower thresholds ``up``/``lo`` (+-inf at the ends).

    With A = up - m, C = lo - m and p = F(A) - F(C) = F(A) S(C) (1 - e^{-(A-C)})
    (S = 1 - F), ``l1m`` = log(1 - e^{-(up-lo)}). Returns ``l`` (log p) and, up to
    ``order``, derivatives with respect to A (``A``, ``AA``, ``AAA``...), C, and
    the linear predictor m (``m``, ``mm``, ``mmm``) and the mixed ones needed by
    the gradients: ``mA`` = d l_m / d up, ``mC``, ``mmA`` = d l_mm / d up, ``mmC``.
    """
    A = up - m
    C = lo - m
    out = {"l": -np.logaddexp(0.0, -A) - np.logaddexp(0.0, C) + l1m}
    if order < 1:
        return out
    with np.errstate(invalid="ignore", over="ignore"):
        qA = np.exp(-np.logaddexp(0.0, A) + np.logaddexp(0.0, C) - l1m)     # f(A) / p
        qC = -np.exp(-np.logaddexp(0.0, -C) + np.logaddexp(0.0, -A) - l1m)  # -f(C) / p
    qA = np.where(np.isfinite(A), qA, 0.0) if np.ndim(qA) else qA
    qC = np.where(np.isfinite(C), qC, 0.0) if np.ndim(qC) else qC
    out.update(A=qA, C=qC, m=-(qA + qC))
    if order < 2:
        return out
    FA, FC = expit(A), expit(C)
    qAA, qCC = qA * (1 - 2 * FA), qC * (1 - 2 * FC)
    lAA, lCC, lAC = qAA - qA ** 2, qCC - qC ** 2, -qA * qC
    out.update(AA=lAA, CC=lCC, AC=lAC, mm=lAA + 2 * lAC + lCC, mA=-(lAA + lAC), mC=-(lAC + lCC))
    if order < 3:
        return out
    qAAA, qCCC = qA * (1 - 6 * FA + 6 * FA ** 2), qC * (1 - 6 * FC + 6 * FC ** 2)
    lAAA = qAAA - 3 * qAA * qA + 2 * qA ** 3
    lCCC = qCCC - 3 * qCC * qC + 2 * qC ** 3
    lAAC = -qAA * qC + 2 * qA ** 2 * qC
    lACC = -qCC * qA + 2 * qA * qC ** 2
    out.update(mmm=-(lAAA + 3 * lAAC + 3 * lACC + lCCC), mmA=lAAA + 2 * lAAC + lACC, mmC=lAAC + 2 * lACC + lCCC)
    return out


# ---------------------------------------------------------------------------------------------------------------
# data layout and parameterisation


@dataclass
class _Data:
    y: np.ndarray          # category codes 0..K-1, sorted by group
    X: np.ndarray          # (n, p)
    Z: np.ndarray          # (n, q)
    g: np.ndarray          # group index 0..G-1 per row (sorted)
    starts: np.ndarray     # first row of each group
    G: int
    K: int
    order: np.ndarray      # rows of the caller's arrays in this layout

    def sum_groups(self, a):
        """Sum over the rows of each group (axis 0)."""
        return np.add.reduceat(a, self.starts, axis=0)


def _layout(y, X, groups, Z) -> tuple[_Data, np.ndarray]:
    y = np.asarray(y)
    n = len(y)
    X = np.zeros((n, 0)) if X is None else np.asarray(X, dtype=float).reshape(n, -1)
    Z = np.ones((n, 1)) if Z is None else np.asarray(Z, dtype=float).reshape(n, -1)
    labels, g = np.unique(np.asarray(groups).astype(str), return_inverse=True)
    order = np.argsort(g, kind="stable")
    g = g[order]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    yy = np.asarray(y[order], dtype=int)
    K = int(yy.max()) + 1 if n else 0
    return _Data(yy, X[order], Z[order], g, starts, len(labels), K, order), labels


def _thresholds_from(alpha):
    """theta_0 = alpha_0, theta_k = theta_{k-1} + exp(alpha_k)."""
    return np.cumsum(np.r_[alpha[:1], np.exp(alpha[1:])])


def _alpha_from(theta):
    return np.r_[theta[:1], np.log(np.diff(theta))]


def _chain_alpha(theta, alpha, grad_theta):
    """d/d alpha from d/d theta (reverse cumulative sums; d theta_k / d alpha_j = e^{alpha_j}, j >= 1, k >= j)."""
    rev = np.cumsum(grad_theta[::-1])[::-1]
    return np.r_[rev[:1], rev[1:] * np.exp(alpha[1:])]


def _cuts(theta, y):
    ext = np.r_[-np.inf, theta, np.inf]
    up, lo = ext[y + 1], ext[y]
    with np.errstate(invalid="ignore"):
        l1m = _log1mexp(up - lo)
    return up, lo, l1m


def _scatter_theta(y, K, gup, glo):
    """Sum per-row derivatives with respect to the row's upper and lower thresholds into d/d theta (K-1)."""
    gt = np.bincount(y, weights=gup, minlength=K + 1)[:K - 1]     # upper threshold of row is theta_y
    gt += np.bincount(y, weights=glo, minlength=K + 1)[1:K]       # lower threshold is theta_{y-1}
    return gt


# ---------------------------------------------------------------------------------------------------------------
# the objectives: log-likelihood and its gradient in natural (theta, beta) and log-scale random-effect parameters


def _loglik_fixed(theta, beta, d: _Data, grad: bool = True):
    up, lo, l1m = _cuts(theta, d.y)
    eta = d.X @ beta
    t = _obs_terms(up, lo, l1m, eta, 1 if grad else 0)
    ll = float(np.sum(t["l"]))
    if not grad:
        return ll, None
    return ll, np.r_[_scatter_theta(d.y, d.K, t["A"], t["C"]), d.X.T @ t["m"]]


def _newton_modes(terms_at, grad_hess, solve, u, G):
    """Damped Newton for the conditional modes of every group at once.

    ``terms_at(u)`` gives the per-row terms (order 2) and h(u) per group; ``grad_hess(u, t)`` the gradient
    and negative Hessian of h; ``solve(H, g)`` the step. The integrand is strictly log-concave (H >= I), so
    Newton converges; a step that lowers h is halved for that group. Stops once every step is below 1e-7
    (after taking it: the error is then ~1e-14 by quadratic convergence).
    """
    t, hu = terms_at(u)
    for _ in range(100):
        step = solve(*grad_hess(u, t))
        big = np.max(np.abs(step)) if step.size else 0.0
        if big < 1e-7:
            return u + step
        lam = np.ones(G)
        for _ in range(40):
            new = u + (lam[:, None] * step if step.ndim == 2 else lam * step)
            tn, hn = terms_at(new)
            bad = hn < hu - 1e-12 * (1 + np.abs(hu))
            if not bad.any():
                break
            lam = np.where(bad, lam / 2, lam)
        u, t, hu = new, tn, hn
    return u


def _modes_1d(up, lo, l1m, eta, z, sigma, d: _Data, u0):
    """Conditional modes of u per group (scalar random effect)."""
    u = np.zeros(d.G) if u0 is None else u0.copy()

    def terms_at(u):
        t = _obs_terms(up, lo, l1m, eta + sigma * z * u[d.g], 2)
        return t, d.sum_groups(t["l"]) - 0.5 * u ** 2

    def grad_hess(u, t):
        return sigma * d.sum_groups(z * t["m"]) - u, 1.0 - sigma ** 2 * d.sum_groups(z ** 2 * t["mm"])

    return _newton_modes(terms_at, grad_hess, lambda gu, H: gu / H, u, d.G)


def _agq1(theta, beta, rho, d: _Data, nodes, weights, cache: dict):
    """AGQ log-likelihood and gradient (theta, beta, log sigma), scalar random effect b_i = sigma u_i on z.

    L_i = s_i sum_q omega_q exp(h_i(u_hat_i + s_i t_q)), h_i(u) = sum_j log P(y_j | sigma z_j u) - u^2/2,
    t_q = sqrt(2) x_q, omega_q = w_q exp(x_q^2) / sqrt(pi) (Gauss-Hermite nodes x_q, weights w_q),
    s_i = (-h_i''(u_hat_i))^(-1/2). The gradient is the total derivative (u_hat and s move with the
    parameters).
    """
    sigma = float(np.exp(rho))
    z = d.Z[:, 0]
    up, lo, l1m = _cuts(theta, d.y)
    eta = d.X @ beta
    u = _modes_1d(up, lo, l1m, eta, z, sigma, d, cache.get("u"))
    cache["u"] = u
    m = eta + sigma * z * u[d.g]
    t3 = _obs_terms(up, lo, l1m, m, 3)
    H = 1.0 - sigma ** 2 * d.sum_groups(z ** 2 * t3["mm"])
    s = H ** -0.5
    g3 = sigma ** 3 * d.sum_groups(z ** 3 * t3["mmm"])
    tq = np.sqrt(2.0) * nodes
    v = u[:, None] + s[:, None] * tq[None, :]                         # (G, Q)
    zc = z[:, None]
    tn = _obs_terms(up[:, None], lo[:, None], l1m[:, None], eta[:, None] + sigma * zc * v[d.g], 1)
    hq = d.sum_groups(tn["l"]) - 0.5 * v ** 2
    lw = np.log(weights) + nodes ** 2 - 0.5 * np.log(np.pi)
    a = hq + lw[None, :]
    lse = logsumexp(a, axis=1)
    ll = float(np.sum(np.log(s) + lse))
    pi = np.exp(a - lse[:, None])                                      # (G, Q)
    guq = sigma * d.sum_groups(zc * tn["m"]) - v
    c = np.sum(pi * guq, axis=1)
    dd = np.sum(pi * guq * tq[None, :], axis=1)
    kappa = 0.5 / H + 0.5 * s ** 3 * dd
    nu = (c + kappa * g3) / H
    pio = pi[d.g]
    nu_o, ka_o = nu[d.g], kappa[d.g]
    w_m = np.sum(pio * tn["m"], axis=1) + nu_o * sigma * z * t3["mm"] + ka_o * sigma ** 2 * z ** 2 * t3["mmm"]
    g_beta = d.X.T @ w_m
    gup = np.sum(pio * tn["A"], axis=1) + nu_o * sigma * z * t3["mA"] + ka_o * sigma ** 2 * z ** 2 * t3["mmA"]
    glo = np.sum(pio * tn["C"], axis=1) + nu_o * sigma * z * t3["mC"] + ka_o * sigma ** 2 * z ** 2 * t3["mmC"]
    g_theta = _scatter_theta(d.y, d.K, gup, glo)
    uo = u[d.g]
    g_rho = (np.sum(sigma * z * np.sum(pio * tn["m"] * v[d.g], axis=1))
             + np.sum(nu_o * (sigma * z * t3["m"] + sigma ** 2 * uo * z ** 2 * t3["mm"]))
             + np.sum(ka_o * (2 * sigma ** 2 * z ** 2 * t3["mm"] + sigma ** 3 * uo * z ** 3 * t3["mmm"])))
    return ll, np.r_[g_theta, g_beta, g_rho]


def _chol(lpar):
    return np.array([[np.exp(lpar[0]), 0.0], [lpar[1], np.exp(lpar[2])]])


def _modes_2d(up, lo, l1m, eta, W, d: _Data, u0):
    """Conditional modes of u per group (two correlated random effects, b = L u)."""
    u = np.zeros((d.G, 2)) if u0 is None else u0.copy()
    WW = W[:, :, None] * W[:, None, :]

    def terms_at(u):
        t = _obs_terms(up, lo, l1m, eta + np.sum(W * u[d.g], axis=1), 2)
        return t, d.sum_groups(t["l"]) - 0.5 * np.sum(u ** 2, axis=1)

    def grad_hess(u, t):
        gu = d.sum_groups(t["m"][:, None] * W) - u
        return gu, np.eye(2)[None] - d.sum_groups(t["mm"][:, None, None] * WW)

    return _newton_modes(terms_at, grad_hess, lambda gu, H: np.linalg.solve(H, gu[:, :, None])[:, :, 0], u, d.G)


def _laplace2(theta, beta, lpar, d: _Data, cache: dict):
    """Laplace log-likelihood and gradient (theta, beta, log-Cholesky) for b_i = L u_i, u_i ~ N(0, I_2).

    log L_i = h_i(u_hat_i) - 1/2 log det H_i, H_i = -h_i''(u_hat_i); the gradient is the total derivative.
    """
    L = _chol(lpar)
    W = d.Z @ L                                                        # w_j = L' z_j (rows)
    up, lo, l1m = _cuts(theta, d.y)
    eta = d.X @ beta
    u = _modes_2d(up, lo, l1m, eta, W, d, cache.get("u2"))
    cache["u2"] = u
    uo = u[d.g]
    t = _obs_terms(up, lo, l1m, eta + np.sum(W * uo, axis=1), 3)
    WW = W[:, :, None] * W[:, None, :]
    Hm = np.eye(2)[None] - d.sum_groups(t["mm"][:, None, None] * WW)
    det = Hm[:, 0, 0] * Hm[:, 1, 1] - Hm[:, 0, 1] * Hm[:, 1, 0]
    Hi = np.stack([np.stack([Hm[:, 1, 1], -Hm[:, 0, 1]], -1),
                   np.stack([-Hm[:, 1, 0], Hm[:, 0, 0]], -1)], 1) / det[:, None, None]
    ll = float(np.sum(d.sum_groups(t["l"]) - 0.5 * np.sum(u ** 2, axis=1) - 0.5 * np.log(det)))
    HiW = np.einsum("jab,jb->ja", Hi[d.g], W)                          # H^-1 w_j
    h = np.sum(W * HiW, axis=1)
    gamma = 0.5 * d.sum_groups((t["mmm"] * h)[:, None] * W)
    nu = np.einsum("gab,gb->ga", Hi, gamma)
    nw = np.sum(nu[d.g] * W, axis=1)
    omega = t["m"] + t["mm"] * nw + 0.5 * t["mmm"] * h
    g_beta = d.X.T @ omega
    gup = t["A"] + nw * t["mA"] + 0.5 * h * t["mmA"]
    glo = t["C"] + nw * t["mC"] + 0.5 * h * t["mmC"]
    g_theta = _scatter_theta(d.y, d.K, gup, glo)
    gL = {}
    for a, b in ((0, 0), (1, 0), (1, 1)):
        gL[a, b] = float(np.sum(d.Z[:, a] * (uo[:, b] * omega + nu[d.g, b] * t["m"] + t["mm"] * HiW[:, b])))
    g_l = np.array([L[0, 0] * gL[0, 0], gL[1, 0], L[1, 1] * gL[1, 1]])
    return ll, np.r_[g_theta, g_beta, g_l]


# ---------------------------------------------------------------------------------------------------------------
# fitting


@dataclass
class ClmmFit:
    """A cumulative-logit (mixed) model fit; see the module notes for the model and sign convention.

    ``thresholds`` theta_k (K-1, increasing; latent logit scale), ``beta`` (log cumulative odds ratios per
    unit of the X columns), ``random_sd`` (SD of the random intercept, logits; 0.0 for :func:`fit_clm`),
    ``random_slope_sd`` and ``random_correlation`` (NaN without a random slope), their standard errors
    from the observed information, ``vcov`` the covariance of (thresholds, beta, random-effect parameters on
    the log scale: log sigma, or log L11, L21, log L22) in that order (``param_names``), ``log_likelihood``
    (the AGQ/Laplace approximation of the maximised marginal log-likelihood; exact for ``fit_clm``),
    ``aic`` = -2 log-likelihood + 2 (number of parameters), ``modes`` the conditional modes of the random
    effects b_i per group (``group_labels``).
    """
    thresholds: np.ndarray
    threshold_se: np.ndarray
    beta: np.ndarray
    beta_se: np.ndarray
    names: list[str]
    categories: list
    random_sd: float
    random_sd_se: float
    log_likelihood: float
    aic: float
    n_quad: int
    converged: bool
    message: str
    n_iter: int
    boundary: bool
    n_obs: int
    n_groups: int
    random_slope_sd: float = np.nan
    random_correlation: float = np.nan
    vcov: np.ndarray | None = None
    param_names: list[str] = field(default_factory=list)
    modes: np.ndarray | None = None
    group_labels: np.ndarray | None = None
    optimiser: str = "L-BFGS-B"

    @property
    def threshold_labels(self) -> list[str]:
        """``"1|1.5"`` style labels: the cut between consecutive categories."""
        return [f"{_fmt(a)}|{_fmt(b)}" for a, b in zip(self.categories[:-1], self.categories[1:])]


def _fmt(v) -> str:
    try:
        return f"{float(v):g}"
    except (TypeError, ValueError):
        return str(v)


def _start_thresholds(y, K):
    """Logits of the cumulative proportions (with 0.5 added to each category count), increasing."""
    counts = np.bincount(y, minlength=K).astype(float) + 0.5
    cum = np.cumsum(counts)[:-1] / counts.sum()
    th = np.log(cum / (1 - cum))
    return np.maximum.accumulate(th + np.arange(K - 1) * 1e-3)


def _fd_hessian(grad_fn, x, rel: float = 1e-5):
    """Central finite differences of an analytic gradient, symmetrised."""
    P = len(x)
    Hs = np.empty((P, P))
    for k in range(P):
        h = rel * max(1.0, abs(x[k]))
        e = np.zeros(P)
        e[k] = h
        Hs[:, k] = (grad_fn(x + e) - grad_fn(x - e)) / (2 * h)
    return 0.5 * (Hs + Hs.T)


def _cov_from(H_negll, keep):
    """Inverse of the observed information restricted to ``keep`` (NaN elsewhere); None if not PD."""
    P = len(H_negll)
    cov = np.full((P, P), np.nan)
    idx = np.flatnonzero(keep)
    sub = H_negll[np.ix_(idx, idx)]
    try:
        np.linalg.cholesky(sub)
    except np.linalg.LinAlgError:
        return cov, False
    cov[np.ix_(idx, idx)] = np.linalg.inv(sub)
    return cov, True


def _one_blas_thread(func):
    """Run ``func`` with BLAS limited to one thread: L-BFGS-B's small BLAS calls otherwise wake a thread
    pool at every iteration (~3 ms each on this machine, more than the objective itself)."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with threadpool_limits(1, user_api="blas"):
            return func(*args, **kwargs)
    return wrapper


def _check_inputs(y, X, groups, Z, categories):
    y = np.asarray(y)
    if y.ndim != 1 or len(y) == 0:
        raise ValueError("y must be a non-empty 1-D array of category codes")
    if not np.all(np.equal(np.mod(y, 1), 0)) or y.min() < 0:
        raise ValueError("y must hold integer category codes 0..K-1")
    y = y.astype(int)
    K = int(y.max()) + 1
    present = np.unique(y)
    if len(present) != K:
        raise ValueError(f"category codes must be 0..K-1 with every code observed; got {present.tolist()}")
    if K < 2:
        raise ValueError("at least two categories are needed")
    if categories is None:
        categories = list(range(K))
    if len(categories) != K:
        raise ValueError(f"{len(categories)} category values for {K} codes")
    if len(groups) != len(y) or (X is not None and len(X) != len(y)) or (Z is not None and len(Z) != len(y)):
        raise ValueError("y, X, groups and Z must have the same number of rows")
    return y, list(categories)


@_one_blas_thread
def fit_clm(y, X, *, categories=None, names=None, maxiter: int = MAXITER) -> ClmmFit:
    """Fixed-effects cumulative logit model P(Y <= k) = F(theta_k - x'beta) by maximum likelihood.

    The ``sigma = 0`` special case of :func:`fit_clmm` (R ``ordinal::clm(link = "logit")``; statsmodels
    ``OrderedModel(distr="logit")``, whose own parameters are (beta, theta_0, log increments)). ``y``:
    integer codes 0..K-1 (every one observed); ``X``: (n, p) without a constant (or None).
    """
    y, categories = _check_inputs(y, X, np.zeros(len(np.asarray(y))), None, categories)
    d, _ = _layout(y, X, np.zeros(len(y)), None)
    p = d.X.shape[1]
    names = list(names) if names is not None else [f"x{i}" for i in range(p)]
    nt = d.K - 1

    def split(x):
        return x[:nt], x[nt:]

    def negll(x):
        a, b = split(x)
        th = _thresholds_from(a)
        ll, gr = _loglik_fixed(th, b, d)
        return -ll, -np.r_[_chain_alpha(th, a, gr[:nt]), gr[nt:]]

    x0 = np.r_[_alpha_from(_start_thresholds(d.y, d.K)), np.zeros(p)]
    res = optimize.minimize(negll, x0, jac=True, method="L-BFGS-B",
                            options={"maxiter": maxiter, "ftol": 1e-15, "gtol": 1e-9})
    a, b = split(res.x)
    nat = np.r_[_thresholds_from(a), b]

    def grad_nat(xn):
        return -_loglik_fixed(xn[:nt], xn[nt:], d)[1]

    nat, Hn, ll = _polish(nat, lambda xn: _loglik_fixed(xn[:nt], xn[nt:], d, grad=False)[0], grad_nat, nt)
    cov, pd_ok = _cov_from(Hn, np.ones(len(nat), bool))
    se = np.sqrt(np.diag(cov))
    gmax = float(np.max(np.abs(grad_nat(nat)))) if len(nat) else 0.0
    ok, message = _judge(bool(res.success or gmax < 1e-4) and pd_ok, str(res.message), se, pd_ok)
    return ClmmFit(
        thresholds=nat[:nt], threshold_se=se[:nt], beta=nat[nt:], beta_se=se[nt:], names=names,
        categories=categories, random_sd=0.0, random_sd_se=np.nan, log_likelihood=ll,
        aic=-2 * ll + 2 * len(nat), n_quad=0, converged=ok, message=message, n_iter=int(res.nit), boundary=False,
        n_obs=len(y), n_groups=1,
        vcov=cov, param_names=[f"theta{k}" for k in range(nt)] + names)


def _judge(converged: bool, message: str, se: np.ndarray, pd_ok: bool) -> tuple[bool, str]:
    """Convergence as reported: the optimiser's, and an information matrix that is positive definite with
    every standard error below :data:`MAX_SE` (else the likelihood is flat in some direction: separation)."""
    if not pd_ok:
        return False, message + "; observed information not positive definite"
    if not np.all(np.isfinite(se)) or np.any(se > MAX_SE):
        return False, message + f"; standard error above {MAX_SE:g}: likelihood flat (separation of the categories?)"
    return converged, message


def _polish(nat, ll_fn, grad_nat, nt, steps: int = 4):
    """Newton steps on the natural parameters with one FD Hessian; kept while the log-likelihood rises.

    Returns (parameters, Hessian of the negative log-likelihood, log-likelihood). The Hessian is
    recomputed at the end only if the steps moved the parameters by more than 1e-4 (relative).
    """
    ll = ll_fn(nat)
    Hn = _fd_hessian(grad_nat, nat)
    x0 = nat.copy()
    for _ in range(steps):
        g = grad_nat(nat)
        if np.max(np.abs(g)) < 1e-9:
            break
        try:
            step = np.linalg.solve(Hn, g)
        except np.linalg.LinAlgError:
            break
        new = nat - step
        if nt > 1 and np.any(np.diff(new[:nt]) <= 0):
            break
        ll_new = ll_fn(new)
        if not np.isfinite(ll_new) or ll_new < ll - 1e-10:
            break
        nat, ll = new, ll_new
    if np.max(np.abs(nat - x0) / np.maximum(1.0, np.abs(x0))) > 1e-4:
        Hn = _fd_hessian(grad_nat, nat)
    return nat, Hn, ll


@_one_blas_thread
def fit_clmm(y, X, groups, *, Z=None, n_quad: int = 10, categories=None, names=None, maxiter: int = MAXITER,
             start: ClmmFit | None = None) -> ClmmFit:
    """Cumulative logit mixed model P(Y <= k | b) = F(theta_k - x'beta - z'b), b ~ N(0, Sigma) per group.

    ``y``: integer codes 0..K-1 of the categories that occur (every code observed), ``categories`` their
    rating values (recorded; default the codes); ``X``: (n, p) fixed-effect design without a constant;
    ``groups``: group label per row (participant); ``Z``: None (random intercept), an (n, 1) column
    (scalar random effect on it), or (n, 2) ``[1, x]`` (correlated random intercept and slope, log-Cholesky,
    Laplace approximation whatever ``n_quad`` says). ``n_quad``: adaptive Gauss-Hermite nodes per group
    for a scalar random effect (1 = Laplace; clmm's ``nAGQ``). ``start``: a fit to start from (thresholds
    and beta; e.g. the intercept model for the slope model). Raises ValueError on malformed input only;
    a failed optimisation is reported (``converged = False``, ``message``).
    """
    y, categories = _check_inputs(y, X, groups, Z, categories)
    d, labels = _layout(y, X, groups, Z)
    q = d.Z.shape[1]
    if q not in (1, 2):
        raise ValueError(f"Z must have 1 or 2 columns, got {q}")
    if n_quad < 1:
        raise ValueError("n_quad must be at least 1")
    p, nt = d.X.shape[1], d.K - 1
    names = list(names) if names is not None else [f"x{i}" for i in range(p)]
    n_quad = int(n_quad) if q == 1 else 1
    nodes, weights = np.polynomial.hermite.hermgauss(n_quad)
    cache: dict = {}
    nre = 1 if q == 1 else 3

    def loglik(th, b, r):
        if q == 1:
            return _agq1(th, b, r[0], d, nodes, weights, cache)
        return _laplace2(th, b, r, d, cache)

    def negll(x):
        a, b, r = x[:nt], x[nt:nt + p], x[nt + p:]
        th = _thresholds_from(a)
        ll, gr = loglik(th, b, r)
        if not np.isfinite(ll):
            return np.inf, np.zeros_like(x)
        return -ll, -np.r_[_chain_alpha(th, a, gr[:nt]), gr[nt:]]

    if start is None:
        start = fit_clm(y, X, categories=categories, names=names)
    sd0 = 1.0
    shrink = np.sqrt(1 + sd0 ** 2 * 3 / np.pi ** 2)  # marginal -> conditional scale of the latent effects
    th0 = np.asarray(start.thresholds) * (shrink if start.random_sd == 0 else 1.0)
    b0 = np.asarray(start.beta) * (shrink if start.random_sd == 0 else 1.0)
    if q == 1:
        r0 = np.array([np.log(start.random_sd if start.random_sd > 0 else sd0)])
        bounds_re = [LOG_SD_BOUNDS]
    else:
        sd_int = start.random_sd if start.random_sd > 0 else sd0
        zs = d.Z[:, 1]
        r0 = np.array([np.log(sd_int), 0.0, np.log(0.5 / max(np.std(zs), 1e-3))])
        bounds_re = [LOG_SD_BOUNDS, (-50.0, 50.0), LOG_SD_BOUNDS]
    x0 = np.r_[_alpha_from(th0), b0, r0]
    bounds = [(None, None)] + [(-30.0, 10.0)] * (nt - 1) + [(None, None)] * p + bounds_re
    try:
        res = optimize.minimize(negll, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                                options={"maxiter": maxiter, "ftol": 1e-14, "gtol": 1e-7, "maxls": 50})
    except (FloatingPointError, np.linalg.LinAlgError, ValueError) as err:
        raise RuntimeError(f"optimisation failed: {type(err).__name__}: {err}") from err
    xa = res.x
    th, b, r = _thresholds_from(xa[:nt]), xa[nt:nt + p], xa[nt + p:]
    nat = np.r_[th, b, r]

    def grad_nat(xn):
        return -loglik(xn[:nt], xn[nt:nt + p], xn[nt + p:])[1]

    def ll_nat(xn):
        return loglik(xn[:nt], xn[nt:nt + p], xn[nt + p:])[0]

    if q == 1:
        sds = np.array([np.exp(r[0])])
        ms = np.array([np.mean(d.Z[:, 0] ** 2)])
    else:
        Lm = _chol(r)
        S = Lm @ Lm.T
        sds = np.sqrt(np.diag(S))
        ms = np.mean(d.Z ** 2, axis=0)
    boundary_c = sds ** 2 * ms < BOUNDARY_REL_TOL * LOGISTIC_VAR
    at_lower = np.array([r[0] <= LOG_SD_BOUNDS[0] + 1e-6] + ([r[2] <= LOG_SD_BOUNDS[0] + 1e-6] if q == 2 else []))
    singular = False
    if q == 2 and not boundary_c.any():
        singular = abs(S[0, 1] / (sds[0] * sds[1])) >= 1 - BOUNDARY_REL_TOL
    boundary = bool(boundary_c.any() or at_lower.any() or singular)

    keep = np.ones(len(nat), bool)
    if boundary:
        keep[nt + p:] = False  # the random-effect parameters are not identified there: condition on them
        ll = ll_nat(nat)
        Hn = _fd_hessian(grad_nat, nat)
    else:
        nat, Hn, ll = _polish(nat, ll_nat, grad_nat, nt)
        r = nat[nt + p:]
    cov, pd_ok = _cov_from(Hn, keep)
    se = np.sqrt(np.where(np.diag(cov) >= 0, np.diag(cov), np.nan))
    g_final = grad_nat(nat)
    gmax = float(np.max(np.abs(np.where(keep, g_final, 0.0))))
    converged, message = _judge(bool((res.success or gmax < 1e-3) and pd_ok and np.isfinite(ll)), str(res.message),
                                se[keep], pd_ok)
    if q == 1:
        sd, sd_se = float(np.exp(r[0])), float(np.exp(r[0]) * se[nt + p]) if not boundary else np.nan
        slope_sd, corr = np.nan, np.nan
    else:
        Lm = _chol(r)
        S = Lm @ Lm.T
        sd, sd_se = float(np.sqrt(S[0, 0])), (float(np.sqrt(S[0, 0]) * se[nt + p]) if not boundary else np.nan)
        slope_sd = float(np.sqrt(S[1, 1]))
        corr = float(S[0, 1] / np.sqrt(S[0, 0] * S[1, 1])) if S[1, 1] > 0 else np.nan
    modes = cache.get("u" if q == 1 else "u2")
    if modes is not None:
        modes = modes * np.exp(r[0]) if q == 1 else modes @ _chol(r).T
    k_par = nt + p + nre
    re_names = ["log_sd"] if q == 1 else ["log_L11", "L21", "log_L22"]
    return ClmmFit(
        thresholds=nat[:nt], threshold_se=se[:nt], beta=nat[nt:nt + p], beta_se=se[nt:nt + p], names=names,
        categories=categories, random_sd=sd, random_sd_se=sd_se, log_likelihood=float(ll),
        aic=float(-2 * ll + 2 * k_par), n_quad=n_quad, converged=converged, message=message,
        n_iter=int(res.nit), boundary=boundary, n_obs=len(y), n_groups=d.G, random_slope_sd=slope_sd,
        random_correlation=corr, vcov=cov, param_names=[f"theta{k}" for k in range(nt)] + names + re_names,
        modes=modes, group_labels=labels)


def group_logliks(y, X, groups, thresholds, beta, random_sd: float, *, n_quad: int = 10) -> np.ndarray:
    """Marginal log-likelihood of each group (sorted group labels) of the random-intercept model at given
    parameters, by adaptive Gauss-Hermite quadrature with ``n_quad`` nodes (``random_sd = 0``: exact, the
    fixed model). For checking the quadrature against direct numerical integration.
    """
    y = np.asarray(y, dtype=int)
    d, _ = _layout(y, X, groups, None)
    d.K = len(np.asarray(thresholds)) + 1
    th = np.asarray(thresholds, dtype=float)
    b = np.asarray(beta, dtype=float).reshape(-1)
    up, lo, l1m = _cuts(th, d.y)
    eta = d.X @ b
    if random_sd == 0:
        return d.sum_groups(_obs_terms(up, lo, l1m, eta, 0)["l"])
    sigma = float(random_sd)
    z = d.Z[:, 0]
    nodes, weights = np.polynomial.hermite.hermgauss(int(n_quad))
    u = _modes_1d(up, lo, l1m, eta, z, sigma, d, None)
    t = _obs_terms(up, lo, l1m, eta + sigma * z * u[d.g], 2)
    s = (1.0 - sigma ** 2 * d.sum_groups(z ** 2 * t["mm"])) ** -0.5
    v = u[:, None] + s[:, None] * np.sqrt(2.0) * nodes[None, :]
    tn = _obs_terms(up[:, None], lo[:, None], l1m[:, None], eta[:, None] + sigma * z[:, None] * v[d.g], 0)
    a = d.sum_groups(tn["l"]) - 0.5 * v ** 2 + (np.log(weights) + nodes ** 2 - 0.5 * np.log(np.pi))[None, :]
    return np.log(s) + logsumexp(a, axis=1)


# ---------------------------------------------------------------------------------------------------------------
# the tables


def _off_scale(r: np.ndarray) -> np.ndarray:
    """True where a rating is not one of :data:`SCALE` (0.5, 1, ..., 5.5)."""
    r = np.asarray(r, dtype=float)
    return ~((r >= SCALE[0] - 1e-9) & (r <= SCALE[-1] + 1e-9) & (np.abs(2 * r - np.round(2 * r)) < 1e-9))


def _codes(r: np.ndarray) -> tuple[np.ndarray, list[float]]:
    vals = np.round(2 * np.asarray(r, dtype=float)) / 2
    cats, y = np.unique(vals, return_inverse=True)
    return y, [float(c) for c in cats]


def _sum_coding(freqs_row: np.ndarray, freqs: list[float]) -> tuple[np.ndarray, list[str]]:
    """Sum (deviation) coding of the frequencies, the last level left out in the order patsy gives the
    linear pooled model (its labels as text: 1, 10, 11, ..., 2, ..., 9), so both models show the same terms."""
    freqs = sorted(freqs, key=lambda f: f"{f:g}")
    cols = []
    for f in freqs[:-1]:
        cols.append(np.where(freqs_row == f, 1.0, np.where(freqs_row == freqs[-1], -1.0, 0.0)))
    return np.column_stack(cols) if cols else np.zeros((len(freqs_row), 0)), [f"frequency[S.{f:g}]" for f in freqs[:-1]]


def fit_ordinal_model(data: pd.DataFrame, *, mode: str, scope: str, frequency_hz: float, centre: float,
                      notes: list[str], min_participants: int = 3, n_quad: int = 10) -> dict:
    """One ordinal model (per-frequency or pooled) on rows prepared by :func:`pipeline.stats.mixed.prepare`.

    Returns ``{"fixed", "thresholds", "fits"}`` row lists; never raises.
    """
    base = {"mode": mode, "scope": scope, "frequency_hz": frequency_hz}
    n_groups = int(data["participant"].nunique()) if len(data) else 0
    fit_row = {**base, "status": "ok", "reason": "; ".join(notes), "n_obs": int(len(data)), "n_groups": n_groups,
               "n_categories": 0, "categories": "", "log_likelihood": np.nan, "aic": np.nan, "converged": False,
               "n_quad": int(n_quad), "re_structure": "", "random_sd": np.nan, "log10_accel_centre": centre,
               "optimiser": "", "n_iter": 0, "boundary": False, "random_slope_sd": np.nan,
               "random_correlation": np.nan, "lrt_stat": np.nan, "lrt_p": np.nan}
    out = {"fixed": [], "thresholds": [], "fits": [fit_row]}
    notes = list(notes)

    def skip(reason):
        fit_row.update(status="skipped", reason="; ".join([reason, *notes]))
        return out

    try:
        if len(data):
            bad = _off_scale(data["rating"].to_numpy(dtype=float))
            if bad.any():
                ex = ", ".join(f"{v:g}" for v in pd.unique(data.loc[bad, "rating"])[:5])
                return skip(f"{int(bad.sum())} rating(s) off the 0.5-5.5 scale in half steps ({ex}): "
                            "not an ordinal category of the scale")
        pooled = scope == "pooled"
        freqs = sorted(data["frequency_hz"].unique()) if len(data) else []
        if pooled and len(data):
            data, freqs, flat = without_flat_frequencies(data, freqs, notes)
            if flat:
                n_groups = int(data["participant"].nunique()) if len(data) else 0
                fit_row.update(n_obs=int(len(data)), n_groups=n_groups)
                if len(data) == 0:
                    return skip(f"every frequency has fewer than {MIN_LEVELS} magnitude levels")
        if len(data) == 0:
            return skip("no recorded ratings with a seat acceleration")
        y, cats = _codes(data["rating"].to_numpy(dtype=float))
        fit_row.update(n_categories=len(cats), categories=",".join(f"{c:g}" for c in cats))
        why = design_problem(data, n_groups, min_participants, pooled)
        if why:
            return skip(why)
        if len(cats) < 2:
            return skip(f"one rating category ({cats[0]:g}) only: no thresholds to estimate")
        return _fit_one(data, y, cats, out, fit_row, base, pooled=pooled, freqs=freqs, notes=notes, n_quad=n_quad)
    except Exception as err:  # never raised: said so in the fits row
        fit_row.update(status="failed", reason="; ".join([f"{type(err).__name__}: {err}", *notes]))
        out["fixed"], out["thresholds"] = [], []
        return out


def _fit_one(data, y, cats, out, fit_row, base, *, pooled, freqs, notes, n_quad) -> dict:
    x = data[SLOPE].to_numpy(dtype=float)
    groups = data["participant"].to_numpy()
    if pooled and len(freqs) > 1:
        F, fnames = _sum_coding(data["frequency_hz"].to_numpy(dtype=float), freqs)
        X, names = np.column_stack([F, x]), [*fnames, SLOPE]
    else:
        X, names = x[:, None], [SLOPE]
        if pooled:
            notes.append("one frequency: pooled model without frequency terms")
    fit = fit_clmm(y, X, groups, n_quad=n_quad, categories=cats, names=names)
    chosen, structure = fit, "intercept"
    lrt, lrt_p = np.nan, np.nan
    if not pooled:
        why = ""
        try:
            lap = fit if n_quad == 1 else fit_clmm(y, X, groups, n_quad=1, categories=cats, names=names, start=fit)
            slope = fit_clmm(y, X, groups, Z=np.column_stack([np.ones(len(x)), x]), categories=cats, names=names,
                             start=fit)
            fit_row.update(random_slope_sd=slope.random_slope_sd, random_correlation=slope.random_correlation)
            lrt = max(0.0, 2.0 * (slope.log_likelihood - lap.log_likelihood))
            lrt_p = lrt_mixture_p(lrt)
            if not slope.converged:
                why = "random slope fit not converged"
            elif slope.boundary:
                why = (f"random slope on the boundary: slope SD {slope.random_slope_sd:.3g}, "
                       f"correlation {slope.random_correlation:.3g}")
            elif max(slope.random_sd, slope.random_slope_sd) >= 0.99 * np.exp(LOG_SD_BOUNDS[1]):
                # a log-Cholesky element ran to the optimiser's bound: the likelihood keeps rising along
                # ever larger person-to-person slopes (a few people's ratings all but separated)
                why = (f"random slope not identified: an SD at the optimiser's bound (intercept SD "
                       f"{slope.random_sd:.3g}, slope SD {slope.random_slope_sd:.3g} logits)")
            elif not lrt_p < LRT_ALPHA:
                why = f"random slope not supported: Laplace LRT {lrt:.3g}, mixture p = {lrt_p:.3g} >= {LRT_ALPHA:g}"
            else:
                chosen = slope
                structure = (f"intercept+slope (Laplace; slope SD {slope.random_slope_sd:.3g}, LRT {lrt:.3g}, "
                             f"mixture p = {lrt_p:.3g} < {LRT_ALPHA:g})")
        except Exception as err:  # the slope model is optional: the intercept model stands
            why = f"random slope fit failed: {type(err).__name__}: {err}"
        if chosen is fit:
            structure = f"intercept ({why})"
    fit_row.update(
        reason="; ".join(notes), log_likelihood=chosen.log_likelihood, aic=chosen.aic, converged=chosen.converged,
        n_quad=chosen.n_quad, re_structure=structure, random_sd=chosen.random_sd, optimiser=chosen.optimiser,
        n_iter=chosen.n_iter, boundary=chosen.boundary, lrt_stat=lrt, lrt_p=lrt_p)
    if not chosen.converged:
        fit_row["status"] = "not converged"
        fit_row["reason"] = "; ".join([f"optimiser: {chosen.message}", *notes])
    z = sps.norm.ppf(0.975)
    for name, est, se in zip(chosen.names, chosen.beta, chosen.beta_se):
        p = float(2 * sps.norm.sf(abs(est / se))) if se > 0 else np.nan
        out["fixed"].append({**base, "term": name, "estimate": float(est), "std_error": float(se),
                             "ci_low": float(est - z * se), "ci_high": float(est + z * se), "p_value": p})
    for lab, est, se in zip(chosen.threshold_labels, chosen.thresholds, chosen.threshold_se):
        out["thresholds"].append({**base, "threshold": lab, "estimate": float(est), "std_error": float(se)})
    return out


def _fit_task(task: tuple) -> dict:
    """Worker: prepare and fit one model (module level, so that a process pool can run it)."""
    mode, scope, f, rows, min_participants, n_quad, accel = task
    data, centre, _, notes = prepare(rows, (), accel)
    return fit_ordinal_model(data, mode=mode, scope=scope, frequency_hz=f, centre=centre, notes=notes,
                             min_participants=min_participants, n_quad=n_quad)


def ordinal_models(ratings: pd.DataFrame, *, min_participants: int = 3, n_quad: int = 10, accel: str = ACCEL,
                   per_frequency: bool = True, pooled: bool = True, jobs: int = 1) -> dict[str, pd.DataFrame]:
    """Every per-frequency and pooled cumulative-logit mixed model of every mode in ``ratings``.

    Returns ``{"fixed", "thresholds", "fits"}`` (columns :data:`FIXED_COLUMNS`, :data:`THRESHOLD_COLUMNS`,
    :data:`FITS_COLUMNS`; ``frequency_hz`` NaN for pooled rows). ``fixed``: Wald estimates, SEs, 95 %
    normal intervals and two-sided p-values of ``log10_accel`` (logits per decade) and, pooled, the
    sum-coded ``frequency[S.f]`` shifts. Every (mode, frequency) present in ``ratings`` gets a fits row;
    a model that cannot be fitted (ratings off the scale, one category, fewer than ``min_participants``
    participants, fewer than two accelerations or :data:`MIN_LEVELS` levels) is ``skipped`` with the
    reason, one whose fit raises is ``failed``; nothing raises. ``jobs`` > 1 fits the models in that many
    processes (:func:`pipeline.parallel.map_items`); the tables are the same.
    """
    keep = [c for c in ("participant", "mode", "frequency_hz", "level", "rating", accel) if c in ratings.columns]
    tasks = model_tasks(ratings, keep, per_frequency, pooled, (min_participants, n_quad, accel))
    if len(ratings) < SERIAL_BELOW:
        jobs = 1  # as for the linear models: worker start-up costs more than these fits
    rows = fit_all(_fit_task, tasks, ("fixed", "thresholds", "fits"), jobs=jobs, desc="ordinal models")
    fixed, thresholds, fits = rows["fixed"], rows["thresholds"], rows["fits"]
    return {
        "fixed": frame(fixed, FIXED_COLUMNS),
        "thresholds": frame(thresholds, THRESHOLD_COLUMNS),
        "fits": frame(fits, FITS_COLUMNS, {"n_obs": "int64", "n_groups": "int64", "n_categories": "int64",
                                            "converged": bool, "n_quad": "int64", "n_iter": "int64",
                                            "boundary": bool}),
    }
