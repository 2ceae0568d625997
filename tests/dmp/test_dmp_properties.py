"""Property-based tests (hypothesis) of the Cartesian DMP and the quaternion maps over random
inputs: fit/rollout on random smooth rest-to-rest demonstrations, equivariance under
translations and rotations of the demonstration, the target coupling as the exact inverse of
a rollout with a random coupling, and group/metric properties of the quaternion maps
(tests/test_quaternion.py covers exp/log, products vs matrices and the rate maps).
"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drake_polish.dmp import CartesianDmp
from drake_polish.dmp import quaternion as quat

RATE = 50.0
N_BASIS = 40
DMP_SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _rest_to_rest(x):
    """Minimum-jerk blend 0 -> 1 (zero velocity and acceleration at both ends)."""
    return x**3 * (10 - 15 * x + 6 * x * x)


def _bump(x):
    """x^4 (1 - x)^4 scaled to 1 at x = 1/2: a wiggle envelope at rest at both ends."""
    return (16.0 * x * x * (1 - x) ** 2) ** 2


def random_demo(seed: int, T: float):
    """A smooth rest-to-rest demonstration: a straight move plus two wiggles per axis (up to
    3 half-waves, up to 3 cm), and a rotation from a random start to a random goal (up to
    ~70 degrees) plus a wiggle of the rotation vector. Returns (t, p, q)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(T * RATE)) + 1) / RATE
    x = t / T
    p0 = rng.uniform([0.3, -0.2, 0.05], [0.7, 0.2, 0.3])
    dp = rng.uniform(-0.15, 0.15, 3)
    p = p0 + np.outer(_rest_to_rest(x), dp)
    for _ in range(2):
        k = rng.integers(1, 4)
        p += np.outer(_bump(x) * np.sin(k * np.pi * x), rng.uniform(-0.03, 0.03, 3))
    r0 = rng.uniform(-0.8, 0.8, 3) + np.array([np.pi * 0.9, 0.0, 0.0])  # around "tool down"
    dr = rng.uniform(-0.7, 0.7, 3)
    r = r0 + np.outer(_rest_to_rest(x), dr) + np.outer(_bump(x) * np.sin(2 * np.pi * x), rng.uniform(-0.2, 0.2, 3))
    q = quat.from_rotation_vector(r)
    q[rng.random(q.shape[0]) < 0.2] *= -1.0  # sign flips between samples must not matter
    return t, p, q


@DMP_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), T=st.floats(2.0, 6.0))
def test_fit_rollout_reproduces_and_holds_at_goal(seed, T):
    t, p, q = random_demo(seed, T)
    dmp = CartesianDmp.fit(t, p, q, n_basis=N_BASIS)
    roll = dmp.rollout(1.0 / RATE, duration=T + 2.0)
    n = t.size
    assert np.all(np.isfinite(roll.p)) and np.all(np.isfinite(roll.q))
    np.testing.assert_allclose(np.linalg.norm(roll.q, axis=1), 1.0, atol=1e-12)
    err_p = np.linalg.norm(roll.p[:n] - p, axis=1)
    err_q = quat.angle_between(roll.q[:n], q)
    # Measured: <= 5e-6 m and 2e-5 rad over these demonstrations (40 kernels, 50 Hz).
    assert err_p.max() < 1e-4, f"position error {err_p.max():.2e} m"
    assert err_q.max() < 2e-4, f"orientation error {err_q.max():.2e} rad"
    # At rest at the goal past tau.
    assert np.linalg.norm(roll.p[n - 1 :] - p[-1], axis=1).max() < 1e-4
    assert quat.angle_between(roll.q[n - 1 :], q[-1]).max() < 2e-4
    np.testing.assert_allclose(roll.p[-1], roll.p[-2], atol=1e-5)


@DMP_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), d=arrays(np.float64, 3, elements=st.floats(-0.5, 0.5)))
def test_new_start_and_goal_translate_the_rollout(seed, d):
    """The position system only sees g - y: moving start and goal by d moves the whole path."""
    t, p, q = random_demo(seed, 3.0)
    dmp = CartesianDmp.fit(t, p, q, n_basis=N_BASIS)
    base = dmp.rollout(1.0 / RATE)
    moved = dmp.rollout(1.0 / RATE, start_p=dmp.start_p + d, goal_p=dmp.goal_p + d)
    np.testing.assert_allclose(moved.p, base.p + d, atol=1e-9)
    np.testing.assert_allclose(moved.q, base.q, atol=1e-12)


