"""The study configuration: ``study.toml`` in the raw folder, typed and validated.

One validated configuration for every stage (after MNE-BIDS-Pipeline): every
key has a type and a default; an unknown key is an error that names the file
and suggests the nearest valid key; a value of the wrong type or outside its
allowed set is an error naming the key. Example ``study.toml``::

    [design]
    seat_reference_x_m = -0.10     # driver's seat reference point, vehicle coordinates
    seat_reference_y_m = -0.37

    [metrics]
    weightings = ["Wk", "Wd"]      # for every channel (default: Wk vertical, Wd x/y, We angular)
    mtvv_tau_s = 1.0               # ISO 2631-1 6.3.1 integration time
    mtvv_method = "linear"         # or "exponential"

    [metrics.channel_weightings]   # per channel, overrides `weightings`
    seat_z = ["Wk", "Wf"]

    [statistics]
    covariates = ["weight_kg", "sex", "age_years"]  # participant covariates of the mixed models (default none)
    dci_accelerations_ms2 = [0.1, 0.16, 0.25, 0.4, 0.63, 1.0]  # discomfort against frequency at these seat RMS
    contour_ratings = [2, 3, 4]    # equal-discomfort contours at these ratings
    contour_reference_hz = 4.0     # contours and 1/|W(f)| normalised at the measured frequency nearest this
    sensitive_accel_ms2 = 0.4      # most sensitive frequency: highest mean rating at this seat RMS
    min_participants = 3           # fewer participants: the mixed model is not fitted (said so)

    [discrepancy]
    enabled = true                 # `all` runs the model-measurement workflow on the characterisation
    occupant = "ballast:51"        # human | ballast:<kg> | none
    bootstrap = 19                 # parametric-bootstrap replicates of the significance threshold
    max_effects = 3
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.errors import InputError

WEIGHTING_NAMES = ("Wk", "Wd", "We", "Wc", "Wj", "Wf")
COVARIATE_NAMES = ("weight_kg", "height_m", "age_years", "sex")


class _Names(list):
    """Schema type: a list of names, each one of the key's allowed values (may be empty)."""


class _Numbers(list):
    """Schema type: a non-empty list of positive numbers."""

# section -> key -> (type, default, allowed values or None)
_SCHEMA: dict[str, dict[str, tuple[type | tuple[type, ...], Any, tuple | None]]] = {
    "design": {
        "seat_reference_x_m": ((int, float), -0.10, None),
        "seat_reference_y_m": ((int, float), -0.37, None),
    },
    "metrics": {
        "weightings": (list, None, WEIGHTING_NAMES),
        "mtvv_tau_s": ((int, float), 1.0, None),
        "mtvv_method": (str, "linear", ("linear", "exponential")),
        "channel_weightings": (dict, {}, WEIGHTING_NAMES),
    },
    "statistics": {
        "covariates": (_Names, (), COVARIATE_NAMES),
        "dci_accelerations_ms2": (_Numbers, (0.1, 0.16, 0.25, 0.4, 0.63, 1.0), None),
        "contour_ratings": (_Numbers, (2.0, 3.0, 4.0), None),
        "contour_reference_hz": ((int, float), 4.0, None),
        "sensitive_accel_ms2": ((int, float), 0.4, None),
        "min_participants": (int, 3, None),
    },
    "discrepancy": {
        "enabled": (bool, True, None),
        "occupant": (str, "ballast:51", None),
        "bootstrap": (int, 19, None),
        "max_effects": (int, 3, None),
    },
}


@dataclass(frozen=True)
class Design:
    seat_reference_x_m: float = -0.10
    seat_reference_y_m: float = -0.37


@dataclass(frozen=True)
class Metrics:
    weightings: tuple[str, ...] | None = None  # None: Wk on linear, We on angular channels
    mtvv_tau_s: float = 1.0
    mtvv_method: str = "linear"
    channel_weightings: dict[str, tuple[str, ...]] = field(default_factory=dict)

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


@dataclass(frozen=True)
class Statistics:
    """``[statistics]``: the discomfort statistics (``pipeline.stats``, stage ``statistics``)."""
    covariates: tuple[str, ...] = ()  # mixed-model participant covariates, from COVARIATE_NAMES
    dci_accelerations_ms2: tuple[float, ...] = (0.1, 0.16, 0.25, 0.4, 0.63, 1.0)  # m/s^2, thesis Figs 5.29-5.34
    contour_ratings: tuple[float, ...] = (2.0, 3.0, 4.0)  # equal-discomfort contour levels (rating scale)
    contour_reference_hz: float = 4.0  # Hz, normalisation frequency of contours and 1/|W(f)|
    sensitive_accel_ms2: float = 0.4  # m/s^2, where the most sensitive frequency is read
    min_participants: int = 3  # a mixed model needs at least this many participants


@dataclass(frozen=True)
class Discrepancy:
    """``[discrepancy]``: the model-measurement workflow on the characterisation (``pipeline.discrepancy``)."""
    enabled: bool = True          # false: `all` skips it (e.g. a rig study of something that is not the 10-DOF car)
    occupant: str = "ballast:51"  # the characterisation's occupant: human | ballast:<kg> | none
    bootstrap: int = 19           # parametric-bootstrap replicates of the significance threshold
    max_effects: int = 3          # at most this many effects, added greedily


