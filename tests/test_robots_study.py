"""The study across robots on two small robots: every robot's stages run from a composed params file,
the gains equal a direct computation from each robot's runs, a rerun does no work, and a model the
robots did not train is named."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml
from matplotlib.container import BarContainer

from pipeline.deployment import motion_planning
from pipeline.engine import declarations
from pipeline.engine.errors import ConfigError
from pipeline.report import robots as robots_report
from pipeline.report.prose import prose
from pipeline.studies import robots_study
from tests.conftest import TINY, write_params
from tests.figures import closed_figures, colour_pixels, png_pixels

SHARED = {**TINY, "robot": {"acm_samples": 100}}


def _direct_gain(runs: pd.DataFrame, model: str) -> float:
    """Points gained at the L > 0 of best mean validation accuracy (ties: the smaller L), from the runs alone."""
    m = runs[runs.model == model].groupby("L")[["validation_accuracy", "test_accuracy"]].mean()
    enc = m[m.index > 0]
    chosen = enc.validation_accuracy[enc.validation_accuracy == enc.validation_accuracy.max()].index.min()
    return 100 * (m.test_accuracy[chosen] - m.test_accuracy[0])


def _check_gains_figure(fig, table: pd.DataFrame) -> None:
    """The bars of plot_gains' figure against its table: one group per robot (in table order), one bar per
    model (a BarContainer labelled by it) whose height is the gain in points and whose error bar spans its
    95 % interval, a star at every significant bar (above a gain, below a loss) and nowhere else."""
    (ax,) = fig.axes
    robots, models = list(dict.fromkeys(table.robot)), list(dict.fromkeys(table.model))
    assert [t.get_text() for t in ax.get_xticklabels()] == robots
    bars = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert [c.get_label() for c in bars] == models
    stars = sorted((round(t.xy[0], 9), t.get_va()) for t in ax.texts if t.get_text() == "*")
    want_stars = []
    for container, model in zip(bars, models):
        rows = table[table.model == model].set_index("robot").loc[robots]
        heights = [bar.get_height() for bar in container.patches]
        np.testing.assert_allclose(heights, rows["gain [points]"], rtol=0, atol=1e-12)
        spans = [sorted(seg[:, 1]) for seg in container.errorbar.lines[2][0].get_segments()]
        np.testing.assert_allclose(spans, rows[["CI low [points]", "CI high [points]"]], rtol=0, atol=1e-12)
        centres = [bar.get_x() + bar.get_width() / 2 for bar in container.patches]
        assert np.all(np.abs(np.array(centres) - np.arange(len(robots))) < 0.4)  # in its robot's group
        for x, gain, significant in zip(centres, rows["gain [points]"], rows.significant):
            if significant:
                want_stars.append((round(x, 9), "bottom" if gain >= 0 else "top"))
    assert stars == sorted(want_stars)


def test_gains_figure_plots_the_table(tmp_path, monkeypatch):
    """plot_gains on a table made by hand (3 robots, 2 models, gains and losses, some significant): bars,
    stars and the PNG's size (1.6 + 1.5 in per robot by 4 in, at 110 dpi) and colours."""
    figures = closed_figures(monkeypatch)
    table = pd.DataFrame(
        {
            "robot": ["a", "a", "b", "b", "c", "c"],
            "model": ["MLP0", "LDA1"] * 3,
            "gain [points]": [1.5, -0.4, 0.2, 2.5, -1.2, 0.0],
            "CI low [points]": [0.5, -1.0, -0.3, 1.0, -2.0, -0.5],
            "CI high [points]": [2.5, 0.2, 0.7, 4.0, -0.4, 0.5],
            "significant": [True, False, False, True, True, False],
        }
    )
    robots_report.plot_gains(table, tmp_path / "gains.png")
    (fig,) = figures
    _check_gains_figure(fig, table)
    assert sum(t.get_text() == "*" for t in fig.axes[0].texts) == 3
    rgb = png_pixels(tmp_path / "gains.png", (1.6 + 1.5 * 3, 4))
    assert colour_pixels(rgb, "tab:blue") >= 500 and colour_pixels(rgb, "tab:orange") >= 500  # both models


