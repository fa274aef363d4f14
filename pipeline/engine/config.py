"""params.yaml: load, apply a profile, validate before any work.

Every key is required in params.yaml (it is the single source of truth, each value commented there);
the models below only say what is allowed. Unknown keys, wrong types and out-of-range values raise
ConfigError naming the dotted key path. A profile overrides keys of the base sections; a mapping value
(e.g. search.families) is replaced whole, not merged.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from pipeline.engine.errors import ConfigError
from pipeline.learning.families import FAMILIES
from pipeline.learning.paper_results import ARCHITECTURES

# Names from the one registry (pipeline.learning.families, which imports no model code until a space or an
# estimator is built) and the paper's Table 1.
SEARCHED_FAMILIES = tuple(name for name, f in FAMILIES.items() if f.space is not None)
NET_FAMILIES = tuple(name for name, f in FAMILIES.items() if f.encodes)  # the PyTorch networks (not searched)
TABLE_ONE_L = tuple(sorted(a["L"] for a in ARCHITECTURES.values()))  # the search L of each Table 1 MLP

FamilyName = Literal[SEARCHED_FAMILIES + NET_FAMILIES]  # a family name of the registry
Searched = Literal[SEARCHED_FAMILIES]  # families with a search space
Net = Literal[NET_FAMILIES]
DEFAULT_PROFILE = "default"
MAX_L = 30  # 2^29 pi theta is already far below float64 resolution of sin


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotParams(_Section):
    """params.yaml `robot`: the URDF and its mesh packages, the configuration joints and their
    sampling ranges (rad), and the samples of the ACM and of the idle-joint test."""

    urdf: str | None
    packages: dict[str, str]
    joints: list[str] | None
    ranges: dict[str, tuple[float, float]] | None
    acm_samples: int = Field(gt=0)
    acm_always_fraction: float = Field(gt=0, le=1)
    acm_seed: int = Field(ge=0)
    idle_samples: int = Field(ge=0)

    @field_validator("ranges")
    @classmethod
    def _low_below_high(cls, v):
        for joint, (lo, hi) in (v or {}).items():
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"range of {joint!r} needs finite low < high, got [{lo}, {hi}]")
        return v


class Split(_Section):
    """`generate.split`: the train / test / validation fractions, which must sum to 1."""

    train: float = Field(gt=0, lt=1)
    test: float = Field(gt=0, lt=1)
    validation: float = Field(ge=0, lt=1)

    @model_validator(mode="after")
    def _sums_to_one(self):
        total = self.train + self.test + self.validation
        if abs(total - 1) > 1e-9:
            raise ValueError(f"fractions must sum to 1, got {total}")
        return self


class GenerateParams(_Section):
    """`generate`: size, split, seed, chunking and draw cap of the FCL-labelled balanced dataset."""

    n_train: int = Field(gt=1)
    split: Split
    seed: int = Field(ge=0)
    chunk_size: int = Field(gt=0)
    max_draws: int = Field(gt=0)


class EncodeParams(_Section):
    """`encode`: the grid of encoding levels L (distinct, in 0..MAX_L, holding 0; kept sorted)."""

    L: list[int]

    @field_validator("L")
    @classmethod
    def _grid(cls, v):
        if not v:
            raise ValueError("must list at least L = 0")
        bad = [x for x in v if not 0 <= x <= MAX_L]
        if bad:
            raise ValueError(f"values must be in 0..{MAX_L}, got {bad}")
        if 0 not in v:
            raise ValueError("must contain 0 (the no-encoding baseline every comparison needs)")
        if len(set(v)) != len(v):
            raise ValueError(f"values repeat: {v}")
        return sorted(v)


class SearchParams(_Section):
    """`search`: the backend, the families and the L each is searched at, the trial and wall-time
    budgets, the search's row cap and its MLP trials' epoch cap and patience."""

    backend: Literal["smac", "autosklearn", "paper"]
    families: dict[Searched, list[int]]
    walltime_s: float | None = Field(gt=0)
    n_trials: int | None = Field(gt=0)
    family_trials: dict[Searched, Annotated[int, Field(gt=0)]]
    max_samples: int = Field(gt=1)
    mlp_max_epochs: int = Field(gt=0)
    mlp_patience: int = Field(gt=0)
    seed: int = Field(ge=0)

    def trials(self, family: str) -> int | None:
        """The trial budget of one family's searches."""
        return self.family_trials.get(family, self.n_trials)

    @field_validator("families")
    @classmethod
    def _non_empty(cls, v):
        if not v:
            raise ValueError("must name at least one family")
        for fam, grid in v.items():
            if not grid:
                raise ValueError(f"{fam}: list at least one L to search at")
        return v

    @model_validator(mode="after")
    def _some_budget(self):
        if self.walltime_s is None and self.n_trials is None:
            raise ValueError("set walltime_s, n_trials or both (the search needs a budget)")
        if self.mlp_patience >= self.mlp_max_epochs:
            raise ValueError(
                f"mlp_patience ({self.mlp_patience}) must be below mlp_max_epochs ({self.mlp_max_epochs}), "
                f"or early stopping can never fire"
            )
        return self


