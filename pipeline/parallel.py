"""Map a function over independent items (runs, files): serial, process pool, or Dask.

Runs are independent, so every per-file stage is ``map_items(func, items)``.
Three executors, one interface, no scheduler of our own:

- ``"process"`` (default): :class:`concurrent.futures.ProcessPoolExecutor` with
  ``jobs`` workers (default: all cores); ``jobs=1`` runs in this process.
- ``"dask"``: an existing Dask distributed cluster at ``scheduler``
  (``tcp://host:8786``); the same function and items, shipped by Dask.

``func`` must be a module-level function (picklable) and its results small:
per-run results are streamed back in input order and bulky data (signals) are
written by the workers themselves, so memory does not grow with the number of
files. A progress bar shows on a terminal. Each worker process limits BLAS and
OpenMP to one thread: the pool is the parallelism, and a BLAS thread per core
in every worker oversubscribes the cores (``threadpoolctl``).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Iterable, Iterator, Sequence, TypeVar

from threadpoolctl import threadpool_limits
from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")

EXECUTORS = ("process", "dask")


def default_jobs() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def map_items(func: Callable[[T], R], items: Sequence[T], *, jobs: int | None = None,
              executor: str = "process", scheduler: str | None = None,
              desc: str = "", progress: bool | None = None) -> Iterator[R]:
    """Yield ``func(item)`` for every item, in input order."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    items = list(items)
    show = progress if progress is not None else (os.isatty(2) and len(items) > 20)
    bar = tqdm(total=len(items), desc=desc, disable=not show, unit="file")
    try:
        for result in _dispatch(func, items, jobs, executor, scheduler):
            bar.update(1)
            yield result
    finally:
        bar.close()


def _dispatch(func, items, jobs, executor, scheduler) -> Iterable:
    if executor == "dask":
        if not scheduler:
            raise ValueError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
        try:
            from distributed import Client
        except ImportError as err:  # the optional extra
            raise RuntimeError("the Dask executor needs `pip install 'pipeline[dask]'`") from err
        with Client(scheduler) as client:
            futures = client.map(func, items, pure=False)
            for fut in futures:
                yield fut.result()
            return
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {jobs}")
    if jobs == 1 or len(items) <= 1:
        yield from map(func, items)
        return
    # Workers take chunks as they finish one, so the last chunk sets how long the others wait at
    # the end: a few items a chunk keeps that short and the per-chunk cost still negligible.
    chunk = max(1, min(len(items) // (jobs * 8), 4))
    with ProcessPoolExecutor(max_workers=jobs, initializer=one_thread_per_worker) as pool:
        yield from pool.map(func, items, chunksize=chunk)


def one_thread_per_worker() -> None:
    """Pool initializer: one BLAS/OpenMP thread in this worker for its lifetime (every pool of ours uses it)."""
    global _LIMITS
    _LIMITS = threadpool_limits(limits=1)


_LIMITS = None  # a worker's thread limits (kept referenced for the worker's lifetime)
