"""Numpy inference of the trained feedback models: no torch in the control loop.

Each model is rebuilt from its state_dict (as float64 arrays) with the normalisation folded
into the first and last weights, and evaluates the same equations as models.py:

    model = load_feedback("pmdrnn.pt")          # reads the checkpoint (torch) once
    state = model.initial_state()
    C, state = model.step(dF, s, u, state)      # one 50 Hz step, numpy only
    C_seq = model.rollout(dF_seq, s_seq, u_seq) # free-running over time (axis -2 of dF)

Inputs may carry leading batch dimensions: dF (..., 6), s, u (...), state (..., state_size).
"""

from __future__ import annotations

import os

import numpy as np

from drake_polish.dmp.basis import PhaseKernels
from drake_polish.feedback.config import FeedbackConfig, recurrent_shape


def _sigmoid(x):
    # tanh's form: 1 / (1 + exp(-x)) overflows (a RuntimeWarning) for x < -709, which a
    # searched input gain can reach; the two agree to rounding.
    return 0.5 + 0.5 * np.tanh(0.5 * x)


def recurrent_weights(U, config: FeedbackConfig) -> tuple:
    """gru.U (of config.recurrence's shape, config.py's recurrent_shape; ValueError otherwise) as
    gru_step takes it: (U_rz, U_h), vectors u_r, u_z (2H) and u_h (H) for the diagonal
    recurrence, the transposed matrices [U_r; U_z]^T (H, 2H) and U_h^T (H, H) for the full one."""
    U = np.asarray(U, dtype=float)
    if U.shape != recurrent_shape(config):
        raise ValueError(
            f"gru.U has shape {U.shape}, not that of a {config.recurrence} recurrence of {config.hidden_size} units"
        )
    H = config.hidden_size
    if U.ndim == 1:
        return U[: 2 * H].copy(), U[2 * H :].copy()
    return U[: 2 * H].T.copy(), U[2 * H :].T.copy()


def gru_step(xp, h, U_rz, U_h):
    """One step of the paper's GRU (layers.Gru's equations) in numpy: the input projections
    xp (..., 3H) = [W_r; W_z; W_h] x + [b_r; b_z; b_h] and the memory h (..., H) -> h' (..., H).
    U_rz, U_h: recurrent_weights (vectors: the diagonal recurrence, elementwise products)."""
    H = h.shape[-1]
    if U_rz.ndim == 1:
        rz = _sigmoid(xp[..., : 2 * H] + np.concatenate([h, h], axis=-1) * U_rz)
        r, z = rz[..., :H], rz[..., H:]
        n = np.tanh(xp[..., 2 * H :] + (r * h) * U_h)
    else:
        rz = _sigmoid(xp[..., : 2 * H] + h @ U_rz)
        r, z = rz[..., :H], rz[..., H:]
        n = np.tanh(xp[..., 2 * H :] + (r * h) @ U_h)
    return z * h + (1.0 - z) * n


class NumpyFeedback:
    """Base: the phase kernels, the state convention and the free-running rollout."""

    arch = ""
    state_size = 0

    def __init__(self, config: FeedbackConfig, params: dict):
        self.config = config
        self.kernels = PhaseKernels.evenly_in_time(config.n_basis, config.alpha_s)
        p = {k: np.asarray(v, dtype=float) for k, v in params.items()}
        self._mean, self._std, self._C_scale = p["dF_mean"], p["dF_std"], p["C_scale"]
        self._build(p)

    def _build(self, p: dict) -> None:
        raise NotImplementedError

    def initial_state(self, batch_shape=()) -> np.ndarray:
        return np.zeros(tuple(batch_shape) + (self.state_size,))

    def step(self, dF, s, u, state):
        """dF (..., 6), s, u (...), state (..., state_size) -> C (..., 3), new state."""
        raise NotImplementedError

    def rollout(self, dF, s, u) -> np.ndarray:
        """Free-running over time: dF (..., T, 6), s, u (..., T) -> C (..., T, 3)."""
        dF = np.asarray(dF, dtype=float)
        s = np.asarray(s, dtype=float)
        u = np.asarray(u, dtype=float)
        state = self.initial_state(dF.shape[:-2])
        out = np.empty(dF.shape[:-1] + (3,))
        for t in range(dF.shape[-2]):
            out[..., t, :], state = self.step(dF[..., t, :], s[..., t], u[..., t], state)
        return out

    def _fold_input(self, W, b):
        """W ((dF - mean) / std) + b == (W / std) dF + (b - W (mean / std))."""
        return W / self._std, b - W @ (self._mean / self._std)