def _table_1_L(v: int) -> int:
    if v not in TABLE_ONE_L:
        raise ValueError(f"the paper's Table 1 has MLPs for L in {list(TABLE_ONE_L)} only, got {v}")
    return v


TableOneL = Annotated[int, AfterValidator(_table_1_L)]  # an L of the paper's Table 1 MLPs


class ConvergenceParams(_Section):
    """`train.convergence`: when every PyTorch MLP and network training stops, counted in epochs (passes
    over its fitted rows) so that it does not depend on how many rows it has."""

    # share of a training's rows held out to watch its loss on (not the validation split)
    holdout: float = Field(gt=0, lt=0.5)
    checks_per_epoch: int = Field(gt=0)  # held-out loss evaluations per epoch
    # epochs without a held-out improvement before the step is cut or it stops; None: none
    patience: float | None = Field(gt=0)
    # plateaus answered by a tenth of the step (from the best weights) before one stops it
    decays: int = Field(ge=0)
    max_epochs: int = Field(gt=0)  # cap

    @model_validator(mode="after")
    def _patience_below_cap(self):
        if self.patience is not None and self.patience >= self.max_epochs:
            raise ValueError(
                f"patience ({self.patience}) must be below max_epochs ({self.max_epochs}), "
                f"or early stopping can never fire"
            )
        return self


class TrainParams(_Section):
    """`train`: repeats, which models train at which L (searched incumbents, the paper's MLPs,
    classical families, PyTorch networks and their frequency modes), row caps and optimiser settings."""

    repeats: int = Field(gt=0)
    # train's model names -> fewer repeats where `repeats` of them do not fit (the report lists each)
    repeats_of: dict[str, Annotated[int, Field(ge=2)]] = {}
    # share of the training split each repeat draws (its seed's rows, the same at every L)
    subsample: float = Field(gt=0, le=1)
    # search L values of the paper's own configurations (families with one: the MLP's Table 1)
    paper_architectures: list[TableOneL]
    other_L: list[int]  # the L values the classical families (Table 4) are trained at (a part of encode.L)
    max_samples: dict[FamilyName, Annotated[int, Field(gt=1)]]
    convergence: ConvergenceParams  # when an MLP or network training stops (every one trains in PyTorch)
    # mini-batch of the scikit-learn MLP configurations; None = their own (min(200, rows))
    mlp_batch_size: int | None = Field(gt=1)
    nets: dict[Net, list[Literal["fixed", "learned"]]]  # network -> encoding-frequency modes to train it with
    net_mlp: TableOneL  # mlp_torch's architecture: the paper's Table 1 MLP of this L
    net_L: list[int]  # the L values the networks are trained at (a part of encode.L)
    net_batch_size: int = Field(gt=1)
    net_learning_rate: float = Field(gt=0)

    @field_validator("nets")
    @classmethod
    def _modes(cls, v):
        for net, modes in v.items():
            if not modes or len(set(modes)) != len(modes):
                raise ValueError(f"{net}: list each frequency mode (fixed, learned) once, got {modes}")
        return v


