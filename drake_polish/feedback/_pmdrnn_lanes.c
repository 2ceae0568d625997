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

   Two entry points of one signature: pmdrnn_lanes, the GRU's recurrent weights full (U
   (3H, H) = [U_r; U_z; U_h], FeedbackConfig.recurrence "full"), and pmdrnn_lanes_diagonal,
   the recurrent weights vectors (U (3H,) = [u_r; u_z; u_h], "diagonal": u_r o h, u_z o h,
   u_h o (r o h); UhT and UrzT are not read, its gradient is 3H numbers). The full path does
   the same arithmetic as before the diagonal one existed.

   Two threads (nthreads 2, modes 0 and 1): the sequences' recurrence and the rest are a
   pipeline. Thread A runs the input layer and the GRU forward, then the backpropagation
   through time; thread B follows a row behind with the head (hidden layers, phase layer,
   output, error, the head's backward) and accumulates every weight gradient, the BPTT
   ones from blocks A hands over. Each accumulator is written by one thread in the same
   order as with one thread: the results are bit for bit those of nthreads 1.

   Built by `pip install -e .` (setup.py; optional: without a C compiler training uses the
   numba kernel) and loaded with ctypes (pmdrnn_kernel.py); no Python API is used. */

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE__) || defined(__x86_64__)
#include <xmmintrin.h>
#define HAVE_MXCSR 1
#endif

#define LANES 8
#define RB 16   /* rows per block of weight-gradient accumulation */
#define NSLOT 4 /* BPTT blocks in flight between the two threads */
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

/* The same on a subset: out[r_j] = b[r_j] + sum_k W[r_j, c_k] x[c_k] for the rows r = sel
   (NULL: 0..nout-1) and columns c = cols (NULL: 0..nin-1) of W (row stride ldw). The phase
   layer runs on the phase kernels whose G is non-zero in some lane (about half of them:
   the others underflow to 0 in float32), which changes no result. */
static inline void matvec_idx(int64_t nout, const int64_t *restrict sel, int64_t nin,
                              const int64_t *restrict cols, int64_t ldw, const real *restrict W,
                              const real *restrict b, const lanes_t *restrict x, lanes_t *restrict out) {
    int64_t j = 0;
    for (; j + 4 <= nout; j += 4) {
        const int64_t r0 = sel ? sel[j] : j, r1 = sel ? sel[j + 1] : j + 1;
        const int64_t r2 = sel ? sel[j + 2] : j + 2, r3 = sel ? sel[j + 3] : j + 3;
        lanes_t a0 = {0}, a1 = {0}, a2 = {0}, a3 = {0};
        if (b) { a0 += b[r0]; a1 += b[r1]; a2 += b[r2]; a3 += b[r3]; }
        const real *restrict w0 = W + r0 * ldw, *restrict w1 = W + r1 * ldw, *restrict w2 = W + r2 * ldw,
                   *restrict w3 = W + r3 * ldw;
        for (int64_t k = 0; k < nin; k++) {
            const int64_t c = cols ? cols[k] : k;
            const lanes_t xk = x[c];
            a0 += w0[c] * xk; a1 += w1[c] * xk; a2 += w2[c] * xk; a3 += w3[c] * xk;
        }
        out[r0] = a0; out[r1] = a1; out[r2] = a2; out[r3] = a3;
    }
    for (; j < nout; j++) {
        const int64_t r = sel ? sel[j] : j;
        lanes_t a0 = {0}, a1 = {0};
        const real *restrict w = W + r * ldw;
        int64_t k = 0;
        for (; k + 2 <= nin; k += 2) {
            const int64_t c0 = cols ? cols[k] : k, c1 = cols ? cols[k + 1] : k + 1;
            a0 += w[c0] * x[c0]; a1 += w[c1] * x[c1];
        }
        for (; k < nin; k++) {
            const int64_t c = cols ? cols[k] : k;
            a0 += w[c] * x[c];
        }
        out[r] = (b ? b[r] : 0.0f) + (a0 + a1);
    }
}

/* acc[i, k] += sum_r D[r, i] X[r, k] and bacc[i] += sum_r D[r, i] (bacc may be NULL), over
   nr rows (row strides ds, xs, in lanes_t) and the output rows i = ilist (NULL: all nout);
   register tiles of 2 x 4. */
