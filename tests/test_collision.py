import fcl
import numpy as np
import pytest

from pipeline.engine.errors import RobotError
from pipeline.labelling.collision import (
    AllowedCollisionMatrix,
    SelfCollisionChecker,
    adjacent_pairs,
    compute_acm,
)
from pipeline.labelling.robot import load_robot

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_collision")


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def precise(robot):
    return SelfCollisionChecker(robot, "precise", compute_acm(robot, "precise", n_samples=200))


@pytest.fixture(scope="module")
def simplified(robot):
    return SelfCollisionChecker(robot, "simplified")


def brute_force(checker: SelfCollisionChecker, q: np.ndarray) -> np.ndarray:
    """Every enabled pair through FCL, no broad phase, no early exit: the obviously correct labels."""
    world = checker.robot.fk(q, checker.links)
    idx = {l: i for i, l in enumerate(checker.links)}
    out = np.zeros(len(q), bool)
    for i in range(len(q)):
        for a, b in checker.acm.enabled:
            out[i] |= checker._collide(a, b, world[i, idx[a]], world[i, idx[b]])
    return out


def test_two_boxes_overlapping_and_apart():
    def box(x):
        return fcl.CollisionObject(fcl.Box(1, 1, 1), fcl.Transform(np.eye(3), [x, 0, 0]))

    assert fcl.collide(box(0), box(0.5), fcl.CollisionRequest(), fcl.CollisionResult()) > 0
    assert fcl.collide(box(0), box(3.0), fcl.CollisionRequest(), fcl.CollisionResult()) == 0


def test_toy_arm_scene(toy_urdf):
    toy = load_robot(toy_urdf)
    checker = SelfCollisionChecker(toy, "precise")
    assert checker.acm.enabled == [("base", "link2")]  # base-link1 and link1-link2 are adjacent
    labels = checker.check(np.array([[0.0, 0.0], [0.0, np.pi], [1.0, 0.3], [0.0, -np.pi]]))
    np.testing.assert_array_equal(labels, [False, True, False, True])


def test_default_robot_clear_poses(precise, simplified):
    q = np.array(
        [
            [0, -np.pi / 2, 0, -np.pi / 2, 0, 0],  # arm straight up: free
            [0, np.pi / 2, 0, 0, 0, 0],  # upper arm driven down through the mobile base
            [0, -np.pi / 2, 2.8, 0, 0, 0],  # elbow folded: the wrist hits the upper arm
        ]
    )
    for checker in (precise, simplified):
        np.testing.assert_array_equal(checker.check(q), [False, True, True])


def test_broad_phase_and_parallel_never_change_labels(robot, precise, simplified):
    q = robot.sample(300, np.random.default_rng(7))
    for checker in (precise, simplified):
        truth = brute_force(checker, q)
        np.testing.assert_array_equal(checker.check(q), truth)
        assert 0.2 < truth.mean() < 0.9  # a real mix of both labels
    np.testing.assert_array_equal(simplified.check(q, n_jobs=2), brute_force(simplified, q))


def test_adjacency_collapses_links_without_geometry(robot, precise):
    adj = adjacent_pairs(robot, precise.links)
    assert ("mobile_base", "base_link_inertia") in adj  # through base_link, which has no geometry
    assert ("wrist_3_link", "gripper_coupling") in adj  # through flange and tool0
    assert ("mobile_base", "shoulder_link") not in adj


def test_acm_rules(robot, precise):
    acm = precise.acm
    assert set(acm.disabled.values()) <= {"adjacent", "default", "always"}
    at_default = precise.pair_collisions(robot.default_configuration()[None], list(acm.disabled))[0]
    for (pair, reason), hit in zip(acm.disabled.items(), at_default):
        if reason == "default":
            assert hit
        if reason == "always":
            assert acm.fractions[pair] >= 0.95
    for pair in acm.enabled:
        # seen both colliding and free (or never colliding): must stay checked
        assert pair not in acm.disabled and acm.fractions.get(pair, 0.0) < 0.95
    assert any(acm.fractions.get(p, 0) == 0 for p in acm.enabled)  # never-colliding pairs are kept
    back = AllowedCollisionMatrix.from_json(acm.to_json())
    assert back.disabled == acm.disabled and back.enabled == acm.enabled


def test_always_rule_threshold(toy_urdf):
    toy = load_robot(toy_urdf)
    seen = compute_acm(toy, "precise", n_samples=400, seed=3).fractions[("base", "link2")]
    assert 0 < seen < 1  # seen both colliding and free
    below = compute_acm(toy, "precise", n_samples=400, always_fraction=seen, seed=3)
    above = compute_acm(toy, "precise", n_samples=400, always_fraction=min(1.0, seen + 0.01), seed=3)
    assert below.disabled[("base", "link2")] == "always"
    assert above.enabled == [("base", "link2")]


def test_check_rejects_bad_q(precise):
    with pytest.raises(RobotError, match=r"shape \(n, 6\)"):
        precise.check(np.zeros((2, 5)))
    with pytest.raises(RobotError, match="NaN"):
        precise.check(np.full((1, 6), np.nan))
    with pytest.raises(RobotError, match="unknown geometry"):
        SelfCollisionChecker(precise.robot, "coarse")
