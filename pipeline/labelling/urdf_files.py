"""The files a robot is made of, found without loading any of them: the URDF (the bundled one by
default), package:// folders resolved as ROS and ROS 2 do, and the sha256 of the URDF and of every mesh
it references. Light on purpose (no trimesh, no yourdfpy): the generate stage's cache key, and so every
`status`, hashes these files.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping

from pipeline.engine.errors import RobotError

DEFAULT_URDF = Path(__file__).resolve().parents[1] / "robots" / "mobile_ur5e_2f85.urdf"
PackageMap = tuple[tuple[str, str], ...]  # (ROS package name, directory), hashable for worker specs


def _ros_packages(ros_package_path: str) -> dict[str, Path]:
    """Packages under ROS_PACKAGE_PATH as catkin/ament lay them out: every folder holding a package.xml,
    named by its <name> tag and by the folder's own name where the two disagree (example-robot-data's
    package.xml says example_robot_descriptions while its URDFs say package://example-robot-data); the
    first root wins, as in ROS."""
    found: dict[str, Path] = {}
    for root in filter(None, ros_package_path.split(os.pathsep)):
        for folder, subdirs, files in os.walk(root):
            if "package.xml" in files:
                subdirs.clear()  # a package does not hold packages (rospack stops here too)
                match = re.search(
                    r"<name>\s*([^<\s]+)\s*</name>", Path(folder, "package.xml").read_text(errors="replace")
                )
                for name in (match.group(1) if match else None, Path(folder).name):
                    if name:
                        found.setdefault(name, Path(folder))
    return found


AMENT_INDEX = Path("share", "ament_index", "resource_index", "packages")  # one marker file per package


def _ament_packages(ament_prefix_path: str) -> dict[str, Path]:
    """Packages of the ament index under AMENT_PREFIX_PATH, as ROS 2 resolves them: a marker file
    <prefix>/share/ament_index/resource_index/packages/NAME means the package's folder is
    <prefix>/share/NAME; the first prefix wins."""
    found: dict[str, Path] = {}
    for prefix in filter(None, ament_prefix_path.split(os.pathsep)):
        index = Path(prefix) / AMENT_INDEX
        if index.is_dir():
            for marker in sorted(index.iterdir()):
                if (Path(prefix) / "share" / marker.name).is_dir():
                    found.setdefault(marker.name, Path(prefix) / "share" / marker.name)
    return found


def package_dir(package: str, packages: PackageMap = (), where: str = "") -> Path:
    """A package:// NAME's folder: robot.packages first, then ROS_PACKAGE_PATH, then the ament index
    under AMENT_PREFIX_PATH (ROS 2), then an installed Python package of that name. The error lists
    every place it looked."""
    explicit = dict(packages)
    if package in explicit:
        return Path(explicit[package])
    ros_path = os.environ.get("ROS_PACKAGE_PATH", "")
    ros = _ros_packages(ros_path)
    if package in ros:
        return ros[package]
    ament_path = os.environ.get("AMENT_PREFIX_PATH", "")
    ament = _ament_packages(ament_path)
    if package in ament:
        return ament[package]
    spec = importlib.util.find_spec(package) if package.isidentifier() else None
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    raise RobotError(
        f"{where}package {package!r} not found; looked in robot.packages ({sorted(explicit) or 'empty'}), "
        f"ROS_PACKAGE_PATH ({ros_path or 'not set'}: packages {sorted(ros) or 'none'}), "
        f"AMENT_PREFIX_PATH's ament index ({ament_path or 'not set'}: packages {sorted(ament) or 'none'}) "
        f"and the installed Python packages"
    )


def resolve_mesh_path(filename: str, urdf_path: Path, packages: PackageMap = ()) -> Path:
    """Turn a URDF mesh reference into an existing file path, or raise naming the reference."""
    where = f"mesh {filename!r} in {urdf_path}: "
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        path = package_dir(package, packages, where) / rest
    elif filename.startswith("file://"):
        path = Path(filename[len("file://") :])
    else:
        path = Path(filename) if Path(filename).is_absolute() else urdf_path.parent / filename
    if not path.is_file():
        raise RobotError(f"{where}file not found ({path})")
    return path


def package_map(packages: Mapping[str, str] | PackageMap | None) -> PackageMap:
    """robot.packages as a hashable PackageMap: (name, resolved folder) pairs sorted by name;
    None -> ()."""
    items = packages.items() if isinstance(packages, Mapping) else (packages or ())
    return tuple(sorted((name, str(Path(folder).resolve())) for name, folder in items))


def urdf_path(urdf: str | Path | None) -> Path:
    """The URDF file of params' robot.urdf: the bundled robot for None."""
    return Path(urdf).resolve() if urdf is not None else DEFAULT_URDF


def mesh_filenames(path: Path) -> set[str]:
    """Every mesh filename the URDF's links reference in a visual or collision geometry, as written."""
    if not path.is_file():
        raise RobotError(f"URDF not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotError(f"URDF {path}: cannot be parsed ({exc})") from exc
    return {
        m.get("filename")
        for kind in ("visual", "collision")
        for m in root.findall(f"link/{kind}/geometry/mesh")
        if m.get("filename")
    }


def source_hashes(
    urdf: str | Path | None = None, packages: Mapping[str, str] | PackageMap | None = None
) -> dict[str, str]:
    """sha256 of the URDF ('urdf') and of every mesh file either geometry references (keyed as the URDF
    names it), without loading any mesh: what a labelled dataset depends on besides the code, for the
    bundled robot too (an edited URDF, an upgraded mesh package)."""
    path, pkgs = urdf_path(urdf), package_map(packages)
    files = {"urdf": path, **{n: resolve_mesh_path(n, path, pkgs) for n in sorted(mesh_filenames(path))}}
    return file_hashes(files)


def hash_state_path() -> Path:
    """Where file_hashes keeps its memo: $PE_SELFCOLLISION_HASH_STATE, else the user's cache folder."""
    default = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pe-selfcollision"
    return Path(os.environ.get("PE_SELFCOLLISION_HASH_STATE") or default / "file-hashes.json")


RACY_S = 2.0  # a file modified this recently may change again within one timestamp tick: never memoised


def file_hashes(files: Mapping[str, Path]) -> dict[str, str]:
    """name -> sha256 of each file's content, memoised as DVC's state does: by resolved path, size and
    modification time, so an unchanged stat reads nothing and any change rehashes. The content hash is
    still what callers key on; the memo only saves reading the bytes. A memo that cannot be read or
    written is ignored."""
    state_path = hash_state_path()
    try:
        state = json.loads(state_path.read_text())
    except (OSError, ValueError):
        state = {}
    hashes, now, changed = {}, time.time(), False
    for name, file in files.items():
        st, key = file.stat(), str(file.resolve())
        stamp = [st.st_size, st.st_mtime_ns]
        if isinstance(state.get(key), list) and state[key][:2] == stamp:
            hashes[name] = state[key][2]
            continue
        hashes[name] = hashlib.sha256(file.read_bytes()).hexdigest()
        if now - st.st_mtime > RACY_S:
            state[key], changed = [*stamp, hashes[name]], True
    if changed:
        try:  # atomic: a concurrent writer loses entries at worst, never corrupts the file
            state_path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile("w", dir=state_path.parent, delete=False, suffix=".tmp") as tmp:
                json.dump(state, tmp)
            os.replace(tmp.name, state_path)
        except OSError:
            pass
    return hashes
