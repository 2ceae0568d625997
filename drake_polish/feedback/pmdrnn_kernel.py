"""The PMDRNN's teacher-forced loss and gradients, compiled whole (the training fast path).

Why: the torch graph of a teacher-forced PMDRNN batch (8 x 1250 steps) spends most of its
time streaming (B, T, 60)-sized intermediates through memory between ~60 small kernels. Here
one numba loop per sequence computes, step by step in cache, the paper's layers (models.PMDRNN):

    h_in = tanh(W_F x_t + W_C1 c_{t-1} + W_C2 c_{t-2} + b_in)     x = standardised dF
    GRU (gru_kernel.py's equations), h_i = sigmoid(W_i h_{i-1} + b_i)
    C_t  = W_out (G_t o (W_pm h_L + b_pm))                        (standardised C)
    SSE  = sum_t w_t |C_t - Y_t|^2                                (w_t: per-sample weight, 1 or 0)

and the exact gradient of the SSE: the head's data gradients during the forward sweep, then
backpropagation through time for the GRU and the input layer; the weight gradients (sums
over samples of outer products) as a few matrix products of the stored per-sample rows.
tests/test_training.py checks it against torch's autograd of models.PMDRNN. Every sequence
runs to its own length, so no padding is computed.

Two implementations, the same equations and gradients (tests/test_training.py checks both
against torch's autograd):
- "lanes" (float32, the default where it is built): _pmdrnn_lanes.c, the 8 sequences of a
  batch in lockstep as the 8 lanes of one AVX register, weight gradients accumulated in the
  kernel; compiled by `pip install -e .` (setup.py, an optional extension) and called with
  ctypes. It also runs free (the model feeding back its own outputs) for the validation.
- "numba" (any dtype; the fallback without a C compiler, or DRAKE_POLISH_NUMBA_KERNEL=1):
  the numba kernel below, one sequence at a time.
Measured here (CPU time per 8 x 1250-step batch, forward + gradients, under shared load
4-6 on 2 CPUs): lanes 5.8-7.6 ms (forward only ~2.2 ms); numba ~45 ms (forward ~12 ms);
torch autograd with only the GRU compiled ~70 ms. A whole PMDRNN training at the paper's
settings (3000 epochs, 24 episodes x 25 s) on lanes: 118 s wall, 114 s CPU at load 5.5-4
(drake_polish/bench/training.py), against ~450 s CPU on numba. numba cannot vectorise the lockstep layout (without alias
information LLVM unrolls the 8-lane loops into scalar code: ~100 ms), and at 20 units its
per-sequence loops reach ~2 GMAC/s.

The diagonal recurrence (FeedbackConfig.recurrence "diagonal": U a (3H,) vector [u_r; u_z;
u_h], the products elementwise) is served by both, chosen by U's shape:
- lanes: natively (the C kernel's entry point pmdrnn_lanes_diagonal; gradient of U: 3H).
  A library built before it existed lacks that symbol: then diagonal falls back to numba
  (lanes_available(dtype, diagonal=True) is False) until `pip install -e .` rebuilds it.
- numba: the full kernel on U = [diag(u_r); diag(u_z); diag(u_h)] (3H, H) (layers.
  diagonal_as_full): the off-diagonal products are exact zeros, so the forward values are
  the diagonal recurrence's, and the gradient of u is the diagonal of the full gradient.
  As fast as the full recurrence, not faster (the fallback; correctness over speed).
"""

from __future__ import annotations

import ctypes
import importlib.util
import os

import numpy as np
import torch
from numba import njit

from drake_polish.feedback.layers import diagonal_as_full

LANES = 8  # sequences per lockstep group of the C kernel (_pmdrnn_lanes.c's LANES)
NUMBA_ENV = "DRAKE_POLISH_NUMBA_KERNEL"  # set to 1: always the numba kernel
THREADS_ENV = "DRAKE_POLISH_KERNEL_THREADS"  # the C kernel's threads: 1 (default) or 2


@njit(fastmath=True, inline="always")
def _sigmoid(x, one):
    return one / (one + np.exp(-x))


@njit(fastmath=True, inline="always")
def _tanh(x, one):
    # through exp: numba's tanh costs ~15 ns, exp ~3 ns (no SVML here)
    return one - (one + one) / (np.exp((one + one) * x) + one)


