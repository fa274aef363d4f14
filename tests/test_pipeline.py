"""Stages through the runner on a 2-joint toy robot: cache hits and misses, status, resume after a kill,
the Dask backend, and bad execution settings."""

import hashlib
import json
import os
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml

from pipeline.engine import code_keys, declarations, kernels, records, runner
from pipeline.engine.cluster import check_cluster
from pipeline.engine.config import load_params
from pipeline.engine.errors import PipelineError
from pipeline.engine.kernels import pinned_environment
from pipeline.labelling.collision import SelfCollisionChecker
from pipeline.learning import train
from pipeline.studies import sample_size
from tests.conftest import ROOT, TINY, write_params


@pytest.fixture
def tiny(tmp_path, toy_urdf):
    def make(**over):
        sections = {k: dict(v) for k, v in TINY.items()}
        sections["robot"] = {"urdf": str(toy_urdf), "acm_samples": 100}
        for k, v in over.items():
            sections.setdefault(k, {}).update(v)
        path = write_params(tmp_path, "smoke", **sections)
        params, resolved = load_params(path)
        return params, resolved

    return make


def run(tmp_path, params, resolved, stages=None, n_jobs=1):
    logs = []
    did = runner.run(tmp_path / "results", params, resolved, stages, n_jobs=n_jobs, log=logs.append)
    return did, logs


def test_generate_balance_split_and_determinism(tmp_path, tiny, toy_urdf):
    params, resolved = tiny()
    run(tmp_path, params, resolved, ["generate"])
    df = pd.read_parquet(declarations.artefact(tmp_path / "results", "generate", "dataset"))
    assert list(df.columns) == ["j1", "j2", "collision", "collision_simplified", "split"]
    counts = df.groupby(["split", "collision"], observed=True).size()
    assert (counts.loc["train"] == 200).all() and (counts.loc["test"] == round(200 * 0.2 / 0.7)).all()
    assert (counts.loc["validation"] == round(200 * 0.1 / 0.7)).all()  # 70:20:10, each split 1:1
    manifest = json.loads(declarations.artefact(tmp_path / "results", "generate", "manifest").read_text())
    assert 0 < manifest["raw_collision_rate"]["precise"] < 1
    assert manifest["urdf_sha256"] == hashlib.sha256(toy_urdf.read_bytes()).hexdigest()
    assert {"disabled", "enabled"} <= set(manifest["allowed_collision_matrix"]["precise"])
    saved = yaml.safe_load((tmp_path / "results" / "generate" / records.RESOLVED_PARAMS).read_text())
    assert saved == resolved and saved["robot"]["urdf"] == str(toy_urdf)
    # same params, fresh folder: the same dataset
    other = tmp_path / "again"
    runner.run(other, params, resolved, ["generate"], n_jobs=1, log=lambda *_: None)
    pd.testing.assert_frame_equal(df, pd.read_parquet(declarations.artefact(other, "generate", "dataset")))


def test_cache_hit_miss_and_status(tmp_path, tiny):
    params, resolved = tiny()
    did, _ = run(tmp_path, params, resolved, ["encode"])
    assert did == {"generate": True, "encode": True}
    did, logs = run(tmp_path, params, resolved, ["encode"])
    assert did == {"generate": False, "encode": False} and all("nothing to do" in l for l in logs)
    params2, resolved2 = tiny(encode={"L": [0, 1, 3]})
    states = {s: st for s, st, _ in runner.status(tmp_path / "results", resolved2, params2)}
    assert states == {
        **dict.fromkeys(declarations.STAGE_ORDER, "missing"),
        "generate": "fresh",
        "encode": "stale",
    }
    why = dict((s, w) for s, _, w in runner.status(tmp_path / "results", resolved2, params2))["encode"]
    assert "params changed: encode" in why
    did, _ = run(tmp_path, params2, resolved2, ["encode"])
    assert did == {"generate": False, "encode": True}  # the L grid reruns encode, not generate


