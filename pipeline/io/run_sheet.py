"""The run sheet ``runs.csv``: the test metadata a recording does not carry (``docs/formats/run-sheet.md``).

One row per run: the recording ``file`` (relative to ``recordings/``), its
``trial_id`` (what the rating sheets name), ``mode``, ``wave_type``,
``frequency_hz``, ``ramp_s``; optionally ``duration_s``, the window
``start_s``/``end_s`` of a run inside a longer recording (s from the
recording's start), ``started`` (ISO 8601; default the recording's own start
plus ``start_s``), the occupant (``participant`` or ``ballast_kg``, not both)
and the pad drive ``amplitude_mm_FL`` ... ``phase_deg_RR`` (default: measured
from the mapped pad displacement channels). Several rows may name one file
(a session recorded in one piece, cut by their windows).

A fault of the sheet itself (not CSV, a required column missing, an unknown
column) raises :class:`InputError`; a fault of one row is that row's
:class:`InputError`, naming ``runs.csv``, the row's line and the column, so
that the other rows' runs are kept.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

from pipeline.errors import InputError, did_you_mean
from pipeline.io.dynosoft import CORNERS, MODES, WAVE_TYPES

__all__ = ["SHEET_FILE", "REQUIRED", "OPTIONAL", "RunRow", "RunSheet", "parse_run_sheet", "read_run_sheet"]

SHEET_FILE = "runs.csv"
REQUIRED = ("file", "trial_id", "mode", "wave_type", "frequency_hz", "ramp_s")
AMPLITUDES = tuple(f"amplitude_mm_{c}" for c in CORNERS)
PHASES = tuple(f"phase_deg_{c}" for c in CORNERS)
OPTIONAL = ("duration_s", "start_s", "end_s", "started", "participant", "ballast_kg", *AMPLITUDES, *PHASES,
            "notes")


@dataclass(frozen=True)
class RunRow:
    """One valid row: ``line`` its line in the sheet (the header is line 1); times in s, frequency in Hz,
    amplitudes in mm and phases in degrees (None: not given)."""

    line: int
    file: str
    trial_id: str
    mode: str
    wave_type: str
    frequency_hz: float
    ramp_s: float
    duration_s: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    started: str | None = None
    participant: str | None = None
    ballast_kg: float | None = None
    amplitudes_mm: tuple[float, ...] | None = None
    phases_deg: tuple[float, ...] | None = None

    def key(self) -> str:
        """What of the row makes the run (its line excluded), for the run's cache key."""
        d = asdict(self)
        d.pop("line")
        return repr(sorted(d.items()))


@dataclass(frozen=True)
class RunSheet:
    source: str
    sha256: str
    rows: tuple[RunRow, ...]
    errors: tuple[InputError, ...]  # rows refused, each naming its line and column


