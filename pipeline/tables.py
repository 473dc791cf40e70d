"""Parquet tables: atomic writes, provenance metadata, stage cache keys.

Every table the pipeline writes carries, under the Parquet key-value metadata
key ``pipeline``, a JSON object::

    {"pipeline_version": "0.1.0", "stage": "metrics", "table": "trial_metrics",
     "sources": [{"path": "...", "sha256": "..."}, ...],
     "parameters": {...}, "cache_key": "..."}

``cache_key`` is a hash of the stage, the pipeline version, the hash of the
pipeline's own code, the parameters and the source hashes: a stage whose outputs already carry the key it would compute
is not redone. Writes go to a temporary file in the target folder and are
renamed into place, so a reader never sees half a table.

A write that fails (disk full, no permission) raises :class:`WriteError`, an
``OSError`` naming the target file, and leaves the previous file as it was.
A process killed mid-write (SIGKILL, power loss) can leave its temporary
file behind: temporary files are named ``.NAME.pid<PID>-<HOST>-XXXXXXXX.tmp``
after their writer, and the first write of a later run into that folder
removes those whose writer is no longer running (:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import socket
import tempfile
from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import __version__

META_KEY = b"pipeline"


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in chunks (bounded memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@functools.lru_cache(maxsize=1)
def code_sha256() -> str:
    """Hash of the pipeline package's own source and parameter files: code is an input too."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".toml", ".csv") and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def cache_key(stage: str, parameters: Mapping[str, Any], sources: Iterable[Mapping[str, str]]) -> str:
    """Hash identifying one stage's computation: version, code, parameters, input hashes."""
    payload = {
        "stage": stage,
        "pipeline_version": __version__,
        "code_sha256": code_sha256(),
        "parameters": parameters,
        "sources": sorted((s["path"], s["sha256"]) for s in sources),
    }
    return sha256_bytes(json.dumps(payload, sort_keys=True, default=str).encode())


def provenance(stage: str, table: str, sources: Iterable[Mapping[str, str]],
               parameters: Mapping[str, Any]) -> dict:
    """The provenance record stored in a table's metadata."""
    sources = [{"path": str(s["path"]), "sha256": str(s["sha256"])} for s in sources]
    return {
        "pipeline_version": __version__,
        "stage": stage,
        "table": table,
        "sources": sources,
        "parameters": dict(parameters),
        "cache_key": cache_key(stage, parameters, sources),
    }


class WriteError(OSError):
    """An output could not be written: ``filename`` is the target (not its temporary file),
    ``errno``/``strerror`` the system's reason (e.g. ENOSPC, "No space left on device")."""


def write_error(err: OSError, path: str | os.PathLike) -> OSError:
    """``err`` as a :class:`WriteError` naming ``path``, with the plain system message (Arrow's
    "Error writing bytes to file. Detail: [errno 28] ..." becomes "No space left on device")."""
    if isinstance(err, WriteError) or not err.errno:
        return err
    return WriteError(err.errno, os.strerror(err.errno), str(path))


# --- temporary files -------------------------------------------------------------------------

_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
_TEMPORARY = re.compile(r"^\..+\.pid(?P<pid>\d+)-(?P<host>[0-9a-f]{8})-[A-Za-z0-9_]+\.tmp$")
_swept: set[tuple[int, str]] = set()


