"""Robot model: URDF through yourdfpy, meshes through trimesh, batch forward kinematics in numpy.

Any URDF works. The configuration joints (the classifier's inputs) must be revolute or continuous;
every other movable joint is held at zero. Mesh paths may be relative to the URDF, absolute, file://,
or package://NAME/... where NAME is an installed Python package (airo_models ships the default meshes).
"""

from __future__ import annotations

import hashlib
import importlib.util
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal, Mapping, Sequence

import numpy as np
import trimesh
import yourdfpy

from pipeline.errors import RobotError

DEFAULT_URDF = Path(__file__).with_name("robots") / "mobile_ur5e_2f85.urdf"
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


def resolve_mesh_path(filename: str, urdf_path: Path) -> Path:
    """Turn a URDF mesh reference into an existing file path, or raise naming the reference."""
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise RobotError(f"mesh {filename!r} in {urdf_path}: Python package {package!r} is not installed")
        path = Path(next(iter(spec.submodule_search_locations))) / rest
    elif filename.startswith("file://"):
        path = Path(filename[len("file://") :])
    else:
        path = Path(filename) if Path(filename).is_absolute() else urdf_path.parent / filename
    if not path.is_file():
        raise RobotError(f"mesh {filename!r} in {urdf_path}: file not found ({path})")
    return path


@lru_cache(maxsize=64)
def _load_mesh_file(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise RobotError(f"mesh {path}: cannot be read ({exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise RobotError(f"mesh {path}: holds no triangles")
    return mesh


def _element_mesh(element: yourdfpy.Visual | yourdfpy.Collision, urdf_path: Path) -> tuple[trimesh.Trimesh, Path | None]:
    """One visual/collision element as a triangle mesh in its link frame (primitives tessellated)."""
    g = element.geometry
    source: Path | None = None
    if g.mesh is not None:
        source = resolve_mesh_path(g.mesh.filename, urdf_path)
        mesh = _load_mesh_file(source).copy()
        if g.mesh.scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(g.mesh.scale, float), 3))
    elif g.box is not None:
        mesh = trimesh.creation.box(extents=g.box.size)
    elif g.cylinder is not None:
        mesh = trimesh.creation.cylinder(radius=g.cylinder.radius, height=g.cylinder.length, sections=32)
    elif g.sphere is not None:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=g.sphere.radius)
    else:
        raise RobotError(f"{urdf_path}: a geometry element has no mesh, box, cylinder or sphere")
    if element.origin is not None:
        mesh.apply_transform(element.origin)
    return mesh, source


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
    _kin: tuple[_LinkKinematics, ...] = field(repr=False)
    _urdf: yourdfpy.URDF = field(repr=False, compare=False)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def spec(self) -> tuple[str, tuple[str, ...], tuple[tuple[float, float], ...]]:
        """Hashable, picklable description that `load_robot` rebuilds the same robot from."""
        return (str(self.urdf_path), self.joint_names, tuple(zip(self.lower.tolist(), self.upper.tolist())))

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
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.dof:
            raise RobotError(f"q must have shape (n, {self.dof}) for joints {list(self.joint_names)}, got {q.shape}")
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

    def link_meshes(self, geometry: Geometry) -> dict[str, trimesh.Trimesh]:
        """Every link that has geometry of this kind, its elements merged into one mesh in the link frame."""
        if geometry not in GEOMETRIES:
            raise RobotError(f"unknown geometry {geometry!r}; choose one of {list(GEOMETRIES)}")
        meshes = {}
        for link in self._urdf.robot.links:
            elements = link.visuals if geometry == "precise" else link.collisions
            if elements:
                meshes[link.name] = trimesh.util.concatenate([_element_mesh(e, self.urdf_path)[0] for e in elements])
        return meshes

    def source_hashes(self) -> dict[str, str]:
        """sha256 of the URDF and of every mesh file it references (see `source_hashes`)."""
        return _source_hashes(self.urdf_path, self._urdf)

    @property
    def urdf(self) -> yourdfpy.URDF:
        return self._urdf


def _parse_urdf(urdf_path: Path) -> yourdfpy.URDF:
    if not urdf_path.is_file():
        raise RobotError(f"URDF not found: {urdf_path}")
    try:
        return yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy/lxml raise assorted types on malformed XML
        raise RobotError(f"URDF {urdf_path}: cannot be parsed ({exc})") from exc


