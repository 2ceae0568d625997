"""PressHold (sim/systems/press_hold.py): the press's integral hold of the tcp at a depth or,
along the plate normal, at a force. Its ports, its units (m, N, the arm's joint targets in
rad) and its integral law: one update moves the joint targets so that the tcp moves by
period x gain x (target - measured), along the normal by the force shortfall instead."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import Scenario
from drake_polish.sim.press import HOLD_KD, HOLD_KP
from drake_polish.sim.station import add_station, tcp_ik
from drake_polish.sim.systems.press_hold import CALIBRATED_DEPTH, DEPTH_GAIN, FORCE_GAIN, PressHold

PERIOD = 0.001
DEPTH = 0.001  # m


@pytest.fixture(scope="module")
def station():
    return add_station(DiagramBuilder(), Scenario(), joint_pd_gains=(HOLD_KP, HOLD_KD))


def _tcp(station, q):
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, station.arm, q)
    return plant.CalcRelativeTransform(ctx, station.base_frame, station.tcp_frame), ctx


def _measured_at(station, X_target, offset, q_guess):
    """Joint positions that put the tcp `offset` (m, base) from X_target, and the offset
    they give (the IK's own error, ~1e-8 m, included)."""
    q = tcp_ik(station, RigidTransform(X_target.rotation(), X_target.translation() + offset), q_guess)
    X, _ = _tcp(station, q)
    return q, X.translation() - X_target.translation()


def _one_update(station, hold, q_measured, wrench=np.zeros(6)):
    """(xi after the update at t = 0, the desired joint positions it commands)."""
    plant = station.plant
    ctx = hold.CreateDefaultContext()
    plant_ctx = plant.CreateDefaultContext()
    plant.SetPositions(plant_ctx, station.arm, q_measured)
    hold.GetInputPort("plant_state").FixValue(ctx, plant.GetPositionsAndVelocities(plant_ctx))
    hold.GetInputPort("F_Tc_B").FixValue(ctx, wrench)
    xi = hold.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    ctx.SetDiscreteState(0, xi)
    return xi, hold.GetOutputPort("desired_state").Eval(ctx)[:6]


def test_ports_names_and_sizes(station):
    hold = PressHold(station, PERIOD, DEPTH, None)
    inputs = [(hold.get_input_port(i).get_name(), hold.get_input_port(i).size()) for i in range(hold.num_input_ports())]
    assert inputs == [("plant_state", station.plant.num_multibody_states()), ("F_Tc_B", 6)]
    assert [(hold.get_output_port(0).get_name(), hold.get_output_port(0).size())] == [("desired_state", 12)]
    assert hold.num_output_ports() == 1


def test_start_is_the_target_depth_in_metres(station):
    """q_start puts the wheel DEPTH (m) into the plate, and with no offset yet the desired
    state is [q_start; 0]; force mode linearises at the calibrated depth."""
    hold = PressHold(station, PERIOD, DEPTH, None)
    _X, ctx = _tcp(station, hold.q_start)
    assert station.depth(ctx) == pytest.approx(DEPTH, abs=1e-9)
    desired = hold.GetOutputPort("desired_state").Eval(hold.CreateDefaultContext())
    np.testing.assert_allclose(desired, np.concatenate([hold.q_start, np.zeros(6)]))
    _X, ctx = _tcp(station, PressHold(station, PERIOD, None, 22.0).q_start)
    assert station.depth(ctx) == pytest.approx(CALIBRATED_DEPTH, abs=1e-9)


def test_depth_mode_integrates_the_pose_error(station):
    """The tcp measured 0.1 mm above its target (along n) and 0.05 mm off along plate x: one
    update commands a tcp displacement of PERIOD x DEPTH_GAIN x (target - measured)."""
    hold = PressHold(station, PERIOD, DEPTH, None)
    n, x = station.n_B, station.X_BS.rotation().col(0)
    X_target = station.X_BT_home(-DEPTH)
    q_measured, offset = _measured_at(station, X_target, 1e-4 * n + 5e-5 * x, hold.q_start)
    xi, q_d = _one_update(station, hold, q_measured)
    np.testing.assert_allclose(xi[3:], -PERIOD * DEPTH_GAIN * offset, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(xi[:3], 0.0, atol=1e-9)
    X_d, _ = _tcp(station, q_d)
    np.testing.assert_allclose(X_d.translation() - X_target.translation(), xi[3:], atol=1e-10)


def test_force_mode_presses_along_the_normal_by_the_shortfall(station):
    """Force mode, the tcp at its linearisation pose offset along n and along x, the sensor
    reading 20 N of a 22 N target: along n the offset is ignored and the tcp goes deeper by
    PERIOD x FORCE_GAIN x 2 N; across n the pose error is integrated as in depth mode."""
    hold = PressHold(station, PERIOD, None, 22.0)
    n, x = station.n_B, station.X_BS.rotation().col(0)
    X_target = station.X_BT_home(-CALIBRATED_DEPTH)
    q_measured, offset = _measured_at(station, X_target, 1e-4 * n + 5e-5 * x, hold.q_start)
    wrench = np.concatenate([20.0 * n + [0.3, -0.2, 0.0], np.zeros(3)])
    wrench[:3] -= n * (n @ wrench[:3] - 20.0)  # exactly 20 N along n, friction across it
    xi, _q_d = _one_update(station, hold, q_measured, wrench)
    across = offset - n * (n @ offset)
    expected = -PERIOD * DEPTH_GAIN * across - PERIOD * FORCE_GAIN * 2.0 * n
    np.testing.assert_allclose(xi[3:], expected, rtol=1e-6, atol=1e-12)
