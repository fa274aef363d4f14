"""Cached, atomic, resumable, locked stage execution (what `python -m pipeline run|status` drives).

A stage is a module in `stages/` declaring NAME, PARAMS (dotted params keys it reads), DEPS (upstream
stages), PACKAGES (distributions its results depend on), OUTPUTS (name -> the file or folder it writes;
'{}' in one stands for a part the stage fills, as '{}.onnx'; consumers ask `ctx.input(stage, name)`, so
an artefact's file name is spelt once, and a stage that writes anything undeclared fails), optionally
fingerprint(params) (content hashes
of the input files it reads), and run(ctx). Its key hashes those params values, the upstream keys, the
source of every project module it imports directly or not (imports for type checking aside, so the
runner and the config are in no key), the package versions and the fingerprint;
stage.json records each part, so `status` can say which one changed, and the hash of every output and
unit file, so `status` names an artefact edited or deleted since, or a unit damaged (and the next run
fits that unit again, reusing the rest). The run order comes from the DEPS (topological).
Work happens in a temporary folder renamed into place on success, so a killed run leaves nothing a
later run would trust. Long stages keep finished units in <root>/.work/<stage>-<key>/ and a rerun after
a kill continues from them; a stage whose units should survive a params edit keys each by its own inputs
(Context.unit_key) in <root>/.units/<stage>/. One run at a time holds <root>/.lock.
"""

from __future__ import annotations

import fcntl
import fnmatch
import hashlib
import json
import os
import shutil
import sys
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import yaml

from pipeline.engine import kernels
from pipeline.engine.atomic import replacing, write_json
from pipeline.engine.code_keys import code_closure
from pipeline.engine.config import Params, load_resolved, params_slice
from pipeline.engine.declarations import STAGE_ORDER, artefact_name, declaration, stage_module
from pipeline.engine.errors import PipelineError
from pipeline.engine.records import (
    RESOLVED_PARAMS,
    STAGE_FILE,
    damaged_units,
    heal,
    output_files,
    read_stage,
    tampered,
)
from pipeline.engine.versions import package_versions

LOCK_FILE = ".lock"
UNITS_DIR = ".units"  # per stage, finished units by content key (Context.unit_key); safe to delete


# where work runs, not what it gives: every stage may read it, none is keyed on it
UNKEYED_PARAMS = ("execution",)


class DeclaredParams:
    """A stage's view of the params: the sections and dotted keys its PARAMS declare (and
    UNKEYED_PARAMS). Reading anything else raises PipelineError naming the key, so an undeclared
    dependency cannot hide behind an upstream stage's key."""

    def __init__(self, params, declared: tuple[str, ...], stage: str, prefix: str = ""):
        self._params, self._declared, self._stage, self._prefix = params, declared, stage, prefix

    def __getattr__(self, name: str):
        key = self._prefix + name
        value = getattr(self._params, name)
        if any(key == d or key.startswith(d + ".") for d in (*self._declared, *UNKEYED_PARAMS)):
            return value
        if any(d.startswith(key + ".") for d in self._declared):
            return DeclaredParams(value, self._declared, self._stage, key + ".")
        raise PipelineError(
            f"stage {self._stage!r} reads params key {key!r}, which its PARAMS {list(self._declared)} do not declare"
        )


