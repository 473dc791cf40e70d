"""Dynosoft MX XML exports, format 1.x: safe reader, writer and constructor.

The contract is ``docs/formats/dynosoft-xml.md`` ("Dynosoft MX XML export,
version 1.0"). :func:`parse_export` accepts every file that follows it and
refuses every one that does not with :class:`pipeline.errors.InputError`
naming the file, the element path (``Channels/Channel[@name='A1']/Samples``,
``Acquisition@samples``) and the fault; nothing else escapes for bad input.

Units: the :class:`Channel` keeps the file's ``units`` and, in ``data``, the
values converted to SI (float64): acceleration in m/s^2 (g = 9.80665 m/s^2;
volts via ``(v - offset) / sensitivity`` g, sensitivity in V/g), displacement
in m. Positions are in m, vehicle coordinates (origin at the sprung-mass
centre of gravity, x forward, y left, z up); frequency in Hz, times in s,
actuator amplitude in mm and phase in degrees, exactly as in the file.

Safety: a lab export never has a DOCTYPE, so any markup declaration
(``<!DOCTYPE``, ``<!ENTITY`` ...), XInclude or processing instruction is
refused by a byte scan before parsing (nothing is expanded or fetched), and
the lxml parser itself is configured never to load a DTD, resolve an entity
or use the network. Only ASCII-compatible encodings (UTF-8, the example's,
or e.g. ISO-8859-1) are accepted, so the scan sees what the parser sees.

Decisions where the contract is silent (see the tests for each):

- ``format`` "1.x" is accepted for any x; another major version is refused.
- ``Acquisition@samples`` must be ``duration * sample_rate`` within one sample.
- ``Wave@frequency`` is required (> 0) for every wave type; ``duration`` > 0,
  ``0 <= ramp`` and ``2 * ramp <= duration``.
- ``Actuators`` must list each of FL, FR, RL, RR exactly once; amplitude >= 0.
- ``Occupant`` is optional; when present it has ``id`` or ``ballast_kg`` (> 0),
  not both ("a ballast mass on the seat instead of a person").
- ``sensitivity`` (> 0, V/g) is required for ``units="V"`` and, like
  ``offset`` (default 0) and ``sensitivity_units`` (only ``V/g``), refused on
  other units. ``corner`` is required for pad channels, optional elsewhere.
- ``Channel@id`` values must be unique, like names. ``Test@started`` and
  ``@exported`` must be ISO 8601. Unknown elements and attributes are ignored
  (a 1.x minor version may add some); a required element may occur once only.
- Base64 payloads may be wrapped with XML white space. Text samples are
  ASCII decimal numbers (``1``, ``-0.5``, ``.5``, ``2.5e-3``) separated by
  XML white space; ``nan``/``inf`` tokens and overflow are "NaN or infinite".
- Clipping: ``|v - offset| >= range * (1 - 1e-6)`` for V channels (default
  range 10 g * sensitivity, 4.0 V for the SD 2210), ``|v| >= range * (1 -
  1e-6)`` otherwise when ``Channel@range`` is given; the relative tolerance
  keeps a sample written at the limit as float32 counted.
"""

from __future__ import annotations

import base64
import binascii
import codecs
import math
import os
import re
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from lxml import etree

from pipeline.errors import InputError
from pipeline.tables import atomic_write_bytes

__all__ = [
    "FORMAT_MAJOR", "G", "MODES", "WAVE_TYPES", "CORNERS", "LOCATIONS", "AXES", "UNITS",
    "ENCODINGS", "Actuator", "Channel", "Export", "parse_export", "read_export",
    "write_export", "make_export", "standard_channel_specs", "to_si",
]

FORMAT_MAJOR = 1
G = 9.80665  # m/s^2 per g (contract: "g = 9.80665 m/s^2")
MODES = ("heave", "pitch", "roll", "warp", "pitch-roll")
WAVE_TYPES = ("sine", "swept-sine", "track")
CORNERS = ("FL", "FR", "RL", "RR")
LOCATIONS = ("pad", "floor", "seat_base", "seat_surface", "seat_back", "body")
AXES = ("x", "y", "z")
UNITS = {"acceleration": ("m/s^2", "g", "V"), "displacement": ("mm", "m")}  # per quantity
ENCODINGS = ("base64-float32-le", "text")
SD2210_RANGE_G = 10.0  # SD 2210 saturates at +-10 g (contract)
CLIP_RTOL = 1e-6
_SI_UNIT = {"acceleration": "m/s^2", "displacement": "m"}
_SCALE = {"m/s^2": 1.0, "g": G, "mm": 1e-3, "m": 1.0}  # SI per file unit (V: see Channel)
_PITCH_ROLL = {"FL": 45.0, "FR": 315.0, "RL": 135.0, "RR": 225.0}  # pitch and roll in quadrature
_PHASES = {  # default actuator phases per mode, for make_export (contract: Actuator@phase_deg)
    "heave": dict.fromkeys(CORNERS, 0.0),
    "pitch": {"FL": 0.0, "FR": 0.0, "RL": 180.0, "RR": 180.0},
    "roll": {"FL": 0.0, "FR": 180.0, "RL": 0.0, "RR": 180.0},
    "warp": {"FL": 0.0, "FR": 180.0, "RL": 180.0, "RR": 0.0},
    "pitch-roll": _PITCH_ROLL,
}


