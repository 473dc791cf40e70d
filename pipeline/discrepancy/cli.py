"""``python -m pipeline discrepancy-table --measured FILE --reports DIR [--occupant ...] [--seed N]``.

The model-measurement workflow on any measured table (the ETL's
``transmissibility.parquet`` or a CSV), outside a study's stages.
``add_subcommands(subparsers)`` registers the subcommand; its ``func`` takes
the argparse Namespace and returns 0 when the workflow ran (whatever the
verdict); a bad input raises :class:`~pipeline.errors.InputError` for the one
handler in ``pipeline/__main__.py``. The work is the ``discrepancy`` stage's
(:mod:`pipeline.stages.discrepancy`), which ``all`` runs on the study's characterisation.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.config import DEFAULT_CHARACTERISATION_OCCUPANT


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("discrepancy-table",
                              help="the discrepancy workflow on any measured table (the stage `discrepancy` runs it "
                                   "on a study)")
    p.add_argument("--measured", required=True, type=Path,
                   help="transmissibility.parquet (ETL; characterisation rows) or CSV mode,path,frequency_hz,magnitude")
    p.add_argument("--raw", type=Path, default=None,
                   help="raw study folder: defaults from its study.toml [discrepancy] (the options below win)")
    p.add_argument("--occupant", default=None,
                   help=f"human | ballast:<kg> | none (default {DEFAULT_CHARACTERISATION_OCCUPANT})")
    p.add_argument("--reports", required=True, type=Path, help="output folder for effects.json, tables, figures")
    p.add_argument("--seed", type=int, default=0, help="seed of the parametric bootstrap")
    p.add_argument("--bootstrap", type=int, default=None, help="parametric-bootstrap replicates (default 19)")
    p.add_argument("--max-effects", type=int, default=None, help="at most this many effects (default 3)")
    p.add_argument("--all-rows", action="store_true", help="use every row of an ETL table, not only characterisation")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--force", action="store_true", help="recompute even if input and settings have not changed")
    p.set_defaults(func=cmd_discrepancy)


def cmd_discrepancy(args) -> int:
    from pipeline import config as config_mod
    from pipeline.stages import discrepancy as stage

    cfg = config_mod.load(args.raw) if args.raw is not None else config_mod.StudyConfig()
    stage.run_configured(args.measured, args.reports, cfg, force=args.force, raw=args.raw, occupant=args.occupant,
                         n_bootstrap=args.bootstrap, seed=args.seed, max_effects=args.max_effects,
                         all_rows=args.all_rows, figures=not args.no_figures)
    return 0
