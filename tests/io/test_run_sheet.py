"""The run sheet: sheet faults raise, row faults are that row's with its line and column."""

from __future__ import annotations

import re

import pytest

from pipeline.errors import InputError
from pipeline.io.run_sheet import parse_run_sheet

HEAD = "file,trial_id,mode,wave_type,frequency_hz,ramp_s,duration_s,start_s,end_s,participant,ballast_kg"


def sheet(*rows: str, head: str = HEAD):
    return parse_run_sheet(("\n".join([head, *rows]) + "\n").encode("utf-8"), "runs.csv")


def test_good_rows_are_read_with_their_lines():
    s = sheet("a.mf4,T1,heave,sine,2.0,2,10,,,P1,", "", "s.mf4,T2,pitch,sine,3.5,1,,12.5,22.5,,51")
    assert [r.line for r in s.rows] == [2, 4] and not s.errors
    t1, t2 = s.rows
    assert (t1.file, t1.trial_id, t1.frequency_hz, t1.duration_s, t1.participant) == ("a.mf4", "T1", 2.0, 10.0, "P1")
    assert (t2.start_s, t2.end_s, t2.duration_s, t2.ballast_kg, t2.participant) == (12.5, 22.5, None, 51.0, None)
    assert t1.amplitudes_mm is None and t1.key() != t2.key()


def test_a_byte_order_mark_and_amplitudes_are_read():
    head = HEAD + ",amplitude_mm_FL,amplitude_mm_FR,amplitude_mm_RL,amplitude_mm_RR,phase_deg_FL,phase_deg_FR,phase_deg_RL,phase_deg_RR"
    data = ("\ufeff" + head + "\na.rsp,T1,roll,sine,4,2,10,,,,,1,1,1,1,0,180,0,180\n").encode("utf-8")
    row = parse_run_sheet(data).rows[0]
    assert row.amplitudes_mm == (1.0,) * 4 and row.phases_deg == (0.0, 180.0, 0.0, 180.0)


@pytest.mark.parametrize("row, location, pattern", [
    ("a.mf4,T1,heve,sine,2,2,10,,,,", "row 2, column mode", r"unknown mode 'heve'; did you mean 'heave'"),
    ("a.mf4,T1,heave,sinus,2,2,10,,,,", "row 2, column wave_type", "unknown wave type"),
    ("a.mf4,T1,heave,sine,-2,2,10,,,,", "row 2, column frequency_hz", "must be positive"),
    ("a.mf4,T1,heave,sine,2,-1,10,,,,", "row 2, column ramp_s", "must not be negative"),
    ("a.mf4,T1,heave,sine,2,2,ten,,,,", "row 2, column duration_s", "not a number: 'ten'"),
    ("a.mf4,T1,heave,sine,2,2,,20,10,,", "row 2, column end_s", "not after start"),
    ("a.mf4,T1,heave,sine,2,2,10,,,P1,51", "row 2, column ballast_kg", "both a participant and a ballast"),
    (",T1,heave,sine,2,2,10,,,,", "row 2, column file", "empty"),
    ("a.mf4,T1,heave,sine,2,2,10,,", "row 2", "9 cells for 11 columns"),
])
def test_row_faults_name_row_and_column_and_keep_the_others(row, location, pattern):
    s = sheet(row, "b.mf4,T2,heave,sine,2,2,10,,,,")
    assert [r.trial_id for r in s.rows] == ["T2"]
    (err,) = s.errors
    assert err.location == location and err.source == "runs.csv"
    assert re.search(pattern, err.reason), err.reason


def test_partial_amplitudes_are_refused():
    head = HEAD + ",amplitude_mm_FL,amplitude_mm_FR"
    (err,) = sheet("a.mf4,T1,heave,sine,2,2,10,,,,,1,1", head=head).errors
    assert err.location == "row 2, column amplitude_mm_RL" and "all four or none" in err.reason
    assert err.trial_id == "T1"


@pytest.mark.parametrize("head, location, pattern", [
    ("file,trial_id,mode,wave_type,frequency_hz", "header", "missing column.*ramp_s"),
    (HEAD + ",frequncy", "column 'frequncy'", r"did you mean 'frequency_hz'"),
    (HEAD + ",mode", "column 'mode'", "column given twice"),
])
def test_sheet_faults_raise(head, location, pattern):
    with pytest.raises(InputError, match=pattern) as err:
        sheet(head=head)
    assert err.value.location == location
    with pytest.raises(InputError, match="empty run sheet"):
        parse_run_sheet(b"")
