"""ONNX export with the encoding inside the graph, the safe threshold against a brute-force reference,
and LearnedChecker's handling of bad input and files."""

from __future__ import annotations

import dataclasses
import io
import json
import warnings

import numpy as np
import onnxruntime as ort
import pytest
from scipy import stats

from pipeline.deployment import checker, compiled, logit_module, onnx_converters, onnx_graph, thresholds
from pipeline.engine.errors import PipelineError
from pipeline.learning.encoding import positional_encoding
from pipeline.learning.estimators import NetClassifier
from pipeline.learning.families import Engine
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.search.spaces import configspace

DOF = 6


def _run(model, q):
    return ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"]).run(
        None, {"q": q}
    )[0]


@pytest.mark.parametrize("L", [0, 1, 3, 9, 16])
def test_encoding_graph_matches_numpy(L):
    q = np.random.default_rng(L).uniform(-np.pi, np.pi, (300, DOF))
    frequencies = (2.0 ** np.arange(L) * np.pi)[:, None].repeat(DOF, axis=1)
    encoded = ort.InferenceSession(onnx_graph.encoding_graph(DOF, frequencies).SerializeToString()).run(
        None, {"q": q}
    )[0]
    np.testing.assert_allclose(encoded, positional_encoding(q, L), rtol=0, atol=1e-6)


def _toy(n=600, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, DOF))
    return q, (np.sin(2 * q[:, 0]) + np.cos(q[:, 1] * q[:, 2]) > 0.3)


@pytest.mark.parametrize(
    "family,rescaling",
    [
        ("mlp", "standardize"),
        ("mlp", "none"),
        ("k_nearest_neighbors", "normalize"),
        ("random_forest", "minmax"),
        ("lda", "robust_scaler"),
        ("gaussian_nb", "standardize"),
    ],
)
def test_sklearn_export_matches_the_model(family, rescaling):
    q, y = _toy()
    L = 2
    config = dict(configspace(family).get_default_configuration()) | {"rescaling:__choice__": rescaling}
    if rescaling == "robust_scaler":
        config |= {"rescaling:robust_scaler:q_min": 0.25, "rescaling:robust_scaler:q_max": 0.75}
    model = build_estimator(family, config, DOF * (1 + 2 * L), max_epochs=20, patience=5, seed=0).fit(
        positional_encoding(q, L, np.float32), y
    )
    onnx_model = onnx_graph.sklearn_onnx(model, DOF, L)
    ours = _run(onnx_model, q)[:, 1]
    theirs = model.predict_proba(positional_encoding(q, L, np.float32))[:, 1]
    assert np.abs(ours - theirs).max() <= 1e-4


def test_quantile_rescaling_matches_scikit_learn_at_ties_ends_and_beyond():
    """Our QuantileTransformer graph against scikit-learn's transform, on rows that hit every branch:
    tied quantiles (a column with 5 values), the quantiles themselves, and values outside the fitted range.
    float32 output, so the tolerance is one float32 ulp at 1."""
    from skl2onnx import to_onnx
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.preprocessing import QuantileTransformer

    rng = np.random.default_rng(0)
    X = rng.random((3000, 4)).astype(np.float32)
    X[:, 1] = np.round(X[:, 1] * 4) / 4
    qt = QuantileTransformer(n_quantiles=777, output_distribution="uniform").fit(X)
    onnx_converters._register_quantile()
    graph = to_onnx(
        qt, initial_types=[("X", FloatTensorType([None, 4]))], target_opset={"": onnx_graph.OPSET}
    )
    rows = np.vstack([rng.random((2000, 4)) * 1.4 - 0.2, qt.quantiles_]).astype(np.float32)
    ours = ort.InferenceSession(graph.SerializeToString(), providers=["CPUExecutionProvider"]).run(
        None, {"X": rows}
    )[0]
    np.testing.assert_allclose(ours, qt.transform(rows), rtol=0, atol=6e-8)
    with pytest.raises(ValueError, match="output_distribution='uniform'"):
        to_onnx(
            QuantileTransformer(n_quantiles=10, output_distribution="normal").fit(X),
            initial_types=[("X", FloatTensorType([None, 4]))],
        )


