"""MTS RPC III time-history files (``.rsp``, ``.tim``, ``.drv``): a small reader of the documented layout.

The layout (MTS's RPC III file format, as read by e.g. FEDEM's ``FiRPC3File``
and the ``rpc3-file`` and ``rpc-reader`` packages):

- a header of ``NUM_HEADER_BLOCKS`` blocks of 512 bytes, each four 128-byte
  records of a 32-byte key and a 96-byte value (ASCII, NUL- or space-padded);
  the first three keys are ``FORMAT`` (``BINARY_IEEE_LITTLE_END``,
  ``BINARY_IEEE_BIG_END`` or ``BINARY``, little-endian), ``NUM_HEADER_BLOCKS``
  and ``NUM_PARAMS`` (the records used);
- then the data in groups: for each channel in turn ``PTS_PER_GROUP``
  consecutive samples, ``PTS_PER_GROUP`` a multiple of ``PTS_PER_FRAME``;
  ``FRAMES * PTS_PER_FRAME`` samples per channel (``SAMPLES``, when given, may
  say fewer), the last group padded;
- ``DATA_TYPE`` ``SHORT_INTEGER`` (int16 counts, physical value = count *
  ``SCALE.CHAN_n``; the default when absent) or ``FLOATING_POINT`` (float32,
  times ``SCALE.CHAN_n`` when given, which writers set to 1);
- per channel ``DESC.CHAN_n`` (its name), ``UNITS.CHAN_n``, ``SCALE.CHAN_n``;
  ``DELTA_T`` the sample interval in s.

Why not a published reader: ``rpc3-file`` (1.0.0rc6, a release candidate)
strips trailing samples equal to the last one by default, reads every file as
little-endian whatever ``FORMAT`` says and fails with a ``KeyError`` on a
missing channel key; ``rpc-reader`` exits the interpreter on a bad file and
scales counts by an extra ``INT_FULL_SCALE / 32768`` (0.05 % off the
count-times-scale of the others). Here every refusal is an
:class:`~pipeline.errors.InputError` naming the file, the header key and the
reason. Half frames (``HALF_FRAMES = 1``), several partitions and the ASCII
format are refused as not supported.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pipeline.errors import InputError
from pipeline.io.recording import RecordedChannel, Recording

__all__ = ["read"]

BLOCK, RECORD, KEY = 512, 128, 32
_FORMATS = {"BINARY_IEEE_LITTLE_END": "<", "BINARY": "<", "BINARY_IEEE_BIG_END": ">"}
_TYPES = {"SHORT_INTEGER": "i2", "FLOATING_POINT": "f4"}


def _header(data: bytes, src: str) -> dict[str, str]:
    if len(data) < BLOCK:
        raise InputError(src, "header", f"{len(data)} bytes: too short for an RPC III header (at least {BLOCK})")
    records = []

    def record(i: int) -> tuple[str, str]:
        raw = data[i * RECORD:(i + 1) * RECORD]  # latin-1 decodes every byte: no decoding error to catch
        return raw[:KEY].decode("latin-1").strip(" \0"), raw[KEY:].decode("latin-1").strip(" \0")

    for i, want in enumerate(("FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS")):
        key, value = record(i)
        if key != want:
            raise InputError(src, f"header record {i + 1}", f"expected key {want}, found {key[:32]!r}: not an RPC III file")
        records.append((key, value))
    blocks = _int(records[1][1], src, "NUM_HEADER_BLOCKS", 1)
    n_params = _int(records[2][1], src, "NUM_PARAMS", 3)
    if n_params > 4 * blocks:
        raise InputError(src, "NUM_PARAMS", f"{n_params} parameters do not fit in {blocks} header block(s) of 4")
    if len(data) < blocks * BLOCK:
        raise InputError(src, "NUM_HEADER_BLOCKS", f"the header has {blocks} block(s) of {BLOCK} bytes, the file "
                         f"only {len(data)} bytes: truncated")
    params: dict[str, str] = {}
    for i in range(n_params):
        key, value = records[i] if i < 3 else record(i)
        if not key:
            continue
        if key in params:
            raise InputError(src, key, f"header key given twice (records {list(params).index(key) + 1} and {i + 1})")
        params[key] = value
    return params


def _int(value: str | None, src: str, key: str, least: int) -> int:
    try:
        v = int(str(value).strip())
    except (TypeError, ValueError):
        raise InputError(src, key, f"not an integer: {value!r}" if value is not None else "missing header key") from None
    if v < least:
        raise InputError(src, key, f"must be at least {least}, got {v}")
    return v


def _float(value: str | None, src: str, key: str) -> float:
    try:
        v = float(str(value).strip().replace("D", "E").replace("d", "e"))  # Fortran-style exponents occur
    except (TypeError, ValueError):
        raise InputError(src, key, f"not a number: {value!r}" if value is not None else "missing header key") from None
    if not np.isfinite(v):
        raise InputError(src, key, f"not finite: {value!r}")
    return v


def read(data: bytes, source: str, select: Callable[[RecordedChannel], bool] | None = None) -> Recording:
    """Read an RPC III time history from its bytes (see the module docstring for the layout)."""
    src = source
    p = _header(data, src)
    fmt = p["FORMAT"].upper()
    if fmt == "ASCII":
        raise InputError(src, "FORMAT", "the ASCII form of RPC III is not supported (binary only)")
    if fmt not in _FORMATS:
        raise InputError(src, "FORMAT", f"unknown format {p['FORMAT']!r} (expected one of {', '.join(_FORMATS)})")
    if p.get("FILE_TYPE", "TIME_HISTORY").upper() != "TIME_HISTORY":
        raise InputError(src, "FILE_TYPE", f"{p['FILE_TYPE']!r}: only time histories (TIME_HISTORY) hold rig runs")
    dtype_name = p.get("DATA_TYPE", "SHORT_INTEGER").upper()
    if dtype_name not in _TYPES:
        raise InputError(src, "DATA_TYPE", f"unknown data type {p['DATA_TYPE']!r} (expected {' or '.join(_TYPES)})")
    dtype = np.dtype(_FORMATS[fmt] + _TYPES[dtype_name])
    n_ch = _int(p.get("CHANNELS"), src, "CHANNELS", 1)
    frame = _int(p.get("PTS_PER_FRAME"), src, "PTS_PER_FRAME", 1)
    group = _int(p.get("PTS_PER_GROUP"), src, "PTS_PER_GROUP", 1)
    if group % frame:
        raise InputError(src, "PTS_PER_GROUP", f"{group} is not a multiple of PTS_PER_FRAME {frame}")
    frames = _int(p.get("FRAMES"), src, "FRAMES", 1)
    dt = _float(p.get("DELTA_T"), src, "DELTA_T")
    if dt <= 0:
        raise InputError(src, "DELTA_T", f"sample interval must be positive, got {dt}")
    if _int(p.get("HALF_FRAMES", "0"), src, "HALF_FRAMES", 0):
        raise InputError(src, "HALF_FRAMES", "files with half frames are not supported")
    if _int(p.get("PARTITIONS", "1"), src, "PARTITIONS", 1) != 1:
        raise InputError(src, "PARTITIONS", "files of several partitions are not supported")
    n = frames * frame
    if "SAMPLES" in p:
        samples = _int(p["SAMPLES"], src, "SAMPLES", 1)
        if samples > n:
            raise InputError(src, "SAMPLES", f"{samples} samples exceed FRAMES x PTS_PER_FRAME = {n}")
        n = samples
    groups = -(-frames // (group // frame))
    start = _int(p["NUM_HEADER_BLOCKS"], src, "NUM_HEADER_BLOCKS", 1) * BLOCK
    need = groups * group * n_ch * dtype.itemsize
    have = len(data) - start
    if have < need:
        raise InputError(src, "data", f"truncated: the header promises {need} bytes of data ({groups} group(s) of "
                         f"{group} points x {n_ch} channel(s) x {dtype.itemsize} bytes), the file holds {have}")
    tail = data[start + need:]
    if len(tail) >= BLOCK or tail.strip(b"\0"):
        raise InputError(src, "data", f"{len(tail)} bytes after the data the header describes (wrong DATA_TYPE, "
                         "CHANNELS or FRAMES?)")
    chans, names, wanted = [], [], []
    for i in range(1, n_ch + 1):
        name = p.get(f"DESC.CHAN_{i}")
        if not name:
            raise InputError(src, f"DESC.CHAN_{i}", f"channel {i} has no name (DESC.CHAN_{i} missing or empty)")
        names.append(name)
        units = p.get(f"UNITS.CHAN_{i}") or None
        if f"SCALE.CHAN_{i}" in p:
            scale = _float(p[f"SCALE.CHAN_{i}"], src, f"SCALE.CHAN_{i}")
        elif dtype_name == "SHORT_INTEGER":
            raise InputError(src, f"SCALE.CHAN_{i}", f"missing: the scale of channel {i} ({name}) turns its counts "
                             "into values")
        else:
            scale = 1.0
        ch = RecordedChannel(name, units, 1.0 / dt, np.empty(0))
        if select is None or select(ch):
            wanted.append((i - 1, ch, scale))
    if wanted:
        block = np.frombuffer(data, dtype=dtype, count=need // dtype.itemsize, offset=start)
        by_channel = block.reshape(groups, n_ch, group).transpose(1, 0, 2).reshape(n_ch, groups * group)
        for k, ch, scale in wanted:
            values = by_channel[k, :n].astype(np.float64) * scale
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise InputError(src, f"channel {k + 1} ({ch.name})", f"NaN or infinite sample at index {bad[0]} "
                                 f"({bad.size} in all)")
            chans.append(RecordedChannel(ch.name, ch.units, ch.sample_rate_hz, values))
    return Recording(src, "rpc3", None, tuple(chans), tuple(names))
