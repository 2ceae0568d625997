"""The static press: hydroelastic force against depth (the felt's calibration), Newton's
third law through the F/T weld, the force-hold mode and the CLI."""

import json

import numpy as np
import pytest

from drake_polish.cli import main
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.press import CALIBRATED_DEPTH, press

DEPTHS = [0.00075, 0.001, CALIBRATED_DEPTH, 0.0015]


@pytest.fixture(scope="module")
def nominal():
    return load_scenario(NOMINAL_SCENARIO)


@pytest.fixture(scope="module")
def presses(nominal):
    return {d: press(nominal, depth=d) for d in DEPTHS}


def test_press_reaches_steady_depth(presses):
    for depth, r in presses.items():
        assert r["steady"]
        assert r["depth_mm"] == pytest.approx(1e3 * depth, abs=0.005)


def test_force_grows_with_depth_and_is_calibrated(presses):
    forces = [presses[d]["normal_force_n"] for d in DEPTHS]
    assert np.all(np.diff(forces) > 0)
    # Hydroelastic cylinder on a flat: F ~ depth^1.5 (within the mesh's resolution).
    exponent = np.polyfit(np.log(DEPTHS), np.log(forces), 1)[0]
    assert 1.3 < exponent < 1.7
    assert 20.0 <= presses[CALIBRATED_DEPTH]["normal_force_n"] <= 25.0


def test_friction_and_spindle_torque(presses, nominal):
    r = presses[CALIBRATED_DEPTH]
    mu = nominal.wheel.friction_coefficient
    assert r["friction_force_n"] == pytest.approx(mu * r["normal_force_n"], rel=1e-3)
    # The friction acts on the contact surface (the plate's), radius - depth from the axis.
    lever = nominal.wheel.radius - 1e-3 * r["depth_mm"]
    assert r["spindle_torque_nm"] == pytest.approx(r["friction_force_n"] * lever, rel=0.01)
    # The friction lies in the plate, across the spin axis (tcp x = plate x at home).
    f = r["friction_force_W"]
    assert abs(f @ r["n_B"]) < 1e-9 and abs(f[0]) < 1e-3 * np.linalg.norm(f)


def test_ft_wrench_is_contact_plus_friction(presses):
    # Newton's third law through the weld: in a static press the sensor reads exactly what
    # the environment applies to the wheel (contact force + the felt's friction).
    for r in presses.values():
        ft, expected = r["ft_wrench"], r["expected_wrench"]
        scale = np.linalg.norm(expected[:3])
        assert np.linalg.norm(ft[:3] - expected[:3]) < 0.01 * scale
        # Moments about the tcp are small (the force passes ~1 mm from it): compare on the
        # scale of the force times the wheel radius.
        assert np.linalg.norm(ft[3:] - expected[3:]) < 0.01 * scale * 0.0125
        assert ft[2] > 0  # pressing down on the plate reads fz > 0


def test_force_mode_holds_target(nominal):
    r = press(nominal, force=22.0)
    assert r["steady"]
    assert r["normal_force_n"] == pytest.approx(22.0, abs=0.05)
    assert 1.0 < r["depth_mm"] < 1.5


def test_cli_prints_one_json_line(capsys):
    assert main(["press", "--depth", "0.001", "--duration", "1"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    result = json.loads(out[0])
    assert set(result) == {"depth_mm", "normal_force_n", "friction_force_n", "spindle_torque_nm", "real_time_factor"}
    assert result["depth_mm"] == pytest.approx(1.0, abs=0.01)
    assert result["real_time_factor"] > 0


@pytest.mark.parametrize(
    "argv",
    [
        ["press", "--depth", "-0.001"],
        ["press", "--force", "0"],
        ["press", "--depth", "0.001", "--scenario", "/nonexistent.yaml"],
    ],
)
def test_cli_bad_input_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_workpiece_and_perturbation_options(nominal, presses):
    from drake_polish.sim.station import with_overrides

    base = presses[CALIBRATED_DEPTH]
    box = press(with_overrides(nominal, workpiece={"use_half_space": False}), depth=CALIBRATED_DEPTH)
    assert box["normal_force_n"] == pytest.approx(base["normal_force_n"], rel=0.01)
    # A harder felt and more friction (perturbation scales): force linear in the modulus.
    harder = press(
        with_overrides(nominal, perturbation={"modulus_scale": 1.2, "friction_scale": 1.5}), depth=CALIBRATED_DEPTH
    )
    assert harder["normal_force_n"] == pytest.approx(1.2 * base["normal_force_n"], rel=0.01)
    assert harder["friction_force_n"] == pytest.approx(
        1.5 * nominal.wheel.friction_coefficient * harder["normal_force_n"], rel=1e-3
    )
