"""``simulate-study``: write the SIMULATED raw study folder (see :mod:`pipeline.simulate.study`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.errors import InputError


DEFAULT_PARTICIPANTS = 6
TOY_PARTICIPANTS = 2


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("simulate-study",
                              help="write a SIMULATED raw study (truth car + psychophysics; see simulation_truth.json)")
    p.add_argument("--raw", type=Path, default=Path("data/raw"),
                   help="raw study folder to write: must not exist or hold no file at all (raw data is never modified)")
    p.add_argument("--participants", type=int, default=None,
                   help=f"first N of the 24 participants (default {DEFAULT_PARTICIPANTS}; {TOY_PARTICIPANTS} with --toy)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--select", default=None,
                   help="comma-separated participant ids to write (of the first N), e.g. P20 with --participants 20")
    p.add_argument("--exposures-only", action="store_true",
                   help="write no characterisation runs (e.g. for P20 alone beside Table 5.1)")
    p.add_argument("--characterisation-levels", default=None, metavar="MM_S[,MM_S...]",
                   help="peak pad velocities (mm/s) of the characterisation runs, e.g. 40,80 for studies that "
                        "want the amplitude dependence observable (default 80, the thesis's protocol)")
    p.add_argument("--toy", action="store_true",
                   help="the small closed-form toy study instead (two SDOFs; a test fixture, default 2 participants)")
    p.set_defaults(func=run_simulate_study)


def run_simulate_study(args: argparse.Namespace) -> int:
    if args.toy:
        return run_toy_study(args)
    from pipeline.simulate.study import BANNER, write_study

    if args.participants is None:
        args.participants = DEFAULT_PARTICIPANTS

    if args.participants < 1 or args.participants > 24:
        raise InputError("--participants", "", f"must be between 1 and 24, got {args.participants}")
    select = [s.strip() for s in args.select.split(",") if s.strip()] if args.select else None
    extra = {"characterisation_modes": ()} if args.exposures_only else {}
    if args.characterisation_levels is not None:
        extra["characterisation_levels"] = parse_levels(args.characterisation_levels)
    done = write_study(args.raw, participants=args.participants, seed=args.seed, jobs=args.jobs, select=select,
                       **extra)
    print(f"simulate-study: {done['exports']} exports ({done['characterisation']} characterisation, "
          f"{done['exposures']} exposures; {done['not_presented']} cells beyond the rig limits not presented), "
          f"{done['participants']} participants, rating sheets and simulation_truth.json written to {args.raw}")
    print(f"simulate-study: {done['seconds']:.1f} s, {done['runs_per_s']:.1f} runs/s, "
          f"{done['mb_per_s']:.1f} MB/s ({done['bytes'] / 1e6:.0f} MB)")
    print(BANNER)
    return 0


def parse_levels(text: str) -> tuple[float, ...]:
    """``'40,80'`` -> (40.0, 80.0): distinct positive peak pad velocities in mm/s, sorted."""
    out = []
    for part in text.split(","):
        part = part.strip()
        try:
            v = float(part)
        except ValueError:
            raise InputError("--characterisation-levels", "", f"{part!r} is not a number (mm/s), "
                             f"in {text!r}; e.g. 40,80") from None
        if not (v > 0 and v < float("inf")):
            raise InputError("--characterisation-levels", "", f"{part} mm/s: must be a positive velocity")
        out.append(v)
    if not out or len(set(out)) != len(out):
        raise InputError("--characterisation-levels", "", f"{text!r}: give distinct levels, e.g. 40,80")
    return tuple(sorted(out))


def run_toy_study(args: argparse.Namespace) -> int:
    from pipeline.simulate.toy import BANNER, write_toy_study

    n = TOY_PARTICIPANTS if args.participants is None else args.participants
    if n < 1:
        raise InputError("--participants", "", "must be at least 1")
    done = write_toy_study(args.raw, participants=n, seed=args.seed)
    print(f"simulate-study --toy: {done['exports']} exports, {done['participants']} participants written to {args.raw}")
    print(BANNER)
    return 0
