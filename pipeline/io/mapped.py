"""A run from a recording, its channel map and its run-sheet row: the same ``Export`` an XML export gives.

:func:`export_from_recording` cuts the row's window out of the recording's
mapped channels, converts them to SI through the contract's units
(:func:`pipeline.io.dynosoft.make_export`, which validates the run as the
XML reader does) and cross-checks the row against the signals: a sine run's
dominant frequency must be within 2 % of the row's ``frequency_hz``. Pad
amplitudes and phases the row leaves out are measured from the four mapped
pad displacement channels over the steady part (amplitude in mm; phases in
degrees relative to the FL pad, which is given 0).
"""

from __future__ import annotations

from datetime import datetime, timedelta

import numpy as np

from pipeline.errors import InputError
from pipeline.io.channel_map import ChannelMap
from pipeline.io.dynosoft import CORNERS, Actuator, Export, make_export, to_si
from pipeline.io.recording import Recording
from pipeline.io.run_sheet import RunRow
from pipeline.signal.metrics import steady_slice
from pipeline.signal.transfer import dominant_frequency, line_amplitudes

__all__ = ["FREQUENCY_RTOL", "export_from_recording", "application_name"]

FREQUENCY_RTOL = 0.02  # a run sheet's frequency against the signal's dominant one
RATE_RTOL = 1e-6
# the signal whose dominant frequency checks the run sheet's: the drive first
_FREQUENCY_ROLES = (*(f"{c}_PAD_DISP" for c in CORNERS), *(f"{c}_PAD_ACC" for c in CORNERS), "A1")


def application_name(recording: Recording) -> str:
    return {"rpc3": "MTS RPC III", "mdf4": "ASAM MDF4", "mdf3": "ASAM MDF3", "tdms": "NI TDMS"}[recording.format]


def export_from_recording(recording: Recording, channel_map: ChannelMap, row: RunRow, sheet: str) -> Export:
    """The run of ``row`` (a row of the run sheet ``sheet``) in ``recording``, as an :class:`Export`.

    Raises :class:`InputError` naming the recording or the sheet's row and the reason: a map
    fault of this file (see :meth:`ChannelMap.resolve`), mapped channels at different sample
    rates, a window outside the recording, a frequency that disagrees, pad amplitudes neither
    given nor measurable.
    """
    src = recording.source
    at_row = f"row {row.line}"
    mapped = channel_map.resolve(recording)
    rates = {m.role: m.channel.sample_rate_hz for m in mapped.values()}
    rate = next(iter(rates.values()))
    if any(abs(r / rate - 1) > RATE_RTOL for r in rates.values()):
        shown = ", ".join(f"{role} {r:.6g} Hz" for role, r in rates.items())
        raise InputError(src, "channels", f"the mapped channels have different sample rates ({shown}); this pipeline "
                         "does not resample", row.trial_id)
    start = row.start_s or 0.0
    first = max(m.channel.start_s for m in mapped.values())
    last = min(m.channel.start_s + len(m.values) / rate for m in mapped.values())
    end = row.end_s if row.end_s is not None else (start + row.duration_s if row.duration_s is not None else last)
    duration = row.duration_s if row.duration_s is not None else end - start
    if row.duration_s is not None and row.end_s is not None and abs(end - start - duration) > 1.0 / rate:
        raise InputError(sheet, f"{at_row}, column duration_s", f"duration {duration:g} s disagrees with end_s - start_s "
                         f"= {end - start:g} s", row.trial_id)
    n = int(round(duration * rate))
    if start < first - 0.5 / rate or end > last + 0.5 / rate or n < 1:
        raise InputError(sheet, f"{at_row}, columns start_s/end_s", f"the window {start:g}-{end:g} s is not inside "
                         f"the recording {recording.source} ({first:g}-{last:g} s)", row.trial_id)
    channels = {}
    for role, m in mapped.items():
        i0 = int(round((start - m.channel.start_s) * rate))
        raw = np.asarray(m.values[i0:i0 + n], dtype=np.float64)
        if raw.size != n:
            raise InputError(sheet, f"{at_row}, columns start_s/end_s", f"channel {m.channel.name} holds {raw.size} of "
                             f"the window's {n} samples", row.trial_id)
        spec = m.spec
        si = to_si(raw, spec["units"], spec.get("sensitivity"), spec.get("offset"))
        channels[role] = (dict(spec), si)
    steady = steady_slice(n, rate, duration, row.ramp_s) if 2 * row.ramp_s < duration else None
    if row.wave_type == "sine" and steady is not None:
        _check_frequency(channels, rate, steady, row, sheet)
    actuators = _actuators(channels, rate, steady, row, sheet, src)
    started = row.started or _started(recording, start, sheet, row)
    try:
        return make_export(row.trial_id, row.mode, row.frequency_hz, duration, row.ramp_s, channels,
                           occupant_id=row.participant, ballast_kg=row.ballast_kg, actuators=actuators,
                           wave_type=row.wave_type, sample_rate_hz=rate, n_samples=n, started=started,
                           exported=None, application=application_name(recording), format="1.0", source=src)
    except InputError as err:
        err.trial_id = err.trial_id or row.trial_id
        raise


def _check_frequency(channels: dict, rate: float, steady: slice, row: RunRow, sheet: str) -> None:
    role = next(r for r in _FREQUENCY_ROLES if r in channels)
    x = channels[role][1][steady]
    if np.ptp(x) == 0:
        return  # a channel at rest (a pitch run's node) says nothing; the stages flag a dead run
    f = dominant_frequency(x, rate, f_min_hz=0.05)
    if abs(f / row.frequency_hz - 1) > FREQUENCY_RTOL:
        raise InputError(sheet, f"row {row.line}, column frequency_hz", f"{row.frequency_hz:g} Hz, but the dominant "
                         f"frequency of {role} is {f:.4g} Hz ({f / row.frequency_hz - 1:+.1%}; at most "
                         f"{FREQUENCY_RTOL:.0%} apart): is the row the right run?", row.trial_id)


def _actuators(channels: dict, rate: float, steady: slice | None, row: RunRow, sheet: str, src: str):
    if row.amplitudes_mm is not None:
        return [Actuator(c, a, p) for c, a, p in zip(CORNERS, row.amplitudes_mm, row.phases_deg)]
    roles = [f"{c}_PAD_DISP" for c in CORNERS]
    lacking = [r for r in roles if r not in channels]
    if lacking or row.wave_type != "sine" or steady is None:
        why = (f"the map has no {', '.join(lacking)} to measure them from" if lacking else
               "they are measured only for sine runs with a steady part")
        raise InputError(sheet, f"row {row.line}, column amplitude_mm_FL", f"no pad amplitudes: give amplitude_mm_FL "
                         f"... phase_deg_RR in the run sheet ({why})", row.trial_id)
    disp_mm = np.vstack([channels[r][1][steady] * 1e3 for r in roles])
    amp = line_amplitudes(disp_mm, rate, row.frequency_hz).mean(axis=1)
    phase = np.degrees(np.angle(amp) - np.angle(amp[0])) % 360.0
    return [Actuator(c, float(abs(a)), float(p)) for c, a, p in zip(CORNERS, amp, phase)]


def _started(recording: Recording, start_s: float, sheet: str, row: RunRow) -> str:
    if recording.started is None:
        raise InputError(sheet, f"row {row.line}, column started", f"the recording {recording.source} records no start "
                         "time: give the run's start in the run sheet's 'started' (ISO 8601)", row.trial_id)
    t0 = datetime.fromisoformat(recording.started)
    return (t0 + timedelta(seconds=start_s)).isoformat()
