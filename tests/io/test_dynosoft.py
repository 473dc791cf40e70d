"""Tests of pipeline/io/dynosoft.py against the contract docs/formats/dynosoft-xml.md."""

from __future__ import annotations

import base64
import socket
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from pipeline.errors import InputError
from pipeline.io import dynosoft as ds
from pipeline.io.dynosoft import G, make_export, parse_export, read_export, standard_channel_specs, write_export

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "formats" / "examples" / "short-heave-5Hz.xml"
EX_BYTES = EXAMPLE.read_bytes()
SRC = "case-file.xml"
TEXT_CH, B64_CH = "FL_PAD_ACC", "A1"


def chan(name: str) -> str:
    return f"Channels/Channel[@name='{name}']"


def b64(values, dtype="<f4") -> str:
    return base64.b64encode(np.asarray(values, dtype=dtype).tobytes()).decode()


def refused(data: bytes, where: str, keyword: str, source: str = SRC) -> InputError:
    with pytest.raises(InputError) as info:
        parse_export(data, source=source)
    err, msg = info.value, str(info.value)
    assert source in msg and err.source == source
    assert where in err.location and where in msg, msg
    assert keyword.lower() in err.reason.lower(), msg
    return err


def sine_export(n_seconds=17.0, encoding_mix=False, **kw) -> ds.Export:
    """A full 14-channel study export: 17 s at 200/s = 3400 samples per channel."""
    rate, n = 200.0, int(round(n_seconds * 200))
    t = np.arange(n) / rate
    s = np.sin(2 * np.pi * 5 * t)
    chans = {}
    for name, spec in standard_channel_specs().items():
        amp = 1e-3 if spec["quantity"] == "displacement" else 0.5 + spec["id"] / 10
        chans[name] = amp * s
    return make_export("P20-heave-05.00Hz-L3", "heave", 5.0, n_seconds, min(2.0, n_seconds / 4), chans,
                       occupant_id="P20", **kw)


# ----------------------------------------------------------------- the example

def test_example_reads_cleanly():
    e = read_export(EXAMPLE)
    assert e.source == str(EXAMPLE) and e.format == "1.0" and e.application == "Dynosoft MX"
    assert (e.test_id, e.mode, e.wave_type, e.frequency_hz, e.duration_s, e.ramp_s) == (
        "EXAMPLE-heave-05.00Hz-L3", "heave", "sine", 5.0, 0.2, 0.0)
    assert e.n_samples == 40 and e.sample_rate_hz == 200.0 and e.occupant_id == "P20" and e.ballast_kg is None
    assert [a.corner for a in e.actuators] == list(ds.CORNERS)
    assert all(a.amplitude_mm == 0.566 and a.phase_deg == 0 for a in e.actuators)
    assert [c.name for c in e.channels] == list(standard_channel_specs())
    assert all(len(c.data) == 40 and c.data.dtype == np.float64 for c in e.channels)
    assert e.clipped == 0


def test_example_encodings_and_units():
    root = etree.fromstring(EX_BYTES)
    enc = {c.get("name"): c.find("Samples").get("encoding") for c in root.iter("Channel")}
    assert {n for n, v in enc.items() if v == "text"} == {f"{c}_PAD_{k}" for c in ds.CORNERS for k in ("ACC", "DISP")}
    assert {n for n, v in enc.items() if v == "base64-float32-le"} == {f"A{i}" for i in range(1, 7)}
    e = parse_export(EX_BYTES)
    acc, disp, a1 = e.channel("FL_PAD_ACC"), e.channel("FL_PAD_DISP"), e.channel("A1")
    assert (acc.units, acc.si_unit, disp.units, disp.si_unit, a1.units, a1.si_unit) == ("g", "m/s^2", "mm", "m", "V", "m/s^2")
    assert acc.data[10] == pytest.approx(0.06489434 * G)                     # g -> m/s^2
    assert disp.data[10] == pytest.approx(-0.6448041e-3)                      # mm -> m
    volts = np.frombuffer(base64.b64decode(root.find(f"{chan('A1')}/Samples").text), "<f4")
    np.testing.assert_allclose(a1.data, (volts.astype(float) - 0.0) / 0.4 * G)  # V -> g -> m/s^2
    assert (a1.sensitivity_v_per_g, a1.offset_v, a1.range) == (0.4, 0.0, pytest.approx(4.0))
    assert (acc.range, acc.sensitivity_v_per_g, acc.offset_v) == (None, None, None)
    assert (acc.x, acc.y, acc.z, acc.corner, acc.location, acc.axis) == (0.871, 0.7275, 0.0, "FL", "pad", "z")
    assert (a1.x, a1.y, a1.z, a1.corner, a1.location) == (0.351, -0.47, 0.18, None, "seat_base")
    assert e.channel("RR_PAD_ACC").y == -0.7325 and e.channel("A6").z == 0.3
    with pytest.raises(KeyError):
        e.channel("NOPE")
    assert not a1.data.flags.writeable


