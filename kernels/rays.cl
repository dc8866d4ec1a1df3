/* Ray generation, stratified sampling and sample points. */

#define NC_CAM_FLOATS 28 /* backend.h: fx fy cx cy, 3x4 c2w row-major, distortion flag, 8 coefficients */

/* The distortion's radial factor R(r2) = N / D and dR/dr2 at (u, v), and
 * the Jacobian of (u, v) -> (ud, vd): [a b; b e] (symmetric). */
inline void nc_distort_jac(float u, float v, __global const float *k, float *R, float *a, float *b, float *e)
{
    float r2 = u * u + v * v;
    float N = 1.0f + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
    float D = 1.0f + r2 * (k[5] + r2 * (k[6] + r2 * k[7]));
    float dN = k[0] + r2 * (2.0f * k[1] + 3.0f * r2 * k[4]);
    float dD = k[5] + r2 * (2.0f * k[6] + 3.0f * r2 * k[7]);
    float Rr = N / D, dR = (dN * D - N * dD) / (D * D);
    *R = Rr;
    *a = Rr + 2.0f * u * u * dR + 2.0f * k[2] * v + 6.0f * k[3] * u;
    *b = 2.0f * u * v * dR + 2.0f * k[2] * u + 2.0f * k[3] * v; /* d ud/dv = d vd/du */
    *e = Rr + 2.0f * v * v * dR + 2.0f * k[3] * u + 6.0f * k[2] * v;
}

/* The normalised (u, v) that COLMAP's FULL_OPENCV distortion (backend.h, 3)
 * maps to (ud, vd): Newton's method from (ud, vd) with the analytic
 * Jacobian, 20 steps (a step that would divide by a vanishing determinant
 * ends the iteration). */
