"""A full disk: ``pipeline all`` stops with exit status 3 and one clear line, and the tables stay as they were.

Two variants:

a. a real full disk: a small tmpfs mounted for the test (root, Linux); the
   first run fits, a ballast file then fills it to a few KiB and a rerun with
   ``--force`` must fail cleanly. Skipped, saying why, where ``mount`` is
   refused (b always runs);
b. always: ENOSPC injected into one chosen write of a rerun (``--force``) in
   a subprocess whose ``pyarrow.parquet`` writers or ``os.replace`` raise
   ``OSError(ENOSPC)`` for that one file: a table written by the main
   process, a streamed table, ``summary.json``, the report page, a figure,
   and a signals file written by an extract worker (which must not turn into
   a rejection of its export).

The contract (``pipeline/__main__.py``): exit status 3, on stderr one line
``error: cannot write <path>: <reason> ...`` naming the file and "No space
left on device", no traceback; every file written before byte-identical; no
temporary file left behind.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each case reruns most of `pipeline all`: ~5-15 s each on 2 cores

ENOSPC_TEXT = "No space left on device"
RUN_TIMEOUT_S = 180


def _snapshot_code(dest: Path) -> Path:
    """A copy of the package, so that every run of a test runs the same code (the code is part of every
    cache key and of the provenance written: an edit of the working tree mid-test would change the bytes)."""
    import pipeline

    src = Path(pipeline.__file__).resolve().parent
    shutil.copytree(src, dest / "pipeline", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def _env(code: Path, **extra) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1", **extra)
    env["PYTHONPATH"] = os.pathsep.join([str(code), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def _all(raw: Path, out: Path, rep: Path, *extra: str) -> list[str]:
    return ["all", "--raw", str(raw), "--out", str(out), "--reports", str(rep), "--jobs", "2", *extra]


def _pipeline(code: Path, args: list[str], cwd: Path, env_extra: dict | None = None,
              wrapper: str | None = None) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", wrapper, *args] if wrapper else [sys.executable, "-m", "pipeline", *args]
    return subprocess.run(cmd, cwd=cwd, env=_env(code, **(env_extra or {})), capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S)


def manifest(*roots: Path, exclude: tuple[Path, ...] = ()) -> dict[str, str]:
    """SHA-256 of every file under ``roots`` (key: root name / relative path)."""
    out = {}
    for root in roots:
        for p in sorted(root.rglob("*")):
            if p.is_file() and p not in exclude:
                out[f"{root.name}/{p.relative_to(root).as_posix()}"] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def temporaries(*roots: Path) -> list[str]:
    return sorted(f"{r.name}/{p.relative_to(r).as_posix()}" for r in roots for p in r.rglob(".*") if p.is_file())


def check_failure(res: subprocess.CompletedProcess, expected_path: Path | None, roots: tuple[Path, ...],
                  before: dict[str, str], exclude: tuple[Path, ...] = ()) -> str:
    """The contract of a failed write; returns the error line."""
    err = res.stderr
    assert res.returncode == 3, f"exit status {res.returncode}, expected 3\nstdout:\n{res.stdout[-2000:]}\n" \
                                f"stderr:\n{err[-4000:]}"
    assert "Traceback" not in err, f"a traceback instead of a message:\n{err[-4000:]}"
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, f"expected one error line on stderr, got {lines}\n{err[-3000:]}"
    line = lines[0]
    assert ENOSPC_TEXT in line, line
    m = re.match(r"error: cannot write (?P<path>/\S+?):? ", line)
    assert m, f"the error line does not start with 'error: cannot write <path>': {line!r}\n" \
              f"(the stages that ended before: {[ln.split(':')[0] for ln in res.stdout.splitlines()]})"
    named = Path(m["path"])
    assert any(named.is_relative_to(r) for r in roots), f"{named} is not under {[str(r) for r in roots]}: {line!r}"
    if expected_path is not None:
        assert named == expected_path, f"names {named}, expected {expected_path}: {line!r}"
    after = manifest(*roots, exclude=exclude)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    assert not changed, f"files changed by the failed run: {changed}"
    left = temporaries(*roots)
    assert not left, f"temporary files left behind: {left}"
    return line


# --- b. ENOSPC injected into one write --------------------------------------------

# Run as `python -c WRAPPER ARGS...`: the pipeline's main with one write failing as a full disk fails.
# FAIL_TARGET: the file's name; FAIL_HOW: "write" (pyarrow.parquet writers: the data write fails, after
# leaving a partial file, as on a real full disk) or "replace" (os.replace into that file fails).
# Pool workers are forked from this process and inherit the patch.
WRAPPER = r'''
import errno, os, sys
from pathlib import Path

TARGET, HOW = os.environ["FAIL_TARGET"], os.environ["FAIL_HOW"]
ARROW_TEXT = "Error writing bytes to file. Detail: [errno 28] No space left on device"  # pyarrow's words


def hit(path) -> bool:
    name = Path(str(path)).name
    return name == TARGET or name.startswith("." + TARGET + ".")  # the file, or its temporary file


if HOW == "replace":
    real_replace = os.replace

    def replace(src, dst, *args, **kwargs):
        if hit(dst):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst, *args, **kwargs)

    os.replace = replace
else:
    import pyarrow.parquet as pq

    real_write_table, RealWriter = pq.write_table, pq.ParquetWriter

    def write_table(table, where, *args, **kwargs):
        if hit(where):
            Path(where).write_bytes(b"PAR1\0\0\0")  # the part that fitted
            raise OSError(errno.ENOSPC, ARROW_TEXT)
        return real_write_table(table, where, *args, **kwargs)

    class ParquetWriter(RealWriter):
        def __init__(self, where, *args, **kwargs):
            self._fail = hit(where)
            super().__init__(where, *args, **kwargs)

        def write_table(self, table, *args, **kwargs):
            if self._fail:
                raise OSError(errno.ENOSPC, ARROW_TEXT)
            return super().write_table(table, *args, **kwargs)

    pq.write_table, pq.ParquetWriter = write_table, ParquetWriter

from pipeline.__main__ import main

sys.exit(main(sys.argv[1:]))
'''


@pytest.fixture(scope="module")
def baseline(toy_raw, tmp_path_factory):
    """One complete run (OUT, REP) and the code snapshot every run of this module uses."""
    base = tmp_path_factory.mktemp("disk_full")
    code = _snapshot_code(base / "code")
    out, rep = base / "out", base / "rep"
    res = _pipeline(code, _all(toy_raw, out, rep), base)
    assert res.returncode == 0, res.stderr[-4000:]
    return {"raw": toy_raw, "code": code, "out": out, "rep": rep}


# (case id, file that fails, how, where it lives)
CASES = [
    ("runs-main-process", "runs.parquet", "write", "out"),          # pipeline.tables.write_table, main process
    ("trial-metrics-streamed", "trial_metrics.parquet", "write", "out"),  # StreamingTable
    ("statistics-table", "power_law.parquet", "replace", "out"),    # a later stage, the commit step failing
    ("summary-json", "summary.json", "replace", "out"),              # atomic_write_bytes
    ("report-figure", "dci_by_frequency.png", "replace", "rep/figures"),  # not a figure's "failure": stops
    ("report-page", "index.html", "replace", "rep"),
]


@pytest.mark.parametrize("case, target, how, where", CASES, ids=[c[0] for c in CASES])
def test_enospc_on_one_write_fails_cleanly_and_keeps_the_tables(baseline, tmp_path, case, target, how, where):
    out, rep = tmp_path / "out", tmp_path / "rep"
    shutil.copytree(baseline["out"], out)
    shutil.copytree(baseline["rep"], rep)
    path = tmp_path / where / target
    assert path.exists(), f"{path} not written by the first run: the case needs updating"
    before = manifest(out, rep)
    res = _pipeline(baseline["code"], _all(baseline["raw"], out, rep, "--force"), tmp_path,
                    {"FAIL_TARGET": target, "FAIL_HOW": how}, WRAPPER)
    line = check_failure(res, path, (out, rep), before)
    print(f"\n{case}: {line}")


def test_enospc_in_an_extract_worker_is_not_a_bad_export(baseline, tmp_path):
    """A signals file that cannot be written: exit 3 naming it, and its export is not rejected."""
    out, rep = tmp_path / "out", tmp_path / "rep"
    shutil.copytree(baseline["out"], out)
    shutil.copytree(baseline["rep"], rep)
    signals = sorted((out / "signals").glob("*.parquet"))[0]
    for p in (out / "signals").glob(signals.stem + ".*"):  # the signals and the metric rows stored with them
        p.unlink()
    before = manifest(out, rep)
    res = _pipeline(baseline["code"], _all(baseline["raw"], out, rep), tmp_path,
                    {"FAIL_TARGET": signals.name, "FAIL_HOW": "write"}, WRAPPER)
    # rejected.parquet byte-identical (check_failure): the export is not taken for a bad file
    line = check_failure(res, signals, (out, rep), before)
    print(f"\nworker: {line}")


# --- a. a real full disk: a small tmpfs ---------------------------------------------


def _mount_tmpfs(where: Path, size: str) -> str | None:
    """Mount a tmpfs of ``size`` on ``where``; None if done, else why not."""
    if not sys.platform.startswith("linux"):
        return f"not Linux ({sys.platform})"
    if shutil.which("mount") is None:
        return "no mount command"
    where.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        return f"`mount -t tmpfs` refused (uid {os.getuid()}): {res.stderr.strip() or res.returncode}"
    return None


def _fill(disk: Path, keep: int) -> Path:
    """A ballast file leaving about ``keep`` bytes free on the file system of ``disk``."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    ballast = disk / "ballast.bin"
    with open(ballast, "wb") as f:
        os.posix_fallocate(f.fileno(), 0, max(0, free - keep))
    st = os.statvfs(disk)
    assert st.f_bavail * st.f_frsize <= keep + st.f_frsize, "the ballast did not fill the tmpfs"
    return ballast


