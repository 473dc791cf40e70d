"""A run from a recording: the run sheet's frequency against the signal, and pad drive measured from
the pad displacements, on synthetic sines of known frequency, amplitude and phase."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.io.channel_map import parse_channel_map
from pipeline.io.mapped import export_from_recording
from pipeline.io.recording import RecordedChannel, Recording
from pipeline.io.run_sheet import RunRow

RATE = 200.0
MAP = "".join(f'[[channel]]\nname = "{r}"\nrole = "{r}"\nunits = "{u}"\n' for r, u in
              [*((f"A{i}", "g") for i in range(1, 7)),
               *((f"{c}_PAD_DISP", "mm") for c in ("FL", "FR", "RL", "RR"))])
DRIVE = {"FL": (10.0, 0.0), "FR": (10.0, 180.0), "RL": (8.0, 0.0), "RR": (8.0, 180.0)}  # mm, deg: roll


def recording(f_hz: float, seconds: float = 12.0, t0_s: float = 0.0) -> Recording:
    t = t0_s + np.arange(int(seconds * RATE)) / RATE
    chans = [RecordedChannel(f"A{i}", "g", RATE, 0.05 * np.sin(2 * np.pi * f_hz * t + i)) for i in range(1, 7)]
    chans += [RecordedChannel(f"{c}_PAD_DISP", "mm", RATE, a * np.sin(2 * np.pi * f_hz * t + np.radians(p) + 0.4))
              for c, (a, p) in DRIVE.items()]
    return Recording("rec.mf4", "mdf4", "2024-03-01T10:00:00", tuple(chans), tuple(c.name for c in chans))


def row(**kw) -> RunRow:
    base = dict(line=2, file="rec.mf4", trial_id="T1", mode="roll", wave_type="sine", frequency_hz=3.0,
                ramp_s=2.0, duration_s=10.0, start_s=1.0, ballast_kg=51.0)
    return RunRow(**{**base, **kw})


def test_pad_drive_measured_and_window_cut():
    e = export_from_recording(recording(3.0), parse_channel_map(MAP), row(), "runs.csv")
    assert e.n_samples == 2000 and e.duration_s == 10.0 and e.sample_rate_hz == RATE
    assert e.started == "2024-03-01T10:00:01"  # the recording's start plus start_s
    assert e.application == "ASAM MDF4"
    for a in e.actuators:
        amp, phase = DRIVE[a.corner]
        assert a.amplitude_mm == pytest.approx(amp, rel=1e-9)
        assert (a.phase_deg - phase + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-6)
    a4 = next(c for c in e.channels if c.name == "A4")
    t = 1.0 + np.arange(2000) / RATE
    np.testing.assert_allclose(a4.data, 0.05 * 9.80665 * np.sin(2 * np.pi * 3.0 * t + 4), atol=1e-12)


@pytest.mark.parametrize("off, ok", [(0.019, True), (-0.019, True), (0.021, False), (-0.021, False)])
def test_frequency_within_two_per_cent(off, ok):
    rec, cmap = recording(3.0), parse_channel_map(MAP)
    r = row(frequency_hz=3.0 * (1 + off))
    if ok:
        export_from_recording(rec, cmap, r, "runs.csv")
    else:
        with pytest.raises(InputError, match=r"dominant frequency of FL_PAD_DISP is 3 Hz") as err:
            export_from_recording(rec, cmap, r, "runs.csv")
        assert (err.value.source, err.value.location, err.value.trial_id) == ("runs.csv", "row 2, column frequency_hz", "T1")


@pytest.mark.parametrize("kw, pattern", [
    (dict(start_s=5.0, duration_s=10.0), r"window 5-15 s is not inside the recording rec.mf4 \(0-12 s\)"),
    (dict(start_s=1.0, end_s=9.0, duration_s=10.0), "duration 10 s disagrees with end_s - start_s = 8 s"),
    (dict(wave_type="track"), "no pad amplitudes"),
])
def test_row_faults_against_the_recording(kw, pattern):
    with pytest.raises(InputError, match=pattern):
        export_from_recording(recording(3.0), parse_channel_map(MAP), row(**kw), "runs.csv")


def test_mixed_sample_rates_and_missing_start_are_refused():
    rec = recording(3.0)
    odd = Recording(rec.source, rec.format, rec.started,
                    (*rec.channels[:-1], RecordedChannel("RR_PAD_DISP", "mm", 100.0, rec.channels[-1].data)), ())
    with pytest.raises(InputError, match="different sample rates"):
        export_from_recording(odd, parse_channel_map(MAP), row(), "runs.csv")
    bare = Recording(rec.source, "rpc3", None, rec.channels, ())
    with pytest.raises(InputError, match="records no start time"):
        export_from_recording(bare, parse_channel_map(MAP), row(), "runs.csv")
    assert export_from_recording(bare, parse_channel_map(MAP), row(started="2024-03-01T09:00:00"),
                                 "runs.csv").application == "MTS RPC III"
