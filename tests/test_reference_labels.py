"""Labels of SelfCollisionChecker against a reference labeller that shares no code with `pipeline/`.

The reference reads the URDF's geometry from its XML text (ElementTree), resolves mesh paths against a
folder map of its own, loads meshes with trimesh (scenes node by node, <scale> on the vertices, the
element's <origin> as the FCL object's pose), takes forward kinematics from yourdfpy's scene graph,
derives its own allowed-collision matrix (adjacency through geometry-less links, the default pose,
MoveIt's always-colliding rule on its own samples) and tests every enabled pair of elements with
fcl.collide, with no broad phase. A mesh-parsing, kinematics or ACM bug in the pipeline is not shared.
"""

from __future__ import annotations

import importlib.util
import itertools
import xml.etree.ElementTree as ET
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh
import yourdfpy

from pipeline.labelling.collision import SelfCollisionChecker
from pipeline.labelling.robot import load_robot

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_reference_labels")

N_LABELS = 500  # configurations compared per robot and geometry
N_ACM = 200  # samples of each side's always-colliding rule (params: 2000, too slow for a test)
ALWAYS = 0.95  # robot.acm_always_fraction
GEOMETRY = {"visual": "precise", "collision": "simplified"}  # URDF element -> the pipeline's model
DEFAULT_URDF = Path(__file__).resolve().parents[1] / "pipeline" / "robots" / "mobile_ur5e_2f85.urdf"
UR5E_JOINTS = (  # the default robot's configuration joints: its six arm joints (the gripper is fixed)
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def origin_matrix(e: ET.Element | None) -> np.ndarray:
    """A URDF <origin>: fixed-axis roll, pitch, yaw, i.e. Rz(yaw) Ry(pitch) Rx(roll), then the offset."""
    xyz, rpy = ("0 0 0", "0 0 0") if e is None else (e.get("xyz", "0 0 0"), e.get("rpy", "0 0 0"))
    r, p, y = (float(v) for v in rpy.split())
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    T = np.eye(4)
    T[:3, :3] = (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )
    T[:3, 3] = [float(v) for v in xyz.split()]
    return T


class Reference:
    """Self-collision labels of a URDF's visual and collision geometry, from scratch."""

    def __init__(self, urdf: Path, packages: dict[str, Path], joints=None, n_acm=N_ACM, seed=1):
        self.urdf, self.packages = urdf, packages
        self.model = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False)
        self.joints = tuple(joints or self.model.actuated_joint_names)
        self.lower, self.upper = np.array([self._range(j) for j in self.joints]).T
        self.xml = ET.parse(urdf).getroot()
        self._edges = [
            (j.find("parent").get("link"), j.find("child").get("link")) for j in self.xml.findall("joint")
        ]
        self._bvh: dict[tuple, list] = {}
        # kind -> link -> [(FCL object, pose in the link frame)], links with such geometry only; one
        # object per element, built once (an FCL object's constructor walks every vertex)
        self.geoms = {kind: {} for kind in GEOMETRY}
        for link, kind in itertools.product(self.xml.findall("link"), GEOMETRY):
            objects = [
                (fcl.CollisionObject(g, fcl.Transform()), pose)
                for e in link.findall(kind)
                for g, pose in self._element(e)
            ]
            if objects:
                self.geoms[kind][link.get("name")] = objects
        self.acm = {kind: self._adjacent(kind) for kind in GEOMETRY}
        self._acm_by_sampling(n_acm, seed)
        # most often colliding first: the early exit comes sooner (the order cannot change a label)
        self.enabled = {
            kind: sorted(
                (p for p in itertools.combinations(sorted(g), 2) if frozenset(p) not in self.acm[kind]),
                key=lambda p, kind=kind: -self.fractions[kind].get(p, 0.0),
            )
            for kind, g in self.geoms.items()
        }

    def _range(self, name: str) -> tuple[float, float]:
        # robot.ranges null: the URDF limits, or the 2 pi window around their midpoint where they span
        # more (continuous joints: [-pi, pi])
        j = self.model.joint_map[name]
        if j.type == "continuous" or j.limit is None or j.limit.lower is None or j.limit.upper is None:
            return (-np.pi, np.pi)
        lo, hi = float(j.limit.lower), float(j.limit.upper)
        mid = (lo + hi) / 2
        return (lo, hi) if hi - lo <= 2 * np.pi else (mid - np.pi, mid + np.pi)

    def _element(self, e: ET.Element) -> list[tuple[object, np.ndarray]]:
        origin = origin_matrix(e.find("origin"))
        (g,) = list(e.find("geometry"))
        if g.tag == "box":
            return [(fcl.Box(*(float(v) for v in g.get("size").split())), origin)]
        if g.tag == "cylinder":
            return [(fcl.Cylinder(float(g.get("radius")), float(g.get("length"))), origin)]
        if g.tag == "sphere":
            return [(fcl.Sphere(float(g.get("radius"))), origin)]
        assert g.tag == "mesh", g.tag
        filename = g.get("filename")
        if filename.startswith("package://"):
            package, _, rest = filename[len("package://") :].partition("/")
            path = self.packages[package] / rest
        else:
            path = self.urdf.parent / filename
        scale = np.broadcast_to(np.array([float(v) for v in g.get("scale", "1").split()]), 3)
        return [(bvh, origin) for bvh in self._meshes(path, scale)]

    def _meshes(self, path: Path, scale: np.ndarray) -> list[fcl.BVHModel]:
        """One BVH per geometry of the file's scene, its node transform and then <scale> applied."""
        key = (path, tuple(scale))
        if key not in self._bvh:
            loaded = trimesh.load(path)
            scene = loaded if isinstance(loaded, trimesh.Scene) else trimesh.Scene(loaded)
            self._bvh[key] = []
            for node in scene.graph.nodes_geometry:
                transform, name = scene.graph[node]
                mesh = scene.geometry[name]
                v = trimesh.transform_points(mesh.vertices, transform) * scale
                bvh = fcl.BVHModel()
                bvh.beginModel(len(v), len(mesh.faces))
                bvh.addSubModel(np.asarray(v, float), np.asarray(mesh.faces, np.int32))
                bvh.endModel()
                self._bvh[key].append(bvh)
        return self._bvh[key]

    def _adjacent(self, kind: str) -> dict[frozenset, str]:
        """Pairs joined by a joint, or by a chain of joints through links without this geometry."""
        neighbours: dict[str, set[str]] = {}
        for a, b in self._edges:
            neighbours.setdefault(a, set()).add(b)
            neighbours.setdefault(b, set()).add(a)
        geoms, acm = self.geoms[kind], {}
        for start in geoms:
            seen, frontier = {start}, [start]
            while frontier:
                for nb in neighbours.get(frontier.pop(), ()):
                    if nb not in seen:
                        seen.add(nb)
                        if nb in geoms:
                            acm[frozenset((start, nb))] = "adjacent"
                        else:
                            frontier.append(nb)
        return acm

    def _acm_by_sampling(self, n: int, seed: int) -> None:
        """MoveIt Setup Assistant's other rules: disable pairs touching at the default pose (zero, or
        mid-range where zero is outside the range), then pairs colliding in >= ALWAYS of n uniform
        samples. Never-colliding pairs stay enabled."""
        rest = {
            k: [p for p in itertools.combinations(sorted(g), 2) if frozenset(p) not in self.acm[k]]
            for k, g in self.geoms.items()
        }
        q0 = np.where((self.lower <= 0) & (self.upper >= 0), 0.0, (self.lower + self.upper) / 2)
        self.place(q0)
        for kind in GEOMETRY:
            hit = {p for p in rest[kind] if self.collide(kind, *p)}
            self.acm[kind].update({frozenset(p): "default" for p in hit})
            rest[kind] = [p for p in rest[kind] if p not in hit]
        hits = {k: np.zeros(len(r)) for k, r in rest.items()}
        for q in np.random.default_rng(seed).uniform(self.lower, self.upper, (n, len(self.joints))):
            self.place(q)
            for kind in GEOMETRY:
                hits[kind] += [self.collide(kind, *p) for p in rest[kind]]
        self.fractions = {k: dict(zip(rest[k], hits[k] / n)) for k in GEOMETRY}
        for kind in GEOMETRY:
            self.acm[kind].update(
                {frozenset(p): "always" for p, f in self.fractions[kind].items() if f >= ALWAYS}
            )

    def world(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Link -> world pose: yourdfpy's transform across each joint, chained from the root (one
        get_transform per link from the root costs ten times more: trimesh multiplies each path anew)."""
        self.model.update_cfg(dict(zip(self.joints, q)))
        world, todo = {self.model.base_link: np.eye(4)}, list(self._edges)
        while todo:
            parent, child = todo.pop(0)
            if parent not in world:
                todo.append((parent, child))
                continue
            world[child] = world[parent] @ self.model.get_transform(child, parent)
        return world

    def place(self, q: np.ndarray) -> None:
        """Move every FCL object of both geometries to configuration q."""
        world = self.world(q)
        for geoms in self.geoms.values():
            for link, objects in geoms.items():
                for obj, pose in objects:
                    W = world[link] @ pose
                    obj.setTransform(fcl.Transform(W[:3, :3], W[:3, 3]))

    def collide(self, kind: str, a: str, b: str) -> bool:
        """Every element of link a against every element of link b, at the last placed configuration."""
        return any(
            fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
            for oa, _ in self.geoms[kind][a]
            for ob, _ in self.geoms[kind][b]
        )

    def labels(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """kind -> (n,) bool: any enabled pair collides."""
        out = {kind: np.zeros(len(q), bool) for kind in GEOMETRY}
        for i, row in enumerate(q):
            self.place(row)
            for kind in GEOMETRY:
                out[kind][i] = any(self.collide(kind, a, b) for a, b in self.enabled[kind])
        return out


def package_robot(root: Path) -> tuple[Path, dict[str, Path]]:
    """A ROS-style package `ref_description` (URDF in urdf/, meshes in meshes/) of a turntable arm:
    a base slab (authored in millimetres, <scale> 0.001) holding a ring of radius 0.2 m 0.3 m up, open
    by one of its 60 segments at angle 0; a hub turning about z; through a geometry-less `mount`, a
    radial bar (a unit cube scaled 0.25 x 0.01 x 0.01) that pierces the ring at every angle but the
    gap's (MoveIt's "always" rule, yet free at the default pose); an upper arm (authored along x, turned
    up by its <origin>) and a forearm (a relative mesh path) that fold onto the rest."""
    pkg = root / "src" / "ref_description"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    trimesh.creation.box(extents=(300, 300, 100)).apply_translation((0, 0, 50)).export(
        pkg / "meshes/base_mm.stl"
    )
    segments = [
        trimesh.creation.box(extents=(0.02, 0.022, 0.06))
        .apply_translation((0.2, 0, 0))
        .apply_transform(trimesh.transformations.rotation_matrix(2 * np.pi * k / 60, (0, 0, 1)))
        for k in range(1, 60)
    ]
    trimesh.util.concatenate(segments).export(pkg / "meshes/ring.stl")
    trimesh.creation.box(extents=(1, 1, 1)).export(pkg / "meshes/unit_cube.stl")
    trimesh.creation.box(extents=(0.3, 0.04, 0.04)).apply_translation((0.15, 0, 0)).export(
        pkg / "meshes/arm_x.obj"
    )
    trimesh.creation.box(extents=(0.03, 0.03, 0.3)).apply_translation((0, 0, 0.15)).export(
        pkg / "meshes/fore.stl"
    )

    mesh = "package://ref_description/meshes/"
    ring = f'<origin xyz="0 0 0.3"/><geometry><mesh filename="{mesh}ring.stl"/></geometry>'
    links = {
        "base": (
            f'<visual><geometry><mesh filename="{mesh}base_mm.stl" scale="0.001 0.001 0.001"/></geometry></visual>'
            f"<visual>{ring}</visual><collision>{ring}</collision>"
            '<collision><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.3 0.1"/></geometry></collision>'
        ),
        "hub": '<origin xyz="0 0 0.09"/><geometry><cylinder radius="0.03" length="0.18"/></geometry>',
        "mount": None,
        "bar": (
            f'<visual><origin xyz="0.125 0 0"/><geometry><mesh filename="{mesh}unit_cube.stl" '
            f'scale="0.25 0.01 0.01"/></geometry></visual>'
            '<collision><origin xyz="0.125 0 0"/><geometry><box size="0.25 0.01 0.01"/></geometry></collision>'
        ),
        "upper": (
            f'<visual><origin rpy="0 -1.5707963267948966 0"/><geometry><mesh filename="{mesh}arm_x.obj"/></geometry></visual>'  # noqa: E501
            '<collision><origin xyz="0 0 0.15"/><geometry><box size="0.04 0.04 0.3"/></geometry></collision>'
        ),
        "fore": (
            '<visual><geometry><mesh filename="../meshes/fore.stl"/></geometry></visual>'
            '<collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.02" length="0.3"/></geometry></collision>'
        ),
    }
    body = ""
    for name, inner in links.items():
        if inner is not None and not inner.startswith("<visual"):
            inner = f"<visual>{inner}</visual><collision>{inner}</collision>"
        body += f'<link name="{name}">{inner or ""}</link>'

    limit = '<limit lower="{}" upper="{}" effort="1" velocity="1"/>'
    joints = [  # name, type, parent, child, origin xyz, axis, limit
        ("turn", "revolute", "base", "hub", "0 0 0.1", "0 0 1", limit.format(-3.2, 3.2)),  # > 2 pi wide
        ("hub_mount", "fixed", "hub", "mount", "0 0 0.2", None, ""),
        ("mount_bar", "fixed", "mount", "bar", "0 0 0", None, ""),
        ("lift", "revolute", "bar", "upper", "0.25 0 0", "0 1 0", limit.format(-2.6, 2.6)),
        ("elbow", "continuous", "upper", "fore", "0 0 0.3", "0 1 0", ""),
    ]
    for name, kind, parent, child, xyz, axis, lim in joints:
        ax = f'<axis xyz="{axis}"/>' if axis else ""
        body += (
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/>{ax}{lim}</joint>'
        )
    urdf = pkg / "urdf" / "ref.urdf"
    urdf.write_text(f'<?xml version="1.0"?><robot name="ref_turntable">{body}</robot>')
    return urdf, {"ref_description": pkg}


@pytest.fixture(scope="module", params=["default", "package"])
def case(request, tmp_path_factory):
    """The pipeline's Robot and its checker per URDF element kind, the reference, and N_LABELS random
    configurations with the reference's labels per kind (labelled once: both kinds share the FK)."""
    if request.param == "default":
        airo = Path(next(iter(importlib.util.find_spec("airo_models").submodule_search_locations)))
        robot, ref = load_robot(), Reference(DEFAULT_URDF, {"airo_models": airo}, UR5E_JOINTS)
    else:
        urdf, packages = package_robot(tmp_path_factory.mktemp("ros"))
        robot = load_robot(urdf, packages={k: str(v) for k, v in packages.items()})
        ref = Reference(urdf, packages)
    checkers = {kind: SelfCollisionChecker(robot, GEOMETRY[kind], n_samples=N_ACM) for kind in GEOMETRY}
    q = np.random.default_rng(2).uniform(ref.lower, ref.upper, (N_LABELS, len(ref.joints)))
    return {"robot": robot, "ref": ref, "checkers": checkers, "q": q, "truth": ref.labels(q)}


