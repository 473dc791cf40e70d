"""Stage ``extract``: Dynosoft exports and rig recordings -> runs.parquet, channels.parquet, signals/.

A recording (RPC III, MDF4/MDF3, TDMS under ``recordings/``) gives one run per
row of the run sheet ``runs.csv`` that names it, through the channel map
``channels.toml`` (``pipeline.io.mapped``): the same ``Export`` an XML export
gives, so that everything after this stage is the same for every format. Its
signals file is named by the hash of the recording, the row and the map. A
row whose file is missing, a recording no row names, a row or map fault is a
rejection with its reason; the other runs are kept.

Each export is parsed once (``pipeline.io.dynosoft``), converted to SI, and its
signals stored as ``signals/<sha256 of the export>.parquet`` (one float32
column per channel; the run's and channels' attributes in the metadata), and,
in the same pass, the run's metric rows for the study's metrics settings
(``pipeline.stages.metrics.cache_run_metrics``), which the metrics stage
gathers instead of reading the signals back. The
file name is the export's content hash, so an unchanged export is never parsed
again and two exports can never overwrite each other's signals. Refused files
and duplicated ``Test@id`` go to ``rejected.parquet``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from pipeline import config as config_mod
from pipeline.config import StudyConfig
from pipeline.errors import InputError, did_you_mean
from pipeline.io.channel_map import ChannelMap, read_channel_map
from pipeline.io.dynosoft import Export, parse_export
from pipeline.io.layout import RawLayout
from pipeline.io.mapped import export_from_recording
from pipeline.io.recording import format_of, read_recording
from pipeline.io.run_sheet import RunRow, read_run_sheet
from pipeline.io.ratings import read_ratings_dir
from pipeline.parallel import map_items
from pipeline.stages import metrics, transmissibility
from pipeline.stages.common import derived_channels, load_run, rejection_rows, stage_rejections, summary, update_rejected, writing
from pipeline.tables import StreamingTable, atomic_write_bytes, temporary_path, pandas_schema, provenance, read_provenance, sha256_file, write_table

STAGE = "extract"
SIGNALS_DIR = "signals"


def run_kind(export: Export) -> str:
    """``exposure`` (a person in the car), ``characterisation`` (empty or ballast) or ``other`` (not a sine)."""
    if export.wave_type != "sine":
        return "other"
    return "exposure" if export.occupant_id else "characterisation"


XML_FORMAT = "dynosoft-xml"


def run_record(export: Export, source_file: str, sha: str, signals_file: str, source_format: str = XML_FORMAT) -> dict:
    """runs.parquet's row of a run (``sha``: of its source file; ``source_format``: dynosoft-xml, rpc3,
    mdf4, mdf3 or tdms)."""
    amps = {a.corner: a for a in export.actuators}
    row = {
        "trial_id": export.test_id, "kind": run_kind(export), "participant": export.occupant_id,
        "ballast_kg": export.ballast_kg, "mode": export.mode, "wave_type": export.wave_type,
        "frequency_hz": export.frequency_hz, "duration_s": export.duration_s, "ramp_s": export.ramp_s,
        "sample_rate_hz": export.sample_rate_hz, "n_samples": export.n_samples, "started": export.started,
        "input_amplitude_mm": float(np.mean([a.amplitude_mm for a in export.actuators])) if export.actuators else np.nan,
        "source_file": source_file, "source_format": source_format, "source_sha256": sha, "clipped": export.clipped > 0,
        "clipped_samples": int(export.clipped), "signals_file": signals_file,
    }
    for corner in ("FL", "FR", "RL", "RR"):
        a = amps.get(corner)
        row[f"amplitude_mm_{corner}"] = a.amplitude_mm if a else np.nan
        row[f"phase_deg_{corner}"] = a.phase_deg if a else np.nan
    return row


def channel_records(export: Export) -> list[dict]:
    return [{
        "name": c.name, "id": c.id, "quantity": c.quantity, "units": c.units, "si_unit": c.si_unit,
        "location": c.location, "axis": c.axis, "x": c.x, "y": c.y, "z": c.z, "corner": c.corner,
        "sensitivity_v_per_g": c.sensitivity_v_per_g, "offset_v": c.offset_v, "range": c.range,
        "clipped_samples": int(c.clipped_samples),
    } for c in export.channels]


def extract_file(task: tuple) -> dict:
    """Worker: one export -> ``{"run", "channels", "cached"}`` or ``{"rejected"}``. Never raises on bad input.

    Anything else that goes wrong with reading one file (unreadable, or a
    fault of ours) is also that file's rejection, with the reason, so one file
    never stops the others. A rejection carries the export's ``Test@id`` when
    it can still be read from the bytes, so that its rating row can name the
    cause. Failing to *write* an output is no fault of the file: it raises
    :class:`~pipeline.tables.WriteError` and stops the stage.
    """
    path, rel = task[0], task[1]
    job = task[4] if len(task) > 4 else None  # a recording's run: its RecordingJob
    row_trial = job.row.trial_id if job is not None else None
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        return {"rejected": rejection_rows([InputError(rel, "", f"cannot read file: {err.strerror}", row_trial)],
                                           STAGE)[0]}
    trial = (lambda: row_trial) if job is not None else (lambda: declared_trial_id(data))
    try:
        return _extract_recording(task, data) if job is not None else _extract_file(task, data)
    except OSError:  # the export was read: an OSError now is a failed write (WriteError), no rejection
        raise
    except InputError as err:
        err.trial_id = err.trial_id or trial()
        return {"rejected": rejection_rows([err], STAGE)[0]}
    except Exception as err:  # noqa: BLE001 - keep the other files going, and say what happened
        reason = f"internal error {type(err).__name__}: {err} (please report: the file may be valid)"
        return {"rejected": rejection_rows([InputError(rel, "", reason, trial())], STAGE)[0]}


_TEST_ID = re.compile(rb"<Test\b[^>]*?\bid\s*=\s*(?:\"([^\"<>]{1,200})\"|'([^'<>]{1,200})')")


def declared_trial_id(data: bytes) -> str | None:
    """The ``Test@id`` an export declares, read leniently from its first 64 KiB (for a file the reader refused)."""
    m = _TEST_ID.search(data[:65536])
    if not m:
        return None
    raw = m.group(1) or m.group(2)
    try:
        return raw.decode("utf-8").strip() or None
    except UnicodeDecodeError:
        return None


def _rows_missing(target: Path, run: dict, metrics_settings, trans_key) -> tuple[bool, bool]:
    """Whether the run's metric rows / transmissibility rows for these settings are not stored yet."""
    m = metrics_settings is not None and not metrics.cache_file(target, metrics_settings[2]).exists()
    t = (trans_key is not None and transmissibility.analysed(run)
         and not transmissibility.cache_file(target, trans_key).exists())
    return m, t