@dataclass(frozen=True)
class Actuator:
    """One rig corner's command: displacement amplitude in mm, phase in degrees."""

    corner: str
    amplitude_mm: float
    phase_deg: float


@dataclass(frozen=True, eq=False)
class Channel:
    """One channel: metadata as in the file, ``data`` in SI (m/s^2 or m), float64.

    ``range`` is the saturation limit in the file's ``units`` (about ``offset_v``
    for V channels); ``clipped_samples`` counts samples at or beyond it.
    Compared by identity (it holds an array); ``data`` is read-only.
    """

    id: int
    name: str
    quantity: str
    units: str
    si_unit: str
    location: str
    axis: str
    x: float
    y: float
    z: float
    corner: str | None
    sensitivity_v_per_g: float | None
    offset_v: float | None
    range: float | None
    clipped_samples: int
    data: np.ndarray = field(repr=False)

    def file_values(self) -> np.ndarray:
        """``data`` converted back to the file's ``units`` (V, g, mm, ...)."""
        return _from_si(self.data, self.units, self.sensitivity_v_per_g, self.offset_v)


@dataclass(frozen=True, eq=False)
class Export:
    """One run's export (contract: ``DynosoftExport``); times in s, rates in Hz."""

    source: str
    format: str
    application: str | None
    exported: str | None
    test_id: str
    started: str
    mode: str
    wave_type: str
    frequency_hz: float
    duration_s: float
    ramp_s: float
    actuators: tuple[Actuator, ...]
    occupant_id: str | None
    ballast_kg: float | None
    sample_rate_hz: float
    n_samples: int
    channels: tuple[Channel, ...]

    def channel(self, name: str) -> Channel:
        """The channel called ``name`` (KeyError if absent: a programming error)."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise KeyError(f"{self.source}: no channel {name!r}")

    @property
    def clipped(self) -> int:
        """Total clipped samples over all channels (the run is read, and flagged)."""
        return sum(ch.clipped_samples for ch in self.channels)


# --------------------------------------------------------------------- values

_NUM_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INT_RE = re.compile(r"[+-]?[0-9]{1,18}")
_XML_WS = " \t\r\n"
_TEXT_CHARS = b"0123456789+-.eE \t\r\n"
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _clip(s: str, n: int = 24) -> str:
    return repr(s if len(s) <= n else s[:n] + "...")


def _num(value: Any, src: str, loc: str) -> float:
    """A finite float from an attribute string (ASCII decimal) or a number."""
    if isinstance(value, str):
        s = value.strip(_XML_WS)
        if not _NUM_RE.fullmatch(s):
            raise InputError(src, loc, f"not a number: {_clip(value)}")
        value = float(s)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(src, loc, f"not a number: {_clip(str(value))}") from None
    if not math.isfinite(x):
        raise InputError(src, loc, f"not a finite number: {_clip(str(value))}")
    return x


def _int(value: Any, src: str, loc: str) -> int:
    if isinstance(value, str):
        s = value.strip(_XML_WS)
        if not _INT_RE.fullmatch(s):
            raise InputError(src, loc, f"not an integer: {_clip(value)}")
        return int(s)
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    raise InputError(src, loc, f"not an integer: {_clip(str(value))}")


def _choice(value: Any, options: Sequence[str], src: str, loc: str, what: str) -> str:
    if value not in options:
        raise InputError(src, loc, f"unknown {what} {_clip(str(value))} (expected one of {', '.join(options)})")
    return value


def _iso(value: Any, src: str, loc: str) -> str:
    try:
        datetime.fromisoformat(value)
    except (TypeError, ValueError):
        raise InputError(src, loc, f"not an ISO 8601 date-time: {_clip(str(value))}") from None
    return value


def to_si(raw: np.ndarray, units: str, sens: float | None, offset: float | None) -> np.ndarray:
    """Values in a contract unit (``UNITS``) to SI: m/s^2 (g = 9.80665 m/s^2; volts as ``(v - offset) *
    g / sensitivity``, sensitivity in V/g) or m (contract, "Units")."""
    if units == "V":
        return (raw - (offset or 0.0)) * (G / sens)
    return raw * _SCALE[units]


def _from_si(si: np.ndarray, units: str, sens: float | None, offset: float | None) -> np.ndarray:
    if units == "V":
        return si * (sens / G) + (offset or 0.0)
    return si / _SCALE[units]


def _chan_loc(i: int, name: str | None) -> str:
    if not name:
        return f"Channels/Channel[{i}]"
    name = name if len(name) <= 60 else name[:60] + "..."
    q = "'" if "'" not in name else '"'
    return f"Channels/Channel[@name={q}{name}{q}]"


# ------------------------------------------------------------------- builders

def _channel(src: str, loc: str, *, id: Any, name: Any, quantity: Any, units: Any,
             location: Any, axis: Any, x: Any, y: Any, z: Any, corner: Any = None,
             sensitivity: Any = None, offset: Any = None, sensitivity_units: Any = None,
             range: Any = None, raw: np.ndarray | None = None,
             si: np.ndarray | None = None) -> Channel:
    """Validate one channel's metadata and values (``raw`` in file units or ``si``)."""
    cid = _int(id, src, f"{loc}@id")
    if cid < 0:
        raise InputError(src, f"{loc}@id", f"negative channel id {cid}")
    if not isinstance(name, str) or not name.strip():
        raise InputError(src, f"{loc}@name", "empty channel name")
    quantity = _choice(quantity, tuple(UNITS), src, f"{loc}@quantity", "quantity")
    all_units = tuple(u for us in UNITS.values() for u in us)
    units = _choice(units, all_units, src, f"{loc}@units", "unit")
    if units not in UNITS[quantity]:
        raise InputError(src, f"{loc}@units", f"unit {units!r} is not valid for {quantity} "
                         f"(expected one of {', '.join(UNITS[quantity])})")
    location = _choice(location, LOCATIONS, src, f"{loc}@location", "location")
    axis = _choice(axis, AXES, src, f"{loc}@axis", "axis")
    pos = [_num(v, src, f"{loc}@{k}") for k, v in (("x", x), ("y", y), ("z", z))]
    if corner is not None:
        corner = _choice(corner, CORNERS, src, f"{loc}@corner", "corner")
    elif location == "pad":
        raise InputError(src, f"{loc}@corner", "missing required attribute 'corner' for a pad channel")
    if units == "V":
        if sensitivity is None:
            raise InputError(src, f"{loc}@sensitivity", "missing required attribute 'sensitivity' for a V channel")
        sens = _num(sensitivity, src, f"{loc}@sensitivity")
        if sens <= 0:
            raise InputError(src, f"{loc}@sensitivity", f"sensitivity must be positive, got {sens}")
        if sensitivity_units is not None and sensitivity_units != "V/g":
            raise InputError(src, f"{loc}@sensitivity_units",
                             f"unknown sensitivity unit {_clip(str(sensitivity_units))} (expected V/g)")
        off = 0.0 if offset is None else _num(offset, src, f"{loc}@offset")
    else:
        for k, v in (("sensitivity", sensitivity), ("offset", offset), ("sensitivity_units", sensitivity_units)):
            if v is not None:
                raise InputError(src, f"{loc}@{k}", f"attribute '{k}' is only allowed for units='V', not {units!r}")
        sens = off = None
    if range is not None:
        rng = _num(range, src, f"{loc}@range")
        if rng <= 0:
            raise InputError(src, f"{loc}@range", f"range must be positive, got {rng}")
    else:
        rng = SD2210_RANGE_G * sens if units == "V" else None
    sloc = f"{loc}/Samples"
    if raw is None:
        si = np.asarray(si, dtype=np.float64)
        if si.ndim != 1:
            raise InputError(src, sloc, f"samples must be one-dimensional, got shape {si.shape}")
        _finite(si, src, sloc)
        raw = _from_si(si, units, sens, off)
        data = si.copy()
    else:
        data = to_si(raw, units, sens, off)
    _finite(raw, src, sloc)
    _finite(data, src, sloc)
    if rng is None:
        clipped = 0
    else:
        dev = np.abs(raw - off) if units == "V" else np.abs(raw)
        clipped = int(np.count_nonzero(dev >= rng * (1 - CLIP_RTOL)))
    data.setflags(write=False)
    return Channel(cid, name, quantity, units, _SI_UNIT[quantity], location, axis, *pos, corner,
                   sens, off, rng, clipped, data)


