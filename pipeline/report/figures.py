"""Figures of the study report (matplotlib, Agg backend).

Every function takes DataFrames (the tables of ``data/processed``, read by the
report stage) and an output path, writes one PNG and returns its path; none
reads a file. ``simulated=True`` stamps the figure "SIMULATED DATA" (a
diagonal watermark and a subtitle) - the stage passes it when the raw folder
holds ``SIMULATED.txt``.

==================================  ===========================================  ===================
function                            shows                                        thesis
==================================  ===========================================  ===================
:func:`plot_ratings_vs_seat`        every participant's ratings against seat     Figs 5.4-5.9,
                                    RMS at chosen frequencies, mean, mean +-2 SD  5.13-5.18, 5.22-5.25
:func:`plot_mean_curves`            mean curves per frequency group              Figs 5.10-5.12, 5.19-5.21, 5.26-5.28
:func:`plot_dci_by_frequency`       mean rating at fixed seat RMS vs frequency   Figs 5.29-5.34
:func:`plot_fixed_effects`          slope on log10 acceleration (95 % CI)        beyond the thesis
:func:`plot_variance_components`    variance components vs frequency             beyond the thesis
:func:`plot_contours`               equal-discomfort contours vs 1/|W|           beyond the thesis (ISO 2631-1)
:func:`plot_predicted_dci`          predicted seat RMS and DCI beside thesis     Tables 7.2-7.4, Figs 7.4-7.6
:func:`plot_transmissibility`       measured transmissibility with the model     Figs 3.16-3.22, 7.3
==================================  ===========================================  ===================
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.stats import t as student_t

MODES = ("heave", "pitch", "roll")
WATERMARK = "SIMULATED DATA"
DPI = 100


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures are written to files, never shown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _log_x(ax):
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticks([0.05, 0.1, 0.2, 0.5, 1.0, 2.0])


def _finish(fig, out_png, title: str, simulated: bool) -> Path:
    sub = f"{title}\nSIMULATED DATA - not measurements of any car" if simulated else title
    fig.suptitle(sub, fontsize=10, color="black")
    fig.tight_layout(rect=(0, 0, 1, 0.95 if "\n" in sub else 0.97))
    if simulated:
        watermark(fig)
    return save(fig, out_png)


def watermark(fig, footer: str | None = None) -> None:
    """Mark a figure of simulated data: a large translucent SIMULATED DATA, and optionally a footer line."""
    fig.text(0.5, 0.5, WATERMARK, fontsize=46, color="red", alpha=0.12, ha="center", va="center",
             rotation=25, weight="bold", zorder=100)
    if footer:
        fig.text(0.01, 0.005, footer, fontsize=7, color="red", ha="left", va="bottom")


def save(fig, out_png, dpi: int = DPI) -> Path:
    """Write a figure to PNG atomically (creating the folder) and close it; the one place figures are saved."""
    import io

    from pipeline.tables import atomic_write_bytes

    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    pyplot().close(fig)
    atomic_write_bytes(out_png, buf.getvalue())
    out_png.chmod(0o644)  # a temporary file's 0600 would keep a browser run as another user out
    return out_png


def _empty(ax, text="no data"):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="grey")


def choose_frequencies(frequencies: Sequence[float], target_hz: float = 5.0) -> list[float]:
    """Lowest, the one nearest ``target_hz`` and the highest (distinct, sorted)."""
    f = sorted({float(x) for x in frequencies if np.isfinite(x)})
    if not f:
        return []
    mid = min(f, key=lambda x: (abs(x - target_hz), x))
    return sorted({f[0], mid, f[-1]})


def plot_ratings_vs_seat(ratings: pd.DataFrame, curves: pd.DataFrame, mode: str, frequencies: Sequence[float],
                         out_png, *, simulated: bool = False) -> Path:
    """Ratings against seat RMS (log x) for every participant, with the mean and mean +-2 SD, per frequency."""
    plt = pyplot()
    freqs = list(frequencies) or [np.nan]
    fig, axes = plt.subplots(1, len(freqs), figsize=(4.3 * len(freqs), 4.0), sharey=True, squeeze=False)
    r = ratings[ratings["mode"] == mode]
    c = curves[curves["mode"] == mode]
    for ax, f in zip(axes[0], freqs):
        rf = r[np.isclose(r["frequency_hz"].astype(float), f)]
        cf = c[np.isclose(c["frequency_hz"].astype(float), f)].sort_values("mean_seat_rms_ms2")
        first = True
        for _, g in rf.groupby("participant"):
            g = g.dropna(subset=["rating", "seat_rms_ms2"]).sort_values("seat_rms_ms2")
            g = g[g["seat_rms_ms2"] > 0]
            if len(g):
                ax.plot(g["seat_rms_ms2"], g["rating"], "-o", color="0.6", lw=0.8, ms=3, alpha=0.8,
                        label="participants" if first else None)
                first = False
        if len(cf):
            ax.plot(cf["mean_seat_rms_ms2"], cf["mean_rating"], "-s", color="k", lw=2, ms=5, label="mean")
            ax.plot(cf["mean_seat_rms_ms2"], cf["mean_plus_2sd"], "--", color="tab:red", lw=1.2, label="mean +2σ")
            ax.plot(cf["mean_seat_rms_ms2"], cf["mean_minus_2sd"], "--", color="tab:blue", lw=1.2, label="mean -2σ")
        if not len(rf):
            _empty(ax)
        _log_x(ax)
        ax.set_title(f"{mode}, {f:g} Hz (n = {rf['participant'].nunique()})")
        ax.set_xlabel("seat RMS acceleration (m/s$^2$)")
        ax.grid(True, which="both", alpha=0.3)
        ax.axhspan(1.0, 5.5, color="green", alpha=0.03)
    axes[0][0].set_ylabel("discomfort rating (scale 1-5, half steps)")
    if axes[0][0].get_legend_handles_labels()[0]:
        axes[0][0].legend(fontsize=7, loc="upper left")
    return _finish(fig, out_png, f"{mode}: ratings against seat RMS acceleration, every participant, mean and mean ±2σ",
                   simulated)


def plot_mean_curves(curves: pd.DataFrame, mode: str, out_png, *, simulated: bool = False) -> Path:
    """Mean rating against mean seat RMS, one line per frequency, one panel per frequency group."""
    plt = pyplot()
    c = curves[curves["mode"] == mode]
    groups = [g for g in ("1-5 Hz", "6-10 Hz", "11-15 Hz")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    cmap = plt.get_cmap("viridis")
    for ax, grp in zip(axes, groups):
        cg = c[c["frequency_group"] == grp]
        freqs = sorted(cg["frequency_hz"].unique())
        for i, f in enumerate(freqs):
            cf = cg[cg["frequency_hz"] == f].sort_values("mean_seat_rms_ms2")
            ax.plot(cf["mean_seat_rms_ms2"], cf["mean_rating"], "-o", ms=4,
                    color=cmap(i / max(len(freqs) - 1, 1)), label=f"{f:g} Hz")
        if freqs:
            ax.legend(fontsize=7, ncol=2)
        else:
            _empty(ax, "no frequency in this group")
        _log_x(ax)
        if not freqs:
            ax.set_xlim(0.05, 2.0)
        ax.set_title(f"{mode}, {grp}")
        ax.set_xlabel("mean seat RMS acceleration (m/s$^2$)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("mean discomfort rating")
    return _finish(fig, out_png, f"{mode}: mean discomfort curves by frequency group", simulated)


def plot_dci_by_frequency(dci: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """Mean rating at fixed seat RMS accelerations against frequency, one panel per mode."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    cmap = plt.get_cmap("plasma")
    accels = sorted(dci["seat_rms_ms2"].unique()) if len(dci) else []
    for ax, mode in zip(axes, MODES):
        d = dci[dci["mode"] == mode]
        for i, a in enumerate(accels):
            da = d[np.isclose(d["seat_rms_ms2"], a)].sort_values("frequency_hz")
            if da["mean_rating"].notna().any():
                col = cmap(i / max(len(accels) - 1, 1) * 0.85)
                ax.plot(da["frequency_hz"], da["mean_rating"], "-o", ms=4, color=col, label=f"{a:g} m/s$^2$")
                if {"sd_rating", "n_participants"} <= set(da.columns):
                    # the 95 % interval of the mean over people (t, n - 1 degrees of freedom), where n >= 2
                    n = da["n_participants"].to_numpy(float)
                    half = np.where(n >= 2, student_t.ppf(0.975, np.maximum(n - 1, 1)) * da["sd_rating"].to_numpy(float)
                                    / np.sqrt(np.maximum(n, 1)), np.nan)
                    m = da["mean_rating"].to_numpy(float)
                    ax.fill_between(da["frequency_hz"], m - half, m + half, color=col, alpha=0.13, lw=0)
        if not len(d) or not d["mean_rating"].notna().any():
            _empty(ax)
        else:
            ax.legend(fontsize=7, title="seat RMS", title_fontsize=7)
        ax.set_title(mode)
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, alpha=0.3)
        ax.set_ylim(0.5, 6.0)  # the rating scale (1-5, half points above): a wide band does not rescale it
    axes[0].set_ylabel("mean discomfort rating")
    return _finish(fig, out_png, "discomfort against frequency at fixed seat RMS acceleration "
                   "(each person interpolated in log acceleration within their range; bands: 95 % interval "
                   "of the mean)", simulated)


