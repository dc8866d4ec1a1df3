/* Volume compositing over the packed ray layout: one work-item per ray,
 * front to back.  See include/nerfcl/backend.h for the formulas. */

inline float nc_tau(float sigma, float delta)
{
    if (isnan(sigma) || isnan(delta))
        return NAN;
    if (sigma == 0.0f || delta == 0.0f)
        return 0.0f;
    return sigma * delta;
}

/* state != NULL: the rays' segments continue a composite kept in state, 8
 * floats a ray: sum of tau, colour (3), acc, depth, alive (1: the next sample
 * is live), live samples so far; resume = 0 starts every ray afresh.  The
 * outputs (ray_live: the live samples so far) are the composite up to the
 * segment's end, as if the segments of the rounds were one ray; a ray dead
 * on entry adds nothing. */
__kernel void composite_fwd(int n_rays, float bg0, float bg1, float bg2, float t_eps, int resume,
                            __global const int *start, __global const int *count,
                            __global const float *sigma, __global const float *rgb,
                            __global const float *delta, __global const float *t,
                            __global const float *bg, __global float *out_rgb,
                            __global float *out_acc, __global float *out_depth,
                            __global float *weights, __global int *live, __global float *state)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    float3 c = (float3)(0.0f);
    float acc = 0.0f, depth = 0.0f, S = 0.0f;
    int alive = 1, before = 0;
    __global float *st = state ? state + (size_t)r * 8 : NULL;
    if (st && resume) {
        S = st[0];
        c = (float3)(st[1], st[2], st[3]);
        acc = st[4];
        depth = st[5];
        alive = st[6] != 0.0f;
        before = (int)st[7];
    }
    int s0 = start[r], s1 = s0 + count[r], end = alive ? s1 : s0;
    for (int s = s0; s < s1; s++) {
        float T = exp(-S);
        if (alive && t_eps > 0.0f && T < t_eps) {
            alive = 0;
            end = s;
        }
        float tau = nc_tau(sigma[s], delta[s]);
        float w = alive ? T * -expm1(-tau) : 0.0f;
        weights[s] = w;
        c += w * vload3(s, rgb);
        acc += w;
        depth += w * t[s];
        S += tau;
    }
    float3 b = bg ? vload3(r, bg) : (float3)(bg0, bg1, bg2);
    vstore3(c + (1.0f - acc) * b, r, out_rgb);
    out_acc[r] = acc;
    out_depth[r] = depth;
    if (live)
        live[r] = before + end - s0;
    if (st) {
        st[0] = S;
        st[1] = c.x;
        st[2] = c.y;
        st[3] = c.z;
        st[4] = acc;
        st[5] = depth;
        st[6] = alive && !(t_eps > 0.0f && exp(-S) < t_eps) ? 1.0f : 0.0f;
        st[7] = (float)(before + end - s0);
    }
}

__kernel void composite_bwd(int n_rays, float bg0, float bg1, float bg2, float t_eps,
                            __global const int *start, __global const int *count,
                            __global const float *sigma, __global const float *rgb,
                            __global const float *delta, __global const float *t,
                            __global const float *bg, __global const float *g_rgb,
                            __global const float *g_acc, __global const float *g_depth,
                            __global float *d_sigma, __global float *d_rgb)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    float3 b = bg ? vload3(r, bg) : (float3)(bg0, bg1, bg2);
    float3 g = vload3(r, g_rgb);
    float ga = (g_acc ? g_acc[r] : 0.0f) - dot(g, b);
    float gd = g_depth ? g_depth[r] : 0.0f;
    int s0 = start[r], s1 = s0 + count[r], end = s1;
    float total = 0.0f, S = 0.0f;
    for (int s = s0; s < s1; s++) {
        float T = exp(-S);
        if (t_eps > 0.0f && T < t_eps) {
            end = s;
            break;
        }
        float tau = nc_tau(sigma[s], delta[s]);
        float w = T * -expm1(-tau);
        float v = dot(g, vload3(s, rgb)) + ga + gd * t[s];
        total += w * v;
        S += tau;
    }
    float prefix = 0.0f;
    S = 0.0f;
    for (int s = s0; s < s1; s++) {
        if (s >= end) {
            d_sigma[s] = 0.0f;
            vstore3((float3)(0.0f), s, d_rgb);
            continue;
        }
        float T = exp(-S);
        float tau = nc_tau(sigma[s], delta[s]);
        float w = T * -expm1(-tau);
        float v = dot(g, vload3(s, rgb)) + ga + gd * t[s];
        prefix += w * v;
        S += tau;
        float dtau = exp(-S) * v - (total - prefix);
        d_sigma[s] = dtau == 0.0f ? 0.0f : dtau * delta[s];
        vstore3(w * g, s, d_rgb);
    }
}

/* Row gather (backend.h, 5b): one work-item per row of dst (a division per
 * element cost more than the copy). */
__kernel void gather_rows(int n_rows, int width, __global const int *rows, __global const float *src,
                          __global float *dst)
{
    int i = get_global_id(0);
    if (i >= n_rows)
        return;
    __global const float *s = src + (size_t)rows[i] * width;
    __global float *d = dst + (size_t)i * width;
    for (int c = 0; c < width; c++)
        d[c] = s[c];
}
