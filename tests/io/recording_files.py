"""Test-support writers for rig recordings in MDF4, TDMS and MTS RPC III.

These helpers write the files that the tests of our readers then read. They
are deliberately independent of the code under test: this module imports
nothing from ``pipeline``. MDF4 files are written by asammdf, TDMS files by
nptdms, and RPC III files twice over: by a small writer of our own
(:func:`write_rpc3`) built from the public descriptions of the layout, and
by the published rpc3-file library (:func:`write_rpc3_library`).

In every function ``channels`` maps a channel name to ``(values, unit)``:
``values`` a 1-D array of floats, ``unit`` a string or ``None`` for no unit.
All channels of one recording must have the same length.

RPC III layout used by :func:`write_rpc3`, and where it comes from
------------------------------------------------------------------
MTS's own specification ("RPC File Formats", MTS Systems Corp.) is not
openly published; the layout here was put together from these public
sources, which agree on everything used below:

* the FEDEM reader/writer, openfedem/fedem-foundation,
  ``src/FiDeviceFunctions/FiRPC3File.C`` (Apache-2.0);
* the reader in galuszkm/pyRPC3, ``src/pyRPC3/RPC3.py``;
* the reader and writer of rpc3-file 1.0.0rc6 (PyPI ``rpc3-file``,
  module ``rpc3``);
* the Hexagon/MSC Adams help page "RPC III Format"
  (adams.thisaray.com/adams_view/appendix/rpc.html), for the four FORMAT
  values and the 512-byte records.

The layout:

* The header is a run of 128-byte records, a 32-byte key then a 96-byte
  value, ASCII, NUL-padded; four records make a 512-byte block. The first
  three records are ``FORMAT`` (``BINARY_IEEE_LITTLE_END``,
  ``BINARY_IEEE_BIG_END``, ``BINARY`` [VAX, read as little-endian] or
  ``ASCII``), ``NUM_HEADER_BLOCKS`` and ``NUM_PARAMS`` (the number of
  records used, these three included). Records after ``NUM_PARAMS`` in the
  last block are zero-filled. Values are text, numbers included.
* The data start at byte ``NUM_HEADER_BLOCKS * 512``. They are a run of
  groups. A group holds, for channel 1, 2, ... ``CHANNELS`` in turn,
  ``PTS_PER_GROUP`` consecutive samples of that channel. ``PTS_PER_GROUP``
  is a whole number of frames of ``PTS_PER_FRAME`` points each. The file
  holds ``FRAMES`` frames per channel, so a reader returns
  ``FRAMES * PTS_PER_FRAME`` samples per channel. Every group is written
  whole; the samples after the last frame are padding.
* ``DATA_TYPE`` ``SHORT_INTEGER``: int16 counts, physical value =
  count * ``SCALE.CHAN_n``. ``FLOATING_POINT``: float32 values.
  ``INT_FULL_SCALE`` is 32752 (2**15 - 16), so the channel's largest
  absolute value maps to 32752 counts.

:func:`write_rpc3` writes FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS, FILE_TYPE,
TIME_TYPE, DATA_TYPE, DELTA_T, CHANNELS, PTS_PER_FRAME, PTS_PER_GROUP,
FRAMES, HALF_FRAMES, REPEATS, BYPASS_FILTER, INT_FULL_SCALE, PARTITIONS,
PART.CHAN_1 and PART.NCHAN_1, then for each channel n (from 1) DESC.CHAN_n,
UNITS.CHAN_n, SCALE.CHAN_n, LOWER_LIMIT.CHAN_n, UPPER_LIMIT.CHAN_n and
MAP.CHAN_n. It does not write rpc3-file's non-standard ``SAMPLES`` key.
The file does not end on a 512-byte boundary unless the data happen to
fill whole blocks; the public readers check the file's length against the
groups, not against blocks.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

__all__ = [
    "write_mdf4",
    "write_rpc3",
    "write_rpc3_library",
    "write_tdms",
]

Channels = Mapping[str, tuple[np.ndarray, str | None]]

# RPC III constants (see module docstring).
_BLOCK_BYTES = 512
_RECORD_BYTES = 128
_KEY_BYTES = 32
_VALUE_BYTES = 96
_INT_FULL_SCALE = 32752  # 2**15 - 16
_FORMAT_BY_ORDER = {"little": "BINARY_IEEE_LITTLE_END", "big": "BINARY_IEEE_BIG_END"}
_DTYPE_BY_TYPE = {"SHORT_INTEGER": "i2", "FLOATING_POINT": "f4"}


def _common_length(channels: Channels) -> tuple[list[str], list[np.ndarray], list[str | None], int]:
    """Split ``channels`` into names, float64 value arrays and units; check the lengths."""
    if not channels:
        raise ValueError("at least one channel is needed")
    names, arrays, units = [], [], []
    for name, (values, unit) in channels.items():
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim != 1:
            raise ValueError(f"channel {name!r}: values must be 1-D, got shape {arr.shape}")
        names.append(str(name))
        arrays.append(arr)
        units.append(unit)
    lengths = {a.size for a in arrays}
    if len(lengths) != 1:
        raise ValueError(f"all channels must have the same length, got {sorted(lengths)}")
    return names, arrays, units, lengths.pop()


def _check_rate(sample_rate_hz: float) -> float:
    rate = float(sample_rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"sample_rate_hz must be a positive finite number, got {sample_rate_hz!r}")
    return rate


# --------------------------------------------------------------------------- MDF4


def write_mdf4(
    path,
    channels: Channels,
    sample_rate_hz: float,
    *,
    start_time: datetime | None = None,
    version: str = "4.10",
    float32: bool = True,
) -> None:
    """Write ``channels`` as one MDF4 channel group with asammdf.

    All channels share the master time ``arange(n) / sample_rate_hz``.
    ``start_time`` (a timezone-aware datetime) becomes the measurement start
    time in the header block; without it asammdf uses the current time.
    Samples are stored as float32 when ``float32`` else float64. A unit of
    ``None`` is stored as no unit (the empty string).

    asammdf always gives an MDF4 file the suffix ``.mf4``; for any other
    suffix this function saves under a unique scratch name beside ``path``
    and moves the result to ``path``.
    """
    from asammdf import MDF, Signal

    rate = _check_rate(sample_rate_hz)
    names, arrays, units, n = _common_length(channels)
    if start_time is not None and (start_time.tzinfo is None or start_time.utcoffset() is None):
        raise ValueError("start_time must be timezone-aware")
    dtype = np.float32 if float32 else np.float64
    timestamps = np.arange(n, dtype=np.float64) / rate

    mdf = MDF(version=version)
    try:
        if start_time is not None:
            mdf.header.start_time = start_time
        signals = [
            Signal(
                samples=arr.astype(dtype),
                timestamps=timestamps,
                name=name,
                unit="" if unit is None else str(unit),
            )
            for name, arr, unit in zip(names, arrays, units)
        ]
        mdf.append(signals)
        target = Path(path)
        if target.suffix == ".mf4":
            written = Path(mdf.save(target, overwrite=True))
        else:
            # asammdf would save "x.dat" as "x.mf4", clobbering any such file:
            # save under a unique name, then move into place.
            scratch = target.with_name(f".{target.stem}.{uuid.uuid4().hex}{target.suffix}")
            written = Path(mdf.save(scratch, overwrite=True))
    finally:
        mdf.close()
    if written.resolve() != target.resolve():
        os.replace(written, target)


# --------------------------------------------------------------------------- TDMS


def _tdms_timestamp(value) -> np.datetime64:
    """A TDMS-ready UTC ``datetime64[us]`` from a datetime or a datetime64.

    An aware datetime is converted to UTC; a naive datetime or a datetime64
    is taken as UTC already (as nptdms and TDMS do).
    """
    if isinstance(value, np.datetime64):
        return value.astype("datetime64[us]")
    if isinstance(value, datetime):
        if value.tzinfo is not None and value.utcoffset() is not None:
            value = value.astimezone(timezone.utc).replace(tzinfo=None)
        return np.datetime64(value, "us")
    raise TypeError(f"start_time must be a datetime or numpy.datetime64, got {type(value).__name__}")


def write_tdms(
    path,
    channels: Channels,
    sample_rate_hz: float,
    *,
    group: str = "Data",
    start_time=None,
    units_property: str = "unit_string",
) -> None:
    """Write ``channels`` as float32 channels of one TDMS group with nptdms.

    Each channel carries NI's waveform properties ``wf_increment``
    (``1 / sample_rate_hz``), ``wf_start_offset`` (0.0), ``wf_samples`` (n)
    and, when ``start_time`` is given (datetime or numpy datetime64),
    ``wf_start_time`` (stored as a UTC TDMS timestamp: an aware datetime is
    converted to UTC, a naive one or a datetime64 is taken as UTC). The unit
    goes in the property named ``units_property`` (NI's own name is
    ``unit_string``); a unit of ``None`` writes no unit property.
    """
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    rate = _check_rate(sample_rate_hz)
    names, arrays, units, n = _common_length(channels)
    wf_start = None if start_time is None else _tdms_timestamp(start_time)

    objects = [RootObject(), GroupObject(group)]
    for name, arr, unit in zip(names, arrays, units):
        props: dict[str, object] = {
            "wf_increment": 1.0 / rate,
            "wf_start_offset": 0.0,
            "wf_samples": int(n),
        }
        if wf_start is not None:
            props["wf_start_time"] = wf_start
        if unit is not None:
            props[units_property] = str(unit)
        objects.append(ChannelObject(group, name, arr.astype(np.float32), properties=props))
    with TdmsWriter(str(path)) as writer:
        writer.write_segment(objects)


# --------------------------------------------------------------------------- RPC III (own writer)


def _fmt_float(x: float) -> str:
    """Shortest round-trip text of ``x``, always with a decimal point.

    The point matters: some readers (rpc3-file among them) parse a value as
    a float only if it contains ``.``, so ``1e-05`` would stay a string.
    """
    text = repr(float(x))
    if "." not in text and text not in ("inf", "-inf", "nan"):
        mantissa, _, exponent = text.partition("e")
        text = mantissa + ".0" + ("e" + exponent if exponent else "")
    return text


def _record(key: str, value: str) -> bytes:
    k = key.encode("ascii")
    v = value.encode("ascii")
    if len(k) > _KEY_BYTES:
        raise ValueError(f"RPC III key longer than {_KEY_BYTES} bytes: {key!r}")
    if len(v) > _VALUE_BYTES:
        raise ValueError(f"RPC III value of {key!r} longer than {_VALUE_BYTES} bytes")
    return k.ljust(_KEY_BYTES, b"\0") + v.ljust(_VALUE_BYTES, b"\0")


def write_rpc3(
    path,
    channels: Channels,
    sample_rate_hz: float,
    *,
    data_type: str = "SHORT_INTEGER",
    pts_per_frame: int = 256,
    frames_per_group: int = 1,
    byte_order: str = "little",
    extra_header: Mapping[str, str | None] | None = None,
) -> dict[str, np.ndarray]:
    """Write an MTS RPC III time-history file with our own writer.

    The layout is the one in the module docstring. ``data_type`` is
    ``"SHORT_INTEGER"`` (int16 counts with ``SCALE.CHAN_n = max|x| / 32752``,
    1.0 for an all-zero channel; counts ``round(x / SCALE)`` clipped to
    +-32752) or ``"FLOATING_POINT"`` (float32, ``SCALE`` 1). ``byte_order``
    (``"little"`` or ``"big"``) sets both the declared FORMAT and the byte
    order of the data. ``PTS_PER_GROUP = pts_per_frame * frames_per_group``
    and ``FRAMES = ceil(n / pts_per_frame)``; the last frame and the last
    group are padded by repeating the channel's last value.

    ``extra_header`` maps key -> value text: an existing key keeps its place
    and takes the new value, a new key is appended after the standard
    records, and a value of ``None`` deletes the record. NUM_PARAMS and
    NUM_HEADER_BLOCKS are computed from the records that remain, unless
    ``extra_header`` gives them, in which case its text is written as is
    (the header still takes the computed number of blocks on disk). The
    overrides change only the header text: e.g. ``DATA_TYPE="DOUBLE"`` or
    ``FORMAT="BINARY"`` still leave the data as ``data_type`` and
    ``byte_order`` say, which is how a test writes an inconsistent file.
    Non-ASCII text, keys over 32 bytes or values over 96 bytes raise
    ``ValueError``.

    Returns name -> the float64 physical values a correct reader must
    return: ``FRAMES * pts_per_frame`` samples including the padding, equal
    to ``count * SCALE`` for SHORT_INTEGER and to the stored float32 values
    for FLOATING_POINT.
    """
    rate = _check_rate(sample_rate_hz)
    names, arrays, units, n = _common_length(channels)
    if data_type not in _DTYPE_BY_TYPE:
        raise ValueError(f"data_type must be one of {sorted(_DTYPE_BY_TYPE)}, got {data_type!r}")
    if byte_order not in _FORMAT_BY_ORDER:
        raise ValueError(f"byte_order must be 'little' or 'big', got {byte_order!r}")
    for label, value in (("pts_per_frame", pts_per_frame), ("frames_per_group", frames_per_group)):
        if int(value) != value or value < 1:
            raise ValueError(f"{label} must be a positive integer, got {value!r}")
    pts_per_frame = int(pts_per_frame)
    frames_per_group = int(frames_per_group)
    pts_per_group = pts_per_frame * frames_per_group
    frames = -(-n // pts_per_frame)
    groups = -(-frames // frames_per_group)
    n_frame_pts = frames * pts_per_frame  # what a reader returns
    n_stored = groups * pts_per_group  # what the file holds
    disk_dtype = np.dtype(_DTYPE_BY_TYPE[data_type]).newbyteorder("<" if byte_order == "little" else ">")

    stored: list[np.ndarray] = []  # per channel, n_stored values in disk dtype
    physical: dict[str, np.ndarray] = {}
    scales: list[float] = []
    for name, arr in zip(names, arrays):
        if data_type == "SHORT_INTEGER":
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"channel {name!r}: SHORT_INTEGER needs finite values")
            peak = float(np.max(np.abs(arr))) if n else 0.0
            scale = peak / _INT_FULL_SCALE if peak > 0 else 1.0
            counts = np.clip(np.round(arr / scale), -_INT_FULL_SCALE, _INT_FULL_SCALE).astype(np.int16)
            values = counts
            phys = counts.astype(np.float64) * scale
        else:
            scale = 1.0
            values = arr.astype(np.float32)
            phys = values.astype(np.float64)
        if n:
            values = np.concatenate([values, np.full(n_stored - n, values[-1], dtype=values.dtype)])
            phys = np.concatenate([phys, np.full(n_frame_pts - n, phys[-1])])
        stored.append(values.astype(disk_dtype))
        physical[name] = phys
        scales.append(scale)

    # Header records, in order.
    records: dict[str, str] = {
        "FORMAT": _FORMAT_BY_ORDER[byte_order],
        "NUM_HEADER_BLOCKS": "",  # filled in below
        "NUM_PARAMS": "",  # filled in below
        "FILE_TYPE": "TIME_HISTORY",
        "TIME_TYPE": "RESPONSE",
        "DATA_TYPE": data_type,
        "DELTA_T": _fmt_float(1.0 / rate),
        "CHANNELS": str(len(names)),
        "PTS_PER_FRAME": str(pts_per_frame),
        "PTS_PER_GROUP": str(pts_per_group),
        "FRAMES": str(frames),
        "HALF_FRAMES": "0",
        "REPEATS": "1",
        "BYPASS_FILTER": "0",
        "INT_FULL_SCALE": str(_INT_FULL_SCALE),
        "PARTITIONS": "1",
        "PART.CHAN_1": "1",
        "PART.NCHAN_1": str(len(names)),
    }
    for i, (name, unit, scale) in enumerate(zip(names, units, scales), start=1):
        phys = physical[name][:n]
        records[f"DESC.CHAN_{i}"] = name
        records[f"UNITS.CHAN_{i}"] = "" if unit is None else str(unit)
        records[f"SCALE.CHAN_{i}"] = _fmt_float(scale)
        records[f"LOWER_LIMIT.CHAN_{i}"] = _fmt_float(phys.min() if n else 0.0)
        records[f"UPPER_LIMIT.CHAN_{i}"] = _fmt_float(phys.max() if n else 0.0)
        records[f"MAP.CHAN_{i}"] = str(i)

    overridden = set()
    for key, value in (extra_header or {}).items():
        if value is None:
            records.pop(key, None)
        else:
            records[key] = str(value)
            overridden.add(key)

    num_params = len(records)
    num_blocks = max(1, -(-num_params // 4))
    if "NUM_PARAMS" in records and "NUM_PARAMS" not in overridden:
        records["NUM_PARAMS"] = str(num_params)
    if "NUM_HEADER_BLOCKS" in records and "NUM_HEADER_BLOCKS" not in overridden:
        records["NUM_HEADER_BLOCKS"] = str(num_blocks)

    header = b"".join(_record(k, v) for k, v in records.items())
    header = header.ljust(num_blocks * _BLOCK_BYTES, b"\0")

    with open(path, "wb") as f:
        f.write(header)
        for g in range(groups):
            lo, hi = g * pts_per_group, (g + 1) * pts_per_group
            for values in stored:
                f.write(values[lo:hi].tobytes())
    return physical


# --------------------------------------------------------------------------- RPC III (rpc3-file)


def write_rpc3_library(path, channels: Channels, sample_rate_hz: float) -> None:
    """Write ``channels`` as RPC III with the published rpc3-file library.

    A second writer, independent of :func:`write_rpc3`, with the library's
    defaults: SHORT_INTEGER data, ``PTS_PER_FRAME = PTS_PER_GROUP = 2048``,
    ``FORMAT = BINARY`` (little-endian), a ``SAMPLES`` record with the true
    length, and the last group padded with the last value. A unit of
    ``None`` is written as an empty UNITS value.

    rpc3-file appends ``.rpc`` to a path whose suffix is not ``.rpc``,
    ``.rpc3`` or ``.rsp``; this function moves the result to ``path``.
    """
    import importlib

    rate = _check_rate(sample_rate_hz)
    names, arrays, units, _ = _common_length(channels)
    # The package's __init__ is ``from .rpc3 import *``, so the switch for the
    # tqdm bar lives in the submodule: setting ``rpc3.progressbar`` on the
    # package has no effect.
    lib = importlib.import_module("rpc3.rpc3")
    dt = 1.0 / rate
    chans = [
        lib.Channel(name=name, unit="" if unit is None else str(unit), dt=dt, data=arr)
        for name, arr, unit in zip(names, arrays, units)
    ]
    target = Path(path)
    direct = target.suffix.lower() in (".rpc", ".rpc3", ".rsp")
    out = target if direct else target.with_name(target.name + ".rpc")
    previous = lib.progressbar
    lib.progressbar = False
    try:
        lib.write(str(out), chans, overwrite=True)
    finally:
        lib.progressbar = previous
    if not direct:
        os.replace(out, target)