def _finite(a: np.ndarray, src: str, loc: str) -> None:
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError(src, loc, f"NaN or infinite sample at index {bad[0]} ({bad.size} in all)")


def _export(src: str, *, format: Any, application: Any, exported: Any, test_id: Any,
            started: Any, mode: Any, wave_type: Any, frequency_hz: Any, duration_s: Any,
            ramp_s: Any, actuators: Sequence[Actuator], occupant_id: Any, ballast_kg: Any,
            sample_rate_hz: Any, n_samples: Any, channels: Sequence[Channel],
            _occupant: bool | None = None) -> Export:
    """Validate the run-level fields (contract, "Elements and attributes") and assemble."""
    fmt = str(format)
    m = re.fullmatch(r"([0-9]{1,6})(?:\.[0-9]{1,6})*", fmt.strip(_XML_WS))
    if not m:
        raise InputError(src, "DynosoftExport@format", f"not a format version: {_clip(fmt)}")
    if int(m.group(1)) != FORMAT_MAJOR:
        raise InputError(src, "DynosoftExport@format",
                         f"unsupported format version {fmt!r} (major version {FORMAT_MAJOR} only)")
    if exported is not None:
        _iso(exported, src, "DynosoftExport@exported")
    if not isinstance(test_id, str) or not test_id.strip():
        raise InputError(src, "Test@id", "empty test id")
    _iso(started, src, "Test@started")
    mode = _choice(mode, MODES, src, "Test/Motion@mode", "mode")
    wave_type = _choice(wave_type, WAVE_TYPES, src, "Test/Wave@type", "wave type")
    f = _num(frequency_hz, src, "Test/Wave@frequency")
    if f <= 0:
        raise InputError(src, "Test/Wave@frequency", f"frequency must be positive, got {f}")
    dur = _num(duration_s, src, "Test/Wave@duration")
    if dur <= 0:
        raise InputError(src, "Test/Wave@duration", f"duration must be positive, got {dur}")
    ramp = _num(ramp_s, src, "Test/Wave@ramp")
    if ramp < 0:
        raise InputError(src, "Test/Wave@ramp", f"ramp must not be negative, got {ramp}")
    if 2 * ramp > dur:
        raise InputError(src, "Test/Wave@ramp", f"ramp {ramp} s twice exceeds the duration {dur} s: no steady part")
    acts, seen = [], {}
    for i, a in enumerate(actuators, 1):
        aloc = f"Test/Actuators/Actuator[{i}]"
        c = _choice(a.corner, CORNERS, src, f"{aloc}@corner", "corner")
        if c in seen:
            raise InputError(src, f"{aloc}@corner", f"duplicate actuator corner {c!r} (also Actuator[{seen[c]}])")
        seen[c] = i
        amp = _num(a.amplitude_mm, src, f"{aloc}@amplitude_mm")
        if amp < 0:
            raise InputError(src, f"{aloc}@amplitude_mm", f"amplitude must not be negative, got {amp}")
        acts.append(Actuator(c, amp, _num(a.phase_deg, src, f"{aloc}@phase_deg")))
    missing = [c for c in CORNERS if c not in seen]
    if missing:
        raise InputError(src, "Test/Actuators", f"missing actuator for corner(s) {', '.join(missing)}")
    if occupant_id is not None and ballast_kg is not None:
        raise InputError(src, "Test/Occupant", "both a participant id and a ballast mass (ballast is instead of a person)")
    if occupant_id is not None and (not isinstance(occupant_id, str) or not occupant_id.strip()):
        raise InputError(src, "Test/Occupant@id", "empty occupant id")
    if ballast_kg is not None:
        ballast_kg = _num(ballast_kg, src, "Test/Occupant@ballast_kg")
        if ballast_kg <= 0:
            raise InputError(src, "Test/Occupant@ballast_kg", f"ballast mass must be positive, got {ballast_kg}")
    elif _occupant and occupant_id is None:
        raise InputError(src, "Test/Occupant", "missing attribute 'id' or 'ballast_kg'")
    rate = _num(sample_rate_hz, src, "Acquisition@sample_rate")
    if rate <= 0:
        raise InputError(src, "Acquisition@sample_rate", f"sample rate must be positive, got {rate}")
    n = _int(n_samples, src, "Acquisition@samples")
    if n < 1:
        raise InputError(src, "Acquisition@samples", f"sample count must be at least 1, got {n}")
    expected = dur * rate
    if not math.isfinite(expected) or abs(n - expected) > 1.0 + 1e-9:
        raise InputError(src, "Acquisition@samples", f"{n} samples disagree with duration {dur} s "
                         f"at {rate} samples/s ({expected:.6g} expected, within one sample)")
    if not channels:
        raise InputError(src, "Channels", "no channels")
    names: dict[str, int] = {}
    ids: dict[int, int] = {}
    for i, ch in enumerate(channels, 1):
        loc = _chan_loc(i, ch.name)
        if ch.name in names:
            raise InputError(src, f"Channels/Channel[{i}]@name",
                             f"duplicate channel name {ch.name!r} (also Channel[{names[ch.name]}])")
        names[ch.name] = i
        if ch.id in ids:
            raise InputError(src, f"{loc}@id", f"duplicate channel id {ch.id} (also Channel[{ids[ch.id]}])")
        ids[ch.id] = i
        if len(ch.data) != n:
            raise InputError(src, f"{loc}/Samples",
                             f"sample count {len(ch.data)} differs from Acquisition@samples {n}")
    return Export(src, fmt, application, exported, test_id, started, mode, wave_type, f, dur, ramp,
                  tuple(acts), occupant_id, ballast_kg, rate, n, tuple(channels))