def test_real_full_disk_tmpfs(toy_raw, tmp_path):
    disk = tmp_path / "disk"
    why = _mount_tmpfs(disk, "48m")
    if why:
        print(f"\nSKIPPED the real full-disk variant: {why}; the simulated ENOSPC tests cover the contract",
              file=sys.stderr)
        pytest.skip(f"real full disk (tmpfs) not available here: {why}; see the simulated ENOSPC tests")
    try:
        code = _snapshot_code(tmp_path / "code")
        out, rep = disk / "out", disk / "rep"
        first = _pipeline(code, _all(toy_raw, out, rep), tmp_path)
        assert first.returncode == 0, f"the first run must fit in the tmpfs:\n{first.stderr[-3000:]}"
        before = manifest(out, rep)
        ballast = _fill(disk, keep=16 * 1024)
        res = _pipeline(code, _all(toy_raw, out, rep, "--force"), tmp_path)
        line = check_failure(res, None, (out, rep), before)
        print(f"\nreal full disk: {line}")
        # once there is room again, the same command completes and gives the same tables
        ballast.unlink()
        again = _pipeline(code, _all(toy_raw, out, rep, "--force"), tmp_path)
        assert again.returncode == 0, again.stderr[-3000:]
        assert not temporaries(out, rep)
        after = manifest(out, rep)
        differ = sorted(k for k in before if k.startswith("out/") and after.get(k) != before[k])
        assert not differ, f"tables differ after the recovered run: {differ}"
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)
