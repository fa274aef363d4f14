"""Resume after a real SIGKILL: the CLI runs as a subprocess on the default robot, is killed in the middle
of generate, then of search, then of train; each rerun reuses the finished units, and the final results
equal those of a run that was never interrupted. Then a damaged unit cache heals, and a SIGTERM to the
CLI alone ends its workers."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest

from pipeline.engine import declarations, records
from tests.conftest import ROOT, run_to_end, search_incumbents, train_scores, write_params

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_resume")

SECTIONS = {
    "robot": {"acm_samples": 200},
    "generate": {"n_train": 4000, "chunk_size": 500},
    "encode": {"L": [0, 1]},
    "search": {
        "backend": "smac",
        "families": {"lda": [0, 1], "gaussian_nb": [0, 1], "mlp": [1]},
        "n_trials": 4,
        "family_trials": {},
        "walltime_s": None,
        "max_samples": 600,
    },
    "train": {
        "repeats": 2,
        "paper_architectures": [3],
        "max_samples": {},
        "convergence": {"holdout": 0.1, "checks_per_epoch": 4, "patience": 3, "decays": 1, "max_epochs": 10},
        "other_L": [0, 1],
        "nets": {},
    },
    "cspace": {"models": ["MLP1", "LDA1"]},  # models this search trains
    "samplesize": {"scale_models": ["MLP3 (paper)", "LDA1"]},  # likewise
}


def cli(params: Path, *stages: str) -> list[str]:
    return [sys.executable, "-m", "pipeline", "run", "--params", str(params), "--jobs", "1", *stages]


def kill_when(params: Path, pattern: str, count: int, timeout: float = 240) -> None:
    """Start a run and SIGKILL its whole process group once `count` files match `pattern` under the
    results folder; fail if the run ends first (then nothing was interrupted)."""
    root = params.parent / "results"
    proc = subprocess.Popen(
        cli(params, "train"),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + timeout
    while len(list(root.glob(pattern))) < count:
        assert proc.poll() is None, (
            f"the run ended before it could be killed:\n{proc.stderr.read().decode()[-2000:]}"
        )
        assert time.time() < deadline, "the run made no progress"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL


def summary(root: Path, stage: str) -> dict:
    return json.loads((root / stage / "stage.json").read_text())["summary"]


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """The results folder of a run up to train, the stages the tests kill and compare, never interrupted
    (the later stages' resuming is the smoke test's)."""
    folder = tmp_path_factory.mktemp("clean")
    done = run_to_end(cli(write_params(folder, "smoke", **SECTIONS), "train"), 600, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    return folder / "results"


@pytest.mark.slow
def test_sigkill_in_generate_search_and_train_then_resume(tmp_path, clean):
    killed_dir = tmp_path / "killed"
    killed_dir.mkdir()
    killed = write_params(killed_dir, "smoke", **SECTIONS)
    # Patterns skip dot-files: an atomic write in flight is `.<name>.<pid>.tmp<suffix>`, not a finished unit.
    kill_when(killed, ".work/generate-*/chunk_*.npz", 3)
    kill_when(killed, ".work/search-*/done/*/incumbent.json", 2)
    assert summary(killed_dir / "results", "generate")["chunks_resumed"] >= 3
    kill_when(killed, ".units/train/[!.]*.json", 3)
    assert summary(killed_dir / "results", "search")["resumed"] >= 2
    kept = len(list((killed_dir / "results" / ".units" / "train").glob("[!.]*.json")))
    status = run_to_end([*cli(killed)[:3], "status", "--params", str(killed)], 120, cwd=ROOT)
    assert f"train     missing  not finished: {kept} finished units kept in .units/train/" in status.stdout
    final = run_to_end(cli(killed, "train"), 600, cwd=ROOT)
    assert final.returncode == 0, final.stderr[-3000:]
    assert summary(killed_dir / "results", "train")["reused"] >= 3

    a, b = clean, killed_dir / "results"
    pd.testing.assert_frame_equal(
        pd.read_parquet(declarations.artefact(a, "generate", "dataset")),
        pd.read_parquet(declarations.artefact(b, "generate", "dataset")),
    )
    assert search_incumbents(a) == search_incumbents(b)
    pd.testing.assert_frame_equal(train_scores(a), train_scores(b))

    # A damaged cache: one unit truncated (a full disk), one artefact edited. status names both; the next
    # run fits that unit alone again, and the tables are the undamaged run's.
    key = records.read_stage(b, "train")["key"]
    unit = sorted((b / ".units" / "train").glob("[!.]*.json"))[1]
    unit.write_text(unit.read_text()[:40])
    runs = declarations.artefact(b, "train", "runs")
    runs.write_text(runs.read_text().replace("0.", "1.", 1))
    status = run_to_end([*cli(killed)[:3], "status", "--params", str(killed)], 120, cwd=ROOT)
    train = next(line for line in status.stdout.splitlines() if line.startswith("train "))
    assert (
        "stale" in train
        and "runs.csv edited" in train
        and f"damaged units in .units/train/: {unit.name}" in train
    )
    healed = run_to_end(cli(killed, "train"), 600, cwd=ROOT)
    assert healed.returncode == 0, healed.stderr[-3000:]
    assert f"[train] rebuilding 1 damaged unit(s): {unit.stem}" in healed.stdout
    assert summary(b, "train")["fitted"] == 1
    pd.testing.assert_frame_equal(train_scores(a), train_scores(b))
    assert records.read_stage(b, "train")["key"] == key  # unchanged: nothing downstream would rerun


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.slow
def test_sigterm_to_the_cli_alone_ends_its_workers(tmp_path, clean):
    """`kill PID` (what timeout, Slurm, systemd and CI send) during train with 2 loky workers: the CLI exits
    143 within 10 s, none of its processes outlives it, no joblib memory-map folder is left in /dev/shm,
    and every unit it finished is kept whole for the next run (the SIGKILL test resumes from them); its
    stderr holds no traceback (a resource tracker ended early is relaunched and reports KeyErrors). It
    starts at train: generate, encode and search come from the clean run."""
    params = write_params(tmp_path, "smoke", **SECTIONS)
    root = tmp_path / "results"
    for stage in ("generate", "encode", "search"):
        shutil.copytree(clean / stage, root / stage)
    cmd = [*cli(params)[:-1], "2", "train"]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.time() + 300
        while not list(root.glob(".units/train/[!.]*.json")) or len(_descendants(proc.pid)) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.time() < deadline, "train never started its workers"
            time.sleep(0.05)
        children = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)  # to the CLI alone, not its group
        err = proc.communicate(timeout=10)[1].decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "stopped by SIGTERM" in err and "Traceback" not in err, err[-2000:]
    assert all(records.read_stage(root, s) == records.read_stage(clean, s) for s in ("generate", "search"))
    _, alive = psutil.wait_procs(children, timeout=2)
    assert not alive, [p.cmdline() for p in alive]
    assert not list(Path("/dev/shm").glob(f"joblib_memmapping_folder_{proc.pid}_*"))
    assert not (root / "train" / "stage.json").exists() and not list((root / ".tmp").glob("train-*"))
    units = list(root.glob(".units/train/[!.]*.json"))
    assert units and all(json.loads(u.read_text()) for u in units)


def _running(pid: int) -> bool:
    """Whether pid is a live process (a zombie left for a parent that never reaps it counts as dead)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_run_past_its_timeout_dies_with_its_children(tmp_path):
    """The long CLI tests run through run_to_end: past its timeout the test fails, and the run's own child
    (as the CLI's loky workers) is killed with it instead of living on."""
    pid_file = tmp_path / "child.pid"
    script = (
        "import pathlib, subprocess, time; child = subprocess.Popen(['sleep', '60']); "
        f"pathlib.Path({str(pid_file)!r}).write_text(str(child.pid)); time.sleep(60)"
    )
    start = time.time()
    with pytest.raises(pytest.fail.Exception, match="ran past 3 s"):
        run_to_end([sys.executable, "-c", script], 3)
    assert time.time() - start < 20  # a child left alive would hold the output pipes open for its 60 s
    child = int(pid_file.read_text())
    deadline = time.time() + 5
    while _running(child) and time.time() < deadline:
        time.sleep(0.05)
    assert not _running(child)
