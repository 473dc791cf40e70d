"""Rating sheets: reading, token parsing and cross-checks against the exports.

The format is fixed by ``docs/formats/rating-sheets.md`` (version 1.0). One
sheet per participant, CSV or XLSX (first worksheet), with the columns
:data:`RATING_COLUMNS` in any order; extra columns are kept and ignored.

Sheets are read cell by cell (the :mod:`csv` module, or :mod:`openpyxl` for
workbooks) rather than through ``pandas.read_csv``: every cell stays text as
written (``3+``, ``NR`` and ``04`` survive), and a row keeps its true
spreadsheet row number (header = row 1, blank lines counted) for the error
messages, which ``read_csv`` loses when it skips blank lines.

Errors: a sheet that cannot be read at all raises
:class:`~pipeline.errors.InputError`; a bad cell excludes its row and adds an
``InputError`` (``location="row 7, column rating"``) to the returned list, one
per bad cell, so the rest of the sheet still comes through.
"""

from __future__ import annotations

import csv
import math
import numbers
import re
import zipfile
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.errors import InputError, Rejection

RATING_COLUMNS = ("participant", "mode", "frequency_hz", "level", "trial_id", "rating", "comment")
MODES = ("heave", "pitch", "roll")
LEVELS = (1, 2, 3, 4, 5)
#: Columns of the frame :func:`read_rating_sheet` returns, before any extras.
OUTPUT_COLUMNS = ("participant", "mode", "frequency_hz", "level", "trial_id", "rating_token",
                  "rating", "recorded", "comment", "source_file", "source_row")
STAGE = "ratings"
NOT_RECORDED = ("", "NR", "-")
#: Every value a rating may take once parsed: 0.5, 1.0, ..., 5.5.
RATING_VALUES = tuple(k / 2 for k in range(1, 12))
FREQ_RTOL = 1e-6

_PLUS_MINUS = re.compile(r"(\d+)([+-])")
_DECIMAL = re.compile(r"\d+(\.\d+)?")
_SCALE = "expected 1 to 5, N+ / N- (N from 1 to 5) or a decimal on the half-point grid 0.5 ... 5.5"


# ---------------------------------------------------------------- tokens

def parse_rating(token: Any) -> float | None:
    """Parse one rating cell; ``None`` when not recorded.

    Valid: the integers 1..5, ``N+`` = N + 0.5 and ``N-`` = N - 0.5 for N in
    1..5, and decimals on the half-point grid (``3.5``, ``4.0``, ``0.5``), as
    text (whitespace trimmed) or as a number (an Excel cell). The parsed value
    is one of :data:`RATING_VALUES` (0.5 ... 5.5). Not recorded: ``None``, NaN,
    an empty or blank cell, ``NR`` (any case) or ``-``. Anything else -- a
    bool, ``4++``, ``six``, ``7``, ``2.3``, ``0``, ``6-`` -- raises
    :class:`ValueError` naming the token and why.
    """
    if token is None:
        return None
    if isinstance(token, (bool, np.bool_)):
        raise ValueError(f"rating {token!r} is a true/false value, not a rating; {_SCALE}")
    if isinstance(token, numbers.Real):
        value = float(token)
        if math.isnan(value):
            return None
        return _on_grid(value, cell_text(token))
    if not isinstance(token, str):
        raise ValueError(f"rating {token!r} ({type(token).__name__}) is not a rating; {_SCALE}")
    text = token.strip()
    if text.upper() in NOT_RECORDED:
        return None
    if m := _PLUS_MINUS.fullmatch(text):
        n = int(m.group(1))
        if not 1 <= n <= 5:
            raise ValueError(f"rating token {text!r}: N+ / N- needs N from 1 to 5 (the scale is 1..5), "
                             f"not {m.group(1)}")
        return n + 0.5 if m.group(2) == "+" else n - 0.5
    if _DECIMAL.fullmatch(text):
        return _on_grid(float(text), text)
    raise ValueError(f"rating token {text!r} is not a rating; {_SCALE}")