@njit(cache=True, fastmath=True)
def _kernel(
    idx,
    lengths,
    X,
    Cin,
    G,
    Y,
    W,
    WF,
    bF,
    WC1,
    WC2,
    Wx,
    bx,
    U,
    Wh,
    bh,
    Wpm,
    bpm,
    Wout,
    with_grad,
    XIN,
    HIN,
    HPREV,
    Q,
    DA,
    DAIN,
    YS,
    DPRE,
    HPM,
    DC,
    DV,
):
    """Forward sweep and backpropagation of the data gradients, per sequence. The
    weight gradients are sums over samples of outer products: the caller forms them
    with matrix products of the stored rows (XIN, HIN, ..., DV), one row per sample."""
    H = WF.shape[0]
    H2 = 2 * H
    H3 = 3 * H
    N = Wpm.shape[0]
    L = Wh.shape[0]
    nI = WF.shape[1]
    nC = WC1.shape[1]
    one = X.dtype.type(1.0)
    zero = X.dtype.type(0.0)
    WFT = np.ascontiguousarray(WF.T)
    WC1T = np.ascontiguousarray(WC1.T)
    WC2T = np.ascontiguousarray(WC2.T)
    WxT = np.ascontiguousarray(Wx.T)
    UT = np.ascontiguousarray(U.T)
    WpmT = np.ascontiguousarray(Wpm.T)
    WhT = np.empty((L, H, H), dtype=X.dtype)
    for l in range(L):
        WhT[l] = Wh[l].T
    B = idx.shape[0]
    starts = np.zeros(B + 1, dtype=np.int64)
    for bi in range(B):
        starts[bi + 1] = starts[bi] + lengths[idx[bi]]
    sse = 0.0
    for bi in range(B):  # sequences are independent: each writes its own rows
        e_ = idx[bi]
        T = lengths[e_]
        row0 = starts[bi]
        r = np.empty((T, H), dtype=X.dtype)
        z = np.empty((T, H), dtype=X.dtype)
        n = np.empty((T, H), dtype=X.dtype)
        dhh = np.empty((T, H), dtype=X.dtype)
        a = np.empty(H3, dtype=X.dtype)
        p = np.empty(N, dtype=X.dtype)
        dy = np.empty(H, dtype=X.dtype)
        dh = np.empty(H, dtype=X.dtype)
        dnew = np.empty(H, dtype=X.dtype)
        dq = np.empty(H, dtype=X.dtype)
        # ---- forward sweep; the head's backward needs no future, so it runs here ----
        for t in range(T):
            row = row0 + t
            for k in range(nI):
                XIN[row, k] = X[e_, t, k]
            for k in range(nC):
                XIN[row, nI + k] = Cin[bi, t - 1, k] if t >= 1 else zero
                XIN[row, nI + nC + k] = Cin[bi, t - 2, k] if t >= 2 else zero
            for j in range(H):
                a[j] = bF[j]
            for k in range(nI):
                xk = XIN[row, k]
                for j in range(H):
                    a[j] += xk * WFT[k, j]
            for k in range(nC):
                ck1 = XIN[row, nI + k]
                ck2 = XIN[row, nI + nC + k]
                for j in range(H):
                    a[j] += ck1 * WC1T[k, j] + ck2 * WC2T[k, j]
            for j in range(H):
                HIN[row, j] = _tanh(a[j], one)
                HPREV[row, j] = YS[0, row - 1, j] if t >= 1 else zero
            for j in range(H3):
                a[j] = bx[j]
            for k in range(H):
                hk = HIN[row, k]
                for j in range(H3):
                    a[j] += hk * WxT[k, j]
            for k in range(H):
                hk = HPREV[row, k]
                for j in range(H2):
                    a[j] += hk * UT[k, j]
            for j in range(H):
                rj = _sigmoid(a[j], one)
                r[t, j] = rj
                z[t, j] = _sigmoid(a[H + j], one)
                Q[row, j] = rj * HPREV[row, j]
            for k in range(H):
                qk = Q[row, k]
                for j in range(H):
                    a[H2 + j] += qk * UT[k, H2 + j]
            for j in range(H):
                nj = _tanh(a[H2 + j], one)
                n[t, j] = nj
                zj = z[t, j]
                YS[0, row, j] = zj * HPREV[row, j] + (one - zj) * nj
            for l in range(L):
                for j in range(H):
                    dy[j] = bh[l, j]
                for k in range(H):
                    yk = YS[l, row, k]
                    for j in range(H):
                        dy[j] += yk * WhT[l, k, j]
                for j in range(H):
                    YS[l + 1, row, j] = _sigmoid(dy[j], one)
            for i in range(N):
                p[i] = bpm[i]
            for k in range(H):
                yk = YS[L, row, k]
                for i in range(N):
                    p[i] += yk * WpmT[k, i]
            for i in range(N):
                HPM[row, i] = G[e_, t, i] * p[i]
            for c in range(3):
                Cc = zero
                for i in range(N):
                    Cc += Wout[c, i] * HPM[row, i]
                err = Cc - Y[e_, t, c]
                sse += W[e_, t] * err * err
                DC[row, c] = (one + one) * W[e_, t] * err
            if not with_grad:
                continue
            for i in range(N):
                p[i] = zero
            for c in range(3):
                dc = DC[row, c]
                for i in range(N):
                    p[i] += dc * Wout[c, i]
            for i in range(N):
                DV[row, i] = p[i] * G[e_, t, i]
            for k in range(H):
                acc = zero
                for i in range(N):
                    acc += WpmT[k, i] * DV[row, i]
                dy[k] = acc
            for l in range(L - 1, -1, -1):
                for j in range(H):
                    yj = YS[l + 1, row, j]
                    DPRE[l, row, j] = dy[j] * yj * (one - yj)
                for k in range(H):
                    acc = zero
                    for j in range(H):
                        acc += WhT[l, k, j] * DPRE[l, row, j]
                    dy[k] = acc
            for k in range(H):
                dhh[t, k] = dy[k]
        if with_grad:
            # ---- backpropagation through time ----
            for j in range(H):
                dh[j] = zero
            for t in range(T - 1, -1, -1):
                row = row0 + t
                for j in range(H):
                    gj = dhh[t, j] + dh[j]
                    zj = z[t, j]
                    nj = n[t, j]
                    dnew[j] = gj * zj
                    DA[row, H2 + j] = gj * (one - zj) * (one - nj * nj)
                    DA[row, H + j] = gj * (HPREV[row, j] - nj) * zj * (one - zj)
                for k in range(H):
                    acc = zero
                    for j in range(H):
                        acc += UT[k, H2 + j] * DA[row, H2 + j]
                    dq[k] = acc
                for j in range(H):
                    rj = r[t, j]
                    dnew[j] += dq[j] * rj
                    DA[row, j] = dq[j] * HPREV[row, j] * rj * (one - rj)
                for k in range(H):
                    acc = zero
                    for j in range(H2):
                        acc += UT[k, j] * DA[row, j]
                    dnew[k] += acc
                for j in range(H):
                    dh[j] = dnew[j]
                for k in range(H):
                    acc = zero
                    for j in range(H3):
                        acc += WxT[k, j] * DA[row, j]
                    dy[k] = acc
                for j in range(H):
                    hj = HIN[row, j]
                    DAIN[row, j] = dy[j] * (one - hj * hj)
    return sse


