"""CartesianImpedanceController: the pure law, then the LeafSystem on the station's UR16e
(holding a pose under gravity, a 5 mm step), in free space above the plate."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_polish.scenario import NOMINAL_SCENARIO, ControllerConfig, load_scenario
from drake_polish.sim.systems.impedance import (
    CartesianImpedanceController,
    ImpedanceGains,
    impedance_wrench,
    nullspace_projector,
    orientation_error,
    speed_limit_torque,
)


def _gains():
    return ImpedanceGains.from_config(ControllerConfig())


def test_wrench_pulls_towards_the_desired_pose():
    g = _gains()
    R = RotationMatrix.MakeXRotation(np.pi).matrix()
    p = np.array([0.5, 0.0, 0.1])
    F = impedance_wrench(g, p, R, np.zeros(6), p + [0.0, 0.0, 0.01], R, np.zeros(6))
    np.testing.assert_allclose(F, [0, 0, 0, 0, 0, g.K_t[2] * 0.01], atol=1e-12)
    # A moving tcp is damped.
    V = np.array([0, 0, 0, 0.1, 0, 0])
    F = impedance_wrench(g, p, R, V, p, R, np.zeros(6))
    np.testing.assert_allclose(F[3:], [-g.D_t[0] * 0.1, 0, 0], atol=1e-12)
    # A small rotation about base z gives a restoring moment about base z.
    R_d = RotationMatrix.MakeZRotation(0.01).matrix() @ R
    F = impedance_wrench(g, p, R, np.zeros(6), p, R_d, np.zeros(6))
    np.testing.assert_allclose(F[:3], [0, 0, g.K_r[2] * 0.01], rtol=1e-4, atol=1e-9)


def test_rotational_gains_act_about_tcp_axes():
    g = ImpedanceGains(np.zeros(3), np.zeros(3), np.array([10.0, 20.0, 30.0]), np.zeros(3))
    R = RotationMatrix.MakeXRotation(np.pi).matrix()  # tcp z = -base z
    R_d = R @ RotationMatrix.MakeZRotation(1e-3).matrix()  # about tcp z
    F = impedance_wrench(g, np.zeros(3), R, np.zeros(6), np.zeros(3), R_d, np.zeros(6))
    np.testing.assert_allclose(F[:3], R[:, 2] * 30.0 * 1e-3, rtol=1e-5, atol=1e-12)


def test_orientation_error_is_the_rotation_vector():
    R = RotationMatrix.MakeYRotation(0.3)
    R_d = RotationMatrix.MakeXRotation(0.2) @ R
    np.testing.assert_allclose(orientation_error(R_d.matrix(), R.matrix()), [0.2, 0, 0], atol=1e-12)


def test_translational_gains_in_a_rotated_frame():
    g = ImpedanceGains(np.array([100.0, 100.0, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3))
    R_BG = RotationMatrix.MakeXRotation(0.5).matrix()
    e_B = R_BG[:, 2] * 0.01  # along G's z, where the stiffness is zero
    F = impedance_wrench(g, np.zeros(3), np.eye(3), np.zeros(6), e_B, np.eye(3), np.zeros(6), R_BG=R_BG)
    np.testing.assert_allclose(F, 0.0, atol=1e-12)


def test_nullspace_projector_and_speed_barrier():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 6))
    assert np.abs(nullspace_projector(J)).max() < 1e-4
    J5 = J[:5]
    N = nullspace_projector(J5)
    # What the projector passes does not act on the task: J M^-1 ... here J N^T ~ 0.
    np.testing.assert_allclose(J5 @ N.T, 0.0, atol=1e-5)
    v_max = np.full(6, 2.0)
    tau = speed_limit_torque(np.array([0.0, 1.0, 1.7, -1.8, 2.5, -2.5]), v_max, np.full(6, 10.0))
    np.testing.assert_allclose(tau, [0, 0, -1.0, 2.0, -9.0, 9.0], atol=1e-12)


# -- on the station -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def station_sim():
    from drake_polish.sim.station import add_station, tcp_ik

    scenario = load_scenario(NOMINAL_SCENARIO)
    builder = DiagramBuilder()
    st = add_station(builder, scenario)
    plant = st.plant
    ctrl = builder.AddSystem(
        CartesianImpedanceController(
            plant, st.tcp_frame, scenario.controller, model_instance=st.arm, q_posture=st.q_home
        )
    )
    X0 = st.X_BT_home(0.03)  # 3 cm above the plate: free space
    builder.ExportInput(ctrl.GetInputPort("X_BT_desired"), "X_BT_desired")
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(np.zeros(6))).get_output_port(), ctrl.GetInputPort("V_BT_desired")
    )
    builder.Connect(plant.get_state_output_port(st.arm), ctrl.GetInputPort("estimated_state"))
    builder.Connect(ctrl.GetOutputPort("tau"), plant.get_actuation_input_port(st.arm))
    log = LogVectorOutput(plant.get_state_output_port(st.arm), builder, 0.002)
    diagram = builder.Build()
    q0 = tcp_ik(st, X0, st.q_home)
    return st, diagram, log, X0, q0


def _run(station_sim, X_d, duration):
    st, diagram, log, X0, q0 = station_sim
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    st.plant.SetPositions(st.plant.GetMyMutableContextFromRoot(ctx), st.arm, q0)
    diagram.GetInputPort("X_BT_desired").FixValue(ctx, X_d)
    sim.AdvanceTo(duration)
    data = log.FindLog(ctx).data().T
    pc = st.plant.CreateDefaultContext()
    p, ang = [], []
    for x in data:
        st.plant.SetPositionsAndVelocities(pc, st.arm, x)
        X = st.plant.CalcRelativeTransform(pc, st.base_frame, st.tcp_frame)
        p.append(X.translation())
        ang.append((X.rotation().inverse() @ X_d.rotation()).ToAngleAxis().angle())
    return np.array(p), np.array(ang)


def test_holds_a_pose_under_gravity(station_sim):
    X0 = station_sim[3]
    p, ang = _run(station_sim, X0, 1.0)
    assert np.linalg.norm(p - X0.translation(), axis=1).max() < 1e-3
    assert ang.max() < 1e-3


@pytest.mark.parametrize("axis", [0, 2])
def test_tracks_a_5mm_step_without_much_overshoot(station_sim, axis):
    X0 = station_sim[3]
    step = np.zeros(3)
    step[axis] = 0.005
    X_d = RigidTransform(X0.rotation(), X0.translation() + step)
    p, ang = _run(station_sim, X_d, 1.0)
    x = (p - X0.translation())[:, axis]
    assert x.max() < 0.005 * 1.2, f"overshoot {100 * (x.max() / 0.005 - 1):.0f} %"
    assert abs(x[-1] - 0.005) < 2e-4  # settled
    assert ang.max() < 1e-2  # the transient tilt of the tool stays below 0.6 degrees
