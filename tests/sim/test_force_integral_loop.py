"""The normal-force integral of the method pi2_fi (feedback/gain_search.normal_force_map) in
the Drake loop: with the map's sign and scale, the integrator alone (a zero linear map)
removes a raised plate's steady normal-force error at about its rate."""

import numpy as np
import pytest
import torch

from drake_polish.dmp import Skill
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.gain_search import with_output_integral
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import fit_skill, run_demonstration
from drake_polish.sim.station import with_overrides
from drake_polish.study.gain_search import study_force_map

pytestmark = pytest.mark.slow  # closed-loop passes


def test_the_integrator_alone_removes_a_raised_plates_mean_force_error():
    scenario = load_scenario(NOMINAL_SCENARIO)
    dmp, expected = fit_skill(run_demonstration(scenario, duration=4.0, progress=False), scenario)
    skill = Skill(dmp=dmp, expected_force=expected)
    raised = with_overrides(scenario, perturbation={"normal_offset": 0.0004})  # 0.4 mm: ~1 N too much
    zero = build_model(FeedbackConfig(arch="linear", n_basis=int(dmp.n_basis), alpha_s=float(dmp.alpha_s)))
    with torch.no_grad():
        zero.K.zero_()
    rate = 2.0  # 1/s: on the static loop the error decays as exp(-2 t), to 2 % in the pass's first half
    integral = numpy_from_torch(with_output_integral(zero, [rate] * 3, 0.02, study_force_map(raised, skill)))

    def second_half_mean_error(feedback):
        log, _ = simulate_polishing(raised, skill, feedback=feedback, progress=False)
        e = log["F_n"] - log["F_n_expected"]
        return float(np.mean(e[len(e) // 2 :]))

    without, with_integral = second_half_mean_error(None), second_half_mean_error(integral)
    assert without > 0.8  # measured 1.06 N: the plate pushes back
    assert abs(with_integral) < 0.1 * without, (without, with_integral)  # measured 0.006 N
