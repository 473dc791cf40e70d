"""Command line: ``python -m pipeline STAGE --raw DIR --out DIR``.

One subcommand per stage (``extract``, ``metrics``, ``transmissibility``,
``ratings``, ``statistics``), ``all`` for every stage in order, ``check``
(summary statistics against an expected file), the dynamics commands
(``models``, ``modes``, ``frf``, ``model-report``), the simulated studies
(``simulate-study``, the only command that writes a raw folder, and
``raw-status``) and the model-measurement ``discrepancy`` workflow. Exit
status: 0 on success, 1 when ``--strict`` and something was rejected, 2 on a
usage or input error, 3 when an output could not be written.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


from pipeline import __version__, config as config_mod
from pipeline.errors import InputError
from pipeline.io.layout import discover, require_inputs, require_outside
from pipeline.parallel import EXECUTORS
from pipeline.stages import extract, metrics, ratings, report, statistics, transmissibility
from pipeline.stages.common import REJECTED, read_rejected, summary
from pipeline.tables import WriteError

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
    p = sub.add_parser("raw-status", help="what `make all` may do with a raw folder: read it, or simulate a study "
                                          "into it (only the default folder, only when empty); exit 2 if unusable")
    p.add_argument("--raw", type=Path, default=Path("data/raw"), help="raw study folder (read only)")
    p.add_argument("--default", action="store_true",
                   help="the folder is the project's default data/raw, not one the user named: a missing or "
                        "empty one may then receive a SIMULATED study")
    p.set_defaults(func=run_raw_status)
    from pipeline.discrepancy.cli import add_subcommands as discrepancy_commands
    from pipeline.dynamics.cli import add_subcommands as dynamics_commands
    from pipeline.simulate.cli import add_subcommands as simulate_commands

    dynamics_commands(sub)
    simulate_commands(sub)
    discrepancy_commands(sub)
    return parser


def run_raw_status(args: argparse.Namespace) -> int:
    """Print ``study`` or ``simulate`` on stdout (what the Makefile reads) and why on stderr."""
    from pipeline.io.layout import raw_status

    status = raw_status(args.raw, default=args.default)
    print(f"raw-status: {status.description}", file=sys.stderr)
    print(status.action)
    return 0


def run_stages(args: argparse.Namespace) -> int:
    layout = discover(args.raw)
    # every problem of the layout before any work: no silent empty run, no hour of extract before it
    require_inputs(layout, exports="extract" in args.stages, sheets="ratings" in args.stages)
    require_outside(args.raw, out=args.out, reports=getattr(args, "reports", None))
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
    rejected = read_rejected(args.out)
    if len(rejected):
        counts = rejected.groupby(["stage", "severity"]).size()
        print(f"{args.out / REJECTED}: " + ", ".join(f"{s} {sev} {n}" for (s, sev), n in counts.items())
              + " (every reason is there)")
    if args.strict and len(rejected):
        print(f"--strict: {len(rejected)} rejected or reported inputs (see {args.out / REJECTED})", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; exit status 0 ok, 1 ``--strict`` with rejections (or a check that differs),
    2 bad usage or input (named), 3 an output that could not be written (disk full, permission)."""
    try:
        args = build_parser().parse_args(argv)
        try:
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe is found here, inside the handler, not at interpreter exit
            return code
        except InputError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        except FileNotFoundError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        except BrokenPipeError:
            raise
        except WriteError as err:
            print(f"error: cannot write {err.filename}: {err.strerror} (the tables written before are intact)",
                  file=sys.stderr)
            return 3
        except OSError as err:  # not a bad input (readers name those): the machine's, e.g. a folder we may not use
            print(f"error: {err} (the tables written before are intact)", file=sys.stderr)
            return 3
    except BrokenPipeError:
        # the reader of our output went away (e.g. `| head`): stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
