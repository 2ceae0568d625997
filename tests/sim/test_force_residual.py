"""ForceResidual: the skill's feed-forward wrench plus a force residual of its phase."""

import numpy as np

from drake_polish.feedback.ilc import PhaseProfile
from drake_polish.sim.systems.force_residual import ForceResidual


def test_adds_the_residual_at_the_phase_to_the_force_only():
    s = np.linspace(1.0, 0.0, 11)
    profile = PhaseProfile(s, np.column_stack([0 * s, 0.5 * s, -2.0 * s]))
    system = ForceResidual(profile.at)
    ctx = system.CreateDefaultContext()
    F = np.array([0.1, -0.2, 22.5, 0.01, 0.02, -0.03])
    system.GetInputPort("F_expected").FixValue(ctx, F)
    system.GetInputPort("phase").FixValue(ctx, [0.4, -0.1])
    out = system.GetOutputPort("F_Tc_B_feedforward").Eval(ctx)
    np.testing.assert_allclose(out, F + [0.0, 0.2, -0.8, 0.0, 0.0, 0.0])
    system.GetInputPort("phase").FixValue(ctx, [0.05, -0.1])  # between samples: interpolated
    np.testing.assert_allclose(system.GetOutputPort("F_Tc_B_feedforward").Eval(ctx)[:3], F[:3] + [0, 0.025, -0.1])


def test_ports_are_named():
    system = ForceResidual(lambda s: np.zeros(3))
    assert [system.get_input_port(i).get_name() for i in range(2)] == ["F_expected", "phase"]
    assert system.get_output_port(0).get_name() == "F_Tc_B_feedforward"
