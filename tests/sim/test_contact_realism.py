"""Issue 19 options: off by default (nothing added), and the pieces' own numbers."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.contact_realism import (
    NoiseFilter,
    butterworth,
    lowpass,
    mount_parameters,
    noise_gain,
)
from drake_polish.sim.physics import add_polishing_physics

REALISTIC = NOMINAL_SCENARIO.parent / "realistic.yaml"


def _names(builder):
    return {s.get_name() for s in builder.GetSystems()}


def test_options_off_add_nothing():
    b = DiagramBuilder()
    ph = add_polishing_physics(b, load_scenario(NOMINAL_SCENARIO))
    assert ph.station.mount is None and ph.sensor_filter is None
    assert ph.station.control_plant is ph.station.plant
    assert not _names(b) & {"runout", "felt_mount_set_point", "ft_filter", "command_delay"}


def test_mount_runout_and_filter_wiring():
    s = load_scenario(REALISTIC)
    b = DiagramBuilder()
    ph = add_polishing_physics(b, s)
    m = ph.station.mount
    assert len(m.stiffness) == 2 and m.runout == s.runout.eccentricity
    assert abs(m.modulus / s.wheel.hydroelastic_modulus - s.felt.modulus_ratio) < 1e-12
    assert {"runout", "ft_filter"} <= _names(b)
    assert ph.station.plant.num_velocities() == 8 and ph.station.control_plant.num_velocities() == 6


def test_butterworth_unit_dc_gain_and_noise_filter_std():
    A, B, C, D = butterworth(2, 15.0, 0.001)
    dc = C @ np.linalg.solve(np.eye(2) - A, B) + D
    assert abs(dc[0, 0] - 1.0) < 1e-12
    g = noise_gain(2, 15.0, 0.001)
    nf = NoiseFilter(2, 15.0, 0.001, 0.02, [1.0] * 6)
    rng = np.random.default_rng(0)
    x = nf.initial_state(rng)
    ys = []
    for _ in range(4000):
        y, x = nf.step(x, rng)
        ys.append(y)
    assert abs(np.std(ys) / g - 1.0) < 0.05


def test_mount_parameters_predict_ratio():
    s = load_scenario(NOMINAL_SCENARIO, "felt: {enabled: true}")
    m = mount_parameters(s)
    assert m.modulus_ratio == 2.0 and m.time_constants == [0.15, 10.0]


# -- the slow stage's damping (SAP's near-rigid clamp) -------------------------------------------


def _stage_creep(k, c, mass, reflected, T=0.2, F=20.0):
    """One PD stage (k, c) carrying `mass`, a constant force F from t = 0: its deflection at T."""
    from pydrake.all import (
        AbstractValue,
        AddMultibodyPlant,
        ConstantVectorSource,
        ExternallyAppliedSpatialForce,
        MultibodyPlantConfig,
        PdControllerGains,
        PrismaticJoint,
        Simulator,
        SpatialForce,
        SpatialInertia,
    )
    from pydrake.systems.primitives import ConstantValueSource

    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="lagged"), b)
    body = plant.AddRigidBody("felt", SpatialInertia.SolidSphereWithMass(mass, 0.005))
    joint = plant.AddJoint(PrismaticJoint("stage", plant.world_frame(), body.body_frame(), [0, 0, 1.0]))
    act = plant.AddJointActuator("stage", joint)
    act.set_controller_gains(PdControllerGains(p=k, d=c))
    if reflected:
        act.set_default_rotor_inertia(reflected)
        act.set_default_gear_ratio(1.0)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    b.Connect(
        b.AddSystem(ConstantVectorSource(np.zeros(2))).get_output_port(),
        plant.get_desired_state_input_port(plant.GetModelInstanceByName("DefaultModelInstance")),
    )
    f = ExternallyAppliedSpatialForce()
    f.body_index, f.F_Bq_W = body.index(), SpatialForce([0, 0, 0], [0, 0, -F])
    b.Connect(
        b.AddSystem(ConstantValueSource(AbstractValue.Make([f]))).get_output_port(),
        plant.get_applied_spatial_force_input_port(),
    )
    sim = Simulator(b.Build())
    sim.AdvanceTo(T)
    q = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()))[0]
    return q, -F / k * (1 - np.exp(-T * k / c))


def test_slow_stage_needs_its_reflected_inertia():
    """The realistic slow stage (k ~6.9e4 N/m, c ~1e6 N s/m) on the 10 g felt: SAP clamps the
    PD gains (near-rigid regime) and the stage creeps ~25x too fast; with the reflected
    inertia add_felt_mount gives it, it creeps as configured."""
    from drake_polish.sim.contact_realism import NEAR_RIGID_MARGIN, near_rigid_mass

    m = mount_parameters(load_scenario(REALISTIC))
    k, c = m.stiffness[1], m.damping[1]
    q_bare, q_pred = _stage_creep(k, c, 0.010, 0.0)
    assert abs(q_bare / q_pred) > 10  # the clamp this guards against (Drake 1.51)
    need = NEAR_RIGID_MARGIN * near_rigid_mass(k, c, 1e-3)
    q, q_pred = _stage_creep(k, c, 0.010, need - 0.010)
    assert abs(q / q_pred - 1) < 0.02


def test_mount_reflected_inertia_only_where_needed():
    from drake_polish.sim.station import add_station

    s = load_scenario(REALISTIC)
    st = add_station(DiagramBuilder(), s)
    m = st.mount
    assert m.reflected_inertia[0] < 0.005 and m.reflected_inertia[1] > 0.4  # fast: ~3 g; slow: ~0.5 kg
    gains = [st.plant.GetJointActuatorByName(f"felt_mount_{i + 1}", st.tool).get_controller_gains() for i in range(2)]
    assert [g.p for g in gains] == m.stiffness and [g.d for g in gains] == m.damping


# -- the full station: step, runout, sensor filter, delay ---------------------------------------


def test_step_indentation_follows_the_configured_stages():
    """press --hold on the felt alone: F(0+) ~ modulus_ratio x 21.86 N and the relaxation
    follows the 1-D integration of the configured stages (experiments/contact_realism.py)."""
    import importlib.util
    from pathlib import Path

    from drake_polish.sim.press import CALIBRATED_DEPTH, press_trace
    from drake_polish.sim.station import with_overrides

    spec = importlib.util.spec_from_file_location(
        "contact_realism_exp", Path(__file__).parents[2] / "experiments" / "contact_realism.py"
    )
    exp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(exp)
    s = with_overrides(load_scenario(REALISTIC), runout={"enabled": False})
    tr = press_trace(s, CALIBRATED_DEPTH, 1.0)
    tp, Fp = exp.one_d_step(mount_parameters(s), 1.0)
    t, F = tr["t"], tr["Fn"]
    assert abs(F[t < 0.006].max() / Fp[0] - 1) < 0.05
    late = t > 0.3
    assert np.abs(F[late] - np.interp(t[late], tp, Fp)).max() < 0.1 * 21.86 * 0.1 + 0.5  # ~0.7 N
    assert 31.0 < F[-1] < 34.5  # the fast stage done, the slow one barely started (not 21.86)


def test_runout_ripple_and_its_alias():
    """Runout alone: the plant-rate force ripples at the spindle frequency with the
    predicted amplitude; without the filter the 50 Hz samples see it at 16.7 Hz."""
    import math

    from drake_polish.sim.press import CALIBRATED_DEPTH, press_trace
    from drake_polish.sim.station import with_overrides

    s = with_overrides(load_scenario(REALISTIC), felt={"enabled": False}, sensor={"filter_order": 0})
    m = mount_parameters(s)
    tr = press_trace(s, CALIBRATED_DEPTH, 1.1)
    t, F = tr["t"], tr["Fn"]
    sel = t > t[-1] - 0.9 + 1e-9  # 30 periods
    x = F[sel] - F[sel].mean()
    A = 2 * np.abs(np.fft.rfft(x)) / x.size
    f = np.fft.rfftfreq(x.size, t[1] - t[0])
    w = 2 * math.pi * m.spindle_hz
    Zc = m.contact_stiffness + 1j * w * s.wheel.hunt_crossley_dissipation * m.calibration_force
    predicted = m.runout / abs(1 / Zc + 1 / (m.stiffness[0] + 1j * w * m.damping[0]))
    i = int(np.argmax(A[1:])) + 1
    assert abs(f[i] - m.spindle_hz) < 1e-6 and abs(A[i] / predicted - 1) < 0.15
    ts, Fs = tr["t_samples"], tr["Fn_samples"]
    xs = Fs[ts > 0.1] - Fs[ts > 0.1].mean()
    As = np.abs(np.fft.rfft(xs * np.hanning(xs.size)))
    fs = np.fft.rfftfreq(xs.size, ts[1] - ts[0])
    assert abs(fs[int(np.argmax(As[1:])) + 1] - 50.0 / 3.0) < 1.0


def test_command_delay_lags_by_whole_cycles():
    """controller.command_delay_cycles = n: the arm receives the controller's torque of n
    control cycles before (Drake's DiscreteTimeDelay); 0: a direct connection."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import (
        LogVectorOutput,
        PassThrough,
        Sine,
        ZeroOrderHold,
    )

    from drake_polish.sim.contact_realism import connect_torque
    from drake_polish.sim.station import with_overrides

    def build(cycles):
        s = with_overrides(load_scenario(NOMINAL_SCENARIO), controller={"command_delay_cycles": cycles})
        dt = 1.0 / s.controller.rate_hz
        b = DiagramBuilder()
        src = b.AddSystem(Sine(np.ones(6), np.full(6, 7.0), np.zeros(6)))
        tau = b.AddSystem(ZeroOrderHold(dt, 6))  # the controller's torque, held per cycle
        b.Connect(src.get_output_port(0), tau.get_input_port())
        arm = b.AddSystem(PassThrough(6))
        delay = connect_torque(b, s, tau.get_output_port(), arm.get_input_port())
        log = LogVectorOutput(arm.get_output_port(), b, dt)
        sim = Simulator(b.Build())
        sim.AdvanceTo(0.05)
        data = log.FindLog(sim.get_context())
        return delay, data.sample_times(), data.data()[0]

    d0, t, y0 = build(0)
    assert d0 is None
    for n in (1, 2, 3):
        d, tn, yn = build(n)
        assert d.get_name() == "command_delay" and np.array_equal(t, tn)
        assert np.array_equal(yn[n:], y0[:-n]) and np.all(yn[: n + 1] == 0.0)


