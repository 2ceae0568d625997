"""The approach before the skill: ApproachCore's profile and touch-down, the scenario checks,
and the closed loop after it (nominal plate as before; a plate raised 3x beyond training)."""

import numpy as np
import pytest

from drake_polish.errors import InputError
from drake_polish.scenario import NOMINAL_SCENARIO, ApproachConfig, load_scenario
from drake_polish.sim.systems.approach import SETTLE, ApproachCore, smoothstep

pytestmark = pytest.mark.slow  # approaches and passes in closed loop

# -- ApproachCore (pure numpy) ----------------------------------------------------------------
F_START, K_N = 23.0, 3000.0


def core(**kw):
    return ApproachCore(ApproachConfig(**kw), F_START, K_N)


def test_descent_ramps_the_feedforward_in_with_the_height():
    c = core(clearance=0.01, speed=0.005)
    x = c.initial_state()
    h, dh, ddh, lam = c.profile(x, 0.0)
    assert (h, lam) == (0.01, 0.0) and dh == -0.005 and ddh == 0.0
    h, dh, _, lam = c.profile(x, 1.0)
    assert h == pytest.approx(0.005) and lam == pytest.approx(0.5) and dh == -0.005
    # Past the start pose the command stays there, at rest, with the full feed-forward.
    h, dh, _, lam = c.profile(x, 3.0)
    assert (h, dh, lam) == (0.0, 0.0, 1.0)


def test_reaching_the_start_pose_settles_without_touch_down():
    c = core(clearance=0.01, speed=0.005, settle_time=0.5)
    x = c.initial_state()
    for t in np.arange(0.0, 2.0, 0.002):
        x = c.update(x, t, 10.0)  # below the threshold 1.15 x 23 N
    assert x[0] == 0  # still descending at t < 2 s (h > 0 until 2.0)
    x = c.update(x, 2.0, 10.0)
    assert x[0] == SETTLE and not c.metrics(x)["approach_touch_down"]
    assert c.profile(x, 2.2)[0] == 0.0 and c.profile(x, 2.2)[3] == 1.0  # nothing left to lift
    assert not c.done(x, 2.49) and c.done(x, 2.5)


def test_touch_down_holds_then_lifts_by_the_rest_of_the_feedforward():
    c = core(clearance=0.01, speed=0.005, settle_time=0.4, touch_down_force_ratio=1.0)
    assert c.threshold == F_START
    x = c.initial_state()
    x = c.update(x, 0.5, 5.0)
    x = c.update(x, 1.0, F_START)  # touch-down at h = 5 mm, lam = 0.5
    m = c.metrics(x)
    assert m["approach_touch_down"] and m["approach_touch_down_s"] == 1.0
    h, dh, _, lam = c.profile(x, 1.0)
    assert h == pytest.approx(0.005) and lam == pytest.approx(0.5) and dh == 0.0
    # The ramp (first half of the settle) lifts by (1 - lam) F / K while lam -> 1, a smoothstep:
    # lam F - K h stays the touch-down value, the press the controller commands is unchanged.
    for t in (1.05, 1.1, 1.15):
        h, _, _, lam = c.profile(x, t)
        assert lam * F_START - K_N * h == pytest.approx(0.5 * F_START - K_N * 0.005)
    h, dh, ddh, lam = c.profile(x, 1.3)
    assert h == pytest.approx(0.005 + 0.5 * F_START / K_N) and lam == 1.0 and dh == 0.0 and ddh == 0.0
    assert c.done(x, 1.4) and not c.done(x, 1.39)
    # Later samples only update the force statistics.
    x2 = c.update(x, 1.2, 50.0)
    assert x2[0] == SETTLE and c.metrics(x2)["approach_max_normal_force_n"] == 50.0


