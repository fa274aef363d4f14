"""The study across robots on two small robots: every robot's stages run from a composed params file,
the gains equal a direct computation from each robot's runs, a rerun does no work, and a model the
robots did not train is named."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline import robots_study, runner
from pipeline.errors import ConfigError
from tests.conftest import write_params

SHARED = {
    "generate": {"n_train": 400, "chunk_size": 300},
    "encode": {"L": [0, 1, 2]},
    "search": {"backend": "paper", "families": {"mlp": [0], "lda": [1]}, "max_samples": 300},
    "train": {
        "repeats": 2,
        "convergence": {"holdout": 0.1, "eval_every": 10, "patience": 30, "max_updates": 100},
        "max_samples": {},
        "paper_architectures": [],
        "other_L": [0, 1],
        "nets": {},
    },
    "robot": {"acm_samples": 100},
}


def _direct_gain(runs: pd.DataFrame, model: str) -> float:
    """Points gained at the L > 0 of best mean validation accuracy (ties: the smaller L), from the runs alone."""
    m = runs[runs.model == model].groupby("L")[["validation_accuracy", "test_accuracy"]].mean()
    enc = m[m.index > 0]
    chosen = enc.validation_accuracy[enc.validation_accuracy == enc.validation_accuracy.max()].index.min()
    return 100 * (m.test_accuracy[chosen] - m.test_accuracy[0])


def test_two_robots_through_train_and_the_gains_table(tmp_path, toy_urdf, chain7_urdf):
    params_file = write_params(tmp_path, "smoke")
    study = robots_study.StudyConfig(
        robots={
            "toy": {"urdf": str(toy_urdf)},
            "chain7": {"urdf": str(chain7_urdf), "joints": ["j1", "j2", "j3"]},
        },
        params=SHARED,
        models=["MLP0", "LDA1"],
    )
    root = tmp_path / "robots"
    logs: list[str] = []
    robots_study.run(study, params_file, root, n_jobs=1, log=logs.append)
    table = pd.read_csv(root / "gains.csv")
    assert (
        list(table.robot) == ["toy", "toy", "chain7", "chain7"] and list(table.model) == ["MLP0", "LDA1"] * 2
    )
    assert (
        list(table.joints) == [2, 2, 3, 3]
        and (table.repeats == 2).all()
        and (table["training rows"] == 400).all()
    )
    for r in table.to_dict("records"):
        runs = pd.read_csv(runner.artefact(root / r["robot"], "train", "runs"))
        assert np.isclose(r["gain [points]"], _direct_gain(runs, r["model"]), atol=1e-9), r
    built = yaml.safe_load((root / "chain7" / "params.yaml").read_text())
    assert (
        built["profiles"]["robots"]["robot"]["joints"] == ["j1", "j2", "j3"]
        and built["profiles"]["robots"]["generate"]["n_train"] == 400
    )
    text = (root / "report.md").read_text()
    assert (
        "**Answer.** Across 2 robots and 2 models" in text
        and "(gains.png)" in text
        and (root / "gains.png").stat().st_size > 0
    )

    again: list[str] = []
    robots_study.run(study, params_file, root, n_jobs=1, log=again.append)
    assert sum("nothing to do" in line for line in again) == 2 * 4 and not any(
        "running" in line for line in again
    )  # 4 stages per robot, all fresh

    with pytest.raises(ConfigError, match=r"models: \['XGB0'\] were not trained for toy"):
        robots_study.gains(study.model_copy(update={"models": ["MLP0", "XGB0"]}), root)
