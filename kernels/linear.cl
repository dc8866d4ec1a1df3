/* Batched linear layers as register-blocked GEMMs.
 *
 * Every work-item owns an NC_TM x NC_VN*NC_VW block of the output (NC_VW = 8
 * or 16, a float vector; NC_VN = 1 or 2 of them), runs the whole reduction in a fixed order, and writes
 * its block once: results do not depend on the work-group size, and no
 * atomics are needed.  Loads along the block's columns are vloadn from a
 * row-major matrix; full blocks take a fast loop, the right/bottom edges a
 * guarded one (rows are clamped, columns masked).
 *
 *   linear_fwd: y[n][o]        = act(b[o] + x1[n][:] wt[:k1][o] + x2[n][:] wt[k1:][o])
 *   linear_dx:  dx[n][k]      (+)= sum_o dz[n][o] w[o][koff + k]
 *   linear_dw:  dw[o][koff+k] (+)= sum_n dz[n][o] x[n][k]
 * The B operand of linear_fwd (w transposed) and of linear_dx (w) is first
 * packed by linear_pack into column panels: panel cb holds B's columns
 * cb*BW .. cb*BW + BW - 1 (BW = NC_VN * NC_VW, zero past the last column)
 * row after row, so a work-item streams one contiguous panel instead of
 * rows a K-float stride apart (which map onto a few L1 sets). */

#ifndef NC_VW
#define NC_VW 16
#endif
#if NC_VW == 16
typedef float16 vt;
#define VLOAD vload16
#define VSTORE vstore16
#elif NC_VW == 8
typedef float8 vt;
#define VLOAD vload8
#define VSTORE vstore8
#else
#error "NC_VW must be 8 or 16"
#endif

typedef union {
    vt v;
    float s[NC_VW];
} vt_u;

/* NC_VW consecutive floats from p[c0..], zero past ncols */
inline vt load_masked(__global const float *p, int c0, int ncols)
{
    vt_u u;
    for (int i = 0; i < NC_VW; i++)
        u.s[i] = c0 + i < ncols ? p[c0 + i] : 0.0f;
    return u.v;
}

inline void store_row(__global float *p, int c0, int ncols, vt v, int accum)
{
    if (c0 + NC_VW <= ncols) {
        if (accum)
            v += VLOAD(0, p + c0);
        VSTORE(v, 0, p + c0);
    } else {
        vt_u u;
        u.v = v;
        for (int i = 0; i < NC_VW && c0 + i < ncols; i++)
            p[c0 + i] = accum ? p[c0 + i] + u.s[i] : u.s[i];
    }
}

/* nc_act and nc_act_grad on a whole vector (the same cases, NaN kept):
 * nc_act8/16, nc_act_grad8/16, and nc_actv / nc_act_gradv on vt */
#define NC_DEF_ACT(T, S)                                                       \
    inline T nc_act##S(int a, T x)                                             \
    {                                                                          \
        switch (a) {                                                           \
        case 1: return select(x, (T)(0.0f), x < 0.0f);                        \
        case 2: return 1.0f / (1.0f + exp(-x));                                \
        case 3: return select(log1p(exp(x)), x, x > 20.0f);                    \
        case 4: return exp(select(x, (T)(NC_EXP_CLAMP), x > NC_EXP_CLAMP));    \
        default: return x;                                                     \
        }                                                                      \
    }                                                                          \
    inline T nc_act_grad##S(int a, T y)                                        \
    {                                                                          \
        T r;                                                                   \
        switch (a) {                                                           \
        case 1: r = select((T)(0.0f), (T)(1.0f), y > 0.0f); break;             \
        case 2: r = y * (1.0f - y); break;                                     \
        case 3: r = -expm1(-y); break;                                         \
        case 4: r = select((T)(0.0f), y, y < exp(NC_EXP_CLAMP)); break;        \
        default: r = (T)(1.0f);                                                \
        }                                                                      \
        return select(r, y, isnan(y));                                         \
    }
NC_DEF_ACT(float8, 8)
NC_DEF_ACT(float16, 16)
#if NC_VW == 16
#define nc_actv nc_act16
#define nc_act_gradv nc_act_grad16
#else
#define nc_actv nc_act8
#define nc_act_gradv nc_act_grad8
#endif

