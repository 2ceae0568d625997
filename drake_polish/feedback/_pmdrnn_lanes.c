/* The PMDRNN's loss and gradients, 8 sequences in lockstep (float32): the training fast path.

   The same equations as pmdrnn_kernel.py's numba kernel (its docstring has them). Here the
   batch is the innermost dimension of every per-step vector, a lanes_t of 8 floats (one
   AVX register), so every gate loop and matrix-vector product is one vector operation per
   weight. numba cannot be made to do this: without alias information LLVM unrolls the
   8-lane loops into scalar code (measured 2x slower than its per-sequence kernel).

   The weight gradients (sums over samples of outer products) accumulate in the kernel, per
   lane, in blocks of RB rows with register tiles; the lanes are summed at the end in a
   fixed order, so a batch always gives the same bits. Lanes past their sequence's end (and
   the empty lanes of a batch smaller than 8) run on zero inputs with zero error weight:
   every gradient there is exactly 0.

   mode 0: forward only, teacher forced; 1: forward and gradients; 2: forward only, free
   running (C_{t-1}, C_{t-2} = the model's own outputs). Returns the weighted SSE.

   Built by `pip install -e .` (setup.py; optional: without a C compiler training uses the
   numba kernel) and loaded with ctypes (pmdrnn_kernel.py); no Python API is used. */

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE__) || defined(__x86_64__)
#include <xmmintrin.h>
#define HAVE_MXCSR 1
#endif

#define LANES 8
#define RB 16 /* rows per block of weight-gradient accumulation */
typedef float real;
/* aligned(4): loads and stores of any float address */
typedef real lanes_t __attribute__((vector_size(LANES * sizeof(real)), aligned(4)));

typedef int32_t ilanes_t __attribute__((vector_size(LANES * sizeof(int32_t)), aligned(4)));

/* Eigen's rational tanh for float32 (|error| < 2.4e-7 over the clamped range), on 8 lanes:
   plain arithmetic, so it vectorises (libm's tanhf/expf would not). */
static inline lanes_t tanh_v(lanes_t x) {
    const real lim = 7.90531110763549805f;
    const lanes_t hi = x * 0.0f + lim, lo = x * 0.0f - lim;
    ilanes_t m = x > hi; /* lanes of -1 where true */
    x = (lanes_t)(((ilanes_t)x & ~m) | ((ilanes_t)hi & m));
    m = x < lo;
    x = (lanes_t)(((ilanes_t)x & ~m) | ((ilanes_t)lo & m));
    const lanes_t c2 = x * x;
    lanes_t p = c2 * -2.76076847742355e-16f + 2.00018790482477e-13f;
    p = c2 * p + -8.60467152213735e-11f;
    p = c2 * p + 5.12229709037114e-08f;
    p = c2 * p + 1.48572235717979e-05f;
    p = c2 * p + 6.37261928875436e-04f;
    p = c2 * p + 4.89352455891786e-03f;
    p = x * p;
    lanes_t q = c2 * 1.19825839466702e-06f + 1.18534705686654e-04f;
    q = c2 * q + 2.26843463243900e-03f;
    q = c2 * q + 4.89352518554385e-03f;
    return p / q;
}

static inline lanes_t sigm_v(lanes_t x) { return 0.5f + 0.5f * tanh_v(0.5f * x); }

/* out[j] = b[j] (0 if b is NULL) + sum_k W[j, k] x[k]; W (nout, nin) row-major. Four
   outputs at a time, and four partial sums for the remaining ones: independent FMA chains
   (one chain per output would wait on the FMA latency). */
