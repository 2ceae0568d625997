"""The simulated demonstrator: path, desired force, force tracking in nominal and perturbed
scenarios (short passes; the 25 s numbers are in the README / analysis)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_polish.scenario import NOMINAL_SCENARIO, DemonstratorConfig, load_scenario
from drake_polish.sim.demonstrator import PolishingPath, desired_force_profile, fit_skill, run_demonstration, to_record

pytestmark = pytest.mark.slow  # demonstrator passes of a few seconds each

DURATION = 3.0


def test_path_is_rest_to_rest_and_in_the_plate_plane():
    X_BS = RigidTransform(RollPitchYaw(0.01, -0.02, 0.3), [0.55, 0.0, 0.1])
    cfg = DemonstratorConfig()
    path = PolishingPath(cfg, X_BS)
    t = np.linspace(0.0, cfg.duration, 5001)
    p, v, a = path.sample(t)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-12)
    # Derivatives are consistent with the positions.
    dt = t[1] - t[0]
    assert np.abs(np.gradient(p, dt, axis=0) - v)[1:-1].max() < 1e-5
    # In the plane -initial_depth below the surface; ends at start/end.
    n = X_BS.rotation().col(2)
    np.testing.assert_allclose((p - X_BS.translation()) @ n, -cfg.initial_depth, atol=1e-12)
    p_S = (p - X_BS.translation()) @ X_BS.rotation().matrix()
    np.testing.assert_allclose(p_S[0, :2], cfg.start, atol=1e-12)
    np.testing.assert_allclose(p_S[-1, :2], cfg.end, atol=1e-12)
    # Strokes across the start->end line.
    assert np.abs(p_S[:, 1]).max() == pytest.approx(cfg.stroke_amplitude, rel=0.02)


def test_demonstrate_skill_refuses_another_sample_rate_before_simulating(tmp_path):
    """The library's demonstrate_skill checks sensor.rate_hz (the dataset format's 50 Hz) first."""
    from drake_polish.errors import InputError
    from drake_polish.sim.demonstrator import demonstrate_skill

    scenario = load_scenario(NOMINAL_SCENARIO, "sensor: {rate_hz: 100}")
    with pytest.raises(InputError, match=r"^scenario: sensor\.rate_hz: must be 50 Hz"):
        demonstrate_skill(scenario, tmp_path / "skill")
    assert not (tmp_path / "skill").exists()


def test_desired_force_stays_within_20_to_25_N():
    F = desired_force_profile(DemonstratorConfig())(np.linspace(0, 25, 2501))
    assert F.min() >= 20.0 and F.max() <= 25.0
    assert F.max() - F.min() > 3.0  # it does fluctuate


@pytest.fixture(scope="module")
def nominal():
    scenario = load_scenario(NOMINAL_SCENARIO)
    return scenario, run_demonstration(scenario, duration=DURATION, progress=False)


def test_record_at_the_sensor_rate(nominal):
    scenario, demo = nominal
    n = int(round(DURATION * scenario.sensor.rate_hz)) + 1
    assert demo.t.shape == (n,) and demo.p.shape == (n, 3) and demo.q.shape == (n, 4)
    assert demo.wrench.shape == (n, 6)
    np.testing.assert_allclose(np.diff(demo.t), 1.0 / scenario.sensor.rate_hz, atol=1e-9)
    assert demo.t[0] == 0.0
    np.testing.assert_allclose(np.linalg.norm(demo.q, axis=1), 1.0, atol=1e-9)
    assert np.all(np.isfinite(demo.wrench))
    rec = to_record(demo, scenario)  # the dataset format accepts it
    from drake_polish.data.datasets import validate_demonstration

    validate_demonstration(rec)


def test_tracks_the_desired_force_in_contact_from_the_first_sample(nominal):
    _, demo = nominal
    F_n = demo.F_n
    assert F_n[0] > 15.0  # already pressing when the record starts
    assert demo.metrics["force_rmse_n"] < 0.5
    assert demo.metrics["contact_lost_s"] == 0.0
    # Pressing is along the nominal plate's normal, base z (so F_n is the sensor's own fz),
    # and the measured fz follows the demonstrator's desired force sample by sample.
    np.testing.assert_allclose(demo.n_B, [0.0, 0.0, 1.0], atol=1e-12)
    assert np.abs(demo.wrench[:, 2] - demo.F_desired).max() < 0.5
    # Friction ~ mu F_n in the tangent plane.
    mu = 0.5
    f_t = np.linalg.norm(demo.wrench[:, :2], axis=1)
    assert np.median(f_t / F_n) == pytest.approx(mu, rel=0.1)


def test_the_recorded_pass_starts_at_rest(nominal):
    # The target coupling (CartesianDmp.target_coupling) assumes a rest start; a tcp still
    # creeping at t = 0 turns into a spike of tau^2 a at the first sample.
    _, demo = nominal
    first_step = np.linalg.norm(demo.p[1] - demo.p[0])
    assert first_step < 5e-6  # m per 20 ms; the path's own ramp moves ~1 um


def test_orientation_held_constant(nominal):
    from drake_polish.dmp import quaternion as quat

    _, demo = nominal
    assert np.degrees(quat.angle_between(demo.q, demo.q[0]).max()) < 0.5


def test_the_skill_fitted_to_it_reproduces_it(nominal):
    scenario, demo = nominal
    dmp, expected = fit_skill(demo, scenario)
    _, p, _ = dmp.rollout(dt=0.02, duration=DURATION)
    assert np.sqrt(np.mean(np.sum((p - demo.p) ** 2, axis=1))) < 1e-4
    s = np.exp(-dmp.alpha_s * demo.t / dmp.tau)
    assert np.sqrt(np.mean((expected(s)[:, 2] - demo.wrench[:, 2]) ** 2)) < 0.2


def test_perturbed_plate_the_demonstrator_follows_it(nominal):
    scenario, demo = nominal
    raised = load_scenario(data="perturbation: {normal_offset: 0.001}", defaults=scenario)
    demo_r = run_demonstration(raised, duration=DURATION, start=[-0.05, 0.02], end=[0.05, 0.02], progress=False)
    assert demo_r.metrics["force_rmse_n"] < 0.5
    assert demo_r.path_start == [-0.05, 0.02] and demo_r.path_end == [0.05, 0.02]
    # 1 mm higher, at the same force: the tcp is ~1 mm higher than in the nominal pass.
    dz = np.median(demo_r.p[:, 2]) - np.median(demo.p[:, 2])
    assert dz == pytest.approx(0.001, abs=1e-4)
    p_S = demo_r.p[:, :2] - np.array([0.55, 0.0])
    assert np.abs(p_S[0] - [-0.05, 0.02]).max() < 0.006  # friction pulls it a few mm aside
