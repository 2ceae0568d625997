"""The assembled station: frames, home pose, perturbation, the tcp's inverse kinematics (each
arm's own model, its kinematics against Universal Robots' DH table, masses and limits:
test_robots.py)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.station import add_station, tcp_ik, with_overrides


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
