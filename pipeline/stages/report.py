"""Stage ``report``: the processed tables -> ``reports/figures/*.png`` and a self-contained ``reports/index.html``.

Reads (whatever of it exists) ``runs``, ``ratings``, ``rejected``,
``transmissibility``, the statistics tables and ``summary.json`` from the
processed folder (the ``predicted`` stage's ``predicted_dci.parquet`` among
them: the registry runs it before), draws the figures of
:mod:`pipeline.report.figures` (and those of :mod:`pipeline.report.simulation`
when that module is importable and the data is simulated), and writes one
HTML page with every figure embedded as a data URI, the counts, the key
tables, each table's provenance and, when the raw folder holds
``SIMULATED.txt``, a banner saying the data is simulated.

A missing table leaves its section with a note; a figure that fails is listed
on the page with its error and the stage carries on. The stage is skipped when
``index.html`` carries the cache key of the same inputs and every figure it
names exists (``force=True`` redraws).
"""

from __future__ import annotations

import json
import os
import re
import traceback
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from pipeline import __version__
from pipeline.config import DEFAULT_CHARACTERISATION_OCCUPANT
from pipeline.report import figures as F
from pipeline.report import html as H
from pipeline.report.findings import FINDINGS_FIGURES, findings_html
from pipeline.stats.mixed import fit_counts
from pipeline.io.layout import SIMULATED_FILE, is_simulated
from pipeline.stages.common import summary as summary_line
from pipeline.tables import WriteError, atomic_write_bytes, cache_key, read_provenance, sha256_bytes, sha256_file

STAGE = "report"
INDEX = "index.html"
FIGURES = "figures"
TABLES = ("runs", "channels", "trial_metrics", "transmissibility", "ratings", "rejected", "discomfort_curves",
          "dci_by_frequency", "mixed_effects_fixed", "mixed_effects_variance", "mixed_effects_fits",
          "mixed_effects_residuals", "mixed_effects_random", "power_law",
          "contours", "predicted_dci", "measure_comparison", "ordinal_fixed", "ordinal_thresholds", "ordinal_fits")
#: reports/ files shown when present (stage model-report)
EXTRA_CSV = ("model_vs_thesis.csv",)
#: the discrepancy stage's result, shown when present
EFFECTS = "discrepancy/effects.json"
MAX_REJECTIONS = 20


def _read(out_dir: Path, name: str) -> pd.DataFrame | None:
    p = out_dir / f"{name}.parquet"
    return pd.read_parquet(p) if p.exists() else None


def counts(runs: pd.DataFrame | None, ratings: pd.DataFrame | None, rejected: pd.DataFrame | None) -> dict:
    """The page's counts: runs by kind, ratings (recorded, missing), participants, rejected/reported by stage."""
    out: dict = {"runs": 0, "runs_by_kind": {}, "ratings": 0, "ratings_recorded": 0, "ratings_missing": 0,
                 "participants": 0, "rejected": 0, "reported": 0, "by_stage": {}}
    if runs is not None:
        out["runs"] = len(runs)
        out["runs_by_kind"] = {str(k): int(v) for k, v in runs["kind"].value_counts().sort_index().items()}
    if ratings is not None:
        rec = pd.to_numeric(ratings["rating"], errors="coerce").notna()
        out.update(ratings=len(ratings), ratings_recorded=int(rec.sum()), ratings_missing=int((~rec).sum()),
                   participants=int(ratings["participant"].nunique()))
    if rejected is not None and len(rejected):
        sev = rejected["severity"].astype(str)
        out["rejected"] = int((sev == "rejected").sum())
        out["reported"] = int((sev == "reported").sum())
        for (stage, s), n in rejected.groupby([rejected["stage"].astype(str), sev]).size().items():
            out["by_stage"].setdefault(stage, {"rejected": 0, "reported": 0})[s] = int(n)
    return out


def _sources(out_dir: Path, raw_dir: Path | None, reports_dir: Path) -> list[dict]:
    src = []
    for t in TABLES:
        p = out_dir / f"{t}.parquet"
        if p.exists():
            src.append({"path": p.name, "sha256": sha256_file(p)})
    for p in [out_dir / "summary.json", *(reports_dir / n for n in EXTRA_CSV)]:
        if p.exists():
            src.append({"path": p.name, "sha256": sha256_file(p)})
    if (reports_dir / EFFECTS).exists():
        src.append({"path": EFFECTS, "sha256": sha256_file(reports_dir / EFFECTS)})
    if raw_dir is not None and (Path(raw_dir) / SIMULATED_FILE).exists():
        src.append({"path": SIMULATED_FILE, "sha256": sha256_file(Path(raw_dir) / SIMULATED_FILE)})
    return src


def _current(index: Path, key: str) -> bool:
    if not index.exists():
        return False
    text = index.read_text(encoding="utf-8", errors="replace")
    m = re.search(r'<meta name="pipeline-cache-key" content="([0-9a-f]+)">', text)
    if not m or m.group(1) != key:
        return False
    return all((index.parent / f).exists() for f in re.findall(r'data-file="([^"]+)"', text))


def _provenance_rows(out_dir: Path) -> pd.DataFrame:
    rows = []
    for t in TABLES:
        p = out_dir / f"{t}.parquet"
        if not p.exists():
            continue
        prov = read_provenance(p) or {}
        srcs = prov.get("sources", [])
        digest = sha256_bytes("".join(sorted(s.get("sha256", "") for s in srcs)).encode())[:12] if srcs else ""
        params = json.dumps(prov.get("parameters", {}), sort_keys=True, default=str)
        rows.append({"table": p.name, "stage": prov.get("stage", ""), "pipeline_version": prov.get("pipeline_version", ""),
                     "sources": len(srcs), "sources_digest": digest,
                     "first_source": srcs[0]["path"] if srcs else "",
                     "parameters": params if len(params) <= 400 else params[:400] + " ...",
                     "cache_key": str(prov.get("cache_key", ""))[:12]})
    return pd.DataFrame(rows, columns=["table", "stage", "pipeline_version", "sources", "sources_digest",
                                       "first_source", "parameters", "cache_key"])


