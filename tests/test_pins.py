"""The CLI's thread-pool and kernel pins (pipeline.engine.kernels): a search and a training give the same
trials and scores whatever BLAS threads the caller's environment asks for, and the same as the record one
host made (tests/data/pinned_record.json), so a pin changed by mistake, or a host of the other kind (AVX2
only, AVX-512) whose kernels the pins do not reach, fails here. Every stage records the pins it ran under.

`python -m tests.test_pins` writes the record anew from this host (only after a change that is meant to
move the numbers: the record names the host that made it)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from pipeline.engine import declarations, kernels, records
from tests.conftest import ROOT, run_to_end, write_params

RECORD = ROOT / "tests" / "data" / "pinned_record.json"
SECTIONS = {
    "robot": {"acm_samples": 200},
    "generate": {"n_train": 4000, "chunk_size": 2000},
    "encode": {"L": [0, 1]},
    "search": {
        "backend": "smac",
        "families": {"mlp": [1], "xgboost": [1]},  # XGB3's search moved with numpy's AVX-512 loops
        "n_trials": 8,
        "family_trials": {},
        "walltime_s": None,
        "max_samples": 2000,
    },
    "train": {
        "repeats": 2,  # sensitivity needs 2
        "paper_architectures": [3],  # MLP3 (paper): the report's PyTorch MLP unit
        "other_L": [0, 1],
        "nets": {"nerf": ["fixed"]},  # one NeRF unit: 8 x 256 with a skip
        "net_L": [0, 1],
    },
}
PROBE = (
    "from numpy._core import _multiarray_umath as u; from pipeline.engine import kernels; import json; "
    "print(json.dumps({'dispatch': u.__cpu_dispatch__, 'on': [t for t in u.__cpu_dispatch__ "
    "if u.__cpu_features__.get(t)], 'levels': kernels.dispatched_levels()}))"
)


def _pinned_train(folder: Path, outer: dict[str, str]) -> dict:
    """`pipeline run train` of SECTIONS in `folder` with `outer` in the caller's environment: the pins its
    stages recorded, the search histories (timings aside) and each training's epochs and test accuracy, as
    the record keeps them."""
    params = write_params(folder, "smoke", **SECTIONS)
    cmd = [sys.executable, "-m", "pipeline", "run", "train", "--params", str(params), "--jobs", "1"]
    done = run_to_end(cmd, 600, cwd=ROOT, env={**os.environ, **outer})
    assert done.returncode == 0, done.stderr[-3000:]
    root = folder / "results"
    pins = [json.loads((root / s / records.STAGE_FILE).read_text())["packages"] for s in ("search", "train")]
    pins = [{k: p[k] for k in kernels.PINS} for p in pins]
    assert pins[0] == pins[1]
    histories = {}
    for family in SECTIONS["search"]["families"]:
        history = pd.read_csv(declarations.artefact(root, "search", "history", f"{family}-L1"))
        assert len(history) == SECTIONS["search"]["n_trials"]
        histories[family] = json.loads(history.drop(columns="seconds").to_json(orient="records"))
    runs = pd.read_csv(declarations.artefact(root, "train", "runs"))
    kept = runs[["model", "L", "repeat", "n_iter", "test_accuracy"]].sort_values(["model", "L"])
    return {"pins": pins[0], "histories": histories, "training": json.loads(kept.to_json(orient="records"))}


def _host() -> dict:
    from pipeline.deployment.decision import machine

    m = machine(())
    return {"cpu": m["cpu"], "level": m["level"]}


def test_searches_and_trainings_repeat_under_any_outer_blas_threads_and_match_the_record(tmp_path):
    """The CLI runs in its own process (--jobs 1), where the caller's OMP_NUM_THREADS and
    OPENBLAS_NUM_THREADS would size OpenBLAS's pool: unpinned, 2 threads sum in another order than 1 and a
    search's trials fork (a 3-layer MLP scored 0.8644 instead of 0.8614 and the search ended elsewhere).
    A run under 2 outer threads equals the record, made under none, trial for trial and training for
    training; a pin edited in kernels.py would move two runs of this host alike, which only the record sees."""
    record = json.loads(RECORD.read_text())
    made, here = record["host"], _host()
    got = _pinned_train(tmp_path, {k: "2" for k in kernels.THREAD_PINS})  # the record: no outer threads
    where = f"recorded on {made['cpu']} ({made['level']}); this host: {here['cpu']} ({here['level']})"
    assert got["pins"] == record["pins"], "the pins differ from the record's: re-record only on purpose"
    assert got["histories"] == record["histories"], f"search trials differ from the record, {where}"
    assert got["training"] == record["training"], f"trainings differ from the record, {where}"


def test_a_pinned_numpy_dispatches_nothing_above_avx2():
    """Every numpy dispatch target above X86_V3 is named by the pin (a numpy that adds one fails here on
    any host), and on an AVX-512 host a pinned subprocess's numpy enables none of them while an unpinned
    one enables X86_V4. PyTorch's ATen runs AVX2 either way."""
    pinned = {**os.environ, **kernels.pinned_environment(), "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=pinned, capture_output=True, text=True, check=True
    )
    probe = json.loads(out.stdout)
    above = [t for t in probe["dispatch"] if t not in ("X86_V2", "X86_V3")]
    assert set(above) <= set(kernels.X86_KERNEL_PINS["NPY_DISABLE_CPU_FEATURES"].split())
    if kernels.cpu_level() != "X86_V4":
        pytest.skip(f"this host is {kernels.cpu_level()}: it has no AVX-512 loops for the pin to disable")
    assert probe["on"] == ["X86_V3"] and probe["levels"] == {"numpy": "X86_V3", "torch": "AVX2"}
    unpinned = {k: v for k, v in pinned.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=unpinned, capture_output=True, text=True, check=True
    )
    assert "X86_V4" in json.loads(out.stdout)["on"]


if __name__ == "__main__":  # write the record from this host
    import tempfile

    os.environ.setdefault("PE_SELFCOLLISION_HASH_STATE", str(Path(tempfile.mkdtemp()) / "hashes.json"))
    with tempfile.TemporaryDirectory() as tmp:
        result = _pinned_train(Path(tmp), {})
    RECORD.parent.mkdir(exist_ok=True)
    RECORD.write_text(json.dumps({"host": _host(), **result}, indent=1) + "\n")
    print(f"{RECORD}: {len(result['training'])} trainings, host {_host()}")