@dataclass(frozen=True, kw_only=True)
class Context:
    """What a stage's run() gets: validated params as far as it declared them (and their resolved plain form),
    its output folder
    (temporary until it returns), its upstream stages' final folders, a work folder that survives a
    kill, the worker count, and a unit cache that survives the stage (see unit_key)."""

    params: DeclaredParams  # the Params, restricted to what the stage declared
    resolved: dict
    out: Path
    inputs: dict[str, Path]
    work: Path
    n_jobs: int
    stage: str = ""
    units: Path = Path()  # <root>/.units/<stage>/: finished units by content key, kept across params edits
    part: dict = field(default_factory=dict)  # this stage's key parts (stage_parts)

    def unit_key(self, unit: object, deps: tuple[str, ...]) -> str:
        """Content key of one unit of work: its own description (`unit`, JSON-able), the keys of the upstream
        stages it reads (`deps`, some of DEPS), this stage's code and package versions, but not the stage's
        params: a unit whose own inputs are unchanged keeps its key when the params add other units."""
        unknown = sorted(set(deps) - set(self.part["deps"]))
        if unknown:
            raise PipelineError(f"stage {self.stage!r}: unit inputs {unknown} are not among its DEPS")
        payload = {
            "stage": self.stage,
            "unit": unit,
            "deps": {d: self.part["deps"][d] for d in deps},
            "code": self.part["code"],
            "packages": self.part["packages"],
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()

    def output(self, name: str, part: str = "") -> Path:
        """Where this stage writes its declared output `name` (`part` fills a '{}' in it)."""
        return self.out / artefact_name(self.stage, name, part)

    def input(self, stage: str, name: str, part: str = "") -> Path:
        """The declared output `name` of upstream `stage`, one of this stage's DEPS."""
        if stage not in self.inputs:
            raise PipelineError(
                f"stage {self.stage!r} reads output {name!r} of {stage!r}, but its DEPS {list(self.inputs)} "
                f"do not list {stage!r}"
            )
        return self.inputs[stage] / artefact_name(stage, name, part)

    def record(self, stage: str) -> dict:
        """The stage.json of upstream `stage` (its key, timings and summary), one of this stage's DEPS."""
        if stage not in self.inputs:
            raise PipelineError(
                f"stage {self.stage!r} reads the record of {stage!r}, which its DEPS do not list"
            )
        return json.loads((self.inputs[stage] / STAGE_FILE).read_text())


def _undeclared(stage: str, folder: Path) -> list[str]:
    """What `stage` wrote into `folder` that its OUTPUTS do not declare."""
    patterns = [p.replace("{}", "*") for p in stage_module(stage).OUTPUTS.values()]
    return sorted(
        f.name for f in folder.iterdir() if not any(fnmatch.fnmatchcase(f.name, p) for p in patterns)
    )


def stage_parts(resolved: dict, params: Params) -> dict[str, dict]:
    """Per stage, upstream first, what its key hashes: params slice, upstream keys, code, packages,
    input fingerprint; plus the key itself."""
    parts: dict[str, dict] = {}
    for name in STAGE_ORDER:
        dec = declaration(name)
        part = {
            "params": params_slice(resolved, dec.params),
            "deps": {d: parts[d]["key"] for d in dec.deps},
            "code": code_closure(f"stages.{name}"),
            "packages": package_versions(dec.packages) | kernels.kernel_pins(),
            "inputs": stage_module(name).fingerprint(params) if dec.fingerprints else {},
        }
        part["key"] = hashlib.sha256(json.dumps({"stage": name, **part}, sort_keys=True).encode()).hexdigest()
        parts[name] = part
    return parts


def built_with(root: Path) -> tuple[Params, dict, Path]:
    """The params a results folder was built with: those saved beside its most recently finished stage
    (params, resolved dict, the file). Raises PipelineError when no stage of it has finished."""
    done = [
        (read_stage(root, name)["finished"], root / name / RESOLVED_PARAMS)
        for name in STAGE_ORDER
        if read_stage(root, name) is not None and (root / name / RESOLVED_PARAMS).is_file()
    ]
    if not done:
        raise PipelineError(
            f"{root}: no finished stage with its {RESOLVED_PARAMS}; give --params FILE to compare with"
        )
    source = max(done)[1]
    return (*load_resolved(source), source)


def _changes(old: dict, new: dict) -> list[str]:
    """Keys whose value differs between two flat dicts, added and removed ones included."""
    return sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))


def why_stale(done: dict, part: dict) -> str:
    """Which parts of a stage's key changed since `done` (its stage.json) was written."""
    reasons = []
    for label, key_part in (
        ("params changed", "params"),
        ("code changed", "code"),
        ("package versions changed", "packages"),
        ("input files changed", "inputs"),
        ("upstream stage rebuilt", "deps"),
    ):
        changed = _changes(done.get(key_part, {}), part[key_part])
        if changed:
            reasons.append(f"{label}: {', '.join(changed)}")
    return "; ".join(reasons) or "key changed"


