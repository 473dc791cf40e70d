"""A SIMULATED four-post-rig study: raw Dynosoft exports and rating sheets from documented physics.

The original study's raw data is not public.  :func:`write_study` writes the
raw folder the pipeline reads (``docs/formats/``): ``dynosoft/characterisation/*.xml``
(empty car with a 51 kg bag on the driver's seat; heave, pitch, roll and
pitch-roll; 0.25-20 Hz step 0.25; 10 s with 2 s fades; 80 mm/s peak pad
velocity, capped by the stroke), ``dynosoft/<participant>/*.xml`` (the
rating-sheet design: five target seat magnitudes per frequency, 17 s, 2 s
fades), ``ratings/<participant>.csv``, ``participants.csv``, ``SIMULATED.txt``
and ``simulation_truth.json`` (every parameter; no analysis stage reads it).

Physics: the truth car of :mod:`pipeline.simulate.truth` (10-DOF model +
seat frame, powertrain, hub, strut friction, servo-tracking pads).  Every run
is integrated in the time domain, fades included, by
:func:`pipeline.dynamics.friction.jenkins_time_response`: the linear car
exactly (state space), the struts' Coulomb friction (a slider in series with
each top mount) step by step at 1 kHz (``SUBSTEPS`` per sample), for the
actual pad displacement ``Re(P_c env(t) exp(i w t))`` (raised-cosine fades);
so the exports carry the friction's harmonics and its amplitude dependence.
Pad accelerometers read
the analytic second derivative of that displacement, the displacement
feedback the displacement; the SD 2210 triangles read the floor (body) and the
cushion (seat surface plus the seat frame's rotation) at their positions.
Noise: white, ``acc_noise_g`` on every accelerometer, ``disp_noise_mm`` on
displacements; accelerometers clip at ``range_g``.  Characterisation runs are
at 80 mm/s peak pad velocity (the thesis's protocol), or at each of
``characterisation_levels`` (``simulate-study --characterisation-levels 40,80``).

Exposures: the pad amplitude that makes the seat's (unweighted, steady) RMS
at the seat reference point equal to the target is found from the truth car's
input-output behaviour at that frequency and amplitude, with the friction in
its describing-function approximation (the operator's calibration:
:func:`pipeline.simulate.truth.linearise`), then set by the operator within
``operator.amplitude_error``; a cell whose commanded amplitude exceeds the
rig's velocity limit (180 mm/s heave, 160 mm/s pitch and roll) or stroke
(75 mm) is not presented and not on the sheet.  Ratings:
:mod:`pipeline.simulate.psychophysics`.

Randomness: every run draws from its own generator seeded by (seed, test id),
so a file's bytes depend only on the seed and the run; the study is
deterministic for a given seed and participant count.
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import math
import time
import zlib
from importlib import resources
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from pipeline import __version__
from pipeline.dynamics import assemble
from pipeline.dynamics.friction import element_gradients, jenkins_time_response
from pipeline.errors import InputError
from pipeline.io.layout import new_raw_folder
from pipeline.io.dynosoft import G, make_export, standard_channel_specs, write_export

from . import psychophysics as psy
from .truth import (CORNERS, commanded_pattern, describing_fixed_point, load_truth_params, mode_table,
                    occupant_masses, pad_amplitudes, strut_friction, truth_spec, with_describing)

FS = 200.0
SUBSTEPS = 5            # integration steps per sample: the friction is integrated at 1 kHz
BANNER = ("SIMULATED DATA (pipeline.simulate.study): generated from a documented truth car and "
          "psychophysical model; these are not measurements of any car or any person.")
LEVELS = {"heave": (0.10, 0.25, 0.40, 0.63, 1.00), "pitch": (0.10, 0.16, 0.25, 0.40, 0.63),
          "roll": (0.10, 0.16, 0.25, 0.40, 0.63)}
EXPOSURE_FREQUENCIES = {"heave": tuple(float(f) for f in range(1, 16)),
                        "pitch": (1.75,) + tuple(float(f) for f in range(3, 16)),
                        "roll": tuple(float(f) for f in range(2, 16))}
CHARACTERISATION_MODES = ("heave", "pitch", "roll", "pitch-roll")
CHARACTERISATION_HZ = tuple(round(0.25 * k, 2) for k in range(1, 81))
VELOCITY_LIMIT_MM_S = {"heave": 180.0, "pitch": 160.0, "roll": 160.0, "pitch-roll": 160.0}
STROKE_MM = 75.0
CHAR_VELOCITY_MM_S = 80.0
CHAR_DURATION_S, EXPOSURE_DURATION_S, RAMP_S = 10.0, 17.0, 2.0
BALLAST_KG = 51.0
SEAT_REFERENCE = (-0.10, -0.37)


# --------------------------------------------------------------------------- helpers

def _rng(seed: int, *key) -> np.random.Generator:
    words = [int(seed) & 0xFFFFFFFF] + [zlib.crc32(str(k).encode()) for k in key]
    return np.random.default_rng(words)


def actuator_gains(seed: int, params: Mapping) -> dict[str, float]:
    """Per-corner servo gain (1 + e), fixed for the study by the seed."""
    rng = _rng(seed, "actuator-gains")
    return {c: float(1.0 + rng.normal(0.0, params["actuator"]["gain_error_sd"])) for c in CORNERS}


def people(n: int) -> list[dict]:
    rows = list(csv.DictReader(resources.files("pipeline.simulate").joinpath("participants.csv")
                               .read_text().splitlines()))
    if not 1 <= n <= len(rows):
        raise InputError("--participants", "", f"must be between 1 and {len(rows)}, got {n}")
    return rows[:n]


def envelope(n: int, ramp_s: float, fs: float = FS, duration_s: float | None = None):
    """Raised-cosine fade in and out: (env, env', env'') at ``n`` samples at ``fs`` (Hz); the fade
    out ends at ``duration_s`` (s; default ``n / fs``, the run's length at the rig's rate)."""
    t = np.arange(n) / fs
    dur = n / fs if duration_s is None else float(duration_s)
    e, d1, d2 = np.ones(n), np.zeros(n), np.zeros(n)
    if ramp_s > 0:
        a = math.pi / ramp_s
        for mask, tau, sgn in ((t < ramp_s, t, 1.0), (t > dur - ramp_s, dur - t, -1.0)):
            e[mask] = 0.5 * (1 - np.cos(a * tau[mask]))
            d1[mask] = sgn * 0.5 * a * np.sin(a * tau[mask])
            d2[mask] = 0.5 * a * a * np.cos(a * tau[mask])
    return e, d1, d2


def char_id(mode: str, f: float, velocity_mm_s: float = 80.0) -> str:
    """Trial id of a characterisation run; a level other than the protocol's 80 mm/s is named (``-V40``)."""
    tail = "" if velocity_mm_s == CHAR_VELOCITY_MM_S else f"-V{velocity_mm_s:g}"
    return f"CHAR-{mode}-{f:05.2f}Hz{tail}"


def exposure_id(pid: str, mode: str, f: float, level: int) -> str:
    return f"{pid}-{mode}-{f:05.2f}Hz-L{level}"


def _phases(mode: str) -> dict[str, tuple[float, float]]:
    pat = commanded_pattern(mode)
    return {c: (abs(pat[c]), 0.0 if pat[c] >= 0 else 180.0) for c in CORNERS}


def characterisation_amplitude(f: float, velocity_mm_s: float = CHAR_VELOCITY_MM_S) -> float:
    """Corner amplitude (mm): the peak pad velocity (80 mm/s by default), capped by the stroke."""
    return min(velocity_mm_s / (2 * math.pi * f), STROKE_MM)


def within_limits(mode: str, f: float, amplitude_mm: float) -> tuple[bool, str]:
    v = 2 * math.pi * f * amplitude_mm
    if v > VELOCITY_LIMIT_MM_S[mode]:
        return False, f"velocity {v:.0f} mm/s > {VELOCITY_LIMIT_MM_S[mode]:.0f} mm/s"
    if amplitude_mm > STROKE_MM:
        return False, f"stroke {amplitude_mm:.1f} mm > {STROKE_MM:.0f} mm"
    return True, ""


class TruthCar:
    """The truth car for one occupant, with the friction linearisation per run."""

    def __init__(self, params: Mapping, gains: Mapping[str, float], occupant: str, weight_kg: float | None = None,
                 friction: bool = True):
        self.params, self.gains, self.occupant, self.weight = params, gains, occupant, weight_kg
        self.friction = friction
        self.base = assemble(truth_spec(params, occupant, weight_kg))
        self.elements = strut_friction(params, self.base.spec, friction)
        self._G = element_gradients(self.base, self.elements)
        self._warm: dict = {}
        specs = standard_channel_specs()
        self.specs = specs
        self.sx, self.sy = self.base.spec.parameters["seat_x"], self.base.spec.parameters["seat_y"]

    def linearised(self, mode: str, f: float, amplitude_mm: float):
        """(assembled car with the friction's describing stiffness, stiffness per corner, pads) for a
        steady sine; successive calls at one (mode, frequency) start from the last fixed point."""
        pads = pad_amplitudes(mode, f, amplitude_mm, self.params, self.gains)
        if not self.friction:
            return self.base, {c: 0j for c in CORNERS}, pads
        key = (mode, round(f, 9))
        # 1e-4: the operator's calibration needs no more (the setting itself is off by up to 3 %)
        d, amp = describing_fixed_point(self.base, self.elements, self._G, f, pads,
                                        int(self.params["friction"]["iterations"]), self._warm.get(key), tol=1e-4)
        self._warm[key] = amp
        return with_describing(self.base, self._G, d, f), dict(zip(CORNERS, (complex(v) for v in d))), pads

    def seat_rms(self, mode: str, f: float, amplitude_mm: float) -> float:
        """Steady seat vertical RMS (m/s^2) at the reference point, noise-free, friction linearised."""
        from pipeline.dynamics.response import frf
        asm, _, pads = self.linearised(mode, f, amplitude_mm)
        return abs(frf(asm, [f], pads, "seat", "acceleration")[0]) / math.sqrt(2)

    def amplitude_for(self, mode: str, f: float, target_rms: float) -> float:
        """Commanded corner amplitude (mm) giving the target seat RMS (input-output behaviour).

        The seat RMS grows with the amplitude but not in proportion (friction): a
        fixed-point step from the linear estimate, then a bracketed root (brentq in
        log amplitude) of seat_rms(A) = target, to 1e-6 relative.
        """
        from scipy.optimize import brentq

        a = target_rms / (self.seat_rms(mode, f, 1.0) / 1.0)
        g = lambda la: math.log(self.seat_rms(mode, f, math.exp(la)) / target_rms)  # noqa: E731
        lo = hi = math.log(a)
        glo = ghi = g(lo)
        step = math.log(1.5)
        for _ in range(60):
            if glo <= 0 <= ghi:
                break
            if glo > 0:
                lo -= step
                glo = g(lo)
            if ghi < 0:
                hi += step
                ghi = g(hi)
        else:  # pragma: no cover - seat RMS not monotonic over 1.5^60
            raise RuntimeError(f"no amplitude gives seat RMS {target_rms} m/s^2 ({mode}, {f} Hz)")
        if glo == 0:
            return math.exp(lo)
        if ghi == 0:
            return math.exp(hi)
        return math.exp(brentq(g, lo, hi, xtol=1e-7, rtol=1e-7))

    def runs(self, items: Sequence[tuple[str, float, float, float, np.random.Generator]], ramp_s: float = RAMP_S
             ) -> list[tuple[dict[str, np.ndarray], dict]]:
        """SI signals of the 14 standard channels and run facts for a batch of runs of this car.

        ``items``: (mode, frequency Hz, commanded corner amplitude mm, duration s, generator) per
        run, every run of one duration.  The actual pad displacement
        ``Re(P_c env(t) exp(i w t))`` is integrated at ``FS * SUBSTEPS`` (1 kHz) with the struts'
        Jenkins friction (:func:`pipeline.dynamics.friction.jenkins_time_response`) through the
        whole run, fades included, and every ``SUBSTEPS``-th sample kept.  Facts: steady seat RMS
        (noise-free, m/s^2), pad amplitudes, and per strut the largest friction force (N) and the
        share of the steady part spent sliding.
        """
        durations = {round(it[3], 9) for it in items}
        if len(durations) != 1:
            raise ValueError(f"one duration per batch, got {sorted(durations)}")
        duration_s = items[0][3]
        n = int(round(duration_s * FS))
        nf = (n - 1) * SUBSTEPS + 1
        t, tf = np.arange(n) / FS, np.arange(nf) / (FS * SUBSTEPS)
        e, d1, d2 = envelope(n, ramp_s)
        ef = envelope(nf, ramp_s, FS * SUBSTEPS, duration_s=n / FS)[0]
        disp_f, disp, acc, pads_all = [], [], [], []
        for mode, f, amp, _, _ in items:
            pads = pad_amplitudes(mode, f, amp, self.params, self.gains)
            w = 2 * math.pi * f
            P = np.array([pads[c] for c in CORNERS])
            carrier = np.exp(1j * w * t)
            disp.append(np.real(P[None, :] * (e * carrier)[:, None]))
            acc.append(np.real(P[None, :] * ((d2 + 2j * w * d1 - w * w * e) * carrier)[:, None]))
            disp_f.append(np.real(P[None, :] * (ef * np.exp(1j * w * tf))[:, None]))
            pads_all.append(pads)
        names = ["floor", "floor_pitch", "floor_roll", "seat", "seat_frame_pitch", "seat_frame_roll"]
        U = np.stack(disp_f)[:, :, [CORNERS.index(k) for k in self.base.inputs]]
        res = jenkins_time_response(self.base, U, FS * SUBSTEPS, self.elements, names, kind="acceleration")
        keep = slice(0, nf, SUBSTEPS)
        p = self.params["sensors"]
        sig_a = p["acc_noise_g"] * G
        lim = p["range_g"] * G
        lo, hi = int(round(ramp_s * FS)), int(round((duration_s - ramp_s) * FS))
        limits = np.array([el.slip_force_n for el in self.elements])
        out_all = []
        for b, (mode, f, amp, _, rng) in enumerate(items):
            Y = {k: v[b, keep] for k, v in res.outputs.items()}
            out: dict[str, np.ndarray] = {}
            for name, spec in self.specs.items():
                if spec["location"] == "pad":
                    i = CORNERS.index(spec["corner"])
                    if spec["quantity"] == "displacement":
                        out[name] = disp[b][:, i] + rng.normal(0.0, p["disp_noise_mm"] * 1e-3, n)
                        continue
                    clean = acc[b][:, i]
                else:
                    dx, dy = spec["x"] - self.sx, spec["y"] - self.sy
                    if spec["location"] == "seat_base":
                        clean = Y["floor"] - dx * Y["floor_pitch"] + dy * Y["floor_roll"]
                    else:
                        clean = Y["seat"] - dx * Y["seat_frame_pitch"] + dy * Y["seat_frame_roll"]
                out[name] = np.clip(clean + rng.normal(0.0, sig_a, n), -lim, lim)
            seat = Y["seat"][lo:hi]
            forces = res.forces[b, keep][lo:hi]
            sliding = np.abs(forces) >= limits * (1 - 1e-9)
            facts = {"seat_rms_ms2": float(np.sqrt(np.mean(seat ** 2))),
                     "pad_amplitude_mm": {c: round(abs(pads_all[b][c]) * 1e3, 6) for c in CORNERS},
                     "strut_friction_peak_n": {c: round(float(np.abs(forces[:, i]).max()), 3)
                                               for i, c in enumerate(CORNERS)},
                     "strut_sliding_share": {c: round(float(sliding[:, i].mean()) if limits[i] > 0 else 0.0, 4)
                                             for i, c in enumerate(CORNERS)}}
            out_all.append((out, facts))
        return out_all


# --------------------------------------------------------------------------- design

def exposure_design(car: TruthCar, pid: str, seed: int, frequencies: Mapping[str, Sequence[float]] | None = None,
                    levels: Sequence[int] = (1, 2, 3, 4, 5)) -> list[dict]:
    """Every cell of the design for one person: amplitude, presented or why not (no files)."""
    freqs = EXPOSURE_FREQUENCIES if frequencies is None else frequencies
    err = car.params["operator"]["amplitude_error"]
    cells = []
    for mode, fl in freqs.items():
        for f in fl:
            for level in levels:
                target = LEVELS[mode][level - 1]
                # the three cushion sensors' noise adds sigma^2/3 to the mean square at the centroid
                noise = car.params["sensors"]["acc_noise_g"] * G
                signal = math.sqrt(max(target ** 2 - noise ** 2 / 3, 1e-12))
                tid = exposure_id(pid, mode, f, level)
                amp = car.amplitude_for(mode, f, signal)
                amp *= 1.0 + _rng(seed, tid, "operator").uniform(-err, err)
                ok, why = within_limits(mode, f, amp)
                cells.append({"participant": pid, "mode": mode, "frequency_hz": float(f), "level": int(level),
                              "target_seat_rms_ms2": target, "trial_id": tid, "amplitude_mm": round(amp, 4),
                              "presented": ok, "not_presented_reason": why})
    return cells


def full_design_counts(participants: int = 24, seed: int = 1) -> dict:
    """Cell counts of the default design (presented / not) per participant, without writing files."""
    params, gains = load_truth_params(), actuator_gains(seed, load_truth_params())
    out = {}
    for person in people(participants):
        car = TruthCar(params, gains, "human", float(person["weight_kg"]))
        cells = exposure_design(car, person["participant"], seed)
        out[person["participant"]] = cells
    return out


# --------------------------------------------------------------------------- writing

def _started(base: dt.datetime, k: int, step_s: float) -> str:
    return (base + dt.timedelta(seconds=k * step_s)).isoformat(timespec="seconds")


_CARS: dict = {}


def _car(params: Mapping, gains: Mapping, occupant: str, weight: float | None, friction: bool) -> TruthCar:
    """Per-process cache of truth cars (one per occupant, weight and parameter set)."""
    key = (occupant, weight, friction, json.dumps(params, sort_keys=True), json.dumps(gains, sort_keys=True))
    if key not in _CARS:
        if len(_CARS) > 8:
            _CARS.clear()
        _CARS[key] = TruthCar(params, gains, occupant, weight, friction)
    return _CARS[key]


BATCH = 64  # runs of one car integrated together (their time steps share one loop)


def _batch_task(batch: list[dict]) -> list[dict]:
    """Worker: simulate a batch of runs of one car and duration, write their exports; their facts."""
    t0 = batch[0]
    car = _car(t0["params"], t0["gains"], t0["occupant"], t0["weight"], t0["friction"])
    items = [(t["mode"], t["frequency_hz"], t["amplitude_mm"], t["duration_s"], _rng(t["seed"], t["trial_id"], "signals"))
             for t in batch]
    out = []
    for task, (sig, facts) in zip(batch, car.runs(items)):
        path, tid, mode, f, amp, duration = (Path(task["path"]), task["trial_id"], task["mode"],
                                             task["frequency_hz"], task["amplitude_mm"], task["duration_s"])
        acts = {c: (round(amp * m, 4), ph) for c, (m, ph) in _phases(mode).items()}
        started = task["started"]
        e = make_export(tid, mode, f, duration, RAMP_S, sig, occupant_id=task["occupant_id"],
                        ballast_kg=task["ballast_kg"], actuators=acts, started=started,
                        exported=(dt.datetime.fromisoformat(started) + dt.timedelta(seconds=duration + 3))
                        .isoformat(timespec="seconds"), source=str(path))
        write_export(e, path, encoding=task["encoding"])
        facts["bytes"] = path.stat().st_size
        out.append(facts)
    return out


def _batches(tasks: list[dict]) -> list[list[dict]]:
    """Consecutive tasks of one car (occupant, weight) and duration, in batches of at most BATCH."""
    out: list[list[dict]] = []
    for t in tasks:
        key = (t["occupant"], t["weight"], t["duration_s"])
        if out and len(out[-1]) < BATCH and (out[-1][0]["occupant"], out[-1][0]["weight"],
                                             out[-1][0]["duration_s"]) == key:
            out[-1].append(t)
        else:
            out.append([t])
    return out


def _design_task(task: dict) -> list[dict]:
    car = _car(task["params"], task["gains"], "human", task["weight"], task["friction"])
    return exposure_design(car, task["pid"], task["seed"], task["frequencies"], task["levels"])


def write_study(out: str | Path, participants: int = 6, seed: int = 1, *,
                characterisation_hz: Sequence[float] | None = None,
                characterisation_modes: Sequence[str] = CHARACTERISATION_MODES,
                characterisation_levels: Sequence[float] = (CHAR_VELOCITY_MM_S,),
                exposure_frequencies: Mapping[str, Sequence[float]] | None = None,
                levels: Sequence[int] = (1, 2, 3, 4, 5), friction: bool = True,
                truth_params: Mapping | None = None, jobs: int | None = 1,
                select: Sequence[str] | None = None) -> dict:
    """Write the simulated raw study folder; return counts, timings and sizes.

    Defaults give the full design (320 characterisation runs, the rating-sheet
    design for the first ``participants`` of the shared 24).  The keyword
    arguments select a subset (tests, benchmarks) or switch the friction off
    (``friction=False``: a linear truth car).  ``jobs``: worker processes
    (``None``: all cores); the output does not depend on it.  ``select``: write
    only these of the first ``participants`` (each person's files depend only on
    the seed and the person, so P20 alone is the P20 of the full study).  Refuses a
    folder that holds any file (raw data is immutable: ``pipeline.io.layout.claim_for_writing``).
    """
    with new_raw_folder(out) as staging:
        return _write_study(staging, participants, seed, characterisation_hz, characterisation_modes,
                            tuple(float(v) for v in characterisation_levels), exposure_frequencies, levels, friction,
                            truth_params, jobs, select)


def _write_study(out: Path, participants, seed, characterisation_hz, characterisation_modes, char_levels,
                 exposure_frequencies,
                 levels, friction, truth_params, jobs, select) -> dict:
    from pipeline.parallel import map_items

    t0 = time.perf_counter()
    dyn = out / "dynosoft"
    params = json.loads(json.dumps(dict(truth_params) if truth_params is not None else load_truth_params()))
    pp = psy.load_params()
    gains = actuator_gains(seed, params)
    chz = CHARACTERISATION_HZ if characterisation_hz is None else tuple(float(f) for f in characterisation_hz)
    freqs = EXPOSURE_FREQUENCIES if exposure_frequencies is None else exposure_frequencies
    freqs = {m: [float(f) for f in fl] for m, fl in freqs.items()}
    folk = people(participants)
    if select is not None:
        unknown = set(select) - {p["participant"] for p in folk}
        if unknown:
            raise InputError("select", "", f"not among the first {participants} participants: {sorted(unknown)}")
        folk = [p for p in folk if p["participant"] in set(select)]
    (dyn / "characterisation").mkdir(parents=True, exist_ok=True)
    (out / "ratings").mkdir(parents=True, exist_ok=True)
    with open(out / "participants.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(folk[0]))
        w.writeheader()
        w.writerows(folk)
    common = {"params": params, "gains": gains, "seed": seed, "friction": friction}
    tasks, records = [], []
    base = dt.datetime(2011, 5, 10, 9, 0, 0)
    k = 0
    for level in char_levels:
        for mode in characterisation_modes:
            for f in chz:
                amp = characterisation_amplitude(f, level)
                tid = char_id(mode, f, level)
                tasks.append({**common, "occupant": f"ballast:{BALLAST_KG:g}", "weight": None,
                              "path": str(dyn / "characterisation" / f"{tid}.xml"), "trial_id": tid, "mode": mode,
                              "frequency_hz": f, "amplitude_mm": amp, "duration_s": CHAR_DURATION_S,
                              "started": _started(base, k, 30.0), "occupant_id": None, "ballast_kg": BALLAST_KG,
                              "encoding": "text" if k % 16 == 0 else "base64-float32-le"})
                records.append({"trial_id": tid, "kind": "characterisation", "mode": mode, "frequency_hz": f,
                                "velocity_mm_s": level, "amplitude_mm": round(amp, 6)})
                k += 1
    persons = {}
    for person in folk:
        pid, weight = person["participant"], float(person["weight_kg"])
        persons[pid] = {"weight_kg": weight, "occupant_mass_scale": weight / params["occupant"]["reference_weight_kg"],
                        "occupant_masses_kg": occupant_masses(weight, params),
                        **psy.person_parameters(pid, _rng(seed, pid, "psychophysics"), pp)}
    designs = list(map_items(_design_task, [{**common, "pid": p["participant"], "weight": float(p["weight_kg"]),
                                             "frequencies": freqs, "levels": list(levels)} for p in folk],
                             jobs=jobs, desc="simulate-study design"))
    not_presented, sheets = [], {}
    for i, (person, cells) in enumerate(zip(folk, designs)):
        pid, weight = person["participant"], float(person["weight_kg"])
        day = dt.datetime(2011, 5, 16 + i // 3, 9 + 3 * (i % 3), 0, 0)
        (dyn / pid).mkdir(parents=True, exist_ok=True)
        sheets[pid] = []
        for j, cell in enumerate(c for c in cells if c["presented"]):
            tid = cell["trial_id"]
            tasks.append({**common, "occupant": "human", "weight": weight, "path": str(dyn / pid / f"{tid}.xml"),
                          "trial_id": tid, "mode": cell["mode"], "frequency_hz": cell["frequency_hz"],
                          "amplitude_mm": cell["amplitude_mm"], "duration_s": EXPOSURE_DURATION_S,
                          "started": _started(day, j, 40.0), "occupant_id": pid, "ballast_kg": None,
                          "encoding": "text" if cell["level"] == 1 and j % 5 == 0 else "base64-float32-le"})
            records.append({"trial_id": tid, "kind": "exposure", "participant": pid, "mode": cell["mode"],
                            "frequency_hz": cell["frequency_hz"], "level": cell["level"],
                            "target_seat_rms_ms2": cell["target_seat_rms_ms2"], "amplitude_mm": cell["amplitude_mm"]})
        not_presented += [c for c in cells if not c["presented"]]
    nbytes = 0
    facts_all = (f for batch in map_items(_batch_task, _batches(tasks), jobs=jobs, desc="simulate-study runs")
                 for f in batch)
    for rec, facts in zip(records, facts_all):
        nbytes += facts.pop("bytes")
        rec.update(facts)
        if rec["kind"] != "exposure":
            continue
        pid, mode, f = rec["participant"], rec["mode"], rec["frequency_hz"]
        a_w = float(psy.wk_gain(f)[0]) * rec["seat_rms_ms2"]
        rrng = _rng(seed, rec["trial_id"], "rating")
        rating = psy.rate(persons[pid], mode, f, a_w, rrng, pp)
        tok = psy.token(rating, rrng, pp)
        rec.update(seat_wk_rms_ms2_true=a_w, rating_true=rating, rating_token=tok)
        sheets[pid].append({"participant": pid, "mode": mode, "frequency_hz": f, "level": rec["level"],
                            "trial_id": rec["trial_id"], "rating": tok, "comment": ""})
    for pid, rows in sheets.items():
        with open(out / "ratings" / f"{pid}.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["participant", "mode", "frequency_hz", "level", "trial_id",
                                               "rating", "comment"])
            w.writeheader()
            w.writerows(rows)
    runs = records
    elapsed = time.perf_counter() - t0
    manifest = {
        "SIMULATED": BANNER,
        "statement": "SIMULATED: every file in this folder was generated by pipeline.simulate.study; "
                     "no analysis stage reads this manifest.",
        "package_version": __version__, "seed": seed, "participants": [p["participant"] for p in folk],
        "friction": friction, "truth_car_parameters": params, "actuator_gains": gains,
        "added_effects": added_effects(params),
        "modes": {"ballast": mode_table(params, "ballast:51"), "human_reference": mode_table(params, "human")},
        "psychophysics_parameters": pp, "persons": persons,
        "design": {"levels_seat_rms_ms2": LEVELS, "exposure_frequencies_hz": freqs,
                   "characterisation_hz": list(chz), "characterisation_modes": list(characterisation_modes),
                   "velocity_limit_mm_s": VELOCITY_LIMIT_MM_S, "stroke_mm": STROKE_MM,
                   "characterisation_velocity_mm_s": list(char_levels), "ramp_s": RAMP_S,
                   "fade": "raised cosine", "sample_rate_hz": FS, "seat_reference": SEAT_REFERENCE,
                   "ballast_kg": BALLAST_KG},
        "not_presented": not_presented, "runs": runs,
    }
    (out / "SIMULATED.txt").write_text(BANNER + "\n\nSee simulation_truth.json for every parameter "
                                       "(pipeline.simulate.study, seed %d).\n" % seed)
    (out / "simulation_truth.json").write_text(json.dumps(manifest, indent=1, default=_json))
    return {"exports": len(runs), "characterisation": sum(r["kind"] == "characterisation" for r in runs),
            "exposures": sum(r["kind"] == "exposure" for r in runs), "participants": len(folk),
            "not_presented": len(not_presented), "seconds": elapsed, "bytes": nbytes,
            "runs_per_s": len(runs) / elapsed if elapsed else float("inf"),
            "mb_per_s": nbytes / 1e6 / elapsed if elapsed else float("inf")}


def _json(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


def added_effects(params: Mapping) -> list[dict]:
    """The truth car's physics beyond the 10-DOF model, with where each is."""
    from pipeline.dynamics import natural_modes

    nm = natural_modes(assemble(truth_spec(params, "ballast:51")))
    freq = lambda lab: [round(float(r["frequency_hz"]), 3) for _, r in nm.iterrows() if str(r["label"]) == lab]  # noqa: E731
    sf, pt = params["seat_frame"], params["powertrain"]
    wheel = sorted(round(float(r["frequency_hz"]), 3) for _, r in nm.iterrows() if str(r["label"]).startswith("wheel"))
    return [
        {"effect": "seat frame on mounts (seat heave resonance with the 51 kg ballast)", "body": "seat_frame",
         "mass_kg": sf["mass"], "position_m": list(SEAT_REFERENCE), "frequency_hz": freq("seat/ballast"),
         "pitch_frequency_hz": freq("seat frame pitch"), "roll_frequency_hz": freq("seat frame roll")},
        {"effect": "powertrain with its own pitch on a front and a rear mount (body-mounted resonances)",
         "body": "powertrain", "mass_kg": pt["mass"], "inertia_pitch_kg_m2": pt["inertia_pitch"],
         "position_m": [pt["x"], pt["y"]], "frequency_hz": freq("powertrain"),
         "pitch_frequency_hz": freq("powertrain pitch"),
         "mount_x_m": [round(pt["x"] + pt["front_mount_dx"], 4), round(pt["x"] + pt["rear_mount_dx"], 4)]},
        {"effect": "hub (wheel hop) resonance moved by realistic tyre stiffness", "frequency_hz": wheel,
         "front_tyre_stiffness": params["hub"]["front_tyre_stiffness"],
         "rear_tyre_stiffness": params["hub"]["rear_tyre_stiffness"]},
        {"effect": "strut viscous damping differs from the thesis", **params["damping"]},
        {"effect": "Coulomb friction in the struts through their top mounts (Jenkins elements), integrated "
                   "in the time domain through every run", **params["friction"]},
        {"effect": "pad servo tracking (2nd order) with per-corner gain error", **params["actuator"]},
        {"effect": "sensor noise and range", **params["sensors"]},
    ]
