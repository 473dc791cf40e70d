"""Modes, frequency responses and time responses of an assembled model.

All functions take an :class:`~pipeline.dynamics.assembly.Assembled` model
(``M x'' + C x' + K x = B_k u + B_c u'``, SI units) and are exact for the
linear model:

- :func:`natural_modes`: undamped modes, generalised symmetric eigenproblem
  ``K phi = w^2 M phi`` (thesis Eq. 3.11) by ``scipy.linalg.eigh``; massless
  junction DOFs are condensed statically first (exact without damping).
- :func:`damped_modes`: eigenvalues of the first-order state matrix.
- :func:`frf`: complex response of an output to an input pattern, all
  frequencies in one batched solve of ``(K - w^2 M + i w C) X = (B_k + i w B_c) u``.
- :func:`transmissibility`: output over input acceleration (thesis Eq. 6.3,
  6.5; Chapter 3 definitions).
- :func:`time_response`: response to sampled pad displacement histories by
  exact discretisation of the state-space model for a piecewise-polynomial
  input (quintic spline through the samples by default; cubic or first-order hold).

Mode labels come from the shapes: the kinetic energy of a mode is split over
the DOF groups ('heave', 'pitch', 'roll', 'wheel hop FL', ..., 'head', 'upper
torso', 'lower torso', 'seat/ballast'); the label is the group with the
largest share.  When two wheels of one axle share a mode (the symmetric car
has in-phase and anti-phase pairs rather than one wheel at a time) the label
names both: 'wheel hop FL+FR' (in phase) or 'wheel hop FL-FR' (anti-phase).
"""

from __future__ import annotations

import difflib
import re
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import scipy.linalg as sla
from scipy.interpolate import CubicSpline, make_interp_spline
from scipy.signal import lfilter

from .assembly import CORNERS, Assembled, pad_kinematics

KINDS = {"displacement": 0, "velocity": 1, "acceleration": 2}
HOLDS = {"quintic": 5, "cubic": 3, "foh": 1}  # input interpolation between samples -> polynomial degree


# --------------------------------------------------------------------------- inputs and checks

def frequencies(f_hz) -> np.ndarray:
    """Validate a frequency vector in Hz: 1-D, non-empty, finite, >= 0."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1:
        raise ValueError(f"frequencies must be a 1-D array, got shape {f.shape}")
    if f.size == 0:
        raise ValueError("empty frequency range: no frequencies to evaluate")
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("frequencies must be finite and >= 0 Hz")
    return f


def parse_frequency_range(text: str) -> np.ndarray:
    """Parse 'start:stop:step' (Hz, stop included) or a comma list into frequencies.

    '0.25:20:0.25' gives 0.25, 0.5, ..., 20 Hz.  An empty or reversed range,
    a non-positive step or a non-number raises ValueError saying which.
    """
    text = str(text).strip()
    if not text:
        raise ValueError("empty frequency range ''")
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
        else:
            return frequencies([float(x) for x in text.split(",") if x.strip()])
    except ValueError:
        raise ValueError(f"frequency range {text!r}: expected start:stop:step in Hz (e.g. 0.25:20:0.25) "
                         "or a comma-separated list") from None
    if step <= 0:
        raise ValueError(f"frequency range {text!r}: step must be > 0")
    if stop < start:
        raise ValueError(f"empty frequency range {text!r}: stop < start")
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    return frequencies(start + step * np.arange(n))


def _output(asm: Assembled, name: str):
    if name not in asm.outputs:
        close = difflib.get_close_matches(str(name), list(asm.outputs), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"model {asm.name!r} has no output {name!r}{hint}; outputs are: {', '.join(asm.outputs)}")
    return asm.outputs[name]


def input_vector(asm: Assembled, input_pattern: str | Mapping[str, complex]) -> tuple[str, np.ndarray]:
    """(pattern name, complex input amplitude vector over ``asm.inputs``)."""
    if isinstance(input_pattern, str):
        pats = asm.spec.patterns
        if input_pattern not in pats:
            raise ValueError(f"model {asm.name!r} has no input pattern {input_pattern!r}; "
                             f"patterns are: {', '.join(pats)}")
        name, pattern = input_pattern, pats[input_pattern]
    else:
        name, pattern = "custom", dict(input_pattern)
        bad = [k for k in pattern if k not in asm.inputs]
        if bad:
            raise ValueError(f"model {asm.name!r}: unknown inputs {bad}; inputs are {list(asm.inputs)}")
    u = np.array([complex(pattern.get(k, 0.0)) for k in asm.inputs])
    if not np.any(u):
        raise ValueError(f"input pattern {name!r} moves none of the inputs of {asm.name!r}")
    return name, u


# --------------------------------------------------------------------------- frequency domain

def dynamic_stiffness(asm: Assembled, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, s): the dynamic stiffness ``A(f) = K + s C + s^2 M`` (F, n, n) at ``s = i 2 pi f`` (F,).

    The one batched core of every frequency-domain solve (this module, the discrepancy evaluator).
    """
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return asm.K[None] + s[:, None, None] * asm.C[None] + (s * s)[:, None, None] * asm.M[None], s