# --------------------------------------------------------------------- reader

_NL = b"\n"
_XINCLUDE = "http://www.w3.org/2001/XInclude"
_MARKUP_DECL = re.compile(rb"<!(?!--|\[CDATA\[)")
_ENC_DECL = re.compile(rb"\A[ \t\r\n]*<\?xml[^>]*?encoding[ \t\r\n]*=[ \t\r\n]*[\"']([^\"']{0,64})[\"']")
_ASCII_PROBE = "<!DOCTYPE ENTITY SYSTEM &%;>\"'?/=abcxyz0123456789 \t\r\n"


def _line(data: bytes, pos: int) -> str:
    return f"line {data.count(_NL, 0, pos) + 1}"


def _prescan(data: bytes, src: str) -> None:
    """Refuse, without parsing, what a lab export never holds: DTDs, entities, XInclude."""
    if not data.strip(b" \t\r\n\xef\xbb\xbf"):
        raise InputError(src, "", "empty file")
    body = data[3:] if data.startswith(b"\xef\xbb\xbf") else data
    if b"\x00" in data or not body.lstrip(b" \t\r\n").startswith(b"<"):
        raise InputError(src, "", "not an XML document in UTF-8 or another ASCII-compatible encoding")
    m = _MARKUP_DECL.search(data)
    if m:
        what = data[m.start():m.start() + 10].decode("ascii", "replace")
        raise InputError(src, _line(data, m.start()),
                         f"DOCTYPE, entity or other markup declaration refused ({what!r}...): "
                         "an export never has one and expanding it is unsafe")
    m = _ENC_DECL.match(body)
    if m:
        enc = m.group(1).decode("ascii", "replace")
        try:
            ok = codecs.lookup(enc) and _ASCII_PROBE.encode(enc) == _ASCII_PROBE.encode("ascii")
        except (LookupError, UnicodeError, ValueError, TypeError):
            ok = False
        if not ok:
            raise InputError(src, "XML declaration", f"unsupported encoding {enc!r} (UTF-8 or an ASCII-compatible one)")
    if _XINCLUDE.encode() in data:
        raise InputError(src, "", "external reference (XInclude) refused")


