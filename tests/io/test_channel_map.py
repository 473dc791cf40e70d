"""The channel map: validation with the map line, and its resolution against one recording's channels."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.io.channel_map import parse_channel_map
from pipeline.io.recording import RecordedChannel, Recording

TRIANGLES = "".join(f'[[channel]]\nname = "SB{i}"\nrole = "A{i}"\nunits = "g"\n\n' for i in range(1, 7))


def recording(*names, units="g", rate=200.0) -> Recording:
    chans = tuple(RecordedChannel(n, units, rate, np.zeros(10)) for n in names)
    return Recording("rec/run.mf4", "mdf4", None, chans, tuple(names))


def test_a_valid_map_resolves_roles_positions_and_units():
    text = TRIANGLES.replace('name = "SB1"\nrole = "A1"\nunits = "g"',
                             'name = "SB1"\nrole = "A1"\nunits = "mV"\nsensitivity_v_per_g = 400.0\nx = 0.1')
    text += '[[channel]]\npattern = "Pad*FL*"\nrole = "FL_PAD_DISP"\n'
    cmap = parse_channel_map(text)
    rec = Recording("r.tdms", "tdms", None,
                    tuple(RecordedChannel(n, u, 200.0, np.ones(4)) for n, u in
                          [*((f"SB{i}", "g") for i in range(1, 7)), ("Pad disp FL", "cm"), ("Other", "degC")]), ())
    mapped = cmap.resolve(rec)
    assert set(mapped) == {"A1", "A2", "A3", "A4", "A5", "A6", "FL_PAD_DISP"}
    a1 = mapped["A1"]
    assert a1.spec["units"] == "V" and a1.spec["sensitivity"] == 400.0 and a1.spec["x"] == 0.1
    np.testing.assert_allclose(a1.values, 1e-3)  # mV -> V
    assert a1.spec["y"] == -0.25 and a1.spec["location"] == "seat_base"  # the contract's standard place
    disp = mapped["FL_PAD_DISP"]
    assert disp.spec["units"] == "mm" and disp.spec["corner"] == "FL"
    np.testing.assert_allclose(disp.values, 10.0)  # cm -> mm
    assert mapped["A2"].spec["units"] == "g" and mapped["A2"].spec["sensitivity"] is None


@pytest.mark.parametrize("text, where, pattern", [
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "A7"\n', "line 31 role", r"unknown role 'A7'; did you mean 'A6'"),
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "A1"\nunit = "g"\n', "line 31", r"unknown key 'unit'; did you mean 'units'"),
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "A1"\nunits = "degC"\n', "line 31 units", r"'degC' cannot be converted to acceleration"),
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "FL_PAD_DISP"\nunits = "g"\n', "line 31 units", r"'g' cannot be converted to displacement"),
    (TRIANGLES + '[[channel]]\nname = "X"\npattern = "X*"\nrole = "A1"\n', "line 31", r"exactly one of 'name'"),
    (TRIANGLES + '[[channel]]\nname = "X"\n', "line 31", r"missing 'role'"),
    (TRIANGLES + '[[channel]]\nname = "SB1"\nrole = "A2"\n', "line 31", r"'SB1' mapped twice \(also line 1\)"),
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "A1"\nunits = "V"\nsensitivity_v_per_g = -1\n', "line 31 sensitivity_v_per_g", "must be positive"),
    (TRIANGLES + '[[channel]]\nname = "X"\nrole = "A1"\naxis = "w"\n', "line 31 axis", "unknown axis"),
    ("version = 2\n" + TRIANGLES, "version", "unknown map version"),
    ("chanel = 1\n", "chanel", r"did you mean 'channel'"),
    ("[[channel]\n", "", "not valid TOML"),
    ("version = 1\n", "channel", r"no \[\[channel\]\] entries"),
])
def test_map_faults_name_the_line(text, where, pattern):
    with pytest.raises(InputError, match=pattern) as err:
        parse_channel_map(text, "channels.toml")
    assert err.value.source == "channels.toml" and err.value.location == where


def test_a_missing_triangle_channel_names_the_role_and_the_map_line():
    cmap = parse_channel_map(TRIANGLES)
    with pytest.raises(InputError, match=r"missing triangle channel\(s\) A5: channels.toml line 21 \(A5: name 'SB5'\) "
                                         r"matches no channel; the file's channels: SB1, SB2") as err:
        cmap.resolve(recording("SB1", "SB2", "SB3", "SB4", "SB6"))
    assert err.value.source == "rec/run.mf4"
    short = parse_channel_map(TRIANGLES.split("[[channel]]\nname = \"SB6\"")[0])
    with pytest.raises(InputError, match=r"the map has no entry for A6"):
        short.resolve(recording(*(f"SB{i}" for i in range(1, 7))))


def test_two_channels_with_one_role_and_one_channel_with_two_roles_are_refused():
    cmap = parse_channel_map(TRIANGLES + '[[channel]]\npattern = "Pad*"\nrole = "FL_PAD_ACC"\n')
    with pytest.raises(InputError, match=r"two channels with one role: Pad1, Pad2 \(map channels.toml line 31\)") as err:
        cmap.resolve(recording(*(f"SB{i}" for i in range(1, 7)), "Pad1", "Pad2"))
    assert err.value.location == "role FL_PAD_ACC"
    both = parse_channel_map(TRIANGLES + '[[channel]]\npattern = "SB1*"\nrole = "FL_PAD_ACC"\n')
    with pytest.raises(InputError, match=r"channel SB1.*different roles: line 1 \(A1\), line 31 \(FL_PAD_ACC\)"):
        both.resolve(recording(*(f"SB{i}" for i in range(1, 7))))


def test_units_missing_or_unconvertible_in_the_file_are_refused_naming_the_map_line():
    bare = parse_channel_map(TRIANGLES.replace('units = "g"\n', ""))
    with pytest.raises(InputError, match=r"channel SB1.*no units: the file gives none and channels.toml line 1 sets no"):
        bare.resolve(recording(*(f"SB{i}" for i in range(1, 7)), units=None))
    with pytest.raises(InputError, match=r"unit 'degC' \(from the file\) cannot be converted.*set 'units' in channels.toml line 1"):
        bare.resolve(recording(*(f"SB{i}" for i in range(1, 7)), units="degC"))
    with pytest.raises(InputError, match=r"a volt channel needs its sensitivity: set 'sensitivity_v_per_g' in channels.toml line 1"):
        bare.resolve(recording(*(f"SB{i}" for i in range(1, 7)), units="V"))


def test_tdms_paths_and_patterns_match():
    cmap = parse_channel_map(TRIANGLES.replace('name = "SB1"', 'name = "Rig/Seat 1"'))
    chans = [RecordedChannel("Seat 1", "g", 200.0, np.zeros(3), path="Rig/Seat 1")]
    chans += [RecordedChannel(f"SB{i}", "g", 200.0, np.zeros(3)) for i in range(2, 7)]
    mapped = cmap.resolve(Recording("r.tdms", "tdms", None, tuple(chans), ()))
    assert mapped["A1"].channel.name == "Seat 1"
    assert cmap.wants(chans[0]) and not cmap.wants(RecordedChannel("Other", "g", 1.0, np.zeros(1)))
