/* Ray generation, stratified sampling and sample points. */

#define NC_CAM_FLOATS 28 /* backend.h: fx fy cx cy, 3x4 c2w row-major, distortion flag, 8 coefficients */

/* The normalised (u, v) that COLMAP's FULL_OPENCV distortion (backend.h, 3)
 * maps to (ud, vd): Newton's method from (ud, vd) with the analytic
 * Jacobian, 20 steps (a step that would divide by a vanishing determinant
 * ends the iteration). */
inline float2 nc_undistort(float ud, float vd, __global const float *k)
{
    float u = ud, v = vd;
    for (int it = 0; it < 20; it++) {
        float r2 = u * u + v * v;
        float N = 1.0f + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
        float D = 1.0f + r2 * (k[5] + r2 * (k[6] + r2 * k[7]));
        float dN = k[0] + r2 * (2.0f * k[1] + 3.0f * r2 * k[4]);
        float dD = k[5] + r2 * (2.0f * k[6] + 3.0f * r2 * k[7]);
        float R = N / D, dR = (dN * D - N * dD) / (D * D);
        float fu = u * R + 2.0f * k[2] * u * v + k[3] * (r2 + 2.0f * u * u) - ud;
        float fv = v * R + 2.0f * k[3] * u * v + k[2] * (r2 + 2.0f * v * v) - vd;
        float a = R + 2.0f * u * u * dR + 2.0f * k[2] * v + 6.0f * k[3] * u;
        float b = 2.0f * u * v * dR + 2.0f * k[2] * u + 2.0f * k[3] * v; /* d ud/dv = d vd/du */
        float d = R + 2.0f * v * v * dR + 2.0f * k[3] * u + 6.0f * k[2] * v;
        float det = a * d - b * b;
        if (!(fabs(det) > 1e-12f))
            break;
        u -= (d * fu - b * fv) / det;
        v -= (a * fv - b * fu) / det;
    }
    return (float2)(u, v);
}

/* One work-item per ray. */
__kernel void rays_gen(int n_rays, int n_cams, int img_w, int img_h, int mode, uint first,
                       uint step, uint2 key, float near, float far, float pixel_offset, float crop,
                       float ndc_near, __global const float *cams, __global const uint *pix_in,
                       __global float *origins, __global float *dirs, __global float *near_out,
                       __global float *far_out, __global uint *pix_out, __global float *viewdir)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    uint per_cam = (uint)img_w * (uint)img_h;
    uint id;
    if (mode == 0)
        id = pix_in[r];
    else if (mode == 1)
        id = first + (uint)r;
    else {
        uint4 o = nc_philox((uint4)((uint)r, 0u, NC_RNG_PIXEL, step), key);
        uint cw = (uint)img_w, ch = (uint)img_h;
        if (crop > 0.0f && crop < 1.0f) {
            cw = max((uint)((float)img_w * crop), 1u);
            ch = max((uint)((float)img_h * crop), 1u);
        }
        uint x = ((uint)img_w - cw) / 2 + o.y % cw, y = ((uint)img_h - ch) / 2 + o.z % ch;
        id = (o.x % (uint)n_cams) * per_cam + y * (uint)img_w + x;
    }
    uint cam = id / per_cam, rem = id % per_cam;
    uint py = rem / (uint)img_w, px = rem % (uint)img_w;
    __global const float *c = cams + (size_t)cam * NC_CAM_FLOATS;
    float dx = ((float)px + pixel_offset - c[2]) / c[0];
    float dy = ((float)py + pixel_offset - c[3]) / c[1];
    if (c[16] != 0.0f) {
        float2 uv = nc_undistort(dx, dy, c + 17);
        dx = uv.x;
        dy = uv.y;
    }
    dy = -dy; /* image y down -> camera +Y up */
    float d[3], o[3];
    for (int i = 0; i < 3; i++) {
        __global const float *row = c + 4 + 4 * i;
        d[i] = row[0] * dx + row[1] * dy - row[2];
        o[i] = row[3];
    }
    if (viewdir) {
        float inv = 1.0f / sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int i = 0; i < 3; i++)
            viewdir[r * 3 + i] = d[i] * inv;
    }
    if (ndc_near > 0.0f) { /* forward-facing NDC (backend.h, 3) */
        float sx = 2.0f * c[0] / (float)img_w, sy = 2.0f * c[1] / (float)img_h;
        float t = -(ndc_near + o[2]) / d[2];
        float ox = o[0] + t * d[0], oy = o[1] + t * d[1], oz = o[2] + t * d[2];
        o[0] = -sx * ox / oz;
        o[1] = -sy * oy / oz;
        o[2] = 1.0f + 2.0f * ndc_near / oz;
        d[0] = -sx * (d[0] / d[2] - ox / oz);
        d[1] = -sy * (d[1] / d[2] - oy / oz);
        d[2] = -2.0f * ndc_near / oz;
        near = 0.0f;
        far = 1.0f;
    }
    for (int i = 0; i < 3; i++) {
        dirs[r * 3 + i] = d[i];
        origins[r * 3 + i] = o[i];
    }
    near_out[r] = near;
    far_out[r] = far;
    pix_out[r] = id;
}

