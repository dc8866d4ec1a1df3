/* Shared by every nerfcl program (prepended by the host).  Written to match
 * include/nerfcl/rng.h and src/ref/ref_ops.c in meaning, not copied from them.
 * Tunables arrive as -D macros; defaults here. */
#ifndef NC_TM
#define NC_TM 8
#endif
#define NC_EXP_CLAMP 15.0f

/* Philox4x32-10; counter (ray, sample, purpose, step), key = 64-bit seed. */
inline uint4 nc_philox(uint4 c, uint2 k)
{
    uint c0 = c.x, c1 = c.y, c2 = c.z, c3 = c.w, k0 = k.x, k1 = k.y;
    for (int r = 0; r < 10; r++) {
        ulong p0 = (ulong)0xD2511F53u * c0, p1 = (ulong)0xCD9E8D57u * c2;
        uint n0 = (uint)(p1 >> 32) ^ c1 ^ k0, n2 = (uint)(p0 >> 32) ^ c3 ^ k1;
        c1 = (uint)p1;
        c3 = (uint)p0;
        c0 = n0;
        c2 = n2;
        k0 += 0x9E3779B9u;
        k1 += 0xBB67AE85u;
    }
    return (uint4)(c0, c1, c2, c3);
}

inline uint nc_rng_u32(uint2 key, uint ray, uint sample, uint purpose, uint step)
{
    return nc_philox((uint4)(ray, sample, purpose, step), key).x;
}

inline float nc_rng_uniform(uint2 key, uint ray, uint sample, uint purpose, uint step)
{
    return (float)(nc_rng_u32(key, ray, sample, purpose, step) >> 8) * (1.0f / 16777216.0f);
}

#define NC_RNG_STRATIFIED 1u
#define NC_RNG_RESAMPLE 2u
#define NC_RNG_PIXEL 3u
#define NC_RNG_BKGD 5u

/* Activations; NaN passes through untouched. */
inline float nc_act(int a, float x)
{
    if (isnan(x))
        return x;
    switch (a) {
    case 1: return x < 0.0f ? 0.0f : x;
    case 2: return 1.0f / (1.0f + exp(-x));
    case 3: return x > 20.0f ? x : log1p(exp(x));
    case 4: return exp(x > NC_EXP_CLAMP ? NC_EXP_CLAMP : x);
    default: return x;
    }
}

/* d act/dx from the activation's output y. */
inline float nc_act_grad(int a, float y)
{
    if (isnan(y))
        return y;
    switch (a) {
    case 1: return y > 0.0f ? 1.0f : 0.0f;
    case 2: return y * (1.0f - y);
    case 3: return -expm1(-y);
    case 4: return y < exp(NC_EXP_CLAMP) ? y : 0.0f;
    default: return 1.0f;
    }
}

/* ---- shared by the sampling (rays.cl), marching (occ.cl) and contraction
 * (contract.cl) programs ---- */
/* mip-NeRF 360's spacing (backend.h, 4): g(t) = t/2 below 1, 1 - 1/(2t) above;
 * its complement 1 - g(t) is kept apart, so that t = 1/(2 (1 - g)) near far
 * does not take the rounding of 1 - g (g within 1e-4 of 1 at far = 1e4) */
inline float nc_piecewise_g(float t) { return t < 1.0f ? 0.5f * t : 1.0f - 0.5f / t; }
inline float nc_piecewise_gc(float t) { return t < 1.0f ? 1.0f - 0.5f * t : 0.5f / t; }

/* s in [0, 1) and sc = 1 - s computed apart (mode 2 is steep in s near far) */
inline float nc_depth_at(int lindisp, float near, float far, float s, float sc)
{
    if (lindisp == 2) {
        float w = nc_piecewise_g(near) * sc + nc_piecewise_g(far) * s;
        float wc = nc_piecewise_gc(near) * sc + nc_piecewise_gc(far) * s;
        return w < 0.5f ? 2.0f * w : 0.5f / wc;
    }
    if (lindisp)
        return 1.0f / ((1.0f / near) * (1.0f - s) + (1.0f / far) * s);
    return near * (1.0f - s) + far * s;
}

/* the point's norm (Euclidean, scaled so that no square overflows, or the
 * largest |x_k|) and the first axis holding the largest |x_k| */
inline float nc_contract_norm(int norm, const float *x, int *m)
{
    *m = 0;
    for (int k = 1; k < 3; k++)
        if (fabs(x[k]) > fabs(x[*m]))
            *m = k;
    float a = fabs(x[*m]);
    if (norm != 2 || a == 0.0f)
        return a;
    float u = x[0] / a, v = x[1] / a, w = x[2] / a;
    return a * sqrt(u * u + v * v + w * w);
}

/* 0: finite, 1: an infinite component (and no NaN), 2: NaN */
inline int nc_contract_class(const float *x)
{
    if (isnan(x[0]) || isnan(x[1]) || isnan(x[2]))
        return 2;
    return isinf(x[0]) || isinf(x[1]) || isinf(x[2]) ? 1 : 0;
}

/* contract(x) (backend.h, 8c): x inside the unit ball (norm 2) or cube
 * (norm 0), (2 - 1/|x|) x/|x| beyond; infinite components on the outer
 * surface along them, NaN to NaN */
inline void nc_contract_point(int norm, const float *p, float *o)
{
    int cls = nc_contract_class(p);
    if (cls == 2) {
        o[0] = o[1] = o[2] = NAN;
    } else if (cls == 1) { /* on the outer surface along the infinite components */
        float d[3], len = 0.0f;
        for (int k = 0; k < 3; k++) {
            d[k] = isinf(p[k]) ? copysign(1.0f, p[k]) : 0.0f;
            len = norm == 2 ? len + d[k] * d[k] : fmax(len, fabs(d[k]));
        }
        len = norm == 2 ? sqrt(len) : len;
        for (int k = 0; k < 3; k++)
            o[k] = 2.0f * d[k] / len;
    } else {
        int m;
        float r = nc_contract_norm(norm, p, &m);
        for (int k = 0; k < 3; k++)
            o[k] = r <= 1.0f ? p[k] : (2.0f - 1.0f / r) * (p[k] / r);
    }
}
