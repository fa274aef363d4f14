"""Robots as users have them: ROS package paths, joint limits, visual-only URDFs, exact primitives,
robots that cannot or almost never self-collide."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pipeline.engine.errors import RobotError
from pipeline.labelling import dataset
from pipeline.labelling.collision import AllowedCollisionMatrix, SelfCollisionChecker, adjacent_pairs
from pipeline.labelling.robot import load_robot
from tests.conftest import ROOT, box_link, joint, write_params


def ros_package(tmp_path: Path) -> Path:
    """A catkin-like workspace src/ with a package `example-robot-data` (the folder name differs, as in
    ament installs: the name comes from package.xml) holding a mesh and an unmodified-style URDF."""
    pkg = tmp_path / "ws" / "src" / "erd"
    meshes = pkg / "robots" / "panda_description" / "meshes"
    meshes.mkdir(parents=True)
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?><package format="3"><name>example-robot-data</name><version>4.0.0</version></package>'
    )
    trimesh.creation.box(extents=(0.1, 0.1, 0.4)).apply_translation((0, 0, 0.2)).export(meshes / "link.stl")
    mesh = '<geometry><mesh filename="package://example-robot-data/robots/panda_description/meshes/link.stl"/></geometry>'
    links = "".join(
        f'<link name="l{i}"><visual>{mesh}</visual><collision>{mesh}</collision></link>' for i in range(4)
    )
    joints = "".join(joint(f"j{i}", f"l{i - 1}", f"l{i}", xyz=(0, 0, 0.4), axis="0 1 0") for i in range(1, 4))
    urdf = pkg / "robots" / "panda_description" / "urdf" / "panda.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(f'<?xml version="1.0"?><robot name="panda_like">{links}{joints}</robot>')
    return urdf


def test_package_paths_resolve_like_ros(tmp_path, monkeypatch):
    urdf = ros_package(tmp_path)
    elsewhere = tmp_path / "copy.urdf"  # outside the package: only package:// can find the mesh
    elsewhere.write_text(urdf.read_text())
    # neither ROS path from the machine: a ROS 2 install or example-robot-data's cmeel prefix would resolve it
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with pytest.raises(RobotError) as err:
        load_robot(elsewhere).link_meshes("precise")
    for place in (
        "'example-robot-data' not found",
        "robot.packages (empty)",
        "ROS_PACKAGE_PATH (not set",
        "installed Python packages",
    ):
        assert place in str(err.value)
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'nothing'}:{tmp_path / 'ws'}")
    via_ros = load_robot(elsewhere).link_meshes("precise")
    assert len(via_ros) == 4 and all(len(m.faces) == 12 for m in via_ros.values())
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    via_map = load_robot(elsewhere, packages={"example-robot-data": str(tmp_path / "ws" / "src" / "erd")})
    assert (
        len(via_map.link_meshes("precise")) == 4
        and "package://example-robot-data/robots/panda_description/meshes/link.stl" in via_map.source_hashes()
    )


def test_ros2_ament_index_and_folder_names_resolve(tmp_path, monkeypatch):
    """example-robot-data as its PyPI wheel lays it out: the URDFs say package://example-robot-data, the
    package.xml says example_robot_descriptions, and the ament index lists example-robot-data."""
    urdf = ros_package(tmp_path)
    xml = urdf.parents[3] / "package.xml"
    xml.write_text(
        xml.read_text().replace("<name>example-robot-data</name>", "<name>example_robot_descriptions</name>")
    )
    elsewhere = tmp_path / "copy.urdf"
    elsewhere.write_text(urdf.read_text())
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    with pytest.raises(RobotError, match="'example-robot-data' not found"):
        load_robot(elsewhere).link_meshes("precise")  # the folder is called erd: neither name matches
    (tmp_path / "ws" / "src" / "erd").rename(tmp_path / "ws" / "src" / "example-robot-data")
    assert len(load_robot(elsewhere).link_meshes("precise")) == 4  # the folder's own name
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    prefix = tmp_path / "install"
    (prefix / "share").mkdir(parents=True)
    (tmp_path / "ws" / "src" / "example-robot-data").rename(prefix / "share" / "example-robot-data")
    with pytest.raises(RobotError) as err:
        load_robot(elsewhere).link_meshes("precise")
    assert "AMENT_PREFIX_PATH's ament index (not set" in str(err.value)
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "example-robot-data").write_text("")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nothing'}:{prefix}")
    meshes = load_robot(elsewhere).link_meshes("precise")
    assert len(meshes) == 4 and all(len(m.faces) == 12 for m in meshes.values())


def test_ranges_default_to_urdf_limits_or_a_turn_inside_them(tmp_path):
    body = (
        '<link name="a"/><link name="b"/><link name="c"/><link name="d"/>'
        '<joint name="narrow" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 '
        '0 1"/><limit lower="-1" upper="2" effort="1" velocity="1"/></joint>'
        '<joint name="wide" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 '
        '0 1"/><limit lower="-6.3" upper="6.3" effort="1" velocity="1"/></joint>'
        '<joint name="spin" type="continuous"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/></joint>'
    )
    path = tmp_path / "limits.urdf"
    path.write_text(f'<robot name="limits">{body}</robot>')
    robot = load_robot(path)
    # within a turn: the limits; +-6.3: the turn around 0
    np.testing.assert_allclose(robot.lower, [-1, -np.pi, -np.pi])
    np.testing.assert_allclose(robot.upper, [2, np.pi, np.pi])
    assert load_robot(path, ranges={"wide": (0.0, 1.0)}).lower.tolist() == [-1, 0.0, -np.pi]
    kinova = tmp_path / "kinova.urdf"  # Kinova Jaco2's joint 2: the whole of [0.820, 5.463], not [0.820, pi]
    kinova.write_text(
        path.read_text()
        .replace('lower="-1" upper="2"', 'lower="0.820" upper="5.463"')
        .replace('lower="-6.3" upper="6.3"', 'lower="-5" upper="3"')
    )
    robot = load_robot(kinova)
    # -5..3 is wider than a turn: the turn around its midpoint -1
    np.testing.assert_allclose(robot.lower, [0.820, -1 - np.pi, -np.pi])
    np.testing.assert_allclose(robot.upper, [5.463, -1 + np.pi, np.pi])
    empty = tmp_path / "empty.urdf"
    empty.write_text(path.read_text().replace('lower="-1" upper="2"', 'lower="2" upper="2"'))
    with pytest.raises(RobotError, match=r"joint 'narrow': its URDF limits \[2.0, 2.0\] hold no range"):
        load_robot(empty)


def test_visual_only_urdf_gets_convex_hulls(tmp_path):
    """A visual-only arm whose links are L-shaped (non-convex): the simplified model is each link's
    convex hull, which labels at least every precise collision as a collision on these samples."""

    def ell(name):
        a = trimesh.creation.box(extents=(0.3, 0.05, 0.05)).apply_translation((0.15, 0, 0))
        b = trimesh.creation.box(extents=(0.05, 0.3, 0.05)).apply_translation((0.3, 0.15, 0))
        trimesh.util.concatenate([a, b]).export(tmp_path / f"{name}.stl")
        return (
            f'<link name="{name}"><visual><geometry><mesh filename="{name}.stl"/></geometry></visual></link>'
        )

    body = (
        ell("l0")
        + ell("l1")
        + ell("l2")
        + joint("j1", "l0", "l1", xyz=(0.35, 0.3, 0.0))
        + joint("j2", "l1", "l2", xyz=(0.35, 0.3, 0.0))
    )
    path = tmp_path / "visual_only.urdf"
    path.write_text(f'<robot name="visual_only">{body}</robot>')
    robot = load_robot(path)
    assert robot.simplified_source == "convex hulls of the visual geometry"
    hulls = robot.link_meshes("simplified")
    assert set(hulls) == {"l0", "l1", "l2"} and all(m.is_convex for m in hulls.values())
    precise, simplified = (SelfCollisionChecker(robot, g, n_samples=100) for g in ("precise", "simplified"))
    q = robot.sample(400, np.random.default_rng(0))
    p, s = precise.check(q), simplified.check(q)
    assert 0 < p.sum() < s.sum() and not (p & ~s).any()


def primitive_robot(tmp_path: Path, base: str, d: float) -> Path:
    """A fixed primitive at the origin and a 1 cm sphere carried on a circle of radius d around the z axis."""
    body = (
        f'<link name="base"><collision>{base}</collision></link>'
        '<link name="arm"><collision><origin xyz="0 0 1"/><geometry><box size="0.01 0.01 '
        '0.01"/></geometry></collision></link>'
        '<link name="tip"><collision><geometry><sphere radius="0.01"/></geometry></collision></link>'
        + joint("turn", "base", "arm")
        + joint("weld", "arm", "tip", "fixed", xyz=(d, 0, 0))
    )
    path = tmp_path / f"prim_{d}.urdf"
    path.write_text(f'<robot name="primitives">{body}</robot>')
    return path


@pytest.mark.parametrize(
    "shape,reach",
    [
        # round: the same reach at every angle
        (
            '<geometry><cylinder radius="0.1" length="0.2"/></geometry>',
            lambda a: 0.1,
        ),
        (
            '<geometry><box size="0.2 0.2 0.2"/></geometry>',
            lambda a: 0.1 / max(abs(np.cos(a)), abs(np.sin(a))),
        ),
    ],
)
def test_primitives_are_exact(tmp_path, shape, reach):
    """Against the analytic answer: the sphere (r = 1 cm) touches the shape iff its centre is within
    reach(angle) + 1 cm (for the box: along the ray, which is exact at the face centres and corners we
    sample). 0.2 mm inside or outside; a 32-sided prism would already miss 0.5 mm inside the cylinder."""
    angles = np.array([0.0, np.pi / 32, np.pi / 4, 1.0, 2.5, -2.0])
    for sign in (-1, 1):
        for a in angles:
            d = reach(a) + 0.01 + sign * 2e-4
            if shape.startswith("<geometry><box") and not np.isclose(a % (np.pi / 4), 0):
                continue  # off the axes and diagonals the ray distance is not the box's distance
            robot = load_robot(primitive_robot(tmp_path, shape, d), joints=["turn"])
            links = ("base", "arm", "tip")
            acm = AllowedCollisionMatrix(links, {p: "adjacent" for p in adjacent_pairs(robot, links)})
            checker = SelfCollisionChecker(robot, "simplified", acm)
            assert checker.n_primitives == 3
            assert checker.check(np.array([[a]]))[0] == (sign < 0), (a, sign)


def test_never_colliding_robots_stop_with_a_clear_error(tmp_path, toy_urdf):
    two = tmp_path / "two.urdf"  # two links, one joint: the only pair is adjacent
    two.write_text(
        '<robot name="two">'
        + box_link("base", (0.2, 0.2, 0.2))
        + box_link("link1", (0.5, 0.05, 0.05), (0.45, 0, 0))
        + joint("j1", "base", "link1")
        + "</robot>"
    )
    robot = load_robot(two)
    checker = SelfCollisionChecker(robot, "precise", n_samples=50)
    with pytest.raises(
        RobotError, match="robot 'two': the allowed-collision matrix leaves no pair of links to check"
    ):
        dataset.label_until_balanced([checker], 10, 0, 100, tmp_path, 1)
    # the toy arm with its elbow held straight never folds back into the base
    toy = load_robot(toy_urdf, ranges={"j2": (-0.1, 0.1)})
    straight = SelfCollisionChecker(
        toy,
        "precise",
        AllowedCollisionMatrix(
            ("base", "link1", "link2"), {("base", "link1"): "adjacent", ("link1", "link2"): "adjacent"}
        ),
    )
    (tmp_path / "w").mkdir()
    with pytest.raises(
        RobotError,
        match=r"1,000 draws \(generate.max_draws = 1,000\) gave 0 collisions and 1,000 free configurations \(collision rate 0.00e\+00\)",  # noqa: E501
    ):
        dataset.label_until_balanced(
            [straight], 100, 0, 500, tmp_path / "w", 1, max_draws=1000, progress=False
        )


def test_labelling_without_the_simplified_model(tmp_path, toy_urdf):
    """The precise checker alone labels only the precise model: the same draws and labels as with both, no
    simplified labels in memory, in the chunks or in the split; a rerun reuses those chunks."""
    toy = load_robot(toy_urdf)
    precise, simplified = (
        SelfCollisionChecker(toy, "precise", n_samples=50),
        SelfCollisionChecker(toy, "simplified", n_samples=50),
    )
    (tmp_path / "both").mkdir(), (tmp_path / "one").mkdir()
    both = dataset.label_until_balanced(
        [precise, simplified], 30, 0, 100, tmp_path / "both", 1, progress=False
    )
    one = dataset.label_until_balanced([precise], 30, 0, 100, tmp_path / "one", 1, progress=False)
    assert np.array_equal(one.q, both.q) and np.array_equal(one.precise, both.precise)
    assert np.array_equal(both.labels["simplified"], simplified.check(both.q, n_jobs=1))
    assert set(one.labels) == set(one.seconds) == {"precise"}
    with np.load(next((tmp_path / "one").glob("chunk_*.npz"))) as z:
        assert set(z.files) == {"q", "precise"}
    again = dataset.label_until_balanced([precise], 30, 0, 100, tmp_path / "one", 1, progress=False)
    assert again.chunks_reused == len(list((tmp_path / "one").glob("chunk_*.npz"))) and np.array_equal(
        again.precise, one.precise
    )
    df = dataset.balance_and_split(one, dataset.SplitSizes(20, 5, 5), toy.joint_names, 0)
    assert "collision_simplified" not in df and len(df) == 60
    with pytest.raises(ValueError, match=r"the precise geometry first.*got \['simplified', 'precise'\]"):
        dataset.label_until_balanced([simplified, precise], 30, 0, 100, tmp_path / "one", 1, progress=False)


def test_cli_errors_for_uncheckable_robots(tmp_path, toy_urdf):
    two = tmp_path / "two.urdf"
    two.write_text(
        '<robot name="two">'
        + '<link name="a"><visual><geometry><box size="1 1 1"/></geometry></visual></link>'
        '<link name="b"><visual><geometry><box size="1 1 1"/></geometry></visual></link>'
        + joint("j", "a", "b")
        + "</robot>"
    )
    path = write_params(tmp_path, "smoke", robot={"urdf": str(two), "acm_samples": 50})
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "run", "generate", "--params", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert (
        proc.returncode == 2
        and "leaves no pair of links to check" in proc.stderr
        and "Traceback" not in proc.stderr
    )
    assert not (tmp_path / "results" / "generate").exists()
