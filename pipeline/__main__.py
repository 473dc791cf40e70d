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
from pipeline.stages import statistics
from pipeline.stages.common import REJECTED, read_rejected
from pipeline.stages.registry import SETTINGS, STAGES, StageContext
from pipeline.tables import WriteError

FOLDERS = {
    "raw": (Path("data/raw"), "raw study folder (read only)"),
    "out": (Path("data/processed"), "folder for the Parquet tables"),
    "reports": (Path("reports"), "folder for reports and figures"),
}


def _setting_flags(p: argparse.ArgumentParser, settings) -> None:
    """The flags of the run settings a stage takes (``pipeline.stages.registry.SETTINGS``): one meaning each."""
    for name in settings:
        flag, help_ = f"--{name.replace('_', '-')}", SETTINGS[name]
        if name == "jobs":
            p.add_argument(flag, type=int, default=None, help=help_)
        elif name == "executor":
            p.add_argument(flag, choices=EXECUTORS, default="process", help=help_)
            p.add_argument("--scheduler", default=None, help="Dask scheduler address, with --executor dask")
        elif name == "weightings":
            p.add_argument(flag, type=config_mod.parse_weightings, default=None,
                           help=help_ + " (default: Wk vertical, Wd x/y, We angular)")
        elif name == "p20_ratings":
            p.add_argument(flag, type=Path, default=None, help=help_)
        else:
            p.add_argument(flag, action="store_true", help=help_)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pipeline {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # one subcommand per stage of the registry, and `all`: every stage in the registry's order
    for st in (*STAGES, None):
        p = sub.add_parser(st.name if st else "all", help=st.help if st else "every stage in order")
        for folder, (default, help_) in FOLDERS.items():
            p.add_argument(f"--{folder}", type=Path, default=default, help=help_)
        p.add_argument("--strict", action="store_true", help="exit 1 if anything was rejected or reported")
        settings = st.settings if st else [k for k in SETTINGS if any(k in x.settings for x in STAGES)]
        _setting_flags(p, settings)
        p.set_defaults(func=run_stages, stages=(st,) if st else STAGES)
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
    """Run the chosen stages of the registry in order; exit status as :func:`main` says."""
    names = {st.name for st in args.stages}
    needs_raw = any(p.startswith("raw:") and not p.endswith("?") for st in args.stages for p in st.inputs)
    layout = discover(args.raw) if needs_raw or args.raw.exists() else None  # model-report needs no study
    if layout is not None:
        # every problem of the layout before any work: no silent empty run, no hour of extract before it
        require_inputs(layout, exports="extract" in names, sheets="ratings" in names)
        require_outside(args.raw, out=args.out, reports=args.reports)
    cfg = config_mod.load(args.raw) if layout is not None else config_mod.StudyConfig()
    args.out.mkdir(parents=True, exist_ok=True)
    ctx = StageContext(raw=args.raw, out=args.out, reports=args.reports, layout=layout, config=cfg,
                       **{k: getattr(args, k) for k in ("jobs", "executor", "scheduler", "force", "verify", "weightings",
                                                         "keep_going", "p20_ratings") if hasattr(args, k)})
    failed = []
    for st in args.stages:
        for table in st.required():
            if not (args.out / table).exists():
                producer = next(x.name for x in STAGES if f"out:{table}" in x.outputs)
                raise InputError(str(args.out / table), "", f"not found: run `python -m pipeline {producer}` first")
        failed += [(st.name, item, why) for item, why in st.main(ctx).failed]
    rejected = read_rejected(args.out)
    if len(rejected):
        counts = rejected.groupby(["stage", "severity"]).size()
        print(f"{args.out / REJECTED}: " + ", ".join(f"{s} {sev} {n}" for (s, sev), n in counts.items())
              + " (every reason is there)")
    for stage_name, item, why in failed:
        print(f"{stage_name}: FAILED {item}: {why}", file=sys.stderr)
    if failed and not getattr(args, "keep_going", False):
        print(f"{len(failed)} item(s) failed (listed above and at the top of the report); everything else was "
              "written. --keep-going exits 0 all the same.", file=sys.stderr)
        return 1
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
