"""Each bad input, run from the command line, says its cause on the console (issue: every problem is said
where the user is looking). One mistake at a time, on a copy of the small toy study."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from pipeline.__main__ import main
from pipeline.simulate.toy import write_toy_study


def _all(raw: Path, tmp: Path, *extra: str) -> int:
    return main(["all", "--raw", str(raw), "--out", str(tmp / "out"), "--reports", str(tmp / "reports"),
                 "--jobs", "1", *extra])


def _rejected(tmp: Path) -> pd.DataFrame:
    return pd.read_parquet(tmp / "out" / "rejected.parquet")


def _edit_sheet(path: Path, row: int, column: str, value: str) -> None:
    """Set one cell of a CSV sheet (row: spreadsheet row number, header = 1), keeping its line endings."""
    text = path.read_bytes().decode()
    eol = "\r\n" if "\r\n" in text else "\n"
    lines = text.split(eol)
    header = lines[0].split(",")
    cells = lines[row - 1].split(",")
    cells[header.index(column)] = value
    lines[row - 1] = ",".join(cells)
    path.write_bytes(eol.join(lines).encode())


def _sheet_cell(path: Path, row: int, column: str) -> str:
    return pd.read_csv(path, dtype=str, keep_default_na=False).iloc[row - 2][column]


# --- the folder itself ----------------------------------------------------------------

def test_mistyped_raw_path(tmp_path, capsys):
    assert _all(tmp_path / "mystudyy", tmp_path) == 2
    err = capsys.readouterr().err
    assert "mystudyy" in err and "does not exist" in err and "RAW/dynosoft/**/*.xml" in err
    assert not (tmp_path / "mystudyy").exists()


def test_empty_folder(tmp_path, capsys):
    (tmp_path / "raw").mkdir()
    assert _all(tmp_path / "raw", tmp_path) == 2
    err = capsys.readouterr().err
    assert "no Dynosoft exports found under dynosoft/" in err and "the folder is empty" in err
    assert "expected layout" in err
    assert not (tmp_path / "out").exists()  # nothing was run


def test_exports_outside_dynosoft_are_pointed_to(toy_copy, tmp_path, capsys):
    shutil.move(toy_copy / "dynosoft", toy_copy / "exports")
    assert _all(toy_copy, tmp_path) == 2
    err = capsys.readouterr().err
    n = len(list((toy_copy / "exports").rglob("*.xml")))
    assert f"{n} .xml file(s) elsewhere in the folder: exports/" in err and "belong under" in err


def test_ratings_folder_without_sheets(toy_copy, tmp_path, capsys):
    for sheet in (toy_copy / "ratings").glob("*.csv"):
        sheet.rename(sheet.with_suffix(".ods"))
    assert _all(toy_copy, tmp_path) == 2
    err = capsys.readouterr().err
    assert "ratings/ holds no rating sheet" in err and "ratings/P1.ods" in err


def test_sheets_without_participant_table(toy_copy, tmp_path, capsys):
    (toy_copy / "participants.csv").unlink()
    assert _all(toy_copy, tmp_path) == 2
    assert "participants.csv not found" in capsys.readouterr().err


def test_occupied_exports_without_any_sheets(toy_copy, tmp_path, capsys):
    shutil.rmtree(toy_copy / "ratings")
    (toy_copy / "participants.csv").unlink()
    assert _all(toy_copy, tmp_path) == 2
    assert re.search(r"\d+ export\(s\) have an occupant \(P1, P2\) but there are no rating sheets",
                     capsys.readouterr().err)


# --- one bad file: the cause, on the console and for the rows it affects ------------------

@pytest.mark.parametrize("damage, reason", [
    (lambda t: t.replace('units="g"', 'units="furlong"', 1), "unknown unit 'furlong'"),
    (lambda t: re.sub(r'samples="\d+"', 'samples="17"', t, count=1), "17 samples disagree with duration"),
], ids=["unknown-unit", "sample-count"])
def test_rejected_export_is_the_cause_of_its_rating_row(toy_copy, tmp_path, capsys, damage, reason):
    export = sorted((toy_copy / "dynosoft" / "P1").glob("*L1.xml"))[0]
    export.write_text(damage(export.read_text()))
    tid = export.stem
    assert _all(toy_copy, tmp_path) == 0
    err = capsys.readouterr().err
    rel = export.relative_to(toy_copy).as_posix()
    assert f"{rel}: " in err and reason in err            # extract says why, on the console
    assert f"trial_id '{tid}': its export {rel} was rejected (extract" in err   # and so does its rating row
    assert "names no export" not in err
    assert str(tmp_path / "out" / "rejected.parquet") in err
    rej = _rejected(tmp_path)
    row = rej[(rej["stage"] == "ratings") & (rej["trial_id"] == tid)]
    assert len(row) == 1 and reason in row["reason"].iloc[0]


def test_rejected_rating_is_the_cause_for_its_export(toy_copy, tmp_path, capsys):
    sheet = toy_copy / "ratings" / "P1.csv"
    tid = _sheet_cell(sheet, 3, "trial_id")
    _edit_sheet(sheet, 3, "rating", "7")
    assert _all(toy_copy, tmp_path) == 0
    err = capsys.readouterr().err
    assert "ratings/P1.csv: row 3, column rating: rating token '7' is outside the scale" in err
    assert (f"Test@id={tid}: export with an occupant whose rating row was not used: its rating row "
            "(ratings/P1.csv row 3) was rejected") in err
    assert "no rating row" not in err


def test_missing_participant_is_one_message(toy_copy, tmp_path, capsys):
    table = toy_copy / "participants.csv"
    lines = table.read_text().splitlines(keepends=True)
    table.write_text("".join(line for line in lines if not line.startswith("P2,")))
    n_rows = len(pd.read_csv(toy_copy / "ratings" / "P2.csv"))
    assert _all(toy_copy, tmp_path) == 0
    err = capsys.readouterr().err
    assert err.count("'P2'") == 1
    assert (f"ratings/P2.csv: rows 2-{n_rows + 1}: participant 'P2' is not in the participant table "
            f"(participants.csv): none of their {n_rows} rating row(s) is used") in err
    rej = _rejected(tmp_path)
    assert (rej["reason"].str.contains("P2")).sum() == 1


def test_duplicated_sheet_row_is_one_rejection_with_both_locations(toy_copy, tmp_path, capsys):
    sheet = toy_copy / "ratings" / "P1.csv"
    text = sheet.read_bytes().decode()
    eol = "\r\n" if "\r\n" in text else "\n"
    lines = text.rstrip(eol).split(eol)
    sheet.write_bytes((eol.join(lines + [lines[4]]) + eol).encode())   # row 5 again, as the last row
    last = len(lines) + 1
    assert _all(toy_copy, tmp_path) == 0
    err = capsys.readouterr().err
    rej = _rejected(tmp_path)
    dup = rej[rej["reason"].str.contains("rating rows")]
    assert len(dup) == 2  # one for the repeated design cell, one for the repeated trial_id
    assert (dup["location"] == f"rows 5, {last}").all()
    assert dup["reason"].str.contains(f"ratings/P1.csv rows 5, {last}", regex=False).all()
    for col in ("source", "location", "reason"):  # every path relative to the raw folder
        assert not rej[col].str.contains(str(toy_copy), regex=False).any()
    assert str(toy_copy) not in err.replace(str(tmp_path / "out"), "")


def test_too_few_levels_are_said_in_the_statistics_line(tmp_path, capsys):
    raw = tmp_path / "raw"
    write_toy_study(raw, participants=3, seed=3, frequencies={"heave": (2.0, 6.0), "pitch": (3.0,), "roll": (4.0,)},
                    characterisation_hz=(2.0,))
    for x in (raw / "dynosoft").rglob("*-L[345].xml"):
        x.unlink()
    for sheet in (raw / "ratings").glob("*.csv"):
        df = pd.read_csv(sheet, dtype=str, keep_default_na=False)
        df[df["level"].astype(int) <= 2].to_csv(sheet, index=False)
    assert _all(raw, tmp_path) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("statistics:"))
    assert "0 models fitted" in line and "models not fitted: 7 (7 with fewer than 3 magnitude levels)" in line


# --- a closed pipe is not an error worth a traceback -----------------------------------

@pytest.mark.parametrize("argv", [["models"], ["modes", "--model", "full_car_7dof", "--json"],
                                  ["frf", "--model", "half_car_4dof", "--input", "heave", "--output", "floor",
                                   "--freq", "0.5:20:0.5"],
                                  ["raw-status", "--raw", "NOPE", "--default"]],
                         ids=["models", "modes-json", "frf", "raw-status"])
def test_closed_pipe_is_quiet(argv, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=tmp_path)
    proc.stdout.close()  # the reader is gone before the first line, as with `| head -0`
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode in (0, 141)