_lanes_fns = None  # {"full": fn, "diagonal": fn} of the entry points the library has


def _lanes_kernel(diagonal: bool = False):
    """The C kernel's function (ctypes) for the full or the diagonal recurrence, or None where
    the extension is not built (or, diagonal, built before pmdrnn_lanes_diagonal existed)."""
    global _lanes_fns
    if _lanes_fns is None:
        _lanes_fns = {}
        try:
            spec = importlib.util.find_spec("drake_polish.feedback._pmdrnn_lanes")
            if spec is not None and spec.origin and os.path.isfile(spec.origin):
                lib = ctypes.CDLL(spec.origin)
                P, I = ctypes.c_void_p, ctypes.c_int64
                for key, name in (("full", "pmdrnn_lanes"), ("diagonal", "pmdrnn_lanes_diagonal")):
                    fn = getattr(lib, name, None)
                    if fn is not None:
                        fn.argtypes = [I, I, I, P, P] + [I] * 7 + [P] * 21 + [I, P, P]
                        fn.restype = ctypes.c_double
                        _lanes_fns[key] = fn
        except (ImportError, OSError):
            _lanes_fns = {}
    return _lanes_fns.get("diagonal" if diagonal else "full")


def lanes_available(dtype=np.float32, diagonal: bool = False) -> bool:
    """True if the C lockstep kernel serves this dtype (float32, built, not disabled) and
    recurrence (diagonal: the library has pmdrnn_lanes_diagonal) here."""
    return (
        np.dtype(dtype) == np.float32
        and os.environ.get(NUMBA_ENV, "") in ("", "0")
        and _lanes_kernel(diagonal) is not None
    )


