"""The PyTorch networks (pipeline.learning.bodies, encoding_layer, training, estimators): shapes and layers for
every L, the skip path, batch-norm order,
training lowers the loss, seeds repeat, learned frequencies move; the encoding layer against the numpy
reference of the paper's equation (1)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from sklearn.utils.estimator_checks import parametrize_with_checks
from torch import nn

from pipeline.learning.bodies import SKIP_LAYER, build
from pipeline.learning.encoding import encoded_width, positional_encoding
from pipeline.learning.encoding_layer import CollisionNet, Encoding
from pipeline.learning.estimators import NetClassifier, TorchMLP
from pipeline.learning.training import resolve_device, train_module

GRID = [0, 1, 2, 3, 4, 6, 9, 12, 16, 20]
DOF = 6


def _linears(body) -> list[nn.Linear]:
    return [block[0] for block in body.hidden]


@pytest.mark.parametrize("L", GRID)
def test_layer_counts_and_widths_for_every_L(L):
    width = encoded_width(DOF, L)
    nerf = _linears(build("nerf", width))
    assert [(m.in_features, m.out_features) for m in nerf] == [(width, 256)] + [
        (256 + (width if i == SKIP_LAYER else 0), 256) for i in range(2, 9)
    ]
    for name in ("nerf_mlp", "nerf_mlp_bn"):
        body = build(name, width)
        lin = _linears(body)
        assert (
            len(lin) == 10
            and [m.out_features for m in lin] == [256] * 9 + [128]
            and lin[SKIP_LAYER - 1].in_features == 256 + width
        )
        acts = [type(block[-1]) for block in body.hidden]
        assert acts == [nn.ReLU] * 7 + [nn.Identity, nn.ReLU, nn.Sigmoid]  # linear 8th, sigmoid 10th
        assert body.output.in_features == 128
    mlp3 = _linears(build("mlp3", width))  # the paper's Table 1 MLP3: 3 x 51, ReLU
    assert [(m.in_features, m.out_features) for m in mlp3] == [(width, 51), (51, 51), (51, 51)]
    checker = CollisionNet("nerf", DOF, L, learned=False)
    assert checker.encoding.get_out_dim() == width
    assert checker(torch.zeros(5, DOF, dtype=torch.float64)).shape == (5,)


def test_skip_path_carries_the_input():
    torch.manual_seed(0)
    body = build("nerf", 18).eval()
    x = torch.randn(32, 18)
    before = body(x).detach().clone()
    with torch.no_grad():  # only the 6th layer's weights that read the skipped input
        body.hidden[SKIP_LAYER - 1][0].weight[:, 256:] += 0.5
    after = body(x).detach()
    assert (after - before).abs().max() > 1e-3
    with torch.no_grad():  # and with those weights zero, the 6th layer does not see the input
        body.hidden[SKIP_LAYER - 1][0].weight[:, 256:] = 0
        h = x
        for block in body.hidden[: SKIP_LAYER - 1]:
            h = block(h)
        direct = body.hidden[SKIP_LAYER - 1](torch.cat([h, torch.randn_like(x)], -1))
        assert torch.allclose(direct, body.hidden[SKIP_LAYER - 1](torch.cat([h, x], -1)))


def test_batch_norm_sits_before_each_relu():
    for block in build("nerf_mlp_bn", 18).hidden:
        kinds = [type(m) for m in block]
        assert kinds == ([nn.Linear, nn.BatchNorm1d, nn.ReLU] if nn.ReLU in kinds else [nn.Linear, kinds[-1]])
    assert not any(isinstance(m, nn.BatchNorm1d) for m in build("nerf_mlp", 18).modules())
    # 10 layers less the linear and the sigmoid one
    assert sum(isinstance(m, nn.BatchNorm1d) for m in build("nerf_mlp_bn", 18).modules()) == 8


@pytest.mark.parametrize("L", [0, 1, 5, 16])
def test_encoding_layer_matches_the_numpy_reference(L):
    theta = np.random.default_rng(L).uniform(-np.pi, np.pi, (200, DOF))
    ours = Encoding(DOF, L, learned=False)(torch.as_tensor(theta)).numpy()
    reference = positional_encoding(theta, L)  # float64; ours is float32 of the float64 encoding
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-6)


def _toy(n=400, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, 2))
    return q, (np.sin(3 * q[:, 0]) * np.cos(2 * q[:, 1]) > 0).astype(int)  # a field with detail


def test_training_lowers_the_loss():
    q, y = _toy()
    for net in ("nerf_mlp_bn", "mlp3"):
        clf = NetClassifier(net, L=2, epochs=15, batch_size=64, learning_rate=1e-2, seed=0).fit(q, y)
        assert len(clf.loss_curve_) == 15 == clf.n_iter_
        assert clf.loss_curve_[-1] < 0.8 * clf.loss_curve_[0], (net, clf.loss_curve_)
        proba = clf.predict_proba(q)
        assert (
            proba.shape == (len(q), 2)
            and np.allclose(proba.sum(1), 1)
            and np.array_equal(clf.predict(q), (proba[:, 1] > 0.5).astype(int))
        )


def test_same_seed_same_weights():
    q, y = _toy(200)
    fits = [NetClassifier("nerf_mlp_bn", L=1, epochs=2, batch_size=32, seed=s).fit(q, y) for s in (3, 3, 4)]
    same = [
        torch.equal(a, b)
        for a, b in zip(fits[0].module_.state_dict().values(), fits[1].module_.state_dict().values())
    ]
    assert all(same)
    assert not torch.equal(fits[0].module_.body.output.weight, fits[2].module_.body.output.weight)
    assert np.array_equal(fits[0].predict_proba(q), fits[1].predict_proba(q))


def test_learned_frequencies_receive_gradients_and_move():
    q, y = _toy()
    checker = CollisionNet("mlp3", 2, 3, learned=True)
    nn.BCEWithLogitsLoss()(checker(torch.as_tensor(q)), torch.as_tensor(y, dtype=torch.float32)).backward()
    assert checker.encoding.frequencies.grad is not None and checker.encoding.frequencies.grad.abs().sum() > 0
    initial = (2.0 ** np.arange(3) * np.pi)[:, None].repeat(2, axis=1)
    learned = NetClassifier("mlp3", L=3, frequencies="learned", epochs=5, batch_size=64).fit(q, y)
    fixed = NetClassifier("mlp3", L=3, frequencies="fixed", epochs=5, batch_size=64).fit(q, y)
    assert learned.frequencies_.shape == (3, 2) and np.abs(learned.frequencies_ - initial).max() > 1e-3
    assert np.array_equal(fixed.frequencies_, initial)
    # fixed: a buffer, not trained
    assert "encoding.frequencies" not in dict(fixed.module_.named_parameters())


def test_learned_and_fixed_are_the_same_network_at_L0():
    q, y = _toy(200)
    a, b = (
        NetClassifier("mlp3", L=0, frequencies=m, epochs=2, batch_size=32).fit(q, y)
        for m in ("fixed", "learned")
    )
    assert np.array_equal(a.predict_proba(q), b.predict_proba(q))


def test_bad_network_and_mode_are_named():
    with pytest.raises(ValueError, match="unknown network 'resnet'"):
        build("resnet", 6)
    with pytest.raises(ValueError, match="frequencies must be one of"):
        NetClassifier("mlp3", frequencies="random").fit(*_toy(20))


def _field(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A 3-joint field with detail, standardised as the Pipeline's rescaling gives it to an MLP."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, 3))
    y = (np.sin(2 * q[:, 0]) * np.cos(q[:, 1]) + 0.5 * np.sin(3 * q[:, 2]) > 0).astype(int)
    return (q / np.pi).astype(np.float32), y


def test_engine_matches_scikit_learn_on_the_same_configuration():
    """The search scores configurations with scikit-learn's MLPClassifier and the train stage trains them
    in the engine: with the same rows, configuration (3 x 51 ReLU, alpha 1e-4, learning rate 1e-3, batch
    200) and budget (60 epochs over every row, no early stopping),
    the engine's mean test accuracy over two seeds is within 2 points of scikit-learn's, and both learn
    the field (chance is 0.5)."""
    from sklearn.neural_network import MLPClassifier

    X, y = _field(4000, 0)
    Xt, yt = _field(3000, 1)
    epochs = 60
    ours, theirs = [], []
    for seed in (0, 1):
        engine = TorchMLP((51,) * 3, "relu", 1e-4, 1e-3, epochs=epochs, patience=None, seed=seed).fit(X, y)
        ref = MLPClassifier(
            (51,) * 3,
            activation="relu",
            alpha=1e-4,
            learning_rate_init=1e-3,
            early_stopping=False,
            n_iter_no_change=epochs + 1,
            max_iter=epochs,
            random_state=seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning at the epoch cap is the protocol
            ref.fit(X, y)
        ours.append((engine.predict(Xt) == yt).mean())
        theirs.append((ref.predict(Xt) == yt).mean())
    assert min(ours + theirs) > 0.8, (ours, theirs)
    assert abs(np.mean(ours) - np.mean(theirs)) <= 0.02, (ours, theirs)


def test_patience_counts_epochs_and_keeps_the_best_weights():
    """Random labels: the held-out loss stops improving early, so the run ends exactly `patience` epochs'
    updates after its best evaluation, with the weights of that evaluation (the held-out cut is the seed's
    first permutation, recomputed here), and held-out checks come `checks_per_epoch` times an epoch."""
    rng = np.random.default_rng(0)
    X = torch.as_tensor(rng.normal(size=(2000, 4)), dtype=torch.float32)
    y = torch.as_tensor(rng.integers(0, 2, 2000), dtype=torch.float32)
    torch.manual_seed(0)
    body = build("relu64x64", 4)
    done = train_module(
        body,
        X,
        y,
        batch_size=32,
        learning_rate=1e-2,
        seed=5,
        epochs=100,
        patience=3,
        checks_per_epoch=4,
        holdout=0.1,
    )
    per_epoch = -(-1800 // 32)  # 1,800 fitted rows (200 held out) in batches of 32
    assert done.updates_per_epoch == per_epoch
    every = per_epoch // 4  # held-out checks: 4 an epoch
    assert not done.capped and 0 <= done.n_updates - done.best_update - 3 * per_epoch < every
    assert len(done.heldout_curve) == done.n_updates // every and done.n_updates % every == 0
    assert done.best_epoch == done.best_update / per_epoch and len(done.loss_curve) < 100
    held = torch.randperm(2000, generator=torch.Generator().manual_seed(5))[:200]
    with torch.no_grad():
        kept = float(nn.BCEWithLogitsLoss()(body(X[held]), y[held]))
    assert kept == pytest.approx(min(done.heldout_curve), rel=1e-5)
    # One step cut: the same run up to its first plateau, then at least `patience` more epochs at a
    # tenth of the step, from the best weights; it still ends on the best held-out loss it saw.
    torch.manual_seed(0)
    body = build("relu64x64", 4)
    cut = train_module(body, X, y, batch_size=32, learning_rate=1e-2, seed=5, epochs=20, patience=3, decays=1)
    assert cut.heldout_curve[: len(done.heldout_curve)] == pytest.approx(done.heldout_curve, rel=1e-6)
    assert cut.n_updates >= done.n_updates + 3 * per_epoch
    assert cut.capped or cut.n_updates - cut.best_update >= 3 * per_epoch  # in 20 epochs it may still improve
    with torch.no_grad():
        kept = float(nn.BCEWithLogitsLoss()(body(X[held]), y[held]))
    assert kept == pytest.approx(min(cut.heldout_curve), rel=1e-5)
    capped = train_module(
        build("relu8", 4),
        X,
        y,
        batch_size=32,
        learning_rate=1e-3,
        seed=0,
        epochs=2,
        patience=None,
    )
    assert capped.capped and capped.n_updates == 2 * -(-2000 // 32) and not capped.heldout_curve


def test_engine_mlp_is_deterministic_per_seed():
    X, y = _field(800, 2)
    fits = [
        TorchMLP((16, 16), "tanh", 1e-4, 1e-2, batch_size=64, epochs=20, patience=5, seed=s).fit(X, y)
        for s in (7, 7, 8)
    ]
    assert all(np.array_equal(a, b) for a, b in zip(fits[0].mlp_.coefs_, fits[1].mlp_.coefs_))
    assert not np.array_equal(fits[0].mlp_.coefs_[0], fits[2].mlp_.coefs_[0])
    assert type(fits[0].mlp_).__name__ == "MLPClassifier" and [c.shape for c in fits[0].mlp_.coefs_] == [
        (3, 16),
        (16, 16),
        (16, 1),
    ]


def test_device_cuda_or_a_clear_error():
    """On a GPU machine the engine trains on CUDA, ends on the CPU and learns what the CPU run learns;
    without one, asking for CUDA is an error naming the key, and auto falls back to the CPU."""
    if not torch.cuda.is_available():
        assert resolve_device("auto") == "cpu"
        with pytest.raises(RuntimeError, match="execution.device is cuda"):
            resolve_device("cuda")
        pytest.skip("no CUDA device: the CUDA training check needs one")
    X, y = _field(4000, 3)
    Xt, yt = _field(2000, 4)
    acc = {
        d: (
            TorchMLP((51,) * 3, "relu", 1e-4, 1e-3, batch_size=200, epochs=300, patience=20, device=d)
            .fit(X, y)
            .predict(Xt)
            == yt
        ).mean()
        for d in ("cpu", "cuda")
    }
    assert abs(acc["cpu"] - acc["cuda"]) <= 0.02 and min(acc.values()) > 0.85, acc


@parametrize_with_checks([NetClassifier(net="mlp3", L=1, epochs=2, batch_size=32)])
def test_net_classifier_is_a_scikit_learn_estimator(estimator, check):
    """scikit-learn's own estimator checks (input validation, n_features_in_, unfitted errors, label
    types, binary-only with its message, pickling, ...), every one of them."""
    check(estimator)
