"""PoseVector (sim/systems/pose_vector.py): a RigidTransform port as [p (3), q (4) [w, x, y,
z]]. Its ports, units (m; a unit quaternion) and its layout against Drake's RigidTransform."""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_polish.sim.systems.pose_vector import PoseVector


def _pose(X: RigidTransform) -> np.ndarray:
    system = PoseVector()
    ctx = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(ctx, X)
    return system.GetOutputPort("pose").Eval(ctx)


def test_ports_names_and_sizes():
    system = PoseVector()
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["X"]
    assert [system.get_output_port(i).get_name() for i in range(system.num_output_ports())] == ["pose"]
    assert system.get_output_port(0).size() == 7


def test_layout_position_then_quaternion_w_first():
    """A quarter turn about z at p = (0.1, -0.2, 0.3) m: [0.1, -0.2, 0.3, cos 45, 0, 0, sin 45]."""
    X = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [0.1, -0.2, 0.3])
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(_pose(X), [0.1, -0.2, 0.3, c, 0.0, 0.0, c], atol=1e-15)


def test_pose_rebuilds_the_transform():
    """Any pose: p is the translation and Quaternion(w, x, y, z) of q gives back the rotation."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        X = RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), rng.normal(size=3))
        pose = _pose(X)
        assert abs(np.linalg.norm(pose[3:]) - 1.0) < 1e-14
        back = RigidTransform(Quaternion(pose[3:]), pose[:3])
        assert back.IsNearlyEqualTo(X, 1e-12)
