"""Cached, atomic, resumable stage execution (what `python -m pipeline run|status` drives).

A stage is a module in `stages/` declaring NAME, PARAMS (dotted params keys it reads), DEPS (upstream
stages), CODE (library modules it calls) and run(ctx). Its key is a content hash of those params values,
the upstream keys and the source of its code; its artefacts live in <root>/<stage>/ with stage.json
(key, params, timing, summary) written last. Work happens in a temporary folder renamed into place on
success, so a killed run leaves nothing a later run would trust. Long stages keep finished units in
<root>/.work/<stage>-<key>/ and a rerun after a kill continues from them.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import yaml

from pipeline.config import Params, params_slice

STAGE_ORDER = ("generate", "encode", "search", "train", "report")
STAGE_FILE = "stage.json"
RESOLVED_PARAMS = "params.resolved.yaml"


@dataclass(frozen=True)
class Context:
    """What a stage's run() gets: validated params (and their resolved plain form), its output folder
    (temporary until it returns), its upstream stages' final folders, a work folder that survives a
    kill, and the worker count."""

    params: Params
    resolved: dict
    out: Path
    inputs: dict[str, Path]
    work: Path
    n_jobs: int


def stage_module(name: str) -> ModuleType:
    return importlib.import_module(f"stages.{name}")


def code_hash(modules: tuple[ModuleType, ...]) -> str:
    h = hashlib.sha256()
    for m in sorted(modules, key=lambda m: m.__name__):
        h.update(m.__name__.encode())
        h.update(inspect.getsource(m).encode())
    return h.hexdigest()


def stage_keys(resolved: dict) -> dict[str, str]:
    """Content key of every stage, upstream first."""
    keys: dict[str, str] = {}
    for name in STAGE_ORDER:
        mod = stage_module(name)
        payload = {
            "stage": name,
            "params": params_slice(resolved, mod.PARAMS),
            "deps": {d: keys[d] for d in mod.DEPS},
            "code": code_hash((mod, *mod.CODE)),
        }
        keys[name] = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()
    return keys


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (temp file + rename): readers see the old file or the new one, never half."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")
    os.replace(tmp, path)


def read_stage(root: Path, name: str) -> dict | None:
    f = root / name / STAGE_FILE
    try:
        return json.loads(f.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def status(root: Path, resolved: dict) -> list[tuple[str, str, str]]:
    """(stage, 'fresh' | 'stale' | 'missing', why) for every stage."""
    rows = []
    for name, key in stage_keys(resolved).items():
        done = read_stage(root, name)
        if done is None:
            rows.append((name, "missing", "never run (or its last run did not finish)"))
        elif done["key"] != key:
            changed = [k for k, v in params_slice(resolved, stage_module(name).PARAMS).items() if done["params"].get(k) != v]
            why = f"params changed: {', '.join(changed)}" if changed else "code or an upstream stage changed"
            rows.append((name, "stale", why))
        else:
            rows.append((name, "fresh", f"key {key[:12]}, built {done['finished']}"))
    return rows


def _with_upstream(targets: list[str]) -> list[str]:
    needed: set[str] = set()
    stack = list(targets)
    while stack:
        name = stack.pop()
        if name not in needed:
            needed.add(name)
            stack.extend(stage_module(name).DEPS)
    return [s for s in STAGE_ORDER if s in needed]


def run(root: Path, params: Params, resolved: dict, targets: list[str] | None = None, n_jobs: int | None = None, log=print) -> dict[str, bool]:
    """Run `targets` (default all) and whatever stale stages they depend on. Returns stage -> did work."""
    root.mkdir(parents=True, exist_ok=True)
    keys = stage_keys(resolved)
    did: dict[str, bool] = {}
    for name in _with_upstream(list(targets or STAGE_ORDER)):
        mod = stage_module(name)
        key = keys[name]
        done = read_stage(root, name)
        if done is not None and done["key"] == key:
            log(f"[{name}] fresh (key {key[:12]}): nothing to do")
            did[name] = False
            continue
        log(f"[{name}] running (key {key[:12]})")
        tmp = root / ".tmp" / f"{name}-{key[:16]}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        work = root / ".work" / f"{name}-{key[:16]}"
        work.mkdir(parents=True, exist_ok=True)
        ctx = Context(params, resolved, tmp, {d: root / d for d in mod.DEPS}, work, n_jobs or params.execution.n_jobs)
        start = time.time()
        try:
            summary = mod.run(ctx) or {}
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        (tmp / RESOLVED_PARAMS).write_text(yaml.safe_dump(resolved, sort_keys=False))
        record = {
            "stage": name,
            "key": key,
            "params": params_slice(resolved, mod.PARAMS),
            "deps": {d: keys[d] for d in mod.DEPS},
            "seconds": round(time.time() - start, 3),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "summary": summary,
        }
        write_json(tmp / STAGE_FILE, record)
        final = root / name
        trash = root / ".tmp" / f"{name}-old-{os.getpid()}"
        if final.exists():
            os.replace(final, trash)
        os.replace(tmp, final)
        shutil.rmtree(trash, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)
        log(f"[{name}] done in {record['seconds']:.1f} s")
        did[name] = True
    return did
