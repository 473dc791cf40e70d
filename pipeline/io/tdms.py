"""NI TDMS recordings (``.tdms``, LabVIEW and NI DAQ), read with ``npTDMS`` (the ``tdms`` extra).

Each channel is a recorded channel under its name and its path
``group/channel`` (a channel map may use either). Its samples are npTDMS's
values (the file's scaling properties applied); its sample interval is NI's
waveform property ``wf_increment`` (s), its first sample's time
``wf_start_offset``, the recording's start ``wf_start_time``; its units the
``unit_string`` property (NI's convention). npTDMS reads a truncated file as
far as it goes and logs a warning: here such a file is refused, not read short.
"""

from __future__ import annotations

import io
import logging
from contextlib import contextmanager
from typing import Callable, Iterator

import numpy as np

from pipeline.errors import InputError
from pipeline.io.recording import RecordedChannel, Recording, require_extra

__all__ = ["read"]


@contextmanager
def _warnings_of(logger_name: str) -> Iterator[list[str]]:
    """The warnings a library logs while it reads (npTDMS says "less data than expected" that way)."""
    seen: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                seen.append(record.getMessage())

    logger = logging.getLogger(logger_name)
    handler, propagate = Keep(), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False  # said once, in the refusal, not also on the console
    try:
        yield seen
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _iso(value) -> str | None:
    if value is None:
        return None
    try:
        return str(np.datetime64(value, "us")).replace(" ", "T")
    except (TypeError, ValueError):
        return None


def read(data: bytes, source: str, select: Callable[[RecordedChannel], bool] | None = None) -> Recording:
    """Read a TDMS file's bytes; ``select`` chooses the channels loaded (see ``read_recording``)."""
    nptdms = require_extra("nptdms", "tdms", source, "TDMS files")
    if data[:4] not in (b"TDSm", b"TDSh"):
        raise InputError(source, "", f"not a TDMS file: it starts with {data[:8]!r}, not 'TDSm'")
    with _warnings_of("nptdms") as warned:
        try:
            tdms = nptdms.TdmsFile.read(io.BytesIO(data))
        except Exception as err:  # noqa: BLE001 - npTDMS raises many kinds for a damaged file
            raise InputError(source, "", f"cannot read as TDMS (damaged or truncated?): {type(err).__name__}: {err}") from None
        if warned:  # TdmsFile.read reads every channel here, so every warning is known now
            raise InputError(source, "", f"damaged or truncated TDMS file: {warned[0]}")
        chans, available, started = [], [], None
        for group in tdms.groups():
            for channel in group.channels():
                path = f"{group.name}/{channel.name}"
                available.append(path)
                props = channel.properties
                unit = str(props.get("unit_string", "")).strip() or None
                probe = RecordedChannel(channel.name, unit, float("nan"), np.empty(0), path=path)
                if select is not None and not select(probe):
                    continue
                loc = f"channel {path}"
                step = props.get("wf_increment")
                try:
                    step = float(step)
                except (TypeError, ValueError):
                    raise InputError(source, loc, "no sample interval: the waveform property wf_increment is "
                                     "missing or not a number") from None
                if not np.isfinite(step) or step <= 0:
                    raise InputError(source, loc, f"sample interval wf_increment must be positive, got {step}")
                values = np.asarray(channel[:])
                if values.ndim != 1 or values.dtype.kind not in "fiub":
                    raise InputError(source, loc, f"not a numeric signal (dtype {values.dtype})")
                started = started or _iso(props.get("wf_start_time"))
                chans.append(RecordedChannel(channel.name, unit, 1.0 / step, values.astype(np.float64),
                                             float(props.get("wf_start_offset", 0.0) or 0.0), path))
    return Recording(source, "tdms", started, tuple(chans), tuple(available))
