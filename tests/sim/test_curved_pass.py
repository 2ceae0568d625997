"""A pass on a curved workpiece (models/scenarios/curved_convex.yaml: a 200 mm convex
cylinder, the strokes across its curvature): the demonstrator's force PI along the local
normal, the skill fitted to it replayed without feedback and under the force-PI baseline,
the removal map on the surface. Short passes (3 s: the first stroke crosses the part's
crown, its normal turning ~17 deg); docs/results.md has the 25 s figures."""

import numpy as np
import pytest

from drake_polish.dmp import load_skill
from drake_polish.scenario import load_scenario, package_path
from drake_polish.sim.closed_loop import simulate_force_pi, simulate_polishing
from drake_polish.sim.demonstrator import demonstrate_skill
from drake_polish.sim.metrics import CONTACT_THRESHOLD_N, tool_to_normal_deg

pytestmark = pytest.mark.slow
DURATION = 3.0


@pytest.fixture(scope="module")
def curved(tmp_path_factory):
    scenario = load_scenario(package_path("models/scenarios/curved_convex.yaml"))
    out = tmp_path_factory.mktemp("curved_skill")
    summary = demonstrate_skill(scenario, out, duration=DURATION, progress=False)
    return scenario, summary, load_skill(out)


def test_the_demonstrator_presses_along_the_turning_normal(curved):
    _, summary, _ = curved
    assert summary["demonstrator"]["force_rmse_n"] < 0.1  # measured 0.038 N (the plate: 0.009 at 5 s)
    assert summary["fit"]["orientation_rms_deg"] < 0.05  # the orientation DMP carries the turning tool


@pytest.fixture(scope="module")
def nominal_pass(curved):
    scenario, _, skill = curved
    return simulate_polishing(scenario, skill, duration=DURATION, progress=False)


def test_the_skill_without_feedback_tracks_the_expected_force_along_the_local_normal(nominal_pass):
    log, m = nominal_pass
    assert log["n_B"].shape == (log["t"].size, 3)
    tilt = np.degrees(np.arccos(np.clip(log["n_B"] @ log["n_B"][0], -1.0, 1.0)))
    assert tilt.max() > 10.0  # the normal does turn
    contact = log["F_n"] > CONTACT_THRESHOLD_N
    assert contact.all()
    assert m["tool_to_normal_max_deg"] < 1.0  # measured 0.16 deg
    assert m["force_rmse_n"] < 0.1  # measured 0.074 N (the 25 s pass: 0.088 N)


def test_the_removal_map_on_the_surface_keeps_its_volume_identity(nominal_pass):
    """The grid (a height field over S's xy holding the vertical depth) against Preston's
    integral k_p sum F_n v dt (the pressure-weighted slip speed): the same volume."""
    _, m = nominal_pass
    assert m["removal_volume_m3"] == pytest.approx(m["removal_preston_integral_m3"], rel=2e-3)
    assert m["removal_lost_volume_m3"] == 0.0
    assert 0.015 < m["removal_track_width_m"] < 0.03  # the felt's ~22 mm track, as on the plate


def test_the_force_pi_baseline_follows_the_tool_axis(curved):
    scenario, _, skill = curved
    log, m = simulate_force_pi(scenario, skill, duration=DURATION, progress=False)
    assert tool_to_normal_deg(log["q"], log["n_B"]).max() < 1.0
    assert m["force_rmse_n"] < 0.1  # measured 0.039 N