inline float2 nc_undistort(float ud, float vd, __global const float *k)
{
    float u = ud, v = vd;
    for (int it = 0; it < 20; it++) {
        float r2 = u * u + v * v, R, a, b, d;
        nc_distort_jac(u, v, k, &R, &a, &b, &d);
        float fu = u * R + 2.0f * k[2] * u * v + k[3] * (r2 + 2.0f * u * u) - ud;
        float fv = v * R + 2.0f * k[3] * u * v + k[2] * (r2 + 2.0f * v * v) - vd;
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
                       float ndc_near, int win_x, int win_y, int win_w, int win_h,
                       __global const float *cams, __global const uint *pix_in,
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
        uint cw = (uint)img_w, ch = (uint)img_h, x0, y0;
        if (win_w > 0) {
            cw = (uint)win_w;
            ch = (uint)win_h;
            x0 = (uint)win_x;
            y0 = (uint)win_y;
        } else {
            if (crop > 0.0f && crop < 1.0f) {
                cw = max((uint)((float)img_w * crop), 1u);
                ch = max((uint)((float)img_h * crop), 1u);
            }
            x0 = ((uint)img_w - cw) / 2;
            y0 = ((uint)img_h - ch) / 2;
        }
        uint x = x0 + o.y % cw, y = y0 + o.z % ch;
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

/* ---- the rays' backward (backend.h, 3b) -------------------------------------
 * One work-item per ray: the forward again, then the gradient of the loss
 * with respect to the ray's camera numbers (fx fy cx cy and the 12 c2w
 * entries) from those of its origin, direction and view direction, into
 * part[r][16]. */
__kernel void rays_bwd_ray(int n_rays, int img_w, int img_h, float pixel_offset, float ndc_near,
                           __global const float *cams, __global const uint *pix, __global const float *g_o,
                           __global const float *g_d, __global const float *g_v, __global float *part)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    uint per_cam = (uint)img_w * (uint)img_h, id = pix[r];
    uint cam = id / per_cam, rem = id % per_cam;
    uint py = rem / (uint)img_w, px = rem % (uint)img_w;
    __global const float *c = cams + (size_t)cam * NC_CAM_FLOATS;
    float ud = ((float)px + pixel_offset - c[2]) / c[0];
    float vd = ((float)py + pixel_offset - c[3]) / c[1];
    float u = ud, v = vd;
    int distorted = c[16] != 0.0f;
    if (distorted) {
        float2 uv = nc_undistort(ud, vd, c + 17);
        u = uv.x;
        v = uv.y;
    }
    float M[3][4], d[3], o[3], gd[3], go[3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 4; j++)
            M[i][j] = c[4 + 4 * i + j];
        d[i] = M[i][0] * u - M[i][1] * v - M[i][2];
        o[i] = M[i][3];
        gd[i] = g_d[3 * r + i];
        go[i] = g_o[3 * r + i];
    }
    float gfx = 0.0f, gfy = 0.0f;
    if (ndc_near > 0.0f) {
        /* o' = (sx X/n, sy Y/n, -1), d' = (-sx (d0/d2 + X/n), -sy (d1/d2 + Y/n), 2)
         * with (X, Y) = (o0 + t d0, o1 + t d1), t = -(n + o2)/d2 (the shifted
         * origin's z is -n exactly): the constant components carry nothing */
        float n = ndc_near, sx = 2.0f * c[0] / (float)img_w, sy = 2.0f * c[1] / (float)img_h;
        float t = -(n + o[2]) / d[2];
        float X = o[0] + t * d[0], Y = o[1] + t * d[1];
        float gX = sx / n * (go[0] - gd[0]), gY = sy / n * (go[1] - gd[1]);
        gfx = 2.0f / (float)img_w * (go[0] * X / n - gd[0] * (d[0] / d[2] + X / n));
        gfy = 2.0f / (float)img_h * (go[1] * Y / n - gd[1] * (d[1] / d[2] + Y / n));
        float w0 = -sx * gd[0] / d[2], w1 = -sy * gd[1] / d[2];
        float w2 = (sx * gd[0] * d[0] + sy * gd[1] * d[1]) / (d[2] * d[2]);
        /* X = o0 - (n + o2) d0 / d2 and Y likewise */
        go[0] = gX;
        go[1] = gY;
        go[2] = -(gX * d[0] + gY * d[1]) / d[2];
        gd[0] = w0 + gX * t;
        gd[1] = w1 + gY * t;
        gd[2] = w2 - t * (gX * d[0] + gY * d[1]) / d[2];
    }
    if (g_v) { /* viewdir = d / |d| */
        float len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), dot = 0.0f;
        float vv[3], gv[3];
        for (int i = 0; i < 3; i++) {
            vv[i] = d[i] / len;
            gv[i] = g_v[3 * r + i];
            dot += vv[i] * gv[i];
        }
        for (int i = 0; i < 3; i++)
            gd[i] += (gv[i] - vv[i] * dot) / len;
    }
    __global float *out = part + (size_t)r * 16;
    float gu = 0.0f, gv2 = 0.0f;
    for (int i = 0; i < 3; i++) {
        out[4 + 4 * i + 0] = gd[i] * u;
        out[4 + 4 * i + 1] = -gd[i] * v;
        out[4 + 4 * i + 2] = -gd[i];
        out[4 + 4 * i + 3] = go[i];
        gu += gd[i] * M[i][0];
        gv2 -= gd[i] * M[i][1];
    }
    if (distorted) { /* (u, v) = D^-1(ud, vd): the gradient through J_D^-1 (J_D symmetric) */
        float R, a, b, e;
        nc_distort_jac(u, v, c + 17, &R, &a, &b, &e);
        float det = a * e - b * b;
        float gud = (e * gu - b * gv2) / det, gvd = (a * gv2 - b * gu) / det;
        gu = gud;
        gv2 = gvd;
    }
    /* ud = (px + offset - cx) / fx, vd likewise */
    out[0] = gfx - gu * ud / c[0];
    out[1] = gfy - gv2 * vd / c[1];
    out[2] = -gu / c[0];
    out[3] = -gv2 / c[1];
}

/* One work-item per (camera, number): the rays' parts summed in ray order
 * (deterministic, no atomics); the distortion slots get 0. */
__kernel void rays_bwd_reduce(int n_rays, int n_cams, int img_w, int img_h, int accum, __global const uint *pix,
                              __global const float *part, __global float *g_cams)
{
    int gid = get_global_id(0);
    if (gid >= n_cams * NC_CAM_FLOATS)
        return;
    uint cam = (uint)(gid / NC_CAM_FLOATS);
    int k = gid % NC_CAM_FLOATS;
    uint per_cam = (uint)img_w * (uint)img_h;
    float s = 0.0f;
    if (k < 16)
        for (int r = 0; r < n_rays; r++)
            if (pix[r] / per_cam == cam)
                s += part[(size_t)r * 16 + k];
    g_cams[gid] = accum ? g_cams[gid] + s : s;
}

/* ---- camera corrections (backend.h, 3c) ------------------------------------- */
#define NC_CORR_FLOATS 8 /* backend.h */

/* (1 - cos t) / t^2 as 2 sin^2(t/2) / t^2 (no cancellation), its series
 * below t = 1e-2 */
