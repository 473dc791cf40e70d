"""The layout of a raw study folder (immutable input), and the one rule for writing one.

::

    RAW/
      participants.csv          participant table (docs/formats/rating-sheets.md)
      ratings/*.csv | *.xlsx    one rating sheet per participant
      dynosoft/**/*.xml         Dynosoft MX exports, any depth (.xml in any case)
      recordings/**/*.mf4|...   rig recordings (RPC III, MDF4/MDF3, TDMS), any depth,
      channels.toml             with the channel map that says what each channel is
      runs.csv                  and the run sheet that says what each run is
      study.toml                optional design and analysis settings

Raw data is read-only to every command but ``simulate-study``, and that one
writes only into a folder that does not exist or holds no file at all
(:func:`claim_for_writing`). :func:`raw_status` is the single place that
decides whether ``make all`` may simulate a study: only into the default
folder, only when it is empty.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from pipeline.errors import InputError
from pipeline.io.recording import format_of

EXPECTED_LAYOUT = """\
expected layout of a raw study folder:
  RAW/participants.csv          participant, sex, weight_kg, height_m, age_years
  RAW/ratings/*.csv | *.xlsx    one rating sheet per participant
  RAW/dynosoft/**/*.xml         one Dynosoft MX export per run, any depth
  RAW/recordings/**/*           and/or RPC III (.rsp .tim .drv), MDF (.mf4 .mdf .dat), TDMS (.tdms)
  RAW/channels.toml, RAW/runs.csv   the channel map and run sheet of the recordings
  RAW/study.toml                optional settings
(see docs/formats/ in the repository)"""

SHEET_SUFFIXES = (".csv", ".xlsx")
SIMULATED_FILE = "SIMULATED.txt"  # a simulated study says so in its raw folder
SHOWN = 5  # how many paths a message lists before "and N more"


@dataclass(frozen=True)
class RawLayout:
    root: Path
    exports: tuple[Path, ...]
    rating_sheets: tuple[Path, ...]
    participants: Path | None
    study_toml: Path | None
    recordings: tuple[Path, ...] = ()
    channel_map: Path | None = None
    run_sheet: Path | None = None

    def relative(self, path: Path | str) -> str:
        """Path relative to the raw folder, as stored in the tables and messages (portable)."""
        return relative_to(self.root, path)

    @property
    def ratings_dir(self) -> Path:
        return self.root / "ratings"


def relative_to(root: Path | str, path: Path | str) -> str:
    """``path`` relative to ``root`` (POSIX form) when inside it; otherwise unchanged (already relative)."""
    try:
        return Path(path).resolve().relative_to(Path(root).resolve()).as_posix()
    except ValueError:
        return str(path)


def files_under(root: Path) -> list[Path]:
    """Every file (or symlink, or anything that is not a folder) below ``root``, hidden ones included, sorted."""
    found = []
    for folder, dirs, files in os.walk(root):
        dirs.sort()
        for name in sorted(files):
            found.append(Path(folder) / name)
        # a symlink to a folder is listed as an entry, not followed
        found.extend(Path(folder) / d for d in dirs if (Path(folder) / d).is_symlink())
    return found


def listing(paths: list[Path], root: Path, shown: int = SHOWN) -> str:
    """``a, b, c and 4 more`` with paths relative to ``root``."""
    names = [relative_to(root, p) for p in paths[:shown]]
    more = f" and {len(paths) - shown} more" if len(paths) > shown else ""
    return ", ".join(names) + more


def discover(raw_dir: str | Path) -> RawLayout:
    """Find a raw folder's inputs, sorted so every run sees them in one order.

    Raises :class:`InputError` when the folder does not exist (with the expected layout).
    """
    root = Path(raw_dir)
    if not root.is_dir():
        what = "is not a folder" if root.exists() else "does not exist"
        raise InputError(str(root), "", f"raw folder {what}; check the path (RAW= / --raw)\n{EXPECTED_LAYOUT}")
    exports = tuple(sorted(p for p in (root / "dynosoft").rglob("*") if p.is_file() and p.suffix.lower() == ".xml"))
    sheets_dir = root / "ratings"
    sheets = tuple(sorted(p for p in sheets_dir.glob("*") if p.is_file() and p.suffix.lower() in SHEET_SUFFIXES
                          and not p.name.startswith(("~$", "."))))
    recordings = tuple(sorted(p for p in (root / "recordings").rglob("*") if p.is_file() and format_of(p)
                              and not p.name.startswith(".")))
    participants = root / "participants.csv"
    study = root / "study.toml"
    cmap, sheet = root / "channels.toml", root / "runs.csv"
    return RawLayout(root, exports, sheets, participants if participants.exists() else None,
                     study if study.exists() else None, recordings, cmap if cmap.exists() else None,
                     sheet if sheet.exists() else None)


def is_simulated(raw_dir: Path | None) -> bool:
    """Whether a raw folder holds a SIMULATED study (its ``SIMULATED.txt``)."""
    return raw_dir is not None and (Path(raw_dir) / SIMULATED_FILE).exists()


def export_problem(layout: RawLayout) -> str | None:
    """Why the folder cannot be extracted (no exports where they belong), or None (without the layout,
    which :func:`require_inputs` adds once)."""
    if layout.exports or layout.recordings:
        return None
    root = layout.root
    stray = [p for p in files_under(root) if p.suffix.lower() == ".xml"]
    loose = [p for p in files_under(root) if format_of(p)]
    msg = "no Dynosoft exports found under dynosoft/ and no recordings under recordings/"
    if stray or loose:
        if stray:
            msg += (f"; {len(stray)} .xml file(s) elsewhere in the folder: {listing(stray, root)} "
                    f"(exports belong under {root / 'dynosoft'}/, at any depth)")
        if loose:
            msg += (f"; {len(loose)} recording(s) elsewhere in the folder: {listing(loose, root)} "
                    f"(recordings belong under {root / 'recordings'}/, with channels.toml and runs.csv beside it)")
    elif not files_under(root):
        msg += "; the folder is empty"
    return msg


def sheets_problem(layout: RawLayout) -> str | None:
    """Why the rating sheets cannot be read as a study's, or None.

    A ``ratings/`` folder with no sheet in it, or sheets without ``participants.csv``. A folder
    with neither (a characterisation-only study) is fine here; the ratings stage checks that no
    export with an occupant is left without its sheets.
    """
    ratings_dir = layout.ratings_dir
    if ratings_dir.exists() and not layout.rating_sheets:
        there = files_under(ratings_dir)
        found = f"it holds {listing(there, layout.root)}" if there else "it is empty"
        return f"ratings/ holds no rating sheet (*.csv or *.xlsx; not ~$ lock files or hidden files): {found}"
    if layout.rating_sheets and layout.participants is None:
        return (f"participants.csv not found, but ratings/ holds {len(layout.rating_sheets)} sheet(s): the "
                "ratings cannot be checked against the participant table")
    return None


def require_inputs(layout: RawLayout, *, exports: bool = False, sheets: bool = False) -> None:
    """Raise one :class:`InputError` naming every layout problem of the inputs a command needs."""
    problems = []
    if exports and (p := export_problem(layout)):
        problems.append(p)
    if sheets and (p := sheets_problem(layout)):
        problems.append(p)
    if problems:  # the expected layout once, at the end
        raise InputError(str(layout.root), "", "; ".join(problems) + f"\n{EXPECTED_LAYOUT}")


def require_outside(raw_dir: Path, **folders: Path | None) -> None:
    """Outputs never go into the raw folder: refuse an output folder that is it or lies inside it."""
    raw = Path(raw_dir).resolve()
    for flag, folder in folders.items():
        if folder is None:
            continue
        f = Path(folder).resolve()
        if f == raw or raw in f.parents:
            raise InputError(f"--{flag.replace('_', '-')}", "", f"{folder} is inside the raw folder {raw_dir}: "
                             "raw data is read only; choose an output folder outside it")


# --- the one rule for writing a raw folder ------------------------------------

def claim_for_writing(out: str | Path) -> Path:
    """Check that ``out`` may receive a new raw study; return it. Raises :class:`InputError` otherwise.

    A raw folder is written only when it does not exist or holds no file at all, at any depth
    (hidden files, any name or case included): raw data is never modified, added to or replaced.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(str(out), "", "exists and is not a folder; a raw study is written only into a new or "
                         "empty folder")
    there = files_under(out) if out.exists() else []
    if there:
        raise InputError(str(out), "", f"is not empty ({len(there)} file(s): {listing(there, out)}); raw data is "
                         "immutable (never modified): a study is written only into a folder that does not exist or is "
                         "completely empty")
    return out


