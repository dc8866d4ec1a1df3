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
