"""A self-collision checker inside a motion planner: OMPL's RRTConnect and path simplification with
pluggable state and edge validators, a fine re-check of every returned path, and two uses of a learned
checker's gradient (repairing colliding configurations, CHOMP-style trajectory optimisation).

A check is a function (n, dof) radians -> (n,) bool, True = self-collision. A `Validator` answers the
planner either one state at a time (OMPL's default motion validation interpolates each edge and asks
every state alone) or per edge, all of an edge's states in one batched call.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from pipeline.engine.errors import PipelineError

ENDPOINTS_REJECTED = "start or goal called colliding"  # why a query failed before planning
FCL_STATES = "FCL precise, per state"  # OMPL's default validation with the ground truth
FCL_EDGES = (
    "FCL precise, batched edges"  # FCL's Python path at its best: what the learned-first validator races
)
COAL_STATES = "coal precise (compiled), per state"  # the same labels in C++ (pipeline.labelling.fast_exact)
FIRST_ON_EDGES = "first on batched edges"  # in the name of the learned-first edge validator
DESCENT_PREFIX = "gradient descent ("  # repair.csv's method of descent on a model's logit: "<this><model>)"
Check = Callable[[np.ndarray], np.ndarray]  # (n, dof) radians -> (n,) bool, True = self-collision
SHARPNESS = 4.0  # beta of the trajectory cost's softplus (per logit unit)
Logit = Callable  # torch (n, dof) float64 -> (n,) collision logit (an exported TorchScript module)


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

    name: str
    state: Check
    edge: Check | None = None  # (k, dof) states of one edge -> (1,) bool, True = the edge collides
    meters: list[Meter] = field(default_factory=list)
    passed_on: Callable[[], float] | None = None  # share of the states asked that a cascade passed to coal

    @classmethod
    def per_state(cls, name: str, check: Check) -> "Validator":
        """A Validator answering every state, interpolated edge states included, one at a time by
        `check` (OMPL's default motion validation)."""
        m = Meter(check)
        return cls(name, m, None, [m])

    @classmethod
    def per_edge(cls, name: str, state: Check, edge_any: Check, confirm: Check | None = None) -> "Validator":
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

        return cls(name, ms, edge, meters)

    def edge_stats(self) -> dict[str, float]:
        """Over every edge asked so far: how many, the share the first edge check flagged as colliding
        and the share of its seconds those took, and (with a confirming check) how many edges it
        passed on to the confirmation; for a cascade, the share of states it passed on to coal."""
        out = {} if self.passed_on is None else {"states passed to coal": self.passed_on()}
        if self.edge is None:
            return out
        first = self.meters[1]
        out |= {
            "edges": first.calls,
            "edges flagged": first.hit_calls / max(first.calls, 1),
            "flagged time share": first.hit_seconds / max(first.seconds, 1e-12),
        }
        if len(self.meters) > 2:
            out["edges confirmed"] = self.meters[2].calls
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
                f"planning: only {len(out)} of {n} queries (free start and goal, colliding straight edge) in {drawn} draws"
            )
        a = rng.uniform(lower, upper, size=(256, len(lower)))
        b = np.clip(a + rng.uniform(-radius, radius, size=a.shape), lower, upper)
        drawn += 2 * len(a)
        free = ~np.asarray(check(a), bool) & ~np.asarray(check(b), bool)
        for s, g in zip(a[free], b[free]):
            if len(out) < n and np.asarray(check(edge_states(s, g, resolution)), bool).any():
                out.append((s, g))
    return out


@dataclass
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
                    "planning: the planner asked for the last valid state of an edge, which batched validators do not give"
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
        solved,
        float(ss.getLastPlanComputationTime()),
        simplify_seconds,
        after_plan[2] - before[2],
        after[2] - after_plan[2],
        after[0] - before[0],
        after[1] - before[1],
        raw,
        simplified,
    )