@contextmanager
def new_raw_folder(out: str | Path) -> Iterator[Path]:
    """Write a raw study into a staging folder beside ``out``; move it into place only when complete.

    ``out`` is claimed first (:func:`claim_for_writing`) and again before the move, so an
    interrupted or failed simulation leaves no half-written study that would later read as
    one (at most a hidden ``.NAME.partial-*`` folder beside it after a hard kill).
    """
    out = claim_for_writing(out).absolute()
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        yield staging
        claim_for_writing(out)
        if out.exists():  # holds at most empty folders: remove them bottom-up (rmdir refuses anything else)
            for folder, _dirs, _files in sorted(os.walk(out), key=lambda t: -len(Path(t[0]).parts)):
                os.rmdir(folder)
        os.rename(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


@dataclass(frozen=True)
class RawStatus:
    """What ``make all`` may do with a raw folder: ``study`` (read it) or ``simulate`` (write one there)."""

    action: str
    description: str


def raw_status(raw_dir: str | Path, *, default: bool) -> RawStatus:
    """Decide what to do with ``raw_dir`` before the stages run; raise :class:`InputError` when it cannot be used.

    ``default``: the folder is the project's default ``data/raw`` (the user did not name one). Only
    then, and only when it is missing or holds no file, may a SIMULATED study be written there. A
    folder the user named is never written to: missing or empty, it is an error.
    """
    root = Path(raw_dir)
    empty = not root.exists() or (root.is_dir() and not files_under(root))
    if empty:
        if default:
            what = "does not exist" if not root.exists() else "is empty"
            return RawStatus("simulate", f"{root} {what}: a SIMULATED study will be written there")
        what = "does not exist" if not root.exists() else "is empty"
        raise InputError(str(root), "", f"raw folder {what}; check the path (a folder given with RAW= or "
                         f"--raw is never filled with a simulated study)\n{EXPECTED_LAYOUT}")
    layout = discover(root)
    require_inputs(layout, exports=True, sheets=True)
    inputs = f"{len(layout.exports)} export(s)"
    if layout.recordings:
        inputs += f", {len(layout.recordings)} recording(s)"
    extra = f", {len(layout.rating_sheets)} rating sheet(s)" if layout.rating_sheets else ", no rating sheets"
    simulated = ", SIMULATED (SIMULATED.txt)" if (root / "SIMULATED.txt").exists() else ""
    return RawStatus("study", f"{root}: {inputs}{extra}{simulated}")