def input_forces(asm: Assembled, s: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Generalised force phasors ``(B_k + s B_c) u`` (F, n) of input patterns ``U`` (m,) or (F, m), m."""
    U = np.asarray(U)
    return U @ asm.B_k.T + s[:, None] * (U @ asm.B_c.T)


def _solve(asm: Assembled, f: np.ndarray, u: np.ndarray):
    A, s = dynamic_stiffness(asm, f)
    X = np.linalg.solve(A, input_forces(asm, s, u)[..., None])[..., 0]
    return s, X, u


def frf(asm: Assembled, f_hz, input_pattern: str | Mapping[str, complex], output: str,
        kind: str = "acceleration") -> np.ndarray:
    """Complex response of ``output`` to a unit input pattern, at each frequency (Hz).

    ``input_pattern``: a pattern name of the model ('heave', 'pitch', 'roll',
    'warp', 'pitch-roll' for the full car; see ``asm.spec.patterns``) or a dict
    input name -> complex displacement amplitude (m).  ``kind``:
    'displacement' (m or rad per m of input), 'velocity' or 'acceleration'
    (multiplied by i w or -w^2).  One batched linear solve for all frequencies.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    f = frequencies(f_hz)
    om = _output(asm, output)
    _, u = input_vector(asm, input_pattern)
    s, X, u = _solve(asm, f, u)
    return om.evaluate(s, X, u) * s ** KINDS[kind]


PAD_REFERENCES = ("pad", "pad_heave", "pad_pitch", "pad_roll", "pad_warp")


def _reference_quantity(mode_name: str, out, reference: str, kin: dict) -> str:
    if reference != "pad":
        return reference[4:]
    if out.kind == "angular":
        return "pitch" if out.axis == "theta" else "roll"
    if mode_name in ("heave", "pitch", "roll", "warp"):
        return mode_name
    if mode_name == "custom" and abs(kin["heave"]) > 1e-12:
        return "heave"
    raise ValueError(f"transmissibility of linear output {out.name!r} for input {mode_name!r}: "
                     "the pad reference is ambiguous; pass reference='pad_heave', 'pad_pitch' or 'pad_roll'")


def transmissibility(asm: Assembled, f_hz, mode: str | Mapping[str, complex], output: str,
                     reference: str = "pad") -> np.ndarray:
    """Complex transmissibility: output acceleration over reference acceleration.

    Thesis definitions (Chapter 3, Eq. 6.3-6.5): both at the same frequency,
    so the ratio equals the displacement ratio, which also gives the static
    limit at f = 0.  ``reference``:

    - 'pad' (default): the pad motion, by output kind - an angular output
      (body pitch or roll, rad) over the pad pitch or roll angle (rad/rad); a
      linear output (m) over the mean pad vertical motion in heave (m/m), over
      the pad pitch or roll angle in pitch or roll (m/rad, as in Figures 3.16,
      3.20), over the warp amplitude in warp; for a dict pattern, over its mean
      pad motion (pitch-roll has none: name the reference).  Pad angles follow
      :func:`~pipeline.dynamics.assembly.pad_kinematics`.
    - 'pad_heave', 'pad_pitch', 'pad_roll', 'pad_warp': that pad quantity.
    - another output name (e.g. 'floor'): output over that output, e.g. seat
      re floor.
    """
    f = frequencies(f_hz)
    out = _output(asm, output)
    name, u = input_vector(asm, mode)
    s, X, u = _solve(asm, f, u)
    y = out.evaluate(s, X, u)
    if reference not in PAD_REFERENCES and reference in asm.outputs:
        r = asm.outputs[reference].evaluate(s, X, u)
    else:
        if reference not in PAD_REFERENCES:
            close = difflib.get_close_matches(str(reference), list(PAD_REFERENCES) + list(asm.outputs), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown reference {reference!r}{hint}: use one of {', '.join(PAD_REFERENCES)} "
                             f"or an output of {asm.name!r} ({', '.join(asm.outputs)})")
        kin = pad_kinematics(asm.spec.geometry or {}, dict(zip(asm.inputs, u)))
        q = _reference_quantity(name, out, reference, kin)
        r0 = kin[q]
        if not np.isfinite(r0) or abs(r0) < 1e-12:
            raise ValueError(f"input {name!r} of model {asm.name!r} has no pad {q} motion to refer {output!r} to")
        r = np.full(f.size, r0)
    if np.any(np.abs(r) == 0):
        raise ValueError(f"reference {reference!r} does not move at some frequency; transmissibility undefined")
    return y / r


def find_peak(fun, f_lo: float, f_hi: float, step: float = 0.01) -> tuple[float, float]:
    """Largest value of a real function of frequency on [f_lo, f_hi]: (f_peak, value).

    Grid search at ``step`` Hz refined by bounded scalar minimisation.
    """
    from scipy.optimize import minimize_scalar

    grid = np.arange(f_lo, f_hi + step / 2, step)
    vals = np.asarray(fun(grid), dtype=float)
    i = int(np.argmax(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda x: -float(np.asarray(fun(np.array([x])))[0]), bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-6})
        if -res.fun >= vals[i]:
            return float(res.x), float(-res.fun)
    return float(grid[i]), float(vals[i])


# --------------------------------------------------------------------------- modes

def _group_key(label: str) -> str:
    return "ke_" + re.sub(r"[^0-9a-zA-Z]+", "_", label).strip("_")


def _label_mode(energy: np.ndarray, shape: np.ndarray, labels: Sequence[str], dofs: Sequence[str]):
    groups: dict[str, float] = {}
    for e, lab in zip(energy, labels):
        groups[lab] = groups.get(lab, 0.0) + float(e)
    order = sorted(groups, key=groups.get, reverse=True)
    g1 = order[0]
    label, share = g1, groups[g1]
    if len(order) > 1:
        g2 = order[1]
        if g1.startswith("wheel hop ") and g2.startswith("wheel hop ") and groups[g2] >= 0.25:
            c1, c2 = g1.split()[-1], g2.split()[-1]
            if c1 in CORNERS and c2 in CORNERS and CORNERS.index(c2) < CORNERS.index(c1):
                c1, c2 = c2, c1
            z1 = shape[labels.index(f"wheel hop {c1}")]
            z2 = shape[labels.index(f"wheel hop {c2}")]
            label = f"wheel hop {c1}{'+' if np.real(z1 * np.conj(z2)) >= 0 else '-'}{c2}"
            share = groups[g1] + groups[g2]
    return label, share, groups


def natural_modes(asm: Assembled) -> pd.DataFrame:
    """Undamped natural frequencies and mode shapes (Eq. 3.11).

    Columns: ``mode`` (1..), ``frequency_hz``, ``label`` (from the shape, see
    module doc), ``dominant_dof``, ``participation`` (kinetic-energy share of
    the labelled group), one ``ke_<group>`` column per DOF group (shares sum
    to 1) and one ``shape_<dof>`` column per DOF (displacements in m or rad,
    scaled so the dominant DOF is +1).
    """
    Mdiag = np.diag(asm.M)
    a = Mdiag > 0
    q = ~a
    K = asm.K
    if q.any():
        Kqq, Kqa = K[np.ix_(q, q)], K[np.ix_(q, a)]
        T = -np.linalg.solve(Kqq, Kqa)
        Kc = K[np.ix_(a, a)] + K[np.ix_(a, q)] @ T
    else:
        Kc = K
    w2, Va = sla.eigh(Kc, np.diag(Mdiag[a]))
    X = np.zeros((asm.n, w2.size))
    X[a] = Va
    if q.any():
        X[q] = T @ Va
    freq = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    rows = []
    group_names = list(dict.fromkeys(asm.dof_labels))
    for j in range(w2.size):
        e = Mdiag * X[:, j] ** 2
        e = e / e.sum()
        d = int(np.argmax(e))
        shape = X[:, j] / X[d, j]
        label, share, groups = _label_mode(e, shape, asm.dof_labels, asm.dofs)
        row = {"mode": j + 1, "frequency_hz": freq[j], "label": label, "dominant_dof": asm.dofs[d],
               "participation": share}
        row.update({_group_key(g): groups.get(g, 0.0) for g in group_names})
        row.update({f"shape_{dof}": shape[i] for i, dof in enumerate(asm.dofs)})
        rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- state space

def _state_space(asm: Assembled) -> dict:
    """First-order model with state s = [x_a, v_a, x_q] (massive DOFs a, massless q).

    Massless rows give x_q' = Cqq^-1 (B_kq u + B_cq u' - K_qa x_a - K_qq x_q - C_qa v_a).
    Returns A, Bu, Bv and maps from (s, u, u', u'') to displacement X,
    velocity V and acceleration of every DOF:
    X = PX s; V = PV s + QVu u + QVv u'; Acc = PA s + QAu u + QAv u' + QAw u''.
    """
    cache = asm.__dict__.setdefault("_cache", {})
    if "ss" in cache:
        return cache["ss"]
    Mdiag = np.diag(asm.M)
    a = np.where(Mdiag > 0)[0]
    q = np.where(Mdiag == 0)[0]
    na, nq, m, n = a.size, q.size, len(asm.inputs), asm.n
    N = 2 * na + nq
    K, C, Bk, Bc = asm.K, asm.C, asm.B_k, asm.B_c
    ix = np.ix_
    # rows of x_q' in terms of s, u, u'
    Rq = np.zeros((nq, N))
    Squ = np.zeros((nq, m))
    Sqv = np.zeros((nq, m))
    if nq:
        Cqq = C[ix(q, q)]
        if np.linalg.matrix_rank(Cqq) < nq:
            names = ", ".join(asm.dofs[i] for i in q)
            raise ValueError(f"model {asm.name!r}: massless junction(s) {names} need damping for a "
                             "time-domain model (C_qq singular)")
        Ci = np.linalg.inv(Cqq)
        Rq[:, :na] = -Ci @ K[ix(q, a)]
        Rq[:, na:2 * na] = -Ci @ C[ix(q, a)]
        Rq[:, 2 * na:] = -Ci @ K[ix(q, q)]
        Squ, Sqv = Ci @ Bk[q], Ci @ Bc[q]
    Mi = 1.0 / Mdiag[a]
    Ra = np.zeros((na, N))
    Ra[:, :na] = -K[ix(a, a)]
    Ra[:, na:2 * na] = -C[ix(a, a)]
    Ra[:, 2 * na:] = -K[ix(a, q)]
    Caq = C[ix(a, q)]
    Ra = Mi[:, None] * (Ra - Caq @ Rq)
    Sau = Mi[:, None] * (Bk[a] - Caq @ Squ)
    Sav = Mi[:, None] * (Bc[a] - Caq @ Sqv)
    A = np.zeros((N, N))
    A[:na, na:2 * na] = np.eye(na)
    A[na:2 * na] = Ra
    A[2 * na:] = Rq
    Bu = np.vstack([np.zeros((na, m)), Sau, Squ])
    Bv = np.vstack([np.zeros((na, m)), Sav, Sqv])
    PX = np.zeros((n, N))
    PX[a, np.arange(na)] = 1.0
    PX[q, 2 * na + np.arange(nq)] = 1.0
    PV = np.zeros((n, N))
    PV[a, na + np.arange(na)] = 1.0
    PV[q] = Rq
    QVu = np.zeros((n, m))
    QVv = np.zeros((n, m))
    QVu[q], QVv[q] = Squ, Sqv
    PA = np.zeros((n, N))
    QAu = np.zeros((n, m))
    QAv = np.zeros((n, m))
    QAw = np.zeros((n, m))
    PA[a], QAu[a], QAv[a] = Ra, Sau, Sav
    if nq:  # d/dt (Rq s + Squ u + Sqv u')
        PA[q], QAu[q], QAv[q], QAw[q] = Rq @ A, Rq @ Bu, Rq @ Bv + Squ, Sqv
    ss = dict(A=A, Bu=Bu, Bv=Bv, PX=PX, PV=PV, QVu=QVu, QVv=QVv, PA=PA, QAu=QAu, QAv=QAv, QAw=QAw,
              N=N, m=m)
    cache["ss"] = ss
    return ss


def damped_modes(asm: Assembled) -> pd.DataFrame:
    """Damped modes from the eigenvalues lambda of the state matrix.

    Columns: ``mode``, ``frequency_hz`` = |lambda|/2 pi (undamped natural
    frequency of the pair), ``damped_frequency_hz`` = |Im lambda|/2 pi,
    ``damping_ratio`` = -Re lambda/|lambda|, ``kind`` ('oscillatory' for a
    complex pair, reported once; 'overdamped' for a real eigenvalue, e.g. the
    relaxation of a massless junction), ``label`` (largest kinetic-energy share
    of the eigenvector, m |x|^2; for a real eigenvalue massless junctions count
    k |x|^2/|lambda|^2).
    """
    ss = _state_space(asm)
    lam, vec = np.linalg.eig(ss["A"])
    X = ss["PX"] @ vec
    Mdiag, Kdiag = np.diag(asm.M), np.diag(asm.K)
    rows = []
    for j in np.argsort(np.abs(lam)):
        lj = lam[j]
        if lj.imag < -1e-9 * abs(lj):
            continue
        osc = lj.imag > 1e-9 * abs(lj)
        x = X[:, j]
        # kinetic energy of the masses; a real (first-order) mode also weighs massless junctions by
        # k |x|^2 / |lambda|^2 (same units), so a junction's own relaxation is labelled by it
        e = np.where(Mdiag > 0, Mdiag, 0.0 if osc else Kdiag / max(abs(lj), 1e-12) ** 2) * np.abs(x) ** 2
        e = e / e.sum() if e.sum() > 0 else e
        label, share, _ = _label_mode(e, x, asm.dof_labels, asm.dofs)
        rows.append({"frequency_hz": abs(lj) / (2 * np.pi), "damped_frequency_hz": abs(lj.imag) / (2 * np.pi),
                     "damping_ratio": -lj.real / abs(lj) if abs(lj) > 0 else 1.0,
                     "kind": "oscillatory" if osc else "overdamped", "label": label, "participation": share})
    df = pd.DataFrame(rows).sort_values("frequency_hz", kind="stable").reset_index(drop=True)
    df.insert(0, "mode", np.arange(1, len(df) + 1))
    return df


def _output_system(asm: Assembled, outputs: Sequence[str], kind: str) -> dict:
    """Extended state matrices and output rows: y = Cy s_ext + Du u + Dv u' + Dw u''."""
    key = ("out", tuple(outputs), kind)
    cache = asm.__dict__.setdefault("_cache", {})
    if key in cache:
        return cache[key]
    ss = _state_space(asm)
    N, m = ss["N"], ss["m"]
    maps = [_output(asm, o) for o in outputs]
    junctions = [om for om in maps if om.d1 > 0]
    Ne = N + len(junctions)
    A = np.zeros((Ne, Ne))
    A[:N, :N] = ss["A"]
    Bu = np.zeros((Ne, m))
    Bv = np.zeros((Ne, m))
    Bu[:N], Bv[:N] = ss["Bu"], ss["Bv"]
    pad = lambda M_: np.hstack([M_, np.zeros((M_.shape[0], Ne - N))]) if M_.ndim == 2 else M_
    PX, PV, PA = (pad(ss[k]) for k in ("PX", "PV", "PA"))
    QVu, QVv, QAu, QAv, QAw = (ss[k] for k in ("QVu", "QVv", "QAu", "QAv", "QAw"))
    Cy = np.zeros((len(maps), Ne))
    Du = np.zeros((len(maps), m))
    Dv = np.zeros((len(maps), m))
    Dw = np.zeros((len(maps), m))
    j = N
    p = KINDS[kind]
    for i, om in enumerate(maps):
        if om.d1 == 0:
            if p == 0:
                Cy[i], Du[i] = om.nx0 @ PX, om.nu0
            elif p == 1:
                Cy[i], Du[i], Dv[i] = om.nx0 @ PV, om.nx0 @ QVu, om.nx0 @ QVv + om.nu0
            else:
                Cy[i], Du[i], Dv[i] = om.nx0 @ PA, om.nx0 @ QAu, om.nx0 @ QAv
                Dw[i] = om.nx0 @ QAw + om.nu0
            Cy[i] /= om.d0
            Du[i] /= om.d0
            Dv[i] /= om.d0
            Dw[i] /= om.d0
            continue
        # junction state qj: d1 qj' + d0 qj = nx0 X + nx1 V + nu0 u + nu1 u'
        rs = (om.nx0 @ PX + om.nx1 @ PV) / om.d1
        rs[j] = -om.d0 / om.d1
        ru = (om.nx1 @ QVu + om.nu0) / om.d1
        rv = (om.nx1 @ QVv + om.nu1) / om.d1
        A[j], Bu[j], Bv[j] = rs, ru, rv
        if p == 0:
            Cy[i, j] = 1.0
        elif p == 1:
            Cy[i], Du[i], Dv[i] = rs, ru, rv
        else:  # qj'' = (nx0 V + nx1 Acc + nu0 u' + nu1 u'' - d0 qj') / d1
            Cy[i] = (om.nx0 @ PV + om.nx1 @ PA - om.d0 * rs) / om.d1
            Du[i] = (om.nx0 @ QVu + om.nx1 @ QAu - om.d0 * ru) / om.d1
            Dv[i] = (om.nx0 @ QVv + om.nx1 @ QAv + om.nu0 - om.d0 * rv) / om.d1
            Dw[i] = (om.nx1 @ QAw + om.nu1) / om.d1
        j += 1
    out = dict(A=A, Bu=Bu, Bv=Bv, Cy=Cy, Du=Du, Dv=Dv, Dw=Dw, Ne=Ne, m=m)
    cache[key] = out
    return out


def _discretise(A: np.ndarray, Bu: np.ndarray, Bv: np.ndarray, T: float, order: int):
    """Exact discretisation for an input polynomial of degree ``order`` on each step.

    Augmented state [s, u, u', ..., u^(order)] with the chain u^(k)' = u^(k+1):
    expm of the augmented matrix times T gives s_{k+1} = Phi s_k + sum_j G_j u^(j)_k.
    """
    N, m = Bu.shape
    Z = np.zeros((N + (order + 1) * m,) * 2)
    Z[:N, :N] = A
    Z[:N, N:N + m] = Bu
    Z[:N, N + m:N + 2 * m] = Bv
    for k in range(order):
        r = N + k * m
        Z[r:r + m, r + m:r + 2 * m] = np.eye(m)
    E = sla.expm(Z * T)
    Phi = E[:N, :N]
    G = [E[:N, N + k * m:N + (k + 1) * m] for k in range(order + 1)]
    return Phi, G


def _modal(Phi: np.ndarray):
    """Modes of the (real) Phi for the modal recursion, or None if ill-conditioned.

    Keeps one eigenvalue of each complex-conjugate pair (weight 2: the state is
    real, so the pair contributes 2 Re(v xi)) and every real eigenvalue
    (weight 1).
    """
    lam, V = np.linalg.eig(Phi)
    if np.linalg.cond(V) >= 1e8:
        return None
    Vi = np.linalg.inv(V)
    keep = lam.imag >= 0
    weight = np.where(lam.imag[keep] > 0, 2.0, 1.0)
    return lam[keep], V[:, keep] * weight, Vi[keep]


def _recursion(Phi: np.ndarray, modal, s0: np.ndarray, D: np.ndarray, Gs: np.ndarray,
               Cy: np.ndarray) -> np.ndarray:
    """Outputs Cy s_k for s_{k+1} = Phi s_k + Gs^T D_k (k = 0..n-2), s_0 given: (n, outputs).

    With Phi = V diag(lam) V^-1 each mode is a first-order recursion run by
    scipy.signal.lfilter, and the outputs are read from the modal states
    directly; a plain loop over the samples if the eigenvectors are
    ill-conditioned.  ``D`` (n-1, q) holds the input derivatives at the start
    of each step, ``Gs`` (q, N) their discrete input matrix.
    """
    n = D.shape[0] + 1
    if modal is not None:
        lam, V, Vi = modal
        r = np.empty((lam.size, n), dtype=complex)
        r[:, 0] = Vi @ s0
        r[:, 1:] = (Vi @ Gs.T) @ D.T  # modal forcing; first column = initial state
        # keep decaying modes out of subnormal floats (x86 handles them ~100x slower): the
        # offset adds at most 1e-280/(1-|lam|) to a modal state, far below any output's precision
        r += 1e-280
        for i, li in enumerate(lam):
            r[i] = lfilter([1.0], [1.0, -li], r[i])
        return ((Cy @ V) @ r).real.T
    W = D @ Gs
    S = np.empty((n, s0.size))
    S[0] = s0
    for k in range(n - 1):
        S[k + 1] = Phi @ S[k] + W[k]
    return S @ Cy.T


def time_response(asm: Assembled, pad_displacements, fs: float, outputs: Sequence[str] | None = None,
                  kind: str = "acceleration", hold: str = "quintic") -> dict[str, np.ndarray]:
    """Response of the model to sampled input displacement histories.

    ``pad_displacements``: (n, 4) in m, columns FL, FR, RL, RR (the half-car
    models use FL and RL), or (n, len(asm.inputs)) in the order of
    ``asm.inputs``; for the stand-alone human models (n,) or (n, 1), the floor.
    ``fs``: sample rate in Hz (200 on the rig).  Returns output name -> (n,)
    array of ``kind`` ('acceleration' in m/s^2 or rad/s^2 by default) at the
    sample instants.

    The input between samples is an interpolating spline through the samples:
    ``hold='quintic'`` (default) or ``'cubic'`` (displacement, velocity and
    acceleration continuous, so outputs with a direct input-acceleration term,
    such as a pad or a massless junction on a damper, are defined), or
    ``'foh'`` (first-order hold on displacement: velocity piecewise constant,
    taken at a sample as the mean of the two adjacent slopes).  The
    state-space model is discretised exactly for that piecewise-polynomial
    input (matrix exponential of the state matrix augmented with the chain of
    input derivatives), so the result is exact for the interpolated input.
    For a sampled sine the interpolation error is, relative, about
    (2 pi f/fs)^4/200 for the states with 'cubic' (1e-4 at 15 Hz and 200 Hz)
    and smaller with 'quintic'; the input acceleration itself is within 1e-4
    at 15 Hz with 'quintic' but 2 % with 'cubic'; 'foh' is low by about
    (2 pi f/fs)^2/12 (1.8 % at 15 Hz).  The system starts at rest in static
    equilibrium with the first sample.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {list(HOLDS)}, got {hold!r}")
    fs = float(fs)
    if not np.isfinite(fs) or fs <= 0:
        raise ValueError(f"sample rate must be > 0 Hz, got {fs}")
    u = np.asarray(pad_displacements, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    m = len(asm.inputs)
    if u.ndim != 2:
        raise ValueError(f"pad displacements must be (n, {m}) or (n, 4), got shape {u.shape}")
    if u.shape[1] == 4 and m != 4 and all(k in CORNERS for k in asm.inputs):
        u = u[:, [CORNERS.index(k) for k in asm.inputs]]
    if u.shape[1] != m:
        raise ValueError(f"model {asm.name!r} has inputs {list(asm.inputs)}: need (n, {m}) "
                         f"displacements, got shape {u.shape}")
    if u.shape[0] < 2:
        raise ValueError("need at least two samples")
    if not np.all(np.isfinite(u)):
        raise ValueError("pad displacements contain NaN or infinite values")
    outputs = list(outputs) if outputs is not None else [o for o in asm.outputs]
    osys = _output_system(asm, outputs, kind)
    T = 1.0 / fs
    n = u.shape[0]
    order = min(HOLDS[hold], n - 1 if (n - 1) % 2 else n - 2)  # a spline of degree k needs k + 1 samples
    key = ("disc", tuple(outputs), kind, fs, order)
    cache = asm.__dict__.setdefault("_cache", {})
    if key not in cache:
        Phi, G = _discretise(osys["A"], osys["Bu"], osys["Bv"], T, order)
        cache[key] = Phi, np.hstack(G).T, _modal(Phi)
    Phi, Gs, modal = cache[key]
    t = np.arange(n) * T
    if order == 3:  # CubicSpline (not-a-knot) gives the piecewise coefficients directly
        c = CubicSpline(t, u, axis=0).c  # (4, n-1, m): u = c0 tau^3 + c1 tau^2 + c2 tau + c3
        Dk = np.hstack([c[3], c[2], 2 * c[1], 6 * c[0]])
        du = np.vstack([c[2], c[2][-1:] + 2 * c[1][-1:] * T + 3 * c[0][-1:] * T ** 2])
        d2u = np.vstack([2 * c[1], 2 * c[1][-1:] + 6 * c[0][-1:] * T])
    elif order > 1:
        sp = make_interp_spline(t, u, k=order, axis=0)
        D = [u] + [sp(t, p) for p in range(1, order + 1)]  # right derivatives at the samples
        Dk = np.hstack([d[:-1] for d in D])
        du, d2u = D[1], D[2]
    else:
        slope = np.diff(u, axis=0) / T
        Dk = np.hstack([u[:-1], slope])
        du = np.vstack([slope[:1], (slope[:-1] + slope[1:]) / 2, slope[-1:]]) if n > 2 else np.vstack([slope, slope])
        d2u = None
        bad = [o for o, row in zip(outputs, osys["Dw"]) if np.any(row)]
        if bad:
            raise ValueError(f"outputs {bad} of {asm.name!r} depend directly on the input acceleration, "
                             "which a first-order hold does not define; use hold='quintic' or 'cubic'")
    try:
        s0 = np.linalg.solve(osys["A"], -osys["Bu"] @ u[0])
    except np.linalg.LinAlgError:
        s0 = np.linalg.lstsq(osys["A"], -osys["Bu"] @ u[0], rcond=None)[0]
    Y = _recursion(Phi, modal, s0, Dk, Gs, osys["Cy"]) + u @ osys["Du"].T + du @ osys["Dv"].T
    if d2u is not None:
        Y += d2u @ osys["Dw"].T
    return {o: Y[:, i] for i, o in enumerate(outputs)}
