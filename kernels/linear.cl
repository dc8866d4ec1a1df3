/* Batched linear layers as register-blocked GEMMs.
 *
 * Every work-item owns an NC_TM x NC_VW block of the output (NC_VW = 8 or
 * 16, a float vector), runs the whole reduction in a fixed order, and writes
 * its block once: results do not depend on the work-group size, and no
 * atomics are needed.  Loads along the block's columns are vloadn from a
 * row-major matrix; full blocks take a fast loop, the right/bottom edges a
 * guarded one (rows are clamped, columns masked).
 *
 *   linear_fwd: y[n][o]        = act(b[o] + x1[n][:] wt[:k1][o] + x2[n][:] wt[k1:][o])
 *   linear_dx:  dx[n][k]      (+)= sum_o dz[n][o] w[o][koff + k]
 *   linear_dw:  dw[o][koff+k] (+)= sum_n dz[n][o] x[n][k]
 * wt is w transposed ([K][out]), made by linear_transpose. */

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

/* acc[m] += a(m, r) * b(r, c0:c0+VW) over r in [0, R): A_AT(m, r) gives the
 * scalar, B_ROW(r) the row pointer of B; FULL selects the unguarded load. */
#define GEMM_LOOP(R, A_AT, B_ROW, NCOLS)                                   \
    if (c0 + NC_VW <= (NCOLS)) {                                           \
        int r = 0;                                                         \
        for (; r + 8 <= (R); r += 8) {                                 \
            vt bv0 = VLOAD(0, (B_ROW(r + 0)) + c0);                    \
            vt bv1 = VLOAD(0, (B_ROW(r + 1)) + c0);                    \
            vt bv2 = VLOAD(0, (B_ROW(r + 2)) + c0);                    \
            vt bv3 = VLOAD(0, (B_ROW(r + 3)) + c0);                    \
            vt bv4 = VLOAD(0, (B_ROW(r + 4)) + c0);                    \
            vt bv5 = VLOAD(0, (B_ROW(r + 5)) + c0);                    \
            vt bv6 = VLOAD(0, (B_ROW(r + 6)) + c0);                    \
            vt bv7 = VLOAD(0, (B_ROW(r + 7)) + c0);                    \
            for (int m = 0; m < NC_TM; m++) {                          \
                acc[m] = fma((vt)(A_AT(m, r + 0)), bv0, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 1)), bv1, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 2)), bv2, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 3)), bv3, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 4)), bv4, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 5)), bv5, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 6)), bv6, acc[m]);       \
                acc[m] = fma((vt)(A_AT(m, r + 7)), bv7, acc[m]);       \
            }                                                          \
        }                                                              \
        for (; r < (R); r++) {                                             \
            vt bv = VLOAD(0, (B_ROW(r)) + c0);                             \
            for (int m = 0; m < NC_TM; m++)                                \
                acc[m] = fma((vt)(A_AT(m, r)), bv, acc[m]);                \
        }                                                                  \
    } else {                                                               \
        for (int r = 0; r < (R); r++) {                                    \
            vt bv = load_masked(B_ROW(r), c0, (NCOLS));                    \
            for (int m = 0; m < NC_TM; m++)                                \
                acc[m] = fma((vt)(A_AT(m, r)), bv, acc[m]);                \
        }                                                                  \
    }

__kernel void linear_transpose(int rows, int cols, __global const float *src, __global float *dst)
{
    int gid = get_global_id(0);
    if (gid >= rows * cols)
        return;
    int r = gid / cols, c = gid % cols;
    dst[(size_t)c * rows + r] = src[gid];
}

