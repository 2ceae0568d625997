"""PI2's update (feedback/pi2.py): the KL-bounded weights, convergence on a quadratic cost,
the covariance floor, and the parameterisation's offset."""

import numpy as np
import pytest

from drake_polish.dmp.basis import PhaseKernels, phase
from drake_polish.feedback.pi2 import Pi2Config, draw_samples, kl_weights, offset_of_weights, pi2_update


def _kl(w):
    return float(np.sum(w * np.log(w * len(w))))


def test_weights_stay_within_the_kl_bound():
    costs = np.array([3.0, 1.0, 2.0, 10.0, 1.5, 4.0, 8.0, 2.5])
    for bound in (0.05, 0.3, 1.0):
        w = kl_weights(costs, bound)
        assert w.sum() == pytest.approx(1.0) and _kl(w) <= bound + 1e-6
        assert _kl(w) == pytest.approx(bound, abs=1e-3)  # the greediest allowed
        assert np.argmax(w) == 1 and np.all(np.diff(w[np.argsort(costs)]) <= 1e-12)  # cheaper weighs more
    assert np.allclose(kl_weights(np.ones(5), 0.5), 0.2)  # equal costs: uniform
    greedy = kl_weights(costs, 10.0)  # above log K: the best sample alone
    assert greedy[1] > 0.999


def test_update_converges_on_a_quadratic_cost_and_keeps_the_floor():
    """15 iterations of 8 samples in 4 dimensions take the mean to within 0.2 of the
    distance it started at (median over 5 seeds; 0.04-0.32 each, measured)."""
    target = np.array([0.8, -0.5, 0.3, 1.2])
    ratios = []
    for seed in range(5):
        config = Pi2Config(samples=8, n_basis=4, sigma_m=1.0, sigma_min_m=1e-3, kl_bound=1.0, seed=seed)
        theta, Sigma = np.zeros(4), np.eye(4)
        for j in range(15):
            samples = draw_samples(theta, Sigma, config, j)
            costs = np.sum((samples - target) ** 2, axis=1)
            theta, Sigma, _ = pi2_update(theta, Sigma, samples, costs, config)
            assert np.linalg.eigvalsh(Sigma).min() >= config.sigma_min_m**2 * (1 - 1e-9)
        ratios.append(np.linalg.norm(theta - target) / np.linalg.norm(target))
    assert np.median(ratios) < 0.2, ratios
    np.testing.assert_array_equal(draw_samples(theta, Sigma, config, 3), draw_samples(theta, Sigma, config, 3))


def test_the_offset_is_the_normalised_kernel_sum_ramped_in():
    t = np.linspace(0.0, 5.0, 251)
    s = phase(t, 5.0, 1.0)
    kernels = PhaseKernels.evenly_in_time(6, 1.0)
    dy = offset_of_weights(kernels, t, s, np.full(6, 2e-4), ramp_s=0.5)
    assert dy[0] == 0.0 and np.allclose(dy[t >= 0.5], 2e-4)  # a constant weight: a constant offset
    dy = offset_of_weights(kernels, t, s, np.eye(6)[0] * 1e-3, ramp_s=0.5)
    assert np.argmax(dy) < np.argmax(offset_of_weights(kernels, t, s, np.eye(6)[5] * 1e-3, ramp_s=0.5))