def kernel_name(dtype=np.float32, diagonal: bool = False) -> str:
    """ "lanes" or "numba": the kernel impl="auto" runs for this dtype and recurrence here. A
    training's history records it: the two differ in float rounding, and over hundreds of
    epochs a PMDRNN's training amplifies that into a different model (docs/experiments.md)."""
    return "lanes" if lanes_available(dtype, diagonal) else "numba"


_work = np.empty(0, np.float32)  # the C kernel's per-row storage, kept between calls


def kernel_threads() -> int:
    """Threads of the C kernel: DRAKE_POLISH_KERNEL_THREADS=2 runs the recurrence and the rest
    as a two-thread pipeline (the same bits as 1). Default 1: the pipeline synchronises every
    row, and on this shared machine it was never faster (a batch at load 5 on 2 CPUs: 11 ms
    against 6.3 ms on one thread; at load 4: 9.5 against 7.6 ms wall, the two threads
    hardly running at once)."""
    return 2 if os.environ.get(THREADS_ENV, "").strip() == "2" else 1


def _lanes_call(mode, idx, lengths, X, Cin, G, Y, W, params):
    """One call of _pmdrnn_lanes.c (mode 0 forward, 1 gradients, 2 free running); U (3H, H)
    runs the full recurrence, U (3H,) the diagonal one."""
    global _work
    WF, bF, WC1, WC2, Wx, bx, U, Wh, bh, Wpm, bpm, Wout = params
    H, nI, nC, N, L = WF.shape[0], WF.shape[1], WC1.shape[1], Wpm.shape[0], Wh.shape[0]
    diagonal = U.ndim == 1
    c = np.ascontiguousarray
    f32 = [c(a, dtype=np.float32) for a in (X, Cin, G, Y, W)]
    X, Cin, G, Y, W = f32
    weights = [
        c(a, dtype=np.float32) for a in (np.concatenate([WF, WC1, WC2], axis=1), bF, Wx, bx, U, Wh, bh, Wpm, bpm, Wout)
    ]
    # diagonal: U_h^T, [U_r; U_z]^T are not read (U itself stands in for them)
    transposed = [c(a.T, dtype=np.float32) for a in ((Wx, U, U) if diagonal else (Wx, U[2 * H :], U[: 2 * H]))]
    transposed += [c(Wh.transpose(0, 2, 1), dtype=np.float32), c(Wpm.T, dtype=np.float32), c(Wout.T, dtype=np.float32)]
    idx = c(idx, dtype=np.int64)
    lengths = c(lengths, dtype=np.int64)
    rows = max(int(lengths[idx].max()), 1) if len(idx) else 1
    need = rows * (7 * H + nI + 3 * nC + N + 1) * LANES  # _pmdrnn_lanes.c: rowF + gF
    if _work.size < need:
        _work = np.empty(need, np.float32)
    nU = 3 * H if diagonal else 3 * H * H
    sizes = [H * (nI + 2 * nC), H, 3 * H * H, 3 * H, nU, L * H * H, L * H, N * H, N, nC * N]
    grad = np.zeros(sum(sizes) if mode == 1 else 1, np.float32)
    ptr = [a.ctypes.data for a in [idx, lengths, *f32, *weights, *transposed]]
    sse = _lanes_kernel(diagonal)(
        mode,
        kernel_threads(),
        len(idx),
        ptr[0],
        ptr[1],
        X.shape[1],
        Cin.shape[1],
        nI,
        nC,
        H,
        N,
        L,
        *ptr[2:],
        rows,
        _work.ctypes.data,
        grad.ctypes.data,
    )
    if sse < 0:
        raise MemoryError("the C PMDRNN kernel could not allocate its buffers")
    if mode != 1:
        return (sse,)
    parts = np.split(grad, np.cumsum(sizes)[:-1])
    gWin = parts[0].reshape(H, nI + 2 * nC)
    return (
        sse,
        c(gWin[:, :nI]),
        parts[1],
        c(gWin[:, nI : nI + nC]),
        c(gWin[:, nI + nC :]),
        parts[2].reshape(3 * H, H),
        parts[3],
        parts[4].reshape(U.shape),
        parts[5].reshape(L, H, H),
        parts[6].reshape(L, H),
        parts[7].reshape(N, H),
        parts[8],
        parts[9].reshape(nC, N),
    )


