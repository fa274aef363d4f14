"""The environment the CLI runs with, and the kernel and thread-pool pins every stage records in its key.

A fixed-seed search or training repeats bit for bit only where the same kernels run in the same number
of threads: PyTorch picks its CPU kernels by instruction set (AVX2, AVX-512), MKL its code path by CPU
vendor and generation, OpenBLAS its kernels by CPU model and its threads by core count, and a last-bit
difference sends a search or a network's training elsewhere (docs/architecture.md, "Deterministic"). On
x86 with AVX2 the CLI pins all three to the paths they take on this project's AMD machines (AVX2 kernels,
MKL's AVX path in its reproducible mode, OpenBLAS's Haswell kernels), and every pool to one thread.
A module of its own, so that the runner, the CLI and the report header share it."""

from __future__ import annotations

import os
import platform

from pipeline import HASH_SEED
from pipeline.engine.errors import PipelineError

# Every numeric library picks its thread count and its CPU kernels when it loads, from these variables or
# from the machine: OpenBLAS (numpy, scipy, scikit-learn) and OpenMP use all cores unless told, and a
# 2-thread OpenBLAS sums in another order than a 1-thread one (a search's trial 8 scored 0.8644 instead of
# 0.8614 and the search ended elsewhere); PyTorch picks its kernels by instruction set, MKL its code path
# by CPU, OpenBLAS its kernels by CPU model. One thread per pool: the stages fan out over processes.
THREAD_PINS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
X86_KERNEL_PINS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX", "OPENBLAS_CORETYPE": "Haswell"}
PINS = (*X86_KERNEL_PINS, *THREAD_PINS)


def _has_avx2() -> bool:
    """Whether this CPU runs AVX2 code (forcing OpenBLAS's Haswell kernels elsewhere would crash it)."""
    try:
        with open("/proc/cpuinfo") as f:
            return any(line.startswith("flags") and " avx2" in line for line in f)
    except OSError:
        return False


def pinned_environment() -> dict[str, str]:
    """What the CLI sets (re-executing itself when one differs): the string-hashing salt (pipeline/__init__.py),
    one thread per BLAS and OpenMP pool, and, on x86 with AVX2, the kernel pins."""
    env = {"PYTHONHASHSEED": HASH_SEED, **THREAD_PINS}
    if platform.machine().lower() in ("x86_64", "amd64") and _has_avx2():
        env |= X86_KERNEL_PINS
    return env


def kernel_pins() -> dict[str, str]:
    """The kernel and thread-pool pins in effect ('unpinned' where unset), as every stage records them beside
    its package versions: results built under other pins are stale."""
    return {k: os.environ.get(k, "unpinned") for k in PINS}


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
