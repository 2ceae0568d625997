"""The station's models: UR16e kinematics against Universal Robots' DH table, published
masses, actuators and limits; the assembled station (frames, home pose, perturbation)."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_polish.scenario import MODELS_DIR

# Universal Robots' published UR16e DH parameters.
DH_D = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]
DH_A = [0.0, -0.4784, -0.36, 0.0, 0.0, 0.0]
DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
UR_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
UR_MASSES = {
    "shoulder_link": 7.369,
    "upper_arm_link": 10.450,
    "forearm_link": 4.321,
    "wrist_1_link": 2.180,
    "wrist_2_link": 2.033,
    "wrist_3_link": 0.907,
}


def dh_forward_kinematics(q):
    """X_base_tool0 (4x4) from the standard DH convention."""
    X = np.eye(4)
    for qi, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
        X = X @ np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]]
        )
    return X


@pytest.fixture(scope="module")
def arm():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (model,) = parser.AddModels(url="package://drake_polish/ur16e/ur16e.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", model))
    plant.Finalize()
    return plant, model


def test_forward_kinematics_matches_dh(arm):
    plant, model = arm
    context = plant.CreateDefaultContext()
    base, tool0 = plant.GetFrameByName("base", model), plant.GetFrameByName("tool0", model)
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        plant.SetPositions(context, model, q)
        X = plant.CalcRelativeTransform(context, base, tool0).GetAsMatrix4()
        X_dh = dh_forward_kinematics(q)
        assert np.linalg.norm(X[:3, 3] - X_dh[:3, 3]) < 1e-4  # 0.1 mm
        R_err = X[:3, :3].T @ X_dh[:3, :3]
        angle = np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))
        assert angle < 1e-4


def test_zero_configuration_is_ur_home(arm):
    # At q = 0 a UR arm is stretched out along -x of `base` with tool0 z along -y.
    plant, model = arm
    context = plant.CreateDefaultContext()
    X = plant.CalcRelativeTransform(context, plant.GetFrameByName("base", model), plant.GetFrameByName("tool0", model))
    np.testing.assert_allclose(X.translation(), [-0.4784 - 0.36, -0.17415 - 0.11655, 0.1807 - 0.11985], atol=1e-9)
    np.testing.assert_allclose(X.rotation().col(2), [0, -1, 0], atol=1e-9)


def test_joints_limits_and_actuators(arm):
    plant, model = arm
    assert [
        plant.get_joint(i).name() for i in plant.GetJointIndices(model) if plant.get_joint(i).num_velocities() == 1
    ] == UR_JOINTS
    assert plant.num_actuators(model) == 6
    efforts = [330, 330, 150, 54, 54, 54]
    speeds = np.radians([120, 120, 180, 180, 180, 180])
    for name, effort, speed in zip(UR_JOINTS, efforts, speeds):
        joint = plant.GetJointByName(name, model)
        assert joint.velocity_upper_limits()[0] == pytest.approx(speed)
        assert joint.position_upper_limits()[0] == pytest.approx(np.pi if name == "elbow_joint" else 2 * np.pi)
        (actuator,) = [
            plant.get_joint_actuator(a)
            for a in plant.GetJointActuatorIndices(model)
            if plant.get_joint_actuator(a).joint().name() == name
        ]
        assert actuator.effort_limit() == pytest.approx(effort)
        assert actuator.default_reflected_inertia() == pytest.approx(0.1)


def test_published_masses(arm):
    plant, model = arm
    for link, mass in UR_MASSES.items():
        assert plant.GetBodyByName(link, model).default_mass() == pytest.approx(mass)
    total = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(model))
    assert total == pytest.approx(sum(UR_MASSES.values()) + 4.0)  # + base 4.0 kg


def test_published_centre_of_mass(arm):
    # physical_parameters.yaml: upper arm CoM (-0.1764, 0, 0.16) in upper_arm_link.
    plant, model = arm
    p = plant.GetBodyByName("upper_arm_link", model).default_spatial_inertia().get_com()
    np.testing.assert_allclose(p, [-0.1764, 0.0, 0.16], atol=1e-12)


# --- The assembled station -------------------------------------------------------------

from pydrake.math import RigidTransform, RotationMatrix  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario  # noqa: E402
from drake_polish.sim.station import add_station, tcp_ik, with_overrides  # noqa: E402


@pytest.fixture(scope="module")
def nominal():
    return load_scenario(NOMINAL_SCENARIO)


@pytest.fixture(scope="module")
def station(nominal):
    return add_station(DiagramBuilder(), nominal)


def test_station_frames_and_tool(station):
    plant = station.plant
    context = plant.CreateDefaultContext()
    X_BW = plant.CalcRelativeTransform(context, station.base_frame, plant.world_frame())
    assert X_BW.IsNearlyIdentity(1e-12)  # B == W
    X_0T = plant.CalcRelativeTransform(context, station.tool0_frame, station.tcp_frame)
    assert X_0T.rotation().IsNearlyIdentity(1e-12)
    np.testing.assert_allclose(X_0T.translation(), [0, 0, 0.1833], atol=1e-12)
    assert station.ft_joint.frame_on_parent().body().name() == "wrist_3_link"
    assert station.ft_joint.child_body().name() == "ft_sensor"
    assert sorted(b.name() for b in station.tool_bodies) == ["ft_sensor", "spindle", "wheel"]
    assert plant.num_actuators() == 6


def test_home_pose_hovers_over_plate_centre(station):
    plant = station.plant
    context = plant.CreateDefaultContext()  # default positions are q_home
    np.testing.assert_allclose(plant.GetPositions(context, station.arm), station.q_home)
    X_ST = station.X_BS.inverse() @ plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
    np.testing.assert_allclose(X_ST.translation(), [0, 0, 0.010], atol=1e-7)
    np.testing.assert_allclose(X_ST.rotation().col(2), [0, 0, -1], atol=1e-7)  # tcp z = -n
    assert station.depth(context) == pytest.approx(-0.010, abs=1e-7)


def test_perturbation_moves_and_tilts_plate(nominal):
    perturbed = with_overrides(
        nominal, perturbation={"normal_offset": 0.002, "tilt": [0.05, -0.03], "lateral_shift": [0.01, -0.02]}
    )
    station = add_station(DiagramBuilder(), perturbed)
    plant = station.plant
    context = plant.CreateDefaultContext()
    X_WP = plant.EvalBodyPoseInWorld(context, station.plate_body)
    assert X_WP.IsNearlyEqualTo(station.X_BS, 1e-12)
    np.testing.assert_allclose(station.X_BS.translation(), [0.56, -0.02, 0.102], atol=1e-12)
    n = station.n_B
    assert np.degrees(np.arccos(n[2])) == pytest.approx(np.degrees(np.hypot(0.05, 0.03)), rel=1e-3)
    # The home pose follows the perturbed plate: tcp 10 mm above along its normal.
    X_ST = station.X_BS.inverse() @ plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
    np.testing.assert_allclose(X_ST.translation(), [0, 0, 0.010], atol=1e-7)


def test_tcp_ik_round_trip(station):
    plant = station.plant
    context = plant.CreateDefaultContext()
    q = station.q_home + np.array([0.1, -0.05, 0.08, 0.1, -0.1, 0.2])
    plant.SetPositions(context, station.arm, q)
    X_BT = plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
    q_ik = tcp_ik(station, X_BT, station.q_home)
    plant.SetPositions(context, station.arm, q_ik)
    X = plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
    assert X.IsNearlyEqualTo(X_BT, 1e-7)
    with pytest.raises(RuntimeError):
        tcp_ik(station, RigidTransform([3.0, 0.0, 0.5]), station.q_home)  # out of reach


def test_depth_of_a_tilted_wheel(station):
    # Tilt the spin axis by theta about tcp y, around the wheel centre 10 mm + r above the
    # plate: the lowest point is then an edge, h sin(theta) + r cos(theta) below the centre.
    r, h, theta = station.wheel_radius, station.wheel_width / 2, 0.1
    X_BT0 = station.X_BT_home(0.010)
    X_TC = RigidTransform([0.0, 0.0, -r])  # the wheel centre in tcp
    X_BC = X_BT0 @ X_TC @ RigidTransform(RotationMatrix.MakeYRotation(theta), np.zeros(3))
    q = tcp_ik(station, X_BC @ X_TC.inverse(), station.q_home)
    context = station.plant.CreateDefaultContext()
    station.plant.SetPositions(context, station.arm, q)
    expected = h * np.sin(theta) + r * np.cos(theta) - (0.010 + r)
    assert station.depth(context) == pytest.approx(expected, abs=1e-9)