def _store_rows(target: Path, run: dict, channels: list[dict], signals: dict, metrics_settings, trans_key,
                which: tuple[bool, bool] = (True, True)) -> None:
    """The run's metric and transmissibility rows, from its stored (float32 as float64) signals
    (the derived rigid-body channels computed once for both)."""
    if metrics_settings is None:
        return
    try:
        derived = derived_channels(channels, signals, metrics_settings[1])
    except Exception:  # noqa: BLE001 - each stage recomputes the run and says what is wrong
        return
    if which[0]:
        metrics.cache_run_metrics(target, run, channels, signals, *metrics_settings, derived=derived)
    if trans_key is not None and which[1]:
        transmissibility.cache_run_rows(target, run, channels, signals, metrics_settings[1], trans_key,
                                        derived=derived)


def cached_result(target: Path, sha: str, rel: str, metrics_settings, trans_key,
                  compute: bool = True) -> dict | None:
    """The worker's result for an export whose signals are stored under its hash (None if they are not):
    its run and channel records from the signals file's metadata, and any rows not stored yet
    (``compute=False``: None when some are not stored, for a worker to compute them)."""
    cached = read_provenance(target) if target.exists() else None
    if not (cached and cached.get("signals_key", cached.get("run", {}).get("source_sha256")) == sha):
        return None
    run = dict(cached["run"], source_file=rel)
    missing = _rows_missing(target, run, metrics_settings, trans_key)
    if any(missing) and not compute:
        return None
    if any(missing):
        # signals stored but not all their rows (a run killed in between, new code): the rows, from them
        _run, channels, signals = load_run(target)
        with writing(target):
            _store_rows(target, run, channels, signals, metrics_settings, trans_key, missing)
    return {"run": run, "channels": channel_batch(cached["channels"]), "cached": True, "sha256": sha}


