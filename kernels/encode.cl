/* Frequency encoding: one work-item per (point, input dim). */
inline float nc_freq(int l, int use_pi)
{
    float f = (float)(1 << l);
    return use_pi ? f * M_PI_F : f;
}

__kernel void encode_fwd(int n, int dim, int n_freqs, int include_input, int use_pi,
                         __global const float *in, __global float *out)
{
    int gid = get_global_id(0);
    if (gid >= n * dim)
        return;
    int i = gid / dim, d = gid % dim;
    int od = dim * (include_input ? 1 : 0) + 2 * dim * n_freqs;
    float x = in[gid];
    __global float *o = out + (size_t)i * od;
    int base = 0;
    if (include_input) {
        o[d] = x;
        base = dim;
    }
    for (int l = 0; l < n_freqs; l++) {
        float a = nc_freq(l, use_pi) * x;
        o[base + 2 * l * dim + d] = sin(a);
        o[base + (2 * l + 1) * dim + d] = cos(a);
    }
}

__kernel void encode_bwd(int n, int dim, int n_freqs, int include_input, int use_pi,
                         __global const float *in, __global const float *dout,
                         __global float *din)
{
    int gid = get_global_id(0);
    if (gid >= n * dim)
        return;
    int i = gid / dim, d = gid % dim;
    int od = dim * (include_input ? 1 : 0) + 2 * dim * n_freqs;
    float x = in[gid];
    __global const float *g = dout + (size_t)i * od;
    float acc = 0.0f;
    int base = 0;
    if (include_input) {
        acc = g[d];
        base = dim;
    }
    for (int l = 0; l < n_freqs; l++) {
        float f = nc_freq(l, use_pi);
        float a = f * x;
        acc += f * (cos(a) * g[base + 2 * l * dim + d] - sin(a) * g[base + (2 * l + 1) * dim + d]);
    }
    din[gid] = acc;
}
