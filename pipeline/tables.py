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
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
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


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp, **{"compression": "zstd", **parquet_options})
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp")
        os.close(fd)
        return self

    def write(self, df: pd.DataFrame | pa.Table) -> None:
        if not len(df):
            return
        table = df if isinstance(df, pa.Table) else pa.Table.from_pandas(df, schema=self.schema, preserve_index=False)
        if self.writer is None:
            meta = dict(table.schema.metadata or {})
            meta[META_KEY] = json.dumps(self.prov, sort_keys=True, default=str).encode()
            self.schema = table.schema.with_metadata(meta)
            self.writer = pq.ParquetWriter(self.tmp, self.schema, **self.options)
        self.writer.write_table(table.cast(self.schema))
        self.rows += len(df)

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self.writer is not None:
                self.writer.close()
            if exc_type is None:
                if self.writer is None:  # nothing written: an empty table, still with provenance
                    Path(self.tmp).unlink(missing_ok=True)
                    empty = self.schema.empty_table() if self.schema is not None else pd.DataFrame()
                    write_table(empty, self.path, self.prov)
                else:
                    os.replace(self.tmp, self.path)
        finally:
            Path(self.tmp).unlink(missing_ok=True)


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
