"""The pass on a curved workpiece (demonstrator.SurfacePath, surface.tool_rotations): the
plate's stroke pattern mapped onto the mesh's top surface, the tool along the local normal.
Checked against the cylinder the shipped convex mesh was made from, not against the mesh."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_polish.errors import InputError
from drake_polish.scenario import load_scenario, package_path
from drake_polish.sim import surface as sf
from drake_polish.sim.demonstrator import PolishingPath, SurfacePath, build_demonstrator_diagram
from drake_polish.sim.station import with_overrides

RADIUS = 0.200  # models/workpiece/curved_convex.obj: sf.SHIPPED["curved_convex"]


def test_tool_rotations_on_the_plate_are_the_flat_station_pose_and_press_along_minus_n():
    np.testing.assert_allclose(
        sf.tool_rotations([0.0, 0.0, 1.0])[0], RotationMatrix.MakeXRotation(np.pi).matrix(), atol=1e-15
    )
    rng = np.random.default_rng(1)
    n = rng.normal(size=(50, 3)) * [0.3, 0.3, 0.0] + [0.0, 0.0, 1.0]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = sf.tool_rotations(n)
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], -n, atol=1e-12)
    across = np.column_stack([np.zeros(50), n[:, 1], np.sqrt(1.0 - n[:, 1] ** 2)])  # a cylinder along x
    np.testing.assert_allclose(sf.tool_rotations(across)[:, :, 0], np.tile([1.0, 0.0, 0.0], (50, 1)), atol=1e-15)


@pytest.fixture(scope="module")
def path():
    sc = load_scenario(package_path("models/scenarios/curved_convex.yaml"))
    vertices, triangles = sf.load_workpiece_mesh(sc.workpiece.mesh)
    X_BS = RigidTransform(np.asarray(sc.workpiece.p_BS, float))  # rpy 0: S's axes are base's
    return sc, SurfacePath(sc.demonstrator, X_BS, sf.TopSurface(vertices, triangles), end=None)


def _radial(p_S):
    """The cylinder's outward normal through points p_S (n, 3) in S (its axis along x, R
    below S's origin) and their distance r from the axis."""
    r = np.hypot(p_S[:, 1], p_S[:, 2] + RADIUS)
    return np.column_stack([np.zeros_like(r), p_S[:, 1] / r, (p_S[:, 2] + RADIUS) / r]), r


def test_the_path_keeps_the_plate_pattern_in_xy_and_lies_initial_depth_below_the_cylinder(path):
    sc, sp = path
    flat = PolishingPath(sc.demonstrator, RigidTransform(np.asarray(sc.workpiece.p_BS, float)))
    t = np.linspace(0.0, sp.T, 2001)
    p = sp.sample(t)[0] - sc.workpiece.p_BS
    # Along the normal: initial_depth below the analytic surface (its radius R - depth) to a few um.
    n, r = _radial(p)
    np.testing.assert_allclose(RADIUS - r, sc.demonstrator.initial_depth, atol=3e-6)
    # The surface point above it, along the normal, is the plate's pattern in xy (to the
    # smoothing's +-50 ms on the stroke turns: tens of um).
    on_surface = p[:, :2] + sc.demonstrator.initial_depth * n[:, :2]
    np.testing.assert_allclose(on_surface, flat.sample(t)[0][:, :2] - np.asarray(sc.workpiece.p_BS)[:2], atol=0.05e-3)
    tilt = np.degrees(np.arcsin(p[:, 1] / r))
    assert np.ptp(tilt) > 10.0  # the pass does cross the curvature


def test_the_tool_presses_along_the_cylinder_normal_and_turns_at_its_rate(path):
    _, sp = path
    t = np.linspace(0.05, sp.T - 0.05, 2001)
    p, v, _ = sp.sample(t)
    R, w, _ = sp.rotations(t)
    n, r = _radial(p - sp.p_BS)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ki,ki->k", -R[:, :, 2], n), -1.0, 1.0)))
    assert angle.max() < 0.05  # measured 0.018 deg (the smoothing on the stroke turns)
    # The normal turns about x as the tcp moves on its arc of radius r: omega_x = -v_t / r,
    # v_t the velocity along the arc's tangent (0, n_z, -n_y).
    tangent = np.column_stack([np.zeros_like(r), n[:, 2], -n[:, 1]])
    np.testing.assert_allclose(w[:, 0], -np.einsum("ki,ki->k", v, tangent) / r, atol=2e-3)
    np.testing.assert_allclose(w[:, 1:], 0.0, atol=2e-3)


def test_a_pass_off_the_part_is_a_scenario_error(path):
    sc, sp = path
    vertices, triangles = sf.load_workpiece_mesh(sc.workpiece.mesh)
    with pytest.raises(InputError, match="leaves the workpiece's top surface"):
        SurfacePath(
            sc.demonstrator, RigidTransform(), sf.TopSurface(vertices, triangles), start=[0.0, 0.0], end=[0.2, 0.0]
        )


def test_the_start_is_initial_depth_into_the_actual_part_along_its_normal(path):
    """The demonstrator's start pose on a shifted part (the pass starts on its slope, not on
    the crown): initial_depth below the actual cylinder along its normal, reached along the
    nominal one (the PI's pressing direction)."""
    sc, _ = path
    shift, raise_ = 0.03, 0.0004
    moved = with_overrides(sc, perturbation={"lateral_shift": [0.0, shift], "normal_offset": raise_})
    _, h = build_demonstrator_diagram(moved, duration=1.0)
    p = h.X_BT_start.translation() - np.asarray(sc.workpiece.p_BS) - [0.0, shift, raise_]
    r = np.hypot(p[1], p[2] + RADIUS)  # in the actual cylinder's frame
    assert RADIUS - r == pytest.approx(sc.demonstrator.initial_depth, abs=3e-6)
    assert abs(np.degrees(np.arcsin(p[1] / r))) > 5.0  # on the slope
