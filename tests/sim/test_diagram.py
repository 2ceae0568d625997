"""The closed polishing loop: wiring, nominal replay, a raised plate, the coupling slot."""

import numpy as np
import pytest

from drake_polish.dmp import Skill
from drake_polish.errors import InputError
from drake_polish.feedback.ilc import PhaseProfile, feedforward_share
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import LOG_KEYS, build_polishing_diagram, simulate_polishing
from drake_polish.sim.demonstrator import fit_skill, run_demonstration
from drake_polish.study.ilc import impedance_along

pytestmark = pytest.mark.slow  # closed-loop passes of a few seconds each

DURATION = 3.0


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario(NOMINAL_SCENARIO)
    demo = run_demonstration(scenario, duration=DURATION, progress=False)
    dmp, expected = fit_skill(demo, scenario)
    return scenario, Skill(dmp=dmp, expected_force=expected)


@pytest.fixture(scope="module")
def nominal_run(setup):
    scenario, skill = setup
    return simulate_polishing(scenario, skill, progress=False)


@pytest.fixture(scope="module")
def raised_run(setup):
    scenario, skill = setup
    raised = load_scenario(data="perturbation: {normal_offset: 0.001}", defaults=scenario)
    return simulate_polishing(raised, skill, progress=False)


def test_wiring_and_handles(setup):
    scenario, skill = setup
    diagram, h = build_polishing_diagram(scenario, skill)
    names = {diagram.GetSystems()[i].get_name() for i in range(len(diagram.GetSystems()))}
    for name in (
        "plant",
        "scene_graph",
        "dmp",
        "impedance",
        "ft_sensor",
        "wheel_friction",
        "force_error",
        "zero_coupling",
    ):
        assert name in names
    assert h.coupling.get_name() == "zero_coupling"
    assert set(h.loggers) >= {"wrench", "state", "phase", "F_expected", "dF", "coupling", "desired_pose"}
    # The initial condition is the skill's start pose.
    ctx = diagram.CreateDefaultContext()
    st = h.station
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    st.plant.SetPositions(pc, st.arm, h.q_start)
    X = st.plant.CalcRelativeTransform(pc, st.base_frame, st.tcp_frame)
    np.testing.assert_allclose(X.translation(), skill.dmp.start_p, atol=1e-6)
    assert "impedance" in diagram.GetGraphvizString(max_depth=1)
    # The loop's signal paths, port to port (Diagram.connection_map).
    edges = set()
    for (in_sys, in_port), (out_sys, out_port) in diagram.connection_map().items():
        edges.add(
            f"{out_sys.get_name()}.{out_sys.get_output_port(out_port).get_name()} -> "
            f"{in_sys.get_name()}.{in_sys.get_input_port(in_port).get_name()}"
        )
    arm = st.plant.GetModelInstanceName(st.arm)
    required = {
        "plant.reaction_forces -> ft_sensor.reaction_forces",
        "plant.state -> ft_sensor.state",  # the sensor's poses from the state (its own context)
        "ft_sensor.F_Tc_B -> force_error.F_measured",
        "dmp.phase -> force_error.phase",
        "zero_coupling.y0 -> dmp.coupling",
        f"impedance.tau -> plant.{arm}_actuation",
        f"plant.{arm}_state -> impedance.estimated_state",
        "plant.contact_results -> wheel_friction.contact_results",
    }
    # The skill's commands reach the controller (through the watchdog's gate with safety on).
    commands = {
        "dmp.X_BT_desired": "X_BT_desired",
        "dmp.V_BT_desired": "V_BT_desired",
        "dmp.A_BT_desired": "A_BT_desired",
    }
    if scenario.controller.force_feedforward:
        commands["force_error.F_expected"] = "F_Tc_B_feedforward"
    for source, port in commands.items():
        if not scenario.safety.enabled:
            required.add(f"{source} -> impedance.{port}")
        elif source.startswith("dmp."):  # the DMP's three commands reach the gate as one vector
            required |= {"dmp.motion -> safe_command.desired_motion", "safe_command.command -> impedance.command"}
        else:
            required |= {f"{source} -> safe_command.{port}", "safe_command.command -> impedance.command"}
    assert required <= edges, sorted(required - edges)
    # The wheel's friction acts on the plant (held at its own rate, or directly).
    friction = "wheel_friction.applied_spatial_force"
    assert (
        f"{friction} -> plant.applied_spatial_force" in edges
        or {f"{friction} -> friction_hold.u", "friction_hold.y -> plant.applied_spatial_force"} <= edges
    )


