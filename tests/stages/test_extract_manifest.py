"""Extract's manifest: an unchanged export (same size and mtime) is not read again; --verify reads all.
And the transmissibility rows extract stores in the same pass are exactly those the stage recomputes."""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import pandas as pd

from pipeline.__main__ import main
from pipeline import config as config_mod
from pipeline.io.layout import discover
from pipeline.stages import extract, transmissibility
from pipeline.stages.common import load_run

OLD_NS = 1_600_000_000 * 10**9  # 2020: far from "just written"


def _backdate(raw: Path) -> list[Path]:
    xmls = sorted((raw / "dynosoft").rglob("*.xml"))
    for i, x in enumerate(xmls):
        os.utime(x, ns=(OLD_NS + i, OLD_NS + i))
    return xmls


def _not_reread(out: str) -> int:
    return int(re.search(r"(\d+) unchanged exports not re-read", out).group(1))


def _tables(out: Path) -> dict[str, pd.DataFrame]:
    return {n: pd.read_parquet(out / f"{n}.parquet") for n in ("runs", "channels")}


def test_unchanged_exports_are_not_reread_and_verify_rehashes_all(toy_copy, tmp_path, capsys):
    xmls = _backdate(toy_copy)
    n = len(xmls)
    out = tmp_path / "out"
    layout = discover(toy_copy)
    extract.run(layout, out, jobs=1)
    assert _not_reread(capsys.readouterr().out) == 0
    full = _tables(out)
    extract.run(discover(toy_copy), out, jobs=1)
    assert _not_reread(capsys.readouterr().out) == n  # nothing re-hashed
    extract.run(discover(toy_copy), out, jobs=1, force=False)
    line = capsys.readouterr().out
    assert _not_reread(line) == n and "up to date, not recomputed" in line  # nothing written either
    for name, df in _tables(out).items():
        pd.testing.assert_frame_equal(df, full[name])
    # same bytes, same size, a new mtime: exactly that one export is read again
    touched = xmls[1]
    os.utime(touched, ns=(OLD_NS - 10**9, OLD_NS - 10**9))
    extract.run(discover(toy_copy), out, jobs=1)
    line = capsys.readouterr().out
    assert _not_reread(line) == n - 1 and "extract: 1 files read" in line
    for name, df in _tables(out).items():
        pd.testing.assert_frame_equal(df, full[name])
    extract.run(discover(toy_copy), out, jobs=1)
    assert _not_reread(capsys.readouterr().out) == n
    # --verify re-hashes every export, with the same tables
    extract.run(discover(toy_copy), out, jobs=1, verify=True)
    assert _not_reread(capsys.readouterr().out) == 0
    for name, df in _tables(out).items():
        pd.testing.assert_frame_equal(df, full[name])


def test_a_changed_export_of_the_same_size_and_mtime_is_seen_with_verify(toy_copy, tmp_path, capsys):
    xmls = _backdate(toy_copy)
    out = tmp_path / "out"
    extract.run(discover(toy_copy), out, jobs=1)
    capsys.readouterr()
    victim = xmls[0]
    st = victim.stat()
    data = bytearray(victim.read_bytes())
    i = data.index(b"<Test")
    data[i - 1:i] = b" " if data[i - 1:i] != b" " else b"\n"  # whitespace before the root's child: still valid
    victim.write_bytes(bytes(data))
    os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns))
    extract.run(discover(toy_copy), out, jobs=1)
    capsys.readouterr()
    runs = pd.read_parquet(out / "runs.parquet")
    rel = victim.relative_to(toy_copy).as_posix()
    stale = runs.loc[runs["source_file"] == rel, "source_sha256"].item()
    extract.run(discover(toy_copy), out, jobs=1, verify=True)
    assert _not_reread(capsys.readouterr().out) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    fresh = runs.loc[runs["source_file"] == rel, "source_sha256"].item()
    assert fresh == hashlib.sha256(victim.read_bytes()).hexdigest() and fresh != stale


def test_transmissibility_rows_gathered_equal_recomputed(toy_copy, tmp_path, capsys):
    _backdate(toy_copy)
    out = tmp_path / "out"
    assert main(["extract", "--raw", str(toy_copy), "--out", str(out), "--jobs", "2"]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    cfg = config_mod.load(toy_copy)
    seat = (cfg.design.seat_reference_x_m, cfg.design.seat_reference_y_m)
    key = transmissibility.run_parameters_key(seat)
    analysed = [r for r in runs.to_dict("records") if transmissibility.analysed(r)]
    assert analysed
    for r in analysed:
        f = out / r["signals_file"]
        stored = transmissibility.cached_rows(f, r["source_sha256"], key)
        assert stored is not None, r["trial_id"]
        run, channels, signals = load_run(f)
        assert stored == transmissibility.run_rows(run, channels, signals, seat, transmissibility.MIN_BLOCK_S)
    assert main(["transmissibility", "--raw", str(toy_copy), "--out", str(out), "--jobs", "2"]) == 0
    assert f"{len(analysed)} gathered from extract" in capsys.readouterr().out
    gathered = pd.read_parquet(out / "transmissibility.parquet")
    assert main(["transmissibility", "--raw", str(toy_copy), "--out", str(out), "--jobs", "2", "--force"]) == 0
    assert "0 gathered from extract" in capsys.readouterr().out
    pd.testing.assert_frame_equal(pd.read_parquet(out / "transmissibility.parquet"), gathered, check_exact=True)
