"""The map over runs: serial, process pool and a local Dask cluster give the same results."""

import os

import pytest

from pipeline.parallel import map_items


def square_and_pid(x):
    return x * x, os.getpid()


def test_serial_and_process_pool_agree_and_keep_order():
    items = list(range(40))
    serial = [r for r, _ in map_items(square_and_pid, items, jobs=1)]
    pooled = list(map_items(square_and_pid, items, jobs=2))
    assert serial == [x * x for x in items] == [r for r, _ in pooled]
    assert len({pid for _, pid in pooled} - {os.getpid()}) >= 1  # ran in worker processes


def blas_threads(_x):
    import numpy  # noqa: F401 - the BLAS numpy loaded is the one to inspect
    from threadpoolctl import threadpool_info

    return [(pool["user_api"], pool["num_threads"]) for pool in threadpool_info()]


def test_each_worker_runs_one_blas_thread():
    """Two workers each with a BLAS thread per core oversubscribe the cores (the mixed models ran
    no faster on two workers than on one); the pool's initializer limits every worker to one."""
    pools = list(map_items(blas_threads, list(range(8)), jobs=2))
    seen = [p for per_item in pools for p in per_item]
    assert any(api == "blas" for api, _ in seen), seen  # numpy's BLAS was found in the workers
    assert all(n == 1 for _, n in seen), seen


def test_bad_options():
    with pytest.raises(ValueError, match="--jobs"):
        list(map_items(square_and_pid, [1, 2], jobs=0))
    with pytest.raises(ValueError, match="unknown executor"):
        list(map_items(square_and_pid, [1], executor="spark"))
    with pytest.raises(ValueError, match="--scheduler"):
        list(map_items(square_and_pid, [1], executor="dask"))


def test_dask_local_cluster():
    import distributed  # a test dependency: never skipped
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        got = [r for r, _ in map_items(square_and_pid, list(range(10)), executor="dask",
                                       scheduler=cluster.scheduler_address)]
    assert got == [x * x for x in range(10)]
