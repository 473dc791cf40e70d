"""Locate the residual above noise and classify it.

A *cell* is (path, band) pooled over modes and amplitudes.  Its statistic is
``chi2 = sum (r_i / sigma_i)^2`` over its n points; the cell is *flagged*
when ``chi2.sf(chi2, n) < ALPHA / n_cells`` (Bonferroni over cells).  The
global null is rejected when the overall chi2 over N points has
``p < ALPHA`` or any cell is flagged.  When sigma was estimated from the
data themselves (smoothness, repeats: ``dof`` per path, :class:`.gap.Noise`)
the tests use ``F(n, dof)`` on ``chi2 / n`` instead (the overall test with
``dof_eff = 1 / sum_p (n_p / N)^2 / dof_p``, the paths' estimates being
independent).

Fingerprints of the flagged residual:

- ``missing_resonance``: on a flagged cell the residual has a local maximum
  exceeding ``PEAK_SIGMAS`` sigma (measured above the model) at a frequency
  where the model magnitude has no local maximum within 1 Hz;
- ``shifted_resonance``: peak frequency error > 2 frequency steps, or peak
  height error above 3 sigma, on a path with a model peak;
- ``level``: a flagged cell otherwise (a broad level or slope mismatch);
- ``amplitude_dependence``: rows of the same (mode, path, frequency) at
  different amplitude groups whose ln|H| difference exceeds noise
  (chi2 over those pairs, p < ALPHA);
- ``scope``: 'seat' when every flagged cell is on a seat-referenced path
  (numerator ``seat*``) and no body path (numerator ``floor*``) is flagged,
  'body' when only body paths are flagged... 'both' when both are; ``measured``: which of the two
  kinds of path the table has at all.  A scope rules out an effect acting on the other part only
  when that part was measured and is not flagged (:func:`compatible`): a seat's mass reacts on the
  floor, so with no seat path in the table a body-only discrepancy may be the seat.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import chi2
from scipy.stats import f as f_dist

ALPHA = 0.001
PEAK_SIGMAS = 4.0


def is_seat_path(path: str) -> bool:
    return str(path).startswith("seat")


def p_value(chi2_sum: float, n: int, dof: float | None = None) -> float:
    """P(statistic >= chi2_sum) for n standardised residuals: chi2_n, or F(n, dof) on chi2_sum / n when the
    sigma they are standardised with has ``dof`` degrees of freedom."""
    if dof is None or not np.isfinite(dof):
        return float(chi2.sf(chi2_sum, n))
    return float(f_dist.sf(chi2_sum / n, n, dof))


def cells(d: pd.DataFrame, r: np.ndarray, sigma: np.ndarray, dof: dict | None = None) -> pd.DataFrame:
    z2 = (r / sigma) ** 2
    rows = []
    for (path, band), idx in d.groupby(["path", "band"]).groups.items():
        idx = np.asarray(idx)
        c = float(z2[idx].sum())
        rows.append({"path": path, "band": band, "n": int(idx.size), "chi2": c,
                     "gap": float(np.sqrt(np.mean(r[idx] ** 2))), "noise": float(np.sqrt(np.mean(sigma[idx] ** 2))),
                     "p": p_value(c, idx.size, None if dof is None else dof.get(str(path))),
                     "mean_residual": float(np.mean(r[idx]))})
    out = pd.DataFrame(rows)
    out["flagged"] = out["p"] < ALPHA / max(len(out), 1)
    return out


def effective_dof(d: pd.DataFrame, dof: dict | None) -> float | None:
    """Degrees of freedom of the overall test's noise: ``1 / sum_p (n_p / N)^2 / dof_p`` (module doc)."""
    if dof is None:
        return None
    n = d.groupby("path").size()
    w = (n / n.sum()) ** 2
    return float(1.0 / sum(w[p] / dof[str(p)] for p in n.index))


def null_check(d: pd.DataFrame, r: np.ndarray, sigma: np.ndarray, dof: dict | None = None) -> dict:
    """Is the residual consistent with noise?  {'consistent', 'p_global', 'flagged': [(path, band)]}.

    ``dof``: per path, the degrees of freedom of an estimated sigma (None: sigma known)."""
    c = cells(d, r, sigma, dof)
    tot = float(((r / sigma) ** 2).sum())
    p = p_value(tot, r.size, effective_dof(d, dof))
    flagged = c[c["flagged"]]
    return {"consistent": bool(p >= ALPHA and flagged.empty), "p_global": p, "chi2": tot, "n": int(r.size),
            "flagged": [(row.path, row.band) for row in flagged.itertuples()], "cells": c}


def amplitude_dependence(d: pd.DataFrame, sigma: np.ndarray) -> dict:
    """Differences of ln|H| between amplitude groups at the same (mode, path, frequency)."""
    if d["amp"].nunique() < 2:
        return {"tested": False, "significant": False}
    lnH = np.log(d["magnitude"].to_numpy())
    stat, n, paths = 0.0, 0, {}
    for (mode, path, f), s in d.groupby(["mode", "path", "frequency_hz"]):
        if s["amp"].nunique() < 2:
            continue
        idx = s.index.to_numpy()
        x, v = lnH[idx], sigma[idx] ** 2
        w = 1 / v
        m = np.sum(w * x) / np.sum(w)
        q = float(np.sum(w * (x - m) ** 2))
        stat += q
        n += idx.size - 1
        paths[path] = paths.get(path, 0.0) + q
    if n == 0:
        return {"tested": False, "significant": False}
    p = float(chi2.sf(stat, n))
    return {"tested": True, "significant": bool(p < ALPHA), "p": p, "chi2": stat, "dof": n,
            "by_path": paths}


