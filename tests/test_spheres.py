import numpy as np
import pytest
import trimesh

from pipeline.deployment.spheres import (
    SphereChecker,
    fit_link_spheres,
    link_pieces,
    piece_size,
    triangle_pieces,
)
from pipeline.labelling.collision import SelfCollisionChecker
from pipeline.labelling.robot import Element, load_robot

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_spheres")

COUNTS = (4, 12)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def precise(robot):
    return SelfCollisionChecker(robot, "precise", n_samples=200)  # its ACM computed by itself


@pytest.fixture(scope="module")
def checkers(robot, precise):
    return {k: SphereChecker(robot, precise.acm, k, exact=precise) for k in COUNTS}


def inside_some(points: np.ndarray, spheres) -> np.ndarray:
    """(n,) bool: each point within some sphere (looped over spheres to keep memory small)."""
    hit = np.zeros(len(points), bool)
    for c, r in zip(spheres.centres, spheres.radii):
        hit |= ((points - c) ** 2).sum(axis=1) <= r * r
    return hit


def surface_and_volume_samples(element: Element, rng: np.random.Generator) -> np.ndarray:
    """Points FCL tests of an element, in the link frame: a mesh's vertices, edge midpoints and random
    points on every triangle; random points of a primitive's solid and of its boundary's extremes."""
    if element.kind == "mesh":
        tri = np.asarray(element.mesh.triangles, float)
        w = rng.dirichlet(np.ones(3), size=(len(tri), 4))
        mids = (tri + tri[:, [1, 2, 0]]) / 2
        return np.concatenate([tri, mids, np.einsum("tkv,tvi->tki", w, tri)], axis=1).reshape(-1, 3)
    unit = rng.normal(size=(500, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    if element.kind == "box":
        half = np.asarray(element.size) / 2
        inside = np.ones(20_000, bool)
        edge = (np.array(list(np.ndindex(2, 2, 2))) - 0.5) * 2 * half
    elif element.kind == "cylinder":
        r, length = element.size
        half = np.array([r, r, length / 2])
        rim = r * unit[:, :2] / np.linalg.norm(unit[:, :2], axis=1, keepdims=True)
        edge = np.concatenate([np.c_[rim, np.full(500, z)] for z in (-length / 2, length / 2)])
    else:
        half = np.full(3, element.size[0])
        edge = element.size[0] * unit
    local = rng.uniform(-half, half, (20_000, 3))
    if element.kind == "cylinder":
        inside = np.linalg.norm(local[:, :2], axis=1) <= half[0]
    elif element.kind == "sphere":
        inside = np.linalg.norm(local, axis=1) <= half[0]
    return trimesh.transform_points(np.concatenate([local[inside], edge]), element.origin)


def test_primitive_solids_are_covered():
    rng = np.random.default_rng(5)
    origin = trimesh.transformations.random_rotation_matrix(rng.random(3))
    origin[:3, 3] = [0.1, -0.2, 0.3]
    for kind, size in (("box", (0.08, 0.02, 0.5)), ("cylinder", (0.04, 0.3)), ("sphere", (0.05,))):
        element = Element(kind, origin, size)
        for k in (1, 5):
            spheres = fit_link_spheres([element], k)
            assert inside_some(surface_and_volume_samples(element, rng), spheres).all(), (kind, k)


@pytest.mark.parametrize("k", COUNTS)
def test_every_piece_of_every_link_lies_inside_one_sphere(robot, checkers, k):
    rng = np.random.default_rng(0)
    checker = checkers[k]
    elements = robot.link_elements("precise")
    assert set(checker.spheres) == set(elements)
    for link, els in elements.items():
        spheres = checker.spheres[link]
        assert 1 <= len(spheres.radii) <= k
        for e in els:
            if e.kind == "mesh":
                assert inside_some(np.asarray(e.mesh.vertices), spheres).all(), link
            assert inside_some(surface_and_volume_samples(e, rng), spheres).all(), link
        # the fit's own pieces, each whole inside ONE sphere (so the surface between samples is covered)
        for pieces in link_pieces(els, piece_size(els, k)):
            d = np.linalg.norm(pieces[:, :, None] - spheres.centres, axis=3).max(axis=1)
            assert (d <= spheres.radii).any(axis=1).all(), link


def test_triangle_pieces_tile_their_triangles():
    rng = np.random.default_rng(1)
    fat = rng.uniform(-0.1, 0.1, (50, 3, 3))
    sliver = np.stack(
        [np.zeros((50, 3)), rng.uniform(0.2, 0.3, (50, 3)), rng.uniform(0.2, 0.3, (50, 3))], axis=1
    )
    sliver[:, 2] = sliver[:, 1] + rng.uniform(-1e-3, 1e-3, (50, 3))
    for tri in (fat, sliver):
        pieces = triangle_pieces(tri, 0.02)
        span = np.linalg.norm(pieces[:, :, None] - pieces[:, None], axis=3).max(axis=(1, 2))
        assert span.max() <= 2 * 0.02 + 1e-12
        # the pieces' areas add up to the triangles': a piece is the quadrilateral 0, 1, 3, 2 (half the
        # cross product of its diagonals), a triangle padded with its last vertex
        quads = np.cross(pieces[:, 3] - pieces[:, 0], pieces[:, 2] - pieces[:, 1])
        whole = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        np.testing.assert_allclose(
            np.linalg.norm(quads, axis=1).sum(), np.linalg.norm(whole, axis=1).sum(), rtol=1e-9
        )
    assert len(triangle_pieces(sliver, 0.02)) <= 50 * 25  # strips, not ever thinner halves


def near_contact(robot, precise: SelfCollisionChecker, n: int, rng: np.random.Generator) -> np.ndarray:
    """Colliding configurations within 2**-12 of the segment to a free one: bisection on FCL's labels."""
    q = robot.sample(4 * n, rng)
    y = precise.check(q)
    lo, hi = q[~y][:n], q[y][:n]  # free end, colliding end
    m = min(len(lo), len(hi))
    lo, hi = lo[:m], hi[:m]
    for _ in range(12):
        mid = (lo + hi) / 2
        hit = precise.check(mid)
        hi[hit], lo[~hit] = mid[hit], mid[~hit]
    return hi


@pytest.fixture(scope="module")
def labelled(robot, precise):
    """Uniform and near-contact configurations with FCL's label per enabled pair (no early exit)."""
    rng = np.random.default_rng(2)
    q = np.concatenate([robot.sample(1500, rng), near_contact(robot, precise, 250, rng)])
    return q, precise.pair_collisions(q, precise.acm.enabled)


def sphere_overlaps(checker: SphereChecker, q: np.ndarray, pairs) -> np.ndarray:
    """(n, len(pairs)) bool: some sphere of one link overlaps some sphere of the other (all pairs)."""
    world = dict(zip(checker.links, checker.robot.fk(q, checker.links).transpose(1, 0, 2, 3)))
    centres = {
        l: np.einsum("nij,kj->nki", world[l][:, :3, :3], s.centres) + world[l][:, None, :3, 3]
        for l, s in checker.spheres.items()
    }
    out = np.zeros((len(q), len(pairs)), bool)
    for p, (a, b) in enumerate(pairs):
        d = np.linalg.norm(centres[a][:, :, None] - centres[b][:, None], axis=3)
        reach = checker.spheres[a].radii[:, None] + checker.spheres[b].radii
        out[:, p] = (d <= reach).any(axis=(1, 2))
    return out


@pytest.mark.parametrize("k", COUNTS)
def test_no_false_negatives_against_precise_fcl(precise, checkers, labelled, k):
    # per pair, so that a pair whose spheres overlap everywhere cannot hide another pair's miss
    q, truth = labelled
    checker = checkers[k]
    pairs = precise.acm.enabled
    assert 0.3 < truth.any(axis=1).mean() < 0.95
    tested = [p in checker.pairs for p in pairs]
    assert not truth[:, ~np.array(tested)].any()  # the left-out rigid pairs never collide
    spheres = sphere_overlaps(checker, q, [p for p, t in zip(pairs, tested) if t])
    assert not (truth[:, tested] & ~spheres).any()
    assert not (truth.any(axis=1) & ~checker.check(q)).any()


def reference(checker: SphereChecker, precise: SelfCollisionChecker, q: np.ndarray) -> np.ndarray:
    """Obviously correct: per configuration, every enabled pair but the rigid ones FCL finds free at the
    default pose, every sphere of one link against every sphere of the other."""
    robot = checker.robot
    moving = robot.moving_joints()
    default = robot.default_configuration()[None]
    pairs = [
        (a, b)
        for a, b in checker.acm.enabled
        if moving[a] != moving[b] or precise.pair_collisions(default, [(a, b)])[0, 0]
    ]
    assert set(pairs) == set(checker.pairs)
    out = np.zeros(len(q), bool)
    for i in range(len(q)):
        world = dict(zip(checker.links, robot.fk(q[i : i + 1], checker.links)[0]))
        for a, b in pairs:
            sa, sb = checker.spheres[a], checker.spheres[b]
            for ca, ra in zip(sa.centres, sa.radii):
                for cb, rb in zip(sb.centres, sb.radii):
                    pa = world[a][:3, :3] @ ca + world[a][:3, 3]
                    pb = world[b][:3, :3] @ cb + world[b][:3, 3]
                    out[i] |= np.linalg.norm(pa - pb) <= ra + rb
    return out


def test_vectorised_check_matches_a_slow_loop(robot, precise, checkers, chain7_urdf):
    q = robot.sample(20, np.random.default_rng(3))
    np.testing.assert_array_equal(checkers[4].check(q), reference(checkers[4], precise, q))
    chain = load_robot(chain7_urdf)
    chain_precise = SelfCollisionChecker(chain, "precise", n_samples=200)
    spheres = SphereChecker(chain, chain_precise.acm, 3)
    q = chain.sample(150, np.random.default_rng(4))
    truth = reference(spheres, chain_precise, q)
    assert 0.1 < truth.mean() < 0.9  # a real mix of both labels
    np.testing.assert_array_equal(spheres.check(q), truth)
    np.testing.assert_array_equal(
        np.concatenate([spheres.check(q[i : i + 1]) for i in range(20)]), truth[:20]
    )


def test_rigid_pairs_left_out_and_free_poses_pass(robot, checkers, toy_urdf):
    moving = robot.moving_joints()
    left_out = checkers[4].left_out
    assert ("wrist_3_link", "gripper_base") in left_out
    assert all(moving[a] == moving[b] for a, b in left_out)
    toy = load_robot(toy_urdf)
    spheres = SphereChecker(toy, SelfCollisionChecker(toy, "precise").acm, 4)
    labels = spheres.check(np.array([[0.0, 0.0], [0.0, np.pi], [1.0, 0.3]]))
    np.testing.assert_array_equal(labels, [False, True, False])
