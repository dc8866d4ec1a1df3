/* Multiresolution hash encoding (see include/nerfcl/backend.h, 1b).
 * Forward: one work-item per (point, level).  Backward: one per (level, run
 * of consecutive points), scattering into a 64-bit fixed-point accumulator made of two 32-bit words per
 * table float (core OpenCL 1.1 integer atomics only, no float atomics):
 * integer addition is associative, so the sum does not depend on the order
 * the adds land in.  A finish pass converts to float and leaves the
 * accumulator zero for the next call. */

#define NC_FX_SCALE 1099511627776.0f /* 2^40 */
#define NC_FX_LIMIT 4194304.0f       /* 2^22: |v| * 2^40 stays below 2^62 */

/* slot of corner c at level l (res = N_l), times feats */
/* a corner's index within its level (T slots, res + 1 corners a side):
 * dense where the level fits, else the spatial hash; one expression for
 * the scalar and the 8-lane (uint8) forms below */
#define NC_HASH_INDEX(T, s, cx, cy, cz)                                                                           \
    ((s) * (s) * (s) <= (ulong)(T) ? (cx) + (uint)(s) * ((cy) + (uint)(s) * (cz))                                  \
                                   : ((cx) ^ ((cy) * 2654435761u) ^ ((cz) * 805459861u)) & ((T) - 1u))

inline size_t nc_hash_slot(int l, int res, int log2_size, int feats, uint cx, uint cy, uint cz)
{
    uint T = 1u << log2_size;
    ulong s = (ulong)res + 1;
    uint idx = NC_HASH_INDEX(T, s, cx, cy, cz);
    return ((size_t)l * T + idx) * (size_t)feats;
}

/* the 8 corners of cell c at resolution res, as nc_hash_slot's index within
 * the level (corner j in lane j: bit 0 x, bit 1 y, bit 2 z) */
inline uint8 nc_hash_idx8(int res, int log2_size, const uint *c)
{
    uint T = 1u << log2_size;
    ulong s = (ulong)res + 1;
    uint8 cx = (uint8)(c[0]) + (uint8)(0, 1, 0, 1, 0, 1, 0, 1);
    uint8 cy = (uint8)(c[1]) + (uint8)(0, 0, 1, 1, 0, 0, 1, 1);
    uint8 cz = (uint8)(c[2]) + (uint8)(0, 0, 0, 0, 1, 1, 1, 1);
    return NC_HASH_INDEX(T, s, cx, cy, cz);
}

