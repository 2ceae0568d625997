"""drake_polish.sim.safety: coupling size/rate limits (properties over random inputs) and the
joint limit metrics."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_polish.sim.safety import (
    coupling_limit_flags,
    finite_or_none,
    joint_limit_metrics,
    limit_coupling,
    within_force_limit,
)

vec = st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=3, max_size=3).map(np.array)
positive = st.floats(1e-3, 1e3)


@settings(max_examples=300, deadline=None)
@given(C=vec, C_prev=vec, max_norm=positive, max_rate=positive, dt=st.floats(1e-3, 0.1))
def test_limits_hold(C, C_prev, max_norm, max_rate, dt):
    # The previous output was itself limited, so it lies in the ball.
    C_prev = limit_coupling(C_prev, np.zeros(3), max_norm, math.inf, 1.0)
    out = limit_coupling(C, C_prev, max_norm, max_rate, dt)
    assert np.linalg.norm(out) <= max_norm * (1 + 1e-9)
    assert np.linalg.norm(out - C_prev) <= max_rate * dt * (1 + 1e-9) + 1e-12
    size, rate = coupling_limit_flags(C, C_prev, out, max_norm, max_rate, dt)
    if not size and not rate:
        # untouched inside the limits, up to the flags' tolerance (rtol 1e-9: a norm of
        # 2.0000000009 against max_norm 2 is scaled by the limiter but not counted a fault)
        np.testing.assert_allclose(out, C, rtol=2e-9, atol=1e-12 + 2e-9 * max_norm)


@settings(max_examples=200, deadline=None)
@given(C=vec, C_prev=vec, max_norm=positive, max_rate=positive, dt=st.floats(1e-3, 0.1))
def test_limiting_is_idempotent_and_moves_toward_the_target(C, C_prev, max_norm, max_rate, dt):
    C_prev = limit_coupling(C_prev, np.zeros(3), max_norm, math.inf, 1.0)
    out = limit_coupling(C, C_prev, max_norm, max_rate, dt)
    again = limit_coupling(out, C_prev, max_norm, max_rate, dt)
    np.testing.assert_allclose(again, out, rtol=1e-9, atol=1e-9)
    # Never farther from the model's output than the last value was.
    assert np.linalg.norm(out - C) <= np.linalg.norm(C_prev - C) * (1 + 1e-9) + 1e-9


def test_rate_limit_reaches_a_step_in_the_expected_time():
    C, dt = np.zeros(3), 0.02
    target = np.array([30.0, 0.0, 40.0])  # |target| = 50
    steps = 0
    while not np.allclose(C, target * 20.0 / 50.0):
        C = limit_coupling(target, C, max_norm=20.0, max_rate=200.0, dt=dt)
        steps += 1
        assert steps < 100
    assert steps == 5  # 20 / (200 * 0.02)
    np.testing.assert_allclose(np.linalg.norm(C), 20.0)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [-np.inf, 1, 2]])
def test_non_finite_output_holds_the_last_value(bad):
    prev = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(limit_coupling(bad, prev, 10.0, 100.0, 0.02), prev)
    assert coupling_limit_flags(bad, prev, prev, 10.0, 100.0, 0.02) == (True, True)


@pytest.mark.parametrize("args", [(0.0, 1.0, 0.02), (1.0, 0.0, 0.02), (1.0, 1.0, 0.0), (np.nan, 1.0, 0.02)])
def test_bad_limits_are_rejected(args):
    with pytest.raises(ValueError):
        limit_coupling(np.zeros(3), np.zeros(3), *args)
    with pytest.raises(ValueError):
        limit_coupling(np.zeros(3), np.zeros(2), 1.0, 1.0, 0.02)


def test_joint_limit_metrics():
    effort = np.array([330, 330, 150, 54, 54, 54.0])
    speed = np.radians([120, 120, 180, 180, 180, 180.0])
    tau = np.zeros((4, 6))
    tau[1, 3] = -54.0  # saturated
    tau[2, 0] = 165.0
    qd = np.zeros((4, 6))
    qd[3, 2] = np.radians(200)  # over
    m = joint_limit_metrics(tau, qd, effort, speed)
    assert m["max_joint_torque_ratio"] == pytest.approx(1.0)
    assert m["joint_torque_saturated_samples"] == 1
    assert m["max_joint_speed_ratio"] == pytest.approx(200 / 180)
    assert m["joint_speed_exceeded_samples"] == 1
    with pytest.raises(ValueError):
        joint_limit_metrics(tau, qd, effort[:5], speed)


def test_force_limit_and_json_helpers():
    assert within_force_limit([10.0, 59.9, 60.0], 60.0)
    assert not within_force_limit([10.0, 60.1], 60.0)
    assert not within_force_limit([10.0, np.nan], 60.0)
    assert finite_or_none(np.nan) is None and finite_or_none(2) == 2.0


def test_feedback_coupling_applies_the_limits_and_counts_them():
    """FeedbackCoupling with max_norm / max_rate: a model whose output jumps far is bounded
    in size and rate, step by step as limit_coupling says, and the updates are counted."""
    import torch
    from pydrake.systems.analysis import Simulator

    from drake_polish.feedback.config import FeedbackConfig
    from drake_polish.feedback.inference import numpy_from_torch
    from drake_polish.feedback.models import build_model
    from drake_polish.sim.systems.coupling import FeedbackCoupling

    model = build_model(FeedbackConfig(arch="linear", n_basis=10)).double()
    with torch.no_grad():
        model.K.zero_()
        model.K[2, 2] = -10.0  # C_z = -10 dF_z: dF_z = 10 N asks for C_z = -100
    period, max_norm, max_rate = 0.02, 40.0, 500.0
    system = FeedbackCoupling(numpy_from_torch(model), period=period, max_norm=max_norm, max_rate=max_rate)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    system.GetInputPort("phase").FixValue(ctx, [0.5, 0.5])
    system.GetInputPort("dF").FixValue(ctx, [0, 0, 10.0, 0, 0, 0])
    C_prev, outputs = np.zeros(3), []
    for k in range(10):
        sim.AdvanceTo((k + 0.5) * period)
        C = system.GetOutputPort("coupling").Eval(ctx).copy()
        np.testing.assert_allclose(C, limit_coupling([0, 0, -100.0], C_prev, max_norm, max_rate, period), atol=1e-12)
        C_prev = C
        outputs.append(C[2])
    assert outputs[0] == pytest.approx(-10.0)  # 500 per s for 20 ms
    assert outputs[-1] == pytest.approx(-40.0)  # then held at the size bound
    size, rate = system.GetOutputPort("limit_count").Eval(ctx)
    assert size == 10 and rate == 3  # every update over the size bound; -10, -20, -30 held back by the rate
    with pytest.raises(ValueError):
        FeedbackCoupling(numpy_from_torch(model), max_norm=0.0)
