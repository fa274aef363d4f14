import subprocess
import sys

import pytest
import yaml

from pipeline.engine.config import load_params
from pipeline.engine.errors import ConfigError
from pipeline.learning import train
from tests.conftest import ROOT, write_params


def _folded(profile: str) -> dict:
    """params.yaml's base sections with the profile's keys put over them one by one (a mapping value
    replaced whole), read straight from the YAML: what the resolved params must be."""
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    profiles = raw.pop("profiles")
    for section, values in (profiles[profile] if profile != "default" else {}).items():
        for key, value in values.items():
            assert key in raw[section], f"profiles.{profile}.{section}.{key} is not a base key"
            raw[section][key] = value
    return raw


@pytest.mark.parametrize("profile", ["default", "smoke", "scale", "paper"])
def test_profiles_resolve_to_the_base_with_their_overrides(profile):
    """The resolved dict of each profile (what is saved beside every stage's artefacts) is the YAML's base
    folded with that profile's overrides, key for key; the bundled robot (robot.urdf null) and no
    packages stay as they are."""
    params, resolved = load_params(ROOT / "params.yaml", profile)
    want = _folded(profile)
    assert want["robot"]["urdf"] is None and want["robot"]["packages"] == {}  # no path to resolve
    assert resolved == {"profile": profile, **want}
    assert params.model_dump(mode="json") == want
    if profile != "default":  # the profile changes something, so the fold is tested
        assert want != _folded("default")


def test_profile_overrides_only_what_differs():
    default, _ = load_params(ROOT / "params.yaml")
    paper, _ = load_params(ROOT / "params.yaml", "paper")
    assert (
        paper.generate.n_train == 1_000_000
        and paper.encode.L == list(range(21))
        and paper.train.repeats == 10
    )
    assert paper.generate.split == default.generate.split and paper.robot == default.robot


def test_the_scale_target_trains_the_papers_rows_at_1m_rows_with_its_stated_repeats():
    """`make scale`'s train stage, counted: every one of the 1,000,000 rows in each run, MLP3 (paper) and
    XGB3 at 10 paired repeats and MLP12 (paper) at the 3 its repeats_of states, at L = 0 and every encoded
    L of its grid, and no other model."""
    params, _ = load_params(ROOT / "params.yaml", "scale")
    assert params.generate.n_train == 1_000_000 and params.train.subsample == 1.0
    xgb3 = {"family": "xgboost", "L": 3, "config": {}}
    tasks = train.tasks(params.train, params.encode.L, [xgb3])
    planned = {}
    for t in tasks:
        planned.setdefault(t.model, {}).setdefault(t.L, set()).add(t.seed)
    grid = params.encode.L
    assert 0 in grid and len(grid) >= 2
    ten, three = set(range(10)), set(range(3))
    assert planned == {
        "MLP3 (paper)": {L: ten for L in grid},
        "MLP12 (paper)": {L: three for L in grid},
        "XGB3": {L: ten for L in grid},  # the boosted trees too at every L of the grid (train.other_L)
    }


def test_every_key_is_commented():
    base = (ROOT / "params.yaml").read_text().split("\nprofiles:")[0]
    keys = [
        line
        for line in base.splitlines()
        if line.startswith("  ") and not line.startswith("   ") and not line.lstrip().startswith("#")
    ]
    assert len(keys) >= 25
    for line in keys:
        assert "#" in line, f"uncommented key in params.yaml: {line!r}"


def bad(tmp_path, section, key, value):
    path = write_params(tmp_path, "smoke")
    raw = yaml.safe_load(path.read_text())
    raw[section][key] = value
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError) as err:
        load_params(path)
    return str(err.value)


