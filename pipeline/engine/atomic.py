"""Atomic file writes: readers (and a run resumed after a kill) see the old file or the new one, never half."""

from __future__ import annotations

import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside `path` (same suffix, so writers that pick a format by it still
    work); rename it onto `path` when the block succeeds, remove it when it fails."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """Write `text` to `path` atomically (see `replacing`)."""
    with replacing(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path, data: Any) -> None:
    """Write `data` to `path` atomically as indented JSON (other values as str), newline-ended."""
    write_text(path, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")


def link_or_copy(source: Path, target: Path) -> None:
    """Put `source`'s content at `target` atomically: a hard link where the file system allows (a cached
    unit and the output it becomes share their bytes), a copy where it does not."""
    with replacing(target) as tmp:
        try:
            os.link(source, tmp)
        except OSError:
            shutil.copy2(source, tmp)
