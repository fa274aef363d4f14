"""Fan-out of independent tasks (searches, training repeats) through joblib: local processes, or a Dask
cluster via joblib's dask backend (a LocalCluster, or an existing scheduler). Results stream back as
they finish, so the caller can save each one at once and a killed run loses only the tasks in flight."""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator

import joblib
from tqdm.auto import tqdm

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.config import ExecutionParams


def n_workers(n_jobs: int) -> int:
    """Worker processes for `n_jobs`: the machine's cores for -1, else n_jobs itself."""
    return (os.cpu_count() or 1) if n_jobs == -1 else n_jobs


@contextmanager
def backend(execution: ExecutionParams, n_jobs: int) -> Iterator[int]:
    """Enter the configured joblib backend; yields the n_jobs to give joblib.Parallel."""
    if execution.backend == "local":
        yield n_workers(n_jobs)
        return
    from dask.distributed import Client, LocalCluster

    if execution.scheduler_address:  # its workers were checked before any stage (runner.run)
        client = Client(execution.scheduler_address)
        cluster = None
    else:
        cluster = LocalCluster(
            n_workers=n_workers(n_jobs), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    try:
        with joblib.parallel_config(backend="dask"):
            yield sum(client.nthreads().values())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def imap(fn: Callable[..., Any], tasks: Iterable[Any], n_jobs: int, desc: str, *shared: Any) -> Iterator[Any]:
    """fn(*shared, task) for every task, yielded as each finishes (any order), with a progress bar and
    rate. `shared` (the data) travels once per worker: joblib memory-maps it for local processes and its
    Dask backend scatters it, so workers read no files of the results folder."""
    tasks = list(tasks)
    if not tasks:
        return
    with tqdm(total=len(tasks), desc=desc, unit="task", dynamic_ncols=True) as bar:
        if n_jobs == 1:
            results: Iterable[Any] = (fn(*shared, t) for t in tasks)
        else:
            results = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
                joblib.delayed(fn)(*shared, t) for t in tasks
            )
        for result in results:
            bar.update()
            yield result