def plot_fixed_effects(fixed: pd.DataFrame, out_png, *, term: str = "log10_accel", simulated: bool = False) -> Path:
    """Per-frequency slope on centred log10 seat acceleration with its 95 % CI; the pooled slope as a band."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    for ax, mode in zip(axes, MODES):
        fm = fixed[(fixed["mode"] == mode) & (fixed["term"] == term)]
        pf = fm[fm["scope"] == "per_frequency"].sort_values("frequency_hz")
        po = fm[fm["scope"] == "pooled"]
        if len(pf):
            est = pf["estimate"].to_numpy(float)
            err = np.vstack([est - pf["ci_low"].to_numpy(float), pf["ci_high"].to_numpy(float) - est])
            ax.errorbar(pf["frequency_hz"], est, yerr=err, fmt="o", capsize=4, color="tab:blue",
                        label="per frequency (95 % CI)")
        if len(po):
            p = po.iloc[0]
            ax.axhline(p["estimate"], color="k", lw=1.2, label=f"pooled {p['estimate']:.2f}")
            if np.isfinite(p["ci_low"]) and np.isfinite(p["ci_high"]):
                ax.axhspan(p["ci_low"], p["ci_high"], color="k", alpha=0.1, label="pooled 95 % CI")
        if not len(fm):
            _empty(ax)
        else:
            ax.legend(fontsize=7)
        ax.set_title(mode)
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("slope (rating per decade of seat RMS)")
    return _finish(fig, out_png, "mixed-model fixed effect: rating slope on log10 seat acceleration", simulated)


def category_probabilities(thresholds: np.ndarray, beta: float, x: np.ndarray) -> np.ndarray:
    """P(Y = k) of a cumulative-logit model at linear predictor ``beta * x`` for a typical person (random
    effect 0): F(theta_k - beta x) - F(theta_{k-1} - beta x), F logistic, theta_{-1} = -inf, theta_K = +inf
    (Agresti 2010, eq. 3.3). Rows: x; columns: the K + 1 categories."""
    from scipy.special import expit

    cum = expit(np.asarray(thresholds, float)[None, :] - beta * np.asarray(x, float)[:, None])
    cum = np.hstack([np.zeros((len(cum), 1)), cum, np.ones((len(cum), 1))])
    return np.diff(cum, axis=1)


def plot_ordinal_probabilities(fixed: pd.DataFrame, thresholds: pd.DataFrame, fits: pd.DataFrame, out_png, *,
                               simulated: bool = False) -> Path:
    """Per mode, the pooled cumulative-logit mixed model's probability of each rating category against seat
    acceleration for a typical person (random intercept 0, frequency shifts at their mean, 0)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    cmap = plt.get_cmap("viridis")
    for ax, mode in zip(axes, MODES):
        fit = fits[(fits["mode"] == mode) & (fits["scope"] == "pooled") & fits["status"].isin(["ok", "not converged"])]
        th = thresholds[(thresholds["mode"] == mode) & (thresholds["scope"] == "pooled")]
        sl = fixed[(fixed["mode"] == mode) & (fixed["scope"] == "pooled") & (fixed["term"] == "log10_accel")]
        if not (len(fit) and len(th) and len(sl)):
            _empty(ax)
            ax.set_title(mode)
            continue
        centre, beta = float(fit["log10_accel_centre"].iloc[0]), float(sl["estimate"].iloc[0])
        cats = [c for c in str(fit["categories"].iloc[0]).split(",") if c]
        a = np.logspace(centre - 1.0, centre + 1.0, 200)
        prob = category_probabilities(th["estimate"].to_numpy(float), beta, np.log10(a) - centre)
        for k in range(prob.shape[1]):
            label = cats[k] if k < len(cats) else f"category {k + 1}"
            ax.plot(a, prob[:, k], color=cmap(k / max(1, prob.shape[1] - 1)), lw=1.4, label=label)
        ax.set_xscale("log")
        ax.set_title(f"{mode} (slope {beta:.1f} logits/decade)")
        ax.set_xlabel("seat acceleration (m/s^2, the statistics' measure)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, ncol=2, title="rating", title_fontsize=7)
    axes[0].set_ylabel("probability of the rating (typical person)")
    return _finish(fig, out_png, "ordinal mixed model: predicted probability of each rating", simulated)


def plot_residual_check(residuals: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """The pooled mixed model's residual check per mode: residuals against fitted values (top) and a
    normal Q-Q plot of the residuals standardised by their SD (bottom; the line is y = x)."""
    from scipy.stats import norm

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.0))
    for j, mode in enumerate(MODES):
        r = residuals[residuals["mode"] == mode] if len(residuals) else residuals
        top, bot = axes[0][j], axes[1][j]
        if not len(r):
            _empty(top)
            _empty(bot)
        else:
            top.scatter(r["fitted"], r["residual"], s=8, alpha=0.5, color="tab:blue")
            top.axhline(0, color="k", lw=0.8)
            z = np.sort(r["residual"].to_numpy(float))
            sd = float(np.std(z, ddof=1)) if len(z) > 1 else np.nan
            q = norm.ppf((np.arange(1, len(z) + 1) - 0.5) / len(z))  # Blom-type plotting positions
            bot.plot(q, z / sd, "o", ms=3, color="tab:blue")
            lim = float(np.nanmax(np.abs(np.r_[q, z / sd]))) if len(z) else 1.0
            bot.plot([-lim, lim], [-lim, lim], "k--", lw=1)
        top.set_title(f"{mode}: residual against fitted")
        top.set_xlabel("fitted rating")
        top.set_ylabel("residual (rating points)")
        bot.set_title(f"{mode}: normal Q-Q")
        bot.set_xlabel("normal quantile")
        bot.set_ylabel("residual / SD")
        for ax in (top, bot):
            ax.grid(True, alpha=0.3)
    return _finish(fig, out_png, "pooled mixed model: residual check (conditional residuals)", simulated)


