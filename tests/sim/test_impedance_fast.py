"""CartesianImpedanceController's hot path (the law on Python floats, a Cholesky solve) against
the plain numpy statement of the same law (the module's own formulation before it was made
fast), on random states of the station's UR16e: every term on, each optional term off."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.systems.impedance import CartesianImpedanceController, ImpedanceGains, impedance_wrench


def reference_torque(ctrl, x, X_BT_d, V_d, A_d=None, F_ff=None, R_BG=None, ff_torque=False):
    """The law written with numpy arrays and np.linalg.solve (no speed-up tricks)."""
    plant, ctx = ctrl._plant, ctrl._plant.CreateDefaultContext()
    g: ImpedanceGains = ctrl.gains
    plant.SetPositionsAndVelocities(ctx, ctrl._instance, x)
    nq = plant.num_positions(ctrl._instance)
    q, v = x[:nq], x[nq:]
    B, T = plant.world_frame(), ctrl._frame_T
    X = plant.CalcRelativeTransform(ctx, B, T)
    J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, T, np.zeros(3), B, B)
    V = J @ v
    R = X.rotation().matrix()
    aa = (X_BT_d.rotation() @ X.rotation().inverse()).ToAngleAxis()
    e_r = aa.axis() * aa.angle()
    F = np.empty(6)
    F[:3] = R @ (g.K_r * (R.T @ e_r) + g.D_r * (R.T @ (V_d[:3] - V[:3])))
    e_p, dv = X_BT_d.translation() - X.translation(), V_d[3:] - V[3:]
    if R_BG is None:
        F[3:] = g.K_t * e_p + g.D_t * dv
    else:
        F[3:] = R_BG @ (g.K_t * (R_BG.T @ e_p) + g.D_t * (R_BG.T @ dv))
    if F_ff is not None:
        F[3:] -= F_ff[:3]
        if ff_torque:
            F[:3] -= F_ff[3:]
    tau = J.T @ F - plant.CalcGravityGeneralizedForces(ctx)
    Jp_T = np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), J)
    if A_d is not None:
        Jdv = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, T, np.zeros(3), B, B).get_coeffs()
        tau += plant.CalcMassMatrix(ctx) @ (Jp_T.T @ (A_d - Jdv))
    if g.K_n > 0.0 or g.D_n > 0.0:
        N = np.eye(6) - J.T @ Jp_T
        tau += N @ (g.K_n * (ctrl.q_posture - q) - g.D_n * v)
    excess = np.abs(v) - 0.8 * ctrl._v_max
    tau += np.where(excess > 0.0, -ctrl._v_gain * excess * np.sign(v), 0.0)
    return tau


@pytest.fixture(scope="module")
def station():
    from drake_polish.sim.station import add_station

    scenario = load_scenario(NOMINAL_SCENARIO)
    st = add_station(DiagramBuilder(), scenario)
    return scenario, st


def _controller(station, nullspace=True, R_BG=None, ff_torque=False):
    scenario, st = station
    config = scenario.controller
    if not nullspace:
        import dataclasses

        config = dataclasses.replace(config, nullspace_stiffness=0.0, nullspace_damping=0.0)
    return CartesianImpedanceController(
        st.plant,
        st.tcp_frame,
        config,
        model_instance=st.arm,
        q_posture=st.q_home,
        R_BG=R_BG,
        feedforward_torque=ff_torque,
    )


def _samples(st, rng, n, fast=False):
    for _ in range(n):
        q = st.q_home + rng.normal(scale=0.2, size=6)
        # fast: some joints above 0.8 v_max, so the speed barrier acts.
        v = rng.normal(scale=2.5 if fast else 0.3, size=6)
        X_d = RigidTransform(
            RollPitchYaw(rng.normal(scale=0.3, size=3)), [0.5, 0.0, 0.12] + rng.normal(scale=0.02, size=3)
        )
        yield (np.concatenate([q, v]), X_d, rng.normal(size=6), rng.normal(size=6), rng.normal(scale=20.0, size=6))


@pytest.mark.parametrize(
    "nullspace, use_A, use_F, rotated, ff_torque, fast",
    [
        (True, True, True, False, False, False),
        (True, True, True, False, False, True),
        (False, True, True, False, False, False),
        (True, False, False, False, False, False),
        (False, False, True, True, True, False),
        (True, True, True, True, True, True),
    ],
)
def test_hot_path_equals_the_numpy_law(station, nullspace, use_A, use_F, rotated, ff_torque, fast):
    _scenario, st = station
    R_BG = RollPitchYaw(0.1, -0.2, 0.3).ToRotationMatrix().matrix() if rotated else None
    ctrl = _controller(station, nullspace, R_BG, ff_torque)
    rng = np.random.default_rng(1)
    acted = 0
    for x, X_d, V_d, A_d, F_ff in _samples(st, rng, 20, fast):
        A = A_d if use_A else None
        F = F_ff if use_F else None
        tau = ctrl.compute_torque(x, X_d, V_d, A, F)
        ref = reference_torque(ctrl, x, X_d, V_d, A, F, R_BG, ff_torque)
        assert isinstance(tau, np.ndarray) and tau.shape == (6,)
        np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(ref).max()))
        acted += bool(np.any(np.abs(x[6:]) > 0.8 * ctrl._v_max))
    if fast:
        assert acted > 0  # the speed barrier was exercised


def test_wrench_helper_equals_the_numpy_formula():
    rng = np.random.default_rng(2)
    g = ImpedanceGains(*(rng.uniform(1, 100, size=3) for _ in range(4)))
    for R_BG in (None, RollPitchYaw(0.3, 0.2, -0.1).ToRotationMatrix().matrix()):
        R = RollPitchYaw(rng.normal(size=3)).ToRotationMatrix().matrix()
        p, p_d, e_r = rng.normal(size=3), rng.normal(size=3), rng.normal(scale=0.1, size=3)
        V, V_d = rng.normal(size=6), rng.normal(size=6)
        F = impedance_wrench(g, p, R, V, p_d, None, V_d, e_r, R_BG)
        G = np.eye(3) if R_BG is None else R_BG
        ref = np.concatenate(
            [
                R @ (g.K_r * (R.T @ e_r) + g.D_r * (R.T @ (V_d[:3] - V[:3]))),
                G @ (g.K_t * (G.T @ (p_d - p)) + g.D_t * (G.T @ (V_d[3:] - V[3:]))),
            ]
        )
        np.testing.assert_allclose(F, ref, rtol=1e-13, atol=1e-13)


def test_saturate_is_the_clip_to_the_effort_limits(station):
    ctrl = _controller(station)
    tau = np.array([1e4, -1e4, 0.5, -0.5, 0.0, 330.0])
    np.testing.assert_array_equal(ctrl.saturate(tau), np.clip(tau, -ctrl._tau_max, ctrl._tau_max))


def test_rotation_vector_kernel_equals_drake_angle_axis():
    from pydrake.math import RotationMatrix

    from drake_polish.sim.systems.impedance import _rotation_vector

    rng = np.random.default_rng(4)
    e = np.empty(3)
    cases = [(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(200)]
    # Every branch of the quaternion extraction: tiny angles, and near pi about each axis.
    cases += [(rng.normal(size=3), a) for a in (0.0, 1e-9, 1e-5, np.pi - 1e-3, np.pi)]
    cases += [(np.eye(3)[k] + 0.1 * rng.normal(size=3), np.pi - 0.05) for k in range(3)]
    for axis, angle in cases:
        axis = axis / np.linalg.norm(axis)
        R = RotationMatrix(RollPitchYaw(rng.normal(size=3)))
        R_d = RotationMatrix(_axis_angle(axis, angle)) @ R
        aa = (R_d @ R.inverse()).ToAngleAxis()
        _rotation_vector(R_d.matrix(), R.matrix(), e)
        ref = aa.axis() * aa.angle()
        if angle > np.pi - 1e-6:  # at pi, +axis and -axis are the same rotation
            assert abs(np.linalg.norm(e) - np.linalg.norm(ref)) < 1e-7
            assert min(np.abs(e - ref).max(), np.abs(e + ref).max()) < 1e-6
        else:
            np.testing.assert_allclose(e, ref, rtol=0, atol=1e-13)


def _axis_angle(axis, angle):
    from pydrake.common.eigen_geometry import AngleAxis

    return AngleAxis(angle, axis)


def test_gains_in_the_desired_frame_are_the_law_with_r_bg_the_desired_rotation(station):
    """gains_in_desired_frame (a curved part under the force PI): the translational gains act
    along the commanded pose's own axes, tick by tick, i.e. the law with R_BG = R_d."""
    scenario, st = station
    # anisotropic, as under the force PI (nothing along the normal), so the frame matters
    config = dataclasses.replace(
        scenario.controller, translational_stiffness=[3000.0, 1500.0, 0.0], translational_damping=[80.0, 60.0, 40.0]
    )
    ctrl = CartesianImpedanceController(
        st.plant, st.tcp_frame, config, model_instance=st.arm, q_posture=st.q_home, gains_in_desired_frame=True
    )
    rng = np.random.default_rng(3)
    for x, X_d, V_d, A_d, F_ff in _samples(st, rng, 10):
        tau = ctrl.compute_torque(x, X_d, V_d, A_d, F_ff)
        ref = reference_torque(ctrl, x, X_d, V_d, A_d, F_ff, X_d.rotation().matrix())
        np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(ref).max()))
