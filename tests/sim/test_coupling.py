"""FeedbackCoupling LeafSystem: equals the numpy model step by step (a model with integral
action on its output too, at the period it was learned at only), holds on NaN, clamps."""

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator

from drake_polish.errors import InputError
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import NumpyOutputIntegral, numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.sim.systems.coupling import FeedbackCoupling

PERIOD = 0.02


def _numpy_model(arch):
    torch.manual_seed(7)
    m = build_model(FeedbackConfig(arch=arch, n_basis=10)).double()
    if arch == "linear":
        with torch.no_grad():
            m.K.normal_()
    m.set_normalization(np.zeros(6), [5.0, 5.0, 8.0, 0.2, 0.2, 0.05], [10.0, 5.0, 20.0])
    return numpy_from_torch(m)


def _signals(n=40):
    rng = np.random.default_rng(2)
    dF = rng.normal(size=(n, 6)) * [5, 5, 8, 0.2, 0.2, 0.05]
    s = np.exp(-np.arange(n) * PERIOD / (n * PERIOD))
    return dF, np.stack([s, s], axis=1)


def _run(system, dF, phase):
    """Outputs after each 50 Hz update k (inputs held over [t_k, t_k+1))."""
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    out, faults = [], []
    for k in range(len(dF)):
        system.get_input_port(0).FixValue(ctx, dF[k])
        system.get_input_port(1).FixValue(ctx, phase[k])
        sim.AdvanceTo((k + 0.5) * PERIOD)
        out.append(system.GetOutputPort("coupling").Eval(ctx).copy())
        faults.append(system.GetOutputPort("fault_count").Eval(ctx)[0])
    return np.array(out), np.array(faults)


def _numpy_steps(model, dF, phase, skip=()):
    state, C, out = model.initial_state(), np.zeros(3), []
    for k in range(len(dF)):
        if k not in skip:
            C, state = model.step(dF[k], phase[k, 0], phase[k, 1], state)
        out.append(C)
    return np.array(out)


def test_ports():
    system = FeedbackCoupling(_numpy_model("pmdrnn"))
    assert [system.get_input_port(i).get_name() for i in range(2)] == ["dF", "phase"]
    assert system.GetInputPort("dF").size() == 6 and system.GetInputPort("phase").size() == 2
    assert system.GetOutputPort("coupling").size() == 3 and system.GetOutputPort("fault_count").size() == 1


def test_output_in_the_tick_of_its_sample():
    """At t_k, before the update is applied (what the DMP's step at t_k reads), the output is
    already the update's result from the dF and phase of t_k; between ticks it holds."""
    model = _numpy_model("pmdrnn")
    dF, phase = _signals(3)
    system = FeedbackCoupling(model, period=PERIOD)
    ctx = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(ctx, dF[0])
    system.get_input_port(1).FixValue(ctx, phase[0])
    expected = _numpy_steps(model, dF, phase)
    np.testing.assert_allclose(system.GetOutputPort("coupling").Eval(ctx), expected[0], rtol=0, atol=1e-12)
    sim = Simulator(system, ctx)
    sim.AdvanceTo(0.5 * PERIOD)  # the update of t = 0 applied: the output holds it
    system.get_input_port(0).FixValue(ctx, dF[1])
    system.get_input_port(1).FixValue(ctx, phase[1])
    np.testing.assert_allclose(system.GetOutputPort("coupling").Eval(ctx), expected[0], rtol=0, atol=1e-12)
    sim.AdvanceTo(PERIOD)  # t_1, its update not yet applied: already C_1
    np.testing.assert_allclose(system.GetOutputPort("coupling").Eval(ctx), expected[1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_equals_numpy_model_step_by_step(arch):
    model = _numpy_model(arch)
    dF, phase = _signals()
    out, faults = _run(FeedbackCoupling(model, period=PERIOD), dF, phase)
    assert np.allclose(out, _numpy_steps(model, dF, phase), rtol=0, atol=1e-12)
    assert np.all(faults == 0)


def test_equals_a_model_with_integral_action_step_by_step():
    model = NumpyOutputIntegral(_numpy_model("pmdrnn"), [0.5, 0.0, 2.0], PERIOD)
    dF, phase = _signals()
    out, _ = _run(FeedbackCoupling(model, period=PERIOD), dF, phase)
    assert np.allclose(out, _numpy_steps(model, dF, phase), rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="0.02 s period.*every 0.01 s"):
        FeedbackCoupling(model, period=0.01)


def test_non_finite_input_holds_output_and_counts():
    model = _numpy_model("pmdrnn")
    dF, phase = _signals()
    dF[10, 2] = np.nan
    phase[20, 1] = np.inf
    out, faults = _run(FeedbackCoupling(model, period=PERIOD), dF, phase)
    assert np.array_equal(out[10], out[9]) and np.array_equal(out[20], out[19])
    assert faults[9] == 0 and faults[10] == 1 and faults[19] == 1 and faults[-1] == 2
    # the memory was held too: afterwards it continues as the model that skipped those steps
    assert np.allclose(out, _numpy_steps(model, dF, phase, skip=(10, 20)), rtol=0, atol=1e-12)


def test_coupling_limit_clamps_each_component():
    model = _numpy_model("pmdrnn")
    dF, phase = _signals()
    ref = _numpy_steps(model, dF, phase)
    limit = 0.5 * np.abs(ref).max()
    out, _ = _run(FeedbackCoupling(model, period=PERIOD, coupling_limit=limit), dF, phase)
    assert np.abs(out).max() <= limit
    assert np.allclose(out, np.clip(ref, -limit, limit), rtol=0, atol=1e-12)
    assert np.any(np.abs(ref) > limit)


def test_rejects_bad_settings():
    with pytest.raises(ValueError):
        FeedbackCoupling(_numpy_model("pmnn"), period=0.0)
    with pytest.raises(ValueError):
        FeedbackCoupling(_numpy_model("pmnn"), coupling_limit=-1.0)
