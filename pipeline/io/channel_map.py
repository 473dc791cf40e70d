"""The channel map ``channels.toml``: what each recorded channel is in this study's contract.

A recording (RPC III, MDF4, TDMS) names its channels as the lab's logger
does; the map says, for each source channel (an exact ``name`` or a glob
``pattern``), its ``role`` (one of the contract's channels: ``FL_PAD_ACC`` ...
``RR_PAD_ACC``, ``FL_PAD_DISP`` ... ``RR_PAD_DISP``, the floor triangle
``A1``-``A3``, the cushion triangle ``A4``-``A6``), and where the file is
silent or wrong: ``units``, ``sensitivity_v_per_g`` and ``offset_v`` for volt
channels, position ``x``, ``y``, ``z`` (m, vehicle coordinates) and ``axis``
(defaults: the contract's standard positions, ``docs/formats/dynosoft-xml.md``,
"The channels of this study"). The format is ``docs/formats/channel-map.md``.

Every fault names the map file, its line and the reason (an unknown key or
role, a unit that cannot be converted); a fault of one recording against the
map (a triangle channel missing, two channels with one role, no units
anywhere) names the recording, the channel and the map line.
"""

from __future__ import annotations

import fnmatch
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import InputError, did_you_mean
from pipeline.io.dynosoft import AXES, UNITS, standard_channel_specs
from pipeline.io.recording import RecordedChannel, Recording

__all__ = ["MAP_FILE", "ROLES", "REQUIRED_ROLES", "UNIT_ALIASES", "MapEntry", "ChannelMap", "MappedChannel",
           "parse_channel_map", "read_channel_map", "contract_unit"]

MAP_FILE = "channels.toml"
ROLES = tuple(standard_channel_specs())
REQUIRED_ROLES = ("A1", "A2", "A3", "A4", "A5", "A6")  # both triangles: every seat metric needs them
ENTRY_KEYS = ("name", "pattern", "role", "units", "sensitivity_v_per_g", "offset_v", "x", "y", "z", "axis")
TOP_KEYS = ("version", "channel")

# unit spellings of loggers -> (contract unit, factor to it)
UNIT_ALIASES = {
    "m/s^2": ("m/s^2", 1.0), "m/s²": ("m/s^2", 1.0), "m/s2": ("m/s^2", 1.0), "m/s/s": ("m/s^2", 1.0),
    "m s^-2": ("m/s^2", 1.0), "m*s^-2": ("m/s^2", 1.0), "m·s⁻²": ("m/s^2", 1.0), "mps2": ("m/s^2", 1.0),
    "g": ("g", 1.0), "gn": ("g", 1.0), "g_n": ("g", 1.0), "G": ("g", 1.0),
    "V": ("V", 1.0), "v": ("V", 1.0), "volt": ("V", 1.0), "Volt": ("V", 1.0), "mV": ("V", 1e-3),
    "mm": ("mm", 1.0), "m": ("m", 1.0), "cm": ("mm", 10.0), "in": ("mm", 25.4), "inch": ("mm", 25.4),
}


def contract_unit(units: str) -> tuple[str, float] | None:
    """A logger's unit spelling as (contract unit, factor), or None when it is not one we convert."""
    return UNIT_ALIASES.get(units.strip()) if units else None


@dataclass(frozen=True)
class MapEntry:
    """One ``[[channel]]`` of the map, validated; ``line`` is its header's line in the file."""

    line: int
    role: str
    name: str | None = None
    pattern: str | None = None
    units: str | None = None
    sensitivity_v_per_g: float | None = None
    offset_v: float | None = None
    x: float | None = None
    y: float | None = None
    z: float | None = None
    axis: str | None = None

    def matches(self, channel: RecordedChannel) -> bool:
        if self.name is not None:
            return self.name in channel.names
        return any(fnmatch.fnmatchcase(n, self.pattern) for n in channel.names)

    @property
    def source(self) -> str:
        return f"name {self.name!r}" if self.name is not None else f"pattern {self.pattern!r}"


@dataclass(frozen=True)
class MappedChannel:
    """A recorded channel in its role: the contract ``spec`` (quantity, units, location, axis,
    position, sensitivity/offset) and its values in ``spec['units']`` (the map's factor applied)."""

    role: str
    channel: RecordedChannel
    entry: MapEntry
    spec: dict
    values: object


