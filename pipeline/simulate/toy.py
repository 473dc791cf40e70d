"""A small SIMULATED four-post-rig study with analytically known answers.

This is not a model of the car. It is a fixture-sized study for the tests and
for ``make all`` on a fresh machine: every transfer function in it is a known
closed form, so the ETL's outputs can be checked against exact truth.

Physics (all linear, steady sines with the run's fades applied):

- the rig: each corner moves ``A env(t) sin(w t + phase)``; the pads'
  accelerometers read ``-w^2`` times that (the fade's own derivatives are
  ignored: the steady window, where the tests look, is exact);
- the body's floor plane follows the pad plane through base-excitation SDOF
  transmissibilities ``T(f) = (1 + 2 i z r) / (1 - r^2 + 2 i z r)``, ``r = f/fn``
  (heave fn 1.75 Hz, pitch 2.0 Hz, roll 2.3 Hz, all zeta 0.3);
- the seat cushion's plane follows the floor plane through another SDOF
  (fn 4.5 Hz, zeta 0.25);
- sensor noise: white, 0.002 g rms on every accelerometer.

Ratings follow a person-specific log-linear (Stevens-type) law of the seat's
Wk-weighted RMS, rounded to the sheet's half steps; now and then not recorded.
"""

from __future__ import annotations

import csv
import json
from importlib import resources
from pathlib import Path

import numpy as np

from pipeline.io.layout import new_raw_folder
from pipeline.io.dynosoft import CORNERS, G, make_export, standard_channel_specs, write_export
from pipeline.signal.kinematics import plane_fit

FS = 200.0
BODY = {"z": (1.75, 0.3), "pitch": (2.0, 0.3), "roll": (2.3, 0.3)}
SEAT = (4.5, 0.25)
NOISE_G = 0.002
LEVELS = {"heave": (0.10, 0.25, 0.40, 0.63, 1.00), "pitch": (0.10, 0.16, 0.25, 0.40, 0.63),
          "roll": (0.10, 0.16, 0.25, 0.40, 0.63)}
PATTERN = {"heave": {"FL": 1, "FR": 1, "RL": 1, "RR": 1}, "pitch": {"FL": 1, "FR": 1, "RL": -1, "RR": -1},
           "roll": {"FL": 1, "FR": -1, "RL": 1, "RR": -1}}
SEAT_REFERENCE = (-0.10, -0.37)
BANNER = "SIMULATED DATA (pipeline.simulate.toy): not measurements of any car."


def sdof(f_hz, fn_hz: float, zeta: float):
    """Base-excitation SDOF transmissibility (complex), output over input."""
    r = np.asarray(f_hz, dtype=float) / fn_hz
    return (1 + 2j * zeta * r) / (1 - r**2 + 2j * zeta * r)


def _specs():
    return standard_channel_specs()


def _pad_xy():
    specs = _specs()
    return np.array([[specs[f"{c}_PAD_ACC"]["x"], specs[f"{c}_PAD_ACC"]["y"]] for c in CORNERS])


def plane_amplitudes(mode: str, f_hz: float, amplitude_mm: float) -> dict[str, dict[str, complex]]:
    """Complex displacement amplitudes (m, rad) of the pad, floor and seat planes."""
    disp = np.array([PATTERN[mode][c] * amplitude_mm * 1e-3 for c in CORNERS], dtype=complex)
    a0, sx, sy = (v.item() for v in plane_fit(disp[:, None].real, _pad_xy()))
    pad = {"z": a0, "pitch": -sx, "roll": sy}
    floor = {k: v * sdof(f_hz, *BODY[k]) for k, v in pad.items()}
    seat = {k: v * sdof(f_hz, *SEAT) for k, v in floor.items()}
    return {"pad": pad, "floor": floor, "seat": seat}


def at_point(plane: dict[str, complex], x: float, y: float) -> complex:
    """Vertical motion of a plane's point (x, y): z - x theta + y phi."""
    return plane["z"] - x * plane["pitch"] + y * plane["roll"]


def amplitude_for_seat_rms(mode: str, f_hz: float, target_rms: float) -> float:
    """Corner amplitude (mm) that gives the seat point this unweighted RMS acceleration (m/s^2)."""
    w = 2 * np.pi * f_hz
    unit = plane_amplitudes(mode, f_hz, 1.0)["seat"]
    acc_per_mm = abs(at_point(unit, *SEAT_REFERENCE)) * w**2
    return target_rms * np.sqrt(2) / acc_per_mm


def envelope(n: int, ramp_s: float) -> np.ndarray:
    t = np.arange(n) / FS
    dur = n / FS
    if ramp_s <= 0:
        return np.ones(n)
    return np.clip(np.minimum(t, dur - t) / ramp_s, 0.0, 1.0)


