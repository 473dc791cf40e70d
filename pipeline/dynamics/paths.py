"""Measured transmissibility paths (the ETL's names) -> the model output and reference that give them.

The ETL (``pipeline.stages.transmissibility``) names a path ``output/reference``:
``floor/pad``, ``seat/pad``, ``seat/floor`` (vertical), ``floor_pitch/pad_pitch``,
``floor/pad_pitch`` (linear over angular), ``seat_pitch/floor_pitch``, ...  ``pad``
alone is the mode's pad quantity (mean vertical pad motion in heave, pad pitch
or roll angle in pitch or roll).  A model without a seat frame has no seat
angles of its own: the cushion turns with the floor, so ``seat_pitch`` and
``seat_roll`` read the floor's.  One mapping for the discrepancy workflow and
the report's figures.
"""

from __future__ import annotations

# The paths the ETL measures per rig mode (pipeline.stages.transmissibility names them so; a test checks
# that the two agree): what a characterisation can give, and where the workflow looks for the measurement
# that would separate two explanations.
_ANGULAR = lambda a: (f"floor_{a}/pad_{a}", f"seat_{a}/pad_{a}", f"seat_{a}/floor_{a}",  # noqa: E731
                      f"floor/pad_{a}", f"seat/floor_{a}")
MEASURED_PATHS = {"heave": ("floor/pad", "seat/pad", "seat/floor"), "pitch": _ANGULAR("pitch"),
                  "roll": _ANGULAR("roll"), "pitch-roll": _ANGULAR("pitch") + _ANGULAR("roll")}


def resolve_path(path: str, mode: str, outputs) -> tuple[str, str]:
    """(model output, reference) for a measured path ``'num/den'`` in ``mode``, given the model's ``outputs``.

    The reference is an output name or ``pad_heave`` / ``pad_pitch`` /
    ``pad_roll`` (what :func:`pipeline.dynamics.transmissibility` takes).
    Raises ValueError for a path the model cannot give.
    """
    num, _, den = str(path).partition("/")
    if not den:
        raise ValueError(f"path {path!r}: expected 'output/reference', e.g. 'floor/pad'")
    for ang in ("pitch", "roll"):
        if num == f"seat_{ang}" and num not in outputs:
            num = f"floor_{ang}"
        if den == f"seat_{ang}" and den not in outputs:
            den = f"floor_{ang}"
    if num not in outputs:
        raise ValueError(f"path {path!r}: the model has no output {num!r}")
    if den == "pad":
        if num.endswith("_pitch"):
            den = "pad_pitch"
        elif num.endswith("_roll"):
            den = "pad_roll"
        elif mode in ("heave", "pitch", "roll"):
            den = f"pad_{mode}"
        else:
            raise ValueError(f"path {path!r} in mode {mode!r}: pad reference ambiguous")
    elif den not in ("pad_heave", "pad_pitch", "pad_roll") and den not in outputs:
        raise ValueError(f"path {path!r}: the model has no reference {den!r}")
    return num, den