def pmdrnn_sse_free(idx, lengths, X, G, Y, params, W=None):
    """Free-running SSE (the model feeding back its own standardised outputs, as deployed)
    of the sequences idx, by the C kernel; None where it is not available (see
    lanes_available). Arguments as pmdrnn_sse_grad's (params = its weights, in order)."""
    if not lanes_available(X.dtype, diagonal=params[6].ndim == 1):
        return None
    if W is None:
        W = np.ones(X.shape[:2], np.float32)
    Cin = np.zeros((1, 1, Y.shape[2]), np.float32)
    return _lanes_call(2, idx, lengths, X, Cin, G, Y, W, params)[0]


def pmdrnn_sse_grad(
    idx, lengths, X, Cin, G, Y, WF, bF, WC1, WC2, Wx, bx, U, Wh, bh, Wpm, bpm, Wout, with_grad, W=None, impl="auto"
):
    """SSE over the sequences idx (and its gradients if with_grad).

    idx (B,) int64 rows of X (E, T, 6), G (E, T, N), Y (E, T, 3) and lengths (E,) int64;
    Cin (B, T, 3): the fed-back sequence of batch row b (targets, maybe noisy): C_{t-1} =
    Cin[b, t-1], zero before the start. Weights in torch's layout (out, in); Wh (L, H, H),
    bh (L, H). W (E, T): per-sample weight of the squared error (None: all 1; 0 leaves a
    sample out of the loss while the recurrence still runs through it). All float arrays
    of one dtype, C-contiguous. U: (3H, H) [U_r; U_z; U_h], the full recurrence, or (3H,)
    [u_r; u_z; u_h], the diagonal one (gU then (3H,) too). impl: "auto" (the C lockstep
    kernel for float32 where it is built, else numba), "lanes" or "numba". Returns (sse,) or
    (sse, gWF, gbF, gWC1, gWC2, gWx, gbx, gU, gWh, gbh, gWpm, gbpm, gWout).
    """
    if impl not in ("auto", "lanes", "numba"):
        raise ValueError(f"impl must be auto, lanes or numba (got {impl!r})")
    diagonal = U.ndim == 1
    if impl == "lanes" or (impl == "auto" and lanes_available(X.dtype, diagonal)):
        if not lanes_available(X.dtype, diagonal):
            raise RuntimeError(
                "the C kernel is not available (float32 only; built by pip install -e ."
                + (
                    "; the diagonal recurrence needs a build with pmdrnn_lanes_diagonal)"
                    if diagonal and lanes_available(X.dtype)
                    else ")"
                )
            )
        if W is None:
            W = np.ones(X.shape[:2], np.float32)
        params = (WF, bF, WC1, WC2, Wx, bx, U, Wh, bh, Wpm, bpm, Wout)
        return _lanes_call(1 if with_grad else 0, idx, lengths, X, Cin, G, Y, W, params)
    H = WF.shape[0]
    H2 = 2 * H
    H3 = 3 * H
    N = Wpm.shape[0]
    L = Wh.shape[0]
    nI = WF.shape[1]
    nC = WC1.shape[1]
    nX = nI + 2 * nC
    if diagonal:  # the full kernel on [diag(u_r); diag(u_z); diag(u_h)] (exact, see the module docstring)
        U = diagonal_as_full(torch.from_numpy(np.ascontiguousarray(U))).numpy()
    R = int(lengths[idx].sum())
    dt = X.dtype
    XIN = np.empty((R, nX), dt)
    HIN = np.empty((R, H), dt)
    HPREV = np.empty((R, H), dt)
    Q = np.empty((R, H), dt)
    YS = np.empty((L + 1, R, H), dt)
    HPM = np.empty((R, N), dt)
    DC = np.empty((R, 3), dt)
    shape = (R,) if with_grad else (0,)
    DA = np.empty(shape + (H3,), dt)
    DAIN = np.empty(shape + (H,), dt)
    DPRE = np.empty((L,) + shape + (H,), dt)
    DV = np.empty(shape + (N,), dt)
    if W is None:
        W = np.ones(X.shape[:2], dt)
    W = np.ascontiguousarray(W, dtype=dt)
    sse = _kernel(
        idx,
        lengths,
        X,
        Cin,
        G,
        Y,
        W,
        WF,
        bF,
        WC1,
        WC2,
        Wx,
        bx,
        U,
        Wh,
        bh,
        Wpm,
        bpm,
        Wout,
        with_grad,
        XIN,
        HIN,
        HPREV,
        Q,
        DA,
        DAIN,
        YS,
        DPRE,
        HPM,
        DC,
        DV,
    )
    if not with_grad:
        return (sse,)
    # weight gradients: sums over rows of outer products, as matrix products (torch's
    # BLAS, which training runs on one thread; numpy's may spin up threads per call)
    T_ = torch.from_numpy
    DAt, DAINt, DPREt, DVt, DCt = T_(DA), T_(DAIN), T_(DPRE), T_(DV), T_(DC)
    YSt = T_(YS)
    gX = (DAINt.T @ T_(XIN)).numpy()
    if diagonal:  # the diagonal of the full gradient: sum over rows of da_j h_j (da_n: q_j)
        gU = np.concatenate([(DA[:, :H2] * np.tile(HPREV, 2)).sum(axis=0), (DA[:, H2:] * Q).sum(axis=0)])
    else:
        gU = torch.cat([DAt[:, :H2].T @ T_(HPREV), DAt[:, H2:].T @ T_(Q)]).numpy()
    gWh = np.empty_like(Wh)
    gbh = np.empty_like(bh)
    for l in range(L):
        gWh[l] = (DPREt[l].T @ YSt[l]).numpy()
        gbh[l] = DPRE[l].sum(axis=0)
    return (
        sse,
        np.ascontiguousarray(gX[:, :nI]),
        DAIN.sum(axis=0),
        np.ascontiguousarray(gX[:, nI : nI + nC]),
        np.ascontiguousarray(gX[:, nI + nC :]),
        (DAt.T @ T_(HIN)).numpy(),
        DA.sum(axis=0),
        gU,
        gWh,
        gbh,
        (DVt.T @ YSt[L]).numpy(),
        DV.sum(axis=0),
        (DCt.T @ T_(HPM)).numpy(),
    )


