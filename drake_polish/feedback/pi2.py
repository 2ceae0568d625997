"""PI2 over a low-dimensional parameterisation of one environment's coupling: the
reinforcement-learning expert of DAgger's labels "pi2" (study/pi2.py runs it in the loop).

The parameterisation (Sutanto et al.'s fine-tune acts on a DMP's ~25 forcing-term weights;
here the same idea on the skill's own phase kernels): an offset of the commanded path
along the plate normal n,

    dy(s) = ramp(t) * sum_i theta_i psi_i(s) / sum_i psi_i(s)        (m; theta in R^M)
    C     = coupling_of_offset(dmp, t, dy n)                          (ilc.py: the DMP's exact inverse)

with psi the skill's phase kernels (PhaseKernels.evenly_in_time, M = n_basis) and ILC's
start ramp. The cost of a pass is its mean squared normal-force error (N^2).

The update, episode-based PI2 with covariance adaptation (Stulp and Sigaud, ICML 2012,
"PI2-CMA"; Theodorou, Buchli, Schaal, JMLR 2010): K samples theta_k ~ N(theta, Sigma), their
costs J_k, weights P_k proportional to exp(-(J_k - min J) / (eta (max J - min J))), then
theta <- sum_k P_k theta_k and Sigma <- sum_k P_k (theta_k - theta)(theta_k - theta)^T (the
old mean), taken in at the rate cov_rate and floored at sigma_min^2 I. The temperature eta is the smallest for which the
weights stay within `kl_bound` nats of uniform (KL(P || 1/K), by bisection), the KL bound
of Sutanto et al.'s PI2: no single lucky sample takes the whole update. Model-free, where
ILC uses the force response's stiffness k_eff: the price is K passes an iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_polish.dmp.basis import PhaseKernels
from drake_polish.errors import InputError
from drake_polish.feedback.ilc import coupling_of_offset, force_error, start_ramp


@dataclass
class Pi2Config:
    """Settings chosen before any study ran on them: the perturbations' normal offsets are
    up to ~1 mm (datasets.py), so the weights start at 0 (the nominal skill) with 0.5 mm of
    exploration each; 8 samples an iteration, 4 iterations (34 passes an environment with
    the nominal and the final one)."""

    iterations: int = 4
    samples: int = 8
    n_basis: int = 10
    sigma_m: float = 5e-4  # the exploration's initial std per weight (m)
    sigma_min_m: float = 5e-5  # its floor (m)
    kl_bound: float = 1.0  # nats; log(samples) would allow the best sample alone
    # the covariance moves this share of the way to the samples' weighted one per iteration:
    # the full step (1.0) collapses it within a few iterations at 8 samples (measured on a
    # quadratic cost in 4 dimensions, tests/feedback/test_pi2.py), as CMA-ES's rates avoid
    cov_rate: float = 0.5
    ramp_s: float = 0.5  # s, as ILC's
    seed: int = 0

    def validate(self, source="pi2 config") -> None:
        def check(ok, key, problem):
            if not ok:
                raise InputError(source, problem, key=key)

        check(int(self.iterations) >= 1, "iterations", "must be >= 1")
        check(int(self.samples) >= 2, "samples", "must be >= 2")
        check(int(self.n_basis) >= 2, "n_basis", "must be >= 2")
        check(self.sigma_m > 0 and self.sigma_min_m > 0, "sigma_m", "the exploration's stds must be > 0")
        check(self.kl_bound > 0, "kl_bound", "must be > 0")
        check(0 < self.cov_rate <= 1, "cov_rate", "must be in (0, 1]")


def kl_weights(costs: np.ndarray, kl_bound: float) -> np.ndarray:
    """(K,) the samples' weights: exp(-(J - min) / (eta (max - min))) normalised, eta the
    smallest (greediest) temperature whose weights are within kl_bound of uniform."""
    J = np.asarray(costs, dtype=float)
    K = J.shape[0]
    span = float(J.max() - J.min())
    if span <= 0.0:
        return np.full(K, 1.0 / K)
    z = (J - J.min()) / span

    def weights(eta):
        w = np.exp(-z / eta)
        return w / w.sum()

    def kl(w):
        nz = w > 0
        return float(np.sum(w[nz] * np.log(w[nz] * K)))

    lo, hi = -6.0, 6.0  # log10 eta; KL falls as eta rises
    if kl(weights(10.0**lo)) <= kl_bound:
        return weights(10.0**lo)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if kl(weights(10.0**mid)) > kl_bound:
            lo = mid
        else:
            hi = mid
    return weights(10.0**hi)


def pi2_update(theta, Sigma, samples, costs, config: Pi2Config):
    """(theta', Sigma', weights) from one iteration's samples (K, M) and costs (K,)."""
    return pi2_cma_update(theta, Sigma, samples, costs, config.kl_bound, config.cov_rate, config.sigma_min_m)


def pi2_cma_update(theta, Sigma, samples, costs, kl_bound: float, cov_rate: float, sigma_min: float):
    """The update of any parameterisation (the module docstring's): (theta', Sigma', weights),
    the covariance floored at sigma_min^2 I (sigma_min in theta's units)."""
    theta = np.asarray(theta, dtype=float)
    samples = np.asarray(samples, dtype=float)
    w = kl_weights(costs, kl_bound)
    new = w @ samples
    d = samples - theta[None, :]
    cov = (1.0 - cov_rate) * np.asarray(Sigma, dtype=float) + cov_rate * ((w[:, None] * d).T @ d)
    floor = sigma_min**2
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    cov = (vecs * np.maximum(vals, floor)) @ vecs.T
    return new, cov, w


def draw_samples(theta, Sigma, config, iteration: int) -> np.ndarray:
    """(K, M) theta_k ~ N(theta, Sigma), reproducible per (seed, iteration); config: a Pi2Config
    or any settings with seed and samples."""
    rng = np.random.default_rng([int(config.seed), int(iteration)])
    return rng.multivariate_normal(np.asarray(theta, float), np.asarray(Sigma, float), size=int(config.samples))


def offset_of_weights(kernels: PhaseKernels, t: np.ndarray, s: np.ndarray, theta, ramp_s: float) -> np.ndarray:
    """(n,) dy(s) along n, m."""
    return start_ramp(np.asarray(t, float), ramp_s) * (kernels.normalized(np.asarray(s, float)) @ np.asarray(theta))


def coupling_of_weights(dmp, kernels, t, s, theta, n_B, ramp_s: float) -> np.ndarray:
    """(n, 3) the coupling that moves the skill's commanded path by dy(s) n (n_B (3,) or (n, 3))."""
    dy = offset_of_weights(kernels, t, s, theta, ramp_s)[:, None] * np.asarray(n_B, dtype=float)
    return coupling_of_offset(dmp, np.asarray(t, float), dy)


def cost(F_n: np.ndarray, F_n_expected: np.ndarray) -> float:
    """N^2: the pass's mean squared normal-force error (samples before the sensor's first reading left out)."""
    e = force_error(F_n, F_n_expected)
    return float(np.mean(e**2))
