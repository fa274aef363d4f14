"""Resumable fan-out: every task's result row is saved as one JSON file the moment it comes back, so a
killed stage fits only the tasks that were in flight. The files live in the stage's work folder
(Context.work, keyed by the stage's key): a changed key starts afresh, and the runner removes the folder
once the stage has committed. (Units that should survive a params edit use Context.unit_key instead.)"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, Callable

from pipeline.engine import parallel
from pipeline.engine.atomic import write_json


def _tagged(fn: Callable[..., dict], *args: Any) -> tuple[int, dict]:
    """In a worker: fn(*shared, task) for the (index, task) pair that ends `args`, tagged with its index."""
    *shared, (index, task) = args
    return index, fn(*shared, task)


def imap_saved(
    fn: Callable[..., dict],
    tasks: list[Any],
    path: Callable[[Any], Path],
    n_jobs: int,
    desc: str,
    *shared: Any,
    first: Callable[[Any], Any] | None = None,
    keep: Callable[[Any, dict], dict] | None = None,
) -> tuple[list[dict], int]:
    """fn(*shared, task) for every task without a finished file path(task) (a .json), each row written
    atomically as it finishes (JSON-able rows only); returns (every task's row in task order, rows
    computed now). `first`: a sort key of the tasks to start first (the longest, so that no straggler
    starts last); `keep(task, row)`: run on the driver before the row is written, it saves what is not
    JSON beside it and returns the row to write (the row comes last, so its file marks a finished task)."""
    paths = [path(t) for t in tasks]
    if len(set(paths)) != len(paths):
        raise ValueError(f"{desc}: two tasks share a file name")
    for folder in {p.parent for p in paths}:
        folder.mkdir(parents=True, exist_ok=True)
    todo = [(i, t) for i, (t, p) in enumerate(zip(tasks, paths)) if not p.exists()]
    if first is not None:
        todo.sort(key=lambda it: first(it[1]))
    for i, row in parallel.imap(functools.partial(_tagged, fn), todo, n_jobs, desc, *shared):
        write_json(paths[i], row if keep is None else keep(tasks[i], row))
    return [json.loads(p.read_text()) for p in paths], len(todo)
