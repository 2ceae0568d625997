"""drake_polish.dmp: Cartesian DMP fit, rollout, online step, target coupling, expected force, IO."""

import numpy as np
import pytest

from drake_polish.dmp import CartesianDmp, ExpectedForce, load_skill, save_skill
from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.examples import rest_to_rest_demo
from drake_polish.errors import InputError

TAU = 10.0
RATE = 50.0


def make_demo(T=TAU, rate=RATE):
    """A smooth rest-to-rest 3-D path with a rotation of ~74 deg about a changing axis."""
    return rest_to_rest_demo(T, rate)


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope="module")
def demo():
    return make_demo()


@pytest.fixture(scope="module")
def dmp(demo):
    t, p, q = demo
    return CartesianDmp.fit(t, p, q, n_basis=50)


def test_demo_rotates_about_80_degrees(demo):
    _, _, q = demo
    assert 70 < np.rad2deg(quat.angle_between(q[0], q[-1])) < 90


def test_rollout_reproduces_demonstration(demo, dmp):
    t, p, q = demo
    tr, pr, qr = dmp.rollout(dt=0.02)
    np.testing.assert_allclose(tr, t, atol=1e-12)
    assert rms(np.linalg.norm(pr - p, axis=1)) < 1e-4  # 0.1 mm
    assert rms(np.rad2deg(quat.angle_between(qr, q))) < 0.01  # degree


def test_reaches_goal_at_tau_and_stays(demo, dmp):
    t, p, q = demo
    tr, pr, qr = dmp.rollout(dt=0.02, duration=2 * TAU)
    late = tr >= TAU - 1e-9
    assert np.linalg.norm(pr[late] - p[-1], axis=1).max() < 1e-3
    assert np.rad2deg(quat.angle_between(qr[late], q[-1])).max() < 0.1


def test_sign_flipping_quaternions_reproduce_equally(demo, dmp):
    t, p, q = demo
    flipped = q * np.where(np.arange(len(q)) % 2 == 1, -1.0, 1.0)[:, None]
    flipped[::7] *= -1.0
    other = CartesianDmp.fit(t, p, flipped)
    _, p1, q1 = dmp.rollout()
    _, p2, q2 = other.rollout()
    np.testing.assert_allclose(p2, p1, atol=1e-12)
    assert np.rad2deg(quat.angle_between(q2, q1)).max() < 1e-9
    assert rms(np.rad2deg(quat.angle_between(q2, q))) < 0.01


def _known_coupling(t):
    """Smooth coupling (n, 6), m / rad in tau^2-scaled units; a few cm / degrees of effect."""
    x = t / TAU
    return np.stack(
        [
            8 * np.sin(2 * np.pi * 1.5 * x),
            5 * np.cos(2 * np.pi * x) - 5,
            6 * x * (1 - x) * 4,
            1.5 * np.sin(2 * np.pi * x),
            -1.0 * x,
            0.8 * np.cos(3 * np.pi * x),
        ],
        axis=1,
    )


def test_target_coupling_round_trip(dmp):
    t = np.arange(501) * 0.02
    C = _known_coupling(t)
    tr, pr, qr = dmp.rollout(dt=0.02, coupling=C)
    _, p0, _ = dmp.rollout(dt=0.02)
    assert np.abs(pr - p0).max() > 5e-3  # the coupling really moved the path
    C_hat = dmp.target_coupling(tr, pr, qr)
    assert C_hat.shape == (501, 6)
    assert rms(C_hat - C) < 0.01 * rms(C)
    # Position only (the feedback models' C): the same numbers.
    np.testing.assert_allclose(dmp.target_coupling(tr, pr), C_hat[:, :3], atol=1e-9)
    # The exact inverse: every determined row to rounding error.
    assert np.abs(C_hat[:-1] - C[:-1]).max() < 1e-6 * np.abs(C).max()


def test_target_coupling_of_nominal_rollout_is_zero_and_of_demo_small(demo, dmp):
    t, p, q = demo
    tr, pr, qr = dmp.rollout(dt=0.02)
    assert np.abs(dmp.target_coupling(tr, pr, qr)).max() < 1e-6
    # The demonstration itself: only the regression residual of the forcing term remains.
    f_scale = np.abs(dmp.forcing_term(np.linspace(0.37, 1, 50))).max()
    assert rms(dmp.target_coupling(t, p, q)) < 1e-2 * f_scale


def test_target_coupling_with_smoothing_on_noisy_data(dmp):
    t = np.arange(501) * 0.02
    C = _known_coupling(t)
    tr, pr, qr = dmp.rollout(dt=0.02, coupling=C)
    rng = np.random.default_rng(3)
    noisy = pr + rng.normal(0, 2e-6, pr.shape)  # 2 um measurement noise
    raw = dmp.target_coupling(tr, noisy)
    smooth = dmp.target_coupling(tr, noisy, smoothing=0.1)
    assert rms(smooth - C[:, :3]) < 0.5 * rms(raw - C[:, :3])
    assert rms(smooth - C[:, :3]) < 0.1 * rms(C[:, :3])


