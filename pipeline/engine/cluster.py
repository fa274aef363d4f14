"""A Dask cluster that the stages may run on, checked for the CLI's pins (pipeline.engine.kernels) before any
stage starts: a module of its own so that only the runner imports it, not the stages' code keys."""

from __future__ import annotations

import logging
from contextlib import contextmanager
from typing import Iterator

from distributed.diagnostics.plugin import WorkerPlugin

from pipeline import HASH_SEED
from pipeline.engine.errors import PipelineError
from pipeline.engine.kernels import kernel_pins

CONNECT_TIMEOUT_S = 5
PROBE = "string hashing probe"  # hashed on each side: equal hashes, equal PYTHONHASHSEED


def check_cluster(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fail fast, naming what to change, before any stage runs on the Dask scheduler at `address`: when no
    scheduler answers there; when its workers run without this process's string-hashing salt (their
    searches would not repeat); when they run other kernel pins (their searches and networks would go elsewhere).
    Only the workers' starter can fix the last two, before their Python starts."""
    from dask.distributed import Client

    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise PipelineError(
            f"execution.scheduler_address: no Dask scheduler answers at {address} within {timeout_s} s ({exc})"
        ) from None
    with client:
        salted = sorted(w for w, h in client.run(hash, PROBE).items() if h != hash(PROBE))
        ours = kernel_pins()
        unlike = {w: k for w, k in client.run(kernel_pins).items() if k != ours}
        if not salted and not unlike:  # a worker that joins later is checked as it joins
            client.register_plugin(PinGuard(ours, hash(PROBE)), name=PinGuard.name)
    if salted:  # a nanny gives its worker HASH_SEED (dask's own) unless pre-spawn-environ says otherwise
        raise PipelineError(
            f"Dask workers {salted} run without PYTHONHASHSEED={HASH_SEED}: start them with "
            f"it (dask's nanny default), or their searches will not repeat"
        )
    if unlike:
        raise PipelineError(
            f"Dask workers {sorted(unlike)} run other CPU kernel or thread pins ({next(iter(unlike.values()))}) "
            f"than this process ({ours}): start them with {_pin_words(ours)}, or their searches and networks "
            "will differ from a local run's"
        )


def _pin_words(pins: dict[str, str]) -> str:
    return " ".join(f"{k}={v}" for k, v in pins.items() if v != "unpinned") or "those variables unset"


class PinGuard(WorkerPlugin):
    """Registered on the scheduler once its workers pass check_cluster: every worker that joins later (a
    replacement, an autoscaler's) runs `setup` as it registers, before it handles any message of the
    scheduler's, and one with another salt or other pins closes itself and its nanny, so it runs no task
    (the scheduler gives whatever it was handed to the others)."""

    name = "pe-selfcollision-pins"

    def __init__(self, pins: dict[str, str], salted_probe: int):
        self.pins, self.salted_probe = pins, salted_probe

    def setup(self, worker) -> None:
        """Dask's hook, on the worker as it registers."""
        theirs = kernel_pins()
        if theirs == self.pins and hash(PROBE) == self.salted_probe:
            return
        why = f"its pins {theirs} or its PYTHONHASHSEED differ from the run's ({_pin_words(self.pins)})"
        logging.getLogger(__name__).error("refused worker %s: %s", worker.address, why)
        worker.loop.add_callback(worker.close, nanny=True, reason=f"pe-selfcollision refused it: {why}")


def scheduler_lost(exc: BaseException) -> bool:
    """Whether `exc`, raised out of a stage on an external cluster, is the scheduler going away: the
    futures it held cancelled as the client lost it, or the client's (re)connection refused or timed out."""
    from distributed.client import FutureCancelledError

    if isinstance(exc, FutureCancelledError):
        return exc.reason == "scheduler-connection-lost"
    return isinstance(exc, (OSError, TimeoutError))


@contextmanager
def lost_scheduler_named(address: str) -> Iterator[None]:
    """Inside: a scheduler at `address` that goes away stops the run as a PipelineError (exit 2) naming it,
    instead of the client's reconnection tracebacks; its units are committed as they finish, so the next
    run resumes. The client's own error log is quieted meanwhile: what went wrong is this message."""
    client_log = logging.getLogger("distributed.client")
    level = client_log.level
    client_log.setLevel(logging.CRITICAL)
    try:
        yield
    except Exception as exc:
        if not scheduler_lost(exc):
            raise
        raise PipelineError(
            f"the Dask scheduler at {address} went away ({type(exc).__name__}: {str(exc).splitlines()[0]}); "
            "finished stages and units are kept; run again to resume (start a scheduler there, or set "
            "execution.scheduler_address)"
        ) from None
    finally:
        client_log.setLevel(level)