/* dim 0: blocks of NC_VW outputs; dim 1: blocks of NC_TM rows */
__kernel void linear_fwd(int n, int k1, int k2, int nout, int act,
                         __global const float *x1, __global const float *x2,
                         __global const float *wt, __global const float *b,
                         __global float *y)
{
    int c0 = get_global_id(0) * NC_VW, n0 = get_global_id(1) * NC_TM;
    if (c0 >= nout || n0 >= n)
        return;
    vt acc[NC_TM];
    vt bias = b ? (c0 + NC_VW <= nout ? VLOAD(0, b + c0) : load_masked(b, 0 + c0, nout)) : (vt)(0.0f);
    __global const float *xr1[NC_TM], *xr2[NC_TM];
    for (int m = 0; m < NC_TM; m++) {
        acc[m] = bias;
        int row = min(n0 + m, n - 1);
        xr1[m] = x1 + (size_t)row * k1;
        xr2[m] = x2 + (size_t)row * k2;
    }
#define A1(m, r) xr1[m][r]
#define A2(m, r) xr2[m][r]
#define B1(r) (wt + (size_t)(r) * nout)
#define B2(r) (wt + (size_t)(k1 + (r)) * nout)
    GEMM_LOOP(k1, A1, B1, nout)
    if (k2 > 0) {
        GEMM_LOOP(k2, A2, B2, nout)
    }
#undef A1
#undef A2
#undef B1
#undef B2
    for (int m = 0; m < NC_TM; m++) {
        if (n0 + m >= n)
            break;
        vt_u u;
        u.v = acc[m];
        for (int i = 0; i < NC_VW; i++)
            u.s[i] = nc_act(act, u.s[i]);
        store_row(y + (size_t)(n0 + m) * nout, c0, nout, u.v, 0);
    }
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
    vt_u u, yy;
    u.v = v;
    yy.v = c0 + NC_VW <= ncols ? VLOAD(0, y + c0) : load_masked(y, c0, ncols);
    for (int i = 0; i < NC_VW; i++)
        u.s[i] *= nc_act_grad(eact, yy.s[i]);
    return u.v;
}

/* dim 0: blocks of NC_VW columns of dx; dim 1: blocks of NC_TM rows.
 * ey != NULL: dx gets (dz . w) * act'(ey) with activation eact. */
__kernel void linear_dx(int n, int ks, int koff, int K, int nout, int accum, int eact,
                        __global const float *dz, __global const float *w,
                        __global const float *ey, __global float *dx)
{
    int c0 = get_global_id(0) * NC_VW, n0 = get_global_id(1) * NC_TM;
    if (c0 >= ks || n0 >= n)
        return;
    vt acc[NC_TM];
    __global const float *dzr[NC_TM];
    for (int m = 0; m < NC_TM; m++) {
        acc[m] = (vt)(0.0f);
        dzr[m] = dz + (size_t)min(n0 + m, n - 1) * nout;
    }
#define AD(m, r) dzr[m][r]
#define BW(r) (w + (size_t)(r) * K + koff)
    GEMM_LOOP(nout, AD, BW, ks)
#undef AD
#undef BW
    for (int m = 0; m < NC_TM && n0 + m < n; m++) {
        vt v = ey ? masked_grad(acc[m], eact, ey + (size_t)(n0 + m) * ks, c0, ks) : acc[m];
        store_row(dx + (size_t)(n0 + m) * ks, c0, ks, v, accum);
    }
}

/* Weight gradients split over the batch: chunk c (dim 2) of chunk rows
 * writes its partial sum to p[c][o][k]; linear_reduce then adds the chunks in
 * order, so the result is deterministic and the chunk's rows of dz and x stay
 * in cache while every (o, k) block consumes them.
 * dim 0: blocks of NC_VW columns (k); dim 1: blocks of NC_TM rows (o). */
__kernel void linear_dw_partial(int n, int ks, int nout, int chunk, __global const float *dz,
                                __global const float *x, __global float *part)
{
    int c0 = get_global_id(0) * NC_VW, o0 = get_global_id(1) * NC_TM, ch = get_global_id(2);
    int r0 = ch * chunk;
    if (c0 >= ks || o0 >= nout || r0 >= n)
        return;
    int rows = min(chunk, n - r0);
    vt acc[NC_TM];
    int orow[NC_TM];
    for (int m = 0; m < NC_TM; m++) {
        acc[m] = (vt)(0.0f);
        orow[m] = min(o0 + m, nout - 1);
    }
    __global const float *dzc = dz + (size_t)r0 * nout, *xc = x + (size_t)r0 * ks;
#define AZ(m, r) dzc[(size_t)(r) * nout + orow[m]]
#define BX(r) (xc + (size_t)(r) * ks)
    GEMM_LOOP(rows, AZ, BX, ks)
#undef AZ
#undef BX
    __global float *pc = part + (size_t)ch * nout * ks;
    for (int m = 0; m < NC_TM && o0 + m < nout; m++)
        store_row(pc + (size_t)(o0 + m) * ks, c0, ks, acc[m], 0);
}

/* Partial column sums of dz for the bias gradient: part[c][o] over chunk c. */
__kernel void linear_db_partial(int n, int nout, int chunk, __global const float *dz,
                                __global float *part)
{
    int o = get_global_id(0), ch = get_global_id(1);
    int r0 = ch * chunk;
    if (o >= nout || r0 >= n)
        return;
    int r1 = min(r0 + chunk, n);
    float acc = 0.0f;
    for (int r = r0; r < r1; r++)
        acc += dz[(size_t)r * nout + o];
    part[(size_t)ch * nout + o] = acc;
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
