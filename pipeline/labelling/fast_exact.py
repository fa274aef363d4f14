"""The exact self-collision checker in compiled code: Pinocchio's forward kinematics and coal's (an FCL
fork) stateless broad phase and narrow phase, one C++ call per configuration, on the meshes, primitives and
allowed-collision matrix of `pipeline.labelling.collision.SelfCollisionChecker`, whose labels it gives.

Same geometry: a link's meshes merged into one OBBRSS BVH of the same triangles, each box, cylinder and
sphere as coal's exact primitive at its element origin, every pose from the robot's own kinematic chain.
Like FCL's, coal's mesh-mesh test is a surface test (a part wholly inside another does not count).

Beyond the ACM, one saving that changes no label: two links that no configuration joint moves apart (both
rigid on the same joint, e.g. the gripper's parts on the wrist while its finger joints are held at zero)
keep one relative pose, so one label: FCL's at the default configuration (the one compute_acm saw). A pair
FCL finds free there is not tested again (65 of the default robot's 188 enabled link pairs: the gripper's
parts among themselves and with the wrist, some a millimetre apart and so narrow-phase work on every call).
"""

from __future__ import annotations

import coal
import fcl
import numpy as np
import pinocchio as pin
import trimesh

from pipeline.labelling.collision import AllowedCollisionMatrix, _fcl_objects, compute_acm
from pipeline.labelling.robot import Element, Geometry, Robot

# coal calls two triangles (or a triangle and a primitive) touching when GJK's distance is under 1e-12 m,
# but GJK stops once it knows that distance to its tolerance, 1e-6 m by default: pairs under a micrometre
# apart were then colliding for coal and free for FCL (44 of 164 configurations 1e-6 rad either side of
# the precise model's label boundary). At 1e-12 none of those differ, down to 1e-9 rad; on the simplified
# model 2 of 170 do within 1e-7 rad, where FCL's own primitive test and its distance disagree. No
# measurable cost.
GJK_TOLERANCE = 1e-12  # metres