class SensitivityParams(_Section):
    """`sensitivity`: convergence measured. The models of the MLP and network tables retrained at L = 0 and
    their chosen L with train.convergence's patience and cap times `factor`, on train's first `repeats`
    repeats, and the rule that calls a row converged."""

    factor: float = Field(gt=1)  # patience and epoch cap multiplier of the longer training
    repeats: int = Field(ge=2)  # train's repeats 0..repeats-1 (seeds and rows paired with train's)
    # converged: |mean test-accuracy change| below this and its 95 % interval holds 0
    tolerance: float = Field(gt=0, lt=0.05)
    # train's model names; None: every model of the MLP and network tables
    models: Annotated[list[str], Field(min_length=1)] | None


class ExecutionParams(_Section):
    """`execution`: local joblib or Dask backend, worker processes (-1 = all cores) and the PyTorch device."""

    backend: Literal["local", "dask"]
    scheduler_address: str | None
    n_jobs: int
    device: Literal["auto", "cpu", "cuda"]  # where the PyTorch trainings run; auto = CUDA when torch sees it

    @field_validator("n_jobs")
    @classmethod
    def _jobs(cls, v):
        if v == 0 or v < -1:
            raise ValueError(f"must be -1 (all cores) or > 0, got {v}")
        return v


class PoolParams(_Section):
    """`export.pool`: rows and seed of the fresh labelled pool the paper-scale checkers are retrained on."""

    # balanced training rows of the pool the scaled checkers are retrained on; 0 = none
    rows: int = Field(ge=0)
    seed: int = Field(ge=0)  # seed of its samples


class ExportParams(_Section):
    """`export`: the target validation false-negative rate that picks the safe threshold, the target
    false-positive rate that picks the cascade's high threshold, the confidence of both bounds, and the
    paper-scale pool."""

    target_fnr: float = Field(ge=0, lt=1)
    # the cascade's high threshold: its bound on free ones called colliding
    cascade_fpr: float = Field(ge=0, lt=1)
    confidence: float = Field(gt=0, lt=1)
    pool: PoolParams  # the checkers at the paper's scale


class TimingParams(_Section):
    """`timing`: configurations timed per checker (and per FCL), batch size, time cap per measurement
    and the step (rad) along a joint-space segment."""

    n_configs: int = Field(gt=0)
    n_fcl: int = Field(gt=0)
    batch: int = Field(gt=1)
    max_seconds: float = Field(gt=0)
    segment_step: float = Field(gt=0)  # rad between the configurations checked along a joint-space segment

    @model_validator(mode="after")
    def _fits(self):
        if self.batch > self.n_configs or self.n_fcl > self.n_configs:
            raise ValueError(
                f"batch ({self.batch}) and n_fcl ({self.n_fcl}) must not exceed n_configs ({self.n_configs})"
            )
        return self


class ReportParams(_Section):
    """`report`: significance level of the tables' tests (after Holm's correction) and the L of the loss-curve panel."""

    alpha: float = Field(gt=0, lt=1)
    loss_L: int = Field(gt=0)  # L of the robot's loss-curve panel (PT-MLP, raw against encoded)


class SyntheticParams(_Section):
    """`synthetic`: the 2D circle field, its points, and the MLP trained on them raw against encoded."""

    n_samples: int = Field(gt=9)
    n_circles: int = Field(gt=0)
    radius: tuple[float, float]  # [smallest, largest] circle radius
    seed: int
    L: int = Field(gt=0, le=MAX_L)
    hidden: list[Annotated[int, Field(gt=0)]] = Field(min_length=1)
    activation: Literal["relu", "tanh"]
    repeats: int = Field(gt=0)
    epochs: int = Field(gt=0)
    batch_size: int = Field(gt=1)
    learning_rate: float = Field(gt=0)

    @field_validator("radius")
    @classmethod
    def _radius(cls, v):
        if not 0 < v[0] <= v[1] <= 0.5:
            raise ValueError(
                f"must be [smallest, largest] with 0 < smallest <= largest <= 0.5, got {list(v)}"
            )
        return v