def test_a_harder_touch_down_lifts_the_press_back_to_the_start_force():
    c = core(clearance=0.01, speed=0.005, settle_time=0.4)  # threshold 1.15 x 23 N
    x = c.update(c.initial_state(), 1.0, 30.0)  # touch-down at 30 N, h = 5 mm, lam = 0.5
    assert c.metrics(x)["approach_touch_down_force_n"] == 30.0
    h0, _, _, lam0 = c.profile(x, 1.0)
    h1, _, _, lam1 = c.profile(x, 1.2)
    # The commanded press lam F - K h drops by F_td - F_start: the skill starts at F_start.
    assert (lam1 * F_START - K_N * h1) - (lam0 * F_START - K_N * h0) == pytest.approx(-(30.0 - F_START))
    assert h1 - h0 == pytest.approx((30.0 - F_START + 0.5 * F_START) / K_N)


def test_without_feedforward_only_the_spring_presses():
    c = ApproachCore(ApproachConfig(), F_START, K_N, feedforward=False)
    assert c.profile(c.initial_state(), 1.0)[3] == 0.0
    x = c.update(c.initial_state(), 0.5, 30.0)
    h0, _, _, lam = c.profile(x, 0.5)
    assert lam == 0.0 and c.profile(x, 1.0)[0] - h0 == pytest.approx((30.0 - F_START) / K_N)


def test_smoothstep_is_at_rest_at_both_ends():
    assert smoothstep(0.0) == (0.0, 0.0, 0.0) and smoothstep(1.0) == (1.0, 0.0, 0.0)
    assert smoothstep(0.5)[0] == pytest.approx(0.5) and smoothstep(0.5)[1] == pytest.approx(1.5)


def test_approach_command_system_ports_and_touch_down():
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    from drake_polish.sim.systems.approach import ApproachCommand

    c = core(clearance=0.01, speed=0.005, settle_time=0.2)
    F_start = np.array([0.0, 0.0, F_START, 0.1, 0.0, 0.0])
    X0 = RigidTransform([0.5, 0.0, 0.1])
    n = np.array([0.0, 0.0, 1.0])
    sys_ = ApproachCommand(c, X0, n, F_start, period=0.002)
    names = [sys_.get_output_port(i).get_name() for i in range(sys_.num_output_ports())]
    assert names == ["X_BT_desired", "V_BT_desired", "A_BT_desired", "F_Tc_B_feedforward", "status"]
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("F_Tc_B").FixValue(ctx, np.zeros(6))
    sim = Simulator(sys_, ctx)
    sim.AdvanceTo(1.0)
    X = sys_.GetOutputPort("X_BT_desired").Eval(ctx)
    np.testing.assert_allclose(X.translation(), [0.5, 0.0, 0.105], atol=1e-12)  # 10 mm - 5 mm/s x 1 s
    np.testing.assert_allclose(sys_.GetOutputPort("V_BT_desired").Eval(ctx), [0, 0, 0, 0, 0, -0.005])
    np.testing.assert_allclose(sys_.GetOutputPort("F_Tc_B_feedforward").Eval(ctx), 0.5 * F_start)
    # A press past the threshold (1.15 x 23 N) stops the descent within one update.
    sys_.GetInputPort("F_Tc_B").FixValue(ctx, np.array([0.0, 0.0, 27.0, 0, 0, 0]))
    sim.AdvanceTo(1.01)
    status = sys_.GetOutputPort("status").Eval(ctx)
    assert status[2] == SETTLE and status[3] == 1.0
    assert c.metrics(sys_.state(ctx))["approach_touch_down_s"] == pytest.approx(1.0)
    sim.AdvanceTo(1.3)  # settled: on the touch-down height plus the lift, full feed-forward, at rest
    x = sys_.state(ctx)
    assert c.done(x, 1.3)
    np.testing.assert_allclose(
        sys_.GetOutputPort("X_BT_desired").Eval(ctx).translation()[2], 0.1 + 0.005 + c.settle_lift(x), atol=1e-12
    )
    np.testing.assert_allclose(sys_.GetOutputPort("F_Tc_B_feedforward").Eval(ctx), F_start)
    np.testing.assert_allclose(sys_.GetOutputPort("V_BT_desired").Eval(ctx), np.zeros(6))


