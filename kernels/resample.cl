/* Inverse-CDF resampling (the released code's sample_pdf), one work-item per
 * ray.  The ray's delta_out row doubles as scratch for its CDF; fine samples
 * come out in increasing order, so the search pointer only moves forward and
 * the merge with the coarse depths happens on the fly. */

inline float nc_fine_sample(__global const float *cdf, __global const float *tc, int B, float u,
                            int *idx)
{
    while (*idx <= B && cdf[*idx] <= u)
        (*idx)++;
    int below = max(*idx - 1, 0), above = min(*idx, B);
    float denom = cdf[above] - cdf[below];
    if (denom < 1e-10f)
        denom = 1.0f;
    float f = clamp((u - cdf[below]) / denom, 0.0f, 1.0f);
    float b0 = 0.5f * (tc[below] + tc[below + 1]), b1 = 0.5f * (tc[above] + tc[above + 1]);
    return b0 + f * (b1 - b0);
}

inline float nc_resample_u(int r, int j, int Nf, int det, uint2 key, uint step,
                           __global const float *u_in)
{
    if (u_in)
        return u_in[(size_t)r * Nf + j];
    if (det)
        return ((float)j + 0.5f) / (float)Nf;
    return ((float)j + nc_rng_uniform(key, (uint)r, (uint)j, NC_RNG_RESAMPLE, step)) / (float)Nf;
}

__kernel void resample(int n_rays, int Nc, int Nf, int det, int merge, uint2 key, uint step,
                       float last_delta, __global const float *t_coarse,
                       __global const float *w_coarse, __global const float *u_in,
                       __global float *t_out, __global float *delta_out)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    int B = Nc - 2, No = merge ? Nc + Nf : Nf;
    __global const float *tc = t_coarse + (size_t)r * Nc;
    __global const float *wc = w_coarse + (size_t)r * Nc;
    __global float *to = t_out + (size_t)r * No;
    __global float *cdf = delta_out + (size_t)r * No; /* B + 1 <= No entries of scratch */
    float sum = 0.0f;
    for (int i = 0; i < B; i++)
        sum += wc[i + 1] + 1e-5f;
    int bad = !isfinite(sum);
    float run = 0.0f;
    cdf[0] = 0.0f;
    for (int i = 0; i < B; i++) {
        run += (wc[i + 1] + 1e-5f) / sum;
        cdf[i + 1] = run;
    }
    int idx = 0, a = 0, j = 0;
    float next = Nf > 0 ? nc_fine_sample(cdf, tc, B, nc_resample_u(r, 0, Nf, det, key, step, u_in), &idx) : 0.0f;
    if (bad)
        next = NAN;
    for (int k = 0; k < No; k++) {
        float v;
        if (merge && (j >= Nf || (a < Nc && tc[a] <= next))) {
            v = tc[a++];
        } else {
            v = next;
            j++;
            if (j < Nf) {
                next = nc_fine_sample(cdf, tc, B, nc_resample_u(r, j, Nf, det, key, step, u_in), &idx);
                if (bad)
                    next = NAN;
            }
        }
        to[k] = v;
    }
    if (bad) /* every depth of the ray NaN, merged or not */
        for (int k = 0; k < No; k++)
            to[k] = NAN;
    for (int k = 0; k < No; k++)
        cdf[k] = k + 1 < No ? to[k + 1] - to[k] : last_delta;
}
