"""The smoke profile end to end through the CLI, as `make reproduce PROFILE=smoke` runs it, then again
from scratch on a separate-process Dask cluster: the same results."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline import cspace, dataset, runner
from pipeline.config import load_params
from pipeline.robot import load_robot
from tests.conftest import ROOT


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and `dask worker` (2 single-threaded workers) as separate processes."""
    info = tmp_path / "scheduler.json"
    bin_dir = Path(sys.executable).parent
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
    }  # scheduler and workers import this checkout's pipeline (the scheduler unpickles task graphs)
    procs = [
        subprocess.Popen(
            [
                str(bin_dir / "dask"),
                "scheduler",
                "--scheduler-file",
                str(info),
                "--port",
                "0",
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
    ]
    try:
        deadline = time.time() + 60
        while not info.exists() and time.time() < deadline:
            time.sleep(0.2)
        procs.append(
            subprocess.Popen(
                [
                    str(bin_dir / "dask"),
                    "worker",
                    "--scheduler-file",
                    str(info),
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                ],
                stdout=subprocess.DEVNULL,
                stderr=open(tmp_path / "worker.log", "w"),
                env=env,
            )
        )
        from dask.distributed import Client

        with Client(scheduler_file=str(info), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            yield client.scheduler.address
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=30)


@pytest.mark.slow
def test_smoke_profile_end_to_end(tmp_path, dask_cluster):
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    cmd = [
        sys.executable,
        "-m",
        "pipeline",
        "run",
        "--profile",
        "smoke",
        "--params",
        str(tmp_path / "params.yaml"),
    ]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert first.returncode == 0, first.stderr[-3000:]
    root = tmp_path / "results" / "smoke"
    for stage in runner.STAGE_ORDER:
        assert json.loads((root / stage / "stage.json").read_text())["stage"] == stage
        assert (root / stage / "params.resolved.yaml").exists()
    df = pd.read_parquet(runner.artefact(root, "generate", "dataset"))
    assert len(df[df.split == "train"]) == 2000 and df.collision.mean() == 0.5
    manifest = json.loads(runner.artefact(root, "generate", "manifest").read_text())
    assert manifest["label_geometry"] == "precise" and manifest["throughput_cfg_per_s"]["precise"] > 0
    encoding = json.loads(runner.artefact(root, "encode", "encoding").read_text())
    assert [encoding["grid"][str(L)]["width"] for L in (0, 1, 3)] == [6, 18, 42]
    runs = pd.read_csv(runner.artefact(root, "train", "runs"))
    # (2 searched MLPs + MLP3 (paper)) x 3 L x 2 repeats + 3 classical x other_L [0, 1] x 2 + 5 PyTorch networks x net_L [0, 1] x 2
    assert len(runs) == 3 * 3 * 2 + 3 * 2 * 2 + 5 * 2 * 2
    nets = {"NeRF", "NeRF_MLP", "NeRF_MLP+BN", "PT-MLP3", "PT-MLP3 (learned freq.)"}
    assert nets <= set(runs.model) and set(runs[runs.model.isin(nets)].L) == {0, 1}
    assert set(runs.architecture) == {"searched", "paper"} and runs.validation_accuracy.between(0, 1).all()
    engine = runs[
        runs.n_updates.notna()
    ]  # every MLP and network stopped by the engine: patience (60) or the cap (200)
    assert (
        set(engine.family) == {"mlp", "nerf", "nerf_mlp", "nerf_mlp_bn", "mlp_torch"}
        and engine.n_updates.between(60, 200).all()
    )
    assert (engine.n_updates[engine.capped.astype(bool)] == 200).all()
    curves = json.loads(runner.artefact(root, "train", "curves").read_text())
    run = runs[(runs.model == "PT-MLP3 (learned freq.)") & (runs.L == 1) & (runs.repeat == 1)].iloc[0]
    assert len(curves["PT-MLP3-learned-freq-L1-r1"]["loss"]) == run.n_iter and np.shape(
        curves["PT-MLP3-learned-freq-L1-r1"]["frequencies"]
    ) == (1, 6)
    text = (root / "report.md").read_text()
    for heading in (
        "MLP architectures per search L",
        "Training to convergence",
        "One answer",
        "Checkers at the paper's scale",
        "MLPs with and without positional encoding",
        "NeRF-like networks",
        "Learned encoding frequencies",
        "Classical classifiers",
        "False negatives",
    ):
        assert heading in text
    assert "(paper)" in text
    for heading in (
        "2D synthetic study",
        "Training-set size",
        "Loss curves",
        "Configuration-space maps",
        "two collision models",
    ):
        assert heading in text
    for figure in (
        "accuracy-mlp.png",
        "accuracy-nets.png",
        "frequencies.png",
        "accuracy-other.png",
        "safety.png",
        "timing.png",
        "synthetic.png",
        "samplesize.png",
        "loss.png",
        "cspace.png",
        "models.png",
    ):
        assert (root / "report" / figure).exists() and f"report/{figure}" in text
    # the studies: 2 inputs x 2 repeats; 3 sizes x 2 L x 2 trials; 3 models raw and encoded on the grid
    syn = pd.read_csv(runner.artefact(root, "synthetic", "runs"))
    assert len(syn) == 4 and set(syn.input) == {"raw", "encoded"} and syn.test_accuracy.between(0, 1).all()
    size = pd.read_csv(runner.artefact(root, "samplesize", "runs"))
    assert len(size) == 12 and sorted(size.n_train.unique()) == [200, 500, 1000] and len(size.L.unique()) == 2
    maps = pd.read_csv(runner.artefact(root, "cspace", "cspace"))
    assert len(maps) == 6 and (maps.groupby("model").variant.nunique() == 2).all()
    # the grid's labels are FCL's, configuration by configuration, on the configurations the grid names
    params, _ = load_params(tmp_path / "params.yaml", "smoke")
    bot = load_robot(None)
    q, xs, _ = cspace.grid(bot, cspace.map_joints(bot, None), params.cspace.resolution)
    fcl = dataset.labels_checker(runner.artefact(root, "generate", "manifest"), bot, "precise")
    with np.load(runner.artefact(root, "cspace", "maps")) as z:
        assert np.array_equal(z["x"], xs) and np.array_equal(
            z["truth"], np.array([fcl.check(q[i : i + 1], n_jobs=1)[0] for i in range(len(q))])
        )
    assert (
        pd.read_csv(runner.artefact(root, "geometry", "geometry")).groupby("geometry").triangles.sum() > 0
    ).all()
    # planning: 7 checkers x the same 4 queries of FCL-free endpoints; every repair FCL calls free is free
    plans = pd.read_csv(runner.artefact(root, "planning", "plans"))
    assert len(plans) == 7 * 4 and (plans.groupby("checker").query.nunique() == 4).all()
    with np.load(runner.artefact(root, "planning", "queries")) as z:
        q = np.concatenate([z["start"], z["goal"]])
        assert not fcl.check(q, n_jobs=1).any() and (q >= bot.lower).all() and (q <= bot.upper).all()
    repair = pd.read_csv(runner.artefact(root, "planning", "repair"))
    assert (
        "rejection sampling" in set(repair.method)
        and repair.method.str.startswith("gradient descent (").any()
    )
    assert (repair.groupby("method").size() == 8).all()
    with np.load(runner.artefact(root, "planning", "repaired")) as z:
        assert fcl.check(z["colliding"], n_jobs=1).all()
        for method, g in repair.groupby("method"):
            ok = g.sort_values("config").success.to_numpy()
            assert not ok.any() or not fcl.check(z[method][ok], n_jobs=1).any()
    # the README's OMPL snippet runs as written against an exported checker
    readme = (ROOT / "README.md").read_text()
    snippet = (
        readme[readme.index("### Planning with an exported checker") :]
        .split("```python\n", 1)[1]
        .split("```", 1)[0]
    )
    scope: dict = {}
    exec(snippet.replace("results/export/MLP3.onnx", str(root / "export" / "MLP1.onnx")), scope)
    assert (
        "path" in scope and not fcl.check(scope["path"], n_jobs=1).any()
    )  # every vertex was confirmed free by FCL
    assert (
        "Motion planning with the checkers" in text
        and (root / "report" / "planning.png").exists()
        and "report/planning.png" in text
    )

    # every exported model answers through the CLI like its card says; a bad configuration exits 2
    exports = pd.read_csv(runner.artefact(root, "export", "exports"))
    chosen = pd.read_csv(runner.artefact(root, "train", "selection")).set_index(
        "model"
    )  # one choice of L, made by train on validation
    assert (exports.set_index("model").L == chosen.operating_L.loc[exports.model].to_numpy()).all()
    assert "SVM1" not in set(exports.model) or exports.set_index("model").skipped.notna()["SVM1"]
    timing = pd.read_csv(runner.artefact(root, "timing", "timing"))
    assert {"FCL precise", "FCL simplified"} <= set(timing.checker) and (timing.single_us_mean > 0).all()
    model = root / "export" / "MLP1.onnx"
    check = [sys.executable, "-m", "pipeline", "check", "--model", str(model)]
    answer = subprocess.run([*check, "0", "0", "0", "0", "0", "0"], capture_output=True, text=True, cwd=ROOT)
    assert answer.returncode == 0 and answer.stdout.splitlines()[1].split()[0] in ("free", "collision"), (
        answer.stdout + answer.stderr
    )
    bad = subprocess.run([*check, "0", "0"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "q must have shape (n, 6)" in bad.stderr

    second = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert second.returncode == 0 and "everything is fresh: no work done" in second.stdout
    status = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "status",
            "--profile",
            "smoke",
            "--params",
            str(tmp_path / "params.yaml"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert status.stdout.count("fresh") == len(runner.STAGE_ORDER)

    # a second run from scratch, in another folder, on a Dask scheduler and workers running as separate
    # processes (as on a cluster: nothing shared but the network): the same searches and accuracies
    other = tmp_path / "again"
    other.mkdir()
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["execution"] = {"backend": "dask", "scheduler_address": dask_cluster, "n_jobs": -1, "device": "auto"}
    (other / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    again = subprocess.run(
        [*cmd[:-1], str(other / "params.yaml")], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    assert again.returncode == 0, again.stderr[-3000:]
    strip = lambda incs: [{k: v for k, v in i.items() if k != "seconds"} for i in incs]  # noqa: E731
    assert strip(json.loads(runner.artefact(root, "search", "incumbents").read_text())) == strip(
        json.loads(runner.artefact(other / "results" / "smoke", "search", "incumbents").read_text())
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
    ]
    pd.testing.assert_frame_equal(
        runs[cols], pd.read_csv(runner.artefact(other / "results" / "smoke", "train", "runs"))[cols]
    )
    acc = ["input", "L", "repeat", "train_accuracy", "test_accuracy", "validation_accuracy"]
    pd.testing.assert_frame_equal(
        syn[acc], pd.read_csv(runner.artefact(other / "results" / "smoke", "synthetic", "runs"))[acc]
    )
