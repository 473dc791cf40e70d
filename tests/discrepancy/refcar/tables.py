"""The measured transmissibility table of a case: rig protocol, truth, artefacts, noise.

Protocol: constant peak pad velocity ``v`` (mm/s); the moving pads' displacement amplitude is
``A = v / (2 pi f)``; ``input_amplitude_mm`` is the mean actuator amplitude over the four pads,
``1000 A mean|pattern|`` (pitch-roll: mean |pattern| = 1/2).  With ``case.jitter`` the achieved
level of each (mode, frequency, level) is drawn uniformly in 78-85 mm/s per 80 mm/s nominal.

Truth: the linear car's frequency response (:func:`refcar.car.frequency_response`), or with
friction the fundamental ratios of time-domain runs at the achieved levels, all runs of a table
in one batch (:func:`refcar.timedomain.sine_runs`).  Artefacts of a negative control multiply
|H| (:func:`refcar.variants.artefact_log_gain`).

Noise: ``|H| exp(sigma N(0,1))``, phase ``+ sigma N(0,1)`` rad (reported in degrees, wrapped to
(-180, 180]); coherence ``gamma^2 = 1 / (1 + 2 n_blocks sigma^2)``.  Jitter and noise come from
``numpy.random.default_rng(case.seed)``: the table is a function of the case.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from . import car
from .timedomain import sine_runs
from .variants import JITTER_MM_S, NOMINAL_VELOCITY_MM_S, Case, artefact_log_gain

COLUMNS = ["mode", "path", "frequency_hz", "magnitude", "phase_deg", "coherence", "n_blocks",
           "input_amplitude_mm"]


def pad_amplitude_m(f_hz, velocity_mm_s) -> np.ndarray:
    """Displacement amplitude (m) of a moving pad at peak velocity ``velocity_mm_s`` (mm/s), f in Hz."""
    return np.asarray(velocity_mm_s, dtype=float) * 1e-3 / (2 * np.pi * np.asarray(f_hz, dtype=float))


def input_amplitude_mm(mode: str, f_hz, velocity_mm_s) -> np.ndarray:
    """Mean actuator amplitude over the four pads (mm)."""
    return 1e3 * pad_amplitude_m(f_hz, velocity_mm_s) * np.mean(np.abs(car.MODES[mode]))


def _friction_truth(model: car.Model, runs: Sequence[tuple[str, Sequence[str], np.ndarray, np.ndarray]]) -> list:
    """Time-domain truth for several (mode, paths, f_hz (F,), velocity_mm_s (F,)) in one batch."""
    patterns = np.concatenate([np.tile(car.MODES[m], (f.size, 1)) for m, _, f, _ in runs])
    f_all = np.concatenate([f for _, _, f, _ in runs])
    amp = np.concatenate([pad_amplitude_m(f, v) for _, _, f, v in runs])
    X, U = sine_runs(model, patterns, f_all, amp).at(1)
    s = 2j * np.pi * f_all
    out, start = [], 0
    for mode, paths, f, _ in runs:
        sl = slice(start, start + f.size)
        out.append(car.paths_from_motion(model, mode, paths, X[sl], U[sl], s[sl]))
        start += f.size
    return out


def truth_frequency_response(case: Case, mode: str, paths: Sequence[str] | None = None,
                             frequencies=None, velocity_mm_s=NOMINAL_VELOCITY_MM_S) -> dict[str, np.ndarray]:
    """Complex truth transmissibility of each path (default: the case's paths of ``mode``) at
    ``frequencies`` (Hz, default the case's), no artefacts, no noise.  The peak pad velocity
    ``velocity_mm_s`` (mm/s, scalar or one per frequency) matters only with friction, whose
    truth comes from time-domain runs."""
    paths = tuple(case.paths[mode] if paths is None else paths)
    f = np.asarray(case.frequencies if frequencies is None else frequencies, dtype=float)
    model = car.build_model(case.occupant, case.effects)
    if not model.has_friction:
        return car.frequency_response(model, mode, paths, f)
    v = np.broadcast_to(np.asarray(velocity_mm_s, dtype=float), f.shape)
    return _friction_truth(model, [(mode, paths, f, v)])[0]


def measured_table(case: Case) -> pd.DataFrame:
    """The case's measured table, one row per mode x path x frequency x velocity level.

    Columns: mode, path, frequency_hz, magnitude, phase_deg (if ``case.with_phase``), coherence
    and n_blocks (if ``case.with_coherence``), input_amplitude_mm.
    """
    rng = np.random.default_rng(case.seed)
    f = np.asarray(case.frequencies, dtype=float)
    levels = np.asarray(case.velocity_levels_mm_s, dtype=float)
    shape = (len(case.modes), f.size, levels.size)
    lo, hi = (x / NOMINAL_VELOCITY_MM_S for x in JITTER_MM_S)
    achieved = levels * (rng.uniform(lo, hi, size=shape) if case.jitter else np.ones(shape))
    model = car.build_model(case.occupant, case.effects)
    truth: dict[tuple[str, str], np.ndarray] = {}   # (mode, path) -> (F, L) complex
    if model.has_friction:
        runs = [(m, case.paths[m], f, achieved[i, :, l]) for i, m in enumerate(case.modes) for l in range(levels.size)]
        results = _friction_truth(model, runs)
        for (m, paths, _, _), H in zip(runs, results):
            for p in paths:
                truth.setdefault((m, p), []).append(H[p])
        truth = {k: np.stack(v, axis=1) for k, v in truth.items()}
    else:
        for m in case.modes:
            for p, H in car.frequency_response(model, m, case.paths[m], f).items():
                truth[(m, p)] = np.repeat(H[:, None], levels.size, axis=1)

    parts = []
    for i, m in enumerate(case.modes):
        for p in case.paths[m]:
            H = truth[(m, p)]
            gain = sum((artefact_log_gain(a, m, p, f) for a in case.artefacts), np.zeros(f.size))
            parts.append(pd.DataFrame({
                "mode": m, "path": p, "frequency_hz": np.repeat(f, levels.size),
                "_lnmag": (np.log(np.abs(H)) + gain[:, None]).ravel(),
                "_phase": np.angle(H).ravel(),
                "input_amplitude_mm": input_amplitude_mm(m, f[:, None], achieved[i]).ravel()}))
    table = pd.concat(parts, ignore_index=True)
    n = len(table)
    table["magnitude"] = np.exp(table.pop("_lnmag") + case.noise * rng.standard_normal(n))
    phase = table.pop("_phase") + case.noise * rng.standard_normal(n)
    table["phase_deg"] = -((-np.degrees(phase) + 180.0) % 360.0 - 180.0)
    table["coherence"] = 1.0 / (1.0 + 2 * case.n_blocks * case.noise ** 2)
    table["n_blocks"] = case.n_blocks
    keep = [c for c in COLUMNS if (c != "phase_deg" or case.with_phase)
            and (c not in ("coherence", "n_blocks") or case.with_coherence)]
    return table[keep]