@pytest.mark.parametrize("family,rows", [("gradient_boosting", 0.01), ("xgboost", 0.05)])
def test_booster_export_matches_but_at_split_boundaries(family, rows):
    """ONNX's TreeEnsemble compares float32 thresholds: HistGradientBoosting's float64 bin edges and
    xgboost's dumped cut values round, so a feature on a split boundary can take the other branch.
    Known gap: most rows agree to 1e-6, a few (stated fraction) do not."""
    q, y = _toy()
    L = 2
    model = build_estimator(
        family, dict(configspace(family).get_default_configuration()), DOF * (1 + 2 * L), seed=0
    ).fit(positional_encoding(q, L, np.float32), y)
    diff = np.abs(
        _run(onnx_graph.sklearn_onnx(model, DOF, L), q)[:, 1]
        - model.predict_proba(positional_encoding(q, L, np.float32))[:, 1]
    )
    assert np.median(diff) <= 1e-6 and np.mean(diff > 1e-4) <= rows


@pytest.mark.parametrize("net,frequencies", [("mlp3", "learned"), ("nerf_mlp_bn", "fixed")])
def test_torch_export_matches_the_model(net, frequencies):
    q, y = _toy(300)
    clf = NetClassifier(net, L=3, frequencies=frequencies, epochs=2, batch_size=64).fit(q, y)
    assert (
        np.abs(_run(onnx_graph.torch_onnx(clf.module_, DOF), q)[:, 1] - clf.predict_proba(q)[:, 1]).max()
        <= 1e-4
    )


@pytest.mark.parametrize(
    "model",
    [
        "mlp standardize",
        "mlp minmax",
        "mlp robust_scaler",
        "mlp normalize",
        "mlp none",
        "nerf_mlp_bn",
        "nerf",
        "mlp3 learned",
    ],
)
def test_compiled_program_answers_as_the_onnx_graph(model):
    """The compiled forward pass against ONNX Runtime on the model's exported graph, 5,000 configurations:
    scikit-learn MLPs (tanh) behind every rescaling with a gradient (shift and scale; a row norm; none), the
    PyTorch networks with batch norm folded in and NeRF's skip connection, learned frequencies;
    probabilities within compiled.TOLERANCE, from the file the export stage writes."""
    import copy

    q, y = _toy(400)
    L = 2
    engine = Engine(holdout=0.1, checks_per_epoch=4, patience=2, decays=1, max_epochs=6, mlp_batch_size=None)
    kind, option = model.split(" ") if " " in model else (model, "fixed")
    if kind == "mlp":
        config = dict(configspace("mlp").get_default_configuration()) | {
            "classifier:activation": "tanh",
            "rescaling:__choice__": option,
        }
        if option == "robust_scaler":
            config |= {"rescaling:robust_scaler:q_min": 0.25, "rescaling:robust_scaler:q_max": 0.75}
        fitted = build_estimator("mlp", config, DOF * (1 + 2 * L), seed=0, engine=engine).fit(
            positional_encoding(q, L, np.float32), y
        )
        graph, module = onnx_graph.sklearn_onnx(fitted, DOF, L), logit_module.logit_module(fitted, DOF, L)
    else:
        clf = NetClassifier(kind, L=L, frequencies=option, epochs=2, batch_size=64).fit(q, y)
        graph = onnx_graph.torch_onnx(clf.module_, DOF)
        module = copy.deepcopy(clf.module_).double().eval()
    program = compiled.Program.load(io.BytesIO(compiled.program(module, DOF).to_bytes()))
    x = np.random.default_rng(1).uniform(-np.pi, np.pi, (5000, DOF))
    ours, theirs = program.probabilities(x), _run(graph, x)[:, 1]
    assert np.abs(ours - theirs).max() <= compiled.TOLERANCE
    assert np.abs(program.probabilities(x[:7]) - theirs[:7]).max() <= compiled.TOLERANCE  # a few rows
    assert theirs.std() > 1e-3  # the models answer differently across configurations


def _binomtest_upper(misses, collisions, confidence):
    """One-sided Clopper-Pearson upper bound from scipy's exact binomial interval: the upper end of the
    two-sided (1 - 2a) interval is the one-sided (1 - a) bound."""
    level = 1 - 2 * (1 - confidence)
    return float(
        stats.binomtest(misses, collisions).proportion_ci(confidence_level=level, method="exact").high
    )