def test_log_has_every_key_at_the_sensor_rate(nominal_run):
    log, metrics = nominal_run
    assert set(log) == set(LOG_KEYS)
    n = int(round(DURATION * 50)) + 1
    for key, value in log.items():
        if key != "n_B":
            assert value.shape[0] == n, key
            assert np.all(np.isfinite(value)), key
    for key in (
        "force_rmse_n",
        "force_rmse_first_half_n",
        "force_max_n",
        "contact_lost_s",
        "real_time_factor",
        "sim_s",
        "wall_s",
    ):
        assert np.isfinite(metrics[key]), key
    assert metrics["sim_s"] == DURATION
    # Sampled signals of one instant: dF = wrench - F_expected row by row (after t = 0).
    np.testing.assert_allclose(log["dF"][1:], (log["wrench"] - log["F_expected"])[1:], atol=1e-9)


def test_nominal_replay_tracks_the_expected_force(nominal_run):
    log, metrics = nominal_run
    assert metrics["force_rmse_n"] < 0.1  # measured 0.030 N (3 s skill): ~3x
    assert metrics["contact_lost_s"] == 0.0
    # The tcp follows the demonstrated path (the skill is the demonstration's measured path).
    assert np.abs(log["p"] - log["p_desired"]).max() < 1e-3


def test_raised_plate_presses_harder(nominal_run, raised_run):
    _, m0 = nominal_run
    _, m1 = raised_run
    assert m1["force_rmse_n"] > 3 * m0["force_rmse_n"]
    assert m1["force_rmse_n"] > 1.5
    assert m1["force_mean_error_n"] > 1.5  # too much force, as a 1 mm higher plate must give


def test_a_linear_feedback_model_in_the_coupling_slot_reduces_the_error(setup, raised_run):
    from drake_polish.feedback.config import FeedbackConfig
    from drake_polish.feedback.inference import NumpyLinear

    scenario, skill = setup
    raised = load_scenario(data="perturbation: {normal_offset: 0.001}", defaults=scenario)
    # C_z = k dF_z lifts the tool when it presses too hard (tau^2-scaled units).
    K = np.zeros((3, 6))
    # Loop gain ~1.4 through alpha beta = 576 and the felt in series with the impedance
    # (~2.7 N/mm): stable also for this short skill (tau = 3 s, a fast transformation system).
    K[2, 2] = 0.3
    model = NumpyLinear(
        FeedbackConfig(arch="linear"), {"K": K, "dF_mean": np.zeros(6), "dF_std": np.ones(6), "C_scale": np.ones(3)}
    )
    log, metrics = simulate_polishing(raised, skill, feedback=model, progress=False)
    assert np.abs(log["coupling"][:, 2]).max() > 0
    assert metrics["force_rmse_second_half_n"] < 0.7 * raised_run[1]["force_rmse_second_half_n"]


def test_a_force_residual_in_the_feed_forward_lowers_the_force_by_its_share(setup, raised_run):
    """ForceResidual between the skill's F_expected and the controller: a constant -1.5 N along
    the normal lowers the normal force by feedforward_share's k_c / (K + k_c) of it."""
    scenario, skill = setup
    raised = load_scenario(data="perturbation: {normal_offset: 0.001}", defaults=scenario)
    n_B = np.asarray(raised_run[0]["n_B"], float)
    residual = PhaseProfile(np.array([0.0, 1.0]), np.tile(-1.5 * n_B, (2, 1)))
    diagram, _ = build_polishing_diagram(raised, skill, residual=residual)
    edges = {
        f"{o.get_name()}.{o.get_output_port(op).get_name()} -> {i.get_name()}.{i.get_input_port(ip).get_name()}"
        for (i, ip), (o, op) in diagram.connection_map().items()
    }
    assert {"force_error.F_expected -> force_residual.F_expected", "dmp.phase -> force_residual.phase"} <= edges
    assert any(e.startswith("force_residual.F_Tc_B_feedforward -> ") for e in edges), sorted(edges)
    _, metrics = simulate_polishing(raised, skill, progress=False, residual=residual)
    drop = raised_run[1]["force_mean_error_n"] - metrics["force_mean_error_n"]
    share = feedforward_share(impedance_along(raised, n_B), 28_000.0)
    assert drop == pytest.approx(1.5 * share, rel=0.15), (drop, 1.5 * share)
    with pytest.raises(InputError, match="force PI"):
        build_polishing_diagram(raised, skill, residual=residual, force_pi=True)
