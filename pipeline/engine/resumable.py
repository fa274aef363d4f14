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
    folder: Path,
    name: Callable[[Any], str],
    n_jobs: int,
    desc: str,
    *shared: Any,
) -> tuple[list[dict], int]:
    """fn(*shared, task) for every task without a finished file folder/<name(task)>.json, each row written
    atomically as it finishes (JSON-able rows only); returns (every task's row in task order, rows
    computed now)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{name(t)}.json" for t in tasks]
    if len(set(paths)) != len(paths):
        raise ValueError(f"{desc}: two tasks share a file name")
    todo = [(i, t) for i, (t, p) in enumerate(zip(tasks, paths)) if not p.exists()]
    for i, row in parallel.imap(functools.partial(_tagged, fn), todo, n_jobs, desc, *shared):
        write_json(paths[i], row)
    return [json.loads(p.read_text()) for p in paths], len(todo)