def _parser() -> etree.XMLParser:
    # One per call: lxml parsers must not be shared between threads.
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_blank_text=False)


def _parse_tree(data: bytes, src: str) -> etree._Element:
    _prescan(data, src)
    try:
        root = etree.fromstring(data, _parser())
    except etree.XMLSyntaxError as e:
        msg = str(getattr(e, "msg", "") or e)[:200]
        raise InputError(src, f"line {e.lineno}" if e.lineno else "",
                         f"not well-formed XML (or the file is cut short): {msg}") from None
    except (etree.LxmlError, ValueError) as e:
        raise InputError(src, "", f"not well-formed XML: {str(e)[:200]}") from None
    if root is None:
        raise InputError(src, "", "not well-formed XML: no root element")
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None or info.system_url:
        raise InputError(src, "DOCTYPE", "DOCTYPE refused")
    siblings = [*root.itersiblings(preceding=True), *root.itersiblings()]  # comments, PIs
    for node in [*siblings, *root.iter(etree.PI, etree.Entity, f"{{{_XINCLUDE}}}*")]:
        where = f"line {node.sourceline}"
        if isinstance(node, etree._Entity):
            raise InputError(src, where, "entity reference refused")
        if isinstance(node, etree._ProcessingInstruction):
            raise InputError(src, where, f"processing instruction <?{node.target} ...?> refused "
                             "(a possible external reference)")
        if isinstance(node.tag, str) and node.tag.startswith(f"{{{_XINCLUDE}}}"):
            raise InputError(src, where, "external reference (XInclude) refused")
    return root


class _Tree:
    """Element and attribute access that names the path of what is missing."""

    def __init__(self, src: str):
        self.src = src

    def one(self, parent: etree._Element, tag: str, ploc: str, required: bool = True):
        found = parent.findall(tag)
        loc = f"{ploc}/{tag}" if ploc else tag
        if len(found) > 1:
            raise InputError(self.src, loc, f"more than one <{tag}> element")
        if not found:
            if required:
                raise InputError(self.src, loc, f"missing required element <{tag}>")
            return None
        return found[0]

    def attr(self, el: etree._Element, name: str, loc: str) -> str:
        v = el.get(name)
        if v is None:
            raise InputError(self.src, f"{loc}@{name}", f"missing required attribute '{name}'")
        return v


