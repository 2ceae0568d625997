"""The station's three arms (issue 29 item 4): each UR model's kinematics against its own
published DH table, its published masses, centres of mass and limits; `station.robot`
selects the arm, the default stays the UR16e, and an unknown robot is a clear error."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_polish.errors import InputError
from drake_polish.scenario import MODELS_DIR, NOMINAL_SCENARIO, ROBOTS, load_scenario, robot_url, scenario_to_yaml
from drake_polish.sim.station import ARM_JOINTS, ARM_MODEL, add_station, default_directives, select_robot

DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
LINKS = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
UR_JOINTS = list(ARM_JOINTS)
# Universal Robots' published DH parameters and masses; centres of mass (in each link's
# frame) and limits from ur_description config/<robot>/physical_parameters.yaml and
# joint_limits.yaml.
ARMS = {
    "ur16e": dict(
        d=[0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
        a=[0.0, -0.4784, -0.36, 0.0, 0.0, 0.0],
        masses=[7.369, 10.450, 4.321, 2.180, 2.033, 0.907],
        com=[
            [0.0, -0.030, -0.016],
            [-0.1764, 0.0, 0.16],
            [-0.166, 0.0, 0.065],
            [0.0, -0.011, -0.009],
            [0.0, 0.012, -0.018],
            [0.0, 0.0, -0.044],
        ],
        efforts=[330, 330, 150, 54, 54, 54],
        speeds_deg=[120, 120, 180, 180, 180, 180],
    ),
    "ur10e": dict(
        d=[0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
        a=[0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0],
        masses=[7.369, 13.051, 3.989, 2.1, 1.98, 0.615],
        com=[
            [0.021, -0.027, 0.0],
            [-0.2327, 0.0, 0.158],
            [-0.33155, 0.0, 0.068],
            [0.0, -0.018, 0.007],
            [0.0, 0.018, -0.007],
            [0.0, 0.0, -0.026],
        ],
        efforts=[330, 330, 150, 54, 54, 54],
        speeds_deg=[120, 120, 180, 180, 180, 180],
    ),
    "ur5e": dict(
        d=[0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
        a=[0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
        masses=[3.761, 8.058, 2.846, 1.37, 1.3, 0.365],
        com=[
            [0.0, -0.00193, -0.02561],
            [-0.2125, 0.0, 0.11336],
            [-0.2422, 0.0, 0.0265],
            [0.0, -0.01634, -0.0018],
            [0.0, 0.01634, -0.0018],
            [0.0, 0.0, -0.001159],
        ],
        efforts=[150, 150, 150, 28, 28, 28],
        speeds_deg=[180, 180, 180, 180, 180, 180],
    ),
}
BASE_MASS = 4.0  # physical_parameters.yaml base_mass, every arm


def test_every_robot_has_a_table():
    assert set(ROBOTS) == set(ARMS) and ROBOTS[0] == "ur16e"


def dh_forward_kinematics(q, d, a):
    """X_base_tool0 (4x4) from the standard DH convention."""
    X = np.eye(4)
    for qi, di, ai, alpha in zip(q, d, a, DH_ALPHA):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
        X = X @ np.array(
            [
                [ct, -st * ca, st * sa, ai * ct],
                [st, ct * ca, -ct * sa, ai * st],
                [0.0, sa, ca, di],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return X


@pytest.fixture(scope="module", params=ROBOTS)
def arm(request):
    robot = request.param
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (model,) = parser.AddModels(url=robot_url(robot))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", model))
    plant.Finalize()
    return robot, plant, model


def test_forward_kinematics_matches_dh(arm):
    robot, plant, model = arm
    table = ARMS[robot]
    context = plant.CreateDefaultContext()
    base, tool0 = plant.GetFrameByName("base", model), plant.GetFrameByName("tool0", model)
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        plant.SetPositions(context, model, q)
        X = plant.CalcRelativeTransform(context, base, tool0).GetAsMatrix4()
        np.testing.assert_allclose(X, dh_forward_kinematics(q, table["d"], table["a"]), atol=1e-12)


def test_zero_configuration_is_ur_home(arm):
    # At q = 0 a UR arm is stretched out along -x of `base` with tool0 z along -y.
    robot, plant, model = arm
    d, a = ARMS[robot]["d"], ARMS[robot]["a"]
    context = plant.CreateDefaultContext()
    X = plant.CalcRelativeTransform(context, plant.GetFrameByName("base", model), plant.GetFrameByName("tool0", model))
    np.testing.assert_allclose(X.translation(), [a[1] + a[2], -d[3] - d[5], d[0] - d[4]], atol=1e-12)
    np.testing.assert_allclose(X.rotation().col(2), [0, -1, 0], atol=1e-12)


def test_joints_limits_and_actuators(arm):
    robot, plant, model = arm
    table = ARMS[robot]
    assert [
        plant.get_joint(i).name() for i in plant.GetJointIndices(model) if plant.get_joint(i).num_velocities() == 1
    ] == UR_JOINTS
    assert plant.num_actuators(model) == 6
    for name, effort, speed in zip(UR_JOINTS, table["efforts"], np.radians(table["speeds_deg"])):
        joint = plant.GetJointByName(name, model)
        limit = np.pi if name == "elbow_joint" else 2 * np.pi
        assert joint.position_lower_limits()[0] == pytest.approx(-limit)
        assert joint.position_upper_limits()[0] == pytest.approx(limit)
        assert joint.velocity_upper_limits()[0] == pytest.approx(speed)
        (actuator,) = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices(model)
            if plant.get_joint_actuator(i).joint().name() == name
        ]
        assert actuator.effort_limit() == pytest.approx(effort)
        assert actuator.default_reflected_inertia() == pytest.approx(0.1)


def test_published_masses_and_centres_of_mass(arm):
    robot, plant, model = arm
    table = ARMS[robot]
    for link, mass, com in zip(LINKS, table["masses"], table["com"]):
        body = plant.GetBodyByName(link, model)
        assert body.default_mass() == pytest.approx(mass, abs=1e-12)
        np.testing.assert_allclose(body.default_spatial_inertia().get_com(), com, atol=1e-12)
        assert body.default_spatial_inertia().IsPhysicallyValid()
    total = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(model))
    assert total == pytest.approx(sum(table["masses"]) + BASE_MASS)


# --- station.robot ---------------------------------------------------------------------


def test_default_robot_is_ur16e_and_dumps_as_before():
    s = load_scenario(NOMINAL_SCENARIO)
    assert s.station.robot == "ur16e"
    assert "station" not in scenario_to_yaml(s)  # the text every earlier run recorded
    other = load_scenario(NOMINAL_SCENARIO, data="station: {robot: ur5e}")
    assert "station:\n  robot: ur5e\n" in scenario_to_yaml(other)
    assert load_scenario(data=scenario_to_yaml(other)).station.robot == "ur5e"


def test_unknown_robot_is_an_error():
    with pytest.raises(InputError) as info:
        load_scenario(NOMINAL_SCENARIO, data="station: {robot: ur3e}")
    assert info.value.key == "station.robot"
    assert str(info.value) == "--set: station.robot: unknown robot 'ur3e' (one of ur16e, ur10e, ur5e)"


def test_select_robot_swaps_only_the_arms_file():
    directives = default_directives()
    out = select_robot(directives, "ur10e")
    assert out[0].add_model.name == ARM_MODEL and out[0].add_model.file == robot_url("ur10e")
    assert directives[0].add_model.file == robot_url("ur16e")  # the input is left alone
    assert [d.add_weld.child for d in out if d.add_weld] == [f"{ARM_MODEL}::base", "tool::ft_sensor"]
    # An arm of the user's own file stays on the default robot; another robot cannot replace it.
    custom = default_directives()
    custom[0].add_model.file = "package://drake_polish/my_arm/my_arm.urdf"
    assert select_robot(custom, "ur16e")[0].add_model.file == custom[0].add_model.file
    with pytest.raises(InputError) as info:
        select_robot(custom, "ur5e")
    assert info.value.key == "station.robot" and "my_arm" in str(info.value)
    with pytest.raises(InputError, match="station.robot"):
        select_robot(custom[1:], "ur5e")  # no add_model for the arm at all
    assert select_robot(custom[1:], "ur16e") == custom[1:]
    # Directives that add a packaged arm themselves agree with its station.robot.
    custom[0].add_model.file = robot_url("ur5e")
    assert select_robot(custom, "ur5e")[0].add_model.file == robot_url("ur5e")
    with pytest.raises(InputError, match="station.robot"):
        select_robot(custom, "ur10e")


@pytest.mark.parametrize("robot", ROBOTS)
def test_station_on_each_robot(robot):
    scenario = load_scenario(NOMINAL_SCENARIO, data=f"station: {{robot: {robot}}}")
    station = add_station(DiagramBuilder(), scenario)
    plant = station.plant
    total = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(station.arm))
    assert total == pytest.approx(sum(ARMS[robot]["masses"]) + BASE_MASS)
    context = plant.CreateDefaultContext()  # default positions are q_home
    X_ST = station.X_BS.inverse() @ plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
    np.testing.assert_allclose(X_ST.translation(), [0, 0, 0.010], atol=1e-7)
    np.testing.assert_allclose(X_ST.rotation().col(2), [0, 0, -1], atol=1e-7)
    # The controller's model is the same arm.
    control = station.control_plant
    assert control.GetEffortUpperLimits()[:6] == pytest.approx(ARMS[robot]["efforts"])
