"""Command-line subcommands: ``models``, ``modes``, ``frf`` (the ``model-report`` stage is in the registry).

``pipeline/__main__.py`` calls :func:`add_subcommands` on its subparsers; each
subcommand sets ``func`` taking the argparse Namespace and returning an exit
code; a bad input raises :class:`~pipeline.errors.InputError`, which the one
handler in ``pipeline/__main__.py`` turns into exit 2 with the reason::

    python -m pipeline models [--json]
    python -m pipeline modes --model full_car_7dof [--occupant ballast:51] [--damped] [--json] [--table m.parquet]
    python -m pipeline frf --model integrated_10dof --input heave --output seat --freq 0.25:20:0.25 \\
        [--reference pad|floor|none] [--json] [--table f.parquet]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import InputError

from .assembly import assemble
from .models import MODELS, build_model, default_params_path, model_catalogue
from .response import damped_modes, frf, natural_modes, parse_frequency_range, transmissibility


def _common(p: argparse.ArgumentParser, model: bool = True) -> None:
    if model:
        p.add_argument("--model", required=True, help=f"one of: {', '.join(MODELS)}")
        p.add_argument("--occupant", default=None,
                       help="car models: human | ballast:<kg> | none (default: the model's own)")
    p.add_argument("--params", default=None, help="parameter file (default: pipeline/dynamics/params/thesis.toml)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--table", default=None, help="also write the table as Parquet to this file")


def add_subcommands(subparsers) -> None:
    """Register the dynamics subcommands on an argparse ``subparsers`` object."""
    p = subparsers.add_parser("models", help="list the lumped-parameter models and their parameter sources")
    _common(p, model=False)
    p.set_defaults(func=cmd_models)

    p = subparsers.add_parser("modes", help="natural (or damped) modes of a model")
    _common(p)
    p.add_argument("--damped", action="store_true", help="damped modes from the state-space eigenvalues")
    p.set_defaults(func=cmd_modes)

    p = subparsers.add_parser("frf", help="frequency response / transmissibility of a model")
    _common(p)
    p.add_argument("--input", required=True, help="input pattern: heave, pitch, roll, warp, pitch-roll")
    p.add_argument("--output", required=True, help="output point, e.g. floor, seat, head, floor_pitch")
    p.add_argument("--freq", required=True, help="start:stop:step in Hz (stop included) or a comma list")
    p.add_argument("--reference", default="pad",
                   help="pad (default: transmissibility re the pad motion), pad_heave/pad_pitch/pad_roll, another "
                        "output (e.g. floor), or none (acceleration per unit input displacement, 1/s^2)")
    p.set_defaults(func=cmd_frf)



def _emit(df: pd.DataFrame, args, meta: dict, table: str, columns: list[str] | None = None) -> None:
    if args.table:
        from pipeline.tables import provenance, sha256_file, write_table

        params = Path(args.params) if args.params else default_params_path()
        prov = provenance("dynamics", table, [{"path": str(params), "sha256": sha256_file(params)}], meta)
        write_table(df, args.table, prov)
    if args.json:
        print(json.dumps({**meta, "rows": json.loads(df.to_json(orient="records"))}, indent=1))
    else:
        head = "  ".join(f"{k}={v}" for k, v in meta.items())
        print(f"# {head}")
        print((df[columns] if columns else df).to_string(index=False))


def _bad(command: str, err: ValueError) -> InputError:
    return InputError(command, "", str(err))


def cmd_models(args) -> int:
    try:
        df = pd.DataFrame(model_catalogue(args.params))
    except ValueError as e:
        raise _bad("models", e) from None
    _emit(df, args, {"table": "models"}, "models", ["model", "thesis", "n_dof", "default_occupant", "parameters"])
    return 0


def cmd_modes(args) -> int:
    try:
        spec = build_model(args.model, occupant=args.occupant, params_file=args.params)
        asm = assemble(spec)
        df = damped_modes(asm) if args.damped else natural_modes(asm)
    except ValueError as e:
        raise _bad("modes", e) from None
    cols = ["mode", "frequency_hz", "damped_frequency_hz", "damping_ratio", "label"] if args.damped else \
        ["mode", "frequency_hz", "label", "dominant_dof", "participation"]
    meta = {"model": args.model, "occupant": spec.parameters.get("occupant", "human"),
            "kind": "damped" if args.damped else "undamped"}
    _emit(df, args, meta, "modes", cols)
    return 0


def cmd_frf(args) -> int:
    try:
        f = parse_frequency_range(args.freq)
        spec = build_model(args.model, occupant=args.occupant, params_file=args.params)
        asm = assemble(spec)
        if args.reference == "none":
            h = frf(asm, f, args.input, args.output, kind="acceleration")
            unit = "(m/s^2 or rad/s^2) per m of input"
        else:
            h = transmissibility(asm, f, args.input, args.output, reference=args.reference)
            out_kind = asm.outputs[args.output].kind
            unit = "ratio of accelerations" + (" (rad/rad)" if out_kind == "angular" else "")
    except ValueError as e:
        raise _bad("frf", e) from None
    df = pd.DataFrame({"frequency_hz": f, "magnitude": np.abs(h), "phase_deg": np.degrees(np.angle(h)),
                       "real": h.real, "imag": h.imag})
    meta = {"model": args.model, "occupant": spec.parameters.get("occupant", "human"), "input": args.input,
            "output": args.output, "reference": args.reference, "unit": unit}
    _emit(df, args, meta, "frf", ["frequency_hz", "magnitude", "phase_deg"])
    return 0
