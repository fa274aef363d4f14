"""Shared fixtures: hand-made URDFs (a 2-joint toy arm, a 7-joint chain) and tiny params files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pandas as pd
import pytest
import yaml

from pipeline.engine import declarations
from pipeline.engine.kernels import pinned_environment

ROOT = Path(__file__).resolve().parents[1]
LONGEST = ("test_smoke.py", "test_resume.py")  # the end-to-end modules, several minutes each


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest modules first, so that make test's two workers do not end waiting on one of them
    (longest processing time first); every other test keeps its order."""
    rank = {name: i for i, name in enumerate(LONGEST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONGEST)))


def run_to_end(cmd: list[str], timeout: float, **kwargs) -> subprocess.CompletedProcess:
    """subprocess.run(cmd, capture_output=True, text=True) in a session of its own: past `timeout` the whole
    group (the CLI and its loky workers, which outlive a killed parent) is killed and the test fails,
    so no worker of a timed-out run shares the machine with the tests after it."""
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, **kwargs
    ) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, err = proc.communicate()
            pytest.fail(
                f"{' '.join(cmd[1:4])} ran past {timeout} s; its process group was killed\n{err[-2000:]}"
            )
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@contextmanager
def dask_processes(
    folder: Path, port: int = 0, workers: int = 2
) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """`dask scheduler` (at `port`; 0: any) and `dask worker` (`workers` single-threaded ones under
    nannies) as separate processes, as on a cluster, started with the CLI's salt and kernel pins (the
    pipeline refuses workers without them); yields the scheduler's address and the
    processes (the scheduler first; a test may append its own). A cluster that does not come up fails the
    test, naming what it waited for; every process is ended on exit."""
    from dask.distributed import Client

    info = folder / f"scheduler-{time.monotonic_ns()}.json"
    dask = str(Path(sys.executable).parent / "dask")
    # scheduler and workers import this checkout's pipeline (the scheduler unpickles task graphs)
    env = {**os.environ, **pinned_environment(), "PYTHONPATH": str(ROOT)}
    log = open(folder / "dask.log", "a")
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--scheduler-file", str(info), "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=log,
            env=env,
        )
    ]
    try:
        deadline = time.time() + 60
        while not info.exists() and time.time() < deadline and procs[0].poll() is None:
            time.sleep(0.2)
        if not info.exists():
            pytest.fail(
                f"dask scheduler wrote no {info.name} in 60 s (exit {procs[0].poll()}): "
                f"{(folder / 'dask.log').read_text()[-2000:]}"
            )
        worker = [
            dask,
            "worker",
            "--scheduler-file",
            str(info),
            "--nworkers",
            str(workers),
            "--nthreads",
            "1",
        ]
        procs.append(
            subprocess.Popen(
                [*worker, "--no-dashboard"],
                stdout=subprocess.DEVNULL,
                stderr=log,
                env=env,
            )
        )
        with Client(scheduler_file=str(info), timeout="30s") as client:
            client.wait_for_workers(workers, timeout=60)  # raises TimeoutError: loud
            yield client.scheduler.address, procs
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.terminate()
            proc.wait(timeout=30)
        log.close()


def box_link(name: str, size: tuple[float, float, float] | None, xyz=(0.0, 0.0, 0.0)) -> str:
    if size is None:
        return f'<link name="{name}"/>'
    geom = f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry>'
    return f'<link name="{name}"><visual>{geom}</visual><collision>{geom}</collision></link>'


def joint(
    name: str, parent: str, child: str, kind: str = "revolute", xyz=(0.0, 0.0, 0.0), axis="0 0 1"
) -> str:
    limit = '<limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>' if kind == "revolute" else ""
    ax = f'<axis xyz="{axis}"/>' if kind != "fixed" else ""
    return f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/>{ax}{limit}</joint>'  # noqa: E501


@pytest.fixture
def toy_urdf(tmp_path: Path) -> Path:
    """Base box at the origin; link1 (0.5 m) turns about z; link2 (0.8 m) turns about z at x = 0.7.
    q = (0, 0) stretches out (free); q = (0, pi) folds link2 back through the base (collides)."""
    body = [
        box_link("base", (0.2, 0.2, 0.2)),
        box_link("link1", (0.5, 0.05, 0.05), (0.45, 0, 0)),
        box_link("link2", (0.8, 0.05, 0.05), (0.4, 0, 0)),
        joint("j1", "base", "link1"),
        joint("j2", "link1", "link2", xyz=(0.7, 0, 0)),
    ]
    path = tmp_path / "toy.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="toy">{"".join(body)}</robot>')
    return path


@pytest.fixture
def chain7_urdf(tmp_path: Path) -> Path:
    """A 7-joint chain of 0.2 m boxes, alternating z and y axes, with a geometry-less link in the middle."""
    body = [box_link("l0", (0.1, 0.1, 0.1))]
    for i in range(1, 8):
        empty = i == 4
        body.append(box_link(f"l{i}", None if empty else (0.05, 0.05, 0.2), (0, 0, 0.1)))
        body.append(
            joint(
                f"j{i}",
                f"l{i - 1}",
                f"l{i}",
                xyz=(0, 0, 0.0 if empty or i == 5 else 0.2),
                axis="0 0 1" if i % 2 else "0 1 0",
            )
        )
    path = tmp_path / "chain7.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="chain7">{"".join(body)}</robot>')
    return path


# the smallest end-to-end study: 400 training rows, two searches of the paper backend, 2 repeats of 10 epochs
TINY = {
    "generate": {"n_train": 400, "chunk_size": 300},
    "encode": {"L": [0, 1, 2]},
    "search": {"backend": "paper", "families": {"mlp": [0], "lda": [1]}, "max_samples": 300},
    "train": {
        "repeats": 2,
        "convergence": {"holdout": 0.1, "checks_per_epoch": 4, "patience": 3, "decays": 1, "max_epochs": 10},
        "max_samples": {},
        "paper_architectures": [],
        "other_L": [0, 1],
        "nets": {},
    },
}


# train's runs.csv columns that a rerun of the same runs gives again (the rest are timings)
SCORES = [
    "model",
    "L",
    "repeat",
    "validation_accuracy",
    "test_accuracy",
    "false_negative_rate",
    "false_positive_rate",
    "train_accuracy",
    "n_iter",
]


def search_incumbents(results: Path) -> list[dict]:
    """The search stage's incumbents without their timings, as a rerun of the same search gives them."""
    found = json.loads(declarations.artefact(results, "search", "incumbents").read_text())
    return [{k: v for k, v in i.items() if k != "seconds"} for i in found]


def train_scores(results: Path) -> pd.DataFrame:
    """The train stage's runs without their timings (SCORES)."""
    return pd.read_csv(declarations.artefact(results, "train", "runs"))[SCORES]


def write_params(tmp_path: Path, profile: str = "smoke", **overrides: dict) -> Path:
    """params.yaml of the repo with the profile's values folded in and section overrides applied;
    saved in tmp_path so results/ lands there."""
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    profiles = raw.pop("profiles")
    for section, values in profiles.get(profile, {}).items():
        raw[section].update(values)
    for section, values in overrides.items():
        raw[section].update(values)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


@pytest.fixture(autouse=True)
def hash_state(tmp_path_factory, monkeypatch) -> Path:
    """Each test's own file-hash memo (inherited by the subprocesses it starts), not the user's."""
    path = tmp_path_factory.mktemp("state") / "file-hashes.json"
    monkeypatch.setenv("PE_SELFCOLLISION_HASH_STATE", str(path))
    return path
