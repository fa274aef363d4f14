"""The smoke profile end to end through the CLI, as `make reproduce PROFILE=smoke` runs it, built once for
this module; then checks that could tell a working study from a broken one, each against an oracle the
test computes itself (baselines it fits, thresholds it recomputes, FCL it calls); then a second run from
scratch on a separate-process Dask cluster: the same results.

Both runs train on the CPU (execution.device: cpu), so frame equality does not rest on CUDA kernels, and
their searches end on trial budgets only (search.walltime_s: null), so a loaded machine cannot end one
early."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from html import unescape
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from sklearn.linear_model import LogisticRegression

from pipeline.deployment import compiled, plan_summaries, planner_bench, repairs, thresholds
from pipeline.deployment.checker import LearnedChecker
from pipeline.engine import declarations, records, runner
from pipeline.engine.config import load_params
from pipeline.engine.kernels import pinned_environment
from pipeline.labelling import dataset
from pipeline.labelling.robot import load_robot
from pipeline.learning.names import slug
from pipeline.learning.splits import Splits, load_splits
from pipeline.report import summary
from tests.conftest import ROOT, dask_processes, run_to_end, search_incumbents, train_scores
from tests.figures import closed_figures, unnamed_series

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_smoke")

# The end-to-end floors (2,000 training rows, engines capped at 40 epochs). A model that learned nothing,
# or was scored on shuffled labels, sits at the majority class (0.5, balanced): every (model, L) must beat
# it by MAJORITY_MARGIN on the test split. A logistic regression on the raw angles, fitted here on the same
# rows, reaches ~0.74: every model at the L it is used at must come within LINEAR_SLACK of it (LDA is a
# linear rule too; the scikit-learn MLPs barely pass it at this budget), and the best must beat it by
# BEST_MARGIN (the networks reach ~0.84).
MAJORITY_MARGIN = 0.15
LINEAR_SLACK = 0.02
BEST_MARGIN = 0.05


@dataclass(frozen=True)
class Built:
    """The smoke profile built once: the folder, its params file and the results root."""

    folder: Path
    params: Path
    root: Path

    def cmd(self, params: Path | None = None) -> list[str]:
        return [
            sys.executable,
            "-m",
            "pipeline",
            "run",
            "--profile",
            "smoke",
            "--params",
            str(params or self.params),
        ]


def smoke_params(folder: Path, nets: dict | None = None, **execution) -> Path:
    """The repository's params.yaml with the smoke profile pinned to the CPU and to trial budgets (and
    `nets` as its train.nets, where given)."""
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["execution"] |= {"device": "cpu", **execution}
    raw["profiles"]["smoke"]["search"]["walltime_s"] = None
    if nets is not None:
        raw["profiles"]["smoke"]["train"]["nets"] = nets
    path = folder / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def env(folder: Path) -> dict:
    """The subprocess environment: this module's own file-hash memo (the autouse fixture is per test), and
    no ROS or ament package path, which are searched before installed packages for the bundled meshes."""
    clean = {k: v for k, v in os.environ.items() if k not in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH")}
    return clean | {"PE_SELFCOLLISION_HASH_STATE": str(folder / "file-hashes.json")}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Built:
    folder = tmp_path_factory.mktemp("smoke")
    b = Built(folder, smoke_params(folder), folder / "results" / "smoke")
    first = run_to_end(b.cmd(), 900, cwd=ROOT, env=env(folder))
    assert first.returncode == 0, first.stderr[-3000:]
    return b


@pytest.fixture(scope="module")
def splits(built) -> Splits:
    return load_splits(declarations.artefact(built.root, "generate", "dataset"))


@pytest.fixture(scope="module")
def fcl(built):
    return dataset.labels_checker(
        declarations.artefact(built.root, "generate", "manifest"), load_robot(None), "precise"
    )


def exported_models(root: Path) -> list[str]:
    exports = pd.read_csv(declarations.artefact(root, "export", "exports"))
    return list(exports.model[exports.skipped.isna()])


@pytest.mark.slow
def test_smoke_profile_end_to_end(built, fcl):
    root, params_file = built.root, built.params
    for stage in declarations.STAGE_ORDER:
        assert json.loads((root / stage / "stage.json").read_text())["stage"] == stage
        assert (root / stage / "params.resolved.yaml").exists()
    df = pd.read_parquet(declarations.artefact(root, "generate", "dataset"))
    assert len(df[df.split == "train"]) == 2000 and df.collision.mean() == 0.5
    manifest = json.loads(declarations.artefact(root, "generate", "manifest").read_text())
    assert manifest["label_geometry"] == "precise"
    encoding = json.loads(declarations.artefact(root, "encode", "encoding").read_text())
    assert [encoding["grid"][str(L)]["width"] for L in (0, 1, 3)] == [6, 18, 42]
    incumbents = json.loads(declarations.artefact(root, "search", "incumbents").read_text())
    assert {i["ended_by"] for i in incumbents} == {"trials"}  # walltime_s: null, so never the clock
    assert all(i["n_trials"] == 3 for i in incumbents)
    runs = pd.read_csv(declarations.artefact(root, "train", "runs"))
    # (2 searched MLPs + MLP3 (paper)) x 3 L x 2 repeats + 3 classical x other_L [0, 1] x 2 + 5 PyTorch
    # networks x net_L [0, 1] x 2
    assert len(runs) == 3 * 3 * 2 + 3 * 2 * 2 + 5 * 2 * 2
    nets = {"NeRF", "NeRF_MLP", "NeRF_MLP+BN", "PT-MLP3", "PT-MLP3 (learned freq.)"}
    assert nets <= set(runs.model) and set(runs[runs.model.isin(nets)].L) == {0, 1}
    assert set(runs.architecture) == {"searched", "paper"}
    # every MLP and network stopped by the engine: two plateaus of 8 epochs (one step cut) or the cap (40 epochs)
    engine = runs[runs.n_updates.notna()]
    assert set(engine.family) == {"mlp", "nerf", "nerf_mlp", "nerf_mlp_bn", "mlp_torch"}
    assert engine.n_iter.between(16, 40).all()
    capped = engine.capped.astype(bool)
    assert (engine.n_iter[capped] == 40).all()
    assert (engine.n_iter[~capped] >= engine.best_epoch[~capped] + 8).all()
    curves = json.loads(declarations.artefact(root, "train", "curves").read_text())
    run = runs[(runs.model == "PT-MLP3 (learned freq.)") & (runs.L == 1) & (runs.repeat == 1)].iloc[0]
    assert len(curves["PT-MLP3-learned-freq-L1-r1"]["loss"]) == run.n_iter
    assert np.shape(curves["PT-MLP3-learned-freq-L1-r1"]["frequencies"]) == (1, 6)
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
        "Which checker",
        "2D synthetic study",
        "Training-set size",
        "Loss curves",
        "Configuration-space maps",
        "two collision models",
        "Motion planning with the checkers",
    ):
        assert heading in text
    assert "(paper)" in text and "timed on" in text
    # a resumed stage's seconds are its last run's: the header sums the fits themselves, stage by stage
    fits = {
        s: pd.concat([pd.read_csv(declarations.artefact(root, s, name)) for name in names])
        for s, names in {"train": ["runs"], "sensitivity": ["runs"], "samplesize": ["runs", "scale"]}.items()
    }
    costs = ", ".join(
        f"{s}'s {len(f):,} fits {f.fit_seconds.sum() / 60:.0f} core-minutes" for s, f in fits.items()
    )
    assert f"the fits' own times, every run of a resumed stage counted: {costs}" in text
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
        "planning.png",
    ):
        assert (root / "report" / figure).exists() and f"report/{figure}" in text
    # the studies: 2 inputs x 2 repeats; 3 sizes x 2 L x 2 trials; 3 models raw and encoded on the grid
    syn = pd.read_csv(declarations.artefact(root, "synthetic", "runs"))
    assert len(syn) == 4 and set(syn.input) == {"raw", "encoded"}
    size = pd.read_csv(declarations.artefact(root, "samplesize", "runs"))
    assert len(size) == 12 and sorted(size.n_train.unique()) == [200, 500, 1000] and len(size.L.unique()) == 2
    maps = pd.read_csv(declarations.artefact(root, "cspace", "cspace"))
    assert len(maps) == 6 and (maps.groupby("model").variant.nunique() == 2).all()
    # the grid's labels are FCL's, configuration by configuration, on the configurations the grid names
    from pipeline.studies import cspace_map

    params, _ = load_params(params_file, "smoke")
    bot = load_robot(None)
    q, xs, _ = cspace_map.grid(bot, cspace_map.map_joints(bot, None), params.cspace.resolution)
    with np.load(declarations.artefact(root, "cspace", "maps")) as z:
        assert np.array_equal(z["x"], xs)
        assert np.array_equal(
            z["truth"], np.array([fcl.check(q[i : i + 1], n_jobs=1)[0] for i in range(len(q))])
        )
    geometry = pd.read_csv(declarations.artefact(root, "geometry", "geometry"))
    assert (geometry.groupby("geometry").triangles.sum() > 0).all()
    # planning: 9 checkers x the same 4 queries of FCL-free endpoints; every repair FCL calls free is free
    plans = pd.read_csv(declarations.artefact(root, "planning", "plans"))
    assert len(plans) == 9 * 4 and (plans.groupby("checker").query.nunique() == 4).all()
    with np.load(declarations.artefact(root, "planning", "queries")) as z:
        q = np.concatenate([z["start"], z["goal"]])
        assert not fcl.check(q, n_jobs=1).any() and (q >= bot.lower).all() and (q <= bot.upper).all()
    repair = pd.read_csv(declarations.artefact(root, "planning", "repair"))
    assert repairs.REJECTION in set(repair.method) and repairs.DESCENT in set(repair.method)
    assert (repair.groupby(["method", "model"], dropna=False).size() == 8).all()
    with np.load(declarations.artefact(root, "planning", "repaired")) as z:
        assert fcl.check(z["colliding"], n_jobs=1).all()
        for (method, model), g in repair.fillna({"model": ""}).groupby(["method", "model"]):
            ok = g.sort_values("config").success.to_numpy()
            assert not ok.any() or not fcl.check(z[repairs.key(method, model)][ok], n_jobs=1).any()
    # the README's OMPL snippet runs as written against an exported checker
    readme = (ROOT / "README.md").read_text()
    snippet = readme[readme.index("### Planning with an exported checker") :].split("```python\n", 1)[1]
    scope: dict = {}
    code = snippet.split("```", 1)[0].replace("results/export/MLP3.onnx", str(root / "export" / "MLP1.onnx"))
    exec(code.replace("ss.solve(2.0)", "ss.solve(30.0)"), scope)  # a loaded machine may need more than 2 s
    # every vertex confirmed free by FCL
    assert "path" in scope and not fcl.check(scope["path"], n_jobs=1).any()


@pytest.mark.slow
def test_every_model_beats_baselines_the_test_fits(built, splits):
    """A model that learned nothing, or was scored on shuffled labels, sits at the majority class; one that
    learned only a linear rule sits at the logistic regression fitted here on the same training rows."""
    y_test = splits.y["test"].astype(bool)
    majority = max(y_test.mean(), 1 - y_test.mean())
    linear = LogisticRegression(max_iter=1000).fit(splits.theta["train"], splits.y["train"])
    linear_acc = float((linear.predict(splits.theta["test"]) == y_test).mean())
    runs = pd.read_csv(declarations.artefact(built.root, "train", "runs"))
    chosen = pd.read_csv(declarations.artefact(built.root, "train", "selection")).set_index("model")
    used = runs[runs.L == runs.model.map(chosen.operating_L)].groupby("model").test_accuracy.mean()
    weak = used[used < linear_acc - LINEAR_SLACK]
    assert weak.empty, (
        f"below logistic regression ({linear_acc:.4f}) - {LINEAR_SLACK}: {weak.round(4).to_dict()}"
    )
    assert used.max() >= linear_acc + BEST_MARGIN, (used.idxmax(), used.max(), linear_acc)
    floor = runs.groupby(["model", "L"]).test_accuracy.mean()
    low = floor[floor < majority + MAJORITY_MARGIN]
    assert low.empty, (
        f"within {MAJORITY_MARGIN} of the majority class ({majority:.3f}): {low.round(4).to_dict()}"
    )


@pytest.mark.slow
def test_exports_score_what_the_tables_say(built, splits):
    """Each exported ONNX model, run here on the raw test angles, has the test accuracy train's runs give
    the same model (repeat 0 at its operating L) and the export table's, under the one rule (collision iff
    p >= 0.5: a tie collides, where scikit-learn's predict would call an even KNN's split vote free)."""
    runs = pd.read_csv(declarations.artefact(built.root, "train", "runs")).set_index(["model", "L", "repeat"])
    exports = pd.read_csv(declarations.artefact(built.root, "export", "exports")).set_index("model")
    y = splits.y["test"].astype(bool)
    for model in exported_models(built.root):
        path = declarations.artefact(built.root, "export", "checker", slug(model))
        p = LearnedChecker.load(path, engine="onnx").predict_proba(splits.theta["test"])
        table = runs.loc[(model, exports.loc[model, "L"], 0), "test_accuracy"]
        # trees compare float32 thresholds in ONNX: the table states the share of rows that may differ
        assert abs(float(((p >= 0.5) == y).mean()) - table) <= exports.loc[model, "rows > 1e-4"], model
        assert float(((p >= 0.5) == y).mean()) == pytest.approx(
            exports.loc[model, "test accuracy (0.5)"], abs=1e-12
        )


@pytest.mark.slow
def test_compiled_forward_pass_answers_as_the_onnx_graph(built):
    """Every exported model with a compiled program, on 10,000 uniform configurations in its card's
    ranges: the probabilities of the compiled pass within TOLERANCE of ONNX Runtime's and the same
    decisions at the card's safe and high thresholds (but where ONNX's p lies within TOLERANCE of one);
    the models without a gradient have none."""
    for model in exported_models(built.root):
        path = declarations.artefact(built.root, "export", "checker", slug(model))
        onnx = LearnedChecker.load(path, engine="onnx")
        if not declarations.artefact(built.root, "export", "program", slug(model)).exists():
            assert not onnx.card["gradient"], model
            continue
        fast = LearnedChecker.load(path, engine="compiled")
        assert fast.engine == "compiled" and onnx.engine == "onnx"
        lo, hi = np.array([onnx.card["ranges"][j] for j in onnx.joints]).T
        q = np.random.default_rng(0).uniform(lo, hi, (10_000, len(lo)))
        p_onnx, p_fast = onnx.predict_proba(q), fast.predict_proba(q)
        assert np.abs(p_fast - p_onnx).max() <= compiled.TOLERANCE, model
        for t in (onnx.card["thresholds"]["safe"], onnx.card["thresholds"]["cascade_high"]):
            clear = np.abs(p_onnx - t) > compiled.TOLERANCE
            assert np.array_equal((p_fast >= t)[clear], (p_onnx >= t)[clear]), model
            # not vacuous: most configurations are clear of the threshold (a saturated network's high
            # threshold can lie within 1e-5 of 1, where 1-2 % of its probabilities sit within the tolerance)
            assert clear.mean() > 0.95, model


@pytest.mark.slow
def test_export_cards_and_thresholds_from_validation(built, splits):
    """The safe threshold recomputed here from the validation probabilities of the exported model equals
    the card's, field by field; computed from the test split instead it would differ. The cards' fields
    match the manifest, the params and the model's own rates."""
    root = built.root
    manifest = json.loads(declarations.artefact(root, "generate", "manifest").read_text())
    params, _ = load_params(built.params, "smoke")
    chosen = pd.read_csv(declarations.artefact(root, "train", "selection")).set_index("model")
    y = {s: splits.y[s].astype(bool) for s in ("validation", "test")}
    swapped_differs = 0
    models = exported_models(root)
    for model in models:
        card = json.loads(declarations.artefact(root, "export", "card", slug(model)).read_text())
        lc = LearnedChecker.load(declarations.artefact(root, "export", "checker", slug(model)), engine="onnx")
        p = {s: lc.predict_proba(splits.theta[s]) for s in y}
        e = params.export
        mine = thresholds.safe_threshold(
            p["validation"], y["validation"], p["test"], y["test"], e.target_fnr, e.confidence
        )
        assert card["thresholds"]["safe_rule"] == pytest.approx(asdict(mine), abs=1e-12), model
        assert card["thresholds"]["safe"] == mine.value and lc.threshold == mine.value
        high = thresholds.high_threshold(
            p["validation"], y["validation"], p["test"], y["test"], e.cascade_fpr, e.confidence
        )
        assert card["thresholds"]["cascade_high_rule"] == pytest.approx(asdict(high), abs=1e-12), model
        assert card["thresholds"]["cascade_high"] == high.value and lc.high == high.value
        swap = thresholds.safe_threshold(
            p["test"], y["test"], p["validation"], y["validation"], e.target_fnr, e.confidence
        )
        swapped_differs += swap.value != mine.value
        at_half = p["test"] >= 0.5
        assert card["test_at_0.5"]["accuracy"] == pytest.approx(
            float((at_half == y["test"]).mean()), abs=1e-12
        )
        assert card["test_at_0.5"]["false_negative_rate"] == pytest.approx(
            float((~at_half[y["test"]]).mean()), abs=1e-12
        )
        assert card["model"] == model and card["L"] == chosen.loc[model, "operating_L"]
        assert card["joints"] == manifest["joints"] and card["ranges"] == manifest["sampling_ranges"]
        assert card["urdf_sha256"] == manifest["urdf_sha256"]
        assert card["allowed_collision_matrix"] == manifest["allowed_collision_matrix"]["precise"]
        # smoke: train.max_samples {}, so repeat 0's share of the training split
        assert card["training_rows"] == round(params.train.subsample * len(splits.y["train"]))
        assert card["gradient"] == declarations.artefact(root, "export", "logit", slug(model)).exists()
        if card["frequencies_mode"] == "fixed":
            schedule = [[2.0**k * math.pi] * len(card["joints"]) for k in range(card["L"])]
            assert np.allclose(card["frequencies"], schedule, rtol=0, atol=1e-12)
        assert {"onnxruntime", "torch", "scikit-learn"} <= set(card["versions"])
    assert swapped_differs >= len(models) // 2  # the recomputation could tell the splits apart


