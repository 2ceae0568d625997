"""The loop gain of a feedback model, searched in closed loop over many environments: PI2 on
the log output gains of a trained model (study/gain_search.py runs it in the Drake loop).

Why this parameterisation. Every model here is fitted on open-loop pairs (the nominal
skill's dF, the corrected demonstration's C*), so its gain dC/dF is the open-loop one: in
the loop, where its own correction shrinks dF, it settles at about C*/2 (loop gain ~1,
docs/experiments.md). DAgger with per-environment labels does not fix that: a network
learns its training environments' couplings and not the others (Part F). The gain that
would fix it is shared by all environments, so it can be learned from their average cost
without anything environment-specific to memorise, and it is 3 numbers, where PI2 works
with a handful of samples (Sutanto et al. fine-tune ~25 DMP weights; here the model's own
outputs are scaled):

    C = diag(exp(theta)) M(dF, s, u)         theta (3,): log gains, 0 is the trained model M

For the PMDRNN the gain acts after the network, which still reads its own outputs back
(C_{t-1}, C_{t-2} enter its input layer over C_scale): scaling C_scale by the gain is exactly
that, so a gained model is an ordinary checkpoint (`with_output_gain`), which `simulate
--feedback` loads. For PMNN the same; the linear map's rows K are scaled.

With integral action (GainSearchConfig.integral, the method `pi2_pi`), 3 more parameters:
the rates k (1/s) of an integrator on the gained output,

    C_t = G M_t + diag(k) sum_{i<=t} G M_i dt        G = diag(exp(theta[:3])), k = theta[3:]

Why: the linear map with its learned gain tracked the held-out environments at 0.46 N with a
steady mean error of -0.3 N, what proportional action leaves and integral action removes
(docs/experiments.md Part F). k is searched in 1/s, not in log, so that iteration 0 (k = 0)
is the paper's model; samples below 0 are clipped to 0. The integrator acts outside the
model (inference.NumpyOutputIntegral; the checkpoint's meta "output_integral").

With input gains as well (GainSearchConfig.input_gains, the method `pi2_io`), 6 more: log
gains on the model's input channels, the model then reading diag(exp(phi)) dF:

    theta = [log output gains (3), rates (3), phi (6)]    C = PI of M(diag(exp(phi)) dF)

Why: an integrator on a map's output settles where the map's output is zero, K dF = 0, which
is dF_z = 0 only for a map of the normal force; the paper's least-squares maps of 6 training
environments put large weights on the torques (seed 1's C_z: -299 on t_z) and the tangential
force, and there the pass settles at a normal-force error the other channels set (Part F).
An input gain can take a channel out of the map (phi -> -4: x0.02) or weigh it up. For the
networks it is their input standardisation (dF_mean / g, dF_std / g), so one parameterisation
serves every arch.

The cost of a gain is the mean over the training environments of each pass's squared force
RMSE (N^2, metrics.force_rmse_n: the mean squared normal-force error); a pass the watchdog
stopped keeps its retracted, forceless samples, which count. The update is PI2-CMA with the KL bound
(pi2.pi2_cma_update); samples are drawn per (seed, iteration) (pi2.draw_samples).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from drake_polish.errors import InputError

N_GAINS = 3  # one per component of the coupling C (base frame x, y, z)
N_INPUT_GAINS = 6  # one per channel of dF (f_x, f_y, f_z, tau_x, tau_y, tau_z)

# The methods (the controllers' suffixes): what each searches, as (integral, input_gains).
METHODS = {"pi2_gain": (False, False), "pi2_pi": (True, False), "pi2_io": (True, True)}
# Their names in the pages' tables and titles.
LABELS = {"pi2_gain": "loop gain", "pi2_pi": "loop PI", "pi2_io": "loop PI with input gains"}


@dataclass
class GainSearchConfig:
    """Settings chosen before any study ran on them. The probe that motivated the search
    scaled a 19-episode linear map by 1, 3 and 10 on two training environments (2.64 ->
    1.50 -> 0.56 N and 1.78 -> 1.14 -> 0.48 N), so the useful gains span a decade: the
    exploration starts at a std of 1 in log gain (x2.7) per axis, floored at 0.05 (5 %);
    6 samples an iteration (twice the dimension), 3 iterations."""

    iterations: int = 3
    samples: int = 6
    sigma: float = 1.0  # initial std of each log gain
    sigma_min: float = 0.05  # its floor
    kl_bound: float = 1.0  # nats (pi2.kl_weights)
    cov_rate: float = 0.5  # as Pi2Config's
    max_log_gain: float = 4.0  # |theta| clipped here (x55): beyond, the loop is far past any useful gain
    seed: int = 0
    # Integral action (the method pi2_pi): 3 rates k (1/s) searched beside the log gains,
    # from 0 with a std of 0.5 /s (an integral time of ~2 s: twice the DMP's own lag
    # tau / sqrt(alpha beta) = 1.04 s, where a PI around a critically damped lag keeps its
    # phase margin), clipped to [0, max_integral_rate].
    integral: bool = False
    integral_sigma: float = 0.5  # 1/s
    max_integral_rate: float = 5.0  # 1/s
    # Input gains (the method pi2_io, with the integral): 6 log gains on dF's channels from 0
    # with the output gains' std and clip.
    input_gains: bool = False

    def validate(self, source="gain search config") -> None:
        def check(ok, key, problem):
            if not ok:
                raise InputError(source, problem, key=key)

        check(int(self.iterations) >= 1, "iterations", f"must be >= 1 (got {self.iterations})")
        check(int(self.samples) >= 2, "samples", f"must be >= 2 (got {self.samples})")
        check(self.sigma > 0 and self.sigma_min > 0, "sigma", "the exploration's stds must be > 0")
        check(self.kl_bound > 0, "kl_bound", "must be > 0")
        check(0 < self.cov_rate <= 1, "cov_rate", "must be in (0, 1]")
        check(self.max_log_gain > 0, "max_log_gain", "must be > 0")
        check(int(self.seed) >= 0, "seed", "must be >= 0")
        check(self.integral_sigma > 0, "integral_sigma", "must be > 0")
        check(self.max_integral_rate > 0, "max_integral_rate", "must be > 0")
        check(self.integral or not self.input_gains, "input_gains", "come with the integral (the method pi2_io)")

    @classmethod
    def for_method(cls, method: str, **settings) -> "GainSearchConfig":
        """The settings of one of METHODS (ValueError for another), with twice the
        dimension's samples unless `settings` says otherwise."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        integral, input_gains = METHODS[method]
        samples = settings.pop("samples", None)
        return cls(integral=integral, input_gains=input_gains, **settings).with_samples(samples)

    def with_samples(self, samples: int | None = None) -> "GainSearchConfig":
        """Itself with `samples` an iteration; None: twice the dimension (the rule every
        study here was run with: 6, 12, 24)."""
        self.samples = 2 * self.dimension if samples is None else int(samples)
        return self

    @property
    def method(self) -> str:
        """The controllers' suffix: <arch>_pi2_gain; <arch>_pi2_pi with integral action;
        <arch>_pi2_io with input gains too."""
        flags = (bool(self.integral), bool(self.input_gains))
        for method, its in METHODS.items():
            if its == flags:
                return method
        raise ValueError("input gains come with the integral (the method pi2_io)")

    @property
    def dimension(self) -> int:
        return N_GAINS + N_GAINS * bool(self.integral) + N_INPUT_GAINS * bool(self.input_gains)

    def initial(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta_0, Sigma_0): the paper's model (gains 1, rates 0) and the exploration."""
        var = [self.sigma**2] * N_GAINS + ([self.integral_sigma**2] * N_GAINS if self.integral else [])
        var += [self.sigma**2] * N_INPUT_GAINS if self.input_gains else []
        return np.zeros(self.dimension), np.diag(var)


