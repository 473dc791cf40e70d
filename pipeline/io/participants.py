"""The participant table (``participants.csv``, ``docs/formats/rating-sheets.md``).

Columns :data:`PARTICIPANT_COLUMNS` in any order, extra columns kept. Each row
is checked against plausible bounds; a bad row is left out with an
:class:`~pipeline.errors.InputError` (``row N, column C``, one per bad cell),
the rest still come through. A file that cannot be read at all (missing, not
CSV/XLSX, empty, a required column missing) raises ``InputError``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.errors import InputError
from pipeline.io.ratings import cell_text, checked_rows, number

PARTICIPANT_COLUMNS = ("participant", "sex", "weight_kg", "height_m", "age_years")
OUTPUT_COLUMNS = PARTICIPANT_COLUMNS + ("source_file", "source_row")
SEXES = ("M", "F")
#: Plausible open bounds (low, high, unit, hint when out of range) for the numeric columns.
BOUNDS = {
    "weight_kg": (20.0, 300.0, "kg", ""),
    "height_m": (1.0, 2.5, "m", " (is it in centimetres?)"),
    "age_years": (10.0, 110.0, "years", ""),
}
_DTYPES = {"weight_kg": float, "height_m": float, "age_years": float, "source_row": "int64"}


def _check(col: str, value: Any) -> Any:
    """One cell of the table, validated; ValueError with the token and the rule."""
    text = cell_text(value)
    if col == "participant":
        if not text:
            raise ValueError("participant id is empty")
        return text
    if col == "sex":
        if text.upper() not in SEXES:
            raise ValueError(f"sex {text!r} is not M or F")
        return text.upper()
    lo, hi, unit, hint = BOUNDS[col]
    f = number(value, col)
    if not lo < f < hi:
        raise ValueError(f"{col} {text!r} is outside the plausible range {lo:g} to {hi:g} {unit}"
                         + (hint if f > hi * 10 else ""))
    return f


def read_participants(path: str | Path, source: str | None = None) -> tuple[pd.DataFrame, list[InputError]]:
    """Read and validate the participant table; return ``(frame, row_errors)``.

    Frame columns: :data:`OUTPUT_COLUMNS` (``sex`` upper-cased; weight, height
    and age as floats; ``source_row`` the spreadsheet row, header = 1) then the
    extra columns as text. Rules: id non-empty and unique (every copy of a
    repeated id is left out, each error naming the other rows), sex M/F in any
    case, ``20 < weight_kg < 300``, ``1.0 < height_m < 2.5``,
    ``10 < age_years < 110``. ``source``: the table's name in the errors (default: ``path`` as given).
    """
    checks = {col: functools.partial(_check, col) for col in PARTICIPANT_COLUMNS}
    src, names, rows, errors = checked_rows(path, PARTICIPANT_COLUMNS, checks, OUTPUT_COLUMNS, source)
    records = [dict(rec, source_file=src, source_row=n) for n, rec, _cells in rows]
    df = pd.DataFrame.from_records(records, columns=list(OUTPUT_COLUMNS) + names)
    dup = df["participant"].duplicated(keep=False)
    for pid, grp in df[dup].groupby("participant", sort=False):
        for n in grp["source_row"]:
            others = ", ".join(f"row {m}" for m in grp["source_row"] if m != n)
            errors.append(InputError(src, f"row {n}, column participant",
                                     f"participant id {pid!r} is not unique: also on {others}"))
    return df[~dup].reset_index(drop=True).astype(_DTYPES), errors