def test_callable_coupling_and_online_step_match_rollout(dmp):
    t = np.arange(501) * 0.02
    C = _known_coupling(t)
    seen = []

    def coupling(tk, s, state):
        seen.append((tk, s, state.u))
        return C[int(round(tk / 0.02))]

    ref = dmp.rollout(dt=0.02, coupling=C)
    got = dmp.rollout(dt=0.02, coupling=coupling)
    np.testing.assert_allclose(got.p, ref.p, atol=1e-14)
    tk, s, u = seen[100]
    assert s == pytest.approx(np.exp(-dmp.alpha_s * tk / dmp.tau)) and u == pytest.approx(dmp.alpha_s * s)

    state = dmp.reset()
    assert state.s == 1.0 and state.t == 0.0
    np.testing.assert_allclose(state.p, ref.p[0])
    for k in range(1, 501):
        state = dmp.step(0.02, C[k - 1])
    np.testing.assert_allclose(state.p, ref.p[-1], atol=1e-12)
    assert quat.angle_between(state.q, ref.q[-1]) < 1e-12


def test_constant_coupling_shift_matches_step_response(dmp):
    """Linear system: rollout(C) - rollout(0) is the critically damped step response."""
    C = np.array([5.0, -3.0, 2.0, 0.5, 0.0, -0.4])
    tr = dmp.rollout_trajectory(dt=0.02, coupling=np.tile(C, (501, 1)))
    t0 = dmp.rollout_trajectory(dt=0.02)
    alpha = np.array([dmp.alpha_p] * 3 + [dmp.alpha_e] * 3)
    ab = alpha * alpha / 4
    w = np.sqrt(ab) / dmp.tau
    expected = C / ab * (1 - (1 + w * tr.t[:, None]) * np.exp(-w * tr.t[:, None]))
    # Central differences: O((w dt)^2) = 2e-3 relative discretisation error; measured 4e-4.
    np.testing.assert_allclose(tr.y - t0.y, expected, atol=1e-3 * np.abs(C / ab).max())


def test_rollout_twist_matches_finite_differences(dmp):
    tr = dmp.rollout_trajectory(dt=0.02)
    p_dot = np.gradient(tr.p, tr.t, axis=0)
    assert np.abs(tr.twist[5:-5, 3:] - p_dot[5:-5]).max() < 1e-3 * np.abs(p_dot).max()
    # Angular velocity from consecutive quaternions: 2 log(q_{k+1} conj(q_{k-1})) / (2 dt).
    dq = quat.product(tr.q[2:], quat.conjugate(tr.q[:-2]))
    w_fd = quat.rotation_vector(dq) / (2 * 0.02)
    assert np.abs(tr.twist[1:-1, :3] - w_fd)[5:-5].max() < 1e-3 * np.abs(w_fd).max()


def test_temporal_scaling_and_new_goal(demo, dmp):
    t, p, q = demo
    slow = dmp.rollout(dt=0.02, tau=2 * TAU)
    # The same path in twice the time (a different discretisation of the same ODE).
    assert np.linalg.norm(slow.p[::2] - p, axis=1).max() < 2e-4
    g_p = p[-1] + np.array([0.05, -0.02, 0.03])
    g_q = quat.product(quat.from_rotation_vector([0.0, 0.2, 0.1]), q[-1])
    moved = dmp.rollout(dt=0.02, duration=2 * TAU, goal_p=g_p, goal_q=g_q, start_p=p[0] + 0.01)
    assert np.linalg.norm(moved.p[-1] - g_p) < 1e-3
    assert np.rad2deg(quat.angle_between(moved.q[-1], g_q)) < 0.1
    np.testing.assert_allclose(moved.p[0], p[0] + 0.01)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda t, p, q: (t[::-1], p, q), ["t", "strictly increasing"]),
        (lambda t, p, q: (t, np.where(np.arange(len(p))[:, None] == 7, np.nan, p), q), ["p", "NaN"]),
        (lambda t, p, q: (t, p[:, :2], q), ["p", "shape"]),
        (lambda t, p, q: (t, p, q[:-1]), ["q", "shape"]),
        (lambda t, p, q: (t, p, q * np.where(np.arange(len(q))[:, None] == 9, 1.01, 1.0)), ["q", "norm", "unit"]),
        (lambda t, p, q: (t.reshape(-1, 1), p, q), ["t", "1-D"]),
    ],
)
def test_bad_demonstration_raises_value_error_naming_problem(demo, change, words):
    t, p, q = change(*demo)
    with pytest.raises(ValueError) as info:
        CartesianDmp.fit(t, p, q)
    for w in words:
        assert w in str(info.value)


def test_bad_runtime_arguments(dmp):
    with pytest.raises(ValueError, match="coupling.*shape"):
        dmp.rollout(coupling=np.zeros((10, 3)))
    with pytest.raises(ValueError, match="dt.*too large"):
        dmp.rollout(dt=1.0)
    with pytest.raises(ValueError, match="tau"):
        dmp.rollout(tau=-1.0)
    with pytest.raises(ValueError, match="coupling"):
        dmp.step(0.02, np.zeros(4))