def _writer_gone(pid: int) -> bool:
    """True when no live process has this pid (a zombie, killed but not yet reaped, is gone too)."""
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state in ("Z", "X")


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files in ``folder`` left by writers of this host that are no longer running
    (a killed run's half-written tables). Those of live writers, and any other file, are left alone."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMPORARY.match(entry.name)
        if m and m["host"] == _HOST and _writer_gone(int(m["pid"])):
            try:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
            except OSError:  # removed meanwhile by another process sweeping too, or not ours to remove
                pass
    return removed


def temporary_path(path: str | os.PathLike) -> Path:
    """A new empty temporary file next to ``path`` (same folder, so that ``os.replace`` is atomic),
    named after this process; the first call for a folder sweeps it (:func:`remove_stale_temporaries`).
    Raises :class:`WriteError` naming ``path`` if it cannot be created."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        swept = (os.getpid(), str(path.parent.resolve()))
        if swept not in _swept:
            _swept.add(swept)
            remove_stale_temporaries(path.parent)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.pid{os.getpid()}-{_HOST}-",
                                   suffix=".tmp")
    except OSError as err:
        raise write_error(err, path) from err
    os.close(fd)
    return Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    """Rename the finished temporary file into place (the one step that makes the new table visible)."""
    try:
        os.replace(tmp, path)
    except OSError as err:
        raise write_error(err, path) from err


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        try:
            with open(tmp, "wb") as f:
                f.write(data)
        except OSError as err:
            raise write_error(err, path) from err
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_table(df: pd.DataFrame | pa.Table, path: str | os.PathLike, prov: Mapping[str, Any],
                schema: pa.Schema | None = None, **parquet_options) -> Path:
    """Write a table to Parquet atomically with ``prov`` in its metadata.

    ``parquet_options`` go to :func:`pyarrow.parquet.write_table` (default zstd).
    """
    path = Path(path)
    table = df if isinstance(df, pa.Table) else pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[META_KEY] = json.dumps(prov, sort_keys=True, default=str).encode()
    table = table.replace_schema_metadata(meta)
    tmp = temporary_path(path)
    try:
        try:
            pq.write_table(table, tmp, **{"compression": "zstd", **parquet_options})
        except OSError as err:
            raise write_error(err, path) from err
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def pandas_schema(schema: pa.Schema, nullable_int: Iterable[str] = ()) -> pa.Schema:
    """``schema`` with the pandas metadata ``pa.Table.from_pandas`` gives a frame of these columns.

    For tables built in Arrow but read with pandas as if written from it:
    strings as ``str``, ``nullable_int`` columns as ``Int64``.
    """
    nullable_int = set(nullable_int)
    dtypes = {pa.string(): "str", pa.float64(): "float64", pa.int64(): "int64", pa.bool_(): "bool"}
    probe = pd.DataFrame({f.name: pd.Series([], dtype="Int64" if f.name in nullable_int else dtypes[f.type])
                          for f in schema})
    return pa.Table.from_pandas(probe, schema=schema, preserve_index=False).schema


class StreamingTable:
    """Write a table in batches (bounded memory), atomically, with provenance.

    ``with StreamingTable(path, prov) as out: out.write(batch_df)``; the file
    appears under ``path`` only when the block ends without an error. The
    first batch fixes the schema; later batches are cast to it.
    """

    def __init__(self, path: str | os.PathLike, prov: Mapping[str, Any], schema: pa.Schema | None = None,
                 **parquet_options):
        self.path = Path(path)
        self.prov = prov
        self.schema = schema
        self.options = {"compression": "zstd", **parquet_options}
        self.writer: pq.ParquetWriter | None = None
        self.rows = 0

    def __enter__(self) -> "StreamingTable":
        self.tmp = temporary_path(self.path)
        return self

    def write(self, df: pd.DataFrame | pa.Table) -> None:
        if not len(df):
            return
        table = df if isinstance(df, pa.Table) else pa.Table.from_pandas(df, schema=self.schema, preserve_index=False)
        if self.writer is None:
            meta = dict(table.schema.metadata or {})
            meta[META_KEY] = json.dumps(self.prov, sort_keys=True, default=str).encode()
            self.schema = table.schema.with_metadata(meta)
            try:
                self.writer = pq.ParquetWriter(self.tmp, self.schema, **self.options)
            except OSError as err:
                raise write_error(err, self.path) from err
        batch = table.cast(self.schema)
        try:
            self.writer.write_table(batch)
        except OSError as err:
            raise write_error(err, self.path) from err
        self.rows += len(df)

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self.writer is not None:
                try:
                    self.writer.close()
                except OSError as err:
                    if exc_type is None:  # else the block's own error is the one to see
                        raise write_error(err, self.path) from err
            if exc_type is None:
                if self.writer is None:  # nothing written: an empty table, still with provenance
                    self.tmp.unlink(missing_ok=True)
                    empty = self.schema.empty_table() if self.schema is not None else pd.DataFrame()
                    write_table(empty, self.path, self.prov)
                else:
                    _commit(self.tmp, self.path)
        finally:
            self.tmp.unlink(missing_ok=True)


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    return pq.read_table(path).to_pandas()


def read_provenance(path: str | os.PathLike) -> dict | None:
    """The provenance record of a table, or None if absent or unreadable."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowInvalid):
        return None
    raw = meta.get(META_KEY)
    return json.loads(raw) if raw else None


def is_current(paths: Iterable[str | os.PathLike], key: str) -> bool:
    """True when every path exists and carries provenance with this cache key."""
    for p in paths:
        prov = read_provenance(p) if Path(p).exists() else None
        if not prov or prov.get("cache_key") != key:
            return False
    return True
