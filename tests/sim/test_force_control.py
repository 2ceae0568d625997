"""NormalForcePI (sim/systems/force_control.py): the demonstrator's force PI along the plate
normal. Its ports, its units (N along the unit normal) and its integral action: a constant
force shortfall is removed at the rate ki predicts."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource

from drake_polish.sim.systems.force_control import NormalForcePI

N_B = np.array([0.0, 0.6, 0.8])  # a tilted plate normal (unit)
RATE_HZ = 50.0


def test_ports_names_and_sizes():
    pi = NormalForcePI(N_B, lambda t: 20.0, kp=0.1, ki=2.0, rate_hz=RATE_HZ)
    assert [(pi.get_input_port(i).get_name(), pi.get_input_port(i).size()) for i in range(pi.num_input_ports())] == [
        ("F_Tc_B", 6)
    ]
    assert [(pi.get_output_port(i).get_name(), pi.get_output_port(i).size()) for i in range(pi.num_output_ports())] == [
        ("F_Tc_B_feedforward", 6),
        ("F_desired", 1),
    ]


def test_units_force_along_the_normal_and_desired_force_in_pass_time():
    """F_desired is desired_force(time - t_start) in N (held at desired_force(0) before
    t_start); the feed-forward is F_cmd n_B as [f; tau] (no moment), n_B normalised."""
    pi = NormalForcePI(2.0 * N_B, lambda t: 20.0 + 3.0 * t, kp=0.1, ki=2.0, rate_hz=RATE_HZ, t_start=0.5)
    ctx = pi.CreateDefaultContext()
    pi.get_input_port(0).FixValue(ctx, np.zeros(6))
    for time, F_d in ((0.0, 20.0), (0.5, 20.0), (1.5, 23.0)):
        ctx.SetTime(time)
        assert pi.GetOutputPort("F_desired").Eval(ctx)[0] == pytest.approx(F_d)
    ff = pi.GetOutputPort("F_Tc_B_feedforward").Eval(ctx)  # before any update: F_cmd = F_d(0)
    np.testing.assert_allclose(ff, np.concatenate([20.0 * N_B, np.zeros(3)]))


def _closed_loop(kp, ki, F_d, loss):
    """The PI on an ideal arm that presses with F_cmd but loses `loss` N: F_n = F_cmd - loss."""
    builder = DiagramBuilder()
    pi = builder.AddSystem(NormalForcePI(N_B, lambda t: F_d, kp=kp, ki=ki, rate_hz=RATE_HZ))
    offset = builder.AddSystem(ConstantVectorSource(np.concatenate([-loss * N_B, np.zeros(3)])))
    arm = builder.AddSystem(Adder(2, 6))
    builder.Connect(pi.GetOutputPort("F_Tc_B_feedforward"), arm.get_input_port(0))
    builder.Connect(offset.get_output_port(), arm.get_input_port(1))
    builder.Connect(arm.get_output_port(), pi.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    pi_ctx = pi.GetMyContextFromRoot(simulator.get_mutable_context())
    errors = []
    for k in range(40):
        simulator.AdvanceTo((k + 0.5) / RATE_HZ)  # the updates at 0 .. k / RATE_HZ
        F_cmd = pi.GetOutputPort("F_Tc_B_feedforward").Eval(pi_ctx)[:3] @ N_B
        errors.append(F_d - (F_cmd - loss))
    return np.array(errors)


def test_integral_action_removes_a_constant_error_at_the_predicted_rate():
    """With kp = 0, e_{k+1} = e_k - ki dt e_k: the error shrinks by (1 - ki dt) per update,
    from the 3 N shortfall of the start (F_cmd = F_d before the first update, at t = 0)."""
    ki = 5.0
    e = _closed_loop(kp=0.0, ki=ki, F_d=22.0, loss=3.0)  # e[k]: after k + 1 updates
    np.testing.assert_allclose(e, 3.0 * (1.0 - ki / RATE_HZ) ** np.arange(1, e.size + 1), rtol=1e-9)
    assert abs(e[-1]) < 0.02 * 3.0


def test_integral_ramps_at_ki_and_is_clamped():
    """Open loop (a constant reading 2 N short): F_cmd = F_d + kp e + ki e t, the integral part
    clamped at integral_limit."""
    kp, ki, limit = 0.5, 4.0, 1.0
    pi = NormalForcePI(N_B, lambda t: 20.0, kp=kp, ki=ki, rate_hz=RATE_HZ, integral_limit=limit)
    simulator = Simulator(pi)
    ctx = simulator.get_mutable_context()
    pi.get_input_port(0).FixValue(ctx, np.concatenate([18.0 * N_B, np.zeros(3)]))
    commands = []
    for k in range(1, 12):
        simulator.AdvanceTo((k + 0.5) / RATE_HZ)  # the updates at 0 .. k / RATE_HZ
        commands.append(pi.GetOutputPort("F_Tc_B_feedforward").Eval(ctx)[:3] @ N_B)
    integral = np.minimum(ki * 2.0 * np.arange(2, 13) / RATE_HZ, limit)
    np.testing.assert_allclose(commands, 20.0 + kp * 2.0 + integral, rtol=1e-12)
    assert commands[-1] == pytest.approx(20.0 + kp * 2.0 + limit)


def test_follow_tool_axis_presses_along_the_commanded_tool_z_and_feeds_the_tangential_force():
    """follow_tool_axis (a curved part): the normal is -z of X_BT_desired, read at each update
    (not the n_B given), F_desired(t, n) takes it, and the feed-forward is F_cmd n plus the
    measured tangential force (the felt's friction, which would push the tcp back)."""
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform, RotationMatrix

    R = RotationMatrix.MakeXRotation(np.pi + 0.3)  # the tool tilted 0.3 rad from the plate's pose
    n = -R.matrix()[:, 2]
    seen = []

    def F_d(t, normal):
        seen.append(np.array(normal))
        return 20.0

    pi = NormalForcePI([0.0, 0.0, 1.0], F_d, kp=0.0, ki=0.0, rate_hz=RATE_HZ, follow_tool_axis=True)
    assert [pi.get_input_port(i).get_name() for i in range(pi.num_input_ports())] == ["F_Tc_B", "X_BT_desired"]
    simulator = Simulator(pi)
    ctx = simulator.get_mutable_context()
    tangent = np.cross(n, [1.0, 0.0, 0.0])
    f = 18.0 * n + 7.0 * tangent
    pi.GetInputPort("F_Tc_B").FixValue(ctx, np.concatenate([f, np.zeros(3)]))
    pi.GetInputPort("X_BT_desired").FixValue(ctx, AbstractValue.Make(RigidTransform(R, [0.5, 0.0, 0.1])))
    simulator.AdvanceTo(0.5 / RATE_HZ)  # the update at t = 0
    ff = pi.GetOutputPort("F_Tc_B_feedforward").Eval(ctx)
    np.testing.assert_allclose(seen[-1], n, atol=1e-12)
    np.testing.assert_allclose(ff[:3], 20.0 * n + 7.0 * tangent, atol=1e-12)
    assert ff[:3] @ n == pytest.approx(20.0)