static inline void matvec(int64_t nout, int64_t nin, const real *restrict W, const real *restrict b,
                          const lanes_t *restrict x, lanes_t *restrict out) {
    int64_t j = 0;
    for (; j + 4 <= nout; j += 4) {
        lanes_t a0 = {0}, a1 = {0}, a2 = {0}, a3 = {0};
        if (b) { a0 += b[j]; a1 += b[j + 1]; a2 += b[j + 2]; a3 += b[j + 3]; }
        const real *restrict w0 = W + j * nin, *restrict w1 = w0 + nin, *restrict w2 = w1 + nin,
                   *restrict w3 = w2 + nin;
        for (int64_t k = 0; k < nin; k++) {
            const lanes_t xk = x[k];
            a0 += w0[k] * xk; a1 += w1[k] * xk; a2 += w2[k] * xk; a3 += w3[k] * xk;
        }
        out[j] = a0; out[j + 1] = a1; out[j + 2] = a2; out[j + 3] = a3;
    }
    for (; j < nout; j++) {
        lanes_t a0 = {0}, a1 = {0}, a2 = {0}, a3 = {0};
        const real *restrict w = W + j * nin;
        int64_t k = 0;
        for (; k + 4 <= nin; k += 4) {
            a0 += w[k] * x[k]; a1 += w[k + 1] * x[k + 1]; a2 += w[k + 2] * x[k + 2]; a3 += w[k + 3] * x[k + 3];
        }
        for (; k < nin; k++) a0 += w[k] * x[k];
        out[j] = ((b ? b[j] : 0.0f) + a0 + a1) + (a2 + a3);
    }
}

/* acc[i, k] += sum_r D[r, i] X[r, k] and bacc[i] += sum_r D[r, i] (bacc may be NULL), over
   nr rows (row strides ds, xs, in lanes_t); register tiles of 2 x 4. */
static void outer_block(int64_t nr, int64_t nout, int64_t nin, const lanes_t *restrict D, int64_t ds,
                        const lanes_t *restrict X, int64_t xs, lanes_t *restrict acc, lanes_t *restrict bacc) {
    int64_t i = 0;
    for (; i + 2 <= nout; i += 2) {
        int64_t k = 0;
        for (; k + 4 <= nin; k += 4) {
            lanes_t *a0 = acc + i * nin + k, *a1 = a0 + nin;
            lanes_t s00 = a0[0], s01 = a0[1], s02 = a0[2], s03 = a0[3];
            lanes_t s10 = a1[0], s11 = a1[1], s12 = a1[2], s13 = a1[3];
            for (int64_t r = 0; r < nr; r++) {
                const lanes_t d0 = D[r * ds + i], d1 = D[r * ds + i + 1];
                const lanes_t *x = X + r * xs + k;
                const lanes_t x0 = x[0], x1 = x[1], x2 = x[2], x3 = x[3];
                s00 += d0 * x0; s01 += d0 * x1; s02 += d0 * x2; s03 += d0 * x3;
                s10 += d1 * x0; s11 += d1 * x1; s12 += d1 * x2; s13 += d1 * x3;
            }
            a0[0] = s00; a0[1] = s01; a0[2] = s02; a0[3] = s03;
            a1[0] = s10; a1[1] = s11; a1[2] = s12; a1[3] = s13;
        }
        for (; k < nin; k++) {
            lanes_t s0 = acc[i * nin + k], s1 = acc[(i + 1) * nin + k];
            for (int64_t r = 0; r < nr; r++) {
                s0 += D[r * ds + i] * X[r * xs + k];
                s1 += D[r * ds + i + 1] * X[r * xs + k];
            }
            acc[i * nin + k] = s0;
            acc[(i + 1) * nin + k] = s1;
        }
    }
    for (; i < nout; i++)
        for (int64_t k = 0; k < nin; k++) {
            lanes_t s = acc[i * nin + k];
            for (int64_t r = 0; r < nr; r++) s += D[r * ds + i] * X[r * xs + k];
            acc[i * nin + k] = s;
        }
    if (bacc)
        for (int64_t j = 0; j < nout; j++) {
            lanes_t s = bacc[j];
            for (int64_t r = 0; r < nr; r++) s += D[r * ds + j];
            bacc[j] = s;
        }
}

/* Gradient layout (flat, float32, as returned in `grad`): W_in (H, nX) = [W_F, W_C1, W_C2],
   b_in (H), W_x (3H, H), b_x (3H), U (3H, H), W_h (L, H, H), b_h (L, H), W_pm (N, H), b_pm (N),
   w_C (nC, N). */
