"""Per-stage wall times of the last default-profile run; the wall time of a no-op `status` and `run`
(every stage fresh, each command a new process, as a user types it); and the train stage's wall time on
2 Dask workers against 1 on the same work (a LocalCluster each), measured in one run.

The Dask workload: the smoke profile with 10,000 training rows, trained with 3 repeats and 100 MLP
epochs (45 tasks, about a minute of fitting, so that starting the cluster and its workers' imports,
a few seconds, do not dominate). Dask workers run single-threaded BLAS (Dask's default).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from pipeline.engine import declarations, records, runner
from pipeline.engine.config import load_params

ROOT = Path(__file__).resolve().parents[1]


def default_stage_times() -> None:
    print("default profile, seconds per stage (results/*/stage.json):")
    for stage in declarations.STAGE_ORDER:
        record = records.read_stage(ROOT / "results", stage)
        print(f"  {stage:<9} {record['seconds']:>8.1f}" if record else f"  {stage:<9} (not run)")


def no_op_seconds(repeats: int = 5) -> None:
    """Median wall time of `status` and of a `run` with nothing to do, on the default profile's results."""
    params, resolved = load_params(ROOT / "params.yaml")
    if any(state != "fresh" for _, state, _ in runner.status(ROOT / "results", resolved, params)):
        print("no-op status / run: skipped (run `make reproduce` first: not every default stage is fresh)")
        return
    for command in ("status", "run"):
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "pipeline", command], cwd=ROOT, check=True, capture_output=True
            )
            times.append(time.perf_counter() - t)
        print(
            f"no-op `{command}`, every stage fresh: median {sorted(times)[repeats // 2]:.2f} s over {repeats} processes"
        )


def dask_ratio() -> None:
    work = Path(tempfile.mkdtemp(prefix="bench-dask-"))
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["profiles"]["smoke"]["generate"]["n_train"] = 10_000
    raw["profiles"]["smoke"]["train"].update(repeats=3, mlp_max_epochs=100)
    params_file = work / "params.yaml"
    params_file.write_text(yaml.safe_dump(raw))
    seconds = {}
    base = work / "upstream"
    for n in (1, 2):
        raw["execution"].update(backend="dask", scheduler_address=None, n_jobs=n)
        params_file.write_text(yaml.safe_dump(raw))
        params, resolved = load_params(params_file, "smoke")
        if not base.exists():
            runner.run(base, params, resolved, ["search", "encode"], log=lambda *_: None)
        root = work / f"dask-{n}"
        for stage in ("generate", "encode", "search"):
            shutil.copytree(base / stage, root / stage)
        t = time.perf_counter()
        runner.run(root, params, resolved, ["train"], log=lambda *_: None)
        seconds[n] = time.perf_counter() - t
        tasks = json.loads((root / "train" / "stage.json").read_text())["summary"]["runs"]
    print(
        f"train stage, {tasks} tasks: 1 Dask worker {seconds[1]:.1f} s, 2 workers {seconds[2]:.1f} "
        f"s, speed-up {seconds[1] / seconds[2]:.2f}x"
    )
    shutil.rmtree(work)


if __name__ == "__main__":
    default_stage_times()
    no_op_seconds()
    dask_ratio()
