"""sim/metrics.py's geometry on a curved part: the normal force along a normal per sample,
and the tool's angle to the normal, against hand-made poses."""

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from drake_polish.sim.metrics import normal_force, tool_to_normal_deg


def test_normal_force_takes_one_normal_or_one_per_sample():
    wrench = np.array([[1.0, 2.0, 3.0, 9.0, 9.0, 9.0], [0.0, 4.0, 0.0, 9.0, 9.0, 9.0]])
    np.testing.assert_array_equal(normal_force(wrench, [0.0, 0.0, 1.0]), [3.0, 0.0])
    np.testing.assert_array_equal(normal_force(wrench, [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), [3.0, 4.0])


def test_tool_to_normal_is_the_tilt_of_the_tool_from_the_flat_station_pose():
    # The flat station's pose R_x(pi) presses along its -z, the plate's normal z; R_x(pi + a)
    # presses along (0, -sin a, cos a): 0 deg from that normal, a from the plate's.
    a = np.radians([0.0, 10.0, 25.0])
    q = np.array([(RotationMatrix(RollPitchYaw(np.pi + x, 0.0, 0.0))).ToQuaternion().wxyz() for x in a])
    n = np.column_stack([np.zeros(3), -np.sin(a), np.cos(a)])
    np.testing.assert_allclose(tool_to_normal_deg(q, n), 0.0, atol=1e-6)
    np.testing.assert_allclose(tool_to_normal_deg(q, [0.0, 0.0, 1.0]), np.degrees(a), atol=1e-6)
