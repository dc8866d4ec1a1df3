/* Photometric loss (MSE) and Adam. */
#ifndef NC_MSE_CHUNK
#define NC_MSE_CHUNK 256
#endif

/* Work-item g: squared errors of [g*CHUNK, (g+1)*CHUNK) summed with Kahan
 * compensation into partial[g], and the gradient of those elements. */
__kernel void mse_partial(int n, int accum, float gscale, __global const float *pred,
                          __global const float *target, __global float *grad,
                          __global float *partial)
{
    int g = get_global_id(0);
    int i0 = g * NC_MSE_CHUNK;
    if (i0 >= n)
        return;
    int i1 = min(i0 + NC_MSE_CHUNK, n);
    float sum = 0.0f, comp = 0.0f;
    for (int i = i0; i < i1; i++) {
        float d = pred[i] - target[i];
        float y = d * d - comp;
        float t = sum + y;
        comp = (t - sum) - y;
        sum = t;
        float gi = gscale * d;
        grad[i] = accum ? grad[i] + gi : gi;
    }
    partial[g] = sum;
}

/* One work-item: the partials in order, compensated; loss = scale * sum / n. */
__kernel void mse_final(int n_partial, int n, float scale, __global const float *partial,
                        __global float *loss)
{
    if (get_global_id(0) != 0)
        return;
    float sum = 0.0f, comp = 0.0f;
    for (int i = 0; i < n_partial; i++) {
        float y = partial[i] - comp;
        float t = sum + y;
        comp = (t - sum) - y;
        sum = t;
    }
    loss[0] = scale * (sum / (float)n);
}

/* parameter i's step (the same operations in both forms below) */
inline void nc_adam1(int i, float lr, float b1, float b2, float eps, float c1, float c2, __global float *p,
                     __global const float *g, __global float *m, __global float *v)
{
    float gi = g[i];
    float mi = b1 * m[i] + (1.0f - b1) * gi;
    float vi = b2 * v[i] + (1.0f - b2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    p[i] -= lr * (mi * c1) / (sqrt(vi * c2) + eps);
}

/* one parameter a work-item: the form for devices that spread work-items
 * over SIMD lanes themselves (GPUs) */
__kernel void adam_step(int n, float lr, float b1, float b2, float eps, float c1, float c2,
                        __global float *p, __global const float *g, __global float *m,
                        __global float *v, int use_skip, __global const int *skip)
{
    int i = get_global_id(0);
    if (i >= n || (use_skip && skip[0] != 0))
        return;
    nc_adam1(i, lr, b1, b2, eps, c1, c2, p, g, m, v);
}

/* adam_step on 16 consecutive parameters a work-item, as 16-wide vectors
 * (the CPU's form: PoCL kept adam_step's work-items scalar, a third of the
 * memory's rate); each lane nc_adam1's operations in the same order, so the
 * same bits; the last work-item's tail past n one at a time */
__kernel void adam_step16(int n, float lr, float b1, float b2, float eps, float c1, float c2,
                          __global float *p, __global const float *g, __global float *m,
                          __global float *v, int use_skip, __global const int *skip)
{
    int i0 = get_global_id(0) * 16;
    if (i0 >= n || (use_skip && skip[0] != 0))
        return;
    if (i0 + 16 <= n) {
        float16 gi = vload16(0, g + i0);
        float16 mi = b1 * vload16(0, m + i0) + (1.0f - b1) * gi;
        float16 vi = b2 * vload16(0, v + i0) + (1.0f - b2) * gi * gi;
        vstore16(mi, 0, m + i0);
        vstore16(vi, 0, v + i0);
        vstore16(vload16(0, p + i0) - lr * (mi * c1) / (sqrt(vi * c2) + eps), 0, p + i0);
        return;
    }
    for (int i = i0; i < n; i++)
        nc_adam1(i, lr, b1, b2, eps, c1, c2, p, g, m, v);
}

/* flag[0] = 1 when any x[i] is NaN or infinite (integer atomic: core 1.1) */
__kernel void nonfinite_flag(int n, __global const float *x, __global int *flag)
{
    int i = get_global_id(0);
    if (i < n && !isfinite(x[i]))
        atomic_or(flag, 1);
}
