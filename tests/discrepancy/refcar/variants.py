"""Hidden-effect classes, their structural variants and parameter ranges (with sources), and case draws.

Sources
-------
``ISSUE``: the ranges stated in the project's issue on testing the discrepancy workflow against an
independent car.  Where this module chooses a range itself it says so and why.  Textbooks named
for background (the physics, not the numbers): Gillespie, *Fundamentals of Vehicle Dynamics*
(SAE, 1992), ch. 5 "Ride"; Dixon, *The Shock Absorber Handbook* (2nd ed., Wiley, 2007);
Reimpell, Betzler, Stoll, *The Automotive Chassis* (2nd ed., Butterworth-Heinemann, 2001).

Classes and variants (parameters in SI units unless the name says otherwise)
----------------------------------------------------------------------------
- ``seat``: ``frame_under_cushion``, ``mass_carries_buttocks``, ``suspension_seat``
  (:func:`refcar.car._seat`).  Mount stiffness as a multiple of the cushion's k5 = 200 kN/m;
  damping ratio ``zeta = c / (2 sqrt(k (m_seat + m_occupant)))`` (total mount k and c; the
  occupant's mass: 51 kg ballast or the 3-DOF human's 55.2 kg).
- ``powertrain``: ``single_mount``, ``pitching_mounts`` (:func:`refcar.car._powertrain`).  Bounce
  frequency and damping ratio of the mass on its mounts with the body held still.
- ``tyre_damping``: ``equal`` (one value, all tyres), ``per_axle`` (front and rear drawn apart).
- ``top_mount``: ``damper_bush``, ``strut_mount`` (:func:`refcar.car._strut`); stiffness per strut,
  front and rear drawn apart.
- ``friction``: ``coulomb``: Coulomb force per strut, front and rear drawn apart
  (:mod:`refcar.timedomain`).
- ``drift``: one variant per parameter (:data:`DRIFT_AXLES`; not the rear roll stiffness, see
  there), ``params`` = parameter, axle, factor.

Negative controls (``Case.artefacts``, sensor artefacts no vehicle physics produces):
``bump`` (a narrow gaussian in ln|H| on one path), ``path_gain`` (calibration gain on one path),
``reference_gain`` (calibration gain of one mode's pad reference: every ``*/pad*`` path of that
mode scaled alike at every frequency, although floor/pad and the angle ratios tend to 1 as the
frequency falls).

Visibility rule
---------------
Every drawn effect must change some measured path's |H| (the case's modes, paths and
frequencies, at its lowest velocity level) by at least ``VISIBLE_X_NOISE`` = 3 times the case's
noise sigma: ``max |ln|H_with| - ln|H_without|| >= 3 sigma``.  Each effect of a pair is judged
alone.  Friction is judged with its describing-function linearisation
(:func:`refcar.timedomain.describing_function_response`); artefacts by their own size on the
frequency grid.  A draw that fails is redrawn: its parameters at every attempt, the case options
(occupant, modes, paths, noise, ...) every 10th attempt.  Nothing else is tuned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from . import car
from .car import Hidden
from .timedomain import describing_function_response

ISSUE = "project issue (ranges for the independent reference car)"
CHOSEN = "chosen here"
VISIBLE_X_NOISE = 3.0
NOMINAL_VELOCITY_MM_S = 80.0
JITTER_MM_S = (78.0, 85.0)  # achieved level around the nominal 80 mm/s (scaled for other levels)
N_BLOCKS = 8
FREQUENCIES = tuple(float(x) for x in np.round(np.arange(0.5, 20.0001, 0.5), 3))

DEFAULT_PATHS = {
    "heave": ("floor/pad", "seat/pad", "seat/floor"),
    "pitch": ("floor_pitch/pad_pitch", "floor/pad_pitch", "seat/floor_pitch", "seat_pitch/floor_pitch"),
    "roll": ("floor_roll/pad_roll", "floor/pad_roll", "seat/floor_roll", "seat_roll/floor_roll"),
    "pitch-roll": ("floor_pitch/pad_pitch", "floor_roll/pad_roll", "seat/floor"),
}
ALL_MODES = tuple(DEFAULT_PATHS)


@dataclass(frozen=True)
class Range:
    """Allowed values: the union of ``bands`` (low, high), drawn uniformly (``log``: in ln).

    A draw picks a band with equal probability, then a value in it.  ``unit``, ``source`` and
    ``why`` document it.
    """

    bands: tuple[tuple[float, float], ...]
    unit: str
    source: str
    why: str
    log: bool = False

    def draw(self, rng: np.random.Generator) -> float:
        lo, hi = self.bands[int(rng.integers(len(self.bands)))]
        if self.log:
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return float(rng.uniform(lo, hi))

    def contains(self, value: float) -> bool:
        return any(lo * (1 - 1e-12) <= value <= hi * (1 + 1e-12) for lo, hi in self.bands)


def _r(lo: float, hi: float, unit: str, source: str, why: str, log: bool = False) -> Range:
    return Range(((lo, hi),), unit, source, why, log)


SEAT_MASS = _r(3.0, 40.0, "kg", ISSUE, "a seat pan or frame with runners and mechanism")
SEAT_ZETA = _r(0.05, 0.4, "1", ISSUE, "rubber/foam mounts, lightly to moderately damped")
GYRATION = _r(0.1, 0.5, "m", ISSUE, "radius of gyration of a seat frame about its centre (pitch, roll)")
POWERTRAIN = {
    "mass_kg": _r(60.0, 250.0, "kg", ISSUE, "engine and gearbox of a small to mid-size car"),
    "bounce_hz": _r(6.0, 18.0, "Hz", ISSUE, "powertrain bounce on its rubber mounts"),
    "damping_ratio": _r(0.05, 0.3, "1", ISSUE, "rubber (low) to hydraulic (high) mounts"),
    "x_m": _r(0.5, 1.4, "m", ISSUE, "centre ahead of the CG, behind or ahead of the front axle (0.871 m)"),
}
TYRE_DAMPING = _r(100.0, 2000.0, "N s/m", ISSUE,
                  "a rolling radial tyre's vertical damping is small next to the strut dampers' "
                  "1660-4500 N s/m", True)
TOP_MOUNT = _r(0.3e6, 3e6, "N/m", ISSUE,
               "visible below 20 Hz: the bush corner frequency k_b / (2 pi c) with the front damper "
               "(4500 N s/m) runs from 10.6 Hz (0.3 MN/m) to 106 Hz (3 MN/m), so at 20 Hz the bush "
               "cuts the damper's force by a factor 2.1 to 1.02 and turns it by 62 to 11 degrees; a "
               "0.3 MN/m mount in series with the front spring (48 kN/m) leaves 86 % of its rate", True)
FRICTION = _r(20.0, 300.0, "N", ISSUE,
              "strut seal and guide friction; at 80 mm/s pad velocity the damper forces are of the order "
              "of 100-400 N, so 20-300 N ranges from a detail to stiction-dominated small motions")

RANGES: dict[str, dict[str, dict[str, Range]]] = {
    "seat": {
        "frame_under_cushion": {
            "mass_kg": SEAT_MASS,
            "stiffness_x_k5": _r(0.3, 20.0, "x k5", ISSUE + "; lower end " + CHOSEN,
                                 "overall 0.05-20 x k5 log-uniform; a frame softer than 0.3 x k5 is a "
                                 "suspension seat (that variant)", True),
            "damping_ratio": SEAT_ZETA,
            "gyration_pitch_m": GYRATION,
            "gyration_roll_m": GYRATION,
        },
        "mass_carries_buttocks": {
            "mass_kg": SEAT_MASS,
            "stiffness_x_k5": _r(0.2, 20.0, "x k5", ISSUE + "; lower end " + CHOSEN,
                                 "the mount replaces the cushion: from a soft pad to a rigid pan", True),
            "damping_ratio": SEAT_ZETA,
        },
        "suspension_seat": {
            "mass_kg": SEAT_MASS,
            "stiffness_x_k5": _r(0.05, 0.3, "x k5", ISSUE,
                                 "a soft suspension: carrying 54-95 kg (seat and occupant) it bounces at "
                                 "about 1.6-5.3 Hz", True),
            "damping_ratio": _r(0.05, 0.2, "1", ISSUE + " ('low damping ratio'); upper end " + CHOSEN,
                                "a lightly damped suspension mechanism"),
        },
    },
    "powertrain": {
        "single_mount": POWERTRAIN,
        "pitching_mounts": {
            **POWERTRAIN,
            "half_spacing_m": _r(0.15, 0.35, "m", ISSUE + " ('e.g. +-0.25 m')", "front and rear mount at x +- d"),
            "gyration_m": _r(0.15, 0.35, "m", CHOSEN,
                             "pitch radius of gyration of a 0.5-1.2 m long engine-gearbox unit (L / sqrt 12 "
                             "= 0.14-0.35 m for a uniform bar)"),
        },
    },
    "tyre_damping": {
        "equal": {"front_ns_m": TYRE_DAMPING, "rear_ns_m": TYRE_DAMPING},     # one value on all tyres
        "per_axle": {"front_ns_m": TYRE_DAMPING, "rear_ns_m": TYRE_DAMPING},  # drawn apart
    },
    "top_mount": {
        "damper_bush": {"front_n_m": TOP_MOUNT, "rear_n_m": TOP_MOUNT},
        "strut_mount": {"front_n_m": TOP_MOUNT, "rear_n_m": TOP_MOUNT},
    },
    "friction": {"coulomb": {"front_n": FRICTION, "rear_n": FRICTION}},
}

STIFFNESS_DRIFT = Range(((0.55, 0.85), (1.2, 1.8)), "x nominal", ISSUE,
                        "a stiffness or damping wrong by 15-80 %, large enough to matter against 1-5 % noise")
MASS_DRIFT = Range(((0.75, 0.9), (1.12, 1.35)), "x nominal", ISSUE,
                   "a mass or inertia wrong by 10-35 % (payload, fuel, estimated inertias), large enough "
                   "to matter against 1-5 % noise")
# drift variant (parameter) -> (axles it may take, factor range).  Not drawn: rear_roll_stiffness
# (k_trr / 2 between the rear wheels, in series with their 410 kN/m tyres): a factor of 0.55-1.8
# changes no path by more than 2.4 % (pitch-roll floor_roll/pad_roll at 14.5 Hz), below 3 x the
# smallest noise (1 %), so it could never pass the visibility rule; build_model still takes it.
DRIFT_AXLES: dict[str, tuple[tuple[str, ...], Range]] = {
    "damping": (("both", "front", "rear"), STIFFNESS_DRIFT),
    "suspension_stiffness": (("both", "front", "rear"), STIFFNESS_DRIFT),
    "tyre_stiffness": (("both", "front", "rear"), STIFFNESS_DRIFT),
    "unsprung_mass": (("front", "rear"), MASS_DRIFT),
    "pitch_inertia": (("both",), MASS_DRIFT),
    "roll_inertia": (("both",), MASS_DRIFT),
    "sprung_mass": (("both",), MASS_DRIFT),
}
RANGES["drift"] = {name: {"factor": factor} for name, (_, factor) in DRIFT_AXLES.items()}

ARTEFACT_RANGES: dict[str, dict[str, Range]] = {
    "bump": {"height": _r(0.2, 0.3, "ln|H|", ISSUE + " ('e.g. +0.25')", "a resonance of a sensor mount"),
             "centre_hz": _r(4.0, 7.0, "Hz", ISSUE, "inside the band of the body and seat modes"),
             "width_hz": _r(0.3, 0.5, "Hz", ISSUE + " ('~0.4 Hz')", "gaussian sigma: narrower than any vehicle mode")},
    "path_gain": {"gain": _r(1.06, 1.12, "x", ISSUE, "6-12 % calibration error; 'up' says x gain or / gain")},
    "reference_gain": {"gain": _r(1.06, 1.12, "x", CHOSEN + " (as path_gain)",
                                  "calibration error of one mode's pad displacement channel")},
}

CLASSES = tuple(RANGES)
VARIANTS = {cls: tuple(v) for cls, v in RANGES.items()}
ARTEFACTS = tuple(ARTEFACT_RANGES)
INCOMPATIBLE = {frozenset(("friction", "top_mount"))}  # the time-domain integrator takes no massless node
KIND_MIX = {"effect": 0.60, "pair": 0.15, "null": 0.18, "negative_control": 0.07}


@dataclass
class Case:
    """One test case: the hidden truth and how its measured table is made.

    ``effects``: hidden physical effects (none for nulls and negative controls); ``kind``:
    'effect' (one effect or a pair), 'null' or 'negative_control'; ``artefacts``: the sensor
    artefacts of a negative control; ``occupant``: 'human' or 'ballast:51'; ``modes``: rig modes
    measured; ``paths``: mode -> measured paths; ``noise``: sigma of ln|H| and of the phase (rad);
    ``with_phase``/``with_coherence``: columns present; ``velocity_levels_mm_s``: nominal peak pad
    velocities; ``jitter``: achieved level drawn per (mode, frequency, level) in 78-85 mm/s per
    80 mm/s nominal; ``frequencies`` (Hz); ``seed``: of the table's jitter and noise; ``label``:
    short description; ``n_blocks``: averaging blocks behind the coherence.
    """

    effects: list
    kind: str
    occupant: str
    modes: tuple
    paths: dict
    noise: float
    with_phase: bool
    with_coherence: bool
    velocity_levels_mm_s: tuple
    jitter: bool
    frequencies: tuple
    seed: int
    label: str = ""
    artefacts: list = field(default_factory=list)
    n_blocks: int = N_BLOCKS


# ---------------------------------------------------------------- drawing

def _draw_params(rng: np.random.Generator, cls: str, variant: str) -> dict:
    if cls == "drift":
        axles, factor = DRIFT_AXLES[variant]
        return {"parameter": variant, "axle": axles[int(rng.integers(len(axles)))], "factor": factor.draw(rng)}
    params = {name: r.draw(rng) for name, r in RANGES[cls][variant].items()}
    if (cls, variant) == ("tyre_damping", "equal"):
        params["rear_ns_m"] = params["front_ns_m"]
    return params


def _draw_artefact(rng: np.random.Generator, kind: str, modes: Sequence[str], paths: dict) -> Hidden:
    pairs = [(m, p) for m in modes for p in paths[m]]
    if kind == "reference_gain":
        with_pad = [m for m in modes if any(_is_pad_path(p) for p in paths[m])]
        params = {"mode": with_pad[int(rng.integers(len(with_pad)))]}
    else:
        mode, path = pairs[int(rng.integers(len(pairs)))]
        params = {"mode": mode, "path": path}
    for name, r in ARTEFACT_RANGES[kind].items():
        params[name] = r.draw(rng)
    if kind != "bump":
        params["up"] = bool(rng.random() < 0.5)
    return Hidden("artefact", kind, params)


def _is_pad_path(path: str) -> bool:
    return path.partition("/")[2].startswith("pad")


def _draw_options(rng: np.random.Generator) -> dict:
    occupant = "human" if rng.random() < 0.5 else "ballast:51"
    single = rng.random() < 0.2
    if single:
        modes, paths = ("heave",), {"heave": ("floor/pad",)}
        with_phase = with_coherence = False
    else:
        modes = ALL_MODES if rng.random() < 0.6 else ("heave",)
        paths = {m: DEFAULT_PATHS[m] for m in modes}
        with_phase, with_coherence = bool(rng.random() < 0.7), bool(rng.random() < 0.6)
    u = rng.random()
    levels = (80.0,) if u < 0.5 else (40.0, 120.0) if u < 0.8 else (20.0, 40.0, 80.0)
    return dict(occupant=occupant, modes=modes, paths=paths, noise=float(rng.uniform(0.01, 0.05)),
                with_phase=with_phase, with_coherence=with_coherence, velocity_levels_mm_s=levels,
                jitter=bool(rng.random() < 0.7))


def _pick_class(rng: np.random.Generator, exclude: Sequence[str] = ()) -> str:
    allowed = [c for c in CLASSES if c not in exclude and not any(frozenset((c, e)) in INCOMPATIBLE for e in exclude)]
    return allowed[int(rng.integers(len(allowed)))]


def draw_case(rng: np.random.Generator, kind: str | None = None, cls: str | None = None,
              variant: str | None = None, partner: tuple[str, str | None] | None = None,
              max_attempts: int = 400) -> Case:
    """Draw one case at random, or with its kind, effect class and variant pinned.

    ``kind``: 'effect' (one effect), 'pair' (two effects of different classes; returned with
    kind 'effect'), 'null', 'negative_control' (``variant`` then pins the artefact: 'bump',
    'path_gain', 'reference_gain'); None draws it with :data:`KIND_MIX` (or 'effect'/'pair' when
    ``cls``/``partner`` is given).  ``partner`` = (class, variant or None) pins a pair's second
    effect.  Redraws until the visibility rule (module notes) holds.
    """
    if kind is None:
        if partner is not None:
            kind = "pair"
        elif cls is not None:
            kind = "effect"
        else:
            kinds = list(KIND_MIX)
            kind = kinds[int(rng.choice(len(kinds), p=list(KIND_MIX.values())))]
    if kind not in KIND_MIX:
        raise ValueError(f"kind must be one of {list(KIND_MIX)}, got {kind!r}")
    for c, v in ([(cls, variant)] if kind != "negative_control" else []) + ([partner] if partner else []):
        if c is not None and (c not in RANGES or (v is not None and v not in RANGES[c])):
            raise ValueError(f"unknown effect {c!r}/{v!r}; classes and variants: {VARIANTS}")
    if partner and cls and (cls == partner[0] or frozenset((cls, partner[0])) in INCOMPATIBLE):
        raise ValueError(f"a pair needs two compatible classes, got {cls!r} and {partner[0]!r}")
    if kind == "negative_control" and variant is not None and variant not in ARTEFACTS:
        raise ValueError(f"unknown artefact {variant!r}; use one of {ARTEFACTS}")
    seed = int(rng.integers(2**31 - 1))
    options = _draw_options(rng)
    for attempt in range(max_attempts):
        if attempt and attempt % 10 == 0:
            options = _draw_options(rng)
        case = Case(effects=[], kind="effect" if kind == "pair" else kind, seed=seed,
                    frequencies=FREQUENCIES, **options)
        if kind in ("effect", "pair"):
            c1 = cls or _pick_class(rng, exclude=(partner[0],) if partner else ())
            specs = [(c1, variant)]
            if kind == "pair":
                c2 = partner[0] if partner else _pick_class(rng, exclude=(c1,))
                specs.append((c2, partner[1] if partner else None))
            for c, v in specs:
                v = v or VARIANTS[c][int(rng.integers(len(VARIANTS[c])))]
                case.effects.append(Hidden(c, v, _draw_params(rng, c, v)))
        elif kind == "negative_control":
            a = variant or ARTEFACTS[int(rng.integers(len(ARTEFACTS)))]
            case.artefacts.append(_draw_artefact(rng, a, case.modes, case.paths))
        if all(size >= VISIBLE_X_NOISE * case.noise for size in effect_sizes(case).values()):
            case.label = _label(case)
            return case
    raise RuntimeError(f"no visible draw in {max_attempts} attempts for kind={kind!r} cls={cls!r} variant={variant!r}")


def draw_suite(n: int, seed: int) -> list[Case]:
    """``n`` cases: ~60 % single effects spread evenly over the classes (and over each class's
    variants in turn), ~15 % pairs, ~18 % nulls, the rest (~7 %) negative controls spread over
    the artefact kinds.  Pairs first take the variants the singles missed, so with n >= 40 every
    class and variant occurs.  Deterministic from ``seed``."""
    rng = np.random.default_rng(seed)
    n_single, n_pair, n_null = round(0.60 * n), round(0.15 * n), round(0.18 * n)
    n_neg = n - n_single - n_pair - n_null
    turn = {c: 0 for c in CLASSES}
    singles = []
    for i in range(n_single):
        c = CLASSES[i % len(CLASSES)]
        singles.append((c, VARIANTS[c][turn[c] % len(VARIANTS[c])]))
        turn[c] += 1
    missing = [(c, v) for c in CLASSES for v in VARIANTS[c] if (c, v) not in singles]
    pairs = []
    for _ in range(n_pair):
        first = missing.pop(0) if missing else None
        c1 = first[0] if first else _pick_class(rng)
        second = next((m for m in missing if m[0] != c1 and frozenset((c1, m[0])) not in INCOMPATIBLE), None)
        if second is not None:
            missing.remove(second)
        pairs.append((first or (c1, None), second or (_pick_class(rng, exclude=(c1,)), None)))
    cases = [draw_case(rng, "effect", c, v) for c, v in singles]
    cases += [draw_case(rng, "pair", a[0], a[1], partner=b) for a, b in pairs]
    cases += [draw_case(rng, "null") for _ in range(n_null)]
    cases += [draw_case(rng, "negative_control", variant=ARTEFACTS[i % len(ARTEFACTS)]) for i in range(n_neg)]
    order = rng.permutation(len(cases))
    return [cases[i] for i in order]


# ---------------------------------------------------------------- sizes, labels, description

def artefact_log_gain(artefact: Hidden, mode: str, path: str, f_hz) -> np.ndarray:
    """ln of the factor the artefact multiplies |H| of (mode, path) by, at frequencies ``f_hz``."""
    f = np.asarray(f_hz, dtype=float)
    p = artefact.params
    if artefact.variant == "bump":
        hit = (mode, path) == (p["mode"], p["path"])
        return hit * p["height"] * np.exp(-0.5 * ((f - p["centre_hz"]) / p["width_hz"]) ** 2)
    if artefact.variant == "path_gain":
        hit = (mode, path) == (p["mode"], p["path"])
    elif artefact.variant == "reference_gain":
        hit = mode == p["mode"] and _is_pad_path(path)
    else:
        raise ValueError(f"unknown artefact {artefact.variant!r}")
    return np.full(f.shape, (1 if p["up"] else -1) * math.log(p["gain"]) if hit else 0.0)


def _log_magnitudes(model: car.Model, case: Case, amplitude_mm_s: float) -> dict:
    f = np.asarray(case.frequencies)
    out = {}
    for mode in case.modes:
        if model.has_friction:
            amp = amplitude_mm_s * 1e-3 / (2 * np.pi * f)
            X, U, s = describing_function_response(model, f, car.MODES[mode], amp)
            H = car.paths_from_motion(model, mode, case.paths[mode], X, U, s)
        else:
            H = car.frequency_response(model, mode, case.paths[mode], f)
        out.update({(mode, p): np.log(np.abs(h)) for p, h in H.items()})
    return out


def effect_sizes(case: Case) -> dict[str, float]:
    """Largest change of ln|H| (over the case's modes, paths, frequencies) of each hidden effect
    and artefact alone, keyed by its label; at the case's lowest velocity level."""
    sizes = {}
    if case.effects:
        level = min(case.velocity_levels_mm_s)
        base = _log_magnitudes(car.build_model(case.occupant), case, level)
        for e in case.effects:
            with_e = _log_magnitudes(car.build_model(case.occupant, [e]), case, level)
            sizes[effect_label(e)] = float(max(np.abs(with_e[k] - base[k]).max() for k in base))
    for a in case.artefacts:
        sizes[effect_label(a)] = float(max(np.abs(artefact_log_gain(a, m, p, case.frequencies)).max()
                                           for m in case.modes for p in case.paths[m]))
    return sizes


def effect_label(e: Hidden) -> str:
    """'class/variant(param=value, ...)' with 3 significant digits."""
    parts = [f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in e.params.items()]
    return f"{e.cls}/{e.variant}({', '.join(parts)})"


def _label(case: Case) -> str:
    what = {"null": "null", "negative_control": "negative control"}.get(case.kind, "effect")
    hidden = "; ".join(effect_label(e) for e in case.effects + case.artefacts)
    paths = sum(len(p) for p in case.paths.values())
    return (f"{what}{': ' + hidden if hidden else ''} | {case.occupant} | {len(case.modes)} mode(s), "
            f"{paths} path(s) | noise {case.noise:.1%} | {'/'.join(f'{v:g}' for v in case.velocity_levels_mm_s)} mm/s")


def _derived(e: Hidden, occupant: str) -> dict:
    p = e.params
    if e.cls == "seat":
        k, c = car.mount_elements(p["mass_kg"], car.occupant_mass(occupant), p["stiffness_x_k5"], p["damping_ratio"])
        return {"mount_stiffness_n_m": k, "mount_damping_ns_m": c}
    if e.cls == "powertrain":
        k, c = car.powertrain_elements(p["mass_kg"], p["bounce_hz"], p["damping_ratio"])
        return {"mount_stiffness_n_m": k, "mount_damping_ns_m": c}
    return {}


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def describe(case: Case) -> dict:
    """JSON-serialisable description of a case for reports (hidden truth included)."""
    return _plain({
        "label": case.label, "kind": case.kind, "seed": case.seed, "occupant": case.occupant,
        "effects": [{"cls": e.cls, "variant": e.variant, "params": e.params,
                     "derived": _derived(e, case.occupant)} for e in case.effects],
        "artefacts": [{"variant": a.variant, "params": a.params} for a in case.artefacts],
        "modes": case.modes, "paths": case.paths, "noise": case.noise, "with_phase": case.with_phase,
        "with_coherence": case.with_coherence, "n_blocks": case.n_blocks,
        "velocity_levels_mm_s": case.velocity_levels_mm_s, "jitter": case.jitter,
        "frequencies_hz": case.frequencies,
        "effect_sizes_x_noise": {k: v / case.noise for k, v in effect_sizes(case).items()},
    })
