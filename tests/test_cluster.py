"""An external Dask cluster under the CLI (execution.scheduler_address), started as separate processes: a
scheduler lost in the middle of a stage is named and a new one resumes the run; a worker that joins later
with other pins is refused before it runs a task."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from pipeline.engine import records
from pipeline.engine.kernels import pinned_environment
from tests.conftest import ROOT, TINY, dask_processes, run_to_end, write_params

PINNED = {**pinned_environment(), "PYTHONPATH": str(ROOT)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _params(folder: Path, address: str) -> Path:
    execution = {"backend": "dask", "scheduler_address": address, "n_jobs": 2, "device": "cpu"}
    return write_params(folder, "smoke", **TINY, execution=execution)


def _env(folder: Path) -> dict:
    return {**os.environ, "PE_SELFCOLLISION_HASH_STATE": str(folder / "file-hashes.json")}


def test_a_lost_scheduler_is_named_and_a_new_one_resumes(tmp_path):
    """The scheduler killed while train runs: the CLI names its address, says what is kept, and exits 2,
    no traceback; a new scheduler at the same address resumes train from its finished units to the end."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    params = _params(tmp_path, address)
    cmd = [sys.executable, "-m", "pipeline", "run", "train", "--params", str(params)]
    units = tmp_path / "results" / ".units" / "train"
    with dask_processes(tmp_path, port=port) as (_, procs):
        run = subprocess.Popen(
            cmd, cwd=ROOT, env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        try:
            deadline = time.time() + 300
            while not list(units.glob("[!.]*.json")):
                assert run.poll() is None, run.stderr.read()[-3000:]
                assert time.time() < deadline, "train never finished a unit"
                time.sleep(0.05)
            procs[0].send_signal(signal.SIGKILL)  # the scheduler, mid-train
            lost = time.time()
            _, err = run.communicate(timeout=120)
        finally:
            if run.poll() is None:
                run.kill()
    assert run.returncode == 2, err[-3000:]
    assert "Traceback" not in err, err
    assert f"the Dask scheduler at {address} went away" in err
    assert "finished stages and units are kept; run again to resume" in err
    assert time.time() - lost < 90
    kept = len(list(units.glob("[!.]*.json")))
    with dask_processes(tmp_path, port=port):
        done = run_to_end(cmd, 300, cwd=ROOT, env=_env(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    summary = records.read_stage(tmp_path / "results", "train")["summary"]
    assert kept >= 1 and summary["reused"] == kept and summary["fitted"] == summary["runs"] - kept


LATE = """
import json, os, subprocess, sys, time
from dask.distributed import Client
from pipeline.engine.cluster import check_cluster

address = sys.argv[1]
check_cluster(address)  # the first worker passes: the guard is registered
dask = os.path.join(os.path.dirname(sys.executable), "dask")
out = {}
with Client(address, timeout="30s") as client:
    for name, env in {"other pins": {"ATEN_CPU_CAPABILITY": "default"}, "same pins": {}}.items():
        late = subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard"],
                                env={**os.environ, **env}, stderr=subprocess.PIPE, text=True)
        deadline, seen = time.time() + 60, set()
        while time.time() < deadline and late.poll() is None and len(seen) < 2:
            seen |= set(client.scheduler_info()["workers"])
            time.sleep(0.1)
        time.sleep(3)  # a refused worker is gone by now; a kept one stays
        out[name] = {"exited": late.poll() is not None, "workers": len(client.scheduler_info()["workers"])}
        late.terminate()
        out[name]["log"] = late.communicate(timeout=30)[1][-3000:]
print(json.dumps(out))
"""


def test_a_worker_joining_later_with_other_pins_is_refused(tmp_path):
    """After check_cluster passes, a worker that joins with another ATen kernel pin closes itself with
    its nanny as it registers (naming the pins), leaving the one pinned worker; one that joins with the
    same pins stays."""
    script = tmp_path / "late.py"
    script.write_text(LATE)
    with dask_processes(tmp_path, workers=1) as (address, _):
        done = run_to_end([sys.executable, str(script), address], 180, env=_env(tmp_path) | PINNED)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["other pins"]["exited"] and out["other pins"]["workers"] == 1, out["other pins"]["log"]
    assert "'ATEN_CPU_CAPABILITY': 'default'" in out["other pins"]["log"]
    assert not out["same pins"]["exited"] and out["same pins"]["workers"] == 2, out["same pins"]["log"]


def test_only_the_schedulers_own_failures_read_as_a_lost_scheduler():
    """A stage's own OSError (a missing file) on a Dask run is raised as itself, not named a lost
    scheduler; a refused or timed-out connection to the scheduler's address, a closed comm and the
    futures cancelled by a lost connection are."""
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    from pipeline.engine.cluster import scheduler_lost

    address = "tcp://10.0.0.7:8786"
    assert scheduler_lost(OSError(f"Timed out trying to connect to {address} after 30 s"), address)
    assert scheduler_lost(CommClosedError("in <TCP>: ConnectionRefusedError"), address)
    assert scheduler_lost(FutureCancelledError("k", "scheduler-connection-lost"), address)
    assert not scheduler_lost(FutureCancelledError("k", "unknown"), address)
    assert not scheduler_lost(FileNotFoundError(2, "No such file", "results/train/runs.csv"), address)