def test_generate_resumes_after_kill(tmp_path, tiny, monkeypatch):
    # idle_samples 0: only the labelling's check calls are counted (the idle-joint test labels too)
    params, resolved = tiny(generate={"n_train": 1200, "chunk_size": 300}, robot={"idle_samples": 0})
    real = SelfCollisionChecker.check
    calls = {"n": 0, "die_at": None}

    def counting(self, q, n_jobs=1):
        calls["n"] += 1
        if calls["n"] == calls["die_at"]:
            raise KeyboardInterrupt
        return real(self, q, n_jobs)

    monkeypatch.setattr(SelfCollisionChecker, "check", counting)
    clean = tmp_path / "clean"
    runner.run(clean, params, resolved, ["generate"], n_jobs=1, log=lambda *_: None)
    full = calls["n"]  # two check calls (precise, simplified) per chunk
    assert full >= 6

    calls.update(n=0, die_at=5)  # chunks 0 and 1 are labelled and saved, chunk 2 dies
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, params, resolved, ["generate"])
    assert not (tmp_path / "results" / "generate").exists()  # nothing a later run would trust
    assert runner.status(tmp_path / "results", resolved, params)[0][1] == "missing"

    calls.update(n=0, die_at=None)
    run(tmp_path, params, resolved, ["generate"])
    assert calls["n"] == full - 4  # the two saved chunks are reused
    assert not list((tmp_path / "results" / ".work").glob("generate-*"))  # work folder removed on success
    pd.testing.assert_frame_equal(
        pd.read_parquet(declarations.artefact(tmp_path / "results", "generate", "dataset")),
        pd.read_parquet(declarations.artefact(clean, "generate", "dataset")),
    )


def test_train_resumes_after_kill_and_dask_matches_local(tmp_path, tiny, monkeypatch):
    params, resolved = tiny()
    run(tmp_path, params, resolved, ["search"])
    real = train.run_task
    calls = {"n": 0}

    def dying(splits, task):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(splits, task)

    monkeypatch.setattr(train, "run_task", dying)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, params, resolved, ["train"])
    monkeypatch.setattr(train, "run_task", real)
    finished = list((tmp_path / "results" / runner.UNITS_DIR / "train").glob("*.json"))
    assert len(finished) == 3
    count = {"n": 0}

    def counting(splits, task):
        count["n"] += 1
        return real(splits, task)

    monkeypatch.setattr(train, "run_task", counting)
    run(tmp_path, params, resolved, ["train"])
    runs = pd.read_csv(declarations.artefact(tmp_path / "results", "train", "runs"))
    # (MLP at 3 L + LDA at train.other_L's 2) x 2 repeats, 3 reused
    assert len(runs) == (3 + 2) * 2 and count["n"] == len(runs) - 3
    assert sorted(runs[runs.family == "lda"].L.unique()) == [0, 1] and sorted(
        runs[runs.family == "mlp"].L.unique()
    ) == [0, 1, 2]
    assert set(runs.seed) == {0, 1} and runs.test_accuracy.between(0, 1).all()
    assert {
        "false_negative_rate",
        "false_positive_rate",
        "train_accuracy",
        "fit_seconds",
        "predict_seconds",
    } <= set(runs.columns)

    monkeypatch.setattr(train, "run_task", real)
    dparams, dresolved = tiny(execution={"backend": "dask", "scheduler_address": None, "n_jobs": 2})
    root = tmp_path / "dask"
    runner.run(root, dparams, dresolved, ["train"], log=lambda *_: None)
    dask_runs = pd.read_csv(declarations.artefact(root, "train", "runs"))
    # labelled on Dask
    pd.testing.assert_frame_equal(
        pd.read_parquet(declarations.artefact(tmp_path / "results", "generate", "dataset")),
        pd.read_parquet(declarations.artefact(root, "generate", "dataset")),
    )
    cols = ["model", "L", "repeat", "test_accuracy", "false_negative_rate", "train_accuracy"]
    pd.testing.assert_frame_equal(runs[cols], dask_runs[cols])


