"""study.toml's single declaration: docs, the reference study.toml, validation per key, as_dict pinned."""

import json
import tomllib
from dataclasses import fields, replace

import pytest

from pipeline import config as C
from pipeline.config import StudyConfig, from_dict, load
from pipeline.errors import InputError

SETTINGS = [(section, f) for section, cls in C.sections().items() for f in fields(cls)]
IDS = [f"{section}.{f.name}" for section, f in SETTINGS]

# A config with every key set (and off its default). The expected as_dict() JSON below is the output of the
# implementation before the single declaration (computed then, not from the code under test): as_dict() feeds
# cache keys and provenance, so it must not change by a byte; a new setting adds its key and nothing else
# (statistics.angular_measure and ordinal_quadrature_points, issue 12).
FULL = {
    "design": {"seat_reference_x_m": 0.25, "seat_reference_y_m": -1},
    "metrics": {"weightings": ["Wk", "Wf"], "mtvv_tau_s": 2, "mtvv_method": "exponential",
                "channel_weightings": {"seat_z": ["Wk", "Wc"], "floor_x": "Wd,We"}},
    "statistics": {"covariates": ["weight_kg", "sex"], "dci_accelerations_ms2": [0.2, 1],
                   "contour_ratings": [3], "contour_reference_hz": 5, "sensitive_accel_ms2": 0.25,
                   "min_participants": 4, "angular_measure": "total_value",
                   "ordinal_quadrature_points": 5},
    "discrepancy": {"enabled": False, "occupant": "human", "bootstrap": 0, "max_effects": 2},
}
AS_DICT_JSON = {
    "default": (
        '{"design": {"seat_reference_x_m": -0.1, "seat_reference_y_m": -0.37}, "discrepancy": {"bootstrap": 19, '
        '"enabled": true, "max_effects": 6, "occupant": "ballast:51"}, "metrics": {"channel_weightings": {}, '
        '"mtvv_method": "linear", "mtvv_tau_s": 1.0, "weightings": null}, "statistics": {"angular_measure": "seat_z", "contour_ratings": '
        '[2.0, 3.0, 4.0], "contour_reference_hz": 4.0, "covariates": [], "dci_accelerations_ms2": [0.1, 0.16, '
        '0.25, 0.4, 0.63, 1.0], "min_participants": 3, "ordinal_quadrature_points": 10, "sensitive_accel_ms2": 0.4}}'),
    "full": (
        '{"design": {"seat_reference_x_m": 0.25, "seat_reference_y_m": -1.0}, "discrepancy": {"bootstrap": 0, '
        '"enabled": false, "max_effects": 2, "occupant": "human"}, "metrics": {"channel_weightings": '
        '{"floor_x": ["Wd", "We"], "seat_z": ["Wk", "Wc"]}, "mtvv_method": "exponential", "mtvv_tau_s": 2.0, '
        '"weightings": ["Wk", "Wf"]}, "statistics": {"angular_measure": "total_value", "contour_ratings": [3.0], "contour_reference_hz": 5.0, '
        '"covariates": ["weight_kg", "sex"], "dci_accelerations_ms2": [0.2, 1.0], "min_participants": 4, '
        '"ordinal_quadrature_points": 5, "sensitive_accel_ms2": 0.25}}'),
    "weightings": (
        '{"design": {"seat_reference_x_m": -0.1, "seat_reference_y_m": -0.37}, "discrepancy": {"bootstrap": 19, '
        '"enabled": true, "max_effects": 6, "occupant": "ballast:51"}, "metrics": {"channel_weightings": {}, '
        '"mtvv_method": "linear", "mtvv_tau_s": 1.0, "weightings": ["Wd"]}, "statistics": {"angular_measure": "seat_z", "contour_ratings": '
        '[2.0, 3.0, 4.0], "contour_reference_hz": 4.0, "covariates": [], "dci_accelerations_ms2": [0.1, 0.16, '
        '0.25, 0.4, 0.63, 1.0], "min_participants": 3, "ordinal_quadrature_points": 10, "sensitive_accel_ms2": 0.4}}'),
}
# The key order (unsorted JSON) of the old output too.
AS_DICT_ORDER = {
    "design": ["seat_reference_x_m", "seat_reference_y_m"],
    "metrics": ["weightings", "mtvv_tau_s", "mtvv_method", "channel_weightings"],
    "statistics": ["covariates", "dci_accelerations_ms2", "contour_ratings", "contour_reference_hz",
                   "sensitive_accel_ms2", "min_participants", "angular_measure", "ordinal_quadrature_points"],
    "discrepancy": ["enabled", "occupant", "bootstrap", "max_effects"],
}