def test_standard_specs_triangle_surrounds_seat_reference_point():
    specs = standard_channel_specs()
    assert len(specs) == 14 and [s["id"] for s in specs.values()] == list(range(1, 15))
    for group in (("A1", "A2", "A3"), ("A4", "A5", "A6")):
        xy = np.array([[specs[n]["x"], specs[n]["y"]] for n in group])
        np.testing.assert_allclose(xy.mean(axis=0), [-0.10, -0.37])
    assert specs["FL_PAD_ACC"]["units"] == "g" and specs["RR_PAD_DISP"]["units"] == "mm"
    assert {specs[f"A{i}"]["units"] for i in range(1, 7)} == {"V"}
    specs["A1"]["x"] = 99  # fresh dicts every call
    assert standard_channel_specs()["A1"]["x"] == 0.05


# ------------------------------------------------------------------ round trip

def assert_same(a: ds.Export, b: ds.Export, rtol: float):
    for f in ("format", "application", "exported", "test_id", "started", "mode", "wave_type", "frequency_hz",
              "duration_s", "ramp_s", "actuators", "occupant_id", "ballast_kg", "sample_rate_hz", "n_samples"):
        assert getattr(a, f) == getattr(b, f), f
    assert len(a.channels) == len(b.channels)
    for ca, cb in zip(a.channels, b.channels):
        for f in ("id", "name", "quantity", "units", "si_unit", "location", "axis", "x", "y", "z", "corner",
                  "sensitivity_v_per_g", "offset_v", "clipped_samples"):
            assert getattr(ca, f) == getattr(cb, f), (ca.name, f)
        assert ca.range == pytest.approx(cb.range)
        np.testing.assert_allclose(cb.data, ca.data, rtol=rtol, atol=rtol * np.abs(ca.data).max())


@pytest.mark.parametrize("encoding,rtol", [("base64-float32-le", 1e-6), ("text", 1e-12)])
def test_round_trip_all_standard_channels_with_clipping(tmp_path, encoding, rtol):
    e = sine_export(n_seconds=2.0)
    data = {c.name: c.data.copy() for c in e.channels}
    data["A1"][[3, 7, 11]] = [10 * G, -10 * G, 12 * G]            # +-4.0 V and beyond about offset 0
    data["A4"][5] = 3.99 / 0.4 * G                                  # just inside: not clipped
    specs = {"FL_PAD_ACC": {"range": 0.5}, "A2": {"offset": 0.1, "range": 2.0}}
    data["FL_PAD_ACC"][[0, 1]] = [0.5 * G, -0.7 * G]               # its own range, in g
    data["A2"][[2, 4]] = [(2.0 + 0.0) / 0.4 * G, -2.0 / 0.4 * G]    # |v - 0.1| = 2.0 both ends
    chans = {n: (specs.get(n, {}), v) for n, v in data.items()}
    e = make_export("RT-1", "pitch", 5.0, 2.0, 0.5, chans, ballast_kg=51.0)
    clipped = {c.name: c.clipped_samples for c in e.channels if c.clipped_samples}
    assert clipped == {"A1": 3, "FL_PAD_ACC": 2, "A2": 2} and e.clipped == 7
    assert e.channel("A2").range == 2.0 and e.channel("A3").range == pytest.approx(4.0)
    out = tmp_path / "run.xml"
    raw = write_export(e, out, encoding=encoding)
    assert out.read_bytes() == raw and [p.name for p in tmp_path.iterdir()] == ["run.xml"]
    back = read_export(out)
    assert back.source == str(out)
    assert_same(e, back, rtol)
    assert [a.phase_deg for a in back.actuators] == [0, 0, 180, 180]
    assert back.occupant_id is None and back.ballast_kg == 51.0
    root = etree.fromstring(raw)
    assert {s.get("encoding") for s in root.iter("Samples")} == {encoding}
    assert root.find(chan("A2")).get("range") == "2" and root.find(chan("A1")).get("range") is None


def test_write_mixed_encodings_and_empty_car():
    e = sine_export(n_seconds=1.0)
    raw = write_export(e, encoding={"A1": "text", "FL_PAD_ACC": "text"})
    root = etree.fromstring(raw)
    texts = {c.get("name") for c in root.iter("Channel") if c.find("Samples").get("encoding") == "text"}
    assert texts == {"A1", "FL_PAD_ACC"}
    assert_same(e, parse_export(raw), 1e-6)
    empty = make_export("EMPTY-roll-2Hz", "roll", 2.0, 1.0, 0.25, {"A1": np.zeros(200)})
    back = parse_export(write_export(empty))
    assert back.occupant_id is None and back.ballast_kg is None and b"Occupant" not in write_export(empty)
    assert [a.phase_deg for a in back.actuators] == [0, 180, 0, 180]


def test_make_export_refuses_what_the_contract_refuses():
    with pytest.raises(InputError, match="NaN or infinite"):
        make_export("T", channels={"A1": np.array([0.0, np.nan] * 100)}, duration_s=1.0, ramp_s=0)
    with pytest.raises(InputError, match="not valid for acceleration"):
        make_export("T", channels={"A1": ({"units": "mm", "sensitivity": None, "offset": None}, np.zeros(200))},
                    duration_s=1.0, ramp_s=0)
    with pytest.raises(InputError, match="missing required attribute 'quantity'"):
        make_export("T", channels={"X": ({"units": "g"}, np.zeros(200))}, duration_s=1.0, ramp_s=0)


