"""Coverage of the ordinal models' 95 % Wald slope intervals over repeated simulated studies (slow).

Ratings are simulated here from a cumulative-link mixed model with known thresholds, slope and
participant SD, by an independent simulator (latent y* = slope x + b_i + standard logistic noise,
cut at the thresholds), and fitted by :func:`pipeline.stats.ordinal.ordinal_models` as the stage
would (per frequency, random-slope selection included).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.parallel import map_items
from pipeline.stats.mixed import SLOPE
from pipeline.stats.ordinal import fit_clmm, ordinal_models

LEVELS = (0.1, 0.16, 0.25, 0.4, 0.63, 1.0)  # m/s^2, the study's six magnitudes
CUTS = np.arange(-3.5, 3.6, 1.0)            # 8 thresholds: 9 categories 1, 1.5, ..., 5
SLOPE_TRUE, SD_TRUE, PARTICIPANTS, N_SIM = 4.0, 1.0, 24, 200


def simulate(seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    x = np.log10(np.asarray(LEVELS))
    x = x - x.mean()
    rows = []
    for p in range(PARTICIPANTS):
        b = rng.normal(0.0, SD_TRUE)
        ystar = SLOPE_TRUE * x + b + rng.logistic(size=len(x))
        for lev, (a, ys) in enumerate(zip(LEVELS, ystar), 1):
            rows.append({"participant": f"P{p:02d}", "mode": "heave", "frequency_hz": 4.0, "level": lev,
                         "rating": 1.0 + 0.5 * int(np.searchsorted(CUTS, ys)), "seat_rms_ms2": a})
    return pd.DataFrame(rows)


def one_study(seed: int) -> tuple[bool, bool, bool, float]:
    """(table interval covers, intercept-model interval covers, slope model chosen, SD estimate)."""
    r = simulate(seed)
    out = ordinal_models(r, pooled=False)
    row = out["fixed"].set_index("term").loc[SLOPE]
    fit_row = out["fits"].iloc[0]
    x = np.log10(r["seat_rms_ms2"].to_numpy())
    x = x - x.mean()
    y = np.unique(r["rating"].to_numpy(), return_inverse=True)[1]
    f = fit_clmm(y, x[:, None], r["participant"].to_numpy(), n_quad=10)
    z = 1.959963984540054
    return (bool(row["ci_low"] <= SLOPE_TRUE <= row["ci_high"]),
            bool(abs(f.beta[0] - SLOPE_TRUE) <= z * f.beta_se[0]),
            fit_row["re_structure"].startswith("intercept+slope"), float(f.random_sd))


@pytest.mark.slow
def test_wald_slope_interval_coverage():
    got = list(map_items(one_study, range(5000, 5000 + N_SIM), jobs=2, desc="ordinal coverage"))
    table = np.mean([g[0] for g in got])
    intercept = np.mean([g[1] for g in got])
    chosen = np.mean([g[2] for g in got])
    sd_mean = np.mean([g[3] for g in got])
    print(f"\n95% Wald slope interval coverage over {N_SIM} studies: table {table:.3f}, "
          f"random-intercept model {intercept:.3f}; random slope chosen in {chosen:.3f} "
          f"(no true slope variance); mean participant SD {sd_mean:.3f} (true {SD_TRUE})")
    assert 0.90 <= table <= 0.98, table
    assert 0.90 <= intercept <= 0.98, intercept
    assert chosen < 0.12          # a 5 % level test, with Laplace and boundary effects
    assert sd_mean == pytest.approx(SD_TRUE, rel=0.2)