def _summary_table(summ: dict | None) -> pd.DataFrame:
    rows = []
    for mode, m in ((summ or {}).get("modes") or {}).items():
        ms, ps, c = m.get("most_sensitive") or {}, m.get("pooled_slope") or {}, m.get("counts") or {}
        msc = m.get("most_sensitive_contour") or {}
        rows.append({"mode": mode, "participants": c.get("participants"), "ratings": c.get("ratings"),
                     "missing": c.get("missing"), "frequencies": c.get("frequencies"),
                     "most_sensitive_hz": ms.get("frequency_hz"),
                     "rating_there": ms.get("mean_rating"), "at_seat_rms_ms2": ms.get("seat_rms_ms2"),
                     "most_sensitive_contour_hz": msc.get("frequency_hz"),
                     "pooled_slope": ps.get("estimate"), "slope_ci_low": ps.get("ci_low"),
                     "slope_ci_high": ps.get("ci_high"), "converged": ps.get("converged"),
                     "boundary": ps.get("boundary"), "random_effects": ps.get("re_structure")})
    return pd.DataFrame(rows)


PREDICTED_REASON = (
    "Why our predicted DCI differs from the thesis's: (1) the curves it is read through come from our data - "
    "{source} - not from the thesis's 24 participants, so the same seat acceleration maps to a different rating; "
    "(2) the model seat response is our implementation of the integrated 10-DOF model with the project's "
    "parameters (pipeline/dynamics/params/thesis.toml, including its documented deviations from the printed "
    "Table 7.1), with the road input taken as the RMS vertical acceleration at each pad in the rig's heave, pitch "
    "or roll pattern (1, 0.63, 0.63 m/s^2); the thesis rounds its seat values to 0.1 m/s^2 and its Eq. 7.4 is "
    "dimensionally inconsistent, so its exact input is uncertain; (3) where the model's seat response lies outside "
    "the measured range of a curve the DCI is extrapolated (flagged, hollow markers) - the thesis's own values "
    "below 1 (e.g. pitch 8 Hz: 0.6) show it extrapolated too; (4) frequencies we did not measure have no DCI.")