def test_write_refuses_float32_overflow():
    e = make_export("T", channels={"X": ({"quantity": "acceleration", "units": "m/s^2", "location": "body",
                                          "axis": "z", "x": 0, "y": 0, "z": 0}, np.full(200, 1e39))},
                    duration_s=1.0, ramp_s=0)
    with pytest.raises(InputError, match="NaN or infinite"):
        write_export(e)
    assert parse_export(write_export(e, encoding="text")).channel("X").data[0] == 1e39


# -------------------------------------------------------------------- accepted

def tree_edit(fn) -> bytes:
    root = etree.fromstring(EX_BYTES)
    fn(root)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def _set(path, attr, value):
    return lambda r: r.find(path).set(attr, value) if path else r.set(attr, value)


def _del(path, attr):
    return lambda r: (r.find(path) if path else r).attrib.pop(attr)


def _drop(path):
    def fn(r):
        el = r.find(path)
        el.getparent().remove(el)
    return fn


def _text(path, text):
    def fn(r):
        r.find(path).text = text
    return fn


def _all(*fns):
    def fn(r):
        for f in fns:
            f(r)
    return fn


def _ballast(r):
    occ = r.find("Test/Occupant")
    occ.attrib.pop("id")
    occ.set("ballast_kg", "51")


def _extra(r):
    r.set("vendor_build", "4711")
    etree.SubElement(r.find("Test"), "Operator", name="J. Smith")
    r.find(chan("A1")).set("serial", "SD-123")
    r.insert(0, etree.Comment(" exported by the lab "))


def _wrap_base64(r):
    el = r.find(f"{chan('A1')}/Samples")
    t = el.text
    el.text = "\n  " + "\n  ".join(t[i:i + 76] for i in range(0, len(t), 76)) + "\n"


ACCEPTED = {
    "format-1.1": (_set("", "format", "1.1"), lambda e: e.format == "1.1"),
    "format-1": (_set("", "format", "1"), lambda e: e.format == "1"),
    "no-occupant-empty-car": (_drop("Test/Occupant"), lambda e: e.occupant_id is None and e.ballast_kg is None),
    "ballast": (_ballast, lambda e: e.ballast_kg == 51.0 and e.occupant_id is None),
    "swept-sine": (_set("Test/Wave", "type", "swept-sine"), lambda e: e.wave_type == "swept-sine"),
    "track": (_set("Test/Wave", "type", "track"), lambda e: e.wave_type == "track"),
    "unknown-extras-ignored": (_extra, lambda e: len(e.channels) == 14),
    "no-optional-root-attrs": (_all(_del("", "application"), _del("", "exported")),
                               lambda e: e.application is None and e.exported is None),
    "samples-within-one-of-duration": (_set("Test/Wave", "duration", "0.2049"), lambda e: e.duration_s == 0.2049),
    "wrapped-base64": (_wrap_base64, lambda e: np.array_equal(e.channel("A1").data, parse_export(EX_BYTES).channel("A1").data)),
    "text-tabs-newlines-exponents": (_text(f"{chan(TEXT_CH)}/Samples", "\t\n".join(["1.", ".5", "+2E-1", "-0"] * 10)),
                                     lambda e: e.channel(TEXT_CH).data[:4].tolist() == [G, 0.5 * G, 0.2 * G, 0.0]),
    "offset-and-own-range": (_all(_set(chan("A1"), "offset", "2.5"), _set(chan("A1"), "range", "1")),
                             lambda e: e.channel("A1").data[0] == pytest.approx(-2.5 / 0.4 * G)
                             and e.channel("A1").clipped_samples == 40),
    "no-sensitivity-units": (_del(chan("A1"), "sensitivity_units"), lambda e: e.channel("A1").sensitivity_v_per_g == 0.4),
    "corner-on-non-pad": (_set(chan("A1"), "corner", "FR"), lambda e: e.channel("A1").corner == "FR"),
}


@pytest.mark.parametrize("case", ACCEPTED, ids=list(ACCEPTED))
def test_accepted_variants(case):
    fn, check = ACCEPTED[case]
    assert check(parse_export(tree_edit(fn), source=SRC))


def test_bom_latin1_and_comment_prolog_accepted():
    assert parse_export(b"\xef\xbb\xbf" + EX_BYTES).n_samples == 40
    latin = EX_BYTES.replace(b'encoding="UTF-8"', b'encoding="ISO-8859-1"').replace(b'id="P20"', b'id="P\xe920"')
    assert parse_export(latin).occupant_id == "P\u00e920"
    assert parse_export(EX_BYTES.replace(b"<DynosoftExport", b"<!-- hi -->\n<DynosoftExport", 1)).n_samples == 40


# -------------------------------------------------------------------- refusals

def _dup(path):
    def fn(r):
        el = r.find(path)
        el.addnext(etree.fromstring(etree.tostring(el)))
    return fn


def _samples_b64(name, values, dtype="<f4"):
    return _text(f"{chan(name)}/Samples", b64(values, dtype))


def _tokens(name, fn):
    def edit(r):
        el = r.find(f"{chan(name)}/Samples")
        toks = el.text.split()
        el.text = " ".join(fn(toks))
    return edit


def _tok(i, value):
    return lambda toks: toks[:i] + [value] + toks[i + 1:]


