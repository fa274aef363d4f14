"""The study across robots (beyond the paper): does positional encoding's gain hold beyond one robot?

`robots.yaml` names the robots (each a `robot` section override: a URDF path, or package://NAME/... found
through `robot.packages`, ROS_PACKAGE_PATH, the ament index or an installed Python package) and the
params every robot shares (overrides of params.yaml's default profile: rows, L grid, search, models).
Each robot runs the pipeline's own stages up to train in results/robots/<robot>/, cached and resumable
like any profile, from a params file composed there (params.yaml + the overrides, saved beside its
artefacts). The comparison per robot and model is statistics.compare's: L = 0 against the L chosen on
validation, the paired t-test over the repeats, accuracies on test; Holm's correction runs over the whole
study's table (every robot-model test is one family). The study writes results/robots/:
gains.csv, gains.png and report.md.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402
from pydantic import BaseModel, ConfigDict, ValidationError  # noqa: E402

from pipeline.engine import declarations, records, runner  # noqa: E402
from pipeline.engine.atomic import write_text  # noqa: E402
from pipeline.engine.config import load_params  # noqa: E402
from pipeline.engine.errors import ConfigError  # noqa: E402
from pipeline.labelling import urdf_files
from pipeline.report.prose import prose
from pipeline.studies import statistics

STAGES = ["train"]  # and what it needs: generate, encode, search
PLANNING = ["planning"]  # on the robots robots.yaml names under `planning` (and what it needs: export)


class StudyConfig(BaseModel):
    """robots.yaml: which robots, what they share, which models to compare."""

    model_config = ConfigDict(extra="forbid")
    # robot name -> its `robot` section overrides (urdf null: the bundled mobile UR5e)
    robots: dict[str, dict]
    params: dict = {}  # overrides of params.yaml's default profile shared by every robot
    models: list[str]  # the models compared, by train's names (e.g. 'XGB0', 'MLP3 (paper)', 'NeRF_MLP')
    planning: list[str] = []  # robots that also run the planning stage (coal against the learned cascades)
    # significance level of the paired t-tests, after Holm's correction over the study's table
    alpha: float = 0.05


def load_study(path: Path) -> StudyConfig:
    """robots.yaml at `path`, validated; an unreadable file or invalid field raises ConfigError naming it."""
    try:
        study = StudyConfig.model_validate(yaml.safe_load(path.read_text()))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except ValidationError as exc:
        raise ConfigError(
            f"{path}: " + "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        ) from None
    unknown = [r for r in study.planning if r not in study.robots]
    if unknown:
        raise ConfigError(f"{path}: planning: {unknown} not among robots {list(study.robots)}")
    return study


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def urdf_of(robot: dict) -> str | None:
    """The robot's URDF as a path: package://NAME/rest through the package lookup the meshes use."""
    urdf = robot.get("urdf")
    if urdf is None or not str(urdf).startswith("package://"):
        return urdf
    name, _, rest = str(urdf).removeprefix("package://").partition("/")
    return str(
        urdf_files.package_dir(name, urdf_files.package_map(robot.get("packages")), f"robots.yaml's {urdf}")
        / rest
    )


def robot_params(study: StudyConfig, name: str, params_file: Path, root: Path):
    """(Params, resolved) of one robot: params.yaml with the study's and the robot's overrides as a
    profile 'robots', written to <root>/<name>/params.yaml (what the robot's results were built from)."""
    raw = yaml.safe_load(params_file.read_text())
    robot = dict(study.robots[name])
    robot["urdf"] = urdf_of(robot)
    if robot["urdf"] is not None:
        robot["urdf"] = str((params_file.parent / robot["urdf"]).resolve())
    raw["profiles"] = {"robots": _merge(study.params, {"robot": robot})}
    folder = root / name
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / "params.yaml", yaml.safe_dump(raw, sort_keys=False))
    return load_params(folder / "params.yaml", "robots")


def run(study: StudyConfig, params_file: Path, root: Path, n_jobs: int | None = None, log=print) -> None:
    """Every robot's stages up to train (cached: a rerun redoes only what changed), then the study's outputs."""
    for name in study.robots:
        params, resolved = robot_params(study, name, params_file, root)
        log(f"== robot {name}")
        stages = STAGES + (PLANNING if name in study.planning else [])
        runner.run(root / name, params, resolved, stages, n_jobs, log)
    write_outputs(gains(study, root), planning(study, root), study, root)