def _local_max(y: np.ndarray) -> np.ndarray:
    m = np.zeros(y.size, dtype=bool)
    if y.size >= 3:
        m[1:-1] = (y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])
    return m


def fingerprint(d: pd.DataFrame, r: np.ndarray, sigma: np.ndarray, H_model: np.ndarray,
                dof: dict | None = None) -> dict:
    """Where the residual exceeds noise, and what it looks like (see module doc)."""
    nc = null_check(d, r, sigma, dof)
    flagged = set(nc["flagged"])
    kinds: set[str] = set()
    features = []
    mm = np.abs(H_model)
    for (mode, path, amp), s in d.groupby(["mode", "path", "amp"]):
        s = s.sort_values("frequency_hz")
        idx = s.index.to_numpy()
        if not any((path, b) in flagged for b in s["band"].unique()):
            continue
        f = s["frequency_hz"].to_numpy()
        rr, sg, ym, ymeas = r[idx], sigma[idx], np.log(mm[idx]), np.log(s["magnitude"].to_numpy())
        for i in np.where(_local_max(rr) & (rr > PEAK_SIGMAS * sg))[0]:
            if (path, s["band"].iloc[i]) not in flagged:
                continue
            near = np.abs(f - f[i]) <= 1.0
            has_model_peak = bool(np.any(_local_max(ym) & near))
            kind = "shifted_resonance" if has_model_peak else "missing_resonance"
            kinds.add(kind)
            features.append({"kind": kind, "mode": mode, "path": path, "amp": amp, "frequency_hz": float(f[i]),
                             "residual": float(rr[i]), "sigma": float(sg[i])})
        step = np.median(np.diff(f)) if f.size > 1 else 0.0
        if np.any(_local_max(ym)):
            im, jm = int(np.argmax(ymeas)), int(np.argmax(ym))
            if abs(f[im] - f[jm]) > 2 * step + 1e-9 or abs((ymeas[im] - ym[jm])) > 3 * sg[im]:
                kinds.add("shifted_resonance")
                features.append({"kind": "shifted_resonance", "mode": mode, "path": path, "amp": amp,
                                 "frequency_hz": float(f[im]), "model_peak_hz": float(f[jm]),
                                 "height_error_ln": float(ymeas[im] - ym[jm])})
    if flagged:
        kinds.add("level")
    amp = amplitude_dependence(d, sigma)
    if amp.get("significant"):
        kinds.add("amplitude_dependence")
    seat = any(is_seat_path(p) for p, _ in flagged)
    body = any(not is_seat_path(p) for p, _ in flagged)
    scope = "both" if seat and body else "seat" if seat else "body" if body else "none"
    measured = sorted({"seat" if is_seat_path(p) else "body" for p in d["path"].unique()})
    return {"consistent_with_noise": nc["consistent"], "p_global": nc["p_global"],
            "flagged": [f"{p} {b}" for p, b in sorted(flagged)], "kinds": sorted(kinds), "scope": scope,
            "measured": measured,
            "features": features[:40], "amplitude": {k: v for k, v in amp.items() if k != "by_path"},
            "cells": nc["cells"]}


def compatible(effect, fp: dict) -> tuple[bool, str]:
    """Can this effect produce the observed fingerprint?  (ok, reason)."""
    want = effect.fingerprint
    scope = fp["scope"]
    if scope == "none":
        return False, "no residual above noise"
    es = want.get("scope", "any")
    # the other part rules an effect out only when it was measured and shows nothing: a body effect
    # moves every path over the pads, a seat's mass (and its occupant) reacts on the floor
    measured = fp.get("measured", ("body", "seat"))
    if scope == "seat" and es == "body" and "body" in measured:
        return False, "discrepancy confined to seat-referenced paths; effect acts on the body"
    if scope == "body" and es == "seat" and "seat" in measured:
        return False, "discrepancy on body paths only, and the seat paths measured show none; effect acts on the seat"
    kinds = set(fp["kinds"])
    needs = want.get("needs_when_testable")
    if needs == "amplitude_dependence" and fp["amplitude"].get("tested") and needs not in kinds:
        # friction's own signature: with two or more levels measured and no difference between them,
        # a nonlinear damper large enough to matter is ruled out
        return False, "needs amplitude dependence, and the amplitude levels measured show none"
    if "amplitude_dependence" in kinds and "amplitude_dependence" not in want.get("kinds", ()):
        # a linear effect cannot explain amplitude dependence alone, but may explain the rest: allowed,
        # the held-out amplitude test decides
        pass
    if not kinds & set(want.get("kinds", ())):
        return False, f"fingerprint {sorted(kinds)} not among {sorted(want.get('kinds', ()))}"
    return True, "compatible"
