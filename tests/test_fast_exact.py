"""pipeline.labelling.fast_exact: the compiled checker gives SelfCollisionChecker's labels, configuration by
configuration, on the default robot's two models, on hand-made robots, and over long call sequences on
robots of example-robot-data."""

from __future__ import annotations

import sysconfig
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pipeline.engine.errors import RobotError
from pipeline.labelling import fast_exact
from pipeline.labelling.collision import AllowedCollisionMatrix, SelfCollisionChecker, compute_acm
from pipeline.labelling.fast_exact import FastChecker
from pipeline.labelling.robot import load_robot
from tests.conftest import box_link, joint

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_fast_exact")


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module", params=["precise", "simplified"])
def checkers(request, robot):
    acm = compute_acm(robot, request.param, n_samples=300)
    return SelfCollisionChecker(robot, request.param, acm), FastChecker(robot, request.param, acm)


def along_segments(robot, n: int, step: float, rng: np.random.Generator) -> np.ndarray:
    """n configurations every `step` rad along straight joint-space segments between uniform endpoints,
    crossing collision boundaries as a planner's edge checks do."""
    out = []
    while sum(map(len, out)) < n:
        a, b = robot.sample(2, rng)
        k = int(np.ceil(np.abs(b - a).max() / step)) + 1
        out.append(a + np.linspace(0, 1, k)[:, None] * (b - a))
    return np.concatenate(out)[:n]


def near_contact(ref, n_segments: int, offset: float, rng: np.random.Generator) -> np.ndarray:
    """Configurations `offset` rad (largest joint change) either side of every place FCL's label flips
    along random joint-space segments, the flips found by bisection (to ~1e-13 rad)."""
    robot = ref.robot
    a, b = robot.sample(n_segments, rng), robot.sample(n_segments, rng)
    s = np.linspace(0, 1, 48)
    grid = (a[:, None] + s[:, None] * (b - a)[:, None]).reshape(-1, robot.dof)
    labels = ref.check(grid, n_jobs=1).reshape(n_segments, len(s))
    seg, i = np.nonzero(labels[:, 1:] != labels[:, :-1])
    start, step, lo, hi, first = a[seg], (b - a)[seg], s[i], s[i + 1], labels[seg, i]
    for _ in range(40):
        mid = (lo + hi) / 2
        same = ref.check(start + mid[:, None] * step, n_jobs=1) == first
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    edge = start + lo[:, None] * step
    unit = step / np.abs(step).max(axis=1, keepdims=True)
    return np.concatenate([edge - offset * unit, edge + offset * unit])


def test_same_labels_as_fcl_on_the_default_robot(robot, checkers):
    ref, fast = checkers
    rng = np.random.default_rng(2027)
    for q in (robot.sample(2000, rng), along_segments(robot, 1000, 0.05, rng)):
        truth = ref.check(q, n_jobs=1)
        assert 0.3 < truth.mean() < 0.8  # a real mix of colliding and free
        labels = fast.check(q)
        assert labels.dtype == bool and labels.shape == (len(q),)
        np.testing.assert_array_equal(labels, truth)
    one = robot.sample(50, rng)  # one configuration per call, as a planner asks
    assert [bool(fast.check(x[None])[0]) for x in one] == ref.check(one, n_jobs=1).tolist()


def test_same_labels_a_micrometre_from_contact(checkers):
    """At coal's default GJK tolerance a quarter of these differed on the precise model."""
    ref, fast = checkers
    q = near_contact(ref, 60, 1e-6, np.random.default_rng(7))
    truth = ref.check(q, n_jobs=1)
    assert len(q) >= 100 and 0.3 < truth.mean() < 0.7
    np.testing.assert_array_equal(fast.check(q), truth)


def test_geometry_placed_where_the_pipeline_places_it(robot, checkers):
    """Every object at link pose @ element origin, the pose SelfCollisionChecker hands FCL."""
    ref, fast = checkers
    q = robot.sample(3, np.random.default_rng(5))
    world = robot.fk(q, ref.links)
    assert fast._columns is None  # the default robot's joints are in Pinocchio's order already
    for row, links in zip(q, world):
        pin.updateGeometryPlacements(fast.model, fast.data, fast.geometry_model, fast.geometry_data, row)
        expected = [W @ E for W, l in zip(links, ref.links) for _, E in ref._objects[l]]
        placed = [m.homogeneous for m in fast.geometry_data.oMg]
        np.testing.assert_allclose(placed, expected, atol=1e-12)


def test_free_rigid_pairs_leave_the_rest_tested(checkers):
    ref, fast = checkers
    enabled = sum(len(ref._objects[a]) * len(ref._objects[b]) for a, b in ref.acm.enabled)
    assert 0 < fast.n_rigid_free < enabled and fast.n_pairs == enabled - fast.n_rigid_free


