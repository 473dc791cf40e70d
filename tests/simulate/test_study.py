"""The simulated study: contract, recovery of the truth, determinism (SIMULATED data)."""

from __future__ import annotations

import json
import math
import os
import shutil

import numpy as np
import pandas as pd
import pytest

from pipeline.__main__ import main
from pipeline.discrepancy.candidates import family_of
from pipeline.discrepancy.select import AT_BOUND_Z, CONSTRAINED_SE_Z
from pipeline.dynamics import assemble, transmissibility
from pipeline.dynamics.models import CORNER_PATTERNS
from pipeline.errors import InputError
from pipeline.simulate import study as st
from pipeline.simulate.truth import CORNERS, linearise, truth_spec

from .conftest import SMALL

# The contract's target magnitudes (docs/formats/rating-sheets.md), typed here, not imported.
TARGETS = {"heave": {1: 0.10, 2: 0.25, 3: 0.40, 4: 0.63, 5: 1.00},
           "pitch": {1: 0.10, 2: 0.16, 3: 0.25, 4: 0.40, 5: 0.63},
           "roll": {1: 0.10, 2: 0.16, 3: 0.25, 4: 0.40, 5: 0.63}}
LIMIT_MM_S = {"heave": 180.0, "pitch": 160.0, "roll": 160.0}


def test_passes_reader_and_etl_with_zero_rejections(small_study):
    assert small_study["rc"] == 0
    out = small_study["out"]
    assert not (out / "rejected.parquet").exists() or len(pd.read_parquet(out / "rejected.parquet")) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == small_study["done"]["exports"]
    assert set(runs["kind"]) == {"characterisation", "exposure"}
    r = pd.read_parquet(out / "ratings.parquet")
    assert len(r) == small_study["done"]["exposures"]
    assert (small_study["raw"] / "SIMULATED.txt").read_text().startswith("SIMULATED")


def test_achieved_seat_rms_near_target(small_study):
    """The operator sets each exposure from a describing-function calibration (+-3 %); the car's friction,
    integrated in the time domain, then gives a seat RMS near the target but not on it (the default study:
    SD 3.1 %, 2 % of the cells more than 10 % off, at most 17 %, where the struts half stick)."""
    r = pd.read_parquet(small_study["out"] / "ratings.parquet")
    target = np.array([TARGETS[m][int(lv)] for m, lv in zip(r["mode"], r["level"])])
    rel = np.abs(r["seat_rms_ms2"].to_numpy() / target - 1)
    assert np.median(rel) < 0.04 and np.mean(rel < 0.10) >= 0.9, r.assign(rel=rel).sort_values("rel").tail(5)
    assert rel.max() < 0.25, r.assign(rel=rel).sort_values("rel").tail(5)


def _truth_frf(manifest, mode, f, amp_mm, out, ref):
    """Truth FRF at the stimulus frequency, from the manifest's parameters, the friction replaced by its
    describing function at the run's amplitude (the exports integrate it in the time domain)."""
    params, gains = manifest["truth_car_parameters"], manifest["actuator_gains"]
    a = params["actuator"]
    r = f / a["bandwidth_hz"]
    h = 1 / (1 - r * r + 2j * a["damping_ratio"] * r)
    pads = {c: complex(CORNER_PATTERNS[mode][c]) * amp_mm * 1e-3 * h * gains[c] for c in CORNERS}
    asm, _ = linearise(params, f, pads, "ballast:51", friction=manifest["friction"])
    return abs(transmissibility(asm, [f], pads, out, reference=ref)[0])


@pytest.mark.parametrize("mode,path,out,ref", [("heave", "floor/pad", "floor", "pad_heave"),
                                               ("heave", "seat/floor", "seat", "floor"),
                                               ("pitch", "floor_pitch/pad_pitch", "floor_pitch", "pad_pitch"),
                                               ("roll", "floor_roll/pad_roll", "floor_roll", "pad_roll")])
def test_characterisation_transmissibility_equals_truth_frf(small_study, mode, path, out, ref):
    t = pd.read_parquet(small_study["out"] / "transmissibility.parquet")
    t = t[(t["kind"] == "characterisation") & (t["mode"] == mode) & (t["path"] == path)]
    assert len(t) >= 10
    for _, row in t.iterrows():
        f = row["frequency_hz"]
        amp = min(80.0 / (2 * math.pi * f), 75.0)
        truth = _truth_frf(small_study["manifest"], mode, f, amp, out, ref)
        # the describing function is the first-harmonic approximation of the time-domain friction: on the
        # default study within 1.6 % (heave) and 2.5 % (pitch, roll) from 1 Hz up, median 0.3-0.7 %
        assert row["magnitude"] == pytest.approx(truth, rel=0.03), (f, row["magnitude"], truth)