/* NC_REP(X, a, b): X(0, a, b) X(1, a, b) ... X(NC_TM - 1, a, b).  The
 * NC_TM accumulators and row pointers are named variables (acc0, acc1, ...)
 * rather than arrays: PoCL's work-item loops keep private arrays in memory,
 * so an array accumulator costs a load and a store per fma chain step. */
#define NC_R1(X, a, b) X(0, a, b)
#define NC_R2(X, a, b) NC_R1(X, a, b) X(1, a, b)
#define NC_R3(X, a, b) NC_R2(X, a, b) X(2, a, b)
#define NC_R4(X, a, b) NC_R3(X, a, b) X(3, a, b)
#define NC_R5(X, a, b) NC_R4(X, a, b) X(4, a, b)
#define NC_R6(X, a, b) NC_R5(X, a, b) X(5, a, b)
#define NC_R7(X, a, b) NC_R6(X, a, b) X(6, a, b)
#define NC_R8(X, a, b) NC_R7(X, a, b) X(7, a, b)
#define NC_R9(X, a, b) NC_R8(X, a, b) X(8, a, b)
#define NC_R10(X, a, b) NC_R9(X, a, b) X(9, a, b)
#define NC_R11(X, a, b) NC_R10(X, a, b) X(10, a, b)
#define NC_R12(X, a, b) NC_R11(X, a, b) X(11, a, b)
#define NC_R13(X, a, b) NC_R12(X, a, b) X(12, a, b)
#define NC_R14(X, a, b) NC_R13(X, a, b) X(13, a, b)
#define NC_R15(X, a, b) NC_R14(X, a, b) X(14, a, b)
#define NC_R16(X, a, b) NC_R15(X, a, b) X(15, a, b)
#define NC_RN_(n, X, a, b) NC_R##n(X, a, b)
#define NC_RN(n, X, a, b) NC_RN_(n, X, a, b)
#define NC_REP(X, a, b) NC_RN(NC_TM, X, a, b)

/* NC_VN (1 or 2) vectors per block: a block is NC_TM rows x NC_VN * NC_VW
 * columns; with 2, every broadcast scalar of A feeds two fmas (acc_m for
 * columns c0.., acd_m for c0 + NC_VW..). */
#ifndef NC_VN
#define NC_VN 1
#endif
#if NC_VN == 2
#define NC_ACC_INIT(m, init, init2) vt acc##m = (init), acd##m = (init2);
#define NC_FMA_ROW(m, A_AT, _)                                              \
    {                                                                       \
        vt a_ = (vt)(A_AT(m, r));                                           \
        acc##m = fma(a_, bv, acc##m);                                       \
        acd##m = fma(a_, bw, acd##m);                                       \
    }
#define NC_LOAD_BW(e) vt bw = (e);
#elif NC_VN == 1
#define NC_ACC_INIT(m, init, _) vt acc##m = (init);
#define NC_FMA_ROW(m, A_AT, _) acc##m = fma((vt)(A_AT(m, r)), bv, acc##m);
#define NC_LOAD_BW(e)
#else
#error "NC_VN must be 1 or 2"
#endif

/* acc_m (and acd_m) += a(m, r) * b(r, c0:c0 + VN*VW) over r in [0, R), for
 * every m < NC_TM: A_AT(m, r) gives the scalar (m a literal), B_ROW(r) the
 * row pointer of B; full column blocks take unguarded vector loads.  Each B
 * row is loaded once and feeds NC_TM (x NC_VN) independent fma chains; every
 * accumulator adds its terms in order of r, so results do not depend on the
 * block shape. */
#define GEMM_LOOP(R, A_AT, B_ROW, NCOLS)                                   \
    if (c0 + NC_VW * NC_VN <= (NCOLS)) {                                   \
        for (int r = 0; r < (R); r++) {                                    \
            vt bv = VLOAD(0, (B_ROW(r)) + c0);                             \
            NC_LOAD_BW(VLOAD(0, (B_ROW(r)) + c0 + NC_VW))                  \
            NC_REP(NC_FMA_ROW, A_AT, _)                                    \
        }                                                                  \
    } else {                                                               \
        for (int r = 0; r < (R); r++) {                                    \
            vt bv = load_masked(B_ROW(r), c0, (NCOLS));                    \
            NC_LOAD_BW(load_masked(B_ROW(r), c0 + NC_VW, (NCOLS)))         \
            NC_REP(NC_FMA_ROW, A_AT, _)                                    \
        }                                                                  \
    }