def _figure_jobs(t: dict, simulated: bool, out_dir: Path,
                 p20_ratings: Path | None = None) -> list[tuple[str, str, Callable]]:
    """(file name, caption, callable(path)) of every figure the tables allow."""
    jobs = []
    sim = dict(simulated=simulated)
    ratings, curves = t.get("ratings"), t.get("discomfort_curves")
    figs_ratings = {"heave": "Figs 5.4-5.9", "pitch": "Figs 5.13-5.18", "roll": "Figs 5.22-5.25"}
    figs_mean = {"heave": "Figs 5.10-5.12", "pitch": "Figs 5.19-5.21", "roll": "Figs 5.26-5.28"}
    if ratings is not None and curves is not None:
        for mode in F.MODES:
            fr = F.choose_frequencies(curves.loc[curves["mode"] == mode, "frequency_hz"])
            if not fr:
                continue
            jobs.append((f"ratings_vs_seat_{mode}.png",
                         f"{mode.capitalize()}: every participant's rating against seat RMS acceleration (log axis) at "
                         f"{', '.join(f'{f:g}' for f in fr)} Hz (lowest, nearest 5 Hz, highest measured), with the mean "
                         f"and mean ±2σ per level; reproduces thesis {figs_ratings[mode]}.",
                         lambda p, m=mode, fr=fr: F.plot_ratings_vs_seat(ratings, curves, m, fr, p, **sim)))
    if curves is not None:
        for mode in F.MODES:
            if (curves["mode"] == mode).any():
                jobs.append((f"mean_curves_{mode}.png",
                             f"{mode.capitalize()}: mean rating against mean seat RMS per frequency, grouped 1-5, "
                             f"6-10, 11-15 Hz; reproduces thesis {figs_mean[mode]}.",
                             lambda p, m=mode: F.plot_mean_curves(curves, m, p, **sim)))
    if t.get("dci_by_frequency") is not None:
        jobs.append(("dci_by_frequency.png",
                     "Mean rating at fixed seat RMS accelerations (0.1-1.0 m/s^2) against frequency, each person "
                     "interpolated in log acceleration within their own measured range; the bands are the 95 % "
                     "intervals of the mean over people (t, n - 1), so a peak is a finding where its band clears "
                     "its neighbours'; reproduces thesis Figs 5.29-5.34 (one line per acceleration instead of one "
                     "figure each).",
                     lambda p: F.plot_dci_by_frequency(t["dci_by_frequency"], p, **sim)))
    if t.get("mixed_effects_fixed") is not None:
        jobs.append(("fixed_effects_slope.png",
                     "Mixed-model slope of rating on centred log10 seat RMS (rating per decade) per frequency with "
                     "95 % intervals, and the pooled model's slope; beyond the thesis (no thesis figure).",
                     lambda p: F.plot_fixed_effects(t["mixed_effects_fixed"], p, **sim)))
    checks = (  # a reviewer's checks of the pooled mixed model
        ("mixed_effects_residuals", "residual_check.png",
         "Residual check of the pooled mixed model per mode: each rating's residual against its fitted value (top; "
         "a funnel or a curve would say the model's form or its constant variance is wrong - the rating scale's "
         "ends bound the residuals, which gives the diagonal edges) and a normal Q-Q plot of the residuals over "
         "their SD (bottom; points on the dashed line are normal); beyond the thesis.", F.plot_residual_check),
        ("mixed_effects_random", "participant_effects.png",
         "Caterpillar plot: each participant's predicted random intercept (and slope, where the pooled model has "
         "one) with +-1.96 conditional SD, sorted; people whose interval clears zero rate systematically higher or "
         "lower (or grow faster or slower with acceleration) than the typical person; beyond the thesis.",
         F.plot_caterpillar))
    for table, name, caption, plot in checks:
        if t.get(table) is not None and len(t[table]):
            jobs.append((name, caption, lambda p, d=t[table], plot=plot: plot(d, p, **sim)))
    if t.get("mixed_effects_variance") is not None:
        jobs.append(("variance_components.png",
                     "Variance components of the per-frequency mixed models (participant intercept, slope, "
                     "residual) against frequency; beyond the thesis.",
                     lambda p: F.plot_variance_components(t["mixed_effects_variance"], p, **sim)))
    if t.get("contours") is not None:
        jobs.append(("contours_vs_iso.png",
                     "Equal-discomfort contours (seat RMS giving ratings 2, 3, 4; normalised at the reference "
                     "frequency) against the inverse ISO 2631-1 weighting (Wk heave, We pitch/roll), normalised the "
                     "same way; bands: each contour's 95 % interval at each frequency (from the per-frequency "
                     "model). Where a contour lies above the dashed line people are less sensitive than the "
                     "weighting says; beyond the thesis.",
                     lambda p: F.plot_contours(t["contours"], p, **sim)))
    if all(t.get(k) is not None for k in ("ordinal_fixed", "ordinal_thresholds", "ordinal_fits")):
        jobs.append(("ordinal_probabilities.png",
                     "Ordinal (cumulative-logit) mixed model pooled per mode: the predicted probability of each "
                     "rating against seat acceleration for a typical person (participant effect 0, the frequency "
                     "shifts at their mean); the curves cross where one rating becomes likelier than the next. "
                     "The x axis is the statistics' measure (pitch and roll: [statistics] angular_measure); "
                     "beyond the thesis.",
                     lambda p: F.plot_ordinal_probabilities(t["ordinal_fixed"], t["ordinal_thresholds"],
                                                            t["ordinal_fits"], p, **sim)))
    if t.get("predicted_dci") is not None:
        jobs.append(("predicted_dci.png",
                     "Predicted discomfort index: the integrated 10-DOF model's seat RMS for the road input (top) "
                     "and its DCI read through our measured curves (bottom), beside the thesis; reproduces thesis "
                     "Tables 7.2-7.4 and Figs 7.4-7.6. Hollow squares: extrapolated beyond a curve's measured range.",
                     lambda p: F.plot_predicted_dci(t["predicted_dci"], p, **sim)))
    tr = t.get("transmissibility")
    if tr is not None and (tr["kind"] == "characterisation").any():
        def _char(p):
            fmax = max(20.0, float(tr["frequency_hz"].max()))
            model = F.model_transmissibility(np.linspace(0.25, fmax, 400), occupant=DEFAULT_CHARACTERISATION_OCCUPANT)
            return F.plot_transmissibility(tr, p, model, kind="characterisation",
                                           model_label="10-DOF model, 51 kg ballast", **sim)
        jobs.append(("transmissibility_characterisation.png",
                     "Measured transmissibility magnitude of the characterisation runs (51 kg ballast) - heave: "
                     "floor/pad, seat/pad, seat/floor; pitch and roll: the linear and angular paths - with the "
                     f"integrated 10-DOF model (occupant {DEFAULT_CHARACTERISATION_OCCUPANT}) overlaid; reproduces "
                     "thesis Figs 3.13-3.23.",
                     _char))
    if tr is not None and (tr["kind"] == "exposure").any():
        def _expo(p):
            fmax = max(20.0, float(tr["frequency_hz"].max()))
            model = F.model_transmissibility(np.linspace(0.25, fmax, 400), occupant="human")
            return F.plot_transmissibility(tr, p, model, kind="exposure",
                                           model_label="10-DOF model, 3-DOF human", **sim)
        jobs.append(("transmissibility_exposure.png",
                     "Measured transmissibility of the exposure runs (a person in the seat; every participant and "
                     "level) with the integrated 10-DOF model (occupant human); compare thesis Figs 7.2-7.3.",
                     _expo))
    # the other engineer's figures of the simulated study (optional)
    if simulated:
        try:
            from pipeline.report import simulation as S  # noqa: WPS433
        except ImportError:
            S = None
        if S is not None:
            rp, tp = out_dir / "ratings.parquet", out_dir / "transmissibility.parquet"
            if not (ratings is not None and (ratings["participant"] == "P20").any()) and p20_ratings is not None \
                    and Path(p20_ratings).exists():
                # the study has no P20 of its own: P20 simulated alone with the same models (make p20)
                rp, ratings = Path(p20_ratings), pd.read_parquet(p20_ratings)
            if hasattr(S, "plot_p20_vs_thesis") and ratings is not None and (ratings["participant"] == "P20").any():
                jobs.append(("sim_p20_vs_thesis.png",
                             "SIMULATED participant P20 beside the thesis's Table 5.1 (pipeline.report.simulation).",
                             lambda p: S.plot_p20_vs_thesis(rp, p)))
            if hasattr(S, "plot_transmissibility_vs_model") and tr is not None and (tr["kind"] == "characterisation").any():
                jobs.append(("sim_transmissibility_vs_model.png",
                             "SIMULATED characterisation beside the thesis's 10-DOF model and measured resonances "
                             "(pipeline.report.simulation).",
                             lambda p: S.plot_transmissibility_vs_model(tp, p)))
    return jobs


