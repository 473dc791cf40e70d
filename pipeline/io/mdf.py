"""ASAM MDF4 and MDF3 recordings (``.mf4``, ``.mdf``, ``.dat``), read with ``asammdf`` (the ``mdf`` extra).

Every channel that is not a group's master (time) channel is a recorded
channel under its name; its samples are asammdf's physical values (the
file's conversion rules applied), its units the channel's unit, its sample
rate from its group's time stamps, which must be evenly spaced (this pipeline
does not resample). A name that occurs in several channel groups is refused
when the channel map asks for it (which one would be meant?). The
recording's start is the file header's start time.
"""

from __future__ import annotations

import gc
import io
import sys
from contextlib import contextmanager
from typing import Callable, Iterator

import numpy as np

from pipeline.errors import InputError
from pipeline.io.recording import RecordedChannel, Recording, require_extra, uniform_rate

__all__ = ["read"]


@contextmanager
def _quiet_failed_init() -> Iterator[None]:
    """asammdf's MDF objects whose construction failed raise again in ``__del__`` (no ``header``):
    the reason is already in the refusal, so that second, unraisable error is not printed."""
    previous = sys.unraisablehook

    def hook(unraisable):
        obj = getattr(unraisable, "object", None)
        if not (getattr(obj, "__qualname__", "").endswith("__del__") and "asammdf" in getattr(obj, "__module__", "")):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def read(data: bytes, source: str, select: Callable[[RecordedChannel], bool] | None = None) -> Recording:
    """Read an MDF4/MDF3 file's bytes; ``select`` chooses the channels loaded (see ``read_recording``)."""
    asammdf = require_extra("asammdf", "mdf", source, "MDF files")
    if data[:3] != b"MDF":
        raise InputError(source, "", f"not an MDF file: it starts with {data[:8]!r}, not 'MDF'")
    failure = None
    with _quiet_failed_init():
        try:
            mdf = asammdf.MDF(io.BytesIO(data))
        except Exception as err:  # noqa: BLE001 - asammdf raises many kinds for a damaged file
            failure = f"{type(err).__name__}: {err}"
        gc.collect()
    if failure is not None:
        raise InputError(source, "", f"cannot read as MDF (damaged or truncated?): {failure}")
    try:
        version = str(mdf.version)
        fmt = "mdf4" if version.startswith("4") else "mdf3"
        masters = {g: set(m if isinstance(m, (list, tuple)) else [m]) for g, m in mdf.masters_db.items()}
        where: dict[str, list[tuple[int, int]]] = {}
        for name, entries in mdf.channels_db.items():
            for g, i in entries:
                if i not in masters.get(g, set()):
                    where.setdefault(name, []).append((g, i))
        available = tuple(sorted(where))
        chans = []
        for name in available:
            places = where[name]
            probe = RecordedChannel(name, None, float("nan"), np.empty(0))
            if select is not None and not select(probe):
                continue
            if len(places) > 1:
                groups = ", ".join(str(g) for g, _i in places)
                raise InputError(source, f"channel {name}", f"the name is in {len(places)} channel groups ({groups}): "
                                 "rename it in the logger or map a channel whose name is unique")
            g, i = places[0]
            try:
                sig = mdf.get(name, g, i)
            except Exception as err:  # noqa: BLE001
                raise InputError(source, f"channel {name}", f"cannot read its samples: {type(err).__name__}: {err}") from None
            samples = np.asarray(sig.samples)
            if samples.ndim != 1 or samples.dtype.kind not in "fiub":
                raise InputError(source, f"channel {name}", f"not a numeric one-dimensional signal (dtype {samples.dtype}, "
                                 f"shape {samples.shape})")
            rate, t0 = uniform_rate(sig.timestamps, source, f"channel {name} time stamps")
            unit = str(sig.unit).strip() if sig.unit else None
            chans.append(RecordedChannel(name, unit, rate, samples.astype(np.float64), t0))
        started = mdf.start_time.isoformat() if getattr(mdf, "start_time", None) is not None else None
    finally:
        mdf.close()
    return Recording(source, fmt, started, tuple(chans), available)