def _child_in_samples(r):
    etree.SubElement(r.find(f"{chan(TEXT_CH)}/Samples"), "b")


def _comment_in_samples(r):
    r.find(f"{chan(TEXT_CH)}/Samples").append(etree.Comment("x"))


def _second_occupant_attr(r):
    r.find("Test/Occupant").set("ballast_kg", "51")


def _empty_occupant(r):
    r.find("Test/Occupant").attrib.pop("id")


def _dup_channel_name(r):
    r.find(chan("A2")).set("name", "A1")


def _dup_channel_id(r):
    r.find(chan("A2")).set("id", "9")


def _no_channels(r):
    for c in r.findall("Channels/Channel"):
        c.getparent().remove(c)


def _wrong_root(r):
    r.tag = "DynosoftImport"


EX_FLOATS = np.frombuffer(base64.b64decode(etree.fromstring(EX_BYTES).find(f"{chan('A1')}/Samples").text), "<f4")
S = f"{chan(TEXT_CH)}/Samples"
SB = f"{chan(B64_CH)}/Samples"

# id -> (edit of the example's tree, location named, keyword of the reason)
REFUSED = {
    # root and format
    "wrong-root": (_wrong_root, "DynosoftImport", "wrong root"),
    "format-2.0": (_set("", "format", "2.0"), "DynosoftExport@format", "unsupported format"),
    "format-0.9": (_set("", "format", "0.9"), "DynosoftExport@format", "unsupported format"),
    "format-garbage": (_set("", "format", "v1"), "DynosoftExport@format", "not a format version"),
    "exported-not-iso": (_set("", "exported", "17/05/2011"), "DynosoftExport@exported", "ISO 8601"),
    # missing required elements, or two of one
    **{f"missing-element-{p.replace('/', '-')}": (_drop(p), p, "missing required element")
       for p in ("Test", "Test/Motion", "Test/Wave", "Test/Actuators", "Acquisition", "Channels", S)},
    "two-Wave-elements": (_dup("Test/Wave"), "Test/Wave", "more than one"),
    "two-Samples-elements": (_dup(S), S, "more than one"),
    # missing required attributes
    **{f"missing-attr-{p.replace('/', '-')}@{a}": (_del(p, a), f"{p or 'DynosoftExport'}@{a}", "missing required attribute")
       for p, a in [("", "format"), ("Test", "id"), ("Test", "started"), ("Test/Motion", "mode"),
                    ("Test/Wave", "type"), ("Test/Wave", "frequency"), ("Test/Wave", "duration"),
                    ("Test/Wave", "ramp"), ("Acquisition", "sample_rate"), ("Acquisition", "samples")]},
    **{f"missing-attr-Actuator@{a}": (_del("Test/Actuators/Actuator[2]", a), f"Test/Actuators/Actuator[2]@{a}",
                                      "missing required attribute") for a in ("corner", "amplitude_mm", "phase_deg")},
    **{f"missing-attr-Channel@{a}": (_del(chan("A3"), a), f"{chan('A3')}@{a}", "missing required attribute")
       for a in ("id", "quantity", "units", "location", "axis", "x", "y", "z")},
    "missing-attr-Channel@name": (_del(chan("A3"), "name"), "Channels/Channel[11]@name", "missing required attribute"),
    "missing-attr-Samples@encoding": (_del(S, "encoding"), f"{S}@encoding", "missing required attribute"),
    "V-channel-without-sensitivity": (_del(chan("A3"), "sensitivity"), f"{chan('A3')}@sensitivity", "missing required attribute"),
    "pad-channel-without-corner": (_del(chan("RR_PAD_DISP"), "corner"), f"{chan('RR_PAD_DISP')}@corner", "pad channel"),
    "occupant-without-id-or-ballast": (_empty_occupant, "Test/Occupant", "missing attribute"),
    # unknown values
    "unknown-mode": (_set("Test/Motion", "mode", "bounce"), "Test/Motion@mode", "unknown mode"),
    "mode-wrong-case": (_set("Test/Motion", "mode", "Heave"), "Test/Motion@mode", "unknown mode"),
    "unknown-wave-type": (_set("Test/Wave", "type", "square"), "Test/Wave@type", "unknown wave type"),
    "unknown-encoding": (_set(S, "encoding", "base64"), f"{S}@encoding", "unknown encoding"),
    "unknown-unit": (_set(chan("A3"), "units", "mV"), f"{chan('A3')}@units", "unknown unit"),
    "unknown-quantity": (_set(chan("A3"), "quantity", "velocity"), f"{chan('A3')}@quantity", "unknown quantity"),
    "unknown-location": (_set(chan("A3"), "location", "roof"), f"{chan('A3')}@location", "unknown location"),
    "unknown-axis": (_set(chan("A3"), "axis", "w"), f"{chan('A3')}@axis", "unknown axis"),
    "unknown-channel-corner": (_set(chan("FL_PAD_DISP"), "corner", "FM"), f"{chan('FL_PAD_DISP')}@corner", "unknown corner"),
    "unknown-actuator-corner": (_set("Test/Actuators/Actuator[3]", "corner", "RM"), "Test/Actuators/Actuator[3]@corner",
                                "unknown corner"),
    "unknown-sensitivity-units": (_set(chan("A3"), "sensitivity_units", "mV/g"), f"{chan('A3')}@sensitivity_units",
                                  "unknown sensitivity unit"),
    "acceleration-in-mm": (_set(chan(TEXT_CH), "units", "mm"), f"{chan(TEXT_CH)}@units", "not valid for acceleration"),
    "displacement-in-g": (_set(chan("FL_PAD_DISP"), "units", "g"), f"{chan('FL_PAD_DISP')}@units", "not valid for displacement"),
    "displacement-in-V": (_set(chan("FL_PAD_DISP"), "units", "V"), f"{chan('FL_PAD_DISP')}@units", "not valid for displacement"),
    "sensitivity-on-g-channel": (_set(chan(TEXT_CH), "sensitivity", "0.4"), f"{chan(TEXT_CH)}@sensitivity", "only allowed"),
    "offset-on-mm-channel": (_set(chan("FL_PAD_DISP"), "offset", "0"), f"{chan('FL_PAD_DISP')}@offset", "only allowed"),
    # non-numeric attributes
    **{f"non-numeric-{p.replace('/', '-')}@{a}={v!r}": (_set(p, a, v), f"{p}@{a}", "not a")
       for p, a, v in [("Test/Wave", "frequency", "five"), ("Test/Wave", "frequency", "5 Hz"),
                       ("Test/Wave", "frequency", "nan"), ("Test/Wave", "frequency", "inf"),
                       ("Test/Wave", "frequency", "1e999"), ("Test/Wave", "duration", ""),
                       ("Test/Wave", "ramp", "2s"), ("Test/Wave", "frequency", "5,0"),
                       ("Test/Wave", "frequency", "\u0665"), ("Test/Wave", "frequency", "1_0"),
                       ("Acquisition", "sample_rate", "fast"), ("Acquisition", "samples", "40.0"),
                       ("Acquisition", "samples", "forty"), ("Acquisition", "samples", "9" * 40),
                       ("Test/Actuators/Actuator[1]", "amplitude_mm", "big"),
                       ("Test/Actuators/Actuator[1]", "phase_deg", "pi"),
                       (chan("A3"), "x", "left"), (chan("A3"), "y", "0.1.2"), (chan("A3"), "z", "-"),
                       (chan("A3"), "id", "eleven"), (chan("A3"), "id", "1.5"),
                       (chan("A3"), "sensitivity", "0.4V"), (chan("A3"), "offset", "zero"),
                       (chan("A3"), "range", "max")]},
    # values that make no sense
    "frequency-zero": (_set("Test/Wave", "frequency", "0"), "Test/Wave@frequency", "positive"),
    "frequency-negative": (_set("Test/Wave", "frequency", "-5"), "Test/Wave@frequency", "positive"),
    "duration-zero": (_set("Test/Wave", "duration", "0"), "Test/Wave@duration", "positive"),
    "ramp-negative": (_set("Test/Wave", "ramp", "-0.1"), "Test/Wave@ramp", "negative"),
    "ramp-twice-exceeds-duration": (_set("Test/Wave", "ramp", "0.11"), "Test/Wave@ramp", "no steady part"),
    "sample-rate-zero": (_set("Acquisition", "sample_rate", "0"), "Acquisition@sample_rate", "positive"),
    "samples-zero": (_set("Acquisition", "samples", "0"), "Acquisition@samples", "at least 1"),
    "samples-disagree-with-duration": (_set("Test/Wave", "duration", "0.5"), "Acquisition@samples", "disagree"),
    "samples-disagree-with-rate": (_set("Acquisition", "sample_rate", "1000"), "Acquisition@samples", "disagree"),
    "amplitude-negative": (_set("Test/Actuators/Actuator[4]", "amplitude_mm", "-1"),
                           "Test/Actuators/Actuator[4]@amplitude_mm", "negative"),
    "sensitivity-zero": (_set(chan("A3"), "sensitivity", "0"), f"{chan('A3')}@sensitivity", "positive"),
    "range-negative": (_set(chan("A3"), "range", "-4"), f"{chan('A3')}@range", "positive"),
    "non-numeric-ballast": (_all(_empty_occupant, _set("Test/Occupant", "ballast_kg", "heavy")),
                            "Test/Occupant@ballast_kg", "not a number"),
    "ballast-zero": (_all(_empty_occupant, _set("Test/Occupant", "ballast_kg", "0")), "Test/Occupant@ballast_kg", "positive"),
    "channel-id-negative": (_set(chan("A3"), "id", "-3"), f"{chan('A3')}@id", "negative"),
    "started-not-iso": (_set("Test", "started", "yesterday"), "Test@started", "ISO 8601"),
    "empty-test-id": (_set("Test", "id", " "), "Test@id", "empty"),
    "empty-occupant-id": (_set("Test/Occupant", "id", ""), "Test/Occupant@id", "empty"),
    "empty-channel-name": (_set(chan("A3"), "name", ""), "Channels/Channel[11]@name", "empty"),
    "occupant-and-ballast": (_second_occupant_attr, "Test/Occupant", "both"),
    # actuators
    "duplicate-actuator-corner": (_set("Test/Actuators/Actuator[2]", "corner", "FL"),
                                  "Test/Actuators/Actuator[2]@corner", "duplicate"),
    "missing-actuator": (_drop("Test/Actuators/Actuator[4]"), "Test/Actuators", "missing actuator"),
    # channels
    "no-channels": (_no_channels, "Channels", "no channels"),
    "duplicate-channel-name": (_dup_channel_name, "Channels/Channel[10]@name", "duplicate channel name"),
    "duplicate-channel-id": (_dup_channel_id, f"{chan('A2')}@id", "duplicate channel id"),
    "element-inside-samples": (_child_in_samples, S, "unexpected"),
    "comment-inside-samples": (_comment_in_samples, S, "unexpected"),
    # sample counts and payloads
    "text-one-sample-short": (_tokens(TEXT_CH, lambda t: t[:-1]), S, "sample count 39"),
    "text-one-sample-long": (_tokens(TEXT_CH, lambda t: t + ["0"]), S, "sample count 41"),
    "text-empty": (_text(S, ""), S, "sample count 0"),
    "all-channels-vs-acquisition": (_set("Acquisition", "samples", "41"), S, "differs from Acquisition@samples 41"),
    "base64-one-sample-short": (_samples_b64(B64_CH, EX_FLOATS[:-1]), SB, "sample count 39"),
    "base64-not-whole-float32": (_text(SB, base64.b64encode(EX_FLOATS.tobytes() + b"\0\0").decode()), SB,
                                 "not a whole number of float32"),
    "base64-float64-payload": (_samples_b64(B64_CH, EX_FLOATS[:39], "<f8"), SB, "sample count 78"),
    "base64-invalid-character": (_text(SB, "AAAA*AAA"), SB, "invalid base64"),
    "base64-bad-padding": (_text(SB, "AAAAA"), SB, "invalid base64"),
    "base64-non-ascii": (_text(SB, "AAAA\u00e9AAA"), SB, "invalid base64"),
    "base64-nan": (_samples_b64(B64_CH, np.where(np.arange(40) == 5, np.nan, EX_FLOATS)), SB, "NaN or infinite sample at index 5"),
    "base64-inf": (_samples_b64(B64_CH, np.where(np.arange(40) == 7, -np.inf, EX_FLOATS)), SB, "NaN or infinite sample at index 7"),
    "text-non-numeric": (_tokens(TEXT_CH, _tok(3, "abc")), S, "non-numeric sample 'abc' at index 3"),
    "text-decimal-comma": (_tokens(TEXT_CH, _tok(4, "0,5")), S, "non-numeric sample '0,5' at index 4"),
    "text-unicode-digit": (_tokens(TEXT_CH, _tok(2, "\u0663")), S, "non-numeric sample"),
    "text-underscore": (_tokens(TEXT_CH, _tok(2, "1_0")), S, "non-numeric sample '1_0'"),
    "text-hex": (_tokens(TEXT_CH, _tok(2, "0x10")), S, "non-numeric sample '0x10'"),
    "text-dangling-exponent": (_tokens(TEXT_CH, _tok(6, "1e")), S, "non-numeric sample '1e'"),
    "text-nbsp-separator": (_tokens(TEXT_CH, lambda t: ["1\u00a02"] + t[2:]), S, "non-numeric"),
    "text-nan": (_tokens(TEXT_CH, _tok(8, "NaN")), S, "NaN or infinite sample 'NaN' at index 8"),
    "text-inf": (_tokens(TEXT_CH, _tok(9, "-inf")), S, "NaN or infinite sample '-inf' at index 9"),
    "text-overflow": (_tokens(TEXT_CH, _tok(1, "1e999")), S, "NaN or infinite sample at index 1"),
}


