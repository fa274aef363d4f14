"""A Dask cluster that the stages may run on, checked for the CLI's pins (pipeline.engine.kernels) before any
stage starts: a module of its own so that only the runner imports it, not the stages' code keys."""

from __future__ import annotations

from pipeline import HASH_SEED
from pipeline.engine.errors import PipelineError
from pipeline.engine.kernels import kernel_pins

CONNECT_TIMEOUT_S = 5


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
    probe = "string hashing probe"
    with client:
        salted = sorted(w for w, h in client.run(hash, probe).items() if h != hash(probe))
        ours = kernel_pins()
        unlike = {w: k for w, k in client.run(kernel_pins).items() if k != ours}
    if salted:  # a nanny gives its worker HASH_SEED (dask's own) unless pre-spawn-environ says otherwise
        raise PipelineError(
            f"Dask workers {salted} run without PYTHONHASHSEED={HASH_SEED}: start them with "
            f"it (dask's nanny default), or their searches will not repeat"
        )
    if unlike:
        pins = " ".join(f"{k}={v}" for k, v in ours.items() if v != "unpinned") or "those variables unset"
        raise PipelineError(
            f"Dask workers {sorted(unlike)} run other CPU kernel or thread pins ({next(iter(unlike.values()))}) "
            f"than this process "
            f"({ours}): start them with {pins}, or their searches and networks will differ from a local run's"
        )