@pytest.mark.parametrize(
    "section,key,value,message",
    [
        ("generate", "n_train", -5, "generate.n_train: Input should be greater than 1, got -5"),
        ("generate", "n_trian", 5, "generate.n_trian: unknown key"),
        ("search", "walltime_s", "abc", "search.walltime_s: Input should be a valid number"),
        ("search", "walltime_s", 0, "search.walltime_s: Input should be greater than 0"),
        ("search", "n_trials", -1, "search.n_trials: Input should be greater than 0"),
        ("search", "families", {"mlp": [0], "deep_forest": [0]}, "search.families.deep_forest"),
        ("search", "backend", "optuna", "search.backend: Input should be 'smac', 'autosklearn' or 'paper'"),
        ("encode", "L", [1, 2], "encode.L: must contain 0"),
        ("encode", "L", [0, -1], "encode.L: values must be in 0..30"),
        ("search", "families", {"mlp": [0, 7]}, "search.families.mlp: L [7] not in the train grid"),
        (
            "robot",
            "ranges",
            {"elbow_joint": [1.0, -1.0]},
            "robot.ranges: range of 'elbow_joint' needs finite low < high",
        ),
        ("execution", "backend", "ray", "execution.backend"),
        ("execution", "n_jobs", 0, "execution.n_jobs: must be -1 (all cores) or > 0"),
        (
            "train",
            "convergence",
            {"holdout": 0.1, "checks_per_epoch": 4, "patience": 50, "decays": 2, "max_epochs": 50},
            "train.convergence: patience (50.0) must be below max_epochs (50), or early stopping can never fire",
        ),
        (
            "train",
            "convergence",
            {"holdout": 0.1, "checks_per_epoch": 0, "patience": 5, "decays": 2, "max_epochs": 50},
            "train.convergence.checks_per_epoch: Input should be greater than 0",
        ),
        (
            "train",
            "convergence",
            {"holdout": 0.6, "checks_per_epoch": 4, "patience": 5, "decays": 2, "max_epochs": 50},
            "train.convergence.holdout: Input should be less than 0.5",
        ),
        ("train", "other_L", [1], "train.other_L: must hold 0 and only values of encode.L"),
        ("sensitivity", "models", [], "sensitivity.models: List should have at least 1 item"),
        ("sensitivity", "repeats", 11, "sensitivity.repeats: at most train.repeats"),
        ("execution", "device", "tpu", "execution.device: Input should be 'auto', 'cpu' or 'cuda'"),
        ("search", "mlp_patience", 32, "search: mlp_patience (32) must be below mlp_max_epochs (5)"),
        (
            "train",
            "paper_architectures",
            [3, 4],
            "train.paper_architectures.1: the paper's Table 1 has MLPs for L in [0, 1, 3, 6, 9, 12, 16] only, got 4",
        ),
        (
            "search",
            "family_trials",
            {"random_forest": 0},
            "search.family_trials.random_forest: Input should be greater than 0, got 0",
        ),
        (
            "train",
            "max_samples",
            {"random_forest": 1},
            "train.max_samples.random_forest: Input should be greater than 1, got 1",
        ),
        ("search", "family_trials", {"forest": 3}, "search.family_trials.forest"),
        # networks are not searched
        (
            "search",
            "families",
            {"mlp": [0], "nerf": [0]},
            "search.families.nerf",
        ),
        (
            "train",
            "nets",
            {"nerf": ["fixed", "fixed"]},
            "train.nets: nerf: list each frequency mode (fixed, learned) once",
        ),
        ("train", "nets", {"nerf": ["random"]}, "train.nets.nerf.0: Input should be 'fixed' or 'learned'"),
        # the scikit-learn MLP is not a network of pipeline.learning.bodies
        (
            "train",
            "nets",
            {"mlp": ["fixed"]},
            "train.nets.mlp",
        ),
        ("train", "net_L", [1, 3], "train.net_L: must hold 0 and only values of encode.L"),
        ("train", "net_L", [0, 5], "train.net_L: must hold 0 and only values of encode.L"),
        (
            "train",
            "net_mlp",
            4,
            "train.net_mlp: the paper's Table 1 has MLPs for L in [0, 1, 3, 6, 9, 12, 16] only, got 4",
        ),
        ("train", "net_batch_size", 1, "train.net_batch_size: Input should be greater than 1"),
        (
            "synthetic",
            "radius",
            [0.2, 0.1],
            "synthetic.radius: must be [smallest, largest] with 0 < smallest <= largest <= 0.5",
        ),
        ("synthetic", "activation", "gelu", "synthetic.activation: Input should be 'relu' or 'tanh'"),
        ("synthetic", "hidden", [], "synthetic.hidden"),
        ("samplesize", "sizes", [100, 50, 200], "samplesize.sizes: must be at least 3 increasing sizes"),
        ("samplesize", "sizes", [100, 200], "samplesize.sizes: must be at least 3 increasing sizes"),
        (
            "samplesize",
            "net_mlp",
            4,
            "samplesize.net_mlp: the paper's Table 1 has MLPs for L in [0, 1, 3, 6, 9, 12, 16] only, got 4",
        ),
        ("report", "loss_L", 3, "report.loss_L: must be one of train.net_L [0, 1], got 3"),
        ("cspace", "joints", ["elbow_joint"], "cspace.joints"),
        ("cspace", "resolution", 1, "cspace.resolution: Input should be greater than or equal to 2"),
        ("planning", "first_threshold", 1.5, "planning.first_threshold: Input should be less than 1"),
        ("planning", "repair", {"configs": 5}, "planning.repair.margin: missing key"),
        (
            "planning",
            "trajopt",
            {
                "queries": 99,
                "waypoints": 4,
                "subdivisions": 2,
                "iterations": 5,
                "learning_rate": 0.1,
                "smoothness": 0.1,
                "margin": 1.0,
            },
            "planning: trajopt.queries (99) must not exceed queries (4)",
        ),
    ],
)
def test_bad_values_name_the_key(tmp_path, section, key, value, message):
    assert message in bad(tmp_path, section, key, value)