def test_joints_ranges_and_reference_kinematics(case):
    robot, ref = case["robot"], case["ref"]
    assert robot.joint_names == ref.joints
    np.testing.assert_allclose(robot.lower, ref.lower)
    np.testing.assert_allclose(robot.upper, ref.upper)
    # the reference's joint-by-joint chaining is yourdfpy's own root-to-link transform
    world = ref.world(case["q"][0])
    for link in ref.geoms["visual"]:
        np.testing.assert_allclose(world[link], ref.model.get_transform(link), atol=1e-12)


@pytest.mark.parametrize("kind", list(GEOMETRY))
def test_acm_matches_an_independent_reading_of_the_urdf(case, kind):
    ref, acm = case["ref"], case["checkers"][kind].acm
    assert set(acm.links) == set(ref.geoms[kind])
    assert {frozenset(p): r for p, r in acm.disabled.items()} == ref.acm[kind]
    # and the checker checks every other pair: a pair left out of `enabled` would be missed only where no
    # other pair collides at once, so the labels alone rarely show it
    every = {frozenset(p) for p in itertools.combinations(sorted(ref.geoms[kind]), 2)} - set(ref.acm[kind])
    assert {frozenset(p) for p in acm.enabled} == every and len(acm.enabled) == len(every)


@pytest.mark.parametrize("kind", list(GEOMETRY))
def test_labels_match_an_independent_reference(case, kind):
    q, truth = case["q"], case["truth"][kind]
    assert 0.05 < truth.mean() < 0.95, truth.mean()  # a real mix of both labels
    got = case["checkers"][kind].check(q)
    assert (got == truth).all(), f"{(got != truth).sum()} of {len(q)} differ, first at {q[got != truth][:3]}"