QUIET = "sensor: {noise_std: [0, 0, 0, 0, 0, 0], resolution: [0, 0, 0, 0, 0, 0]}"


def _realistic_loop_in_contact(data=QUIET):
    """(scenario, approach, handles, simulator) of a realistic skill loop handed over from its
    approach."""
    from drake_polish.sim.closed_loop import drawing_skill, start_pass

    s = load_scenario(REALISTIC, data=data)
    sim, h, approach = start_pass(s, drawing_skill(s))
    return s, approach, h, sim


def test_hand_over_carries_the_filtered_reading():
    """A skill loop started in contact on the realistic station: its sample 0 is the approach's
    last reading through the sensor's filter, not the unfiltered wrench."""
    s, approach, h, sim = _realistic_loop_in_contact()
    assert not approach.tripped  # the filter starting from rest reads no weight as force
    ft_a = approach.handles.physics.ft_sensor
    ctx_a = ft_a.GetMyContextFromRoot(approach.context)
    filtered, unfiltered = ft_a.signal(ctx_a), ft_a.true_wrench(ctx_a)
    assert np.max(np.abs(filtered - unfiltered)) > 0.1  # the filter matters here (runout ripple)
    ft = h.physics.ft_sensor
    F0 = ft.GetOutputPort("F_Tc_B").Eval(ft.GetMyContextFromRoot(sim.get_context()))
    np.testing.assert_allclose(F0, filtered + np.asarray(s.sensor.bias), atol=1e-9)