def test_samplesize_resumes_after_kill(tmp_path, tiny, monkeypatch):
    """A run killed in the sample-size curve keeps each finished fit: the rerun fits only the others (and
    the scale runs), and its tables are a clean run's."""
    params, resolved = tiny(
        train={"paper_architectures": [3]},
        samplesize={"sizes": [40, 80, 120], "trials": 2, "scale_models": ["LDA1"], "scale_repeats": 2},
    )
    clean = tmp_path / "clean"
    runner.run(clean, params, resolved, ["samplesize"], n_jobs=1, log=lambda *_: None)
    real_curve, real_scale = sample_size.train_once, sample_size.scale_run
    calls = {"curve": 0, "scale": 0, "die_at": 3}

    def curve(*args):
        calls["curve"] += 1
        if calls["curve"] == calls["die_at"]:
            raise KeyboardInterrupt
        return real_curve(*args)

    def scale(*args):
        calls["scale"] += 1
        return real_scale(*args)

    monkeypatch.setattr(sample_size, "train_once", curve)
    monkeypatch.setattr(sample_size, "scale_run", scale)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, params, resolved, ["samplesize"])
    calls.update(curve=0, die_at=None)
    run(tmp_path, params, resolved, ["samplesize"])
    # 3 sizes x 2 L x 2 trials, 2 kept; LDA1 at L = 0 and its chosen L x 2 repeats, none run before
    assert calls == {"curve": 12 - 2, "scale": 4, "die_at": None}
    summary = records.read_stage(tmp_path / "results", "samplesize")["summary"]
    assert (summary["fitted"], summary["resumed"]) == (12 - 2 + 4, 2)
    for name in ("runs", "scale"):
        a, b = (
            pd.read_csv(declarations.artefact(r, "samplesize", name)) for r in (clean, tmp_path / "results")
        )
        timed = [c for c in a.columns if "seconds" in c or c.endswith("_us_per_sample")]
        pd.testing.assert_frame_equal(a.drop(columns=timed), b.drop(columns=timed))


WORKER_PROBE = """
import json, os, subprocess, sys
from dask.distributed import Client, LocalCluster
from pipeline.engine.errors import PipelineError
from pipeline.engine.cluster import check_cluster

def refusal(address):
    try:
        return check_cluster(address)
    except PipelineError as exc:
        return str(exc)

if __name__ == "__main__":
    out = {}
    for name, env in {"same": {}, "other kernels": {"ATEN_CPU_CAPABILITY": "default"}}.items():
        with LocalCluster(n_workers=1, processes=True, dashboard_address=None, env=env) as cluster:
            out[name] = refusal(cluster.scheduler_address)
    # a nanny gives its worker dask's salt; a worker without one keeps its starter's
    with LocalCluster(n_workers=0, dashboard_address=None) as cluster, Client(cluster) as client:
        cmd = [sys.executable, "-m", "dask", "worker", cluster.scheduler_address, "--nthreads", "1", "--no-nanny"]
        worker = subprocess.Popen(cmd, env={**os.environ, "PYTHONHASHSEED": "1"}, stderr=subprocess.DEVNULL)
        client.wait_for_workers(1, timeout=60)
        out["salted"] = refusal(cluster.scheduler_address)
        worker.terminate()
        worker.wait()
    print(json.dumps(out))
"""