double pmdrnn_lanes(int64_t mode, int64_t B, const int64_t *idx, const int64_t *lengths,
                    int64_t T, int64_t TC, int64_t nI, int64_t nC, int64_t H, int64_t N, int64_t L,
                    const real *X, const real *Cin, const real *G, const real *Y, const real *Wt,
                    const real *Win, const real *bF, const real *Wx, const real *bx, const real *U,
                    const real *Wh, const real *bh, const real *Wpm, const real *bpm, const real *Wout,
                    const real *WxT, const real *UhT, const real *UrzT, const real *WhT, const real *WpmT,
                    const real *WoutT, int64_t RS, real *work, real *grad) {
#ifdef HAVE_MXCSR
    /* Flush denormals to zero while the kernel runs: the phase kernels' tails (G ~ 1e-40
       far from a kernel's centre) would otherwise make every product with them a slow
       microcode assist (measured 3x slower). Changes values below 1.2e-38 only. */
    const unsigned int csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040); /* FTZ | DAZ */
#endif
    const int64_t H2 = 2 * H, H3 = 3 * H, nX = nI + 2 * nC;
    (void)RS; /* rows of work: the longest group (mode 1) or 1 */
    const int with_grad = mode == 1;
    const int64_t ngroups = (B + LANES - 1) / LANES;
    /* stored per row (for backpropagation through time), in lanes_t: */
    const int64_t oX = 0, oHIN = nX, oHP = oHIN + H, oR = oHP + H, oZ = oR + H, oN = oZ + H, oDH = oN + H;
    const int64_t rowF = oDH + H;
    lanes_t *rows = (lanes_t *)work; /* RS x rowF */
    /* gradient accumulators, per lane */
    const int64_t pWin = 0, pbF = pWin + H * nX, pWx = pbF + H, pbx = pWx + H3 * H, pU = pbx + H3;
    const int64_t pWh = pU + H3 * H, pbh = pWh + L * H * H, pWpm = pbh + L * H, pbpm = pWpm + N * H;
    const int64_t pWout = pbpm + N, nP = pWout + nC * N;
    lanes_t *acc = with_grad ? (lanes_t *)calloc(nP, sizeof(lanes_t)) : NULL;
    /* per-step vectors */
    const int64_t nbuf = H3 > N ? H3 : N;
    lanes_t *v = (lanes_t *)malloc(sizeof(lanes_t) * (nX + 3 * H3 + 3 * nbuf + 3 * nC + 1 + H * (L + 1)));
    lanes_t *x = v, *a = x + nX, *h = a + H3, *q = h + H3, *p = q + H3, *g = p + nbuf, *dy = g + nbuf;
    lanes_t *cp = dy + nbuf, *y = cp + 2 * nC, *w = y + nC, *ys = w + 1;
    /* blocks of RB rows for the weight-gradient accumulation: head (forward) and BPTT */
    const int64_t hbF = (L + 1) * H + N + nC + N + L * H; /* ys, hpm, dc, dv, dpre */
    const int64_t bbF = H3 + H + H;                       /* da, dain, q */
    lanes_t *hblk = with_grad ? (lanes_t *)malloc(sizeof(lanes_t) * RB * hbF) : NULL;
    lanes_t *bblk = with_grad ? (lanes_t *)malloc(sizeof(lanes_t) * RB * bbF) : NULL;
    lanes_t dh[H > 0 ? H : 1];
    double sse[LANES];
    for (int l = 0; l < LANES; l++) sse[l] = 0.0;

    for (int64_t gi = 0; gi < ngroups; gi++) {
        int64_t e[LANES], ln[LANES], bi[LANES], Tg = 0;
        for (int l = 0; l < LANES; l++) {
            const int64_t b = gi * LANES + l;
            bi[l] = b < B ? b : 0;
            e[l] = b < B ? idx[b] : 0;
            ln[l] = b < B ? lengths[e[l]] : 0;
            if (ln[l] > Tg) Tg = ln[l];
        }
        memset(h, 0, sizeof(lanes_t) * H);
        memset(cp, 0, sizeof(lanes_t) * 2 * nC);
        int64_t hb = 0; /* rows in the head block */
        for (int64_t t = 0; t < Tg; t++) {
            lanes_t *row = rows + (with_grad ? t : 0) * rowF;
            /* ---- this step's inputs, in lane layout ---- */
            real *xs = (real *)x, *gs = (real *)g, *yv = (real *)y, *wv = (real *)w;
            for (int l = 0; l < LANES; l++) {
                const int live = t < ln[l];
                const int64_t o = e[l] * T + t;
                for (int64_t k = 0; k < nI; k++) xs[k * LANES + l] = live ? X[o * nI + k] : 0.0f;
                for (int64_t i = 0; i < N; i++) gs[i * LANES + l] = live ? G[o * N + i] : 0.0f;
                for (int64_t c = 0; c < nC; c++) yv[c * LANES + l] = live ? Y[o * nC + c] : 0.0f;
                wv[l] = live ? Wt[o] : 0.0f;
                if (mode != 2) {
                    const int64_t oc = bi[l] * TC;
                    for (int64_t c = 0; c < nC; c++) {
                        xs[(nI + c) * LANES + l] = (live && t >= 1) ? Cin[(oc + t - 1) * nC + c] : 0.0f;
                        xs[(nI + nC + c) * LANES + l] = (live && t >= 2) ? Cin[(oc + t - 2) * nC + c] : 0.0f;
                    }
                }
            }
            if (mode == 2) /* free running: the model's own previous outputs */
                memcpy(x + nI, cp, sizeof(lanes_t) * 2 * nC);
            memcpy(row + oX, x, sizeof(lanes_t) * nX);
            memcpy(row + oHP, h, sizeof(lanes_t) * H);
            /* ---- input layer ---- */
            lanes_t *hin = row + oHIN;
            matvec(H, nX, Win, bF, x, a);
            for (int64_t i = 0; i < H; i++) hin[i] = tanh_v(a[i]);
            /* ---- GRU (paper eqs. 12-15) ---- */
            lanes_t *rg = row + oR, *zg = row + oZ, *ng = row + oN;
            matvec(H3, H, Wx, bx, hin, a);
            matvec(H2, H, U, NULL, h, dy);
            for (int64_t i = 0; i < H2; i++) a[i] += dy[i];
            for (int64_t i = 0; i < H; i++) {
                rg[i] = sigm_v(a[i]);
                zg[i] = sigm_v(a[H + i]);
                q[i] = rg[i] * h[i];
            }
            matvec(H, H, U + H2 * H, NULL, q, dy);
            for (int64_t i = 0; i < H; i++) {
                ng[i] = tanh_v(a[H2 + i] + dy[i]);
                ys[i] = zg[i] * h[i] + (1.0f - zg[i]) * ng[i];
            }
            memcpy(h, ys, sizeof(lanes_t) * H);
            /* ---- regular hidden layers ---- */
            for (int64_t l = 0; l < L; l++) {
                matvec(H, H, Wh + l * H * H, bh + l * H, ys + l * H, dy);
                for (int64_t i = 0; i < H; i++) ys[(l + 1) * H + i] = sigm_v(dy[i]);
            }
            /* ---- phase-modulated layer and output ---- */
            matvec(N, H, Wpm, bpm, ys + L * H, p);
            for (int64_t i = 0; i < N; i++) p[i] *= g[i];
            matvec(nC, N, Wout, NULL, p, dy);
            lanes_t dc[nC > 0 ? nC : 1];
            for (int64_t c = 0; c < nC; c++) {
                const lanes_t err = dy[c] - y[c];
                const lanes_t se = w[0] * err * err;
                for (int l = 0; l < LANES; l++) sse[l] += (double)se[l];
                dc[c] = 2.0f * w[0] * err;
            }
            if (mode == 2) {
                memcpy(cp + nC, cp, sizeof(lanes_t) * nC);
                memcpy(cp, dy, sizeof(lanes_t) * nC);
            }
            if (!with_grad) continue;
            /* ---- the head's backward (needs no future), into the head block ---- */
            lanes_t *hr = hblk + hb * hbF;
            lanes_t *bys = hr, *bhpm = bys + (L + 1) * H, *bdc = bhpm + N, *bdv = bdc + nC, *bdpre = bdv + N;
            memcpy(bys, ys, sizeof(lanes_t) * (L + 1) * H);
            memcpy(bhpm, p, sizeof(lanes_t) * N);
            memcpy(bdc, dc, sizeof(lanes_t) * nC);
            matvec(N, nC, WoutT, NULL, dc, bdv);
            for (int64_t i = 0; i < N; i++) bdv[i] *= g[i];
            matvec(H, N, WpmT, NULL, bdv, dy);
            for (int64_t l = L - 1; l >= 0; l--) {
                const lanes_t *yl = ys + (l + 1) * H;
                lanes_t *dp = bdpre + l * H;
                for (int64_t i = 0; i < H; i++) dp[i] = dy[i] * yl[i] * (1.0f - yl[i]);
                matvec(H, H, WhT + l * H * H, NULL, dp, dy);
            }
            memcpy(row + oDH, dy, sizeof(lanes_t) * H);
            if (++hb == RB || t == Tg - 1) {
                const int64_t oys = 0, ohpm = (L + 1) * H, odc = ohpm + N, odv = odc + nC, odp = odv + N;
                outer_block(hb, nC, N, hblk + odc, hbF, hblk + ohpm, hbF, acc + pWout, NULL);
                outer_block(hb, N, H, hblk + odv, hbF, hblk + oys + L * H, hbF, acc + pWpm, acc + pbpm);
                for (int64_t l = 0; l < L; l++)
                    outer_block(hb, H, H, hblk + odp + l * H, hbF, hblk + oys + l * H, hbF,
                                acc + pWh + l * H * H, acc + pbh + l * H);
                hb = 0;
            }
        }
        if (!with_grad) continue;
        /* ---- backpropagation through time, blocks of RB rows from the end ---- */
        memset(dh, 0, sizeof(lanes_t) * H);
        for (int64_t t = Tg - 1; t >= 0; t--) {
            const lanes_t *row = rows + t * rowF;
            const lanes_t *rg = row + oR, *zg = row + oZ, *ng = row + oN, *hp = row + oHP, *dhh = row + oDH;
            const int64_t t0 = t - t % RB; /* the block's first row */
            lanes_t *br = bblk + (t - t0) * bbF;
            lanes_t *da = br, *dain = da + H3, *bq = dain + H;
            for (int64_t i = 0; i < H; i++) {
                const lanes_t gs = dhh[i] + dh[i];
                dh[i] = gs * zg[i];
                da[H2 + i] = gs * (1.0f - zg[i]) * (1.0f - ng[i] * ng[i]);
                da[H + i] = gs * (hp[i] - ng[i]) * zg[i] * (1.0f - zg[i]);
                bq[i] = rg[i] * hp[i];
            }
            matvec(H, H, UhT, NULL, da + H2, q); /* U_h^T da_n */
            for (int64_t i = 0; i < H; i++) {
                dh[i] += q[i] * rg[i];
                da[i] = q[i] * hp[i] * rg[i] * (1.0f - rg[i]);
            }
            matvec(H, H2, UrzT, NULL, da, dy); /* U_r^T da_r + U_z^T da_z */
            for (int64_t i = 0; i < H; i++) dh[i] += dy[i];
            matvec(H, H3, WxT, NULL, da, dy);
            const lanes_t *hin = row + oHIN;
            for (int64_t i = 0; i < H; i++) dain[i] = dy[i] * (1.0f - hin[i] * hin[i]);
            if (t == t0) {
                const int64_t nr = (t0 + RB <= Tg ? RB : Tg - t0);
                const lanes_t *r0 = rows + t0 * rowF;
                outer_block(nr, H3, H, bblk, bbF, r0 + oHIN, rowF, acc + pWx, acc + pbx);
                outer_block(nr, H2, H, bblk, bbF, r0 + oHP, rowF, acc + pU, NULL);
                outer_block(nr, H, H, bblk + H2, bbF, bblk + H3 + H, bbF, acc + pU + H2 * H, NULL);
                outer_block(nr, H, nX, bblk + H3, bbF, r0 + oX, rowF, acc + pWin, acc + pbF);
            }
        }
    }
    if (with_grad) {
        for (int64_t k = 0; k < nP; k++) {
            double s = 0.0;
            for (int l = 0; l < LANES; l++) s += (double)acc[k][l];
            grad[k] = (real)s;
        }
    }
    free(acc);
    free(v);
    free(hblk);
    free(bblk);
    double total = 0.0;
    for (int l = 0; l < LANES; l++) total += sse[l];
#ifdef HAVE_MXCSR
    _mm_setcsr(csr);
#endif
    return total;
}