def test_a_rigid_pair_in_contact_is_still_tested(tmp_path):
    """link1b is welded to link1 overlapping it: that pair collides at every configuration."""
    body = [
        box_link("base", (0.2, 0.2, 0.2)),
        box_link("link1", (0.5, 0.05, 0.05), (0.45, 0, 0)),
        box_link("link1b", (0.1, 0.1, 0.1), (0.45, 0, 0)),
        joint("j1", "base", "link1", xyz=(0, 0, 0.3)),
        joint("weld", "link1", "link1b", kind="fixed"),
    ]
    path = tmp_path / "welded.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="welded">{"".join(body)}</robot>')
    bot = load_robot(path)
    acm = AllowedCollisionMatrix(("base", "link1", "link1b"), {})
    fast = FastChecker(bot, "precise", acm)
    q = bot.sample(20, np.random.default_rng(0))
    assert fast.n_rigid_free == 0 and fast.check(q).all()
    np.testing.assert_array_equal(fast.check(q), SelfCollisionChecker(bot, "precise", acm).check(q))


def test_toy_arm_with_its_own_acm(toy_urdf):
    toy = load_robot(toy_urdf)
    fast = FastChecker(toy, "simplified", n_samples=50)
    assert fast.check(np.array([[0.0, 0.0], [0.0, np.pi]])).tolist() == [False, True]


@pytest.mark.parametrize(
    "urdf, joints",
    [
        ("toy_urdf", ("j2", "j1")),  # q's columns not in the chain's order
        ("chain7_urdf", None),  # a link without geometry mid-chain
        ("chain7_urdf", ("j4", "j5", "j6")),  # the other joints held at zero: rigid pairs
    ],
)
def test_same_labels_on_hand_made_robots(request, urdf, joints):
    bot = load_robot(request.getfixturevalue(urdf), joints)
    q = bot.sample(500, np.random.default_rng(1))
    for geometry in ("precise", "simplified"):
        ref = SelfCollisionChecker(bot, geometry, n_samples=100)
        truth = ref.check(q, n_jobs=1)
        assert 0 < truth.mean() < 1
        np.testing.assert_array_equal(FastChecker(bot, geometry, ref.acm).check(q), truth)


def test_bad_input_is_refused(toy_urdf):
    toy = load_robot(toy_urdf)
    with pytest.raises(RobotError, match="unknown geometry"):
        FastChecker(toy, "coarse")
    with pytest.raises(RobotError, match="shape"):
        FastChecker(toy, "precise", n_samples=20).check(np.zeros((3, 5)))


ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"  # the wheel
LONG_RUN = 20_000  # calls on one checker object: coal's incremental broad phase went wrong after thousands


def stateless(fast: FastChecker, q: np.ndarray) -> np.ndarray:
    """Every enabled pair tested in turn with no broad phase at all (Pinocchio's computeCollisions on fresh
    GeometryData): nothing a call sequence could corrupt."""
    data = pin.GeometryData(fast.geometry_model)
    for request in data.collisionRequests:
        request.gjk_tolerance = fast_exact.GJK_TOLERANCE
    q = q if fast._columns is None else q[:, fast._columns]
    return np.array(
        [pin.computeCollisions(fast.model, fast.data, fast.geometry_model, data, x, True) for x in q]
    )


@pytest.mark.parametrize(
    "urdf, geometry",
    [
        (None, "precise"),  # the default robot
        ("baxter_description/urdf/baxter.urdf", "precise"),  # two arms, 15 joints
        ("baxter_description/urdf/baxter.urdf", "simplified"),  # cylinders and boxes
        ("tiago_description/robots/tiago.urdf", "simplified"),  # 47 joints (wheels, torso, arm, head, hand)
        ("panda_description/urdf/panda.urdf", "precise"),  # a 7-joint arm with a hand
    ],
)
def test_long_call_sequences_keep_the_labels(urdf, geometry):
    """With coal's DynamicAABBTreeArray manager, the last 1,000 of these 20,000 calls answered otherwise
    than a checker with no broad phase on 109 (Baxter precise), 1 (Baxter simplified) and 607 (TIAGo)."""
    bot = load_robot(urdf and ERD / "robots" / urdf, packages={"example-robot-data": str(ERD)})
    acm = compute_acm(bot, geometry, n_samples=300)
    fast = FastChecker(bot, geometry, acm)
    q = bot.sample(LONG_RUN, np.random.default_rng(11))
    labels = fast.check(q)  # one C++ call per configuration, all on this one object
    tail = slice(LONG_RUN - 1000, None)
    np.testing.assert_array_equal(labels[tail], stateless(fast, q[tail]))
    last = slice(LONG_RUN - 200, None)
    truth = SelfCollisionChecker(bot, geometry, acm).check(q[last], n_jobs=1)
    assert 0 < truth.mean() < 1
    np.testing.assert_array_equal(labels[last], truth)