static void outer_block(int64_t nr, int64_t nout, const int64_t *restrict ilist, int64_t nin,
                        const lanes_t *restrict D, int64_t ds, const lanes_t *restrict X, int64_t xs,
                        lanes_t *restrict acc, lanes_t *restrict bacc) {
    int64_t ii = 0;
    for (; ii + 2 <= nout; ii += 2) {
        const int64_t i0 = ilist ? ilist[ii] : ii, i1 = ilist ? ilist[ii + 1] : ii + 1;
        int64_t k = 0;
        for (; k + 4 <= nin; k += 4) {
            lanes_t *a0 = acc + i0 * nin + k, *a1 = acc + i1 * nin + k;
            lanes_t s00 = a0[0], s01 = a0[1], s02 = a0[2], s03 = a0[3];
            lanes_t s10 = a1[0], s11 = a1[1], s12 = a1[2], s13 = a1[3];
            for (int64_t r = 0; r < nr; r++) {
                const lanes_t d0 = D[r * ds + i0], d1 = D[r * ds + i1];
                const lanes_t *x = X + r * xs + k;
                const lanes_t x0 = x[0], x1 = x[1], x2 = x[2], x3 = x[3];
                s00 += d0 * x0; s01 += d0 * x1; s02 += d0 * x2; s03 += d0 * x3;
                s10 += d1 * x0; s11 += d1 * x1; s12 += d1 * x2; s13 += d1 * x3;
            }
            a0[0] = s00; a0[1] = s01; a0[2] = s02; a0[3] = s03;
            a1[0] = s10; a1[1] = s11; a1[2] = s12; a1[3] = s13;
        }
        for (; k < nin; k++) {
            lanes_t s0 = acc[i0 * nin + k], s1 = acc[i1 * nin + k];
            for (int64_t r = 0; r < nr; r++) {
                s0 += D[r * ds + i0] * X[r * xs + k];
                s1 += D[r * ds + i1] * X[r * xs + k];
            }
            acc[i0 * nin + k] = s0;
            acc[i1 * nin + k] = s1;
        }
    }
    for (; ii < nout; ii++) {
        const int64_t i = ilist ? ilist[ii] : ii;
        for (int64_t k = 0; k < nin; k++) {
            lanes_t s = acc[i * nin + k];
            for (int64_t r = 0; r < nr; r++) s += D[r * ds + i] * X[r * xs + k];
            acc[i * nin + k] = s;
        }
    }
    if (bacc)
        for (int64_t jj = 0; jj < nout; jj++) {
            const int64_t j = ilist ? ilist[jj] : jj;
            lanes_t s = bacc[j];
            for (int64_t r = 0; r < nr; r++) s += D[r * ds + j];
            bacc[j] = s;
        }
}

/* Everything one call shares between its two roles (A: recurrence, B: head and gradients). */
typedef struct {
    int64_t mode, T, TC, nI, nC, H, N, L, nX;
    int64_t diag; /* 1: U is the vector [u_r; u_z; u_h] (3H), the recurrence elementwise */
    const real *X, *Cin, *G, *Y, *Wt;
    const real *Win, *bF, *Wx, *bx, *U, *Wh, *bh, *Wpm, *bpm, *Wout, *WxT, *UhT, *UrzT, *WhT, *WpmT, *WoutT;
    /* per-row storage (one row per time step of the group) and its fields, in lanes_t;
       rs = 0: every step in row 0 (one thread, no gradients) */
    lanes_t *rows;
    int64_t rowF, oHIN, oHP, oR, oZ, oN, oYS, oDH, rs;
    /* the group's inputs in lane layout, per step: x = [dF, C_{t-1}, C_{t-2}], G, Y, weight;
       gnz (Tg, N): G != 0 in some lane */
    lanes_t *gath;
    int64_t gF, gG, gY, gW;
    char *gnz;
    /* gradient accumulators (per lane) and their offsets */
    lanes_t *acc;
    int64_t pWin, pbF, pWx, pbx, pU, pWh, pbh, pWpm, pbpm, pWout, nP;
    /* the current group of LANES sequences */
    int64_t e[LANES], ln[LANES], bi[LANES], Tg;
    lanes_t *cp; /* mode 2: the model's C_{t-1}, C_{t-2} (2 nC) */
    double sse[LANES];
    /* BPTT blocks from A to B */
    int64_t bbF;
    lanes_t *ring; /* NSLOT x RB x bbF */
    _Atomic int64_t fwd_done, head_done, blocks_made, blocks_used;
} ctx_t;