def parameter_arrays(model):
    """The PMDRNN's parameters as numpy views, in the kernel's argument order, and the
    matching torch parameters (for writing the gradients back)."""
    L = len(model.hidden)
    H = model.config.hidden_size
    dtype = model.dtype
    if L > 0:
        Wh = torch.stack([layer.weight for layer in model.hidden])
        bh = torch.stack([layer.bias for layer in model.hidden])
    else:
        Wh = torch.zeros(0, H, H, dtype=dtype)
        bh = torch.zeros(0, H, dtype=dtype)
    arrays = [
        model.input_F.weight,
        model.input_F.bias,
        model.input_C1.weight,
        model.input_C2.weight,
        model.gru.input.weight,
        model.gru.input.bias,
        model.gru.U,
        Wh,
        bh,
        model.pm.linear.weight,
        model.pm.linear.bias,
        model.out.weight,
    ]
    return [np.ascontiguousarray(a.detach().numpy()) for a in arrays]


def set_gradients(model, grads) -> None:
    """Writes the kernel's gradients (its return order, without the sse) into .grad."""
    gWF, gbF, gWC1, gWC2, gWx, gbx, gU, gWh, gbh, gWpm, gbpm, gWout = grads
    pairs = [
        (model.input_F.weight, gWF),
        (model.input_F.bias, gbF),
        (model.input_C1.weight, gWC1),
        (model.input_C2.weight, gWC2),
        (model.gru.input.weight, gWx),
        (model.gru.input.bias, gbx),
        (model.gru.U, gU),
        (model.pm.linear.weight, gWpm),
        (model.pm.linear.bias, gbpm),
        (model.out.weight, gWout),
    ]
    for l, layer in enumerate(model.hidden):
        pairs += [(layer.weight, gWh[l]), (layer.bias, gbh[l])]
    for param, grad in pairs:
        param.grad = torch.from_numpy(np.ascontiguousarray(grad))
