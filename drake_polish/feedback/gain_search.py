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

With the integral on the normal-force error instead (GainSearchConfig.integrand
"normal_force", the method `pi2_fi`), 1 rate k (1/s) beside the 3 log gains:

    C_t = G M_t + k sum_{i<=t} N dF_i dt        N = diag(alpha beta) n n^T / k_eff  (3 x 6, zero on the torques)

n the workpiece's nominal normal in base, alpha, beta the DMP's position gains, k_eff the
impedance and the felt in series along n (normal_force_map; ILC's k_eff). N dF is the
coupling that cancels a normal-force error e = n . f statically: a steady C moves the DMP's
equilibrium by C / (alpha beta), an offset d along n changes the force by -k_eff d. So k is
the integral's rate on the static loop (an integral time 1 / k), and iteration 0 (k = 0) is
the paper's model; k's prior is the loop PI's (from 0, std 0.5 /s, clip [0, 5] /s).

Why: the loop PI's integrator settles where the map's output is zero, which on seeds 1 and 2
is a normal-force error the torque channels set; input gains did not learn the map's
direction (pi2_io, seed 1: no progress in 12 dimensions). An integrator on the normal force
itself settles only where that error's mean is zero, whatever the map; the map keeps the
proportional, phase-dependent part. The price: part of the result is then the integrator's,
as in the force PI, so a study of it also runs the integrator alone beside it: the method
`pi2_i` (GainSearchConfig.zero_map), the paper's model with its map zeroed and only k
searched (theta = [k]), which says what the learned map adds; and `pi2_np`
(GainSearchConfig.static_map), N itself in the linear map's place (K = N, with_static_map),
so that its z gain is a proportional gain on the normal-force error: a normal-force PI in the
coupling's slot, searched in the loop as pi2_fi is, which says what the learned map adds
beyond the normal force.

Every theta is read through its method's ThetaLayout (GainSearchConfig.layout): [log output
gains (3; none for pi2_i)] [rates (3 on the output, 1 on the normal force)] [log input gains
(6, pi2_io)]. The method, not theta's length, says which is which: pi2_fi's and pi2_np's
thetas are alike and mean different couplings.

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

INTEGRANDS = ("output", "normal_force")  # what the integral acts on: the model's output, the normal-force error
# The methods (the controllers' suffixes): the GainSearchConfig settings each is (others at their defaults).
METHODS = {
    "pi2_gain": {},
    "pi2_pi": {"integral": True},
    "pi2_io": {"integral": True, "input_gains": True},
    "pi2_fi": {"integral": True, "integrand": "normal_force"},
    "pi2_i": {"integral": True, "integrand": "normal_force", "zero_map": True},
    "pi2_np": {"integral": True, "integrand": "normal_force", "static_map": True},
}
# Their names in the pages' tables and titles.
LABELS = {
    "pi2_gain": "loop gain",
    "pi2_pi": "loop PI",
    "pi2_io": "loop PI with input gains",
    "pi2_fi": "loop PI on the normal force",
    "pi2_i": "normal-force integrator alone",
    "pi2_np": "normal-force PI, static map",
}
# The settings the methods are made of, and the gain-search command's flags that select each method.
_METHOD_SETTINGS = sorted({key for settings in METHODS.values() for key in settings})
ARGUMENTS = {
    "pi2_gain": [],
    "pi2_pi": ["--integral"],
    "pi2_io": ["--integral", "--input-gains"],
    "pi2_fi": ["--force-integral"],
    "pi2_i": ["--force-integral", "--zero-map"],
    "pi2_np": ["--force-integral", "--static-map"],
}


