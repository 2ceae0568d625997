"""Issue 19 options: off by default (nothing added), and the pieces' own numbers."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.contact_realism import (
    NoiseFilter,
    butterworth,
    lowpass,
    mount_parameters,
)
from drake_polish.sim.physics import add_polishing_physics
from drake_polish.sim.systems.ft_sensor import raw_reading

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
    assert {"runout", "ft_filter"} <= _names(b)
    assert ph.station.plant.num_velocities() == 8 and ph.station.control_plant.num_velocities() == 6


def test_butterworth_unit_dc_gain_and_noise_filter_std():
    """The noise's samples carry the configured std per channel whatever the plant step (the
    filter colours it: its lag-one correlation is the filter's), and the normalising gain is
    the impulse response's energy sqrt(sum h_i^2)."""
    A, B, C, D = butterworth(2, 15.0, 0.001)
    dc = C @ np.linalg.solve(np.eye(2) - A, B) + D
    assert abs(dc[0, 0] - 1.0) < 1e-12
    sigma = np.array([0.03, 0.03, 0.05, 0.002, 0.002, 0.003])
    for dt in (0.0005, 0.001, 0.002):
        nf = NoiseFilter(2, 18.0, dt, 0.02, sigma)
        h = lowpass(np.eye(1, 20000, 0)[0], 2, 18.0, dt, at_rest=False)  # the impulse response
        assert nf.gain == pytest.approx(np.sqrt(np.sum(h * h)), rel=1e-6)
        rng = np.random.default_rng(0)
        x = nf.initial_state(rng)
        ys = []
        for _ in range(20000):
            y, x = nf.step(x, rng)
            ys.append(y)
        ys = np.array(ys)
        np.testing.assert_allclose(ys.std(axis=0) / sigma, 1.0, atol=0.03)
        N = int(round(0.02 / dt))
        rho = np.sum(h[:-N] * h[N:]) / np.sum(h * h)
        z = ys / sigma
        assert np.mean(z[1:] * z[:-1]) == pytest.approx(rho, abs=0.02)


def _equilibrium_force(K, depth, compliance):
    """The force of the contact law F = K delta_c^1.5 in series with a spring of the given
    compliance, the hub pressed `depth`: F = K (depth - C F)^1.5, by bisection."""
    lo, hi = 0.0, K * depth**1.5
    for _ in range(200):
        F = 0.5 * (lo + hi)
        lo, hi = (F, hi) if K * max(depth - compliance * F, 0.0) ** 1.5 > F else (lo, F)
    return 0.5 * (lo + hi)


def test_mount_stages_give_the_configured_step_response():
    """The mount's stiffnesses, checked by the statics of a step indentation to the
    calibration depth (not by the formulas that made them): the felt's contact law F = K
    delta^1.5 (K from its modulus) in series with the stages gives F(0+) = ratio x F_cal with
    both stages locked, F_cal once both have relaxed, and the configured share of the drop
    with only the fast stage relaxed; a 1-D integration of the stages' dampings relaxes the
    fast phase to 1/e in the configured time."""
    s = load_scenario(REALISTIC)
    m = mount_parameters(s)
    d0, F_cal = m.calibration_depth, m.calibration_force
    K = m.modulus / s.wheel.hydroelastic_modulus * F_cal / d0**1.5  # the ideal felt gives F_cal at d0
    k1, k2 = m.stiffness
    F0 = _equilibrium_force(K, d0, 0.0)
    F_mid = _equilibrium_force(K, d0, 1.0 / k1)
    F_long = _equilibrium_force(K, d0, 1.0 / k1 + 1.0 / k2)
    assert F0 / F_long == pytest.approx(s.felt.modulus_ratio, rel=1e-6)
    assert F_long == pytest.approx(F_cal, rel=1e-6)
    assert (F0 - F_mid) / (F0 - F_long) == pytest.approx(s.felt.relaxation_shares[0], rel=1e-6)
    # The fast phase: stage 1 creeping under the contact (stage 2 barely moves in 0.5 s).
    c1, c2 = m.damping
    x, h, t, F_prev = np.zeros(2), 1e-5, 0.0, F0
    target = F_mid + np.exp(-1.0) * (F0 - F_mid)
    while F_prev > target:
        F = K * max(d0 - x.sum(), 0.0) ** 1.5
        x = x + h * (F - np.array([k1, k2]) * x) / np.array([c1, c2])
        t, F_prev = t + h, F
    assert t == pytest.approx(s.felt.relaxation_times[0], rel=0.15)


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