# What each method searches, in words (the studies' pages and the reproduction's report).
LAWS = {
    "pi2_gain": "the log output gains of the paper's model (C = diag(gains) M(dF))",
    "pi2_pi": "the log output gains and integral rates of the paper's model (C = G M + diag(rates) int G M dt, "
    "G = diag(gains))",
    "pi2_io": "the log output gains, integral rates and log input gains of the paper's model (C = G M + "
    "diag(rates) int G M dt, M read at diag(input gains) dF)",
}

SHAPES = (N_GAINS, 2 * N_GAINS, 2 * N_GAINS + N_INPUT_GAINS)  # theta's lengths: gain, PI, PI with inputs


def _theta(theta) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 1 or theta.shape[0] not in SHAPES:
        raise ValueError(f"theta must have one of the lengths {SHAPES}, got shape {theta.shape}")
    return theta


def gains_of(theta) -> np.ndarray:
    """(3,) the output gains exp(theta[:3])."""
    return np.exp(_theta(theta)[:N_GAINS])


def rates_of(theta) -> np.ndarray:
    """(3,) the integral rates theta[3:6] (1/s), zeros for a gain-only theta."""
    theta = _theta(theta)
    return theta[N_GAINS : 2 * N_GAINS].copy() if theta.shape[0] > N_GAINS else np.zeros(N_GAINS)


