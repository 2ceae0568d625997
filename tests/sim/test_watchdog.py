"""ForceWatchdog / WatchdogCore / SafeCommand: trips on force, lost contact and a silent
sensor; retracts along the normal; the events as metrics."""

import json

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_polish.scenario import SafetyConfig
from drake_polish.sim.systems.watchdog import ForceWatchdog, SafeCommand, WatchdogCore

PERIOD = 0.02


def _run(config, forces, valid=None, s=None, s_end=0.0):
    """Feeds the samples (t_k = (k + 1) PERIOD) to a WatchdogCore; returns (core, states)."""
    core = WatchdogCore(config, PERIOD, s_end=s_end)
    x = core.initial_state()
    states = []
    for k, F in enumerate(forces):
        x = core.update(
            x, (k + 1) * PERIOD, float(F), True if valid is None else bool(valid[k]), 1.0 if s is None else float(s[k])
        )
        states.append(x)
    return core, states


def _times(n):
    return (np.arange(n) + 1) * PERIOD


def test_rising_force_trips_before_the_limit():
    t = _times(100)
    forces = 20.0 + 100.0 * np.maximum(t - 0.5, 0.0)  # 2 N per sample from t = 0.5 s
    core, states = _run(SafetyConfig(max_normal_force=60.0), forces)
    m = core.metrics(states[-1])
    assert m["watchdog_tripped"] and m["watchdog_cause"] == "max_normal_force"
    k_trip = int(round(m["watchdog_trip_time_s"] / PERIOD)) - 1
    assert forces[k_trip] <= 60.0 - 2.0  # extrapolated two samples ahead: tripped at <= 56 N
    assert forces[k_trip] + 2 * 2.0 >= 60.0 - 1e-9  # but not earlier than it needs to
    assert m["watchdog_max_normal_force_n"] == pytest.approx(forces[k_trip])


def test_step_over_the_limit_trips_at_that_sample():
    forces = np.r_[np.full(10, 20.0), np.full(10, 75.0)]
    core, states = _run(SafetyConfig(), forces)
    assert core.metrics(states[-1])["watchdog_trip_time_s"] == pytest.approx(11 * PERIOD)


def test_touch_down_jump_is_not_extrapolated_but_a_jump_in_contact_is():
    # Free air (and the sensor's zero before its first sample), then 45 N at touch-down: a
    # pass starting on a plate raised 2 mm reads 0, 43, 30, 23 N.
    core, states = _run(SafetyConfig(), [0.0, 0.0, 45.0, 30.0, 23.0])
    assert not core.metrics(states[-1])["watchdog_tripped"]
    # +25 N in 20 ms while pressing (settled: 0.2 s after the first contact) trips at 45 N;
    # the same rise within the touch-down's 0.2 s does not.
    core, states = _run(SafetyConfig(), [20.0] * 11 + [45.0])
    assert core.metrics(states[-1])["watchdog_trip_time_s"] == pytest.approx(12 * PERIOD)
    core, states = _run(SafetyConfig(), [20.0] * 5 + [45.0])
    assert not core.metrics(states[-1])["watchdog_tripped"]


def test_steady_noisy_force_under_the_limit_does_not_trip():
    forces = 52.0 + 0.5 * np.random.default_rng(0).standard_normal(500)
    core, states = _run(SafetyConfig(), forces)
    assert not core.metrics(states[-1])["watchdog_tripped"]


@pytest.mark.parametrize("loss_s, trips", [(0.5, False), (1.5, True)])
def test_contact_loss_longer_than_allowed_trips(loss_s, trips):
    n_loss = int(round(loss_s / PERIOD))
    # Approach in free air (not a loss: no contact yet), contact, loss, contact again.
    forces = np.r_[np.zeros(30), np.full(50, 20.0), np.zeros(n_loss), np.full(50, 20.0)]
    core, states = _run(SafetyConfig(max_contact_loss_s=1.0), forces)
    m = core.metrics(states[-1])
    assert m["watchdog_first_contact_s"] == pytest.approx(31 * PERIOD)
    assert m["watchdog_tripped"] == trips
    assert m["watchdog_contact_losses"] == 1
    if trips:
        assert m["watchdog_cause"] == "contact_lost"
        # Lost from the sample at 80 * PERIOD on; tripped once the loss covers > 1.0 s.
        assert m["watchdog_trip_time_s"] == pytest.approx((81 + 50) * PERIOD)
    else:
        assert m["watchdog_longest_contact_loss_s"] == pytest.approx(loss_s)


