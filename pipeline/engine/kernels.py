"""The environment the CLI runs with, and the CPU kernel pins a stage that runs PyTorch records in its key.

A fixed-seed training repeats bit for bit only where the same kernels run: on one machine it does
(under load, run after run, with or without torch's deterministic algorithms), but PyTorch picks its CPU
kernels by instruction set (AVX2, AVX-512) and MKL its code path by CPU vendor and generation, and a
last-bit difference sends a network's training elsewhere (docs/architecture.md, "Deterministic"). On
x86 the CLI pins both to the paths they take on this project's AMD machines (AVX2 kernels, MKL's AVX
path, in MKL's reproducible mode), at no measured cost there. That is not enough across CPUs: on an Intel
Xeon with AVX-512 the same commit's networks trained otherwise (docs/architecture.md, "Across machines").
A module of its own, so that the runner and the CLI share it while no stage's code key includes it."""

from __future__ import annotations

import os
import platform

from pipeline import HASH_SEED
from pipeline.engine.errors import PipelineError

TORCH_KERNELS = ("ATEN_CPU_CAPABILITY", "MKL_CBWR")


def pinned_environment() -> dict[str, str]:
    """What the CLI sets (re-executing itself when one differs): the string-hashing salt (pipeline/__init__.py)
    and, on x86, the kernel pins."""
    env = {"PYTHONHASHSEED": HASH_SEED}
    if platform.machine().lower() in ("x86_64", "amd64"):
        env |= {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX"}
    return env


def torch_kernels() -> dict[str, str]:
    """The kernel pins in effect ('unpinned' where unset), as a stage that runs PyTorch records them beside
    its package versions: results built under other kernels are stale."""
    return {k: os.environ.get(k, "unpinned") for k in TORCH_KERNELS}


CONNECT_TIMEOUT_S = 5


def check_cluster(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fail fast, naming what to change, before any stage runs on the Dask scheduler at `address`: when no
    scheduler answers there; when its workers run without this process's string-hashing salt (their
    searches would not repeat); when they run other kernel pins (their networks would train elsewhere).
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
        ours = torch_kernels()
        unlike = {w: k for w, k in client.run(torch_kernels).items() if k != ours}
    if salted:  # a nanny gives its worker HASH_SEED (dask's own) unless pre-spawn-environ says otherwise
        raise PipelineError(
            f"Dask workers {salted} run without PYTHONHASHSEED={HASH_SEED}: start them with it (dask's nanny default), or their searches will not repeat"
        )
    if unlike:
        pins = " ".join(f"{k}={v}" for k, v in ours.items() if v != "unpinned") or "those variables unset"
        raise PipelineError(
            f"Dask workers {sorted(unlike)} run other CPU kernels ({next(iter(unlike.values()))}) than this process "
            f"({ours}): start them with {pins}, or their networks will differ from a local run's"
        )