@dataclass(frozen=True)
class ThetaLayout:
    """Where a method's searched parameters sit in theta: [3 log output gains (none when the
    map is zeroed)] [integral rates, 1/s: 3 on the output, 1 on the normal force] [6 log input
    gains]. GainSearchConfig.layout gives a method's; every reading of theta goes through one,
    so no two methods are told apart by theta's length."""

    gains: bool = True  # the 3 log output gains (pi2_i: the map zeroed, none)
    n_rates: int = 0  # 0, 3 (on the output) or 1 (on the normal force, every axis)
    input_gains: bool = False  # the 6 log input gains (pi2_io)

    def __post_init__(self):
        if self.n_rates not in (0, 1, N_GAINS):
            raise ValueError(f"n_rates must be 0, 1 or {N_GAINS} (got {self.n_rates})")

    @property
    def size(self) -> int:
        return N_GAINS * self.gains + self.n_rates + N_INPUT_GAINS * self.input_gains

    @property
    def parts(self) -> tuple[slice, slice, slice]:
        """theta's slices: the log output gains, the integral rates, the log input gains."""
        g = N_GAINS * self.gains
        r = g + self.n_rates
        return slice(0, g), slice(g, r), slice(r, r + N_INPUT_GAINS * self.input_gains)

    def _theta(self, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.size,):
            raise ValueError(f"theta must be {self.size} numbers for this method ({self}), got shape {theta.shape}")
        return theta

    def gains_of(self, theta) -> np.ndarray:
        """(3,) the output gains exp(theta[:3]); zeros when the map is zeroed (pi2_i)."""
        return np.exp(self._theta(theta)[self.parts[0]]) if self.gains else np.zeros(N_GAINS)

    def searched_rates_of(self, theta) -> np.ndarray:
        """(n_rates,) the integral rates (1/s) as searched: 3, 1 or none."""
        return self._theta(theta)[self.parts[1]].copy()

    def rates_of(self, theta) -> np.ndarray:
        """(3,) the integral rates (1/s): theta's 3 after the gains, or its one normal-force
        rate on every axis (the integrand N dF lies along the normal); zeros without."""
        rates = self.searched_rates_of(theta)
        if self.n_rates == 0:
            return np.zeros(N_GAINS)
        return np.full(N_GAINS, rates[0]) if self.n_rates == 1 else rates

    def input_gains_of(self, theta) -> np.ndarray:
        """(6,) the input gains exp(theta[-6:]), ones without them."""
        return np.exp(self._theta(theta)[self.parts[2]]) if self.input_gains else np.ones(N_INPUT_GAINS)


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
    # What the integral acts on (INTEGRANDS): the gained output (3 rates), or the normal-force
    # error through normal_force_map (the method pi2_fi: 1 rate, the integral's std and clip).
    integrand: str = "output"
    # The control of pi2_fi (the method pi2_i): the model's map zeroed (without_map), only the
    # normal-force integral's rate searched.
    zero_map: bool = False
    # pi2_fi's second control (the method pi2_np): the static map N in the linear map's place
    # (with_static_map), its gains and the rate searched as pi2_fi's.
    static_map: bool = False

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
        check(self.integrand in INTEGRANDS, "integrand", f"one of {', '.join(INTEGRANDS)} (got {self.integrand!r})")
        check(
            self.integrand == "output" or (self.integral and not self.input_gains),
            "integrand",
            "normal_force is the integral of the method pi2_fi: with integral, without input gains",
        )
        check(not self.zero_map or self.integrand == "normal_force", "zero_map", "comes with the normal-force integral")
        check(
            not self.static_map or (self.integrand == "normal_force" and not self.zero_map),
            "static_map",
            "comes with the normal-force integral, without zero_map",
        )

    @classmethod
    def for_method(cls, method: str, **settings) -> "GainSearchConfig":
        """The settings of one of METHODS (ValueError for another), with twice the
        dimension's samples unless `settings` says otherwise."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        samples = settings.pop("samples", None)
        return cls(**METHODS[method], **settings).with_samples(samples)

    def with_samples(self, samples: int | None = None) -> "GainSearchConfig":
        """Itself with `samples` an iteration; None: twice the dimension (the rule every
        study here was run with: 6, 12, 24)."""
        self.samples = 2 * self.dimension if samples is None else int(samples)
        return self

    @property
    def method(self) -> str:
        """The controllers' suffix: <arch>_pi2_gain; <arch>_pi2_pi with integral action;
        <arch>_pi2_io with input gains too; <arch>_pi2_fi with the integral on the normal force;
        <arch>_pi2_i that integral alone; <arch>_pi2_np with the static map N as the map."""
        defaults = GainSearchConfig()
        for method, settings in METHODS.items():
            if all(getattr(self, k) == settings.get(k, getattr(defaults, k)) for k in _METHOD_SETTINGS):
                return method
        raise ValueError("no method has these settings (GainSearchConfig.validate says which is wrong)")

    @property
    def n_rates(self) -> int:
        """The integral's rates searched: 3 on the output, 1 on the normal force, 0 without."""
        return 0 if not self.integral else (N_GAINS if self.integrand == "output" else 1)

    @property
    def layout(self) -> ThetaLayout:
        return ThetaLayout(gains=not self.zero_map, n_rates=self.n_rates, input_gains=bool(self.input_gains))

    @property
    def dimension(self) -> int:
        return self.layout.size

    def initial(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta_0, Sigma_0): the paper's model (gains 1, rates 0) and the exploration."""
        var = np.empty(self.dimension)
        gains, rates, inputs = self.layout.parts
        var[gains], var[rates], var[inputs] = self.sigma**2, self.integral_sigma**2, self.sigma**2
        return np.zeros(self.dimension), np.diag(var)