def test_budget_needs_one_limit(tmp_path):
    path = write_params(tmp_path, "smoke", search={"walltime_s": None, "n_trials": None})
    with pytest.raises(ConfigError, match="search: set walltime_s, n_trials or both"):
        load_params(path)


def test_profile_errors(tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["profiles"]["smoke"]["generate"]["n_trian"] = 3
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="profiles.smoke.generate.n_trian: unknown key"):
        load_params(path, "smoke")
    with pytest.raises(ConfigError, match="profiles.huge: no such profile"):
        load_params(ROOT / "params.yaml", "huge")
    # a base section that is not a mapping is named as itself, not as the profile that overrides it
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["robot"] = 3
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=r"^robot: must be a mapping of keys, got 3$"):
        load_params(path, "smoke")


def test_cli_exit_code_2_and_nothing_written(tmp_path):
    path = write_params(tmp_path, "smoke", generate={"n_train": -5})
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "run", "--params", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert "generate.n_train: Input should be greater than 1, got -5" in proc.stderr
    assert not (tmp_path / "results").exists()
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "run", "fit", "--params", str(write_params(tmp_path))],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "unknown stage ['fit']" in proc.stderr


def test_cli_missing_urdf_exit_2(tmp_path):
    path = write_params(tmp_path, "smoke", robot={"urdf": "missing.urdf"})
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "run", "generate", "--params", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "URDF not found" in proc.stderr and "missing.urdf" in proc.stderr
    assert not (tmp_path / "results" / "generate").exists()


def test_a_family_is_one_registry_entry_and_reading_the_registry_imports_no_model_code(tmp_path):
    """In a fresh interpreter: validating params imports neither scikit-learn, ConfigSpace nor torch; a toy
    family added as one registry entry (a nearest-centroid classifier with one hyperparameter) is then a
    valid search family of the params, gets its search space, and builds and fits an estimator."""
    script = """
import sys
from dataclasses import replace
from pipeline.learning import families

def space():
    return [families._c("metric", ["euclidean", "manhattan"], "euclidean")]

def build(c, fit):
    from sklearn.neighbors import NearestCentroid
    return NearestCentroid(metric=c["metric"])

lda = families.FAMILIES["lda"]
families.FAMILIES["centroid"] = replace(lda, name="centroid", short="NC", space=space, build=build, autosklearn=None)
from pipeline.engine import config
heavy = [m for m in ("sklearn", "ConfigSpace", "torch") if m in sys.modules]
assert not heavy, heavy
params, _ = config.load_params(sys.argv[1], "smoke")
assert "centroid" in params.search.families
import numpy as np
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.search.spaces import configspace
cs = configspace("centroid", seed=0)
c = dict(cs.sample_configuration())
X = np.random.default_rng(0).normal(size=(60, 3)); y = (X[:, 0] > 0).astype(int)
assert build_estimator("centroid", c, 3).fit(X, y).score(X, y) > 0.8
print("ok")
"""
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["profiles"]["smoke"]["search"]["families"] = {"centroid": [1], "mlp": [0, 1]}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    proc = subprocess.run([sys.executable, "-c", script, str(path)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]


def test_a_stage_reads_only_the_params_it_declares():
    from pipeline.engine.errors import PipelineError
    from pipeline.engine.runner import DeclaredParams

    params, _ = load_params(ROOT / "params.yaml", "smoke")
    view = DeclaredParams(params, ("timing", "generate.seed"), "timing")
    assert view.timing is params.timing and view.generate.seed == params.generate.seed
    assert view.execution is params.execution  # where work runs: readable by every stage, keyed by none
    with pytest.raises(
        PipelineError,
        match=r"stage 'timing' reads params key 'generate.n_train', which its PARAMS \['timing', 'generate.seed'\] do not declare",  # noqa: E501
    ):
        view.generate.n_train  # noqa: B018 (the read itself must raise)
    with pytest.raises(PipelineError, match="reads params key 'report'"):
        view.report.alpha  # noqa: B018
