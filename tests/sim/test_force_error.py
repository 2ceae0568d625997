"""ForceError: dF = F_measured - F_expected(s), F_expected cached on the phase."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from drake_polish.sim.systems.force_error import ForceError


def _expected(s):
    return np.array([0.1, -0.2, 20.0 + 5.0 * s, 0.01, 0.0, -0.01])


def test_dF_is_measured_minus_expected_at_the_phase():
    calls = []

    def expected(s):
        calls.append(s)
        return _expected(s)

    system = ForceError(expected)
    ctx = system.CreateDefaultContext()
    F = np.array([1.0, 2.0, 23.0, 0.1, 0.2, 0.3])
    system.get_input_port(0).FixValue(ctx, F)
    system.get_input_port(1).FixValue(ctx, [0.4, -0.1])
    dF = system.GetOutputPort("dF").Eval(ctx)
    np.testing.assert_allclose(dF, F - _expected(0.4))
    np.testing.assert_allclose(system.GetOutputPort("F_expected").Eval(ctx), _expected(0.4))
    # A new measurement does not re-evaluate F_expected(s); a new phase does.
    n = len(calls)
    system.get_input_port(0).FixValue(ctx, 2 * F)
    np.testing.assert_allclose(system.GetOutputPort("dF").Eval(ctx), 2 * F - _expected(0.4))
    assert len(calls) == n
    system.get_input_port(1).FixValue(ctx, [0.2, -0.1])
    np.testing.assert_allclose(system.GetOutputPort("dF").Eval(ctx), 2 * F - _expected(0.2))
    assert len(calls) == n + 1


def test_ports_are_named():
    system = ForceError(_expected)
    assert [system.get_input_port(i).get_name() for i in range(2)] == ["F_measured", "phase"]
    assert [system.get_output_port(i).get_name() for i in range(2)] == ["dF", "F_expected"]
    builder = DiagramBuilder()
    builder.AddSystem(system)
    builder.Build()


def test_sampled_expected_force_is_held_between_updates():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    system = builder.AddSystem(ForceError(_expected, period=0.02))
    F = builder.AddSystem(ConstantVectorSource(np.array([0.0, 0.0, 22.0, 0.0, 0.0, 0.0])))
    builder.Connect(F.get_output_port(), system.GetInputPort("F_measured"))
    builder.ExportInput(system.GetInputPort("phase"), "phase")
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.get_input_port(0).FixValue(ctx, [0.5, -0.5])
    sim.Initialize()  # initialisation samples s = 0.5
    sub = system.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(system.GetOutputPort("F_expected").Eval(sub), _expected(0.5))
    diagram.get_input_port(0).FixValue(ctx, [0.3, -0.3])
    sim.AdvanceTo(0.01)  # the update at t = 0 took s = 0.3; held until 0.02
    np.testing.assert_allclose(system.GetOutputPort("F_expected").Eval(sub), _expected(0.3))
    diagram.get_input_port(0).FixValue(ctx, [0.1, -0.1])
    sim.AdvanceTo(0.015)
    np.testing.assert_allclose(system.GetOutputPort("dF").Eval(sub)[2], 22.0 - _expected(0.3)[2])