def _extract_file(task: tuple, data: bytes) -> dict:
    _path, rel, signals_dir, metrics_settings = task
    sha = hashlib.sha256(data).hexdigest()
    return _extract(rel, sha, sha, Path(signals_dir), metrics_settings, lambda: (parse_export(data, source=rel), XML_FORMAT))


def _extract_recording(task: tuple, data: bytes) -> dict:
    _path, rel, signals_dir, metrics_settings, job = task
    sha = hashlib.sha256(data).hexdigest()

    def read():
        recording = read_recording(data, rel, job.channel_map.wants)
        return export_from_recording(recording, job.channel_map, job.row, job.sheet), recording.format

    return _extract(rel, sha, job.key(sha), Path(signals_dir), metrics_settings, read)


def _extract(rel: str, sha: str, key: str, signals_dir: Path, metrics_settings, read) -> dict:
    """The run of one source (``read()`` -> its Export and source format), stored under ``key`` (the
    export's hash; a recording's run: of the file, its run-sheet row and the map), or its stored result."""
    trans_key = _trans_key(metrics_settings)
    signals_rel = f"{SIGNALS_DIR}/{key[:32]}.parquet"
    target = signals_dir.parent / signals_rel
    hit = cached_result(target, key, rel, metrics_settings, trans_key)
    if hit is not None:
        return dict(hit, sha256=sha)
    export, source_format = read()
    run = run_record(export, rel, sha, signals_rel, source_format)
    channels = channel_records(export)
    stored = {c.name: c.data.astype(np.float32) for c in export.channels}
    table = pa.table({name: pa.array(values) for name, values in stored.items()})
    prov = provenance(STAGE, "signals", [{"path": rel, "sha256": sha}], {})
    prov.update(run=run, channels=channels, signals_key=key)
    with writing(target):
        # Sensor noise does not dictionary-encode or compress much: plain lz4 pages write 4x faster;
        # and nothing filters signals by value, so no min/max statistics (a quarter of the write).
        write_table(table, target, prov, compression="lz4", use_dictionary=False, write_statistics=False)
        if metrics_settings is not None:
            # One pass: the run's metric and transmissibility rows while its signals are in memory, from
            # the stored (float32) values, so that they are exactly what those stages would compute.
            signals = {name: values.astype(np.float64) for name, values in stored.items()}
            _store_rows(target, run, channels, signals, metrics_settings, trans_key)
    return {"run": run, "channels": channel_batch(channels), "cached": False, "sha256": sha}


@dataclass(frozen=True)
class RecordingJob:
    """What a worker needs to make one run of a recording: its run-sheet row, the map, the sheet's name."""

    row: RunRow
    channel_map: ChannelMap
    sheet: str

    def key(self, file_sha: str) -> str:
        text = f"{file_sha}|{self.row.key()}|{self.channel_map.sha256}"
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


