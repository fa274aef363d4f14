"""A learned self-collision checker a planner can use: an exported ONNX model (encoding inside) and its
JSON card, with a safe default threshold, input checks, gradients for PyTorch models, and a verified mode
in which FCL confirms every configuration the model calls free.

Card fields (written by the export stage): robot, urdf, urdf_sha256, packages, joints, ranges
{joint: [lo, hi]}, allowed_collision_matrix (of the labels' precise model), L, frequencies, family,
model, test metrics, thresholds {safe, default, ...}, versions. Beside `<name>.onnx` and
`<name>.card.json`, `<name>.pt` (TorchScript, float64 logit) where the model has a gradient.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from pipeline.engine.errors import PipelineError

CARD_SUFFIX = ".card.json"
POOL_SUFFIX = "-pool"  # file stem suffix of a checker retrained at the paper's scale (export.pool)
MODES = ("model", "verified")


@dataclass(frozen=True)
class Threshold:
    """A decision threshold (collision iff p >= value) chosen on validation so that the one-sided
    Clopper-Pearson upper bound of the validation FN rate is at most the target, with what it costs on
    the test split."""

    value: float
    target_fnr: float
    confidence: float
    validation_collisions: int
    validation_misses: int  # collisions with p < value
    validation_fnr: float
    validation_fnr_upper: float  # one-sided Clopper-Pearson upper bound at `confidence`
    bound_met: (
        bool  # validation_fnr_upper <= target_fnr (False: too few validation collisions even at 0 misses)
    )
    test_fnr: float
    test_fnr_upper: float
    test_fpr: float


def fnr_upper_bound(misses: int, collisions: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper bound of a false-negative rate seen as misses / collisions."""
    if misses >= collisions:
        return 1.0
    return float(stats.beta.ppf(confidence, misses + 1, collisions - misses))


def safe_threshold(
    p_val: np.ndarray,
    y_val: np.ndarray,
    p_test: np.ndarray,
    y_test: np.ndarray,
    target_fnr: float,
    confidence: float = 0.95,
) -> Threshold:
    """The largest threshold whose validation misses k keep the Clopper-Pearson upper bound of the FN rate
    within `target_fnr` (a point estimate within the target is not enough: it exceeds it on test about
    half the time). Where no k does, even 0, the threshold admits no validation miss and `bound_met` is
    False; with no validation collision at all it is 0 (every configuration collides). Scored on the test
    split."""
    p_coll = np.sort(np.asarray(p_val)[np.asarray(y_val, bool)])
    n = len(p_coll)
    allowed = 0  # the bound grows with k: the largest k within the target, by bisection
    hi = n - 1
    while allowed < hi:
        mid = (allowed + hi + 1) // 2
        if fnr_upper_bound(mid, n, confidence) <= target_fnr:
            allowed = mid
        else:
            hi = mid - 1
    value = float(p_coll[allowed]) if n else 0.0  # no validation collision, no information: all collide
    misses = int(np.sum(p_coll < value))  # <= allowed: ties at the threshold count as caught
    upper = fnr_upper_bound(misses, n, confidence)
    y_test = np.asarray(y_test, bool)
    test_miss = int(np.sum(np.asarray(p_test)[y_test] < value))
    return Threshold(
        value=value,
        target_fnr=target_fnr,
        confidence=confidence,
        validation_collisions=n,
        validation_misses=misses,
        validation_fnr=misses / n if n else float("nan"),
        validation_fnr_upper=upper,
        bound_met=upper <= target_fnr,
        test_fnr=test_miss / y_test.sum(),
        test_fnr_upper=fnr_upper_bound(test_miss, int(y_test.sum()), confidence),
        test_fpr=float(np.mean(np.asarray(p_test)[~y_test] >= value)),
    )