def _rotation_matrix(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


unit_quaternions = (
    arrays(np.float64, 4, elements=st.floats(-1, 1))
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)


@DMP_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), r=unit_quaternions)
def test_fit_is_equivariant_under_a_rotation_of_the_demonstration(seed, r):
    """Demonstrating the same motion in a rotated base gives the rotated rollout: the gains
    are the same on every axis and the orientation error e = 2 log(q_g q*) rotates with it."""
    t, p, q = random_demo(seed, 3.0)
    R = _rotation_matrix(r)
    dmp = CartesianDmp.fit(t, p, q, n_basis=N_BASIS)
    dmp_r = CartesianDmp.fit(t, p @ R.T, quat.product(r, q), n_basis=N_BASIS)
    a, b = dmp.rollout(1.0 / RATE), dmp_r.rollout(1.0 / RATE)
    np.testing.assert_allclose(b.p, a.p @ R.T, atol=1e-8)
    assert quat.angle_between(b.q, quat.product(r, a.q)).max() < 1e-7


@DMP_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), amplitude=st.floats(0.0, 50.0))
def test_target_coupling_inverts_a_rollout_with_random_coupling(seed, amplitude):
    t, p, q = random_demo(seed, 3.0)
    dmp = CartesianDmp.fit(t, p, q, n_basis=N_BASIS)
    rng = np.random.default_rng(seed ^ 0x5A5A)
    n = t.size
    # A random smooth coupling (a few sines), the kind a feedback model produces.
    C = np.zeros((n, 3))
    for _ in range(3):
        C += np.outer(np.sin(rng.uniform(0.5, 4.0) * t + rng.uniform(0, 2 * np.pi)), rng.uniform(-1, 1, 3))
    C *= amplitude
    roll = dmp.rollout(1.0 / RATE, coupling=C)
    recovered = dmp.target_coupling(roll.t, roll.p)
    np.testing.assert_allclose(recovered[:-1], C[:-1], atol=1e-6 * max(amplitude, 1.0))


# -- quaternion maps -----------------------------------------------------------------------
SETTINGS = settings(max_examples=300, deadline=None)


@SETTINGS
@given(a=unit_quaternions, b=unit_quaternions, c=unit_quaternions)
def test_product_is_associative_with_conjugate_inverse(a, b, c):
    np.testing.assert_allclose(quat.product(quat.product(a, b), c), quat.product(a, quat.product(b, c)), atol=1e-12)
    np.testing.assert_allclose(quat.product(a, quat.conjugate(a)), [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quat.product(a, b)), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        quat.conjugate(quat.product(a, b)), quat.product(quat.conjugate(b), quat.conjugate(a)), atol=1e-12
    )


@SETTINGS
@given(a=unit_quaternions, b=unit_quaternions, c=unit_quaternions)
def test_angle_between_is_a_metric_on_rotations(a, b, c):
    ab, ba = quat.angle_between(a, b), quat.angle_between(b, a)
    assert 0.0 <= ab <= np.pi + 1e-12
    np.testing.assert_allclose(ab, ba, atol=1e-12)
    np.testing.assert_allclose(quat.angle_between(a, -b), ab, atol=1e-12)  # sign-blind
    assert quat.angle_between(a, a) < 1e-7
    assert quat.angle_between(a, c) <= ab + quat.angle_between(b, c) + 1e-9  # triangle
    # Left-invariant: rotating both by c keeps the angle.
    np.testing.assert_allclose(quat.angle_between(quat.product(c, a), quat.product(c, b)), ab, atol=1e-9)
    # It is the norm of the (shortest) rotation vector between them.
    rel = quat.product(b, quat.conjugate(a))
    np.testing.assert_allclose(np.linalg.norm(quat.rotation_vector(rel)), ab, atol=1e-9)


@SETTINGS
@given(
    axis=arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: np.linalg.norm(v) > 0.1),
    a=st.floats(-3.0, 3.0),
    b=st.floats(-3.0, 3.0),
)
def test_rotations_about_one_axis_add(axis, a, b):
    n = axis / np.linalg.norm(axis)
    qa, qb = quat.from_rotation_vector(a * n), quat.from_rotation_vector(b * n)
    both = quat.from_rotation_vector((a + b) * n)
    assert quat.angle_between(quat.product(qa, qb), both) < 1e-9
    np.testing.assert_allclose(quat.product(qa, qb), quat.product(qb, qa), atol=1e-12)  # they commute


@SETTINGS
@given(
    q=arrays(np.float64, (12, 4), elements=st.floats(-1, 1)).filter(lambda v: np.all(np.linalg.norm(v, axis=1) > 0.1)),
    flips=arrays(np.bool_, 12),
)
def test_make_continuous_and_canonical_keep_the_rotations(q, flips):
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    noisy = np.where(flips[:, None], -q, q)
    cont = quat.make_continuous(noisy)
    assert np.all(quat.angle_between(cont, q) < 1e-7)
    assert np.all(np.einsum("ij,ij->i", cont[1:], cont[:-1]) >= 0.0)
    np.testing.assert_array_equal(cont[0], noisy[0])
    can = quat.canonical(noisy)
    assert np.all(can[:, 0] >= 0.0) and np.all(quat.angle_between(can, q) < 1e-7)