/* scratch of role A */
typedef struct { lanes_t *x, *a, *h, *q, *dy, *dh; } scr_a;
/* scratch of role B */
typedef struct {
    lanes_t *g, *y, *w, *p, *dy, *ys, *dc, *blk;
    int64_t hbF, hb;
    char *gnz, *bnz;
    int64_t *act;
} scr_b;

static void wait_ge(_Atomic int64_t *c, int64_t v) {
    int spins = 0;
    while (atomic_load_explicit(c, memory_order_acquire) < v) {
        if (++spins < 200) {
#if defined(__x86_64__) || defined(__i386__)
            __builtin_ia32_pause();
#endif
        } else {
            sched_yield(); /* the machine may be shared: do not hold a core while waiting */
            spins = 0;
        }
    }
}

static int scr_a_init(const ctx_t *c, scr_a *s) {
    const int64_t H3 = 3 * c->H;
    lanes_t *v = (lanes_t *)malloc(sizeof(lanes_t) * (c->nX + 5 * H3 + c->H));
    if (!v) return 0;
    s->x = v; s->a = v + c->nX; s->h = s->a + H3; s->q = s->h + H3; s->dy = s->q + H3; s->dh = s->dy + H3;
    return 1;
}

static int scr_b_init(const ctx_t *c, scr_b *s) {
    const int64_t H = c->H, N = c->N, L = c->L, nC = c->nC, nb = (H > N ? H : N) + nC;
    s->hbF = (L + 1) * H + N + nC + N + L * H; /* ys, hpm, dc, dv, dpre */
    lanes_t *v = (lanes_t *)malloc(sizeof(lanes_t) * (N + nC + 1 + N + nb + (L + 1) * H + nC + RB * s->hbF));
    s->bnz = (char *)calloc(N + 1, 1);
    s->act = (int64_t *)malloc(sizeof(int64_t) * (N + 1));
    if (!v || !s->bnz || !s->act) { free(v); free(s->bnz); free(s->act); return 0; }
    s->g = v; s->y = s->g + N; s->w = s->y + nC; s->p = s->w + 1; s->dy = s->p + N; s->ys = s->dy + nb;
    s->dc = s->ys + (L + 1) * H; s->blk = s->dc + nC;
    s->gnz = NULL; /* the step's row of ctx gnz */
    s->hb = 0;
    return 1;
}

static void scr_b_free(scr_b *s) { free(s->g); free(s->bnz); free(s->act); }

/* The group's inputs in lane layout (zeros past each sequence's end), read once: scattering
   them step by step stalled the vector loads that follow on store forwarding. */
static void gather_group(ctx_t *c) {
    const int64_t nI = c->nI, nC = c->nC, N = c->N, gF = c->gF;
    memset(c->gnz, 0, c->Tg * N);
    for (int l = 0; l < LANES; l++) {
        const int64_t e = c->e[l], ln = c->ln[l], oc = c->bi[l] * c->TC;
        for (int64_t t = 0; t < c->Tg; t++) {
            real *gt = (real *)(c->gath + t * gF);
            const int live = t < ln;
            const int64_t o = e * c->T + t;
            for (int64_t k = 0; k < nI; k++) gt[k * LANES + l] = live ? c->X[o * nI + k] : 0.0f;
            for (int64_t k = 0; k < nC; k++) {
                real c1 = 0.0f, c2 = 0.0f;
                if (c->mode != 2 && live) {
                    if (t >= 1) c1 = c->Cin[(oc + t - 1) * nC + k];
                    if (t >= 2) c2 = c->Cin[(oc + t - 2) * nC + k];
                }
                gt[(nI + k) * LANES + l] = c1;
                gt[(nI + nC + k) * LANES + l] = c2;
            }
            real *gg = gt + c->gG * LANES;
            char *nz = c->gnz + t * N;
            for (int64_t i = 0; i < N; i++) {
                const real gv = live ? c->G[o * N + i] : 0.0f;
                gg[i * LANES + l] = gv;
                nz[i] |= gv != 0.0f; /* with DAZ a denormal compares equal to 0 */
            }
            for (int64_t k = 0; k < nC; k++) gt[(c->gY + k) * LANES + l] = live ? c->Y[o * nC + k] : 0.0f;
            gt[c->gW * LANES + l] = live ? c->Wt[o] : 0.0f;
        }
    }
}

