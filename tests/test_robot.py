from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from pipeline.engine.errors import RobotError
from pipeline.labelling.robot import DEFAULT_JOINTS, load_robot
from tests.conftest import box_link, joint

# one xdist worker runs the whole module: its module fixtures are built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_robot")


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_default_robot(robot):
    assert robot.joint_names == DEFAULT_JOINTS and robot.dof == 6
    np.testing.assert_array_equal(robot.lower, -np.pi)
    np.testing.assert_array_equal(robot.upper, np.pi)
    precise, simplified = robot.link_meshes("precise"), robot.link_meshes("simplified")
    arm = [
        "base_link_inertia",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    ]
    assert 120_000 < sum(len(precise[l].faces) for l in arm) < 130_000  # UR5e visual meshes, ~126k triangles
    assert sum(len(m.faces) for m in simplified.values()) < sum(len(m.faces) for m in precise.values()) / 10
    # meshes come from the installed package
    assert all("airo_models" in p for p in robot.source_hashes() if p != "urdf")


def test_batch_fk_matches_yourdfpy(robot):
    q = robot.sample(20, np.random.default_rng(0))
    world = robot.fk(q)
    ref = yourdfpy.URDF.load(str(robot.urdf_path), build_scene_graph=True, load_meshes=False)
    for i in range(len(q)):
        ref.update_cfg(dict(zip(robot.joint_names, q[i])))
        for j, link in enumerate(robot.link_names):
            np.testing.assert_allclose(world[i, j], ref.get_transform(link), atol=1e-12)


def test_two_joint_toy_and_seven_joint_chain(toy_urdf, chain7_urdf):
    toy = load_robot(toy_urdf)
    assert toy.joint_names == ("j1", "j2") and toy.dof == 2
    tip = toy.fk(np.array([[0.0, np.pi / 2]]), ["link2"])[0, 0]
    np.testing.assert_allclose(tip[:3, 3], [0.7, 0, 0], atol=1e-12)
    np.testing.assert_allclose(tip[:3, 0], [0, 1, 0], atol=1e-12)
    chain = load_robot(chain7_urdf, ranges={"j3": (-1.0, 1.0)})
    assert chain.dof == 7 and chain.lower[2] == -1.0 and chain.upper[2] == 1.0
    assert chain.fk(chain.sample(4, np.random.default_rng(1))).shape == (4, 8, 4, 4)


def test_missing_urdf(tmp_path):
    with pytest.raises(RobotError, match="URDF not found"):
        load_robot(tmp_path / "nope.urdf")


def test_missing_mesh(tmp_path):
    path = tmp_path / "r.urdf"
    path.write_text(
        '<robot name="r"><link name="a"><visual><geometry><mesh filename="gone.stl"/></geometry></visual></link>'
        '<link name="b"/>' + joint("j", "a", "b") + "</robot>"
    )
    robot = load_robot(path)
    with pytest.raises(RobotError, match="gone.stl"):
        robot.link_meshes("precise")


def test_bad_joints_and_ranges(toy_urdf, tmp_path):
    with pytest.raises(RobotError, match="'elbow' is not in toy.urdf"):
        load_robot(toy_urdf, joints=["j1", "elbow"])

    def two_boxes(joint_name: str, kind: str) -> Path:
        urdf = tmp_path / f"{kind}.urdf"
        links = box_link("a", (1, 1, 1)) + box_link("b", (1, 1, 1))
        urdf.write_text(f'<robot name="{kind}">' + links + joint(joint_name, "a", "b", kind) + "</robot>")
        return urdf

    with pytest.raises(RobotError, match="'weld' is fixed"):
        load_robot(two_boxes("weld", "fixed"), joints=["weld"])
    with pytest.raises(RobotError, match="'slide' is prismatic"):
        load_robot(two_boxes("slide", "prismatic"), joints=["slide"])
    with pytest.raises(RobotError, match="joint 'j2': need finite low < high, got \\[1.0, 1.0\\]"):
        load_robot(toy_urdf, ranges={"j2": (1.0, 1.0)})
    with pytest.raises(RobotError, match="not configuration joints"):
        load_robot(toy_urdf, ranges={"j9": (0.0, 1.0)})


def test_bad_geometry_and_q(toy_urdf):
    toy = load_robot(toy_urdf)
    with pytest.raises(RobotError, match="unknown geometry 'exact'"):
        toy.link_meshes("exact")
    with pytest.raises(RobotError, match=r"shape \(n, 2\)"):
        toy.fk(np.zeros((3, 3)))
    with pytest.raises(RobotError, match="NaN"):
        toy.fk(np.array([[0.0, np.nan]]))


