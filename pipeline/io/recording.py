"""Rig recordings in the formats labs record (MTS RPC III, ASAM MDF4/MDF3, NI TDMS): one neutral form.

A recording holds samples, channel names, units and sample rates, but not the
rig's meaning (which channel is the cushion triangle's A4, which mode and
frequency a file is): that comes from the channel map
(:mod:`pipeline.io.channel_map`) and the run sheet (:mod:`pipeline.io.run_sheet`),
and :mod:`pipeline.io.mapped` makes the same :class:`~pipeline.io.dynosoft.Export`
of them that the Dynosoft reader makes of an XML export.

Each format's reader turns a file's bytes into a :class:`Recording`:
``pipeline.io.rpc3`` (our own reader of the documented layout),
``pipeline.io.mdf`` (on ``asammdf``, the ``mdf`` extra) and ``pipeline.io.tdms``
(on ``npTDMS``, the ``tdms`` extra). Values are the file's physical values in
the file's units (a format's own scaling applied: RPC III counts times
``SCALE.CHAN_n``, TDMS scaling properties, MDF conversions); the channel map
converts to SI.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Callable

import numpy as np

from pipeline.errors import InputError

__all__ = ["RecordedChannel", "Recording", "FORMATS", "SUFFIXES", "format_of", "read_recording",
           "require_extra", "uniform_rate"]


@dataclass(frozen=True)
class RecordedChannel:
    """One recorded channel: ``name`` (and ``path``, e.g. TDMS ``group/channel``), the file's
    ``units`` (None when it gives none), ``sample_rate_hz``, ``data`` (float64, physical values in
    the file's units) and ``start_s``, the time of its first sample from the recording's start, s."""

    name: str
    units: str | None
    sample_rate_hz: float
    data: np.ndarray = field(repr=False)
    start_s: float = 0.0
    path: str | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The names a channel map may use for it: its name and, where the format has one, its path."""
        return (self.name,) if not self.path or self.path == self.name else (self.name, self.path)


@dataclass(frozen=True)
class Recording:
    """A recording file read: ``format`` (``rpc3``, ``mdf4``, ``mdf3``, ``tdms``), ``started`` (ISO
    8601 start of the recording when the file records one, else None), the ``channels`` the caller
    asked for and ``available``, every channel name in the file (for messages)."""

    source: str
    format: str
    started: str | None
    channels: tuple[RecordedChannel, ...]
    available: tuple[str, ...]


# format -> (module, file suffixes (lower case), the pip extra it needs or None)
FORMATS = {
    "rpc3": ("pipeline.io.rpc3", (".rsp", ".tim", ".drv", ".rpc"), "rpc"),
    "mdf": ("pipeline.io.mdf", (".mf4", ".mdf", ".dat"), "mdf"),
    "tdms": ("pipeline.io.tdms", (".tdms",), "tdms"),
}
SUFFIXES = {s: fmt for fmt, (_m, suffixes, _e) in FORMATS.items() for s in suffixes}


def format_of(path: str | PurePath) -> str | None:
    """The recording format a file name says (by suffix, any case), or None."""
    return SUFFIXES.get(PurePath(path).suffix.lower())


def require_extra(module: str, extra: str, source: str, what: str):
    """Import a reader's library, or say which extra installs it (``pip install 'pipeline[EXTRA]'``)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(source, "", f"reading {what} needs the Python package {module!r}, which is not installed: "
                         f"pip install -e '.[{extra}]' (or pip install '{module}')") from None


def read_recording(data: bytes, source: str, select: Callable[[RecordedChannel], bool] | None = None) -> Recording:
    """Read a recording file's bytes (format from ``source``'s suffix). ``select(channel)`` (its
    name, path, units and rate; data not yet read where the format allows) chooses the channels
    whose samples are loaded; None: all. Raises :class:`InputError` naming the file for anything
    it cannot read."""
    fmt = format_of(source)
    if fmt is None:
        raise InputError(source, "", f"not a recording format this pipeline reads (suffixes: {', '.join(sorted(SUFFIXES))})")
    module = importlib.import_module(FORMATS[fmt][0])
    return module.read(data, source, select)


def uniform_rate(times: np.ndarray, source: str, location: str) -> tuple[float, float]:
    """(sample rate Hz, first time s) of a time vector, refusing one that is not evenly sampled
    (a sample interval that varies by more than 0.1 % of its median, or times not increasing)."""
    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        raise InputError(source, location, f"{t.size} sample(s): too few to know a sample rate")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not np.isfinite(step) or step <= 0 or not np.all(np.isfinite(dt)):
        raise InputError(source, location, "time stamps are not increasing")
    worst = float(np.max(np.abs(dt - step)))
    if worst > 1e-3 * step:
        raise InputError(source, location, f"not evenly sampled: the sample interval varies by {worst / step:.2%} of "
                         f"its median {step:.6g} s (this pipeline does not resample)")
    # the rate from the whole span is exact to far better than one interval's float rounding
    return (t.size - 1) / float(t[-1] - t[0]), float(t[0])
