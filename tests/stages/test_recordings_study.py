"""A study recorded as a lab records it (MDF4, TDMS, RPC III with a channel map and a run sheet) gives
the tables the same study gives as Dynosoft XML exports; every map and run-sheet fault is a rejection
with its reason, the good runs are kept and nothing is written into the raw folder.

The recordings are written by each format's own writer (``tests/io/recording_files.py``) from the toy
study's exports; the XML study's tables are the truth the recorded study must reproduce.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "io"))
import recording_files as rf  # noqa: E402
import recording_study  # noqa: E402

from pipeline.__main__ import main  # noqa: E402
from pipeline.io.dynosoft import read_export  # noqa: E402
from pipeline.tables import read_provenance  # noqa: E402

STAGES = ("extract", "metrics", "transmissibility", "ratings", "statistics")
SOURCE_COLUMNS = {"source_file", "source_format", "source_sha256", "signals_file", "source"}



def run_stages(raw: Path, out: Path, *extra: str) -> int:
    code = 0
    for stage in STAGES:
        jobs = ["--jobs", "1"] if stage in ("extract", "metrics", "transmissibility") else []
        code = max(code, main([stage, "--raw", str(raw), "--out", str(out), *jobs, *extra]))
    return code


def trial_ids(raw: Path) -> list[str]:
    return sorted(read_export(p).test_id for p in (raw / "dynosoft").rglob("*.xml"))


@pytest.fixture(scope="module")
def xml_tables(toy_raw, tmp_path_factory):
    out = tmp_path_factory.mktemp("xml_out")
    assert run_stages(toy_raw, out, "--strict") == 0
    return out


def plan_for(ids: list[str]):
    char = [t for t in ids if t.startswith("CHAR")]
    exposure = [t for t in ids if not t.startswith("CHAR")]
    plan = {char[0]: "mdf4", char[1]: "tdms", char[2]: "rpc3", exposure[0]: "tdms", exposure[1]: "rpc3",
            exposure[2]: "mdf4"}
    sessions = {"session-pitch": ("mdf4", char[4:8]), "session-P1": ("tdms", exposure[3:7])}
    return plan, sessions


def comparable(path: Path) -> pd.DataFrame:
    df = pd.read_parquet(path)
    df = df.drop(columns=[c for c in df.columns if c in SOURCE_COLUMNS])
    keys = [c for c in df.columns if df[c].dtype == object or str(df[c].dtype) in ("string", "category")]
    return df.sort_values(keys, kind="stable").reset_index(drop=True) if keys else df


def test_a_mixed_study_gives_the_same_tables_as_the_all_xml_study(toy_raw, xml_tables, tmp_path, folder_hash):
    ids = trial_ids(toy_raw)
    plan, sessions = plan_for(ids)
    raw = tmp_path / "raw"
    recording_study.convert(toy_raw, raw, plan, sessions)
    before = folder_hash(raw)
    out = tmp_path / "out"
    assert run_stages(raw, out, "--strict") == 0
    assert folder_hash(raw) == before, "raw data must be immutable"
    runs = pd.read_parquet(out / "runs.parquet")
    assert runs["source_format"].value_counts().to_dict() == {"dynosoft-xml": len(ids) - 14, "tdms": 6, "mdf4": 6,
                                                              "rpc3": 2}
    tables = sorted(p.name for p in xml_tables.glob("*.parquet") if p.name != "rejected.parquet")
    assert {"runs.parquet", "trial_metrics.parquet", "transmissibility.parquet", "ratings.parquet"} <= set(tables)
    for name in tables:
        a, b = comparable(xml_tables / name), comparable(out / name)
        assert list(a.columns) == list(b.columns) and len(a) == len(b), name
        # Within float32 precision: a recording stores float32 samples, an XML export may hold decimal
        # text (the toy study writes some exports so); the statistics sum in another order (the runs
        # are listed in another order) and a spread of nearly equal values cancels, hence the scale.
        for col in a.columns:
            if a[col].dtype.kind == "f":
                scale = np.nanmax(np.abs(a[col])) if a[col].notna().any() else 0.0
                np.testing.assert_allclose(b[col], a[col], rtol=1e-6, atol=1e-7 * scale, err_msg=f"{name}:{col}")
            else:
                assert a[col].astype(str).tolist() == b[col].astype(str).tolist(), f"{name}:{col}"
    prov = read_provenance(out / "runs.parquet")
    paths = {s["path"] for s in prov["sources"]}
    assert {"channels.toml", "runs.csv", "recordings/session-pitch.mf4"} <= paths
    assert prov["parameters"]["channel_map_sha256"] == hashlib.sha256((raw / "channels.toml").read_bytes()).hexdigest()
    assert prov["parameters"]["run_sheet_sha256"] == hashlib.sha256((raw / "runs.csv").read_bytes()).hexdigest()


def test_int16_rpc3_and_measured_pad_amplitudes(toy_raw, xml_tables, tmp_path):
    """RPC III counts (int16) give the metrics to within their quantisation; pad amplitudes and
    phases left out of the run sheet are measured from the pad displacement channels."""
    ids = trial_ids(toy_raw)
    plan = {ids[0]: "rpc3-int16", ids[1]: "rpc3-library", ids[5]: "mdf4", ids[20]: "mdf4"}
    raw = tmp_path / "raw"
    recording_study.convert(toy_raw, raw, plan, give_amplitudes=False)
    out = tmp_path / "out"
    assert main(["extract", "--raw", str(raw), "--out", str(out), "--jobs", "1", "--strict"]) == 0
    assert main(["metrics", "--raw", str(raw), "--out", str(out), "--jobs", "1", "--strict"]) == 0
    key = ["trial_id", "channel", "weighting"]
    a = pd.read_parquet(xml_tables / "trial_metrics.parquet").set_index(key).sort_index()
    b = pd.read_parquet(out / "trial_metrics.parquet").set_index(key).sort_index()
    for tid in (ids[0], ids[1]):
        ra, rb = a.loc[tid, "rms"], b.loc[tid, "rms"]
        # half a count of a 32752-count full scale, spread over the signal: far below 1e-3 of each channel's RMS
        np.testing.assert_allclose(rb, ra, rtol=1e-3)
        assert not np.allclose(rb, ra, rtol=1e-9), "int16 counts cannot be bit-exact"
    runs_a = pd.read_parquet(xml_tables / "runs.parquet").set_index("trial_id")
    runs_b = pd.read_parquet(out / "runs.parquet").set_index("trial_id")
    for tid in plan:
        for c in ("FL", "FR", "RL", "RR"):
            assert runs_b.loc[tid, f"amplitude_mm_{c}"] == pytest.approx(runs_a.loc[tid, f"amplitude_mm_{c}"], rel=5e-3)
            d = (runs_b.loc[tid, f"phase_deg_{c}"] - runs_a.loc[tid, f"phase_deg_{c}"] + 180) % 360 - 180
            assert abs(d) < 0.5, (tid, c, d)


def _write_like(raw: Path, name: str, like: str, fmt: str, *, drop=(), cut: float | None = None) -> None:
    """A recording ``name`` with the channels of export ``like`` (some dropped), optionally truncated."""
    path = next(p for p in (raw / "dynosoft").rglob("*.xml") if read_export(p).test_id == like)
    e = read_export(path)
    chans = {recording_study.LOGGER.format(c.name): (c.file_values(), c.units) for c in e.channels if c.name not in drop}
    target = raw / "recordings" / name
    recording_study._write(fmt, target, chans, e.sample_rate_hz, datetime.fromisoformat(e.started).astimezone())
    if cut is not None:
        data = target.read_bytes()
        target.write_bytes(data[: int(len(data) * cut)])


def test_run_sheet_and_map_faults_of_one_run_are_its_rejection_and_the_rest_is_kept(toy_raw, tmp_path, capsys,
                                                                                   folder_hash):
    ids = trial_ids(toy_raw)
    plan, _sessions = plan_for(ids)
    raw = tmp_path / "raw"
    recording_study.convert(toy_raw, raw, plan)
    sheet = pd.read_csv(raw / "runs.csv", dtype=str, keep_default_na=False)
    template = sheet.iloc[0].to_dict()
    extra = []
    # a row whose file is missing; a frequency 5 % off; a file without its A5; corrupt files of each format
    free = [t for t in ids if t.startswith("CHAR") and t not in plan][:5]
    faults = {
        free[0]: ("gone.mf4", None, r"file recordings/gone.mf4 not found"),
        free[1]: (f"{free[1]}.mf4", dict(drop=("A5",)), r"missing triangle channel\(s\) A5: channels.toml line \d+"),
        free[2]: (f"{free[2]}.mf4", dict(cut=0.5), r"damaged or truncated"),
        free[3]: (f"{free[3]}.tdms", dict(cut=0.6), r"damaged or truncated"),
        free[4]: (f"{free[4]}.rsp", dict(cut=0.7), r"truncated: the header promises"),
    }
    for tid, (file, how, _p) in faults.items():
        e = next(read_export(p) for p in (raw / "dynosoft").rglob("*.xml") if read_export(p).test_id == tid)
        if how is not None:
            fmt = {".mf4": "mdf4", ".tdms": "tdms", ".rsp": "rpc3"}[Path(file).suffix]
            _write_like(raw, file, tid, fmt, **how)
        extra.append(dict(template, file=file, trial_id=tid, frequency_hz=repr(e.frequency_hz),
                          mode=e.mode, ballast_kg=repr(e.ballast_kg), participant=""))
    off = plan_for(ids)[0]
    wrong = next(t for t, f in off.items() if f == "mdf4")
    sheet.loc[sheet["trial_id"] == wrong, "frequency_hz"] = repr(float(sheet.loc[sheet["trial_id"] == wrong,
                                                                                 "frequency_hz"].iloc[0]) * 1.05)
    shutil.copy(raw / "recordings" / f"{wrong}.mf4", raw / "recordings" / "orphan.mf4")  # no row names it
    pd.concat([sheet, pd.DataFrame(extra)]).to_csv(raw / "runs.csv", index=False)
    for p in (raw / "dynosoft").rglob("*.xml"):  # the faulty runs exist only as recordings
        if read_export(p).test_id in faults:
            p.unlink()
    before = folder_hash(raw)
    out = tmp_path / "out"
    code = main(["extract", "--raw", str(raw), "--out", str(out), "--jobs", "2", "--strict"])
    assert code == 1, "--strict must fail when anything is rejected"
    assert folder_hash(raw) == before, "nothing is written into the raw folder"
    rej = pd.read_parquet(out / "rejected.parquet")
    runs = pd.read_parquet(out / "runs.parquet")
    for tid, (_f, _h, pattern) in faults.items():
        reason = " ".join(rej.loc[rej["trial_id"] == tid, "location"] + ": " + rej.loc[rej["trial_id"] == tid, "reason"])
        assert re.search(pattern, reason), (tid, reason)
        assert tid not in set(runs["trial_id"])
    freq = rej[rej["trial_id"] == wrong]
    assert freq["source"].tolist() == ["runs.csv"] and re.search(r"row \d+, column frequency_hz", freq["location"].iloc[0])
    assert "dominant frequency" in freq["reason"].iloc[0] and "-4.8%" in freq["reason"].iloc[0]
    orphan = rej[rej["source"] == "recordings/orphan.mf4"]
    assert "no row of runs.csv names this recording" in orphan["reason"].iloc[0]
    kept = set(ids) - set(faults) - {wrong}
    assert set(runs["trial_id"]) == kept
    printed = capsys.readouterr().out
    assert f"{len(kept)} runs, {len(faults) + 2} rejected" in printed


@pytest.mark.parametrize("fault, pattern", [
    ("role", r"channels.toml: line {line} role: unknown role 'A9'"),
    ("missing", r"channels.toml: missing: the recordings under recordings/ need channels.toml in the raw folder"),
])
def test_a_map_fault_rejects_every_recording_and_keeps_the_xml_runs(toy_raw, tmp_path, fault, pattern):
    ids = trial_ids(toy_raw)
    plan, sessions = plan_for(ids)
    raw = tmp_path / "raw"
    recording_study.convert(toy_raw, raw, plan, sessions)
    cmap = raw / "channels.toml"
    if fault == "role":
        lines = cmap.read_text().split("\n")
        k = lines.index('role = "A1"')
        lines[k] = 'role = "A9"'
        cmap.write_text("\n".join(lines))
        assert lines[k - 2] == "[[channel]]"
        pattern = pattern.format(line=k - 1)  # the entry's header, 1-based
    else:
        cmap.unlink()
    out = tmp_path / "out"
    assert main(["extract", "--raw", str(raw), "--out", str(out), "--jobs", "1"]) == 0  # said, not fatal
    rej = pd.read_parquet(out / "rejected.parquet")
    assert set(rej["source"]) == {f"recordings/{p.name}" for p in (raw / "recordings").iterdir()}
    assert rej["reason"].str.contains(pattern).all(), rej["reason"].iloc[0]
    runs = pd.read_parquet(out / "runs.parquet")
    assert set(runs["source_format"]) == {"dynosoft-xml"} and len(runs) == len(ids) - 14


def test_the_documented_example_reads_as_its_readme_says(tmp_path, folder_hash):
    """docs/formats/examples/mts-mdf4: one MDF4 session cut into three heave runs by its run sheet,
    the pad drive measured (the toy rig drives 80 mm/s peak pad velocity: amplitude 80 / (2 pi f) mm)."""
    example = Path(__file__).parents[2] / "docs" / "formats" / "examples" / "mts-mdf4"
    before = folder_hash(example)
    for stage in ("extract", "metrics", "transmissibility"):
        assert main([stage, "--raw", str(example), "--out", str(tmp_path), "--jobs", "1", "--strict"]) == 0
    assert folder_hash(example) == before
    runs = pd.read_parquet(tmp_path / "runs.parquet").set_index("trial_id")
    assert sorted(runs.index) == ["CHAR-heave-1Hz", "CHAR-heave-2.5Hz", "CHAR-heave-5Hz"]
    assert set(runs["source_file"]) == {"recordings/session-2024-03-01.mf4"} and set(runs["source_format"]) == {"mdf4"}
    for tid, r in runs.iterrows():
        for c in ("FL", "FR", "RL", "RR"):
            assert r[f"amplitude_mm_{c}"] == pytest.approx(80 / (2 * np.pi * r["frequency_hz"]), rel=5e-3), tid
    assert runs.loc["CHAR-heave-2.5Hz", "started"] == "2024-03-01T09:30:14+00:00"
    assert len(pd.read_parquet(tmp_path / "transmissibility.parquet")) == 9
