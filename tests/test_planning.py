"""Planning with OMPL: the planner on toy problems with known obstacle regions, the fine re-check, the
learned-first edge validator's safety, and gradient repair and trajectory optimisation on analytic logits."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.deployment import motion_planning, path_optimisation, plan_summaries, repairs
from pipeline.labelling.collision import AllowedCollisionMatrix, SelfCollisionChecker
from pipeline.labelling.robot import load_robot

LO, HI = np.array([-1.5, -1.5]), np.array([1.5, 1.5])


ID = motion_planning.ValidatorId("fcl", batched=False)  # the validators' id where none is compared


def wall(q: np.ndarray) -> np.ndarray:
    """A thin wall in joint space: |q0| < 0.1 above q1 = -0.8 (0.2 rad thick); free below it."""
    q = np.atleast_2d(q)
    return (np.abs(q[:, 0]) < 0.1) & (q[:, 1] > -0.8)


def test_fine_recheck_finds_the_collisions_a_coarse_validator_misses():
    start, goal = np.array([-1.0, 0.5]), np.array([1.0, 0.5])
    motion_planning.seed_ompl(0)
    # every 0.3 rad: the states of the straight edge land at q0 = +-0.143, both sides of the wall
    coarse = motion_planning.plan(
        motion_planning.Validator.per_state(ID, wall), start, goal, LO, HI, 0.3, 1.0, 0.2
    )
    assert coarse.solved and not wall(motion_planning.edge_states(start, goal, 0.3)).any()
    rc = motion_planning.recheck(coarse.simplified, wall, 0.01)
    assert rc.collides and 0.15 < rc.penetration < 0.25  # the 0.2 rad wall, crossed straight
    fine = motion_planning.plan(
        motion_planning.Validator.per_state(ID, wall), start, goal, LO, HI, 0.01, 2.0, 0.5
    )
    # free states 0.01 rad apart per joint can still clip the wall's corner between them (seen: 0.006 rad
    # of path), so the fine path's bound is its validator's step, not zero: the coarse one crossed 0.2 rad
    assert fine.solved and motion_planning.recheck(fine.simplified, wall, 0.005).penetration < 0.02
    assert fine.simplified[:, 1].min() <= -0.8  # around the wall's lower end
    assert fine.calls == fine.configurations > 0 and fine.checker_plan_seconds > 0
    assert np.allclose(fine.simplified[0], start) and np.allclose(fine.simplified[-1], goal)


def test_planning_on_a_urdf_with_fcl(toy_urdf):
    """The toy arm folds link2 back through the base near q2 = +-pi; the planner goes around with FCL."""
    toy = load_robot(toy_urdf, ranges={"j1": (-0.5, 0.5), "j2": (-3.1, 3.1)})
    acm = AllowedCollisionMatrix(
        ("base", "link1", "link2"), {("base", "link1"): "adjacent", ("link1", "link2"): "adjacent"}
    )
    fcl = SelfCollisionChecker(toy, "precise", acm)
    check = lambda q: fcl.check(q)  # noqa: E731
    grid = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 5), np.linspace(-3.1, 3.1, 63)), -1).reshape(-1, 2)
    assert check(grid).any() and not check(grid).all()
    start, goal = np.array([0.0, -2.0]), np.array([0.0, 2.0])
    assert not check(np.stack([start, goal])).any()
    motion_planning.seed_ompl(1)
    r = motion_planning.plan(
        motion_planning.Validator.per_edge(motion_planning.FCL_EDGES, check, check),
        start,
        goal,
        toy.lower,
        toy.upper,
        0.02,
        5.0,
        0.5,
    )
    assert r.solved and not motion_planning.recheck(r.simplified, check, 0.005).collides


def test_the_learned_first_edge_validator_never_accepts_an_edge_fcl_rejects():
    rng = np.random.default_rng(0)
    model = lambda q: rng.random(len(q)) < 0.05  # noqa: E731  a model that calls almost everything free
    v = motion_planning.Validator.per_edge(ID, wall, model, wall)
    accepted = rejected_by_fcl = 0
    for _ in range(500):
        a, b = rng.uniform(LO, HI), rng.uniform(LO, HI)
        states = motion_planning.edge_states(a, b, 0.05)
        edge_collides = bool(v.edge(states)[0])
        assert edge_collides or not wall(states).any()
        accepted += not edge_collides
        rejected_by_fcl += edge_collides and wall(states).any()
    assert accepted > 50 and rejected_by_fcl > 50  # both outcomes happened
    calls, configs, _ = v.totals()
    assert calls == 500 + (v.meters[2].calls) and configs > 500


def test_draw_queries_gives_free_endpoints_and_colliding_edges():
    queries = motion_planning.draw_queries(wall, LO, HI, 5, 1.0, 0.05, seed=3)
    for a, b in queries:
        assert not wall(np.stack([a, b])).any() and wall(motion_planning.edge_states(a, b, 0.05)).any()
        assert np.abs(b - a).max() <= 1.0
    assert all(
        np.array_equal(x, y)
        for q1, q2 in zip(queries, motion_planning.draw_queries(wall, LO, HI, 5, 1.0, 0.05, seed=3))
        for x, y in zip(q1, q2)
    )
    with pytest.raises(Exception, match="only 0 of 1 queries"):
        motion_planning.draw_queries(
            lambda q: np.ones(len(q), bool), LO, HI, 1, 1.0, 0.05, seed=0, max_draws=1000
        )


def bump(q: torch.Tensor) -> torch.Tensor:
    """An analytic logit: colliding (logit > 0) inside the ball of radius 0.5 around the origin."""
    return 4.0 * (0.25 - (q**2).sum(dim=1))


def test_repair_lowers_the_logit_and_fails_cleanly_when_nothing_is_free_near():
    q0 = np.array([[0.1, 0.0], [0.0, -0.2], [0.05, 0.05]])
    r = repairs.repair(bump, q0, LO, HI, target=-1.0, step=0.02, max_steps=200)
    before, after = bump(torch.as_tensor(q0)).numpy(), bump(torch.as_tensor(r.q)).numpy()
    assert r.model_free.all() and (after < -1.0).all() and (after < before).all()
    assert np.all(np.linalg.norm(r.q, axis=1) > 0.5)  # left the ball
    everywhere = lambda q: torch.full((len(q),), 5.0, dtype=q.dtype) + 0 * q.sum(dim=1)  # noqa: E731
    stuck = repairs.repair(everywhere, q0, LO, HI, target=0.0, step=0.02, max_steps=50)
    assert not stuck.model_free.any() and (stuck.steps == 50).all()
    # with FCL always disagreeing, the rounds end and nothing is reported repaired
    q, ok, steps = repairs.repair_confirmed(
        bump, lambda q: np.ones(len(q), bool), q0, LO, HI, 0.0, 0.5, 0.02, 100, 3
    )
    assert not ok.any() and (steps > 0).all()
    q, ok, _ = repairs.repair_confirmed(
        bump, lambda q: bump(torch.as_tensor(q)).numpy() > 0, q0, LO, HI, 0.0, 0.5, 0.02, 100, 3
    )
    assert ok.all()


def test_rejection_repair_finds_the_nearest_free_draw_or_gives_up():
    check = lambda q: bump(torch.as_tensor(q)).numpy() > 0  # noqa: E731
    q0 = np.array([[0.1, 0.0], [0.0, 0.0]])
    q, found = repairs.rejection_repair(check, q0, LO, HI, 0.02, 2.0, 1.28, 32, seed=0)
    assert found.all() and not check(q).any() and (np.linalg.norm(q - q0, axis=1) < 1.0).all()
    q, found = repairs.rejection_repair(
        lambda q: np.ones(len(q), bool), q0, LO, HI, 0.02, 2.0, 0.5, 8, seed=0
    )
    assert not found.any() and np.array_equal(q, q0)


def test_trajectory_optimisation_bends_the_path_around_the_obstacle():
    start, goal = np.array([-1.0, 0.05]), np.array([1.0, 0.0])
    straight = motion_planning.densify(np.stack([start, goal]), 0.01)
    assert (bump(torch.as_tensor(straight)) > -1.0).any()
    tr = path_optimisation.optimise_path(
        bump,
        start,
        goal,
        LO,
        HI,
        waypoints=12,
        subdivisions=4,
        target=-1.0,
        smoothness=0.1,
        learning_rate=0.05,
        iterations=500,
    )
    assert tr.model_free and tr.iterations < 500
    dense = motion_planning.densify(tr.path, 0.01)
    assert (bump(torch.as_tensor(dense)) < 0).all()  # the fine re-check agrees
    assert np.allclose(tr.path[0], start) and np.allclose(tr.path[-1], goal)
    assert motion_planning.path_length(tr.path) < 4.0  # around, not far away


def test_summary_of_a_robot_where_nothing_was_solved():
    """Every query failed before planning (no plan columns at all): a row per checker, NaN times."""
    import pandas as pd

    plans = pd.DataFrame(
        [
            {
                **motion_planning.ValidatorId("learned", True, "m", "alone").columns(),
                "query": q,
                "solved": False,
                "reason": motion_planning.ENDPOINTS_REJECTED,
            }
            for q in range(3)
        ]
    )
    s = plan_summaries.summarise_plans(plans).iloc[0]
    assert (
        s.success == 0
        and s.endpoints_rejected == 3
        and np.isnan(s.plan_median)
        and np.isnan(s.colliding_paths)
    )


def test_speedup_of_a_checker_that_solved_nothing():
    """The Unitree Z1's crash: a checker with no solved query has no column in the pivot; the speed-up is
    then undefined (NaN, 0 queries), and the report's wording says so."""
    import pandas as pd

    from pipeline.report.planning import _times

    plans = pd.DataFrame(
        [{"validator": "fcl", "query": q, "solved": True, "plan_s": 0.1 * (q + 1)} for q in range(3)]
        + [{"validator": "learned", "query": q, "solved": False, "plan_s": np.nan} for q in range(3)]
    )
    ratio, n = plan_summaries.speedup(plans, "learned", "fcl")
    assert np.isnan(ratio) and n == 0
    assert _times(ratio, "FCL") == "cannot be compared with FCL (no query solved by both)"
    plans.loc[plans.validator == "learned", ["solved", "plan_s"]] = [True, 0.05]
    assert plan_summaries.speedup(plans, "learned", "fcl") == (pytest.approx(0.2 / 0.05), 3)