def _on_grid(value: float, shown: str) -> float:
    """``value`` if it is one of 0.5, 1, ..., 5.5; ValueError otherwise."""
    if not math.isfinite(value) or not 0.5 <= value <= 5.5:
        raise ValueError(f"rating token {shown!r} is outside the scale: parsed ratings run 0.5 to 5.5 "
                         f"(1 to 5, with N+ / N- half points)")
    if abs(value * 2 - round(value * 2)) > 1e-9:
        raise ValueError(f"rating token {shown!r} is not on the half-point grid 0.5, 1, 1.5, ..., 5.5")
    return round(value * 2) / 2


# ---------------------------------------------------------------- reading cells

def cell_text(value: Any) -> str:
    """A cell as text: '' for empty, integral numbers without '.0', text stripped."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "TRUE" if value else "FALSE"
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return ""
        return str(int(v)) if v.is_integer() else repr(v)
    return str(value).strip()


def read_sheet_rows(path: str | Path, required: Sequence[str], source: str | None = None
                    ) -> tuple[list[str], list[tuple[int, list[Any]]]]:
    """Read a CSV or the first worksheet of an XLSX file into (header, rows).

    The header is the first non-blank row, its names stripped; the names in
    ``required`` are matched case-insensitively and returned in their canonical
    spelling. Each row is ``(spreadsheet_row_number, cells)`` padded to the
    header's width; blank rows are dropped. Raises :class:`InputError` for the
    whole file when it is missing, not a CSV/XLSX, unreadable, empty, has a
    duplicated column name or lacks a required column. ``source``: the name the
    errors give the file (default: ``path`` as given).
    """
    src = str(path) if source is None else source
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        raw = _csv_rows(path, src)
    elif suffix in (".xlsx", ".xlsm"):
        raw = _xlsx_rows(path, src)
    else:
        raise InputError(src, "", f"not a CSV or XLSX file (suffix {suffix or 'none'!r})")
    rows = [(n, cells) for n, cells in raw if any(cell_text(c) for c in cells)]
    if not rows:
        raise InputError(src, "", "empty sheet: no header row")
    header_row, header_cells = rows[0]
    canon = {c.lower(): c for c in required}
    header = []
    for i, c in enumerate(header_cells):
        name = cell_text(c)
        header.append(canon.get(name.lower(), name) if name else f"unnamed_{i + 1}")
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if name in seen:
            raise InputError(src, f"row {header_row}", f"column {name!r} appears twice "
                             f"(columns {seen[name] + 1} and {i + 1})")
        seen[name] = i
    missing = [c for c in required if c not in seen]
    if missing:
        raise InputError(src, f"row {header_row}", "missing required column(s) "
                         + ", ".join(repr(c) for c in missing)
                         + f"; the header has {', '.join(repr(h) for h in header)}")
    width = len(header)
    body = []
    for n, cells in rows[1:]:
        if len(cells) > width and any(cell_text(c) for c in cells[width:]):
            body.append((n, None))          # marks a row wider than the header
        else:
            body.append((n, (list(cells) + [None] * width)[:width]))
    # drop unnamed columns that hold nothing at all (e.g. formatted empty Excel columns)
    keep = [i for i, h in enumerate(header) if not (h.startswith("unnamed_") and not cell_text(header_cells[i])
            and all(c is None or not cell_text(c[i]) for _, c in body))]
    if len(keep) < width:
        header = [header[i] for i in keep]
        body = [(n, None if c is None else [c[i] for i in keep]) for n, c in body]
    return header, body


def _csv_rows(path: str | Path, src: str) -> list[tuple[int, list[str]]]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            # csv yields [] for a blank line, so the record count is the spreadsheet row
            return list(enumerate(csv.reader(f), start=1))
    except FileNotFoundError:
        raise InputError(src, "", "file not found") from None
    except UnicodeDecodeError as e:
        raise InputError(src, "", f"not UTF-8 text (save it as 'CSV UTF-8'): {e.reason} at byte {e.start}") from None
    except (csv.Error, OSError) as e:
        raise InputError(src, "", f"cannot be read as CSV: {e}") from None


def _xlsx_rows(path: str | Path, src: str) -> list[tuple[int, list[Any]]]:
    import openpyxl
    from openpyxl.utils.exceptions import InvalidFileException
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except FileNotFoundError:
        raise InputError(src, "", "file not found") from None
    except (zipfile.BadZipFile, InvalidFileException, KeyError, OSError, ValueError, TypeError) as e:
        raise InputError(src, "", f"not a readable XLSX workbook: {type(e).__name__}: {e}") from None
    try:
        if not wb.worksheets:
            raise InputError(src, "", "workbook has no worksheet")
        ws = wb.worksheets[0]
        return [(n, list(cells)) for n, cells in enumerate(ws.iter_rows(min_row=1, values_only=True), start=1)]
    except InputError:
        raise
    except Exception as e:  # openpyxl raises many types for a damaged sheet part
        raise InputError(src, "", f"not a readable XLSX workbook: {type(e).__name__}: {e}") from None
    finally:
        wb.close()


# ---------------------------------------------------------------- rows

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def number(value: Any, what: str) -> float:
    """A cell as a finite float (a numeric cell, or text like ``1.75``); ValueError naming ``what``."""
    text = cell_text(value)
    if isinstance(value, (bool, np.bool_)) or not (isinstance(value, numbers.Real) or _NUMBER.fullmatch(text)):
        raise ValueError(f"{what} {text!r} is not a number")
    f = float(value) if isinstance(value, numbers.Real) else float(text)
    if not math.isfinite(f):
        raise ValueError(f"{what} {text!r} is not a finite number")
    return f


def _frequency(value: Any) -> float:
    f = number(value, "frequency_hz")
    if f <= 0:
        raise ValueError(f"frequency_hz {cell_text(value)!r} is not a positive frequency (Hz)")
    return f


def _level(value: Any) -> int:
    try:
        f = number(value, "level")
    except ValueError:
        f = math.nan
    if not f.is_integer() or int(f) not in LEVELS:
        raise ValueError(f"level {cell_text(value)!r} is not an integer 1 to 5")
    return int(f)


def _mode(value: Any) -> str:
    text = cell_text(value)
    if text.lower() not in MODES:
        raise ValueError(f"mode {text!r} is not one of {', '.join(MODES)}")
    return text.lower()


def _non_empty(name: str):
    def check(value: Any) -> str:
        text = cell_text(value)
        if not text:
            raise ValueError(f"{name} is empty")
        return text
    return check


_CHECKS = {"participant": _non_empty("participant"), "mode": _mode, "frequency_hz": _frequency,
           "level": _level, "trial_id": _non_empty("trial_id")}


def checked_rows(path: str | Path, required: Sequence[str], checks: dict, output_columns: Sequence[str],
                 source: str | None = None
                 ) -> tuple[str, list[str], list[tuple[int, dict, list[Any]]], list[InputError]]:
    """Read a sheet and check its cells; shared by every sheet reader.

    ``checks`` maps a column to a function of the cell that returns the value
    or raises ValueError. Returns ``(source, extra_names, rows, errors)``:
    ``rows`` holds ``(row_number, {column: value}, cells)`` for rows whose every
    check passed (a row with a bad cell is left out, each bad cell an
    InputError at ``row N, column C``), ``extra_names`` the output names of the
    sheet's extra columns (``sheet_`` prefixed where they clash), whose text
    is added to each record as ``rec[name]``. ``source``: the file's name in
    errors and records (default: ``path`` as given). An error of a row with a
    ``trial_id`` cell carries it, so that its export can name the cause.
    """
    src = str(path) if source is None else source
    header, body = read_sheet_rows(path, required, src)
    idx = {h: i for i, h in enumerate(header)}
    extras = [h for h in header if h not in required]
    names = {h: (f"sheet_{h}" if h in output_columns else h) for h in extras}
    rows, errors = [], []
    for n, cells in body:
        if cells is None:
            errors.append(InputError(src, f"row {n}", f"row has more cells than the header's {len(header)} columns"))
            continue
        rec: dict[str, Any] = {}
        tid = cell_text(cells[idx["trial_id"]]) or None if "trial_id" in idx else None
        for col, check in checks.items():
            try:
                rec[col] = check(cells[idx[col]])
            except ValueError as e:
                errors.append(InputError(src, f"row {n}, column {col}", str(e), tid))
        if len(rec) == len(checks):
            rec.update({names[h]: cell_text(cells[idx[h]]) for h in extras})
            rows.append((n, rec, [cells[idx[c]] for c in required]))
    return src, [names[h] for h in extras], rows, errors


def empty_ratings_frame(extras: Iterable[str] = ()) -> pd.DataFrame:
    """An empty frame with the output columns and dtypes of :func:`read_rating_sheet`."""
    df = pd.DataFrame({c: pd.Series(dtype=str) for c in (*OUTPUT_COLUMNS, *extras)})
    return df.astype({"frequency_hz": float, "level": "int64", "rating": float,
                      "recorded": bool, "source_row": "int64"})


def read_rating_sheet(path: str | Path, source: str | None = None) -> tuple[pd.DataFrame, list[InputError]]:
    """Read one rating sheet; return ``(frame, row_errors)``.

    Frame columns: :data:`OUTPUT_COLUMNS` then the sheet's extra columns (as
    text; an extra named like an output column gets the prefix ``sheet_``).
    ``rating_token`` is the cell as written (trimmed, ``''`` when empty),
    ``rating`` its value (NaN when not recorded), ``recorded`` whether it was.
    A row with a bad cell is left out and each bad cell gives an
    :class:`InputError` at ``row N, column C``. Raises ``InputError`` when the
    sheet cannot be read at all. ``source``: the sheet's name in ``source_file`` and
    the errors (default: ``path`` as given; the stage passes it relative to the raw folder).
    """
    checks = {**_CHECKS, "rating": parse_rating}
    src, names, rows, errors = checked_rows(path, RATING_COLUMNS, checks, OUTPUT_COLUMNS, source)
    records = []
    for n, rec, cells in rows:
        value = rec.pop("rating")
        raw = dict(zip(RATING_COLUMNS, cells))
        rec.update(rating_token=cell_text(raw["rating"]), rating=np.nan if value is None else value,
                   recorded=value is not None, comment=cell_text(raw["comment"]), source_file=src, source_row=n)
        records.append(rec)
    if not records:
        return empty_ratings_frame(names), errors
    df = pd.DataFrame.from_records(records, columns=list(OUTPUT_COLUMNS) + names)
    return df.astype({"frequency_hz": float, "level": "int64", "rating": float,
                      "recorded": bool, "source_row": "int64"}), errors


def read_ratings_dir(paths: Path | str | Iterable[Path | str], name: Callable[[Path | str], str] = str
                     ) -> tuple[pd.DataFrame, list[InputError]]:
    """Read many sheets and concatenate them; return ``(frame, errors)``.

    ``paths`` is a list of sheet files or one folder (its ``*.csv`` and
    ``*.xlsx`` files, sorted, skipping Excel ``~$`` lock files and hidden
    files). A sheet that fails as a whole becomes one error in the list and the
    others are still read. Extra columns absent from a sheet are ``''``. ``name``
    maps a sheet's path to its name in the frame and the errors.
    """
    if isinstance(paths, (str, Path)) and Path(paths).is_dir():
        paths = sorted(p for p in Path(paths).iterdir() if p.suffix.lower() in (".csv", ".xlsx")
                       and not p.name.startswith(("~$", ".")))
    elif isinstance(paths, (str, Path)):
        paths = [paths]
    frames, errors = [], []
    for p in paths:
        try:
            df, errs = read_rating_sheet(p, name(p))
        except InputError as e:
            errors.append(e)
            continue
        frames.append(df)
        errors.extend(errs)
    frames = [f for f in frames if len(f)] or frames[:1]
    if not frames:
        return empty_ratings_frame(), errors
    out = pd.concat(frames, ignore_index=True)
    extras = [c for c in out.columns if c not in OUTPUT_COLUMNS]
    out[extras] = out[extras].fillna("")
    return out, errors


# ---------------------------------------------------------------- cross-checks

def _occupant(value: Any) -> str | None:
    """An export's occupant id, or None for an empty car (None, NaN, NA or '')."""
    if value is None or (not isinstance(value, str) and pd.isna(value)):
        return None
    return cell_text(value) or None


