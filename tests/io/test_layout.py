"""pipeline/io/layout.py: the one rule for writing a raw folder, and what make all may do with one."""

from __future__ import annotations

import pytest

from pipeline.errors import InputError
from pipeline.io.layout import claim_for_writing, discover, new_raw_folder, raw_status, require_outside


def test_claim_accepts_missing_and_empty_folders(tmp_path):
    assert claim_for_writing(tmp_path / "new") == tmp_path / "new"
    (tmp_path / "empty" / "sub").mkdir(parents=True)          # empty folders hold no data
    assert claim_for_writing(tmp_path / "empty") == tmp_path / "empty"


@pytest.mark.parametrize("name", ["a.XML", ".gitkeep", "deep/down/participants.csv", "ratings/~$lock.xlsx"])
def test_claim_refuses_any_file_naming_it(tmp_path, name):
    (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / name).write_text("x")
    with pytest.raises(InputError, match="is not empty") as err:
        claim_for_writing(tmp_path)
    assert name in str(err.value)


def test_new_raw_folder_appears_whole_or_not_at_all(tmp_path):
    out = tmp_path / "raw"
    with pytest.raises(RuntimeError):
        with new_raw_folder(out) as staging:
            (staging / "half.xml").write_text("x")
            raise RuntimeError("killed half way")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    (out / "empty").mkdir(parents=True)
    with new_raw_folder(out) as staging:
        (staging / "dynosoft").mkdir()
        (staging / "dynosoft" / "a.xml").write_text("x")
        assert not (out / "dynosoft").exists()  # nothing visible until complete
    assert (out / "dynosoft" / "a.xml").read_text() == "x" and not (out / "empty").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw"]


def test_raw_status_simulates_only_the_empty_default(tmp_path):
    assert raw_status(tmp_path / "missing", default=True).action == "simulate"
    assert raw_status(tmp_path, default=True).action == "simulate"
    for folder in (tmp_path / "missing", tmp_path):
        with pytest.raises(InputError, match="never filled with a simulated study"):
            raw_status(folder, default=False)


def test_raw_status_never_simulates_a_folder_with_files(tmp_path):
    (tmp_path / "participants.csv").write_text("participant\n")
    for default in (True, False):
        with pytest.raises(InputError, match="no Dynosoft exports found"):
            raw_status(tmp_path, default=default)
    (tmp_path / "dynosoft").mkdir()
    (tmp_path / "dynosoft" / "A.XML").write_text("<x/>")
    (tmp_path / "ratings").mkdir()
    (tmp_path / "ratings" / "P1.csv").write_text("x")
    assert raw_status(tmp_path, default=True).action == "study"
    assert discover(tmp_path).exports == (tmp_path / "dynosoft" / "A.XML",)


def test_outputs_never_inside_the_raw_folder(tmp_path):
    with pytest.raises(InputError, match="inside the raw folder"):
        require_outside(tmp_path, out=tmp_path / "processed")
    with pytest.raises(InputError, match="inside the raw folder"):
        require_outside(tmp_path, reports=tmp_path)
    require_outside(tmp_path / "raw", out=tmp_path / "out", reports=None)
