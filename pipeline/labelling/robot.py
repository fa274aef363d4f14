"""Robot model: URDF through yourdfpy, meshes through trimesh, batch forward kinematics in numpy.

Any URDF works. The configuration joints (the classifier's inputs) must be revolute or continuous;
every other movable joint is held at zero. Mesh paths may be relative to the URDF, absolute, file://,
or package://NAME/... where NAME is an installed Python package (airo_models ships the default meshes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal, Mapping, Sequence

import numpy as np
import trimesh
import yourdfpy

from pipeline.engine.errors import RobotError
from pipeline.labelling import urdf_files
from pipeline.labelling.urdf_files import PackageMap, package_map, resolve_mesh_path

DEFAULT_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
Geometry = Literal["precise", "simplified"]
GEOMETRIES: tuple[str, ...] = ("precise", "simplified")
_CONFIG_JOINT_TYPES = ("revolute", "continuous")


@lru_cache(maxsize=64)
def _load_mesh_file(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise RobotError(f"mesh {path}: cannot be read ({exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise RobotError(f"mesh {path}: holds no triangles")
    return mesh


CYLINDER_SECTIONS = 32
_ICOSPHERE = trimesh.creation.icosphere(subdivisions=2)
# an icosphere's faces lie inside the sphere through its vertices: scaled by this, it encloses the sphere
_ICOSPHERE_OUT = 1.0 / float(
    np.min(np.abs(np.einsum("ij,ij->i", _ICOSPHERE.face_normals, _ICOSPHERE.triangles_center)))
)


@dataclass(frozen=True)
class Element:
    """One visual or collision element in its link frame: a triangle mesh (kind 'mesh', vertices already
    in the link frame) or an exact primitive ('box' extents, 'cylinder' (radius, length) along z,
    'sphere' (radius,)) centred at `origin`."""

    kind: str
    origin: np.ndarray  # (4, 4) pose in the link frame (identity for meshes)
    size: tuple[float, ...] = ()
    mesh: trimesh.Trimesh | None = field(default=None, repr=False)

    def tessellation(self) -> trimesh.Trimesh:
        """Triangles in the link frame, for drawing and counting (a primitive's are inscribed in it)."""
        if self.kind == "mesh":
            return self.mesh
        if self.kind == "box":
            m = trimesh.creation.box(extents=self.size)
        elif self.kind == "cylinder":
            m = trimesh.creation.cylinder(
                radius=self.size[0], height=self.size[1], sections=CYLINDER_SECTIONS
            )
        else:
            m = trimesh.creation.icosphere(subdivisions=2, radius=self.size[0])
        return m.apply_transform(self.origin)

    def enclosing_points(self) -> np.ndarray:
        """(k, 3) points in the link frame whose convex hull contains the element: for bounds and
        hulls that may never be smaller than the shape (the unsafe direction)."""
        if self.kind == "mesh":
            return np.asarray(self.mesh.vertices, float)
        if self.kind == "box":
            local = trimesh.creation.box(extents=self.size).vertices
        elif self.kind == "cylinder":
            r, length = self.size
            local = trimesh.creation.cylinder(
                radius=r / np.cos(np.pi / CYLINDER_SECTIONS), height=length, sections=CYLINDER_SECTIONS
            ).vertices
        else:
            local = _ICOSPHERE.vertices * self.size[0] * _ICOSPHERE_OUT
        return trimesh.transform_points(np.asarray(local, float), self.origin)


def _element(element: yourdfpy.Visual | yourdfpy.Collision, urdf_path: Path, packages: PackageMap) -> Element:
    g = element.geometry
    origin = np.eye(4) if element.origin is None else np.asarray(element.origin, float)
    if g.mesh is not None:
        mesh = _load_mesh_file(resolve_mesh_path(g.mesh.filename, urdf_path, packages)).copy()
        if g.mesh.scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(g.mesh.scale, float), 3))
        return Element("mesh", np.eye(4), mesh=mesh.apply_transform(origin))
    if g.box is not None:
        return Element("box", origin, tuple(float(v) for v in g.box.size))
    if g.cylinder is not None:
        return Element("cylinder", origin, (float(g.cylinder.radius), float(g.cylinder.length)))
    if g.sphere is not None:
        return Element("sphere", origin, (float(g.sphere.radius),))
    raise RobotError(f"{urdf_path}: a geometry element has no mesh, box, cylinder or sphere")