class LearnedChecker:
    """q (n, dof) radians in the card's joint order -> collision probabilities or decisions.

    Parameters
    ----------
    session : onnxruntime.InferenceSession
        The exported model (see `load`, which builds it from a file).
    card : dict
        The model card written beside it by the export stage.
    path : Path
        The ONNX file; its TorchScript logit `<name>.pt` is looked for beside it.
    threshold : float, optional
        Collision iff p >= threshold; the card's safe threshold when None.
    mode : {"model", "verified"}
        "verified": FCL on the precise model confirms every configuration the model calls free.
    """

    def __init__(
        self, session, card: dict[str, Any], path: Path, threshold: float | None = None, mode: str = "model"
    ):
        if mode not in MODES:
            raise PipelineError(f"mode must be one of {MODES}, got {mode!r}")
        self._session, self.card, self.path, self.mode = session, card, path, mode
        self.threshold = float(card["thresholds"]["safe"] if threshold is None else threshold)
        self.joints = list(card["joints"])
        self._lo = np.array([card["ranges"][j][0] for j in self.joints])
        self._hi = np.array([card["ranges"][j][1] for j in self.joints])
        # joints sampled over a whole turn: a query is wrapped into that window before the encoding
        # (theta + 2 pi is the same pose, but sin(2^k pi theta) is not 2 pi-periodic)
        self.wrapped = (self._hi - self._lo) >= 2 * np.pi - 1e-9
        self._logit = None  # TorchScript module, loaded on the first gradient()
        self._fcl = self._robot_checker() if mode == "verified" else None

    @classmethod
    def load(
        cls, path: str | Path, threshold: float | None = None, mode: str = "model", threads: int = 1
    ) -> "LearnedChecker":
        """Read `<name>.onnx` and `<name>.card.json` beside it; a missing or corrupt file is named.

        Parameters
        ----------
        path : str or Path
            The ONNX file or its card.
        threshold : float, optional
            Collision iff p >= threshold; the card's safe threshold when None.
        mode : {"model", "verified"}
            "verified": FCL on the precise model confirms every configuration the model calls free.
        threads : int
            ONNX Runtime's intra- and inter-op threads.

        Returns
        -------
        LearnedChecker

        Raises
        ------
        PipelineError
            When a file is missing, the card is not JSON or the ONNX model does not load.
        """
        import onnxruntime as ort

        path = Path(path)
        card_path = path.with_suffix("").with_suffix(CARD_SUFFIX) if path.suffix == ".onnx" else path
        onnx_path = card_path.with_name(card_path.name.removesuffix(CARD_SUFFIX) + ".onnx")
        for p in (onnx_path, card_path):
            if not p.is_file():
                raise PipelineError(f"model file not found: {p}")
        try:
            card = json.loads(card_path.read_text())
        except json.JSONDecodeError as exc:
            raise PipelineError(f"{card_path}: not a valid model card ({exc})") from None
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = threads
        try:
            session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for a corrupt file
            raise PipelineError(f"{onnx_path}: not a loadable ONNX model ({exc})") from None
        return cls(session, card, onnx_path, threshold, mode)

    def _robot_checker(self):
        """FCL on the precise model the labels came from, with the labels' allowed-collision matrix."""
        from pipeline.labelling.collision import AllowedCollisionMatrix, SelfCollisionChecker
        from pipeline.labelling.robot import load_robot

        card = self.card
        robot = load_robot(
            card["urdf"], self.joints, {j: tuple(r) for j, r in card["ranges"].items()}, card["packages"]
        )
        if robot.source_hashes()["urdf"] != card["urdf_sha256"]:
            raise PipelineError(
                f"{card['urdf']}: not the URDF the model was trained on (sha256 differs from the card's); verified mode needs that robot"
            )
        return SelfCollisionChecker(
            robot, "precise", acm=AllowedCollisionMatrix.from_json(card["allowed_collision_matrix"])
        )

    def _validate(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(q as (n, dof) float64, joints of a whole-turn window wrapped into it, outside-range flags);
        raises naming the problem."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != len(self.joints):
            raise PipelineError(
                f"q must have shape (n, {len(self.joints)}) for joints {self.joints}, got {q.shape}"
            )
        bad = ~np.isfinite(q)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise PipelineError(
                f"q row {row}, joint {self.joints[col]!r}: not a finite number ({q[row, col]})"
            )
        if self.wrapped.any():
            w = self.wrapped
            q = q.copy()
            q[:, w] = self._lo[w] + np.mod(q[:, w] - self._lo[w], 2 * np.pi)
        outside = ((q < self._lo) | (q > self._hi)).any(axis=1)
        if outside.any():
            warnings.warn(
                f"{int(outside.sum())} of {len(q)} configurations lie outside the sampling ranges the model was trained on: its answer there is a guess",
                stacklevel=3,
            )
        return q, outside

    def outside_ranges(self, q: Any) -> np.ndarray:
        """(n,) bool: configurations outside the sampling ranges the model was trained on (its answer
        there is extrapolation; predict_proba and check warn about them)."""
        return self._validate(q)[1]

    def predict_proba(self, q: Any) -> np.ndarray:
        """(n,) probability of self-collision."""
        q, _ = self._validate(q)
        return self._session.run(None, {"q": q})[0][:, 1].astype(np.float64)

    def check(self, q: Any) -> np.ndarray:
        """Collision decisions at the threshold. In verified mode every configuration the model calls free
        is checked by FCL, so no collision is reported free (only false positives remain).

        Parameters
        ----------
        q : array_like
            (n, dof) or (dof,) radians in the card's joint order.

        Returns
        -------
        np.ndarray
            (n,) bool, True = self-collision (p >= threshold).
        """
        q, _ = self._validate(q)
        hit = self._session.run(None, {"q": q})[0][:, 1] >= self.threshold
        if self._fcl is not None and (~hit).any():
            hit[~hit] = self._fcl.check(q[~hit])
        return hit

    def gradient(self, q: Any) -> np.ndarray:
        """(n, dof) derivative of the collision logit with respect to q (radians, encoding included), for
        gradient-based planners: the PyTorch networks and the MLPs have one."""
        import torch

        q, _ = self._validate(q)
        x = torch.as_tensor(q).clone().requires_grad_(True)
        self.logit()(x).sum().backward()
        return x.grad.numpy()

    def logit(self):
        """The TorchScript module q (n, dof) float64 radians -> (n,) collision logit (encoding inside),
        for gradient-based planners and repair; the model calls q colliding when its logit is at least
        the logit of `threshold`."""
        import torch

        if self._logit is None:
            pt = self.path.with_suffix(".pt")
            if not pt.is_file():
                raise PipelineError(
                    f"{self.card.get('model', self.path.stem)} has no gradient (no {pt.name}): only the PyTorch networks and the MLPs are differentiable"
                )
            self._logit = torch.jit.load(str(pt))
        return self._logit