def test_dask_workers_started_unlike_the_cli_are_refused(tmp_path):
    """A cluster's workers started without the CLI's pins would train other networks, and without its
    hashing salt would search otherwise: refused, naming the setting and what to start them with; workers
    started like the CLI pass."""
    script = tmp_path / "probe.py"
    script.write_text(WORKER_PROBE)
    env = {**os.environ, **pinned_environment(), "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["same"] is None
    assert "'ATEN_CPU_CAPABILITY': 'default'" in out["other kernels"]
    assert f"ATEN_CPU_CAPABILITY={pinned_environment()['ATEN_CPU_CAPABILITY']}" in out["other kernels"]
    assert f"without PYTHONHASHSEED={pinned_environment()['PYTHONHASHSEED']}" in out["salted"]


def test_unreachable_dask_scheduler_fails_fast(tmp_path):
    start = time.time()
    with pytest.raises(PipelineError, match="tcp://127.0.0.1:9"):
        check_cluster("tcp://127.0.0.1:9")
    assert time.time() - start < 15
    path = write_params(
        tmp_path,
        "smoke",
        execution={"backend": "dask", "scheduler_address": "tcp://127.0.0.1:9", "n_jobs": 2},
    )
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "run", "--params", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "tcp://127.0.0.1:9" in proc.stderr
    assert not (tmp_path / "results").exists()


def test_lock_stops_a_second_run_and_a_stale_lock_is_taken_over(tmp_path, tiny):
    params, resolved = tiny()
    path = tmp_path / "params.yaml"  # written by tiny()
    root = tmp_path / "results"

    def pipeline_cli(command: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "pipeline", command, "--params", str(path)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=120,
        )

    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import time; from pathlib import Path; from pipeline.engine.runner import results_lock\nwith "
            f"results_lock(Path({str(root)!r})):\n print('held', flush=True); time.sleep(60)",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        proc = pipeline_cli("run")
        assert (
            proc.returncode == 2
            and f"pid {holder.pid}" in proc.stderr
            and "in use by another run" in proc.stderr
        )
        assert "Traceback" not in proc.stderr and not (root / "generate").exists()
        status = pipeline_cli("status")
        assert status.stdout.startswith(f"running now: pid {holder.pid}, started ")
    finally:
        holder.kill()
        holder.wait()
    # the killed holder left its record in the lock file, but the kernel released its flock
    assert f'"pid": {holder.pid}' in (root / runner.LOCK_FILE).read_text()
    assert runner.lock_holder(root) is None  # its process is gone: no run holds the folder
    did, logs = run(tmp_path, params, resolved, ["generate"])
    assert did == {"generate": True} and any(
        "taking over the stale lock" in line and str(holder.pid) in line for line in logs
    )
    assert (root / runner.LOCK_FILE).read_text() == ""  # released cleanly


def test_editing_the_bundled_urdf_makes_generate_stale(tmp_path, monkeypatch):
    from pipeline.labelling import urdf_files

    copy = tmp_path / "bundled.urdf"
    copy.write_text(urdf_files.DEFAULT_URDF.read_text())
    monkeypatch.setattr(urdf_files, "DEFAULT_URDF", copy)  # robot.urdf: null resolves here
    params, resolved = load_params(write_params(tmp_path, "smoke"))
    before = runner.stage_parts(resolved, params)
    meshes = set(before["generate"]["inputs"]) - {"urdf"}
    assert (
        "urdf" in before["generate"]["inputs"]
        and len(meshes) > 10
        and all(m.startswith("package://airo_models/") for m in meshes)
    )
    record = {"key": before["generate"]["key"], **before["generate"], "finished": "now"}
    (tmp_path / "results" / "generate").mkdir(parents=True)
    (tmp_path / "results" / "generate" / records.STAGE_FILE).write_text(json.dumps(record))
    assert runner.status(tmp_path / "results", resolved, params)[0][1] == "fresh"
    copy.write_text(copy.read_text().replace("<robot ", "<!-- edited -->\n<robot ", 1))
    state, why = runner.status(tmp_path / "results", resolved, params)[0][1:]
    assert state == "stale" and why == "input files changed: urdf"


def built_copy(tmp_path, root: str = "results/smoke", tweak: str = ""):
    """A copy of the project (pipeline/, stages/, params.yaml) whose `root` holds every stage's
    stage.json and params.resolved.yaml as if the smoke profile had just run (no work done); `tweak`
    is Python run on the resolved params `r` first. Returns (project folder, its environment)."""
    import shutil

    project = tmp_path / "project"
    for folder in ("pipeline", "stages"):
        shutil.copytree(ROOT / folder, project / folder, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "params.yaml", project / "params.yaml")
    # the CLI's kernel pins (pipeline/__main__.py) are in the keys of the stages that run torch
    env = {**os.environ, **pinned_environment(), "PYTHONPATH": str(project)}
    script = (
        f"from pipeline.engine import runner; from pipeline.engine.config import load_params; "
        f"import json, pathlib, yaml\n"
        f"p, r = load_params('params.yaml', 'smoke')\n{tweak}\n"
        f"for name, part in runner.stage_parts(r, p).items():\n"
        f" d = pathlib.Path({root!r}) / name; d.mkdir(parents=True); (d / 'stage.json').write_text(json.dumps({{**part, 'finished': 'now'}}))\n"  # noqa: E501
        f" (d / 'params.resolved.yaml').write_text(yaml.safe_dump(r))"
    )
    subprocess.run([sys.executable, "-c", script], cwd=project, env=env, check=True)
    return project, env


def test_code_key_covers_indirect_imports_and_status_names_the_file(tmp_path):
    """A copy of the project: editing pipeline/engine/errors.py's code (encode imports it only indirectly) makes
    exactly the stages whose imports reach it stale, and `status` names the file; editing its docstring or a
    comment leaves all fresh."""
    assert "errors" not in (
        ROOT / "stages" / "encode.py"
    ).read_text() and "pipeline/engine/errors.py" in code_keys.code_closure("stages.encode")
    status = [sys.executable, "-m", "pipeline", "status", "--profile", "smoke"]
    project, env = built_copy(tmp_path)
    fresh = subprocess.run(status, cwd=project, env=env, capture_output=True, text=True)
    assert fresh.stdout.count("fresh") == len(declarations.STAGE_ORDER), fresh.stdout + fresh.stderr
    errors = project / "pipeline" / "engine" / "errors.py"
    source = errors.read_text()
    docstring = source.split('"""')[1]
    # a comment, a docstring and the layout are not code: still fresh
    errors.write_text(source.replace(docstring, docstring + " (edited)") + "\n\n# an edit\n")
    again = subprocess.run(status, cwd=project, env=env, capture_output=True, text=True)
    assert again.stdout.count("fresh") == len(declarations.STAGE_ORDER), again.stdout
    errors.write_text(source + "\nEDITED = 1\n")
    stale = subprocess.run(status, cwd=project, env=env, capture_output=True, text=True).stdout.splitlines()
    importers = {
        s
        for s in declarations.STAGE_ORDER
        if "pipeline/engine/errors.py" in code_keys.code_closure(f"stages.{s}")
    }
    assert len(stale) == len(declarations.STAGE_ORDER), stale
    for name, line in zip(declarations.STAGE_ORDER, stale):  # status lists the stages in order
        changed = " stale " in line and "code changed: pipeline/engine/errors.py" in line
        assert changed == (name in importers), line


@pytest.mark.parametrize(
    "edited,untouched",
    [
        ("pipeline/learning/training.py", ("generate", "encode")),
        ("pipeline/learning/paper_results.py", ("generate", "encode")),
    ],
)
def test_editing_model_code_leaves_the_ground_truth_fresh(tmp_path, edited, untouched):
    """A copy of the project: editing a network layer or a transcribed paper number reruns the stages
    that use it, never the FCL labelling (the params schema names the families in plain lists)."""
    project, env = built_copy(tmp_path)
    (project / edited).write_text((project / edited).read_text() + "\nEDITED = 1\n")
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", "status", "--profile", "smoke"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
    ).stdout
    state = {line.split()[0]: line.split()[1] for line in out.splitlines()}
    assert all(state[s] == "fresh" for s in untouched), out
    assert state["train"] == "stale" and f"code changed: {edited}" in out, out