def test_watchdog_state_moves_onto_another_clock():
    from drake_polish.scenario import SafetyConfig
    from drake_polish.sim.systems.watchdog import WatchdogCore

    w = WatchdogCore(SafetyConfig(), 0.02)
    x = w.initial_state()
    x = w.update(x, 0.5, 30.0, True, 1.0)
    x = w.update(x, 0.52, 70.0, True, 1.0)
    y = WatchdogCore.shift_time(x, -1.0)
    m = WatchdogCore.metrics(y)
    assert WatchdogCore.tripped(y) and m["watchdog_trip_time_s"] == pytest.approx(-0.48)
    assert m["watchdog_first_contact_s"] == pytest.approx(-0.5) and m["watchdog_contact_losses"] == 0


@pytest.mark.parametrize(
    "text, key",
    [
        ("approach: {speed: 0.0}", "approach.speed"),
        ("approach: {clearance: -0.001}", "approach.clearance"),
        ("approach: {clearance: 1.0, speed: 0.001}", "approach.clearance"),
        ("approach: {settle_time: .nan}", "approach.settle_time"),
        ("approach: {touch_down_force_ratio: 0.0}", "approach.touch_down_force_ratio"),
        ("approach: {touch_down_min_force: 70.0}", "approach.touch_down_min_force"),
    ],
)
def test_bad_approach_values_name_their_key(text, key):
    with pytest.raises(InputError) as err:
        load_scenario(NOMINAL_SCENARIO, data=text)
    assert key in str(err.value)


# -- the closed loop after the approach --------------------------------------------------------
DURATION = 1.5


@pytest.fixture(scope="module")
def setup():
    from drake_polish.dmp import Skill
    from drake_polish.sim.demonstrator import fit_skill, run_demonstration

    scenario = load_scenario(NOMINAL_SCENARIO)
    demo = run_demonstration(scenario, duration=2.0, progress=False)
    dmp, expected = fit_skill(demo, scenario)
    return scenario, Skill(dmp=dmp, expected_force=expected)


def run(scenario, skill, data=None, force_pi=False, duration=DURATION):
    from drake_polish.sim.closed_loop import simulate_force_pi, simulate_polishing

    s = load_scenario(data=data, defaults=scenario) if data else scenario
    if force_pi:
        return simulate_force_pi(s, skill, duration=duration, progress=False)
    return simulate_polishing(s, skill, duration=duration, progress=False)


def test_nominal_plate_the_approach_reaches_the_start_pose_and_tracks_as_before(setup):
    from drake_polish.sim.closed_loop import LOG_KEYS

    scenario, skill = setup
    log, m = run(scenario, skill)
    log0, m0 = run(scenario, skill, "approach: {enabled: false}")
    assert m["approach_enabled"] and not m0["approach_enabled"]
    assert not m["approach_touch_down"] and abs(m["approach_end_offset_m"]) < 1e-6
    # descent 10 mm at 5 mm/s, settle 0.5 s, on the 50 Hz grid
    assert m["approach_descent_s"] == pytest.approx(2.0, abs=0.003) and m["approach_s"] == pytest.approx(2.5)
    # The skill's log as without the approach: same keys, 50 Hz grid, t[0] = 0 at its start.
    assert set(log) == set(LOG_KEYS) and log["t"][0] == 0.0
    np.testing.assert_allclose(log["t"], log0["t"])
    np.testing.assert_allclose(log["p_desired"], log0["p_desired"], atol=1e-9)
    # Tracking as before (measured: RMSE 0.061 N after the approach, 0.062 N without, 3 s skill).
    assert m["force_rmse_n"] < 0.2
    assert abs(m["force_rmse_n"] - m0["force_rmse_n"]) < 0.05
    valid = log["t"] > 0.1  # the start differs: settled in contact vs. from rest
    assert np.abs(log["F_n"] - log0["F_n"])[valid].max() < 0.5
    assert not m["watchdog_tripped"]


