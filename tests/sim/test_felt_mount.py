"""The felt mount (sim/felt_mount.py): its stages' numbers by the statics and dynamics of a
step indentation, SAP's near-rigid clamp and the reflected inertia against it, the press on
the station, the runout's ripple and its alias, and the spindle's angle through the hand-over."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import SCENARIOS_DIR, load_scenario
from drake_polish.sim.felt_mount import NEAR_RIGID_MARGIN, mount_parameters, near_rigid_mass

REALISTIC = SCENARIOS_DIR / "realistic.yaml"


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


# -- on the station: the step, the runout, the hand-over ----------------------------------------


def test_step_indentation_follows_the_configured_stages():
    """press --hold on the felt alone: F(0+) ~ modulus_ratio x 21.86 N and the relaxation
    follows the 1-D integration of the configured stages (experiments/contact_realism.py)."""
    import importlib.util
    from pathlib import Path

    from drake_polish.sim.press import CALIBRATED_DEPTH, press_trace
    from drake_polish.sim.station import with_overrides

    spec = importlib.util.spec_from_file_location(
        "contact_realism_experiment", Path(__file__).parents[2] / "experiments" / "contact_realism.py"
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


def test_hand_over_keeps_the_spindle_turning():
    """The runout's set point [q_d; v_d] at the skill's t = 0 is the approach's at its end (the
    spindle's angle carried), and the next step's is the rotation on from there."""
    from drake_polish.sim.closed_loop import drawing_skill, start_pass

    s = load_scenario(REALISTIC)
    sim, h, approach = start_pass(s, drawing_skill(s))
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
