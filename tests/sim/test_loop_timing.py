"""The skill loop's timing: every 50 Hz system reads, computes and writes in the tick of its
sample (systems/sampling.py), the first sample is a real reading, and a configured coupling
delay is the only delay between the force and the DMP."""

import numpy as np
import pytest
import torch

from drake_polish.dmp import Skill
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import fit_skill, run_demonstration

pytestmark = pytest.mark.slow  # closed-loop passes

DURATION = 1.0


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario(NOMINAL_SCENARIO)
    demo = run_demonstration(scenario, duration=2.0, progress=False)
    dmp, expected = fit_skill(demo, scenario)
    return scenario, Skill(dmp=dmp, expected_force=expected)


def _linear(skill):
    """A stateless linear model with a cross-coupled gain, so every dF channel shows."""
    model = build_model(FeedbackConfig(arch="linear", n_basis=skill.dmp.n_basis, alpha_s=skill.dmp.alpha_s))
    with torch.no_grad():
        model.K.zero_()
        model.K[2, 2] = 0.3
        model.K[1, 1] = 0.2
    return numpy_from_torch(model)


def _model_outputs(model, log, shift=0):
    """model.step on row k - shift of the logged dF and phase, zero before the first row."""
    out = np.zeros_like(log["coupling"])
    state = model.initial_state()
    for k in range(shift, len(out)):
        j = k - shift
        out[k], state = model.step(log["dF"][j], log["phase"][j, 0], log["phase"][j, 1], state)
    return out


def test_the_first_sample_is_the_approach_reading_not_a_fake_error(setup):
    """dF[0] was -F_expected (the sensor had not sampled yet): about -23 N in F_z."""
    scenario, skill = setup
    log, m = simulate_polishing(scenario, skill, duration=DURATION, progress=False)
    assert m["approach_enabled"]
    assert np.linalg.norm(log["dF"][0]) < 1.0  # measured: 0.005 N
    assert np.abs(log["dF"][0] - log["dF"][1]).max() < 0.2  # continuous with the next sample


def test_the_coupling_of_tick_k_comes_from_the_force_of_tick_k(setup):
    scenario, skill = setup
    model = _linear(skill)
    log, _ = simulate_polishing(scenario, skill, feedback=model, duration=DURATION, progress=False)
    np.testing.assert_allclose(log["coupling"], _model_outputs(model, log), rtol=0, atol=1e-9)
    assert np.abs(log["coupling"]).max() > 1e-3  # the check is not on zeros


@pytest.mark.parametrize("n", [1, 2])
def test_a_configured_coupling_delay_is_exactly_that_many_samples(setup, n):
    scenario, skill = setup
    model = _linear(skill)
    delayed = load_scenario(data=f"skill: {{coupling_delay_samples: {n}}}", defaults=scenario)
    log, _ = simulate_polishing(delayed, skill, feedback=model, duration=DURATION, progress=False)
    np.testing.assert_allclose(log["coupling"], _model_outputs(model, log, shift=n), rtol=0, atol=1e-9)
    assert np.abs(log["coupling"]).max() > 1e-3


def test_a_duration_off_the_sample_grid_ends_on_the_last_sample_before_it():
    scenario = load_scenario(NOMINAL_SCENARIO)
    demo = run_demonstration(scenario, duration=0.51, progress=False)
    np.testing.assert_allclose(demo.t[-1], 0.5)
    assert demo.t.shape == (26,)
