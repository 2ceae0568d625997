"""PathSource (sim/systems/path_source.py): the demonstrator's desired tcp motion on the
impedance controller's ports. Its ports, its units (m, m/s, m/s^2 in base; [w; v], w = 0 at
constant orientation, the path's own with rotations()) and its output equal to the path's
value at the pass time time - t_start."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_polish.scenario import DemonstratorConfig
from drake_polish.sim.demonstrator import PolishingPath
from drake_polish.sim.systems.path_source import PathSource

R_BT = RollPitchYaw(np.pi, 0.1, -0.3).ToRotationMatrix()


class Parabola:
    """p = p0 + c t + b t^2 / 2 (m): v = c + b t, a = b, the sample() interface of a path."""

    p0, c, b = np.array([0.4, -0.1, 0.2]), np.array([0.03, -0.02, 0.01]), np.array([0.5, 0.2, -0.4])

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        return (
            self.p0 + self.c * t + 0.5 * self.b * t**2,
            self.c + self.b * t,
            np.broadcast_to(self.b, t.shape[:1] + (3,)),
        )


def _outputs(source, time):
    ctx = source.CreateDefaultContext()
    ctx.SetTime(time)
    X = source.GetOutputPort("X_BT_desired").Eval(ctx)
    return X, source.GetOutputPort("V_BT_desired").Eval(ctx), source.GetOutputPort("A_BT_desired").Eval(ctx)


def test_ports_names_and_sizes():
    source = PathSource(Parabola(), R_BT.matrix())
    assert source.num_input_ports() == 0
    names = [source.get_output_port(i).get_name() for i in range(source.num_output_ports())]
    assert names == ["X_BT_desired", "V_BT_desired", "A_BT_desired"]
    assert isinstance(_outputs(source, 0.0)[0], RigidTransform)
    assert source.GetOutputPort("V_BT_desired").size() == 6 and source.GetOutputPort("A_BT_desired").size() == 6


def test_outputs_are_the_paths_value_at_the_pass_time():
    """At time 1.3 with t_start 0.5 the pass time is 0.8: p, v, a of the parabola there, the
    orientation R_BT, the angular parts zero."""
    path, t_start, time = Parabola(), 0.5, 1.3
    X, V, A = _outputs(PathSource(path, R_BT.matrix(), t_start=t_start), time)
    tau = time - t_start
    np.testing.assert_allclose(X.translation(), path.p0 + path.c * tau + 0.5 * path.b * tau**2, atol=1e-15)
    np.testing.assert_array_equal(X.rotation().matrix(), R_BT.matrix())
    np.testing.assert_allclose(V, np.concatenate([np.zeros(3), path.c + path.b * tau]), atol=1e-15)
    np.testing.assert_allclose(A, np.concatenate([np.zeros(3), path.b]), atol=1e-15)


def test_velocity_and_acceleration_are_the_poses_derivatives():
    """On the demonstrator's own PolishingPath: V's linear part is d/dt of X's translation
    (m/s of m), A's of V (m/s^2), by central differences of the outputs themselves."""
    config = DemonstratorConfig()
    X_BS = RigidTransform(RollPitchYaw(0.02, -0.03, 0.4), [0.5, 0.1, 0.05])
    source = PathSource(PolishingPath(config, X_BS), R_BT.matrix(), t_start=2.0)
    h = 1e-5
    for time in (2.9, 5.0, 13.7):  # in the ramp and on the strokes
        X_minus, V_minus, _ = _outputs(source, time - h)
        X_plus, V_plus, _ = _outputs(source, time + h)
        _, V, A = _outputs(source, time)
        dp = (X_plus.translation() - X_minus.translation()) / (2 * h)
        np.testing.assert_allclose(V[3:], dp, atol=1e-6 * max(1.0, np.abs(dp).max()))
        np.testing.assert_allclose(A[3:], (V_plus[3:] - V_minus[3:]) / (2 * h), atol=1e-5)
        assert np.linalg.norm(V[3:]) == pytest.approx(np.linalg.norm(dp), rel=1e-6)


class Turning(Parabola):
    """The parabola with the tool turning about base x, R(t) = R_x(pi + w0 t + w1 t^2 / 2):
    w = (w0 + w1 t) x, alpha = w1 x in base (the rotations() interface of a SurfacePath)."""

    axis = np.array([1.0, 0.0, 0.0])
    w0, w1 = 0.3, -0.2

    def rotations(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        R = np.array(
            [RollPitchYaw(np.pi + self.w0 * x + 0.5 * self.w1 * x * x, 0.0, 0.0).ToRotationMatrix().matrix() for x in t]
        )
        w = np.outer(self.w0 + self.w1 * t, self.axis)
        return R, w, np.outer(np.full_like(t, self.w1), self.axis)


def test_a_path_with_rotations_sets_the_orientation_and_the_angular_parts():
    """A SurfacePath-like path (rotations(t)): X's rotation is the path's at the pass time
    (R_BT unused), V = [w; v], A = [alpha; a]."""
    path, time = Turning(), 1.7
    X, V, A = _outputs(PathSource(path, R_BT.matrix(), t_start=0.5), time)
    R, w, alpha = path.rotations(time - 0.5)
    np.testing.assert_allclose(X.rotation().matrix(), R[0], atol=1e-15)
    np.testing.assert_allclose(V[:3], w[0], atol=1e-15)
    np.testing.assert_allclose(A[:3], alpha[0], atol=1e-15)
    np.testing.assert_allclose(V[3:], path.sample(1.2)[1][0], atol=1e-15)
