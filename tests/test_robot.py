import numpy as np
import pytest
import yourdfpy

from pipeline.errors import RobotError
from pipeline.robot import DEFAULT_JOINTS, load_robot
from tests.conftest import box_link, joint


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
    assert all(
        "airo_models" in p for p in robot.source_hashes() if p != "urdf"
    )  # meshes come from the installed package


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
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(
        '<robot name="f">'
        + box_link("a", (1, 1, 1))
        + box_link("b", (1, 1, 1))
        + joint("weld", "a", "b", "fixed")
        + "</robot>"
    )
    with pytest.raises(RobotError, match="'weld' is fixed"):
        load_robot(fixed, joints=["weld"])
    slider = tmp_path / "slider.urdf"
    slider.write_text(
        '<robot name="s">'
        + box_link("a", (1, 1, 1))
        + box_link("b", (1, 1, 1))
        + joint("slide", "a", "b", "prismatic")
        + "</robot>"
    )
    with pytest.raises(RobotError, match="'slide' is prismatic"):
        load_robot(slider, joints=["slide"])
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