def _number(text: str, src: str, loc: str, *, positive=False, non_negative=False) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(src, loc, f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise InputError(src, loc, f"not finite: {text!r}")
    if positive and v <= 0:
        raise InputError(src, loc, f"must be positive, got {v:g}")
    if non_negative and v < 0:
        raise InputError(src, loc, f"must not be negative, got {v:g}")
    return v


def _row(cells: dict[str, str], line: int, src: str) -> RunRow:
    loc = lambda col: f"row {line}, column {col}"  # noqa: E731
    trial = cells.get("trial_id", "")
    for col in REQUIRED:
        if not cells.get(col):
            raise InputError(src, loc(col), "empty: a run needs " + ", ".join(REQUIRED), trial or None)
    try:
        mode, wave = cells["mode"], cells["wave_type"]
        if mode not in MODES:
            raise InputError(src, loc("mode"), f"unknown mode {mode!r}{did_you_mean(mode, MODES)} ({', '.join(MODES)})")
        if wave not in WAVE_TYPES:
            raise InputError(src, loc("wave_type"), f"unknown wave type {wave!r}{did_you_mean(wave, WAVE_TYPES)} "
                             f"({', '.join(WAVE_TYPES)})")
        got = {}
        for col, rule in (("frequency_hz", "positive"), ("ramp_s", "non_negative"), ("duration_s", "positive"),
                          ("start_s", "non_negative"), ("end_s", "positive"), ("ballast_kg", "positive")):
            if cells.get(col):
                got[col] = _number(cells[col], src, loc(col), **{rule: True})
        if "start_s" in got and "end_s" in got and got["end_s"] <= got["start_s"]:
            raise InputError(src, loc("end_s"), f"end {got['end_s']:g} s is not after start {got['start_s']:g} s")
        if cells.get("participant") and "ballast_kg" in got:
            raise InputError(src, loc("ballast_kg"), "both a participant and a ballast mass (ballast is instead of a "
                             "person)")
        started = cells.get("started") or None
        if started is not None:
            try:
                datetime.fromisoformat(started)
            except ValueError:
                raise InputError(src, loc("started"), f"not an ISO 8601 time: {started!r}") from None
        groups = {}
        for cols, what in ((AMPLITUDES, "amplitudes"), (PHASES, "phases")):
            given = [c for c in cols if cells.get(c)]
            if given and len(given) < 4:
                lacking = [c for c in cols if c not in given]
                raise InputError(src, loc(lacking[0]), f"pad {what} for some corners only ({', '.join(given)}): give all "
                                 "four or none (none: measured from the pad displacement channels)")
            if given:
                groups[what] = tuple(_number(cells[c], src, loc(c), non_negative=what == "amplitudes") for c in cols)
        if ("amplitudes" in groups) != ("phases" in groups):
            missing = PHASES[0] if "amplitudes" in groups else AMPLITUDES[0]
            raise InputError(src, loc(missing), "pad amplitudes and phases go together: give both or neither")
        return RunRow(line, cells["file"], trial, mode, wave, got["frequency_hz"], got["ramp_s"],
                      got.get("duration_s"), got.get("start_s"), got.get("end_s"), started,
                      cells.get("participant") or None, got.get("ballast_kg"), groups.get("amplitudes"),
                      groups.get("phases"))
    except InputError as err:
        err.trial_id = err.trial_id or trial or None
        raise


def parse_run_sheet(data: bytes, source: str = SHEET_FILE) -> RunSheet:
    """Validate a run sheet's bytes (UTF-8, a byte-order mark allowed, comma-separated, a header row)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise InputError(source, "", f"not UTF-8 text (byte {err.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError(source, "", "empty run sheet: expected a header row with " + ", ".join(REQUIRED)) from None
    except csv.Error as err:
        raise InputError(source, "row 1", f"not CSV: {err}") from None
    header = [h.strip() for h in header]
    known = REQUIRED + OPTIONAL
    for col in header:
        if col not in known:
            raise InputError(source, f"column {col!r}", f"unknown column{did_you_mean(col, known, 0.5)} (columns: "
                             f"{', '.join(known)})")
    seen = set()
    for col in header:
        if col in seen:
            raise InputError(source, f"column {col!r}", "column given twice")
        seen.add(col)
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise InputError(source, "header", f"missing column(s) {', '.join(missing)}")
    rows, errors = [], []
    try:
        for cells in reader:
            line = reader.line_num
            if not any(c.strip() for c in cells):
                continue
            if len(cells) != len(header):
                errors.append(InputError(source, f"row {line}", f"{len(cells)} cells for {len(header)} columns"))
                continue
            try:
                rows.append(_row({h: c.strip() for h, c in zip(header, cells)}, line, source))
            except InputError as err:
                errors.append(err)
    except csv.Error as err:
        raise InputError(source, f"row {reader.line_num}", f"not CSV: {err}") from None
    return RunSheet(source, hashlib.sha256(data).hexdigest(), tuple(rows), tuple(errors))


def read_run_sheet(path: str | Path, source: str | None = None) -> RunSheet:
    src = source or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise InputError(src, "", f"cannot read the run sheet: {err.strerror}") from None
    return parse_run_sheet(data, src)