# What each method searches, in words (the studies' pages and the reproduction's report).
LAWS = {
    "pi2_gain": "the log output gains of the paper's model (C = diag(gains) M(dF))",
    "pi2_pi": "the log output gains and integral rates of the paper's model (C = G M + diag(rates) int G M dt, "
    "G = diag(gains))",
    "pi2_io": "the log output gains, integral rates and log input gains of the paper's model (C = G M + "
    "diag(rates) int G M dt, M read at diag(input gains) dF)",
    "pi2_fi": "the log output gains of the paper's model and the rate of an integrator on the normal-force error "
    "(C = G M + rate int N dF dt, N = diag(alpha beta) n n^T / k_eff)",
    "pi2_i": "the rate of an integrator on the normal-force error, the paper's model's map zeroed (C = rate int N dF "
    "dt): pi2_fi's control",
    "pi2_np": "the log output gains of the static normal-force map N in the linear map's place and the rate of an "
    "integrator on the normal-force error (C = G N dF + rate int N dF dt): pi2_fi's second control",
}


def clip_log_gains(samples, config: GainSearchConfig) -> np.ndarray:
    """Samples (K, dimension) with every log gain (output and input) within +-max_log_gain
    and every integral rate within [0, max_integral_rate] (config.layout's parts)."""
    out = np.array(samples, dtype=float)
    gains, rates, inputs = config.layout.parts
    for part, low, high in (
        (gains, -config.max_log_gain, config.max_log_gain),
        (rates, 0.0, config.max_integral_rate),
        (inputs, -config.max_log_gain, config.max_log_gain),
    ):
        out[:, part] = np.clip(out[:, part], low, high)
    return out


def _modified_copy(model, change) -> object:
    """A deep copy of the torch model with change(copy) applied to it without grad."""
    import torch  # here: the numpy loop imports this module's numerics without torch

    out = copy.deepcopy(model)
    with torch.no_grad():
        change(out)
    return out


def _scaled_copy(model, gain, n: int, scale) -> object:
    """A copy of the torch model with scale(copy, gain tensor) applied to it without grad;
    gain must be n positive finite numbers (ValueError)."""
    import torch

    g = np.asarray(gain, dtype=float)
    if g.shape != (n,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f"gain must be {n} positive numbers, got {gain!r}")
    return _modified_copy(model, lambda out: scale(out, torch.as_tensor(g, dtype=out.dtype)))


def _force_map(force_map) -> np.ndarray:
    """force_map as a (3, 6) array of finite numbers (ValueError otherwise)."""
    N = np.asarray(force_map, dtype=float)
    if N.shape != (N_GAINS, N_INPUT_GAINS) or not np.all(np.isfinite(N)):
        raise ValueError(f"force_map must be 3 x 6 finite numbers, got {force_map!r}")
    return N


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