def _configs():
    return {"default": StudyConfig(), "full": from_dict(FULL),
            "weightings": StudyConfig().with_weightings(("Wd",))}


@pytest.mark.parametrize("name", sorted(AS_DICT_JSON))
def test_as_dict_is_byte_for_byte_the_old_one(name):
    d = _configs()[name].as_dict()
    assert json.dumps(d, sort_keys=True) == AS_DICT_JSON[name]
    assert {s: list(v) for s, v in d.items()} == AS_DICT_ORDER and list(d) == list(AS_DICT_ORDER)
    assert json.dumps(load("/nonexistent-folder-for-defaults").as_dict(), sort_keys=True) == AS_DICT_JSON["default"]


def test_every_field_is_documented():
    assert list(C.sections()) == ["design", "metrics", "statistics", "discrepancy"]
    for f in fields(StudyConfig):
        assert f.metadata.get("doc", "").strip(), f"StudyConfig.{f.name} has no doc"
    for section, f in SETTINGS:
        assert f.metadata.get("doc", "").strip(), f"{section}.{f.name} has no doc"
        assert isinstance(f.metadata.get("kind"), C._Kind), f"{section}.{f.name} declares no kind"


def test_default_occupant_is_the_exported_constant():
    assert C.DEFAULT_CHARACTERISATION_OCCUPANT == "ballast:51"
    assert StudyConfig().discrepancy.occupant == C.DEFAULT_CHARACTERISATION_OCCUPANT


def test_reference_toml_parses_and_loads_to_the_defaults(tmp_path):
    text = C.reference_toml()
    doc = tomllib.loads(text)
    assert set(doc) == set(C.sections())
    (tmp_path / "study.toml").write_text(text, encoding="utf-8")
    cfg = load(tmp_path)
    assert cfg.source == str(tmp_path / "study.toml")
    assert replace(cfg, source=None) == StudyConfig()
    assert cfg.as_dict() == StudyConfig().as_dict()


@pytest.mark.parametrize("section,f", SETTINGS, ids=IDS)
def test_reference_toml_documents_every_key(section, f):
    text = C.reference_toml()
    block = text.split(f"\n[{section}]\n", 1)[1].split("\n\n[", 1)[0]
    assert f" {f.name} = " in block or f"\n{f.name} = " in block or f"[{section}.{f.name}]" in block
    words = " ".join(line[2:] for line in block.splitlines() if line.startswith("# "))
    assert " ".join(f.metadata["doc"].replace("``", "`").split()) in words
    if f.metadata["unit"]:
        assert f"in {f.metadata['unit']}" in words


def _raises(doc, where):
    with pytest.raises(InputError) as err:
        from_dict(doc, "raw/study.toml")
    assert err.value.source == "raw/study.toml" and err.value.location == where
    return err.value.reason


# A value of the wrong type for each kind (a new kind must say how it can be wrong).
WRONG_TYPE = {
    "NUMBER": ["1.0", True, [1.0]],
    "INTEGER": [2.5, True, "3"],
    "BOOLEAN": ["yes", 1],
    "TEXT": [1, True, ["linear"]],
    "WEIGHTINGS": [{"Wk": 1}, [], 3],
    "CHANNEL_WEIGHTINGS": [["Wk"], "Wk"],
    "NAMES": ["sex", 1],
    "NUMBERS": ["1", [], [True], ["1"], 1.0],
}
# A value that is not allowed, for each kind that has allowed values (and its location below the key).
NOT_ALLOWED = {
    "TEXT": ("cubic", ""),
    "WEIGHTINGS": (["Wz"], ""),
    "CHANNEL_WEIGHTINGS": ({"seat_z": ["Wz"]}, ".seat_z"),
    "NAMES": (["shoe_size"], ""),
}
# A value of the right type breaking the key's rules, for every key that declares rules.
BREAKS_RULE = {
    "metrics.mtvv_tau_s": [0, -1.0],
    "statistics.contour_ratings": [[7], [0.25, 3]],
    "statistics.contour_reference_hz": [0, -4],
    "statistics.sensitive_accel_ms2": [0.0],
    "statistics.min_participants": [1, 0],
    "statistics.ordinal_quadrature_points": [0, -3],
    "discrepancy.occupant": ["ballast:heavy", "ballast:0", "ballast", "robot", "ballast:-5"],
    "discrepancy.bootstrap": [-1],
    "discrepancy.max_effects": [0],
}


def _kind_name(f):
    return next(n for n, k in vars(C).items() if k is f.metadata["kind"])