inline float nc_so3_b(float t, float t2)
{
    if (t < 1e-2f)
        return 0.5f - t2 / 24.0f * (1.0f - t2 / 30.0f);
    float h = sin(0.5f * t);
    return 2.0f * h * h / t2;
}

/* exp(w) by Rodrigues: I + sin t / t [w]x + (1 - cos t) / t^2 [w]x^2 */
inline void nc_so3_exp(float w0, float w1, float w2, float E[3][3])
{
    float t2 = w0 * w0 + w1 * w1 + w2 * w2, t = sqrt(t2);
    float a = t < 1e-2f ? 1.0f - t2 / 6.0f * (1.0f - t2 / 20.0f) : sin(t) / t, b = nc_so3_b(t, t2);
    float K[3][3] = {{0.0f, -w2, w1}, {w2, 0.0f, -w0}, {-w1, w0, 0.0f}};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            float k2 = K[i][0] * K[0][j] + K[i][1] * K[1][j] + K[i][2] * K[2][j];
            E[i][j] = (i == j ? 1.0f : 0.0f) + a * K[i][j] + b * k2;
        }
}

/* One work-item per camera. */
__kernel void cam_correct_fwd(int n_cams, int shared_focal, float focal_rate, float dolly_rate, float px, float py,
                              float pz, __global const float *base, __global const float *corr, __global float *cams)
{
    int c = get_global_id(0);
    if (c >= n_cams)
        return;
    __global const float *b = base + (size_t)c * NC_CAM_FLOATS, *w = corr + (size_t)c * NC_CORR_FLOATS;
    __global float *o = cams + (size_t)c * NC_CAM_FLOATS;
    float E[3][3], pv[3] = {px, py, pz};
    nc_so3_exp(w[0], w[1], w[2], E);
    int dolly = shared_focal && dolly_rate > 0.0f;
    float ls = focal_rate * (shared_focal ? corr[6] : w[6]);
    float e = exp(dolly ? ls + dolly_rate * corr[7] : ls), d = dolly ? exp(dolly_rate * corr[7]) : 1.0f;
    for (int k = 0; k < NC_CAM_FLOATS; k++)
        o[k] = b[k];
    o[0] = b[0] * e;
    o[1] = b[1] * e;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++)
            o[4 + 4 * i + j] = E[i][0] * b[4 + j] + E[i][1] * b[8 + j] + E[i][2] * b[12 + j];
        float ctr = b[4 + 4 * i + 3];
        o[4 + 4 * i + 3] = (dolly ? pv[i] + d * (ctr - pv[i]) : ctr) + w[3 + i];
    }
}

/* One work-item per camera: its corrections' gradients (the log focal
 * scale's and the dolly's too; cam_correct_focal sums those when the focal
 * is shared). */
__kernel void cam_correct_bwd(int n_cams, int shared_focal, float l2, float focal_rate, float dolly_rate, float px,
                              float py, float pz, __global const float *base, __global const float *corr,
                              __global const float *g_cams, __global float *g_corr)
{
    int c = get_global_id(0);
    if (c >= n_cams)
        return;
    __global const float *b = base + (size_t)c * NC_CAM_FLOATS, *w = corr + (size_t)c * NC_CORR_FLOATS;
    __global const float *G = g_cams + (size_t)c * NC_CAM_FLOATS;
    __global float *g = g_corr + (size_t)c * NC_CORR_FLOATS;
    float E[3][3], R[3][3];
    nc_so3_exp(w[0], w[1], w[2], E);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            R[i][j] = E[i][0] * b[4 + j] + E[i][1] * b[8 + j] + E[i][2] * b[12 + j];
    /* dL/da = sum_j R'_j x G_j (columns), a = J_l(w) dw */
    float ga[3] = {0.0f, 0.0f, 0.0f};
    for (int j = 0; j < 3; j++) {
        float r0 = R[0][j], r1 = R[1][j], r2 = R[2][j];
        float q0 = G[4 + j], q1 = G[8 + j], q2 = G[12 + j];
        ga[0] += r1 * q2 - r2 * q1;
        ga[1] += r2 * q0 - r0 * q2;
        ga[2] += r0 * q1 - r1 * q0;
    }
    /* J_l = I + (1 - cos t)/t^2 [w]x + (t - sin t)/t^3 [w]x^2; g = J_l^T ga */
    /* (t - sin t)/t^3 cancels below t = 0.5: its series there (next term
     * t^8/4e7 relative) */
    float t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2], t = sqrt(t2), p = nc_so3_b(t, t2);
    float q = t < 0.5f ? 1.0f / 6.0f - t2 / 120.0f * (1.0f - t2 / 42.0f * (1.0f - t2 / 72.0f))
                       : (t - sin(t)) / (t2 * t);
    float K[3][3] = {{0.0f, -w[2], w[1]}, {w[2], 0.0f, -w[0]}, {-w[1], w[0], 0.0f}};
    for (int i = 0; i < 3; i++) {
        float s = ga[i];
        for (int k = 0; k < 3; k++) {
            float k2 = K[k][0] * K[0][i] + K[k][1] * K[1][i] + K[k][2] * K[2][i]; /* ([w]x^2)[k][i] */
            s += (p * K[k][i] + q * k2) * ga[k];
        }
        g[i] = s + l2 * w[i];
        g[3 + i] = G[4 + 4 * i + 3] + l2 * w[3 + i];
    }
    int dolly = shared_focal && dolly_rate > 0.0f;
    float ls = focal_rate * (shared_focal ? corr[6] : w[6]);
    float e = exp(dolly ? ls + dolly_rate * corr[7] : ls), gf = (G[0] * b[0] + G[1] * b[1]) * e;
    g[6] = focal_rate * gf;
    if (!shared_focal)
        g[6] += l2 * w[6];
    g[7] = 0.0f;
    if (dolly) { /* the centre's e^(m u) (centre - p) and the focal's e^(m u) */
        float d = exp(dolly_rate * corr[7]), pv[3] = {px, py, pz}, gc = 0.0f;
        for (int i = 0; i < 3; i++)
            gc += (b[4 + 4 * i + 3] - pv[i]) * G[4 + 4 * i + 3];
        g[7] = dolly_rate * (d * gc + gf);
    }
}