def run_signals(mode: str, f_hz: float, amplitude_mm: float, duration_s: float, ramp_s: float,
                rng: np.random.Generator) -> dict[str, np.ndarray]:
    """SI signals of the 14 standard channels for one run."""
    n = int(round(duration_s * FS))
    t = np.arange(n) / FS
    w = 2 * np.pi * f_hz
    carrier = envelope(n, ramp_s) * np.exp(1j * w * t)
    planes = plane_amplitudes(mode, f_hz, amplitude_mm)
    out = {}
    for name, spec in _specs().items():
        if spec["location"] == "pad":
            disp = PATTERN[mode][spec["corner"]] * amplitude_mm * 1e-3
            amp = disp if spec["quantity"] == "displacement" else -w**2 * disp
        else:
            plane = planes["floor" if spec["location"] == "seat_base" else "seat"]
            amp = -w**2 * at_point(plane, spec["x"], spec["y"])
        sig = np.real(amp * carrier)
        if spec["quantity"] == "acceleration":
            sig = sig + rng.normal(0.0, NOISE_G * G, n)
        out[name] = sig
    return out


def write_toy_study(out: str | Path, participants: int = 2, seed: int = 1,
                    frequencies: dict[str, tuple[float, ...]] | None = None,
                    exposure_s: float = 8.0, ramp_s: float = 1.0,
                    characterisation_hz: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)) -> dict:
    """Write a raw study folder (contract layout) and return what was written.

    Only into a folder that does not exist or holds no file, complete or not at all
    (``pipeline.io.layout.new_raw_folder``).
    """
    with new_raw_folder(out) as staging:
        return _write_toy_study(staging, participants, seed, frequencies, exposure_s, ramp_s, characterisation_hz)


def _write_toy_study(out: Path, participants, seed, frequencies, exposure_s, ramp_s, characterisation_hz) -> dict:
    rng = np.random.default_rng(seed)
    freqs = frequencies or {"heave": (2.0, 4.0, 8.0), "pitch": (3.0, 6.0), "roll": (2.0, 5.0)}
    (out / "dynosoft").mkdir(parents=True, exist_ok=True)
    (out / "ratings").mkdir(parents=True, exist_ok=True)
    people = list(csv.DictReader(resources.files("pipeline.simulate").joinpath("participants.csv")
                                 .read_text().splitlines()))[:participants]
    with open(out / "participants.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(people[0]))
        w.writeheader()
        w.writerows(people)
    n_files = 0
    for mode in ("heave", "pitch", "roll"):
        for f_hz in characterisation_hz:
            amp = 80.0 / (2 * np.pi * f_hz)  # 80 mm/s peak pad velocity (thesis 3.5.1)
            tid = f"CHAR-{mode}-{f_hz:05.2f}Hz"
            e = make_export(tid, mode, f_hz, 10.0, 2.0, run_signals(mode, f_hz, amp, 10.0, 2.0, rng),
                            ballast_kg=51.0, actuators={c: (amp, 0.0 if PATTERN[mode][c] > 0 else 180.0)
                                                        for c in CORNERS})
            write_export(e, out / "dynosoft" / "characterisation" / f"{tid}.xml")
            n_files += 1
    truth_people = {}
    for person in people:
        pid = person["participant"]
        slope, offset = rng.normal(2.2, 0.3), rng.normal(0.0, 0.25)
        truth_people[pid] = {"slope_per_log10": slope, "offset": offset}
        rows = []
        for mode, fs_list in freqs.items():
            for f_hz in fs_list:
                for level, target in enumerate(LEVELS[mode], 1):
                    amp = amplitude_for_seat_rms(mode, f_hz, target)
                    tid = f"{pid}-{mode}-{f_hz:05.2f}Hz-L{level}"
                    e = make_export(tid, mode, f_hz, exposure_s, ramp_s,
                                    run_signals(mode, f_hz, amp, exposure_s, ramp_s, rng), occupant_id=pid,
                                    actuators={c: (amp, 0.0 if PATTERN[mode][c] > 0 else 180.0) for c in CORNERS})
                    write_export(e, out / "dynosoft" / pid / f"{tid}.xml", encoding="text" if level == 1 else
                                 "base64-float32-le")
                    n_files += 1
                    psi = 3.0 + offset + slope * np.log10(target / 0.3) + rng.normal(0, 0.3)
                    rating = float(np.clip(np.round(psi * 2) / 2, 1.0, 5.5))
                    token = "" if rng.random() < 0.03 else _token(rating)
                    rows.append({"participant": pid, "mode": mode, "frequency_hz": f_hz, "level": level,
                                 "trial_id": tid, "rating": token, "comment": ""})
        with open(out / "ratings" / f"{pid}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    truth = {"banner": BANNER, "seed": seed, "body_sdof": BODY, "seat_sdof": SEAT, "noise_g": NOISE_G,
             "participants": truth_people, "seat_reference": SEAT_REFERENCE}
    (out / "SIMULATED.txt").write_text(BANNER + "\n")
    # the toy car is two closed-form SDOFs, not the 10-DOF car the discrepancy workflow starts from
    (out / "study.toml").write_text("# SIMULATED toy study (pipeline.simulate.toy)\n[discrepancy]\n"
                                    "enabled = false   # the toy car is not the integrated 10-DOF car\n")
    (out / "simulation_truth.json").write_text(json.dumps(truth, indent=2))
    return {"exports": n_files, "participants": len(people)}


def _token(rating: float) -> str:
    """The sheet's notation: whole numbers plain, halves as N+ (3.5 -> '3+')."""
    return str(int(rating)) if rating == int(rating) else f"{int(rating)}+"