def _axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 4, 4) homogeneous rotations about a unit axis (Rodrigues), one per angle."""
    x, y, z = axis
    c, s = np.cos(angles), np.sin(angles)
    t = 1.0 - c
    out = np.zeros((angles.shape[0], 4, 4))
    out[:, 0, 0] = t * x * x + c
    out[:, 0, 1] = t * x * y - s * z
    out[:, 0, 2] = t * x * z + s * y
    out[:, 1, 0] = t * x * y + s * z
    out[:, 1, 1] = t * y * y + c
    out[:, 1, 2] = t * y * z - s * x
    out[:, 2, 0] = t * x * z - s * y
    out[:, 2, 1] = t * y * z + s * x
    out[:, 2, 2] = t * z * z + c
    out[:, 3, 3] = 1.0
    return out


@dataclass(frozen=True)
class _LinkKinematics:
    parent: int  # index into Robot.link_names; -1 for the root
    origin: np.ndarray  # (4, 4) joint origin in the parent frame
    axis: np.ndarray | None  # unit axis when the joint is a configuration joint
    q_index: int | None  # column of q driving this link's joint


@dataclass(frozen=True)
class Robot:
    """A loaded robot. Build with `load_robot`; `fk` is vectorised over the whole batch."""

    urdf_path: Path
    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray  # (dof,) sampling range low per configuration joint
    upper: np.ndarray  # (dof,) sampling range high
    link_names: tuple[str, ...]  # topological order, root first
    # explicit package:// folders (robot.packages); ROS_PACKAGE_PATH and AMENT_PREFIX_PATH are read at use
    packages: PackageMap
    _kin: tuple[_LinkKinematics, ...] = field(repr=False)
    _urdf: yourdfpy.URDF = field(repr=False, compare=False)

    @property
    def dof(self) -> int:
        """Number of configuration joints."""
        return len(self.joint_names)

    @property
    def spec(self) -> tuple[str, tuple[str, ...], tuple[tuple[float, float], ...], PackageMap]:
        """Hashable, picklable description that `load_robot` rebuilds the same robot from."""
        return (
            str(self.urdf_path),
            self.joint_names,
            tuple(zip(self.lower.tolist(), self.upper.tolist())),
            self.packages,
        )

    def default_configuration(self) -> np.ndarray:
        """Zero pose, moved to mid-range for a joint whose sampling range excludes zero (as MoveIt does)."""
        q = np.zeros(self.dof)
        outside = (q < self.lower) | (q > self.upper)
        q[outside] = 0.5 * (self.lower + self.upper)[outside]
        return q

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, dof) configurations drawn uniformly from the sampling ranges."""
        return rng.uniform(self.lower, self.upper, size=(n, self.dof))

    def validate_q(self, q: np.ndarray) -> np.ndarray:
        """`q` as an (n, dof) float array of radians; RobotError for another shape or non-finite values."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.dof:
            raise RobotError(
                f"q must have shape (n, {self.dof}) for joints {list(self.joint_names)}, got {q.shape}"
            )
        if not np.isfinite(q).all():
            bad = int(np.argwhere(~np.isfinite(q))[0, 0])
            raise RobotError(f"q holds NaN or infinite values (first at row {bad})")
        return q

    def fk(self, q: np.ndarray, links: Sequence[str] | None = None) -> np.ndarray:
        """World transforms (n, n_links, 4, 4) of `links` (default: all, in `link_names` order)."""
        q = self.validate_q(q)
        n = q.shape[0]
        world = np.empty((len(self.link_names), n, 4, 4))
        for i, k in enumerate(self._kin):
            if k.parent < 0:
                world[i] = k.origin
                continue
            local = k.origin if k.q_index is None else k.origin @ _axis_rotations(k.axis, q[:, k.q_index])
            world[i] = world[k.parent] @ local
        index = range(len(self.link_names)) if links is None else [self.link_names.index(l) for l in links]
        return np.ascontiguousarray(world[list(index)].transpose(1, 0, 2, 3))

    def moving_joints(self) -> dict[str, frozenset[str]]:
        """Per link: the configuration joints whose motion moves it (every one on its path from the root)."""
        moved: list[frozenset[str]] = []
        for k in self._kin:
            above = moved[k.parent] if k.parent >= 0 else frozenset()
            moved.append(above | {self.joint_names[k.q_index]} if k.q_index is not None else above)
        return dict(zip(self.link_names, moved))

    @property
    def has_collision_geometry(self) -> bool:
        """Whether any link of the URDF has collision elements."""
        return any(link.collisions for link in self._urdf.robot.links)

    @property
    def simplified_source(self) -> str:
        """How the simplified model is made: the URDF's collision elements, or, for a URDF with visual
        elements only, the convex hull of each link's visual geometry (as the paper made its own)."""
        return "collision elements" if self.has_collision_geometry else "convex hulls of the visual geometry"

    def link_elements(self, geometry: Geometry) -> dict[str, list[Element]]:
        """Every link that has geometry of this kind, with its elements in the link frame."""
        if geometry not in GEOMETRIES:
            raise RobotError(f"unknown geometry {geometry!r}; choose one of {list(GEOMETRIES)}")
        collisions = geometry == "simplified" and self.has_collision_geometry
        out = {}
        for link in self._urdf.robot.links:
            elements = [
                _element(e, self.urdf_path, self.packages)
                for e in (link.collisions if collisions else link.visuals)
            ]
            if elements and geometry == "simplified" and not collisions:
                hull = trimesh.Trimesh(np.concatenate([e.enclosing_points() for e in elements])).convex_hull
                elements = [Element("mesh", np.eye(4), mesh=hull)]
            if elements:
                out[link.name] = elements
        return out

    def link_meshes(self, geometry: Geometry) -> dict[str, trimesh.Trimesh]:
        """Every link that has geometry of this kind, its elements tessellated and merged in the link frame."""
        return {
            link: trimesh.util.concatenate([e.tessellation() for e in els])
            for link, els in self.link_elements(geometry).items()
        }

    def source_hashes(self) -> dict[str, str]:
        """sha256 of the URDF and of every mesh file it references (see `urdf_files.source_hashes`)."""
        return urdf_files.source_hashes(self.urdf_path, self.packages)

    @property
    def urdf(self) -> yourdfpy.URDF:
        """The parsed yourdfpy URDF (its meshes not loaded)."""
        return self._urdf