/* One work-item: the shared focal's gradient (and the dolly's), the
 * cameras' summed in order. */
__kernel void cam_correct_focal(int n_cams, float l2, int dolly, __global const float *corr, __global float *g_corr)
{
    if (get_global_id(0) != 0)
        return;
    float s = 0.0f, u = 0.0f;
    for (int c = 0; c < n_cams; c++) {
        s += g_corr[(size_t)c * NC_CORR_FLOATS + 6];
        u += g_corr[(size_t)c * NC_CORR_FLOATS + 7];
        g_corr[(size_t)c * NC_CORR_FLOATS + 6] = 0.0f;
        g_corr[(size_t)c * NC_CORR_FLOATS + 7] = 0.0f;
    }
    g_corr[6] = s + l2 * corr[6];
    g_corr[7] = dolly ? u + l2 * corr[7] : 0.0f;
}

/* The points' backward (backend.h, 4b): one work-item per ray, its samples in order. */
__kernel void points_bwd(int n_rays, int accum, __global const float *dirs, __global const int *start,
                         __global const int *count, __global const float *t, __global const float *g_xyz,
                         __global const float *g_viewdir, __global const float *ray_viewdir,
                         __global float *g_origins, __global float *g_dirs, __global float *g_ray_viewdir)
{
    int r = get_global_id(0);
    if (r >= n_rays)
        return;
    float go[3] = {0.0f, 0.0f, 0.0f}, gd[3] = {0.0f, 0.0f, 0.0f}, gv[3] = {0.0f, 0.0f, 0.0f};
    int s0 = start[r], s1 = s0 + count[r];
    for (int s = s0; s < s1; s++)
        for (int i = 0; i < 3; i++) {
            float g = g_xyz[3 * (size_t)s + i];
            go[i] += g;
            gd[i] += t[s] * g;
            if (g_viewdir)
                gv[i] += g_viewdir[3 * (size_t)s + i];
        }
    if (g_viewdir && !ray_viewdir) { /* v = d / |d|: (gv - v (v . gv)) / |d| */
        float d[3] = {dirs[3 * r], dirs[3 * r + 1], dirs[3 * r + 2]};
        float len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), dot = 0.0f;
        for (int i = 0; i < 3; i++)
            dot += d[i] / len * gv[i];
        for (int i = 0; i < 3; i++)
            gd[i] += (gv[i] - d[i] / len * dot) / len;
    }
    for (int i = 0; i < 3; i++) {
        g_origins[3 * r + i] = accum ? g_origins[3 * r + i] + go[i] : go[i];
        g_dirs[3 * r + i] = accum ? g_dirs[3 * r + i] + gd[i] : gd[i];
        if (ray_viewdir && g_ray_viewdir)
            g_ray_viewdir[3 * r + i] = accum ? g_ray_viewdir[3 * r + i] + gv[i] : gv[i];
    }
}
