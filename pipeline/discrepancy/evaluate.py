"""The augmented model's transmissibility at every measured point: realise the effects, solve, read the paths.

:func:`realise` applies (effect, values) steps to the baseline description and
assembles it (:mod:`pipeline.dynamics.assembly`); :func:`predict` solves
``(K + s C + s^2 M + sum_j dZ_j(s) g_j g_j^T) X = (B_k + s B_c) u``, ``s = i w``,
for every frequency of the measured table in one batched solve (the core is
:func:`pipeline.dynamics.response.dynamic_stiffness`), ``dZ_j`` being a
strut's extra impedance: the top mount's exact elimination, and the
describing stiffness of Coulomb friction through its mount (a Jenkins
element), found per frequency and amplitude by Newton's method on its fixed
point in the struts' extension amplitudes (warm-started from the last
solution held in a :class:`FrictionStarts` the caller owns).  A measurement's
calibration gain (:func:`reference_factor`) multiplies the rows it reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from pipeline.dynamics import (JenkinsElement, assemble, describing_stiffness, describing_stiffness_slope,
                               jenkins_sine_response, pad_kinematics)
from pipeline.dynamics.models import CORNER_PATTERNS
from pipeline.dynamics.paths import resolve_path
from pipeline.dynamics.response import dynamic_stiffness, input_forces

from .candidates import CORNERS, FRICTION_MOUNT, Context, is_over_pads

FRICTION_ITERATIONS = 30

@dataclass
class Realised:
    """An assembled augmented model plus its strut impedance modifications."""

    asm: object
    strut_g: dict            # corner -> gradient over the DOFs of the strut's relative displacement
    strut_c: dict            # corner -> damper c of the strut (N s/m)
    strut_k: dict = field(default_factory=dict)   # corner -> strut spring k (N/m)
    tau: dict = field(default_factory=dict)   # corner -> damper-bush time constant c/k_tm (s)
    tau_strut: dict = field(default_factory=dict)   # corner -> whole-strut top mount time constant c/k_b (s)
    friction: dict = field(default_factory=dict)   # corner -> Coulomb slip force (N)
    k_mount: float = FRICTION_MOUNT   # N/m, the stiffness in series with the friction's slider


def realise(ctx: Context, steps: Sequence[tuple[Effect, Sequence[float]]]) -> Realised:
    """Apply the (effect, values) steps to the baseline spec (parameter scales first) and assemble."""
    spec = ctx.spec
    ordered = sorted(steps, key=lambda s: 0 if s[0].name.startswith("parameter:") else 1)
    tau, tau_strut, friction, k_mount = {}, {}, {}, FRICTION_MOUNT
    for eff, vals in ordered:
        if eff.apply is not None:
            spec = eff.apply(spec, tuple(vals), ctx)
        if eff.strut is not None:
            st = eff.strut(tuple(vals), ctx)
            for c, t in st.get("tau", {}).items():
                tau[c] = tau.get(c, 0.0) + t
            for c, t in st.get("tau_strut", {}).items():
                tau_strut[c] = tau_strut.get(c, 0.0) + t
            for c, F in st.get("friction", {}).items():
                friction[c] = friction.get(c, 0.0) + F
            k_mount = st.get("k_mount", k_mount)
    asm = assemble(spec)
    g, cs, ks = {}, {}, {}
    for con in spec.connections:
        if con.name.startswith("suspension_"):
            c = con.name.split("_", 1)[1]
            g[c], cs[c], ks[c] = asm.point_gradient(con.b)[0] - asm.point_gradient(con.a)[0], con.c, con.k
    positive = lambda d: {k: v for k, v in d.items() if v > 0}
    return Realised(asm, g, cs, ks, positive(tau), positive(tau_strut), positive(friction), k_mount)


# --------------------------------------------------------------------------- prediction

@dataclass
class Group:
    """Rows of the measured table sharing a mode and an amplitude group: one batched solve."""

    mode: str
    amp: str
    f: np.ndarray                # unique frequencies (Hz)
    amplitude_m: np.ndarray      # pad corner displacement amplitude per frequency (m)
    rows: list                   # (row indices, frequency indices, path)
    u: np.ndarray | None = None  # (F, 4) measured pad pattern per frequency, FL FR RL RR, per amplitude_m
    _kin: dict | None = field(default=None, repr=False)   # pad kinematics of u per frequency (cached)
    _nominal: tuple | None = field(default=None, repr=False)  # (key, nominal pattern per frequency) (cached)


def make_groups(data, outputs) -> list[Group]:
    """Group the rows of a normalised measured table (see :func:`pipeline.discrepancy.gap.normalise`)."""
    groups = []
    for (mode, amp), sub in data.groupby(["mode", "amp"], sort=True):
        f, inv = np.unique(sub["frequency_hz"].to_numpy(float), return_inverse=True)
        amp_mm = np.zeros(f.size)
        np.maximum.at(amp_mm, inv, sub["input_amplitude_mm"].to_numpy(float))
        rows = []
        for path, ps in sub.groupby("path", sort=True):
            resolve_path(path, mode, outputs)   # fail early on a path the model cannot read
            pos = np.searchsorted(f, ps["frequency_hz"].to_numpy(float))
            rows.append((ps.index.to_numpy(), pos, str(path)))
        # input_amplitude_mm is the mean actuator amplitude (ETL); the pattern's corner amplitude is
        # that over the mean |pattern| (1 for heave/pitch/roll, 1/2 for pitch-roll: two pads still)
        pat = CORNER_PATTERNS.get(str(mode), {"x": 1})
        scale = float(np.mean([abs(v) for v in pat.values()]))
        amplitude_m = amp_mm / 1000.0 / scale
        groups.append(Group(str(mode), str(amp), f, amplitude_m, rows, _measured_pattern(sub, inv, f, amplitude_m)))
    return groups


PAD_PATTERN_COLUMNS = tuple(f"pad_accel_{part}_{c}_ms2" for c in CORNERS for part in ("re", "im"))


def _measured_pattern(sub, inv, f, amplitude_m) -> np.ndarray | None:
    """The pads' measured displacement phasors (ETL pad_accel_* columns) per frequency, per amplitude_m.

    None (the nominal pattern is used) unless every row of the group has all four corners.
    """
    if not all(c in sub.columns for c in PAD_PATTERN_COLUMNS):
        return None
    a = sub[list(PAD_PATTERN_COLUMNS)].to_numpy(float)
    if not np.all(np.isfinite(a)):
        return None
    acc = np.zeros((f.size, len(CORNERS)), dtype=complex)
    acc[inv] = a[:, 0::2] + 1j * a[:, 1::2]            # every row of a run carries the same pattern
    w = 2 * np.pi * f
    disp = acc / (-(w * w))[:, None]                    # displacement phasor, m
    return disp / amplitude_m[:, None]


def group_pattern(asm, grp: Group) -> np.ndarray:
    """(F, m) input pattern per frequency over ``asm.inputs``: measured where known, else the nominal one.

    The same array object for the same inputs and pattern (its kinematics are cached on it)."""
    if grp.u is not None and tuple(asm.inputs) == CORNERS:
        return grp.u
    nominal = mode_pattern(asm, grp.mode)
    key = (tuple(asm.inputs), nominal.tobytes())
    if grp._nominal is None or grp._nominal[0] != key:
        grp._nominal = (key, np.repeat(nominal[None], grp.f.size, axis=0))
    return grp._nominal[1]


def _group_kinematics(asm, grp: Group, U: np.ndarray) -> dict:
    """Pad heave (m), pitch and roll (rad) of each frequency's pattern (cached on the group)."""
    if grp._kin is None or grp._kin["U"] is not U:
        geo = asm.spec.geometry or {}
        per = [pad_kinematics(geo, dict(zip(asm.inputs, row))) for row in U]
        grp._kin = {"U": U, **{k: np.array([p[k] for p in per]) for k in ("heave", "pitch", "roll", "warp")}}
    return grp._kin