/* A: input layer and GRU of row t (stores the row) */
static void gru_row(const ctx_t *c, scr_a *s, int64_t t) {
    const int64_t H = c->H, H2 = 2 * H, H3 = 3 * H, nI = c->nI, nC = c->nC;
    lanes_t *row = c->rows + t * c->rs * c->rowF;
    lanes_t *x = c->gath + t * c->gF, *a = s->a, *h = s->h, *q = s->q, *dy = s->dy;
    if (c->mode == 2) /* free running: the model's own previous outputs */
        memcpy(x + nI, c->cp, sizeof(lanes_t) * 2 * nC);
    memcpy(row + c->oHP, h, sizeof(lanes_t) * H);
    lanes_t *hin = row + c->oHIN, *rg = row + c->oR, *zg = row + c->oZ, *ng = row + c->oN, *ys = row + c->oYS;
    matvec(H, c->nX, c->Win, c->bF, x, a);
    for (int64_t i = 0; i < H; i++) hin[i] = tanh_v(a[i]);
    /* GRU (paper eqs. 12-15) */
    matvec(H3, H, c->Wx, c->bx, hin, a);
    if (c->diag)
        for (int64_t i = 0; i < H; i++) { dy[i] = c->U[i] * h[i]; dy[H + i] = c->U[H + i] * h[i]; }
    else
        matvec(H2, H, c->U, NULL, h, dy);
    for (int64_t i = 0; i < H2; i++) a[i] += dy[i];
    for (int64_t i = 0; i < H; i++) {
        rg[i] = sigm_v(a[i]);
        zg[i] = sigm_v(a[H + i]);
        q[i] = rg[i] * h[i];
    }
    if (c->diag)
        for (int64_t i = 0; i < H; i++) dy[i] = c->U[H2 + i] * q[i];
    else
        matvec(H, H, c->U + H2 * H, NULL, q, dy);
    for (int64_t i = 0; i < H; i++) {
        ng[i] = tanh_v(a[H2 + i] + dy[i]);
        ys[i] = zg[i] * h[i] + (1.0f - zg[i]) * ng[i];
        h[i] = ys[i];
    }
}

/* B: hidden layers, phase layer, output and error of row t; with gradients the head's
   backward (dLoss/dh of the GRU output into the row) and its weight gradients by blocks */
