"""Rating sheets against the contract docs/formats/rating-sheets.md (v1.0)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import openpyxl
import pandas as pd
import pytest

from pipeline import reference
from pipeline.errors import InputError, Rejection
from pipeline.io.dynosoft import read_export
from pipeline.io.ratings import (MODES, OUTPUT_COLUMNS, RATING_COLUMNS, check_participants, cross_check,
                                 parse_rating, read_rating_sheet, read_ratings_dir, row_ranges)

HEADER = "participant,mode,frequency_hz,level,trial_id,rating,comment"
EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "formats" / "examples"


def write_csv(path, *lines, header=HEADER):
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def write_xlsx(path, rows, title="ratings"):
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = title
    for r in rows:
        ws.append(list(r))
    wb.save(path)
    return path


# ---------------------------------------------------------------- parse_rating

@pytest.mark.parametrize("token, value", [
    ("1", 1.0), ("2", 2.0), ("3", 3.0), ("4", 4.0), ("5", 5.0),
    ("3+", 3.5), ("4-", 3.5), ("5+", 5.5), ("1-", 0.5), ("2+", 2.5), ("1+", 1.5), ("5-", 4.5),
    ("3.5", 3.5), ("0.5", 0.5), ("5.5", 5.5), ("4.0", 4.0), ("4.50", 4.5),
    (4.0, 4.0), (4, 4.0), (3.5, 3.5), (np.float64(4.5), 4.5), (np.int64(2), 2.0),
    (" 2 ", 2.0), ("\t3+ ", 3.5),
], ids=lambda x: repr(x))
def test_parse_rating_valid(token, value):
    got = parse_rating(token)
    assert isinstance(got, float) and got == value


@pytest.mark.parametrize("token", ["", "   ", None, float("nan"), np.nan, "NR", "nr", " NR ", "-", " - "],
                         ids=lambda x: repr(x))
def test_parse_rating_not_recorded(token):
    assert parse_rating(token) is None


@pytest.mark.parametrize("token, shown", [
    ("4++", "4++"), ("six", "six"), ("7", "7"), ("2.3", "2.3"),          # named by the contract
    ("0", "0"), ("6", "6"), ("6.0", "6.0"), ("0.0", "0.0"), ("6-", "6-"), ("0+", "0+"), ("0-", "0-"),
    ("10-", "10-"), ("3,5", "3,5"), ("+3", "+3"), ("4 +", "4 +"), ("-4", "-4"), ("3.25", "3.25"),
    ("nan", "nan"), ("inf", "inf"), ("5.0.0", "5.0.0"), ("\u22124", "\u22124"), ("N/A", "N/A"),
    (6.0, "6"), (2.3, "2.3"), (0, "0"), (-1, "-1"), (float("inf"), "inf"),
], ids=lambda x: repr(x))
def test_parse_rating_invalid_names_token(token, shown):
    with pytest.raises(ValueError) as e:
        parse_rating(token)
    assert repr(shown) in str(e.value)


def test_parse_rating_six_minus_says_scale_is_1_to_5():
    with pytest.raises(ValueError, match="N from 1 to 5"):
        parse_rating("6-")


def test_parse_rating_two_point_three_says_half_grid():
    with pytest.raises(ValueError, match="half-point grid"):
        parse_rating("2.3")


@pytest.mark.parametrize("token", [True, False, np.bool_(True)], ids=repr)
def test_parse_rating_bool_refused(token):
    with pytest.raises(ValueError, match="true/false"):
        parse_rating(token)


def test_parse_rating_other_type_refused():
    with pytest.raises(ValueError):
        parse_rating([3])


# ---------------------------------------------------------------- reading a sheet

def test_csv_sheet_frame(tmp_path):
    p = write_csv(tmp_path / "P20.csv",
                  "P20,heave,4,1,T1,1+,",
                  "P20,pitch,1.75,3,T2,4-,felt it in the neck",
                  "P20,roll,15,5,T3,5,")
    df, errors = read_rating_sheet(p)
    assert errors == []
    assert list(df.columns) == list(OUTPUT_COLUMNS)
    assert df["participant"].tolist() == ["P20"] * 3
    assert df["mode"].tolist() == ["heave", "pitch", "roll"]
    assert df["frequency_hz"].tolist() == [4.0, 1.75, 15.0]
    assert df["level"].tolist() == [1, 3, 5]
    assert df["trial_id"].tolist() == ["T1", "T2", "T3"]
    assert df["rating_token"].tolist() == ["1+", "4-", "5"]
    assert df["rating"].tolist() == [1.5, 3.5, 5.0]
    assert df["recorded"].tolist() == [True, True, True]
    assert df["comment"].tolist() == ["", "felt it in the neck", ""]
    assert df["source_file"].tolist() == [str(p)] * 3
    assert df["source_row"].tolist() == [2, 3, 4]
    assert df["frequency_hz"].dtype == float and df["level"].dtype == np.int64
    assert df["rating"].dtype == float and df["recorded"].dtype == bool and df["source_row"].dtype == np.int64


@pytest.mark.parametrize("token", ["", "NR", "-"], ids=["empty", "NR", "dash"])
def test_not_recorded_row_kept(tmp_path, token):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,3,", f"P1,heave,4,2,T2,{token},asleep")
    df, errors = read_rating_sheet(p)
    assert errors == []
    assert len(df) == 2
    row = df.iloc[1]
    assert math.isnan(row["rating"]) and not row["recorded"] and row["rating_token"] == token
    assert row["comment"] == "asleep"


def test_csv_and_xlsx_give_identical_frames(tmp_path):
    csv_p = write_csv(tmp_path / "P5.csv",
                      "P5,heave,4,1,T1,4,", "P5,heave,4,2,T2,3+,", "P5,pitch,1.75,2,T3,3.5,note",
                      "P5,roll,2,5,T4,NR,", "P5,roll,3,5,T5,,")
    xlsx_p = write_xlsx(tmp_path / "P5.xlsx", [
        RATING_COLUMNS,
        ("P5", "heave", 4, 1, "T1", 4, None),           # numeric cell 4
        ("P5", "heave", 4, 2, "T2", "3+", None),        # text cell 3+
        ("P5", "pitch", 1.75, 2, "T3", 3.5, "note"),
        ("P5", "roll", 2, 5, "T4", "NR", None),
        ("P5", "roll", 3, 5, "T5", None, None),
    ])
    a, ea = read_rating_sheet(csv_p)
    b, eb = read_rating_sheet(xlsx_p)
    assert ea == [] and eb == []
    assert b["rating_token"].tolist() == ["4", "3+", "3.5", "NR", ""]
    pd.testing.assert_frame_equal(a.drop(columns="source_file"), b.drop(columns="source_file"))


def test_xlsx_reads_first_sheet_not_active(tmp_path):
    wb = openpyxl.Workbook()
    wb.active.append(list(RATING_COLUMNS))
    wb.active.append(["P1", "heave", 5, 3, "T1", "4", ""])
    other = wb.create_sheet("notes")
    other.append(["nothing", "here"])
    wb.active = 1
    wb.save(tmp_path / "s.xlsx")
    df, errors = read_rating_sheet(tmp_path / "s.xlsx")
    assert errors == [] and df["trial_id"].tolist() == ["T1"]


def test_xlsx_bad_row_number(tmp_path):
    p = write_xlsx(tmp_path / "s.xlsx", [RATING_COLUMNS, ("P1", "heave", 4, 1, "T1", 2, None),
                                         ("P1", "heave", 4, 2, "T2", "4++", None),
                                         ("P1", "heave", 4, 3, "T3", 4.5, None)])
    df, errors = read_rating_sheet(p)
    assert df["trial_id"].tolist() == ["T1", "T3"]
    assert [(e.source, e.location) for e in errors] == [(str(p), "row 3, column rating")]
    assert "'4++'" in errors[0].reason


def test_columns_in_other_order(tmp_path):
    p = write_csv(tmp_path / "s.csv", "x,3+,T9,2,heave,P2,6",
                  header="comment,rating,trial_id,level,mode,participant,frequency_hz")
    df, errors = read_rating_sheet(p)
    assert errors == []
    assert df.loc[0, ["participant", "mode", "frequency_hz", "level", "trial_id", "rating", "comment"]].tolist() \
        == ["P2", "heave", 6.0, 2, "T9", 3.5, "x"]


def test_extra_column_kept(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2,,Ann,0.1034", "P1,heave,4,2,T2,3,,Bob,0.2593",
                  header=HEADER + ",researcher,seat_rms_ms2")
    df, errors = read_rating_sheet(p)
    assert errors == []
    assert list(df.columns) == list(OUTPUT_COLUMNS) + ["researcher", "seat_rms_ms2"]
    assert df["researcher"].tolist() == ["Ann", "Bob"]
    assert df["seat_rms_ms2"].tolist() == ["0.1034", "0.2593"]


def test_extra_column_named_like_output_column_is_prefixed(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2,,7", header=HEADER + ",source_row")
    df, _ = read_rating_sheet(p)
    assert df.loc[0, "source_row"] == 2 and df.loc[0, "sheet_source_row"] == "7"


def test_header_names_trimmed_and_case_insensitive(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2,",
                  header=" Participant ,MODE,frequency_hz,Level,trial_id, Rating,comment")
    df, errors = read_rating_sheet(p)
    assert errors == [] and df.loc[0, "rating"] == 2.0


@pytest.mark.parametrize("missing", RATING_COLUMNS)
def test_missing_column_is_a_sheet_error(tmp_path, missing):
    cols = [c for c in RATING_COLUMNS if c != missing]
    p = write_csv(tmp_path / "s.csv", ",".join("x" for _ in cols), header=",".join(cols))
    with pytest.raises(InputError) as e:
        read_rating_sheet(p)
    assert e.value.source == str(p) and repr(missing) in e.value.reason


def test_missing_column_in_xlsx(tmp_path):
    p = write_xlsx(tmp_path / "s.xlsx", [RATING_COLUMNS[:-2], ("P1", "heave", 4, 1, "T1")])
    with pytest.raises(InputError, match="'rating'") as e:
        read_rating_sheet(p)
    assert e.value.source == str(p)


def test_duplicate_column_is_a_sheet_error(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2,,3", header=HEADER + ",rating")
    with pytest.raises(InputError, match="'rating' appears twice"):
        read_rating_sheet(p)


def test_one_bad_row_among_good(tmp_path):
    p = write_csv(tmp_path / "P3.csv",
                  "P3,heave,4,1,T1,2,", "P3,heave,4,2,T2,3,", "P3,heave,4,3,T3,4,",
                  "P3,heave,4,4,T4,4,", "P3,heave,4,5,T5,4++,", "P3,heave,5,1,T6,2,")
    df, errors = read_rating_sheet(p)
    assert df["trial_id"].tolist() == ["T1", "T2", "T3", "T4", "T6"]
    assert len(errors) == 1
    e = errors[0]
    assert isinstance(e, InputError)
    assert (e.source, e.location) == (str(p), "row 6, column rating")
    assert "'4++'" in e.reason and str(p) in str(e) and "row 6" in str(e)


def test_row_numbers_count_blank_lines(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text(HEADER + "\nP1,heave,4,1,T1,2,\n\nP1,heave,4,2,T2,six,\n", encoding="utf-8")
    df, errors = read_rating_sheet(p)
    assert df["source_row"].tolist() == [2]
    assert errors[0].location == "row 4, column rating"


def test_quoted_multiline_comment_row_numbers(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text(HEADER + '\nP1,heave,4,1,T1,2,"two\nlines"\nP1,heave,4,2,T2,seven,\n', encoding="utf-8")
    df, errors = read_rating_sheet(p)
    assert df["comment"].tolist() == ["two\nlines"]
    assert errors[0].location == "row 3, column rating"


@pytest.mark.parametrize("cells, column, token", [
    ("P1,warp,4,1,T1,2,", "mode", "warp"),
    ("P1,,4,1,T1,2,", "mode", ""),
    ("P1,heave,four,1,T1,2,", "frequency_hz", "four"),
    ("P1,heave,0,1,T1,2,", "frequency_hz", "0"),
    ("P1,heave,-3,1,T1,2,", "frequency_hz", "-3"),
    ("P1,heave,nan,1,T1,2,", "frequency_hz", "nan"),
    ("P1,heave,,1,T1,2,", "frequency_hz", ""),
    ("P1,heave,1_0,1,T1,2,", "frequency_hz", "1_0"),
    ("P1,heave,4,0,T1,2,", "level", "0"),
    ("P1,heave,4,6,T1,2,", "level", "6"),
    ("P1,heave,4,2.5,T1,2,", "level", "2.5"),
    ("P1,heave,4,x,T1,2,", "level", "x"),
    ("P1,heave,4,,T1,2,", "level", ""),
    ("P1,heave,4,1,,2,", "trial_id", None),
    (",heave,4,1,T1,2,", "participant", None),
    ("P1,heave,4,1,T1,4++,", "rating", "4++"),
    ("P1,heave,4,1,T1,7,", "rating", "7"),
], ids=lambda x: x if isinstance(x, str) else repr(x))
def test_each_row_error(tmp_path, cells, column, token):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T0,2,", cells)
    df, errors = read_rating_sheet(p)
    assert df["trial_id"].tolist() == ["T0"]
    assert [(e.source, e.location) for e in errors] == [(str(p), f"row 3, column {column}")]
    if token is not None:
        assert repr(token) in errors[0].reason
    else:
        assert "empty" in errors[0].reason


def test_mode_case_and_level_float_accepted(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,Heave,4,3.0,T1,2,")
    df, errors = read_rating_sheet(p)
    assert errors == [] and df.loc[0, "mode"] == "heave" and df.loc[0, "level"] == 3


def test_row_with_several_bad_cells_one_error_each(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,warp,4,9,T1,six,")
    df, errors = read_rating_sheet(p)
    assert df.empty and list(df.columns) == list(OUTPUT_COLUMNS)
    assert [e.location for e in errors] == ["row 2, column mode", "row 2, column level", "row 2, column rating"]


def test_row_wider_than_header(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2,,surplus", "P1,heave,4,2,T2,3,")
    df, errors = read_rating_sheet(p)
    assert df["trial_id"].tolist() == ["T2"]
    assert errors[0].location == "row 2" and "more cells" in errors[0].reason


def test_short_row_padded(tmp_path):
    p = write_csv(tmp_path / "s.csv", "P1,heave,4,1,T1,2")      # no trailing comment cell
    df, errors = read_rating_sheet(p)
    assert errors == [] and df.loc[0, "comment"] == ""


def test_header_only_gives_empty_frame(tmp_path):
    df, errors = read_rating_sheet(write_csv(tmp_path / "s.csv"))
    assert errors == [] and df.empty and list(df.columns) == list(OUTPUT_COLUMNS)


def test_utf8_bom_csv(tmp_path):
    p = tmp_path / "s.csv"
    p.write_bytes(("\ufeff" + HEADER + "\nP1,heave,4,1,T1,2,très bien\n").encode("utf-8"))
    df, errors = read_rating_sheet(p)
    assert errors == [] and df.loc[0, "comment"] == "très bien"


@pytest.mark.parametrize("name, content, reason", [
    ("s.txt", HEADER.encode(), "CSV or XLSX"),
    ("s", HEADER.encode(), "CSV or XLSX"),
    ("s.csv", b"", "empty"),
    ("s.csv", b"\n\n,,\n", "empty"),
    ("s.xlsx", b"this is not a zip file", "XLSX"),
    ("s.xlsx", b"PK\x03\x04 truncated zip", "XLSX"),
    ("s.csv", HEADER.encode() + b"\nP1,heave,4,1,T1,2,caf\xe9\n", "UTF-8"),
], ids=["txt", "no-suffix", "empty", "blank-only", "not-zip", "corrupt-zip", "latin1"])
def test_unreadable_sheet(tmp_path, name, content, reason):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(InputError, match=reason) as e:
        read_rating_sheet(p)
    assert e.value.source == str(p)


def test_xlsx_with_zip_but_no_workbook(tmp_path):
    import zipfile
    p = tmp_path / "s.xlsx"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(InputError, match="XLSX") as e:
        read_rating_sheet(p)
    assert e.value.source == str(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_rating_sheet(tmp_path / "nope.csv")


def test_thesis_table_5_1_lacks_trial_id(tmp_path):
    """The thesis table (package data) has no trial_id/comment: a sheet error naming them, not a crash."""
    with pytest.raises(InputError, match="'trial_id'.*'comment'"):
        read_rating_sheet(reference.path("thesis_table_5_1_P20.csv"))


def test_docs_example_sheet_reads_cleanly():
    """docs/formats/examples/rating-sheet-P20.csv: every token form, accepted; its L3 row rates the example export."""
    df, errors = read_rating_sheet(EXAMPLES / "rating-sheet-P20.csv")
    assert errors == [] and len(df) == 5
    assert df["rating_token"].tolist() == ["2", "4", "4+", "5.0", "NR"]
    assert df["rating"].tolist()[:4] == [2.0, 4.0, 4.5, 5.0] and math.isnan(df["rating"].iloc[4])
    assert df["recorded"].tolist() == [True, True, True, True, False]
    ex = read_export(EXAMPLES / "short-heave-5Hz.xml")
    row = df.set_index("trial_id").loc[ex.test_id]
    assert (row["participant"], row["mode"], row["frequency_hz"]) == (ex.occupant_id, ex.mode, ex.frequency_hz)


# ---------------------------------------------------------------- many sheets

def test_read_ratings_dir(tmp_path):
    a = write_csv(tmp_path / "P1.csv", "P1,heave,4,1,T1,2,", "P1,heave,4,2,T2,bad,")
    b = write_xlsx(tmp_path / "P2.xlsx", [RATING_COLUMNS + ("extra",), ("P2", "roll", 3, 1, "T3", "1-", None, "e")])
    broken = tmp_path / "P3.xlsx"
    broken.write_bytes(b"junk")
    df, errors = read_ratings_dir([a, b, broken])
    assert df["trial_id"].tolist() == ["T1", "T3"]
    assert df["extra"].tolist() == ["", "e"]
    assert df["rating"].tolist() == [2.0, 0.5]
    assert [(e.source, e.location) for e in errors] == [(str(a), "row 3, column rating"), (str(broken), "")]
    df2, errors2 = read_ratings_dir(tmp_path)            # a folder: same sheets, sorted by name
    assert df2["trial_id"].tolist() == ["T1", "T3"] and len(errors2) == 2


def test_read_ratings_dir_nothing(tmp_path):
    df, errors = read_ratings_dir([])
    assert df.empty and list(df.columns) == list(OUTPUT_COLUMNS) and errors == []


# ---------------------------------------------------------------- cross-checks

def ratings_frame(*rows, sheet="P1.csv"):
    """Rows of (participant, mode, frequency_hz, level, trial_id[, sheet, row])."""
    recs = []
    for n, r in enumerate(rows, start=2):
        src, row = (r[5], r[6]) if len(r) > 5 else (sheet, n)
        recs.append(dict(participant=r[0], mode=r[1], frequency_hz=float(r[2]), level=r[3], trial_id=r[4],
                         rating_token="3", rating=3.0, recorded=True, comment="", source_file=src, source_row=row))
    return pd.DataFrame.from_records(recs)


def runs_frame(*rows):
    """Rows of (trial_id, mode, frequency_hz, participant)."""
    return pd.DataFrame([dict(trial_id=t, mode=m, frequency_hz=float(f), participant=p, source_file=f"{t}.xml")
                         for t, m, f, p in rows])


GOOD_RUNS = [("T1", "heave", 4, "P1"), ("T2", "pitch", 1.75, "P1")]


def test_cross_check_all_good():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P1", "pitch", 1.75, 1, "T2"))
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS))
    assert rej == [] and kept["trial_id"].tolist() == ["T1", "T2"]


def test_cross_check_trial_id_names_no_export():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P1", "pitch", 1.75, 1, "T2"), ("P1", "roll", 3, 1, "T9"))
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS))
    assert kept["trial_id"].tolist() == ["T1", "T2"]
    assert rej == [Rejection("P1.csv", "row 4", "ratings", "trial_id 'T9' names no export", "T9")]


def test_cross_check_rejected_export_is_named_as_the_cause():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P1", "roll", 3, 1, "T9"))
    cause = "its export T9.xml was rejected (extract at Channel@units): unknown unit 'furlong'"
    kept, rej = cross_check(r, runs_frame(GOOD_RUNS[0]), rejected_runs={"T9": cause})
    assert kept["trial_id"].tolist() == ["T1"]
    assert rej == [Rejection("P1.csv", "row 3", "ratings", f"trial_id 'T9': {cause}", "T9")]


def test_cross_check_export_whose_rating_row_was_rejected_says_so():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"))
    why = "its rating row (P1.csv row 3) was rejected: rating token '7' is outside the scale"
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS), unused_rows={"T2": why})
    assert len(kept) == 1 and len(rej) == 1
    assert rej[0].location == "Test@id=T2" and why in rej[0].reason and "no rating row" not in rej[0].reason
    # a cause said once elsewhere (e.g. a participant missing from the table) is not repeated per export
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS), unused_rows={"T2": None})
    assert rej == []


def test_cross_check_mode_disagrees():
    r = ratings_frame(("P1", "roll", 4, 1, "T1"), ("P1", "pitch", 1.75, 1, "T2"))
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS))
    assert kept["trial_id"].tolist() == ["T2"]
    assert [(x.source, x.location, x.stage) for x in rej] == [("P1.csv", "row 2", "ratings")]
    assert "'roll'" in rej[0].reason and "'heave'" in rej[0].reason and "T1.xml" in rej[0].reason


def test_cross_check_frequency_disagrees():
    r = ratings_frame(("P1", "heave", 5, 1, "T1"), ("P1", "pitch", 1.75, 1, "T2"))
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS))
    assert kept["trial_id"].tolist() == ["T2"]
    assert len(rej) == 1 and rej[0].location == "row 2"
    assert "5 Hz" in rej[0].reason and "4 Hz" in rej[0].reason and "T1.xml" in rej[0].reason


def test_cross_check_frequency_within_tolerance():
    r = ratings_frame(("P1", "heave", 4 * (1 + 5e-7), 1, "T1"))
    kept, rej = cross_check(r, runs_frame(GOOD_RUNS[0]))
    assert rej == [] and len(kept) == 1


def test_cross_check_frequency_just_outside_tolerance():
    r = ratings_frame(("P1", "heave", 4 * (1 + 3e-6), 1, "T1"))
    kept, rej = cross_check(r, runs_frame(GOOD_RUNS[0]))
    assert kept.empty and len(rej) == 1


def test_cross_check_occupant_disagrees():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"))
    kept, rej = cross_check(r, runs_frame(("T1", "heave", 4, "P7")))
    assert kept.empty and len(rej) == 1
    assert "'P1'" in rej[0].reason and "'P7'" in rej[0].reason and "T1.xml" in rej[0].reason


@pytest.mark.parametrize("empty", [None, np.nan, ""], ids=repr)
def test_cross_check_export_is_empty_car(empty):
    r = ratings_frame(("P1", "heave", 4, 1, "T1"))
    kept, rej = cross_check(r, runs_frame(("T1", "heave", 4, empty)))
    assert kept.empty and len(rej) == 1 and "no occupant" in rej[0].reason


def test_cross_check_one_rejection_per_fault():
    r = ratings_frame(("P1", "roll", 5, 1, "T1"))
    kept, rej = cross_check(r, runs_frame(("T1", "heave", 4, "P7")))
    assert kept.empty and len(rej) == 3 and {x.location for x in rej} == {"row 2"}


def test_cross_check_duplicate_design_cell_across_sheets():
    r = ratings_frame(("P1", "heave", 4, 1, "T1", "a.csv", 2), ("P1", "pitch", 1.75, 1, "T2", "a.csv", 3),
                      ("P1", "heave", 4.0, 1, "T3", "b.xlsx", 7))
    runs = runs_frame(*GOOD_RUNS, ("T3", "heave", 4, "P1"))
    kept, rej = cross_check(r, runs)
    assert kept["trial_id"].tolist() == ["T2"]
    # one rejection for the repeated cell, naming both locations
    assert [(x.source, x.location) for x in rej] == [("a.csv", "row 2")]
    assert "a.csv row 2, b.xlsx row 7" in rej[0].reason
    assert "level 1" in rej[0].reason and "heave" in rej[0].reason and "on 2 rating rows" in rej[0].reason


def test_cross_check_three_copies_are_one_rejection_naming_all():
    r = ratings_frame(*[("P1", "heave", 4, 1, f"T{i}") for i in (1, 2, 3)])
    runs = runs_frame(*[(f"T{i}", "heave", 4, "P1") for i in (1, 2, 3)])
    kept, rej = cross_check(r, runs)
    assert kept.empty and len(rej) == 1
    assert rej[0].location == "rows 2-4" and "P1.csv rows 2-4" in rej[0].reason and "3 rating rows" in rej[0].reason


def test_cross_check_same_cell_other_participant_is_fine():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P2", "heave", 4, 1, "T2"))
    kept, rej = cross_check(r, runs_frame(("T1", "heave", 4, "P1"), ("T2", "heave", 4, "P2")))
    assert rej == [] and len(kept) == 2


def test_cross_check_duplicate_trial_id():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P1", "heave", 4, 2, "T1"), ("P1", "pitch", 1.75, 1, "T2"))
    kept, rej = cross_check(r, runs_frame(*GOOD_RUNS))
    assert kept["trial_id"].tolist() == ["T2"]
    assert [x.location for x in rej] == ["rows 2-3"]
    assert "trial_id 'T1'" in rej[0].reason and "P1.csv rows 2-3" in rej[0].reason and rej[0].trial_id == "T1"


def test_cross_check_export_with_occupant_but_no_rating_row():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"))
    runs = runs_frame(*GOOD_RUNS, ("E1", "heave", 4, None))          # empty car: not reported
    kept, rej = cross_check(r, runs)
    assert kept["trial_id"].tolist() == ["T1"]
    assert len(rej) == 1
    x = rej[0]
    assert (x.source, x.location, x.stage) == ("T2.xml", "Test@id=T2", "ratings")
    assert x.reason.startswith("export with an occupant but no rating row")


def test_cross_check_duplicate_export_ids():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"))
    runs = pd.concat([runs_frame(GOOD_RUNS[0]), runs_frame(GOOD_RUNS[0]).assign(source_file="copy.xml")])
    kept, rej = cross_check(r, runs)
    assert kept.empty and "2 exports" in rej[0].reason and "copy.xml" in rej[0].reason


def test_cross_check_non_unique_index():
    r = pd.concat([ratings_frame(("P1", "heave", 4, 1, "T1")), ratings_frame(("P1", "roll", 3, 1, "T9"))])
    kept, rej = cross_check(r, runs_frame(GOOD_RUNS[0]))
    assert kept["trial_id"].tolist() == ["T1"] and len(rej) == 1


def test_cross_check_on_sheet_read_from_disk(tmp_path):
    p = write_csv(tmp_path / "P1.csv", "P1,heave,4,1,T1,3+,", "P1,pitch,1.75,1,T2,NR,")
    df, _ = read_rating_sheet(p)
    kept, rej = cross_check(df, runs_frame(*GOOD_RUNS))
    assert rej == [] and kept["recorded"].tolist() == [True, False]


def test_check_participants_unknown():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), ("P99", "heave", 4, 1, "T2"))
    kept, rej = check_participants(r, pd.DataFrame({"participant": ["P1", "P2"]}))
    assert kept["participant"].tolist() == ["P1"]
    assert [(x.source, x.location) for x in rej] == [("P1.csv", "row 3")]
    assert "participant 'P99' is not in the participant table" in rej[0].reason
    kept2, rej2 = check_participants(r, ["P1", "P99"])
    assert len(kept2) == 2 and rej2 == []


def test_check_participants_unknown_is_one_message_naming_its_rows():
    r = ratings_frame(("P1", "heave", 4, 1, "T1"), *[("P9", "heave", f, 1, f"T{f}") for f in (2, 3, 4, 6)])
    r.loc[4, "source_row"] = 9
    kept, rej = check_participants(r, ["P1"])
    assert kept["participant"].tolist() == ["P1"]
    assert len(rej) == 1 and rej[0].location == "rows 3-5, 9" and "none of their 4 rating row(s)" in rej[0].reason


def test_row_ranges():
    assert row_ranges([7]) == "row 7"
    assert row_ranges([5, 2, 3, 4, 9, 11, 10]) == "rows 2-5, 9-11"


def test_modes_constant():
    assert MODES == ("heave", "pitch", "roll")


# ---------------------------------------------------------------- properties

from hypothesis import given, strategies as st  # noqa: E402

from pipeline.io.ratings import RATING_VALUES  # noqa: E402


@given(st.one_of(st.text(max_size=6), st.floats(allow_nan=True), st.integers(-10, 10), st.none()))
def test_parse_rating_total(token):
    """Any token is not recorded, a grid value, or a ValueError that shows it -- never another failure."""
    try:
        v = parse_rating(token)
    except ValueError as e:
        assert "rating" in str(e)
    else:
        assert v is None or v in RATING_VALUES


@given(st.sampled_from(RATING_VALUES))
def test_parse_rating_grid_round_trip(v):
    assert parse_rating(f"{v}") == v == parse_rating(v)
    n = int(v + 0.5)
    if 1 <= n <= 5 and v != n:
        assert parse_rating(f"{n}-") == v