def _source_hashes(urdf_path: Path, model: yourdfpy.URDF) -> dict[str, str]:
    names = {e.geometry.mesh.filename for link in model.robot.links for e in [*link.visuals, *link.collisions] if e.geometry.mesh is not None}
    files = {"urdf": urdf_path, **{n: resolve_mesh_path(n, urdf_path) for n in sorted(names)}}
    return {n: hashlib.sha256(f.read_bytes()).hexdigest() for n, f in files.items()}


def source_hashes(urdf: str | Path | None = None) -> dict[str, str]:
    """sha256 of the URDF ('urdf') and of every mesh file either geometry references (keyed as the URDF
    names it), without loading any mesh: what a labelled dataset depends on besides the code, for the
    bundled robot too (an edited URDF, an upgraded mesh package)."""
    urdf_path = Path(urdf).resolve() if urdf is not None else DEFAULT_URDF
    return _source_hashes(urdf_path, _parse_urdf(urdf_path))


def load_robot(
    urdf: str | Path | None = None,
    joints: Sequence[str] | None = None,
    ranges: Mapping[str, tuple[float, float]] | Sequence[tuple[float, float]] | None = None,
) -> Robot:
    """Load a robot. None -> the bundled mobile UR5e + Robotiq 2F-85; joints None -> the URDF's
    revolute/continuous joints (the six arm joints for the default robot); ranges None -> [-pi, pi] each
    (the paper's sampling range). `ranges` maps joint name -> (low, high) or lists them in joint order."""
    urdf_path = Path(urdf).resolve() if urdf is not None else DEFAULT_URDF
    model = _parse_urdf(urdf_path)
    joint_map = {j.name: j for j in model.robot.joints}
    if joints is None:
        joints = DEFAULT_JOINTS if urdf is None else [j.name for j in model.robot.joints if j.type in _CONFIG_JOINT_TYPES and j.mimic is None]
    joints = tuple(joints)
    if not joints:
        raise RobotError(f"URDF {urdf_path}: no configuration joints (need at least one revolute joint)")
    for name in joints:
        if name not in joint_map:
            raise RobotError(f"joint {name!r} is not in {urdf_path.name}; its joints are {sorted(joint_map)}")
        if joint_map[name].type not in _CONFIG_JOINT_TYPES:
            raise RobotError(f"joint {name!r} is {joint_map[name].type}; configuration joints must be revolute or continuous")
    if len(set(joints)) != len(joints):
        raise RobotError(f"configuration joints repeat a name: {list(joints)}")

    if ranges is None:
        bounds = [(-np.pi, np.pi)] * len(joints)
    elif isinstance(ranges, Mapping):
        unknown = set(ranges) - set(joints)
        if unknown:
            raise RobotError(f"sampling range given for {sorted(unknown)}, which are not configuration joints {list(joints)}")
        bounds = [tuple(ranges.get(j, (-np.pi, np.pi))) for j in joints]
    else:
        bounds = [tuple(r) for r in ranges]
        if len(bounds) != len(joints):
            raise RobotError(f"{len(bounds)} sampling ranges for {len(joints)} joints")
    for name, (lo, hi) in zip(joints, bounds):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise RobotError(f"sampling range of joint {name!r}: need finite low < high, got [{lo}, {hi}]")

    children = {j.child: j for j in model.robot.joints}
    roots = [l.name for l in model.robot.links if l.name not in children]
    if len(roots) != 1:
        raise RobotError(f"URDF {urdf_path}: expected one root link, found {roots}")
    by_parent: dict[str, list[yourdfpy.Joint]] = {}
    for j in model.robot.joints:
        by_parent.setdefault(j.parent, []).append(j)
    order, kin, stack = [], [], [(roots[0], None)]
    while stack:  # depth-first, so every parent precedes its children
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
    return Robot(
        urdf_path=urdf_path,
        name=model.robot.name,
        joint_names=joints,
        lower=np.array([b[0] for b in bounds], float),
        upper=np.array([b[1] for b in bounds], float),
        link_names=tuple(order),
        _kin=tuple(kin),
        _urdf=model,
    )