static void head_row(ctx_t *c, scr_b *s, int64_t t) {
    const int64_t H = c->H, N = c->N, L = c->L, nC = c->nC;
    lanes_t *row = c->rows + t * c->rs * c->rowF;
    const lanes_t *gt = c->gath + t * c->gF, *g = gt + c->gG, *y = gt + c->gY, *w = gt + c->gW;
    lanes_t *p = s->p, *dy = s->dy, *ys = s->ys, *dc = s->dc;
    const lanes_t zerov = {0};
    s->gnz = c->gnz + t * N;
    memcpy(ys, row + c->oYS, sizeof(lanes_t) * H);
    for (int64_t l = 0; l < L; l++) {
        matvec(H, H, c->Wh + l * H * H, c->bh + l * H, ys + l * H, dy);
        for (int64_t i = 0; i < H; i++) ys[(l + 1) * H + i] = sigm_v(dy[i]);
    }
    /* phase-modulated layer (on the kernels with G != 0) and output */
    int64_t nact = 0;
    for (int64_t i = 0; i < N; i++) {
        if (s->gnz[i]) s->act[nact++] = i;
        else p[i] = zerov; /* G = 0: h_pm = 0 */
        s->bnz[i] |= s->gnz[i];
    }
    matvec_idx(nact, s->act, H, NULL, H, c->Wpm, c->bpm, ys + L * H, p);
    for (int64_t a = 0; a < nact; a++) p[s->act[a]] *= g[s->act[a]];
    matvec_idx(nC, NULL, nact, s->act, N, c->Wout, NULL, p, dy);
    for (int64_t k = 0; k < nC; k++) {
        const lanes_t err = dy[k] - y[k];
        const lanes_t se = w[0] * err * err;
        for (int l = 0; l < LANES; l++) c->sse[l] += (double)se[l];
        dc[k] = 2.0f * w[0] * err;
    }
    if (c->mode == 2) {
        memcpy(c->cp + nC, c->cp, sizeof(lanes_t) * nC);
        memcpy(c->cp, dy, sizeof(lanes_t) * nC);
    }
    if (c->mode != 1) return;
    /* the head's backward (needs no future), into the block */
    const int64_t hbF = s->hbF;
    lanes_t *hr = s->blk + s->hb * hbF;
    lanes_t *bys = hr, *bhpm = bys + (L + 1) * H, *bdc = bhpm + N, *bdv = bdc + nC, *bdpre = bdv + N;
    memcpy(bys, ys, sizeof(lanes_t) * (L + 1) * H);
    memcpy(bhpm, p, sizeof(lanes_t) * N);
    memcpy(bdc, dc, sizeof(lanes_t) * nC);
    for (int64_t i = 0; i < N; i++)
        if (!s->gnz[i]) bdv[i] = zerov;
    matvec_idx(nact, s->act, nC, NULL, nC, c->WoutT, NULL, dc, bdv);
    for (int64_t a = 0; a < nact; a++) bdv[s->act[a]] *= g[s->act[a]];
    matvec_idx(H, NULL, nact, s->act, N, c->WpmT, NULL, bdv, dy);
    for (int64_t l = L - 1; l >= 0; l--) {
        const lanes_t *yl = ys + (l + 1) * H;
        lanes_t *dp = bdpre + l * H;
        for (int64_t i = 0; i < H; i++) dp[i] = dy[i] * yl[i] * (1.0f - yl[i]);
        matvec(H, H, c->WhT + l * H * H, NULL, dp, dy);
    }
    memcpy(row + c->oDH, dy, sizeof(lanes_t) * H);
    if (++s->hb == RB || t == c->Tg - 1) {
        const int64_t hb = s->hb, ohpm = (L + 1) * H, odc = ohpm + N, odv = odc + nC, odp = odv + N;
        int64_t nb = 0; /* the phase kernels active in some row of the block */
        for (int64_t i = 0; i < N; i++)
            if (s->bnz[i]) s->act[nb++] = i;
        memset(s->bnz, 0, N);
        lanes_t *acc = c->acc, *blk = s->blk;
        outer_block(hb, nC, NULL, N, blk + odc, hbF, blk + ohpm, hbF, acc + c->pWout, NULL);
        outer_block(hb, nb, s->act, H, blk + odv, hbF, blk + L * H, hbF, acc + c->pWpm, acc + c->pbpm);
        for (int64_t l = 0; l < L; l++)
            outer_block(hb, H, NULL, H, blk + odp + l * H, hbF, blk + l * H, hbF,
                        acc + c->pWh + l * H * H, acc + c->pbh + l * H);
        s->hb = 0;
    }
}

/* A: backpropagation through time at row t (dh carried from t+1), into the block slot br */
static void bptt_row(const ctx_t *c, scr_a *s, int64_t t, lanes_t *br) {
    const int64_t H = c->H, H2 = 2 * H, H3 = 3 * H;
    const lanes_t *row = c->rows + t * c->rowF;
    const lanes_t *rg = row + c->oR, *zg = row + c->oZ, *ng = row + c->oN, *hp = row + c->oHP;
    const lanes_t *dhh = row + c->oDH, *hin = row + c->oHIN;
    lanes_t *da = br, *dain = da + H3, *bq = dain + H, *dh = s->dh, *q = s->q, *dy = s->dy;
    for (int64_t i = 0; i < H; i++) {
        const lanes_t gs = dhh[i] + dh[i];
        dh[i] = gs * zg[i];
        da[H2 + i] = gs * (1.0f - zg[i]) * (1.0f - ng[i] * ng[i]);
        da[H + i] = gs * (hp[i] - ng[i]) * zg[i] * (1.0f - zg[i]);
        bq[i] = rg[i] * hp[i];
    }
    if (c->diag)
        for (int64_t i = 0; i < H; i++) q[i] = c->U[H2 + i] * da[H2 + i]; /* u_h o da_n */
    else
        matvec(H, H, c->UhT, NULL, da + H2, q); /* U_h^T da_n */
    for (int64_t i = 0; i < H; i++) {
        dh[i] += q[i] * rg[i];
        da[i] = q[i] * hp[i] * rg[i] * (1.0f - rg[i]);
    }
    if (c->diag) /* u_r o da_r + u_z o da_z */
        for (int64_t i = 0; i < H; i++) dy[i] = c->U[i] * da[i] + c->U[H + i] * da[H + i];
    else
        matvec(H, H2, c->UrzT, NULL, da, dy); /* U_r^T da_r + U_z^T da_z */
    for (int64_t i = 0; i < H; i++) dh[i] += dy[i];
    matvec(H, H3, c->WxT, NULL, da, dy);
    for (int64_t i = 0; i < H; i++) dain[i] = dy[i] * (1.0f - hin[i] * hin[i]);
}