def test_two_robots_through_train_and_the_gains_table(tmp_path, toy_urdf, chain7_urdf, monkeypatch):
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
    figures = closed_figures(monkeypatch)
    robots_study.run(study, params_file, root, n_jobs=1, log=logs.append)
    robots_report.write(study, root)
    table = pd.read_csv(root / "gains.csv")
    assert (
        list(table.robot) == ["toy", "toy", "chain7", "chain7"] and list(table.model) == ["MLP0", "LDA1"] * 2
    )
    assert (
        list(table.joints) == [2, 2, 3, 3]
        and (table.repeats == 2).all()
        and (table["training rows"] == 360).all()  # train.subsample 0.9 of the 400 training rows
    )
    for r in table.to_dict("records"):
        runs = pd.read_csv(declarations.artefact(root / r["robot"], "train", "runs"))
        assert np.isclose(r["gain [points]"], _direct_gain(runs, r["model"]), atol=1e-9), r
    built = yaml.safe_load((root / "chain7" / "params.yaml").read_text())
    assert (
        built["profiles"]["robots"]["robot"]["joints"] == ["j1", "j2", "j3"]
        and built["profiles"]["robots"]["generate"]["n_train"] == 400
    )
    text = (root / "report.md").read_text()
    assert "**Answer.** Across 2 robots and 2 models" in text and "(gains.png)" in text
    (fig,) = [f for f in figures if f.axes and f.axes[0].get_ylabel().startswith("test accuracy gain")]
    _check_gains_figure(fig, table)
    png_pixels(root / "gains.png", (1.6 + 1.5 * 2, 4))

    again: list[str] = []
    robots_study.run(study, params_file, root, n_jobs=1, log=again.append)
    # 4 stages per robot, all fresh
    assert sum("nothing to do" in line for line in again) == 2 * 4 and not any(
        "running" in line for line in again
    )

    with pytest.raises(ConfigError, match=r"models: \['XGB0'\] were not trained for toy"):
        robots_study.gains(study.model_copy(update={"models": ["MLP0", "XGB0"]}), root)


def test_planning_table_sets_the_cascades_against_coal(tmp_path):
    """planning() on two robots' planning artefacts made by hand: one row per coal or learned + coal
    validator (the FCL rows left out), the speed-up the median ratio over the queries both solved, and the
    report's sentence naming the fastest validator in front of coal; a planning robot not in `robots`
    is refused naming it."""
    ids = (
        motion_planning.COAL_STATES,
        motion_planning.ValidatorId("learned", False, "M", "cascade"),
        motion_planning.ValidatorId("fcl", batched=False),
    )
    coal, cascade, fcl = (i.key for i in ids)
    for robot, slow in (("a", 0.004), ("b", 0.010)):
        folder = tmp_path / robot / "planning"
        folder.mkdir(parents=True)
        pd.DataFrame(
            [i.columns() for i in ids],
        ).assign(
            queries=3,
            success=[1.0, 2 / 3, 1.0],
            endpoints_rejected=[0, 1, 0],
            plan_median=[slow, slow / 2, 10 * slow],
            colliding_paths=[0.0, 0.0, 0.0],
            checker_share=[0.9, 0.5, 0.99],
        ).to_csv(folder / "planning.csv", index=False)
        plans = [
            {"validator": c, "query": q, "solved": not (c == cascade and q == 2), "plan_s": t}
            for q in range(3)
            for c, t in ((coal, slow * (q + 1)), (cascade, slow * (q + 1) / 4), (fcl, slow))
        ]
        pd.DataFrame(plans).to_csv(folder / "plans.csv", index=False)
    study = robots_study.StudyConfig(robots={"a": {}, "b": {}}, models=["MLP0"], planning=["a", "b"])
    table = robots_report.planning(study, tmp_path)
    coal, cascade = "coal precise (compiled), per state", "M cascade (coal), per state"  # their labels
    assert list(table.validator) == [coal, cascade] * 2 and list(table.robot) == ["a", "a", "b", "b"]
    fronted = table[table.kind == "learned + coal"]
    assert (fronted["speed-up over coal"] == 4.0).all() and (fronted["queries both solved"] == 2).all()
    assert (table[table.kind == "coal"]["speed-up over coal"] == 1.0).all()
    text = "\n".join(prose("robots_planning", planning=robots_report._planning(table)))
    assert (
        f"a: {cascade}, 4.00x coal's median planning time over 2 queries both solved, success 67% against 100%"
        in text
    )
    (tmp_path / "robots.yaml").write_text(
        yaml.safe_dump({"robots": {"a": {}}, "models": ["MLP0"], "planning": ["z"]})
    )
    with pytest.raises(ConfigError, match=r"planning: \['z'\] not among robots \['a'\]"):
        robots_study.load_study(tmp_path / "robots.yaml")
