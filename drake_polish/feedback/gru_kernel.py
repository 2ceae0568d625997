"""Compiled GRU recurrence (paper eqs. 12-15) with hand-written backpropagation through time.

Why: with teacher forcing every PMDRNN layer except the GRU's recurrence is parallel over
time and runs as a few large matrix products; the recurrence itself is T tiny sequential
steps (20 units), where torch spends ~150 us of dispatch per step (forward + backward). This
module runs only that recurrence, compiled with numba, and torch does everything else; the
autograd Function `GruRecurrence` is checked against torch's autograd of the reference loop
(`layers.gru_reference`) in tests/test_feedback_models.py.

The GRU is the paper's (Cho et al.'s original form), not torch.nn.GRU's: the reset gate acts
on the memory before the recurrent product, U_h (r o h), and there is one bias per gate:

    r_t = sigmoid(a_r),  a_r = W_r x_t + b_r + U_r h_{t-1}
    z_t = sigmoid(a_z),  a_z = W_z x_t + b_z + U_z h_{t-1}
    n_t = tanh(a_n),     a_n = W_h x_t + b_h + U_h (r_t o h_{t-1})
    h_t = z_t o h_{t-1} + (1 - z_t) o n_t

The input projections xp_t = [W_r; W_z; W_h] x_t + [b_r; b_z; b_h] are computed outside
(parallel over time); the kernels take them, time-major: xp (T, B, 3H), U (3H, H) with rows
[U_r; U_z; U_h].

The diagonal recurrence (FeedbackConfig.recurrence "diagonal", u_r o h etc. with vectors
u (3H,)) runs here as the full one on U = layers.diagonal_as_full(u): its off-diagonal
products are exact zeros, and torch's autograd of diagonal_as_full takes the diagonal of
dU for the gradient of u (layers.Gru.forward).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit


@njit(cache=True, fastmath=True)
def gru_forward_kernel(xp, h0, U):
    """xp (T, B, 3H), h0 (B, H), U (3H, H) -> hs (T+1, B, H) (hs[0] = h0), r, z, n (T, B, H)."""
    T, B, H3 = xp.shape
    H = H3 // 3
    H2 = 2 * H
    UT = np.ascontiguousarray(U.T)  # (H, 3H): the inner loops run along contiguous rows
    hs = np.empty((T + 1, B, H), dtype=xp.dtype)
    r = np.empty((T, B, H), dtype=xp.dtype)
    z = np.empty((T, B, H), dtype=xp.dtype)
    n = np.empty((T, B, H), dtype=xp.dtype)
    hs[0] = h0
    a = np.empty(H2, dtype=xp.dtype)
    an = np.empty(H, dtype=xp.dtype)
    q = np.empty(H, dtype=xp.dtype)
    one = xp.dtype.type(1.0)
    two = xp.dtype.type(2.0)
    for t in range(T):
        for b in range(B):
            for j in range(H2):
                a[j] = xp[t, b, j]
            for k in range(H):
                hk = hs[t, b, k]
                for j in range(H2):
                    a[j] += hk * UT[k, j]
            for j in range(H):
                rj = one / (one + np.exp(-a[j]))
                r[t, b, j] = rj
                z[t, b, j] = one / (one + np.exp(-a[H + j]))
                q[j] = rj * hs[t, b, j]
                an[j] = xp[t, b, H2 + j]
            for k in range(H):
                qk = q[k]
                for j in range(H):
                    an[j] += qk * UT[k, H2 + j]
            for j in range(H):
                # tanh through exp: numba's tanh costs ~15 ns, exp ~3 ns (no SVML here)
                nj = one - two / (np.exp(two * an[j]) + one)
                n[t, b, j] = nj
                zj = z[t, b, j]
                hs[t + 1, b, j] = zj * hs[t, b, j] + (one - zj) * nj
    return hs, r, z, n


@njit(cache=True, fastmath=True)
def gru_backward_kernel(dhs, hs, r, z, n, U):
    """Backpropagation through time.

    dhs (T, B, H): dLoss/dh_t from the layers above (not through the recurrence).
    Returns da (T, B, 3H) = dLoss/d[a_r, a_z, a_n] (= dLoss/dxp) and dh0 (B, H).
    """
    T, B, H = dhs.shape
    H2 = 2 * H
    da = np.empty((T, B, 3 * H), dtype=dhs.dtype)
    dh = np.zeros((B, H), dtype=dhs.dtype)  # dLoss/dh_t through the recurrence, carried back
    g = np.empty(H, dtype=dhs.dtype)
    dq = np.empty(H, dtype=dhs.dtype)
    dnew = np.empty(H, dtype=dhs.dtype)
    one = dhs.dtype.type(1.0)
    for t in range(T - 1, -1, -1):
        for b in range(B):
            for j in range(H):
                gj = dhs[t, b, j] + dh[b, j]
                g[j] = gj
                zj = z[t, b, j]
                nj = n[t, b, j]
                dnew[j] = gj * zj
                da[t, b, H2 + j] = gj * (one - zj) * (one - nj * nj)
                da[t, b, H + j] = gj * (hs[t, b, j] - nj) * zj * (one - zj)
                dq[j] = 0.0
            # dq = U_h^T da_n
            for j in range(H):
                dan = da[t, b, H2 + j]
                for k in range(H):
                    dq[k] += U[H2 + j, k] * dan
            for j in range(H):
                rj = r[t, b, j]
                dnew[j] += dq[j] * rj
                da[t, b, j] = dq[j] * hs[t, b, j] * rj * (one - rj)
            # dh += U_r^T da_r + U_z^T da_z
            for j in range(H2):
                daj = da[t, b, j]
                for k in range(H):
                    dnew[k] += U[j, k] * daj
            for j in range(H):
                dh[b, j] = dnew[j]
    return da, dh


class GruRecurrence(torch.autograd.Function):
    """hs = GruRecurrence.apply(xp, h0, U): xp (B, T, 3H), h0 (B, H), U (3H, H) -> (B, T, H).

    Runs the compiled kernels on numpy copies (CPU tensors); gradients flow to xp, h0, U.
    """

    @staticmethod
    def forward(ctx, xp, h0, U):
        xp_np = np.ascontiguousarray(xp.detach().numpy().transpose(1, 0, 2))
        U_np = np.ascontiguousarray(U.detach().numpy())
        hs, r, z, n = gru_forward_kernel(xp_np, np.ascontiguousarray(h0.detach().numpy()), U_np)
        ctx.saved = (hs, r, z, n, U_np)
        return torch.from_numpy(np.ascontiguousarray(hs[1:].transpose(1, 0, 2)))

    @staticmethod
    def backward(ctx, grad_hs):
        hs, r, z, n, U_np = ctx.saved
        H = U_np.shape[1]
        dhs = np.ascontiguousarray(grad_hs.detach().numpy().transpose(1, 0, 2))
        da, dh0 = gru_backward_kernel(dhs, hs, r, z, n, U_np)
        # Weight gradients are sums over (time, batch) of outer products: one matrix product each.
        h_prev = hs[:-1].reshape(-1, H)
        da2 = da.reshape(-1, 3 * H)
        dU = np.empty_like(U_np)
        dU[: 2 * H] = da2[:, : 2 * H].T @ h_prev
        dU[2 * H :] = da2[:, 2 * H :].T @ (r.reshape(-1, H) * h_prev)
        dxp = torch.from_numpy(np.ascontiguousarray(da.transpose(1, 0, 2)))
        return dxp, torch.from_numpy(dh0), torch.from_numpy(dU)