def with_output_integral(model, rate_per_s, period_s: float, force_map=None):
    """A copy of the torch FeedbackModel `model` with integral action beside its output at
    the rates (3,) 1/s (inference.NumpyOutputIntegral, the checkpoint's "output_integral"):
    on its output, or with force_map (3, 6) on force_map dF; all rates 0: the model itself,
    without an integrator."""
    rate = np.asarray(rate_per_s, dtype=float)
    if rate.shape != (N_GAINS,) or not np.all(np.isfinite(rate)) or np.any(rate < 0):
        raise ValueError(f"rate_per_s must be 3 numbers >= 0, got {rate_per_s!r}")
    integral = {"rate_per_s": rate.tolist(), "period_s": float(period_s)}
    if force_map is not None:
        integral["force_map"] = _force_map(force_map).tolist()
    out = copy.deepcopy(model)
    out.output_integral = integral if np.any(rate > 0) else None
    return out


def without_map(model):
    """A copy of the torch FeedbackModel `model` whose output is zero at every step: the linear
    map's K, a network's output layer zeroed (the PMDRNN then reads back zeros)."""
    return _modified_copy(model, lambda out: (out.K if out.arch == "linear" else out.out.weight).zero_())


def with_static_map(model, force_map):
    """A copy of the linear FeedbackModel `model` with force_map (3, 6) as its map, K = N (the
    method pi2_np): the static normal-force map in the learned map's place."""
    if model.arch != "linear":
        raise ValueError(f"the static map takes a linear map's place, not a {model.arch}'s (--archs linear)")
    N = _force_map(force_map)
    return _modified_copy(model, lambda out: out.K.copy_(out.K.new_tensor(N)))


def loop_model(model, theta, config: GainSearchConfig, period_s: float, force_map=None):
    """The torch model M with theta's output gains and (if any) integral rates and input gains,
    theta read by config's method (config.layout). The normal-force integral (pi2_fi, pi2_i,
    pi2_np) integrates force_map dF (normal_force_map), which it needs; pi2_i zeroes M's map
    (without_map), pi2_np puts force_map in the linear M's place (with_static_map)."""
    layout = config.layout
    normal_force = config.integrand == "normal_force"  # validate: only with the integral
    if normal_force and force_map is None:
        raise ValueError(f"the normal-force integral of {config.method} needs its force_map")
    if config.static_map:
        model = with_static_map(model, force_map)
    if config.zero_map:
        inner = without_map(model)
    else:
        inner = with_input_gain(model, layout.input_gains_of(theta)) if layout.input_gains else model
        inner = with_output_gain(inner, layout.gains_of(theta))
    return with_output_integral(inner, layout.rates_of(theta), period_s, force_map if normal_force else None)


def normal_force_map(alpha, beta, normal, k_eff: float) -> np.ndarray:
    """N (3, 6): the position coupling that cancels a normal-force error statically, per N.
    A steady coupling C moves the position DMP's equilibrium by C / (alpha beta) per axis
    (dmp/scheme.py: a = (alpha beta (g - y) - alpha tau v + f + C) / tau^2); an offset d of
    the commanded path along the unit normal n changes the normal force by -k_eff d (k_eff,
    N/m: the impedance and the felt in series, feedback.ilc.effective_stiffness, as ILC's
    update uses it). So an error e = n . dF[:3] (measured minus expected, > 0 pressing too
    hard) is cancelled by d = e / k_eff away from the part: C = diag(alpha beta) n e / k_eff.
    alpha, beta: the DMP's gains (their position axes are used); the torque columns are zero."""
    alpha, beta = np.asarray(alpha, float)[:N_GAINS], np.asarray(beta, float)[:N_GAINS]
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    if not k_eff > 0:
        raise ValueError(f"k_eff must be > 0, got {k_eff}")
    out = np.zeros((N_GAINS, N_INPUT_GAINS))
    out[:, :3] = np.outer(alpha * beta * n, n) / float(k_eff)
    return out


def search_cost(force_rmse_n) -> float:
    """N^2: the mean over environments of each pass's mean squared normal-force error."""
    r = np.asarray(force_rmse_n, dtype=float)
    return float(np.mean(r**2))