class _StateReadingController(LeafSystem):
    """A 500 Hz controller shaped as the impedance controller: at each cycle it reads the
    plant's state and stores its torque in a state output (tau = q, N per m)."""

    def __init__(self, period):
        super().__init__()
        self._x = self.DeclareVectorInputPort("x", 2)
        tau = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("tau", tau)

    def _update(self, context, state):
        state.set_value([self._x.Eval(context)[0]])


def test_command_delay_with_the_plant():
    """controller.command_delay_cycles = n, with a 1 ms plant and a 500 Hz controller that
    reads the plant's state: the force the plant applies over each step was computed from
    its state 2n or 2n + 1 ms before that step (the 500 Hz hold adds 0 or 1 ms), so
    realistic.yaml's n = 2 is a 4-5 ms old command; n = 0 is a direct connection."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput

    from drake_polish.sim.contact_realism import connect_torque
    from drake_polish.sim.station import with_overrides

    def ages_ms(cycles):
        s = with_overrides(load_scenario(NOMINAL_SCENARIO), controller={"command_delay_cycles": cycles})
        dt = s.plant_config.time_step
        b = DiagramBuilder()
        plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=dt), b)
        body = plant.AddRigidBody("slider", SpatialInertia.SolidSphereWithMass(1.0, 0.01))
        plant.AddJointActuator(
            "slider", plant.AddJoint(PrismaticJoint("slider", plant.world_frame(), body.body_frame(), [1, 0, 0]))
        )
        plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
        plant.Finalize()
        controller = b.AddSystem(_StateReadingController(1.0 / s.controller.rate_hz))
        b.Connect(plant.get_state_output_port(), controller.get_input_port())
        delay = connect_torque(b, s, controller.get_output_port(), plant.get_actuation_input_port())
        assert (delay is None) == (cycles == 0)
        log = LogVectorOutput(plant.get_state_output_port(), b, dt)
        sim = Simulator(b.Build())
        plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), [0.0, 1.0])
        sim.AdvanceTo(0.04)
        data = log.FindLog(sim.get_context())
        q, v = data.data()
        applied = np.diff(v) / dt  # the force over the step from each logged instant (1 kg)
        ages = []
        for i in range(15, 35):  # past the start, where the delay line still holds zeros
            j = int(np.argmin(np.abs(q - applied[i])))
            assert abs(q[j] - applied[i]) < 1e-12  # read from the state at a logged instant
            ages.append(round((i - j) * dt * 1e3, 6))
        return ages

    for n in (0, 1, 2, 3):
        ages = ages_ms(n)
        assert set(ages) == {2.0 * n, 2.0 * n + 1.0}, (n, ages)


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
    filtered = ft_a.reading_at_tcp(ctx_a, ft_a.signal(ctx_a) + np.asarray(s.sensor.bias))[:6]
    assert np.max(np.abs(filtered - ft_a.true_wrench(ctx_a))) > 0.1  # the filter matters here (runout ripple)
    ft = h.physics.ft_sensor
    F0 = ft.GetOutputPort("F_Tc_B").Eval(ft.GetMyContextFromRoot(sim.get_context()))
    np.testing.assert_allclose(F0, filtered, atol=1e-9)


def test_hand_over_keeps_the_spindle_turning():
    """The runout's set point [q_d; v_d] at the skill's t = 0 is the approach's at its end (the
    spindle's angle carried), and the next step's is the rotation on from there."""
    s, approach, h, sim = _realistic_loop_in_contact()
    src_a = approach.handles.physics.station.mount_set_point
    src = h.station.mount_set_point
    end = src_a.get_output_port(0).Eval(src_a.GetMyContextFromRoot(approach.context))
    ctx = sim.get_mutable_context()
    start = src.get_output_port(0).Eval(src.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(start, end, rtol=0, atol=1e-15)
    e, w = s.runout.eccentricity, 2 * np.pi * s.wheel.spindle_rpm / 60
    theta = np.arctan2(-end[2] / (e * w), end[0] / e)  # the spindle's angle at the hand-over
    assert abs(np.hypot(end[0] / e, end[2] / (e * w)) - 1) < 1e-12
    dt = s.plant_config.time_step
    sim.Initialize()
    sim.AdvanceTo(dt)
    nxt = src.get_output_port(0).Eval(src.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(nxt[[0, 2]], [e * np.cos(theta + w * dt), -e * w * np.sin(theta + w * dt)], atol=1e-15)


def _butterworth_response(order, cutoff_hz, dt, f):
    """|H(e^{j 2 pi f dt})| of butterworth()'s state space."""
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    z = np.exp(2j * np.pi * f * dt)
    return abs((C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0])


