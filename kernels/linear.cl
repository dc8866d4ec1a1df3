/* Batched linear layers: y = act(x1 w1^T + x2 w2^T + b), and the backward
 * GEMMs.  Every output element is summed by one work-item in a fixed order,
 * so results do not depend on the work-group size.  Each work-item owns an
 * NC_TM x NC_TN register block; tails are handled by clamped loads and
 * guarded stores. */

/* Forward: dim 0 over blocks of NC_TN outputs, dim 1 over blocks of NC_TM rows. */
__kernel void linear_fwd(int n, int k1, int k2, int nout, int act,
                         __global const float *x1, __global const float *x2,
                         __global const float *w, __global const float *b,
                         __global float *y)
{
    int o0 = get_global_id(0) * NC_TN, n0 = get_global_id(1) * NC_TM;
    if (o0 >= nout || n0 >= n)
        return;
    int K = k1 + k2;
    float acc[NC_TM][NC_TN];
    int orow[NC_TN], nrow[NC_TM];
    for (int t = 0; t < NC_TN; t++)
        orow[t] = min(o0 + t, nout - 1);
    for (int m = 0; m < NC_TM; m++)
        nrow[m] = min(n0 + m, n - 1);
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            acc[m][t] = b ? b[orow[t]] : 0.0f;
    for (int k = 0; k < k1; k++) {
        float a[NC_TM], bv[NC_TN];
        for (int m = 0; m < NC_TM; m++)
            a[m] = x1[(size_t)nrow[m] * k1 + k];
        for (int t = 0; t < NC_TN; t++)
            bv[t] = w[(size_t)orow[t] * K + k];
        for (int m = 0; m < NC_TM; m++)
            for (int t = 0; t < NC_TN; t++)
                acc[m][t] = fma(a[m], bv[t], acc[m][t]);
    }
    for (int k = 0; k < k2; k++) {
        float a[NC_TM], bv[NC_TN];
        for (int m = 0; m < NC_TM; m++)
            a[m] = x2[(size_t)nrow[m] * k2 + k];
        for (int t = 0; t < NC_TN; t++)
            bv[t] = w[(size_t)orow[t] * K + k1 + k];
        for (int m = 0; m < NC_TM; m++)
            for (int t = 0; t < NC_TN; t++)
                acc[m][t] = fma(a[m], bv[t], acc[m][t]);
    }
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            if (n0 + m < n && o0 + t < nout)
                y[(size_t)(n0 + m) * nout + o0 + t] = nc_act(act, acc[m][t]);
}

/* dz = dy * act'(y), elementwise; dz may be dy. */
__kernel void linear_dz(int total, int act, __global const float *y, __global const float *dy,
                        __global float *dz)
{
    int i = get_global_id(0);
    if (i < total)
        dz[i] = dy[i] * nc_act_grad(act, y[i]);
}

/* dx[n][k] (+)= sum_o dz[n][o] w[o][koff + k]: dim 0 over k blocks, dim 1 over n blocks. */
__kernel void linear_dx(int n, int ks, int koff, int K, int nout, int accum,
                        __global const float *dz, __global const float *w, __global float *dx)
{
    int c0 = get_global_id(0) * NC_TN, n0 = get_global_id(1) * NC_TM;
    if (c0 >= ks || n0 >= n)
        return;
    float acc[NC_TM][NC_TN];
    int col[NC_TN], nrow[NC_TM];
    for (int t = 0; t < NC_TN; t++)
        col[t] = koff + min(c0 + t, ks - 1);
    for (int m = 0; m < NC_TM; m++)
        nrow[m] = min(n0 + m, n - 1);
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            acc[m][t] = 0.0f;
    for (int o = 0; o < nout; o++) {
        float a[NC_TM], bv[NC_TN];
        for (int m = 0; m < NC_TM; m++)
            a[m] = dz[(size_t)nrow[m] * nout + o];
        for (int t = 0; t < NC_TN; t++)
            bv[t] = w[(size_t)o * K + col[t]];
        for (int m = 0; m < NC_TM; m++)
            for (int t = 0; t < NC_TN; t++)
                acc[m][t] = fma(a[m], bv[t], acc[m][t]);
    }
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            if (n0 + m < n && c0 + t < ks) {
                size_t i = (size_t)(n0 + m) * ks + c0 + t;
                dx[i] = accum ? dx[i] + acc[m][t] : acc[m][t];
            }
}

/* dw[o][koff + k] (+)= sum_n dz[n][o] x[n][k]: dim 0 over k blocks, dim 1 over o blocks. */
__kernel void linear_dw(int n, int ks, int koff, int K, int nout, int accum,
                        __global const float *dz, __global const float *x, __global float *dw)
{
    int c0 = get_global_id(0) * NC_TN, o0 = get_global_id(1) * NC_TM;
    if (c0 >= ks || o0 >= nout)
        return;
    float acc[NC_TM][NC_TN];
    int col[NC_TN], orow[NC_TM];
    for (int t = 0; t < NC_TN; t++)
        col[t] = min(c0 + t, ks - 1);
    for (int m = 0; m < NC_TM; m++)
        orow[m] = min(o0 + m, nout - 1);
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            acc[m][t] = 0.0f;
    for (int i = 0; i < n; i++) {
        float a[NC_TM], bv[NC_TN];
        for (int m = 0; m < NC_TM; m++)
            a[m] = dz[(size_t)i * nout + orow[m]];
        for (int t = 0; t < NC_TN; t++)
            bv[t] = x[(size_t)i * ks + col[t]];
        for (int m = 0; m < NC_TM; m++)
            for (int t = 0; t < NC_TN; t++)
                acc[m][t] = fma(a[m], bv[t], acc[m][t]);
    }
    for (int m = 0; m < NC_TM; m++)
        for (int t = 0; t < NC_TN; t++)
            if (o0 + m < nout && c0 + t < ks) {
                size_t j = (size_t)(o0 + m) * K + koff + c0 + t;
                dw[j] = accum ? dw[j] + acc[m][t] : acc[m][t];
            }
}

/* db[o] (+)= sum_n dz[n][o]. */
__kernel void linear_db(int n, int nout, int accum, __global const float *dz, __global float *db)
{
    int o = get_global_id(0);
    if (o >= nout)
        return;
    float acc = 0.0f;
    for (int i = 0; i < n; i++)
        acc += dz[(size_t)i * nout + o];
    db[o] = accum ? db[o] + acc : acc;
}
