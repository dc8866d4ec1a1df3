/* Scene contraction (include/nerfcl/backend.h, 8c), one work-item per point. */

__kernel void contract_fwd(int n, int norm, __global const float *x, __global float *y)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    float p[3] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]}, o[3];
    nc_contract_point(norm, p, o);
    for (int k = 0; k < 3; k++)
        y[3 * i + k] = o[k];
}

__kernel void contract_bwd(int n, int norm, __global const float *x, __global const float *dy, __global float *dx)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    float p[3] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]};
    float g[3] = {dy[3 * i], dy[3 * i + 1], dy[3 * i + 2]}, o[3];
    int cls = nc_contract_class(p);
    if (cls == 2) {
        o[0] = o[1] = o[2] = NAN;
    } else if (cls == 1) {
        o[0] = o[1] = o[2] = 0.0f;
    } else {
        int m;
        float r = nc_contract_norm(norm, p, &m);
        if (r <= 1.0f) {
            for (int k = 0; k < 3; k++)
                o[k] = g[k];
        } else {
            float inv = 1.0f / r;
            /* s = 2/r - 1/r^2, and s'(r) r = 2/r^2 - 2/r (times r, so no denormal) */
            float s = inv * (2.0f - inv), dsr = 2.0f * inv * (inv - 1.0f);
            /* x . g as (x / r) . g times r, so that it does not overflow */
            float ug = (p[0] * inv) * g[0] + (p[1] * inv) * g[1] + (p[2] * inv) * g[2];
            for (int j = 0; j < 3; j++) {
                float drdx = norm == 2 ? p[j] * inv : (j == m ? copysign(1.0f, p[m]) : 0.0f);
                o[j] = s * g[j] + dsr * drdx * ug;
            }
        }
    }
    for (int k = 0; k < 3; k++)
        dx[3 * i + k] = o[k];
}
