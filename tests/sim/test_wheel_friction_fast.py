"""WheelFriction's compiled per-contact kernel against the numpy statement of the same
friction (the module's formulation before it was compiled), on random poses and motions of
the wheel and of a moving plate."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from drake_polish.sim.systems.wheel_friction import SLIP_TOLERANCE, _contact_friction, felt_friction_force


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def reference(c_W, f_W, X_WW, V_W, X_WP, V_P, omega, mu):
    Fn = np.sqrt(f_W @ f_W)
    n_W = f_W / Fn
    axis_W = X_WW.rotation().col(0)
    r = c_W - X_WW.translation()
    v_felt = V_W[3:] + _cross(V_W[:3] + omega * axis_W, r)
    v_plate = V_P[3:] + _cross(V_P[:3], c_W - X_WP.translation())
    v = v_felt - v_plate
    v_t = v - (v @ n_W) * n_W
    f = -mu * Fn * v_t / max(np.sqrt(v_t @ v_t), SLIP_TOLERANCE)
    torque = -(axis_W @ _cross(r, f))
    p_W = X_WW.rotation().matrix().T @ (c_W - X_WW.translation())
    p_P = X_WP.rotation().matrix().T @ (c_W - X_WP.translation())
    return f, torque, p_W, p_P


def test_kernel_equals_the_numpy_friction():
    rng = np.random.default_rng(3)
    out = np.empty(18)
    for k in range(50):
        X_WW = RigidTransform(RollPitchYaw(rng.normal(size=3)), rng.normal(scale=0.5, size=3))
        X_WP = RigidTransform(RollPitchYaw(rng.normal(scale=0.1, size=3)), rng.normal(scale=0.5, size=3))
        c_W = X_WW.translation() + rng.normal(scale=0.01, size=3)
        f_W = rng.normal(scale=10.0, size=3)
        V_W, V_P = rng.normal(size=6), (rng.normal(size=6) if k % 2 else np.zeros(6))
        omega = 209.4 * (1 if k % 3 else -1)
        if k == 7:  # the slip below the tolerance: the regularised law
            omega, V_W, V_P = 0.0, np.zeros(6), np.full(6, 1e-7)
        sign = -1.0 if k % 4 == 1 else 1.0  # the wheel as geometry N (or point contact's A)
        total = np.array([1.0, 2.0, 3.0, 4.0])
        assert _contact_friction(
            c_W, sign * f_W, sign, X_WW.GetAsMatrix34(), V_W, X_WP.GetAsMatrix34(), V_P, omega, 0.5, out, total
        )
        f, torque, p_W, p_P = reference(c_W, f_W, X_WW, V_W, X_WP, V_P, omega, 0.5)
        scale = 1.0 + np.abs(f).max()
        np.testing.assert_allclose(out[3:6], f, rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_array_equal(out[15:18], -out[3:6])
        np.testing.assert_array_equal(out[[0, 1, 2, 12, 13, 14]], 0.0)
        np.testing.assert_allclose(
            total, [1.0 + f[0], 2.0 + f[1], 3.0 + f[2], 4.0 + torque], rtol=1e-12, atol=1e-12 * scale
        )
        np.testing.assert_allclose(out[6:9], p_W, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out[9:12], p_P, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            out[3:6],
            felt_friction_force(
                np.linalg.norm(f_W), _slip(c_W, X_WW, V_W, X_WP, V_P, omega), f_W / np.linalg.norm(f_W), 0.5
            ),
            rtol=1e-12,
            atol=1e-12 * scale,
        )
    # No normal force, no friction (out untouched).
    out[:] = 7.0
    total = np.zeros(4)
    assert not _contact_friction(
        c_W, np.zeros(3), 1.0, X_WW.GetAsMatrix34(), V_W, X_WP.GetAsMatrix34(), V_P, omega, 0.5, out, total
    )
    assert np.all(out == 7.0) and np.all(total == 0.0)


def _slip(c_W, X_WW, V_W, X_WP, V_P, omega):
    r = c_W - X_WW.translation()
    return (
        V_W[3:]
        + _cross(V_W[:3] + omega * X_WW.rotation().col(0), r)
        - V_P[3:]
        - _cross(V_P[:3], c_W - X_WP.translation())
    )