def _f_upper(collisions, confidence):
    """The same bound for every miss count 0..collisions at once, in its F-distribution form
    (k + 1) F / (n - k + (k + 1) F), F the `confidence` quantile of F(2(k + 1), 2(n - k)); 1 at k = n.
    No collisions: no information, [1.0]."""
    k = np.arange(collisions)
    f = stats.f.ppf(confidence, 2 * (k + 1), 2 * (collisions - k))
    return np.append((k + 1) * f / (collisions - k + (k + 1) * f), 1.0)


def _reference_threshold(p_val, y_val, p_test, y_test, target, confidence):
    """Brute force over the candidate thresholds (each distinct validation p, 0 and 1), largest first:
    count the validation misses (collisions with p < t) and take the scipy bound; the first t whose bound
    is within target wins; where none is, the largest t with no validation miss. Then score it on the test
    split, every count by hand. Returns the Threshold's fields."""
    coll = np.asarray(p_val)[np.asarray(y_val, bool)]
    n = len(coll)
    upper = _f_upper(n, confidence)
    value, bound_met = None, False
    for t in sorted({float(p) for p in p_val} | {0.0, 1.0}, reverse=True):
        misses = int(np.count_nonzero(coll < t))
        if upper[misses] <= target:
            value, bound_met = t, True
            break
        if misses == 0 and value is None:
            value = t  # the largest t with no miss: the fallback, unless a t below meets the bound
    if n == 0:
        value = 0.0  # no information: every configuration is called colliding
    misses = sum(float(p) < value for p in coll)
    test_coll = [float(p) for p, y in zip(p_test, y_test) if y]
    test_free = [float(p) for p, y in zip(p_test, y_test) if not y]
    test_miss = sum(p < value for p in test_coll)
    return {
        "value": value,
        "target_fnr": target,
        "confidence": confidence,
        "validation_collisions": n,
        "validation_misses": misses,
        "validation_fnr": misses / n if n else float("nan"),
        "validation_fnr_upper": float(upper[misses]),
        "bound_met": bound_met,
        "test_fnr": test_miss / len(test_coll),
        "test_fnr_upper": float(_f_upper(len(test_coll), confidence)[test_miss]),
        "test_fpr": sum(p >= value for p in test_free) / len(test_free),
    }


def _scores(rng, n, collision_share, shift=0.0, step=None):
    """Labels and probabilities of a fair classifier (collisions skewed high); `step` rounds p onto a grid
    so that many collisions tie."""
    y = rng.permutation(n) < round(n * collision_share)
    p = np.where(y, rng.beta(5, 2, n), rng.beta(2, 5, n)) + shift
    if step:
        p = np.round(p / step) * step
    return np.clip(p, 0, 1), y


# (target, confidence, validation rows, collision share, validation grid step), 300 validation collisions
# but where said: the bound met with 8 misses allowed (43 at 99 %); at 0 misses only (1 - 0.05^(1/300) =
# 0.0099 <= 0.012 < 0.0157 at 1 miss); never (target 0, or 50 collisions: 1 - 0.05^(1/50) = 0.058 > 0.05);
# 26 collisions tied at the threshold on a grid of 0.1 (19 below it, 21 allowed); no validation collision at all
CASES = {
    "some misses": (0.05, 0.95, 600, 0.5, None),
    "loose": (0.2, 0.99, 600, 0.5, None),
    "zero misses": (0.012, 0.95, 600, 0.5, None),
    "target 0": (0.0, 0.95, 600, 0.5, None),
    "few collisions": (0.05, 0.95, 400, 0.125, None),
    "ties": (0.1, 0.95, 600, 0.5, 0.1),
    "no collisions": (0.05, 0.95, 300, 0.0, None),
}