def mode_pattern(asm, mode: str) -> np.ndarray:
    """The model's nominal input pattern of a rig mode over ``asm.inputs`` (complex, per unit)."""
    pat = asm.spec.patterns[mode]
    return np.array([complex(pat.get(k, 0.0)) for k in asm.inputs])


def _system(rm: Realised, f: np.ndarray):
    """A(f) (F, n, n) with the strut modifications except friction; s; strut gradients."""
    A, s = dynamic_stiffness(rm.asm, f)
    corners = [c for c in CORNERS if c in rm.strut_g]
    G = np.array([rm.strut_g[c] for c in corners])            # (j, n)
    GG = np.einsum("ji,jk->jik", G, G)                         # (j, n, n)
    if any(rm.tau.get(c, 0.0) > 0 or rm.tau_strut.get(c, 0.0) > 0 for c in corners):
        # the strut's impedance, spring k beside damper c, replaced exactly: a damper bush
        # k_tm = c / tau in series with the damper, then a top mount k_b = c / tau_s under the whole strut
        cj = np.array([rm.strut_c[c] for c in corners])[None]
        kj = np.array([rm.strut_k[c] for c in corners])[None]
        tj = np.array([rm.tau.get(c, 0.0) for c in corners])[None]
        ts = np.array([rm.tau_strut.get(c, 0.0) for c in corners])[None]
        sw = s[:, None]
        z = kj + sw * cj / (1 + sw * tj)
        kb = cj / np.where(ts > 0, ts, 1.0)
        z = np.where(ts > 0, z * kb / (z + kb), z)
        dZ = z - (kj + sw * cj)                                  # (F, j)
        A = A + np.tensordot(dZ, GG, axes=(1, 0))
    return A, s, corners, G, GG