@pytest.mark.slow
def test_planning_recheck_matches_a_fine_fcl_recheck(built, fcl):
    """Every returned path, densified here (no joint moves more than planning.recheck_step between states)
    and checked by FCL on the precise model here: the same colliding states as plans.csv says."""
    params, _ = load_params(built.params, "smoke")
    step = params.planning.recheck_step
    plans = pd.read_csv(declarations.artefact(built.root, "planning", "plans"))
    solved = plans[plans.solved.astype(bool)]
    assert len(solved) >= 4
    with np.load(declarations.artefact(built.root, "planning", "paths")) as z:
        assert len(z.files) == len(solved)
        for r in solved.itertuples():
            path = z[planner_bench.path_key(r.validator, r.query)]
            states = [path[0]]
            for a, b in zip(path[:-1], path[1:]):
                n = max(1, math.ceil(np.abs(b - a).max() / step))
                states += [a + (b - a) * k / n for k in range(1, n + 1)]
            hits = int(sum(fcl.check(s[None], n_jobs=1)[0] for s in states))
            assert (hits, hits > 0) == (r.colliding_states, bool(r.collides)), (r.validator, r.query)


@pytest.mark.slow
def test_timing_scores_every_checker_against_the_labels(built, splits):
    """timing.csv's operating points: FCL precise is the labeller (accuracy 1 through both paths), every
    sphere cover is conservative, and each exported model's test FN / FP rates equal the export table's
    (two computations: the export stage's scores, the timing stage's LearnedChecker)."""
    every = pd.read_csv(declarations.artefact(built.root, "timing", "timing"))
    exact = every[(every.kind == "exact") & (every.geometry == "precise")]
    assert set(exact.checker) == {"fcl", "coal"} and (exact.test_accuracy == 1.0).all()
    timing = every[(every.kind.isin(["model", "spheres"])) & (every.engine != "compiled")].set_index(
        "checker"
    )
    assert (timing[timing.kind == "spheres"].fnr == 0).all() and (timing.kind == "spheres").sum() >= 1
    exports = pd.read_csv(declarations.artefact(built.root, "export", "exports")).set_index("model")
    models = exported_models(built.root)
    assert set(timing[timing.kind == "model"].index) == set(models)
    for m in models:
        assert timing.loc[m, "fnr"] == pytest.approx(exports.loc[m, "FNR (safe, test)"], abs=1e-12)
        assert timing.loc[m, "fpr"] == pytest.approx(exports.loc[m, "FPR (safe, test)"], abs=1e-12)
    # every model with a program: compiled with the ONNX row's rates; verified never misses a collision
    own = every[~every.at_scale.fillna(False).astype(bool)]  # the tables' models, not the pool's
    fronted = own[own.engine == "compiled + coal"].set_index(["checker", "kind"])
    for m in exports.index[exports.gradient.fillna(False).astype(bool)]:
        row = own[(own.checker == m) & (own.engine == "compiled")].iloc[0]
        # the engines' probabilities differ by at most compiled.TOLERANCE: a rare test row at the threshold
        assert row.fnr == pytest.approx(timing.loc[m, "fnr"], abs=1e-3), m
        assert row.fpr == pytest.approx(timing.loc[m, "fpr"], abs=1e-3), m
        assert fronted.loc[(m, "verified"), "fnr"] == 0.0, m
        # the cascade misses what the model misses below its safe threshold, and only that
        assert fronted.loc[(m, "cascade"), "fnr"] == pytest.approx(row.fnr, abs=1e-12), m
        assert fronted.loc[(m, "verified"), "sent_to_coal"] >= fronted.loc[(m, "cascade"), "sent_to_coal"]
    # the CLI answers like the checker it loads, on a colliding and a free test configuration
    model = declarations.artefact(built.root, "export", "checker", "MLP1")
    lc = LearnedChecker.load(model)
    p = lc.predict_proba(splits.theta["test"])
    for q in (splits.theta["test"][np.argmax(p)], splits.theta["test"][np.argmin(p)]):
        cmd = [sys.executable, "-m", "pipeline", "check", "--model", str(model), *map(repr, map(float, q))]
        answer = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        expected = "collision" if lc.check(q[None])[0] else "free"
        assert answer.returncode == 0 and answer.stdout.splitlines()[1].split()[0] == expected, answer.stderr
    bad = subprocess.run(
        cmd[: cmd.index(str(model)) + 1] + ["0", "0"], capture_output=True, text=True, cwd=ROOT
    )
    assert bad.returncode == 2 and "q must have shape (n, 6)" in bad.stderr


