"""The CLI's thread-pool and kernel pins (pipeline.engine.kernels): a search gives the same trials whatever
BLAS and OpenMP threads the caller's environment asks for, and every stage records the pins it ran under."""

import json
import os
import sys

import pandas as pd

from pipeline.engine import declarations, kernels, records
from tests.conftest import ROOT, run_to_end, write_params

SECTIONS = {
    "robot": {"acm_samples": 200},
    "generate": {"n_train": 4000, "chunk_size": 2000},
    "encode": {"L": [0, 1]},
    "search": {
        "backend": "smac",
        "families": {"mlp": [1]},
        "n_trials": 8,
        "family_trials": {},
        "walltime_s": None,
        "max_samples": 2000,
    },
}


def test_a_search_repeats_under_any_outer_blas_threads(tmp_path):
    """The search runs in the CLI's own process (--jobs 1), where the caller's OMP_NUM_THREADS and
    OPENBLAS_NUM_THREADS would size OpenBLAS's pool: unpinned, 2 threads sum in another order than 1 and a
    search's trials fork (a 3-layer MLP scored 0.8644 instead of 0.8614 and the search ended elsewhere)."""
    histories = []
    for threads in ("1", "2"):
        folder = tmp_path / f"threads-{threads}"
        folder.mkdir()
        params = write_params(folder, "smoke", **SECTIONS)
        outer = {k: threads for k in kernels.THREAD_PINS}
        cmd = [sys.executable, "-m", "pipeline", "run", "search", "--params", str(params), "--jobs", "1"]
        done = run_to_end(cmd, 600, cwd=ROOT, env={**os.environ, **outer})
        assert done.returncode == 0, done.stderr[-3000:]
        root = folder / "results"
        for stage in ("generate", "search"):
            recorded = json.loads((root / stage / records.STAGE_FILE).read_text())["packages"]
            assert {k: recorded[k] for k in kernels.THREAD_PINS} == kernels.THREAD_PINS
        history = pd.read_csv(declarations.artefact(root, "search", "history", "mlp-L1"))
        assert len(history) == SECTIONS["search"]["n_trials"]
        histories.append(history.drop(columns="seconds"))
    pd.testing.assert_frame_equal(histories[0], histories[1])