def staleness(root: Path, name: str, part: dict) -> tuple[str, str]:
    """('fresh' | 'stale' | 'missing', why) of stage `name` under `root` against its key parts: stale when
    the key changed or an output recorded in its stage.json was edited or deleted since."""
    done = read_stage(root, name)
    if done is None:
        kept = len(list((root / UNITS_DIR / name).glob("[!.]*.json")))  # one record per finished unit
        if kept:
            return "missing", (
                f"not finished: {kept} finished units kept in {UNITS_DIR}/{name}/ "
                "(a run reuses those its plan holds)"
            )
        return "missing", "never run (or its last run did not finish)"
    units = damaged_units(root / UNITS_DIR / name, done.get("units", {}))
    damaged = f"damaged units in {UNITS_DIR}/{name}/: {', '.join(units)}" if units else ""
    if done["key"] != part["key"]:
        return "stale", "; ".join(filter(None, (why_stale(done, part), damaged)))
    changed = tampered(root / name, done.get("outputs", {}))
    if changed or units:
        return "stale", "; ".join(
            filter(None, (changed and "outputs changed since the run: " + ", ".join(changed), damaged))
        )
    return "fresh", f"key {part['key'][:12]}, built {done['finished']}"


def status(root: Path, resolved: dict, params: Params) -> list[tuple[str, str, str]]:
    """(stage, 'fresh' | 'stale' | 'missing', why) for every stage."""
    return [(name, *staleness(root, name, part)) for name, part in stage_parts(resolved, params).items()]


def _lock_record(text: str) -> dict:
    """The lock file's record of the run that took it (pid, started, command); {} for an empty file (released
    cleanly)."""
    return json.loads(text) if text.startswith("{") else {}


def lock_holder(root: Path) -> dict | None:
    """The run that holds <root>/.lock (pid, started, command) while its process lives, else None. Read, not
    locked: asking never keeps a run from starting."""
    try:
        text = (root / LOCK_FILE).read_text().strip()
    except FileNotFoundError:
        return None
    holder = _lock_record(text)
    try:
        os.kill(holder["pid"], 0)
    except (KeyError, ProcessLookupError):
        return None  # released cleanly, or left by a killed run
    except PermissionError:
        pass  # alive, another user's
    return holder


@contextmanager
def results_lock(root: Path, log=print) -> Iterator[None]:
    """Hold <root>/.lock for one run. A second run on the same folder stops at once (PipelineError),
    naming the holder; a lock left by a killed run is free (the kernel drops flock with the process)
    and is taken over, saying whose it was."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        previous = os.read(fd, 4096).decode(errors="replace").strip()
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_record(previous)
            raise PipelineError(
                f"results folder {root} is in use by another run: pid {holder.get('pid', '?')}, "
                f"started {holder.get('started', '?')} "
                f"({holder.get('command', '?')}); wait for it to finish or stop it"
            ) from None
        if previous:
            log(f"taking over the stale lock of a run that no longer exists: {previous}")
        me = {
            "pid": os.getpid(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": " ".join(sys.argv),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # an empty lock file reads as "released cleanly"
    finally:
        os.close(fd)


def _with_upstream(targets: list[str]) -> list[str]:
    needed: set[str] = set()
    stack = list(targets)
    while stack:
        name = stack.pop()
        if name not in needed:
            needed.add(name)
            stack.extend(declaration(name).deps)
    return [s for s in STAGE_ORDER if s in needed]


def run(
    root: Path,
    params: Params,
    resolved: dict,
    targets: list[str] | None = None,
    n_jobs: int | None = None,
    log=print,
) -> dict[str, bool]:
    """Run `targets` (default all) and whatever stale stages they depend on, holding the results
    folder's lock. Returns stage -> did work."""
    parts = stage_parts(resolved, params)  # first: a bad input file fails before anything is written
    address = params.execution.scheduler_address if params.execution.backend == "dask" else None
    named = nullcontext()
    if address:
        from pipeline.engine import cluster  # loads dask's distributed: only for an external cluster

        cluster.check_cluster(address)  # before any stage starts
        named = cluster.lost_scheduler_named(address)
    with results_lock(root, log), named:
        did: dict[str, bool] = {}
        for name in _with_upstream(list(targets or STAGE_ORDER)):
            did[name] = _run_stage(root, name, parts[name], params, resolved, n_jobs, log)
        return did