@pytest.mark.parametrize("case", REFUSED, ids=list(REFUSED))
def test_refused(case):
    fn, where, keyword = REFUSED[case]
    refused(tree_edit(fn), where, keyword)


HALF = len(EX_BYTES) // 2
BYTE_REFUSED = {
    "empty-file": (b"", "", "empty file"),
    "whitespace-only": (b" \n\t ", "", "empty file"),
    "truncated-in-the-middle": (EX_BYTES[:HALF], "line", "cut short"),
    "truncated-before-last-tag": (EX_BYTES[:EX_BYTES.rindex(b"</DynosoftExport>")], "line", "cut short"),
    "truncated-in-declaration": (EX_BYTES[:20], "line", "not well-formed"),
    "mismatched-tags": (EX_BYTES.replace(b"</Channels>", b"</Channel>"), "line", "not well-formed"),
    "undeclared-entity": (EX_BYTES.replace(b'id="P20"', b'id="&p20;"'), "line", "not well-formed"),
    "unescaped-ampersand": (EX_BYTES.replace(b'id="P20"', b'id="P&20"'), "line", "not well-formed"),
    "two-roots": (EX_BYTES + b"<DynosoftExport/>", "line", "not well-formed"),
    "invalid-utf8": (EX_BYTES.replace(b'id="P20"', b'id="P\xff20"'), "line", "not well-formed"),
    "not-xml-at-all": (b"time,FL_PAD_ACC\n0,0.1\n", "", "not an XML document"),
    "utf16-file": (EX_BYTES.decode().replace("UTF-8", "UTF-16").encode("utf-16"), "", "not an XML document"),
    "nul-bytes": (EX_BYTES.replace(b"<Channels>", b"<Channels>\0", 1), "", "not an XML document"),
    "declared-utf16": (EX_BYTES.replace(b'encoding="UTF-8"', b'encoding="UTF-16"'), "XML declaration", "unsupported encoding"),
    "declared-unknown-encoding": (EX_BYTES.replace(b'encoding="UTF-8"', b'encoding="klingon"'), "XML declaration",
                                  "unsupported encoding"),
    "doctype-plain": (EX_BYTES.replace(b"<DynosoftExport", b"<!DOCTYPE DynosoftExport>\n<DynosoftExport", 1), "line 2", "DOCTYPE"),
    "doctype-internal-subset": (EX_BYTES.replace(b"<DynosoftExport", b'<!DOCTYPE d [<!ATTLIST Test id CDATA "x">]>'
                                                 b"\n<DynosoftExport", 1), "line 2", "DOCTYPE"),
    "entity-declaration": (EX_BYTES.replace(b"<DynosoftExport", b'<!DOCTYPE d [<!ENTITY p "P20">]><DynosoftExport', 1)
                           .replace(b'id="P20"', b'id="&p;"'), "line 2", "entity"),
    "processing-instruction": (EX_BYTES.replace(b"<DynosoftExport", b'<?xml-stylesheet href="http://x/s.xsl"?>'
                                                b"<DynosoftExport", 1), "line 2", "processing instruction"),
    "processing-instruction-inside": (EX_BYTES.replace(b"<Channels>", b"<Channels><?php system('id'); ?>", 1),
                                      "line", "processing instruction"),
    "xinclude": (EX_BYTES.replace(b"<Channels>", b'<Channels><xi:include xmlns:xi="http://www.w3.org/2001/XInclude"'
                                  b' href="file:///etc/passwd" parse="text"/>', 1), "", "XInclude"),
    "xinclude-via-char-refs": (EX_BYTES.replace(b"<Channels>", b'<Channels><xi:include xmlns:xi="http&#58;//www.w3.org/2001/'
                                                b'XInclude" href="/etc/passwd"/>', 1), "line", "XInclude"),
}


