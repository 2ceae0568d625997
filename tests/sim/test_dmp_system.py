"""CartesianDmpSystem: the LeafSystem over the numpy DMP core."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_polish.dmp import CartesianDmp
from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.examples import rest_to_rest_demo
from drake_polish.sim.systems.dmp_system import CartesianDmpSystem

DT = 0.02


@pytest.fixture(scope="module")
def dmp():
    return CartesianDmp.fit(*rest_to_rest_demo(10.0, 50.0), n_basis=50)


def build(dmp, coupling, **kwargs):
    b = DiagramBuilder()
    system = b.AddSystem(CartesianDmpSystem(dmp, period=DT, coupling_size=len(coupling), **kwargs))
    source = b.AddSystem(ConstantVectorSource(np.asarray(coupling, float)))
    b.Connect(source.get_output_port(), system.GetInputPort("coupling"))
    diagram = b.Build()
    simulator = Simulator(diagram)
    return system, simulator, system.GetMyContextFromRoot(simulator.get_mutable_context())


def sample_at_knots(system, simulator, context, n):
    """Pose at t_k = k dt (AdvanceTo(t_k) returns before the update at t_k)."""
    p, q = np.empty((n, 3)), np.empty((n, 4))
    for k in range(n):
        simulator.AdvanceTo(k * DT)
        X = system.GetOutputPort("X_BT_desired").Eval(context)
        p[k] = X.translation()
        q[k] = X.rotation().ToQuaternion().wxyz()
    return p, q


def test_ports_are_named():
    d = CartesianDmp.fit(*rest_to_rest_demo(2.0, 50.0), n_basis=10)
    system = CartesianDmpSystem(d)
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["coupling"]
    names = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert names == ["X_BT_desired", "V_BT_desired", "A_BT_desired", "phase", "motion"]
    # No direct feedthrough: the skill can sit in a feedback loop without an algebraic loop.
    assert not any(system.HasDirectFeedthrough(0, j) for j in range(5))


def test_motion_vector_is_pose_twist_acceleration():
    """The bundled `motion` output holds exactly the single outputs' values."""
    d = CartesianDmp.fit(*rest_to_rest_demo(2.0, 50.0), n_basis=10)
    system = CartesianDmpSystem(d)
    ctx = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(ctx, np.zeros(3))
    sim = Simulator(system, ctx)
    sim.AdvanceTo(0.537)  # inside a step: the outputs follow the segment
    m = system.GetOutputPort("motion").Eval(ctx)
    np.testing.assert_array_equal(m[:12], system.GetOutputPort("X_BT_desired").Eval(ctx).GetAsMatrix34().ravel())
    np.testing.assert_array_equal(m[12:18], system.GetOutputPort("V_BT_desired").Eval(ctx))
    np.testing.assert_array_equal(m[18:24], system.GetOutputPort("A_BT_desired").Eval(ctx))
    assert np.any(m[12:18] != 0)


def test_zero_coupling_reproduces_numpy_rollout(dmp):
    system, simulator, context = build(dmp, np.zeros(3))
    ref = dmp.rollout(dt=DT)
    p, q = sample_at_knots(system, simulator, context, len(ref.t))
    np.testing.assert_allclose(p, ref.p, atol=1e-12)
    assert quat.angle_between(q, ref.q).max() < 1e-9


@pytest.mark.parametrize("coupling", [np.array([6.0, -4.0, 3.0]), np.array([6.0, -4.0, 3.0, 0.5, -0.3, 0.2])])
def test_constant_coupling_matches_numpy_core(dmp, coupling):
    system, simulator, context = build(dmp, coupling)
    n = 501
    ref = dmp.rollout(dt=DT, coupling=np.tile(coupling, (n, 1)))
    base = dmp.rollout(dt=DT)
    assert np.abs(ref.p - base.p).max() > 5e-3  # the coupling shifts the path by centimetres
    p, q = sample_at_knots(system, simulator, context, n)
    np.testing.assert_allclose(p, ref.p, atol=1e-12)
    assert quat.angle_between(q, ref.q).max() < 1e-9
    if len(coupling) == 3:
        assert quat.angle_between(q, base.q).max() < 1e-9  # position coupling leaves orientation


