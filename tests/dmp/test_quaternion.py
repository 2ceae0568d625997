"""drake_polish.dmp.quaternion: the one place for quaternion maps."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drake_polish.dmp import quaternion as quat

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quat_raw = arrays(np.float64, 4, elements=finite).filter(lambda v: np.linalg.norm(v) > 1e-3)


def _rot(q):
    """Rotation matrix of a unit quaternion, written independently of the module."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@settings(max_examples=300, deadline=None)
@given(quat_raw)
@example(np.array([-1.0, 4.79643257e-159, 4.79643257e-159, 4.79643257e-159]))  # subnormal squares (a CI draw)
@example(np.array([-1.0, 2.22507386e-313, 2.22507386e-313, 2.22507386e-313]))  # a subnormal norm: pi / n overflowed
def test_exp_log_is_identity_up_to_sign(v):
    q = v / np.linalg.norm(v)
    for shortest in (True, False):
        back = quat.exp(quat.log(q, shortest=shortest))
        assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-12
    assert np.linalg.norm(quat.log(q)) <= np.pi / 2 + 1e-12
    # q and -q are one rotation: the shortest log does not see the sign (except on the cut
    # w = 0, a rotation by exactly pi, where +-axis are both shortest).
    if abs(q[0]) > 1e-9:
        np.testing.assert_allclose(quat.log(q), quat.log(-q), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, 3, elements=st.floats(-1, 1, allow_nan=False)), st.floats(-14, -2))
def test_log_small_angle_stable(direction, log10_angle):
    n = np.linalg.norm(direction)
    if n < 1e-6:
        direction, n = np.array([1.0, 0.0, 0.0]), 1.0
    r = direction / n * 10.0**log10_angle
    back = quat.log(quat.exp(r))
    assert np.all(np.isfinite(back))
    np.testing.assert_allclose(back, r, rtol=1e-10, atol=0)


def test_log_of_identity_and_exp_of_zero():
    np.testing.assert_array_equal(quat.log(np.array([1.0, 0, 0, 0])), np.zeros(3))
    np.testing.assert_array_equal(quat.exp(np.zeros(3)), [1.0, 0, 0, 0])


@settings(max_examples=100, deadline=None)
@given(quat_raw, quat_raw)
def test_product_matches_rotation_matrices(a, b):
    qa, qb = a / np.linalg.norm(a), b / np.linalg.norm(b)
    np.testing.assert_allclose(_rot(quat.product(qa, qb)), _rot(qa) @ _rot(qb), atol=1e-12)
    np.testing.assert_allclose(quat.product(qa, quat.conjugate(qa)), [1, 0, 0, 0], atol=1e-12)


def test_rotation_vector_is_angle_times_axis():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    q = quat.from_rotation_vector(1.2 * axis)
    np.testing.assert_allclose(_rot(q) @ axis, axis, atol=1e-12)
    np.testing.assert_allclose(quat.rotation_vector(q), 1.2 * axis, atol=1e-12)
    assert quat.angle_between(q, -q) == pytest.approx(0.0, abs=1e-12)
    assert quat.angle_between(q, np.array([1.0, 0, 0, 0])) == pytest.approx(1.2)


def test_make_continuous_undoes_sign_flips():
    rng = np.random.default_rng(0)
    phi = np.cumsum(rng.normal(0, 0.05, (200, 3)), axis=0)
    q = quat.from_rotation_vector(phi)
    flipped = q * rng.choice([-1.0, 1.0], size=(200, 1))
    flipped[0] = q[0]
    np.testing.assert_allclose(quat.make_continuous(flipped), q, atol=1e-15)


def test_angular_velocity_and_acceleration_match_finite_differences():
    # R(t) = Exp(phi(t)): w from Rdot R^T, alpha from differentiating w, at large and tiny angles.
    for scale in (1.0, 1e-4, 0.0):

        def phi(t):
            return scale * np.array([np.sin(t), 0.5 * np.cos(2 * t), 0.3 * t]) + (2.5 * scale) * np.array(
                [0.3, 0.2, 0.5]
            )

        def dphi(t):
            return scale * np.array([np.cos(t), -np.sin(2 * t), 0.3])

        def ddphi(t):
            return scale * np.array([-np.sin(t), -2 * np.cos(2 * t), 0.0])

        def w_fd(t, h=1e-6):
            R = lambda tt: _rot(quat.from_rotation_vector(phi(tt)))
            W = (R(t + h) - R(t - h)) / (2 * h) @ R(t).T
            return np.array([W[2, 1], W[0, 2], W[1, 0]])

        for t in (0.3, 1.7):
            w = quat.angular_velocity(phi(t), dphi(t))
            np.testing.assert_allclose(w, w_fd(t), atol=1e-8)
            h = 1e-5
            wd_fd = (
                quat.angular_velocity(phi(t + h), dphi(t + h)) - quat.angular_velocity(phi(t - h), dphi(t - h))
            ) / (2 * h)
            np.testing.assert_allclose(quat.angular_acceleration(phi(t), dphi(t), ddphi(t)), wd_fd, atol=1e-8)


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, 9, elements=st.floats(-2, 2, allow_nan=False)), st.sampled_from([1.0, 1e-3, 1e-6, 0.0]))
def test_single_sample_paths_match_vectorised(v, scale):
    phi, dphi, ddphi = scale * v[:3], v[3:6], v[6:]
    w, wd = quat.rotation_rates_single(phi, dphi, ddphi)
    np.testing.assert_allclose(w, quat.angular_velocity(phi, dphi), atol=1e-12)
    np.testing.assert_allclose(wd, quat.angular_acceleration(phi, dphi, ddphi), atol=1e-12)
    q = quat.normalize(np.array([0.3, -0.5, 0.1, 0.8]))
    np.testing.assert_allclose(
        quat.exp_rotation_vector_times_single(phi, q), quat.product(quat.from_rotation_vector(phi), q), atol=1e-14
    )


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, 4, elements=st.floats(-2, 2, allow_nan=False)).filter(lambda q: np.linalg.norm(q) > 1e-3))
def test_rotation_matrix_single_is_drakes(q):
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    R = quat.rotation_matrix_single(q)
    np.testing.assert_allclose(R, RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix(), atol=1e-15)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