@pytest.mark.slow
def test_report_says_so_when_nothing_is_there(built, tmp_path):
    """The report stage on the built artefacts, edited into the Unitree Z1's case and its like: a checker
    that solved no query, a model that was never exported, an empty table. Each is said in words."""
    from pipeline.engine.declarations import declaration
    from pipeline.engine.runner import Context, DeclaredParams
    from stages import report

    root = tmp_path / "results"
    shutil.copytree(built.root, root, ignore=shutil.ignore_patterns(".work", ".tmp"))
    plans = pd.read_csv(root / "planning" / "plans.csv")
    first = plans.role == "first"
    plans.loc[first, "solved"] = False
    plans.to_csv(root / "planning" / "plans.csv", index=False)
    summary = pd.read_csv(root / "planning" / "planning.csv")
    edges = summary.drop(
        columns=[c for c in plan_summaries.summarise_plans(plans).columns if c != "validator"]
    )
    plan_summaries.summarise_plans(plans).merge(edges, on="validator").to_csv(
        root / "planning" / "planning.csv", index=False
    )
    exports = pd.read_csv(root / "export" / "exports.csv")
    exports["skipped"] = exports.skipped.astype(object)
    exports.loc[exports.model == "KNN1", "skipped"] = "left out by the test"
    exports.to_csv(root / "export" / "exports.csv", index=False)
    trajopt = pd.read_csv(root / "planning" / "trajopt.csv")
    trajopt.iloc[:0].to_csv(root / "planning" / "trajopt.csv", index=False)
    params, resolved = load_params(built.params, "smoke")
    out = tmp_path / "out"
    out.mkdir()
    ctx = Context(
        params=DeclaredParams(params, declaration("report").params, "report"),
        resolved=resolved,
        out=out,
        inputs={d: root / d for d in report.DEPS},
        work=tmp_path / "work",
        n_jobs=1,
        stage="report",
    )
    report.run(ctx)
    text = (out / "report.md").read_text()
    assert "cannot be compared with coal alone per state (no query solved by both)" in text
    assert "colliding paths no path against" in text
    assert "Not exported: KNN1 (left out by the test)" in text
    assert "no rows (nothing of this kind was built in this run)" in text