def test_contact_loss_after_the_pass_is_not_a_fault():
    forces = np.r_[np.full(50, 20.0), np.zeros(100)]
    s = np.r_[np.full(55, 0.5), np.full(95, 0.3)]  # the pass ends (s_end = 0.37) at sample 55
    core, states = _run(SafetyConfig(), forces, s=s, s_end=np.exp(-1.0))
    assert not core.metrics(states[-1])["watchdog_tripped"]


@pytest.mark.parametrize("invalid_s, trips", [(0.3, False), (0.7, True)])
def test_silent_sensor_trips(invalid_s, trips):
    n = int(round(invalid_s / PERIOD))
    valid = np.r_[np.ones(20), np.zeros(n), np.ones(20)]
    core, states = _run(SafetyConfig(max_sensor_invalid_s=0.5), np.full(valid.size, 20.0), valid=valid)
    m = core.metrics(states[-1])
    assert m["watchdog_tripped"] == trips
    if trips:
        assert m["watchdog_cause"] == "sensor_invalid"
        # 25 invalid samples cover exactly the 0.5 s allowed; the 26th trips.
        assert m["watchdog_trip_time_s"] == pytest.approx((20 + 26) * PERIOD)


def test_held_samples_do_not_count_as_force_or_contact():
    forces = np.r_[np.full(10, 20.0), np.full(5, 500.0), np.full(10, 20.0)]
    valid = np.r_[np.ones(10), np.zeros(5), np.ones(10)]
    core, states = _run(SafetyConfig(), forces, valid=valid)
    assert not core.metrics(states[-1])["watchdog_tripped"]


def test_disabled_never_trips():
    core, states = _run(SafetyConfig(enabled=False), np.full(20, 500.0))
    assert not core.metrics(states[-1])["watchdog_tripped"]


def test_retract_ramps_and_saturates():
    config = SafetyConfig(retract_distance=0.03, retract_speed=0.05)
    core, states = _run(config, np.r_[np.full(5, 20.0), [100.0]])
    x = states[-1]
    t_trip = core.metrics(x)["watchdog_trip_time_s"]
    assert core.retract_distance(x, t_trip) == 0.0
    assert core.retract_distance(x, t_trip + 0.2) == pytest.approx(0.01)
    assert core.retract_speed(x, t_trip + 0.2) == 0.05
    assert core.retract_distance(x, t_trip + 5.0) == pytest.approx(0.03)
    assert core.retract_speed(x, t_trip + 5.0) == 0.0
    json.dumps(core.metrics(x))  # JSON-able metrics


class _ForceRamp(LeafSystem):
    """F_Tc_B = F(t) n_B (a stand-in for the F/T sensor)."""

    def __init__(self, n_B, F):
        super().__init__()
        self._n, self._F = np.asarray(n_B, float), F
        self.DeclareVectorOutputPort("F_Tc_B", 6, self._calc)

    def _calc(self, context, output):
        output.SetFromVector(np.r_[self._n * self._F(context.get_time()), np.zeros(3)])