def test_the_sensor_filters_everything_it_reads():
    """In the loop, the sampled signal is the configured Butterworth of the wrench the weld
    carries (contact, friction and the tool's inertia alike), step for step: the low-pass of
    the plant-rate true wrench, computed offline, within 1 % of its ripple."""
    s, _, h, sim = _realistic_loop_in_contact()
    ft = h.physics.ft_sensor
    true, signal = [], []
    dt = s.plant_config.time_step
    for k in range(1, 601):
        sim.AdvanceTo(k * dt)
        c = ft.GetMyContextFromRoot(sim.get_context())
        true.append(ft.true_wrench(c)[:3])
        signal.append(ft.signal(c)[:3])
    true, signal = np.array(true), np.array(signal)
    ref = lowpass(true, s.sensor.filter_order, s.sensor.filter_cutoff_hz, dt)[300:]  # at rest on the first reading
    ripple = ref.std(axis=0)
    assert ripple[2] > 0.2 and true[300:, 2].std() > 2.5 * ripple[2]  # the runout's, attenuated
    np.testing.assert_array_less(np.sqrt(np.mean((signal[300:] - ref) ** 2, axis=0)), 0.01 * ripple + 1e-4)


def test_static_reaction_is_the_tools_weight_at_the_polishing_pose():
    """WeldReaction's offset (ft_sensor.static_reaction) is the reaction that holds the tool at
    rest in its polishing orientation: the sensor's tared reading of it there is zero, so a
    filter started from rest reads no weight; WeldReaction outputs the reaction less it."""
    from pydrake.multibody.math import SpatialForce

    from drake_polish.sim.station import tcp_ik
    from drake_polish.sim.systems.ft_sensor import static_reaction

    s = load_scenario(REALISTIC)
    b = DiagramBuilder()
    ph = add_polishing_physics(b, s)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    st, ft = ph.station, ph.ft_sensor
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    st.plant.SetPositions(pc, st.arm, tcp_ik(st, st.X_BT_home(0.01), st.q_home))  # 10 mm above the plate
    F0 = static_reaction(st)
    assert abs(np.linalg.norm(F0[3:]) - 9.81 * sum(b.default_mass() for b in st.tool_bodies)) < 1e-6
    reading = ft._wrench_at_tcp(ft.GetMyContextFromRoot(ctx), SpatialForce(F0[:3], F0[3:]))
    np.testing.assert_allclose(reading, np.zeros(6), atol=1e-6)
    weld = ph.sensor_filter.reaction
    rc = weld.GetMyMutableContextFromRoot(ctx)
    reactions = st.plant.get_reaction_forces_output_port().Eval(pc)
    weld.get_input_port().FixValue(rc, reactions)
    np.testing.assert_allclose(
        weld.get_output_port().Eval(rc), reactions[ft._joint_index].get_coeffs() - F0, atol=1e-12
    )