def _effect(manifest, word):
    return next(e for e in manifest["added_effects"] if word in e["effect"])


def test_seat_resonance_visible_where_put(small_study):
    seat_hz = _effect(small_study["manifest"], "seat frame")["frequency_hz"][0]
    t = pd.read_parquet(small_study["out"] / "transmissibility.parquet")
    sf = t[(t["kind"] == "characterisation") & (t["mode"] == "heave") & (t["path"] == "seat/floor")]
    peak = sf.loc[sf["magnitude"].idxmax()]
    assert abs(peak["frequency_hz"] - seat_hz) <= 0.6
    assert peak["magnitude"] > 2.0


def test_powertrain_bump_in_floor_over_pad(small_study):
    pt_hz = _effect(small_study["manifest"], "powertrain")["frequency_hz"][0]
    t = pd.read_parquet(small_study["out"] / "transmissibility.parquet")
    fp = t[(t["kind"] == "characterisation") & (t["mode"] == "heave") & (t["path"] == "floor/pad")]
    fp = fp.sort_values("frequency_hz")
    f, m = fp["frequency_hz"].to_numpy(), fp["magnitude"].to_numpy()
    band = (f >= 10.5) & (f <= 16.0)
    fb, mb = f[band], m[band]
    local = [fb[i] for i in range(1, len(fb) - 1) if mb[i] > mb[i - 1] and mb[i] >= mb[i + 1]]
    assert local, "no local maximum of floor/pad in 10.5-16 Hz"
    assert min(abs(x - pt_hz) for x in local) <= 1.0
    # the thesis's 10-DOF model has no such bump: floor/pad decreases monotonically there
    model = assemble(truth_spec(small_study["manifest"]["truth_car_parameters"], extras=False))
    mm = np.abs(transmissibility(model, fb, "heave", "floor"))
    assert not any(mm[i] > mm[i - 1] and mm[i] >= mm[i + 1] for i in range(1, len(fb) - 1))


def _floor_over_pad(sig, f):
    """Independent estimate: least-squares sine fit of the seat-base triangle mean over the pad mean."""
    n = len(sig["A1"])
    t = np.arange(n) / 200.0
    s = slice(400, n - 400)
    X = np.column_stack([np.cos(2 * np.pi * f * t[s]), np.sin(2 * np.pi * f * t[s])])
    amp = lambda y: np.hypot(*np.linalg.lstsq(X, y[s], rcond=None)[0])  # noqa: E731
    floor = (sig["A1"] + sig["A2"] + sig["A3"]) / 3
    pad = sum(sig[f"{c}_PAD_ACC"] for c in CORNERS) / 4
    return amp(floor) / amp(pad)


@pytest.mark.parametrize("friction", [True, False])
def test_amplitude_dependence_comes_from_friction(friction):
    params = st.load_truth_params()
    car = st.TruthCar(params, st.actuator_gains(1, params), "ballast:51", friction=friction)
    f = 3.0
    (lo, _), (hi, _) = car.runs([("heave", f, 0.3, 10.0, np.random.default_rng(1)),
                                 ("heave", f, 6.0, 10.0, np.random.default_rng(2))])
    ratio = _floor_over_pad(lo, f) / _floor_over_pad(hi, f)
    if friction:
        assert abs(ratio - 1) > 0.05
    else:
        assert abs(ratio - 1) < 0.01


