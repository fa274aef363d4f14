"""A self-collision checker inside a motion planner: OMPL's RRTConnect and path simplification with
pluggable state and edge validators, and a fine re-check of every returned path (the gradient's uses:
pipeline.deployment.repair and trajopt; the per-checker summary: plan_summaries).

A check is a function (n, dof) radians -> (n,) bool, True = self-collision. A `Validator` answers the
planner either one state at a time (OMPL's default motion validation interpolates each edge and asks
every state alone) or per edge, all of an edge's states in one batched call.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields
from typing import Callable

import numpy as np

from pipeline.engine.errors import PipelineError

# plans.csv's reason: start or goal called colliding, nothing planned
ENDPOINTS_REJECTED = "endpoints_rejected"
TIME_LIMIT = "time_limit"  # plans.csv's reason: no path within the time limit
Check = Callable[[np.ndarray], np.ndarray]  # (n, dof) radians -> (n,) bool, True = self-collision
Logit = Callable  # torch (n, dof) float64 -> (n,) collision logit (an exported TorchScript module)


@dataclass(frozen=True)
class ValidatorId:
    """Which checker a validator asks, and how: plans.csv's and planning.csv's columns of these names, and
    `key`, the row's id there. Rows are found by these fields, never by a label; pipeline.report.names
    makes the labels."""

    # "fcl" | "fcl_simplified" (the labels' Python path) | "coal" (compiled, precise) | "learned"
    checker: str
    batched: bool  # True: all of an edge's states in one call; False: one state a call (OMPL's default)
    model: str = ""  # the learned model's name; "" for the exact checkers
    # a learned model: "alone" (its safe threshold), "verified" or "cascade" (in front of coal, per state),
    # "first" (on edges at planning.first_threshold, coal confirming every edge it calls free)
    role: str = ""

    @property
    def key(self) -> str:
        """The row's id in plans.csv and planning.csv (and in paths.npz's keys)."""
        return ":".join(
            filter(None, (self.checker, self.model, self.role, "edges" if self.batched else "states"))
        )

    def columns(self) -> dict:
        """plans.csv's and planning.csv's id columns of this validator."""
        return {"validator": self.key} | asdict(self)


FCL_EDGES = ValidatorId("fcl", batched=True)  # FCL's Python path at its best: what learned-first races
COAL_STATES = ValidatorId("coal", batched=False)  # the same labels in C++ (pipeline.labelling.fast_exact)
ID_COLUMNS = ["validator", *(f.name for f in fields(ValidatorId))]  # ValidatorId.columns()'s names


class Meter:
    """A check that counts its calls, the configurations it answered and the seconds it took, and how
    many of those calls (and seconds) flagged a collision."""

    def __init__(self, check: Check):
        self.check, self.calls, self.configs, self.seconds = check, 0, 0, 0.0
        self.hit_calls, self.hit_seconds = 0, 0.0

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """The wrapped check's answer for q, (n, dof) radians -> (n,) bool, its call and time counted."""
        t = time.perf_counter()
        out = np.asarray(self.check(q), bool)
        dt = time.perf_counter() - t
        self.seconds += dt
        self.calls += 1
        self.configs += len(q)
        if out.any():
            self.hit_calls += 1
            self.hit_seconds += dt
        return out

    def snapshot(self) -> tuple[int, int, float]:
        """(calls, configurations, seconds) so far."""
        return self.calls, self.configs, self.seconds