def summarise_plans(plans: pd.DataFrame) -> pd.DataFrame:
    """Per checker (plans.csv of the planning stage): success rate, planning time over the solved
    queries (median, p90), the checker's share of it, calls, path lengths and the fine re-check's
    colliding share and worst penetration."""
    solved_columns = [
        "plan_s",
        "simplify_s",
        "checker_plan_s",
        "calls",
        "configurations",
        "length_raw",
        "length_simplified",
        "collides",
        "penetration",
    ]
    plans = plans.reindex(
        columns=[*plans.columns, *(c for c in solved_columns if c not in plans)]
    )  # absent when no query was tried or solved
    rows = []
    for (name, kind), g in plans.groupby(["checker", "kind"], sort=False):
        s = g[g.solved]
        rows.append(
            {
                "checker": name,
                "kind": kind,
                "queries": len(g),
                "success": g.solved.mean(),
                "endpoints rejected": int((g.reason == ENDPOINTS_REJECTED).sum()),
                "plan median [s]": s.plan_s.median(),
                "plan p90 [s]": s.plan_s.quantile(0.9),
                "simplify median [s]": s.simplify_s.median(),
                "checker share": s.checker_plan_s.sum() / max(s.plan_s.sum(), 1e-12),
                "calls median": s.calls.median(),
                "configurations median": s.configurations.median(),
                "length raw": s.length_raw.median(),
                "length simplified": s.length_simplified.median(),
                "colliding paths": s.collides.astype(float).mean(),
                "worst penetration [rad]": s.penetration.max(),
            }
        )
    return pd.DataFrame(rows)


def speedup(plans: pd.DataFrame, fast: str, slow: str) -> tuple[float, int]:
    """(median planning time of `slow` over that of `fast` on the queries both solved, their count)."""
    solved = plans[plans.solved.astype(bool)]
    # reindex: a checker that solved no query has no column (the Unitree Z1's learned-first validator)
    t = solved.pivot(index="query", columns="checker", values="plan_s").reindex(columns=[fast, slow]).dropna()
    return (float(t[slow].median() / t[fast].median()) if len(t) else float("nan")), len(t)


def logit_threshold(p: float) -> float:
    """The logit of a probability threshold (the model calls q free when its logit is below it)."""
    p = min(max(p, 1e-12), 1 - 1e-12)
    return math.log(p) - math.log1p(-p)


@dataclass(frozen=True)
class Repair:
    """repair()'s outcome per configuration: where the descent ended, whether the model calls it free
    (below the target logit) and how many gradient steps it took."""

    q: np.ndarray  # (n, dof) repaired configurations
    model_free: np.ndarray  # (n,) bool: the model calls it free with the margin
    steps: np.ndarray  # (n,) gradient steps taken


def repair(
    logit: Logit,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    target: float,
    step: float,
    max_steps: int,
) -> Repair:
    """Gradient descent on the collision logit from each configuration of q0, in steps of `step` rad
    along the normalised gradient, kept inside [lower, upper], until its logit is below `target` or
    `max_steps` steps are spent (then it fails cleanly: model_free False)."""
    import torch

    q = torch.as_tensor(np.array(q0, np.float64))
    lo, hi = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
    steps = torch.zeros(len(q), dtype=torch.int64)
    for _ in range(max_steps):
        x = q.clone().requires_grad_(True)
        z = logit(x)
        active = z.detach() >= target
        if not active.any():
            break
        (grad,) = torch.autograd.grad(z.sum(), x)
        norm = grad.norm(dim=1, keepdim=True).clamp_min(1e-12)
        move = active[:, None] * step * grad / norm
        q = torch.minimum(torch.maximum(q - move, lo), hi)
        steps += active.long()
    with torch.no_grad():
        free = (logit(q) < target).numpy()
    return Repair(q.numpy(), free, steps.numpy())