def recording_jobs(layout: RawLayout) -> tuple[list[tuple[Path, RecordingJob]], list[dict], list[dict], dict]:
    """The runs the run sheet makes of the recordings: ``(path, job)`` per valid row whose file is
    there; the rejections (a sheet or map fault: every recording; a bad row; a row whose file is
    missing; a recording no row names); the sheet's and map's provenance sources and parameters."""
    if not layout.recordings and layout.run_sheet is None:
        return [], [], [], {}
    rels = {layout.relative(p): p for p in layout.recordings}
    errors: list[InputError] = []
    sources, params = [], {}
    parsed: dict[str, object] = {}  # kind -> the channel map or the run sheet read
    problems = []
    for kind, path, what, doc, reader in (("channel_map", layout.channel_map, "channels.toml", "channel-map",
                                           read_channel_map),
                                          ("run_sheet", layout.run_sheet, "runs.csv", "run-sheet", read_run_sheet)):
        if path is None:
            here = [p.name for p in layout.root.iterdir() if p.is_file()] if layout.root.is_dir() else []
            problems.append(InputError(what, "", f"missing: the recordings under recordings/ need {what} in the raw "
                                       f"folder beside them (docs/formats/{doc}.md){did_you_mean(what, here, 0.7)}"))
            continue
        try:
            parsed[kind] = reader(path, layout.relative(path))
        except InputError as err:
            problems.append(err)
            continue
        sources.append({"path": layout.relative(path), "sha256": parsed[kind].sha256})
        params[f"{kind}_sha256"] = parsed[kind].sha256
    if problems:  # no run of a recording can be made: each is rejected with every reason
        reason = "; ".join(str(e) for e in problems)
        for rel in rels:
            errors.append(InputError(rel, "", f"not read: {reason}"))
        return [], rejection_rows(errors, STAGE), sources, params
    cmap, sheet = parsed["channel_map"], parsed["run_sheet"]
    errors.extend(sheet.errors)
    jobs, named = [], set()
    for row in sheet.rows:
        rel = f"recordings/{row.file}" if not row.file.startswith("recordings/") else row.file
        named.add(rel)
        if rel not in rels:
            exists = (layout.root / rel).is_file()
            why = (f"{rel} is not a recording this pipeline reads (suffix)" if exists and not format_of(rel)
                   else f"file {rel} not found (files are named relative to recordings/)")
            errors.append(InputError(sheet.source, f"row {row.line}, column file", why, row.trial_id))
            continue
        jobs.append((rels[rel], RecordingJob(row, cmap, sheet.source)))
    for rel in rels:
        if rel not in named:
            errors.append(InputError(rel, "", f"no row of {sheet.source} names this recording: its runs are unknown "
                                     "(add a row per run, docs/formats/run-sheet.md)"))
    return jobs, rejection_rows(errors, STAGE), sources, params


def _trans_key(metrics_settings) -> str | None:
    """The transmissibility rows' settings key (the seat reference travels with the metrics settings)."""
    return transmissibility.run_parameters_key(metrics_settings[1]) if metrics_settings is not None else None


def channel_batch(channels: list[dict]) -> pa.RecordBatch:
    """A run's channel records as one Arrow batch (``CHANNEL_RECORD_SCHEMA``), made in the worker."""
    return pa.RecordBatch.from_pylist(channels, schema=CHANNEL_RECORD_SCHEMA)


def _runs_table(layout: RawLayout, runs: list[dict], rejected: list[dict]) -> tuple[pd.DataFrame, list[int], list]:
    """runs.parquet's rows (duplicated ``Test@id`` rejected, levels from the sheets), sorted by trial_id,
    with the position of each kept run in ``runs``; and the rejections, the duplicates added."""
    # The contract refuses two files with the same Test@id: neither can be trusted to be "the" run.
    by_id = defaultdict(list)
    for r in runs:
        by_id[r["trial_id"]].append(r["source_file"])
    dup = {t: files for t, files in by_id.items() if len(files) > 1}
    for r in runs:
        if r["trial_id"] in dup:
            others = [f for f in dup[r["trial_id"]] if f != r["source_file"]]
            rejected.extend(rejection_rows([InputError(r["source_file"], "Test@id",
                            f"duplicate Test@id '{r['trial_id']}' (also in {', '.join(others)})", r["trial_id"])],
                            STAGE))
    kept = [i for i, r in enumerate(runs) if r["trial_id"] not in dup]
    levels = _levels_from_sheets(layout)
    rows = []
    for i in kept:
        r = runs[i]
        r["level"] = levels.get(r["trial_id"]) if r["kind"] == "exposure" else None
        rows.append(r)
    runs_df = pd.DataFrame(rows, columns=RUN_COLUMNS)
    runs_df["_position"] = kept
    runs_df = runs_df.sort_values("trial_id", kind="stable")
    positions = runs_df.pop("_position").tolist()
    runs_df["level"] = runs_df["level"].astype("Int64")
    return runs_df, positions, rejected