def test_save_load_round_trip_and_bad_files(tmp_path, dmp):
    path = tmp_path / "dmp.npz"
    dmp.save(path)
    back = CartesianDmp.load(path)
    np.testing.assert_array_equal(back.weights, dmp.weights)
    np.testing.assert_array_equal(back.rollout().p, dmp.rollout().p)

    garbage = tmp_path / "garbage.npz"
    garbage.write_text("not a zip")
    with pytest.raises(InputError, match="garbage.npz.*not a readable"):
        CartesianDmp.load(garbage)
    with pytest.raises(InputError, match="missing.npz.*no such file"):
        CartesianDmp.load(tmp_path / "missing.npz")
    arrays = dict(np.load(path))
    wrong = tmp_path / "wrong_version.npz"
    np.savez(wrong, **{**arrays, "version": np.array(99)})
    with pytest.raises(InputError, match="wrong_version.npz.*version 99"):
        CartesianDmp.load(wrong)
    partial = tmp_path / "partial.npz"
    np.savez(partial, **{k: v for k, v in arrays.items() if k != "weights"})
    with pytest.raises(InputError, match="partial.npz.*weights"):
        CartesianDmp.load(partial)
    other = tmp_path / "other.npz"
    np.savez(other, **{**arrays, "format": np.array("something.else")})
    with pytest.raises(InputError, match="other.npz.*format"):
        CartesianDmp.load(other)


def test_expected_force_and_skill_directory(tmp_path, demo, dmp):
    t, p, q = demo
    x = t / TAU
    wrench = np.stack([2 * np.sin(np.pi * x), 0 * x, 20 + 3 * np.sin(4 * np.pi * x), 0.1 * x, -0.05 * x, 0 * x], axis=1)
    ef = ExpectedForce.for_skill(dmp, t, wrench)
    s = np.exp(-dmp.alpha_s * t / dmp.tau)
    assert rms(ef(s) - wrench) < 0.01 * rms(wrench)
    assert ef(s[100]).shape == (6,)
    # Past tau (s below the last centre) the profile holds its end value instead of dropping to 0.
    np.testing.assert_allclose(ef(np.exp(-dmp.alpha_s * 3.0)), ef(s[-1]), rtol=1e-9)
    save_skill(tmp_path / "skill", dmp, ef, meta={"scenario": "nominal.yaml", "seed": 1})
    assert (tmp_path / "skill" / "skill.npz").is_file() and (tmp_path / "skill" / "skill.json").is_file()
    skill = load_skill(tmp_path / "skill")
    assert skill.meta == {"scenario": "nominal.yaml", "seed": 1}
    np.testing.assert_array_equal(skill.expected_force(s), ef(s))
    np.testing.assert_array_equal(skill.dmp.rollout().p, dmp.rollout().p)
    with pytest.raises(InputError, match="skill.json"):
        load_skill(tmp_path)
    (tmp_path / "skill" / "skill.npz").write_bytes(b"broken")
    with pytest.raises(InputError, match="skill.npz"):
        load_skill(tmp_path / "skill")


def test_round_trip_with_new_start_and_temporal_scaling(demo, dmp):
    t, p, q = demo
    n = 1001
    tt = np.arange(n) * 0.02
    C = _known_coupling(tt / 2)
    start_p = p[0] + np.array([0.01, 0.0, -0.02])
    start_q = quat.product(quat.from_rotation_vector([0.0, 0.1, 0.0]), q[0])
    tr, pr, qr = dmp.rollout(dt=0.02, coupling=C, tau=2 * TAU, start_p=start_p, start_q=start_q)
    C_hat = dmp.target_coupling(tr, pr, qr, tau=2 * TAU)
    assert rms(C_hat - C) < 0.01 * rms(C)


def test_orientation_coupling_sign_convention(dmp):
    """A positive orientation coupling about base z rotates the tool positively about base z,
    as a positive position coupling along z moves it up."""
    n = 501
    C = np.zeros((n, 6))
    C[:, 5] = 2.0
    C[:, 2] = 2.0
    got = dmp.rollout(dt=0.02, coupling=C)
    nominal = dmp.rollout(dt=0.02)
    rot = quat.rotation_vector(quat.product(got.q[-1], quat.conjugate(nominal.q[-1])))
    assert rot[2] > 0.5 * np.abs(rot).max() and rot[2] > 1e-3
    assert got.p[-1, 2] - nominal.p[-1, 2] > 1e-3


def test_smoothing_keeps_cubics_and_averages_noise():
    from drake_polish.dmp.scheme import smooth

    t = np.arange(201) * 0.02
    cubic = np.stack([1 + 2 * t - 3 * t**2 + 0.5 * t**3, -(t**2)], axis=1)
    np.testing.assert_allclose(smooth(t, cubic, 0.1), cubic, atol=1e-12)  # no curvature bias
    noise = np.random.default_rng(1).normal(0, 1e-3, (201, 2))
    assert rms(smooth(t, cubic + noise, 0.1) - cubic) < 0.6 * rms(noise)
    assert smooth(t, cubic, 0.0) is cubic