def _run_stage(
    root: Path, name: str, part: dict, params: Params, resolved: dict, n_jobs: int | None, log
) -> bool:
    key = part["key"]
    state, why = staleness(root, name, part)
    if state == "fresh":
        log(f"[{name}] fresh (key {key[:12]}): nothing to do")
        _publish(root, name, read_stage(root, name).get("published", {}), log)
        return False
    mod = stage_module(name)  # only now: a fresh stage's heavy imports (torch, ONNX) are never needed
    log(f"[{name}] running (key {key[:12]})" + (f": {why}" if state == "stale" else ""))
    units = root / UNITS_DIR / name
    damaged = damaged_units(units, (read_stage(root, name) or {}).get("units", {}))
    if damaged:
        heal(units, damaged, lambda text: log(f"[{name}] {text}"))
    tmp = root / ".tmp" / f"{name}-{key[:16]}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    work = root / ".work" / f"{name}-{key[:16]}"
    work.mkdir(parents=True, exist_ok=True)
    ctx = Context(
        params=DeclaredParams(params, declaration(name).params, name),
        resolved=resolved,
        out=tmp,
        inputs={d: root / d for d in mod.DEPS},
        work=work,
        n_jobs=n_jobs or params.execution.n_jobs,
        stage=name,
        units=root / UNITS_DIR / name,
        part=part,
    )
    start = time.time()
    try:
        summary = mod.run(ctx) or {}
        extra = _undeclared(name, tmp)
        if extra:
            raise PipelineError(
                f"stage {name!r} wrote {extra}, which its OUTPUTS {sorted(mod.OUTPUTS)} do not declare"
            )
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    seconds = round(time.time() - start, 3)
    published = {
        artefact_name(name, under): artefact_name(name, out) for out, under in declaration(name).publish
    }
    record = {"stage": name, **part, "seconds": seconds, "summary": summary, "units": output_files(ctx.units)}
    _commit(root, name, tmp, resolved, record | {"published": published})
    _publish(root, name, published, log)
    shutil.rmtree(work, ignore_errors=True)
    log(f"[{name}] done in {seconds:.1f} s")
    return True


def _publish(root: Path, name: str, published: dict[str, str], log) -> None:
    """Copy each published output (file in the results root -> the committed, hashed output in the stage's
    folder, as its stage.json records them) into the root atomically, where the copy is missing or differs
    (edited, or left by an older run)."""
    for target, output in published.items():
        source, dest = root / name / output, root / target
        if dest.is_file() and dest.read_bytes() == source.read_bytes():
            continue
        with replacing(dest) as tmp:
            shutil.copyfile(source, tmp)
        log(f"[{name}] published {target}")


def _commit(root: Path, name: str, tmp: Path, resolved: dict, record: dict) -> None:
    """Write the resolved params and the stage record (with every output's hash) into `tmp`, then swap
    it in for <root>/<name> with renames: a kill leaves the old folder or the new one, never half."""
    (tmp / RESOLVED_PARAMS).write_text(yaml.safe_dump(resolved, sort_keys=False))
    record |= {"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "outputs": output_files(tmp)}
    write_json(tmp / STAGE_FILE, record)
    final = root / name
    trash = root / ".tmp" / f"{name}-old-{os.getpid()}"
    if final.exists():
        os.replace(final, trash)
    os.replace(tmp, final)
    shutil.rmtree(trash, ignore_errors=True)
