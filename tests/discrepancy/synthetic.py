"""Template-made "measured" tables for the workflow's unit tests (test support, not the product).

These tables are made with the candidate library's own effects (:mod:`pipeline.discrepancy.candidates`),
so they test the fitting machinery (can it invert its own templates, do the outputs and paths read
right), never whether the workflow names physics it was not built from: that is the independent
reference car's job (:mod:`tests.discrepancy.refcar`).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from pipeline.discrepancy.candidates import Context, Effect, get_effect
from pipeline.discrepancy.evaluate import make_groups, predict, realise
from pipeline.dynamics.models import CORNER_PATTERNS

DEFAULT_VELOCITY_MM_S = 80.0  # characterisation protocol: 80 mm/s peak pad velocity

DEFAULT_PATHS = {   # the ETL's characterisation paths (pipeline.stages.transmissibility), per mode
    "heave": ("floor/pad", "seat/pad", "seat/floor"),
    "pitch": ("floor_pitch/pad_pitch", "floor/pad_pitch", "seat/floor_pitch", "seat_pitch/floor_pitch"),
    "roll": ("floor_roll/pad_roll", "floor/pad_roll", "seat/floor_roll", "seat_roll/floor_roll"),
}


def design(freqs, velocities_mm_s=(DEFAULT_VELOCITY_MM_S,), paths: Mapping | None = None):
    """A measured-table skeleton: every mode x path x frequency x peak pad velocity."""
    import pandas as pd

    rows = []
    for mode, ps in (paths or DEFAULT_PATHS).items():
        mean_pat = float(np.mean([abs(x) for x in CORNER_PATTERNS[mode].values()]))
        for p in ps:
            for v in velocities_mm_s:
                for f in freqs:   # mean actuator amplitude, as the ETL records it
                    rows.append({"mode": mode, "path": p, "frequency_hz": float(f),
                                 "input_amplitude_mm": v / (2 * np.pi * f) * mean_pat})
    return pd.DataFrame(rows)


def synthesise(ctx: Context, steps, skeleton, sigma: float = 0.03, seed: int = 0, n_blocks: int = 8):
    """Model magnitudes with effects ``steps`` times exp(sigma N(0,1)); coherence consistent with sigma."""
    from pipeline.discrepancy.gap import normalise

    d = normalise(skeleton.assign(magnitude=1.0))
    rm = realise(ctx, steps)
    H = predict(rm, make_groups(d, rm.asm.outputs), len(d))
    rng = np.random.default_rng(seed)
    g2 = 1.0 / (1.0 + 2 * n_blocks * sigma ** 2)
    out = skeleton.copy()
    out["magnitude"] = np.abs(H) * np.exp(sigma * rng.standard_normal(len(d)))
    out["phase_deg"] = np.degrees(np.angle(H))
    out["coherence"] = g2
    out["n_blocks"] = n_blocks
    return out


def truth_step(name: str, values, ctx: Context) -> tuple[Effect, tuple]:
    """(effect, values) that puts candidate ``name`` into a template-made truth car."""
    return get_effect(name, ctx), tuple(values)