def planning(study: StudyConfig, root: Path) -> pd.DataFrame:
    """One row per planning robot and validator (coal alone and the learned ones in front of it): success,
    median planning time, its ratio to coal's over the queries both solved, colliding paths after the
    fine re-check, the checker's share of planning time and a cascade's share of states passed to coal;
    from each robot's planning stage."""
    from pipeline.deployment import motion_planning, plan_summaries
    from pipeline.report import names

    coal_key = motion_planning.COAL_STATES.key
    rows = []
    for name in study.planning:
        summary = pd.read_csv(declarations.artefact(root / name, "planning", "planning"))
        plans = pd.read_csv(declarations.artefact(root / name, "planning", "plans"))
        solved = int(plans[plans.validator == coal_key].solved.astype(bool).sum())
        # side by side: coal alone, and the lightest MLP in front of coal
        planned = (summary.validator == coal_key) | (
            (summary.checker == "learned") & (summary.role != "alone")
        )
        for r in summary[planned].itertuples():
            ratio, both = (
                (1.0, solved)
                if r.validator == coal_key
                else plan_summaries.speedup(plans, r.validator, coal_key)
            )
            rows.append(
                {
                    "robot": name,
                    "validator": names.validator(r),
                    "kind": names.group(r),
                    "queries": r.queries,
                    "success": r.success,
                    "endpoints rejected": r.endpoints_rejected,
                    "plan median [ms]": 1000 * r.plan_median,
                    "speed-up over coal": ratio,
                    "queries both solved": both,
                    "colliding paths": r.colliding_paths,
                    "checker share": r.checker_share,
                    "states passed to coal": getattr(r, "states_passed_to_coal", np.nan),
                }
            )
    return pd.DataFrame(rows)


def gains(study: StudyConfig, root: Path) -> pd.DataFrame:
    """One row per robot and model: accuracy at L = 0 and at the L chosen on validation, the gain in
    points with its 95 % paired interval, the paired t-test's p and Holm's over the whole table; with the
    robot's joints, raw collision rate, precise-model triangles and the minutes
    its stages took."""
    rows = []
    for name in study.robots:
        runs = pd.read_csv(declarations.artefact(root / name, "train", "runs"))
        manifest = json.loads(declarations.artefact(root / name, "generate", "manifest").read_text())
        missing = [m for m in study.models if m not in set(runs.model)]
        if missing:
            raise ConfigError(
                f"robots.yaml models: {missing} were not trained for {name}; trained: {sorted(set(runs.model))}"
            )
        cmp = statistics.compare(runs[runs.model.isin(study.models)], study.alpha).set_index("model")
        for model in study.models:
            r = cmp.loc[model]
            rows.append(
                {
                    "robot": name,
                    "joints": len(manifest["joints"]),
                    "raw collision rate": manifest["raw_collision_rate"]["precise"],
                    "triangles": manifest["triangles"]["precise"],
                    "training rows": int(runs[runs.model == model].n_train_rows.iloc[0]),
                    "compute [min]": sum(records.read_stage(root / name, s)["seconds"] for s in STAGES) / 60,
                    "model": model,
                    "accuracy L = 0": r.acc_L0,
                    "L (validation)": r.chosen_L,
                    "accuracy at L": r.acc_chosen,
                    "gain [points]": r.gain_points,
                    "CI low [points]": r.ci_low_points,
                    "CI high [points]": r.ci_high_points,
                    "p (paired t)": r.p_value,
                    "repeats": r.repeats,
                }
            )
    table = pd.DataFrame(rows)
    p_holm = statistics.holm(table["p (paired t)"].to_numpy())
    return table.assign(**{"p (Holm)": p_holm, "significant": p_holm < study.alpha})


def answer(table: pd.DataFrame, alpha: float) -> dict:
    """The study's answer (templates/robots.md's "Answer."): per robot-model pair significantly up or down
    after Holm, and the robots where the gain holds for at least one model."""
    significant = table.significant.astype(bool)
    return {
        "models": table.model.nunique(),
        "tests": len(table),
        "alpha": alpha,
        "up": int((significant & (table["gain [points]"] > 0)).sum()),
        "down": int((significant & (table["gain [points]"] < 0)).sum()),
        "held": [
            r
            for r, g in table.groupby("robot", sort=False)
            if (g.significant.astype(bool) & (g["gain [points]"] > 0)).any()
        ],
    }


