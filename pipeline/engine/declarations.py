"""What each stage module declares (NAME, PARAMS, DEPS, PACKAGES, OUTPUTS, PUBLISH), read from its source
without importing it, the run order the DEPS give, and the file names of the declared outputs: an
artefact's file name is spelt once, in its stage's OUTPUTS."""

from __future__ import annotations

import ast
import graphlib
import importlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import ModuleType

from pipeline.engine.errors import PipelineError

PROJECT_ROOT = Path(__file__).resolve().parents[2]


def stage_module(name: str) -> ModuleType:
    """The stage's module, stages.<name> (imported: only to run it or read OUTPUTS and fingerprint)."""
    return importlib.import_module(f"stages.{name}")


def artefact_name(stage: str, name: str, part: str = "") -> str:
    """The file name of `stage`'s declared output `name`, its '{}' filled with `part`."""
    outputs = stage_module(stage).OUTPUTS
    if name not in outputs:
        raise PipelineError(f"stage {stage!r} declares no output {name!r}; its OUTPUTS: {sorted(outputs)}")
    pattern = outputs[name]
    if ("{}" in pattern) != bool(part):
        raise PipelineError(
            f"output {name!r} of stage {stage!r} is {pattern!r}: "
            + ("it takes no part" if part else "give the part that fills '{}'")
        )
    return pattern.replace("{}", part)


def artefact(root: Path, stage: str, name: str, part: str = "") -> Path:
    """A declared output of `stage` in the results folder `root` (for tests, benchmarks and users' scripts)."""
    return root / stage / artefact_name(stage, name, part)


@dataclass(frozen=True)
class Declaration:
    """What a stage module declares at its top level, read from its source without importing it (so
    `status` and a no-op `run` import neither torch nor ONNX): the params keys it reads, its upstream
    stages, the distributions its results depend on, whether it fingerprints input files, and which of
    its outputs the runner publishes into the results root after the commit (PUBLISH, optional: output
    name -> the output whose file name it takes there, as report's linked text becomes <root>/report.md)."""

    name: str
    params: tuple[str, ...]
    deps: tuple[str, ...]
    packages: tuple[str, ...]
    fingerprints: bool
    publish: tuple[tuple[str, str], ...] = ()


@lru_cache(maxsize=None)
def declaration(name: str) -> Declaration:
    """The Declaration of stage `name`, from stages/<name>.py's literal NAME, PARAMS, DEPS and PACKAGES."""
    path = PROJECT_ROOT / "stages" / f"{name}.py"
    values, fingerprints = {}, False
    for node in ast.parse(path.read_text(), str(path)).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            values[node.targets[0].id] = node.value
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            values[node.target.id] = node.value
        fingerprints |= isinstance(node, ast.FunctionDef) and node.name == "fingerprint"
    values.setdefault("PUBLISH", ast.Dict(keys=[], values=[]))
    try:
        get = {k: ast.literal_eval(values[k]) for k in ("NAME", "PARAMS", "DEPS", "PACKAGES", "PUBLISH")}
    except (KeyError, ValueError) as exc:
        raise PipelineError(
            f"{path}: NAME, PARAMS, DEPS, PACKAGES (and PUBLISH) must be literal top-level assignments ({exc})"
        ) from None
    return Declaration(
        get["NAME"],
        tuple(get["PARAMS"]),
        tuple(get["DEPS"]),
        tuple(get["PACKAGES"]),
        fingerprints,
        tuple(get["PUBLISH"].items()),
    )


def topological(deps: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    """The stages in an order where each comes after its DEPS (ties by name, so the order is stable).
    An unknown upstream stage or a cycle raises PipelineError naming it."""
    for name, upstream in deps.items():
        unknown = sorted(set(upstream) - deps.keys())
        if unknown:
            raise PipelineError(f"stage {name!r}: DEPS {unknown} name no stage; stages are {sorted(deps)}")
    sorter = graphlib.TopologicalSorter({name: sorted(deps[name]) for name in sorted(deps)})
    try:
        sorter.prepare()
    except graphlib.CycleError as exc:
        raise PipelineError(f"the stages' DEPS form a cycle: {' -> '.join(exc.args[1])}") from None
    order: list[str] = []
    while sorter.is_active():
        ready = sorted(sorter.get_ready())
        order += ready
        sorter.done(*ready)
    return tuple(order)


STAGE_ORDER = topological(
    {
        f.stem: declaration(f.stem).deps
        for f in sorted((PROJECT_ROOT / "stages").glob("*.py"))
        if f.stem != "__init__"
    }
)