@dataclass(frozen=True)
class StudyConfig:
    design: Design = field(default_factory=Design)
    metrics: Metrics = field(default_factory=Metrics)
    statistics: Statistics = field(default_factory=Statistics)
    discrepancy: Discrepancy = field(default_factory=Discrepancy)
    source: str | None = None

    def with_weightings(self, weightings: tuple[str, ...]) -> "StudyConfig":
        """This configuration with ``weightings`` for every channel (the ``--weightings`` option)."""
        return replace(self, metrics=replace(self.metrics, weightings=tuple(weightings), channel_weightings={}))

    def as_dict(self) -> dict:
        return {
            "design": vars(self.design).copy(),
            "metrics": {k: (dict(v) if isinstance(v, dict) else v) for k, v in vars(self.metrics).items()},
            "statistics": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(self.statistics).items()},
            "discrepancy": vars(self.discrepancy).copy(),
        }


def _unknown(source: str, where: str, key: str, valid) -> InputError:
    near = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    hint = f"; did you mean '{near[0]}'?" if near else f"; valid keys: {', '.join(sorted(valid))}"
    return InputError(source, where + key, f"unknown key '{key}'{hint}")


def _weighting_list(source: str, where: str, value, allowed) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    if not isinstance(value, list) or not value:
        raise InputError(source, where, "expected a non-empty list of weighting names")
    for v in value:
        if v not in allowed:
            near = difflib.get_close_matches(str(v), allowed, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise InputError(source, where, f"unknown weighting '{v}' (valid: {', '.join(allowed)}){hint}")
    return tuple(value)


def _item_list(source: str, where: str, value, typ, allowed) -> tuple:
    """A ``_Names`` or ``_Numbers`` list from study.toml, validated."""
    if not isinstance(value, list):
        raise InputError(source, where, f"expected a list, got {value!r}")
    if typ is _Names:
        for v in value:
            if v not in allowed:
                near = difflib.get_close_matches(str(v), allowed, n=1)
                hint = f"; did you mean '{near[0]}'?" if near else ""
                raise InputError(source, where, f"unknown name '{v}' (valid: {', '.join(allowed)}){hint}")
        if len(set(value)) != len(value):
            raise InputError(source, where, "a name appears twice")
        return tuple(value)
    if not value:
        raise InputError(source, where, "expected a non-empty list of numbers")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise InputError(source, where, f"expected positive numbers, got {v!r}")
    return tuple(float(v) for v in value)


def parse_weightings(text: str) -> tuple[str, ...]:
    """Parse a ``--weightings Wk,Wd,We`` option."""
    return _weighting_list("--weightings", "", text, WEIGHTING_NAMES)


def from_dict(data: dict, source: str = "study.toml") -> StudyConfig:
    """Validate a parsed ``study.toml`` and build the typed configuration."""
    sections: dict[str, dict] = {}
    for name, body in data.items():
        if name not in _SCHEMA:
            raise _unknown(source, "", name, _SCHEMA)
        if not isinstance(body, dict):
            raise InputError(source, name, "expected a table ([section])")
        schema = _SCHEMA[name]
        out = {}
        for key, value in body.items():
            if key not in schema:
                raise _unknown(source, f"{name}.", key, schema)
            typ, _default, allowed = schema[key]
            where = f"{name}.{key}"
            if typ is list:
                value = _weighting_list(source, where, value, allowed)
            elif typ in (_Names, _Numbers):
                value = _item_list(source, where, value, typ, allowed)
            elif typ is dict:
                if not isinstance(value, dict):
                    raise InputError(source, where, "expected a table of channel = [weightings]")
                value = {ch: _weighting_list(source, f"{where}.{ch}", v, allowed) for ch, v in value.items()}
            elif typ is bool:
                if not isinstance(value, bool):
                    raise InputError(source, where, f"expected true or false, got {value!r}")
            else:
                if isinstance(value, bool) or not isinstance(value, typ):
                    raise InputError(source, where, f"expected {getattr(typ, '__name__', 'a number')}, got {value!r}")
                if allowed is not None and value not in allowed:
                    raise InputError(source, where, f"{value!r} is not one of {', '.join(allowed)}")
            out[key] = float(value) if typ == (int, float) else value
        sections[name] = out
    metrics = Metrics(**sections.get("metrics", {}))
    if metrics.mtvv_tau_s <= 0:
        raise InputError(source, "metrics.mtvv_tau_s", "must be positive")
    statistics = Statistics(**sections.get("statistics", {}))
    for key in ("contour_reference_hz", "sensitive_accel_ms2"):
        if getattr(statistics, key) <= 0:
            raise InputError(source, f"statistics.{key}", "must be positive")
    if statistics.min_participants < 2:
        raise InputError(source, "statistics.min_participants", "must be at least 2")
    if any(not 0.5 <= r <= 5.5 for r in statistics.contour_ratings):
        raise InputError(source, "statistics.contour_ratings", "ratings must lie on the 0.5-5.5 scale")
    disc = Discrepancy(**sections.get("discrepancy", {}))
    occ = disc.occupant
    if not (occ in ("human", "none") or occ.startswith("ballast:") and _positive_number(occ[8:])):
        raise InputError(source, "discrepancy.occupant", f"{occ!r}: expected human, none or ballast:<kg>")
    if disc.bootstrap < 0 or disc.max_effects < 1:
        raise InputError(source, "discrepancy", "bootstrap must be >= 0 and max_effects >= 1")
    return StudyConfig(design=Design(**sections.get("design", {})), metrics=metrics, statistics=statistics,
                       discrepancy=disc, source=source)


def _positive_number(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False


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