def test_status_and_a_no_op_run_import_no_heavy_package(tmp_path):
    """Stage declarations are read from source and a fresh stage is never imported, so `status` and a
    `run` with nothing to do import neither torch nor ONNX, scikit-learn, xgboost, trimesh or OMPL."""
    project, env = built_copy(tmp_path)
    heavy = (
        "torch",
        "onnx",
        "onnxruntime",
        "sklearn",
        "xgboost",
        "trimesh",
        "yourdfpy",
        "ompl",
        "smac",
        "matplotlib",
    )
    for command in ("status", "run"):
        probe = (
            f"import sys; from pipeline import cli; code = cli.main(['{command}', '--profile', 'smoke']); "
            f"print('HEAVY', sorted(m for m in {heavy!r} if m in sys.modules)); sys.exit(code)"
        )
        out = subprocess.run(
            [sys.executable, "-c", probe], cwd=project, env=env, capture_output=True, text=True
        )
        assert out.returncode == 0 and "HEAVY []" in out.stdout, out.stdout + out.stderr
    assert "everything is fresh: no work done" in out.stdout


def test_status_of_a_results_folder_judges_it_against_the_params_it_was_built_with(tmp_path):
    """A folder built with other params (another robot, another size) is fresh against its own saved
    params, and stale, naming the section, against params.yaml."""
    tweak = "r['generate']['n_train'] = 1234; p = p.model_validate({k: v for k, v in r.items() if k != 'profile'})"
    project, env = built_copy(tmp_path, "elsewhere", tweak)
    own = subprocess.run(
        [sys.executable, "-m", "pipeline", "status", "--root", "elsewhere"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
    )
    assert own.returncode == 0 and "judged against the params elsewhere was built with" in own.stdout, (
        own.stdout + own.stderr
    )
    assert own.stdout.count(" fresh ") == len(declarations.STAGE_ORDER)
    against = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "status",
            "--root",
            "elsewhere",
            "--params",
            "params.yaml",
            "--profile",
            "smoke",
        ],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
    ).stdout.splitlines()
    assert against[0].startswith("generate  stale") and "params changed: generate" in against[0]
    empty = subprocess.run(
        [sys.executable, "-m", "pipeline", "status", "--root", "nothing"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
    )
    assert empty.returncode == 2 and "no finished stage" in empty.stderr


def test_a_stage_that_writes_an_undeclared_file_fails_and_leaves_nothing(tmp_path, tiny, monkeypatch):
    """The runner holds a stage to its OUTPUTS: an extra file fails the stage, naming it, and no stage
    folder is left; consumers ask for outputs by declared name, and a wrong name is named."""
    from stages import encode

    params, resolved = tiny()
    real = encode.run

    def sloppy(ctx):
        summary = real(ctx)
        (ctx.out / "scratch.txt").write_text("left behind")
        return summary

    monkeypatch.setattr(encode, "run", sloppy)
    with pytest.raises(
        PipelineError,
        match=r"stage 'encode' wrote \['scratch.txt'\], which its OUTPUTS \['encoding'\] do not declare",
    ):
        run(tmp_path, params, resolved, ["encode"])
    assert not (tmp_path / "results" / "encode").exists() and (tmp_path / "results" / "generate").exists()
    with pytest.raises(
        PipelineError,
        match=r"stage 'generate' declares no output 'labels'; its OUTPUTS: \['dataset', 'manifest'\]",
    ):
        declarations.artefact(tmp_path / "results", "generate", "labels")
    with pytest.raises(PipelineError, match=r"'\{\}.onnx': give the part"):
        declarations.artefact(tmp_path / "results", "export", "checker")
    ctx = runner.Context(
        params=params,
        resolved=resolved,
        out=tmp_path / "out",
        inputs={"generate": tmp_path / "results" / "generate"},
        work=tmp_path / "work",
        n_jobs=1,
        stage="encode",
    )
    with pytest.raises(
        PipelineError,
        match=r"stage 'encode' reads output 'runs' of 'train', but its DEPS \['generate'\] do not list 'train'",
    ):
        ctx.input("train", "runs")


def test_adding_an_L_fits_only_the_new_runs(tmp_path, tiny, monkeypatch):
    """encode.L gains L = 3: encode and train are stale, but train fits only the MLP's runs at L = 3
    (LDA trains at train.other_L only); every other run is reused, and the tables agree on the old rows."""
    params, resolved = tiny()
    run(tmp_path, params, resolved, ["train"])
    before = pd.read_csv(declarations.artefact(tmp_path / "results", "train", "runs"))
    real, fitted = train.run_task, []

    def counting(splits, task):
        fitted.append((task.model, task.L, task.repeat))
        return real(splits, task)

    monkeypatch.setattr(train, "run_task", counting)
    params, resolved = tiny(encode={"L": [0, 1, 2, 3]})
    states = {s: state for s, state, _ in runner.status(tmp_path / "results", resolved, params)}
    assert (
        states["generate"] == states["search"] == "fresh" and states["encode"] == states["train"] == "stale"
    )
    run(tmp_path, params, resolved, ["train"])
    assert sorted(fitted) == [("MLP0", 3, 0), ("MLP0", 3, 1)]
    after = pd.read_csv(declarations.artefact(tmp_path / "results", "train", "runs"))
    summary = records.read_stage(tmp_path / "results", "train")["summary"]
    assert (summary["fitted"], summary["reused"]) == (2, len(before))
    cols = ["model", "L", "repeat", "validation_accuracy", "test_accuracy"]
    old = after[after.L < 3][cols].sort_values(cols[:3]).reset_index(drop=True)
    pd.testing.assert_frame_equal(old, before[cols].sort_values(cols[:3]).reset_index(drop=True))


def test_status_names_an_edited_or_deleted_output(tmp_path, tiny):
    params, resolved = tiny()
    run(tmp_path, params, resolved, ["encode"])
    results = tmp_path / "results"
    assert {s: st for s, st, _ in runner.status(results, resolved, params)}["encode"] == "fresh"
    target = declarations.artefact(results, "encode", "encoding")
    os.utime(target)  # touched, same bytes: still fresh
    assert {s: st for s, st, _ in runner.status(results, resolved, params)}["encode"] == "fresh"
    target.write_text(target.read_text().replace("[", "[ ", 1))
    row = {s: (st, why) for s, st, why in runner.status(results, resolved, params)}["encode"]
    assert row[0] == "stale" and f"{target.name} edited" in row[1]
    dataset = declarations.artefact(results, "generate", "dataset")
    dataset.unlink()
    row = {s: (st, why) for s, st, why in runner.status(results, resolved, params)}["generate"]
    assert row[0] == "stale" and f"{dataset.name} deleted" in row[1]
    did, logs = run(tmp_path, params, resolved, ["encode"])  # both rebuilt, with the same keys
    assert did == {"generate": True, "encode": True} and dataset.is_file()
    assert all(
        st == "fresh" for s, st, _ in runner.status(results, resolved, params) if s in ("generate", "encode")
    )


def test_order_comes_from_deps():
    assert declarations.topological({"c": ("b",), "b": ("a",), "a": (), "d": ("a",)}) == ("a", "b", "d", "c")
    with pytest.raises(PipelineError, match=r"'b': DEPS \['z'\] name no stage"):
        declarations.topological({"a": (), "b": ("z",)})
    with pytest.raises(PipelineError, match="cycle"):
        declarations.topological({"a": ("c",), "b": ("a",), "c": ("b",)})
    position = {s: i for i, s in enumerate(declarations.STAGE_ORDER)}
    for stage in declarations.STAGE_ORDER:
        assert all(position[d] < position[stage] for d in declarations.declaration(stage).deps)


def test_editing_the_runner_config_and_report_leaves_generate_fresh(tmp_path):
    """A copy of the project: the runner (its four modules), the config and the report code each gain a line of
    real code;
    generate (and every stage but the report) stays fresh, as no stage computes with the runner or the
    config, while the report's key moves."""
    project, env = built_copy(tmp_path)
    engine = ("runner", "declarations", "code_keys", "records", "config")
    for rel in [*(f"pipeline/engine/{m}.py" for m in engine), "pipeline/report/common.py"]:
        with (project / rel).open("a") as fh:
            fh.write("\nEDITED_BY_THE_TEST = 1\n")
    status = [sys.executable, "-m", "pipeline", "status", "--profile", "smoke"]
    out = subprocess.run(status, cwd=project, env=env, capture_output=True, text=True)
    states = {line.split()[0]: line.split()[1] for line in out.stdout.splitlines() if line.strip()}
    assert states == {**dict.fromkeys(declarations.STAGE_ORDER, "fresh"), "report": "stale"}, (
        out.stdout + out.stderr
    )


def test_editing_a_prose_template_makes_the_report_alone_stale(tmp_path):
    """The report's words live in pipeline/report/templates/: an edited template is in the report's key
    (its fingerprint) as code is, and in no other stage's; `status` names the file."""
    project, env = built_copy(tmp_path)
    with (project / "pipeline" / "report" / "templates" / "planning.md").open("a") as fh:
        fh.write("\nOne more sentence.\n")
    status = [sys.executable, "-m", "pipeline", "status", "--profile", "smoke"]
    out = subprocess.run(status, cwd=project, env=env, capture_output=True, text=True)
    states = {line.split()[0]: line.split()[1] for line in out.stdout.splitlines() if line.strip()}
    assert states == {**dict.fromkeys(declarations.STAGE_ORDER, "fresh"), "report": "stale"}, (
        out.stdout + out.stderr
    )
    assert "planning.md" in next(line for line in out.stdout.splitlines() if line.startswith("report "))


def test_the_kernel_and_thread_pins_are_in_every_stage_key(monkeypatch):
    """Results built under other pins are stale: every stage computes with numpy (OpenBLAS) at least, so
    changing any one pin changes the key of every stage."""
    params, resolved = load_params(ROOT / "params.yaml", "smoke")
    for k in kernels.PINS:
        monkeypatch.delenv(k, raising=False)
    unpinned = runner.stage_parts(resolved, params)
    pins = {**kernels.X86_KERNEL_PINS, **kernels.THREAD_PINS}
    for k, v in pins.items():
        monkeypatch.setenv(k, v)
    pinned = runner.stage_parts(resolved, params)
    assert pinned["search"]["packages"]["OPENBLAS_NUM_THREADS"] == "1"
    assert pinned["train"]["packages"]["MKL_CBWR"] == "AVX"
    assert unpinned["generate"]["packages"]["OPENBLAS_CORETYPE"] == "unpinned"
    for k, v in pins.items():
        monkeypatch.setenv(k, "2" if v == "1" else "other")
        other = runner.stage_parts(resolved, params)
        assert [s for s in declarations.STAGE_ORDER if other[s]["key"] == pinned[s]["key"]] == [], k
        monkeypatch.setenv(k, v)


def _square(task: int) -> dict:
    return {"task": task, "square": task * task}


def test_imap_saved_starts_the_first_key_first_keeps_before_the_row_and_skips_finished_tasks(tmp_path):
    """resumable.imap_saved (one worker, so tasks finish in the order they start): the `first` key orders
    the work, `keep` runs before each row's file is written and its returned row is what is saved, the rows
    come back in task order, and a task whose file exists is not run again."""
    from pipeline.engine import resumable

    (tmp_path / "3.json").write_text(json.dumps({"task": 3, "square": -1}))  # finished by a killed run
    seen = []

    def keep(task: int, row: dict) -> dict:
        assert not (tmp_path / f"{task}.json").exists()  # the row's file comes last: it marks a finished task
        seen.append(task)
        return row | {"kept": True}

    rows, computed = resumable.imap_saved(
        _square, [1, 2, 3, 4], lambda t: tmp_path / f"{t}.json", 1, "squares", first=lambda t: -t, keep=keep
    )
    assert seen == [4, 2, 1] and computed == 3
    assert [r["square"] for r in rows] == [1, 4, -1, 16]
    assert all(r.get("kept") for r in rows if r["task"] != 3)
    with pytest.raises(ValueError, match="share a file name"):
        resumable.imap_saved(_square, [1, 2], lambda t: tmp_path / "same.json", 1, "clash")