/* row p's NC_VN vectors at c0 (the second one, if any, from acd) */
#if NC_VN == 2
#define NC_STORE_ROW(p, ncols, m, F, accum)                                \
    store_row(p, c0, ncols, F(acc##m, c0, m), accum);                          \
    store_row(p, c0 + NC_VW, ncols, F(acd##m, c0 + NC_VW, m), accum);
#else
#define NC_STORE_ROW(p, ncols, m, F, accum) store_row(p, c0, ncols, F(acc##m, c0, m), accum);
#endif
/* block row m (output row R0 + m of a matrix P with LD columns) if it exists */
#define NC_STORE_IF(m, P, LD, R0, NR, F, accum)                            \
    if ((R0) + m < (NR)) {                                                 \
        NC_STORE_ROW((P) + (size_t)((R0) + m) * (LD), LD, m, F, accum)     \
    }

#define NC_BW (NC_VN * NC_VW)

/* the panels of B (rows x cols): B(r, c) = trans ? src[c * ld + off + r]
 * : src[r * ld + off + c]; dst[(cb * rows + r) * NC_BW + j] = B(r, cb * NC_BW
 * + j), 0 past cols.  One work-item per destination float. */
__kernel void linear_pack(int rows, int cols, int ld, int off, int trans, __global const float *src,
                          __global float *dst)
{
    size_t gid = get_global_id(0), ncb = ((size_t)cols + NC_BW - 1) / NC_BW;
    if (gid >= ncb * rows * NC_BW)
        return;
    int j = (int)(gid % NC_BW), r = (int)(gid / NC_BW % rows), cb = (int)(gid / NC_BW / rows);
    int c = cb * NC_BW + j;
    dst[gid] = c >= cols ? 0.0f : trans ? src[(size_t)c * ld + off + r] : src[(size_t)r * ld + off + c];
}

/* GEMM_LOOP over a packed panel: row r of B at BP + r * NC_BW, never masked */
#define GEMM_LOOP_PACKED(R, A_AT, BP)                                      \
    for (int r = 0; r < (R); r++) {                                        \
        vt bv = VLOAD(0, (BP) + (size_t)r * NC_BW);                        \
        NC_LOAD_BW(VLOAD(0, (BP) + (size_t)r * NC_BW + NC_VW))             \
        NC_REP(NC_FMA_ROW, A_AT, _)                                        \
    }

/* dim 0: blocks of NC_VN * NC_VW outputs; dim 1: blocks of NC_TM rows */
__kernel void linear_fwd(int n, int k1, int k2, int nout, int act,
                         __global const float *x1, __global const float *x2,
                         __global const float *wp, __global const float *b,
                         __global float *y)
{
    int c0 = get_global_id(0) * NC_VW * NC_VN, n0 = get_global_id(1) * NC_TM;
    if (c0 >= nout || n0 >= n)
        return;
    vt bias = b ? load_masked(b, c0, nout) : (vt)(0.0f);
    vt bias2 = b && NC_VN == 2 ? load_masked(b, c0 + NC_VW, nout) : (vt)(0.0f);
    NC_REP(NC_ACC_INIT, bias, bias2)
#define ROWS(m, _a, _b)                                                                \
    __global const float *xr1_##m = x1 + (size_t)min(n0 + m, n - 1) * k1;              \
    __global const float *xr2_##m = x2 + (size_t)min(n0 + m, n - 1) * k2;
    NC_REP(ROWS, _, _)
#undef ROWS
#define A1(m, r) xr1_##m[r]
#define A2(m, r) xr2_##m[r]
    __global const float *panel = wp + (size_t)get_global_id(0) * (k1 + k2) * NC_BW;
    GEMM_LOOP_PACKED(k1, A1, panel)
    if (k2 > 0) {
        GEMM_LOOP_PACKED(k2, A2, panel + (size_t)k1 * NC_BW)
    }
#undef A1
#undef A2
#define ACT(v, c, m) nc_actv(act, v)
#define STORE(m, _a, _b) NC_STORE_IF(m, y, nout, n0, n, ACT, 0)
    NC_REP(STORE, _, _)
#undef STORE
#undef ACT
}

/* dz = dy * act'(y), elementwise; dz may be dy. */
__kernel void linear_dz(int total, int act, __global const float *y, __global const float *dy,
                        __global float *dz)
{
    int i = get_global_id(0);
    if (i < total)
        dz[i] = dy[i] * nc_act_grad(act, y[i]);
}

/* v * act'(y[c0..]) elementwise: the producer's dz (fused epilogue) */
inline vt masked_grad(vt v, int eact, __global const float *y, int c0, int ncols)
{
    return v * nc_act_gradv(eact, c0 + NC_VW <= ncols ? VLOAD(0, y + c0) : load_masked(y, c0, ncols));
}

/* dim 0: blocks of NC_VN * NC_VW columns of dx; dim 1: blocks of NC_TM rows.
 * ey != NULL: dx gets (dz . w) * act'(ey) with activation eact. */
__kernel void linear_dx(int n, int ks, int nout, int accum, int eact,
                        __global const float *dz, __global const float *wp,
                        __global const float *ey, __global float *dx)
{
    int c0 = get_global_id(0) * NC_VW * NC_VN, n0 = get_global_id(1) * NC_TM;
    if (c0 >= ks || n0 >= n)
        return;
    NC_REP(NC_ACC_INIT, (vt)(0.0f), (vt)(0.0f))
#define ROWS(m, _a, _b) __global const float *dzr_##m = dz + (size_t)min(n0 + m, n - 1) * nout;
    NC_REP(ROWS, _, _)
#undef ROWS
#define AD(m, r) dzr_##m[r]
    GEMM_LOOP_PACKED(nout, AD, wp + (size_t)get_global_id(0) * nout * NC_BW)
#undef AD
#define GRAD(v, c, m) (ey ? masked_grad(v, eact, ey + (size_t)(n0 + m) * ks, c, ks) : v)
#define STORE(m, _a, _b) NC_STORE_IF(m, dx, ks, n0, n, GRAD, accum)
    NC_REP(STORE, _, _)
#undef STORE
#undef GRAD
}

/* Weight gradients split over the batch: chunk c (dim 2) of chunk rows
 * writes its partial sum to p[c][o][k]; linear_reduce then adds the chunks in
 * order, so the result is deterministic and the chunk's rows of dz and x stay
 * in cache while every (o, k) block consumes them.
 * dim 0: blocks of NC_VN * NC_VW columns (k); dim 1: blocks of NC_TM rows (o). */
__kernel void linear_dw_partial(int n, int ks, int nout, int chunk, __global const float *dz,
                                __global const float *x, __global float *part, __global float *dbpart)
{
    int c0 = get_global_id(0) * NC_VW * NC_VN, o0 = get_global_id(1) * NC_TM, ch = get_global_id(2);
    int r0 = ch * chunk;
    if (c0 >= ks || o0 >= nout || r0 >= n)
        return;
    int rows = min(chunk, n - r0);
    NC_REP(NC_ACC_INIT, (vt)(0.0f), (vt)(0.0f))
    __global const float *dzc = dz + (size_t)r0 * nout, *xc = x + (size_t)r0 * ks;
#define BX(r) (xc + (size_t)(r) * ks)
    if (o0 + NC_TM <= nout) { /* a full block: dz's NC_TM values of row r at constant offsets */
        __global const float *dzo = dzc + o0;
#define AZ(m, r) dzo[(size_t)(r) * nout + m]
        GEMM_LOOP(rows, AZ, BX, ks)
#undef AZ
    } else { /* the last block: rows past nout repeat the last (not stored) */
#define ROWS(m, _a, _b) int orow_##m = min(o0 + m, nout - 1);
        NC_REP(ROWS, _, _)
#undef ROWS
#define AZ(m, r) dzc[(size_t)(r) * nout + orow_##m]
        GEMM_LOOP(rows, AZ, BX, ks)
#undef AZ
    }
#undef BX
    __global float *pc = part + (size_t)ch * nout * ks;
#define SAME(v, c, m) (v)
#define STORE(m, _a, _b) NC_STORE_IF(m, pc, ks, o0, nout, SAME, 0)
    NC_REP(STORE, _, _)
#undef STORE
#undef SAME
    /* the bias gradient's partial sums, rows in order, while the chunk's dz
     * is in cache (dbpart[ch][o]; linear_reduce adds the chunks in order) */
    /* The NC_TM sums run side by side (named variables, each over the rows
     * in order: the same sums as one output at a time, whose single chain
     * of dependent adds cost these work-items several times their GEMM) */
    if (dbpart && c0 == 0) {
#define BINIT(m, _a, _b) float bs_##m = 0.0f; int bo_##m = min(o0 + m, nout - 1);
        NC_REP(BINIT, _, _)
#undef BINIT
        for (int r = 0; r < rows; r++) {
            __global const float *dr = dzc + (size_t)r * nout;
#define BADD(m, _a, _b) bs_##m += dr[bo_##m];
            NC_REP(BADD, _, _)
#undef BADD
        }
#define BSTORE(m, _a, _b) if (o0 + m < nout) dbpart[(size_t)ch * nout + o0 + m] = bs_##m;
        NC_REP(BSTORE, _, _)
#undef BSTORE
    }
}

/* dst[i / cols * ld + off + i % cols] (+)= sum_c part[c][i], chunks in order. */
__kernel void linear_reduce(int count, int cols, int ld, int off, int n_chunks, int accum,
                            __global const float *part, __global float *dst)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    float acc = 0.0f;
    for (int c = 0; c < n_chunks; c++)
        acc += part[(size_t)c * count + i];
    size_t j = (size_t)(i / cols) * ld + off + i % cols;
    dst[j] = accum ? dst[j] + acc : acc;
}

/* The whole small MLP forward in one kernel (every width <= 64): one
 * work-item per 16 rows, a row per vector lane, keeps every layer's outputs
 * in private float16 registers/stack and writes them to the layers' output
 * buffers (backward reads them there).  tab holds per layer NC_FUSED_TAB
 * ints: src0 src1 (-1 none, 0/1 the inputs, 2 + j layer j), k0 k1 (their
 * widths), out, act, w_off, b_off (floats into params; w is [out][k0 + k1])
 * and the layer's offset into the private row.  Each output is b + the
 * reduction over k in order (fma), then the activation; NC_FO outputs at a
 * time keep independent chains (NC_FO). */
#define NC_FUSED_TAB 9
#define NC_FUSED_ROW 384
#define NC_FUSED_IN 64
#ifndef NC_FO
#define NC_FO 4 /* outputs per pass: independent fma chains */
#endif

typedef union {
    float16 v;
    float s[16];
} nc_f16u;

inline void nc_store_col(__global float *y, int r0, int nr, int out, int o, float16 v)
{
    nc_f16u u;
    u.v = v;
    for (int l = 0; l < nr; l++)
        y[(size_t)(r0 + l) * out + o] = u.s[l];
}

/* four columns o..o+3 of rows r0.. at once: a row's four floats are one
 * 16-byte access rather than four strided scalar ones (the column stores
 * cost the fused forward as much as its fmas); u[c] holds column o + c */
inline void nc_store_cols4(__global float *y, int r0, int nr, int ld, int o, const nc_f16u *u)
{
    for (int l = 0; l < nr; l++)
        vstore4((float4)(u[0].s[l], u[1].s[l], u[2].s[l], u[3].s[l]), 0, y + (size_t)(r0 + l) * ld + o);
}

/* rows past nr repeat the last row (as the scalar loads do) */
inline void nc_load_cols4(__global const float *y, int r0, int nr, int ld, int o, nc_f16u *u)
{
    for (int l = 0; l < 16; l++) {
        float4 v = vload4(0, y + (size_t)(r0 + min(l, nr - 1)) * ld + o);
        u[0].s[l] = v.x, u[1].s[l] = v.y, u[2].s[l] = v.z, u[3].s[l] = v.w;
    }
}

/* the width of input s, from the layers that read it (0: unused) */
inline int nc_fused_in_width(__global const int *tab, int n_layers, int s)
{
    int k = 0;
    for (int j = 0; j < n_layers; j++)
        for (int c = 0; c < 2; c++)
            if (tab[NC_FUSED_TAB * j + c] == s)
                k = tab[NC_FUSED_TAB * j + 2 + c];
    return k;
}

__kernel void mlp_fused_fwd(int n, int n_layers, __global const int *tab, __global const float *params,
                            __global const float *in0, __global const float *in1, __global float *y0,
                            __global float *y1, __global float *y2, __global float *y3, __global float *y4,
                            __global float *y5, __global float *y6, __global float *y7)
{
    int r0 = get_global_id(0) * 16;
    if (r0 >= n)
        return;
    int nr = min(16, n - r0);
    float16 h[NC_FUSED_ROW], xin[2][NC_FUSED_IN];
    /* the inputs' rows, transposed: xin[s][q] holds feature q of the 16 rows */
    for (int s = 0; s < 2; s++) {
        int k = nc_fused_in_width(tab, n_layers, s);
        __global const float *x = s == 0 ? in0 : in1;
        int q = 0;
        for (; q + 4 <= k; q += 4) {
            nc_f16u u[4];
            nc_load_cols4(x, r0, nr, k, q, u);
            for (int c = 0; c < 4; c++)
                xin[s][q + c] = u[c].v;
        }
        for (; q < k; q++) {
            nc_f16u u;
            for (int l = 0; l < 16; l++)
                u.s[l] = x[(size_t)(r0 + min(l, nr - 1)) * k + q];
            xin[s][q] = u.v;
        }
    }
    for (int j = 0; j < n_layers; j++) {
        __global const int *t = tab + NC_FUSED_TAB * j;
        int out = t[4], act = t[5], K = t[2] + t[3], ho = t[8];
        __global const float *w = params + t[6], *b = params + t[7];
        __global float *y = j == 0 ? y0 : j == 1 ? y1 : j == 2 ? y2 : j == 3 ? y3 : j == 4 ? y4 : j == 5 ? y5
                                         : j == 6 ? y6 : y7;
        for (int o = 0; o < out; o += NC_FO) {
            float16 a[NC_FO];
            __global const float *wr[NC_FO];
#pragma unroll
            for (int u = 0; u < NC_FO; u++) {
                int ou = min(o + u, out - 1); /* past the end: a copy, not stored */
                a[u] = (float16)(b[ou]);
                wr[u] = w + ou * K;
            }
            int koff = 0;
            for (int c = 0; c < 2; c++) {
                int src = t[c], k = t[2 + c];
                if (src < 0)
                    continue;
                float16 *x = src < 2 ? xin[src] : h + tab[NC_FUSED_TAB * (src - 2) + 8];
                for (int q = 0; q < k; q++) {
                    float16 xv = x[q];
#pragma unroll
                    for (int u = 0; u < NC_FO; u++)
                        a[u] = fma(xv, (float16)(wr[u][koff + q]), a[u]);
                }
                koff += k;
            }
#if NC_FO == 4
            if (o + 4 <= out) {
                nc_f16u v[4];
#pragma unroll
                for (int u = 0; u < 4; u++) {
                    v[u].v = nc_act16(act, a[u]);
                    h[ho + o + u] = v[u].v;
                }
                nc_store_cols4(y, r0, nr, out, o, v);
                continue;
            }
#endif
#pragma unroll
            for (int u = 0; u < NC_FO; u++)
                if (o + u < out) {
                    float16 v = nc_act16(act, a[u]);
                    h[ho + o + u] = v;
                    nc_store_col(y, r0, nr, out, o + u, v);
                }
        }
    }
}

/* The small MLP's backward through the layers (dz and input gradients) in
 * one kernel, 16 rows per work-item like mlp_fused_fwd: for j from the last
 * layer down, g_j = (out_mask bit j ? dy_j (read from d_j) : 0) + the
 * gradients its consumers sent back; dz_j = g_j act_j'(y_j) is written over
 * d_j (the weight gradients are then GEMMs on it); each source s of layer j
 * receives dz_j W_j (a layer's into its g, an input's into gx0/gx1 when
 * given, written once at the end). */
__kernel void mlp_fused_bwd(int n, int n_layers, int out_mask, __global const int *tab,
                            __global const float *params, __global float *gx0, __global float *gx1,
                            __global const float *y0, __global const float *y1, __global const float *y2,
                            __global const float *y3, __global const float *y4, __global const float *y5,
                            __global const float *y6, __global const float *y7, __global float *d0,
                            __global float *d1, __global float *d2, __global float *d3, __global float *d4,
                            __global float *d5, __global float *d6, __global float *d7)
{
    int r0 = get_global_id(0) * 16;
    if (r0 >= n)
        return;
    int nr = min(16, n - r0);
    float16 g[NC_FUSED_ROW], gin[2][NC_FUSED_IN];
    for (int q = 0; q < NC_FUSED_ROW; q++)
        g[q] = (float16)(0.0f);
    for (int q = 0; q < NC_FUSED_IN; q++)
        gin[0][q] = gin[1][q] = (float16)(0.0f);
    for (int j = n_layers - 1; j >= 0; j--) {
        __global const int *t = tab + NC_FUSED_TAB * j;
        int out = t[4], act = t[5], K = t[2] + t[3], ho = t[8];
        __global const float *w = params + t[6];
        __global const float *y = j == 0 ? y0 : j == 1 ? y1 : j == 2 ? y2 : j == 3 ? y3 : j == 4 ? y4 : j == 5 ? y5
                                               : j == 6 ? y6 : y7;
        __global float *d = j == 0 ? d0 : j == 1 ? d1 : j == 2 ? d2 : j == 3 ? d3 : j == 4 ? d4 : j == 5 ? d5
                                         : j == 6 ? d6 : d7;
        int is_out = (out_mask >> j) & 1;
        int o = 0;
        for (; o + 4 <= out; o += 4) { /* four columns at a time, as below */
            nc_f16u yv[4], dv[4], gz[4];
            nc_load_cols4(y, r0, nr, out, o, yv);
            if (is_out)
                nc_load_cols4(d, r0, nr, out, o, dv);
            for (int c = 0; c < 4; c++) {
                gz[c].v = (g[ho + o + c] + (is_out ? dv[c].v : (float16)(0.0f))) * nc_act_grad16(act, yv[c].v);
                g[ho + o + c] = gz[c].v;
            }
            nc_store_cols4(d, r0, nr, out, o, gz);
        }
        for (; o < out; o++) { /* dz over the 16 rows, written over d */
            nc_f16u yv, dv;
            for (int l = 0; l < 16; l++) {
                size_t at = (size_t)(r0 + min(l, nr - 1)) * out + o;
                yv.s[l] = y[at];
                dv.s[l] = is_out ? d[at] : 0.0f;
            }
            nc_f16u gz;
            gz.v = (g[ho + o] + dv.v) * nc_act_grad16(act, yv.v);
            g[ho + o] = gz.v;
            for (int l = 0; l < nr; l++)
                d[(size_t)(r0 + l) * out + o] = gz.s[l];
        }
        int koff = 0;
        for (int c = 0; c < 2; c++) { /* to the sources: sum_o dz[o] w[o][koff + k] */
            int src = t[c], k = t[2 + c];
            if (src < 0)
                continue;
            float16 *gs = src < 2 ? gin[src] : g + tab[NC_FUSED_TAB * (src - 2) + 8];
            if (src < 2 && !(src == 0 ? gx0 : gx1)) {
                koff += k;
                continue;
            }
            for (int q = 0; q < k; q += NC_FO) {
                float16 a[NC_FO];
#pragma unroll
                for (int u = 0; u < NC_FO; u++)
                    a[u] = (float16)(0.0f);
                for (int o = 0; o < out; o++) {
                    float16 dz = g[ho + o];
                    __global const float *wr = w + o * K + koff + q;
#pragma unroll
                    for (int u = 0; u < NC_FO; u++)
                        a[u] = fma(dz, (float16)(wr[min(u, k - 1 - q)]), a[u]);
                }
#pragma unroll
                for (int u = 0; u < NC_FO; u++)
                    if (q + u < k)
                        gs[q + u] += a[u];
            }
            koff += k;
        }
    }
    for (int s = 0; s < 2; s++) {
        __global float *gx = s == 0 ? gx0 : gx1;
        if (!gx)
            continue;
        int k = nc_fused_in_width(tab, n_layers, s), q = 0;
        for (; q + 4 <= k; q += 4) {
            nc_f16u u[4];
            for (int c = 0; c < 4; c++)
                u[c].v = gin[s][q + c];
            nc_store_cols4(gx, r0, nr, k, q, u);
        }
        for (; q < k; q++) {
            nc_f16u u;
            u.v = gin[s][q];
            for (int l = 0; l < nr; l++)
                gx[(size_t)(r0 + l) * k + q] = u.s[l];
        }
    }
}
