"""The study across robots (beyond the paper): does positional encoding's gain hold beyond one robot?

`robots.yaml` names the robots (each a `robot` section override: a URDF path, or package://NAME/... found
through `robot.packages`, ROS_PACKAGE_PATH, the ament index or an installed Python package) and the
params every robot shares (overrides of params.yaml's default profile: rows, L grid, search, models).
Each robot runs the pipeline's own stages up to train in results/robots/<robot>/, cached and resumable
like any profile, from a params file composed there (params.yaml + the overrides, saved beside its
artefacts). The comparison per robot and model is statistics.compare's: L = 0 against the L chosen on
validation, the paired t-test over the repeats, accuracies on test; Holm's correction runs over the whole
study's table (every robot-model test is one family). pipeline.report.robots writes results/robots/:
gains.csv, gains.png, planning.csv and report.md.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pandas as pd
import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from pipeline.engine import declarations, records, runner
from pipeline.engine.atomic import write_text
from pipeline.engine.config import load_params
from pipeline.engine.errors import ConfigError
from pipeline.labelling import urdf_files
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
    """Every robot's stages up to train (cached: a rerun redoes only what changed); pipeline.report.robots
    writes the study's outputs from them."""
    for name in study.robots:
        params, resolved = robot_params(study, name, params_file, root)
        log(f"== robot {name}")
        stages = STAGES + (PLANNING if name in study.planning else [])
        runner.run(root / name, params, resolved, stages, n_jobs, log)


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