inline float nc_strat_t(int r, int i, int N, int det, int lindisp, uint2 key, uint step,
                        float near, float far)
{
    float u = det ? 0.5f : nc_rng_uniform(key, (uint)r, (uint)i, NC_RNG_STRATIFIED, step);
    return nc_depth_at(lindisp, near, far, ((float)i + u) / (float)N, ((float)(N - i) - u) / (float)N);
}

/* One work-item per (ray, sample). */
__kernel void sample_stratified(int n_rays, int N, int det, int lindisp, uint2 key, uint step,
                                float last_delta, __global const float *near,
                                __global const float *far, __global float *t,
                                __global float *delta, __global int *start, __global int *count)
{
    int gid = get_global_id(0);
    if (gid >= n_rays * N)
        return;
    int r = gid / N, i = gid % N;
    float nr = near[r], fr = far[r];
    float ti = nc_strat_t(r, i, N, det, lindisp, key, step, nr, fr);
    t[gid] = ti;
    delta[gid] = i + 1 < N ? nc_strat_t(r, i + 1, N, det, lindisp, key, step, nr, fr) - ti
                           : last_delta;
    if (i == 0) {
        start[r] = r * N;
        count[r] = N;
    }
}

/* One work-item per ray: positions and unit view directions of its samples. */
__kernel void sample_points(int n_rays, __global const float *origins,
                            __global const float *dirs, __global const int *start,
                            __global const int *count, __global const float *t,
                            __global float *xyz, __global float *viewdir,
                            __global const float *ray_viewdir)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    float3 o = vload3(r, origins), d = vload3(r, dirs);
    float3 vd = ray_viewdir ? vload3(r, ray_viewdir) : d / sqrt(dot(d, d));
    int s0 = start[r], s1 = s0 + count[r];
    for (int s = s0; s < s1; s++) {
        vstore3(o + t[s] * d, s, xyz);
        vstore3(vd, s, viewdir);
    }
}

/* Target colour of each ray's pixel, composited onto its background when the
 * images carry alpha; one work-item per ray. */
__kernel void gather_target(int n_rays, int channels, int random_bg, float bg0, float bg1,
                            float bg2, uint2 key, uint step, __global const float *images,
                            __global const uint *pix, __global float *target,
                            __global float *bg_out)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    __global const float *px = images + (size_t)pix[r] * channels;
    float bgc[3] = {bg0, bg1, bg2};
    float a = channels == 4 ? px[3] : 1.0f;
    for (int c = 0; c < 3; c++) {
        float bg = random_bg ? nc_rng_uniform(key, (uint)r, (uint)c, NC_RNG_BKGD, step) : bgc[c];
        target[r * 3 + c] = channels == 4 ? px[c] * a + bg * (1.0f - a) : px[c];
        bg_out[r * 3 + c] = bg;
    }
}
