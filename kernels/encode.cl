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

/* Real spherical harmonics of the normalized direction, degrees 0..degree-1
 * (degree <= 4), closed forms with the Condon-Shortley phase, index
 * l*l + l + m; one work-item per direction. */
__kernel void encode_sh(int n, int degree, __global const float *in, __global float *out)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    float3 d = vload3(i, in);
    d = d * rsqrt(dot(d, d));
    float x = d.x, y = d.y, z = d.z, x2 = x * x, y2 = y * y, z2 = z * z;
    float o[16];
    o[0] = 0.28209479177387814f;
    o[1] = -0.48860251190291987f * y;
    o[2] = 0.48860251190291987f * z;
    o[3] = -0.48860251190291987f * x;
    o[4] = 1.0925484305920792f * x * y;
    o[5] = -1.0925484305920792f * y * z;
    o[6] = 0.94617469575755997f * z2 - 0.31539156525251999f;
    o[7] = -1.0925484305920792f * x * z;
    o[8] = 0.54627421529603959f * (x2 - y2);
    o[9] = 0.59004358992664352f * y * (y2 - 3.0f * x2);
    o[10] = 2.8906114426405538f * x * y * z;
    o[11] = 0.45704579946446572f * y * (1.0f - 5.0f * z2);
    o[12] = 0.3731763325901154f * z * (5.0f * z2 - 3.0f);
    o[13] = 0.45704579946446572f * x * (1.0f - 5.0f * z2);
    o[14] = 1.4453057213202769f * z * (x2 - y2);
    o[15] = 0.59004358992664352f * x * (3.0f * y2 - x2);
    int od = degree * degree;
    for (int k = 0; k < od; k++)
        out[(size_t)i * od + k] = o[k];
}

/* The SH encoding's backward (backend.h, 1): per direction the gradient of
 * the 16 closed forms in the unit vector u, then through u = d / |d|:
 * din = (g_u - u (u . g_u)) / |d|.  One work-item per direction. */
__kernel void encode_sh_bwd(int n, int degree, __global const float *in, __global const float *dout,
                            __global float *din)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    float3 d = vload3(i, in);
    float len = sqrt(dot(d, d));
    float3 u = d / len;
    float x = u.x, y = u.y, z = u.z;
    int od = degree * degree;
    __global const float *g = dout + (size_t)i * od;
    float G[16];
    for (int k = 0; k < 16; k++)
        G[k] = k < od ? g[k] : 0.0f;
    const float a = 0.48860251190291987f, b = 1.0925484305920792f, c = 0.94617469575755997f;
    const float e = 0.54627421529603959f, f = 0.59004358992664352f, gg = 2.8906114426405538f;
    const float h = 0.45704579946446572f, p = 0.3731763325901154f, q = 1.4453057213202769f;
    float gx = -a * G[3] + b * y * G[4] - b * z * G[7] + 2.0f * e * x * G[8] - 6.0f * f * x * y * G[9] +
               gg * y * z * G[10] + h * (1.0f - 5.0f * z * z) * G[13] + 2.0f * q * x * z * G[14] +
               3.0f * f * (y * y - x * x) * G[15];
    float gy = -a * G[1] + b * x * G[4] - b * z * G[5] - 2.0f * e * y * G[8] + 3.0f * f * (y * y - x * x) * G[9] +
               gg * x * z * G[10] + h * (1.0f - 5.0f * z * z) * G[11] - 2.0f * q * y * z * G[14] +
               6.0f * f * x * y * G[15];
    float gz = a * G[2] - b * y * G[5] + 2.0f * c * z * G[6] - b * x * G[7] + gg * x * y * G[10] -
               10.0f * h * y * z * G[11] + p * (15.0f * z * z - 3.0f) * G[12] - 10.0f * h * x * z * G[13] +
               q * (x * x - y * y) * G[14];
    float3 gu = (float3)(gx, gy, gz);
    vstore3((gu - u * dot(u, gu)) / len, i, din);
}