/* B (or A alone): the weight gradients of the BPTT block of rows t0 .. t0 + nr - 1 */
static void bptt_flush(ctx_t *c, int64_t t0, int64_t nr, const lanes_t *blk) {
    const int64_t H = c->H, H2 = 2 * H, H3 = 3 * H, bbF = c->bbF, rowF = c->rowF;
    const lanes_t *r0 = c->rows + t0 * rowF;
    lanes_t *acc = c->acc;
    outer_block(nr, H3, NULL, H, blk, bbF, r0 + c->oHIN, rowF, acc + c->pWx, acc + c->pbx);
    if (c->diag) { /* the diagonals of the outer products only: da_r o h_{t-1}, ..., da_n o q */
        lanes_t *gu = acc + c->pU;
        for (int64_t i = 0; i < H; i++) {
            lanes_t sr = gu[i], sz = gu[H + i], sn = gu[H2 + i];
            for (int64_t r = 0; r < nr; r++) {
                const lanes_t *b = blk + r * bbF;
                const lanes_t hp = r0[r * rowF + c->oHP + i];
                sr += b[i] * hp;
                sz += b[H + i] * hp;
                sn += b[H2 + i] * b[H3 + H + i];
            }
            gu[i] = sr; gu[H + i] = sz; gu[H2 + i] = sn;
        }
    } else {
        outer_block(nr, H2, NULL, H, blk, bbF, r0 + c->oHP, rowF, acc + c->pU, NULL);
        outer_block(nr, H, NULL, H, blk + H2, bbF, blk + H3 + H, bbF, acc + c->pU + H2 * H, NULL);
    }
    outer_block(nr, H, NULL, c->nX, blk + H3, bbF, c->gath + t0 * c->gF, c->gF, acc + c->pWin, acc + c->pbF);
}

static int64_t block_start(const ctx_t *c, int64_t kb) { return ((c->Tg - 1) / RB - kb) * RB; }

static void set_ftz(void) {
#ifdef HAVE_MXCSR
    _mm_setcsr(_mm_getcsr() | 0x8040); /* FTZ | DAZ */
#endif
}

typedef struct { ctx_t *c; scr_b *s; } worker_arg;

/* role B in the pipeline: heads of all rows, then the BPTT blocks as A hands them over */
static void *worker(void *arg) {
    ctx_t *c = ((worker_arg *)arg)->c;
    scr_b *s = ((worker_arg *)arg)->s;
    set_ftz(); /* MXCSR is per thread */
    for (int64_t t = 0; t < c->Tg; t++) {
        wait_ge(&c->fwd_done, t + 1);
        head_row(c, s, t);
    }
    atomic_store_explicit(&c->head_done, c->Tg, memory_order_release);
    if (c->mode == 1) {
        const int64_t nblocks = (c->Tg + RB - 1) / RB;
        for (int64_t kb = 0; kb < nblocks; kb++) {
            wait_ge(&c->blocks_made, kb + 1);
            const int64_t t0 = block_start(c, kb), nr = t0 + RB <= c->Tg ? RB : c->Tg - t0;
            bptt_flush(c, t0, nr, c->ring + (kb % NSLOT) * RB * c->bbF);
            atomic_store_explicit(&c->blocks_used, kb + 1, memory_order_release);
        }
    }
    return NULL;
}

/* Gradient layout (flat, float32, as returned in `grad`): W_in (H, nX) = [W_F, W_C1, W_C2],
   b_in (H), W_x (3H, H), b_x (3H), U (3H, H; diag: 3H), W_h (L, H, H), b_h (L, H), W_pm (N, H),
   b_pm (N), w_C (nC, N). work: RS >= the longest sequence of idx rows of rowF lanes_t (see
   below). Returns the SSE, or -1 if memory ran out. */