@pytest.mark.parametrize("case", BYTE_REFUSED, ids=list(BYTE_REFUSED))
def test_refused_bytes(case):
    data, where, keyword = BYTE_REFUSED[case]
    refused(data, where, keyword)


def test_read_export_names_the_path(tmp_path):
    p = tmp_path / "bad run.xml"
    p.write_bytes(tree_edit(_set("Test/Motion", "mode", "jump")))
    with pytest.raises(InputError) as info:
        read_export(p)
    assert info.value.source == str(p) and str(p) in str(info.value) and "Test/Motion@mode" in str(info.value)
    with pytest.raises(InputError, match="cannot read file"):
        read_export(tmp_path / "missing.xml")


# ------------------------------------------------------------- hostile files

BODY = EX_BYTES.split(b"?>", 1)[1]
BILLION_LAUGHS = (b'<?xml version="1.0"?>\n<!DOCTYPE DynosoftExport [\n <!ENTITY lol "lol">\n'
                  + b"".join(b' <!ENTITY lol%d "%s">\n' % (i, (b"&lol%d;" % (i - 1) if i > 1 else b"&lol;") * 10)
                             for i in range(1, 10))
                  + b"]>" + BODY.replace(b'id="P20"', b'id="&lol9;"'))


def xxe(path: str) -> bytes:
    return (b'<?xml version="1.0"?>\n<!DOCTYPE DynosoftExport [<!ENTITY xxe SYSTEM "file://%s">]>' % path.encode()
            + BODY.replace(b'<Samples encoding="text">', b'<Samples encoding="text">&xxe;', 1))


