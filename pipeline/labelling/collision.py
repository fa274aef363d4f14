"""Self-collision ground truth: one python-fcl BVH per link, a MoveIt-style allowed-collision matrix,
and a batch checker (vectorised FK + bounding-sphere broad phase + FCL narrow phase with early exit).

Note FCL's mesh-mesh test is a surface test: a part wholly inside another does not count (as in MoveIt).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Iterable

import fcl
import numpy as np
import trimesh
from joblib import Parallel, delayed

from pipeline.engine.parallel import n_workers
from pipeline.labelling.robot import Element, Geometry, Robot, load_robot

Pair = tuple[str, str]


@dataclass(frozen=True)
class AllowedCollisionMatrix:
    """Pairs of geometry-bearing links, each either checked or disabled with a MoveIt reason.

    `fractions` holds each sampled pair's collision frequency; a pair never seen colliding stays enabled
    (disabling it is the unsafe direction, unlike MoveIt Setup Assistant's 'never' rule)."""

    links: tuple[str, ...]
    disabled: dict[Pair, str]
    fractions: dict[Pair, float] = field(default_factory=dict)
    n_samples: int = 0

    @property
    def enabled(self) -> list[Pair]:
        """Checked pairs, most often colliding first so that the early exit comes sooner."""
        pairs = [p for p in itertools.combinations(self.links, 2) if p not in self.disabled]
        return sorted(pairs, key=lambda p: -self.fractions.get(p, 0.0))

    def to_json(self) -> dict:
        """JSON form: links, n_samples, disabled pairs (reason, fraction), enabled pairs (fraction)."""
        return {
            "links": list(self.links),
            "n_samples": self.n_samples,
            "disabled": [
                {"pair": list(p), "reason": r, "fraction": self.fractions.get(p)}
                for p, r in self.disabled.items()
            ],
            "enabled": [{"pair": list(p), "fraction": self.fractions.get(p)} for p in self.enabled],
        }

    @classmethod
    def from_json(cls, data: dict) -> "AllowedCollisionMatrix":
        """The matrix back from its `to_json` form."""
        fractions = {
            tuple(d["pair"]): d["fraction"]
            for d in data["disabled"] + data["enabled"]
            if d["fraction"] is not None
        }
        disabled = {tuple(d["pair"]): d["reason"] for d in data["disabled"]}
        return cls(tuple(data["links"]), disabled, fractions, data["n_samples"])


def adjacent_pairs(robot: Robot, links_with_geometry: Iterable[str]) -> set[Pair]:
    """Links joined by a joint, where a link without geometry is collapsed so that everything attached
    to it becomes mutually adjacent (MoveIt Setup Assistant's connection graph)."""
    keep = set(links_with_geometry)
    graph: dict[str, set[str]] = {l: set() for l in robot.link_names}
    for j in robot.urdf.robot.joints:
        graph[j.parent].add(j.child)
        graph[j.child].add(j.parent)
    for link in robot.link_names:
        if link in keep:
            continue
        neighbours = graph.pop(link)
        for a in neighbours:
            graph[a].discard(link)
            graph[a] |= neighbours - {a}
    order = {l: i for i, l in enumerate(robot.link_names)}
    return {tuple(sorted((a, b), key=order.get)) for a in graph for b in graph[a]}


class SelfCollisionChecker:
    """Label configurations as self-colliding (True) or free with FCL on one geometry model.

    Parameters
    ----------
    robot
        The robot whose link pairs are checked.
    geometry
        'precise' (the visual geometry) or 'simplified' (the collision geometry).
    acm
        The allowed-collision matrix: which link pairs are checked. None: computed for this robot and
        geometry with `compute_acm`.
    **acm_options
        Passed to `compute_acm` when `acm` is None: n_samples, always_fraction, seed.

    Raises
    ------
    RobotError
        An unknown geometry.
    """

    def __init__(
        self,
        robot: Robot,
        geometry: Geometry = "precise",
        acm: AllowedCollisionMatrix | None = None,
        **acm_options,
    ):
        elements = robot.link_elements(geometry)  # raises RobotError for an unknown geometry
        self.robot = robot
        self.geometry = geometry
        self.links = tuple(l for l in robot.link_names if l in elements)
        self.n_triangles = sum(
            len(e.mesh.faces) for els in elements.values() for e in els if e.kind == "mesh"
        )
        self.n_primitives = sum(e.kind != "mesh" for els in elements.values() for e in els)
        self._objects: dict[str, list[tuple[fcl.CollisionObject, np.ndarray]]] = {}
        centres, radii, boxes, halves = [], [], [], []
        for link in self.links:
            self._objects[link] = _fcl_objects(elements[link])
            points = np.concatenate([e.enclosing_points() for e in elements[link]])
            centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
            centres.append(centre)
            radii.append(float(np.linalg.norm(points - centre, axis=1).max()))
            obb = trimesh.PointCloud(points).bounding_box_oriented.primitive
            boxes.append(obb.transform)
            halves.append(np.asarray(obb.extents) / 2 + 1e-6)  # pad against round-off at touching faces
        self._centres = np.array(centres).reshape(-1, 3)
        self._radii = np.array(radii)
        self._obb = np.array(boxes).reshape(-1, 4, 4)  # (links, 4, 4) box frame in the link frame
        self._half = np.array(halves).reshape(-1, 3)
        self.acm = acm if acm is not None else compute_acm(robot, geometry, checker=self, **acm_options)
        self._pa, self._pb = self._pair_index(self.acm.enabled)

    def _pair_index(self, pairs: list[Pair]) -> tuple[np.ndarray, np.ndarray]:
        index = {l: i for i, l in enumerate(self.links)}
        return np.array([index[a] for a, _ in pairs], int), np.array([index[b] for _, b in pairs], int)

    @property
    def spec(self) -> tuple:
        """Hashable, picklable description a worker process rebuilds this checker from."""
        return (self.robot.spec, self.geometry, json.dumps(self.acm.to_json()))

    def _candidates(self, world: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
        """(n, n_pairs) bool: pairs FCL must decide. A conservative broad phase: bounding spheres first,
        then an oriented-bounding-box separating-axis test on the survivors."""
        c = (world[:, :, :3, :3] @ self._centres[:, :, None])[..., 0] + world[:, :, :3, 3]
        d = np.linalg.norm(c[:, pa] - c[:, pb], axis=2)
        cand = d <= (self._radii[pa] + self._radii[pb])
        rows, cols = np.nonzero(cand)
        a, b = pa[cols], pb[cols]
        boxes = world @ self._obb
        cand[rows, cols] = ~_obb_separated(boxes[rows, a], self._half[a], boxes[rows, b], self._half[b])
        return cand

    def _collide(self, a: str, b: str, Ta: np.ndarray, Tb: np.ndarray) -> bool:
        """Any element of link a against any element of link b, at link poses Ta and Tb."""
        for oa, Ea in self._objects[a]:
            W = Ta @ Ea
            oa.setTransform(fcl.Transform(W[:3, :3], W[:3, 3]))
        for ob, Eb in self._objects[b]:
            W = Tb @ Eb
            ob.setTransform(fcl.Transform(W[:3, :3], W[:3, 3]))
        return any(
            fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
            for oa, _ in self._objects[a]
            for ob, _ in self._objects[b]
        )

    def check(self, q: np.ndarray, n_jobs: int = 1) -> np.ndarray:
        """Label configurations.

        Parameters
        ----------
        q
            (n, dof) joint angles in radians, in the robot's joint order.
        n_jobs
            Processes to split the batch over (-1: all cores); each worker rebuilds the checker once
            from `spec` and keeps it.

        Returns
        -------
        numpy.ndarray
            (n,) bool, True where any enabled pair collides.
        """
        q = self.robot.validate_q(q)
        workers = n_workers(n_jobs)
        if workers > 1 and len(q) >= 2 * workers:
            chunks = np.array_split(q, workers * 4)
            parts = Parallel(n_jobs=workers)(delayed(_check_in_worker)(self.spec, c) for c in chunks)
            return np.concatenate(parts)
        return _in_blocks(self._check_serial, q)

    def _check_serial(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(len(q), bool)
        if not len(self._pa):
            return out
        world = self.robot.fk(q, self.links)
        cand = self._candidates(world, self._pa, self._pb)
        for i in np.flatnonzero(cand.any(axis=1)):
            for p in np.flatnonzero(cand[i]):
                a, b = self._pa[p], self._pb[p]
                if self._collide(self.links[a], self.links[b], world[i, a], world[i, b]):
                    out[i] = True
                    break
        return out

    def pair_collisions(self, q: np.ndarray, pairs: list[Pair]) -> np.ndarray:
        """(n, len(pairs)) bool, every pair tested (no early exit): for building the ACM."""
        q = self.robot.validate_q(q)
        pa, pb = self._pair_index(pairs)
        world = self.robot.fk(q, self.links)
        out = np.zeros((len(q), len(pairs)), bool)
        for i, p in zip(*np.nonzero(self._candidates(world, pa, pb))):
            out[i, p] = self._collide(pairs[p][0], pairs[p][1], world[i, pa[p]], world[i, pb[p]])
        return out


def _fcl_objects(elements: list[Element]) -> list[tuple[fcl.CollisionObject, np.ndarray]]:
    """One FCL object per link for all its meshes (a single BVH), one per primitive (FCL's exact Box,
    Cylinder or Sphere, not a tessellation), each with its pose in the link frame."""
    out = []
    meshes = [e.mesh for e in elements if e.kind == "mesh"]
    if meshes:
        mesh = trimesh.util.concatenate(meshes)
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
        bvh.endModel()
        out.append((fcl.CollisionObject(bvh, fcl.Transform()), np.eye(4)))
    shapes = {
        "box": lambda s: fcl.Box(*s),
        "cylinder": lambda s: fcl.Cylinder(*s),
        "sphere": lambda s: fcl.Sphere(*s),
    }
    out += [
        (fcl.CollisionObject(shapes[e.kind](e.size), fcl.Transform()), e.origin)
        for e in elements
        if e.kind != "mesh"
    ]
    return out


def _obb_separated(A: np.ndarray, ea: np.ndarray, B: np.ndarray, eb: np.ndarray) -> np.ndarray:
    """Separating-axis test for m box pairs: A, B (m, 4, 4) box poses, ea, eb (m, 3) half extents.
    True where some of the 15 axes separates the boxes (Gottschalk et al.'s OBB test)."""
    Ra, Rb = A[:, :3, :3], B[:, :3, :3]
    RaT = Ra.transpose(0, 2, 1)
    R = RaT @ Rb  # B's axes in A's frame
    t = (RaT @ (B[:, :3, 3] - A[:, :3, 3])[:, :, None])[..., 0]
    absR = np.abs(R) + 1e-9
    sep = (np.abs(t) > ea + (absR @ eb[:, :, None])[..., 0]).any(1)
    sep |= (np.abs((t[:, None, :] @ R)[:, 0]) > (ea[:, None, :] @ absR)[:, 0] + eb).any(1)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = ea[:, i1] * absR[:, i2, j] + ea[:, i2] * absR[:, i1, j]
            rb = eb[:, j1] * absR[:, i, j2] + eb[:, j2] * absR[:, i, j1]
            sep |= np.abs(t[:, i2] * R[:, i1, j] - t[:, i1] * R[:, i2, j]) > ra + rb
    return sep


def compute_acm(
    robot: Robot,
    geometry: Geometry = "precise",
    n_samples: int = 2000,
    always_fraction: float = 0.95,
    seed: int = 0,
    checker: SelfCollisionChecker | None = None,
) -> AllowedCollisionMatrix:
    """MoveIt Setup Assistant's rules: disable adjacent links, pairs colliding at the default pose, and
    pairs colliding in >= `always_fraction` of `n_samples` uniform samples. Never-colliding pairs stay on."""
    checker = (
        checker
        if checker is not None
        else SelfCollisionChecker(robot, geometry, AllowedCollisionMatrix((), {}))
    )
    links = checker.links
    disabled: dict[Pair, str] = {p: "adjacent" for p in adjacent_pairs(robot, links)}
    order = {l: i for i, l in enumerate(links)}
    disabled = {tuple(sorted(p, key=order.get)): r for p, r in disabled.items()}
    rest = [p for p in itertools.combinations(links, 2) if p not in disabled]
    at_default = checker.pair_collisions(robot.default_configuration()[None], rest)[0]
    disabled.update({p: "default" for p, hit in zip(rest, at_default) if hit})
    rest = [p for p in rest if p not in disabled]
    q = robot.sample(n_samples, np.random.default_rng(seed))
    fractions = dict(zip(rest, checker.pair_collisions(q, rest).mean(axis=0).tolist())) if rest else {}
    disabled.update({p: "always" for p, f in fractions.items() if f >= always_fraction})
    return AllowedCollisionMatrix(links, disabled, fractions, n_samples)


@lru_cache(maxsize=4)
def _worker_checker(spec: tuple) -> SelfCollisionChecker:
    (urdf, joints, ranges, packages), geometry, acm = spec
    return SelfCollisionChecker(
        load_robot(urdf, joints, ranges, packages),
        geometry,
        AllowedCollisionMatrix.from_json(json.loads(acm)),
    )


def _check_in_worker(spec: tuple, q: np.ndarray) -> np.ndarray:
    return _in_blocks(_worker_checker(spec)._check_serial, q)


# configurations per FK batch: bounds the (block, links, 4, 4) arrays whatever the batch size
SERIAL_BLOCK = 2048


def _in_blocks(check, q: np.ndarray) -> np.ndarray:
    return (
        np.concatenate([check(q[i : i + SERIAL_BLOCK]) for i in range(0, len(q), SERIAL_BLOCK)])
        if len(q)
        else np.zeros(0, bool)
    )