@dataclass
class Validator:
    """How a planner asks a checker. `state` answers single states (the planner's samples, and every
    interpolated state when `edge` is None: OMPL's default); `edge`, when given, answers the states of
    an edge (start excluded) in one call and returns True when the edge collides. Every check either
    uses is wrapped in a Meter listed in `meters`, so the checker's time and calls are known."""

    id: ValidatorId
    state: Check
    edge: Check | None = None  # (k, dof) states of one edge -> (1,) bool, True = the edge collides
    meters: list[Meter] = field(default_factory=list)
    passed_on: Callable[[], float] | None = None  # share of the states asked that a cascade passed to coal

    @classmethod
    def per_state(cls, id: ValidatorId, check: Check) -> "Validator":
        """A Validator answering every state, interpolated edge states included, one at a time by
        `check` (OMPL's default motion validation)."""
        m = Meter(check)
        return cls(id, m, None, [m])

    @classmethod
    def per_edge(
        cls, id: ValidatorId, state: Check, edge_any: Check, confirm: Check | None = None
    ) -> "Validator":
        """Single states by `state`; an edge collides when `edge_any` flags any of its states, and, when
        `confirm` is given (FCL), an edge `edge_any` accepts is accepted only if `confirm` flags none."""
        ms, me = Meter(state), Meter(edge_any)
        meters = [ms, me]
        mc = None
        if confirm is not None:
            mc = Meter(confirm)
            meters.append(mc)

        def edge(q: np.ndarray) -> np.ndarray:
            hit = bool(me(q).any())
            if not hit and mc is not None:
                hit = bool(mc(q).any())
            return np.array([hit])

        return cls(id, ms, edge, meters)

    def edge_stats(self) -> dict[str, float]:
        """Over every edge asked so far: how many, the share the first edge check flagged as colliding
        and the share of its seconds those took, and (with a confirming check) how many edges it
        passed on to the confirmation; for a cascade, the share of states it passed on to coal."""
        out = {} if self.passed_on is None else {"states_passed_to_coal": self.passed_on()}
        if self.edge is None:
            return out
        first = self.meters[1]
        out |= {
            "edges": first.calls,
            "edges_flagged": first.hit_calls / max(first.calls, 1),
            "flagged_time_share": first.hit_seconds / max(first.seconds, 1e-12),
        }
        if len(self.meters) > 2:
            out["edges_confirmed"] = self.meters[2].calls
        return out

    def totals(self) -> tuple[int, int, float]:
        """(calls, configurations, seconds) over every check of this validator so far."""
        parts = [m.snapshot() for m in self.meters]
        return sum(p[0] for p in parts), sum(p[1] for p in parts), sum(p[2] for p in parts)


