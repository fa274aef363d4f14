"""A learned self-collision checker a planner can use: an exported ONNX model (encoding inside) and its
JSON card, with a safe default threshold, input checks, gradients for PyTorch models, a compiled forward
pass for the MLPs and networks (pipeline.deployment.compiled), and a cascade in front of the compiled
exact checker (Pinocchio + coal on the labels' precise model): the model answers where it is sure and
asks coal in between; in verified mode coal confirms every configuration the model calls free.

Card fields (written by the export stage): robot, urdf, urdf_sha256, packages, joints, ranges
{joint: [lo, hi]}, allowed_collision_matrix (of the labels' precise model), L, frequencies, family,
model, test metrics, thresholds {safe, default, cascade_high, ...}, versions. Beside `<name>.onnx` and
`<name>.card.json`, `<name>.pt` (TorchScript, float64 logit) where the model has a gradient, and
`<name>.layers.npz` (the compiled forward pass's program) for the MLPs and networks.
"""

from __future__ import annotations

import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.deployment.card import CARD_SUFFIX, read_card
from pipeline.engine.errors import PipelineError

MODES = ("model", "cascade", "verified")
ENGINES = ("auto", "compiled", "onnx")


def exact_checker(card: dict[str, Any] | str | Path, purpose: str = "the exact checker"):
    """The compiled exact checker (Pinocchio FK + coal, pipeline.labelling.fast_exact.FastChecker) of the
    robot a model card describes: its URDF (whose sha256 must match the card's), joints, ranges and the
    labels' allowed-collision matrix on the precise model: the labels themselves. `card`: the card, or
    the path of it or of its model."""
    from pipeline.labelling.collision import AllowedCollisionMatrix
    from pipeline.labelling.fast_exact import FastChecker
    from pipeline.labelling.robot import load_robot

    card = card if isinstance(card, dict) else read_card(card)
    joints = list(card["joints"])
    robot = load_robot(
        card["urdf"], joints, {j: tuple(r) for j, r in card["ranges"].items()}, card["packages"]
    )
    if robot.source_hashes()["urdf"] != card["urdf_sha256"]:
        raise PipelineError(
            f"{card['urdf']}: not the URDF the model was trained on (sha256 differs from "
            f"the card's); {purpose} needs that robot"
        )
    return FastChecker(robot, "precise", AllowedCollisionMatrix.from_json(card["allowed_collision_matrix"]))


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
        Collision iff p >= threshold ("model"), or the cascade's low threshold ("cascade": free below
        it); the card's safe threshold when None.
    mode : {"model", "cascade", "verified"}
        "cascade": collision at p >= high, free below threshold, and the compiled exact checker (coal on
        the labels' precise model) answers in between; "verified": the same with no low threshold, so the
        exact checker confirms every configuration the model does not call colliding.
    high : float, optional
        The cascade's high threshold; the card's `cascade_high` when None.
    program : pipeline.deployment.compiled.Program, optional
        The compiled forward pass; the probabilities come from it when given, else from `session`.
    exact : FastChecker, optional
        The exact checker of the cascade and verified modes (`exact_checker(card)` when None), to share one
        between several checkers of the same robot.
    """

    def __init__(
        self,
        session,
        card: dict[str, Any],
        path: Path,
        threshold: float | None = None,
        mode: str = "model",
        high: float | None = None,
        program=None,
        exact=None,
    ):
        if mode not in MODES:
            raise PipelineError(f"mode must be one of {MODES}, got {mode!r}")
        self._session, self.card, self.path, self.mode, self._program = session, card, path, mode, program
        thresholds = card["thresholds"]
        self.threshold = float(thresholds["safe"] if threshold is None else threshold)
        if mode == "verified":
            self.threshold = 0.0
        self.high = float(thresholds.get("cascade_high", 1.0) if high is None else high)
        self.joints = list(card["joints"])
        self._lo = np.array([card["ranges"][j][0] for j in self.joints])
        self._hi = np.array([card["ranges"][j][1] for j in self.joints])
        # joints sampled over a whole turn: a query is wrapped into that window before the encoding
        # (theta + 2 pi is the same pose, but sin(2^k pi theta) is not 2 pi-periodic)
        self.wrapped = (self._hi - self._lo) >= 2 * np.pi - 1e-9
        window = np.stack([self._lo, self._hi, self.wrapped.astype(float)])
        self._call = None if program is None else program.caller(window)  # checks + wrapping + pass
        self._logit = None  # TorchScript module, loaded on the first gradient()
        self._exact = None if mode == "model" else exact or exact_checker(card, f"the {mode} mode")
        self.answered = self.asked = 0  # configurations checked, and of those passed on to the exact checker

    @property
    def engine(self) -> str:
        """Where the probabilities come from: "compiled" (numba) or "onnx" (ONNX Runtime)."""
        return "onnx" if self._program is None else "compiled"

    @classmethod
    def load(
        cls,
        path: str | Path,
        threshold: float | None = None,
        mode: str = "model",
        threads: int = 1,
        engine: str = "auto",
        high: float | None = None,
        exact=None,
    ) -> "LearnedChecker":
        """Read `<name>.onnx` and `<name>.card.json` beside it (and `<name>.layers.npz` for the compiled
        engine); a missing or corrupt file is named.

        Parameters
        ----------
        path : str or Path
            The ONNX file or its card.
        threshold : float, optional
            Collision iff p >= threshold (the cascade's low threshold); the card's safe one when None.
        mode : {"model", "cascade", "verified"}
            See the class.
        threads : int
            ONNX Runtime's intra- and inter-op threads.
        engine : {"auto", "compiled", "onnx"}
            "auto": compiled where the program file exists (the MLPs and networks), else ONNX Runtime.
        high : float, optional
            The cascade's high threshold; the card's when None.
        exact : FastChecker, optional
            The cascade's exact checker, shared (see the class); built from the card when None.

        Returns
        -------
        LearnedChecker

        Raises
        ------
        PipelineError
            When a file is missing, the card is not JSON or the ONNX model does not load.
        """
        import onnxruntime as ort

        from pipeline.deployment import compiled

        if engine not in ENGINES:
            raise PipelineError(f"engine must be one of {ENGINES}, got {engine!r}")
        path = Path(path)
        card = read_card(path)
        stem = path.name.removesuffix(".onnx").removesuffix(CARD_SUFFIX)
        onnx_path, program_path = (path.with_name(stem + s) for s in (".onnx", compiled.SUFFIX))
        for p in (onnx_path,) + ((program_path,) if engine == "compiled" else ()):
            if not p.is_file():
                raise PipelineError(f"model file not found: {p}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = threads
        try:
            session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for a corrupt file
            raise PipelineError(f"{onnx_path}: not a loadable ONNX model ({exc})") from None
        program = None
        if engine != "onnx" and program_path.is_file():
            try:
                program = compiled.Program.load(program_path)
            except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
                raise PipelineError(f"{program_path}: not a readable compiled program ({exc})") from None
        return cls(session, card, onnx_path, threshold, mode, high, program, exact)

    def _validate(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(q as (n, dof) float64, joints of a whole-turn window wrapped into it, outside-range flags);
        raises naming the problem. Kept to a few numpy calls: a planner pays it on every check."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != len(self.joints):
            raise PipelineError(
                f"q must have shape (n, {len(self.joints)}) for joints {self.joints}, got {q.shape}"
            )
        if not np.isfinite(q).all():
            row, col = np.argwhere(~np.isfinite(q))[0]
            raise PipelineError(
                f"q row {row}, joint {self.joints[col]!r}: not a finite number ({q[row, col]})"
            )
        w = self.wrapped
        if w.all():  # every joint wraps (the UR5e's): nothing can lie outside
            return self._lo + np.mod(q - self._lo, 2 * np.pi), np.zeros(len(q), bool)
        if w.any():
            q = np.where(w, self._lo + np.mod(q - self._lo, 2 * np.pi), q)
        outside = ((q < self._lo) | (q > self._hi)).any(axis=1)
        if outside.any():
            warnings.warn(
                f"{int(outside.sum())} of {len(q)} configurations lie outside the sampling "
                f"ranges the model was trained on: its answer there is a guess",
                stacklevel=3,
            )
        return q, outside

    def outside_ranges(self, q: Any) -> np.ndarray:
        """(n,) bool: configurations outside the sampling ranges the model was trained on (its answer
        there is extrapolation; predict_proba and check warn about them)."""
        return self._validate(q)[1]

    def _answer(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(q validated and wrapped, (n,) float64 collision probabilities): compiled, checks and wrapping
        included, in one call; else by `_validate` and ONNX Runtime. A problem is named by `_validate`."""
        if self._call is not None:
            x = np.ascontiguousarray(q, dtype=np.float64)  # a row of a column-major table is not
            x = x[None, :] if x.ndim == 1 else x
            if x.ndim == 2 and x.shape[1] == len(self.joints):
                work, code = self._call(x)
                if code == -1:
                    return work[:, :-2], work[:, -2]
        q, _ = self._validate(q)
        if self._program is not None:
            return q, self._program.probabilities(q)
        return q, self._session.run(None, {"q": q})[0][:, 1].astype(np.float64)

    def predict_proba(self, q: Any) -> np.ndarray:
        """(n,) probability of self-collision."""
        return self._answer(q)[1]

    def asks_exact(self, p: np.ndarray) -> np.ndarray:
        """(n,) bool: the probabilities `p` for which this mode asks the exact checker."""
        if self._exact is None:
            return np.zeros(len(p), bool)
        return (p >= self.threshold) & (p < self.high)

    def check(self, q: Any) -> np.ndarray:
        """Collision decisions. "model": p >= threshold. "cascade" and "verified": collision at
        p >= high, free below the low threshold (verified: none), the exact checker in between, so in
        verified mode no collision is reported free (only false positives remain, at p >= high).

        Parameters
        ----------
        q : array_like
            (n, dof) or (dof,) radians in the card's joint order.

        Returns
        -------
        np.ndarray
            (n,) bool, True = self-collision.
        """
        q, p = self._answer(q)
        if self._exact is None:
            return p >= self.threshold
        hit, ask = p >= self.high, self.asks_exact(p)
        n_ask = int(ask.sum())
        self.answered, self.asked = self.answered + len(p), self.asked + n_ask
        if n_ask:
            hit[ask] = self._exact.check(q[ask])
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
                    f"{self.card.get('model', self.path.stem)} has no gradient (no {pt.name}): "
                    f"only the PyTorch networks and the MLPs are differentiable"
                )
            self._logit = torch.jit.load(str(pt))
        return self._logit
