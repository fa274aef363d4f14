"""ONNX export with the encoding inside the graph, the safe threshold against a brute-force reference,
and LearnedChecker's handling of bad input and files."""

from __future__ import annotations

import json

import numpy as np
import onnxruntime as ort
import pytest

from pipeline import checker, export
from pipeline.encoding import positional_encoding
from pipeline.errors import PipelineError
from pipeline.nets import NetClassifier
from pipeline.search.builder import build_estimator
from pipeline.search.spaces import configspace

DOF = 6


def _run(model, q):
    return ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"q": q})[0]


@pytest.mark.parametrize("L", [0, 1, 3, 9, 16])
def test_encoding_graph_matches_numpy(L):
    q = np.random.default_rng(L).uniform(-np.pi, np.pi, (300, DOF))
    frequencies = (2.0 ** np.arange(L) * np.pi)[:, None].repeat(DOF, axis=1)
    encoded = ort.InferenceSession(export.encoding_graph(DOF, frequencies).SerializeToString()).run(None, {"q": q})[0]
    np.testing.assert_allclose(encoded, positional_encoding(q, L), rtol=0, atol=1e-6)


def _toy(n=600, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, DOF))
    return q, (np.sin(2 * q[:, 0]) + np.cos(q[:, 1] * q[:, 2]) > 0.3)


@pytest.mark.parametrize("family", ["mlp", "k_nearest_neighbors", "random_forest", "lda", "gaussian_nb"])
def test_sklearn_export_matches_the_model(family):
    q, y = _toy()
    L = 2
    config = dict(configspace(family).get_default_configuration())
    model = build_estimator(family, config, DOF * (1 + 2 * L), max_epochs=20, patience=5, seed=0).fit(positional_encoding(q, L, np.float32), y)
    onnx_model = export.sklearn_onnx(model, DOF, L)
    ours = _run(onnx_model, q)[:, 1]
    theirs = model.predict_proba(positional_encoding(q, L, np.float32))[:, 1]
    assert np.abs(ours - theirs).max() <= 1e-4


@pytest.mark.parametrize("family,rows", [("gradient_boosting", 0.01), ("xgboost", 0.05)])
def test_booster_export_matches_but_at_split_boundaries(family, rows):
    """ONNX's TreeEnsemble compares float32 thresholds: HistGradientBoosting's float64 bin edges and
    xgboost's dumped cut values round, so a feature on a split boundary can take the other branch.
    Known gap: most rows agree to 1e-6, a few (stated fraction) do not."""
    q, y = _toy()
    L = 2
    model = build_estimator(family, dict(configspace(family).get_default_configuration()), DOF * (1 + 2 * L), seed=0).fit(positional_encoding(q, L, np.float32), y)
    diff = np.abs(_run(export.sklearn_onnx(model, DOF, L), q)[:, 1] - model.predict_proba(positional_encoding(q, L, np.float32))[:, 1])
    assert np.median(diff) <= 1e-6 and np.mean(diff > 1e-4) <= rows


@pytest.mark.parametrize("net,frequencies", [("mlp3", "learned"), ("nerf_mlp_bn", "fixed")])
def test_torch_export_matches_the_model(net, frequencies):
    q, y = _toy(300)
    clf = NetClassifier(net, L=3, frequencies=frequencies, epochs=2, batch_size=64).fit(q, y)
    assert np.abs(_run(export.torch_onnx(clf.module_, DOF), q)[:, 1] - clf.predict_proba(q)[:, 1]).max() <= 1e-4


def _reference_threshold(p, y, target):
    """Brute force: every candidate threshold, the largest whose FN rate on (p, y) is within target."""
    p_coll = p[y]
    best = 0.0
    for t in np.unique(np.concatenate([p, [0.0, 1.0]])):
        if np.mean(p_coll < t) <= target:
            best = max(best, t)
    return best


@pytest.mark.parametrize("target", [0.0, 0.005, 0.05, 0.2])
def test_safe_threshold_against_brute_force(target):
    rng = np.random.default_rng(7)
    y = rng.random(2000) < 0.5
    p = np.clip(np.where(y, rng.beta(5, 2, 2000), rng.beta(2, 5, 2000)), 0, 1)
    t = checker.safe_threshold(p, y, p, y, target)
    assert t.value == pytest.approx(_reference_threshold(p, y, target))
    assert t.validation_fnr <= target and t.test_fnr == t.validation_fnr


def test_fnr_upper_bound():
    assert checker.fnr_upper_bound(0, 1000, 0.95) == pytest.approx(1 - 0.05 ** (1 / 1000))  # the "rule of three" case, exactly
    assert 3 / 1000 < checker.fnr_upper_bound(3, 1000, 0.95) < 0.01


@pytest.fixture
def exported(tmp_path):
    q, y = _toy(300)
    clf = NetClassifier("mlp3", L=1, epochs=2, batch_size=64).fit(q, y)
    export.save(export.torch_onnx(clf.module_, DOF), tmp_path / "m.onnx")
    joints = [f"j{i}" for i in range(DOF)]
    card = {"joints": joints, "ranges": {j: [-np.pi, np.pi] for j in joints}, "thresholds": {"safe": 0.3, "default": 0.5}}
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
    with pytest.warns(UserWarning, match="1 of 2 configurations lie outside the sampling ranges"):
        lc.check(np.array([q[0], q[0] + 4]))
    with pytest.raises(PipelineError, match="model file not found"):
        checker.LearnedChecker.load(tmp_path / "nothing.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"not onnx")
    (tmp_path / "bad.card.json").write_text((tmp_path / "m.card.json").read_text())
    with pytest.raises(PipelineError, match="not a loadable ONNX model"):
        checker.LearnedChecker.load(tmp_path / "bad.onnx")
