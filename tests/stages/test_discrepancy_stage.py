"""The discrepancy stage: runs from a measured table, caches, honours study.toml, feeds the HTML report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import config as config_mod
from pipeline.discrepancy import candidates as C
from pipeline.errors import InputError
from pipeline.stages import discrepancy as stage
from pipeline.stages.report import build_page, discrepancy_section

from ..discrepancy import synthetic as S


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    ctx = C.Context("ballast:51")
    sk = S.design(np.round(np.arange(1.0, 20.01, 1.0), 3), (80.0,))
    tab = S.synthesise(ctx, [(C.get_effect("tyre_damping", ctx), (700.0, 700.0))], sk, sigma=0.03, seed=3)
    path = tmp_path_factory.mktemp("m") / "transmissibility.parquet"
    tab.assign(kind="characterisation").to_parquet(path)
    return path


def test_stage_writes_caches_and_reports(measured, tmp_path, capsys):
    dest = tmp_path / "reports" / "discrepancy"
    first = stage.run(measured, dest, n_bootstrap=2)
    assert not first["skipped"] and first["effects"] == ["tyre_damping"], first["verdict"]
    doc = json.loads((dest / "effects.json").read_text())
    assert doc["provenance"]["sources"][0]["sha256"] and doc["provenance"]["cache_key"]
    from pipeline.tables import read_provenance
    assert read_provenance(dest / "residuals.parquet")["stage"] == "discrepancy"
    assert (dest / "figures" / "gap_by_path.png").exists()
    again = stage.run(measured, dest, n_bootstrap=2)
    assert again["skipped"] and again["verdict"] == first["verdict"]
    assert "up to date" in capsys.readouterr().out
    # a simulated measurement is marked as such (effects.json, and the figures carry the watermark)
    sim = stage.run(measured, tmp_path / "sim", n_bootstrap=2, simulated=True)
    assert not sim["skipped"]
    sdoc = json.loads((tmp_path / "sim" / "effects.json").read_text())
    assert sdoc["simulated"] is True and "SIMULATED" in sdoc["SIMULATED"] and doc["simulated"] is False
    # the HTML report's section: verdict, steps, figures embedded and named by their files
    parts = discrepancy_section(tmp_path / "reports")
    html = "".join(parts)
    assert "tyre_damping" in html and 'data-file="discrepancy/figures/gap_by_path.png"' in html


def test_stage_follows_study_toml_and_refuses_bad_input(measured, tmp_path, capsys):
    cfg = config_mod.from_dict({"discrepancy": {"enabled": False}})
    out = stage.run_configured(measured, tmp_path / "d", cfg)
    assert out["skipped"] and not (tmp_path / "d").exists()
    assert "disabled" in capsys.readouterr().out
    with pytest.raises(InputError, match="did you mean 'occupant'"):
        config_mod.from_dict({"discrepancy": {"ocupant": "human"}})
    with pytest.raises(InputError, match="ballast:<kg>"):
        config_mod.from_dict({"discrepancy": {"occupant": "ballast:heavy"}})
    with pytest.raises(InputError, match="true or false"):
        config_mod.from_dict({"discrepancy": {"enabled": "yes"}})
    with pytest.raises(InputError, match="not found"):
        stage.run(tmp_path / "missing.parquet", tmp_path / "x")
    bad = tmp_path / "bad.csv"
    bad.write_text("mode,path,frequency_hz,magnitude\nheave,knee/pad,2.0,1.0\n")
    with pytest.raises(InputError, match="bad.csv"):
        stage.run(bad, tmp_path / "y", n_bootstrap=0)
