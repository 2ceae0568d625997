"""FtSensor: the external wrench at the tcp from the F/T weld's reaction, tared and
gravity-compensated; sampling, seeded noise, bias, dropout; injected faults (SensorFaults:
dropout spans, spikes, bias drift, noise, frozen) and the spike check; the wrench conversions."""

import json

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from drake_polish.scenario import SENSOR_FAULT_KINDS, Scenario, SensorConfig, SensorFaultConfig
from drake_polish.sim.station import add_station
from drake_polish.sim.systems.ft_sensor import FtSensor, SensorFaults
from drake_polish.sim.wrench import (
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
    "faulty": SensorConfig(
        faults=[
            SensorFaultConfig(kind="dropout", start=0.1, duration=0.06),
            SensorFaultConfig(kind="spike", start=0.2, duration=0.1, magnitude=[0, 0, 80.0, 0, 0, 0], interval=0.04),
            SensorFaultConfig(kind="frozen", start=0.32, duration=0.05),
            SensorFaultConfig(kind="bias_drift", start=0.4, duration=0.05, magnitude=[0, 0, 10.0, 0, 0, 0]),
        ]
    ),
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
        builder.Connect(plant.get_state_output_port(), sensors[name].GetInputPort("state"))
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
            log[name].append(
                (
                    root.get_time(),
                    s.GetOutputPort("F_Tc_B").Eval(c).copy(),
                    s.GetOutputPort("fault_count").Eval(c)[0],
                    s.GetOutputPort("sample_valid").Eval(c)[0],
                    s.GetOutputPort("fault_counts").Eval(c).copy(),
                    s.GetOutputPort("F_So_S").Eval(c).copy(),
                )
            )
        return None

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(0.5)
    root = simulator.get_context()
    metrics = {name: s.fault_metrics(s.GetMyContextFromRoot(root)) for name, s in sensors.items()}
    return station, sensors, log, metrics


@pytest.fixture(scope="module")
def free_air():
    return _rig(push=False)


@pytest.fixture(scope="module")
def pushed():
    return _rig(push=True)


def test_tared_in_free_air(free_air):
    _, _, log, _ = free_air
    for name in ("ideal", "fast", "dropping"):
        t, w, *_ = log[name][-1]
        np.testing.assert_allclose(w, 0.0, atol=1e-6, err_msg=name)  # the 11.4 N tool weight is removed


def test_known_push_is_read_at_tcp_in_base(pushed):
    _, _, log, _ = pushed
    expected = np.concatenate([F_PUSH_W, np.zeros(3)])  # a force at the tcp: no moment about it
    for name in ("ideal", "fast"):
        np.testing.assert_allclose(log[name][-1][1], expected, atol=1e-5 * np.linalg.norm(F_PUSH_W))


# Tilted tool poses (offsets from q_home, rad): the tool axis 12, 50, 55 and 90 degrees
# from pointing down, the wheel well above the plate. At q_home the tool's centre of mass
# is right above the tcp; here its weight has a lever arm about the tcp and the sensor.
TILTED = {
    "wrist_1": ([0, -0.4, 0, 0.6, 0, 0], 11.5),
    "wrist_2": ([0, -0.4, 0, 0, 0.8, 0], 50.1),
    "all_joints": ([0.3, -0.4, 0.3, -0.7, -0.6, 1.2], 54.9),
    "horizontal": ([0, -0.5, 0, 0, np.pi / 2, 0], 90.0),
}
# A push on the wheel at a point off the tcp (wheel frame, m): a moment about the tcp too.
P_WHEEL_PUSH = np.array([0.01, -0.02, 0.005])


def _held_at(offset, push: bool):
    """The arm held at rest at q = q_home + offset (joint PD to q + the gravity torques at q),
    the direct and the 50 Hz sensor; optionally F_PUSH_W applied to the wheel at
    P_WHEEL_PUSH. Returns (station, plant context, {sensor: F_Tc_B}) after 0.3 s."""
    builder = DiagramBuilder()
    station = add_station(builder, Scenario(), joint_pd_gains=(KP, KD))
    plant = station.plant
    q = station.q_home + np.asarray(offset, float)
    sensors = {
        name: builder.AddNamedSystem(name, FtSensor(station, SensorConfig(), seed=1, period=period))
        for name, period in (("direct", 0.0), ("sampled", None))
    }
    for sensor in sensors.values():
        builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
        builder.Connect(plant.get_state_output_port(), sensor.GetInputPort("state"))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(6)])))
    builder.Connect(desired.get_output_port(), plant.get_desired_state_input_port(station.arm))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, station.arm, q)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    ff = builder.AddSystem(ConstantVectorSource(-plant.GetVelocitiesFromArray(station.arm, tau_g)))
    builder.Connect(ff.get_output_port(), plant.get_actuation_input_port(station.arm))
    if push:
        force = ExternallyAppliedSpatialForce()
        force.body_index = station.wheel_body.index()
        force.p_BoBq_B = P_WHEEL_PUSH
        force.F_Bq_W = SpatialForce(tau=np.zeros(3), f=F_PUSH_W)
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([force])))
        builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), station.arm, q)
    simulator.AdvanceTo(0.3)
    pc = plant.GetMyContextFromRoot(root)
    readings = {
        name: s.GetOutputPort("F_Tc_B").Eval(s.GetMyContextFromRoot(root)).copy() for name, s in sensors.items()
    }
    return station, pc, readings