def refused_fast(data: bytes, keyword: str) -> InputError:
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(InputError) as info:
            parse_export(data, source=SRC)
    finally:
        elapsed = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert elapsed < 1.0 and peak < 5e6, (elapsed, peak)
    assert keyword.lower() in str(info.value).lower() and SRC in str(info.value)
    return info.value


def test_billion_laughs_refused_fast():
    err = refused_fast(BILLION_LAUGHS, "DOCTYPE")
    assert "lol" not in err.reason


def test_billion_laughs_not_expanded_even_by_the_bare_parser():
    t0 = time.perf_counter()
    try:
        root = etree.fromstring(BILLION_LAUGHS, ds._parser())
        assert len(etree.tostring(root)) < 2 * len(BILLION_LAUGHS)
    except etree.XMLSyntaxError:
        pass  # libxml2 may also refuse it outright: either way nothing is expanded
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("target", ["/etc/passwd", "secret"])
def test_external_entity_refused_without_reading_the_file(tmp_path, target):
    if target == "secret":
        secret = tmp_path / "secret.txt"
        secret.write_text("TOP-SECRET-TOKEN-4711\n")
        target, content = str(secret), "TOP-SECRET-TOKEN-4711"
    else:
        content = Path(target).read_text().splitlines()[0] if Path(target).exists() else "root:x:0:0"
    err = refused_fast(xxe(target), "DOCTYPE")
    assert content not in str(err) and content not in repr(err)
    # the bare parser (defence in depth) does not resolve it either
    root = etree.fromstring(xxe(target), ds._parser())
    assert content not in etree.tostring(root).decode()


