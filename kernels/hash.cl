/* Multiresolution hash encoding (see include/nerfcl/backend.h, 1b).
 * Forward: one work-item per (point, level).  Backward: the same work-items
 * scatter into a 64-bit fixed-point accumulator made of two 32-bit words per
 * table float (core OpenCL 1.1 integer atomics only, no float atomics):
 * integer addition is associative, so the sum does not depend on the order
 * the adds land in.  A finish pass converts to float. */

#define NC_FX_SCALE 1099511627776.0f /* 2^40 */
#define NC_FX_LIMIT 4194304.0f       /* 2^22: |v| * 2^40 stays below 2^62 */

/* slot of corner c at level l (res = N_l), times feats */
inline size_t nc_hash_slot(int l, int res, int log2_size, int feats, uint cx, uint cy, uint cz)
{
    uint T = 1u << log2_size;
    ulong s = (ulong)res + 1;
    uint idx;
    if (s * s * s <= (ulong)T)
        idx = cx + (uint)s * (cy + (uint)s * cz);
    else
        idx = (cx ^ (cy * 2654435761u) ^ (cz * 805459861u)) & (T - 1u);
    return ((size_t)l * T + idx) * (size_t)feats;
}

/* the cell and the fractions of point x at resolution res */
inline void nc_hash_cell(__global const float *x, float3 bmin, float bsize, int res, uint *c, float *f)
{
    float xs[3] = {x[0], x[1], x[2]}, bm[3] = {bmin.x, bmin.y, bmin.z};
    for (int k = 0; k < 3; k++) {
        float u = (xs[k] - bm[k]) / bsize;
        u = u < 0.0f ? 0.0f : (u > 1.0f ? 1.0f : u);
        float pos = u * (float)res;
        float fl = floor(pos);
        int ci = (int)fl;
        if (ci >= res)
            ci = res - 1;
        c[k] = (uint)ci;
        f[k] = pos - (float)ci;
    }
}

/* level l's resolution, and the cell and fractions of point x there */
inline int nc_hash_point(int16 res_v, int l, __global const float *x, float3 bmin, float bsize, uint *c, float *f)
{
    int res_a[16];
    vstore16(res_v, 0, res_a);
    nc_hash_cell(x, bmin, bsize, res_a[l], c, f);
    return res_a[l];
}

inline float nc_corner_w(int j, const float *f)
{
    return ((j & 1) ? f[0] : 1.0f - f[0]) * ((j & 2) ? f[1] : 1.0f - f[1]) * ((j & 4) ? f[2] : 1.0f - f[2]);
}

__kernel void hash_fwd(int n, int levels, int feats, int log2_size, int16 res_v, float bx, float by, float bz,
                       float bsize, __global const float *x, __global const float *table, __global float *out)
{
    int gid = get_global_id(0);
    if (gid >= n * levels)
        return;
    int l = gid / n, i = gid % n; /* level-major: neighbouring samples share cells (cache) */
    uint c[3];
    float f[3];
    int res = nc_hash_point(res_v, l, x + 3 * (size_t)i, (float3)(bx, by, bz), bsize, c, f);
    float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (int j = 0; j < 8; j++) {
        size_t s = nc_hash_slot(l, res, log2_size, feats, c[0] + (j & 1), c[1] + (j >> 1 & 1), c[2] + (j >> 2 & 1));
        float w = nc_corner_w(j, f);
        for (int q = 0; q < feats; q++)
            acc[q] += w * table[s + q];
    }
    __global float *o = out + (size_t)i * levels * feats + l * feats;
    for (int q = 0; q < feats; q++)
        o[q] = acc[q];
}

/* add q (two's complement) to the 64-bit little-endian pair at a */
inline void nc_fx_add(volatile __global uint *a, long q)
{
    uint lo = (uint)q, hi = (uint)((ulong)q >> 32);
    uint old = atomic_add(a, lo);
    hi += (old + lo < old) ? 1u : 0u; /* the carry out of the low word */
    if (hi)
        atomic_add(a + 1, hi);
}

__kernel void hash_bwd_scatter(int n, int levels, int feats, int log2_size, int16 res_v, float bx, float by,
                               float bz, float bsize, __global const float *x, __global const float *dout,
                               volatile __global uint *acc, int flag_at)
{
    volatile __global uint *bad = acc + flag_at;
    int gid = get_global_id(0);
    if (gid >= n * levels)
        return;
    int l = gid / n, i = gid % n; /* level-major: neighbouring samples share cells (cache) */
    uint c[3];
    float f[3];
    int res = nc_hash_point(res_v, l, x + 3 * (size_t)i, (float3)(bx, by, bz), bsize, c, f);
    __global const float *g = dout + (size_t)i * levels * feats + l * feats;
    for (int j = 0; j < 8; j++) {
        size_t s = nc_hash_slot(l, res, log2_size, feats, c[0] + (j & 1), c[1] + (j >> 1 & 1), c[2] + (j >> 2 & 1));
        float w = nc_corner_w(j, f);
        for (int q = 0; q < feats; q++) {
            float v = w * g[q];
            if (!(fabs(v) < NC_FX_LIMIT)) { /* NaN, inf or out of range */
                atomic_or(bad, 1u);
                continue;
            }
            long fx = convert_long_rte(v * NC_FX_SCALE);
            if (fx != 0) /* most samples in empty space round to 0: no atomics */
                nc_fx_add(acc + 2 * (s + q), fx);
        }
    }
}

__kernel void hash_bwd_finish(int count, int accum, __global const uint *acc, int flag_at,
                              __global float *dtable)
{
    __global const uint *bad = acc + flag_at;
    int e = get_global_id(0);
    if (e >= count)
        return;
    long q = (long)(((ulong)acc[2 * e + 1] << 32) | (ulong)acc[2 * e]);
    float v = convert_float_rte(q) * (1.0f / NC_FX_SCALE);
    if (bad[0])
        v = NAN;
    dtable[e] = accum ? dtable[e] + v : v;
}

__kernel void hash_zero(int count, __global uint *a)
{
    int e = get_global_id(0);
    if (e < count)
        a[e] = 0u;
}