#: the tables each figure reads (its cache key's sources); a figure not named here depends on every input
FIGURE_INPUTS = {
    "ratings_vs_seat_": ("ratings.parquet", "discomfort_curves.parquet"),
    "mean_curves_": ("discomfort_curves.parquet",),
    "dci_by_frequency.png": ("dci_by_frequency.parquet",),
    "fixed_effects_slope.png": ("mixed_effects_fixed.parquet",),
    "variance_components.png": ("mixed_effects_variance.parquet",),
    "residual_check.png": ("mixed_effects_residuals.parquet",),
    "participant_effects.png": ("mixed_effects_random.parquet",),
    "contours_vs_iso.png": ("contours.parquet",),
    "ordinal_probabilities.png": ("ordinal_fixed.parquet", "ordinal_thresholds.parquet", "ordinal_fits.parquet"),
    "predicted_dci.png": ("predicted_dci.parquet",),
    "transmissibility_": ("transmissibility.parquet",),
    "sim_p20_vs_thesis.png": ("ratings.parquet", "p20/ratings.parquet"),
    "sim_transmissibility_vs_model.png": ("transmissibility.parquet",),
}
FIGURE_KEYS = "figure-keys.json"  # reports/figures/: figure -> the key of the inputs it was drawn from


def figure_key(name: str, caption: str, sources: list[dict], cfg: dict, simulated: bool) -> str:
    """Hash of what one figure is drawn from: its tables' hashes, the code, the settings, its caption."""
    wanted = next((v for k, v in FIGURE_INPUTS.items() if name == k or (k.endswith("_") and name.startswith(k))),
                  None)
    mine = [s for s in sources if wanted is None or s["path"] in wanted or s["path"] == SIMULATED_FILE]
    return cache_key(STAGE + "-figure", {"figure": name, "caption": caption, "config": cfg,
                                         "simulated": simulated}, mine)