/* the 8 corners' trilinear weights, each the product nc_corner_w forms */
inline float8 nc_corner_w8(const float *f)
{
    float8 wx = (float8)(1.0f - f[0], f[0], 1.0f - f[0], f[0], 1.0f - f[0], f[0], 1.0f - f[0], f[0]);
    float8 wy = (float8)(1.0f - f[1], 1.0f - f[1], f[1], f[1], 1.0f - f[1], 1.0f - f[1], f[1], f[1]);
    float8 wz = (float8)(1.0f - f[2], 1.0f - f[2], 1.0f - f[2], 1.0f - f[2], f[2], f[2], f[2], f[2]);
    return wx * wy * wz;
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

/* nc_hash_cell for the 8 points from i, lane-wise (lanes past n repeat point
 * n - 1), into cb / fb as [axis][lane]: the same operations per point, so
 * the same cells and fractions */
inline void nc_hash_cell8(__global const float *x, int i, int n, float3 bmin, float bsize, int res, uint *cb,
                          float *fb)
{
    float p[3][8], bm[3] = {bmin.x, bmin.y, bmin.z};
    for (int k = 0; k < 8; k++) {
        __global const float *xi = x + 3 * (size_t)min(i + k, n - 1);
        p[0][k] = xi[0], p[1][k] = xi[1], p[2][k] = xi[2];
    }
    for (int a = 0; a < 3; a++) {
        float8 u = (vload8(0, p[a]) - bm[a]) / bsize;
        u = select(select(u, (float8)(1.0f), isgreater(u, (float8)(1.0f))), (float8)(0.0f), isless(u, (float8)(0.0f)));
        float8 pos = u * (float)res;
        int8 ci = convert_int8(floor(pos));
        ci = select(ci, (int8)(res - 1), ci >= (int8)(res));
        vstore8(as_uint8(ci), a, cb);
        vstore8(pos - convert_float8(ci), a, fb);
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

/* coarse to fine (BARF, per level): c2f > 0 weighs level l by
 * (1 - cos(pi clamp(c2f - l, 0, 1))) / 2, so c2f levels are fully on and the
 * next fades in; c2f <= 0: every level 1 (the products below are then exact) */
inline float nc_level_w(float c2f, int l)
{
    if (!(c2f > 0.0f))
        return 1.0f;
    float a = c2f - (float)l;
    if (a >= 1.0f)
        return 1.0f;
    if (a <= 0.0f)
        return 0.0f;
    return 0.5f * (1.0f - cospi(a));
}

inline float nc_corner_w(int j, const float *f)
{
    return ((j & 1) ? f[0] : 1.0f - f[0]) * ((j & 2) ? f[1] : 1.0f - f[1]) * ((j & 4) ? f[2] : 1.0f - f[2]);
}

__kernel void hash_fwd(int n, int levels, int feats, int log2_size, int16 res_v, float bx, float by, float bz,
                       float bsize, float c2f, __global const float *x, __global const float *table,
                       __global float *out)
{
    int gid = get_global_id(0);
    if (gid >= n * levels)
        return;
    int l = gid / n, i = gid % n; /* level-major: neighbouring samples share cells (cache) */
    uint c[3];
    float f[3];
    int res = nc_hash_point(res_v, l, x + 3 * (size_t)i, (float3)(bx, by, bz), bsize, c, f);
    __global float *o = out + (size_t)i * levels * feats + l * feats;
    float lw = nc_level_w(c2f, l);
    if (feats == 2) { /* the fast presets': the sums in a register pair, not a private array */
        float2 a = (float2)(0.0f);
        uint idx[8];
        float w[8];
        vstore8(nc_hash_idx8(res, log2_size, c), 0, idx);
        vstore8(nc_corner_w8(f), 0, w);
        __global const float *tl = table + ((size_t)l << log2_size) * 2;
        for (int j = 0; j < 8; j++)
            a = fma((float2)(w[j]), vload2(idx[j], tl), a); /* fma: the same bits as hash_fwd8 on any device */
        vstore2(lw * a, 0, o);
        return;
    }
    float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (int j = 0; j < 8; j++) {
        size_t s = nc_hash_slot(l, res, log2_size, feats, c[0] + (j & 1), c[1] + (j >> 1 & 1), c[2] + (j >> 2 & 1));
        float w = nc_corner_w(j, f);
        for (int q = 0; q < feats; q++)
            acc[q] += w * table[s + q];
    }
    for (int q = 0; q < feats; q++)
        o[q] = lw * acc[q];
}

/* The CPU's form of hash_fwd for 2 features: one work-item per (level, 8
 * consecutive points), the points in the lanes of 8-wide vectors.  PoCL
 * runs hash_fwd's work-items as scalar code, where each point's cell,
 * corner slots and weights cost more than its lookups; here they are vector
 * operations over 8 points.  Per point the same operations in the same order
 * as hash_fwd (nc_hash_cell, NC_HASH_INDEX, nc_corner_w8's products, the
 * fmas corner by corner), so the same bits; lanes past n repeat point n - 1
 * and are not stored. */
__kernel void hash_fwd8(int n, int levels, int log2_size, int16 res_v, float bx, float by, float bz, float bsize,
                        float c2f, __global const float *x, __global const float *table, __global float *out)
{
    int runs = (n + 7) / 8, gid = get_global_id(0);
    if (gid >= runs * levels)
        return;
    int l = gid / runs, i0 = (gid % runs) * 8; /* level-major, as hash_fwd */
    int res_a[16];
    vstore16(res_v, 0, res_a);
    int res = res_a[l];
    float p[3][8];
    for (int k = 0; k < 8; k++) {
        __global const float *xi = x + 3 * (size_t)min(i0 + k, n - 1);
        p[0][k] = xi[0], p[1][k] = xi[1], p[2][k] = xi[2];
    }
    float bm[3] = {bx, by, bz};
    uint8 c[3];
    float8 f[3], g[3]; /* g: 1 - f */
    for (int a = 0; a < 3; a++) { /* nc_hash_cell8 in registers (through its arrays: 10% slower here) */
        float8 u = vload8(0, p[a]);
        u = (u - bm[a]) / bsize;
        u = select(select(u, (float8)(1.0f), isgreater(u, (float8)(1.0f))), (float8)(0.0f), isless(u, (float8)(0.0f)));
        float8 pos = u * (float)res;
        int8 ci = convert_int8(floor(pos));
        ci = select(ci, (int8)(res - 1), ci >= (int8)(res));
        c[a] = as_uint8(ci);
        f[a] = pos - convert_float8(ci);
        g[a] = 1.0f - f[a];
    }
    uint T = 1u << log2_size;
    ulong s = (ulong)res + 1;
    __global const float *tl = table + ((size_t)l << log2_size) * 2;
    float8 ax = (float8)(0.0f), ay = (float8)(0.0f);
    for (int j = 0; j < 8; j++) {
        uint8 cx = c[0] + (uint)(j & 1), cy = c[1] + (uint)(j >> 1 & 1), cz = c[2] + (uint)(j >> 2 & 1);
        uint idx[8];
        vstore8(NC_HASH_INDEX(T, s, cx, cy, cz), 0, idx);
        float8 w = ((j & 1) ? f[0] : g[0]) * ((j & 2) ? f[1] : g[1]) * ((j & 4) ? f[2] : g[2]);
        float v[2][8];
        for (int k = 0; k < 8; k++) {
            float2 t = vload2(idx[k], tl);
            v[0][k] = t.x, v[1][k] = t.y;
        }
        ax = fma(w, vload8(0, v[0]), ax);
        ay = fma(w, vload8(0, v[1]), ay);
    }
    float lw = nc_level_w(c2f, l);
    ax *= lw;
    ay *= lw;
    float o[2][8];
    vstore8(ax, 0, o[0]);
    vstore8(ay, 0, o[1]);
    for (int k = 0; k < 8 && i0 + k < n; k++)
        vstore2((float2)(o[0][k], o[1][k]), 0, out + (size_t)(i0 + k) * levels * 2 + l * 2);
}

/* add q (two's complement) to the 64-bit little-endian pair at a; owned:
 * no other work-item adds to a, so a plain read-modify-write (the same sum) */
inline void nc_fx_add(volatile __global uint *a, long q, int owned)
{
    uint lo = (uint)q, hi = (uint)((ulong)q >> 32);
    if (owned) {
#ifdef __ENDIAN_LITTLE__ /* the pair is one 8-byte-aligned 64-bit word */
        *(__global ulong *)a += (ulong)q;
#else
        __global uint *p = (__global uint *)a;
        ulong v = (((ulong)p[1] << 32) | (ulong)p[0]) + (ulong)q;
        p[0] = (uint)v;
        p[1] = (uint)(v >> 32);
#endif
        return;
    }
    uint old = atomic_add(a, lo);
    hi += (old + lo < old) ? 1u : 0u; /* the carry out of the low word */
    if (hi)
        atomic_add(a + 1, hi);
}

/* at most this many features a level are summed privately (the fast presets
 * have 2); more take the per-sample path */
#define NC_HASH_MERGE_FEATS 4

/* v * 2^40 rounded to the nearest integer (ties to even), as
 * convert_long_rte but without its library call: a float of magnitude 2^23
 * or more is an integer already, and below that adding and taking away
 * 2^23 (with v's sign) rounds it in the default rounding mode (IEEE: no fast
 * math folds the pair away); the truncating conversion of an integer-valued
 * float is then exact.  The vector form rounds 8 corners at once. */
inline long nc_fx_round(float v)
{
    float s = v * NC_FX_SCALE, c = copysign(8388608.0f, s);
    return convert_long(fabs(s) < 8388608.0f ? (s + c) - c : s);
}

/* The vector form without a float-to-64-bit conversion (AVX2 has none: it
 * was 8 scalar conversions a call): the rounded r is an integer-valued
 * float below 2^62, split exactly as th 2^31 + lo with th = trunc(r 2^-31)
 * and lo = r - th 2^31 (both below 2^31, lo a multiple of r's ulp, so
 * exact), each converted to 32 bits and widened: the same integer as
 * convert_long8(r). */
inline long8 nc_fx_round8(float8 v)
{
    float8 s = v * NC_FX_SCALE, c = copysign((float8)(8388608.0f), s);
    float8 r = select(s, (s + c) - c, isless(fabs(s), (float8)(8388608.0f)));
    float8 th = trunc(r * (1.0f / 2147483648.0f));
    float8 lo = r - th * 2147483648.0f;
    return as_long8(as_ulong8(convert_long8(convert_int8(th))) << 31) + convert_long8(convert_int8(lo));
}

/* v * 2^40 as an integer, or the NaN flag raised for a contribution that is
 * not finite or not below 2^22 */
inline long nc_fx_of(float v, volatile __global uint *bad)
{
    if (!(fabs(v) < NC_FX_LIMIT)) {
        atomic_or(bad, 1u);
        return 0;
    }
    return nc_fx_round(v);
}

/* add the private sums of cell cur's 8 corners at level l (sum[q]: feature
 * q's, corner j in lane j) */
inline void nc_fx_flush(volatile __global uint *acc, const long8 *sum, int l, int res, int log2_size, int feats,
                        const uint *cur, int owned)
{
    long lanes[8 * NC_HASH_MERGE_FEATS];
    uint idx[8];
    for (int q = 0; q < feats; q++)
        vstore8(sum[q], q, lanes);
    vstore8(nc_hash_idx8(res, log2_size, cur), 0, idx);
    for (int j = 0; j < 8; j++) {
        size_t s = (((size_t)l << log2_size) + idx[j]) * (size_t)feats;
        for (int q = 0; q < feats; q++)
            if (owned || lanes[q * 8 + j] != 0) /* an atomic saved; owned: adding 0 costs less than the branch */
                nc_fx_add(acc + 2 * (s + q), lanes[q * 8 + j], owned);
    }
}

/* nc_fx_flush for 2 features and a work-item that owns the level (al: its
 * 64-bit words): corner j's two sums (lane j of s0, s1) added to its slot's
 * pair at once */
inline void nc_fx_flush2(__global ulong *al, long8 s0, long8 s1, int res, int log2_size, const uint *cur)
{
    uint idx[8];
    long a0[8], a1[8];
    vstore8(nc_hash_idx8(res, log2_size, cur), 0, idx);
    vstore8(s0, 0, a0);
    vstore8(s1, 0, a1);
    for (int j = 0; j < 8; j++) {
        __global ulong *p = al + 2 * (size_t)idx[j];
        vstore2(vload2(0, p) + (ulong2)((ulong)a0[j], (ulong)a1[j]), 0, p);
    }
}

/* One work-item per (level, run of `run` consecutive samples).  Samples are
 * packed ray by ray, so consecutive ones often fall in the same cell of a
 * coarse level: their fixed-point contributions are summed privately while
 * the cell stays the same and added once when it changes.  Integer sums are
 * associative (mod 2^64, as the accumulator itself), so the result is the
 * same bits as one add per sample, on any device and work-group size.
 * run 0: one work-item per level over all n samples (the host's choice on
 * CPU devices): the work-item owns its level's slots, so its adds are plain
 * read-modify-writes (a CPU's atomics serialize its cache misses) and the
 * level's accumulators stay in its core's cache; same sums, same bits. */
__kernel void hash_bwd_scatter(int n, int levels, int feats, int log2_size, int16 res_v, float bx, float by,
                               float bz, float bsize, float c2f, __global const float *x,
                               __global const float *dout, volatile __global uint *acc, int flag_at, int run)
{
    volatile __global uint *bad = acc + flag_at;
    int owned = run == 0;
    if (owned)
        run = n > 0 ? n : 1;
    int runs = (n + run - 1) / run, gid = get_global_id(0);
    if (gid >= runs * levels)
        return;
    int l = gid / runs, i0 = (gid % runs) * run, i1 = min(i0 + run, n); /* level-major, as the forward */
    float lw = nc_level_w(c2f, l);
    long8 sum[NC_HASH_MERGE_FEATS];
    uint cur[3] = {0, 0, 0};
    int res_a[16];
    vstore16(res_v, 0, res_a);
    int have = 0, res = res_a[l]; /* the level's resolution, for every sample */
    uint cb[24];
    float fb[24];
#ifdef __ENDIAN_LITTLE__ /* a slot's pair of words is one 64-bit word */
    if (owned && feats == 2) { /* the fast presets': the same sums, in registers, each corner's pair one add */
        long8 s0 = (long8)(0), s1 = (long8)(0);
        __global ulong *al = (__global ulong *)acc + ((size_t)l << log2_size) * 2;
        for (int i = i0; i < i1; i++) {
            int k = (i - i0) & 7;
            if (k == 0)
                nc_hash_cell8(x, i, i1, (float3)(bx, by, bz), bsize, res, cb, fb);
            uint c[3] = {cb[k], cb[8 + k], cb[16 + k]};
            if (have && (c[0] != cur[0] || c[1] != cur[1] || c[2] != cur[2])) {
                nc_fx_flush2(al, s0, s1, res, log2_size, cur);
                have = 0;
            }
            if (!have) {
                s0 = s1 = (long8)(0);
                cur[0] = c[0], cur[1] = c[1], cur[2] = c[2];
                have = 1;
            }
            float f[3] = {fb[k], fb[8 + k], fb[16 + k]};
            float8 w = nc_corner_w8(f);
            float2 gl = lw * vload2(0, dout + (size_t)i * levels * 2 + l * 2);
            float8 v0 = w * gl.x, v1 = w * gl.y;
            int8 big0 = !isless(fabs(v0), (float8)(NC_FX_LIMIT)), big1 = !isless(fabs(v1), (float8)(NC_FX_LIMIT));
            if (any(big0 | big1)) { /* not finite or too large: flag, add 0 */
                atomic_or(bad, 1u);
                v0 = select(v0, (float8)(0.0f), big0);
                v1 = select(v1, (float8)(0.0f), big1);
            }
            s0 += nc_fx_round8(v0);
            s1 += nc_fx_round8(v1);
        }
        if (have)
            nc_fx_flush2(al, s0, s1, res, log2_size, cur);
        return;
    }
#endif
    for (int i = i0; i < i1; i++) {
        int k = (i - i0) & 7;
        if (k == 0)
            nc_hash_cell8(x, i, i1, (float3)(bx, by, bz), bsize, res, cb, fb);
        uint c[3] = {cb[k], cb[8 + k], cb[16 + k]};
        float f[3] = {fb[k], fb[8 + k], fb[16 + k]};
        __global const float *g = dout + (size_t)i * levels * feats + l * feats;
        if (feats > NC_HASH_MERGE_FEATS) { /* one add per sample and corner */
            for (int j = 0; j < 8; j++) {
                size_t s = nc_hash_slot(l, res, log2_size, feats, c[0] + (j & 1), c[1] + (j >> 1 & 1),
                                        c[2] + (j >> 2 & 1));
                float w = nc_corner_w(j, f);
                for (int q = 0; q < feats; q++) {
                    long fx = nc_fx_of(w * (lw * g[q]), bad);
                    if (fx != 0) /* most samples in empty space round to 0: no atomics */
                        nc_fx_add(acc + 2 * (s + q), fx, owned);
                }
            }
            continue;
        }
        if (have && (c[0] != cur[0] || c[1] != cur[1] || c[2] != cur[2])) {
            nc_fx_flush(acc, sum, l, res, log2_size, feats, cur, owned);
            have = 0;
        }
        if (!have) {
            for (int q = 0; q < NC_HASH_MERGE_FEATS; q++)
                sum[q] = (long8)(0);
            cur[0] = c[0], cur[1] = c[1], cur[2] = c[2];
            have = 1;
        }
        float8 w = nc_corner_w8(f);
        for (int q = 0; q < feats; q++) {
            float8 v = w * (lw * g[q]);
            if (any(!isless(fabs(v), (float8)(NC_FX_LIMIT)))) { /* not finite or too large: flag, add 0 */
                atomic_or(bad, 1u);
                v = select(v, (float8)(0.0f), !isless(fabs(v), (float8)(NC_FX_LIMIT)));
            }
            sum[q] += nc_fx_round8(v);
        }
    }
    if (have)
        nc_fx_flush(acc, sum, l, res, log2_size, feats, cur, owned);
}

/* the accumulator to floats (accum: added to dtable), and each word read
 * set back to 0, so the next call finds it zero without a pass of its own
 * (the NaN flag is cleared by hash_flag_clear: every work-item reads it) */
__kernel void hash_bwd_finish(int count, int accum, __global uint *acc, int flag_at, __global float *dtable)
{
    __global const uint *bad = acc + flag_at;
    int e = get_global_id(0);
    if (e >= count)
        return;
    long q = (long)(((ulong)acc[2 * e + 1] << 32) | (ulong)acc[2 * e]);
    acc[2 * e] = 0u;
    acc[2 * e + 1] = 0u;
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

/* one work-item: the NaN flag words i and j (j < 0: none) to 0 */
__kernel void hash_flag_clear(int i, int j, __global uint *a)
{
    if (get_global_id(0) != 0)
        return;
    a[i] = 0u;
    if (j >= 0)
        a[j] = 0u;
}

/* The input gradient (backend.h, 1b): one work-item per point, every level:
 * dx = sum_l res_l / box_size * sum_corners (dout . table[corner]) dw/du
 * per axis, 0 on an axis where the point lies outside the box (clamped). */
__kernel void hash_dx(int n, int levels, int feats, int log2_size, int16 res_v, float bx, float by, float bz,
                      float bsize, float c2f, int accum, __global const float *x, __global const float *table,
                      __global const float *dout, __global float *dx)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    __global const float *xi = x + 3 * (size_t)i;
    float bm[3] = {bx, by, bz}, g[3] = {0.0f, 0.0f, 0.0f};
    int inside[3];
    for (int k = 0; k < 3; k++) {
        float u = (xi[k] - bm[k]) / bsize;
        inside[k] = u >= 0.0f && u <= 1.0f;
    }
    for (int l = 0; l < levels; l++) {
        uint c[3];
        float f[3], gl[3] = {0.0f, 0.0f, 0.0f};
        int res = nc_hash_point(res_v, l, xi, (float3)(bx, by, bz), bsize, c, f);
        __global const float *d = dout + (size_t)i * levels * feats + l * feats;
        for (int j = 0; j < 8; j++) {
            size_t s = nc_hash_slot(l, res, log2_size, feats, c[0] + (j & 1), c[1] + (j >> 1 & 1), c[2] + (j >> 2 & 1));
            float dot = 0.0f;
            for (int q = 0; q < feats; q++)
                dot += d[q] * table[s + q];
            float w0 = (j & 1) ? f[0] : 1.0f - f[0], w1 = (j & 2) ? f[1] : 1.0f - f[1];
            float w2 = (j & 4) ? f[2] : 1.0f - f[2];
            gl[0] += dot * ((j & 1) ? 1.0f : -1.0f) * w1 * w2;
            gl[1] += dot * ((j & 2) ? 1.0f : -1.0f) * w0 * w2;
            gl[2] += dot * ((j & 4) ? 1.0f : -1.0f) * w0 * w1;
        }
        float lw = nc_level_w(c2f, l);
        for (int k = 0; k < 3; k++)
            g[k] += (lw * gl[k]) * (float)res;
    }
    for (int k = 0; k < 3; k++) {
        float v = inside[k] ? g[k] / bsize : 0.0f;
        dx[3 * (size_t)i + k] = accum ? dx[3 * (size_t)i + k] + v : v;
    }
}