def test_outputs_are_smooth_between_updates_and_consistent(dmp):
    """At 500 Hz the desired pose moves every 2 ms (no 20 ms hold); V and A match it."""
    system, simulator, context = build(dmp, np.array([3.0, 0.0, -2.0]))
    h = 0.002
    times = np.arange(1000, 1600) * h  # 2.0 s .. 3.2 s, across 60 updates
    P, Q, V, A, S = [], [], [], [], []
    for t in times:
        simulator.AdvanceTo(t)
        X = system.GetOutputPort("X_BT_desired").Eval(context)
        P.append(X.translation().copy())
        Q.append(X.rotation().ToQuaternion().wxyz().copy())
        V.append(system.GetOutputPort("V_BT_desired").Eval(context).copy())
        A.append(system.GetOutputPort("A_BT_desired").Eval(context).copy())
        S.append(system.GetOutputPort("phase").Eval(context).copy())
    P, Q, V, A, S = map(np.array, (P, Q, V, A, S))
    steps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    speed = np.linalg.norm(V[:, 3:], axis=1)
    # Every 2 ms the pose advances by about |v| h: no zero-order hold.
    np.testing.assert_allclose(steps, 0.5 * (speed[1:] + speed[:-1]) * h, rtol=2e-2)
    # Linear velocity is the derivative of the position output; acceleration of the velocity.
    np.testing.assert_allclose(np.diff(P, axis=0) / h, 0.5 * (V[1:, 3:] + V[:-1, 3:]), atol=1e-3 * speed.max())
    dv = np.diff(V[:, 3:], axis=0) / h
    assert np.median(np.abs(dv - A[:-1, 3:])) < 1e-6 + 1e-3 * np.abs(A[:, 3:]).max()
    # Angular velocity against the orientation output.
    w_fd = quat.rotation_vector(quat.product(Q[2:], quat.conjugate(Q[:-2]))) / (2 * h)
    np.testing.assert_allclose(w_fd, V[1:-1, :3], atol=2e-3 * np.abs(V[:, :3]).max())
    # Phase follows the DMP clock continuously: s = exp(-alpha_s t / tau), u = alpha_s s.
    s = np.exp(-dmp.alpha_s * times / dmp.tau)
    np.testing.assert_allclose(S[:, 0], s, rtol=1e-12)
    np.testing.assert_allclose(S[:, 1], dmp.alpha_s * s, rtol=1e-12)


def test_reset_and_set_start(dmp):
    system, simulator, context = build(dmp, np.zeros(3))
    p0 = dmp.start_p + np.array([0.02, -0.01, 0.015])
    q0 = quat.product(quat.from_rotation_vector([0.05, 0.0, -0.04]), dmp.start_q)
    system.set_start(context, p0, q0)
    X = system.GetOutputPort("X_BT_desired").Eval(context)
    np.testing.assert_allclose(X.translation(), p0, atol=1e-14)
    assert quat.angle_between(X.rotation().ToQuaternion().wxyz(), q0) < 1e-9
    np.testing.assert_array_equal(system.GetOutputPort("V_BT_desired").Eval(context), np.zeros(6))
    ref = dmp.rollout(dt=DT, start_p=p0, start_q=q0, duration=4.0)
    p, _ = sample_at_knots(system, simulator, context, len(ref.t))
    np.testing.assert_allclose(p, ref.p, atol=1e-12)
    state = system.dmp_state(context)
    assert state.t == pytest.approx(4.0)
    # reset() without arguments goes back to the demonstrated start.
    system.reset(context)
    np.testing.assert_allclose(system.GetOutputPort("X_BT_desired").Eval(context).translation(), dmp.start_p)


def test_unconnected_coupling_is_the_nominal_skill(dmp):
    system = CartesianDmpSystem(dmp, period=DT)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(2.0)
    ref = dmp.rollout(dt=DT, duration=2.0)
    np.testing.assert_allclose(system.GetOutputPort("X_BT_desired").Eval(context).translation(), ref.p[-1], atol=1e-12)


def test_the_update_at_t_k_uses_the_coupling_sampled_at_t_k(dmp):
    """A coupling that changes at every sample (a zero-order hold of C_k from t_k, as the
    FeedbackCoupling's output is sample k at t_k): the system's path is the numpy rollout
    with row k acting over [t_k, t_k + dt), not row k - 1 (a one-sample lag, invisible with a
    constant coupling, moves it by ~0.1 mm here)."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    n = 501  # the rollout's samples over tau
    k = np.arange(n + 1)
    C = np.stack([8.0 * np.sin(0.9 * k), -6.0 * np.cos(1.3 * k), 5.0 * np.sin(2.1 * k + 0.4)], axis=1)
    b = DiagramBuilder()
    system = b.AddSystem(CartesianDmpSystem(dmp, period=DT, coupling_size=3))
    source = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(k * DT, C.T)))
    b.Connect(source.get_output_port(), system.GetInputPort("coupling"))
    simulator = Simulator(b.Build())
    context = system.GetMyContextFromRoot(simulator.get_mutable_context())
    p, _ = sample_at_knots(system, simulator, context, n)
    ref = dmp.rollout(dt=DT, coupling=C[:n])
    lagged = dmp.rollout(dt=DT, coupling=np.vstack([np.zeros((1, 3)), C[: n - 1]]))
    assert np.abs(lagged.p - ref.p).max() > 5e-5  # ~0.1 mm, against the 1e-12 agreement below
    np.testing.assert_allclose(p, ref.p, atol=1e-12)