@dataclass(frozen=True)
class ChannelMap:
    source: str
    sha256: str
    entries: tuple[MapEntry, ...]

    def where(self, entry: MapEntry) -> str:
        return f"{self.source} line {entry.line}"

    def wants(self, channel: RecordedChannel) -> bool:
        """Whether any entry names this channel (the readers load only those)."""
        return any(e.matches(channel) for e in self.entries)

    def resolve(self, recording: Recording) -> dict[str, MappedChannel]:
        """role -> the recording's channel in it, with its contract spec. Raises :class:`InputError`
        naming the recording, the channel and the map line for a channel claimed by two roles, a
        role claimed by two channels, a required role unmatched, or units it cannot convert."""
        src = recording.source
        claimed: dict[str, list[tuple[RecordedChannel, MapEntry]]] = {}
        for ch in recording.channels:
            hits = [e for e in self.entries if e.matches(ch)]
            roles = {e.role for e in hits}
            if len(roles) > 1:
                lines = ", ".join(f"line {e.line} ({e.role})" for e in hits)
                raise InputError(src, f"channel {ch.name}", f"matched by map entries of different roles: {lines} "
                                 f"of {self.source}")
            if hits:
                claimed.setdefault(hits[0].role, []).append((ch, hits[0]))
        for role, found in claimed.items():
            if len(found) > 1:
                names = ", ".join(ch.name for ch, _e in found)
                lines = ", ".join(sorted({str(e.line) for _c, e in found}))
                raise InputError(src, f"role {role}", f"two channels with one role: {names} (map {self.source} "
                                 f"line {lines})")
        missing = [r for r in REQUIRED_ROLES if r not in claimed]
        if missing:
            told = [e for e in self.entries if e.role in missing]
            how = "; ".join(f"{self.where(e)} ({e.role}: {e.source}) matches no channel" for e in told)
            unmapped = [r for r in missing if not any(e.role == r for e in self.entries)]
            if unmapped:
                how = (how + "; " if how else "") + f"the map has no entry for {', '.join(unmapped)}"
            shown = ", ".join(recording.available[:12]) + (" ..." if len(recording.available) > 12 else "")
            raise InputError(src, "channels", f"missing triangle channel(s) {', '.join(missing)}: {how}; the file's "
                             f"channels: {shown or 'none'}")
        std = standard_channel_specs()
        mapped = {}
        for role, [(ch, e)] in sorted(claimed.items(), key=lambda kv: ROLES.index(kv[0])):
            spec = dict(std[role])
            quantity = spec["quantity"]
            given = e.units if e.units is not None else ch.units
            if not given:
                raise InputError(src, f"channel {ch.name}", f"no units: the file gives none and {self.where(e)} sets "
                                 "no 'units'")
            conv = contract_unit(given)
            if conv is None or conv[0] not in UNITS[quantity]:
                whose = self.where(e) if e.units is not None else "the file"
                raise InputError(src, f"channel {ch.name}", f"unit {given!r} (from {whose}) cannot be converted to "
                                 f"{quantity} for role {role} (known: {', '.join(_known(quantity))}); set 'units' in "
                                 f"{self.where(e)}")
            unit, factor = conv
            spec.update(units=unit, sensitivity=None, offset=None)  # None: not the contract's volt defaults
            if unit == "V":
                if e.sensitivity_v_per_g is None:
                    raise InputError(src, f"channel {ch.name}", f"a volt channel needs its sensitivity: set "
                                     f"'sensitivity_v_per_g' in {self.where(e)}")
                spec.update(sensitivity=e.sensitivity_v_per_g, offset=e.offset_v or 0.0)
            for k in ("x", "y", "z", "axis"):
                if getattr(e, k) is not None:
                    spec[k] = getattr(e, k)
            mapped[role] = MappedChannel(role, ch, e, spec, ch.data * factor if factor != 1.0 else ch.data)
        return mapped


def _known(quantity: str) -> list[str]:
    return [a for a, (u, _f) in UNIT_ALIASES.items() if u in UNITS[quantity]]


_HEADER = re.compile(r"^[ \t]*\[\[[ \t]*channel[ \t]*\]\]", re.MULTILINE)


