"""The stage registry: the one map of the data flow.

Every stage declares what it reads (``inputs``), what it writes
(``outputs``), the ``study.toml`` section it reads (``config``) and the run
settings it takes (``settings``), after MNE-BIDS-Pipeline's steps. One
registry, :data:`STAGES` in the order of the flow, drives
``python -m pipeline <stage>``, ``python -m pipeline all``, and the
Makefile's stage targets (``tests/stages/test_registry.py`` checks the
Makefile against it). No stage calls another: each reads the tables earlier
stages wrote.

Paths in ``inputs`` and ``outputs`` are ``raw:`` (the raw study folder, read
only), ``out:`` (the processed tables) or ``reports:`` (reports and figures);
an input ending in ``?`` is read when it exists. ``out:rejected.parquet`` is
the ledger of rejected inputs every stage adds its own rows to.
A stage's ``main(ctx)`` takes a :class:`StageContext` and returns a
:class:`StageResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pipeline.config import StudyConfig
from pipeline.io.layout import RawLayout

#: The run settings a stage may take (command-line flags of its subcommand and of ``all``).
SETTINGS = {
    "jobs": "worker processes (default: every core)",
    "executor": "process pool, or an existing Dask cluster (--executor dask --scheduler ADDR)",
    "force": "recompute even if the inputs have not changed",
    "verify": "re-hash every export (do not trust signals/manifest.json's size and modification time)",
    "weightings": "weightings for every channel, e.g. Wk,Wd,We",
    "keep_going": "exit 0 even when a figure or table of the stage failed (it is still listed)",
    "p20_ratings": "ratings.parquet of P20 simulated alone, for a simulated study without P20",
}


@dataclass(frozen=True)
class StageContext:
    """Everything a stage may use: the folders, the study's settings and the run settings."""

    raw: Path
    out: Path
    reports: Path
    layout: RawLayout
    config: StudyConfig
    jobs: int | None = None
    executor: str = "process"
    scheduler: str | None = None
    force: bool = False
    verify: bool = False
    weightings: tuple[str, ...] | None = None
    keep_going: bool = False
    p20_ratings: Path | None = None


@dataclass
class StageResult:
    """What a stage says back: whether it was up to date, and any item (figure, table) that failed."""

    skipped: bool = False
    failed: list[tuple[str, str]] = field(default_factory=list)  # (item, reason)
    details: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Stage:
    name: str
    help: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    main: Callable[[StageContext], StageResult]
    config: str | None = None  # the study.toml section it reads
    settings: tuple[str, ...] = ("force",)

    def required(self) -> list[str]:
        """The processed tables (``out:`` inputs not marked optional with ``?``) that must exist before it runs."""
        return [p[4:] for p in self.inputs if p.startswith("out:") and not p.endswith("?") and not p.endswith("/")
                and p != LEDGER]

    def producers(self) -> list[str]:
        """The stages whose outputs this stage reads (its edges in the flow). ``rejected.parquet`` is the
        ledger every stage adds its own rows to: it carries no edge of its own."""
        mine = {p.rstrip("?") for p in self.inputs} - {LEDGER}
        return [s.name for s in STAGES if s is not self and mine & set(s.outputs)]


def _extract(ctx: StageContext) -> StageResult:
    from pipeline.stages import extract

    res = extract.run(ctx.layout, ctx.out, jobs=ctx.jobs, executor=ctx.executor, scheduler=ctx.scheduler,
                      config=ctx.config, verify=ctx.verify, force=ctx.force)
    return StageResult(skipped=bool(res.get("skipped")))


def _metrics(ctx: StageContext) -> StageResult:
    from pipeline.stages import metrics

    res = metrics.run(ctx.out, ctx.config, weightings=ctx.weightings, force=ctx.force, jobs=ctx.jobs,
                      executor=ctx.executor, scheduler=ctx.scheduler)
    return StageResult(skipped=bool(res.get("skipped")))


def _transmissibility(ctx: StageContext) -> StageResult:
    from pipeline.stages import transmissibility

    res = transmissibility.run(ctx.out, ctx.config, force=ctx.force, jobs=ctx.jobs, executor=ctx.executor,
                               scheduler=ctx.scheduler)
    return StageResult(skipped=bool(res.get("skipped")))


def _ratings(ctx: StageContext) -> StageResult:
    from pipeline.stages import ratings

    res = ratings.run(ctx.layout, ctx.out, force=ctx.force)
    return StageResult(skipped=bool(res.get("skipped")))


def _statistics(ctx: StageContext) -> StageResult:
    from pipeline.stages import statistics

    res = statistics.run(ctx.out, ctx.config, force=ctx.force, jobs=ctx.jobs)
    return StageResult(skipped=bool(res.get("skipped")))


def _predicted(ctx: StageContext) -> StageResult:
    from pipeline.stages import predicted

    res = predicted.run(ctx.out, force=ctx.force)
    return StageResult(skipped=bool(res.get("skipped")))


def _model_report(ctx: StageContext) -> StageResult:
    from pipeline.dynamics.compare import write_report
    from pipeline.stages.common import summary

    paths = write_report(ctx.reports)
    summary("model-report", tables_written=" ".join(p.name for p in paths))
    return StageResult()


