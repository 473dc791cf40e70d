"""The product stands alone: nothing reads the workspace's reference shelf beside the repository.

A user's clone has only the repository. Two checks:

- static: no file under pipeline/, tests/, bench/, .ci/, nor the Makefile or
  pyproject.toml, names a path into the shelf, an absolute path of this
  workspace, or climbs out of the repository from ``__file__``;
- at run time: a small end-to-end piece (``python -m pipeline models``, the
  thesis tables behind the predicted DCI and the P20 figure, the model-vs-thesis
  comparison, reading an example export) runs in a subprocess whose audit hook
  records every file it opens or lists; each must lie in the installed
  package, the Python installation / venv, the folder given to it (tmp) or the
  operating system's own read-only places.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pipeline

REPO = Path(__file__).resolve().parents[1]
SCANNED = ["pipeline", "tests", "bench", ".ci", "Makefile", "pyproject.toml"]
SHELF = "sha" + "red"  # spelled in two halves so that this file does not match its own patterns
PATTERNS = {
    "a path into the reference shelf": re.compile(r"(?<![\w-])" + SHELF + r"/"),
    "the shelf as a path component": re.compile(r"""["']""" + SHELF + r"""["']"""),
    "an absolute path of this workspace": re.compile(r"/" + "work" + r"/"),
}
PARENTS = re.compile(r"parents\[(\d+)\]((?:\.parent)*)")
PARENT_CHAIN = re.compile(r"__file__\)(?:\.resolve\(\))?((?:\.parent)+)")


def _files():
    for entry in SCANNED:
        p = REPO / entry
        if p.is_file():
            yield p
        elif p.is_dir():
            yield from (f for f in sorted(p.rglob("*")) if f.is_file() and "__pycache__" not in f.parts)


def test_no_file_names_a_path_outside_the_repository():
    me = Path(__file__).resolve()
    found = []
    for f in _files():
        if f.resolve() == me:
            continue
        try:
            text = f.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # binary (images, parquet): no paths to check
        rel = f.relative_to(REPO)
        depth = len(rel.parts)  # parents[depth - 1] of this file is the repository's root
        for n, line in enumerate(text.splitlines(), 1):
            for what, pat in PATTERNS.items():
                if pat.search(line):
                    found.append(f"{rel}:{n}: {what}: {line.strip()}")
            ups = [int(m.group(1)) + m.group(2).count(".parent") for m in PARENTS.finditer(line)]
            ups += [m.group(1).count(".parent") - 1 for m in PARENT_CHAIN.finditer(line)]
            if any(u >= depth for u in ups):
                found.append(f"{rel}:{n}: climbs above the repository from __file__: {line.strip()}")
    assert not found, "\n".join(found)


# Run in a fresh interpreter: the hook is installed before pipeline is imported, so imports count too.
_SCRIPT = r'''
import json, os, sys

out = sys.argv[1]
seen, recording = [], [True]


def hook(event, args):
    if recording[0] and event in ("open", "os.listdir", "os.scandir") and args and args[0] is not None:
        if isinstance(args[0], (str, bytes, os.PathLike)):
            seen.append(os.path.abspath(os.fsdecode(args[0])))


sys.addaudithook(hook)

import numpy as np
import pandas as pd

from pipeline import reference
from pipeline.__main__ import main
from pipeline.dynamics.compare import compare_with_thesis
from pipeline.io.dynosoft import read_export
from pipeline.report.simulation import plot_p20_vs_thesis
from pipeline.stages import predicted
from pipeline.stats import predicted as P

assert main(["models"]) in (0, None)
# predicted DCI: the thesis columns come from package data
th = P.read_thesis()
assert th is not None and len(th) == 41
curves = pd.DataFrame({"mode": "heave", "frequency_hz": 4.0, "level": [1, 2, 3, 4, 5],
                       "mean_rating": [1.5, 2.5, 3.0, 4.0, 4.5], "mean_seat_rms_ms2": [0.1, 0.16, 0.25, 0.4, 0.63]})
curves.to_parquet(os.path.join(out, "discomfort_curves.parquet"))
predicted.run(out)
t = pd.read_parquet(os.path.join(out, "predicted_dci.parquet"))
assert len(t) == 41 and t["thesis_dci"].notna().all() and t["predicted_dci"].notna().sum() == 1, t
# the P20 figure beside Table 5.1
p20 = reference.read_csv("thesis_table_5_1_P20.csv")
p20.to_parquet(os.path.join(out, "ratings.parquet"))
png = plot_p20_vs_thesis(os.path.join(out, "ratings.parquet"), os.path.join(out, "p20.png"))
assert os.path.getsize(png) > 10_000
assert len(reference.measured_resonances()) == 20
assert compare_with_thesis()["ours"].notna().all()
assert read_export(os.path.join(out, "example.xml")).n_samples == 40

recording[0] = False
with open(os.path.join(out, "opened.json"), "w") as fh:
    json.dump(sorted(set(os.path.realpath(p) for p in seen)), fh)
'''

# The operating system's own places a library may read (CPU and cgroup limits, time zones, devices) and the
# system font folders matplotlib lists when it builds its font cache.
SYSTEM = ("/proc", "/sys", "/dev", "/etc", "/usr/share/zoneinfo", "/usr/lib/locale", "/usr/share/locale")


def _font_dirs() -> set[str]:
    """The font folders, and the folders their symlinked fonts resolve to (Debian links e.g.
    /usr/share/fonts/opentype/mathjax to /usr/share/javascript/mathjax/fonts)."""
    from matplotlib import font_manager as fm

    dirs = [d for d in (*fm.X11FontDirectories, *fm.OSXFontDirectories) if not d.startswith("~")]
    out = {os.path.realpath(d) for d in dirs}
    for d in dirs:
        for root, _sub, files in os.walk(d, followlinks=True):
            out |= {os.path.dirname(os.path.realpath(os.path.join(root, f))) for f in files}
    return out


def test_end_to_end_opens_nothing_outside_package_python_and_tmp(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(REPO / "docs" / "formats" / "examples" / "short-heave-5Hz.xml", work / "example.xml")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "MPL"))}
    env.update(HOME=str(work), TMPDIR=str(work), MPLCONFIGDIR=str(work), MPLBACKEND="Agg",
               OPENBLAS_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    run = subprocess.run([sys.executable, "-c", _SCRIPT, str(work)], cwd=work, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-4000:]
    opened = json.loads((work / "opened.json").read_text())
    assert any(p.endswith("thesis_tables_7_2_to_7_4_predicted_dci.csv") for p in opened)  # the hook saw reads

    def real(p) -> str:
        return os.path.realpath(p)

    allowed = {real(Path(pipeline.__file__).parent), real(work)}
    allowed |= {real(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix)}
    allowed |= set(SYSTEM) | _font_dirs()

    def inside(p: str) -> bool:
        return any(p == a or p.startswith(a.rstrip(os.sep) + os.sep) for a in allowed)

    outside = [p for p in opened if not inside(p)]
    assert not outside, "opened outside the package, Python and the given folder:\n" + "\n".join(outside)
    # in particular nothing else of the repository (docs, README, the folder above it)
    repo = real(REPO) + os.sep
    package = real(Path(pipeline.__file__).parent) + os.sep
    assert not [p for p in opened if p.startswith(repo) and not p.startswith(package) and not inside(p)]