@pytest.mark.parametrize("case", CASES)
def test_safe_threshold_against_brute_force(case):
    """Every field of the Threshold against the brute force, with test scores drawn apart from the
    validation ones (other rows, other sizes, shifted), so a test field computed on validation differs."""
    target, confidence, n_val, share, step = CASES[case]
    rng = np.random.default_rng(sorted(CASES).index(case))
    p_val, y_val = _scores(rng, n_val, share, step=step)
    p_test, y_test = _scores(rng, 3000, 0.5, shift=-0.05, step=step)  # ties: on the same grid
    got = dataclasses.asdict(thresholds.safe_threshold(p_val, y_val, p_test, y_test, target, confidence))
    want = _reference_threshold(p_val, y_val, p_test, y_test, target, confidence)
    assert set(got) == set(want)
    for field, value in want.items():
        if isinstance(value, (bool, int)):
            assert got[field] == value and type(got[field]) is type(value), field
        elif np.isnan(value):
            assert np.isnan(got[field]), field
        else:
            assert got[field] == pytest.approx(value, rel=1e-9, abs=1e-12), field
    expected_met = {"target 0": False, "few collisions": False, "no collisions": False}.get(case, True)
    assert want["bound_met"] is expected_met
    if case == "zero misses":
        assert want["validation_misses"] == 0
    if case == "some misses":
        assert want["validation_misses"] >= 3
    if case == "ties":  # the threshold sits on tied collisions, which count as caught
        assert (p_val[y_val] == want["value"]).sum() >= 2
        assert _f_upper(300, confidence)[21] <= target < _f_upper(300, confidence)[22]
        assert want["validation_misses"] < 21  # 21 misses allowed, fewer lie strictly below
        assert (p_test == want["value"]).sum() >= 2  # and test scores at the threshold too
    if case == "few collisions":
        assert want["validation_collisions"] == 50
    if case == "no collisions":
        assert want["value"] == 0.0
    else:  # the splits differ where it shows
        assert got["test_fnr"] != got["validation_fnr"] or want["validation_misses"] == 0


