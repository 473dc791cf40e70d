"""End-to-end ETL on a small simulated study whose answers are known in closed form.

The toy study (pipeline.simulate.toy) moves the body and seat planes through
base-excitation SDOF transmissibilities; the expected values here are that
formula written out again, and the seat targets are the rating-sheet
contract's table, not numbers from the code under test.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.__main__ import main
from pipeline.tables import read_provenance

BODY = {"heave": (1.75, 0.3), "pitch": (2.0, 0.3), "roll": (2.3, 0.3)}  # toy.py's documented physics
SEAT = (4.5, 0.25)
TARGETS = {"heave": [0.10, 0.25, 0.40, 0.63, 1.00], "pitch": [0.10, 0.16, 0.25, 0.40, 0.63],
           "roll": [0.10, 0.16, 0.25, 0.40, 0.63]}  # rating-sheets.md, seat RMS m/s^2


def T(f, fn, zeta):
    r = f / fn
    return (1 + 2j * zeta * r) / (1 - r * r + 2j * zeta * r)



@pytest.fixture(scope="module")
def processed(toy_raw, tmp_path_factory, folder_hash):
    out = tmp_path_factory.mktemp("processed")
    before = folder_hash(toy_raw)
    assert main(["all", "--raw", str(toy_raw), "--out", str(out), "--reports", str(out / "reports"),
                 "--jobs", "2", "--strict"]) == 0
    assert folder_hash(toy_raw) == before, "raw data must be immutable"
    return out


def test_characterisation_transmissibility_matches_closed_form(processed):
    t = pd.read_parquet(processed / "transmissibility.parquet")
    char = t[t["kind"] == "characterisation"]
    checked = 0
    for _, r in char.iterrows():
        f, mode = r["frequency_hz"], r["mode"]
        axis = "" if mode == "heave" else f"_{mode}"
        expected = {f"floor{axis}/pad{axis}": T(f, *BODY[mode]), f"seat{axis}/floor{axis}": T(f, *SEAT),
                    f"seat{axis}/pad{axis}": T(f, *BODY[mode]) * T(f, *SEAT)}.get(r["path"])
        if expected is None:
            continue
        # Angular paths: the seat triangle's 0.30-0.36 m baselines turn the 0.002 g sensor noise into
        # ~0.1 rad/s^2, so a 6 s window gives a line error of ~0.6% (1 sigma); vertical paths ~0.1%.
        tol = 0.03 if mode != "heave" else 0.01
        assert r["magnitude"] == pytest.approx(abs(expected), rel=tol), (r["trial_id"], r["path"])
        assert r["phase_deg"] == pytest.approx(np.degrees(np.angle(expected)), abs=100 * tol), (r["trial_id"], r["path"])
        checked += 1
    assert checked == 4 * 3 * 3  # 4 frequencies x 3 modes x 3 paths


def test_measured_pad_pattern_is_each_pads_acceleration_phasor(processed):
    """The toy rig's pads move exactly as commanded: |A_c| = w^2 a |pattern_c|, and the phase follows the
    sign of the pattern (the carrier starts at t = 0, the steady window at the ramp)."""
    from pipeline.simulate.toy import PATTERN

    t = pd.read_parquet(processed / "transmissibility.parquet")
    runs = pd.read_parquet(processed / "runs.parquet").set_index("trial_id")
    for _, r in t[t["kind"] == "characterisation"].drop_duplicates("trial_id").iterrows():
        w = 2 * np.pi * r["frequency_hz"]
        a = runs.loc[r["trial_id"], "input_amplitude_mm"] / 1000.0
        start = runs.loc[r["trial_id"], "ramp_s"]
        for c in ("FL", "FR", "RL", "RR"):
            got = r[f"pad_accel_re_{c}_ms2"] + 1j * r[f"pad_accel_im_{c}_ms2"]
            want = -(w * w) * a * PATTERN[r["mode"]][c] * np.exp(1j * w * start)
            assert abs(got - want) <= 0.01 * abs(want) + 0.02, (r["trial_id"], c, got, want)


def test_seat_reaches_the_contract_targets(processed):
    r = pd.read_parquet(processed / "ratings.parquet")
    for _, row in r.iterrows():
        assert row["seat_rms_ms2"] == pytest.approx(TARGETS[row["mode"]][row["level"] - 1], rel=0.03)


def test_ratings_join_their_runs_seat_metrics(processed):
    r = pd.read_parquet(processed / "ratings.parquet")
    m = pd.read_parquet(processed / "trial_metrics.parquet")
    seat = m[(m["channel"] == "seat_z") & (m["weighting"] == "Wk")].set_index("trial_id")
    np.testing.assert_allclose(r["seat_wk_rms_ms2"], seat.loc[r["trial_id"], "weighted_rms"])
    pitch = r[r["mode"] == "pitch"]
    assert pitch["seat_angular_we_rms_rads2"].notna().all()
    assert r["rating"].isna().sum() == (~r["recorded"]).sum()


def test_every_run_has_metrics_for_every_channel_and_default_weighting(processed):
    runs = pd.read_parquet(processed / "runs.parquet")
    m = pd.read_parquet(processed / "trial_metrics.parquet")
    per_run = m.groupby("trial_id").size()
    # 10 accelerometers + 9 derived channels, each unweighted and with its default weighting, and the seat's
    # three ISO 2631-1 measures (pitch and roll equivalents, total value)
    assert set(per_run.index) == set(runs["trial_id"]) and (per_run == 19 * 2 + 3).all()
    w = m.groupby(["quantity", "weighting"]).size()
    assert set(w.index) == {("linear", "none"), ("linear", "Wk"), ("angular", "none"), ("angular", "We"),
                            ("linear", "We"), ("linear", "Wk+We")}
    assert (m.loc[m["weighting"] == "none", "rms"] == m.loc[m["weighting"] == "none", "weighted_rms"]).all()


def test_all_writes_the_model_report(processed):
    assert (processed / "reports" / "model_vs_thesis.md").read_text().startswith("# Models vs thesis")


def test_every_table_carries_provenance(processed, toy_raw):
    for name in ("runs", "channels", "trial_metrics", "transmissibility", "ratings", "rejected"):
        prov = read_provenance(processed / f"{name}.parquet")
        assert prov["pipeline_version"] and prov["stage"] and "parameters" in prov, name
    runs = read_provenance(processed / "runs.parquet")
    by_path = {s["path"]: s["sha256"] for s in runs["sources"]}
    for xml in (toy_raw / "dynosoft").rglob("*.xml"):
        rel = xml.relative_to(toy_raw).as_posix()
        assert by_path[rel] == hashlib.sha256(xml.read_bytes()).hexdigest()


def test_unchanged_inputs_are_not_recomputed(processed, toy_raw, capsys):
    assert main(["metrics", "--raw", str(toy_raw), "--out", str(processed), "--jobs", "1"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert main(["extract", "--raw", str(toy_raw), "--out", str(processed), "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    n = len(list((toy_raw / "dynosoft").rglob("*.xml")))
    assert f"{n} unchanged exports not reparsed" in out
    assert main(["ratings", "--raw", str(toy_raw), "--out", str(processed)]) == 0
    assert "up to date" in capsys.readouterr().out


def test_weightings_option_applies_to_every_channel(toy_raw, tmp_path):
    assert main(["extract", "--raw", str(toy_raw), "--out", str(tmp_path), "--jobs", "1"]) == 0
    assert main(["metrics", "--raw", str(toy_raw), "--out", str(tmp_path), "--jobs", "1",
                 "--weightings", "Wk,Wd,We"]) == 0
    m = pd.read_parquet(tmp_path / "trial_metrics.parquet")
    measured = m[~m["channel"].isin(["seat_pitch_equivalent", "seat_roll_equivalent", "seat_total_value"])]
    assert (measured.groupby(["trial_id", "channel"])["weighting"].apply(frozenset) ==
            frozenset({"none", "Wk", "Wd", "We"})).all()


def test_dask_executor_gives_the_same_tables(toy_raw, tmp_path, processed):
    import distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        assert main(["extract", "--raw", str(toy_raw), "--out", str(tmp_path), "--executor", "dask",
                     "--scheduler", cluster.scheduler_address]) == 0
        assert main(["metrics", "--raw", str(toy_raw), "--out", str(tmp_path), "--executor", "dask",
                     "--scheduler", cluster.scheduler_address]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "runs.parquet"),
                                  pd.read_parquet(processed / "runs.parquet"))
    a = pd.read_parquet(tmp_path / "trial_metrics.parquet").sort_values(["trial_id", "channel", "weighting"])
    b = pd.read_parquet(processed / "trial_metrics.parquet").sort_values(["trial_id", "channel", "weighting"])
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


# --- a folder mixing good and bad files ------------------------------------------

def _break(raw: Path) -> dict[str, str]:
    """Damage a copy of the study; return {source: expected reason fragment}."""
    files = sorted((raw / "dynosoft").rglob("*.xml"))
    bad = {}
    trunc = files[0]
    trunc.write_bytes(trunc.read_bytes()[:-500])
    bad[trunc] = "well-formed|truncated|cut short"
    dtd = files[1]
    dtd.write_bytes(dtd.read_bytes().replace(b"<DynosoftExport", b'<!DOCTYPE x [<!ENTITY a "b">]>\n<DynosoftExport', 1))
    bad[dtd] = "DOCTYPE|DTD|entit"
    nan = files[2]
    txt = nan.read_text()
    if 'encoding="text"' in txt:
        txt = re.sub(r'(<Samples encoding="text">)(\S+)', r"\1nan", txt, count=1)
    else:
        txt = txt.replace('samples="', 'samples="1', 1)
    nan.write_text(txt)
    bad[nan] = "NaN|non-finite|samples|count"
    dup_src = files[3]
    dup = raw / "dynosoft" / "copy" / dup_src.name
    dup.parent.mkdir()
    dup.write_bytes(dup_src.read_bytes())
    bad[dup] = "duplicate Test@id"
    bad[dup_src] = "duplicate Test@id"
    return {p.relative_to(raw).as_posix(): reason for p, reason in bad.items()}


def test_mixed_folder_keeps_every_good_run_and_rejects_every_bad_one(toy_copy, tmp_path, capsys):
    bad = _break(toy_copy)
    with open(toy_copy / "ratings" / "P1.csv", "a") as f:
        f.write("P1,heave,2.0,3,P1-heave-02.00Hz-L3-typo,4++,bad token\n")
    files = {p.relative_to(toy_copy).as_posix() for p in (toy_copy / "dynosoft").rglob("*.xml")}
    code = main(["all", "--raw", str(toy_copy), "--out", str(tmp_path), "--reports", str(tmp_path / "reports"),
                 "--jobs", "2", "--strict"])
    assert code == 1, "--strict must fail when anything is rejected"
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    rej = pd.read_parquet(tmp_path / "rejected.parquet")
    ext = rej[rej["stage"] == "extract"]
    assert set(runs["source_file"]) == files - set(bad)
    assert set(ext["source"]) == set(bad)
    for src, pattern in bad.items():
        reason = " ".join(ext.loc[ext["source"] == src, "reason"])
        assert re.search(pattern, reason, re.IGNORECASE), (src, reason)
    sheet = rej[(rej["stage"] == "ratings") & rej["source"].str.endswith("P1.csv")]
    assert sheet["reason"].str.contains("4++", regex=False).any()
    assert "4++" in " ".join(sheet["location"] + sheet["reason"]) and sheet["location"].str.contains("row").all()
    # the runs whose exports were refused: their rating rows name that cause, not a missing export
    # Nothing lost: every sheet row is either in ratings.parquet or rejected with its row number.
    rated = pd.read_parquet(tmp_path / "ratings.parquet")
    sheet_rej = rej[(rej["stage"] == "ratings") & rej["source"].str.startswith("ratings/")]
    rejected_rows = {(s, re.match(r"row (\d+)", loc).group(1)) for s, loc in zip(sheet_rej["source"], sheet_rej["location"])}
    sheet_rows = sum(len(pd.read_csv(p)) for p in (toy_copy / "ratings").glob("*.csv"))
    assert len(rated) + len(rejected_rows) == sheet_rows
    caused = sheet_rej[sheet_rej["reason"].str.contains(r"its export dynosoft/\S+ was rejected \(extract")]
    refused = {s for s in bad if "duplicate" not in bad[s]}
    assert len(caused) >= 3 and set(caused["trial_id"]) <= set(runs["trial_id"]) | {
        r for r in rej.loc[rej["stage"] == "extract", "trial_id"]}
    for src in refused:  # each refused export's reason reaches its rating row
        reason = ext.loc[ext["source"] == src, "reason"].iloc[0]
        assert caused["reason"].str.contains(reason, regex=False).any(), (src, reason)
    assert not sheet_rej["reason"].str.contains("names no export").any()  # the typo'd row fails on its '4++' first
    out = capsys.readouterr()
    assert f"{len(files)} files read" in out.out and f"{len(bad)} rejected" in out.out


def test_clean_folder_passes_strict(toy_raw, tmp_path):
    assert main(["extract", "--raw", str(toy_raw), "--out", str(tmp_path), "--jobs", "1", "--strict"]) == 0


def test_missing_raw_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["extract", "--raw", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_bad_study_toml_is_a_clear_error(toy_copy, tmp_path, capsys):
    (toy_copy / "study.toml").write_text("[metrics]\nweighting = ['Wk']\n")
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path)]) == 2
    assert "did you mean 'weightings'" in capsys.readouterr().err


def test_xlsx_sheet_reads_like_its_csv(toy_copy, tmp_path):
    import openpyxl

    csv_path = toy_copy / "ratings" / "P2.csv"
    sheet = pd.read_csv(csv_path, dtype=str, keep_default_na=False)
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.append(list(sheet.columns))
    for row in sheet.itertuples(index=False):
        cells = list(row)
        cells[2], cells[3] = float(cells[2]), int(cells[3])  # numbers as Excel stores them
        ws.append(cells)
    wb.save(toy_copy / "ratings" / "P2.xlsx")
    csv_path.unlink()
    assert main(["all", "--raw", str(toy_copy), "--out", str(tmp_path), "--reports", str(tmp_path / "reports"),
                 "--jobs", "1", "--strict"]) == 0
    r = pd.read_parquet(tmp_path / "ratings.parquet")
    p2 = r[r["participant"] == "P2"]
    assert len(p2) == len(sheet) and set(p2["source_file"]) == {"ratings/P2.xlsx"}
    assert list(p2["rating_token"]) == list(sheet["rating"])


def test_clipped_run_is_read_and_flagged(tmp_path):
    from pipeline.io.dynosoft import make_export, write_export
    from pipeline.simulate.toy import run_signals

    raw = tmp_path / "raw"
    sig = run_signals("heave", 4.0, 5.0, 6.0, 1.0, np.random.default_rng(0))
    sig["A4"] = np.clip(sig["A4"] * 1e3, -10 * 9.80665, 10 * 9.80665)  # drive the seat sensor into its +-10 g range
    write_export(make_export("CLIP-1", "heave", 4.0, 6.0, 1.0, sig, ballast_kg=51.0), raw / "dynosoft" / "c.xml")
    assert main(["all", "--raw", str(raw), "--out", str(tmp_path / "out"), "--reports", str(tmp_path / "reports"),
                 "--jobs", "1"]) == 0
    runs = pd.read_parquet(tmp_path / "out" / "runs.parquet")
    assert bool(runs["clipped"].iloc[0]) and runs["clipped_samples"].iloc[0] > 100
    m = pd.read_parquet(tmp_path / "out" / "trial_metrics.parquet")
    assert (m.loc[m["channel"] == "A4", "clipped_samples"] > 100).all()
    assert (m.loc[m["channel"] == "seat_z", "clipped_samples"] > 100).all()  # derived from A4-A6
    assert (m.loc[m["channel"] == "A1", "clipped_samples"] == 0).all()


def test_unrated_export_is_reported_not_rejected(toy_copy, tmp_path):
    sheet = toy_copy / "ratings" / "P1.csv"
    lines = sheet.read_text().splitlines(keepends=True)
    dropped = lines.pop(3).split(",")[4]  # the trial_id of the removed row
    sheet.write_text("".join(lines))
    assert main(["all", "--raw", str(toy_copy), "--out", str(tmp_path), "--reports", str(tmp_path / "r"),
                 "--jobs", "1"]) == 0
    rej = pd.read_parquet(tmp_path / "rejected.parquet")
    row = rej[rej["location"].str.contains(dropped, regex=False)]
    assert len(row) == 1 and row["severity"].iloc[0] == "reported" and row["source"].iloc[0].endswith(".xml")
    assert dropped in set(pd.read_parquet(tmp_path / "runs.parquet")["trial_id"])
    assert main(["ratings", "--raw", str(toy_copy), "--out", str(tmp_path), "--strict"]) == 1


def test_unreadable_export_is_rejected_and_the_rest_go_on(toy_copy, tmp_path, monkeypatch):
    # Tests run as root, who can read any file: simulate a permission fault in the reader itself.
    bad = sorted((toy_copy / "dynosoft").rglob("*.xml"))[0]
    real = Path.read_bytes

    def read_bytes(self):
        if self == bad:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", read_bytes)
    assert main(["extract", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "1"]) == 0
    rej = pd.read_parquet(tmp_path / "rejected.parquet")
    n = len(list((toy_copy / "dynosoft").rglob("*.xml")))
    assert len(pd.read_parquet(tmp_path / "runs.parquet")) == n - 1
    assert rej["source"].tolist() == [bad.relative_to(toy_copy).as_posix()]
    assert "cannot read file: Permission denied" in rej["reason"].iloc[0]


def test_metrics_gathers_extracts_rows_and_recomputes_when_settings_change(toy_copy, tmp_path):
    """Extract computes each run's metric rows in its one pass; metrics gathers them, and recomputes
    from signals/ (same tables) under --force or when the metrics settings are not those they were made for."""
    from pipeline.stages.metrics import CACHE_GLOB

    def table():
        return pd.read_parquet(tmp_path / "trial_metrics.parquet")

    assert main(["extract", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    stored = sorted(p.name.split(".")[0] for p in (tmp_path / "signals").glob(CACHE_GLOB))
    assert stored == sorted(Path(f).stem for f in runs["signals_file"])
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    gathered = table()
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2", "--force"]) == 0
    pd.testing.assert_frame_equal(table(), gathered)
    assert read_provenance(tmp_path / "trial_metrics.parquet")["stage"] == "metrics"

    # Other settings than extract's: every run is recomputed, with those settings.
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2", "--weightings", "Wd"]) == 0
    assert set(table()["weighting"]) == {"none", "Wd"}
    (toy_copy / "study.toml").write_text('[metrics]\nweightings = ["Wj"]\nmtvv_method = "exponential"\n')
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    recomputed = table()
    assert set(recomputed["weighting"]) == {"none", "Wj"}
    # Extract on unchanged exports does not redo them; metrics still follows study.toml.
    assert main(["extract", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2", "--force"]) == 0
    pd.testing.assert_frame_equal(table(), recomputed)
    # New exports' rows follow study.toml from the start.
    shutil.rmtree(tmp_path / "signals")
    assert main(["extract", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    assert main(["metrics", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    pd.testing.assert_frame_equal(table(), recomputed)
    # A stale export's rows go with its signals.
    gone = sorted((toy_copy / "dynosoft").rglob("*.xml"))[0]
    gone.unlink()
    assert main(["extract", "--raw", str(toy_copy), "--out", str(tmp_path), "--jobs", "2"]) == 0
    assert len(list((tmp_path / "signals").glob(CACHE_GLOB))) == len(runs) - 1


def test_the_etls_paths_are_the_measured_paths_the_models_know():
    """pipeline.dynamics.paths.MEASURED_PATHS (where the discrepancy workflow looks for a separating
    measurement) names exactly what the transmissibility stage measures in each mode."""
    from pipeline.dynamics.paths import MEASURED_PATHS
    from pipeline.stages.transmissibility import PATHS, path_name

    etl = {m: tuple(path_name(o, i) for o, i in p) for m, p in PATHS.items() if p}
    assert etl == MEASURED_PATHS