def _write_channels(path: Path, prov: dict, spill: str, batches: list[int], runs_df: pd.DataFrame) -> None:
    """channels.parquet: batch ``batches[k]`` of the spill file for row k of ``runs_df``, in 500-run chunks."""
    schema = pandas_schema(CHANNEL_SCHEMA)
    with pa.memory_map(spill) as source, StreamingTable(path, prov, CHANNEL_SCHEMA) as table:
        reader = pa.ipc.open_file(source)
        chunk = []
        for b, tid, rel in zip(batches, runs_df["trial_id"], runs_df["source_file"]):
            rb = reader.get_batch(b)
            k = rb.num_rows
            chunk.append(pa.Table.from_batches([rb]).add_column(0, "trial_id", pa.array([tid] * k, pa.string()))
                         .append_column("source_file", pa.array([rel] * k, pa.string())))
            if len(chunk) == 500:
                table.write(pa.concat_tables(chunk).cast(schema))
                chunk = []
        if chunk:
            table.write(pa.concat_tables(chunk).cast(schema))


def _levels_from_sheets(layout: RawLayout) -> dict[str, int]:
    """trial_id -> level, from the rating sheets (the export itself does not record the level)."""
    if not layout.rating_sheets:
        return {}
    ratings, _errors = read_ratings_dir(list(layout.rating_sheets))  # errors are the ratings stage's to report
    levels: dict[str, set] = defaultdict(set)
    for tid, lvl in zip(ratings["trial_id"], ratings["level"]):
        levels[str(tid)].add(int(lvl))
    return {t: next(iter(v)) for t, v in levels.items() if len(v) == 1}


def _metrics_settings(layout: RawLayout, config: StudyConfig | None):
    """What the workers need to compute each run's metric rows for the study's settings, or None."""
    if config is None:
        try:
            config = config_mod.load(layout.root)
        except InputError:  # a bad study.toml is the metrics stage's to report
            return None
    return (config.metrics, (config.design.seat_reference_x_m, config.design.seat_reference_y_m),
            metrics.run_parameters_key(config))


MANIFEST = "manifest.json"  # signals/manifest.json: export -> (size, mtime_ns, sha256); --verify ignores it


def read_manifest(signals_dir: Path, raw_root: Path) -> dict[str, tuple[int, int, str]]:
    """relative path -> (size, mtime_ns, sha256) of the exports hashed by the last run on this raw folder."""
    try:
        doc = json.loads((Path(signals_dir) / MANIFEST).read_text(encoding="utf-8"))
        if doc.get("version") != 1 or doc.get("raw") != str(Path(raw_root).resolve()):
            return {}
        return {rel: (int(size), int(mtime), str(sha)) for rel, (size, mtime, sha) in doc["files"].items()}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def write_manifest(signals_dir: Path, raw_root: Path, files: dict[str, tuple[int, int, str]]) -> None:
    doc = {"version": 1, "raw": str(Path(raw_root).resolve()), "files": dict(sorted(files.items()))}
    data = json.dumps(doc, indent=0).encode("utf-8")
    path = Path(signals_dir) / MANIFEST
    try:
        if path.read_bytes() == data:  # unchanged: not rewritten
            return
    except OSError:
        pass
    atomic_write_bytes(path, data)