@pytest.mark.parametrize("case", ["some misses", "loose", "zero misses", "ties"])
def test_cascade_high_threshold_against_brute_force(case):
    """The cascade's high threshold against a brute force over candidate thresholds (just above each
    distinct validation p, smallest first): count the validation false alarms (free with p >= t) and take
    scipy's bound on them; the first t within the target wins. Labels flipped, so free configurations
    score low and the CASES' counts carry over."""
    target, confidence, n_val, share, step = CASES[case]
    rng = np.random.default_rng(sorted(CASES).index(case))
    p_val, y_val = _scores(rng, n_val, 1 - share, step=step)
    p_val, y_val = 1 - p_val, ~y_val
    p_test, y_test = _scores(rng, 3000, 0.5, shift=0.05, step=step)
    got = thresholds.high_threshold(p_val, y_val, p_test, y_test, target, confidence)
    free = p_val[~y_val]
    upper = _f_upper(len(free), confidence)
    for t in sorted({float(np.nextafter(p, np.inf)) for p in p_val}):
        alarms = int(np.count_nonzero(free >= t))
        if upper[alarms] <= target:
            break
    assert got.value == t and got.validation_false_alarms == alarms
    assert got.validation_free == len(free)
    assert got.validation_fpr_upper == pytest.approx(upper[alarms], rel=1e-9)
    assert got.test_fpr == float(np.mean(p_test[~y_test] >= t))
    if case == "some misses":
        assert alarms >= 3  # the bound allowed false alarms, and the rule used them


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_fnr_upper_bound(confidence):
    """Against scipy's exact binomial interval over misses 0..collisions, as is the brute force's F form."""
    for collisions in (1, 7, 50, 1000):
        f_form = _f_upper(collisions, confidence)
        for misses in sorted(
            {0, 1, 2, 3, collisions // 2, collisions - 1, collisions} & set(range(collisions + 1))
        ):
            exact = _binomtest_upper(misses, collisions, confidence)
            assert thresholds.fnr_upper_bound(misses, collisions, confidence) == pytest.approx(
                exact, rel=1e-9, abs=0
            ), (misses, collisions)
            assert f_form[misses] == pytest.approx(exact, rel=1e-9, abs=0), (misses, collisions)
    # the "rule of three" case in closed form, and one value written out (scipy 1.17: 0.0077352447)
    assert thresholds.fnr_upper_bound(0, 1000, confidence) == pytest.approx(
        1 - (1 - confidence) ** (1 / 1000), rel=1e-12
    )
    assert thresholds.fnr_upper_bound(3, 1000, 0.95) == pytest.approx(0.0077352447, abs=1e-10)


@pytest.fixture
def exported(tmp_path):
    q, y = _toy(300)
    clf = NetClassifier("mlp3", L=1, epochs=2, batch_size=64).fit(q, y)
    (tmp_path / "m.onnx").write_bytes(onnx_graph.torch_onnx(clf.module_, DOF).SerializeToString())
    joints = [f"j{i}" for i in range(DOF)]
    card = {
        "model": "m",
        "L": 1,
        "joints": joints,
        "ranges": {j: [-np.pi, np.pi] for j in joints},
        "thresholds": {"safe": 0.3, "default": 0.5},
    }
    (tmp_path / "m.card.json").write_text(json.dumps(card))
    return tmp_path / "m.onnx", clf, q


def test_learned_checker_answers_like_the_model(exported):
    path, clf, q = exported
    lc = checker.LearnedChecker.load(path)
    assert lc.threshold == 0.3 and checker.LearnedChecker.load(path, threshold=0.5).threshold == 0.5
    np.testing.assert_allclose(lc.predict_proba(q), clf.predict_proba(q)[:, 1], atol=1e-4)
    assert np.array_equal(lc.check(q), lc.predict_proba(q) >= 0.3)


def test_learned_checker_bad_input_is_named(exported, tmp_path):
    path, _, q = exported
    lc = checker.LearnedChecker.load(path)
    with pytest.raises(PipelineError, match=r"shape \(n, 6\)"):
        lc.predict_proba(q[:, :5])
    bad = q[:3].copy()
    bad[1, 2] = np.nan
    with pytest.raises(PipelineError, match="row 1, joint 'j2': not a finite number"):
        lc.check(bad)
    # whole-turn ranges wrap: theta + 2 pi is the same pose and gets the same answer, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        turned = q[:50] + 2 * np.pi * np.random.default_rng(0).integers(-2, 3, size=q[:50].shape)
        np.testing.assert_allclose(lc.predict_proba(turned), lc.predict_proba(q[:50]), atol=1e-9)
        assert np.array_equal(lc.check(turned), lc.check(q[:50]))
    assert lc.wrapped.all()
    # a joint sampled over less than a turn is not wrapped: outside its range the answer is a guess
    card = json.loads((tmp_path / "m.card.json").read_text())
    card["ranges"]["j0"] = [-1.0, 2.0]
    (tmp_path / "n.card.json").write_text(json.dumps(card))
    (tmp_path / "n.onnx").write_bytes(path.read_bytes())
    narrow = checker.LearnedChecker.load(tmp_path / "n.onnx")
    assert narrow.wrapped.tolist() == [False] + [True] * (DOF - 1)
    inside = np.clip(q[:1], -1.0, 2.0)
    with pytest.warns(UserWarning, match="1 of 2 configurations lie outside the sampling ranges"):
        narrow.check(np.array([inside[0], inside[0] + np.eye(DOF)[0] * 4]))
    with pytest.raises(PipelineError, match="model file not found"):
        checker.LearnedChecker.load(tmp_path / "nothing.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"not onnx")
    (tmp_path / "bad.card.json").write_text((tmp_path / "m.card.json").read_text())
    with pytest.raises(PipelineError, match="not a loadable ONNX model"):
        checker.LearnedChecker.load(tmp_path / "bad.onnx")
    # a damaged compiled program beside a good model is named, whatever the damage
    for damage in (b"PK\x03\x04cut short", b"not a program"):
        (tmp_path / "m.layers.npz").write_bytes(damage)
        with pytest.raises(PipelineError, match=r"m\.layers\.npz: not a readable compiled program"):
            checker.LearnedChecker.load(path)
    with pytest.raises(PipelineError, match="engine must be one of"):
        checker.LearnedChecker.load(path, engine="gpu")


@pytest.mark.parametrize("family", ["mlp", "mlp_torch"])
def test_gradient_matches_finite_differences(family, tmp_path):
    """d logit / d q of the exported TorchScript (float64, encoding and learned frequencies included)
    against central differences of the same logit: error below 1e-6 (h = 1e-6 in float64). Both nets use
    tanh (the paper's MLP9 for the PyTorch one): a ReLU net has kinks where no difference quotient is the
    derivative."""
    import torch

    q, y = _toy(300)
    L = 2
    engine = Engine(holdout=0.1, checks_per_epoch=4, patience=2, decays=1, max_epochs=6, mlp_batch_size=None)
    if family == "mlp":  # trained by the engine, exported as scikit-learn's MLPClassifier holding its weights
        config = dict(configspace("mlp").get_default_configuration()) | {"classifier:activation": "tanh"}
        model = build_estimator("mlp", config, DOF * (1 + 2 * L), seed=0, engine=engine).fit(
            positional_encoding(q, L, np.float32), y
        )
        p = model.predict_proba(positional_encoding(q, L, np.float32))[:, 1]
    else:
        model = build_estimator(
            family,
            {"net": "mlp9", "frequencies": "learned", "batch_size": 64, "learning_rate": 1e-3},
            DOF,
            seed=0,
            L=L,
            engine=engine,
        ).fit(q, y)
        p = model.predict_proba(q)[:, 1]
    module = logit_module.logit_module(model, DOF, L)
    with torch.no_grad():
        logit = module(torch.as_tensor(q)).numpy()
    assert np.abs(1 / (1 + np.exp(-logit)) - p).max() <= 1e-4  # the logit module is the model
    (tmp_path / "m.pt").write_bytes(logit_module.torchscript(module, DOF))
    joints = [f"j{i}" for i in range(DOF)]
    (tmp_path / "m.onnx").write_bytes(onnx_graph.export_model(model, DOF, L).SerializeToString())
    (tmp_path / "m.card.json").write_text(
        json.dumps(
            {"joints": joints, "ranges": {j: [-np.pi, np.pi] for j in joints}, "thresholds": {"safe": 0.5}}
        )
    )
    grad = checker.LearnedChecker.load(tmp_path / "m.onnx").gradient(q[:20])
    h = 1e-6
    fd = np.empty_like(grad)
    with torch.no_grad():
        for j in range(DOF):
            step = np.zeros(DOF)
            step[j] = h
            fd[:, j] = (
                module(torch.as_tensor(q[:20] + step)).numpy()
                - module(torch.as_tensor(q[:20] - step)).numpy()
            ) / (2 * h)
    assert np.abs(grad).max() > 1e-3  # a real gradient, not zeros
    assert np.abs(grad - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_no_gradient_for_trees_is_named(exported, tmp_path):
    path, _, q = exported
    with pytest.raises(PipelineError, match="has no gradient"):
        checker.LearnedChecker.load(path).gradient(q[:2])  # the fixture saved no .pt
    gb = build_estimator(
        "gradient_boosting", dict(configspace("gradient_boosting").get_default_configuration()), DOF, seed=0
    ).fit(q, q[:, 0] > 0)
    with pytest.raises(ValueError, match="HistGradientBoostingClassifier has no gradient"):
        logit_module.logit_module(gb, DOF, 0)


def test_verified_and_cascade_modes_ask_coal_between_their_thresholds(toy_urdf, tmp_path):
    """A deliberately poor model (one epoch) on the 2-joint toy arm: alone it misses collisions; verified,
    every collision FCL finds is reported; the cascade answers FCL's labels between its thresholds and the
    model's outside them; a changed URDF is refused."""
    from pipeline.labelling.collision import SelfCollisionChecker
    from pipeline.labelling.robot import load_robot

    bot = load_robot(toy_urdf)
    fcl = SelfCollisionChecker(bot, "precise", n_samples=300)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (2000, 2))
    y = fcl.check(q)
    clf = NetClassifier("mlp3", L=0, epochs=1, batch_size=256).fit(q[:500], y[:500])
    (tmp_path / "toy.onnx").write_bytes(onnx_graph.torch_onnx(clf.module_, 2).SerializeToString())
    card = {
        "model": "toy",
        "joints": list(bot.joint_names),
        "ranges": {j: [-np.pi, np.pi] for j in bot.joint_names},
        "thresholds": {"safe": 0.5, "cascade_high": 0.5},
        "urdf": str(toy_urdf),
        "urdf_sha256": bot.source_hashes()["urdf"],
        "packages": {},
        "allowed_collision_matrix": fcl.acm.to_json(),
    }
    (tmp_path / "toy.card.json").write_text(json.dumps(card))
    alone = checker.LearnedChecker.load(tmp_path / "toy.onnx").check(q)
    verified = checker.LearnedChecker.load(tmp_path / "toy.onnx", mode="verified").check(q)
    assert (y & ~alone).sum() > 0  # the model alone misses collisions
    # verified: FCL's answer wherever the model said free
    assert not (y & ~verified).any() and np.array_equal(verified, alone | y)
    p = checker.LearnedChecker.load(tmp_path / "toy.onnx").predict_proba(q)
    low, high = np.quantile(p, [0.3, 0.7])  # a third of the configurations on each side
    cascade = checker.LearnedChecker.load(tmp_path / "toy.onnx", mode="cascade", threshold=low, high=high)
    between = (p >= low) & (p < high)
    assert np.array_equal(cascade.check(q), np.where(between, y, p >= high))
    assert np.array_equal(cascade.asks_exact(p), between)
    toy_urdf.write_text(toy_urdf.read_text().replace("0.8 0.05 0.05", "0.9 0.05 0.05"))
    with pytest.raises(PipelineError, match="not the URDF the model was trained on"):
        checker.LearnedChecker.load(tmp_path / "toy.onnx", mode="verified")


def test_cli_check(exported, tmp_path, capsys):
    from pipeline.cli import main

    path, clf, q = exported
    (tmp_path / "q.csv").write_text("\n".join(",".join(f"{v:.6f}" for v in row) for row in q[:3]))
    assert (
        main(["check", "--model", str(path), "--input", str(tmp_path / "q.csv"), "--threshold", "0.5"]) == 0
    )
    lines = capsys.readouterr().out.splitlines()
    assert "threshold 0.5" in lines[0] and len(lines) == 4
    expected = clf.predict_proba(np.round(q[:3], 6))[:, 1]
    assert [float(line.split("p=")[1]) for line in lines[1:]] == pytest.approx(expected, abs=1e-4)
    assert [line.split()[0] for line in lines[1:]] == ["collision" if p >= 0.5 else "free" for p in expected]
    assert main(["check", "--model", str(tmp_path / "missing.onnx"), "0", "0", "0", "0", "0", "0"]) == 2
    assert "model file not found" in capsys.readouterr().err
    assert main(["check", "--model", str(path)]) == 2  # neither q nor --input
    (tmp_path / "bad.csv").write_text("0,0,x\n")
    assert main(["check", "--model", str(path), "--input", str(tmp_path / "bad.csv")]) == 2
    assert "not a CSV of numbers" in capsys.readouterr().err


def test_scaled_checkers_are_xgboost_and_the_mlp_with_fewest_weights():
    """export.pool retrains XGBoost's incumbent and the MLP cheapest to query at its L: 1 x 128 at L = 0
    (6 x 128 + 128 = 896 weights) before 3 x 51 at L = 3 (42 x 51 + 2 x 51^2 + 51 = 7,395); GB is never
    retrained at scale (a million-row HistGradientBoosting fit costs ~15 min a core here)."""
    from sklearn.neural_network import MLPClassifier

    from pipeline.deployment.packaging import pool_models
    from pipeline.learning.selection import mlp_weights
    from pipeline.learning.train import Task

    engine = Engine(holdout=0.1, checks_per_epoch=4, patience=2, decays=1, max_epochs=3, mlp_batch_size=None)

    def task(model, family, L, depth=None, width=None):
        config = (
            {"classifier:hidden_layer_depth": depth, "classifier:num_nodes_per_layer": width} if depth else {}
        )
        return Task(model, family, "searched", 3, tuple(sorted(config.items())), L, 0, 0, None, 1.0, engine)

    deep, wide = task("MLP3 (paper)", "mlp", 3, 3, 51), task("MLP0", "mlp", 0, 1, 128)
    assert mlp_weights(dict(deep.config), 3, 6) == 42 * 51 + 2 * 51 * 51 + 51
    assert mlp_weights(dict(wide.config), 0, 6) == 6 * 128 + 128
    for depth, width, L in ((1, 16, 0), (2, 40, 1), (3, 25, 2)):  # scikit-learn's own weight matrices
        rows = np.random.default_rng(0).normal(size=(8, 6 * (1 + 2 * L)))
        net = MLPClassifier((width,) * depth, max_iter=1).fit(rows, [0, 1] * 4)
        config = {"classifier:hidden_layer_depth": depth, "classifier:num_nodes_per_layer": width}
        assert mlp_weights(config, L, 6) == sum(w.size for w in net.coefs_)
    chosen = [task("GB3", "gradient_boosting", 2), deep, task("XGB3", "xgboost", 1), wide]
    assert [t.model for t in pool_models(chosen, 6)] == ["XGB3", "MLP0"]
    assert pool_models([task("GB3", "gradient_boosting", 2)], 6) == []
