"""Fan-out of independent tasks (searches, training repeats) through joblib: local processes, or a Dask
cluster via joblib's dask backend (a LocalCluster, or an existing scheduler). Results stream back as
they finish, so the caller can save each one at once and a killed run loses only the tasks in flight."""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator

import joblib
from tqdm.auto import tqdm

from pipeline import HASH_SEED
from pipeline.engine.errors import PipelineError

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.config import ExecutionParams

CONNECT_TIMEOUT_S = 5


def n_workers(n_jobs: int) -> int:
    """Worker processes for `n_jobs`: the machine's cores for -1, else n_jobs itself."""
    return (os.cpu_count() or 1) if n_jobs == -1 else n_jobs


def check_scheduler(address: str) -> None:
    """Fail fast, naming the address, when no Dask scheduler answers there."""
    from dask.distributed import Client

    try:
        Client(address, timeout=f"{CONNECT_TIMEOUT_S}s").close()
    except (OSError, TimeoutError) as exc:
        raise PipelineError(
            f"execution.scheduler_address: no Dask scheduler answers at {address} within {CONNECT_TIMEOUT_S} s ({exc})"
        ) from None


@contextmanager
def backend(execution: ExecutionParams, n_jobs: int) -> Iterator[int]:
    """Enter the configured joblib backend; yields the n_jobs to give joblib.Parallel."""
    if execution.backend == "local":
        yield n_workers(n_jobs)
        return
    from dask.distributed import Client, LocalCluster

    if execution.scheduler_address:
        check_scheduler(execution.scheduler_address)
        client = Client(execution.scheduler_address, timeout=f"{CONNECT_TIMEOUT_S}s")
        cluster = None
        probe = "string hashing probe"  # this process runs with HASH_SEED (the CLI re-executes with it)
        salted = [w for w, h in client.run(hash, probe).items() if h != hash(probe)]
        if salted:  # Dask's nanny gives workers HASH_SEED unless its pre-spawn-environ config says otherwise
            client.close()
            raise PipelineError(
                f"Dask workers {salted} run without PYTHONHASHSEED={HASH_SEED}: start them with it (dask's nanny default), or their searches will not repeat"
            )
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