@pytest.mark.slow
def test_a_second_run_is_fresh(built):
    second = subprocess.run(
        built.cmd(), capture_output=True, text=True, cwd=ROOT, timeout=300, env=env(built.folder)
    )
    assert second.returncode == 0 and "everything is fresh: no work done" in second.stdout
    status = [sys.executable, "-m", "pipeline", "status", "--profile", "smoke", "--params", str(built.params)]
    out = subprocess.run(status, capture_output=True, text=True, cwd=ROOT, env=env(built.folder)).stdout
    assert out.count("fresh") == len(declarations.STAGE_ORDER)


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and `dask worker` (2 single-threaded workers) as separate processes, started as
    the CLI runs (tests.conftest.dask_processes)."""
    with dask_processes(tmp_path) as (address, _):
        yield address


@pytest.mark.slow
def test_the_same_results_on_dask(built, tmp_path, dask_cluster):
    """A second run from scratch of the stages it compares (generate, search, train, synthetic), in another
    folder, on a Dask scheduler and workers running as separate processes (as on a cluster: nothing
    shared but the network), one worker killed in the middle of train (its nanny starts another, the
    scheduler gives its task to a live one): the same searches and accuracies. Of the PyTorch networks it
    trains PT-MLP (both frequency modes): the 256-wide ones run the same engine, at most of train's cost."""
    from dask.distributed import Client

    nets = {"mlp_torch": ["fixed", "learned"]}
    params = smoke_params(tmp_path, nets=nets, backend="dask", scheduler_address=dask_cluster)
    other = tmp_path / "results" / "smoke"
    run = subprocess.Popen(
        [*built.cmd(params), "train", "synthetic"],
        cwd=ROOT,
        env=env(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 600
        while not list(other.glob(".units/train/[!.]*.json")):
            assert run.poll() is None, run.stderr.read()[-3000:]
            assert time.time() < deadline, "train never finished a unit"
            time.sleep(0.1)
        with Client(dask_cluster, timeout="30s") as client:
            lost = next(iter(client.run(os.getpid).values()))
            os.kill(lost, signal.SIGKILL)  # mid-train: the other worker is busy, this one held a task too
            _, err = run.communicate(timeout=900)
            assert lost not in client.run(os.getpid).values()
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    assert run.returncode == 0, err[-3000:]
    assert search_incumbents(built.root) == search_incumbents(other)
    first, second = train_scores(built.root), train_scores(other)
    left_out = first.model.str.startswith("NeRF")  # the 256-wide networks, not retrained on Dask
    assert left_out.any() and not second.model.str.startswith("NeRF").any()
    pd.testing.assert_frame_equal(first[~left_out].reset_index(drop=True), second)
    acc = ["input", "L", "repeat", "train_accuracy", "test_accuracy", "validation_accuracy"]
    syn = [pd.read_csv(declarations.artefact(r, "synthetic", "runs"))[acc] for r in (built.root, other)]
    pd.testing.assert_frame_equal(syn[0], syn[1])


def _github_slugs(html: str) -> list[str]:
    """The anchors GitHub gives the headings of rendered `html` (github-slugger's rule: lower case, drop
    every character that is not a word character, a space or a hyphen, spaces to hyphens, repeats -1, -2)."""
    seen: dict[str, int] = {}
    out = []
    for _, inner in re.findall(r"<h([1-6])>(.*?)</h\1>", html, re.S):
        base = re.sub(r"[^\w\- ]", "", unescape(re.sub(r"<[^>]+>", "", inner)).lower()).replace(" ", "-")
        seen[base] = seen.get(base, -1) + 1
        out.append(base if seen[base] == 0 else f"{base}-{seen[base]}")
    return out


def test_the_report_renders_on_github_with_every_link_anchor_and_image_found(built):
    """Both forms of the report (results/report.md, links into report/; report/report.md) rendered by
    GitHub's cmark-gfm: every in-page link lands on a heading's anchor, every relative link and image on a
    file; the findings table opens the report, before its contents and every other section; every
    section opens with its question."""
    import cmarkgfm

    for md in (built.root / "report.md", built.root / "report" / "report.md"):
        text = md.read_text()
        html = cmarkgfm.github_flavored_markdown_to_html(text)
        anchors = set(_github_slugs(html))
        links = [unescape(h) for h in re.findall(r'<a href="([^"]+)"', html)]
        assert [h for h in links if h.startswith("#") and h[1:] not in anchors] == [], md
        files = [h for h in links if not h.startswith(("#", "http"))]
        files += [unescape(s) for s in re.findall(r'<img src="([^"]+)"', html)]
        assert files and [f for f in files if not (md.parent / f.split("#")[0]).exists()] == [], md
        heads = [line for line in text.splitlines() if line.startswith("## ")]
        assert heads[:2] == ["## Findings", "## Contents"] and heads[-1] == "## Protocol"
        assert text.splitlines().index("## Findings") < 15
        for h in heads[2:]:
            after = text.split(f"\n{h}\n", 1)[1].lstrip("\n").split("\n", 1)[0]
            assert after.startswith("*") and after.endswith("?*"), (h, after)
    # the key the report states is the one this code gives its stage: the summary calls it fresh
    with pytest.MonkeyPatch.context() as mp:
        for k, v in pinned_environment().items():
            mp.setenv(k, v)
        assert summary.freshness(built.root / "report.md", built.params, "smoke") == "fresh"
        assert summary.freshness(built.root / "report.md", built.params, "default").startswith("stale")


def test_every_figure_names_every_series(built, tmp_path, monkeypatch):
    """The report stage run again on the smoke results (a hard-linked copy): every figure it draws names
    in a legend each curve, scatter and bar colour it plots (tests.figures.unnamed_series)."""
    copy = tmp_path / "results"
    shutil.copytree(built.root, copy, copy_function=os.link)
    (copy / "report" / records.STAGE_FILE).unlink()
    for k, v in pinned_environment().items():  # the keys the upstream stages were built under
        monkeypatch.setenv(k, v)
    figures = closed_figures(monkeypatch)
    params, resolved = load_params(built.params, "smoke")
    did = runner.run(copy, params, resolved, ["report"], log=lambda *_: None)
    assert did["report"] and not any(did[s] for s in did if s != "report")
    assert len(figures) >= 10
    assert [u for fig in figures for u in unnamed_series(fig)] == []
