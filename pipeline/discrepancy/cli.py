"""``python -m pipeline discrepancy --measured FILE --occupant human|ballast:51|none --out DIR [--seed N]``.

``add_subcommands(subparsers)`` registers the subcommand; its ``func`` takes
the argparse Namespace and returns an exit code: 0 when the workflow ran
(whatever the verdict), 2 on a bad input (reason on stderr).  The work is
the ``discrepancy`` stage (:mod:`pipeline.stages.discrepancy`), which ``all``
runs on the study's characterisation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("discrepancy",
                              help="find where model and measured transmissibility disagree, name the missing effect")
    p.add_argument("--measured", required=True, type=Path,
                   help="transmissibility.parquet (ETL; characterisation rows) or CSV mode,path,frequency_hz,magnitude")
    p.add_argument("--raw", type=Path, default=None,
                   help="raw study folder: defaults from its study.toml [discrepancy] (the options below win)")
    p.add_argument("--occupant", default=None, help="human | ballast:<kg> | none (default ballast:51)")
    p.add_argument("--out", required=True, type=Path, help="output folder for effects.json, tables, figures")
    p.add_argument("--seed", type=int, default=0, help="seed of the parametric bootstrap")
    p.add_argument("--bootstrap", type=int, default=None, help="parametric-bootstrap replicates (default 19)")
    p.add_argument("--max-effects", type=int, default=None, help="at most this many effects (default 3)")
    p.add_argument("--all-rows", action="store_true", help="use every row of an ETL table, not only characterisation")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--force", action="store_true", help="recompute even if input and settings have not changed")
    p.set_defaults(func=cmd_discrepancy)


def cmd_discrepancy(args) -> int:
    from pipeline import config as config_mod
    from pipeline.errors import InputError
    from pipeline.stages import discrepancy as stage

    try:
        cfg = config_mod.load(args.raw) if args.raw is not None else config_mod.StudyConfig()
        stage.run_configured(args.measured, args.out, cfg, force=args.force, raw=args.raw, occupant=args.occupant,
                             n_bootstrap=args.bootstrap, seed=args.seed, max_effects=args.max_effects,
                             all_rows=args.all_rows, figures=not args.no_figures)
    except InputError as e:
        print(f"discrepancy: {e}", file=sys.stderr)
        return 2
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipeline.discrepancy.cli")
    sub = ap.add_subparsers(dest="command", required=True)
    add_subcommands(sub)
    a = ap.parse_args(["discrepancy", *(argv if argv is not None else sys.argv[1:])])
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