def _stat(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


def _up_to_date(layout: RawLayout, out_dir: Path, tasks: list, known: list[str], settings, trans_key) -> bool:
    """Whether runs.parquet and channels.parquet were written from exactly these exports (every one
    unchanged by the manifest), rating sheets, settings and code, and every run's signals and rows
    are stored: then there is nothing to do."""
    sources = [{"path": task[1], "sha256": sha} for task, sha in zip(tasks, known)]
    sources += [{"path": layout.relative(p), "sha256": sha256_file(p)} for p in layout.rating_sheets]
    key = provenance(STAGE, "runs", sources, {"raw": str(layout.root)})["cache_key"]
    for table in ("runs.parquet", "channels.parquet"):
        prov = read_provenance(out_dir / table) if (out_dir / table).exists() else None
        if not prov or prov.get("cache_key") != key:
            return False
    if sum(stage_rejections(out_dir, STAGE).values()):  # a rejection is said again by a run that reads
        return False
    for sha in known:
        target = out_dir / SIGNALS_DIR / f"{sha[:32]}.parquet"
        if not target.exists():
            return False
    runs = pd.read_parquet(out_dir / "runs.parquet", columns=["signals_file", "wave_type", "mode"])
    for f, wave, mode in zip(runs["signals_file"], runs["wave_type"], runs["mode"]):
        if any(_rows_missing(out_dir / f, {"wave_type": wave, "mode": mode}, settings, trans_key)):
            return False
    return True


def run(layout: RawLayout, out_dir: Path, *, jobs=None, executor="process", scheduler=None,
        config: StudyConfig | None = None, verify: bool = False, force: bool | None = None) -> dict:
    """``config``: the settings whose metric rows the workers compute in the same pass (default: study.toml).

    An export whose size and modification time are those of the manifest (``signals/manifest.json``)
    is not read again: its hash is the manifest's, and its records come from its signals file.
    ``verify=True`` reads and hashes every export all the same. ``force=False``: when every export is
    unchanged and the tables, signals and rows are those of the same inputs, settings and code, nothing
    is written ("up to date"); None (the default) or True: the tables are written again.
    """
    out_dir = Path(out_dir)
    signals_dir = out_dir / SIGNALS_DIR
    signals_dir.mkdir(parents=True, exist_ok=True)
    settings = _metrics_settings(layout, config)
    trans_key = _trans_key(settings)
    manifest = {} if verify else read_manifest(signals_dir, layout.root)
    tasks, stats = [], []
    for p in layout.exports:
        rel = layout.relative(p)
        tasks.append((str(p), rel, str(signals_dir), settings))
        stats.append(_stat(p))
    known = []  # per task: the manifest's hash when the export's size and mtime are unchanged
    for (_p, rel, _d, _s), st in zip(tasks, stats):
        entry = manifest.get(rel)
        known.append(entry[2] if entry is not None and st is not None and entry[:2] == st else None)
    # a recording's runs are read again each time (the manifest knows files, not run-sheet rows)
    rec_jobs, sheet_rejected, sheet_sources, sheet_params = recording_jobs(layout)
    for p, job in rec_jobs:
        tasks.append((str(p), layout.relative(p), str(signals_dir), settings, job))
        stats.append(None)
        known.append(None)
    if force is False and all(sha is not None for sha in known) and _up_to_date(layout, out_dir, tasks, known, settings, trans_key):
        n = len(tasks)
        summary(STAGE, files_read=0, runs=n, rejected=0, unchanged_exports_not_reparsed=n,
                **{"unchanged exports not re-read": n}, status="up to date, not recomputed")
        return {"runs": n, "rejected": 0, "skipped": True}
    # Each run's channel records go to a spill file as they come (memory: one row per run),
    # one Arrow batch per run, read back by position in the tables' order.
    spill = str(temporary_path(out_dir / "channels.parquet"))
    try:
        runs, rejected, cached, not_reread, hashed = [], list(sheet_rejected), 0, 0, {}
        # an unchanged export whose signals and rows are all stored: its records from the signals file here
        hits = [cached_result(signals_dir / f"{sha[:32]}.parquet", sha, task[1], settings, trans_key, compute=False)
                if sha is not None else None for task, sha in zip(tasks, known)]
        results = map_items(extract_file, [t for t, h in zip(tasks, hits) if h is None], jobs=jobs,
                            executor=executor, scheduler=scheduler, desc=STAGE)
        with writing(out_dir / "channels.parquet"), pa.ipc.new_file(spill, CHANNEL_RECORD_SCHEMA) as spill_writer:
            for task, st, hit in zip(tasks, stats, hits):
                res = hit if hit is not None else next(results)
                not_reread += hit is not None
                if "rejected" in res:
                    rejected.append(res["rejected"])
                    continue
                if st is not None:
                    hashed[task[1]] = (*st, res["sha256"])
                cached += res["cached"]
                runs.append(res["run"])  # run i's channels are batch i
                spill_writer.write_batch(res["channels"])
        runs_df, batches, rejected = _runs_table(layout, runs, rejected)
        sources = list({runs[i]["source_file"]: {"path": runs[i]["source_file"], "sha256": runs[i]["source_sha256"]}
                        for i in sorted(batches)}.values())  # a recording of several runs once
        sources += sheet_sources
        sources += [{"path": layout.relative(p), "sha256": sha256_file(p)} for p in layout.rating_sheets]
        params = {"raw": str(layout.root), **sheet_params}
        write_table(runs_df, out_dir / "runs.parquet", provenance(STAGE, "runs", sources, params))
        _write_channels(out_dir / "channels.parquet", provenance(STAGE, "channels", sources, params),
                        spill, batches, runs_df)
    finally:
        Path(spill).unlink(missing_ok=True)
    update_rejected(out_dir, STAGE, rejected)
    write_manifest(signals_dir, layout.root, hashed)

    # signals/<sha>.parquet and the metric rows signals/<sha>.metrics-<key>.arrow of the runs kept,
    # those rows only for the current settings
    keep = {Path(f).stem for f in runs_df["signals_file"]}
    rows_for = {metrics.cache_file(Path(f), settings[2]).name for f in runs_df["signals_file"]} if settings else None
    trans_for = ({transmissibility.cache_file(Path(f), trans_key).name for f in runs_df["signals_file"]}
                 if trans_key else None)
    for stale in signals_dir.glob("*"):
        name = stale.name
        if not stale.is_file() or name.startswith(".") or name == MANIFEST:
            continue
        if name.split(".")[0] not in keep or (rows_for is not None and ".metrics-" in name and name not in rows_for) \
                or (trans_for is not None and ".transmissibility-" in name and name not in trans_for):
            stale.unlink()
    formats = runs_df["source_format"].value_counts().sort_index()
    summary(STAGE, files_read=len(layout.exports) + len(layout.recordings) - not_reread, runs=len(runs_df),
            rejected=len(rejected), unchanged_exports_not_reparsed=cached,
            **{"unchanged exports not re-read": not_reread},
            **({"runs by source format": ", ".join(f"{f} {n}" for f, n in formats.items()) or "none"}
               if layout.recordings else {}),
            tables_written="runs.parquet channels.parquet signals/")
    return {"runs": len(runs_df), "rejected": len(rejected)}


RUN_COLUMNS = [
    "trial_id", "kind", "participant", "ballast_kg", "mode", "wave_type", "frequency_hz", "level",
    "duration_s", "ramp_s", "sample_rate_hz", "n_samples", "started", "input_amplitude_mm",
    *[f"amplitude_mm_{c}" for c in ("FL", "FR", "RL", "RR")], *[f"phase_deg_{c}" for c in ("FL", "FR", "RL", "RR")],
    "source_file", "source_format", "source_sha256", "clipped", "clipped_samples", "signals_file",
]
_S, _F, _I = pa.string(), pa.float64(), pa.int64()
CHANNEL_SCHEMA = pa.schema([
    ("trial_id", _S), ("name", _S), ("id", _I), ("quantity", _S), ("units", _S), ("si_unit", _S),
    ("location", _S), ("axis", _S), ("x", _F), ("y", _F), ("z", _F), ("corner", _S),
    ("sensitivity_v_per_g", _F), ("offset_v", _F), ("range", _F), ("clipped_samples", _I), ("source_file", _S),
])
CHANNEL_RECORD_SCHEMA = pa.schema([f for f in CHANNEL_SCHEMA if f.name not in ("trial_id", "source_file")])