def test_a_plate_raised_3x_beyond_training_touches_down_under_the_limit(setup):
    scenario, skill = setup
    limit = scenario.safety.max_normal_force
    raised = "perturbation: {normal_offset: 0.006}"  # 3x the largest trained (2 mm)
    # Without the approach the start pose is ~4.75 mm inside the plate: the first sample is
    # past the limit before any controller acts, and the watchdog stops the pass at once.
    _, m0 = run(scenario, skill, raised + "\napproach: {enabled: false}", duration=0.2)
    assert m0["true_force_max_n"] > limit and m0["watchdog_tripped"]
    assert m0["watchdog_trip_time_s"] <= 0.06
    log, m = run(scenario, skill, raised)
    assert m["approach_touch_down"] and 0 < m["approach_touch_down_s"] < 2.0
    assert m["approach_end_offset_m"] > 0.003  # started on the raised plate, not inside it
    assert m["approach_max_normal_force_n"] < limit
    assert np.all(log["F_n_true"][log["t"] > 0] < limit) and m["true_force_max_n"] < limit
    # The settle brought the press back to the skill's start force (within the touch-down's
    # dynamic overshoot, ~1 N) before the skill started.
    assert m["approach_end_force_n"] == pytest.approx(log["F_n_expected"][0], abs=2.5)


def test_force_pi_goes_through_the_same_approach(setup):
    scenario, skill = setup
    log, m = run(scenario, skill, "perturbation: {normal_offset: 0.006}", force_pi=True, duration=1.0)
    assert m["approach_touch_down"] and not m["watchdog_tripped"]
    assert m["true_force_max_n"] < 35.0  # the PI holds the expected force on the raised plate
    assert abs(log["F_n"][-1] - log["F_n_expected"][-1]) < 2.0


def test_a_watchdog_trip_during_the_approach_stops_the_pass(setup):
    scenario, skill = setup
    # A limit under the skill's own start force: the descent itself trips.
    log, m = run(scenario, skill, "safety: {max_normal_force: 20.0}", duration=0.5)
    assert m["approach_tripped"] and m["watchdog_tripped"] and m["watchdog_cause"] == "max_normal_force"
    assert m["watchdog_trip_time_s"] < 0  # before the skill's start
    assert m["approach_max_normal_force_n"] < 21.0
    assert np.all(log["F_n_true"][log["t"] > 0] < 5.0)  # retracted: the skill never presses


def test_a_pass_reuses_its_process_s_approach_and_tracks_as_with_a_fresh_one(setup):
    from drake_polish.sim.approach import approach_key, cached_approach, clear_approach_cache
    from drake_polish.sim.closed_loop import simulate_pass

    scenario, skill = setup
    raised = load_scenario(data="perturbation: {normal_offset: 0.004}", defaults=scenario)
    clear_approach_cache()
    first = simulate_pass(raised, skill, duration=0.5, progress=False)
    again = simulate_pass(raised, skill, duration=0.5, progress=False, force_pi=True)
    assert again[2] is first[2]  # the force PI's pass took the same approach
    reused = simulate_pass(raised, skill, duration=0.5, progress=False)
    assert reused[2] is first[2]
    clear_approach_cache()
    fresh = simulate_pass(raised, skill, duration=0.5, progress=False)
    assert fresh[2] is not first[2] and fresh[1]["approach_touch_down"]
    for key in first[0]:
        np.testing.assert_array_equal(reused[0][key], fresh[0][key], err_msg=key)
    timing = {"wall_s", "cpu_s", "real_time_factor", "cpu_real_time_factor"}
    assert {k: v for k, v in reused[1].items() if k not in timing} == {
        k: v for k, v in fresh[1].items() if k not in timing
    }
    # What the approach depends on: the scenario and the skill (not the pass's controller).
    assert approach_key(raised, skill) != approach_key(scenario, skill)
    other = load_scenario(data="random_seed: 7", defaults=raised)
    assert approach_key(other, skill) != approach_key(raised, skill)
    assert cached_approach(raised, skill) is fresh[2]
