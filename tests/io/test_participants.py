"""The participant table against docs/formats/rating-sheets.md (v1.0)."""

from __future__ import annotations

from pathlib import Path

import openpyxl
import pytest

from pipeline import reference
from pipeline.errors import InputError
from pipeline.io.participants import PARTICIPANT_COLUMNS, read_participants

TABLE_4_5 = str(reference.path("participants.csv"))  # the thesis's 24 participants, package data
EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "formats" / "examples" / "participants.csv"
HEADER = ",".join(PARTICIPANT_COLUMNS)


def write(path, *lines, header=HEADER):
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def test_table_4_5_reads_cleanly():
    df, errors = read_participants(TABLE_4_5)
    assert errors == []
    assert len(df) == 24
    assert df["participant"].tolist() == [f"P{i}" for i in range(1, 25)]
    assert df["sex"].value_counts().to_dict() == {"M": 18, "F": 6}
    p20 = df.set_index("participant").loc["P20"]
    assert (p20["sex"], p20["weight_kg"], p20["height_m"], p20["age_years"]) == ("M", 75.0, 1.72, 36.0)
    assert df.loc[0, "source_row"] == 2 and df.loc[0, "source_file"] == TABLE_4_5
    for c in ("weight_kg", "height_m", "age_years"):
        assert df[c].dtype == float


def test_docs_example_table_reads_cleanly():
    """docs/formats/examples/participants.csv: accepted, and its rows are Table 4.5's."""
    df, errors = read_participants(EXAMPLE)
    assert errors == [] and df["participant"].tolist() == ["P1", "P2", "P20"]
    table, _ = read_participants(TABLE_4_5)
    cols = list(PARTICIPANT_COLUMNS)
    expected = table.set_index("participant").loc[df["participant"], cols[1:]].reset_index()
    assert df[cols].equals(expected[cols])


def test_lowercase_sex_upper_cased(tmp_path):
    df, errors = read_participants(write(tmp_path / "p.csv", "P1,f,50,1.6,20", "P2, m ,80,1.8,30"))
    assert errors == [] and df["sex"].tolist() == ["F", "M"]


def test_columns_any_order_and_extra_kept(tmp_path):
    p = write(tmp_path / "p.csv", "26,1.76,78,M,P1,right", header="age_years,height_m,weight_kg,sex,participant,hand")
    df, errors = read_participants(p)
    assert errors == []
    assert df.loc[0, ["participant", "sex", "weight_kg", "height_m", "age_years", "hand"]].tolist() \
        == ["P1", "M", 78.0, 1.76, 26.0, "right"]


def test_xlsx_table(tmp_path):
    wb = openpyxl.Workbook()
    for r in [PARTICIPANT_COLUMNS, ("P1", "M", 78, 1.76, 26), ("P2", "F", 59, 1.66, 24)]:
        wb.active.append(list(r))
    wb.save(tmp_path / "p.xlsx")
    df, errors = read_participants(tmp_path / "p.xlsx")
    assert errors == [] and df["weight_kg"].tolist() == [78.0, 59.0]


@pytest.mark.parametrize("row, column, token", [
    (",M,70,1.8,30", "participant", None),
    ("P9,X,70,1.8,30", "sex", "X"),
    ("P9,,70,1.8,30", "sex", ""),
    ("P9,male,70,1.8,30", "sex", "male"),
    ("P9,M,15,1.8,30", "weight_kg", "15"),
    ("P9,M,20,1.8,30", "weight_kg", "20"),
    ("P9,M,300,1.8,30", "weight_kg", "300"),
    ("P9,M,heavy,1.8,30", "weight_kg", "heavy"),
    ("P9,M,,1.8,30", "weight_kg", ""),
    ("P9,M,70,176,30", "height_m", "176"),
    ("P9,M,70,1.0,30", "height_m", "1.0"),
    ("P9,M,70,2.5,30", "height_m", "2.5"),
    ("P9,M,70,1.8,9", "age_years", "9"),
    ("P9,M,70,1.8,110", "age_years", "110"),
    ("P9,M,70,1.8,-", "age_years", "-"),
], ids=lambda x: x if isinstance(x, str) else repr(x))
def test_bad_row(tmp_path, row, column, token):
    p = write(tmp_path / "p.csv", "P1,M,78,1.76,26", row, "P3,F,50,1.6,20")
    df, errors = read_participants(p)
    assert df["participant"].tolist() == ["P1", "P3"]
    assert [(e.source, e.location) for e in errors] == [(str(p), f"row 3, column {column}")]
    reason = errors[0].reason
    assert (repr(token) in reason) if token is not None else ("empty" in reason)


def test_bounds_named_in_reason(tmp_path):
    _, errors = read_participants(write(tmp_path / "p.csv", "P1,M,78,176,26"))
    assert "1 to 2.5 m" in errors[0].reason and "centimetres" in errors[0].reason


def test_duplicate_id_excludes_all_copies(tmp_path):
    p = write(tmp_path / "p.csv", "P1,M,78,1.76,26", "P2,M,80,1.8,30", "P1,F,50,1.6,20")
    df, errors = read_participants(p)
    assert df["participant"].tolist() == ["P2"]
    assert sorted(e.location for e in errors) == ["row 2, column participant", "row 4, column participant"]
    assert all("'P1'" in e.reason and "not unique" in e.reason for e in errors)
    assert "row 4" in next(e.reason for e in errors if e.location.startswith("row 2"))


@pytest.mark.parametrize("missing", PARTICIPANT_COLUMNS)
def test_missing_column(tmp_path, missing):
    cols = [c for c in PARTICIPANT_COLUMNS if c != missing]
    p = write(tmp_path / "p.csv", ",".join("1" for _ in cols), header=",".join(cols))
    with pytest.raises(InputError) as e:
        read_participants(p)
    assert e.value.source == str(p) and repr(missing) in e.value.reason


def test_empty_file(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("")
    with pytest.raises(InputError, match="empty"):
        read_participants(p)


def test_all_rows_bad_gives_empty_frame(tmp_path):
    df, errors = read_participants(write(tmp_path / "p.csv", "P1,X,78,1.76,26"))
    assert df.empty and len(errors) == 1
    assert list(df.columns[:5]) == list(PARTICIPANT_COLUMNS)