def _read_figure_keys(figdir: Path) -> dict:
    try:
        doc = json.loads((figdir / FIGURE_KEYS).read_text(encoding="utf-8"))
        return doc if isinstance(doc, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_figure_keys(figdir: Path, keys: dict) -> None:
    atomic_write_bytes(figdir / FIGURE_KEYS, json.dumps(keys, sort_keys=True, indent=0).encode("utf-8"))


_JOBS: list = []  # the figure jobs, for forked workers (closures are not picklable)


def _draw_one(i: int, figdir: Path) -> str | None:
    """Draw figure ``i`` of :data:`_JOBS`; None, or the reason it failed (a WriteError propagates)."""
    name, _caption, fn = _JOBS[i]
    try:
        fn(figdir / name)
        return None
    except WriteError:  # a full disk or a read-only folder is no figure's fault: the stage stops, named
        raise
    except Exception as exc:  # a figure that fails is reported on the page; the stage carries on
        traceback.print_exc()
        return f"{type(exc).__name__}: {exc}"


def _draw_figures(jobs: list, todo: list[int], figdir: Path, workers: int = 2) -> dict[int, str | None]:
    """Draw figures ``todo`` of ``jobs``: index -> None or why it failed. In forked processes when there
    are several (each figure is drawn alone in its process, so its bytes are those of a serial draw)."""
    global _JOBS
    _JOBS = jobs
    try:
        import multiprocessing as mp
        n = min(workers, len(todo), len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
        if n < 2 or "fork" not in mp.get_all_start_methods():
            return {i: _draw_one(i, figdir) for i in todo}
        from pipeline.parallel import one_thread_per_worker

        with mp.get_context("fork").Pool(n, initializer=one_thread_per_worker) as pool:
            return dict(zip(todo, pool.starmap(_draw_one, [(i, figdir) for i in todo], chunksize=1)))
    finally:
        _JOBS = []


def run(raw_dir: Path | None, out_dir: Path, reports_dir: Path, config=None, *, force: bool = False,
        p20_ratings: Path | None = None) -> dict:
    """Write ``reports_dir/figures/*.png`` and ``reports_dir/index.html``; one summary line.

    ``raw_dir``: the raw study folder (only ``SIMULATED.txt`` is looked at; None: not simulated).
    ``p20_ratings``: for a simulated study without participant P20, the ratings.parquet of
    P20 simulated alone (``make p20``), for the figure beside the thesis's Table 5.1.
    Returns ``{"index", "figures", "failed", "simulated", "counts", "skipped"}``.
    """
    out_dir, reports_dir = Path(out_dir), Path(reports_dir)
    raw_dir = Path(raw_dir) if raw_dir is not None else None
    simulated = is_simulated(raw_dir)
    cfg = config.as_dict() if hasattr(config, "as_dict") else {}
    sources = _sources(out_dir, raw_dir, reports_dir)
    if p20_ratings is not None and Path(p20_ratings).exists():
        sources.append({"path": "p20/ratings.parquet", "sha256": sha256_file(p20_ratings)})
    key = cache_key(STAGE, {"config": cfg, "simulated": simulated}, sources)
    index = reports_dir / INDEX
    if not force and _current(index, key):
        summary_line(STAGE, status="up to date, not redrawn", page=str(index))
        return {"index": index, "figures": [], "failed": [], "simulated": simulated, "skipped": True}

    t = {name: _read(out_dir, name) for name in TABLES if name not in ("channels", "trial_metrics")}
    summ = json.loads((out_dir / "summary.json").read_text(encoding="utf-8")) if (out_dir / "summary.json").exists() else None
    figdir = reports_dir / FIGURES
    figdir.mkdir(parents=True, exist_ok=True)
    made, failed, fig_html = [], [], {}
    jobs = _figure_jobs(t, simulated, out_dir, p20_ratings)
    # a figure whose inputs (the tables it reads, the code, the settings) are those it was drawn from is not
    # drawn again; the others are drawn, in parallel when there are several
    known = _read_figure_keys(figdir)
    keys = {name: figure_key(name, caption, sources, cfg, simulated) for name, caption, _fn in jobs}
    todo = [i for i, (name, _c, _f) in enumerate(jobs)
            if force or known.get(name) != keys[name] or not (figdir / name).exists()]
    errors = _draw_figures(jobs, todo, figdir)
    drawn = {}
    for i, (name, caption, _fn) in enumerate(jobs):
        path = figdir / name
        if errors.get(i):
            failed.append((name, errors[i]))
            continue
        try:
            png = path.read_bytes()
        except FileNotFoundError as exc:  # drawn but gone: this figure's failure, redrawn next time
            failed.append((name, f"{type(exc).__name__}: {exc}"))
            continue
        fig_html[name] = H.figure(png, caption, name=name)
        made.append(path)
        drawn[name] = keys[name]
    _write_figure_keys(figdir, drawn)
    c = counts(t.get("runs"), t.get("ratings"), t.get("rejected"))
    # a page with a failed figure is never current: the next run tries again rather than passing in silence
    page = build_page(t, summ, c, fig_html, failed, simulated=simulated, raw_dir=raw_dir, out_dir=out_dir,
                      reports_dir=reports_dir, key=f"{key}:incomplete" if failed else key)
    atomic_write_bytes(index, page.encode("utf-8"))
    index.chmod(0o644)  # a temporary file's 0600 would keep a browser run as another user out
    summary_line(STAGE, figures=len(made), figures_failed=len(failed), figures_redrawn=len(todo),
                 figures_unchanged_not_redrawn=len(jobs) - len(todo), simulated="yes" if simulated else "no",
                 page=str(index))
    return {"index": index, "figures": made, "failed": failed, "simulated": simulated, "counts": c, "skipped": False,
            "redrawn": [jobs[i][0] for i in todo]}


def build_page(t: dict, summ: dict | None, c: dict, fig_html: dict[str, str], failed: list[tuple[str, str]], *,
               simulated: bool, raw_dir: Path | None, out_dir: Path, reports_dir: Path, key: str) -> str:
    """The HTML text of the report (pure apart from reading the optional reports/*.csv)."""
    parts, toc, top = [], [], ""

    def add(title, *body, anchor):
        parts.append(H.section(title, *body, anchor=anchor))
        toc.append((anchor, title))

    if simulated:
        detail = ""
        try:
            detail = (Path(raw_dir) / SIMULATED_FILE).read_text(encoding="utf-8", errors="replace").strip()[:600]
        except OSError:
            pass
        top = (H.banner("SIMULATED DATA - these results are not measurements of any car or person", detail))
    if failed:  # said first: a reader must not take a page with holes for a whole one
        parts.append('<div class="failed" id="failed-items" role="alert"><strong>'
                     + H.esc(f"{len(failed)} figure(s) could not be drawn (the command exits with status 1 unless "
                               "--keep-going; the next run draws them again):")
                     + "</strong>" + H.bullets(f"{n}: {e}" for n, e in failed) + "</div>")
    effects = _effects(reports_dir)
    disc_figs = discrepancy_figures(reports_dir, effects)
    add("Findings", *findings_html(summ, effects, {**fig_html, **disc_figs}), anchor="findings")
    parts.append(H.paragraph(f"Ride-discomfort analysis of a four-post rig study (pipeline {__version__}). "
                             f"Tables from {out_dir}; raw folder {raw_dir if raw_dir is not None else '(not given)'}. "
                             "Every number in the Findings links to the table it came from (Tables and files)."))

    # counts
    kinds = [(f"runs: {k}", v) for k, v in c["runs_by_kind"].items()]
    items = [("runs", c["runs"]), *kinds, ("participants", c["participants"]), ("ratings", c["ratings"]),
             ("ratings recorded", c["ratings_recorded"]), ("ratings missing", c["ratings_missing"]),
             ("rejected", c["rejected"]), ("reported", c["reported"])]
    body = [H.key_values(items, id_prefix="count")]
    if c["by_stage"]:
        bs = pd.DataFrame([{"stage": s, **v} for s, v in sorted(c["by_stage"].items())])
        body.append(H.table(bs, caption="rejected and reported inputs by stage"))
    rej = t.get("rejected")
    if rej is not None and len(rej):
        body.append(H.collapsed(f"the first {min(len(rej), MAX_REJECTIONS)} rejections and their reasons "
                                f"({len(rej)} in rejected.parquet)",
                                H.table(rej[["stage", "severity", "source", "location", "reason"]],
                                        max_rows=MAX_REJECTIONS), open_=len(rej) <= 5))
    else:
        body.append(H.paragraph("No input was rejected or reported." if rej is not None
                                else "rejected.parquet not found."))
    add("Counts", *body, anchor="counts")

    # key tables
    st = _summary_table(summ)
    add("Summary per mode", H.table(st, flag="boundary") if len(st) else H.paragraph("summary.json not found.", "note"),
        H.paragraph("Most sensitive frequency: highest mean rating at the summary's reference seat RMS "
                    "(dci_by_frequency); contour: lowest seat RMS giving a mean rating of 3. Pooled slope: rating per "
                    "decade of seat RMS from the pooled mixed model, 95 % interval."), anchor="summary")
    fits = t.get("mixed_effects_fits")
    if fits is not None:
        cols = [c_ for c_ in ["mode", "scope", "frequency_hz", "status", "n_obs", "n_groups", "method", "converged",
                              "boundary", "boundary_components", "optimiser", "re_structure", "aic", "warnings",
                              "reason"] if c_ in fits.columns]
        flagged = fits[cols].copy()
        flagged["_flag"] = fits["status"].isin(["ok", "not converged"]) & (
            ~fits["converged"].astype(bool) | fits["boundary"].astype(bool))
        fc = fit_counts(fits)  # the statistics stage's line says the same numbers
        note = H.paragraph(f"{fc['fitted']} models fitted: {fc['not_converged']} not converged, {fc['on_boundary']} "
                           "with a variance on the boundary (highlighted); "
                           + (f"{fc['not_fitted']} not fitted ({fc['why_not_fitted']})." if fc["not_fitted"]
                              else "every model fitted."))
        add("Mixed-model fits", note,
            H.collapsed(f"every fit: {len(flagged)} models, their diagnostics (highlighted: not converged or on "
                        "the boundary)",
                        H.table(flagged.drop(columns="_flag").assign(flag=flagged["_flag"]), flag="flag")),
            anchor="fits")
    comp = t.get("measure_comparison")
    if comp is not None and len(comp):
        measure = (summ or {}).get("angular_measure", "seat_z")
        add("Pitch and roll: how much the findings depend on the angular measure",
            H.paragraph(f"The statistics read pitch and roll against [statistics] angular_measure = {measure}. "
                        "The same analyses under every measure: seat_z, the vertical seat RMS at the seat reference "
                        "point; iso_equivalent, the We-weighted seat rotation times ISO 2631-1's factors (pitch "
                        "0.40, roll 0.63 m/rad); total_value, the seat's vibration total value (ISO 2631-1 6.5). "
                        "Most sensitive frequency: highest mean rating at the sensitive acceleration (empty where "
                        "no participant reached it under that measure); contour: lowest acceleration giving the "
                        "contour rating, and its shape departure from the inverse ISO weighting (log10 RMS); "
                        "pooled slope: rating points per decade, 95 % interval. Heave is the same under all."),
            H.collapsed(f"the comparison table ({len(comp)} rows)",
                        H.table(comp.drop(columns=["sensitive_accel_ms2"], errors="ignore"))),
            anchor="angular-measure")
    ofx, ofits = t.get("ordinal_fixed"), t.get("ordinal_fits")
    if ofx is not None and ofits is not None and fits is not None:
        lin = t.get("mixed_effects_fixed")
        rows = []
        for mode in sorted(set(ofits["mode"])):
            def pooled(df, m=mode):
                r = df[(df["mode"] == m) & (df["scope"] == "pooled") & (df["term"] == "log10_accel")]
                return r.iloc[0] if len(r) else None
            lr, orow = (pooled(lin) if lin is not None else None), pooled(ofx)
            of = ofits[(ofits["mode"] == mode) & (ofits["scope"] == "pooled")]
            rows.append({"mode": mode,
                         "linear_slope_rating_per_decade": lr["estimate"] if lr is not None else None,
                         "linear_ci": f"{lr['ci_low']:.2f} to {lr['ci_high']:.2f}" if lr is not None else "",
                         "ordinal_slope_logits_per_decade": orow["estimate"] if orow is not None else None,
                         "ordinal_ci": f"{orow['ci_low']:.2f} to {orow['ci_high']:.2f}" if orow is not None else "",
                         "ordinal_random_effects": of["re_structure"].iloc[0] if len(of) else "",
                         "ordinal_participant_sd_logits": of["random_sd"].iloc[0] if len(of) else None,
                         "ordinal_status": of["status"].iloc[0] if len(of) else "no model"})
        oc = fit_counts(ofits)
        add("Ordinal models beside the linear ones",
            H.paragraph("The ratings are ordered categories; the cumulative-logit mixed models (thresholds on the "
                        "scale's steps, a slope on centred log10 seat acceleration, a random participant intercept "
                        "and, where the data support it, slope; adaptive Gauss-Hermite quadrature) use only their "
                        "order. Their slope is in logits per decade (the log odds of a higher rating), the linear "
                        "one in rating points per decade: compare signs, intervals and the ordering across modes, "
                        "not the numbers. "
                        f"{oc['fitted']} ordinal models fitted, {oc['not_converged']} not converged"
                        + (f", {oc['not_fitted']} not fitted ({oc['why_not_fitted']})." if oc["not_fitted"] else ".")),
            H.table(pd.DataFrame(rows)), anchor="ordinal")
    pr = t.get("predicted_dci")
    if pr is not None:
        source = "a SIMULATED study" if simulated else "this study's measurements"
        cols = ["mode", "frequency_hz", "road_input_ms2", "predicted_seat_rms_ms2", "thesis_seat_rms_ms2",
                "predicted_dci", "thesis_dci", "diff", "extrapolated", "note"]
        add("Predicted discomfort index vs the thesis (Tables 7.2-7.4)",
            H.paragraph(PREDICTED_REASON.format(source=source), "note"),
            H.collapsed(f"predicted DCI per mode and frequency ({len(pr)} rows; highlighted: extrapolated)",
                        H.table(pr[cols], flag="extrapolated")),
            anchor="predicted")
    for name in EXTRA_CSV:
        p = reports_dir / name
        if p.exists():
            try:
                mv = pd.read_csv(p)
                keep = [c_ for c_ in ["model", "mode", "quantity", "thesis", "ours", "unit", "rel_diff",
                                      "within_tolerance", "source"] if c_ in mv.columns]
                add("Dynamics models vs the thesis", H.paragraph(f"From reports/{name} (stage model-report)."),
                    H.collapsed(f"every compared quantity ({len(mv)} rows)", H.table(mv[keep] if keep else mv)),
                    anchor="model-vs-thesis")
            except (OSError, ValueError, pd.errors.ParserError) as exc:
                add("Dynamics models vs the thesis", H.paragraph(f"reports/{name} unreadable: {exc}", "note"),
                    anchor="model-vs-thesis")

    disc = discrepancy_section(reports_dir, skip=tuple(disc_figs))
    if disc:
        add("Model vs measurement: the discrepancy workflow", *disc, anchor="discrepancy")

    # figures
    inline = [n for n in FINDINGS_FIGURES if n in fig_html]
    fparts = []
    if inline:
        fparts.append(H.paragraph("Shown in the Findings above: " + ", ".join(inline) + "."))
    rest = {n: h for n, h in fig_html.items() if n not in inline}
    for mode in F.MODES:  # each mode's own figures together, then those of every mode
        mine = [h for n, h in rest.items() if n.endswith(f"_{mode}.png")]
        if mine:
            fparts.append(f"<h3>{H.esc(mode.capitalize())}</h3>" + '<div class="figure-grid">' + "".join(mine) + "</div>")
    common = [h for n, h in rest.items() if not any(n.endswith(f"_{m}.png") for m in F.MODES)]
    if common:
        fparts.append("<h3>All modes</h3>" + '<div class="figure-grid">' + "".join(common) + "</div>")
    if failed:
        fparts.insert(0, H.paragraph("Figures that could not be drawn: " +
                                     "; ".join(f"{n} ({e})" for n, e in failed), "note"))
    if not fig_html and not failed:
        fparts.append(H.paragraph("No figure: the statistics tables are missing.", "note"))
    add("Figures", *fparts, anchor="figures")

    add("Tables and files", H.paragraph("Every table and figure this page is built from, with its row count; "
                                        "hover a file for its provenance (stage, pipeline version, cache key, "
                                        "sources). Links are relative to this page."),
        _files_table(out_dir, reports_dir, fig_html), anchor="files")

    # provenance
    prov = _provenance_rows(out_dir)
    sprov = (summ or {}).get("provenance") or {}
    extra = H.paragraph(f"summary.json: stage {sprov.get('stage', '?')}, pipeline {sprov.get('pipeline_version', '?')}, "
                        f"cache key {str(sprov.get('cache_key', ''))[:12]}") if summ else ""
    add("Provenance", H.paragraph("Each table's provenance (Parquet metadata key 'pipeline'): the stage and pipeline "
                                  "version that wrote it, how many source files it was computed from and a digest "
                                  "of their SHA-256, and its parameters."), H.table(prov), extra, anchor="provenance")
    title = "Ride-discomfort study report" + (" - SIMULATED DATA" if simulated else "")
    return H.page(title, parts, toc=toc, top=top, meta={"pipeline-cache-key": key, "pipeline-version": __version__,
                                               "simulated": "yes" if simulated else "no"},
                  body_class="simulated" if simulated else "",
                  print_header="SIMULATED DATA - not measurements of any car or person" if simulated else "")


#: the files the Findings link to that are not Parquet tables of TABLES: anchor -> (file, folder, what)
LINKED_FILES = {"summary": ("summary.json", "out", "the study's headline numbers"),
                "effects": (EFFECTS, "reports", "the discrepancy workflow's answer")}


def _effects(reports_dir: Path) -> dict | None:
    try:
        return json.loads((Path(reports_dir) / EFFECTS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _files_table(out_dir: Path, reports_dir: Path, fig_html: dict[str, str]) -> str:
    """One row per table, summary, effects file and figure: ``id="table-<name>"`` (what the Findings link
    to), a link relative to the page, the row count, provenance in the link's tooltip and a line."""
    rows = []

    def row(anchor: str, label: str, path: Path, n_rows: str, prov: dict | None, what: str) -> None:
        href = os.path.relpath(path, reports_dir)
        if prov:
            srcs = prov.get("sources", [])
            tip = (f"stage {prov.get('stage', '?')}, pipeline {prov.get('pipeline_version', '?')}, cache key "
                   f"{str(prov.get('cache_key', ''))[:12]}, {len(srcs)} source file(s)")
        else:
            tip = "sha256 " + (sha256_file(path)[:12] if path.exists() else "(not written)")
        link = (f'<a href="{H.esc(href)}" title="{H.esc(tip)}">{H.esc(label)}</a>' if path.exists()
                else f"{H.esc(label)} (not written)")
        rows.append(f'<tr id="table-{H.esc(anchor)}"><td>{link}</td><td class="num">{H.esc(n_rows)}</td>'
                    f"<td>{H.esc(what)}</td><td>{H.esc(tip)}</td></tr>")

    for t in TABLES:
        p = out_dir / f"{t}.parquet"
        n = str(pq.ParquetFile(p).metadata.num_rows) if p.exists() else ""
        row(t, p.name, p, n, read_provenance(p) if p.exists() else None, "table")
    for anchor, (name, folder, what) in LINKED_FILES.items():
        row(anchor, name, (out_dir if folder == "out" else reports_dir) / name, "", None, what)
    keys = _read_figure_keys(reports_dir / FIGURES)
    for name in fig_html:
        p = reports_dir / FIGURES / name
        inputs = next((v for k, v in FIGURE_INPUTS.items() if name.startswith(k)), ())
        tip_prov = {"stage": STAGE, "pipeline_version": __version__, "cache_key": keys.get(name, ""),
                    "sources": list(inputs)}
        row(f"figure-{name}", f"figures/{name}", p, "", tip_prov, "figure from " + (", ".join(inputs) or "every table"))
    head = "<thead><tr><th>file</th><th>rows</th><th>what</th><th>provenance</th></tr></thead>"
    return H.collapsed(f"{len(rows)} files", f'<table>{head}<tbody>{"".join(rows)}</tbody></table>', open_=True)


def discrepancy_figures(reports_dir: Path, doc: dict | None) -> dict[str, str]:
    """The discrepancy figure the Findings show (the gap per path), by file name."""
    out = {}
    for f in (doc or {}).get("files", []):
        png = Path(reports_dir) / Path(EFFECTS).parent / f
        if Path(f).name == "gap_by_path.png" and png.exists():
            out[Path(f).name] = H.figure(png.read_bytes(), discrepancy_caption(doc, Path(f).stem), name=Path(f).name,
                                         file=f"{Path(EFFECTS).parent}/{f}")
    return out


def discrepancy_section(reports_dir: Path, skip: tuple[str, ...] = ()) -> list[str]:
    """The HTML parts of the discrepancy section from ``reports/discrepancy/effects.json`` ([] if absent);
    ``skip``: figure file names shown elsewhere (in the Findings)."""
    from pipeline.discrepancy.report import alternative_text, explanation_text, parameter_text

    path = Path(reports_dir) / EFFECTS
    if not path.exists():
        return []
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return [H.paragraph(f"{EFFECTS} unreadable: {exc}", "note")]
    bg, fg, noise = doc["baseline_gap"], doc["final_gap"], doc["noise"]
    parts = [H.paragraph(
        "The integrated 10-DOF model (Table 7.1) against the measured characterisation (ballast on the seat): "
        "gap = RMS of ln(|H_measured| / |H_model|) over all points. Structural effects, drifts of nominal "
        "parameters and the measurement's calibration gains (of a mode's reference or of one path: an artefact, "
        "reported as one) compete on one information criterion (BIC, every free parameter counted), searched with a "
        "beam of partial explanations and backward elimination; each accepted effect passed a "
        "bootstrap-calibrated significance threshold and a held-out test (pipeline.discrepancy). A parameter is "
        "identified when its 95 % interval spans at most half its plausible range; alternatives within the "
        "stated BIC margin are indistinguishable on these data."),
        H.key_values([("verdict", doc["verdict"]), ("noise level (ln units, " + str(noise["method"]) + ")",
                                                     f"{noise['level']:.4f}"),
                      ("gap, baseline", f"{bg['gap']:.4f} ({bg['ratio']:.1f} x noise)"),
                      ("gap, final", f"{fg['gap']:.4f} ({fg['ratio']:.1f} x noise)"),
                      ("indistinguishable explanations", "; ".join(
                          explanation_text(a) for a in doc.get("alternative_explanations", [])) or "none"),
                      ("points", doc.get("n_points")), ("runtime (s)", f"{doc.get('runtime_s', 0):.0f}")],
                     id_prefix="discrepancy")]
    rows = []
    for i, st in enumerate(doc.get("steps", []), 1):
        ps = "; ".join(parameter_text(p) for p in st["parameters"])
        alts = "; ".join(alternative_text(a) for a in st.get("alternatives", []))
        what = {"structural": "vehicle: structural", "drift": "vehicle: nominal value off",
                "artefact": "measurement artefact, not the vehicle"}.get(st.get("kind"), "")
        rows.append({"step": i, "effect": st["effect"], "kind": what, "parameters": ps,
                     "gap_before": st["gap_before"]["gap"], "gap_after": st["gap_after"]["gap"],
                     "indistinguishable alternatives": alts or "none",
                     "partial": (f"yes: {', '.join(st.get('remaining', [])[:4])}" if st.get("partial") else "no")})
    if rows:
        parts.append(H.table(pd.DataFrame(rows), digits=4,
                             caption="accepted effects, largest contribution first, with 95 % intervals"))
    parts.append(H.paragraph(f"{len(doc.get('rejected', []))} candidate evaluations rejected, each with its reason, "
                             f"in {EFFECTS}."))
    figs = []
    if skip:
        parts.append(H.paragraph("Shown in the Findings above: " + ", ".join(skip) + "."))
    for f in doc.get("files", []):
        if f.endswith(".png") and Path(f).name not in skip:
            png = path.parent / f
            if png.exists():
                figs.append(H.figure(png.read_bytes(), discrepancy_caption(doc, Path(f).stem),
                                     name=Path(f).name, file=f"{Path(EFFECTS).parent}/{f}"))
    if figs:
        parts.append('<div class="figure-grid">' + "".join(figs) + "</div>")
    return parts


def _path_gap(gap: dict, mode: str, path: str) -> float | None:
    """A path's gap in ``effects.json``'s ``by_path`` (keyed ``mode path`` or ``mode:path``)."""
    for k, v in (gap.get("by_path") or {}).items():
        if k.replace(":", " ").split() == [mode, path]:
            return v
    return None


def discrepancy_caption(doc: dict, stem: str) -> str:
    """What a discrepancy figure shows and how to read it, with the verdict on its path (``effects.json``)."""
    noise = doc["noise"]["level"]
    if stem == "gap_by_path":
        return ("The gap per path - the RMS over frequencies of ln(|H_measured| / |H_model|) - of the nominal model "
                "and after each accepted effect (bars, log scale), against the noise level (dashed line): a bar "
                f"near the line is explained to within the measurement's noise ({noise:.4f} ln units). Verdict: "
                f"{doc.get('verdict', '')}.")
    mode, _, rest = stem.partition("_")
    path = rest.replace("_re_", "/")
    before, after = _path_gap(doc["baseline_gap"], mode, path), _path_gap(doc["final_gap"], mode, path)
    on_path = (f" On this path the gap went from {before:.3f} to {after:.3f} ({before / noise:.1f} to "
               f"{after / noise:.1f} x noise)." if before is not None and after is not None and noise else "")
    return (f"{mode.capitalize()}, {path}: measured transmissibility magnitude (points, one colour per amplitude "
            "level), the nominal integrated 10-DOF model (dashed) and the final model with the named effects "
            "(solid); below, the log residual ln(measured / model) of both, with the noise band of +-2 sigma "
            f"(grey): a solid line inside the band is explained.{on_path} Verdict of the study: "
            f"{doc.get('verdict', '')}.")
