"""A mesh workpiece in the station (scenario workpiece.mesh): the felt's static press on it
against the plate's, and the bad inputs a user can give."""

import subprocess
import sys

import numpy as np
import pytest

from drake_polish.scenario import load_scenario, package_path
from drake_polish.sim import surface as sf
from drake_polish.sim.press import press
from drake_polish.sim.station import with_overrides

DEPTH = 0.00125


@pytest.fixture(scope="module")
def plate_force():
    return press(load_scenario(), depth=DEPTH)["normal_force_n"]


def _press_on(tmp_path, height, spacing=(0.01, 0.001), footprint=sf.FOOTPRINT):
    """The press at DEPTH on a slab of `height`; at 1 mm the chord error (0.6 um on 200 mm)
    costs 0.07 % of the force (F ~ d^1.5), at 2 mm 0.2 %."""
    V, T = sf.slab_mesh(height, footprint=footprint, spacing=spacing)
    sf.write_obj(tmp_path / "part.obj", V, T)
    return press(with_overrides(load_scenario(), workpiece={"mesh": str(tmp_path / "part.obj")}), depth=DEPTH)


def _force_ratio(radius, convex, wheel_radius=0.0125, depth=DEPTH):
    """The force on a cylinder (its axis parallel to the wheel's) over the force on a plane
    at the same depth, from the geometry alone: Drake's hydroelastic field of a compliant
    cylinder is p = E (R_w - r) / R_w at distance r from its axis, acting along the rigid
    surface's normal; the force per width is the integral of p n_z over the surface's arc.
    (Line contact's sqrt(R_eff / R_w), 1 / R_eff = 1 / R_w +- 1 / R, is its small-depth
    limit: 0.970, 1.022, 0.840 for the three cylinders tested.)"""
    centre = wheel_radius - depth  # the wheel's axis above the surface's apex

    def force(y, z, n_z, ds):
        p = np.maximum(0.0, wheel_radius - np.hypot(y, z - centre)) / wheel_radius
        return np.sum(p * n_z * ds)

    x = np.linspace(-wheel_radius, wheel_radius, 200001)
    plane = force(x, 0.0 * x, 1.0, x[1] - x[0])
    phi = np.linspace(-0.8, 0.8, 400001)
    sign = 1.0 if convex else -1.0
    y, z = radius * np.sin(phi), sign * radius * (np.cos(phi) - 1.0)
    return force(y, z, np.cos(phi), radius * (phi[1] - phi[0])) / plane


@pytest.mark.parametrize("radius, convex", [(0.2, True), (0.3, False)])
def test_a_gently_curved_mesh_presses_like_the_plate(tmp_path, plate_force, radius, convex):
    result = _press_on(tmp_path, sf.cylinder_height(radius, convex))
    assert result["steady"]
    ratio = result["normal_force_n"] / plate_force
    assert abs(ratio - 1.0) < 0.035  # within a few %
    assert ratio == pytest.approx(_force_ratio(radius, convex), abs=0.002)


def test_a_strongly_curved_mesh_shortens_the_patch_as_line_contact_predicts(tmp_path, plate_force):
    result = _press_on(tmp_path, sf.cylinder_height(0.03, convex=True), spacing=(0.01, 0.0005), footprint=(0.06, 0.05))
    ratio = result["normal_force_n"] / plate_force
    predicted = _force_ratio(0.03, convex=True)
    assert predicted < 0.86  # 15 % below the plate's
    assert ratio == pytest.approx(predicted, abs=0.002)


def test_a_bad_mesh_exits_2_with_one_line(tmp_path):
    (tmp_path / "open.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "s.yaml").write_text("workpiece: {mesh: open.obj}\n")
    for scenario, problem in ((tmp_path / "s.yaml", "is not closed"), (tmp_path / "none.yaml", "no such")):
        run = subprocess.run(
            [sys.executable, "-m", "drake_polish.cli", "press", "--depth", "0.001", "--scenario", str(scenario)],
            capture_output=True,
            text=True,
        )
        assert run.returncode == 2
        lines = run.stderr.strip().splitlines()
        assert len(lines) == 1 and problem in lines[0]


@pytest.mark.parametrize("robot, p_BS", [("ur16e", [1.6, 0.0, 0.1]), ("ur5e", [0.95, 0.0, 0.1])])
def test_a_part_beyond_the_arm_s_reach_exits_2_with_one_line(tmp_path, robot, p_BS):
    """The UR16e reaches 0.9 m, the UR5e 0.85 m: a curved part placed beyond is one error line."""
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_polish.cli",
            "demonstrate",
            "--scenario",
            str(package_path("models/scenarios/curved_convex.yaml")),
            "--set",
            f"{{station: {{robot: {robot}}}, workpiece: {{p_BS: {p_BS}}}}}",
            "--duration",
            "1",
            "--out",
            str(tmp_path / "skill"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "out of the arm's reach" in lines[0], run.stderr
    assert not (tmp_path / "skill").exists()  # nothing written