class NumpyLinear(NumpyFeedback):
    arch = "linear"

    def _build(self, p):
        self._KT = p["K"].T.copy()

    def step(self, dF, s, u, state):
        return np.asarray(dF, dtype=float) @ self._KT, state

    def rollout(self, dF, s, u):
        return np.asarray(dF, dtype=float) @ self._KT


class NumpyPMNN(NumpyFeedback):
    arch = "pmnn"

    def _build(self, p):
        n = self.config.hidden_layers
        W0, b0 = self._fold_input(p["hidden.0.weight"], p["hidden.0.bias"])
        self._hidden = [(W0.T.copy(), b0)] + [
            (p[f"hidden.{i}.weight"].T.copy(), p[f"hidden.{i}.bias"]) for i in range(1, n)
        ]
        self._pmT, self._pmb = p["pm.linear.weight"].T.copy(), p["pm.linear.bias"]
        self._outT = (p["out.weight"] * self._C_scale[:, None]).T.copy()

    def _forward(self, dF, s, u):
        h = np.asarray(dF, dtype=float)
        for WT, b in self._hidden:
            h = _sigmoid(h @ WT + b)
        G = self.kernels.phase_modulation(s, u)
        return (G * (h @ self._pmT + self._pmb)) @ self._outT

    def step(self, dF, s, u, state):
        return self._forward(dF, s, u), state

    def rollout(self, dF, s, u):
        return self._forward(dF, s, u)  # no recurrence: parallel over time


class NumpyPMDRNN(NumpyFeedback):
    """state = [h_gru (H), C_{t-1} (3), C_{t-2} (3)], C physical.

    The GRU's recurrent weights gru.U: (3H, H) matrices (config.recurrence "full") or (3H,)
    vectors ("diagonal", elementwise products u_r o h, u_z o h, u_h o (r o h)); gru_step."""

    arch = "pmdrnn"

    def _build(self, p):
        H = self.config.hidden_size
        self.state_size = H + 6
        WF, b_in = self._fold_input(p["input_F.weight"], p["input_F.bias"])
        cs = self._C_scale
        # one product for the input layer: [dF, C_{t-1}, C_{t-2}] @ W_in^T
        W_in = np.concatenate([WF, p["input_C1.weight"] / cs, p["input_C2.weight"] / cs], axis=1)
        self._W_inT, self._b_in = W_in.T.copy(), b_in
        self._WxT, self._bx = p["gru.input.weight"].T.copy(), p["gru.input.bias"]
        self._U = recurrent_weights(p["gru.U"], self.config)
        self._hidden = [
            (p[f"hidden.{i}.weight"].T.copy(), p[f"hidden.{i}.bias"]) for i in range(self.config.hidden_layers)
        ]
        self._pmT, self._pmb = p["pm.linear.weight"].T.copy(), p["pm.linear.bias"]
        self._outT = (p["out.weight"] * cs[:, None]).T.copy()
        self._H = H

    def step(self, dF, s, u, state):
        H = self._H
        state = np.asarray(state, dtype=float)
        h = state[..., :H]
        x = np.concatenate([np.asarray(dF, dtype=float), state[..., H:]], axis=-1)
        h_in = np.tanh(x @ self._W_inT + self._b_in)
        h = gru_step(h_in @ self._WxT + self._bx, h, *self._U)
        y = h
        for WT, b in self._hidden:
            y = _sigmoid(y @ WT + b)
        G = self.kernels.phase_modulation(s, u)
        C = (G * (y @ self._pmT + self._pmb)) @ self._outT
        return C, np.concatenate([h, C, state[..., H : H + 3]], axis=-1)