class FrictionStarts(dict):
    """The friction solver's last fixed point per (mode, amplitude group, frequencies, struts): a fit's
    evaluations differ by small steps, so Newton then needs one or two iterations instead of five or six.
    Owned by the caller (one per problem), so results depend on that problem's calls only."""

    LIMIT = 256

    def remember(self, key, value) -> None:
        if len(self) > self.LIMIT:
            self.clear()
        self[key] = value


def solve_group(rm: Realised, grp: Group, tol: float = 1e-6, starts: FrictionStarts | None = None):
    """Complex DOF responses X (F, n) per unit pattern, s (F,), pattern u (friction: at the group's amplitudes)."""
    asm = rm.asm
    u = group_pattern(asm, grp)                                 # (F, m)
    A, s, corners, G, GG = _system(rm, grp.f)
    rhs = input_forces(asm, s, u)
    if not rm.friction:
        return np.linalg.solve(A, rhs[..., None])[..., 0], s, u
    Fc = np.array([rm.friction.get(c, 0.0) for c in corners])[None]      # (1, j)
    amp = grp.amplitude_m[:, None]                                        # (F, 1)
    floor = math.log(1e-12)

    def target(X):  # ln of each strut's extension amplitude for the current response
        return np.maximum(np.log(np.maximum(np.abs(X @ G.T) * amp, 1e-300)), floor)

    # warm start from the last fixed point of this group (the answer is the same to tol); without one,
    # from the response with the struts free (the one solve a warm start saves: Newton's first
    # iteration solves again either way)
    key = (grp.mode, grp.amp, grp.f.tobytes(), tuple(corners))
    last = starts.get(key) if starts is not None else None
    if last is not None and last.shape == (len(s), len(corners)):
        l = last
    else:
        l = target(np.linalg.solve(A, rhs[..., None])[..., 0])
    # fixed point l = L(l) in l = ln a (per frequency and strut), the element's describing stiffness
    # Z_j(a_j) added across strut j, by Newton's method: with Af X = rhs, dX/dl_j = -Af^-1 g_j Z'_j x_j
    # (Z' = a dZ/da), so dL_i/dl_j = Re(conj(x_i) dx_i/dl_j)/|x_i|^2, x_i = g_i . X, from one extra
    # solve with the strut gradients as right-hand sides
    nj = len(corners)
    eye = np.eye(nj)[None]
    for _ in range(FRICTION_ITERATIONS):
        a = np.exp(l)
        Z = describing_stiffness(a, Fc, rm.k_mount)
        Af = A + np.tensordot(Z, GG, axes=(1, 0))
        sol = np.linalg.solve(Af, np.concatenate([rhs[..., None], np.repeat(G.T[None], len(s), 0)], axis=2))
        X, Y = sol[..., 0], sol[..., 1:]                          # (F, n), (F, n, j)
        x = X @ G.T                                                # (F, j)
        L = target(X)
        g = L - l
        if np.max(np.abs(g)) < tol:
            break
        GY = np.einsum("in,fnj->fij", G, Y)                        # g_i . Af^-1 g_j
        dx = -GY * (describing_stiffness_slope(a, Fc, rm.k_mount) * x)[:, None, :]   # dx_i/dl_j
        dL = np.real(np.conj(x)[:, :, None] * dx) / np.maximum(np.abs(x) ** 2, 1e-300)[:, :, None]
        dL = dL * (L > floor + 1e-9)[:, :, None]
        step = np.linalg.solve(eye - dL, g[..., None])[..., 0]
        l = l + np.clip(step, -2.0, 2.0)
    if starts is not None:
        starts.remember(key, l)
    return X, s, u


