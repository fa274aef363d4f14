"""Stop signals: SIGTERM (what `kill`, `timeout`, Slurm, systemd and CI runners send), SIGHUP (a closed
terminal) and SIGINT end a run as Ctrl-C does. Python's default for the first two ends the process at once,
and its loky workers and resource trackers then run on, orphaned; raised as an exception in the main
thread instead, the signal unwinds the run: joblib aborts its pool (terminating loky's workers, cancelling
Dask's futures), the runner discards the stage's temporary folder, the results lock is released, and the
finished units stay for the next run to resume from. Whatever child process is left after that (a worker
that ignored its termination) is ended before the CLI exits with 128 + the signal's number; the resource
trackers are left to end with it."""

from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator

import psutil

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
GRACE_S = 3  # how long a child process left after the unwinding gets to exit before it is killed


class Stopped(KeyboardInterrupt):
    """A stop signal arrived (`signum`). A KeyboardInterrupt, so joblib treats it as Ctrl-C: it aborts every
    worker, not only the task in flight."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise(signum: int, frame) -> None:
    for s in STOP_SIGNALS:  # one stop is enough: a second signal must not interrupt the cleanup
        signal.signal(s, signal.SIG_IGN)
    raise Stopped(signum)


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, a stop signal raises Stopped in the main thread; the handlers before are restored."""
    previous = {s: signal.signal(s, _raise) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _resource_tracker(process: psutil.Process) -> bool:
    """Whether `process` is a resource tracker (loky's or multiprocessing's). It ends by itself when this
    process exits and closes its pipe, unlinking whatever is still registered; ended before that, it is
    relaunched at exit and prints a KeyError traceback for every name it never saw."""
    try:
        return "resource_tracker import main" in " ".join(process.cmdline())
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return False


def end_children() -> list[int]:
    """Terminate, then after GRACE_S kill, every process descended from this one but the resource trackers
    (they end with it); returns their pids."""
    children = [c for c in psutil.Process().children(recursive=True) if not _resource_tracker(c)]
    for child in children:
        try:
            child.terminate()
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(children, timeout=GRACE_S)
    for child in alive:
        try:
            child.kill()
        except psutil.NoSuchProcess:
            pass
    return [c.pid for c in children]