@pytest.mark.parametrize("pose", list(TILTED))
def test_tared_and_reads_a_known_push_at_tilted_tool_poses(pose):
    """Gravity compensation with the tool's weight off the sensor axis: at rest in free air
    the reading is zero; a known push is read as its force and its moment about the tcp, in
    base, whatever the tool's orientation."""
    offset, tilt_deg = TILTED[pose]
    station, pc, free = _held_at(offset, push=False)
    plant = station.plant
    X_WTc = plant.CalcRelativeTransform(pc, plant.world_frame(), station.tcp_frame)
    assert np.degrees(np.arccos(-X_WTc.rotation().col(2)[2])) == pytest.approx(tilt_deg, abs=0.5)
    assert plant.get_contact_results_output_port().Eval(pc).num_hydroelastic_contacts() == 0
    np.testing.assert_allclose(plant.GetVelocities(pc, station.arm), 0.0, atol=1e-6)  # at rest
    # The weight the compensation removes: 11.4 N with a lever arm about the tcp.
    m = plant.CalcTotalMass(pc, [station.tool])
    p_WCm = plant.CalcCenterOfMassPositionInWorld(pc, [station.tool])
    weight_moment = np.cross(p_WCm - X_WTc.translation(), m * plant.gravity_field().gravity_vector())
    assert np.linalg.norm(weight_moment) > 0.05, weight_moment  # N m: an uncompensated moment would show
    for name, w in free.items():
        np.testing.assert_allclose(w, 0.0, atol=1e-6, err_msg=name)

    station, pc, pushed = _held_at(offset, push=True)
    plant = station.plant
    R_BW = plant.CalcRelativeRotationMatrix(pc, station.base_frame, plant.world_frame()).matrix()
    p_WTc = plant.CalcRelativeTransform(pc, plant.world_frame(), station.tcp_frame).translation()
    p_WQ = plant.EvalBodyPoseInWorld(pc, station.wheel_body) @ P_WHEEL_PUSH
    expected = np.concatenate([R_BW @ F_PUSH_W, R_BW @ np.cross(p_WQ - p_WTc, F_PUSH_W)])
    assert np.linalg.norm(expected[3:]) > 0.1
    for name, w in pushed.items():
        np.testing.assert_allclose(w, expected, atol=1e-5 * np.linalg.norm(F_PUSH_W), err_msg=name)


def test_sampled_at_rate_and_zero_before_first_sample(pushed):
    _, sensors, log, _ = pushed
    assert sensors["dropping"].period == pytest.approx(1 / 50)
    samples = [(t, w) for t, w, *_ in log["dropping"]]
    assert all(np.all(w == 0) for t, w in samples if t < 0.02 - 1e-9)
    # Between sample instants the output holds.
    times = np.array([t for t, _ in samples])
    values = np.array([w for _, w in samples])
    changes = times[1:][np.any(values[1:] != values[:-1], axis=1)]
    assert len(changes) > 0
    phase = np.mod(changes + 1e-9, 0.02)
    assert np.all(phase < 2e-3)  # changes only right at multiples of 20 ms