def plot_caterpillar(random: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """Each participant's predicted random effects of the pooled model per mode (intercept, and slope
    where fitted), sorted, with +-1.96 conditional SD."""
    plt = pyplot()
    effects = [e for e in ("participant_intercept", "participant_log10_accel")
               if len(random) and (random["effect"] == e).any()] or ["participant_intercept"]
    fig, axes = plt.subplots(len(effects), 3, figsize=(13, 3.2 * len(effects) + 0.8), squeeze=False)
    for i, effect in enumerate(effects):
        for j, mode in enumerate(MODES):
            ax = axes[i][j]
            r = random[(random["mode"] == mode) & (random["effect"] == effect)] if len(random) else random
            if not len(r):
                _empty(ax)
            else:
                r = r.sort_values("estimate")
                y = np.arange(len(r))
                ax.errorbar(r["estimate"], y, xerr=1.96 * r["conditional_sd"].to_numpy(float), fmt="o", ms=4,
                            capsize=2, color="tab:blue")
                ax.set_yticks(y, r["participant"], fontsize=6 if len(r) > 12 else 8)
                ax.axvline(0, color="k", lw=0.8)
            unit = "rating points" if effect == "participant_intercept" else "rating points per decade"
            ax.set_title(f"{mode}: {effect.replace('participant_', 'participant ')}", fontsize=9)
            ax.set_xlabel(f"predicted effect ({unit})")
            ax.grid(True, axis="x", alpha=0.3)
    return _finish(fig, out_png, "pooled mixed model: participant random effects (+-1.96 conditional SD)", simulated)


def plot_variance_components(variance: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """Per-frequency variance components (random intercept, slope, residual) against frequency."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    markers = "osD^v<>"
    colours = ["tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:olive"]
    per = variance[variance["scope"] == "per_frequency"] if len(variance) else variance
    # covariances (``a:b`` of two random terms) can be negative: not variances, left to the table
    comps = sorted(c for c in per["component"].dropna().unique() if ":" not in str(c)) if len(per) else []
    for ax, mode in zip(axes, MODES):
        vm = per[per["mode"] == mode]
        for i, comp in enumerate(comps):
            vc = vm[vm["component"] == comp].sort_values("frequency_hz")
            if len(vc):
                ax.plot(vc["frequency_hz"], vc["variance"], "-" + markers[i % len(markers)], ms=5,
                        color=colours[i % len(colours)], label=comp)
        if not len(vm):
            _empty(ax)
        else:
            ax.legend(fontsize=7)
        ax.set_title(mode)
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("variance (rating$^2$; slope: per decade$^2$)")
    return _finish(fig, out_png, "mixed-model variance components per frequency "
                   "(random-effect covariances: see mixed_effects_variance)", simulated)


def plot_contours(contours: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """Equal-discomfort contours (normalised) against the inverse ISO 2631-1 weighting (normalised)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    for ax, mode in zip(axes, MODES):
        cm = contours[contours["mode"] == mode]
        for lvl, g in cm.groupby("rating_level"):
            g = g.sort_values("frequency_hz")
            ok = g["contour_normalised"].notna()
            line, = ax.plot(g["frequency_hz"][ok], g["contour_normalised"][ok], "-o", ms=4, label=f"rating {lvl:g}")
            if {"ci_low", "ci_high", "seat_rms_ms2"} <= set(g.columns):
                # the contour's 95 % interval at each frequency, on the same normalised scale
                scale = g["contour_normalised"] / g["seat_rms_ms2"]
                ax.fill_between(g["frequency_hz"][ok], (g["ci_low"] * scale)[ok], (g["ci_high"] * scale)[ok],
                                color=line.get_color(), alpha=0.13, lw=0)
            ex = g[ok & g["extrapolated"].astype(bool)]
            if len(ex):
                ax.plot(ex["frequency_hz"], ex["contour_normalised"], "x", color="k", ms=8)
        if len(cm):
            iso = cm.drop_duplicates("frequency_hz").sort_values("frequency_hz")
            w = iso["iso_weighting"].iloc[0]
            ax.plot(iso["frequency_hz"], iso["iso_inverse_normalised"], "k--", lw=1.5, label=f"1/|{w}| (ISO 2631-1)")
            ref = iso["reference_hz"].iloc[0]
            ax.set_title(f"{mode} (normalised at {ref:g} Hz)")
            ax.legend(fontsize=7)
        else:
            _empty(ax)
            ax.set_title(mode)
        ax.set_yscale("log")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("seat RMS for equal rating / value at reference")
    return _finish(fig, out_png, "equal-discomfort contours against the inverse ISO 2631-1 weighting "
                   "(bands: 95 % interval; x: extrapolated)", simulated)


def plot_predicted_dci(predicted: pd.DataFrame, out_png, *, simulated: bool = False) -> Path:
    """Predicted seat RMS (top) and DCI (bottom) per mode beside thesis Tables 7.2-7.4; extrapolations hollow."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.0), sharex=True)
    for j, mode in enumerate(MODES):
        p = predicted[predicted["mode"] == mode].sort_values("frequency_hz")
        top, bot = axes[0][j], axes[1][j]
        if not len(p):
            _empty(top)
            _empty(bot)
        else:
            top.plot(p["frequency_hz"], p["predicted_seat_rms_ms2"], "-", color="tab:blue",
                     label=f"10-DOF model, {p['road_input_ms2'].iloc[0]:g} m/s$^2$ road input")
            top.plot(p["frequency_hz"], p["thesis_seat_rms_ms2"], "o", color="tab:orange", mfc="none",
                     label="thesis (Tables 7.2-7.4)")
            ok = p["predicted_dci"].notna()
            ex = ok & p["extrapolated"].astype(bool)
            bot.plot(p["frequency_hz"][ok & ~ex], p["predicted_dci"][ok & ~ex], "s", color="tab:blue",
                     label="ours (our curves)")
            if ex.any():
                bot.plot(p["frequency_hz"][ex], p["predicted_dci"][ex], "s", color="tab:blue", mfc="none",
                         label="ours, extrapolated")
            bot.plot(p["frequency_hz"], p["thesis_dci"], "o--", color="tab:orange", mfc="none", lw=0.8,
                     label="thesis")
            top.legend(fontsize=7)
            bot.legend(fontsize=7)
        top.set_title(mode)
        top.set_ylabel("seat RMS acceleration (m/s$^2$)")
        top.grid(True, alpha=0.3)
        bot.set_ylabel("predicted discomfort index")
        bot.set_xlabel("frequency (Hz)")
        bot.grid(True, alpha=0.3)
    return _finish(fig, out_png, "predicted discomfort index (thesis 7.3.1): model seat response read through "
                   "the measured curves, beside the thesis", simulated)


#: (mode, measured path, model output, model reference) for :func:`plot_transmissibility`.
TRANSMISSIBILITY_PANELS = [   # (mode, path of transmissibility.parquet); the model's side: dynamics.paths
    ("heave", "floor/pad"), ("heave", "seat/pad"), ("heave", "seat/floor"),
    ("pitch", "floor_pitch/pad_pitch"), ("pitch", "floor/pad_pitch"), ("pitch", "seat/floor_pitch"),
    ("pitch", "seat_pitch/pad_pitch"), ("pitch", "seat_pitch/floor_pitch"),
    ("roll", "floor_roll/pad_roll"), ("roll", "floor/pad_roll"), ("roll", "seat/floor_roll"),
    ("roll", "seat_roll/pad_roll"), ("roll", "seat_roll/floor_roll"),
]


def model_transmissibility(f_hz, occupant: str = "ballast:51", model: str = "integrated_10dof") -> pd.DataFrame:
    """|transmissibility| of the model for every panel of :data:`TRANSMISSIBILITY_PANELS` that it has.

    Columns ``mode, path, frequency_hz, magnitude``. (A computation, not a file read.)
    """
    from pipeline.dynamics import assemble, build_model
    from pipeline.dynamics.paths import resolve_path
    from pipeline.dynamics.response import transmissibility

    asm = assemble(build_model(model, occupant=occupant))
    f = np.asarray(f_hz, dtype=float)
    rows = []
    for mode, path in TRANSMISSIBILITY_PANELS:
        out, ref = resolve_path(path, mode, asm.outputs)
        mag = np.abs(transmissibility(asm, f, mode, out, reference=ref))
        rows.append(pd.DataFrame({"mode": mode, "path": path, "frequency_hz": f, "magnitude": mag}))
    return pd.concat(rows, ignore_index=True)


def plot_transmissibility(transmissibility: pd.DataFrame, out_png, model: pd.DataFrame | None = None, *,
                          kind: str = "characterisation", model_label: str = "10-DOF model (ballast 51 kg)",
                          simulated: bool = False) -> Path:
    """Measured |transmissibility| of the ``kind`` runs per mode and path, with the model's overlaid."""
    plt = pyplot()
    t = transmissibility[transmissibility["kind"] == kind] if "kind" in transmissibility else transmissibility
    panels = [(m, p) for m, p in TRANSMISSIBILITY_PANELS if len(t[(t["mode"] == m) & (t["path"] == p)])
              or (model is not None and len(model[(model["mode"] == m) & (model["path"] == p)]))]
    by_mode = {m: [p for mm, p in panels if mm == m] for m in MODES}
    ncol = max([len(v) for v in by_mode.values()] + [1])
    fig, axes = plt.subplots(3, ncol, figsize=(3.4 * ncol, 9.0), squeeze=False)
    for i, mode in enumerate(MODES):
        for j in range(ncol):
            ax = axes[i][j]
            if j >= len(by_mode[mode]):
                if j == 0:
                    _empty(ax, f"{mode}: no {kind} runs")
                    ax.set_title(mode)
                else:
                    ax.axis("off")
                continue
            path = by_mode[mode][j]
            meas = t[(t["mode"] == mode) & (t["path"] == path)].sort_values("frequency_hz")
            unit = str(meas["unit"].iloc[0]) if len(meas) and "unit" in meas else ""
            if model is not None:
                mm = model[(model["mode"] == mode) & (model["path"] == path)].sort_values("frequency_hz")
                if len(mm):
                    ax.plot(mm["frequency_hz"], mm["magnitude"], "-", color="k", lw=1.2, label=model_label)
            if len(meas):
                ax.plot(meas["frequency_hz"], meas["magnitude"], "o", color="tab:red", ms=4,
                        label=f"measured ({kind})")
            ax.set_title(f"{mode}: {path}", fontsize=9)
            ax.set_xlabel("frequency (Hz)")
            ax.set_ylabel(f"|transmissibility| ({unit or '1'})" if unit != "1" else "|transmissibility| (-)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=6)
    return _finish(fig, out_png, f"measured transmissibility ({kind} runs) with the integrated 10-DOF model",
                   simulated)
