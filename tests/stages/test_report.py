"""Stage ``report`` (and ``predicted``) end to end on the toy study: figures, the self-contained page, counts."""

from __future__ import annotations

import base64
import io
import re
import shutil

import pandas as pd
import pytest

from pipeline import config as config_mod
from pipeline.__main__ import main
from pipeline.stages import predicted, report
from pipeline.stages.common import update_rejected
from pipeline.stats.predicted import PREDICTED_COLUMNS
from pipeline.tables import read_provenance

IMG = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"[^>]*data-file="([^"]+)"')


@pytest.fixture(scope="module")
def built(toy_raw, tmp_path_factory):
    root = tmp_path_factory.mktemp("report_stage")
    out, rep = root / "processed", root / "reports"
    assert main(["all", "--raw", str(toy_raw), "--out", str(out), "--reports", str(rep), "--jobs", "1"]) == 0
    res = report.run(toy_raw, out, rep, config_mod.load(toy_raw), force=True)
    return toy_raw, out, rep, res


def _count(page: str, name: str) -> int:
    m = re.search(rf'id="count-{re.escape(name)}" data-count="(\d+)"', page)
    assert m, f"count {name} not in the page"
    return int(m.group(1))


def test_page_and_figures_are_written(built, capsys):
    raw, out, rep, res = built
    index = rep / "index.html"
    assert res["index"] == index and index.exists() and not res["failed"]
    page = index.read_text(encoding="utf-8")
    imgs = IMG.findall(page)
    assert len(imgs) == page.count("<img") == len(res["figures"]) >= 12
    import matplotlib.image as mpimg

    for b64, rel in imgs:
        png = base64.b64decode(b64, validate=True)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(io.BytesIO(png))
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert (rep / rel).read_bytes() == png  # the same figure is in reports/figures/
    names = {p.name for p in (rep / "figures").glob("*.png")}
    for expected in ("ratings_vs_seat_heave.png", "mean_curves_pitch.png", "dci_by_frequency.png",
                     "fixed_effects_slope.png", "variance_components.png", "contours_vs_iso.png",
                     "predicted_dci.png", "transmissibility_characterisation.png", "ordinal_probabilities.png"):
        assert expected in names
    for ref in ("Figs 5.4-5.9", "Figs 5.29-5.34", "Tables 7.2-7.4"):  # captions cite the thesis
        assert ref in page
    for bad in ("http://", "https://", "<link"):
        assert bad not in page
    assert "Predicted discomfort index vs the thesis" in page and "Provenance" in page
    # the angular measures side by side, and the ordinal slope beside the linear one (issue 12)
    assert 'id="angular-measure"' in page and "iso_equivalent" in page and "total_value" in page
    assert 'id="ordinal"' in page and "logits per decade" in page


def test_simulated_banner_iff_simulated_txt(built, tmp_path):
    raw, out, rep, res = built
    assert (raw / "SIMULATED.txt").exists() and res["simulated"]
    page = (rep / "index.html").read_text(encoding="utf-8")
    assert 'id="simulated-banner"' in page and page.index('id="simulated-banner"') < page.index('id="counts"')
    plain = tmp_path / "raw_not_simulated"
    plain.mkdir()
    res2 = report.run(plain, out, tmp_path / "rep2", None)
    page2 = res2["index"].read_text(encoding="utf-8")
    assert not res2["simulated"] and 'id="simulated-banner"' not in page2 and "SIMULATED DATA" not in page2
    res3 = report.run(None, out, tmp_path / "rep3", None)
    assert 'id="simulated-banner"' not in res3["index"].read_text(encoding="utf-8")


def test_counts_equal_the_tables(built):
    raw, out, rep, res = built
    page = (rep / "index.html").read_text(encoding="utf-8")
    runs = pd.read_parquet(out / "runs.parquet")
    ratings = pd.read_parquet(out / "ratings.parquet")
    rejected = pd.read_parquet(out / "rejected.parquet")
    assert _count(page, "runs") == len(runs)
    for kind, n in runs["kind"].value_counts().items():
        assert _count(page, f"runs-{kind}") == n
    assert _count(page, "ratings") == len(ratings)
    assert _count(page, "ratings-missing") == int(ratings["rating"].isna().sum())
    assert _count(page, "ratings-recorded") == int(ratings["rating"].notna().sum())
    assert _count(page, "participants") == ratings["participant"].nunique()
    assert _count(page, "rejected") == int((rejected["severity"] == "rejected").sum())
    assert _count(page, "reported") == int((rejected["severity"] == "reported").sum())


def test_rejections_are_listed_with_their_reasons(built, tmp_path):
    raw, out, rep, _ = built
    out2 = tmp_path / "processed"
    shutil.copytree(out, out2)
    update_rejected(out2, "extract", [{"source": "dynosoft/bad<1>.txt", "location": "line 3", "stage": "extract",
                                       "reason": "truncated export <EOF>", "severity": "rejected"},
                                      {"source": "ratings/P9.csv", "location": "row 2", "stage": "extract",
                                       "reason": "no rating row", "severity": "reported"}])
    res = report.run(raw, out2, tmp_path / "rep", None)
    page = res["index"].read_text(encoding="utf-8")
    assert _count(page, "rejected") == 1 and _count(page, "reported") == 1
    assert "truncated export &lt;EOF&gt;" in page and "dynosoft/bad&lt;1&gt;.txt" in page
    assert res["counts"]["by_stage"]["extract"] == {"rejected": 1, "reported": 1}


def test_predicted_table_has_provenance(built):
    raw, out, rep, _ = built
    t = pd.read_parquet(out / "predicted_dci.parquet")
    assert list(t.columns) == PREDICTED_COLUMNS
    prov = read_provenance(out / "predicted_dci.parquet")
    assert prov["stage"] == "predicted" and prov["table"] == "predicted_dci"
    assert {s["path"] for s in prov["sources"]} >= {"discomfort_curves.parquet"}
    assert prov["parameters"]["road_input_ms2"] == {"heave": 1.0, "pitch": 0.63, "roll": 0.63}
    curves = pd.read_parquet(out / "discomfort_curves.parquet")
    measured = t.merge(curves[["mode", "frequency_hz"]].drop_duplicates(), on=["mode", "frequency_hz"])
    assert len(measured) == len(curves[["mode", "frequency_hz"]].drop_duplicates())
    assert measured["predicted_dci"].notna().all()  # every measured frequency gets a DCI (maybe extrapolated)


def test_rerun_is_skipped_and_force_redraws(built, capsys):
    raw, out, rep, _ = built
    capsys.readouterr()
    res = report.run(raw, out, rep, config_mod.load(raw))
    assert res["skipped"]
    assert "up to date" in capsys.readouterr().out
    p = predicted.run(out)
    assert p["skipped"]
    (rep / "figures" / "dci_by_frequency.png").unlink()  # a figure gone: redrawn
    res = report.run(raw, out, rep, config_mod.load(raw))
    assert not res["skipped"] and (rep / "figures" / "dci_by_frequency.png").exists()
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].startswith("report: ") and "figures" in lines[-1]


def test_missing_statistics_still_gives_a_page(built, tmp_path):
    raw, out, _, _ = built
    out2 = tmp_path / "processed"
    out2.mkdir()
    for name in ("runs.parquet", "ratings.parquet", "rejected.parquet"):
        shutil.copy(out / name, out2 / name)
    res = report.run(raw, out2, tmp_path / "rep", None)
    page = res["index"].read_text(encoding="utf-8")
    assert "summary.json not found" in page and not (out2 / "predicted_dci.parquet").exists()
    assert _count(page, "runs") == len(pd.read_parquet(out / "runs.parquet"))


def test_a_failing_figure_is_reported_and_the_page_still_written(built, tmp_path, monkeypatch):
    raw, out, _, _ = built
    from pipeline.report import figures

    def boom(*a, **k):
        raise RuntimeError("contour <boom>")

    monkeypatch.setattr(figures, "plot_contours", boom)
    res = report.run(raw, out, tmp_path / "rep", None, force=True)
    assert [n for n, _ in res["failed"]] == ["contours_vs_iso.png"]
    page = res["index"].read_text(encoding="utf-8")
    assert "could not be drawn" in page and "contour &lt;boom&gt;" in page
    assert page.count("<img") == len(res["figures"]) > 5


def test_a_broken_figure_fails_the_stage_loudly(built, tmp_path, monkeypatch, capsys):
    """A figure that cannot be drawn: everything else is written, the page lists it at the top, exit 1;
    --keep-going exits 0 with the same page; the next run tries the figure again."""
    from pipeline.__main__ import main
    from pipeline.report import figures as F

    raw, out, _, _ = built
    rep = tmp_path / "reports"

    def broken(*args, **kwargs):
        raise RuntimeError("deliberately broken for the test")

    monkeypatch.setattr(F, "plot_dci_by_frequency", broken)
    argv = ["report", "--raw", str(raw), "--out", str(out), "--reports", str(rep)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "report: FAILED dci_by_frequency.png: RuntimeError: deliberately broken for the test" in err
    page = (rep / "index.html").read_text(encoding="utf-8")
    top = page.index('id="failed-items"')
    assert top < page.index('id="counts"') and "dci_by_frequency.png" in page[top:top + 600]
    assert len(list((rep / "figures").glob("*.png"))) >= 11  # the other figures are drawn
    assert main([*argv, "--keep-going"]) == 0  # not skipped as "up to date": the failed figure is tried again
    assert "FAILED dci_by_frequency.png" in capsys.readouterr().err
    monkeypatch.undo()
    assert main(argv) == 0
    assert 'id="failed-items"' not in (rep / "index.html").read_text(encoding="utf-8")