def _discrepancy(ctx: StageContext) -> StageResult:
    from pipeline.stages import discrepancy

    res = discrepancy.run_configured(ctx.out / discrepancy.INPUT, ctx.reports / discrepancy.FOLDER, ctx.config,
                                     force=ctx.force, raw=ctx.raw)
    return StageResult(skipped=bool(res.get("skipped")))


def _report(ctx: StageContext) -> StageResult:
    from pipeline.stages import report

    res = report.run(ctx.raw, ctx.out, ctx.reports, ctx.config, force=ctx.force, p20_ratings=ctx.p20_ratings)
    return StageResult(skipped=bool(res.get("skipped")), failed=list(res.get("failed", [])))


LEDGER = "out:rejected.parquet"
# pipeline.stages.statistics.TABLES, written out so that the command line starts without the statistics
# libraries (tests/stages/test_registry.py checks that the two agree)
_STATS_TABLES = ("discomfort_curves", "dci_by_frequency", "mixed_effects_fixed", "mixed_effects_variance",
                 "mixed_effects_fits", "mixed_effects_residuals", "mixed_effects_random", "power_law", "contours", "measure_comparison", "ordinal_fixed",
                 "ordinal_thresholds", "ordinal_fits")

STAGES: tuple[Stage, ...] = (
    Stage("extract", "read Dynosoft exports and rig recordings -> runs, channels, signals (and each run's metric and "
                     "transmissibility rows, in the same pass)",
          inputs=("raw:dynosoft/**/*.xml", "raw:recordings/**/*", "raw:channels.toml?", "raw:runs.csv?",
                  "raw:ratings/*", "raw:study.toml?"),
          outputs=("out:runs.parquet", "out:channels.parquet", "out:signals/", "out:rejected.parquet"),
          main=_extract, config="metrics", settings=("jobs", "executor", "verify", "force")),
    Stage("metrics", "ISO 2631-1 metrics per run, channel and weighting",
          inputs=("out:runs.parquet", "out:signals/", "raw:study.toml?"),
          outputs=("out:trial_metrics.parquet", "out:rejected.parquet"),
          main=_metrics, config="metrics", settings=("jobs", "executor", "force", "weightings")),
    Stage("transmissibility", "H1 transmissibility at each run's stimulus frequency",
          inputs=("out:runs.parquet", "out:signals/", "raw:study.toml?"),
          outputs=("out:transmissibility.parquet", "out:rejected.parquet"),
          main=_transmissibility, config="design", settings=("jobs", "executor", "force")),
    Stage("ratings", "rating sheets + participants -> ratings joined to seat metrics",
          inputs=("raw:ratings/*", "raw:participants.csv", "out:runs.parquet", "out:trial_metrics.parquet",
                  LEDGER),
          outputs=("out:ratings.parquet", "out:rejected.parquet"),
          main=_ratings),
    Stage("statistics", "discomfort curves, mixed-effects models, psychophysics, summary.json",
          inputs=("out:ratings.parquet", "raw:study.toml?", LEDGER),
          outputs=(*(f"out:{t}.parquet" for t in _STATS_TABLES), "out:summary.json", "out:rejected.parquet"),
          main=_statistics, config="statistics", settings=("jobs", "force")),
    Stage("predicted", "the 10-DOF model's seat response read through the discomfort curves (Tables 7.2-7.4)",
          inputs=("out:discomfort_curves.parquet",),
          outputs=("out:predicted_dci.parquet",), main=_predicted),
    Stage("model-report", "the thesis's models against its printed numbers",
          inputs=(), outputs=("reports:model_vs_thesis.csv", "reports:model_vs_thesis.md",
                              "reports:model_vs_measured.csv"),
          main=_model_report, settings=()),
    Stage("discrepancy", "where the model and the measured characterisation disagree, and which effects explain it",
          inputs=("out:transmissibility.parquet", "raw:study.toml?", "raw:SIMULATED.txt?"),
          outputs=("reports:discrepancy/",), main=_discrepancy, config="discrepancy"),
    Stage("report", "figures and the self-contained reports/index.html",
          # whatever of these exists: a missing table leaves its section with a note
          inputs=("raw:SIMULATED.txt?", "out:runs.parquet?", "out:transmissibility.parquet?",
                  "out:ratings.parquet?", LEDGER, *(f"out:{t}.parquet?" for t in _STATS_TABLES),
                  "out:summary.json?", "out:predicted_dci.parquet?", "reports:model_vs_thesis.csv?",
                  "reports:discrepancy/?"),
          outputs=("reports:figures/", "reports:index.html"),
          main=_report, settings=("force", "keep_going", "p20_ratings")),
)

BY_NAME = {s.name: s for s in STAGES}


def stage(name: str) -> Stage:
    return BY_NAME[name]


def markdown_rows() -> list[str]:
    """The registry as the README's table rows (stage | reads | writes | study.toml | settings)."""
    def cell(paths):
        return ", ".join(f"`{p}`" for p in paths if p != LEDGER) or "-"
    return [f"| {s.name} | {cell(s.inputs)} | {cell(s.outputs)} | {s.config or '-'} | "
            f"{', '.join(s.settings) or '-'} |" for s in STAGES]