def parse_channel_map(text: str, source: str = MAP_FILE) -> ChannelMap:
    """Validate a channel map's text. Raises :class:`InputError` naming the line and the reason."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(source, "", f"not valid TOML: {err}") from None
    for key in data:
        if key not in TOP_KEYS:
            raise InputError(source, key, f"unknown key '{key}'{did_you_mean(key, TOP_KEYS, 0.5)} (the map is a list "
                             "of [[channel]] tables)")
    if "version" in data and data["version"] != 1:
        raise InputError(source, "version", f"unknown map version {data['version']!r} (this pipeline reads version 1)")
    tables = data.get("channel", [])
    if not isinstance(tables, list) or not tables:
        raise InputError(source, "channel", "no [[channel]] entries: the map says what each recorded channel is")
    lines = [text.count("\n", 0, m.start()) + 1 for m in _HEADER.finditer(text)]
    entries, exact = [], {}
    for k, table in enumerate(tables):
        line = lines[k] if k < len(lines) else 0
        where = f"line {line}" if line else f"[[channel]] {k + 1}"
        entries.append(_entry(table, source, where, line))
        e = entries[-1]
        if e.name is not None:
            if e.name in exact:
                raise InputError(source, where, f"channel name {e.name!r} mapped twice (also line {exact[e.name]})")
            exact[e.name] = line
    return ChannelMap(source, hashlib.sha256(text.encode("utf-8")).hexdigest(), tuple(entries))


def _entry(table: dict, source: str, where: str, line: int) -> MapEntry:
    for key in table:
        if key not in ENTRY_KEYS:
            raise InputError(source, where, f"unknown key '{key}'{did_you_mean(key, ENTRY_KEYS, 0.5) or '; valid keys: ' + ', '.join(ENTRY_KEYS)}")
    if ("name" in table) == ("pattern" in table):
        raise InputError(source, where, "give exactly one of 'name' (the exact channel name) and 'pattern' (a glob)")
    for key in ("name", "pattern", "role", "units", "axis"):
        if key in table and (not isinstance(table[key], str) or not table[key].strip()):
            raise InputError(source, f"{where} {key}", f"expected a non-empty text, got {table[key]!r}")
    role = table.get("role")
    if role is None:
        raise InputError(source, where, "missing 'role' (what the channel is: " + ", ".join(ROLES) + ")")
    if role not in ROLES:
        raise InputError(source, f"{where} role", f"unknown role {role!r}{did_you_mean(role, ROLES, 0.5)} (roles: "
                         f"{', '.join(ROLES)})")
    quantity = standard_channel_specs()[role]["quantity"]
    units = table.get("units")
    if units is not None:
        conv = contract_unit(units)
        if conv is None or conv[0] not in UNITS[quantity]:
            raise InputError(source, f"{where} units", f"unit {units!r} cannot be converted to {quantity} for role "
                             f"{role} (known: {', '.join(_known(quantity))})")
    nums = {}
    for key in ("sensitivity_v_per_g", "offset_v", "x", "y", "z"):
        if key in table:
            v = table[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(source, f"{where} {key}", f"expected a finite number, got {v!r}")
            nums[key] = float(v)
    if nums.get("sensitivity_v_per_g", 1.0) <= 0:
        raise InputError(source, f"{where} sensitivity_v_per_g", f"must be positive, got {nums['sensitivity_v_per_g']}")
    volt = units is not None and contract_unit(units)[0] == "V"
    if not volt and units is not None and ("sensitivity_v_per_g" in nums or "offset_v" in nums):
        raise InputError(source, where, f"'sensitivity_v_per_g' and 'offset_v' are for volt channels, not {units!r}")
    axis = table.get("axis")
    if axis is not None and axis not in AXES:
        raise InputError(source, f"{where} axis", f"unknown axis {axis!r} (x, y or z)")
    return MapEntry(line, role, table.get("name"), table.get("pattern"), units, nums.get("sensitivity_v_per_g"),
                    nums.get("offset_v"), nums.get("x"), nums.get("y"), nums.get("z"), axis)


def read_channel_map(path: str | Path, source: str | None = None) -> ChannelMap:
    """Read and validate ``channels.toml`` (``source``: the name used in messages, default the path)."""
    src = source or str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as err:
        raise InputError(src, "", f"cannot read the channel map: {err.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(src, "", "not UTF-8 text") from None
    return parse_channel_map(text, src)