def plot_gains(table: pd.DataFrame, path: Path) -> None:
    """Gain in points per robot (groups) and model (bars) with its 95 % interval; a star above a significant one."""
    models = list(dict.fromkeys(table.model))
    robots = list(dict.fromkeys(table.robot))
    width = 0.8 / len(models)
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(robots), 4))
    for i, model in enumerate(models):
        g = table[table.model == model].set_index("robot").loc[robots]
        x = np.arange(len(robots)) + (i - (len(models) - 1) / 2) * width
        err = np.abs(g[["CI low [points]", "CI high [points]"]].to_numpy().T - g["gain [points]"].to_numpy())
        ax.bar(x, g["gain [points]"], width, yerr=err, capsize=2, label=model)
        for xi, (gain, sig) in zip(x, zip(g["gain [points]"], g.significant)):
            if sig:
                ax.annotate("*", (xi, gain), ha="center", va="bottom" if gain >= 0 else "top", fontsize=12)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(np.arange(len(robots)), robots)
    ax.set_ylabel("test accuracy gain at chosen L [points]")
    ax.set_title("Positional encoding's gain per robot (95 % paired CI; * significant after Holm)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(table: pd.DataFrame, plans: pd.DataFrame, study: StudyConfig, root: Path) -> None:
    """gains() `table` written to <root>/gains.csv, its plot to gains.png, planning() `plans` to
    planning.csv, and report.md: the answer sentence, each robot's facts, the table (p starred where
    significant) and the planning table."""
    table.to_csv(root / "gains.csv", index=False)
    plans.to_csv(root / "planning.csv", index=False)
    plot_gains(table, root / "gains.png")
    shown = table.assign(
        **{
            "gain 95% CI [points]": [
                "n/a" if np.isnan(lo) else f"[{lo:+.2f}, {hi:+.2f}]"
                for lo, hi in zip(table["CI low [points]"], table["CI high [points]"])
            ],
            "p (paired t)": table["p (paired t)"].map(lambda p: "n/a" if np.isnan(p) else f"{p:.2g}"),
            "p (Holm)": [
                "n/a" if np.isnan(q) else f"{q:.2g}" + (" *" if sig else "")
                for q, sig in zip(table["p (Holm)"], table.significant)
            ],
        }
    ).drop(columns=["significant", "compute [min]", "CI low [points]", "CI high [points]"])
    robots = [
        {
            "name": r,
            "joints": g.joints.iloc[0],
            "rate": g["raw collision rate"].iloc[0],
            "triangles": g.triangles.iloc[0],
            "minutes": g["compute [min]"].iloc[0],
        }
        for r, g in table.groupby("robot", sort=False)
    ]
    values = {
        **answer(table, study.alpha),
        "robots": robots,
        "table": shown[["robot", "model", *shown.columns.drop(["robot", "model"])]]
        .round(4)
        .to_markdown(index=False),
        "planning": _planning(plans),
    }
    write_text(root / "report.md", "\n".join(prose("robots", **values)))


def _planning(plans: pd.DataFrame) -> dict | None:
    """What the report's planning section says (None: no robot planned): per robot the fastest validator
    in front of coal against coal alone, those at least EDGE_SPEEDUP_TARGET x coal's speed at coal's
    success, and the table."""
    if plans.empty:
        return None
    from pipeline.report.names import GROUPS
    from pipeline.report.planning import EDGE_SPEEDUP_TARGET

    coal_kind = GROUPS["coal"]
    best = []
    for robot, g in plans.groupby("robot", sort=False):
        fronted = g[g.kind != coal_kind].sort_values("speed-up over coal", ascending=False)
        if len(fronted) and (g.kind == coal_kind).any():
            r, coal = fronted.iloc[0], g[g.kind == coal_kind].iloc[0]
            best.append(
                {
                    "robot": robot,
                    "validator": r.validator,
                    "speedup": r["speed-up over coal"],
                    "both": int(r["queries both solved"]),
                    "success": r.success,
                    "coal_success": coal.success,
                    "colliding": r["colliding paths"],
                    "coal_colliding": coal["colliding paths"],
                }
            )
    coal_success = plans.robot.map(plans[plans.kind == coal_kind].set_index("robot").success)
    reached = plans[
        (plans.kind != coal_kind)
        & (plans["speed-up over coal"] >= EDGE_SPEEDUP_TARGET)
        & (plans.success >= 1.0 * coal_success)
    ]
    return {
        "best": best,
        "reached": [{"validator": r.validator, "robot": r.robot} for r in reached.itertuples()],
        "target": EDGE_SPEEDUP_TARGET,
        "table": plans.round(3).to_markdown(index=False),
    }