def _parse_urdf(urdf_path: Path) -> yourdfpy.URDF:
    if not urdf_path.is_file():
        raise RobotError(f"URDF not found: {urdf_path}")
    try:
        return yourdfpy.URDF.load(
            str(urdf_path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as exc:  # yourdfpy/lxml raise assorted types on malformed XML
        raise RobotError(f"URDF {urdf_path}: cannot be parsed ({exc})") from exc


def _default_range(joint: yourdfpy.Joint) -> tuple[float, float]:
    """A revolute joint repeats its pose every 2 pi: its URDF limits where they span at most 2 pi,
    else the 2 pi window centred on their midpoint (the UR5e's +-2 pi give the paper's [-pi, pi]);
    continuous joints and joints without limits: [-pi, pi]."""
    if (
        joint.type == "continuous"
        or joint.limit is None
        or joint.limit.lower is None
        or joint.limit.upper is None
    ):
        return (-np.pi, np.pi)
    lo, hi = float(joint.limit.lower), float(joint.limit.upper)
    if not lo < hi:
        raise RobotError(
            f"joint {joint.name!r}: its URDF limits [{lo}, {hi}] hold no range; give its range in robot.ranges"
        )
    if hi - lo <= 2 * np.pi:
        return (lo, hi)
    mid = (lo + hi) / 2
    return (mid - np.pi, mid + np.pi)


def _config_joints(
    model: yourdfpy.URDF, urdf_path: Path, joints: Sequence[str] | None, default: bool
) -> tuple[str, ...]:
    """The configuration joints: `joints` checked against the URDF, or (None) its revolute/continuous
    joints (DEFAULT_JOINTS for the bundled robot, `default`)."""
    joint_map = {j.name: j for j in model.robot.joints}
    if joints is None:
        joints = (
            DEFAULT_JOINTS
            if default
            else [j.name for j in model.robot.joints if j.type in _CONFIG_JOINT_TYPES and j.mimic is None]
        )
    joints = tuple(joints)
    if not joints:
        raise RobotError(f"URDF {urdf_path}: no configuration joints (need at least one revolute joint)")
    for name in joints:
        if name not in joint_map:
            raise RobotError(f"joint {name!r} is not in {urdf_path.name}; its joints are {sorted(joint_map)}")
        if joint_map[name].type not in _CONFIG_JOINT_TYPES:
            raise RobotError(
                f"joint {name!r} is {joint_map[name].type}; configuration joints must be revolute or continuous"
            )
    if len(set(joints)) != len(joints):
        raise RobotError(f"configuration joints repeat a name: {list(joints)}")
    return joints


def _bounds(model: yourdfpy.URDF, joints: tuple[str, ...], ranges) -> list[tuple[float, float]]:
    """Each joint's sampling range: from `ranges` (a mapping by name, or a list in joint order), else
    `_default_range`; each finite with low < high."""
    joint_map = {j.name: j for j in model.robot.joints}
    if ranges is None or isinstance(ranges, Mapping):
        unknown = set(ranges or {}) - set(joints)
        if unknown:
            raise RobotError(
                f"sampling range given for {sorted(unknown)}, which are not configuration joints {list(joints)}"
            )
        bounds = [tuple((ranges or {}).get(j) or _default_range(joint_map[j])) for j in joints]
    else:
        bounds = [tuple(r) for r in ranges]
        if len(bounds) != len(joints):
            raise RobotError(f"{len(bounds)} sampling ranges for {len(joints)} joints")
    for name, (lo, hi) in zip(joints, bounds):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise RobotError(f"sampling range of joint {name!r}: need finite low < high, got [{lo}, {hi}]")
    return bounds


def _kinematic_tree(
    model: yourdfpy.URDF, urdf_path: Path, joints: tuple[str, ...]
) -> tuple[list[str], list[_LinkKinematics]]:
    """(link names, each link's kinematics) depth-first from the one root, so every parent precedes its
    children."""
    children = {j.child: j for j in model.robot.joints}
    roots = [l.name for l in model.robot.links if l.name not in children]
    if len(roots) != 1:
        raise RobotError(f"URDF {urdf_path}: expected one root link, found {roots}")
    by_parent: dict[str, list[yourdfpy.Joint]] = {}
    for j in model.robot.joints:
        by_parent.setdefault(j.parent, []).append(j)
    order, kin, stack = [], [], [(roots[0], None)]
    while stack:
        link, joint = stack.pop()
        order.append(link)
        if joint is None:
            kin.append(_LinkKinematics(-1, np.eye(4), None, None))
        else:
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
            q_index = joints.index(joint.name) if joint.name in joints else None
            axis = None
            if q_index is not None:
                axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
                axis = axis / np.linalg.norm(axis)
            kin.append(_LinkKinematics(order.index(joint.parent), origin, axis, q_index))
        stack.extend((j.child, j) for j in reversed(by_parent.get(link, [])))
    return order, kin


def load_robot(
    urdf: str | Path | None = None,
    joints: Sequence[str] | None = None,
    ranges: Mapping[str, tuple[float, float]] | Sequence[tuple[float, float]] | None = None,
    packages: Mapping[str, str] | PackageMap | None = None,
) -> Robot:
    """Load a robot from its URDF.

    Parameters
    ----------
    urdf
        Path of the URDF; None: the bundled mobile UR5e + Robotiq 2F-85.
    joints
        The configuration joints, in order; None: the URDF's revolute/continuous joints without mimic
        (for the default robot, its six arm joints).
    ranges
        Sampling range (low, high) in radians per joint: a mapping by joint name, or a sequence in joint
        order. None, or a joint missing from the mapping: the joint's URDF limits, or a 2 pi window inside
        them where they are wider (continuous joints: [-pi, pi]; the default robot: the paper's [-pi, pi]).
    packages
        package:// names mapped to folders, searched ahead of ROS_PACKAGE_PATH and installed Python
        packages.

    Returns
    -------
    Robot
        Its configuration joints, sampling ranges, links in kinematic order and forward kinematics.

    Raises
    ------
    RobotError
        A missing or malformed URDF, an unknown or non-revolute joint, a repeated joint, a bad range, or
        not exactly one root link.
    """
    urdf_path = urdf_files.urdf_path(urdf)
    model = _parse_urdf(urdf_path)
    joints = _config_joints(model, urdf_path, joints, default=urdf is None)
    bounds = _bounds(model, joints, ranges)
    order, kin = _kinematic_tree(model, urdf_path, joints)
    return Robot(
        urdf_path=urdf_path,
        name=model.robot.name,
        joint_names=joints,
        lower=np.array([b[0] for b in bounds], float),
        upper=np.array([b[1] for b in bounds], float),
        link_names=tuple(order),
        packages=package_map(packages),
        _kin=tuple(kin),
        _urdf=model,
    )
