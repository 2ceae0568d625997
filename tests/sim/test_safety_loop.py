"""Safety in the closed polishing loop: injected sensor faults, a plate raised far beyond the
training range, the watchdog's events in the run's metrics.

Short runs (1-2 simulated s) of the nominal-scenario drawing skill. A linear feedback model
C = K dF stands in for a learned one where the loop must react to the sensor: K_zz > 0 moves
the path away from the plate when pressing too hard (a sensible model), K_zz < 0 pushes harder
(a model extrapolating the wrong way outside its training range).
"""

import numpy as np
import pytest
import torch
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from drake_polish.data.datasets import PerturbationRanges
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.scenario import NOMINAL_SCENARIO, SENSOR_FAULT_KINDS, load_scenario
from drake_polish.sim import closed_loop as dg
from drake_polish.sim.station import tcp_ik

pytestmark = pytest.mark.slow  # closed-loop passes with the watchdog

LIMIT = 60.0  # SafetyConfig.max_normal_force's default
# One fault per run, inside a 1 s run; (scenario entry, samples it acts on, samples held).
FAULTS = {
    "dropout": ("{kind: dropout, start: 0.3, duration: 0.2}", 10, 10),
    "spike": ("{kind: spike, start: 0.3, duration: 0.4, magnitude: [0, 0, 100, 0, 0, 0], interval: 0.1}", 4, 4),
    "bias_drift": ("{kind: bias_drift, start: 0.2, duration: 0.6, magnitude: [0, 0, 5, 0, 0, 0]}", 30, 0),
    "noise": ("{kind: noise, start: 0.2, duration: 0.6, magnitude: [2, 2, 2, 0.02, 0.02, 0.02]}", 30, 0),
    "frozen": ("{kind: frozen, start: 0.3, duration: 0.3}", 15, 15),
}


@pytest.fixture(scope="module")
def nominal():
    return load_scenario(NOMINAL_SCENARIO)


@pytest.fixture(scope="module")
def skill(nominal):
    return dg.drawing_skill(nominal)


def linear_model(skill, k_zz: float):
    model = build_model(FeedbackConfig(arch="linear", n_basis=skill.dmp.n_basis, alpha_s=skill.dmp.alpha_s))
    with torch.no_grad():
        model.K.zero_()
        model.K[2, 2] = k_zz
    return numpy_from_torch(model)


def run(scenario, skill, model, T, lift=0.0):
    """The loop for T s from the skill's start pose, or from `lift` m above it along the
    normal; returns (log, metrics) as simulate_polishing does, with the safety metrics."""
    diagram, h = dg.build_polishing_diagram(scenario, skill, model)
    st = h.station
    q0 = h.q_start
    if lift:
        X0 = h.X_BT_start
        q0 = tcp_ik(st, RigidTransform(X0.rotation(), X0.translation() + lift * h.n_B), h.q_start)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    st.plant.SetPositions(st.plant.GetMyMutableContextFromRoot(ctx), st.arm, q0)
    sim.Initialize()
    sim.AdvanceTo(T + 1.5 / scenario.sensor.rate_hz)
    log = dg.collect_log(h, ctx, T)
    m = dg.polishing_metrics(log)
    m.update(dg.safety_metrics(h, ctx, log))
    return log, m


def true_force(log):
    """The noiseless normal force after t = 0 (the direct sensor reads the tool's weight at
    t = 0, before the plant's first step fills the reaction forces)."""
    return log["F_n_true"][log["t"] > 1e-9]


@pytest.mark.parametrize("kind", list(FAULTS))
def test_each_sensor_fault_the_loop_runs_on(kind, nominal, skill):
    entry, acted, held = FAULTS[kind]
    scenario = load_scenario(data=f"sensor: {{faults: [{entry}]}}", defaults=nominal)
    log, m = run(scenario, skill, linear_model(skill, 0.2), T=1.0)
    assert log["t"][-1] == pytest.approx(1.0)  # the run completed
    assert np.all(np.isfinite(log["coupling"])) and np.all(np.isfinite(log["wrench"]))
    assert true_force(log).max() < LIMIT
    assert not m["watchdog_tripped"]  # short faults: the pass goes on
    faults = m["sensor_faults"]
    assert faults[kind]["samples"] == acted
    assert all(faults[k]["samples"] == 0 for k in SENSOR_FAULT_KINDS if k != kind)
    assert m["sensor_invalid_samples"] == held
    start = float(entry.split("start: ")[1].split(",")[0].rstrip("}"))
    assert faults[kind]["first_s"] == pytest.approx(start)
    if kind == "spike":  # 100 N spikes are held out of the loop: the sensor's output never shows them
        assert log["F_n"].max() < 30.0