def _samples(t: _Tree, ch: etree._Element, loc: str) -> np.ndarray:
    """Decode one ``Samples`` element to float64 values in the file's units."""
    src, sloc = t.src, f"{loc}/Samples"
    el = t.one(ch, "Samples", loc)
    enc = _choice(t.attr(el, "encoding", sloc), ENCODINGS, src, f"{sloc}@encoding", "encoding")
    if len(el):
        raise InputError(src, sloc, "unexpected element, comment or processing instruction inside <Samples>")
    text = el.text or ""
    if enc == "base64-float32-le":
        try:
            packed = base64.b64decode(text.translate(_WS_DELETE), validate=True)
        except (binascii.Error, ValueError):
            raise InputError(src, sloc, "invalid base64 payload") from None
        if len(packed) % 4:
            raise InputError(src, sloc, f"base64 payload is {len(packed)} bytes: "
                             "not a whole number of float32 values (4 bytes each)")
        raw = np.frombuffer(packed, "<f4").astype(np.float64)
    else:
        try:
            ok = not text.encode("ascii").translate(None, _TEXT_CHARS)
        except UnicodeEncodeError:
            ok = False
        tokens = text.split()
        raw = None
        if ok:
            try:
                raw = np.array(tokens, dtype=np.float64)
            except ValueError:
                pass
        if raw is None:
            for i, tok in enumerate(tokens):
                if not _NUM_RE.fullmatch(tok) or not tok.isascii():
                    if _NONFINITE.fullmatch(tok):
                        raise InputError(src, sloc, f"NaN or infinite sample {_clip(tok)} at index {i}")
                    raise InputError(src, sloc, f"non-numeric sample {_clip(tok)} at index {i}")
            raise InputError(src, sloc, "non-numeric samples (white space other than space, tab, CR, LF)")
    _finite(raw, src, sloc)
    return raw


_WS_DELETE = str.maketrans("", "", _XML_WS)
_CHANNEL_ATTRS = ("quantity", "units", "location", "axis", "x", "y", "z")
_CHANNEL_OPTIONAL = ("corner", "sensitivity", "offset", "sensitivity_units", "range")


def parse_export(data: bytes, source: str = "<bytes>") -> Export:
    """Parse one Dynosoft MX XML export (contract ``dynosoft-xml.md``) from bytes.

    Returns an :class:`Export` with channel data in SI; raises
    :class:`InputError` (``source``, element path, reason) for any file that does
    not follow the contract.
    """
    src = str(source)
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"parse_export needs bytes, got {type(data).__name__}")
    data = bytes(data)
    root = _parse_tree(data, src)
    if root.tag != "DynosoftExport":
        raise InputError(src, str(root.tag)[:60], "wrong root element (expected <DynosoftExport>)")
    t = _Tree(src)
    fmt = t.attr(root, "format", "DynosoftExport")
    test = t.one(root, "Test", "")
    motion, wave = t.one(test, "Motion", "Test"), t.one(test, "Wave", "Test")
    acts_el, occ = t.one(test, "Actuators", "Test"), t.one(test, "Occupant", "Test", required=False)
    acq, chans_el = t.one(root, "Acquisition", ""), t.one(root, "Channels", "")
    actuators = []
    for i, a in enumerate(acts_el.findall("Actuator"), 1):
        aloc = f"Test/Actuators/Actuator[{i}]"
        actuators.append(Actuator(t.attr(a, "corner", aloc),
                                  _num(t.attr(a, "amplitude_mm", aloc), src, f"{aloc}@amplitude_mm"),
                                  _num(t.attr(a, "phase_deg", aloc), src, f"{aloc}@phase_deg")))
    channels = []
    for i, ch in enumerate(chans_el.findall("Channel"), 1):
        loc = _chan_loc(i, ch.get("name"))
        attrs: dict[str, Any] = {k: t.attr(ch, k, loc) for k in ("id", "name") + _CHANNEL_ATTRS}
        attrs.update({k: ch.get(k) for k in _CHANNEL_OPTIONAL})
        raw = _samples(t, ch, loc)
        channels.append(_channel(src, loc, raw=raw, **attrs))
    return _export(
        src, format=fmt, application=root.get("application"), exported=root.get("exported"),
        test_id=t.attr(test, "id", "Test"), started=t.attr(test, "started", "Test"),
        mode=t.attr(motion, "mode", "Test/Motion"), wave_type=t.attr(wave, "type", "Test/Wave"),
        frequency_hz=t.attr(wave, "frequency", "Test/Wave"), duration_s=t.attr(wave, "duration", "Test/Wave"),
        ramp_s=t.attr(wave, "ramp", "Test/Wave"), actuators=actuators,
        occupant_id=None if occ is None else occ.get("id"),
        ballast_kg=None if occ is None else occ.get("ballast_kg"), _occupant=occ is not None,
        sample_rate_hz=t.attr(acq, "sample_rate", "Acquisition"), n_samples=t.attr(acq, "samples", "Acquisition"),
        channels=channels)


