"""The study configuration: ``study.toml`` in the raw folder, typed and validated.

One validated configuration for every stage (after MNE-BIDS-Pipeline). Every
setting is declared once, as a field of its section's dataclass below
(:func:`setting`: default, doc, kind, unit, allowed values, rules), and
everything else is derived from that declaration: the validation of
``study.toml`` (:func:`from_dict`, :func:`load`), the defaults,
:meth:`StudyConfig.as_dict` and the documented reference ``study.toml``
with every section, key, default and doc (:func:`reference_toml`, or
``python -m pipeline.config``).

An unknown section or key is an error that names the file and suggests the
nearest valid one; a value of the wrong type, outside its allowed set or
breaking one of its rules is an error naming the key.
"""

from __future__ import annotations

import copy
import inspect
import json
import re
import textwrap
import tomllib
from dataclasses import MISSING, Field, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

from pipeline.errors import InputError, did_you_mean

WEIGHTING_NAMES = ("Wk", "Wd", "We", "Wc", "Wj", "Wf")
COVARIATE_NAMES = ("weight_kg", "height_m", "age_years", "sex")
OCCUPANT_FORMS = ("human", "none", "ballast:<kg>")

DEFAULT_CHARACTERISATION_OCCUPANT = "ballast:51"
"""The characterisation's occupant unless ``[discrepancy] occupant`` says otherwise: a 51 kg rigid ballast."""


# -- kinds: how one setting's value is read from study.toml, described and exported ----------------------------


@dataclass(frozen=True)
class _Kind:
    """How a setting's value is checked and converted (``parse``), described in the reference and exported."""

    doc: str                                                # the kind in words, for the reference study.toml
    parse: Callable[[str, str, Any, tuple | None], Any]     # (source, where, value, allowed) -> typed value
    plain: Callable[[Any], Any] = lambda v: v               # the typed value in as_dict()
    table: bool = False                                     # written as a [section.key] sub-table


def _suggest(value, allowed) -> str:
    return did_you_mean(value, allowed)


def _parse_number(source, where, value, allowed):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(source, where, f"expected a number, got {value!r}")
    return float(value)


def _parse_integer(source, where, value, allowed):
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(source, where, f"expected int, got {value!r}")
    return value


def _parse_boolean(source, where, value, allowed):
    if not isinstance(value, bool):
        raise InputError(source, where, f"expected true or false, got {value!r}")
    return value


def _parse_text(source, where, value, allowed):
    if not isinstance(value, str):
        raise InputError(source, where, f"expected str, got {value!r}")
    if allowed is not None and value not in allowed:
        raise InputError(source, where, f"{value!r} is not one of {', '.join(allowed)}{_suggest(value, allowed)}")
    return value


def _weighting_list(source: str, where: str, value, allowed) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    if not isinstance(value, list) or not value:
        raise InputError(source, where, "expected a non-empty list of weighting names")
    for v in value:
        if v not in allowed:
            raise InputError(source, where,
                             f"unknown weighting '{v}' (valid: {', '.join(allowed)}){_suggest(v, allowed)}")
    return tuple(value)


def _parse_channel_weightings(source, where, value, allowed):
    if not isinstance(value, dict):
        raise InputError(source, where, "expected a table of channel = [weightings]")
    return {ch: _weighting_list(source, f"{where}.{ch}", v, allowed) for ch, v in value.items()}


def _parse_names(source, where, value, allowed):
    if not isinstance(value, list):
        raise InputError(source, where, f"expected a list, got {value!r}")
    for v in value:
        if v not in allowed:
            raise InputError(source, where, f"unknown name '{v}' (valid: {', '.join(allowed)}){_suggest(v, allowed)}")
    if len(set(value)) != len(value):
        raise InputError(source, where, "a name appears twice")
    return tuple(value)


def _parse_numbers(source, where, value, allowed):
    if not isinstance(value, list):
        raise InputError(source, where, f"expected a list, got {value!r}")
    if not value:
        raise InputError(source, where, "expected a non-empty list of numbers")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise InputError(source, where, f"expected positive numbers, got {v!r}")
    return tuple(float(v) for v in value)