static double run(int64_t diag, int64_t mode, int64_t nthreads, int64_t B, const int64_t *idx,
                  const int64_t *lengths, int64_t T, int64_t TC, int64_t nI, int64_t nC, int64_t H,
                  int64_t N, int64_t L, const real *X, const real *Cin, const real *G, const real *Y,
                  const real *Wt, const real *Win, const real *bF, const real *Wx, const real *bx,
                  const real *U, const real *Wh, const real *bh, const real *Wpm, const real *bpm,
                  const real *Wout, const real *WxT, const real *UhT, const real *UrzT, const real *WhT,
                  const real *WpmT, const real *WoutT, int64_t RS, real *work, real *grad) {

#ifdef HAVE_MXCSR
    /* Flush denormals to zero while the kernel runs: the phase kernels' tails (G ~ 1e-40
       far from a kernel's centre) would otherwise make every product with them a slow
       microcode assist (measured 3x slower). Changes values below 1.2e-38 only. */
    const unsigned int csr = _mm_getcsr();
#endif
    set_ftz();
    ctx_t c;
    memset(&c, 0, sizeof c);
    c.diag = diag != 0;
    c.mode = mode; c.T = T; c.TC = TC; c.nI = nI; c.nC = nC; c.H = H; c.N = N; c.L = L;
    c.nX = nI + 2 * nC;
    c.X = X; c.Cin = Cin; c.G = G; c.Y = Y; c.Wt = Wt;
    c.Win = Win; c.bF = bF; c.Wx = Wx; c.bx = bx; c.U = U; c.Wh = Wh; c.bh = bh; c.Wpm = Wpm;
    c.bpm = bpm; c.Wout = Wout; c.WxT = WxT; c.UhT = UhT; c.UrzT = UrzT; c.WhT = WhT; c.WpmT = WpmT;
    c.WoutT = WoutT;
    const int64_t H3 = 3 * H;
    /* the row: h_in, h_{t-1}, r, z, n, h_t, dLoss/dh_t from the head; then the inputs */
    c.oHIN = 0; c.oHP = c.oHIN + H; c.oR = c.oHP + H; c.oZ = c.oR + H; c.oN = c.oZ + H;
    c.oYS = c.oN + H; c.oDH = c.oYS + H; c.rowF = c.oDH + H;
    c.gG = c.nX; c.gY = c.gG + N; c.gW = c.gY + nC; c.gF = c.gW + 1;
    c.rows = (lanes_t *)work;
    c.gath = c.rows + RS * c.rowF;
    c.gnz = (char *)malloc(RS * N + 1);
    c.pWin = 0; c.pbF = c.pWin + H * c.nX; c.pWx = c.pbF + H; c.pbx = c.pWx + H3 * H; c.pU = c.pbx + H3;
    c.pWh = c.pU + (c.diag ? H3 : H3 * H); c.pbh = c.pWh + L * H * H; c.pWpm = c.pbh + L * H; c.pbpm = c.pWpm + N * H;
    c.pWout = c.pbpm + N; c.nP = c.pWout + nC * N;
    c.bbF = H3 + H + H; /* da, dain, q */
    const int with_grad = mode == 1;
    const int threaded = nthreads >= 2 && mode != 2; /* free running feeds C back: sequential */
    c.acc = with_grad ? (lanes_t *)calloc(c.nP, sizeof(lanes_t)) : NULL;
    c.ring = with_grad ? (lanes_t *)malloc(sizeof(lanes_t) * NSLOT * RB * c.bbF) : NULL;
    c.cp = (lanes_t *)calloc(2 * nC + 1, sizeof(lanes_t));
    scr_a sa;
    scr_b sb;
    double total = -1.0;
    int ok_a = scr_a_init(&c, &sa), ok_b = scr_b_init(&c, &sb);
    if (!ok_a || !ok_b || !c.cp || !c.gnz || (with_grad && (!c.acc || !c.ring))) goto done;
    for (int l = 0; l < LANES; l++) c.sse[l] = 0.0;

    for (int64_t gi = 0; gi < (B + LANES - 1) / LANES; gi++) {
        c.Tg = 0;
        for (int l = 0; l < LANES; l++) {
            const int64_t b = gi * LANES + l;
            c.bi[l] = b < B ? b : 0;
            c.e[l] = b < B ? idx[b] : 0;
            c.ln[l] = b < B ? lengths[c.e[l]] : 0;
            if (c.ln[l] > c.Tg) c.Tg = c.ln[l];
        }
        memset(sa.h, 0, sizeof(lanes_t) * H);
        memset(sa.dh, 0, sizeof(lanes_t) * H);
        memset(c.cp, 0, sizeof(lanes_t) * 2 * nC);
        memset(sb.bnz, 0, N);
        sb.hb = 0;
        gather_group(&c);
        const int64_t nblocks = (c.Tg + RB - 1) / RB;
        pthread_t th;
        worker_arg wa = {&c, &sb};
        int spawned = 0;
        if (threaded) {
            atomic_store(&c.fwd_done, 0);
            atomic_store(&c.head_done, 0);
            atomic_store(&c.blocks_made, 0);
            atomic_store(&c.blocks_used, 0);
            spawned = pthread_create(&th, NULL, worker, &wa) == 0;
        }
        c.rs = (with_grad || spawned) ? 1 : 0;
        if (spawned) {
            for (int64_t t = 0; t < c.Tg; t++) {
                gru_row(&c, &sa, t);
                atomic_store_explicit(&c.fwd_done, t + 1, memory_order_release);
            }
            if (with_grad) {
                wait_ge(&c.head_done, c.Tg);
                for (int64_t kb = 0; kb < nblocks; kb++) {
                    const int64_t t0 = block_start(&c, kb), t1 = t0 + RB <= c.Tg ? t0 + RB : c.Tg;
                    wait_ge(&c.blocks_used, kb + 1 - NSLOT); /* the slot is free */
                    lanes_t *slot = c.ring + (kb % NSLOT) * RB * c.bbF;
                    for (int64_t t = t1 - 1; t >= t0; t--) bptt_row(&c, &sa, t, slot + (t - t0) * c.bbF);
                    atomic_store_explicit(&c.blocks_made, kb + 1, memory_order_release);
                }
            }
            pthread_join(th, NULL);
        } else {
            for (int64_t t = 0; t < c.Tg; t++) {
                gru_row(&c, &sa, t);
                head_row(&c, &sb, t);
            }
            if (with_grad)
                for (int64_t kb = 0; kb < nblocks; kb++) {
                    const int64_t t0 = block_start(&c, kb), t1 = t0 + RB <= c.Tg ? t0 + RB : c.Tg;
                    for (int64_t t = t1 - 1; t >= t0; t--) bptt_row(&c, &sa, t, c.ring + (t - t0) * c.bbF);
                    bptt_flush(&c, t0, t1 - t0, c.ring);
                }
        }
    }
    if (with_grad) {
        for (int64_t k = 0; k < c.nP; k++) {
            double s = 0.0;
            for (int l = 0; l < LANES; l++) s += (double)c.acc[k][l];
            grad[k] = (real)s;
        }
    }
    total = 0.0;
    for (int l = 0; l < LANES; l++) total += c.sse[l];
done:
    free(c.acc);
    free(c.ring);
    free(c.cp);
    free(c.gnz);
    if (ok_a) free(sa.x);
    if (ok_b) scr_b_free(&sb);
#ifdef HAVE_MXCSR
    _mm_setcsr(csr);
#endif
    return total;
}