@pytest.mark.parametrize("section,f", SETTINGS, ids=IDS)
def test_wrong_type_is_refused_naming_the_key(section, f):
    for value in WRONG_TYPE[_kind_name(f)]:
        assert _raises({section: {f.name: value}}, f"{section}.{f.name}").startswith(("expected", "unknown")), value


@pytest.mark.parametrize("section,f", [(s, f) for s, f in SETTINGS if f.metadata["allowed"]],
                         ids=[i for i, (s, f) in zip(IDS, SETTINGS) if f.metadata["allowed"]])
def test_value_not_allowed_is_refused_and_every_allowed_one_accepted(section, f):
    bad, below = NOT_ALLOWED[_kind_name(f)]
    reason = _raises({section: {f.name: bad}}, f"{section}.{f.name}{below}")
    assert all(a in reason for a in f.metadata["allowed"])         # the error lists the valid values
    for a in f.metadata["allowed"]:
        good = {"TEXT": a, "CHANNEL_WEIGHTINGS": {"seat_z": [a]}}.get(_kind_name(f), [a])
        from_dict({section: {f.name: good}})
    if _kind_name(f) != "TEXT":                                     # a near miss of a name is suggested
        near = {"CHANNEL_WEIGHTINGS": {"seat_z": [f.metadata["allowed"][0] + "x"]}}.get(
            _kind_name(f), [f.metadata["allowed"][0] + "x"])
        assert f"did you mean '{f.metadata['allowed'][0]}'" in _raises({section: {f.name: near}},
                                                                       f"{section}.{f.name}{below}")


def test_rule_table_covers_exactly_the_keys_with_rules():
    assert set(BREAKS_RULE) == {f"{s}.{f.name}" for s, f in SETTINGS if f.metadata["rules"]}


@pytest.mark.parametrize("key", sorted(BREAKS_RULE))
def test_rule_broken_is_refused_naming_the_key(key):
    section, name = key.split(".")
    f = next(f for s, f in SETTINGS if s == section and f.name == name)
    for value in BREAKS_RULE[key]:
        typed = f.metadata["kind"].parse("", "", value, f.metadata["allowed"])     # right type: parses
        broken = [r.reason.format(value=typed) for r in f.metadata["rules"] if not r.ok(typed)]
        assert _raises({section: {name: value}}, key) == broken[0], value


@pytest.mark.parametrize("section,f", SETTINGS, ids=IDS)
def test_default_and_example_are_valid_and_round_trip(section, f):
    default = C.default_value(f)
    if default is not None:
        plain = f.metadata["kind"].plain(default)
        value = {k: list(v) for k, v in plain.items()} if isinstance(plain, dict) else (
            list(plain) if isinstance(plain, tuple) else plain)
        assert getattr(getattr(from_dict({section: {f.name: value}}), section), f.name) == default
    if f.metadata["example"] is not None:
        from_dict({section: {f.name: f.metadata["example"]}})
    assert default is not None or f.metadata["example"] is not None, "an unset default needs an example"


@pytest.mark.parametrize("section,f", SETTINGS, ids=IDS)
def test_unknown_key_suggests_the_declared_one(section, f):
    for typo in (f.name + "x", f.name[:-1]):
        reason = _raises({section: {typo: 1}}, f"{section}.{typo}")
        assert f"unknown key '{typo}'; did you mean '{f.name}'?" == reason


@pytest.mark.parametrize("section", list(C.sections()))
def test_unknown_section_suggests_the_declared_one_and_a_section_must_be_a_table(section):
    assert _raises({section[:-1]: {}}, section[:-1]) == f"unknown key '{section[:-1]}'; did you mean '{section}'?"
    assert "valid keys: " + ", ".join(sorted(C.sections())) in _raises({"zzz": {}}, "zzz")
    assert _raises({section: 1}, section) == "expected a table ([section])"


def test_rule_messages_keep_their_meaning():
    assert _raises({"discrepancy": {"bootstrap": -1}}, "discrepancy.bootstrap") == "must be at least 0"
    assert _raises({"discrepancy": {"max_effects": 0}}, "discrepancy.max_effects") == "must be at least 1"
    assert _raises({"discrepancy": {"occupant": "x"}}, "discrepancy.occupant") == \
        "'x': expected human, none or ballast:<kg>"
    assert _raises({"statistics": {"contour_ratings": [6]}}, "statistics.contour_ratings") == \
        "ratings must lie on the 0.5-5.5 scale"
    assert from_dict({"discrepancy": {"occupant": "ballast:75.5"}}).discrepancy.occupant == "ballast:75.5"
