"""The gain search's parameterisation (feedback/gain_search.py): a gained model's coupling is
the original's times the gains at every step, the PMDRNN's fed-back outputs included; the
update finds a known best gain on a cost of the same shape as the loop's; bad settings are
refused by name."""

import numpy as np
import pytest
import torch

from drake_polish.errors import InputError
from drake_polish.feedback.checkpoint import load_checkpoint, save_checkpoint
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.gain_search import (
    GainSearchConfig,
    clip_log_gains,
    gains_of,
    search_cost,
    with_output_gain,
)
from drake_polish.feedback.inference import load_feedback, numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.feedback.pi2 import draw_samples, pi2_cma_update


def _model(arch):
    torch.manual_seed(7)
    m = build_model(FeedbackConfig(arch=arch)).double()
    with torch.no_grad():
        if arch == "linear":
            m.K.normal_()
        else:  # weights large enough that the recurrence's inputs C_{t-1}, C_{t-2} matter
            for p in m.parameters():
                p.mul_(3.0)
    m.set_normalization([1.0, -2.0, 0.5, 0.0, 0.1, 0.0], [5.0, 5.0, 8.0, 0.2, 0.2, 0.05], [10.0, 5.0, 20.0])
    return m


def _inputs(steps=120):
    rng = np.random.default_rng(3)
    dF = rng.normal(size=(steps, 6)) * [5, 5, 8, 0.2, 0.2, 0.05]
    s = np.exp(-np.linspace(0.0, 1.0, steps))
    return dF, s, s.copy()


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_a_gained_model_is_the_original_times_its_gains(arch, tmp_path):
    m, g = _model(arch), np.array([0.5, 2.0, 7.0])
    dF, s, u = _inputs()
    C = numpy_from_torch(m).rollout(dF, s, u)
    gained = with_output_gain(m, g)
    np.testing.assert_allclose(numpy_from_torch(gained).rollout(dF, s, u), C * g, rtol=1e-10, atol=1e-12)
    with torch.no_grad():  # the torch model too, and the original is left as it was
        np.testing.assert_allclose(gained(torch.tensor(dF[None]), s[None], u[None]).numpy()[0], C * g, rtol=1e-10)
    np.testing.assert_allclose(numpy_from_torch(m).rollout(dF, s, u), C, rtol=0, atol=0)
    # a gained model is an ordinary checkpoint, which `simulate --feedback` loads
    save_checkpoint(tmp_path / "g.pt", gained, {"closed_loop": {"output_gain": g.tolist()}})
    np.testing.assert_allclose(load_feedback(tmp_path / "g.pt", arch=arch).rollout(dF, s, u), C * g, rtol=1e-6)
    assert load_checkpoint(tmp_path / "g.pt").arch == arch


def test_the_pmdrnn_reads_its_own_outputs_back():
    """Why the gain goes through C_scale: scaling the output layer alone would change what the
    network reads back, and so its trajectory (the check above would fail for it)."""
    m, g = _model("pmdrnn"), np.array([3.0, 3.0, 3.0])
    dF, s, u = _inputs()
    C = numpy_from_torch(m).rollout(dF, s, u)
    wrong = with_output_gain(m, np.ones(3))
    with torch.no_grad():
        wrong.out.weight.mul_(torch.tensor(g)[:, None])
    assert np.abs(numpy_from_torch(wrong).rollout(dF, s, u) - C * g).max() > 1e-3 * np.abs(C * g).max()


def test_the_update_finds_the_loop_gain_of_a_first_order_loop():
    """A static loop e = e0 / (1 + g L_i) per environment i (the open-loop gain L_i differing
    2x between environments), cost = the mean of e^2 + a price on gain (a stand-in for the
    noise a high gain feeds through, minimum at a known g*): the search's settings reach it."""
    config = GainSearchConfig(iterations=12)
    L, e0, price = np.array([0.5, 1.0]), np.array([2.0, 1.0]), 1e-3

    def costs_of(theta):
        g = np.exp(theta[:, 2])
        e = e0[None] / (1.0 + g[:, None] * L[None])
        return np.mean(e**2, axis=1) + price * g**2 + 0.01 * np.sum(theta[:, :2] ** 2, axis=1)

    grid = np.linspace(-2, 4, 60001)
    best = grid[np.argmin(costs_of(np.stack([0 * grid, 0 * grid, grid], axis=1)))]
    theta, Sigma = np.zeros(3), config.sigma**2 * np.eye(3)
    for j in range(config.iterations):
        samples = clip_log_gains(draw_samples(theta, Sigma, config, j), config)
        theta, Sigma, _ = pi2_cma_update(
            theta, Sigma, samples, costs_of(samples), config.kl_bound, config.cov_rate, config.sigma_min
        )
    assert abs(theta[2] - best) < 0.25, (theta, best)


def test_helpers_and_settings():
    np.testing.assert_allclose(gains_of([0.0, np.log(2.0), -np.log(4.0)]), [1.0, 2.0, 0.25])
    assert search_cost([3.0, 4.0]) == pytest.approx(12.5)
    assert clip_log_gains([[9.0, -9.0, 1.0]], GainSearchConfig()).tolist() == [[4.0, -4.0, 1.0]]
    with pytest.raises(ValueError, match="3 positive"):
        with_output_gain(_model("linear"), [1.0, 0.0, 1.0])
    for key, value in (("iterations", 0), ("samples", 1), ("sigma", 0.0), ("cov_rate", 1.5), ("seed", -1)):
        with pytest.raises(InputError, match=key):
            GainSearchConfig(**{key: value}).validate()