def _sensor_frame(station):
    """(R_BS, p_SoTc_B) at q_home: the sensor frame S (the F/T weld's child frame) in base and
    the tcp from its origin, from Drake's frames."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, station.arm, station.q_home)
    X_BS = plant.CalcRelativeTransform(ctx, station.base_frame, station.ft_joint.frame_on_child())
    X_BTc = plant.CalcRelativeTransform(ctx, station.base_frame, station.tcp_frame)
    return X_BS.rotation(), X_BTc.translation() - X_BS.translation()


def test_noise_and_bias_are_seeded_and_act_in_the_sensor_frame(pushed):
    """Bias and noise are the sensor's, in its frame at its origin (F_So_S); the tcp reading
    carries them re-expressed in base and shifted through the lever arm (Drake's
    SpatialForce.Shift as the reference)."""
    station, _, log, _ = pushed
    noisy = np.array([w for t, w, *_ in log["noisy"] if t > 0.3])
    again = np.array([w for t, w, *_ in log["noisy_again"] if t > 0.3])
    np.testing.assert_array_equal(noisy, again)  # same seed, same numbers
    ideal = np.array([w for t, w, *_ in log["ideal"] if t > 0.3])
    noisy_S = np.array([e[5] for e in log["noisy"] if e[0] > 0.3])
    ideal_S = np.array([e[5] for e in log["ideal"] if e[0] > 0.3])
    err_S = noisy_S - ideal_S
    bias = np.asarray(SAMPLE_CONFIGS["noisy"].bias)
    assert np.all(np.abs(err_S[:, :3].mean(axis=0) - bias[:3]) < 0.3)  # noise 0.5 N, 10 samples
    assert np.all((0.2 < err_S[:, :3].std(axis=0)) & (err_S[:, :3].std(axis=0) < 0.9))
    R_BS, p_SoTc_B = _sensor_frame(station)  # at q_home: the push deflects the arm by ~3e-4 rad
    for e_S, e_tcp in zip(err_S, noisy - ideal):
        F = SpatialForce(tau=e_S[3:], f=e_S[:3]).Rotate(R_BS).Shift(p_SoTc_B)
        np.testing.assert_allclose(e_tcp, np.concatenate([F.translational(), F.rotational()]), atol=2e-3)
    # The 183 mm lever arm: the force noise dominates the tcp's tilting moments.
    assert np.linalg.norm(p_SoTc_B) == pytest.approx(0.1833, abs=1e-3)
    assert (noisy - ideal)[:, 3:5].std() > 5 * err_S[:, 3:5].std()


def test_dropout_holds_last_value_and_counts(pushed):
    _, _, log, _ = pushed
    entries = log["dropping"]
    count = entries[-1][2]
    assert 5 <= count <= 20  # 25 samples in 0.5 s at p = 0.5
    previous = None
    for t, w, faults, valid, *_ in entries:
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


# -- injected faults (pure numpy core, then the LeafSystem in the loop) ---------------------
PERIOD = 0.02


def _true(k):
    """A smooth pressing wrench at sample k (t = k * PERIOD): ~20 N along z."""
    t = k * PERIOD
    return np.array([1.0, -0.5, 20.0 + 2.0 * np.sin(3.0 * t), 0.01, 0.0, 0.02])


def _run_core(config, n=60, seed=5, true=_true):
    core = SensorFaults(config, PERIOD, seed)
    x = core.initial_state()
    out, valid, counts, invalid = [], [], [], []
    for k in range(n):
        x = core.update(x, true(k))
        out.append(x[:6].copy())
        valid.append(x[7])
        invalid.append(x[6])
        counts.append(x[15:20].copy())
    return core, np.array(out), np.array(valid), np.array(counts), np.array(invalid)


def _sample_times(n):
    return np.arange(n) * PERIOD


def _kind(name):
    return SENSOR_FAULT_KINDS.index(name)


def test_dropout_span_holds_flags_and_counts():
    core, out, valid, counts, invalid = _run_core(
        SensorConfig(faults=[SensorFaultConfig(kind="dropout", start=0.3, duration=0.2)])
    )
    t = _sample_times(len(out))
    x = core.initial_state()
    for k in range(len(out)):
        x = core.update(x, _true(k))
    m = SensorFaults.metrics(x)
    assert m["sensor_invalid_samples"] == 10
    assert m["sensor_first_invalid_s"] == pytest.approx(0.3)
    assert m["sensor_faults"]["dropout"] == {
        "samples": 10,
        "first_s": pytest.approx(0.3),
        "last_s": pytest.approx(0.48),
    }
    assert m["sensor_faults"]["spike"] == {"samples": 0, "first_s": None, "last_s": None}
    span = (t >= 0.3 - 1e-9) & (t < 0.5 - 1e-9)
    assert span.sum() == 10
    assert np.all(valid[span] == 0) and np.all(valid[~span] == 1)
    first = np.flatnonzero(span)[0]
    np.testing.assert_array_equal(out[span], np.tile(out[first - 1], (span.sum(), 1)))  # last good held
    np.testing.assert_allclose(out[~span], [_true(k) for k in np.flatnonzero(~span)])  # clean elsewhere
    assert counts[-1][_kind("dropout")] == 10 and invalid[-1] == 10
    np.testing.assert_array_equal(counts[-1], core.injected_counts(len(out)))


def test_spikes_are_caught_held_or_passed_by_size():
    big = SensorFaultConfig(kind="spike", start=0.2, duration=0.3, magnitude=[0, 0, 100.0, 0, 0, 0], interval=0.1)
    small = SensorFaultConfig(kind="spike", start=0.9, magnitude=[5.0, 0, 0, 0, 0, 0])
    core, out, valid, counts, invalid = _run_core(SensorConfig(faults=[big, small]))
    t = _sample_times(len(out))
    big_k = np.flatnonzero(np.isin(np.round(t, 9), np.round([0.2, 0.3, 0.4], 9)))
    assert len(big_k) == 3  # spikes at 0.2, 0.3, 0.4 (0.5 is the span's open end)
    assert np.all(valid[big_k] == 0)
    for k in big_k:
        np.testing.assert_array_equal(out[k], out[k - 1])
    small_k = int(np.flatnonzero(np.isclose(t, 0.9))[0])
    assert valid[small_k] == 1  # under the plausibility threshold: it gets through
    np.testing.assert_allclose(out[small_k], _true(small_k) + [5.0, 0, 0, 0, 0, 0])
    assert counts[-1][_kind("spike")] == 4 and invalid[-1] == 3
    np.testing.assert_array_equal(counts[-1], core.injected_counts(len(out)))
    assert np.abs(out[:, 2]).max() < 30.0  # no caught spike reaches the output


def test_a_real_force_step_is_accepted_after_the_rejections():
    step = lambda k: _true(k) + (np.array([0, 0, 50.0, 0, 0, 0]) if k >= 20 else 0.0)
    _, out, valid, counts, _ = _run_core(SensorConfig(spike_max_rejections=3), true=step)
    assert np.all(valid[20:23] == 0) and np.all(valid[23:] == 1)
    np.testing.assert_allclose(out[23], step(23))
    assert not np.any(counts[-1])  # nothing was injected


def test_bias_drift_grows_over_its_span_and_stays():
    drift = SensorFaultConfig(kind="bias_drift", start=0.2, duration=0.4, magnitude=[0, 0, 5.0, 0, 0, 0.1])
    core, out, valid, counts, _ = _run_core(SensorConfig(faults=[drift]))
    t = _sample_times(len(out))
    clean = np.array([_true(k) for k in range(len(out))])
    expected = np.clip(t - 0.2, 0.0, 0.4)
    np.testing.assert_allclose(out[:, 2] - clean[:, 2], 5.0 * expected, atol=1e-12)
    np.testing.assert_allclose(out[:, 5] - clean[:, 5], 0.1 * expected, atol=1e-12)
    assert np.all(valid == 1)  # a slow drift is plausible: undetectable sample by sample
    assert counts[-1][_kind("bias_drift")] == 20
    np.testing.assert_array_equal(counts[-1], core.injected_counts(len(out)))


def test_noise_fault_only_in_its_span_and_seeded():
    noise = SensorFaultConfig(kind="noise", start=0.4, duration=0.8, magnitude=[2.0] * 3 + [0.02] * 3)
    config = SensorConfig(faults=[noise])
    core, out, valid, counts, _ = _run_core(config, n=80)
    _, again, *_ = _run_core(config, n=80)
    _, other, *_ = _run_core(config, n=80, seed=6)
    np.testing.assert_array_equal(out, again)
    assert np.any(out != other)
    t = _sample_times(80)
    span = (t >= 0.4 - 1e-9) & (t < 1.2 - 1e-9)
    err = out - np.array([_true(k) for k in range(80)])
    assert np.all(err[~span] == 0)
    assert 1.0 < err[span, :3].std() < 3.0
    assert counts[-1][_kind("noise")] == span.sum() == 40
    np.testing.assert_array_equal(counts[-1], core.injected_counts(80))


def test_frozen_sensor_is_flagged_and_recovers():
    core, out, valid, counts, invalid = _run_core(
        SensorConfig(noise_std=[0.1] * 6, faults=[SensorFaultConfig(kind="frozen", start=0.5, duration=0.3)])
    )
    t = _sample_times(len(out))
    span = (t >= 0.5 - 1e-9) & (t < 0.8 - 1e-9)
    assert np.all(valid[span] == 0) and np.all(valid[~span] == 1)
    first = np.flatnonzero(span)[0]
    assert np.all(out[span] == out[first - 1])
    after = np.flatnonzero(span)[-1] + 1
    assert np.any(out[after] != out[after - 1])
    assert counts[-1][_kind("frozen")] == invalid[-1] == 15
    np.testing.assert_array_equal(counts[-1], core.injected_counts(len(out)))


def test_non_finite_reading_is_held():
    bad = lambda k: np.full(6, np.nan) if k == 10 else _true(k)
    _, out, valid, counts, invalid = _run_core(SensorConfig(), true=bad)
    assert valid[10] == 0 and np.all(np.isfinite(out))
    assert invalid[-1] == 1 and not np.any(counts[-1])


def test_overlapping_dropouts_count_a_sample_once():
    config = SensorConfig(
        dropout_probability=0.3,
        faults=[
            SensorFaultConfig(kind="dropout", start=0.1, duration=0.4),
            SensorFaultConfig(kind="dropout", start=0.3, duration=0.4),
        ],
    )
    _, _, valid, counts, invalid = _run_core(config, n=60)
    assert counts[-1][_kind("dropout")] == invalid[-1] == np.count_nonzero(valid == 0)


def test_fault_counts_port_in_the_loop(pushed):
    """The sampled LeafSystem applies the same faults: counts as configured, spikes of 80 N
    caught, the output free of them, held while dropped and frozen."""
    _, sensors, log, metrics = pushed
    sensor = sensors["faulty"]
    m = metrics["faulty"]
    assert m["sensor_invalid_samples"] == 9
    assert m["sensor_faults"]["frozen"]["first_s"] == pytest.approx(0.32)
    assert m["sensor_faults"]["spike"]["last_s"] == pytest.approx(0.28)
    assert m["sensor_faults"]["bias_drift"]["samples"] == 3
    assert metrics["ideal"]["sensor_invalid_samples"] == 0  # the direct variant has no faults
    json.dumps(m)
    t_end, w_end, invalid, _, counts, _ = log["faulty"][-1]
    n = int(round(t_end / sensor.period))
    np.testing.assert_array_equal(counts, sensor.faults.injected_counts(n))
    assert counts[_kind("dropout")] == 3 and counts[_kind("spike")] == 3 and counts[_kind("frozen")] == 3
    assert invalid == 3 + 3 + 3  # dropped, frozen and caught spikes are all flagged
    fz = np.array([w[2] for tt, w, *_ in log["faulty"] if tt > 0.03])
    assert np.abs(fz - F_PUSH_W[2]).max() < 1.0  # no spike in the output
    # The drift stayed: 0.5 N along the sensor's z (the tool axis), at its origin.
    R_BS, _ = _sensor_frame(pushed[0])
    ideal_end = log["ideal"][-1][1]
    np.testing.assert_allclose(w_end[:3] - ideal_end[:3], R_BS @ [0.0, 0.0, 10.0 * 0.05], atol=1e-3)


def test_sample_is_output_in_its_own_tick_and_a_reading_can_be_carried():
    """Before the plant's first step there is no reading (zero, not valid, no fault); a loop
    started in contact installs the sample of t = 0 with carry_sample; at a later t_k, before
    the update is applied, the output is already sample k of the current plant state."""
    config = SensorConfig(noise_std=[0.1] * 6, bias=[0.5, 0, 0, 0, 0, 0])
    builder = DiagramBuilder()
    station = add_station(builder, Scenario(), joint_pd_gains=(KP, KD))
    plant = station.plant
    sensor = builder.AddSystem(FtSensor(station, config, seed=4))
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_state_output_port(), sensor.GetInputPort("state"))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([station.q_home, np.zeros(6)])))
    builder.Connect(desired.get_output_port(), plant.get_desired_state_input_port(station.arm))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), station.arm, station.q_home)
    ctx = sensor.GetMyMutableContextFromRoot(root)
    assert sensor.true_wrench(ctx) is None
    np.testing.assert_array_equal(sensor.GetOutputPort("F_Tc_B").Eval(ctx), 0.0)
    assert sensor.GetOutputPort("sample_valid").Eval(ctx)[0] == 0.0
    assert sensor.GetOutputPort("fault_count").Eval(ctx)[0] == 0.0

    carried = np.array([1.0, -2.0, 22.0, 0.01, 0.02, 0.0])
    sensor.carry_sample(ctx, carried)
    core = SensorFaults(config, sensor.period, 4)
    sample0 = sensor.reading_at_tcp(ctx, core.update(core.initial_state(), carried)[:6])
    np.testing.assert_array_equal(sensor.GetOutputPort("F_Tc_B").Eval(ctx), sample0[:6])
    np.testing.assert_array_equal(sensor.GetOutputPort("F_So_S").Eval(ctx), sample0[6:])
    assert sensor.GetOutputPort("sample_valid").Eval(ctx)[0] == 1.0
    sim = Simulator(diagram, root)
    sim.AdvanceTo(0.01)  # the plant has stepped; the carried sample holds until t_1
    np.testing.assert_array_equal(sensor.GetOutputPort("F_Tc_B").Eval(ctx), sample0[:6])

    sim.AdvanceTo(0.03)
    ctx = sensor.GetMyMutableContextFromRoot(root)
    x = ctx.get_discrete_state(0).value().copy()
    assert x[8] == 2  # samples 0 and 1 taken
    held = sensor.GetOutputPort("F_Tc_B").Eval(ctx).copy()
    np.testing.assert_array_equal(held, ctx.get_discrete_state(1).value()[:6])
    root.SetTime(0.04)  # t_2, its update not yet applied
    fresh = sensor.reading_at_tcp(ctx, core.update(x, sensor.signal(ctx))[:6])
    np.testing.assert_array_equal(sensor.GetOutputPort("F_Tc_B").Eval(ctx), fresh[:6])
    assert not np.array_equal(fresh[:6], held)  # a new sample (its own noise), not the held one


@pytest.mark.slow  # two 6 s press holds
@pytest.mark.parametrize("dt", [0.001, 0.002])
def test_filtered_noise_std_is_noise_std_at_any_plant_step(dt):
    """realistic.yaml's sensor on a static press (felt and runout off): the 50 Hz samples of
    F_So_S carry noise_std per channel (the data sheet's figure, quantisation included),
    within 10 %, at 1 ms and at 2 ms plant steps; the noiseless force barely moves."""
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
    from drake_polish.sim.press import CALIBRATED_DEPTH, press_trace
    from drake_polish.sim.station import with_overrides

    s = load_scenario(NOMINAL_SCENARIO.parent / "realistic.yaml", data=f"plant_config: {{time_step: {dt}}}")
    s = with_overrides(s, felt={"enabled": False}, runout={"enabled": False})
    tr = press_trace(s, CALIBRATED_DEPTH, 6.0)
    keep = tr["t_samples"] > 1.0
    assert keep.sum() == 250 and tr["Fn"][tr["t"] > 1.0].std() < 0.005
    sigma, res = np.asarray(s.sensor.noise_std), np.asarray(s.sensor.resolution)
    expected = np.sqrt(sigma**2 + res**2 / 12)  # the resolution adds ~0.7 % on fz
    np.testing.assert_allclose(tr["S_samples"][:, keep].std(axis=1) / expected, 1.0, atol=0.10)