def test_densify_and_recheck_against_a_plain_loop():
    """densify against a loop written out state by state (each segment in the fewest equal steps that move
    no joint more than `step`, every waypoint kept), and recheck's colliding states and penetration (the
    longest run of colliding states, each standing for half its neighbouring segments) against the same."""
    rng = np.random.default_rng(3)
    path = rng.uniform(LO, HI, (6, 2))
    step = 0.07
    slow = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = 1
        while np.abs(b - a).max() / n > step:
            n += 1
        slow += [a + (b - a) * k / n for k in range(1, n + 1)]
    slow = np.array(slow)
    dense = motion_planning.densify(path, step)
    np.testing.assert_allclose(dense, slow, rtol=0, atol=1e-12)
    assert all((np.abs(dense - w).max(axis=1) < 1e-12).any() for w in path)  # every waypoint kept
    hit = wall(slow)
    worst = run = 0.0
    for i, h in enumerate(hit):
        share = sum(np.linalg.norm(slow[j] - slow[i]) / 2 for j in (i - 1, i + 1) if 0 <= j < len(slow))
        run = run + share if h else 0.0
        worst = max(worst, run)
    rc = motion_planning.recheck(path, wall, step)
    assert hit.any() and rc.collides and rc.colliding_states == int(hit.sum())
    assert rc.penetration == pytest.approx(worst, rel=1e-12)
