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

/* m floats from p, zero past them: built lane by lane in a register (a
 * union written through memory and read back as a vector stalls the load
 * on the lanes' separate stores) */
#define NC_GL(l, c) if (m > l) v.c = p[l];
inline vt nc_getv(__global const float *p, int m)
{
    if (m >= NC_VW)
        return VLOAD(0, p);
    vt v = (vt)(0.0f);
    NC_GL(0, s0) NC_GL(1, s1) NC_GL(2, s2) NC_GL(3, s3) NC_GL(4, s4) NC_GL(5, s5) NC_GL(6, s6) NC_GL(7, s7)
#if NC_VW == 16
    NC_GL(8, s8) NC_GL(9, s9) NC_GL(10, sa) NC_GL(11, sb) NC_GL(12, sc) NC_GL(13, sd) NC_GL(14, se)
#endif
    return v;
}
#undef NC_GL

/* NC_VW consecutive floats from p[c0..], zero past ncols */
inline vt load_masked(__global const float *p, int c0, int ncols) { return nc_getv(p + c0, ncols - c0); }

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

/* m (fewer than NC_VW: the lanes past it dropped; <= 0: none) floats of v at p */
inline void nc_putv(__global float *p, int m, vt v)
{
    if (m >= NC_VW) {
        VSTORE(v, 0, p);
        return;
    }
    vt_u u;
    u.v = v;
    for (int l = 0; l < m; l++)
        p[l] = u.s[l];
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

/* the bias sums' 8 vectors (v: outputs og + NC_VW v ..), whole or only
 * those and the lanes below rem */
#define NC_V8(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7)
#define NC_DB_INIT(v) vt db##v = (vt)(0.0f);
#define NC_DB_ADD(v) db##v += VLOAD(v, dr);
#define NC_DB_ADDM(v)                                                          \
    if (NC_VW * v < rem)                                                       \
        db##v += nc_getv(dr + NC_VW * v, rem - NC_VW * v);
#define NC_DB_STORE(v) nc_putv(dst + NC_VW * v, rem - NC_VW * v, db##v);

/* Weight gradients split over the batch: chunk c (dim 2) of chunk rows
 * writes its partial sum to p[c][o][k]; linear_reduce then adds the chunks in
 * order, so the result is deterministic and the chunk's rows of dz and x stay
 * in cache while every (o, k) block consumes them.
 * dim 0: blocks of NC_VN * NC_VW columns (k); dim 1: blocks of NC_TM rows (o);
 * a work-group holds blocks of one chunk (the host makes it all of them where
 * the device allows).  The group walks its chunk in panels of `panel` rows,
 * every block a panel before any the next (the barrier; each block's sums
 * still run over the rows in order, so the panel changes no bit): on CPUs,
 * whose work-items run one after another, a panel's rows stay in the L1
 * while the chunk's blocks read them, instead of each block streaming the
 * whole chunk from L2.  No work-item returns early (the barrier): blocks past
 * the edges (from a padded launch) compute on clamped rows and masked columns
 * and store nothing. */
__kernel void linear_dw_partial(int n, int ks, int nout, int chunk, int panel, __global const float *dz,
                                __global const float *x, __global float *part, __global float *dbpart)
{
    int c0 = get_global_id(0) * NC_VW * NC_VN, o0 = get_global_id(1) * NC_TM, ch = get_global_id(2);
    int r0 = ch * chunk;
    int rows = max(0, min(chunk, n - r0));
    NC_REP(NC_ACC_INIT, (vt)(0.0f), (vt)(0.0f))
    __global const float *dzc = dz + (size_t)r0 * nout;
    for (int p0 = 0; p0 < rows; p0 += panel) {
        int pr = min(panel, rows - p0);
        __global const float *dzp = dzc + (size_t)p0 * nout, *xp = x + (size_t)(r0 + p0) * ks;
#define BX(r) (xp + (size_t)(r) * ks)
        if (o0 + NC_TM <= nout) { /* a full block: dz's NC_TM values of row r at constant offsets */
            __global const float *dzo = dzp + o0;
#define AZ(m, r) dzo[(size_t)(r) * nout + m]
            GEMM_LOOP(pr, AZ, BX, ks)
#undef AZ
        } else { /* the last block (or past it): rows past nout repeat the last (not stored) */
#define ROWS(m, _a, _b) int orow_##m = min(o0 + m, nout - 1);
            NC_REP(ROWS, _, _)
#undef ROWS
#define AZ(m, r) dzp[(size_t)(r) * nout + orow_##m]
            GEMM_LOOP(pr, AZ, BX, ks)
#undef AZ
        }
#undef BX
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (c0 >= ks || o0 >= nout || rows == 0)
        return;
    __global float *pc = part + (size_t)ch * nout * ks;
#define SAME(v, c, m) (v)
#define STORE(m, _a, _b) NC_STORE_IF(m, pc, ks, o0, nout, SAME, 0)
    NC_REP(STORE, _, _)
#undef STORE
#undef SAME
    /* the bias gradient's partial sums (dbpart[ch][o]; linear_reduce adds
     * the chunks in order), 8 vectors of outputs a work-item (64 outputs
     * with 8-wide vectors; the first column block's work-items of the first
     * row blocks, so no work-item walks the chunk more than once), side by
     * side, each lane over the rows in order (the same sums as one output
     * at a time, whose single chain of dependent adds, repeated in every
     * block of rows of o, cost as much as a block's GEMM) */
    int og = get_global_id(1) * 8 * NC_VW, rem = nout - og;
    if (dbpart && c0 == 0 && rem > 0) {
        NC_V8(NC_DB_INIT)
        if (rem >= 8 * NC_VW) {
            for (int r = 0; r < rows; r++) {
                __global const float *dr = dzc + (size_t)r * nout + og;
                NC_V8(NC_DB_ADD)
            }
        } else {
            for (int r = 0; r < rows; r++) {
                __global const float *dr = dzc + (size_t)r * nout + og;
                NC_V8(NC_DB_ADDM)
            }
        }
        __global float *dst = dbpart + (size_t)ch * nout + og;
        NC_V8(NC_DB_STORE)
    }
}

/* output i's sum, chunks in order, into dst[i / cols * ld + off + i % cols] (added with accum) */
inline void nc_reduce_put(int i, float acc, int cols, int ld, int off, int accum, __global float *dst)
{
    size_t j = (size_t)(i / cols) * ld + off + i % cols;
    dst[j] = accum ? dst[j] + acc : acc;
}
inline float nc_reduce_sum(int i, int count, int n_chunks, __global const float *part)
{
    float acc = 0.0f;
    for (int c = 0; c < n_chunks; c++)
        acc += part[(size_t)c * count + i];
    return acc;
}

/* dst[i / cols * ld + off + i % cols] (+)= sum_c part[c][i], chunks in order. */
__kernel void linear_reduce(int count, int cols, int ld, int off, int n_chunks, int accum,
                            __global const float *part, __global float *dst)
{
    int i = get_global_id(0);
    if (i < count)
        nc_reduce_put(i, nc_reduce_sum(i, count, n_chunks, part), cols, ld, off, accum, dst);
}

/* The same sums, 32 consecutive i a work-item (CPUs: PoCL runs a work-item
 * as scalar code, and linear_reduce's one float a chunk at a stride of count
 * ran at a fifth of the streaming rate): four 8-float vectors, each lane
 * the same adds in the same order as linear_reduce's. */
__kernel void linear_reduce32(int count, int cols, int ld, int off, int n_chunks, int accum,
                              __global const float *part, __global float *dst)
{
    int i0 = get_global_id(0) * 32;
    if (i0 >= count)
        return;
    if (i0 + 32 > count) { /* the tail */
        for (int i = i0; i < count; i++)
            nc_reduce_put(i, nc_reduce_sum(i, count, n_chunks, part), cols, ld, off, accum, dst);
        return;
    }
    float8 a0 = (float8)(0.0f), a1 = (float8)(0.0f), a2 = (float8)(0.0f), a3 = (float8)(0.0f);
    for (int c = 0; c < n_chunks; c++) {
        __global const float *p = part + (size_t)c * count + i0;
        a0 += vload8(0, p);
        a1 += vload8(1, p);
        a2 += vload8(2, p);
        a3 += vload8(3, p);
    }
    union {
        float8 v[4];
        float s[32];
    } u;
    u.v[0] = a0;
    u.v[1] = a1;
    u.v[2] = a2;
    u.v[3] = a3;
    for (int l = 0; l < 32; l++)
        nc_reduce_put(i0 + l, u.s[l], cols, ld, off, accum, dst);
}

/* The whole small MLP in one kernel each way (every width <= 64): one
 * work-item per 16 rows, each row's activations in private memory
 * (h[r][col], row-major), so the forward is for each layer a small GEMM
 * whose register block is R rows x V 16-wide vectors of outputs (R * V = 16
 * independent fma chains: 16 x 1, 8 x 2 or 4 x 4, from the output width),
 * a row's input element broadcast and the weights read as vectors from a
 * packed copy (mlp_fused_pack: w transposed, each layer's outputs padded to
 * 16, 32 or 64 with zeros, its bias likewise); rows past n repeat the last
 * row and are not stored.  tab holds per layer NC_FUSED_TAB ints: src0 src1
 * (-1 none, 0/1 the inputs, 2 + j layer j), k0 k1 (their widths), out, act,
 * w_off b_off (floats into params; w is [out][k0 + k1]), the layer's offset
 * into the private row, and the packed copy's layout: wt_off (w^T
 * [K][outp] then the bias [outp]), wp_off (w [out][Kp], rows padded with
 * zeros), outp, Kp.  Each output is b + the reduction over k in order
 * (fma), then the activation: the accumulators are named variables (PoCL's
 * work-item loops keep private arrays in memory). */
/* the table's fields (include/nerfcl/backend.h names them alike) */
#define NC_FT_SRC0 0
#define NC_FT_SRC1 1
#define NC_FT_K0 2
#define NC_FT_K1 3
#define NC_FT_OUT 4
#define NC_FT_ACT 5
#define NC_FT_W_OFF 6
#define NC_FT_B_OFF 7
#define NC_FT_ROW 8
#define NC_FT_WT_OFF 9
#define NC_FT_WP_OFF 10
#define NC_FT_OUTP 11
#define NC_FT_KP 12
#define NC_FT_GP_OFF 13
#define NC_FUSED_TAB 14
#define NC_FUSED_ROW 384
#define NC_FUSED_IN 64
#define NC_ROWP (NC_FUSED_ROW + 32) /* a private row; a layer's block padding (outp past its 16-float place, up to 16) lands in the next's place, or past the end */
/* The private rows are whole aligned vectors: every layer's place in a row
 * (the table's row_off, nc_mlp_fused_table) and every column block start at
 * a multiple of 16 floats, and so do the partial sums' regions, so they are
 * read and written as vectors in place (a vstore of a private vector came
 * out of PoCL as three stores, which a following vector load of the same
 * place waits on) */
#define NC_ALIGNED __attribute__((aligned(64)))
#define NC_PV(p) (*(vt *)(p))
#define NC_GV(p) (*(__global vt *)(p))

/* accumulator lists (row r, vector v) of 16 (NC_VW 16) or 8 (NC_VW 8)
 * vectors: as many as the registers hold beside a few weight vectors */
#define NC_L16x1(X) X(0, 0) X(1, 0) X(2, 0) X(3, 0) X(4, 0) X(5, 0) X(6, 0) X(7, 0) \
    X(8, 0) X(9, 0) X(10, 0) X(11, 0) X(12, 0) X(13, 0) X(14, 0) X(15, 0)
#define NC_L8x2(X) X(0, 0) X(0, 1) X(1, 0) X(1, 1) X(2, 0) X(2, 1) X(3, 0) X(3, 1) \
    X(4, 0) X(4, 1) X(5, 0) X(5, 1) X(6, 0) X(6, 1) X(7, 0) X(7, 1)
#define NC_L4x4(X) X(0, 0) X(0, 1) X(0, 2) X(0, 3) X(1, 0) X(1, 1) X(1, 2) X(1, 3) \
    X(2, 0) X(2, 1) X(2, 2) X(2, 3) X(3, 0) X(3, 1) X(3, 2) X(3, 3)
#define NC_L4x2(X) X(0, 0) X(0, 1) X(1, 0) X(1, 1) X(2, 0) X(2, 1) X(3, 0) X(3, 1)
#define NC_L8x1(X) X(0, 0) X(1, 0) X(2, 0) X(3, 0) X(4, 0) X(5, 0) X(6, 0) X(7, 0)
#define NC_L2x4(X) X(0, 0) X(0, 1) X(0, 2) X(0, 3) X(1, 0) X(1, 1) X(1, 2) X(1, 3)
#define NC_V1(X) X(0)
#define NC_V2(X) X(0) X(1)
#define NC_V4(X) X(0) X(1) X(2) X(3)

/* a private vector += v where any of its m lanes is the source's (m > 0):
 * all NC_VW lanes, those past the source's width too (every layer's place
 * in a row is whole vectors, and the lanes past a width are never read
 * back); a block's vectors wholly past the width are not added (they would
 * land in the next layer's place) */
inline void nc_addv(float *p, int m, vt v)
{
    if (m > 0)
        NC_PV(p) += v;
}

/* The packed weights (layout in the header above); one work-item per
 * (layer, column q < cols), cols the widest layer's Kp */
__kernel void mlp_fused_pack(int n_layers, int cols, __global const int *tab, __global const float *params,
                             __global float *pk)
{
    int gid = get_global_id(0), j = gid / cols, q = gid % cols;
    if (j >= n_layers)
        return;
    __global const int *t = tab + NC_FUSED_TAB * j;
    int K = t[NC_FT_K0] + t[NC_FT_K1], out = t[NC_FT_OUT], outp = t[NC_FT_OUTP], Kp = t[NC_FT_KP];
    __global const float *w = params + t[NC_FT_W_OFF], *b = params + t[NC_FT_B_OFF];
    __global float *wt = pk + t[NC_FT_WT_OFF], *wp = pk + t[NC_FT_WP_OFF];
    if (q < K)
        for (int o = 0; o < outp; o++)
            wt[(size_t)q * outp + o] = o < out ? w[(size_t)o * K + q] : 0.0f;
    if (q == 0)
        for (int o = 0; o < outp; o++)
            wt[(size_t)K * outp + o] = o < out ? b[o] : 0.0f;
    if (q < Kp)
        for (int o = 0; o < out; o++)
            wp[(size_t)o * Kp + q] = q < K ? w[(size_t)o * K + q] : 0.0f;
}

/* the width of input s, from the layers that read it (0: unused) */
inline int nc_fused_in_width(__global const int *tab, int n_layers, int s)
{
    int k = 0;
    for (int j = 0; j < n_layers; j++)
        for (int c = 0; c < 2; c++)
            if (tab[NC_FUSED_TAB * j + NC_FT_SRC0 + c] == s)
                k = tab[NC_FUSED_TAB * j + NC_FT_K0 + c];
    return k;
}

/* forward: accumulator (r, v) is row rb + r, outputs cb + NC_VW v ..
 * cb + NC_VW v + NC_VW - 1 (cb: a group of CW columns) */
#define NC_FW_INIT(r, v) vt a##r##_##v = VLOAD(0, bias + cb + NC_VW * v);
#define NC_FW_W(v) vt w##v = VLOAD(0, wq + cb + NC_VW * v);
#define NC_FW_FMA(r, v) a##r##_##v = fma((vt)(x[(rb + r) * ldx + q]), w##v, a##r##_##v);
#define NC_FW_OUT(r, v)                                                        \
    {                                                                          \
        vt v_ = nc_actv(act, a##r##_##v);                                      \
        NC_PV(h + (rb + r) * NC_ROWP + ho + cb + NC_VW * v) = v_;              \
        if (y && rb + r < nr)                                                  \
            nc_putv(y + (size_t)(r0 + rb + r) * out + cb + NC_VW * v, out - cb - NC_VW * v, v_); \
    }
/* one source's k inputs into the block: rows LDX floats apart (a constant:
 * each row's broadcast an offset from one pointer) */
#define NC_FW_SRC(LDX, LIST, WLIST)                                            \
    const int ldx = (LDX);                                                     \
    for (int q = 0; q < k; q++) {                                              \
        __global const float *wq = wt + (size_t)(koff + q) * outp;             \
        WLIST(NC_FW_W)                                                         \
        LIST(NC_FW_FMA)                                                        \
    }
#define NC_FW_BLOCK(R, CW, LIST, WLIST)                                        \
    for (int cb = 0; cb < out; cb += CW)                                       \
        for (int rb = 0; rb < 16; rb += R) {                                   \
            LIST(NC_FW_INIT)                                                   \
            int koff = 0;                                                      \
            for (int c = 0; c < 2; c++) {                                      \
                int src = t[NC_FT_SRC0 + c], k = t[NC_FT_K0 + c];              \
                if (src < 0)                                                   \
                    continue;                                                  \
                if (src < 2) {                                                 \
                    const float *x = xin + src * (16 * NC_FUSED_IN);           \
                    NC_FW_SRC(NC_FUSED_IN, LIST, WLIST)                        \
                } else {                                                       \
                    const float *x = h + tab[NC_FUSED_TAB * (src - 2) + NC_FT_ROW]; \
                    NC_FW_SRC(NC_ROWP, LIST, WLIST)                            \
                }                                                              \
                koff += k;                                                     \
            }                                                                  \
            LIST(NC_FW_OUT)                                                    \
        }

/* a source's columns in the partial sums (nc_mlp_fused_grad_layout), and
 * the lanes of an input row that the fused kernels read */
inline int nc_grad_cols(int k) { return k <= 0 ? 0 : k <= 16 ? 16 : k <= 32 ? 32 : 64; }

/* rows r0 .. r0 + 15 of the inputs (of widths kin[0], kin[1]: see
 * nc_fused_in_width) into xin (2 x 16 rows of NC_FUSED_IN; rows past nr
 * repeat the last; lanes past an input's width zero up to its column block,
 * which mlp_fused_grad's whole-vector reads of a row meet) */
inline void nc_fused_load_in(const int *kin, __global const float *in0, __global const float *in1, float *xin,
                             int r0, int nr)
{
    for (int s = 0; s < 2; s++) {
        int k = kin[s], kz = nc_grad_cols(k);
        __global const float *x = s == 0 ? in0 : in1;
        for (int r = 0; r < 16; r++) {
            __global const float *xr = x + (size_t)(r0 + min(r, nr - 1)) * k;
            float *dst = xin + s * (16 * NC_FUSED_IN) + r * NC_FUSED_IN;
            for (int q = 0; q < kz; q += NC_VW)
                NC_PV(dst + q) = nc_getv(xr + q, k - q);
        }
    }
}

/* A layer of at most NC_DOT_MAX outputs (sigma, rgb) is not a block of 16
 * padded columns: for each output o, each row's products with w[o] are
 * summed along k in 16-lane chunks of each source (lane l of a row's sum:
 * k = l, l + 16, .. in order, lanes past k zero), then each row's 16 lanes
 * in a tree (lanes l and l + 8, then + 4, + 2, + 1), 16 rows at once by
 * shuffles (nc_hs1 .. nc_hs4: lane r of the result is row r's sum), then
 * the bias.  An 8-wide build keeps each chunk's two halves apart (lanes
 * 0-7 and 8-15) and adds them first: the same sums in the same order, so
 * the same bits at either width.  A 1- or 3-wide layer so costs its own
 * products and a few shuffles, not a 16-wide block's. */
#define NC_DOT_MAX 4
/* a step of the rows' sum tree: the lanes lo of (a, b) plus the lanes hi */
#define NC_DEF_HS(T, NAME, LO, HI)                                             \
    inline T NAME(T a, T b) { return (T)LO + (T)HI; }
#if NC_VW == 16
/* rows (a, b): lanes 0-7 a's l + (l + 8), 8-15 b's (the shuffles written
 * lane by lane, as nc_cat8; PoCL's LLVM makes shuffles of them again) */
NC_DEF_HS(float16, nc_hs1,
          (a.s0, a.s1, a.s2, a.s3, a.s4, a.s5, a.s6, a.s7, b.s0, b.s1, b.s2, b.s3, b.s4, b.s5, b.s6, b.s7),
          (a.s8, a.s9, a.sa, a.sb, a.sc, a.sd, a.se, a.sf, b.s8, b.s9, b.sa, b.sb, b.sc, b.sd, b.se, b.sf))
/* 8-lane groups to 4: rows (a's two, b's two) */
NC_DEF_HS(float16, nc_hs2,
          (a.s0, a.s1, a.s2, a.s3, a.s8, a.s9, a.sa, a.sb, b.s0, b.s1, b.s2, b.s3, b.s8, b.s9, b.sa, b.sb),
          (a.s4, a.s5, a.s6, a.s7, a.sc, a.sd, a.se, a.sf, b.s4, b.s5, b.s6, b.s7, b.sc, b.sd, b.se, b.sf))
/* 4-lane groups to 2 */
NC_DEF_HS(float16, nc_hs3,
          (a.s0, a.s1, a.s4, a.s5, a.s8, a.s9, a.sc, a.sd, b.s0, b.s1, b.s4, b.s5, b.s8, b.s9, b.sc, b.sd),
          (a.s2, a.s3, a.s6, a.s7, a.sa, a.sb, a.se, a.sf, b.s2, b.s3, b.s6, b.s7, b.sa, b.sb, b.se, b.sf))
/* pairs to one lane a row */
NC_DEF_HS(float16, nc_hs4,
          (a.s0, a.s2, a.s4, a.s6, a.s8, a.sa, a.sc, a.se, b.s0, b.s2, b.s4, b.s6, b.s8, b.sa, b.sc, b.se),
          (a.s1, a.s3, a.s5, a.s7, a.s9, a.sb, a.sd, a.sf, b.s1, b.s3, b.s5, b.s7, b.s9, b.sb, b.sd, b.sf))
#define NC_DOT_INIT(r, _) float16 a##r = (float16)(0.0f);
#define NC_DOT_FMA(r, _) a##r = fma(NC_PV(x + r * ldx + q), w, a##r);
#define NC_DOT_FMAM(r, _) a##r = fma(select(NC_PV(x + r * ldx + q), (float16)(0.0f), m), w, a##r);
/* one 16-lane chunk of a source at q (rows x, LDX floats apart); lanes of
 * the rows and of w past k zeroed (there: another layer's place or padding) */
#define NC_DOT_CHUNK                                                           \
    {                                                                          \
        float16 w = nc_getv(wo + koff + q, k - q);                             \
        if (k - q >= 16) {                                                     \
            NC_L16x1(NC_DOT_FMA)                                               \
        } else {                                                               \
            int16 m = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15) >= (int16)(k - q); \
            NC_L16x1(NC_DOT_FMAM)                                              \
        }                                                                      \
    }
#define NC_DOT_SUM                                                             \
    nc_hs4(nc_hs3(nc_hs2(nc_hs1(a0, a1), nc_hs1(a2, a3)), nc_hs2(nc_hs1(a4, a5), nc_hs1(a6, a7))), \
           nc_hs3(nc_hs2(nc_hs1(a8, a9), nc_hs1(a10, a11)), nc_hs2(nc_hs1(a12, a13), nc_hs1(a14, a15))))
#define NC_DOT_TILE(F) F(0)
#define NC_ZPAD 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f
#else
/* the same tree on 8-lane halves: nc_hs2 .. nc_hs4 of the 16-wide build */
NC_DEF_HS(float8, nc_hs2,
          (a.s0, a.s1, a.s2, a.s3, b.s0, b.s1, b.s2, b.s3),
          (a.s4, a.s5, a.s6, a.s7, b.s4, b.s5, b.s6, b.s7))
NC_DEF_HS(float8, nc_hs3,
          (a.s0, a.s1, a.s4, a.s5, b.s0, b.s1, b.s4, b.s5),
          (a.s2, a.s3, a.s6, a.s7, b.s2, b.s3, b.s6, b.s7))
NC_DEF_HS(float8, nc_hs4,
          (a.s0, a.s2, a.s4, a.s6, b.s0, b.s2, b.s4, b.s6),
          (a.s1, a.s3, a.s5, a.s7, b.s1, b.s3, b.s5, b.s7))
#define NC_DOT_R4(X) X(0, 0) X(1, 0) X(2, 0) X(3, 0)
#define NC_DOT_INIT(r, _) float8 a##r = (float8)(0.0f), b##r = (float8)(0.0f);
#define NC_DOT_FMA(r, _)                                                       \
    a##r = fma(NC_PV(x + r * ldx + q), wa, a##r);                              \
    b##r = fma(NC_PV(x + r * ldx + q + 8), wb, b##r);
#define NC_DOT_FMAM(r, _)                                                      \
    a##r = fma(select(NC_PV(x + r * ldx + q), (float8)(0.0f), ma), wa, a##r);  \
    b##r = fma(select(NC_PV(x + r * ldx + q + 8), (float8)(0.0f), mb), wb, b##r);
#define NC_DOT_CHUNK                                                           \
    {                                                                          \
        float8 wa = nc_getv(wo + koff + q, k - q), wb = nc_getv(wo + koff + q + 8, k - q - 8); \
        if (k - q >= 16) {                                                     \
            NC_DOT_R4(NC_DOT_FMA)                                              \
        } else {                                                               \
            int8 l = (int8)(0, 1, 2, 3, 4, 5, 6, 7), ma = l >= (int8)(k - q), mb = l >= (int8)(k - q - 8); \
            NC_DOT_R4(NC_DOT_FMAM)                                             \
        }                                                                      \
    }
/* 4 rows a pass (16 ymm registers): its sums are lanes as the 16-wide nc_hs3's half */
#define NC_DOT_SUM nc_hs3(nc_hs2(a0 + b0, a1 + b1), nc_hs2(a2 + b2, a3 + b3))
/* (a, b) as one vector, lane by lane (Oclgrind 21.10's uninitialised-value
 * check crashes on the shufflevector with undefined lanes that clang makes
 * of (float16)(a, b) at -O0) */
inline float16 nc_cat8(float8 a, float8 b)
{
    return (float16)(a.s0, a.s1, a.s2, a.s3, a.s4, a.s5, a.s6, a.s7, b.s0, b.s1, b.s2, b.s3, b.s4, b.s5, b.s6, b.s7);
}
#define NC_DOT_TILE(F) nc_cat8(nc_hs4(F(0), F(4)), nc_hs4(F(8), F(12)))
#define NC_ZPAD 0.0f, 0.0f, 0.0f, 0.0f
#endif

/* rows rb .. (16 or 4 rows: a pass)'s sums over k of x w[o] (wo: w's row o in
 * the packed wp), before the last steps of the tree (NC_DOT_TILE) */
inline vt nc_dot_rows(__global const int *tab, __global const int *t, const float *xin, const float *h,
                      __global const float *wo, int rb)
{
#if NC_VW == 16
    NC_L16x1(NC_DOT_INIT)
#else
    NC_DOT_R4(NC_DOT_INIT)
#endif
    int koff = 0;
    for (int c = 0; c < 2; c++) {
        int src = t[NC_FT_SRC0 + c], k = t[NC_FT_K0 + c];
        if (src < 0)
            continue;
        if (src < 2) {
            const float *x = xin + src * (16 * NC_FUSED_IN) + rb * NC_FUSED_IN;
            const int ldx = NC_FUSED_IN;
            for (int q = 0; q < k; q += 16)
                NC_DOT_CHUNK
        } else {
            const float *x = h + tab[NC_FUSED_TAB * (src - 2) + NC_FT_ROW] + rb * NC_ROWP;
            const int ldx = NC_ROWP;
            for (int q = 0; q < k; q += 16)
                NC_DOT_CHUNK
        }
        koff += k;
    }
    return NC_DOT_SUM;
}

/* m <= 16 floats of v at p */
inline void nc_put16(__global float *p, int m, float16 v)
{
    if (m >= 16) {
        vstore16(v, 0, p);
        return;
    }
    union {
        float16 v;
        float s[16];
    } u;
    u.v = v;
    for (int l = 0; l < m; l++)
        p[l] = u.s[l];
}

/* row r's outputs (lanes of the four sums; zero past out) as its place's
 * first vector, and into y */
#define NC_DOT_ROW(r, l)                                                       \
    {                                                                          \
        vt v_ = (vt)(s0.l, s1.l, s2.l, s3.l, NC_ZPAD);                         \
        NC_PV(h + r * NC_ROWP + ho) = v_;                                      \
        if (y && out > 1 && r < nr)                                            \
            nc_putv(y + (size_t)(r0 + r) * out, out, v_);                      \
    }
#define NC_LANES16(X) X(0, s0) X(1, s1) X(2, s2) X(3, s3) X(4, s4) X(5, s5) X(6, s6) X(7, s7) \
    X(8, s8) X(9, s9) X(10, sa) X(11, sb) X(12, sc) X(13, sd) X(14, se) X(15, sf)

/* a layer of out <= NC_DOT_MAX outputs for the tile's 16 rows */
inline void nc_fused_dot(__global const int *tab, __global const int *t, __global const float *pk,
                         __global const float *bias, const float *xin, float *h, __global float *y, int r0, int nr)
{
    int out = t[NC_FT_OUT], act = t[NC_FT_ACT], ho = t[NC_FT_ROW], Kp = t[NC_FT_KP];
    __global const float *wp = pk + t[NC_FT_WP_OFF];
#define NC_DOT_O(o, rb) nc_dot_rows(tab, t, xin, h, wp + o * Kp, rb)
#define NC_DOT_O0(rb) NC_DOT_O(0, rb)
#define NC_DOT_O1(rb) NC_DOT_O(1, rb)
#define NC_DOT_O2(rb) NC_DOT_O(2, rb)
#define NC_DOT_O3(rb) NC_DOT_O(3, rb)
    float16 s0 = nc_act16(act, NC_DOT_TILE(NC_DOT_O0) + bias[0]), s1 = (float16)(0.0f), s2 = (float16)(0.0f),
            s3 = (float16)(0.0f);
    if (out > 1)
        s1 = nc_act16(act, NC_DOT_TILE(NC_DOT_O1) + bias[1]);
    if (out > 2)
        s2 = nc_act16(act, NC_DOT_TILE(NC_DOT_O2) + bias[2]);
    if (out > 3)
        s3 = nc_act16(act, NC_DOT_TILE(NC_DOT_O3) + bias[3]);
    NC_LANES16(NC_DOT_ROW)
    if (y && out == 1) /* the tile's sums are its rows' outputs */
        nc_put16(y + r0, nr, s0);
}

/* The forward of one 16-row tile: every layer's outputs into the private
 * rows h, and into y_j (rows r0 .., the first nr) where y_j is not NULL */
inline void nc_fused_tile_fwd(int n_layers, __global const int *tab, __global const float *pk, const float *xin,
                              float *h, int r0, int nr, __global float *y0, __global float *y1,
                              __global float *y2, __global float *y3, __global float *y4, __global float *y5,
                              __global float *y6, __global float *y7)
{
    for (int j = 0; j < n_layers; j++) {
        __global const int *t = tab + NC_FUSED_TAB * j;
        int out = t[NC_FT_OUT], act = t[NC_FT_ACT], ho = t[NC_FT_ROW], outp = t[NC_FT_OUTP], K = t[NC_FT_K0] + t[NC_FT_K1];
        __global const float *wt = pk + t[NC_FT_WT_OFF], *bias = wt + (size_t)K * outp;
        __global float *y = j == 0 ? y0 : j == 1 ? y1 : j == 2 ? y2 : j == 3 ? y3 : j == 4 ? y4 : j == 5 ? y5
                                         : j == 6 ? y6 : y7;
        if (out <= NC_DOT_MAX) {
            nc_fused_dot(tab, t, pk, bias, xin, h, y, r0, nr);
            continue;
        }
#if NC_VW == 16
        if (outp == 16)
            NC_FW_BLOCK(16, 16, NC_L16x1, NC_V1)
        else if (outp == 32)
            NC_FW_BLOCK(8, 32, NC_L8x2, NC_V2)
        else
            NC_FW_BLOCK(4, 64, NC_L4x4, NC_V4)
#else
        if (out <= 8) /* one 8-wide vector: half the products of a 16-wide block (5 to 8 outputs) */
            NC_FW_BLOCK(8, 8, NC_L8x1, NC_V1)
        else if (outp == 16)
            NC_FW_BLOCK(4, 16, NC_L4x2, NC_V2)
        else
            NC_FW_BLOCK(2, 32, NC_L2x4, NC_V4)
#endif
    }
}

/* y_j may be NULL: that layer's outputs are not stored */
__kernel void mlp_fused_fwd(int n, int n_layers, __global const int *tab, __global const float *pk,
                            __global const float *in0, __global const float *in1, __global float *y0,
                            __global float *y1, __global float *y2, __global float *y3, __global float *y4,
                            __global float *y5, __global float *y6, __global float *y7)
{
    int r0 = get_global_id(0) * 16;
    if (r0 >= n)
        return;
    int nr = min(16, n - r0);
    float h[16 * NC_ROWP] NC_ALIGNED, xin[2 * 16 * NC_FUSED_IN] NC_ALIGNED;
    int kin[2] = {nc_fused_in_width(tab, n_layers, 0), nc_fused_in_width(tab, n_layers, 1)};
    nc_fused_load_in(kin, in0, in1, xin, r0, nr);
    nc_fused_tile_fwd(n_layers, tab, pk, xin, h, r0, nr, y0, y1, y2, y3, y4, y5, y6, y7);
}

/* backward to a source of width k: accumulator (r, v) is row rb + r, the
 * source's columns cb + NC_VW v .. + NC_VW - 1: sum over o in order of
 * dz[o] w[o][koff + ..] */
#define NC_BW_INIT(r, v) vt a##r##_##v = (vt)(0.0f);
#define NC_BW_W(v) vt w##v = VLOAD(0, wo + cb + NC_VW * v);
#define NC_BW_FMA(r, v) a##r##_##v = fma((vt)(g[(rb + r) * NC_ROWP + ho + o]), w##v, a##r##_##v);
#define NC_BW_OUT(r, v) nc_addv(gs + (rb + r) * lds + cb + NC_VW * v, k - cb - NC_VW * v, a##r##_##v);
#define NC_BW_BLOCK(R, CW, LIST, WLIST)                                        \
    for (int cb = 0; cb < k; cb += CW)                                         \
        for (int rb = 0; rb < 16; rb += R) {                                   \
            LIST(NC_BW_INIT)                                                   \
            for (int o = 0; o < out; o++) {                                    \
                __global const float *wo = wp + (size_t)o * Kp + koff;         \
                WLIST(NC_BW_W)                                                 \
                LIST(NC_BW_FMA)                                                \
            }                                                                  \
            LIST(NC_BW_OUT)                                                    \
        }

/* the block for a source of width k: by k, as the register file holds */
#if NC_VW == 16
#define NC_BW_SOURCE                                                           \
    if (k <= 16)                                                               \
        NC_BW_BLOCK(16, 16, NC_L16x1, NC_V1)                                   \
    else if (k <= 32)                                                          \
        NC_BW_BLOCK(8, 32, NC_L8x2, NC_V2)                                     \
    else                                                                       \
        NC_BW_BLOCK(4, 64, NC_L4x4, NC_V4)
#else
#define NC_BW_SOURCE                                                           \
    if (k <= 16)                                                               \
        NC_BW_BLOCK(4, 16, NC_L4x2, NC_V2)                                     \
    else                                                                       \
        NC_BW_BLOCK(2, 32, NC_L2x4, NC_V4)
#endif

/* The small MLP's backward through the layers (dz and input gradients) in
 * one kernel, 16 rows per work-item like mlp_fused_fwd: for j from the last
 * layer down, g_j = (out_mask bit j ? dy_j (read from d_j) : 0) + the
 * gradients its consumers sent back; dz_j = g_j act_j'(y_j) is written over
 * d_j (the weight gradients are then GEMMs on it); each source s of layer j
 * receives dz_j W_j (a layer's into its g, an input's into gx0/gx1 when
 * given, written once at the end). */
__kernel void mlp_fused_bwd(int n, int n_layers, int out_mask, __global const int *tab,
                            __global const float *pk, __global float *gx0, __global float *gx1,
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
    float g[16 * NC_ROWP] NC_ALIGNED, gin[2][16 * NC_FUSED_IN] NC_ALIGNED;
    for (int q = 0; q < 16 * NC_ROWP; q++)
        g[q] = 0.0f;
    for (int q = 0; q < 16 * NC_FUSED_IN; q++)
        gin[0][q] = gin[1][q] = 0.0f;
    for (int j = n_layers - 1; j >= 0; j--) {
        __global const int *t = tab + NC_FUSED_TAB * j;
        int out = t[NC_FT_OUT], act = t[NC_FT_ACT], ho = t[NC_FT_ROW], Kp = t[NC_FT_KP];
        __global const float *wp = pk + t[NC_FT_WP_OFF];
        __global const float *y = j == 0 ? y0 : j == 1 ? y1 : j == 2 ? y2 : j == 3 ? y3 : j == 4 ? y4 : j == 5 ? y5
                                               : j == 6 ? y6 : y7;
        __global float *d = j == 0 ? d0 : j == 1 ? d1 : j == 2 ? d2 : j == 3 ? d3 : j == 4 ? d4 : j == 5 ? d5
                                         : j == 6 ? d6 : d7;
        int is_out = (out_mask >> j) & 1;
        for (int r = 0; r < 16; r++) { /* dz, written over d (its padding lanes in g: garbage, never read) */
            size_t at = (size_t)(r0 + min(r, nr - 1)) * out;
            float *gr = g + r * NC_ROWP + ho;
            for (int o = 0; o < out; o += NC_VW) {
                vt yv = nc_getv(y + at + o, out - o);
                vt dv = is_out ? nc_getv(d + at + o, out - o) : (vt)(0.0f);
                vt gz = (NC_PV(gr + o) + dv) * nc_act_gradv(act, yv);
                NC_PV(gr + o) = gz;
                if (r < nr)
                    nc_putv(d + at + o, out - o, gz);
            }
        }
        int koff = 0;
        for (int c = 0; c < 2; c++) { /* to the sources */
            int src = t[NC_FT_SRC0 + c], k = t[NC_FT_K0 + c];
            if (src < 0)
                continue;
            float *gs = src < 2 ? gin[src] : g + tab[NC_FUSED_TAB * (src - 2) + NC_FT_ROW];
            int lds = src < 2 ? NC_FUSED_IN : NC_ROWP;
            if (!(src < 2 && !(src == 0 ? gx0 : gx1))) {
                NC_BW_SOURCE
            }
            koff += k;
        }
    }
    for (int s = 0; s < 2; s++) {
        __global float *gx = s == 0 ? gx0 : gx1;
        if (!gx)
            continue;
        int k = nc_fused_in_width(tab, n_layers, s);
        for (int r = 0; r < nr; r++)
            for (int q = 0; q < k; q++)
                gx[(size_t)(r0 + r) * k + q] = gin[s][r * NC_FUSED_IN + q];
    }
}

/* weight gradients of a source of width k from the tile's dz (g at ho)
 * and the source's rows xs (stride lds), into the chunk's partial pw (rows
 * of ka floats, the source's columns from kc; nc_mlp_fused_grad_layout):
 * accumulator (m, v) is output o0 + m, columns cb + NC_VW v .. + NC_VW -
 * 1, all within the padded layout (the lanes past out or k sum garbage,
 * never read back), so every access is a whole aligned vector; each sum
 * continues over the tile's rows in order */
#define NC_DW_INIT(m, v) vt a##m##_##v = NC_GV(pw + (size_t)(o0 + m) * ka + kc + cb + NC_VW * v);
#define NC_DW_X(v) vt x##v = NC_PV(xr + cb + NC_VW * v);
#define NC_DW_FMA(m, v) a##m##_##v = fma((vt)(gr[o0 + m]), x##v, a##m##_##v);
#define NC_DW_OUT(m, v) NC_GV(pw + (size_t)(o0 + m) * ka + kc + cb + NC_VW * v) = a##m##_##v;
#define NC_DW_BLOCK(M, CW, LIST, XLIST)                                        \
    for (int cb = 0; cb < k; cb += CW)                                         \
        for (int o0 = 0; o0 < out; o0 += M) {                                  \
            LIST(NC_DW_INIT)                                                   \
            for (int r = 0; r < nr; r++) {                                     \
                const float *xr = xs + r * lds, *gr = g + r * NC_ROWP + ho;    \
                XLIST(NC_DW_X)                                                 \
                LIST(NC_DW_FMA)                                                \
            }                                                                  \
            LIST(NC_DW_OUT)                                                    \
        }

/* The small MLP's parameter gradients in one pass, the forward recomputed
 * (nothing of it saved between the passes): work-item c takes rows c chunk
 * .. c chunk + chunk - 1 in tiles of 16.  For each tile: the forward as
 * mlp_fused_fwd's (into private rows h), then for j from the last layer
 * down g_j = (out_mask bit j ? dy_j (d_j) : 0) + what its consumers sent
 * back, dz_j = g_j act_j'(y_j), dW_j += dz_j^T x and
 * db_j += dz_j over the tile's rows in order into the chunk's partial
 * part[c] (n_part floats, nc_mlp_fused_grad_layout's padded rows, zeroed
 * first), and dz_j W_j to
 * the sources as mlp_fused_bwd's (an input's into gx0/gx1 when given).
 * A tile's rows past the chunk's end (repeats of its last) are computed
 * but never summed or stored.
 * mlp_fused_grad_sum then adds the chunks in order: the same bits for any
 * work-group size. */
__kernel void mlp_fused_grad(int n, int n_layers, int out_mask, int chunk, int n_part, __global const int *tab,
                             __global const float *pk, __global const float *in0, __global const float *in1,
                             __global float *gx0, __global float *gx1, __global const float *d0,
                             __global const float *d1, __global const float *d2, __global const float *d3,
                             __global const float *d4, __global const float *d5, __global const float *d6,
                             __global const float *d7, __global float *part)
{
    int c = get_global_id(0), c0 = c * chunk;
    if (c0 >= n)
        return;
    __global float *pc = part + (size_t)c * n_part;
    for (int i = 0; i < n_part; i++)
        pc[i] = 0.0f;
    float h[16 * NC_ROWP] NC_ALIGNED, g[16 * NC_ROWP] NC_ALIGNED, xin[2 * 16 * NC_FUSED_IN] NC_ALIGNED,
        gin[2 * 16 * NC_FUSED_IN] NC_ALIGNED;
    int c1 = min(n, c0 + chunk), gend = 0, gink[2];
    for (int j = 0; j < n_layers; j++)
        gend = max(gend, tab[NC_FUSED_TAB * j + NC_FT_ROW] + tab[NC_FUSED_TAB * j + NC_FT_OUTP]);
    for (int s = 0; s < 2; s++)
        gink[s] = nc_fused_in_width(tab, n_layers, s);
    for (int r0 = c0; r0 < c1; r0 += 16) {
        int nr = min(16, c1 - r0);
        nc_fused_load_in(gink, in0, in1, xin, r0, nr);
        nc_fused_tile_fwd(n_layers, tab, pk, xin, h, r0, nr, 0, 0, 0, 0, 0, 0, 0, 0);
        for (int r = 0; r < 16; r++)
            for (int q = 0; q < gend; q += NC_VW)
                NC_PV(g + r * NC_ROWP + q) = (vt)(0.0f);
        for (int s = 0; s < 2; s++)
            if (s == 0 ? gx0 : gx1)
                for (int r = 0; r < 16; r++)
                    for (int q = 0; q < gink[s]; q += NC_VW)
                        NC_PV(gin + s * (16 * NC_FUSED_IN) + r * NC_FUSED_IN + q) = (vt)(0.0f);
        for (int j = n_layers - 1; j >= 0; j--) {
            __global const int *t = tab + NC_FUSED_TAB * j;
            int out = t[NC_FT_OUT], act = t[NC_FT_ACT], ho = t[NC_FT_ROW], Kp = t[NC_FT_KP];
            int ka = nc_grad_cols(t[NC_FT_K0]) + nc_grad_cols(t[NC_FT_K1]), op16 = (out + 15) / 16 * 16;
            __global const float *wp = pk + t[NC_FT_WP_OFF];
            __global float *pw = pc + t[NC_FT_GP_OFF];
            __global const float *d = j == 0 ? d0 : j == 1 ? d1 : j == 2 ? d2 : j == 3 ? d3 : j == 4 ? d4 : j == 5 ? d5
                                                   : j == 6 ? d6 : d7;
            int is_out = (out_mask >> j) & 1;
            for (int r = 0; r < 16; r++) { /* dz into g (its padding lanes: garbage, never summed into a real output) */
                size_t at = (size_t)(r0 + min(r, nr - 1)) * out;
                float *gr = g + r * NC_ROWP + ho;
                const float *hr = h + r * NC_ROWP + ho;
                for (int o = 0; o < out; o += NC_VW) {
                    vt dv = is_out ? nc_getv(d + at + o, out - o) : (vt)(0.0f);
                    vt gz = (NC_PV(gr + o) + dv) * nc_act_gradv(act, NC_PV(hr + o));
                    NC_PV(gr + o) = gz;
                }
            }
            { /* the bias (after the weights' rows): db += the tile's dz, rows in order */
                __global float *pb = pw + (size_t)op16 * ka;
                for (int o = 0; o < out; o += NC_VW) {
                    vt s = NC_GV(pb + o);
                    for (int r = 0; r < nr; r++)
                        s += NC_PV(g + r * NC_ROWP + ho + o);
                    NC_GV(pb + o) = s;
                }
            }
            int koff = 0, kc = 0;
            for (int cs = 0; cs < 2; cs++) { /* the weights, then the sources */
                int src = t[NC_FT_SRC0 + cs], k = t[NC_FT_K0 + cs];
                if (src < 0)
                    continue;
                const float *xs = src < 2 ? xin + src * (16 * NC_FUSED_IN) : h + tab[NC_FUSED_TAB * (src - 2) + NC_FT_ROW];
                int lds = src < 2 ? NC_FUSED_IN : NC_ROWP;
#if NC_VW == 16
                if (k <= 16)
                    NC_DW_BLOCK(16, 16, NC_L16x1, NC_V1)
                else if (k <= 32)
                    NC_DW_BLOCK(8, 32, NC_L8x2, NC_V2)
                else
                    NC_DW_BLOCK(4, 64, NC_L4x4, NC_V4)
#else /* a source of out <= 8 has only 8 lanes of its row written (NC_FW_BLOCK(8, 8, ..)) */
                if (k <= 8)
                    NC_DW_BLOCK(8, 8, NC_L8x1, NC_V1)
                else if (k <= 16)
                    NC_DW_BLOCK(4, 16, NC_L4x2, NC_V2)
                else
                    NC_DW_BLOCK(2, 32, NC_L2x4, NC_V4)
#endif
                float *gs = src < 2 ? gin + src * (16 * NC_FUSED_IN) : g + tab[NC_FUSED_TAB * (src - 2) + NC_FT_ROW];
                if (!(src < 2 && !(src == 0 ? gx0 : gx1))) {
                    NC_BW_SOURCE
                }
                koff += k;
                kc += nc_grad_cols(k);
            }
        }
        for (int s = 0; s < 2; s++) {
            __global float *gx = s == 0 ? gx0 : gx1;
            if (!gx)
                continue;
            int k = nc_fused_in_width(tab, n_layers, s);
            for (int r = 0; r < nr; r++)
                for (int q = 0; q < k; q++)
                    gx[(size_t)(r0 + r) * k + q] = gin[s * (16 * NC_FUSED_IN) + r * NC_FUSED_IN + q];
        }
    }
}

/* grads (+)= the chunks' partial sums of mlp_fused_grad, chunks in order
 * (each float the same adds as linear_reduce's): a work-item per 16
 * floats of the padded layout (one layer's, one row's, one source's or
 * the bias's: every region is a multiple of 16), scattered to the params'
 * layout; the padding's lanes are dropped and the rest of grads is not
 * written */
__kernel void mlp_fused_grad_sum(int n_layers, __global const int *tab, int n_part, int n_chunks, int accum,
                                 __global const float *part, __global float *grads)
{
    int p0 = get_global_id(0) * 16;
    if (p0 >= n_part)
        return;
    float16 acc = (float16)(0.0f);
    for (int c = 0; c < n_chunks; c++)
        acc += vload16(0, part + (size_t)c * n_part + p0);
    int j = n_layers - 1;
    while (j > 0 && tab[NC_FUSED_TAB * j + NC_FT_GP_OFF] > p0)
        j--;
    __global const int *t = tab + NC_FUSED_TAB * j;
    int out = t[NC_FT_OUT], k0 = t[NC_FT_K0], k1 = t[NC_FT_K1], c0 = nc_grad_cols(k0), ka = c0 + nc_grad_cols(k1);
    int op16 = (out + 15) / 16 * 16, rel = p0 - t[NC_FT_GP_OFF];
    union {
        float16 v;
        float s[16];
    } u;
    u.v = acc;
    int o0 = rel / ka, col = rel % ka, lim, step;
    __global float *dst;
    if (rel >= op16 * ka) { /* the bias: lanes are outputs */
        o0 = rel - op16 * ka;
        dst = grads + t[NC_FT_B_OFF] + o0;
        lim = out - o0;
    } else if (o0 >= out) {
        return;
    } else { /* one row's columns of one source */
        int s1 = col >= c0, q0 = s1 ? col - c0 : col;
        dst = grads + t[NC_FT_W_OFF] + (size_t)o0 * (k0 + k1) + (s1 ? k0 : 0) + q0;
        lim = (s1 ? k1 : k0) - q0;
    }
    for (int l = 0; l < 16 && l < lim; l++)
        dst[l] = accum ? dst[l] + u.s[l] : u.s[l];
}