NUMBER = _Kind("a number", _parse_number)
INTEGER = _Kind("an integer", _parse_integer)
BOOLEAN = _Kind("true or false", _parse_boolean)
TEXT = _Kind("a string", _parse_text)
WEIGHTINGS = _Kind('a non-empty list of weighting names (or one string "Wk,Wd")', _weighting_list)
CHANNEL_WEIGHTINGS = _Kind("a table of channel = [weighting names]", _parse_channel_weightings, plain=dict, table=True)
NAMES = _Kind("a list of distinct names (may be empty)", _parse_names, plain=list)
NUMBERS = _Kind("a non-empty list of positive numbers", _parse_numbers, plain=list)


# -- rules: what a typed value must also satisfy ------------------------------------------------------------------


@dataclass(frozen=True)
class _Rule:
    doc: str                        # the rule in the reference study.toml
    ok: Callable[[Any], bool]
    reason: str                     # the error otherwise; ``{value!r}`` is the value


POSITIVE = _Rule("> 0", lambda v: v > 0, "must be positive")


def _at_least(n: int) -> _Rule:
    return _Rule(f">= {n}", lambda v: v >= n, f"must be at least {n}")


def _ratings_on_scale(lo: float, hi: float) -> _Rule:
    return _Rule(f"each within {lo:g}-{hi:g}", lambda vs: all(lo <= v <= hi for v in vs),
                 f"ratings must lie on the {lo:g}-{hi:g} scale")


