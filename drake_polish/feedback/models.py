"""The feedback models: C = model(dF, s, u [, C_{t-1}, C_{t-2}]), in torch.

- PMDRNN (the paper's, section IV, Fig. 3):
      h_in  = tanh(W_F dF_t + W_C1 C_{t-1} + W_C2 C_{t-2} + b_in)
      h_gru = GRU(h_in, h_gru_{t-1})                       (eqs. 12-15, layers.Gru)
              recurrent weights full (U_r, U_z, U_h (H, H), the equations as written) or,
              with FeedbackConfig.recurrence "diagonal", vectors (H) acting elementwise:
              the diagonal recurrent network the paper cites (each unit feeds back only
              to itself)
      h_i   = sigmoid(W_i h_{i-1} + b_i), i = 1..L          (regular hidden layers)
      h_pm  = G(s, u) (.) (W_pm h_L + b_pm)                  (eq. 16)
      C     = w_C^T h_pm
- PMNN (Sutanto et al., the baseline): h_1 = sigmoid(W_1 dF_t + b_1), ... h_L, then the same
  phase-modulated layer and output.
- LinearFeedback (Pastor et al.'s hand-designed form): C = K dF, K fitted by least squares.

Decisions where the paper is silent:
- One network for all three outputs (C in R^3), for PMNN and PMDRNN alike. The PMDRNN input
  layer takes the whole previous outputs C_{t-1}, C_{t-2} (W_C1, W_C2 are matrices), which
  presumes one network producing all of C; PMNN is built the same way so the comparison
  isolates the recurrence (Sutanto's code trains one PMNN per output dimension instead).
  w_C is then a (3, N) matrix, without bias (so u = 0 gives C = 0 exactly).
- N (phase-modulated layer size) = the DMP's number of kernels M, with the DMP's kernels.
- Normalisation: dF is standardised, (dF - mean) / std (std per channel or per group of
  forces and torques, TrainingConfig.input_scale), and the network works
  with C / C_scale (C_scale: per-channel RMS of the training targets; no offset, so C = 0
  stays representable at u = 0). Both are buffers of the model, fitted from the training
  set, so the model maps physical dF to physical C. They are only a reparametrisation of
  W_F, b_in, W_C1, W_C2 and w_C (numpy inference folds them in).

Interface (all models):
    model(dF, s, u, C_teacher=None, G=None) -> C       sequence form
        dF (B, T, 6) N / N m [fx, fy, fz, tx, ty, tz], s, u (B, T), C (B, T, 3).
        C_teacher (B, T, 3): the target sequence; PMDRNN then reads C_{t-1}, C_{t-2} from
        it (teacher forcing; zero before the start). Without it PMDRNN runs free, feeding
        back its own outputs. G (B, T, N) may be passed precomputed.
    model.initial_state(batch_shape) -> state (..., state_size)
    model.step(dF, s, u, state) -> (C, state)          one 50 Hz step, explicit state
    model.step_modulated(dF, G, state) -> (C, state)   the same on tensors, G (B, N) given
        PMDRNN state = [h_gru (H), C_{t-1} (3), C_{t-2} (3)], C in physical units; the
        other models have state_size 0.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from drake_polish.dmp.basis import PhaseKernels
from drake_polish.feedback.config import FeedbackConfig, recurrent_shape
from drake_polish.feedback.layers import Gru, PhaseModulatedLayer, phase_modulation

N_INPUT = 6  # dF = [fx, fy, fz, tx, ty, tz]
N_OUTPUT = 3  # position coupling term


class FeedbackModel(nn.Module):
    """Common part: config, phase kernels, normalisation buffers, the step/sequence interface."""

    arch = ""
    state_size = 0

    def __init__(self, config: FeedbackConfig):
        super().__init__()
        self.config = config
        self.kernels = PhaseKernels.evenly_in_time(config.n_basis, config.alpha_s)
        self.register_buffer("dF_mean", torch.zeros(N_INPUT))
        self.register_buffer("dF_std", torch.ones(N_INPUT))
        self.register_buffer("C_scale", torch.ones(N_OUTPUT))
        self.compiled = True  # sequence forward with the numba GRU recurrence

    @property
    def dtype(self) -> torch.dtype:
        return self.C_scale.dtype

    def set_normalization(self, dF_mean, dF_std, C_scale) -> None:
        with torch.no_grad():
            self.dF_mean.copy_(torch.as_tensor(np.asarray(dF_mean), dtype=self.dtype))
            self.dF_std.copy_(torch.as_tensor(np.asarray(dF_std), dtype=self.dtype))
            self.C_scale.copy_(torch.as_tensor(np.asarray(C_scale), dtype=self.dtype))

    def phase_modulation(self, s, u) -> torch.Tensor:
        return phase_modulation(self.kernels, s, u, dtype=self.dtype)

    def initial_state(self, batch_shape=()) -> torch.Tensor:
        return torch.zeros(*batch_shape, self.state_size, dtype=self.dtype)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def _inputs(self, dF, G, s, u):
        dF = torch.as_tensor(dF, dtype=self.dtype)
        if G is None:
            G = self.phase_modulation(s, u)
        return dF, G

    def step(self, dF, s, u, state):
        dF, G = self._inputs(dF, None, s, u)
        return self.step_modulated(dF, G, torch.as_tensor(state, dtype=self.dtype))

    def step_modulated(self, dF, G, state):
        raise NotImplementedError


class PMNN(FeedbackModel):
    """Phase-modulated neural network: feed-forward sigmoid stack -> phase layer -> C."""

    arch = "pmnn"

    def __init__(self, config: FeedbackConfig):
        super().__init__(config)
        H, L = config.hidden_size, config.hidden_layers
        sizes = [N_INPUT] + [H] * L
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.pm = PhaseModulatedLayer(H, config.n_basis)
        self.out = nn.Linear(config.n_basis, N_OUTPUT, bias=False)

    def _core(self, dF, G):
        h = (dF - self.dF_mean) / self.dF_std
        for layer in self.hidden:
            h = torch.sigmoid(layer(h))
        return self.out(self.pm(h, G)) * self.C_scale

    def forward(self, dF, s=None, u=None, C_teacher=None, G=None):
        dF, G = self._inputs(dF, G, s, u)
        return self._core(dF, G)

    def step_modulated(self, dF, G, state):
        return self._core(dF, G), state


class PMDRNN(FeedbackModel):
    """Phase-modulated diagonal recurrent neural network (the paper's model and name; its GRU's
    recurrent weights are full matrices by default, as its equations write them, and vectors
    with config.recurrence "diagonal": gru.U (3H, H) or (3H,))."""

    arch = "pmdrnn"

    def __init__(self, config: FeedbackConfig):
        super().__init__(config)
        H, L = config.hidden_size, config.hidden_layers
        self.state_size = H + 2 * N_OUTPUT
        self.input_F = nn.Linear(N_INPUT, H)  # W_F, b_input
        self.input_C1 = nn.Linear(N_OUTPUT, H, bias=False)  # W_C1
        self.input_C2 = nn.Linear(N_OUTPUT, H, bias=False)  # W_C2
        self.gru = Gru(H, H, diagonal=len(recurrent_shape(config)) == 1)
        self.hidden = nn.ModuleList(nn.Linear(H, H) for _ in range(L))
        self.pm = PhaseModulatedLayer(H, config.n_basis)
        self.out = nn.Linear(config.n_basis, N_OUTPUT, bias=False)

    def _input_layer(self, dF, C1, C2):
        """Physical dF, C_{t-1}, C_{t-2} -> h_in."""
        x = (dF - self.dF_mean) / self.dF_std
        return torch.tanh(self.input_F(x) + self.input_C1(C1 / self.C_scale) + self.input_C2(C2 / self.C_scale))

    def _head(self, h, G):
        for layer in self.hidden:
            h = torch.sigmoid(layer(h))
        return self.out(self.pm(h, G)) * self.C_scale

    def forward(self, dF, s=None, u=None, C_teacher=None, G=None):
        dF, G = self._inputs(dF, G, s, u)
        if C_teacher is None:
            return self._free_running(dF, G)
        C = torch.as_tensor(C_teacher, dtype=self.dtype)
        zero = torch.zeros_like(C[:, :1])
        C1 = torch.cat([zero, C[:, :-1]], dim=1)  # C_{t-1}, zero before the start
        C2 = torch.cat([zero, zero, C[:, :-2]], dim=1)[:, : C.shape[1]]
        h_in = self._input_layer(dF, C1, C2)
        h0 = torch.zeros(dF.shape[0], self.config.hidden_size, dtype=self.dtype)
        return self._head(self.gru(h_in, h0, compiled=self.compiled), G)

    def _free_running(self, dF, G):
        B, T = dF.shape[:2]
        state = self.initial_state((B,))
        out = []
        for t in range(T):
            C, state = self.step_modulated(dF[:, t], G[:, t], state)
            out.append(C)
        return torch.stack(out, dim=1)

    def step_modulated(self, dF, G, state):
        H = self.config.hidden_size
        h, C1, C2 = state[..., :H], state[..., H : H + 3], state[..., H + 3 :]
        h = self.gru.cell(self._input_layer(dF, C1, C2), h)
        C = self._head(h, G)
        return C, torch.cat([h, C, C1], dim=-1)


class LinearFeedback(FeedbackModel):
    """C = K dF (Pastor et al.), K (3, 6) fitted by least squares (fit_least_squares).

    Not phase-modulated and without offset, so dF = 0 gives C = 0.
    """

    arch = "linear"

    def __init__(self, config: FeedbackConfig):
        super().__init__(config)
        self.K = nn.Parameter(torch.zeros(N_OUTPUT, N_INPUT))

    def forward(self, dF, s=None, u=None, C_teacher=None, G=None):
        return torch.as_tensor(dF, dtype=self.dtype) @ self.K.T

    def step_modulated(self, dF, G, state):
        return self.forward(dF), state

    def fit_least_squares(self, dF: np.ndarray, C: np.ndarray, ridge: float = 1e-9) -> None:
        """dF (n, 6), C (n, 3): K = argmin sum |C - K dF|^2 + ridge * trace(dF^T dF) / 6 |K|^2."""
        dF = np.asarray(dF, dtype=float)
        C = np.asarray(C, dtype=float)
        A = dF.T @ dF
        A += ridge * np.trace(A) / A.shape[0] * np.eye(A.shape[0])
        K = np.linalg.solve(A, dF.T @ C).T
        with torch.no_grad():
            self.K.copy_(torch.as_tensor(K, dtype=self.dtype))


MODELS = {cls.arch: cls for cls in (LinearFeedback, PMNN, PMDRNN)}


def build_model(config: FeedbackConfig) -> FeedbackModel:
    """A freshly initialised model of config.arch (uses torch's global RNG)."""
    return MODELS[config.arch](config)


def expected_parameter_count(config: FeedbackConfig) -> int:
    """The documented number of trained parameters, from the equations above.

    PMDRNN: input layer 6H + 3H + 3H + H; GRU 3 (H H + H H + H) (recurrence "diagonal":
    3 (H H + H + H), the recurrent weights vectors); L hidden (H H + H); phase layer H N + N;
    output 3 N.  PMNN: (6H + H) + (L-1)(H H + H) + H N + N + 3 N.  Linear: 18.
    With the paper's sizes (H 20, N 50): PMDRNN 4340 (diagonal 3200), PMNN 2180.
    """
    H, L, N = config.hidden_size, config.hidden_layers, config.n_basis
    head = H * N + N + N_OUTPUT * N
    if config.arch == "pmdrnn":
        recurrent = H if config.recurrence == "diagonal" else H * H  # per gate
        return (N_INPUT * H + 2 * N_OUTPUT * H + H) + 3 * (H * H + recurrent + H) + L * (H * H + H) + head
    if config.arch == "pmnn":
        return (N_INPUT * H + H) + (L - 1) * (H * H + H) + head
    return N_INPUT * N_OUTPUT