def input_gains_of(theta) -> np.ndarray:
    """(6,) the input gains exp(theta[6:12]), ones without them."""
    theta = _theta(theta)
    return np.exp(theta[2 * N_GAINS :]) if theta.shape[0] == SHAPES[2] else np.ones(N_INPUT_GAINS)


def clip_log_gains(samples, config: GainSearchConfig) -> np.ndarray:
    """Samples (K, dimension) with every log gain (output and input) within +-max_log_gain
    and every integral rate within [0, max_integral_rate]."""
    out = np.array(samples, dtype=float)
    out[:, :N_GAINS] = np.clip(out[:, :N_GAINS], -config.max_log_gain, config.max_log_gain)
    out[:, N_GAINS : 2 * N_GAINS] = np.clip(out[:, N_GAINS : 2 * N_GAINS], 0.0, config.max_integral_rate)
    out[:, 2 * N_GAINS :] = np.clip(out[:, 2 * N_GAINS :], -config.max_log_gain, config.max_log_gain)
    return out


def _scaled_copy(model, gain, n: int, scale) -> object:
    """A copy of the torch model with scale(copy, gain tensor) applied to it without grad;
    gain must be n positive finite numbers (ValueError)."""
    import torch  # here: the numpy loop imports this module's numerics without torch

    g = np.asarray(gain, dtype=float)
    if g.shape != (n,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f"gain must be {n} positive numbers, got {gain!r}")
    out = copy.deepcopy(model)
    with torch.no_grad():
        scale(out, torch.as_tensor(g, dtype=out.dtype))
    return out


def with_output_gain(model, gain):
    """A copy of the torch FeedbackModel `model` whose output C is diag(gain) times the
    original's at every step (PMDRNN: with the same internal trajectory, its fed-back
    C_{t-1}, C_{t-2} being read over the scaled C_scale)."""

    def scale(out, g):
        if out.arch == "linear":
            out.K.mul_(g[:, None])
        else:
            out.C_scale.mul_(g)

    return _scaled_copy(model, gain, N_GAINS, scale)


def with_input_gain(model, gain):
    """A copy of the torch FeedbackModel `model` that reads diag(gain) dF where it read dF
    (gain (6,) > 0): the linear map's columns K scaled, a network's standardisation
    (dF - mean) / std turned into (gain dF - mean) / std = (dF - mean / gain) / (std / gain)."""

    def scale(out, g):
        if out.arch == "linear":
            out.K.mul_(g[None, :])
        else:
            out.dF_mean.div_(g)
            out.dF_std.div_(g)

    return _scaled_copy(model, gain, N_INPUT_GAINS, scale)


def with_output_integral(model, rate_per_s, period_s: float):
    """A copy of the torch FeedbackModel `model` with integral action on its output at the
    rates (3,) 1/s (inference.NumpyOutputIntegral, the checkpoint's "output_integral"); all
    rates 0: the model itself, without an integrator."""
    rate = np.asarray(rate_per_s, dtype=float)
    if rate.shape != (N_GAINS,) or not np.all(np.isfinite(rate)) or np.any(rate < 0):
        raise ValueError(f"rate_per_s must be 3 numbers >= 0, got {rate_per_s!r}")
    out = copy.deepcopy(model)
    out.output_integral = {"rate_per_s": rate.tolist(), "period_s": float(period_s)} if np.any(rate > 0) else None
    return out


def loop_model(model, theta, period_s: float):
    """The torch model M with theta's output gains and (if any) integral rates and input gains."""
    inner = with_input_gain(model, input_gains_of(theta)) if len(theta) == SHAPES[2] else model
    return with_output_integral(with_output_gain(inner, gains_of(theta)), rates_of(theta), period_s)


def search_cost(force_rmse_n) -> float:
    """N^2: the mean over environments of each pass's mean squared normal-force error."""
    r = np.asarray(force_rmse_n, dtype=float)
    return float(np.mean(r**2))