def _positive_number(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False


OCCUPANT = _Rule(" | ".join(OCCUPANT_FORMS),
                 lambda occ: occ in ("human", "none") or occ.startswith("ballast:") and _positive_number(occ[8:]),
                 "{value!r}: expected human, none or ballast:<kg>")


# -- the declaration ------------------------------------------------------------------------------------------------


def setting(default, doc: str, kind: _Kind, *, unit: str | None = None, allowed: tuple | None = None,
            rules: tuple[_Rule, ...] = (), example=None) -> Any:
    """One ``study.toml`` key, declared once: its default, doc, kind, unit, allowed values and rules.

    ``example``: a value shown (commented out) in :func:`reference_toml` where the default is unset or empty.
    """
    meta = {"doc": doc, "kind": kind, "unit": unit, "allowed": allowed, "rules": tuple(rules), "example": example}
    if isinstance(default, (dict, list, set)):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


def _section(cls: type) -> Any:
    """A ``[section]`` of study.toml: the field's name is the section's, the class's docstring its doc."""
    return field(default_factory=cls, metadata={"doc": inspect.cleandoc(cls.__doc__ or ""), "section": cls})


@dataclass(frozen=True)
class Design:
    """The rig and the vehicle (``[design]``)."""

    seat_reference_x_m: float = setting(-0.10, "Driver's seat reference point, x in vehicle coordinates.", NUMBER,
                                        unit="m")
    seat_reference_y_m: float = setting(-0.37, "Driver's seat reference point, y in vehicle coordinates "
                                        "(right-hand drive: the driver sits on the right, y < 0).", NUMBER, unit="m")


@dataclass(frozen=True)
class Metrics:
    """The metric rows: frequency weightings and MTVV (``[metrics]``, stage ``metrics``)."""

    weightings: tuple[str, ...] | None = setting(
        None, "Weightings for every channel. Unset: ISO 2631-1 Table 1 for a seated person, Wk on vertical, "
        "Wd on fore-aft and lateral, We on rotational channels.", WEIGHTINGS, allowed=WEIGHTING_NAMES,
        example=["Wk", "Wd"])
    mtvv_tau_s: float = setting(1.0, "MTVV running-RMS integration time (ISO 2631-1 6.3.1).", NUMBER, unit="s",
                                rules=(POSITIVE,))
    mtvv_method: str = setting("linear", "MTVV running RMS: linear or exponential integration (ISO 2631-1 6.3.1).",
                               TEXT, allowed=("linear", "exponential"))
    channel_weightings: dict[str, tuple[str, ...]] = setting(
        {}, "Weightings per channel (channel = [weightings]); overrides `weightings` for those channels.",
        CHANNEL_WEIGHTINGS, allowed=WEIGHTING_NAMES, example={"seat_z": ["Wk", "Wf"]})

    def for_channel(self, channel: str, quantity: str, axis: str = "z") -> tuple[str, ...]:
        """Weightings to apply to one channel (besides the unweighted row).

        Default (ISO 2631-1 Table 1 for a seated person): Wk on vertical
        linear acceleration, Wd on fore-aft and lateral, We on rotational.
        """
        if channel in self.channel_weightings:
            return self.channel_weightings[channel]
        if self.weightings is not None:
            return self.weightings
        if quantity == "angular":
            return ("We",)
        return ("Wk",) if axis == "z" else ("Wd",)


# [statistics] angular_measure -> the ratings.parquet column pitch and roll are read against
ANGULAR_MEASURES = {"seat_z": "seat_rms_ms2", "iso_equivalent": "seat_iso_equivalent_ms2",
                    "total_value": "seat_total_value_ms2"}


@dataclass(frozen=True)
class Statistics:
    """The discomfort statistics (``[statistics]``: ``pipeline.stats``, stage ``statistics``)."""

    covariates: tuple[str, ...] = setting((), "Participant covariates of the mixed models (default none).", NAMES,
                                          allowed=COVARIATE_NAMES)
    dci_accelerations_ms2: tuple[float, ...] = setting(
        (0.1, 0.16, 0.25, 0.4, 0.63, 1.0), "Discomfort against frequency at these seat RMS accelerations "
        "(thesis Figs 5.29-5.34).", NUMBERS, unit="m/s^2")
    contour_ratings: tuple[float, ...] = setting((2.0, 3.0, 4.0), "Equal-discomfort contours at these ratings.",
                                                 NUMBERS, rules=(_ratings_on_scale(0.5, 5.5),))
    contour_reference_hz: float = setting(4.0, "Contours and 1/|W(f)| are normalised at the measured frequency "
                                          "nearest this.", NUMBER, unit="Hz", rules=(POSITIVE,))
    sensitive_accel_ms2: float = setting(0.4, "The most sensitive frequency is the one with the highest mean rating "
                                         "at this seat RMS acceleration.", NUMBER, unit="m/s^2", rules=(POSITIVE,))
    min_participants: int = setting(3, "With fewer participants the mixed model is not fitted (and the report "
                                    "says so).", INTEGER, rules=(_at_least(2),))
    angular_measure: str = setting(
        "seat_z", "What pitch and roll ratings are read against (heave always uses seat_z): seat_z, the vertical "
        "seat RMS at the seat reference point; iso_equivalent, the We-weighted seat rotation times ISO 2631-1's "
        "factors (pitch 0.40, roll 0.63 m/rad); total_value, the seat's ISO 2631-1 vibration total value. The "
        "report compares all three.", TEXT, allowed=tuple(ANGULAR_MEASURES))
    ordinal_quadrature_points: int = setting(
        10, "Adaptive Gauss-Hermite points of the ordinal (cumulative-logit) mixed models' random intercept "
        "(1: the Laplace approximation; R ordinal::clmm's nAGQ).", INTEGER, rules=(_at_least(1),))


@dataclass(frozen=True)
class Discrepancy:
    """The model-measurement workflow on the characterisation (``[discrepancy]``: ``pipeline.discrepancy``)."""

    enabled: bool = setting(True, "`all` runs the workflow on the characterisation; false skips it (e.g. a rig "
                            "study of something that is not the 10-DOF car).", BOOLEAN)
    occupant: str = setting(DEFAULT_CHARACTERISATION_OCCUPANT, "The characterisation's occupant in the model.", TEXT,
                            rules=(OCCUPANT,))
    bootstrap: int = setting(19, "Parametric-bootstrap replicates of the significance threshold.", INTEGER,
                             rules=(_at_least(0),))
    max_effects: int = setting(6, "At most this many effects in an explanation (structural effects, "
                               "parameter drifts and measurement artefacts alike), found by a beam search.", INTEGER,
                               rules=(_at_least(1),))


@dataclass(frozen=True)
class StudyConfig:
    """The validated ``study.toml``: one attribute per section."""

    design: Design = _section(Design)
    metrics: Metrics = _section(Metrics)
    statistics: Statistics = _section(Statistics)
    discrepancy: Discrepancy = _section(Discrepancy)
    source: str | None = field(default=None, metadata={"doc": "The file read (None: the defaults, no file)."})

    def with_weightings(self, weightings: tuple[str, ...]) -> "StudyConfig":
        """This configuration with ``weightings`` for every channel (the ``--weightings`` option)."""
        return replace(self, metrics=replace(self.metrics, weightings=tuple(weightings), channel_weightings={}))

    def as_dict(self) -> dict:
        """Every section's settings as plain values (cache keys and provenance; ``source`` is not in it)."""
        return {name: {f.name: f.metadata["kind"].plain(getattr(getattr(self, name), f.name)) for f in fields(cls)}
                for name, cls in sections().items()}


def sections() -> dict[str, type]:
    """study.toml's sections: name -> the dataclass declaring its settings."""
    return {f.name: f.metadata["section"] for f in fields(StudyConfig) if "section" in f.metadata}


def default_value(f: Field) -> Any:
    """A declared setting's default (a fresh copy where it is mutable)."""
    return f.default if f.default is not MISSING else f.default_factory()


# -- validation -------------------------------------------------------------------------------------------------------


def _unknown(source: str, where: str, key: str, valid) -> InputError:
    hint = did_you_mean(key, valid, cutoff=0.5) or f"; valid keys: {', '.join(sorted(valid))}"
    return InputError(source, where + key, f"unknown key '{key}'{hint}")


def _parse_setting(source: str, where: str, f: Field, value) -> Any:
    meta = f.metadata
    value = meta["kind"].parse(source, where, value, meta["allowed"])
    for rule in meta["rules"]:
        if not rule.ok(value):
            raise InputError(source, where, rule.reason.format(value=value))
    return value


def parse_weightings(text: str) -> tuple[str, ...]:
    """Parse a ``--weightings Wk,Wd,We`` option."""
    return _weighting_list("--weightings", "", text, WEIGHTING_NAMES)


def from_dict(data: dict, source: str = "study.toml") -> StudyConfig:
    """Validate a parsed ``study.toml`` and build the typed configuration."""
    known = sections()
    built = {}
    for name, body in data.items():
        if name not in known:
            raise _unknown(source, "", name, known)
        if not isinstance(body, dict):
            raise InputError(source, name, "expected a table ([section])")
        settings = {f.name: f for f in fields(known[name])}
        values = {}
        for key, value in body.items():
            if key not in settings:
                raise _unknown(source, f"{name}.", key, settings)
            values[key] = _parse_setting(source, f"{name}.{key}", settings[key], value)
        built[name] = known[name](**values)
    return StudyConfig(**built, source=source)


def load(raw_dir: str | Path) -> StudyConfig:
    """Read ``raw_dir/study.toml`` if present; defaults otherwise."""
    path = Path(raw_dir) / "study.toml"
    if not path.exists():
        return StudyConfig()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(str(path), "", f"not valid TOML: {err}") from None
    return from_dict(data, str(path))


# -- the reference study.toml -----------------------------------------------------------------------------------------


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML form for {value!r}")


def _comment(text: str) -> list[str]:
    return ["# " + line for line in textwrap.wrap(text.replace("``", "`"), 100)]


def _describe(f: Field) -> str:
    meta, default = f.metadata, default_value(f)
    parts = [meta["kind"].doc]
    if meta["unit"]:
        parts.append(f"in {meta['unit']}")
    if meta["allowed"] is not None:
        parts.append("from " + ", ".join(meta["allowed"]))
    parts += [rule.doc for rule in meta["rules"]]
    shown = "unset" if default is None else _toml_value(meta["kind"].plain(default))
    return "; ".join(parts) + f"; default {shown}"


def reference_toml() -> str:
    """The documented ``study.toml``: every section and key with its doc, kind, rules and default.

    Every key is set to its default (a key whose default is unset, or a sub-table, shows a commented
    example), so the text parses and loads to the default configuration.
    """
    lines = ["# study.toml, in the raw folder: every setting with its default (pipeline.config.reference_toml()).",
             "# Every section and key is optional; an unknown one is an error."]
    for name, cls in sections().items():
        lines += ["", f"[{name}]"] + _comment(inspect.cleandoc(cls.__doc__ or ""))
        for f in sorted(fields(cls), key=lambda f: f.metadata["kind"].table):  # sub-tables after the plain keys
            meta, default = f.metadata, default_value(f)
            lines += [""] + _comment(meta["doc"]) + _comment(_describe(f))
            if meta["kind"].table:
                lines.append(f"[{name}.{f.name}]")
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in default.items()]
                lines += [f"# {_toml_key(k)} = {_toml_value(v)}" for k, v in (meta["example"] or {}).items()]
            elif default is None:
                lines.append(f"# {f.name} = {_toml_value(meta['example'])}")
            else:
                lines.append(f"{f.name} = {_toml_value(meta['kind'].plain(default))}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(reference_toml(), end="")