def _freq_close(a: float, b: float) -> bool:
    return bool(abs(a - b) <= FREQ_RTOL * max(abs(a), abs(b)))


def _where(row) -> str:
    return f"{row['source_file']} row {int(row['source_row'])}"


UNRATED_EXPORT = "export with an occupant but no rating row"  # reported, not rejected: the run is kept
RATING_REJECTED = "export with an occupant whose rating row was not used"  # reported, the run is kept


def row_ranges(rows: Iterable[int]) -> str:
    """``rows 2-5, 9`` (or ``row 7``): spreadsheet rows, consecutive ones as ranges."""
    rows = sorted(set(int(r) for r in rows))
    parts, i = [], 0
    while i < len(rows):
        j = i
        while j + 1 < len(rows) and rows[j + 1] == rows[j] + 1:
            j += 1
        parts.append(f"{rows[i]}" if i == j else f"{rows[i]}-{rows[j]}")
        i = j + 1
    return ("rows " if len(rows) > 1 else "row ") + ", ".join(parts)


def cross_check(ratings: pd.DataFrame, runs: pd.DataFrame,
                rejected_runs: Mapping[str, str] | None = None,
                unused_rows: Mapping[str, str | None] | None = None) -> tuple[pd.DataFrame, list[Rejection]]:
    """Check the rating rows against each other and against the exports.

    ``runs`` has one row per export: ``trial_id``, ``mode``, ``frequency_hz``,
    ``participant`` (the occupant id, None/NaN/'' for an empty car) and
    ``source_file``. Removed, each with a :class:`Rejection` (stage
    ``"ratings"``, source the sheet, location ``row N``):

    - a row whose run was rejected by an earlier stage (``rejected_runs``:
      trial_id -> why, e.g. ``export dynosoft/a.xml was rejected (extract):
      ...``): the reason is that cause, not its symptom;
    - a row whose ``trial_id`` names no export, or names more than one;
    - a row whose export's mode, frequency (relative tolerance 1e-6) or
      occupant disagrees with it (the reason names both values and the export);
    - every copy of a (participant, mode, frequency_hz, level) seen on more
      than one row, and every copy of a ``trial_id`` on more than one row: one
      rejection per repeated key, naming every location.

    Reported but kept: an export with an occupant and no rating row (source
    the export file, location ``Test@id=...``), or whose rating row was left
    out before this check (``unused_rows``: trial_id -> why; ``None`` when that
    cause was already said once for many rows, e.g. a participant missing from
    the participant table). A row with several faults gets one rejection per
    fault. Returns ``(kept_ratings, rejections)``.
    """
    ratings = ratings.reset_index(drop=True)
    rejected_runs = dict(rejected_runs or {})
    unused_rows = dict(unused_rows or {})
    rejections: list[Rejection] = []
    bad = pd.Series(False, index=ratings.index)

    def reject(i, row, reason):
        bad[i] = True
        rejections.append(Rejection(str(row["source_file"]), f"row {int(row['source_row'])}", STAGE, reason,
                                    str(row["trial_id"])))

    # duplicates among the rating rows, across all sheets (frequency compared to 1e-6 Hz): one rejection per key
    design = ratings[["participant", "mode", "level"]].assign(f=ratings["frequency_hz"].round(6))
    for keys, label in ((design, lambda r: f"(participant {r['participant']}, {r['mode']}, "
                                           f"{r['frequency_hz']:g} Hz, level {r['level']})"),
                        (ratings[["trial_id"]], lambda r: f"trial_id {r['trial_id']!r}")):
        dup = keys.duplicated(keep=False)
        for _, grp in ratings[dup].groupby([keys.loc[dup, c] for c in keys.columns], sort=False):
            first = grp.iloc[0]
            here = grp[grp["source_file"] == first["source_file"]]
            elsewhere = [_where(r) for _, r in grp.iterrows() if r["source_file"] != first["source_file"]]
            tids = set(map(str, grp["trial_id"]))
            bad[grp.index] = True
            rejections.append(Rejection(
                str(first["source_file"]), row_ranges(here["source_row"]), STAGE,
                f"{label(first)} is on {len(grp)} rating rows: "
                + ", ".join([f"{first['source_file']} {row_ranges(here['source_row'])}", *elsewhere])
                + "; none of them is used", tids.pop() if len(tids) == 1 else ""))

    # each row against its export (plain records: a DataFrame per trial_id costs seconds on a study)
    by_id: dict[str, list[dict]] = {}
    for ex in runs[["trial_id", "mode", "frequency_hz", "participant", "source_file"]].to_dict("records"):
        by_id.setdefault(str(ex["trial_id"]), []).append(ex)
    cols = ["trial_id", "mode", "frequency_hz", "participant", "source_file", "source_row"]
    for i, row in zip(ratings.index, ratings[cols].to_dict("records")):
        tid, exports = row["trial_id"], by_id.get(str(row["trial_id"]))
        if str(tid) in rejected_runs:
            reject(i, row, f"trial_id {tid!r}: {rejected_runs[str(tid)]}")
            continue
        if exports is None:
            reject(i, row, f"trial_id {tid!r} names no export")
            continue
        if len(exports) > 1:
            reject(i, row, f"trial_id {tid!r} names {len(exports)} exports: "
                   + ", ".join(str(e["source_file"]) for e in exports))
            continue
        ex = exports[0]
        if str(ex["mode"]) != row["mode"]:
            reject(i, row, f"trial_id {tid!r}: the sheet says mode {row['mode']!r} but export "
                   f"{ex['source_file']} is {ex['mode']!r}")
        f_ex = float(ex["frequency_hz"]) if pd.notna(ex["frequency_hz"]) else math.nan
        if not _freq_close(f_ex, float(row["frequency_hz"])):
            reject(i, row, f"trial_id {tid!r}: the sheet says {row['frequency_hz']:g} Hz but export "
                   f"{ex['source_file']} is at {f_ex:g} Hz")
        occ = _occupant(ex["participant"])
        if occ != row["participant"]:
            has = f"occupant {occ!r}" if occ else "no occupant (empty car)"
            reject(i, row, f"trial_id {tid!r}: the sheet says participant {row['participant']!r} but "
                   f"export {ex['source_file']} has {has}")

    # exports with an occupant but no usable rating row (a row with bad cells was left out before)
    rated = set(ratings["trial_id"].astype(str))
    for ex in runs[["trial_id", "participant", "source_file"]].to_dict("records"):
        occ, tid = _occupant(ex["participant"]), str(ex["trial_id"])
        if not occ or tid in rated:
            continue
        if tid in unused_rows:
            if unused_rows[tid] is not None:
                rejections.append(Rejection(str(ex["source_file"]), f"Test@id={tid}", STAGE,
                                            f"{RATING_REJECTED}: {unused_rows[tid]}", tid))
            continue
        rejections.append(Rejection(str(ex["source_file"]), f"Test@id={tid}", STAGE,
                                    f"{UNRATED_EXPORT} (occupant {occ!r})", tid))
    return ratings[~bad].copy(), rejections


def check_participants(ratings: pd.DataFrame, participants: pd.DataFrame | Iterable[str]
                       ) -> tuple[pd.DataFrame, list[Rejection]]:
    """Remove rating rows whose participant is not in the participant table.

    ``participants`` is the frame from
    :func:`pipeline.io.participants.read_participants` or any iterable of ids.
    One rejection per unknown participant and sheet, naming the rows it
    affects. Returns ``(kept_ratings, rejections)`` (stage ``"ratings"``).
    """
    ids = set(map(str, participants["participant"] if isinstance(participants, pd.DataFrame) else participants))
    unknown = ~ratings["participant"].astype(str).isin(ids)
    rejections = []
    for (pid, src), grp in ratings[unknown].groupby([ratings["participant"].astype(str), "source_file"],
                                                    sort=False):
        rejections.append(Rejection(str(src), row_ranges(grp["source_row"]), STAGE,
                                    f"participant {pid!r} is not in the participant table (participants.csv): "
                                    f"none of their {len(grp)} rating row(s) is used"))
    return ratings[~unknown].copy(), rejections
