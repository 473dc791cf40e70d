"""Crash safety: ``pipeline all`` killed with SIGKILL mid-stage, then rerun, gives the uninterrupted run's tables.

One uninterrupted reference run measures how long each stage takes. Then each
trial starts ``pipeline all`` on the same raw folder into a fresh OUT/REP,
kills its whole process group (main process and pool workers) with SIGKILL
at a random moment inside a target stage (extract, metrics, statistics,
report), reruns ``pipeline all`` to completion in the same OUT/REP (no
``--force``: the rerun must not trust anything the killed run left half done)
and compares every table with the reference run's. The raw folder's SHA-256
manifest must not change. The plan is drawn from a fixed seed and printed.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

pytestmark = pytest.mark.slow

SEED = 20240611
# (target stage, trials): two random moments in each stage (each trial is a run, a kill and a rerun of
# the toy study, about 15 s; 15 trials took 234 s of CI's 30 minutes)
PLAN = [("extract", 2), ("metrics", 2), ("statistics", 2), ("report", 2)]
# where in a stage a kill lands: this fraction of its duration in the reference run. Not up to 1: the
# trials' stages run up to twice as fast or slow as the reference's on a loaded 2-core machine.
DELAY_FRACTION = (0.03, 0.6)
# the stage printing each summary line, in the registry's order (pipeline.stages.registry.STAGES)
LINES = ["extract", "metrics", "transmissibility", "ratings", "statistics", "predicted", "model-report",
         "discrepancy", "report"]
# the stage running after the last summary line seen (None: nothing printed yet)
RUNNING_AFTER = {None: "extract", "extract": "metrics", "metrics": "transmissibility",
                 "transmissibility": "ratings", "ratings": "statistics", "statistics": "predicted",
                 "predicted": "model-report", "model-report": "discrepancy", "discrepancy": "report",
                 "report": "finished"}
# the line after which each target stage runs (extract: the moment OUT/signals appears, see _start_marker)
BEFORE = {"extract": None, "metrics": "extract", "statistics": "ratings", "report": "discrepancy"}
RUN_TIMEOUT_S = 120


def _cmd(raw: Path, out: Path, rep: Path) -> list[str]:
    return [sys.executable, "-m", "pipeline", "all", "--raw", str(raw), "--out", str(out), "--reports", str(rep),
            "--jobs", "2"]


CODE: Path | None = None  # the frozen copy of the package every run of the test uses (_snapshot_code)


def _snapshot_code(dest: Path) -> Path:
    """Copy the ``pipeline`` package to ``dest``: every run of this test then runs the same code.

    The pipeline's own source is an input of every cache key (``pipeline.tables.code_sha256``), so an edit
    of the working tree during the test (another engineer's, an editor's autosave) would rightly make the
    rerun's tables differ from the reference's; a copy keeps the comparison about the kill alone.
    """
    import pipeline

    src = Path(pipeline.__file__).resolve().parent
    shutil.copytree(src, dest / "pipeline", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def _env() -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    if CODE is not None:  # first on sys.path, before the editable install's finder
        env["PYTHONPATH"] = os.pathsep.join([str(CODE), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _stage_of(line: str) -> str | None:
    head = line.split(":", 1)[0].strip()
    return head if head in LINES and ":" in line else None


class Run:
    """``pipeline all`` in its own session; stdout read line by line with arrival times."""

    def __init__(self, raw: Path, out: Path, rep: Path, cwd: Path):
        self.out = out
        self.stderr_path = cwd / f"stderr-{out.name}-{time.monotonic_ns()}.txt"
        self.stderr = open(self.stderr_path, "wb")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(_cmd(raw, out, rep), stdout=subprocess.PIPE, stderr=self.stderr,
                                     cwd=cwd, env=_env(), start_new_session=True)
        self.lines: list[tuple[float, str]] = []  # (seconds since start, line)
        self.cond = threading.Condition()
        self.done = False
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for raw_line in self.proc.stdout:
            with self.cond:
                self.lines.append((time.monotonic() - self.t0, raw_line.decode(errors="replace").rstrip("\n")))
                self.cond.notify_all()
        with self.cond:
            self.done = True
            self.cond.notify_all()

    def stages_seen(self) -> list[str]:
        with self.cond:
            return [s for _, line in self.lines if (s := _stage_of(line))]

    def wait_line(self, stage: str, timeout: float = RUN_TIMEOUT_S) -> bool:
        """Block until ``stage``'s summary line arrived; False if the process ended first."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not any(_stage_of(line) == stage for _, line in self.lines):
                if self.done or time.monotonic() > deadline:
                    return False
                self.cond.wait(0.05)
        return True

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:  # already finished
            pass

    def finish(self) -> int:
        try:
            rc = self.proc.wait(timeout=RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.kill()
            rc = self.proc.wait()
        self.reader.join(timeout=10)
        self.stderr.close()
        _wait_group_gone(self.proc.pid)
        return rc

    def line_times(self) -> dict[str, float]:
        return {s: t for t, line in self.lines if (s := _stage_of(line))}

    def stderr_text(self) -> str:
        return self.stderr_path.read_text(errors="replace")


def _wait_group_gone(pgid: int, timeout: float = 5.0) -> None:
    """Wait until no process of the killed group is left (pool workers die with it; none may write later)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        alive = [p for p in _group_members(pgid) if _state(p) not in ("Z", "X", None)]
        if not alive:
            return
        time.sleep(0.02)


def _group_members(pgid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if os.getpgid(int(d.name)) == pgid:
                    out.append(int(d.name))
            except (ProcessLookupError, PermissionError):
                pass
    return out


def _state(pid: int) -> str | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def _start_marker(out: Path) -> Path:
    """Created by extract.run before any export is read: the moment the extract stage proper starts."""
    return out / "signals"


def _wait_path(run: Run, path: Path, timeout: float = RUN_TIMEOUT_S) -> float | None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if run.proc.poll() is not None or time.monotonic() > deadline:
            return None
        time.sleep(0.002)
    return time.monotonic() - run.t0


# --- what is compared -------------------------------------------------------------


def manifest(root: Path) -> dict:
    """Every file's SHA-256 (relative path -> hash), and the set of directories."""
    files, dirs = {}, set()
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_dir():
            dirs.add(rel)
        else:
            files[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return {"files": files, "dirs": sorted(dirs)}


def leftovers(*roots: Path) -> list[str]:
    """Temporary files a killed write can leave behind (``.NAME.XXXX.tmp``, extract's ``.channels.*.arrow``)."""
    return sorted(f"{r.name}/{p.relative_to(r).as_posix()}" for r in roots if r.exists()
                  for p in r.rglob(".*") if p.is_file())


def file_set(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")}


# Provenance fields that may legitimately differ between two runs on the same raw folder into different
# OUT folders: none. Every path in provenance is relative to OUT or the raw folder (and the raw folder is
# the same path in every run), so the records must be equal field for field.
PROVENANCE_FIELDS_IGNORED: tuple[str, ...] = ()


def _provenance(meta: dict | None) -> dict | None:
    raw = (meta or {}).get(b"pipeline")
    if raw is None:
        return None
    prov = json.loads(raw)
    for f in PROVENANCE_FIELDS_IGNORED:
        prov.pop(f, None)
    return prov


def table_differences(ref_root: Path, got_root: Path) -> list[str]:
    """Differences between the tables (Parquet, and extract's per-run metric rows in Arrow IPC)."""
    diffs = []
    for ref in sorted(ref_root.rglob("*")):
        if ref.name.startswith(".") or ref.suffix not in (".parquet", ".arrow"):
            continue
        rel = ref.relative_to(ref_root).as_posix()
        got = got_root / rel
        if not got.exists():
            diffs.append(f"{rel}: missing")
            continue
        if ref.suffix == ".parquet":
            a, b = pq.read_table(ref), pq.read_table(got)
        else:
            with pa.memory_map(str(ref)) as s1, pa.memory_map(str(got)) as s2:
                a, b = pa.ipc.open_file(s1).read_all(), pa.ipc.open_file(s2).read_all()
        # NaN where the reference has NaN is the same content (Arrow's equals says NaN != NaN; the seat's
        # total-value rows carry NaN in the metrics the standard gives no total of)
        if not (a.schema.equals(b.schema, check_metadata=False) and a.to_pandas().equals(b.to_pandas())):
            diffs.append(f"{rel}: content differs ({a.num_rows} vs {b.num_rows} rows)")
        ma, mb = dict(a.schema.metadata or {}), dict(b.schema.metadata or {})
        pa_, pb_ = _provenance(ma), _provenance(mb)
        if pa_ != pb_:
            keys = sorted({*(pa_ or {}), *(pb_ or {})})
            diffs.append(f"{rel}: provenance differs in " +
                         ", ".join(k for k in keys if (pa_ or {}).get(k) != (pb_ or {}).get(k)))
        ma.pop(b"pipeline", None), mb.pop(b"pipeline", None)
        if ma != mb:
            diffs.append(f"{rel}: other schema metadata differs ({sorted(set(ma) ^ set(mb)) or 'values'})")
    return diffs


def compare_with_reference(ref_out: Path, ref_rep: Path, out: Path, rep: Path) -> list[str]:
    diffs = table_differences(ref_out, out)
    for name, a, b in (("OUT", ref_out, out), ("REP", ref_rep, rep)):
        fa, fb = file_set(a), file_set(b)
        if fa != fb:
            diffs.append(f"{name} file set differs: missing {sorted(fa - fb)[:5]}, extra {sorted(fb - fa)[:5]}")
    if (ref_out / "summary.json").exists():
        if not (out / "summary.json").exists():
            diffs.append("summary.json: missing")
        elif json.loads((ref_out / "summary.json").read_text()) != json.loads((out / "summary.json").read_text()):
            diffs.append("summary.json differs")
    if not (rep / "index.html").exists():
        diffs.append("index.html: missing")
    elif _page_key(rep / "index.html") != _page_key(ref_rep / "index.html"):
        diffs.append("index.html: cache key differs (drawn from other inputs)")
    figs_ref = {p.name for p in (ref_rep / "figures").glob("*.png")}
    figs = {p.name for p in (rep / "figures").glob("*.png")} if (rep / "figures").exists() else set()
    if figs != figs_ref:
        diffs.append(f"figures differ: missing {sorted(figs_ref - figs)}, extra {sorted(figs - figs_ref)}")
    return diffs


def _page_key(index: Path) -> str | None:
    import re

    m = re.search(r'<meta name="pipeline-cache-key" content="([0-9a-f]+)">', index.read_text(errors="replace"))
    return m.group(1) if m else None


# --- the test ---------------------------------------------------------------------


def _reference(raw: Path, base: Path) -> tuple[Path, Path, dict[str, tuple[float, float]]]:
    """The uninterrupted run and each target stage's window (start, end) in seconds after its trigger."""
    out, rep = base / "ref" / "out", base / "ref" / "rep"
    run = Run(raw, out, rep, base)
    t_start = _wait_path(run, _start_marker(out))
    rc = run.finish()
    assert rc == 0, f"reference run failed ({rc}):\n{run.stderr_text()[-3000:]}"
    times = run.line_times()
    assert set(BEFORE.values()) - {None} <= set(times) and "report" in times, times
    # each target stage ends with its own line; it starts at its trigger
    windows = {t: times[t] - (t_start if before is None else times[before]) for t, before in BEFORE.items()}
    return out, rep, windows


def test_sigkill_at_random_points_then_rerun_gives_the_same_tables(toy_raw, tmp_path, monkeypatch):
    t_begin = time.monotonic()
    monkeypatch.setattr(sys.modules[__name__], "CODE", _snapshot_code(tmp_path / "code"))
    raw = toy_raw
    before = manifest(raw)
    ref_out, ref_rep, windows = _reference(raw, tmp_path)
    print(f"\nreference run: {time.monotonic() - t_begin:.1f} s; stage windows (s): "
          + ", ".join(f"{k} {v:.3f}" for k, v in windows.items()))
    rng = random.Random(SEED)
    plan = []
    for target, n in PLAN:
        for _ in range(n):
            plan.append((target, rng.uniform(*DELAY_FRACTION) * windows[target]))
    rng.shuffle(plan)
    print("plan: " + "; ".join(f"{t} +{d * 1000:.0f} ms" for t, d in plan))

    results, failures = [], []
    for i, (target, delay) in enumerate(plan):
        out, rep = tmp_path / f"t{i:02d}" / "out", tmp_path / f"t{i:02d}" / "rep"
        run = Run(raw, out, rep, tmp_path)
        trigger = BEFORE[target]
        if trigger is None:
            ok = _wait_path(run, _start_marker(out)) is not None
        else:
            ok = run.wait_line(trigger)
        if ok:
            time.sleep(delay)
        run.kill()
        rc = run.finish()
        seen = run.stages_seen()
        hit = RUNNING_AFTER[seen[-1] if seen else None]
        left_by_kill = leftovers(out, rep)
        # the rerun, to completion, in the same folders
        rerun = Run(raw, out, rep, tmp_path)
        rrc = rerun.finish()
        diffs = [] if rrc == 0 else [f"rerun exit {rrc}: {rerun.stderr_text()[-2000:]}"]
        if rrc == 0:
            diffs += compare_with_reference(ref_out, ref_rep, out, rep)
        left = leftovers(out, rep)
        results.append({"trial": i, "target": target, "delay_ms": delay * 1000, "hit": hit,
                        "killed_rc": rc, "left_by_kill": left_by_kill, "left_after_rerun": left, "diffs": diffs})
        if diffs:
            failures.append(f"trial {i} (target {target}, +{delay * 1000:.0f} ms, hit {hit}): " + "; ".join(diffs))

    after = manifest(raw)
    print(f"{'trial':>5} {'target':<10} {'delay ms':>8} {'hit':<16} {'tmp left by kill':>16} "
          f"{'after rerun':>11}  result")
    for r in results:
        print(f"{r['trial']:>5} {r['target']:<10} {r['delay_ms']:>8.0f} {r['hit']:<16} "
              f"{len(r['left_by_kill']):>16} {len(r['left_after_rerun']):>11}  "
              f"{'same as reference' if not r['diffs'] else 'DIFFERS: ' + '; '.join(r['diffs'])[:300]}")
        for f in r["left_after_rerun"]:
            print(f"{'':>7}left after rerun: {f}")
    print(f"total: {time.monotonic() - t_begin:.1f} s")

    assert after == before, "the raw folder changed"
    assert not failures, "\n".join(failures)
    hits = {r["hit"] for r in results}
    assert {t for t, _ in PLAN} <= hits, f"not every target stage was hit by a kill: hit {sorted(hits)}"
    left = [f"trial {r['trial']}: {f}" for r in results for f in r["left_after_rerun"]]
    assert not left, "temporary files left behind after the rerun:\n" + "\n".join(left)
