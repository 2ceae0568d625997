"""torch layers of the feedback models, in the paper's equations (section IV, Fig. 3).

Shapes: leading dimensions (...) are batch and time, features last.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from drake_polish.dmp.basis import PhaseKernels
from drake_polish.feedback.gru_kernel import GruRecurrence


def phase_modulation(kernels: PhaseKernels, s, u, dtype=torch.float32) -> torch.Tensor:
    """G(s, u) (..., N) as a tensor, from the DMP's own kernels (dmp/basis.py).

    s and u are inputs of the network, not trained: G is computed in numpy and carries no
    gradient.
    """
    s = s.detach().cpu().numpy() if isinstance(s, torch.Tensor) else np.asarray(s, dtype=float)
    u = u.detach().cpu().numpy() if isinstance(u, torch.Tensor) else np.asarray(u, dtype=float)
    return torch.as_tensor(kernels.phase_modulation(s, u), dtype=dtype)


class PhaseModulatedLayer(nn.Module):
    """h_pm = G (.) (W h_L + b) (paper eq. 16); G_i(s, u) = psi_i(s) / sum_j psi_j(s) * u.

    h_L (..., in_features), G (..., N) -> h_pm (..., N). With u = 0 (movement ended, or not
    started) h_pm = 0, hence C = w_C^T h_pm = 0.
    """

    def __init__(self, in_features: int, n_basis: int):
        super().__init__()
        self.linear = nn.Linear(in_features, n_basis)

    def forward(self, h: torch.Tensor, G: torch.Tensor) -> torch.Tensor:
        return G * self.linear(h)


def gru_reference(xp: torch.Tensor, h0: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
    """The GRU recurrence step by step in torch (reference for the compiled kernel).

    xp (B, T, 3H) input projections [W_r; W_z; W_h] x_t + [b_r; b_z; b_h], h0 (B, H),
    U (3H, H) = [U_r; U_z; U_h] (full recurrence) or U (3H,) = [u_r; u_z; u_h] (diagonal:
    elementwise products) -> h (B, T, H). Paper eqs. 12-15.
    """
    H = h0.shape[-1]
    U_rz, U_h = U[: 2 * H], U[2 * H :]
    diagonal = U.dim() == 1
    h = h0
    out = []
    for t in range(xp.shape[1]):
        x = xp[:, t]
        if diagonal:
            rz = torch.sigmoid(x[:, : 2 * H] + torch.cat([h, h], dim=-1) * U_rz)
        else:
            rz = torch.sigmoid(x[:, : 2 * H] + h @ U_rz.T)
        r, z = rz[:, :H], rz[:, H:]
        n = torch.tanh(x[:, 2 * H :] + ((r * h) * U_h if diagonal else (r * h) @ U_h.T))
        h = z * h + (1.0 - z) * n
        out.append(h)
    return torch.stack(out, dim=1)


def diagonal_as_full(u: torch.Tensor) -> torch.Tensor:
    """[u_r; u_z; u_h] (3H,) -> [diag(u_r); diag(u_z); diag(u_h)] (3H, H), differentiable.

    The full-recurrence kernels (gru_kernel.py, pmdrnn_kernel.py's numba kernel) run the
    diagonal GRU on this matrix: the off-diagonal products are exact zeros, so the result is
    the diagonal one's, and the gradient of u is the diagonal of the matrix's gradient."""
    H = u.shape[0] // 3
    return torch.cat([torch.diag(v) for v in u.reshape(3, H)])


class Gru(nn.Module):
    """The paper's GRU layer (eqs. 12-15; Cho et al.'s form, reset gate before U_h).

    Parameters: input weights W = [W_r; W_z; W_h] (3H, I) with biases [b_r; b_z; b_h] (3H),
    and the recurrent weights U:
    - diagonal=False (FeedbackConfig.recurrence "full", the paper's equations as written):
      U = [U_r; U_z; U_h] (3H, H); 3 (H I + H H + H) numbers.
          r = sigmoid(W_r x + b_r + U_r h),  z = sigmoid(W_z x + b_z + U_z h),
          n = tanh(W_h x + b_h + U_h (r o h)),  h' = z o h + (1 - z) o n
    - diagonal=True ("diagonal", the diagonal recurrent network the paper cites: each unit
      feeds back only to itself): U = [u_r; u_z; u_h] (3H,), the products elementwise
      (u_r o h, u_z o h, u_h o (r o h)); 3 (H I + H + H) numbers.

    Initialisation: W, b and a full U uniform in +-1/sqrt(H) (torch.nn.GRU's); a diagonal U
    uniform in +-1, so that a unit's recurrent input u_j h_j has the variance of a full
    row's sum_k U_jk h_k (h^2 / 3 for units of size h; with +-1/sqrt(H) it would be H times
    smaller).

    torch.nn.GRU is a different variant (r o (U_h h + b_hn), two biases per gate), so this
    layer is written out; its sequence form runs the recurrence compiled (gru_kernel.py;
    diagonal: on diagonal_as_full(U)) or, with compiled=False, as the torch reference loop.
    """

    def __init__(self, input_size: int, hidden_size: int, diagonal: bool = False):
        super().__init__()
        self.hidden_size = hidden_size
        self.diagonal = diagonal
        self.input = nn.Linear(input_size, 3 * hidden_size)
        shape = (3 * hidden_size,) if diagonal else (3 * hidden_size, hidden_size)
        self.U = nn.Parameter(torch.empty(shape))
        bound = 1.0 / np.sqrt(hidden_size)  # torch.nn.GRU's initialisation
        nn.init.uniform_(self.input.weight, -bound, bound)
        nn.init.uniform_(self.input.bias, -bound, bound)
        nn.init.uniform_(self.U, -1.0 if diagonal else -bound, 1.0 if diagonal else bound)

    def forward(self, x: torch.Tensor, h0: torch.Tensor, compiled: bool = True) -> torch.Tensor:
        """x (B, T, I), h0 (B, H) -> h (B, T, H)."""
        xp = self.input(x)
        if compiled:
            return GruRecurrence.apply(xp, h0, diagonal_as_full(self.U) if self.diagonal else self.U)
        return gru_reference(xp, h0, self.U)

    def cell(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One step: x (..., I), h (..., H) -> h_t (..., H)."""
        H = self.hidden_size
        xp = self.input(x)
        U = self.U
        if self.diagonal:
            r = torch.sigmoid(xp[..., :H] + U[:H] * h)
            z = torch.sigmoid(xp[..., H : 2 * H] + U[H : 2 * H] * h)
            n = torch.tanh(xp[..., 2 * H :] + U[2 * H :] * (r * h))
            return z * h + (1.0 - z) * n
        rz = torch.sigmoid(xp[..., : 2 * H] + h @ U[: 2 * H].T)
        r, z = rz[..., :H], rz[..., H:]
        n = torch.tanh(xp[..., 2 * H :] + (r * h) @ U[2 * H :].T)
        return z * h + (1.0 - z) * n
