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


def scheduler_lost(exc: BaseException, address: str) -> bool:
    """Whether `exc`, raised out of a stage on the cluster at `address`, is its scheduler going away: the
    futures it held cancelled as the client lost it, its connection closed, or a (re)connection to it
    refused or timed out (an OSError naming the address; any other OSError is the stage's own)."""
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    if isinstance(exc, FutureCancelledError):
        return exc.reason == "scheduler-connection-lost"
    return isinstance(exc, CommClosedError) or (
        isinstance(exc, (OSError, TimeoutError)) and address in str(exc)
    )


@contextmanager
def lost_scheduler_named(address: str) -> Iterator[None]:
    """Inside: a scheduler at `address` that goes away stops the run as a PipelineError (exit 2) naming it,
    instead of the client's reconnection tracebacks; its units are committed as they finish, so the next
    run resumes. Dask's own loggers in this process (the client's, its comms') are quieted meanwhile: what
    goes wrong reaches the CLI as an exception, and a lost scheduler as this message."""
    logs = [
        logging.getLogger(n)
        for n in ("distributed", *logging.root.manager.loggerDict)
        if n.startswith("distributed")
    ]
    levels = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    except Exception as exc:
        if not scheduler_lost(exc, address):
            raise
        raise PipelineError(
            f"the Dask scheduler at {address} went away ({type(exc).__name__}: {str(exc).splitlines()[0]}); "
            "finished stages and units are kept; run again to resume (start a scheduler there, or set "
            "execution.scheduler_address)"
        ) from None
    finally:
        for log, level in zip(logs, levels):
            log.setLevel(level)