def edge_states(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """The states OMPL's discrete motion validation checks on the straight edge a -> b: n = ceil(|b - a|
    / resolution) equal steps (Euclidean joint-space distance), a excluded, b included."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))
    return a + (np.arange(1, n + 1) / n)[:, None] * (b - a)


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Every waypoint of `path` (m, dof) plus states between them so that no joint moves more than
    `step` rad between neighbours (the fine re-check's resolution)."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(float(np.abs(b - a).max()) / step))
        out.append(a + (np.arange(1, n + 1) / n)[:, None] * (b - a))
    return np.concatenate(out)


def path_length(path: np.ndarray) -> float:
    """Joint-space (Euclidean) length of a piecewise-linear path."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


@dataclass(frozen=True)
class Recheck:
    """recheck()'s verdict on one path: whether the fine re-check found any collision, how many
    densified states collide and the worst penetration (rad, joint space)."""

    collides: bool
    colliding_states: int  # of the densified path
    penetration: float  # joint-space length of the longest stretch of the path inside collision


def recheck(path: np.ndarray, check: Check, step: float) -> Recheck:
    """The path re-checked by `check` (FCL on the precise model) every `step` rad per joint. The
    penetration is the joint-space length of its longest run of colliding states (each state standing
    for the half-steps to its neighbours)."""
    dense = densify(path, step)
    hit = np.asarray(check(dense), bool)
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    share = np.zeros(len(dense))  # path length each state stands for
    share[:-1] += seg / 2
    share[1:] += seg / 2
    worst = run = 0.0
    for h, s in zip(hit, share):
        run = run + s if h else 0.0
        worst = max(worst, run)
    return Recheck(bool(hit.any()), int(hit.sum()), float(worst))


def draw_queries(
    check: Check,
    lower: np.ndarray,
    upper: np.ndarray,
    n: int,
    radius: float,
    resolution: float,
    seed: int,
    max_draws: int = 200_000,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """n (start, goal) pairs that `check` calls free: starts uniform in [lower, upper], each goal uniform
    within `radius` rad per joint of its start (inside the ranges), and the straight edge between them
    colliding, so the planner has work to do. Raises PipelineError naming the draw count when the robot
    leaves too few."""
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    drawn = 0
    while len(out) < n:
        if drawn >= max_draws:
            raise PipelineError(
                f"planning: only {len(out)} of {n} queries (free start and goal, colliding "
                f"straight edge) in {drawn} draws"
            )
        a = rng.uniform(lower, upper, size=(256, len(lower)))
        b = np.clip(a + rng.uniform(-radius, radius, size=a.shape), lower, upper)
        drawn += 2 * len(a)
        free = ~np.asarray(check(a), bool) & ~np.asarray(check(b), bool)
        for s, g in zip(a[free], b[free]):
            if len(out) < n and np.asarray(check(edge_states(s, g, resolution)), bool).any():
                out.append((s, g))
    return out


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """One plan() query: whether it was solved, planning and simplification seconds and the checker's
    seconds within each, the validity calls and configurations asked, and the raw and simplified paths."""

    solved: bool  # an exact solution within the time limit
    plan_seconds: float
    simplify_seconds: float
    checker_plan_seconds: float
    checker_simplify_seconds: float
    calls: int  # validity calls (states and edges) during planning and simplification
    configurations: int  # configurations the checkers answered
    raw: np.ndarray  # (m, dof) the planner's path; empty when not solved
    simplified: np.ndarray


def _ompl():
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    return ob, og, ou


def seed_ompl(seed: int) -> None:
    """Seed OMPL's random numbers (before its first planner: later seeds are ignored by OMPL)."""
    _, _, ou = _ompl()
    ou.RNG.setSeed(seed)


def _edge_validator(ob, si, validator: Validator, as_array, resolution: float):
    """An OMPL MotionValidator answering each edge with the validator's batched `edge` check."""

    class EdgeValidator(ob.MotionValidator):
        """OMPL's motion validator for batched edges: the validator's `edge` check answers a whole
        edge in one call."""

        def checkMotion(self, s1, s2, *last_valid):
            """Called by OMPL for each edge s1 -> s2 it wants validated; True when the edge is free.
            Raises PipelineError when OMPL asks for the edge's last valid state."""
            if last_valid:
                raise PipelineError(
                    "planning: the planner asked for the last valid state of an edge, which "
                    "batched validators do not give"
                )
            return not bool(validator.edge(edge_states(as_array(s1), as_array(s2), resolution))[0])

    return EdgeValidator(si)


def _setup(validator: Validator, start, goal, lower, upper, resolution: float):
    """(OMPL SimpleSetup with RRTConnect from start to goal in the box, state -> array, the OMPL objects
    it uses, which the caller holds until it is done planning)."""
    ob, og, _ = _ompl()
    dof = len(start)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i in range(dof):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    as_array = lambda s: np.array([s[i] for i in range(dof)])  # noqa: E731
    ss.setStateValidityChecker(lambda s: not bool(validator.state(as_array(s)[None])[0]))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    motion = _edge_validator(ob, si, validator, as_array, resolution) if validator.edge is not None else None
    if motion is not None:
        si.setMotionValidator(motion)
    s, g = space.allocState(), space.allocState()
    for i in range(dof):
        s[i], g[i] = float(start[i]), float(goal[i])
    ss.setStartAndGoalStates(s, g)
    ss.setPlanner(og.RRTConnect(si))
    return ss, as_array, (space, motion, s, g)


def plan(
    validator: Validator,
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    resolution: float,
    time_limit: float,
    simplify_limit: float,
) -> PlanResult:
    """RRTConnect from start to goal, then OMPL's path simplification, each timed apart.

    Parameters
    ----------
    validator : Validator
        How the planner asks the checker: one state at a time, or whole edges in one call.
    start, goal : np.ndarray
        (dof,) radians, both free by the validator.
    lower, upper : np.ndarray
        (dof,) the box the planner samples in.
    resolution : float
        Joint-space distance (rad) between the states checked along an edge.
    time_limit : float
        Seconds RRTConnect may plan.
    simplify_limit : float
        Seconds the simplification may take at most.

    Returns
    -------
    PlanResult
        Whether an exact solution was found, the planning and simplification seconds and the checker's
        share of each, the validity calls and configurations, and the raw and simplified paths.
    """
    ss, as_array, _held = _setup(validator, start, goal, lower, upper, resolution)
    before = validator.totals()
    ss.solve(time_limit)
    solved = bool(ss.haveExactSolutionPath())
    after_plan = validator.totals()
    raw = simplified = np.empty((0, len(start)))
    simplify_seconds = 0.0
    if solved:
        raw = np.array([as_array(x) for x in ss.getSolutionPath().getStates()])
        ss.simplifySolution(simplify_limit)
        simplify_seconds = float(ss.getLastSimplificationTime())
        simplified = np.array([as_array(x) for x in ss.getSolutionPath().getStates()])
    after = validator.totals()
    return PlanResult(
        solved=solved,
        plan_seconds=float(ss.getLastPlanComputationTime()),
        simplify_seconds=simplify_seconds,
        checker_plan_seconds=after_plan[2] - before[2],
        checker_simplify_seconds=after[2] - after_plan[2],
        calls=after[0] - before[0],
        configurations=after[1] - before[1],
        raw=raw,
        simplified=simplified,
    )
