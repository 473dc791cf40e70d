"""Template-made "measured" tables for the workflow's unit tests (test support, not the product).

These tables are made with the candidate library's own effects (:mod:`pipeline.discrepancy.candidates`),
so they test the fitting machinery (can it invert its own templates, do the outputs and paths read
right), never whether the workflow names physics it was not built from: that is the independent
reference car's job (:mod:`tests.discrepancy.refcar`).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from pipeline.discrepancy.candidates import (CORNERS, Context, Effect, calibration_effect, get_effect,
                                             uncertain_names)
from pipeline.discrepancy.evaluate import make_groups, mode_pattern, predict, realise
from pipeline.dynamics import pad_kinematics
from pipeline.dynamics.models import CORNER_PATTERNS
from pipeline.dynamics.paths import resolve_path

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


# --------------------------------------------------------------------------- nonlinear (time-domain) truth

def time_domain_friction(ctx: Context, steps, skeleton, friction: Mapping[str, float], *, fs: float = 1000.0,
                         v0: float = 1e-3, settle_s: float = 2.5, periods: int = 4, min_window_s: float = 2.0,
                         newton: int = 2, ramp_s: float = 1.0):
    """Measured magnitudes of a car with TRUE Coulomb friction in the struts, by time-domain simulation.

    Not the fit's harmonic-balance approximation: the nonlinear model
    ``M x'' + C x' + K x + sum_j g_j F_j tanh(g_j . x' / v0) = B_k u + B_c u'``
    (``v0`` = 1 mm/s regularises the sign function) is integrated with the
    implicit average-acceleration Newmark scheme (unconditionally stable,
    no numerical damping, period error (w dt)^2/12 = 3e-4 at 20 Hz and 2 kHz)
    with ``newton`` Newton iterations per step on the friction force, all
    frequencies of one (mode, amplitude) group at once.  The input is the sine
    of the row's amplitude, faded in over ``ramp_s``; after ``settle_s`` the
    fundamental Fourier component over an integer number of periods (at least
    ``periods`` and ``min_window_s``) of each output's and reference's
    acceleration gives the transmissibility.  Only models without massless
    DOFs (ballast or no occupant; the 3-DOF human is fine too).
    ``steps``: other (linear) effects in the truth car, applied first.
    Returns ``skeleton`` with ``magnitude`` and ``phase_deg`` columns.
    """
    from pipeline.discrepancy.gap import normalise

    d = normalise(skeleton.assign(magnitude=1.0))
    rm = realise(ctx, steps)
    asm = rm.asm
    if np.any(np.diag(asm.M) == 0):
        raise ValueError("time_domain_friction needs a model without massless DOFs")
    if rm.tau > 0:
        raise ValueError("time_domain_friction does not model the top mount")
    corners = [c for c in CORNERS if c in rm.strut_g]
    G = np.array([rm.strut_g[c] for c in corners])
    Fc = np.array([float(friction.get(c, 0.0)) for c in corners])
    M, C, K = asm.M, asm.C, asm.K
    dt = 1.0 / fs
    groups = make_groups(d, asm.outputs)
    # one batch over every (mode, amplitude, frequency) channel
    pats = np.vstack([np.repeat(mode_pattern(asm, g.mode).real[None], g.f.size, axis=0) for g in groups])
    f = np.concatenate([g.f for g in groups])
    A = np.concatenate([g.amplitude_m for g in groups])
    offs = np.cumsum([0] + [g.f.size for g in groups])
    w = 2 * np.pi * f
    T_win = np.maximum(np.ceil(np.maximum(periods / f, min_window_s) * f - 1e-9) / f, 1.0 / f)
    nst = int(np.ceil((settle_s + T_win.max()) * fs)) + 1
    Fn, n = f.size, asm.n
    bk, bc = pats @ asm.B_k.T, pats @ asm.B_c.T          # (F, n)
    x = np.zeros((Fn, n)); v = np.zeros((Fn, n)); a = np.zeros((Fn, n))
    Keff0 = M + dt / 2 * C + dt * dt / 4 * K
    GG = np.einsum("ji,jk->jik", G, G)
    SX = np.zeros((Fn, n), dtype=complex)
    SU = np.zeros(Fn, dtype=complex)
    for k in range(1, nst):
        tk = k * dt
        if tk < ramp_s:
            ph = np.pi * tk / ramp_s
            env, denv, d2env = 0.5 - 0.5 * np.cos(ph), 0.5 * np.pi / ramp_s * np.sin(ph), \
                0.5 * (np.pi / ramp_s) ** 2 * np.cos(ph)
        else:
            env, denv, d2env = 1.0, 0.0, 0.0
        sn, cs = np.sin(w * tk), np.cos(w * tk)
        q = A * env * sn
        dq = A * (denv * sn + env * w * cs)
        fext = q[:, None] * bk + dq[:, None] * bc
        base_x = x + dt * v + dt * dt / 4 * a
        base_v = v + dt / 2 * a
        a_new = a
        for _ in range(newton):
            xn = base_x + dt * dt / 4 * a_new
            vn = base_v + dt / 2 * a_new
            th = np.tanh((vn @ G.T) / v0)
            R = a_new @ M.T + vn @ C.T + xn @ K.T + (Fc[None] * th) @ G - fext
            ct = Fc[None] / v0 * (1 - th * th)
            J = Keff0[None] + (dt / 2) * np.tensordot(ct, GG, axes=(1, 0))
            a_new = a_new - np.linalg.solve(J, R[..., None])[..., 0]
        x = base_x + dt * dt / 4 * a_new
        v = base_v + dt / 2 * a_new
        a = a_new
        if tk >= settle_s:
            inwin = tk < settle_s + T_win - 1e-12
            d2q = A * (d2env * sn + 2 * denv * w * cs - env * w * w * sn)
            e = np.exp(-1j * w * tk) * inwin
            SX += e[:, None] * a
            SU += e * d2q
    out_mag = np.full(len(d), np.nan)
    out_ph = np.full(len(d), np.nan)
    for gi, grp in enumerate(groups):
        sl = slice(offs[gi], offs[gi + 1])
        u_pat = pats[offs[gi]]
        kin = pad_kinematics(asm.spec.geometry or {}, dict(zip(asm.inputs, u_pat.astype(complex))))
        for idx, pos, path in grp.rows:
            o, r = resolve_path(path, grp.mode, asm.outputs)

            def amp(name):
                if name.startswith("pad_"):
                    return SU[sl] * kin[name[4:]]
                om = asm.outputs[name]
                return SX[sl] @ om.nx0 + SU[sl] * (om.nu0 @ u_pat)
            H = (amp(o) / amp(r))[pos]
            out_mag[idx], out_ph[idx] = np.abs(H), np.degrees(np.angle(H))
    res = skeleton.copy().reset_index(drop=True)
    res["magnitude"], res["phase_deg"] = out_mag, out_ph
    return res


def add_noise(table, sigma: float = 0.03, seed: int = 0, n_blocks: int = 8):
    """Multiply magnitudes by exp(sigma N(0,1)) and add the coherence that says so."""
    rng = np.random.default_rng(seed)
    out = table.copy()
    out["magnitude"] = out["magnitude"].to_numpy() * np.exp(sigma * rng.standard_normal(len(out)))
    out["coherence"] = 1.0 / (1.0 + 2 * n_blocks * sigma ** 2)
    out["n_blocks"] = n_blocks
    return out


# --------------------------------------------------------------------------- the hidden-effect suite

SUITE_FREQS = tuple(np.round(np.arange(1.0, 20.01, 0.5), 3))
SUITE_VELOCITIES = (40.0, 120.0)


def _draw(name: str, rng) -> tuple:
    u = rng.uniform
    if name == "seat_cushion_mode":
        return (u(8, 25), u(0.3, 1.5), math.exp(u(math.log(0.5), math.log(2.0))), u(0.2, 0.7), u(0.2, 0.9))
    if name == "powertrain_mode":
        return (u(60, 200), u(8, 16), u(0.05, 0.2), u(0.6, 1.3))
    if name == "tyre_damping":
        return (u(200, 800),)
    if name == "top_mount_stiffness":
        return (u(0.004, 0.02),)
    if name == "suspension_friction":
        return (u(60, 200), u(40, 150))
    if name == "parameter:damping":      # confusable with friction and with the top mount
        return (u(0.6, 0.8) if rng.random() < 0.5 else u(1.25, 1.6),)
    if name == "parameter:cushion_stiffness":   # confusable with the seat mode
        return (u(0.6, 0.85),)
    if name == "parameter:front_suspension_stiffness":
        return (u(0.7, 0.85) if rng.random() < 0.5 else u(1.2, 1.4),)
    raise ValueError(name)


SUITE_EFFECTS = ("seat_cushion_mode", "powertrain_mode", "tyre_damping", "top_mount_stiffness",
                 "suspension_friction", "parameter:damping", "parameter:cushion_stiffness")


def hidden_effect_cases(n_per_effect: int = 3, n_null: int = 10, n_negative: int = 2, seed: int = 0,
                        effects: Sequence[str] = SUITE_EFFECTS, sigma: float = 0.03) -> list[dict]:
    """Case descriptions (truth name, parameters, noise seed): effects at random strengths, nulls, controls."""
    rng = np.random.default_rng(seed)
    cases = []
    for name in effects:
        for i in range(n_per_effect):
            cases.append({"truth": name, "values": _draw(name, rng), "seed": int(rng.integers(1 << 30)),
                          "sigma": sigma})
    for i in range(n_null):
        cases.append({"truth": "none", "values": (), "seed": int(rng.integers(1 << 30)), "sigma": sigma})
    for i in range(n_negative):
        # negative controls: sensor artefacts no candidate can produce; even i: a narrow bump on one
        # path only (floor/pad, heave); odd i: a calibration gain error of one path only (seat/pad,
        # heave), inconsistent with seat/floor x floor/pad
        if i % 2 == 0:
            v = (float(rng.uniform(4, 7)), 0.25, 0.0)
        else:
            v = (0.0, float(rng.uniform(0.06, 0.12)), 1.0)
        cases.append({"truth": "negative_control", "values": v, "seed": int(rng.integers(1 << 30)),
                      "sigma": sigma})
    return cases


def case_table(case: dict, occupant: str = "ballast:51"):
    """The 'measured' table of a suite case (time-domain simulation for friction)."""
    ctx = Context(occupant)
    sk = design(SUITE_FREQS, SUITE_VELOCITIES)
    name, v = case["truth"], tuple(case["values"])
    if name == "suspension_friction":
        tab = time_domain_friction(ctx, [], sk, {"FL": v[0], "FR": v[0], "RL": v[1], "RR": v[1]})
        return add_noise(tab, case["sigma"], case["seed"])
    if name == "negative_control":
        tab = synthesise(ctx, [], sk, sigma=case["sigma"], seed=case["seed"])
        f0, h, kind = v
        if kind == 0.0:
            sel = (tab["path"] == "floor/pad") & (tab["mode"] == "heave")
            tab.loc[sel, "magnitude"] *= np.exp(h * np.exp(-0.5 * ((tab.loc[sel, "frequency_hz"] - f0) / 0.4) ** 2))
        else:
            sel = (tab["path"] == "seat/pad") & (tab["mode"] == "heave")
            tab.loc[sel, "magnitude"] *= np.exp(h)
        return tab
    steps = [] if name == "none" else [truth_step(name, v, ctx)]
    return synthesise(ctx, steps, sk, sigma=case["sigma"], seed=case["seed"])


def truth_step(name: str, values, ctx: Context) -> tuple[Effect, tuple]:
    """(effect, values) that puts ``name`` into a truth car: a candidate, or one calibration parameter."""
    pname = name.split(":", 1)[1] if name.startswith("parameter:") else None
    if pname is not None and pname in uncertain_names(ctx):
        cal = calibration_effect(ctx)
        return cal, tuple(float(values[0]) if n == pname else 1.0 for n in cal.params)
    return get_effect(name, ctx), tuple(values)
