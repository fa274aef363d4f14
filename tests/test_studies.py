"""The paper's qualitative studies: the 2D field, the configuration-space grid, the sample-size fit and
the figures' colouring, each against an obviously correct slow reference."""

import numpy as np
import pandas as pd
import pytest

from pipeline.engine.config import load_params
from pipeline.engine.errors import ConfigError
from pipeline.engine.runner import Context
from pipeline.labelling.robot import load_robot
from pipeline.learning import selection
from pipeline.report import common
from pipeline.studies import cspace_map, sample_size, synthetic_task
from stages import cspace as cspace_stage
from stages import samplesize as samplesize_stage
from tests.conftest import write_params


def test_circle_field_is_seeded_and_labels_like_a_loop():
    a, b, c = (synthetic_task.circle_field(25, (0.02, 0.15), s) for s in (3, 3, 4))
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.radii, b.radii)
    assert not np.array_equal(a.centres, c.centres)
    assert a.radii.min() >= 0.02 and a.radii.max() <= 0.15 and ((a.centres >= 0) & (a.centres <= 1)).all()
    xy, y = synthetic_task.sample(a, 3000, 3)
    xy2, y2 = synthetic_task.sample(a, 3000, 3)
    assert np.array_equal(xy, xy2) and np.array_equal(y, y2)
    slow = [
        any((px - cx) ** 2 + (py - cy) ** 2 <= r * r for (cx, cy), r in zip(a.centres, a.radii))
        for px, py in xy
    ]
    assert np.array_equal(y, np.array(slow)) and 0.2 < y.mean() < 0.8  # some of both classes


def test_split_partitions_and_grid_is_row_major_in_y():
    parts = synthetic_task.split(1000, (0.7, 0.2, 0.1))
    idx = np.concatenate([np.arange(1000)[s] for s in parts.values()])
    assert [s.stop - s.start for s in parts.values()] == [700, 200, 100] and np.array_equal(
        idx, np.arange(1000)
    )
    g = synthetic_task.grid(4)
    assert (
        g.shape == (16, 2)
        and np.allclose(g[:4, 1], 0.125)
        and np.allclose(g[:4, 0], [0.125, 0.375, 0.625, 0.875])
    )
    assert synthetic_task.network([32, 32], "relu") == "relu32x32"


def test_cspace_grid_moves_two_joints_over_their_ranges(chain7_urdf):
    bot = load_robot(chain7_urdf)
    axes = cspace_map.map_joints(bot, None)
    assert axes == (1, 2)
    q, xs, ys = cspace_map.grid(bot, axes, 5)
    assert q.shape == (25, bot.dof) and np.allclose(xs, np.linspace(bot.lower[1], bot.upper[1], 5))
    others = [k for k in range(bot.dof) if k not in axes]
    assert np.allclose(q[:, others], bot.default_configuration()[others])
    for row, value in enumerate(ys):  # image rows: y fixed along a row, x sweeping
        assert np.allclose(q[row * 5 : (row + 1) * 5, 2], value) and np.allclose(
            q[row * 5 : (row + 1) * 5, 1], xs
        )
    names = list(bot.joint_names)
    assert cspace_map.map_joints(bot, [names[3], names[0]]) == (3, 0)
    with pytest.raises(ConfigError, match="cspace.joints.*nope"):
        cspace_map.map_joints(bot, ["nope", names[0]])
    with pytest.raises(ConfigError, match="cspace.joints"):
        cspace_map.map_joints(bot, [names[0], names[0]])


def test_power_law_fit_recovers_known_curve():
    n = np.array([1e3, 2e3, 5e3, 1e4, 2e4, 5e4, 1e5])
    acc = sample_size.power_law(n, 0.97, 0.8, 0.45)
    f = sample_size.fit_power_law(n, acc)
    assert f is not None and abs(f["a"] - 0.97) < 1e-4 and abs(f["c"] - 0.45) < 1e-3 and f["rmse"] < 1e-6


def test_outcome_colours_follow_the_paper():
    truth = np.array([True, False, False, True])
    pred = np.array([True, False, True, False])
    assert common.outcome(truth, pred).tolist() == [0, 1, 2, 3]
    assert [c for _, c in common.OUTCOMES] == ["tab:blue", "tab:green", "tab:orange", "tab:red"]


def _ctx_with_knn1_runs(tmp_path, Ls=(0, 1), **sections) -> Context:
    """A stage context whose train stage trained only KNN1 (at L 0 and 1 unless told)."""
    params, resolved = load_params(write_params(tmp_path, "smoke", **sections))
    (tmp_path / "train").mkdir()
    rows = [
        {
            "model": "KNN1",
            "family": "k_nearest_neighbors",
            "architecture": "searched",
            "frequencies": "fixed",
            "search_L": 1,
            "L": L,
            "repeat": r,
            "validation_accuracy": 0.9,
            "test_accuracy": 0.9,
            "false_negative_rate": 0.1,
            "false_positive_rate": 0.1,
            "train_accuracy": 0.9,
            "fit_seconds": 1.0,
            "predict_us_per_sample": 1.0,
        }
        for L in Ls
        for r in (0, 1)
    ]

    pd.DataFrame(rows).to_csv(tmp_path / "train" / "runs.csv", index=False)
    # what train writes beside it
    selection.select(pd.DataFrame(rows)).to_csv(tmp_path / "train" / "selection.csv", index=False)
    return Context(
        params=params,
        resolved=resolved,
        out=tmp_path / "out",
        inputs={"train": tmp_path / "train"},
        work=tmp_path / "work",
        n_jobs=1,
    )


def test_cspace_and_samplesize_name_an_untrained_model_before_any_work(tmp_path):
    ctx = _ctx_with_knn1_runs(tmp_path, cspace={"models": ["KNN1", "KNN9"]})
    with pytest.raises(
        ConfigError, match=r"cspace.models: \['KNN9'\] were not trained; choose from \['KNN1'\]"
    ):
        cspace_stage.run(ctx)
    with pytest.raises(
        ConfigError,
        match=r"samplesize.net_mlp: .* MLP3 \(paper\), which was not trained; add 3 to train.paper_architectures \[3\]",
    ):
        samplesize_stage.run(ctx)
    assert not (tmp_path / "out").exists()


def test_cspace_needs_an_encoded_model(tmp_path):
    ctx = _ctx_with_knn1_runs(tmp_path, Ls=(0,), cspace={"models": ["KNN1"]})
    with pytest.raises(
        ConfigError,
        match=r"cspace.models: \['KNN1'\] were trained at L = 0 only, so they have no encoded map",
    ):
        cspace_stage.run(ctx)
    assert not (tmp_path / "out").exists()