class SampleSizeParams(_Section):
    """`samplesize`: training sizes (increasing, at least 3), trials, architecture, optimiser, pool
    seed and extrapolation target of the accuracy-against-rows study."""

    sizes: list[Annotated[int, Field(gt=1)]]
    trials: int = Field(gt=0)
    # the paper's Table 1 MLP of this L gives the architecture (the samplesize stage needs it in
    # train.paper_architectures)
    net_mlp: TableOneL
    batch_size: int = Field(gt=1)
    learning_rate: float = Field(gt=0)
    seed: int
    extrapolate_to: int = Field(gt=1)
    # trained models (train's names) retrained on the whole pool at L = 0 and their best encoded L; [] = none
    scale_models: list[str]
    scale_repeats: int = Field(gt=0)  # paired repeats of each (seeds 0, 1, ...; at most train.repeats)

    @field_validator("sizes")
    @classmethod
    def _increasing(cls, v):
        if len(v) < 3 or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(
                f"must be at least 3 increasing sizes (the extrapolation fits 3 parameters), got {v}"
            )
        return v


class CspaceParams(_Section):
    """`cspace`: the two joints, grid resolution and models of the configuration-space slice."""

    joints: Annotated[list[str], Field(min_length=2, max_length=2)] | None
    resolution: int = Field(ge=2)
    models: list[str] = Field(min_length=1)


class RepairParams(_Section):
    """`planning.repair`: colliding configurations moved to free ones by logit descent, against the
    rejection-sampling baseline."""

    configs: int = Field(gt=0)  # colliding test configurations to repair
    # logit units below the logit of first_threshold the descent aims for (doubled each round FCL disagrees)
    margin: float = Field(gt=0)
    step: float = Field(gt=0)  # rad per gradient step, along the normalised gradient
    max_steps: int = Field(gt=0)  # gradient steps per round before a configuration is given up
    rounds: int = Field(gt=0)  # rounds of descent with FCL confirming
    radius: float = Field(gt=0)  # the rejection baseline's first half-width (rad), doubled up to max_radius
    max_radius: float = Field(gt=0)
    samples: int = Field(gt=0)  # the baseline's draws per configuration and radius


class TrajoptParams(_Section):
    """`planning.trajopt`: the CHOMP-style path optimisation on a learned logit as collision cost."""

    queries: int = Field(gt=0)  # the first planning queries optimised
    waypoints: int = Field(gt=0)  # interior waypoints
    subdivisions: int = Field(gt=0)  # model states per segment in the collision cost
    iterations: int = Field(gt=0)  # Adam steps at most
    learning_rate: float = Field(gt=0)
    smoothness: float = Field(ge=0)  # weight of the squared segment lengths
    margin: float = Field(ge=0)  # logit units below the model's safe threshold's logit the path aims for


class PlanningParams(_Section):
    """`planning`: the RRTConnect queries, time limits, edge resolution and validator threshold of
    the checkers inside OMPL, plus the repair and trajopt subsections."""

    queries: int = Field(gt=0)
    query_radius: float = Field(gt=0)  # rad per joint between a start and its goal
    seed: int = Field(ge=0)
    time_limit: float = Field(gt=0)  # s per RRTConnect query
    simplify_limit: float = Field(gt=0)  # s cap of OMPL's path simplification
    resolution: float = Field(gt=0)  # rad between the states checked on an edge
    recheck_step: float = Field(gt=0)  # rad per joint between the states FCL re-checks on a returned path
    # probability at which the learned-first and verified validators call a state colliding
    first_threshold: float = Field(gt=0, lt=1)
    repair: RepairParams
    trajopt: TrajoptParams

    @model_validator(mode="after")
    def _fits(self):
        if self.trajopt.queries > self.queries:
            raise ValueError(
                f"trajopt.queries ({self.trajopt.queries}) must not exceed queries ({self.queries})"
            )
        if self.repair.max_radius < self.repair.radius:
            raise ValueError(
                f"repair.max_radius ({self.repair.max_radius}) must be at least repair.radius ({self.repair.radius})"
            )
        return self


