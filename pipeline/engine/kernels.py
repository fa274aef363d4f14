"""The environment the CLI runs with, and the kernel and thread-pool pins every stage records in its key.

A fixed-seed search or training repeats bit for bit only where the same kernels run in the same number
of threads: numpy and PyTorch pick their SIMD loops by instruction set (AVX2, AVX-512), oneDNN and numba's
LLVM target likewise, MKL its code path by CPU vendor and generation, OpenBLAS its kernels by CPU model and
its threads by core count, and a last-bit difference sends a search or a network's training elsewhere
(docs/architecture.md, "Deterministic"). On x86 with AVX2 the CLI pins each to the AVX2 level (numpy's
dispatch capped at X86_V3, AVX2 kernels, MKL's AVX path in its reproducible mode, OpenBLAS's Haswell
kernels, numba compiling for Haswell), and every pool to one thread.
A module of its own, so that the runner, the CLI and the report header share it."""

from __future__ import annotations

import os
import platform

from pipeline import HASH_SEED

# Every numeric library picks its thread count and its CPU kernels when it loads, from these variables or
# from the machine: OpenBLAS (numpy, scipy, scikit-learn) and OpenMP use all cores unless told, and a
# 2-thread OpenBLAS sums in another order than a 1-thread one (a search's trial 8 scored 0.8644 instead of
# 0.8614 and the search ended elsewhere); PyTorch picks its kernels by instruction set, MKL its code path
# by CPU, OpenBLAS its kernels by CPU model. One thread per pool: the stages fan out over processes.
THREAD_PINS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# numpy's X86_V4 loops (np.exp, np.log, ...) give other last bits than its X86_V3 ones: unpinned, an AVX-512
# host's XGB3 search scored trial 9 0.872 against 0.8727 and kept another incumbent (0.9148 against 0.9068).
# NPY_DISABLE_CPU_FEATURES names numpy 2.4's dispatch targets above X86_V3 (tests/test_pins.py checks that
# a pinned numpy enables none); numpy ignores a target the CPU lacks, so AVX2 hosts take the same value.
X86_KERNEL_PINS = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # PyTorch's oneDNN kernels, which ATEN_CPU_CAPABILITY does not reach
    "MKL_CBWR": "AVX",
    "OPENBLAS_CORETYPE": "Haswell",
    "NUMBA_CPU_NAME": "haswell",  # the compiled checker's LLVM target (else the host's: znver4's AVX-512)
}
PINS = (*X86_KERNEL_PINS, *THREAD_PINS)


def _cpu_flags() -> set[str]:
    """The CPU's feature flags as the kernel lists them (empty off Linux)."""
    try:
        with open("/proc/cpuinfo") as f:
            return set(next(line for line in f if line.startswith("flags")).split(":", 1)[1].split())
    except (OSError, StopIteration):
        return set()


# x86-64 microarchitecture levels (the psABI's), each by the flags that set it apart from the one below
_LEVELS = {
    "X86_V2": {"cx16", "popcnt", "sse4_1", "sse4_2", "ssse3"},
    "X86_V3": {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "movbe"},
    "X86_V4": {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"},
}


def cpu_level() -> str:
    """The highest x86-64 level this CPU offers ("X86_V3": AVX2; "X86_V4": AVX-512), whatever the pins;
    the machine's name where it is not x86 or the flags are unknown."""
    flags, level = _cpu_flags(), platform.machine()
    for name, needs in _LEVELS.items():
        if not needs <= flags:
            break
        level = name
    return level


def dispatched_levels() -> dict[str, str]:
    """The instruction sets numpy's and PyTorch's loops run at in this process, after the pins: numpy's
    highest enabled dispatch target (else its baseline), PyTorch's ATen capability."""
    from numpy._core import _multiarray_umath as umath

    enabled = [t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)]
    levels = {"numpy": (enabled or umath.__cpu_baseline__ or ["none"])[-1]}
    try:
        import torch
    except ImportError:
        return levels
    return levels | {"torch": torch.backends.cpu.get_cpu_capability()}


def pinned_environment() -> dict[str, str]:
    """What the CLI sets (re-executing itself when one differs): the string-hashing salt (pipeline/__init__.py),
    one thread per BLAS and OpenMP pool, and, on x86 with AVX2, the kernel pins."""
    env = {"PYTHONHASHSEED": HASH_SEED, **THREAD_PINS}
    # without AVX2, forcing OpenBLAS's Haswell kernels would crash it: such a CPU keeps its own kernels
    if platform.machine().lower() in ("x86_64", "amd64") and "avx2" in _cpu_flags():
        env |= X86_KERNEL_PINS
    return env


def kernel_pins() -> dict[str, str]:
    """The kernel and thread-pool pins in effect ('unpinned' where unset), as every stage records them beside
    its package versions: results built under other pins are stale."""
    return {k: os.environ.get(k, "unpinned") for k in PINS}