def repair_confirmed(
    logit: Logit,
    check: Check,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    threshold_logit: float,
    margin: float,
    step: float,
    max_steps: int,
    rounds: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """repair() with `check` (FCL) confirming each result: a configuration the model calls free but FCL
    does not is descended again with the margin doubled, up to `rounds` rounds. Returns (q, confirmed
    free, gradient steps)."""
    q, ok, steps = np.array(q0, np.float64), np.zeros(len(q0), bool), np.zeros(len(q0), np.int64)
    todo = np.arange(len(q0))
    for r in range(rounds):
        res = repair(logit, q[todo], lower, upper, threshold_logit - margin * 2**r, step, max_steps)
        q[todo], steps[todo] = res.q, steps[todo] + res.steps
        done = np.zeros(len(todo), bool)
        if res.model_free.any():
            done[res.model_free] = ~np.asarray(check(res.q[res.model_free]), bool)
        ok[todo[done]] = True
        todo = todo[res.model_free & ~done]  # the model reached free but FCL disagrees: push further
        if not len(todo):
            break
    return q, ok, steps


def rejection_repair(
    check: Check,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    radius: float,
    growth: float,
    max_radius: float,
    samples: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The baseline: per configuration, `samples` uniform draws in the box q0 +- r (within the ranges),
    r = radius, radius * growth, ... up to max_radius; the nearest draw `check` calls free wins.
    Returns (q, found)."""
    rng = np.random.default_rng(seed)
    q, found = np.array(q0, np.float64), np.zeros(len(q0), bool)
    r = radius
    while r <= max_radius and not found.all():
        for i in np.flatnonzero(~found):
            cand = np.clip(q0[i] + rng.uniform(-r, r, size=(samples, q0.shape[1])), lower, upper)
            free = cand[~np.asarray(check(cand), bool)]
            if len(free):
                q[i] = free[np.argmin(np.linalg.norm(free - q0[i], axis=1))]
                found[i] = True
        r *= growth
    return q, found


@dataclass(frozen=True)
class Trajectory:
    """optimise_path()'s outcome: the path with its endpoints, whether the model calls every densified
    interior state free, and the Adam iterations taken."""

    path: np.ndarray  # (waypoints + 2, dof), start and goal included
    model_free: bool  # every densified state below the target logit
    iterations: int


def optimise_path(
    logit: Logit,
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    waypoints: int,
    subdivisions: int,
    target: float,
    smoothness: float,
    learning_rate: float,
    iterations: int,
) -> Trajectory:
    """CHOMP-style optimisation of the straight path start -> goal: `waypoints` interior points moved by
    Adam on a sharp softplus(logit - target) summed over the path (each segment cut in `subdivisions`) plus
    `smoothness` times the sum of squared segment lengths; stops once the model calls every state of
    the path between the fixed endpoints free (logit below target) or after `iterations`."""
    import torch

    s, g = (torch.as_tensor(np.asarray(v, np.float64)) for v in (start, goal))
    lo, hi = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
    t = torch.linspace(0, 1, waypoints + 2, dtype=torch.float64)[1:-1, None]
    inner = (s + t * (g - s)).clone().requires_grad_(True)
    opt = torch.optim.Adam([inner], lr=learning_rate)
    frac = torch.arange(subdivisions, dtype=torch.float64)[:, None, None] / subdivisions

    def dense(x):
        pts = torch.cat([s[None], x, g[None]])
        a, b = pts[:-1], pts[1:]
        return torch.cat([(a[None] + frac * (b - a)[None]).transpose(0, 1).reshape(-1, len(s)), g[None]]), pts

    it = 0
    for it in range(1, iterations + 1):  # noqa: B007 (read after the loop: the steps taken)
        d, pts = dense(inner)
        z = logit(d)
        if (
            float(z.detach()[1:-1].max()) < target
        ):  # the fixed start and goal cannot move: judged by FCL alone
            break
        # a sharp softplus: states well below the target cost (almost) nothing, as CHOMP's obstacle
        # cost vanishes beyond its margin, so only the colliding stretch is pushed
        cost = torch.nn.functional.softplus(z - target, beta=SHARPNESS).sum() + smoothness * (
            pts[1:] - pts[:-1]
        ).pow(2).sum() * (waypoints + 1)
        opt.zero_grad()
        cost.backward()
        opt.step()
        with torch.no_grad():
            inner.copy_(torch.minimum(torch.maximum(inner, lo), hi))
    with torch.no_grad():
        d, pts = dense(inner)
        free = bool(float(logit(d)[1:-1].max()) < target)
    return Trajectory(pts.detach().numpy(), free, it)