def _linear_solves(rm: Realised, groups: Sequence[Group]) -> dict:
    """Linear model: one batched solve over every distinct frequency, each group's pattern a column.

    Returns (mode, amp) -> (X (F, n), s (F,), pattern (F, m)) for each group.
    """
    asm = rm.asm
    fu = np.unique(np.concatenate([g.f for g in groups]))
    A, s, *_ = _system(rm, fu)
    pats = [group_pattern(asm, g) for g in groups]
    rhs = np.zeros((fu.size, asm.n, len(groups)), dtype=complex)
    for j, (g, U) in enumerate(zip(groups, pats)):
        pos = np.searchsorted(fu, g.f)
        rhs[pos, :, j] = input_forces(asm, s[pos], U)
    X = np.linalg.solve(A, rhs)                                 # (F, n, groups)
    return {(g.mode, g.amp): (X[np.searchsorted(fu, g.f), :, j], s[np.searchsorted(fu, g.f)], U)
            for j, (g, U) in enumerate(zip(groups, pats))}


def _fill_rows(out: np.ndarray, asm, grp: Group, ev) -> None:
    """Each path of the group: output over reference, ``ev(name)`` giving a named response per frequency."""
    for idx, pos, path in grp.rows:
        o, r = resolve_path(path, grp.mode, asm.outputs)   # an effect may add outputs (seat_pitch)
        out[idx] = (ev(o) / ev(r))[pos]


def _evaluator(asm, grp: Group, u: np.ndarray, response):
    """``ev(name)``: pad kinematics for ``pad_*`` names, else ``response(name)``, cached."""
    kin = _group_kinematics(asm, grp, u)
    cache = {}

    def ev(name):
        if name not in cache:
            cache[name] = kin[name[4:]] if name.startswith("pad_") else response(name)
        return cache[name]
    return ev


def predict(rm: Realised, groups: Sequence[Group], n_rows: int, starts: FrictionStarts | None = None) -> np.ndarray:
    """Complex model transmissibility at each row of the measured table (row order)."""
    out = np.full(n_rows, np.nan + 0j)
    asm = rm.asm
    lin = _linear_solves(rm, groups) if not rm.friction else None
    for grp in groups:
        X, s, u = lin[(grp.mode, grp.amp)] if lin is not None else solve_group(rm, grp, starts=starts)
        _fill_rows(out, asm, grp, _evaluator(asm, grp, u, lambda name: asm.outputs[name].evaluate(s, X, u)))
    return out


def calibration_rows(d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of a normalised table, what :func:`reference_factor` reads: its mode, its path and
    whether that path is over the pads (:func:`.candidates.is_over_pads`); computed once per table."""
    modes, paths = d["mode"].astype(str).to_numpy(), d["path"].astype(str).to_numpy()
    return modes, paths, np.array([is_over_pads(p) for p in paths], dtype=bool)


def reference_factor(steps, modes: np.ndarray, paths: np.ndarray, over_pads: np.ndarray) -> np.ndarray | None:
    """The factor the steps' calibration gains (effects with ``sensor``:
    :func:`.candidates.calibration_candidates`) multiply the predicted |H| of each row by, None when no
    step is one: a reference gain ``(mode, 'pad')`` divides the rows of that mode over the pads, a path
    gain ``(mode, path)`` multiplies that path's rows; 1 elsewhere.

    ``modes``, ``paths``, ``over_pads``: per row, its rig mode, its path (``response/reference``) and
    whether that path's reference is the pads (:func:`calibration_rows`)."""
    out = None
    for e, v in steps:
        if e.sensor is None:
            continue
        mode, signal = e.sensor
        out = np.ones(modes.size) if out is None else out
        if signal == "pad":
            out[(modes == mode) & over_pads] /= float(v[0])
        else:
            out[(modes == mode) & (paths == signal)] *= float(v[0])
    return out


