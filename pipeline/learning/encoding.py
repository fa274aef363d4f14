"""NeRF positional encoding of joint angles, the paper's equation (1).

gamma(theta) = (theta, sin(2^0 pi theta), cos(2^0 pi theta), ..., sin(2^(L-1) pi theta), cos(2^(L-1) pi theta)),
each block holding all dof values in joint order, so the width is dof * (1 + 2L) (equation (2) for dof = 6).
"""

from __future__ import annotations

import numbers
from typing import Sequence

import numpy as np
import numpy.typing as npt


def _check_L(L: int) -> int:
    if isinstance(L, bool) or not isinstance(L, numbers.Integral) or L < 0:
        raise ValueError(f"L must be a non-negative integer, got {L!r}")
    return int(L)


def encoded_width(dof: int, L: int) -> int:
    """Number of encoded features.

    Parameters
    ----------
    dof
        Number of joint angles (a positive integer).
    L
        Number of frequency bands (a non-negative integer).

    Returns
    -------
    int
        dof * (1 + 2L).
    """
    if isinstance(dof, bool) or not isinstance(dof, numbers.Integral) or dof < 1:
        raise ValueError(f"dof must be a positive integer, got {dof!r}")
    return int(dof) * (1 + 2 * _check_L(L))


def frequencies(L: int, dof: int | None = None) -> np.ndarray:
    """The paper's frequencies 2^k pi for k = 0..L-1.

    Parameters
    ----------
    L
        Number of frequency bands (a non-negative integer).
    dof
        None, or the number of joints: then one column per joint (the layout of a network's or an ONNX
        graph's frequency matrix).

    Returns
    -------
    numpy.ndarray
        float64, shape (L,), or (L, dof) with `dof`.
    """
    f = (2.0 ** np.arange(_check_L(L))) * np.pi
    return f if dof is None else np.repeat(f[:, None], dof, axis=1)


def positional_encoding(theta: npt.ArrayLike, L: int, dtype: npt.DTypeLike = None) -> np.ndarray:
    """Encode joint angles with the paper's equation (1).

    Parameters
    ----------
    theta
        Joint angles in radians, shape (..., dof).
    L
        Number of frequency bands (a non-negative integer); 0 returns theta unchanged (as `dtype`).
    dtype
        Output type; None: float64 for integer input, else theta's float type. The pipeline passes
        float32 to halve memory at the paper's size (the encoding itself is computed in float64).

    Returns
    -------
    numpy.ndarray
        Shape (..., dof * (1 + 2L)): theta, then per band k the dof sines, then the dof cosines of
        2^k pi theta.

    Raises
    ------
    ValueError
        A negative or non-integer L, or a scalar theta.
    """
    L = _check_L(L)
    theta = np.asarray(theta)
    if theta.ndim < 1:
        raise ValueError("theta must have shape (..., dof), got a scalar")
    if dtype is None:
        dtype = theta.dtype if theta.dtype.kind == "f" else np.float64
    # Always compute in float64: 2^19 pi theta loses all its fractional digits in float32.
    theta = theta.astype(np.float64, copy=False)
    if L == 0:
        return theta.astype(dtype, copy=True)
    angles = theta[..., None, :] * frequencies(L)[:, None]  # (..., L, dof)
    pairs = np.stack([np.sin(angles), np.cos(angles)], axis=-2)  # (..., L, 2, dof)
    flat = pairs.reshape(*theta.shape[:-1], 2 * L * theta.shape[-1])
    return np.concatenate([theta, flat], axis=-1).astype(dtype, copy=False)


def feature_names(joint_names: Sequence[str], L: int) -> list[str]:
    """Column names of positional_encoding's output, e.g. 'sin(2^0 pi elbow_joint)'."""
    names = list(joint_names)
    for k in range(_check_L(L)):
        names += [f"sin(2^{k} pi {j})" for j in joint_names]
        names += [f"cos(2^{k} pi {j})" for j in joint_names]
    return names