def test_leaf_system_stops_latches_and_retracts():
    n_B = np.array([0.0, np.sin(0.1), np.cos(0.1)])  # a slightly tilted plate
    config = SafetyConfig(max_normal_force=60.0, retract_distance=0.02, retract_speed=0.05)
    builder = DiagramBuilder()
    ramp = builder.AddSystem(_ForceRamp(n_B, lambda t: 20.0 + 40.0 * max(t - 0.3, 0.0)))
    dog = builder.AddSystem(ForceWatchdog(config, n_B, period=PERIOD))
    gate = builder.AddSystem(SafeCommand(period=PERIOD))

    class _Moving(LeafSystem):  # a desired pose that keeps moving along x
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort("X", lambda: AbstractValue.Make(RigidTransform()), self._calc)

        def _calc(self, context, output):
            output.set_value(RigidTransform(RollPitchYaw(np.pi, 0, 0), [0.5 + 0.1 * context.get_time(), 0, 0.1]))

    X_d = builder.AddSystem(_Moving())
    V_d = builder.AddSystem(ConstantVectorSource(np.r_[np.zeros(3), [0.1, 0, 0]]))
    A_d = builder.AddSystem(ConstantVectorSource(np.ones(6)))
    F_ff = builder.AddSystem(ConstantVectorSource(np.r_[n_B * 22.0, np.zeros(3)]))
    builder.Connect(ramp.get_output_port(), dog.GetInputPort("F_Tc_B"))
    builder.Connect(X_d.get_output_port(), gate.GetInputPort("X_BT_desired"))
    builder.Connect(V_d.get_output_port(), gate.GetInputPort("V_BT_desired"))
    builder.Connect(A_d.get_output_port(), gate.GetInputPort("A_BT_desired"))
    builder.Connect(F_ff.get_output_port(), gate.GetInputPort("F_Tc_B_feedforward"))
    for name in ("stop", "retract_offset", "retract_velocity"):
        builder.Connect(dog.GetOutputPort(name), gate.GetInputPort(name))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    gctx = gate.GetMyContextFromRoot(ctx)
    command = gate.GetOutputPort("command")  # [X as [R | p] (12); V (6); A (6); F_ff (6)]
    sim.AdvanceTo(0.5)
    c = command.Eval(gctx)  # before the stop: every input passes through
    np.testing.assert_array_equal(
        c[0:12].reshape(3, 4), X_d.get_output_port().Eval(X_d.GetMyContextFromRoot(ctx)).GetAsMatrix34()
    )
    np.testing.assert_array_equal(c[12:18], np.r_[np.zeros(3), [0.1, 0, 0]])
    np.testing.assert_array_equal(c[18:24], np.ones(6))
    assert c[26] == pytest.approx(22.0 * n_B[2])
    sim.AdvanceTo(1.5)
    m = dog.metrics(dog.GetMyContextFromRoot(ctx))
    # F reaches 60 N at t = 1.3; sampled at 20 ms with a 0.8 N/sample rise: tripped at the
    # sample with F + 1.6 > 60 (F > 58.4, t > 1.26).
    assert m["watchdog_cause"] == "max_normal_force"
    assert m["watchdog_trip_time_s"] == pytest.approx(1.28, abs=1e-9)
    c = command.Eval(gctx)
    # Latched at the first gate update after the trip (1.30 s), retracted 0.05 * 0.22 s.
    np.testing.assert_allclose(c[0:12].reshape(3, 4)[:, 3], [0.5 + 0.1 * 1.30, 0, 0.1] + n_B * 0.011, atol=1e-9)
    np.testing.assert_allclose(c[12:18], np.r_[np.zeros(3), 0.05 * n_B])
    np.testing.assert_array_equal(c[18:24], np.zeros(6))
    np.testing.assert_array_equal(c[24:30], np.zeros(6))
    sim.AdvanceTo(2.5)
    c = command.Eval(gctx)
    np.testing.assert_allclose(c[0:12].reshape(3, 4)[:, 3], [0.63, 0, 0.1] + n_B * 0.02, atol=1e-9)  # saturated
    np.testing.assert_allclose(c[12:18], np.zeros(6))


def test_bad_normal_is_rejected():
    with pytest.raises(ValueError):
        ForceWatchdog(SafetyConfig(), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        WatchdogCore(SafetyConfig(), period=0.0)