def _analytic_butterworth(order, cutoff_hz, dt, f):
    """The bilinear-transform Butterworth's magnitude with its cut-off pre-warped, in closed
    form: 1 / sqrt(1 + (tan(pi f dt) / tan(pi f_c dt))^(2 n))."""
    return 1.0 / np.sqrt(1.0 + (np.tan(np.pi * f * dt) / np.tan(np.pi * cutoff_hz * dt)) ** (2 * order))


def test_butterworth_magnitude_against_its_closed_form():
    """The filter's gain at its cut-off (1/sqrt 2), at the runout's 33.3 Hz and near Nyquist,
    against the analytic Butterworth magnitude (an independent formula, not the pole
    construction)."""
    for order, fc, dt in ((2, 18.0, 1e-3), (2, 18.0, 2e-3), (4, 15.0, 5e-4)):
        assert _butterworth_response(order, fc, dt, fc) == pytest.approx(1 / np.sqrt(2), abs=1e-9)
        for f in (1.0, 100.0 / 3.0, 0.4 / dt):
            assert _butterworth_response(order, fc, dt, f) == pytest.approx(
                _analytic_butterworth(order, fc, dt, f), rel=1e-9
            )


def test_the_sensor_filters_everything_it_reads():
    """In the loop, the sampled signal is the configured Butterworth of the wrench the weld
    carries (contact, friction and the tool's inertia alike): at the runout's frequency its
    ripple is the unfiltered one's times the analytic Butterworth gain (~0.29 at 33.3 Hz)."""
    s, _, h, sim = _realistic_loop_in_contact()
    ft = h.physics.ft_sensor
    raw, signal = [], []
    dt = s.plant_config.time_step
    for k in range(1, 901):
        sim.AdvanceTo(k * dt)
        c = ft.GetMyContextFromRoot(sim.get_context())
        raw.append(raw_reading(ft._reaction(c))[2])
        signal.append(ft.signal(c)[2])
    n = int(round(0.6 / dt))  # 20 spindle turns
    f_spindle = s.wheel.spindle_rpm / 60.0
    bin_ = int(round(f_spindle * n * dt))
    amp = [abs(np.fft.rfft(np.asarray(x[-n:]) - np.mean(x[-n:]))[bin_]) for x in (raw, signal)]
    assert amp[0] * 2 / n > 1.0  # the runout's ripple along the tool axis, N
    gain = _analytic_butterworth(s.sensor.filter_order, s.sensor.filter_cutoff_hz, dt, f_spindle)
    assert amp[1] / amp[0] == pytest.approx(gain, rel=0.03)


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
    reading = ft.reading_at_tcp(ft.GetMyContextFromRoot(ctx), raw_reading(SpatialForce(F0[:3], F0[3:])))
    np.testing.assert_allclose(reading, np.zeros(12), atol=1e-6)
    weld = ph.sensor_filter.reaction
    rc = weld.GetMyMutableContextFromRoot(ctx)
    reactions = st.plant.get_reaction_forces_output_port().Eval(pc)
    weld.get_input_port().FixValue(rc, reactions)
    np.testing.assert_allclose(
        weld.get_output_port().Eval(rc), reactions[ft._joint_index].get_coeffs() - F0, atol=1e-12
    )