class Params(_Section):
    """The whole of params.yaml with a profile applied, one model per section; checks that every
    search, train and report L lies in encode.L."""

    robot: RobotParams
    generate: GenerateParams
    encode: EncodeParams
    search: SearchParams
    train: TrainParams
    sensitivity: SensitivityParams
    export: ExportParams
    timing: TimingParams
    synthetic: SyntheticParams
    samplesize: SampleSizeParams
    cspace: CspaceParams
    planning: PlanningParams
    execution: ExecutionParams
    report: ReportParams

    @model_validator(mode="after")
    def _search_L_in_grid(self):
        for fam, grid in self.search.families.items():
            missing = sorted(set(grid) - set(self.encode.L))
            if missing:
                raise ValueError(
                    f"search.families.{fam}: L {missing} not in the train grid encode.L {self.encode.L}"
                )
        for key in ("net_L", "other_L"):
            grid = getattr(self.train, key)
            if set(grid) - set(self.encode.L) or 0 not in grid:
                raise ValueError(
                    f"train.{key}: must hold 0 and only values of encode.L {self.encode.L}, got {grid}"
                )
        if self.sensitivity.repeats > self.train.repeats:
            raise ValueError(
                f"sensitivity.repeats: at most train.repeats ({self.train.repeats}), got {self.sensitivity.repeats}"
            )
        if self.report.loss_L not in self.train.net_L:
            raise ValueError(
                f"report.loss_L: must be one of train.net_L {self.train.net_L}, got {self.report.loss_L}"
            )
        return self


def _format(exc: ValidationError, prefix: str = "") -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        loc = f"{prefix}{loc}" if loc else prefix.rstrip(".") or "params"
        kind = err["type"]
        if kind == "extra_forbidden":
            lines.append(f"{loc}: unknown key")
        elif kind == "missing":
            lines.append(f"{loc}: missing key")
        else:
            msg = err["msg"].removeprefix("Value error, ")
            lines.append(f"{loc}: {msg}, got {err['input']!r}" if "got" not in msg else f"{loc}: {msg}")
    return "\n".join(lines)


def _apply_profile(base: dict, override: Any, where: str) -> dict:
    if not isinstance(override, dict):
        raise ConfigError(f"{where}: must be a mapping of sections, got {override!r}")
    merged = copy.deepcopy(base)
    for section, values in override.items():
        if section not in base:
            raise ConfigError(f"{where}.{section}: unknown key")
        if not isinstance(base[section], dict):
            raise ConfigError(f"{section}: must be a mapping of keys, got {base[section]!r}")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}.{section}: must be a mapping of keys to override")
        for key, value in values.items():
            if key not in base[section]:
                raise ConfigError(f"{where}.{section}.{key}: unknown key")
            merged[section][key] = value
    return merged


def load_params(path: str | Path = "params.yaml", profile: str = DEFAULT_PROFILE) -> tuple[Params, dict]:
    """Validated params for `profile`, plus the resolved plain dict (what gets saved beside artefacts)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"params file not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: must be a mapping of sections")
    profiles = raw.pop("profiles", {}) or {}
    if profile != DEFAULT_PROFILE:
        if profile not in profiles:
            raise ConfigError(
                f"profiles.{profile}: no such profile; choose one of {[DEFAULT_PROFILE, *profiles]}"
            )
        raw = _apply_profile(raw, profiles[profile], f"profiles.{profile}")
    try:
        params = Params.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_format(exc)) from None
    # relative URDF and package paths are relative to the params file
    urdf = None if params.robot.urdf is None else str((path.parent / params.robot.urdf).resolve())
    packages = {name: str((path.parent / folder).resolve()) for name, folder in params.robot.packages.items()}
    params = params.model_copy(
        update={"robot": params.robot.model_copy(update={"urdf": urdf, "packages": packages})}
    )
    resolved = {"profile": profile, **params.model_dump(mode="json")}
    return params, resolved


def load_resolved(path: str | Path) -> tuple[Params, dict]:
    """Validated params from a stage folder's params.resolved.yaml (what that stage was built with),
    plus the resolved dict itself; its paths are already absolute."""
    path = Path(path)
    try:
        resolved = yaml.safe_load(path.read_text())
        params = Params.model_validate({k: v for k, v in resolved.items() if k != "profile"})
    except (OSError, yaml.YAMLError, AttributeError) as exc:
        raise ConfigError(f"{path}: not a resolved params file ({exc})") from None
    except ValidationError as exc:
        raise ConfigError(f"{path}: {_format(exc)}") from None
    return params, resolved


def params_slice(resolved: dict, keys: tuple[str, ...]) -> dict:
    """The values of dotted keys ('generate' or 'search.backend') a stage depends on."""
    out = {}
    for key in keys:
        value: Any = resolved
        for part in key.split("."):
            value = value[part]
        out[key] = value
    return out
