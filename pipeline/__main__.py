"""Command line: ``python -m pipeline STAGE --raw DIR --out DIR``.

One subcommand per stage (``extract``, ``metrics``, ``transmissibility``,
``ratings``, ``statistics``), ``all`` for every stage in order, ``check``
(summary statistics against an expected file), the dynamics commands
(``models``, ``modes``, ``frf``, ``model-report``), the simulated studies
(``simulate-study``, and the closed-form ``toy-study`` fixture) and the
model-measurement ``discrepancy`` workflow. Exit status: 0 on success,
1 when ``--strict`` and something was rejected, 2 on a usage or input error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from pipeline import __version__, config as config_mod
from pipeline.errors import InputError
from pipeline.io.layout import discover
from pipeline.parallel import EXECUTORS
from pipeline.stages import extract, metrics, ratings, report, statistics, transmissibility
from pipeline.stages.common import REJECTED, summary

ETL_STAGES = ("extract", "metrics", "transmissibility", "ratings")
ALL_STAGES = ETL_STAGES + ("statistics", "model-report", "discrepancy", "report")


def _common(p: argparse.ArgumentParser, *, raw=True) -> None:
    if raw:
        p.add_argument("--raw", type=Path, default=Path("data/raw"), help="raw study folder (read only)")
    p.add_argument("--out", type=Path, default=Path("data/processed"), help="folder for the Parquet tables")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--executor", choices=EXECUTORS, default="process", help="process pool or an existing Dask cluster")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, with --executor dask")
    p.add_argument("--strict", action="store_true", help="exit 1 if anything was rejected")
    p.add_argument("--force", action="store_true", help="recompute even if the inputs have not changed")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pipeline {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, help_ in [("extract", "read Dynosoft exports -> runs, channels, signals"),
                        ("metrics", "ISO 2631-1 metrics per run, channel and weighting"),
                        ("transmissibility", "H1 transmissibility at each run's stimulus frequency"),
                        ("ratings", "rating sheets + participants -> ratings joined to seat metrics"),
                        ("statistics", "discomfort curves, mixed-effects models, psychophysics, summary.json"),
                        ("report", "predicted discomfort, figures and the self-contained reports/index.html"),
                        ("all", "every stage in order")]:
        p = sub.add_parser(name, help=help_)
        _common(p)
        if name in ("metrics", "all"):
            p.add_argument("--weightings", type=config_mod.parse_weightings, default=None,
                           help="weightings for every channel, e.g. Wk,Wd,We (default: Wk vertical, Wd x/y, We angular)")
        if name in ("all", "report"):
            p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for reports and figures")
            p.add_argument("--p20-ratings", type=Path, default=None,
                           help="ratings.parquet of P20 simulated alone, for a simulated study without P20")
        p.set_defaults(func=run_stages, stages=ALL_STAGES if name == "all" else (name,))
    p = sub.add_parser("check", help="compare a run's summary.json with an expected one; exit 1 on a difference")
    p.add_argument("--expected", type=Path, required=True, help="the expected summary.json")
    p.add_argument("--out", type=Path, default=Path("data/processed"), help="folder holding this run's summary.json")
    p.set_defaults(func=lambda a: statistics.check(a.out / "summary.json", a.expected))
    p = sub.add_parser("toy-study", help="write a small SIMULATED study with analytically known answers")
    p.add_argument("--out", type=Path, default=Path("data/raw"))
    p.add_argument("--participants", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.set_defaults(func=run_toy_study)
    from pipeline.discrepancy.cli import add_subcommands as discrepancy_commands
    from pipeline.dynamics.cli import add_subcommands as dynamics_commands
    from pipeline.simulate.cli import add_subcommands as simulate_commands

    dynamics_commands(sub)
    simulate_commands(sub)
    discrepancy_commands(sub)
    return parser


def run_toy_study(args: argparse.Namespace) -> int:
    from pipeline.simulate.toy import BANNER, write_toy_study

    if args.participants < 1:
        raise InputError("--participants", "", "must be at least 1")
    done = write_toy_study(args.out, participants=args.participants, seed=args.seed)
    print(f"toy-study: {done['exports']} exports, {done['participants']} participants written to {args.out}")
    print(BANNER)
    return 0


def run_stages(args: argparse.Namespace) -> int:
    layout = discover(args.raw)
    cfg = config_mod.load(args.raw)
    args.out.mkdir(parents=True, exist_ok=True)
    par = dict(jobs=args.jobs, executor=args.executor, scheduler=args.scheduler)
    for stage in args.stages:
        if stage in ETL_STAGES[1:] and not (args.out / "runs.parquet").exists():
            raise InputError(str(args.out / "runs.parquet"), "", "not found: run `python -m pipeline extract` first")
        if stage == "extract":
            extract.run(layout, args.out, **par)
        elif stage == "metrics":
            metrics.run(args.out, cfg, weightings=getattr(args, "weightings", None), force=args.force, **par)
        elif stage == "transmissibility":
            transmissibility.run(args.out, cfg, force=args.force, **par)
        elif stage == "ratings":
            ratings.run(layout, args.out, force=args.force)
        elif stage == "statistics":
            if not (args.out / "ratings.parquet").exists():
                raise InputError(str(args.out / "ratings.parquet"), "", "not found: run `python -m pipeline ratings` first")
            statistics.run(args.out, cfg, force=args.force, jobs=args.jobs)
        elif stage == "model-report":
            from pipeline.dynamics.compare import write_report

            paths = write_report(args.reports)
            summary("model-report", tables_written=" ".join(p.name for p in paths))
        elif stage == "discrepancy":
            from pipeline.stages import discrepancy as discrepancy_stage

            discrepancy_stage.run_configured(args.out / discrepancy_stage.INPUT,
                                             args.reports / discrepancy_stage.FOLDER, cfg, force=args.force,
                                             raw=args.raw)
        elif stage == "report":
            report.run(args.raw, args.out, args.reports, cfg, force=args.force, p20_ratings=args.p20_ratings)
    rejected = pd.read_parquet(args.out / REJECTED) if (args.out / REJECTED).exists() else pd.DataFrame()
    if len(rejected):
        counts = rejected.groupby(["stage", "severity"]).size()
        print("rejected.parquet: " + ", ".join(f"{s} {sev} {n}" for (s, sev), n in counts.items()))
    if args.strict and len(rejected):
        print(f"--strict: {len(rejected)} rejected or reported inputs (see {args.out / REJECTED})", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