class FastChecker:
    """Label configurations as self-colliding (True) or free, as `SelfCollisionChecker` does, in C++.

    Not picklable (the Pinocchio and coal objects live in C++): build one per process.

    Parameters
    ----------
    robot
        The robot whose link pairs are checked.
    geometry
        'precise' (the visual geometry) or 'simplified' (the collision geometry).
    acm
        The allowed-collision matrix: which link pairs are checked. None: computed with `compute_acm`.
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
        self.acm = acm if acm is not None else compute_acm(robot, geometry, **acm_options)
        self.model, joint, offset, columns = _kinematic_model(robot)
        # q's columns in Pinocchio's joint order; None where they already are (saves a copy per call)
        self._columns = None if np.array_equal(columns, np.arange(robot.dof)) else columns
        link_index = {l: i for i, l in enumerate(robot.link_names)}
        self.geometry_model = pin.GeometryModel()
        objects: dict[str, list[int]] = {}
        for link, link_elements in elements.items():
            i = link_index[link]
            objects[link] = [
                self.geometry_model.addGeometryObject(
                    pin.GeometryObject(f"{link}/{n}", joint[i], _se3(offset[i] @ origin), shape)
                )
                for n, (shape, origin) in enumerate(_coal_geometries(link_elements))
            ]
        rigid = []
        for a, b in self.acm.enabled:
            for ga in objects[a]:
                for gb in objects[b]:
                    self.geometry_model.addCollisionPair(pin.CollisionPair(ga, gb))
                    if joint[link_index[a]] == joint[link_index[b]]:
                        rigid.append((ga, gb))
        self.n_rigid_free = self._drop_free_rigid_pairs(rigid, elements, objects)
        self.data = self.model.createData()
        self.geometry_data = pin.GeometryData(self.geometry_model)
        for request in self.geometry_data.collisionRequests:
            request.gjk_tolerance = GJK_TOLERANCE
        # A broad phase whose only state is each object's box, recomputed every call, so no call sequence can
        # change an answer. coal's incremental DynamicAABBTreeArray manager missed collisions on Baxter and
        # TIAGo (2,267 of 20,000 answers differed from a fresh checker's after 20,000 calls, all missed
        # collisions); the naive one agrees with the manager-free computeCollisions over long sequences on
        # four robots (tests/test_fast_exact.py), at 0.85x to 1.85x the broken one's time a call
        # (benchmarks/bench_broad_phase.py: faster on the default robot's simplified model).
        self._manager = pin.BroadPhaseManager_NaiveCollisionManager(
            self.model, self.geometry_model, self.geometry_data
        )

    def _drop_free_rigid_pairs(
        self, rigid: list[tuple[int, int]], elements: dict[str, list[Element]], objects: dict[str, list[int]]
    ) -> int:
        """Remove the given object pairs (of links on one joint) that FCL finds free at the default
        configuration, each object posed and tested as SelfCollisionChecker does (`objects` lists a link's
        coal objects in the order `_fcl_objects` builds FCL's); returns how many went."""
        owner = {g: link for link, ids in objects.items() for g in ids}
        involved = {owner[g] for pair in rigid for g in pair}
        links = [l for l in self.robot.link_names if l in involved]
        world = self.robot.fk(self.robot.default_configuration()[None], links)[0]
        posed = {}
        for link, W in zip(links, world):
            for g, (obj, E) in zip(objects[link], _fcl_objects(elements[link])):
                T = W @ E
                obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                posed[g] = obj
        free = [
            (ga, gb)
            for ga, gb in rigid
            if not fcl.collide(posed[ga], posed[gb], fcl.CollisionRequest(), fcl.CollisionResult())
        ]
        for ga, gb in free:
            self.geometry_model.removeCollisionPair(pin.CollisionPair(ga, gb))
        return len(free)

    @property
    def n_pairs(self) -> int:
        """Object pairs tested per configuration (the ACM's enabled pairs less the free rigid ones)."""
        return len(self.geometry_model.collisionPairs)

    def check(self, q: np.ndarray) -> np.ndarray:
        """Label configurations.

        Parameters
        ----------
        q
            (n, dof) joint angles in radians, in the robot's joint order.

        Returns
        -------
        numpy.ndarray
            (n,) bool, True where any enabled pair collides (each configuration stops at the first).
        """
        q = self.robot.validate_q(q)
        if self._columns is not None:
            q = q[:, self._columns]
        collides = pin.computeCollisions
        model, data, manager = self.model, self.data, self._manager
        return np.fromiter((collides(model, data, manager, x, True) for x in q), bool, len(q))


def _kinematic_model(robot: Robot) -> tuple[pin.Model, list[int], list[np.ndarray], np.ndarray]:
    """A Pinocchio model of the robot's chain: one revolute joint per configuration joint, every other
    joint fixed. Returns it, per link (in `link_names` order) the joint it rides on (0 = the world) and its
    fixed pose in that joint's frame, and the columns of q in Pinocchio's joint order."""
    model = pin.Model()
    joint: list[int] = []
    offset: list[np.ndarray] = []
    columns = []
    for name, k in zip(robot.link_names, robot._kin):  # the chain Robot.fk composes, so the same poses
        if k.parent < 0:
            joint.append(0)
            offset.append(k.origin)
            continue
        pose = offset[k.parent] @ k.origin
        if k.q_index is None:
            joint.append(joint[k.parent])
            offset.append(pose)
        else:
            joint.append(
                model.addJoint(joint[k.parent], pin.JointModelRevoluteUnaligned(*k.axis), _se3(pose), name)
            )
            offset.append(np.eye(4))
            columns.append(k.q_index)
    return model, joint, offset, np.array(columns, int)


def _coal_geometries(elements: list[Element]) -> list[tuple[coal.CollisionGeometry, np.ndarray]]:
    """coal's twin of `collision._fcl_objects`: one OBBRSS BVH for all of a link's meshes (merged the same
    way, so the same triangles) and one exact Box, Cylinder or Sphere per primitive, each with its pose in
    the link frame."""
    out = []
    meshes = [e.mesh for e in elements if e.kind == "mesh"]
    if meshes:
        mesh = trimesh.util.concatenate(meshes)
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(mesh.faces), len(mesh.vertices))
        bvh.addVertices(np.asarray(mesh.vertices, float))
        bvh.addTriangles(np.asarray(mesh.faces, np.int64))
        bvh.endModel()
        out.append((bvh, np.eye(4)))
    shapes = {"box": coal.Box, "cylinder": coal.Cylinder, "sphere": coal.Sphere}
    out += [(shapes[e.kind](*e.size), e.origin) for e in elements if e.kind != "mesh"]
    return out


def _se3(pose: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3]))
