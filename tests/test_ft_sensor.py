"""FtSensor: the external wrench at the tcp from the F/T weld's reaction, tared and
gravity-compensated; sampling, seeded noise, bias, dropout; and the wrench conversions."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from drake_polish.scenario import Scenario, SensorConfig
from drake_polish.station import add_station
from drake_polish.systems.ft_sensor import FtSensor
from drake_polish.wrench import (
    reexpress_wrench,
    shift_wrench,
    spatial_force_to_wrench,
    wrench_of_force_at_point,
    wrench_to_spatial_force,
)

KP = np.array([1e5, 1e5, 5e4, 1e4, 1e4, 1e4])
KD = np.array([2e3, 2e3, 1e3, 1e2, 1e2, 1e2])
# A known push on the wheel, at the tcp: 8 N sideways, 15 N up, 3 N along the spin axis.
F_PUSH_W = np.array([3.0, -8.0, 15.0])
SAMPLE_CONFIGS = {
    "ideal": SensorConfig(),
    "noisy": SensorConfig(noise_std=[0.5] * 3 + [0.01] * 3, bias=[1.0, -2.0, 0.5, 0.0, 0.01, 0.0]),
    "noisy_again": SensorConfig(noise_std=[0.5] * 3 + [0.01] * 3, bias=[1.0, -2.0, 0.5, 0.0, 0.01, 0.0]),
    "dropping": SensorConfig(dropout_probability=0.5),
    "fast": SensorConfig(),
}


def _rig(push: bool):
    """The arm held at q_home in free air (no contact), with sensors; optionally a known
    force applied to the wheel at the tcp."""
    builder = DiagramBuilder()
    station = add_station(builder, Scenario(), joint_pd_gains=(KP, KD))
    plant = station.plant
    context = plant.CreateDefaultContext()
    sensors = {}
    for name, config in SAMPLE_CONFIGS.items():
        period = 0.002 if name == "fast" else (0.0 if name == "ideal" else None)
        sensors[name] = builder.AddNamedSystem(name, FtSensor(station, config, seed=3, period=period))
        builder.Connect(plant.get_reaction_forces_output_port(), sensors[name].GetInputPort("reaction_forces"))
        builder.Connect(plant.get_body_poses_output_port(), sensors[name].GetInputPort("body_poses"))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([station.q_home, np.zeros(6)])))
    builder.Connect(desired.get_output_port(), plant.get_desired_state_input_port(station.arm))
    tau_g = plant.CalcGravityGeneralizedForces(context)
    ff = builder.AddSystem(ConstantVectorSource(-plant.GetVelocitiesFromArray(station.arm, tau_g)))
    builder.Connect(ff.get_output_port(), plant.get_actuation_input_port(station.arm))
    if push:
        X_WWheel = plant.EvalBodyPoseInWorld(context, station.wheel_body)
        p_WTc = plant.CalcRelativeTransform(context, plant.world_frame(), station.tcp_frame).translation()
        force = ExternallyAppliedSpatialForce()
        force.body_index = station.wheel_body.index()
        force.p_BoBq_B = X_WWheel.inverse() @ p_WTc
        force.F_Bq_W = SpatialForce(tau=np.zeros(3), f=F_PUSH_W)
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([force])))
        builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    log = {name: [] for name in sensors}

    def monitor(root):
        for name, s in sensors.items():
            c = s.GetMyContextFromRoot(root)
            log[name].append((root.get_time(), s.GetOutputPort("F_Tc_B").Eval(c).copy(),
                              s.GetOutputPort("fault_count").Eval(c)[0], s.GetOutputPort("sample_valid").Eval(c)[0]))
        return None

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(0.5)
    return station, sensors, log


@pytest.fixture(scope="module")
def free_air():
    return _rig(push=False)


@pytest.fixture(scope="module")
def pushed():
    return _rig(push=True)


def test_tared_in_free_air(free_air):
    _, _, log = free_air
    for name in ("ideal", "fast", "dropping"):
        t, w, _, _ = log[name][-1]
        np.testing.assert_allclose(w, 0.0, atol=1e-6, err_msg=name)  # the 11.4 N tool weight is removed


def test_known_push_is_read_at_tcp_in_base(pushed):
    _, _, log = pushed
    expected = np.concatenate([F_PUSH_W, np.zeros(3)])  # a force at the tcp: no moment about it
    for name in ("ideal", "fast"):
        np.testing.assert_allclose(log[name][-1][1], expected, atol=1e-5 * np.linalg.norm(F_PUSH_W))


def test_sampled_at_rate_and_zero_before_first_sample(pushed):
    _, sensors, log = pushed
    assert sensors["dropping"].period == pytest.approx(1 / 50)
    samples = [(t, w) for t, w, _, _ in log["dropping"]]
    assert all(np.all(w == 0) for t, w in samples if t < 0.02 - 1e-9)
    # Between sample instants the output holds.
    times = np.array([t for t, _ in samples])
    values = np.array([w for _, w in samples])
    changes = times[1:][np.any(values[1:] != values[:-1], axis=1)]
    assert len(changes) > 0
    phase = np.mod(changes + 1e-9, 0.02)
    assert np.all(phase < 2e-3)  # changes only right at multiples of 20 ms


def test_noise_and_bias_are_seeded(pushed):
    _, _, log = pushed
    noisy = np.array([w for t, w, _, _ in log["noisy"] if t > 0.3])
    again = np.array([w for t, w, _, _ in log["noisy_again"] if t > 0.3])
    np.testing.assert_array_equal(noisy, again)  # same seed, same numbers
    ideal = np.array([w for t, w, _, _ in log["ideal"] if t > 0.3])
    err = noisy - ideal
    assert np.abs(err[:, 0].mean() - 1.0) < 0.3  # bias 1.0 N in fx, noise 0.5 N
    assert np.abs(err[:, 1].mean() + 2.0) < 0.3
    assert err[:, :3].std() > 0.2


def test_dropout_holds_last_value_and_counts(pushed):
    _, _, log = pushed
    entries = log["dropping"]
    count = entries[-1][2]
    assert 5 <= count <= 20  # 25 samples in 0.5 s at p = 0.5
    previous = None
    for t, w, faults, valid in entries:
        if previous is not None and faults > previous[2]:
            assert valid == 0.0
            np.testing.assert_array_equal(w, previous[1])
        previous = (t, w, faults, valid)


def test_wrench_conversions():
    F = SpatialForce(tau=[0.1, -0.2, 0.3], f=[1.0, 2.0, 3.0])
    w = spatial_force_to_wrench(F)
    np.testing.assert_array_equal(w, [1.0, 2.0, 3.0, 0.1, -0.2, 0.3])
    np.testing.assert_array_equal(wrench_to_spatial_force(w).get_coeffs(), F.get_coeffs())
    p = np.array([0.05, -0.1, 0.2])
    np.testing.assert_allclose(shift_wrench(w, p), spatial_force_to_wrench(F.Shift(p)), atol=1e-15)
    R = RigidTransform.Identity().rotation().MakeZRotation(0.7)
    Rm = R.matrix()
    np.testing.assert_allclose(reexpress_wrench(R, w), np.concatenate([Rm @ w[:3], Rm @ w[3:]]), atol=1e-15)
    np.testing.assert_allclose(reexpress_wrench(Rm.T, reexpress_wrench(R, w)), w, atol=1e-15)
    # A force at Q has zero moment about Q.
    np.testing.assert_allclose(shift_wrench(wrench_of_force_at_point([1, 2, 3], p), p)[3:], 0.0, atol=1e-15)
    with pytest.raises(ValueError):
        wrench_to_spatial_force([1.0, 2.0, 3.0])