def test_a_frozen_sensor_stops_the_pass(nominal, skill):
    scenario = load_scenario(data="sensor: {faults: [{kind: frozen, start: 0.3, duration: 1.2}]}", defaults=nominal)
    log, m = run(scenario, skill, linear_model(skill, 0.2), T=1.5)
    assert m["watchdog_tripped"] and m["watchdog_cause"] == "sensor_invalid"
    # Held from 0.3 s (the last valid sample at 0.28 s covers up to 0.3 s): more than
    # max_sensor_invalid_s = 0.5 s without a valid sample at the sample of 0.80 s, which the
    # watchdog reads in its own tick.
    assert m["watchdog_trip_time_s"] == pytest.approx(0.80)
    F = true_force(log)
    assert F.max() < LIMIT
    t = log["t"][log["t"] > 1e-9]
    assert np.all(F[t > m["watchdog_trip_time_s"] + 0.3] < 1.0)  # retracted off the plate


@pytest.fixture(scope="module")
def raised(nominal):
    """The plate raised 3x the largest offset the models are trained on (6 mm)."""
    offset = 3.0 * max(abs(v) for v in PerturbationRanges().normal_offset)
    return offset, load_scenario(data=f"perturbation: {{normal_offset: {offset}}}", defaults=nominal)


def _approach_lift(scenario, offset):
    # The cell approaches its start pose from above: started at the start pose, a wheel on a
    # plate raised 6 mm begins 7 mm deep in it and reads 72 N at the first sample, before
    # any controller or watchdog can act. Start 0.5 mm clear of the raised plate instead.
    return offset + scenario.demonstrator.initial_depth + 0.0005


def test_raised_plate_nominal_skill_presses_harder_but_under_the_limit(raised, skill):
    offset, scenario = raised
    log, m = run(scenario, skill, None, T=2.0, lift=_approach_lift(scenario, offset))
    F = true_force(log)
    assert 30.0 < F[log["t"][1:] > 1.0].mean() < LIMIT  # ~40 N instead of ~22 N
    assert F.max() < LIMIT
    assert not m["watchdog_tripped"]


def test_raised_plate_a_model_pushing_the_wrong_way_is_stopped(raised, skill):
    offset, scenario = raised
    lift = _approach_lift(scenario, offset)
    model = linear_model(skill, -2.0)
    log, m = run(scenario, skill, model, T=2.0, lift=lift)
    assert m["watchdog_tripped"] and m["watchdog_cause"] == "max_normal_force"
    assert 0.2 < m["watchdog_trip_time_s"] < 2.0
    assert true_force(log).max() <= LIMIT
    assert m["max_joint_torque_ratio"] <= 1.0 and m["max_joint_speed_ratio"] < 1.0
    # The coupling bounds acted too (the model asks for |C| > max_coupling_norm), and stay met.
    assert m["coupling_size_limited_updates"] > 0 and m["coupling_fault_updates"] == 0
    assert np.linalg.norm(log["coupling"], axis=1).max() <= scenario.safety.max_coupling_norm * (1 + 1e-9)
    # Without the watchdog the same model drives the force far past the limit.
    unsafe = load_scenario(data="safety: {enabled: false}", defaults=scenario)
    log_u, m_u = run(unsafe, skill, model, T=2.0, lift=lift)
    assert true_force(log_u).max() > 1.5 * LIMIT
    assert "watchdog_tripped" not in m_u and "coupling_size_limited_updates" in m_u
    assert np.linalg.norm(log_u["coupling"], axis=1).max() > scenario.safety.max_coupling_norm  # unbounded