def test_parameter_entity_refused():
    data = b'<!DOCTYPE d [<!ENTITY % p SYSTEM "file:///etc/passwd"> %p;]>' + BODY
    refused_fast(data, "DOCTYPE")


@pytest.fixture
def listener():
    """A local TCP port that records whether anyone connected (no network needed)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(5)
    s.setblocking(False)
    yield s
    s.close()


def _connected(s: socket.socket) -> bool:
    try:
        conn, _ = s.accept()
    except BlockingIOError:
        return False
    conn.close()
    return True


def test_external_dtd_url_refused_without_network(listener):
    port = listener.getsockname()[1]
    url = b"http://127.0.0.1:%d/dynosoft.dtd" % port
    data = b'<?xml version="1.0"?>\n<!DOCTYPE DynosoftExport SYSTEM "' + url + b'">' + BODY
    refused_fast(data, "DOCTYPE")
    ent = b'<!DOCTYPE d [<!ENTITY x SYSTEM "' + url + b'">]>' + BODY.replace(b'id="P20"', b'id="&x;"')
    refused_fast(ent, "DOCTYPE")
    for doc in (data, ent):  # the bare parser does not fetch either
        try:
            etree.fromstring(doc, ds._parser())
        except etree.XMLSyntaxError:
            pass
    time.sleep(0.05)
    assert not _connected(listener)


# ------------------------------------------------------------ property tests

SMALL = write_export(make_export(
    "H-1", "warp", 3.0, 0.1, 0.02,
    {"FL_PAD_ACC": np.linspace(-1, 1, 20), "A1": np.linspace(0, 50, 20), "FR_PAD_DISP": np.linspace(0, 1e-3, 20)},
    occupant_id="P01"), encoding={"FL_PAD_ACC": "text"})
_SMALL_ATTRS = [(i, k) for i, el in enumerate(etree.fromstring(SMALL).iter()) for k in el.attrib]
HOSTILE_VALUES = ["", " ", "nan", "-inf", "1e999", "-1", "0", "1.1", "2.0", "V", "g", "mm", "m", "pad", "x", "FL",
                  "text", "base64-float32-le", "9" * 30, "0x10", "1_0", "\u0663", "&", "<", "]]>"]


def outcome(data: bytes):
    try:
        return parse_export(data, source="fuzz.xml")
    except InputError as e:
        assert e.source == "fuzz.xml" and e.reason
        return e


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_small_fuzz_seed_is_valid():
    assert isinstance(outcome(SMALL), ds.Export)


@FUZZ
@given(st.integers(0, len(SMALL)))
def test_truncated_anywhere(n):
    r = outcome(SMALL[:n])
    assert isinstance(r, InputError) or n >= SMALL.rindex(b">") + 1


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(SMALL) - 1), st.integers(1, 255)), min_size=1, max_size=5))
def test_flipped_bytes(flips):
    b = bytearray(SMALL)
    for i, x in flips:
        b[i] ^= x
    outcome(bytes(b))


@FUZZ
@given(st.integers(0, len(SMALL)), st.binary(min_size=1, max_size=16))
def test_inserted_bytes(i, junk):
    outcome(SMALL[:i] + junk + SMALL[i:])


@FUZZ
@given(st.integers(0, len(SMALL)), st.integers(1, 64))
def test_deleted_bytes(i, n):
    outcome(SMALL[:i] + SMALL[i + n:])


@FUZZ
@given(st.sampled_from(_SMALL_ATTRS),
       st.one_of(st.sampled_from(HOSTILE_VALUES), st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=12)))
def test_replaced_attribute_values(attr, value):
    root = etree.fromstring(SMALL)
    i, key = attr
    list(root.iter())[i].set(key, value)
    outcome(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))


@FUZZ
@given(st.sampled_from(["FL_PAD_ACC", "A1"]),
       st.lists(st.one_of(st.sampled_from(HOSTILE_VALUES), st.text("0123456789+-.eE", max_size=6),
                          st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=4)), max_size=25))
def test_replaced_sample_text(name, tokens):
    root = etree.fromstring(SMALL)
    root.find(f"{chan(name)}/Samples").text = " ".join(tokens)
    outcome(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=20, max_size=20),
       st.sampled_from(["FL_PAD_ACC", "FL_PAD_DISP", "A4"]), st.sampled_from(ds.ENCODINGS))
def test_round_trip_property(values, name, encoding):
    e = make_export("RT", "roll", 2.0, 0.1, 0.0, {name: np.array(values)})
    back = parse_export(write_export(e, encoding=encoding))
    np.testing.assert_allclose(back.channel(name).data, e.channel(name).data, rtol=1e-6,
                               atol=1e-6 * max(1.0, np.abs(values).max()))


# ---------------------------------------------------------------- performance

@pytest.mark.parametrize("encoding", ds.ENCODINGS)
def test_realistic_export_parses_fast(encoding):
    raw = write_export(sine_export(), encoding=encoding)
    t0 = time.perf_counter()
    e = parse_export(raw)
    assert time.perf_counter() - t0 < 0.5
    assert e.n_samples == 3400 and len(e.channels) == 14