#define LANES_ARGS                                                                                      \
    int64_t mode, int64_t nthreads, int64_t B, const int64_t *idx, const int64_t *lengths, int64_t T,   \
        int64_t TC, int64_t nI, int64_t nC, int64_t H, int64_t N, int64_t L, const real *X,             \
        const real *Cin, const real *G, const real *Y, const real *Wt, const real *Win, const real *bF,  \
        const real *Wx, const real *bx, const real *U, const real *Wh, const real *bh, const real *Wpm,  \
        const real *bpm, const real *Wout, const real *WxT, const real *UhT, const real *UrzT,          \
        const real *WhT, const real *WpmT, const real *WoutT, int64_t RS, real *work, real *grad
#define LANES_PASS                                                                                      \
    mode, nthreads, B, idx, lengths, T, TC, nI, nC, H, N, L, X, Cin, G, Y, Wt, Win, bF, Wx, bx, U, Wh,   \
        bh, Wpm, bpm, Wout, WxT, UhT, UrzT, WhT, WpmT, WoutT, RS, work, grad

/* full recurrence: U (3H, H), UhT = U_h^T (H, H), UrzT = [U_r; U_z]^T (H, 2H) */
double pmdrnn_lanes(LANES_ARGS) { return run(0, LANES_PASS); }

/* diagonal recurrence: U (3H,) = [u_r; u_z; u_h]; UhT, UrzT unused */
double pmdrnn_lanes_diagonal(LANES_ARGS) { return run(1, LANES_PASS); }