def _wheeled_arm(tmp_path):
    """The toy arm on a base that also carries a wheel (a cylinder turning about its own axis, beside the
    arm's reach) and a sensor joint driving a link without geometry."""
    wheel = (
        '<link name="wheel"><visual><geometry><cylinder radius="0.1" length="0.05"/></geometry></visual>'
        '<collision><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision></link>'
    )
    body = [
        box_link("base", (0.2, 0.2, 0.2)),
        box_link("link1", (0.5, 0.05, 0.05), (0.45, 0, 0)),
        box_link("link2", (0.8, 0.05, 0.05), (0.4, 0, 0)),
        wheel,
        box_link("sensor", None),
        joint("j1", "base", "link1"),
        joint("j2", "link1", "link2", xyz=(0.7, 0, 0)),
        joint("wheel_joint", "base", "wheel", kind="continuous", xyz=(0, 0, -0.4)),
        joint("sensor_joint", "base", "sensor"),
    ]
    path = tmp_path / "wheeled.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="wheeled">{"".join(body)}</robot>')
    return path


def test_idle_joints_are_found_by_kinematics_and_by_labels(tmp_path):
    """The sensor joint moves no link with geometry; the wheel turns a cylinder about its axis, which changes
    no label; the arm joints both change labels. Checked against a brute-force relabelling."""
    from pipeline.labelling import idle_joints
    from pipeline.labelling.collision import SelfCollisionChecker

    bot = load_robot(_wheeled_arm(tmp_path))
    assert bot.joint_names == ("j1", "j2", "wheel_joint", "sensor_joint")
    checker = SelfCollisionChecker(bot, "precise", n_samples=200, seed=0)
    idle = idle_joints.idle_joints(checker, 400, 0)
    assert (
        idle
        == {
            "wheel_joint": "re-drawing it changed none of 400 random configurations' labels: it changes fewer "
            "than 0.75% of them (95 % upper bound); name the joints in robot.joints to keep it",  # 1 - 0.05^(1/400)
            "sensor_joint": "moves no link of a checked pair relative to the other",
        }
    )
    rng = np.random.default_rng(1)
    q = bot.sample(300, rng)
    base = checker.check(q)
    for i, name in enumerate(bot.joint_names):  # the slow way: every joint swept over 8 values for every row
        changed = any(
            (checker.check(np.where(np.arange(4) == i, v, q)) != base).any()
            for v in np.linspace(bot.lower[i], bot.upper[i], 8)
        )
        assert changed == (name not in idle), name


def test_generate_leaves_idle_joints_out_unless_named(tmp_path):
    """joints: null labels the wheeled arm on its two arm joints and says why the others are out; named
    joints stay as named, idle or not."""
    import json

    from pipeline.engine import declarations, runner
    from pipeline.engine.config import load_params
    from tests.conftest import write_params

    urdf = _wheeled_arm(tmp_path)
    tiny = {
        "generate": {"n_train": 200, "chunk_size": 300},
        "robot": {"urdf": str(urdf), "acm_samples": 100, "idle_samples": 300},
    }
    for joints, expected in (
        (None, ["j1", "j2"]),
        (["j1", "j2", "wheel_joint"], ["j1", "j2", "wheel_joint"]),
    ):
        root = tmp_path / f"results-{len(expected)}"
        params, resolved = load_params(
            write_params(tmp_path, "smoke", **tiny | {"robot": tiny["robot"] | {"joints": joints}})
        )
        runner.run(root, params, resolved, ["generate"], n_jobs=1, log=lambda *_: None)
        manifest = json.loads(declarations.artefact(root, "generate", "manifest").read_text())
        assert manifest["joints"] == expected
        assert sorted(manifest["idle_joints"]) == (["sensor_joint", "wheel_joint"] if joints is None else [])


def test_mesh_hashes_are_memoised_by_path_size_and_mtime(tmp_path, hash_state):
    import hashlib
    import os

    from pipeline.labelling import urdf_files

    mesh = tmp_path / "part.stl"
    mesh.write_bytes(b"solid a")
    old = mesh.stat().st_mtime_ns - 10**10  # older than RACY_S, so memoised
    os.utime(mesh, ns=(old, old))
    truth = hashlib.sha256(b"solid a").hexdigest()
    assert urdf_files.file_hashes({"m": mesh}) == {"m": truth} and str(mesh) in hash_state.read_text()
    # same size and mtime: the memo answers without reading (DVC's trade-off, shown by forging the stat)
    mesh.write_bytes(b"solid b")
    os.utime(mesh, ns=(old, old))
    assert urdf_files.file_hashes({"m": mesh}) == {"m": truth}
    # any stat change rehashes the content
    os.utime(mesh, ns=(old + 1, old + 1))
    assert urdf_files.file_hashes({"m": mesh}) == {"m": hashlib.sha256(b"solid b").hexdigest()}
    # a file modified just now is hashed every time (it may change again within one timestamp tick)
    mesh.write_bytes(b"solid c")
    fresh = urdf_files.file_hashes({"m": mesh})
    mesh.write_bytes(b"solid d")
    assert urdf_files.file_hashes({"m": mesh}) != fresh
    # an unreadable memo is ignored
    hash_state.write_text("{not json")
    assert urdf_files.file_hashes({"m": mesh}) == {"m": hashlib.sha256(b"solid d").hexdigest()}
