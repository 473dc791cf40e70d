"""The recording readers (RPC III, MDF4, TDMS) against files written by each format's own writer.

The files come from ``recording_files`` (asammdf, npTDMS, rpc3-file, and an RPC
III writer of the documented layout written apart from our reader), from known
sines; the expected values are what was written (for int16 RPC III, the counts
times the scale the writer chose), not what our reader gives.
"""

from __future__ import annotations

import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import recording_files as rf  # noqa: E402

from pipeline.errors import InputError  # noqa: E402
from pipeline.io import recording as recording_mod  # noqa: E402
from pipeline.io.recording import read_recording  # noqa: E402

RATE = 200.0
START = datetime(2011, 5, 17, 14, 2, 51, tzinfo=timezone.utc)


def sines(n: int = 1000) -> dict:
    t = np.arange(n) / RATE
    return {"SeatBase_1": (0.4 * np.sin(2 * np.pi * 3.0 * t) + 0.01, "V"),
            "Pad FL disp": (12.5 * np.sin(2 * np.pi * 1.5 * t + 0.3), "mm"),
            "Pad FL acc": (0.2 * np.cos(2 * np.pi * 7.0 * t), "g")}


def read(path: Path, select=None):
    return read_recording(path.read_bytes(), path.name, select)


@pytest.mark.parametrize("data_type", ["SHORT_INTEGER", "FLOATING_POINT"])
@pytest.mark.parametrize("byte_order", ["little", "big"])
@pytest.mark.parametrize("n, frame, per_group", [(1000, 256, 1), (1024, 128, 2), (777, 64, 3), (5, 256, 1)])
def test_rpc3_reads_the_documented_layout(tmp_path, data_type, byte_order, n, frame, per_group):
    chans = sines(n)
    path = tmp_path / "run.rsp"
    expected = rf.write_rpc3(path, chans, RATE, data_type=data_type, pts_per_frame=frame,
                             frames_per_group=per_group, byte_order=byte_order)
    rec = read(path)
    assert rec.format == "rpc3" and rec.available == tuple(chans)
    for ch in rec.channels:
        assert ch.sample_rate_hz == pytest.approx(RATE, rel=1e-12)
        assert ch.units == chans[ch.name][1]
        np.testing.assert_array_equal(ch.data, expected[ch.name])  # counts x scale, or the float32 values
        if data_type == "SHORT_INTEGER":  # and that is the sine to within half a count
            scale = np.max(np.abs(chans[ch.name][0])) / 32752
            assert np.max(np.abs(ch.data[:n] - chans[ch.name][0])) <= 0.5 * scale * (1 + 1e-6)


def test_rpc3_reads_what_the_published_library_writes(tmp_path):
    import rpc3  # rpc3-file, a second writer written by others
    chans = sines(3001)
    path = tmp_path / "run.tim"
    rf.write_rpc3_library(path, chans, RATE)
    rpc3.rpc3.progressbar = False
    theirs, _params = rpc3.read(str(path), strip=False)
    rec = read(path)
    for ch, other in zip(rec.channels, theirs):
        assert ch.name == other.name and len(ch.data) == len(other.data) == 3001  # its SAMPLES key honoured
        np.testing.assert_allclose(ch.data, other.data, rtol=1e-6, atol=1e-7 * np.max(np.abs(other.data)))


def test_rpc3_loads_only_the_selected_channels(tmp_path):
    path = tmp_path / "run.rsp"
    rf.write_rpc3(path, sines(), RATE)
    rec = read(path, lambda ch: ch.name.startswith("Pad"))
    assert [c.name for c in rec.channels] == ["Pad FL disp", "Pad FL acc"]
    assert rec.available == tuple(sines())


@pytest.mark.parametrize("header, pattern", [
    ({"DATA_TYPE": "DOUBLE"}, r"DATA_TYPE.*unknown data type 'DOUBLE'"),
    ({"DESC.CHAN_2": None}, r"DESC\.CHAN_2.*channel 2 has no name"),
    ({"SCALE.CHAN_1": None}, r"SCALE\.CHAN_1.*missing"),
    ({"FORMAT": "ASCII"}, r"FORMAT.*ASCII .*not supported"),
    ({"FILE_TYPE": "FATIGUE"}, r"FILE_TYPE.*only time histories"),
    ({"HALF_FRAMES": "1"}, r"HALF_FRAMES.*not supported"),
    ({"DELTA_T": "fast"}, r"DELTA_T.*not a number"),
    ({"CHANNELS": "2"}, r"data.*bytes after the data"),
    ({"FRAMES": "9"}, r"truncated: the header promises"),
])
def test_rpc3_refuses_a_bad_header_naming_the_key(tmp_path, header, pattern):
    path = tmp_path / "bad.rsp"
    rf.write_rpc3(path, sines(), RATE, pts_per_frame=256, extra_header=header)
    with pytest.raises(InputError, match=pattern) as err:
        read(path)
    assert err.value.source == "bad.rsp"