def time_domain_fs(k_mount: float) -> float:
    """Integration rate (Hz) for Jenkins elements of stiffness ``k_mount`` (N/m): 1 kHz below about
    2e7 N/m, then rising with sqrt(k) up to 4 kHz (the return mapping's stick/slip switch is first
    order in the step, and its error grows with the stiffness that a sticking strut switches in;
    measured against the reference car's rigid Coulomb struts: 1 kHz at 1e8 N/m doubles the error of
    3 kHz; the force iteration contracts by about ``k h^2 / (2 m)``, 0.3 at 3e8 N/m (the candidate's
    bound), 4 kHz and a 35 kg wheel)."""
    return 1000.0 * float(np.clip(round(math.sqrt(k_mount / 1e7)), 1, 4))


def predict_time_domain(rm: Realised, groups: Sequence[Group], n_rows: int, fs: float | None = None) -> np.ndarray:
    """The transmissibility at each row as a rig would measure it on the model with friction: the first
    harmonic of steady sine runs integrated in the time domain (:func:`pipeline.dynamics.jenkins_sine_response`,
    every group's frequencies in one batch), where :func:`predict` uses the describing function.

    Top mounts (``tau``, ``tau_strut``) are frequency-domain impedances with no time-domain form here:
    a model with them is rejected (``ValueError``); see :func:`friction_defect`."""
    if rm.tau or rm.tau_strut:
        raise ValueError("the time-domain prediction takes no top mount (a frequency-domain impedance)")
    asm = rm.asm
    cons = {c.name: c for c in asm.spec.connections}
    els = [JenkinsElement(f"friction_{c}", cons[f"suspension_{c}"].a, cons[f"suspension_{c}"].b,
                          rm.friction.get(c, 0.0), rm.k_mount) for c in CORNERS if f"suspension_{c}" in cons]
    pats = [group_pattern(asm, g) for g in groups]
    P = np.concatenate([g.amplitude_m[:, None] * U for g, U in zip(groups, pats)])
    f = np.concatenate([g.f for g in groups])
    names = sorted({o for g in groups for _, _, path in g.rows for o in resolve_path(path, g.mode, asm.outputs)
                    if not o.startswith("pad_")})
    Y = jenkins_sine_response(asm, els, P, f, names, fs=time_domain_fs(rm.k_mount) if fs is None else fs)
    out = np.full(n_rows, np.nan + 0j)
    start = 0
    for g, U in zip(groups, pats):
        sl = slice(start, start + g.f.size)
        _fill_rows(out, asm, g, _evaluator(asm, g, U, lambda name, sl=sl, g=g: Y[name][sl] / g.amplitude_m))
        start += g.f.size
    return out


def friction_defect(rm: Realised, groups: Sequence[Group], n_rows: int, starts: FrictionStarts | None = None) -> np.ndarray:
    """The describing function's error at this model: the time domain's transmissibility over the
    describing function's (complex, per row; 1 without friction).

    Multiplied onto :func:`predict` of models near this one it is a defect correction (the cheap model
    corrected by the exact one's difference at the current estimate; iterated, the fit converges to a
    point where the corrected and the time-domain models agree).  Top mounts are left out of both
    predictions: the correction is the friction's, on the car without them."""
    if not rm.friction:
        return np.ones(n_rows, dtype=complex)
    bare = replace(rm, tau={}, tau_strut={})
    return predict_time_domain(bare, groups, n_rows) / predict(bare, groups, n_rows, starts)
