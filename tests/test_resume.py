"""Resume after a real SIGKILL: the CLI runs as a subprocess on the default robot, is killed in the middle
of generate, then of search, then of train; each rerun reuses the finished units, and the final results
equal those of a run that was never interrupted."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pipeline.engine import runner
from tests.conftest import ROOT, run_to_end, write_params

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
        "convergence": {"holdout": 0.1, "eval_every": 10, "patience": 30, "max_updates": 100},
        "other_L": [0, 1],
        "nets": {},
    },
    "cspace": {"models": ["MLP1", "LDA1"]},  # models this search trains
    "samplesize": {"scale_models": ["MLP3 (paper)", "LDA1"]},  # likewise
}


def cli(params: Path) -> list[str]:
    return [sys.executable, "-m", "pipeline", "run", "--params", str(params), "--jobs", "1"]


def kill_when(params: Path, pattern: str, count: int, timeout: float = 240) -> None:
    """Start a run and SIGKILL its whole process group once `count` files match `pattern` under the
    results folder; fail if the run ends first (then nothing was interrupted)."""
    root = params.parent / "results"
    proc = subprocess.Popen(
        cli(params), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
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


@pytest.mark.slow
def test_sigkill_in_generate_search_and_train_then_resume(tmp_path):
    clean_dir, killed_dir = tmp_path / "clean", tmp_path / "killed"
    clean_dir.mkdir(), killed_dir.mkdir()
    clean, killed = (
        write_params(clean_dir, "smoke", **SECTIONS),
        write_params(killed_dir, "smoke", **SECTIONS),
    )
    done = run_to_end(cli(clean), 600, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]

    # Patterns skip dot-files: an atomic write in flight is `.<name>.<pid>.tmp<suffix>`, not a finished unit.
    kill_when(killed, ".work/generate-*/chunk_*.npz", 3)
    kill_when(killed, ".work/search-*/done/*/incumbent.json", 2)
    assert summary(killed_dir / "results", "generate")["chunks_resumed"] >= 3
    kill_when(killed, ".units/train/[!.]*.json", 3)
    assert summary(killed_dir / "results", "search")["resumed"] >= 2
    final = run_to_end(cli(killed), 600, cwd=ROOT)
    assert final.returncode == 0, final.stderr[-3000:]
    assert summary(killed_dir / "results", "train")["reused"] >= 3

    a, b = clean_dir / "results", killed_dir / "results"
    pd.testing.assert_frame_equal(
        pd.read_parquet(runner.artefact(a, "generate", "dataset")),
        pd.read_parquet(runner.artefact(b, "generate", "dataset")),
    )
    strip = lambda incs: [{k: v for k, v in i.items() if k != "seconds"} for i in incs]  # noqa: E731
    assert strip(json.loads(runner.artefact(a, "search", "incumbents").read_text())) == strip(
        json.loads(runner.artefact(b, "search", "incumbents").read_text())
    )
    cols = [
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
    pd.testing.assert_frame_equal(
        pd.read_csv(runner.artefact(a, "train", "runs"))[cols],
        pd.read_csv(runner.artefact(b, "train", "runs"))[cols],
    )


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