def test_deterministic_same_seed_same_bytes(tmp_path):
    kw = dict(participants=1, seed=5, characterisation_hz=(2.0,), characterisation_modes=("roll",),
              exposure_frequencies={"heave": (5.0,)}, levels=(2,))
    st.write_study(tmp_path / "a", **kw)
    st.write_study(tmp_path / "b", **kw)
    for rel in ("dynosoft/characterisation/CHAR-roll-02.00Hz.xml", "dynosoft/P1/P1-heave-05.00Hz-L2.xml",
                "ratings/P1.csv", "participants.csv"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    st.write_study(tmp_path / "c", **{**kw, "seed": 6})
    rel = "dynosoft/P1/P1-heave-05.00Hz-L2.xml"
    assert (tmp_path / "a" / rel).read_bytes() != (tmp_path / "c" / rel).read_bytes()


def test_refuses_folder_with_exports(tmp_path):
    kw = dict(participants=1, characterisation_hz=(2.0,), characterisation_modes=("heave",),
              exposure_frequencies={"heave": (5.0,)}, levels=(1,))
    st.write_study(tmp_path / "raw", **kw)
    with pytest.raises(InputError, match="immutable"):
        st.write_study(tmp_path / "raw", **kw)


def test_body_mass_changes_occupant_response():
    params = st.load_truth_params()
    gains = st.actuator_gains(1, params)
    light = st.TruthCar(params, gains, "human", 48.0)
    heavy = st.TruthCar(params, gains, "human", 100.0)
    a, b = light.seat_rms("heave", 5.0, 1.0), heavy.seat_rms("heave", 5.0, 1.0)
    assert abs(a / b - 1) > 0.05


def test_full_design_counts_and_limits_without_files():
    """Default design for two people: every cell accounted for; the absent ones are beyond the rig limits."""
    design = st.full_design_counts(participants=2, seed=1)
    for pid, cells in design.items():
        assert len(cells) == 5 * (15 + 14 + 14)
        for c in cells:
            v = 2 * math.pi * c["frequency_hz"] * c["amplitude_mm"]
            beyond = v > LIMIT_MM_S[c["mode"]] or c["amplitude_mm"] > 75.0
            assert c["presented"] == (not beyond), c
        assert any(not c["presented"] for c in cells)
        assert sum(c["presented"] for c in cells) > 100


def test_cells_beyond_limits_absent_from_exports_and_sheets(small_study):
    m = small_study["manifest"]
    absent = {c["trial_id"] for c in m["not_presented"]}
    runs = pd.read_parquet(small_study["out"] / "runs.parquet")
    sheet = pd.read_csv(small_study["raw"] / "ratings" / "P20.csv")
    assert absent, "the small design should include unreachable cells (pitch, high levels)"
    assert not absent & set(runs["trial_id"]) and not absent & set(sheet["trial_id"])
    ex = runs[runs["kind"] == "exposure"]
    for _, r in ex.iterrows():
        amps = [r[f"amplitude_mm_{c}"] for c in CORNERS]
        assert 2 * math.pi * r["frequency_hz"] * max(amps) <= LIMIT_MM_S[r["mode"]] + 1e-6


def test_p20_resembles_table_5_1(small_study):
    """Loose calibration check: mean |simulated - Table 5.1| < 0.75 rating points over the cells both have."""
    from pipeline import reference

    thesis = reference.read_csv("thesis_table_5_1_P20.csv")
    r = pd.read_parquet(small_study["out"] / "ratings.parquet")
    r = r[r["participant"] == "P20"]
    j = thesis.merge(r, on=["mode", "frequency_hz", "level"], suffixes=("_thesis", "_sim"))
    j = j.dropna(subset=["rating_sim"])
    assert len(j) >= 30
    mad = (j["rating_thesis"] - j["rating_sim"]).abs().mean()
    assert mad < 0.75, mad


def test_manifest_present_and_the_etl_tables_do_not_depend_on_it(small_study, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(small_study["raw"], raw)
    m = json.loads((raw / "simulation_truth.json").read_text())
    assert "SIMULATED" in m["statement"] and m["seed"] == SMALL["seed"] and m["persons"]["P20"]["k"] > 0
    (raw / "simulation_truth.json").unlink()
    out = tmp_path / "out"
    # the stages that read the raw folder; that no stage opens the manifest at all is checked file by
    # file in test_no_stage_opens_the_simulation_manifest
    for stage in ("extract", "metrics", "transmissibility", "ratings"):
        jobs = [] if stage == "ratings" else ["--jobs", "2"]
        assert main([stage, "--raw", str(raw), "--out", str(out), "--strict", *jobs]) == 0, stage
    for table in ("ratings.parquet", "trial_metrics.parquet", "transmissibility.parquet"):
        a = pd.read_parquet(small_study["out"] / table).drop(columns=["source_file"], errors="ignore")
        b = pd.read_parquet(out / table).drop(columns=["source_file"], errors="ignore")
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


# A fresh interpreter with an audit hook recording every file opened, then every stage in this process.
_AUDITED_ALL = r'''
import json, os, sys

opened = []
sys.addaudithook(lambda event, args: opened.append(os.fsdecode(args[0]))
                 if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)) else None)
from pipeline.__main__ import main

rc = main(["all", "--raw", sys.argv[1], "--out", sys.argv[2], "--reports", sys.argv[3], "--jobs", "1"])
with open(sys.argv[4], "w") as fh:
    json.dump({"rc": rc, "opened": sorted(set(opened))}, fh)
'''


def test_no_stage_opens_the_simulation_manifest(toy_raw, tmp_path):
    """Every stage of `all` (discrepancy and report included) runs with the manifest beside the exports and
    never opens it: the analysis cannot learn the truth from it."""
    import subprocess
    import sys

    assert (toy_raw / "simulation_truth.json").is_file()
    log = tmp_path / "opened.json"
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1")
    run = subprocess.run([sys.executable, "-c", _AUDITED_ALL, str(toy_raw), str(tmp_path / "out"),
                          str(tmp_path / "rep"), str(log)], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    got = json.loads(log.read_text())
    assert got["rc"] == 0, run.stdout[-3000:]
    assert any(p.endswith(".xml") for p in got["opened"])            # the hook saw the exports being read
    assert "discrepancy:" in run.stdout and (tmp_path / "rep" / "index.html").is_file()
    assert not [p for p in got["opened"] if p.endswith("simulation_truth.json")]


def test_report_figures(small_study, tmp_path):
    """The SIMULATED P20 beside Table 5.1 and the characterisation against the model (kept in this file: the
    small study is built once per test worker, and a second file using it would build it a second time)."""
    from pipeline.report.simulation import plot_p20_vs_thesis, plot_transmissibility_vs_model

    a = plot_p20_vs_thesis(small_study["out"] / "ratings.parquet", tmp_path / "p20.png")
    b = plot_transmissibility_vs_model(small_study["out"] / "transmissibility.parquet", tmp_path / "tr.png")
    for png in (a, b):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_discrepancy_in_all_finds_the_truth_cars_powertrain_and_seat_frame(small_study):
    """`all` ran the workflow on the small study's characterisation (ballast 51 kg): without the manifest it
    names the powertrain and the seat frame the truth car has (pipeline/simulate/params/truth.toml), the
    powertrain's frequency near the truth's mounts, and the gap shrinks; a form the answer's fit bent is
    said to be; the HTML report has the section.  (With four effects allowed the answer is partial: the
    powertrain, the seat frame (21 kg; the truth car's is 14 kg), a tyre-stiffness drift and friction.
    Its powertrain, first fitted beside the wrong drift, sat at 17 Hz until the swaps re-seated it.)"""
    doc = json.loads((small_study["root"] / "reports" / "discrepancy" / "effects.json").read_text())
    assert {"powertrain_mode", "seat_cushion_mode"} <= {family_of(n) for n in doc["structural_effects"]}, doc["verdict"]
    truth = small_study["manifest"]["truth_car_parameters"]["powertrain"]
    pt = {p["name"]: p["value"] for s in doc["steps"] if family_of(s["effect"]) == "powertrain_mode"
          for p in s["parameters"]}
    # the candidate's bounce frequency (body held still) against the truth's two mounts together
    f_truth = ((truth["front_mount_stiffness"] + truth["rear_mount_stiffness"]) / truth["mass"]) ** 0.5 / (2 * math.pi)
    assert abs(pt["f_pt"] - f_truth) < 0.1 * f_truth
    # within the four effects allowed here the gap falls to under a tenth (0.47 -> 0.039 measured, 4.8 x
    # noise); the default study, with six, comes to about noise (see the README's discrepancy section)
    assert doc["final_gap"]["gap"] < 0.4 * doc["baseline_gap"]["gap"]
    # a named effect whose form the answer's joint fit bent (a parameter the data constrain on a bound of
    # its range that is not a limit the form may end on) is said to be so, in effects.json and the verdict
    for s in doc["steps"]:
        for p in s["parameters"]:
            if ((p["z"] < AT_BOUND_Z or p["z"] > 1 - AT_BOUND_Z) and not p["bound_ok"] and p["value"] != p["absent"]
                    and (p["strength"] or p["se_z"] < CONSTRAINED_SE_Z)):
                assert any(p["name"] in why for why in s["form_does_not_fit"]), (s["effect"], p)
                assert "its form does not fit at the answer's fit: " in doc["verdict"], doc["verdict"]
    html = (small_study["root"] / "reports" / "index.html").read_text()
    assert 'id="discrepancy"' in html and "powertrain_mode" in html
