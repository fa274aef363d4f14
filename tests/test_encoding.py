import math

import numpy as np
import pytest

from pipeline.learning.encoding import encoded_width, feature_names, positional_encoding


def slow_gamma(theta: list[float], L: int) -> list[float]:
    """Equation (1) written out as a plain loop, one joint value at a time."""
    out = list(theta)
    for k in range(L):
        out += [math.sin(2**k * math.pi * t) for t in theta]
        out += [math.cos(2**k * math.pi * t) for t in theta]
    return out


@pytest.mark.parametrize("dof", [1, 2, 6, 7])
def test_matches_loop_for_every_L(dof):
    """Every L of 0..20 against the loop, and the width and feature names that go with it."""
    theta = np.random.default_rng(dof).uniform(-np.pi, np.pi, (5, dof))
    joints = [f"j{i}" for i in range(dof)]
    for L in range(21):
        fast = positional_encoding(theta, L)
        slow = np.array([slow_gamma(list(row), L) for row in theta])
        # both in float64; sin of 2^19 pi theta differs only by the argument's rounding
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
        assert fast.shape == (5, encoded_width(dof, L)) == (5, dof * (1 + 2 * L))
        names = feature_names(joints, L)
        assert names[:dof] == joints and len(names) == len(set(names)) == fast.shape[1]
        if L:  # the last block: cos of the highest frequency, joint by joint
            assert names[-dof:] == [f"cos(2^{L - 1} pi {j})" for j in joints]


def test_paper_width_and_L0_identity():
    assert encoded_width(6, 20) == 246  # the paper's n for L = 20
    theta = np.random.default_rng(0).uniform(-3, 3, (4, 6))
    np.testing.assert_array_equal(positional_encoding(theta, 0), theta)


def test_block_order_and_dtype():
    X = positional_encoding(np.array([[0.25, 0.5]]), 1, dtype=np.float32)
    assert X.dtype == np.float32
    np.testing.assert_allclose(X[0], [0.25, 0.5, np.sin(np.pi / 4), 1.0, np.cos(np.pi / 4), 0.0], atol=1e-7)
    assert feature_names(["a", "b"], 1) == [
        "a",
        "b",
        "sin(2^0 pi a)",
        "sin(2^0 pi b)",
        "cos(2^0 pi a)",
        "cos(2^0 pi b)",
    ]


def test_batch_shapes_are_kept():
    theta = np.zeros((2, 3, 6))
    assert positional_encoding(theta, 2).shape == (2, 3, 30)


@pytest.mark.parametrize("bad", [-1, 1.5, "2", True, None])
def test_bad_L_raises(bad):
    with pytest.raises(ValueError, match="L must be a non-negative integer"):
        positional_encoding(np.zeros((1, 6)), bad)
    with pytest.raises(ValueError):
        encoded_width(6, bad)