def read_export(path: str | os.PathLike) -> Export:
    """Read and parse one export file; unreadable files are an :class:`InputError` too."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise InputError(str(path), "", f"cannot read file: {e.strerror or e}") from None
    return parse_export(data, source=str(path))


# --------------------------------------------------------------------- writer

def _fmt(v: float) -> str:
    s = repr(float(v))
    return s[:-2] if s.endswith(".0") else s


def _revalidate(e: Export) -> Export:
    chans = [_channel(e.source, _chan_loc(i, c.name), id=c.id, name=c.name, quantity=c.quantity,
                      units=c.units, location=c.location, axis=c.axis, x=c.x, y=c.y, z=c.z,
                      corner=c.corner, sensitivity=c.sensitivity_v_per_g,
                      offset=c.offset_v if c.units == "V" else None, range=c.range, si=c.data)
             for i, c in enumerate(e.channels, 1)]
    return _export(e.source, format=e.format, application=e.application, exported=e.exported,
                   test_id=e.test_id, started=e.started, mode=e.mode, wave_type=e.wave_type,
                   frequency_hz=e.frequency_hz, duration_s=e.duration_s, ramp_s=e.ramp_s,
                   actuators=e.actuators, occupant_id=e.occupant_id, ballast_kg=e.ballast_kg,
                   sample_rate_hz=e.sample_rate_hz, n_samples=e.n_samples, channels=chans)


def write_export(export: Export, path: str | os.PathLike | None = None,
                 encoding: str | Mapping[str, str] = "base64-float32-le") -> bytes:
    """Serialise ``export`` as contract-conforming XML and return the bytes.

    Values are written in each channel's own ``units`` (V via sensitivity and
    offset, g, mm, ...): ``base64-float32-le`` (float32, so reading back agrees
    to float32 rounding) or ``text`` (shortest round-trip decimal of the
    float64 value). ``encoding`` may map channel names to encodings (others
    get base64). The export is re-validated first (:class:`InputError`). With
    ``path``, the file is written atomically (temporary file + ``os.replace``).
    """
    e = _revalidate(export)
    enc_of = (lambda n: encoding.get(n, ENCODINGS[0])) if isinstance(encoding, Mapping) else (lambda n: encoding)
    root = etree.Element("DynosoftExport", format=e.format)
    for k, v in (("application", e.application), ("exported", e.exported)):
        if v is not None:
            root.set(k, v)
    test = etree.SubElement(root, "Test", id=e.test_id, started=e.started)
    etree.SubElement(test, "Motion", mode=e.mode)
    etree.SubElement(test, "Wave", type=e.wave_type, frequency=_fmt(e.frequency_hz),
                     duration=_fmt(e.duration_s), ramp=_fmt(e.ramp_s))
    acts = etree.SubElement(test, "Actuators")
    for a in e.actuators:
        etree.SubElement(acts, "Actuator", corner=a.corner, amplitude_mm=_fmt(a.amplitude_mm),
                         phase_deg=_fmt(a.phase_deg))
    if e.occupant_id is not None:
        etree.SubElement(test, "Occupant", id=e.occupant_id)
    elif e.ballast_kg is not None:
        etree.SubElement(test, "Occupant", ballast_kg=_fmt(e.ballast_kg))
    etree.SubElement(root, "Acquisition", sample_rate=_fmt(e.sample_rate_hz), samples=str(e.n_samples))
    chans = etree.SubElement(root, "Channels")
    for i, c in enumerate(e.channels, 1):
        el = etree.SubElement(chans, "Channel", id=str(c.id), name=c.name, quantity=c.quantity,
                              units=c.units, location=c.location, axis=c.axis,
                              x=_fmt(c.x), y=_fmt(c.y), z=_fmt(c.z))
        if c.corner is not None:
            el.set("corner", c.corner)
        if c.units == "V":
            el.set("sensitivity", _fmt(c.sensitivity_v_per_g))
            el.set("sensitivity_units", "V/g")
            el.set("offset", _fmt(c.offset_v or 0.0))
            if c.range != SD2210_RANGE_G * c.sensitivity_v_per_g:
                el.set("range", _fmt(c.range))
        elif c.range is not None:
            el.set("range", _fmt(c.range))
        raw = c.file_values()
        enc = _choice(enc_of(c.name), ENCODINGS, e.source, f"{_chan_loc(i, c.name)}/Samples@encoding", "encoding")
        if enc == "text":
            text = " ".join(map(repr, raw.tolist()))
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                f32 = raw.astype("<f4")
            _finite(f32, e.source, f"{_chan_loc(i, c.name)}/Samples")  # float32 overflow
            text = base64.b64encode(f32.tobytes()).decode("ascii")
        etree.SubElement(el, "Samples", encoding=enc).text = text
    out = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    if path is not None:
        atomic_write_bytes(path, out)
    return out



# ---------------------------------------------------------------- constructor

def standard_channel_specs() -> dict[str, dict[str, Any]]:
    """The study's 14 channels (contract, "The channels of this study"), fresh dicts.

    Pads: x = +0.871 m front, -1.596 m rear; y = +-0.7275 m front, +-0.7325 m
    rear (half the tracks 1.455 and 1.465 m), z = 0, as in the example file.
    PAD_ACC in g, PAD_DISP in mm. A1-A3 (seat_base, z = 0.18 m) and A4-A6
    (seat_surface, z = 0.30 m): SD 2210 in V, 0.4 V/g, offset 0, vertical, in
    the same triangle A1 (0.05, -0.25), A2 (-0.25, -0.25), A3 (-0.10, -0.61)
    whose centroid is the driver's seat reference point (-0.10, -0.37) of
    ``study.md`` (so the fitted plane is interpolated there, not extrapolated).
    """
    specs: dict[str, dict[str, Any]] = {}
    pads = {"FL": (0.871, 0.7275), "FR": (0.871, -0.7275), "RL": (-1.596, 0.7325), "RR": (-1.596, -0.7325)}
    for kind, quantity, units in (("ACC", "acceleration", "g"), ("DISP", "displacement", "mm")):
        for c, (x, y) in pads.items():
            specs[f"{c}_PAD_{kind}"] = dict(quantity=quantity, units=units, location="pad", axis="z",
                                            x=x, y=y, z=0.0, corner=c)
    tri = ((0.05, -0.25), (-0.25, -0.25), (-0.10, -0.61))
    for k, (location, z) in enumerate((("seat_base", 0.18), ("seat_surface", 0.30))):
        for j, (x, y) in enumerate(tri):
            specs[f"A{3 * k + j + 1}"] = dict(quantity="acceleration", units="V", location=location,
                                              axis="z", x=x, y=y, z=z, sensitivity=0.4, offset=0.0)
    for i, s in enumerate(specs.values(), 1):
        s["id"] = i
    return specs


def make_export(test_id: str, mode: str = "heave", frequency_hz: float = 5.0,
                duration_s: float = 17.0, ramp_s: float = 2.0,
                channels: Mapping[str, Any] | None = None, *, occupant_id: str | None = None,
                ballast_kg: float | None = None, actuators: Any = None, amplitude_mm: float = 1.0,
                wave_type: str = "sine", sample_rate_hz: float = 200.0, n_samples: int | None = None,
                started: str = "2011-05-17T14:02:51", exported: str | None = None,
                application: str | None = "Dynosoft MX", format: str = "1.0",
                source: str = "<make_export>") -> Export:
    """Build a validated :class:`Export` from SI arrays (m/s^2, m), for simulators and tests.

    ``channels`` maps a name to an SI array, or to ``(spec, array)`` where
    ``spec`` overrides (or, for a name not in :func:`standard_channel_specs`,
    gives) the channel attributes (``quantity``, ``units``, ``location``,
    ``axis``, ``x``, ``y``, ``z``, optional ``corner``, ``sensitivity``,
    ``offset``, ``range``, ``id``). ``None``: the 14 standard channels, zeros.
    ``actuators``: a sequence of :class:`Actuator`, a mapping corner ->
    ``(amplitude_mm, phase_deg)``, or ``None`` for ``amplitude_mm`` at every
    corner with the mode's phases (heave in phase; pitch front/rear, roll
    left/right, warp diagonals in anti-phase; pitch-roll: pitch and roll in
    quadrature, FL 45, FR 315, RL 135, RR 225 deg, an assumption). ``n_samples``
    defaults to the arrays' length, else ``round(duration * rate)``. Raises
    :class:`InputError` (source ``source``) for anything the contract refuses.
    """
    std = standard_channel_specs()
    if n_samples is None:
        lengths = [len(v[1] if isinstance(v, tuple) else v) for v in (channels or {}).values()]
        n_samples = lengths[0] if lengths else int(round(float(duration_s) * float(sample_rate_hz)))
    if channels is None:
        channels = {name: np.zeros(n_samples) for name in std}
    if actuators is None:
        phases = _PHASES.get(mode, _PHASES["heave"])
        actuators = [Actuator(c, amplitude_mm, phases[c]) for c in CORNERS]
    elif isinstance(actuators, Mapping):
        actuators = [Actuator(c, *ap) for c, ap in actuators.items()]
    specs = {n: ({**std.get(n, {}), **v[0]} if isinstance(v, tuple) else dict(std.get(n, {})))
             for n, v in channels.items()}
    next_id = max([s["id"] for s in specs.values() if isinstance(s.get("id"), int)] or [0]) + 1
    chans = []
    for i, (name, value) in enumerate(channels.items(), 1):
        si, full = value[1] if isinstance(value, tuple) else value, specs[name]
        if "id" not in full:
            full["id"], next_id = next_id, next_id + 1
        loc = _chan_loc(i, name)
        for k in ("id",) + _CHANNEL_ATTRS:
            if k not in full:
                raise InputError(source, f"{loc}@{k}", f"missing required attribute '{k}'")
        unknown = set(full) - {"id", *_CHANNEL_ATTRS, *_CHANNEL_OPTIONAL}
        if unknown:
            raise TypeError(f"unknown channel spec key(s) {sorted(unknown)} for {name!r}")
        chans.append(_channel(source, loc, name=name, si=si, **full))
    return _export(source, format=format, application=application, exported=exported,
                   test_id=test_id, started=started, mode=mode, wave_type=wave_type,
                   frequency_hz=frequency_hz, duration_s=duration_s, ramp_s=ramp_s,
                   actuators=actuators, occupant_id=occupant_id, ballast_kg=ballast_kg,
                   sample_rate_hz=sample_rate_hz, n_samples=n_samples, channels=chans)
