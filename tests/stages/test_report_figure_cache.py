"""The report redraws only the figures whose inputs changed; figures drawn in parallel are those of a serial draw."""

from __future__ import annotations


import pandas as pd

from pipeline import config as config_mod
from pipeline.__main__ import main
from pipeline.stages import report
from pipeline.tables import provenance, write_table


def test_only_figures_whose_inputs_changed_are_redrawn(toy_raw, tmp_path, monkeypatch):
    out, rep = tmp_path / "processed", tmp_path / "reports"
    assert main(["all", "--raw", str(toy_raw), "--out", str(out), "--reports", str(rep), "--jobs", "1"]) == 0
    cfg = config_mod.load(toy_raw)
    first = {p.name: p.read_bytes() for p in (rep / "figures").glob("*.png")}
    assert len(first) > 5
    # the page is not current (its key changed), but no figure's inputs did: nothing is redrawn
    (rep / "index.html").unlink()
    res = report.run(toy_raw, out, rep, cfg)
    assert not res["skipped"] and res["redrawn"] == [] and len(res["figures"]) == len(first)
    # one table changes (its bytes: here its provenance): only the figures that read it
    path = out / "contours.parquet"
    write_table(pd.read_parquet(path), path, provenance("statistics", "contours", [], {"edited": True}))
    res = report.run(toy_raw, out, rep, cfg)
    assert res["redrawn"] == ["contours_vs_iso.png"]
    # a figure file that is gone is drawn again
    (rep / "figures" / "mean_curves_heave.png").unlink()
    (rep / "index.html").unlink()
    assert report.run(toy_raw, out, rep, cfg)["redrawn"] == ["mean_curves_heave.png"]
    # force redraws all; serial (one worker) and parallel draws give the same bytes
    par = report.run(toy_raw, out, rep, cfg, force=True)
    assert len(par["redrawn"]) == len(first)
    got = {p.name: p.read_bytes() for p in (rep / "figures").glob("*.png")}
    orig = report._draw_figures
    monkeypatch.setattr(report, "_draw_figures", lambda jobs, todo, figdir: orig(jobs, todo, figdir, workers=1))
    rep1 = tmp_path / "serial"
    report.run(toy_raw, out, rep1, cfg, force=True)
    assert {p.name: p.read_bytes() for p in (rep1 / "figures").glob("*.png")} == got