NUMPY_MODELS = {cls.arch: cls for cls in (NumpyLinear, NumpyPMNN, NumpyPMDRNN)}


class NumpyOutputIntegral(NumpyFeedback):
    """Integral action beside a model's output M_t (feedback/gain_search.py's loop PIs):

        I_t = I_{t-1} + period_s e_t        C_t = M_t + diag(rate_per_s) I_t

    with the integrand e_t the model's output M_t (the method pi2_pi) or, given force_map
    (3, 6), the force error mapped into the coupling's units, e_t = force_map dF_t (the
    method pi2_fi: gain_search.normal_force_map, the coupling that statically cancels a
    normal-force error). state = [the model's own state, I (3)]. The model inside runs as it
    would alone (the PMDRNN reads back its own outputs M_{t-1}, M_{t-2}, not C), so the
    wrapper changes what the skill receives and nothing of the model. period_s is the update
    period the rates were learned at (FeedbackCoupling refuses another). No anti-windup here:
    the coupling's size and rate bounds and the force watchdog bound what a wound-up integral
    can do."""

    def __init__(self, inner: NumpyFeedback, rate_per_s, period_s: float, force_map=None):
        rate = np.asarray(rate_per_s, dtype=float)
        if rate.shape != (3,) or not np.all(np.isfinite(rate)):
            raise ValueError(f"rate_per_s must be 3 finite numbers, got {rate_per_s!r}")
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        if force_map is not None:
            force_map = np.asarray(force_map, dtype=float)
            if force_map.shape != (3, 6) or not np.all(np.isfinite(force_map)):
                raise ValueError(f"force_map must be 3 x 6 finite numbers, got {force_map!r}")
        self.inner, self.rate, self.period_s, self.force_map = inner, rate, float(period_s), force_map
        self.config, self.kernels, self.arch = inner.config, inner.kernels, inner.arch
        self.state_size = inner.state_size + 3

    def step(self, dF, s, u, state):
        n = self.inner.state_size
        state = np.asarray(state, dtype=float)
        M, inner_state = self.inner.step(dF, s, u, state[..., :n])
        e = M if self.force_map is None else np.asarray(dF, dtype=float) @ self.force_map.T
        integral = state[..., n:] + self.period_s * e
        return M + self.rate * integral, np.concatenate([inner_state, integral], axis=-1)

    def rollout(self, dF, s, u):
        M = self.inner.rollout(dF, s, u)
        e = M if self.force_map is None else np.asarray(dF, dtype=float) @ self.force_map.T
        return M + self.rate * (self.period_s * np.cumsum(e, axis=-2))


def numpy_model(config: FeedbackConfig, params: dict) -> NumpyFeedback:
    """From a state_dict's arrays (names as in models.py)."""
    return NUMPY_MODELS[config.arch](config, params)


def numpy_from_torch(model) -> NumpyFeedback:
    """The numpy twin of a torch FeedbackModel (weights copied as float64), with the integral
    action of its `output_integral` (checkpoint.py; {"rate_per_s", "period_s"[, "force_map"]}) if it has one:
    the torch module's forward is the model alone, the loop's model is this."""
    params = {k: v.detach().cpu().double().numpy() for k, v in model.state_dict().items()}
    twin = numpy_model(model.config, params)
    integral = getattr(model, "output_integral", None)
    if integral:
        twin = NumpyOutputIntegral(twin, integral["rate_per_s"], integral["period_s"], integral.get("force_map"))
    return twin


def load_feedback(path: str | os.PathLike, arch: str | None = None) -> NumpyFeedback:
    """The numpy model of a checkpoint file (see checkpoint.py); raises InputError naming
    the file if it is missing, corrupt, or (with `arch`) of another architecture.

    Reading the file uses torch once; the returned model runs on numpy only.
    """
    # Here, not at the top: checkpoint.py imports torch (~1.4 s), and the numpy inference the
    # Drake loop runs must import without it (tests/feedback/test_inference.py).
    from drake_polish.feedback.checkpoint import load_checkpoint

    return numpy_from_torch(load_checkpoint(path, arch=arch))