@pytest.mark.parametrize("cut", [100, 2000, 4000])
def test_rpc3_truncated_file_is_refused(tmp_path, cut):
    path = tmp_path / "run.rsp"
    rf.write_rpc3(path, sines(), RATE)
    data = path.read_bytes()
    with pytest.raises(InputError, match="truncated|too short|not an RPC"):
        read_recording(data[:len(data) - cut] if cut < len(data) else data[:100], "run.rsp")
    with pytest.raises(InputError, match="not an RPC III file"):
        read_recording(b"FORMAX" + data[6:], "run.rsp")


@pytest.mark.parametrize("version", ["4.10", "3.30"])
def test_mdf_reads_what_asammdf_writes(tmp_path, version):
    chans = sines()
    path = tmp_path / ("run.mf4" if version.startswith("4") else "run.mdf")
    rf.write_mdf4(path, chans, RATE, start_time=START, version=version)
    rec = read(path)
    assert rec.format == ("mdf4" if version.startswith("4") else "mdf3")
    assert set(rec.available) == set(chans)
    assert datetime.fromisoformat(rec.started) == START
    for ch in rec.channels:
        assert ch.units == chans[ch.name][1]
        assert ch.sample_rate_hz == pytest.approx(RATE, rel=1e-9)
        np.testing.assert_array_equal(ch.data, chans[ch.name][0].astype(np.float32))


def test_mdf_refuses_uneven_sampling_and_ambiguous_names(tmp_path):
    import asammdf
    t = np.arange(500) / RATE
    jitter = t + np.where(np.arange(500) == 250, 0.002, 0.0)
    mdf = asammdf.MDF(version="4.10")
    mdf.append([asammdf.Signal(np.sin(t), jitter, name="A", unit="g")])
    mdf.append([asammdf.Signal(np.sin(t), t, name="B", unit="g")])
    mdf.append([asammdf.Signal(np.sin(t), t, name="B", unit="g")])
    path = tmp_path / "odd.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    with pytest.raises(InputError, match=r"channel A time stamps.*not evenly sampled"):
        read(path, lambda ch: ch.name == "A")
    with pytest.raises(InputError, match=r"channel B.*2 channel groups"):
        read(path, lambda ch: ch.name == "B")


def test_tdms_reads_what_nptdms_writes(tmp_path):
    chans = sines()
    path = tmp_path / "run.tdms"
    rf.write_tdms(path, chans, RATE, group="Rig", start_time=START)
    rec = read(path)
    assert rec.format == "tdms" and rec.available == tuple(f"Rig/{n}" for n in chans)
    assert datetime.fromisoformat(rec.started).replace(tzinfo=timezone.utc) == START
    for ch in rec.channels:
        assert ch.names == (ch.name, f"Rig/{ch.name}")
        assert ch.units == chans[ch.name][1] and ch.sample_rate_hz == pytest.approx(RATE, rel=1e-12)
        np.testing.assert_array_equal(ch.data, chans[ch.name][0].astype(np.float32))


def test_tdms_without_sample_interval_is_refused(tmp_path):
    from nptdms import ChannelObject, TdmsWriter
    path = tmp_path / "run.tdms"
    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("Rig", "A1", np.zeros(10, np.float32), properties={"unit_string": "V"})])
    with pytest.raises(InputError, match=r"channel Rig/A1.*wf_increment"):
        read(path)


@pytest.mark.parametrize("fmt", ["mdf4", "tdms"])
def test_truncated_or_corrupt_mdf_and_tdms_are_refused(tmp_path, fmt):
    path = tmp_path / ("run.mf4" if fmt == "mdf4" else "run.tdms")
    (rf.write_mdf4 if fmt == "mdf4" else rf.write_tdms)(path, sines(), RATE)
    data = path.read_bytes()
    with pytest.raises(InputError, match="damaged or truncated") as err:
        read_recording(data[: len(data) * 2 // 3], path.name)
    assert err.value.source == path.name
    with pytest.raises(InputError, match=f"not an? {'MDF' if fmt == 'mdf4' else 'TDMS'} file"):
        read_recording(b"garbage!" * 64, path.name)


def test_a_missing_library_names_its_extra(monkeypatch, tmp_path):
    real = recording_mod.importlib.import_module

    def no_asammdf(name, *a):
        if name == "asammdf":
            raise ImportError(name)
        return real(name, *a)

    monkeypatch.setattr(recording_mod.importlib, "import_module", no_asammdf)
    with pytest.raises(InputError, match=r"pip install -e '\.\[mdf\]'"):
        read_recording(b"MDF     4.10", "run.mf4")


def test_unknown_suffix_is_refused():
    with pytest.raises(InputError, match="not a recording format"):
        read_recording(b"", "run.csv")
